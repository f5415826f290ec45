//! The orchestrator's side of a run over several hosts: its router for the host daemons, their
//! events, and a bridge for each host between the world's iceoryx2 and the router.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::time::{Duration, Instant};
use tracing::warn;

use swarm_core::wire::{self, Assignment, HostAnswers, HostOrder, HostReport};
use swarm_link::{EventId, Ipc, IpcSettings, LinkError, host_keys, names};
use zenoh::Wait;
use zenoh::qos::CongestionControl;
use zenoh::sample::SampleKind;

use crate::hosts::srun::Launched;
use crate::hosts::{Dropped, EVENT_QUEUE, Event, Handoff, put, zerr};
use crate::plan::hosts::RemoteHost;

/// The orchestrator's side: its router for the hosts, their events, and the bridges.
pub struct Hosts {
    session: zenoh::Session,
    run: String,
    events: Receiver<Event>,
    _reports: zenoh::pubsub::Subscriber<()>,
    _liveliness: zenoh::pubsub::Subscriber<()>,
    _token: zenoh::liveliness::LivelinessToken,
    answers: Vec<zenoh::pubsub::Subscriber<()>>,
    bridges: Vec<std::thread::JoinHandle<()>>,
    stop: Arc<AtomicBool>,
    pub dropped: Arc<Dropped>,
    /// The hosts' daemons, when the orchestrator started them (`[hosts] launch = "srun"`).
    launched: Option<Launched>,
}

impl Hosts {
    /// Opens the router on `endpoint` for run `run`, for `hosts` logging in as their log-ins in
    /// `credentials` say.
    pub fn listen(endpoint: &str, run: &str, credentials: &Path, hosts: &[String]) -> anyhow::Result<Self> {
        let json = swarm_link::host_config::orchestrator(endpoint, &credentials.display().to_string(), hosts);
        let config = zenoh::Config::from_json5(&json).map_err(|e| zerr("configuration", e))?;
        let session = zenoh::open(config).wait().map_err(|e| zerr(&format!("router on {endpoint} for the hosts"), e))?;
        let dropped = Arc::new(Dropped::default());
        let (tx, events) = Handoff::new(EVENT_QUEUE, dropped.overflow.clone());
        let (sink, counted) = (tx.clone(), dropped.clone());
        let run_id = run.to_owned();
        let reports = session
            .declare_subscriber(host_keys::ALL_REPORTS)
            .callback(move |sample| {
                let Some(host) = host_keys::host_of(sample.key_expr().as_str()).map(str::to_owned) else { return };
                let event = match wire::decode::<HostReport>(&sample.payload().to_bytes()) {
                    Ok(HostReport::Offer { name, cpus, max_buoys }) if name == host => Event::Offer { host, cpus, max_buoys },
                    Ok(HostReport::Started { run }) if run == run_id => Event::Started { host },
                    Ok(HostReport::Refused { run, reason }) if run == run_id => Event::Refused { host, reason },
                    Ok(HostReport::Died { run, id, reason }) if run == run_id => Event::Died { host, id, reason },
                    Ok(HostReport::Stopped { run }) if run == run_id => Event::Stopped { host },
                    // Another run's, or an offer in another host's name.
                    Ok(_) => {
                        counted.not_its_own.fetch_add(1, Ordering::Relaxed);
                        return;
                    }
                    Err(e) => {
                        counted.malformed.fetch_add(1, Ordering::Relaxed);
                        warn!(host, "dropped a report: {e}");
                        return;
                    }
                };
                sink.give(event);
            })
            .wait()
            .map_err(|e| zerr("subscriber", e))?;
        let sink = tx;
        let liveliness = session
            .liveliness()
            .declare_subscriber(host_keys::ALL_ALIVE)
            .callback(move |sample| {
                if sample.kind() == SampleKind::Delete
                    && let Some(host) = host_keys::host_of(sample.key_expr().as_str())
                {
                    sink.give(Event::Lost { host: host.to_owned() });
                }
            })
            .wait()
            .map_err(|e| zerr("liveliness subscriber", e))?;
        let token = session.liveliness().declare_token(host_keys::run_alive(run)).wait().map_err(|e| zerr("liveliness token", e))?;
        Ok(Self {
            session,
            run: run.to_owned(),
            events,
            _reports: reports,
            _liveliness: liveliness,
            _token: token,
            answers: Vec::new(),
            bridges: Vec::new(),
            stop: Arc::new(AtomicBool::new(false)),
            dropped,
            launched: None,
        })
    }

