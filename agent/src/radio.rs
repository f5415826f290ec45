//! A radio node: a zenoh session, what it hears queued in an inbox, and what it sends counted.
//!
//! Deployed, the session is a peer on the mesh interface; emulated, a client of the radio
//! emulator in its own namespace. The key expressions are the same either way. The buoy binary
//! and the orchestrator's ground station both use it.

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
    Missing { missing: u64, waited_s: f64 },
}

#[derive(Default)]
struct Inbox {
    messages: Vec<(String, Vec<u8>)>,
    received: u64,
    /// Messages heard on a key this node itself sends on: another radio in its name.
    impostors: u64,
}

pub struct Radio {
    session: zenoh::Session,
    _subscriber: zenoh::pubsub::Subscriber<()>,
    inbox: Arc<(Mutex<Inbox>, Condvar)>,
    /// What was sent since the last [`Radio::take_sent`], by `wire::digest`.
    sent: Vec<u64>,
}

impl Radio {
    /// Opens the session from its JSON5 configuration file and listens on `listen` (a key
    /// expression such as `swarm/**`). `own_key` is the key the node sends on: nothing heard on it
    /// is a delivery (no radio hands a node back its own message), so it is counted as an
    /// impostor's and never as a message received.
    pub fn open(config_path: &Path, listen: &str, own_key: &str) -> Result<Self, RadioError> {
        let text = std::fs::read_to_string(config_path)
            .map_err(|e| RadioError::Config { path: config_path.display().to_string(), detail: e.to_string() })?;
        Self::open_with(&text, &config_path.display().to_string(), listen, own_key)
    }

    pub fn open_with(config_json5: &str, name: &str, listen: &str, own_key: &str) -> Result<Self, RadioError> {
        let own_key = own_key.to_owned();
        let config = zenoh::Config::from_json5(config_json5)
            .map_err(|e| RadioError::Config { path: name.to_owned(), detail: e.to_string() })?;
        let session = zenoh::open(config).wait().map_err(|e| RadioError::Zenoh(e.to_string()))?;
        let inbox: Arc<(Mutex<Inbox>, Condvar)> = Arc::default();
        let sink = inbox.clone();
        let subscriber = session
            .declare_subscriber(listen)
            // Only what arrives over the air: never the node's own puts.
            .allowed_origin(Locality::Remote)
            .callback(move |sample| {
                let (lock, cond) = &*sink;
                let mut inbox = lock.lock().expect("inbox lock");
                let key = sample.key_expr().as_str();
                if key == own_key {
                    inbox.impostors += 1;
                    return;
                }
                inbox.messages.push((key.to_owned(), sample.payload().to_bytes().into_owned()));
                inbox.received += 1;
                cond.notify_all();
            })
            .wait()
            .map_err(|e| RadioError::Zenoh(e.to_string()))?;
        Ok(Self { session, _subscriber: subscriber, inbox, sent: Vec::new() })
    }

    /// Sends `payload` on `key`. Blocks rather than drop when the link is congested: the
    /// emulator decides what gets lost, not the local queue.
    pub fn send(&mut self, key: &str, payload: Vec<u8>) -> Result<(), RadioError> {
        let digest = swarm_core::wire::digest(key, &payload);
        self.session
            .put(key, payload)
            .congestion_control(CongestionControl::Block)
            .express(true)
            .allowed_destination(Locality::Remote)
            .wait()
            .map_err(|e| RadioError::Zenoh(e.to_string()))?;
        self.sent.push(digest);
        Ok(())
    }

    /// What was sent since the last call, by `wire::digest`, in order: what a node declares on
    /// its hardware link in emulation, so that the radio emulator relays nothing else in its name.
    pub fn take_sent(&mut self) -> Vec<u64> {
        std::mem::take(&mut self.sent)
    }

    /// Messages heard on the node's own key since the last call.
    pub fn take_impostors(&self) -> u64 {
        std::mem::take(&mut self.inbox.0.lock().expect("inbox lock").impostors)
    }

    /// Takes everything heard so far. With `until`, first waits (up to `timeout`) until the
    /// node has heard that many messages in all: the lockstep barrier.
    pub fn take(&self, until: Option<u64>, timeout: Duration) -> Result<Vec<(String, Vec<u8>)>, RadioError> {
        let (lock, cond) = &*self.inbox;
        let mut inbox = lock.lock().expect("inbox lock");
        if let Some(target) = until {
            let start = Instant::now();
            while inbox.received < target {
                let left = timeout.saturating_sub(start.elapsed());
                if left.is_zero() {
                    return Err(RadioError::Missing { missing: target - inbox.received, waited_s: timeout.as_secs_f64() });
                }
                inbox = cond.wait_timeout(inbox, left).expect("inbox lock").0;
            }
        }
        Ok(std::mem::take(&mut inbox.messages))
    }
}
