//! A radio node: a zenoh session, what it hears queued in an inbox, and what it sends counted.
//!
//! Deployed, the session is a peer on the mesh interface; emulated, a client of the radio
//! emulator in its own namespace. The key expressions are the same either way: one key per kind
//! of message (`swarm/beacon`, `swarm/mission`), the sender named inside the authenticated
//! payload, so that a receiver's subscriptions and the emulator's routes grow with the fleet, not
//! with its square. The buoy binary and the orchestrator's ground station both use it.

use std::path::Path;
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

use zenoh::Wait;
use zenoh::qos::CongestionControl;
use zenoh::sample::Locality;

#[derive(Debug, thiserror::Error)]
pub enum RadioError {
    #[error("zenoh configuration {path}: {detail}")]
    Config { path: String, detail: String },
    #[error("zenoh: {0}")]
    Zenoh(String),
    #[error("waited {waited_s:.0} s for {missing} radio message(s) the emulator says were delivered")]
    Missing { missing: usize, waited_s: f64 },
}

#[derive(Default)]
struct Inbox {
    /// Digest, key and payload of everything heard since the last take, in arrival order.
    messages: Vec<(u64, String, Vec<u8>)>,
    /// How many messages the taker is waiting for: it is woken only once that many are in.
    wanted: usize,
}

/// What one [`Radio::take`] returns.
#[derive(Debug, Default, PartialEq)]
pub struct Heard {
    /// `(key, payload)`, in delivery order (lockstep) or arrival order.
    pub messages: Vec<(String, Vec<u8>)>,
    /// Lockstep only: messages heard that the radio never delivered (another session in this
    /// node's name). They are dropped unread, and cannot displace a delivery.
    pub undelivered: u64,
}

pub struct Radio {
    session: zenoh::Session,
    _subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
    inbox: Arc<(Mutex<Inbox>, Condvar)>,
    /// What was sent since the last [`Radio::take_sent`], by `wire::digest`.
    sent: Vec<u64>,
}

impl Radio {
    /// Opens the session from its JSON5 configuration file and listens on each key of `listen`.
    pub fn open(config_path: &Path, listen: &[&str]) -> Result<Self, RadioError> {
        let text = std::fs::read_to_string(config_path).map_err(|e| RadioError::Config { path: config_path.display().to_string(), detail: e.to_string() })?;
        Self::open_with(&text, &config_path.display().to_string(), listen)
    }

    pub fn open_with(config_json5: &str, name: &str, listen: &[&str]) -> Result<Self, RadioError> {
        // zenoh's threads start here: the tick protocol's signals must find the caller instead.
        swarm_link::process::with_signals_for_this_thread(|| Self::start(config_json5, name, listen))
    }

    fn start(config_json5: &str, name: &str, listen: &[&str]) -> Result<Self, RadioError> {
        let config = zenoh::Config::from_json5(config_json5).map_err(|e| RadioError::Config { path: name.to_owned(), detail: e.to_string() })?;
        let session = zenoh::open(config).wait().map_err(|e| RadioError::Zenoh(e.to_string()))?;
        let inbox: Arc<(Mutex<Inbox>, Condvar)> = Arc::default();
        let mut subscribers = Vec::with_capacity(listen.len());
        for key in listen {
            let sink = inbox.clone();
            let subscriber = session
                .declare_subscriber(*key)
                // Only what arrives over the air: never the node's own puts.
                .allowed_origin(Locality::Remote)
                .callback(move |sample| {
                    let key = sample.key_expr().as_str().to_owned();
                    let payload = sample.payload().to_bytes().into_owned();
                    let digest = swarm_core::wire::digest(&key, &payload);
                    let (lock, cond) = &*sink;
                    let mut inbox = lock.lock().expect("inbox lock");
                    inbox.messages.push((digest, key, payload));
                    // Only a taker that is waiting (it set `wanted`) is woken: a notify costs
                    // a system call even when nobody waits. And only once the lock is released:
                    // woken under it, the taker would block again at once on the lock.
                    let wake = inbox.wanted > 0 && inbox.messages.len() >= inbox.wanted;
                    drop(inbox);
                    if wake {
                        cond.notify_all();
                    }
                })
                .wait()
                .map_err(|e| RadioError::Zenoh(e.to_string()))?;
            subscribers.push(subscriber);
        }
        Ok(Self { session, _subscribers: subscribers, inbox, sent: Vec::new() })
    }