    /// The hosts' daemons this run started, stopped with it.
    pub fn keep(&mut self, launched: Launched) {
        self.launched = Some(launched);
    }

    /// Waits until every host of `names` has offered itself, for up to `timeout`; the error names
    /// those that did not. Returns how many agents each said it can run.
    pub fn wait_for_offers(&mut self, names: &[String], timeout: Duration) -> anyhow::Result<BTreeMap<String, u64>> {
        let mut missing: BTreeSet<&String> = names.iter().collect();
        let mut room = BTreeMap::new();
        let deadline = Instant::now() + timeout;
        while !missing.is_empty() {
            // A daemon started here that has gone will not join: said at once, with its log.
            if let Some(why) = self.launched.as_mut().and_then(Launched::ended) {
                anyhow::bail!("{why}");
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                let list: Vec<&str> = missing.iter().map(|s| s.as_str()).collect();
                anyhow::bail!(
                    "host{} {} did not join within {:.0} s (on {}: orchestrator host --join <this machine's endpoint> --name {})",
                    if list.len() > 1 { "s" } else { "" },
                    list.join(", "),
                    timeout.as_secs_f64(),
                    if list.len() > 1 { "each" } else { "it" },
                    if list.len() > 1 { "NAME" } else { list[0] }
                );
            }
            match self.events.recv_timeout(left.min(Duration::from_millis(200))) {
                Ok(Event::Offer { host, cpus, max_buoys }) => {
                    if missing.remove(&host) {
                        eprintln!("host {host} joined ({cpus} cores, room for {max_buoys} agents)");
                        room.insert(host, max_buoys);
                    } else if !names.contains(&host) {
                        eprintln!("warning: host {host} offered itself; the scenario's [hosts] remote does not name it");
                    }
                }
                // Joined, then gone before the run began: wait for it again.
                Ok(Event::Lost { host }) => {
                    if let Some(name) = names.iter().find(|n| **n == host)
                        && missing.insert(name)
                    {
                        eprintln!("warning: host {host} left before the run began; waiting for it again");
                    }
                }
                Ok(_) | Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => anyhow::bail!("the hosts' control plane closed"),
            }
        }
        Ok(room)
    }

    /// Sends `host` its assignment and starts its bridge on the world's iceoryx2 (`ipc`).
    pub fn start(&mut self, ipc: &IpcSettings, host: &RemoteHost, assignment: &Assignment) -> anyhow::Result<()> {
        // A tick's answers come as one batch, and the late ones each alone after it.
        let (to_world, from_host) = Handoff::<Vec<u8>>::new(2 * host.nodes.len() + 64, self.dropped.overflow.clone());
        let subscriber = self
            .session
            .declare_subscriber(host_keys::answers(&host.name))
            .callback(move |sample| {
                to_world.give(sample.payload().to_bytes().into_owned());
            })
            .wait()
            .map_err(|e| zerr("subscriber", e))?;
        self.answers.push(subscriber);
        {
            let (ipc, host, session, stop) = (ipc.clone(), host.clone(), self.session.clone(), self.stop.clone());
            self.bridges.push(std::thread::Builder::new().name(format!("bridge-{}-down", host.name)).spawn(move || {
                if let Err(e) = world_to_host(&ipc, &host, &session, &stop) {
                    warn!(host = host.name, "bridge to the host stopped: {e:#}");
                }
            })?);
        }
        {
            let (ipc, host, stop, dropped) = (ipc.clone(), host.clone(), self.stop.clone(), self.dropped.clone());
            self.bridges.push(std::thread::Builder::new().name(format!("bridge-{}-up", host.name)).spawn(move || {
                if let Err(e) = host_to_world(&ipc, &host, from_host, &stop, &dropped) {
                    warn!(host = host.name, "bridge from the host stopped: {e:#}");
                }
            })?);
        }
        put(&self.session, &host_keys::orders(&host.name), wire::encode(&HostOrder::Assign(assignment.clone())))
    }

    /// What has happened since the last call.
    pub fn poll(&self) -> Vec<Event> {
        self.events.try_iter().collect()
    }

    pub fn order(&self, host: &str, order: &HostOrder) -> anyhow::Result<()> {
        put(&self.session, &host_keys::orders(host), wire::encode(order))
    }

