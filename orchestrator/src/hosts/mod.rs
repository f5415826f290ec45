//! Beyond one host: one lockstep run over several machines, over zenoh.
//!
//! - The orchestrator's side ([`bridge::Hosts`]): a zenoh router on `[hosts] listen` for the host
//!   daemons (the control plane: offers, assignments, deaths, orders), and for each remote host a
//!   bridge of two threads between the world's iceoryx2 and that router: the world's one
//!   `HostSensors` a tick out, the host's batched `HostAnswers` back as each buoy's own
//!   `ActuatorFrame`.
//! - The host daemon ([`daemon::serve`], `orchestrator host --join ENDPOINT`): it offers its
//!   machine, takes an assignment, starts and supervises its agents on its own iceoryx2 (its own
//!   root directory and run id), and bridges them to the orchestrator's router the same way round.
//!
//! This file holds what both sides share: the control plane's events, the counts of what was
//! dropped, the bounded hand-off from zenoh's callbacks. The agents do not change: a remote
//! agent's hardware link is its host's iceoryx2, and its radio a TCP session to the radio
//! emulator's router under the same access control as a local one's. `docs/tick-protocol.md`
//! ("Beyond one host") has the protocol.

pub mod bridge;
pub mod daemon;
pub mod srun;

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};

use zenoh::Wait;
use zenoh::qos::CongestionControl;

/// What the control plane tells the orchestrator's supervising loop.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    Offer {
        host: String,
        cpus: u32,
        max_buoys: u64,
    },
    Started {
        host: String,
    },
    Refused {
        host: String,
        reason: String,
    },
    /// One of a host's agents exited (`id`: its node index).
    Died {
        host: String,
        id: u32,
        reason: String,
    },
    Stopped {
        host: String,
    },
    /// The host's session went (its daemon killed, its machine or network gone).
    Lost {
        host: String,
    },
}

/// Messages the bridges and the control plane dropped as malformed, as not the sender's to
/// send (an answer for another host's buoy), or because their queue was full (a flood): counted,
/// never acted on.
#[derive(Debug, Default)]
pub struct Dropped {
    pub malformed: AtomicU64,
    pub not_its_own: AtomicU64,
    pub overflow: Arc<AtomicU64>,
}

/// [`Dropped`], as the summary reports it.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct DroppedCounts {
    pub malformed: u64,
    pub not_its_own: u64,
    /// Dropped because the queue between zenoh and the bridge or the control plane was full:
    /// more than a flood's worth behind (`Handoff`).
    pub overflow: u64,
}

impl Dropped {
    pub fn counts(&self) -> DroppedCounts {
        DroppedCounts { malformed: self.malformed.load(Ordering::Relaxed), not_its_own: self.not_its_own.load(Ordering::Relaxed), overflow: self.overflow.load(Ordering::Relaxed) }
    }
}

/// A zenoh callback's hand-off to the thread that acts on what it heard: bounded, so that a
/// session that puts as fast as it can (a stolen log-in, or a host gone wrong) costs at most
/// `capacity` messages of memory. What does not fit is dropped and counted, never waited for:
/// blocking would stall zenoh's own runtime.
pub(crate) struct Handoff<T> {
    tx: SyncSender<T>,
    overflow: Arc<AtomicU64>,
}

impl<T> Handoff<T> {
    pub(crate) fn new(capacity: usize, overflow: Arc<AtomicU64>) -> (Self, Receiver<T>) {
        let (tx, rx) = sync_channel(capacity);
        (Self { tx, overflow }, rx)
    }

    /// False if it was dropped (full; or nobody listens any more, which is not counted).
    pub(crate) fn give(&self, item: T) -> bool {
        match self.tx.try_send(item) {
            Ok(()) => true,
            Err(TrySendError::Full(_)) => {
                self.overflow.fetch_add(1, Ordering::Relaxed);
                false
            }
            Err(TrySendError::Disconnected(_)) => false,
        }
    }
}

impl<T> Clone for Handoff<T> {
    fn clone(&self) -> Self {
        Self { tx: self.tx.clone(), overflow: self.overflow.clone() }
    }
}

/// The control plane's events waiting for the orchestrator's loop: far more than any run's
/// reports (every agent of every host dying at once), far less memory than a flood could take.
pub(crate) const EVENT_QUEUE: usize = 1 << 16;
/// Orders waiting for a host daemon (only the orchestrator's session may put them).
pub(crate) const ORDER_QUEUE: usize = 1024;
/// Sensor batches waiting for a host's bridge: lockstep sends the next only after the answers.
pub(crate) const SENSOR_QUEUE: usize = 64;

/// One remote host of a run, as the summary reports it.
#[derive(Debug, Clone, serde::Serialize)]
pub struct HostSummary {
    pub name: String,
    pub buoys: usize,
    /// `completed`, `lost`, `refused: ...`.
    pub state: String,
}

pub(crate) fn zerr(what: &str, e: impl std::fmt::Display) -> anyhow::Error {
    anyhow::anyhow!("zenoh {what}: {e}")
}

pub(crate) fn put(session: &zenoh::Session, key: &str, bytes: Vec<u8>) -> anyhow::Result<()> {
    session.put(key, bytes).congestion_control(CongestionControl::Block).express(true).wait().map_err(|e| zerr(&format!("put on {key}"), e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_full_handoff_drops_and_counts_rather_than_growing_or_blocking() {
        let overflow = Arc::new(AtomicU64::new(0));
        let (tx, rx) = Handoff::new(3, overflow.clone());
        let given: Vec<bool> = (0..5).map(|i| tx.give(i)).collect();
        assert_eq!(given, [true, true, true, false, false]);
        assert_eq!(overflow.load(Ordering::Relaxed), 2);
        assert_eq!(rx.try_iter().collect::<Vec<_>>(), [0, 1, 2], "the first three kept, in order");
        // Room again once the queue is read.
        assert!(tx.clone().give(5));
        assert_eq!(rx.recv().unwrap(), 5);
        // Nobody listening: dropped, but not a flood.
        drop(rx);
        assert!(!tx.give(6));
        assert_eq!(overflow.load(Ordering::Relaxed), 2);
    }

    #[test]
    fn the_summary_counts_overflow_beside_the_other_drops() {
        let dropped = Dropped::default();
        dropped.malformed.fetch_add(1, Ordering::Relaxed);
        let (tx, _rx) = Handoff::new(1, dropped.overflow.clone());
        tx.give(());
        tx.give(());
        let c = dropped.counts();
        assert_eq!((c.malformed, c.not_its_own, c.overflow), (1, 0, 1));
    }
}