    /// Sends `payload` on `key`. Blocks rather than drop when the link is congested: the
    /// emulator decides what gets lost, not the local queue.
    pub fn send(&mut self, key: &str, payload: Vec<u8>) -> Result<(), RadioError> {
        let digest = swarm_core::wire::digest(key, &payload);
        self.session.put(key, payload).congestion_control(CongestionControl::Block).express(true).allowed_destination(Locality::Remote).wait().map_err(|e| RadioError::Zenoh(e.to_string()))?;
        self.sent.push(digest);
        Ok(())
    }

    /// What was sent since the last call, by `wire::digest`, in order: what a node declares on
    /// its hardware link in emulation, so that the radio emulator relays nothing else in its name.
    pub fn take_sent(&mut self) -> Vec<u64> {
        std::mem::take(&mut self.sent)
    }

    /// Takes what was heard. With `delivered` (lockstep: the digests the emulator says it
    /// delivered for this cycle), first waits up to `timeout` until every one of them is in, then
    /// takes exactly those, in that order, and counts the rest as undelivered. Without, takes
    /// everything heard so far (on the water).
    pub fn take(&self, delivered: Option<&[u64]>, timeout: Duration) -> Result<Heard, RadioError> {
        let (lock, cond) = &*self.inbox;
        let mut inbox = lock.lock().expect("inbox lock");
        let Some(delivered) = delivered else {
            let messages = std::mem::take(&mut inbox.messages).into_iter().map(|(_, k, p)| (k, p)).collect();
            return Ok(Heard { messages, undelivered: 0 });
        };
        let start = Instant::now();
        loop {
            let missing = missing(&inbox.messages, delivered);
            if missing == 0 {
                break;
            }
            let left = timeout.saturating_sub(start.elapsed());
            if left.is_zero() {
                inbox.wanted = 0;
                return Err(RadioError::Missing { missing, waited_s: timeout.as_secs_f64() });
            }
            // Woken only once at least as many more have come as are missing.
            inbox.wanted = inbox.messages.len() + missing;
            inbox = cond.wait_timeout(inbox, left).expect("inbox lock").0;
        }
        inbox.wanted = 0;
        let mut heard = std::mem::take(&mut inbox.messages);
        drop(inbox);
        let mut messages = Vec::with_capacity(delivered.len());
        for d in delivered {
            let at = heard.iter().position(|(h, _, _)| h == d).expect("every delivery is in");
            let (_, key, payload) = heard.swap_remove(at);
            messages.push((key, payload));
        }
        Ok(Heard { messages, undelivered: heard.len() as u64 })
    }
}

impl Radio {
    /// [`Radio::take`], waiting up to `timeout` in all, in turns of 100 ms between which
    /// `stopped` is asked: None once it says the process or the run is ending, so that a wait
    /// for a delivery stuck behind a paused or dead peer never holds up a stop.
    pub fn take_unless(&self, delivered: Option<&[u64]>, timeout: Duration, stopped: impl Fn() -> bool) -> Result<Option<Heard>, RadioError> {
        let start = Instant::now();
        loop {
            match self.take(delivered, Duration::from_millis(100)) {
                Err(RadioError::Missing { .. }) if stopped() => return Ok(None),
                Err(RadioError::Missing { missing, .. }) if start.elapsed() >= timeout => {
                    return Err(RadioError::Missing { missing, waited_s: start.elapsed().as_secs_f64() });
                }
                Err(RadioError::Missing { .. }) => {}
                other => return other.map(Some),
            }
        }
    }
}

/// How many of `delivered` (digests, with repeats) are not among `heard`.
fn missing(heard: &[(u64, String, Vec<u8>)], delivered: &[u64]) -> usize {
    let mut have: Vec<u64> = heard.iter().map(|(d, _, _)| *d).collect();
    have.sort_unstable();
    let mut want = delivered.to_vec();
    want.sort_unstable();
    let (mut i, mut found) = (0, 0);
    for w in &want {
        while i < have.len() && have[i] < *w {
            i += 1;
        }
        if i < have.len() && have[i] == *w {
            found += 1;
            i += 1;
        }
    }
    want.len() - found
}

#[cfg(test)]
mod tests {
    use super::*;

    fn msg(d: u64) -> (u64, String, Vec<u8>) {
        (d, "swarm/beacon".into(), vec![d as u8])
    }

    #[test]
    fn a_delivery_is_missing_until_its_digest_is_heard_as_often_as_delivered() {
        assert_eq!(missing(&[], &[]), 0);
        assert_eq!(missing(&[msg(1), msg(2)], &[2, 1]), 0);
        assert_eq!(missing(&[msg(1), msg(9)], &[1, 2]), 1, "another message does not stand in for a delivery");
        assert_eq!(missing(&[msg(1)], &[1, 1]), 1, "one copy heard, two delivered");
        assert_eq!(missing(&[msg(1), msg(1), msg(3)], &[1, 1]), 0);
    }
}