    /// The end of the run: every host told to stop, and up to `patience` for each to say it has.
    /// Returns those that did not, each with why: `lost` (its session went) or silent.
    pub fn stop(mut self, hosts: &[String], patience: Duration) -> Vec<(String, &'static str)> {
        let mut waiting: BTreeSet<String> = BTreeSet::new();
        let mut ended = Vec::new();
        for h in hosts {
            if self.order(h, &HostOrder::Stop { run: self.run.clone() }).is_ok() {
                waiting.insert(h.clone());
            }
        }
        let deadline = Instant::now() + patience;
        while !waiting.is_empty() {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                break;
            }
            match self.events.recv_timeout(left) {
                Ok(Event::Stopped { host }) => {
                    waiting.remove(&host);
                }
                Ok(Event::Lost { host }) if waiting.remove(&host) => ended.push((host, "lost")),
                Ok(_) => {}
                Err(_) => break,
            }
        }
        ended.extend(waiting.into_iter().map(|h| (h, "did not confirm the end of the run")));
        self.stop.store(true, Ordering::Relaxed);
        for b in std::mem::take(&mut self.bridges) {
            let _ = b.join();
        }
        if let Some(launched) = self.launched.take() {
            launched.finish(patience);
        }
        ended
    }
}

/// The orchestrator's half of a bridge, outwards: the world's `HostSensors` for `host`, as they
/// are, onto the host's key: one zenoh message a tick.
fn world_to_host(settings: &IpcSettings, host: &RemoteHost, session: &zenoh::Session, stop: &AtomicBool) -> anyhow::Result<()> {
    let ipc = Ipc::new(settings, &format!("bridge-{}-down", host.name))?;
    let frames = ipc.subscriber(&names::host_sensors(&host.name))?;
    let wake = ipc.listener(&names::host_wake(&host.name))?;
    let key = host_keys::sensors(&host.name);
    let publisher = session.declare_publisher(key.clone()).congestion_control(CongestionControl::Block).express(true).wait().map_err(|e| zerr("publisher", e))?;
    while !stop.load(Ordering::Relaxed) {
        match wake.wait(&ipc, Duration::from_millis(200)) {
            Ok(_) => {}
            Err(LinkError::Terminated) => return Ok(()),
            Err(e) => return Err(e.into()),
        }
        while let Some(bytes) = frames.try_recv_bytes()? {
            publisher.put(bytes).wait().map_err(|e| zerr(&format!("put on {key}"), e))?;
        }
    }
    Ok(())
}

/// The orchestrator's half of a bridge, inwards: the host's batched answers, each as its buoy's
/// own `ActuatorFrame` on the world's iceoryx2, waking the world with the buoy's index. An answer
/// for a buoy the host does not run, or a batch that does not decode, is dropped and counted.
fn host_to_world(settings: &IpcSettings, host: &RemoteHost, from_host: Receiver<Vec<u8>>, stop: &AtomicBool, dropped: &Dropped) -> anyhow::Result<()> {
    let ipc = Ipc::new(settings, &format!("bridge-{}-up", host.name))?;
    let mut actuators = BTreeMap::new();
    for (i, node) in &host.nodes {
        actuators.insert(*i, ipc.publisher(&names::actuators(node))?);
    }
    let world = ipc.notifier(names::WORLD_WAKE)?;
    loop {
        if stop.load(Ordering::Relaxed) || ipc.terminated() {
            return Ok(());
        }
        let bytes = match from_host.recv_timeout(Duration::from_millis(200)) {
            Ok(bytes) => bytes,
            Err(RecvTimeoutError::Timeout) => continue,
            Err(RecvTimeoutError::Disconnected) => return Ok(()),
        };
        match wire::decode::<HostAnswers>(&bytes) {
            Ok(answers) => {
                for (i, frame) in answers.frames {
                    match actuators.get(&i) {
                        Some(tx) => {
                            tx.send(&frame)?;
                            world.notify_id(EventId::new(i as usize))?;
                        }
                        None => {
                            dropped.not_its_own.fetch_add(1, Ordering::Relaxed);
                            warn!(host = host.name, node = i, "dropped an answer for a buoy the host does not run");
                        }
                    }
                }
            }
            Err(e) => {
                dropped.malformed.fetch_add(1, Ordering::Relaxed);
                warn!(host = host.name, "dropped a batch of answers: {e}");
            }
        }
    }
}

// ---- The host daemon ----
