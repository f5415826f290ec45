//! Beyond one host: one lockstep run over several machines, over zenoh.
//!
//! - The orchestrator's side ([`Hosts`]): a zenoh router on `[hosts] listen` for the host daemons
//!   (the control plane: offers, assignments, deaths, orders), and for each remote host a bridge
//!   of two threads between the world's iceoryx2 and that router: the world's one `HostSensors`
//!   a tick out, the host's batched `HostAnswers` back as each buoy's own `ActuatorFrame`.
//! - The host daemon ([`serve`], `orchestrator host --join ENDPOINT`): it offers its machine,
//!   takes an assignment, starts and supervises its agents on its own iceoryx2 (its own root
//!   directory and run id), and bridges them to the orchestrator's router the same way round.
//!
//! The agents do not change: a remote agent's hardware link is its host's iceoryx2, and its radio
//! a TCP session to the radio emulator's router under the same access control as a local one's.
//! `docs/tick-protocol.md` ("Beyond one host") has the protocol.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError, sync_channel};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::Context;
use swarm_core::wire::{self, ActuatorFrame, AgentAssignment, Assignment, HostAnswers, HostOrder, HostReport, HostSensors, READY_TICK};
use swarm_link::{EventId, Ipc, IpcSettings, LinkError, host_keys, names};
use tracing::{info, warn};
use zenoh::Wait;
use zenoh::qos::CongestionControl;
use zenoh::sample::SampleKind;

/// What the control plane tells the orchestrator's supervising loop.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    Offer { host: String, cpus: u32, max_buoys: u64 },
    Started { host: String },
    Refused { host: String, reason: String },
    /// One of a host's agents exited (`id`: its node index).
    Died { host: String, id: u32, reason: String },
    Stopped { host: String },
    /// The host's session went (its daemon killed, its machine or network gone).
    Lost { host: String },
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
        DroppedCounts {
            malformed: self.malformed.load(Ordering::Relaxed),
            not_its_own: self.not_its_own.load(Ordering::Relaxed),
            overflow: self.overflow.load(Ordering::Relaxed),
        }
    }
}

/// A zenoh callback's hand-off to the thread that acts on what it heard: bounded, so that a
/// session that puts as fast as it can (a stolen log-in, or a host gone wrong) costs at most
/// `capacity` messages of memory. What does not fit is dropped and counted, never waited for:
/// blocking would stall zenoh's own runtime.
struct Handoff<T> {
    tx: SyncSender<T>,
    overflow: Arc<AtomicU64>,
}

impl<T> Handoff<T> {
    fn new(capacity: usize, overflow: Arc<AtomicU64>) -> (Self, Receiver<T>) {
        let (tx, rx) = sync_channel(capacity);
        (Self { tx, overflow }, rx)
    }

    /// False if it was dropped (full; or nobody listens any more, which is not counted).
    fn give(&self, item: T) -> bool {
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
const EVENT_QUEUE: usize = 1 << 16;
/// Orders waiting for a host daemon (only the orchestrator's session may put them).
const ORDER_QUEUE: usize = 1024;
/// Sensor batches waiting for a host's bridge: lockstep sends the next only after the answers.
const SENSOR_QUEUE: usize = 64;

/// One remote host of a run, as the summary reports it.
#[derive(Debug, Clone, serde::Serialize)]
pub struct HostSummary {
    pub name: String,
    pub buoys: usize,
    /// `completed`, `lost`, `refused: ...`.
    pub state: String,
}

/// A remote host in a run: its name and its buoys, by node index and name.
#[derive(Debug, Clone)]
pub struct RemoteHost {
    pub name: String,
    pub nodes: Vec<(u32, String)>,
}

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
}

fn zerr(what: &str, e: impl std::fmt::Display) -> anyhow::Error {
    anyhow::anyhow!("zenoh {what}: {e}")
}

fn put(session: &zenoh::Session, key: &str, bytes: Vec<u8>) -> anyhow::Result<()> {
    session.put(key, bytes).congestion_control(CongestionControl::Block).express(true).wait().map_err(|e| zerr(&format!("put on {key}"), e))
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
        })
    }

    /// Waits until every host of `names` has offered itself, for up to `timeout`; the error names
    /// those that did not. Returns how many agents each said it can run.
    pub fn wait_for_offers(&self, names: &[String], timeout: Duration) -> anyhow::Result<BTreeMap<String, u64>> {
        let mut missing: BTreeSet<&String> = names.iter().collect();
        let mut room = BTreeMap::new();
        let deadline = Instant::now() + timeout;
        while !missing.is_empty() {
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
    let publisher =
        session.declare_publisher(key.clone()).congestion_control(CongestionControl::Block).express(true).wait().map_err(|e| zerr("publisher", e))?;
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

/// `orchestrator host`'s options.
#[derive(Debug, Clone)]
pub struct HostOptions {
    /// The orchestrator's endpoint, `tcp/ADDR:PORT` (its `[hosts] listen`, as this host reaches it).
    pub join: String,
    pub name: String,
    /// Where each run's configuration and logs go (`DIR/<run id>/`).
    pub out: PathBuf,
    /// Serve one run, then exit.
    pub once: bool,
    /// The key it logs in with (the run's, printed when the run waits for its hosts, or the
    /// scenario's `[hosts] key_file`).
    pub key: String,
    /// The most agents it offers to run (a machine shared with other work), below what it can.
    pub max_buoys: Option<u64>,
    /// While it is not yet in the orchestrator's router, it says so this often.
    pub remind: Duration,
}

impl HostOptions {
    /// What it offers: what the machine can run, or less if told.
    fn room(&self) -> u64 {
        let can = crate::launch::Capacity::of_this_host().buoys();
        self.max_buoys.map_or(can, |m| m.min(can))
    }
}

/// Set by SIGTERM or SIGINT while no iceoryx2 node of a run catches them.
static TERMINATED: AtomicBool = AtomicBool::new(false);

extern "C" fn on_termination(_: nix::libc::c_int) {
    TERMINATED.store(true, Ordering::Relaxed);
}

fn catch_termination() -> anyhow::Result<()> {
    use nix::sys::signal::{SaFlags, SigAction, SigHandler, SigSet, Signal, sigaction};
    let action = SigAction::new(SigHandler::Handler(on_termination), SaFlags::empty(), SigSet::empty());
    for signal in [Signal::SIGTERM, Signal::SIGINT] {
        // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
        unsafe { sigaction(signal, &action) }.with_context(|| format!("installing a {signal} handler"))?;
    }
    Ok(())
}

/// A host's machine name, for `--name`'s default.
pub fn machine_name() -> String {
    let raw = std::fs::read_to_string("/proc/sys/kernel/hostname").unwrap_or_default();
    let name: String = raw.trim().split('.').next().unwrap_or("").chars().filter(|c| c.is_ascii_alphanumeric() || *c == '-' || *c == '_').take(64).collect();
    if name.is_empty() { "host".into() } else { name }
}

/// Offers this host to runs at `opts.join` and serves each one it is given, until SIGTERM or
/// SIGINT (or, with `once`, after one run).
pub fn serve(opts: &HostOptions) -> anyhow::Result<()> {
    anyhow::ensure!(host_keys::valid_name(&opts.name), "--name {:?}: letters, digits, '-' and '_', at most 64", opts.name);
    let (addr, _) = swarm_scenario::tcp_endpoint(&opts.join).with_context(|| format!("--join {:?} is not tcp/ADDR:PORT", opts.join))?;
    anyhow::ensure!(swarm_scenario::valid_host_key(&opts.key), "the key must be 16 to 256 printable characters without spaces");
    // What an earlier daemon on this machine, killed outright, left behind.
    crate::run::remove_stale_runtime_dirs();
    catch_termination()?;
    let config = zenoh::Config::from_json5(&swarm_link::host_config::host(&opts.join, &opts.name, &opts.key)).map_err(|e| zerr("configuration", e))?;
    eprintln!("host {}: joining {} (waiting for the orchestrator's router; a wrong key waits for ever)", opts.name, opts.join);
    // zenoh retries a refused log-in as it retries a router that is not there yet, silently,
    // and does not return until it is in: say so while it waits, and stop on SIGTERM or SIGINT
    // meanwhile (there is nothing of a run to clean up yet).
    let joined = Arc::new(AtomicBool::new(false));
    {
        let (joined, name, join, every) = (joined.clone(), opts.name.clone(), opts.join.clone(), opts.remind);
        std::thread::Builder::new().name("joining".into()).spawn(move || {
            let start = Instant::now();
            let mut next = every;
            while !joined.load(Ordering::Relaxed) {
                if TERMINATED.load(Ordering::Relaxed) {
                    eprintln!("host {name}: stopped before it got in");
                    std::process::exit(0);
                }
                if start.elapsed() >= next {
                    eprintln!(
                        "host {name}: still not in after {:.0} s: is a run listening on {join}, does it name this host, and is the key the one its joining command gives?",
                        next.as_secs_f64()
                    );
                    next += every;
                }
                std::thread::sleep(Duration::from_millis(100));
            }
        })?;
    }
    let session = zenoh::open(config).wait().map_err(|e| zerr(&format!("session to {}", opts.join), e));
    joined.store(true, Ordering::Relaxed);
    let session = session?;
    let _token = session.liveliness().declare_token(host_keys::alive(&opts.name)).wait().map_err(|e| zerr("liveliness token", e))?;
    let (order_tx, orders) = Handoff::<HostOrder>::new(ORDER_QUEUE, Arc::default());
    let name = opts.name.clone();
    let _orders = session
        .declare_subscriber(host_keys::orders(&opts.name))
        .callback(move |sample| match wire::decode::<HostOrder>(&sample.payload().to_bytes()) {
            Ok(order) => {
                if !order_tx.give(order) {
                    warn!(host = name, "dropped an order: {ORDER_QUEUE} are waiting already");
                }
            }
            Err(e) => warn!(host = name, "dropped an order: {e}"),
        })
        .wait()
        .map_err(|e| zerr("subscriber", e))?;
    let cpus = std::thread::available_parallelism().map(|n| n.get() as u32).unwrap_or(1);
    let mut offered = false;
    loop {
        // Offer, once a second, until assigned.
        let assignment = loop {
            if TERMINATED.load(Ordering::Relaxed) {
                return Ok(());
            }
            let offer = HostReport::Offer { name: opts.name.clone(), cpus, max_buoys: opts.room() };
            put(&session, &host_keys::reports(&opts.name), wire::encode(&offer))?;
            if !offered {
                eprintln!("host {}: offered to the orchestrator at {}", opts.name, opts.join);
                offered = true;
            }
            match orders.recv_timeout(Duration::from_secs(1)) {
                Ok(HostOrder::Assign(a)) => break a,
                // A stale order of a run that is over.
                Ok(_) | Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => anyhow::bail!("the control plane closed"),
            }
        };
        let run = assignment.run.clone();
        eprintln!("host {}: run {run}: {} agents", opts.name, assignment.agents.len());
        let report = |r: HostReport| put(&session, &host_keys::reports(&opts.name), wire::encode(&r));
        match run_assignment(opts, addr, &session, &assignment, &orders, &report) {
            Ok(why) => eprintln!("host {}: run {run} over ({why})", opts.name),
            Err(e) => {
                eprintln!("host {}: run {run} failed: {e:#}", opts.name);
                let _ = report(HostReport::Refused { run: run.clone(), reason: format!("{e:#}") });
            }
        }
        // A run's iceoryx2 node took the signals over while it lasted.
        catch_termination()?;
        offered = false;
        if opts.once || TERMINATED.load(Ordering::Relaxed) {
            return Ok(());
        }
    }
}

/// What a host's bridge expects of the current tick.
#[derive(Debug, Default)]
struct Expected {
    tick: Option<u64>,
    /// Buoys sent this tick's sensors that have not answered.
    waiting: BTreeSet<u32>,
    /// Buoys whose process is gone: nobody waits for them.
    dead: BTreeSet<u32>,
}

/// Runs one assignment to its end; returns why it ended.
fn run_assignment(
    opts: &HostOptions,
    addr: &str,
    session: &zenoh::Session,
    a: &Assignment,
    orders: &Receiver<HostOrder>,
    report: &dyn Fn(HostReport) -> anyhow::Result<()>,
) -> anyhow::Result<String> {
    crate::launch::Capacity::of_this_host().check(a.agents.len())?;
    anyhow::ensure!(a.agents.len() as u64 <= opts.room(), "{} agents are more than this host offers ({})", a.agents.len(), opts.room());
    let runtime = crate::run::RuntimeDir::create()?;
    let dir = opts.out.join(&a.run);
    let config_dir = dir.join("config");
    crate::outdir::private_dir(&config_dir)?;
    let logs = dir.join("logs");
    std::fs::create_dir_all(&logs).with_context(|| format!("cannot create {}", logs.display()))?;
    let ipc_settings = IpcSettings {
        prefix: crate::run::IPC_PREFIX.into(),
        run_id: runtime.name().to_owned(),
        root_dir: runtime.ipc_root.clone(),
        max_nodes: a.max_nodes as usize,
    };
    let radio = format!("tcp/{addr}:{}", a.radio_port);
    let mut configs: BTreeMap<u32, PathBuf> = BTreeMap::new();
    for agent in &a.agents {
        let zenoh = config_dir.join(format!("zenoh-{}.json5", agent.node));
        crate::run::write_private(&zenoh, &swarm_link::zenoh_config::emulated_node(&radio, &agent.node, &agent.password, a.startup_s))?;
        let path = config_dir.join(format!("agent-{}.toml", agent.node));
        crate::run::write_private(&path, &format!("{}{}", agent.config, crate::run::iceoryx2_hardware(&agent.node, &ipc_settings)?))?;
        configs.insert(agent.id, path);
    }
    let ipc = Ipc::new(&ipc_settings, "host")?;
    // The orchestrator of this run: gone, and the run is over here too.
    let gone = Arc::new(AtomicBool::new(false));
    let seen = Arc::new(AtomicBool::new(false));
    let (g, s) = (gone.clone(), seen.clone());
    let _orchestrator = session
        .liveliness()
        .declare_subscriber(host_keys::run_alive(&a.run))
        .history(true)
        .callback(move |sample| match sample.kind() {
            SampleKind::Put => s.store(true, Ordering::Relaxed),
            SampleKind::Delete => g.store(true, Ordering::Relaxed),
        })
        .wait()
        .map_err(|e| zerr("liveliness subscriber", e))?;
    // The bridge: sensors in, answers out.
    let (sensor_tx, sensor_rx) = Handoff::<Vec<u8>>::new(SENSOR_QUEUE, Arc::default());
    let _sensors = session
        .declare_subscriber(host_keys::sensors(&opts.name))
        .callback(move |sample| {
            if !sensor_tx.give(sample.payload().to_bytes().into_owned()) {
                warn!("dropped a sensor batch: {SENSOR_QUEUE} are waiting already");
            }
        })
        .wait()
        .map_err(|e| zerr("subscriber", e))?;
    let expected: Arc<Mutex<Expected>> = Arc::default();
    let stop = Arc::new(AtomicBool::new(false));
    let agents: Vec<(u32, String)> = a.agents.iter().map(|g| (g.id, g.node.clone())).collect();
    // A tick's answers wait this long for one that is late, then go without it (it follows on
    // its own): well inside the grace period after which the world fails a silent buoy.
    let hold = Duration::from_secs_f64((a.grace_s / 4.0).min(1.0));
    let down = {
        let (settings, agents, expected, stop) = (ipc_settings.clone(), agents.clone(), expected.clone(), stop.clone());
        std::thread::Builder::new().name("bridge-down".into()).spawn(move || host_down(&settings, &agents, sensor_rx, &expected, &stop))?
    };
    let up = {
        let (settings, agents, expected, stop, session) = (ipc_settings.clone(), agents.clone(), expected.clone(), stop.clone(), session.clone());
        let key = host_keys::answers(&opts.name);
        std::thread::Builder::new().name("bridge-up".into()).spawn(move || host_up(&settings, &agents, &session, &key, &expected, &stop, hold))?
    };
    let agent_bin = crate::launch::binary("agent")?;
    let mut children = crate::launch::Children::default();
    let mut proc_of: BTreeMap<u32, usize> = BTreeMap::new();
    for (id, node) in &agents {
        proc_of.insert(*id, children.spawn(node, &agent_bin, &[configs[id].as_os_str()], &logs.join(format!("{node}.log")))?);
    }
    report(HostReport::Started { run: a.run.clone() })?;
    info!(run = a.run, agents = agents.len(), "agents started");
    let mut restarts = 0;
    let started = Instant::now();
    let why = loop {
        if TERMINATED.load(Ordering::Relaxed) || ipc.terminated() {
            break "interrupted".to_owned();
        }
        if gone.load(Ordering::Relaxed) {
            break "the orchestrator is gone".to_owned();
        }
        if !seen.load(Ordering::Relaxed) && started.elapsed().as_secs_f64() > a.startup_s {
            break format!("the orchestrator's run was not seen within {:.0} s", a.startup_s);
        }
        for i in children.reap() {
            ipc.cleanup_dead_nodes();
            let Some((&id, _)) = proc_of.iter().find(|(_, p)| **p == i) else { continue };
            let reason = format!("process exited: {}", children.procs[i].exit.map(|e| e.to_string()).unwrap_or_default());
            {
                let mut e = expected.lock().expect("expected lock");
                e.dead.insert(id);
                e.waiting.remove(&id);
            }
            report(HostReport::Died { run: a.run.clone(), id, reason })?;
        }
        let mut stopping = None;
        for order in orders.try_iter() {
            match order.clone() {
                HostOrder::Stop { run } if run == a.run => stopping = Some("the run is over".to_owned()),
                HostOrder::Kill { run, id } | HostOrder::Restart { run, id } if run == a.run && proc_of.contains_key(&id) => {
                    let p = proc_of[&id];
                    if children.procs[p].exit.is_none() {
                        let _ = nix::sys::signal::kill(nix::unistd::Pid::from_raw(children.procs[p].pid() as i32), nix::sys::signal::Signal::SIGKILL);
                    }
                    if matches!(order, HostOrder::Restart { .. }) {
                        restarts += 1;
                        let node = &a.agents.iter().find(|g| g.id == id).expect("assigned").node;
                        let log = logs.join(format!("{node}.restart-{restarts}.log"));
                        // The old process's death is its own: the new one is this buoy.
                        children.reap();
                        proc_of.insert(id, children.spawn(node, &agent_bin, &[configs[&id].as_os_str()], &log)?);
                        expected.lock().expect("expected lock").dead.remove(&id);
                    }
                }
                HostOrder::Assign(other) => {
                    let _ = report(HostReport::Refused { run: other.run, reason: format!("busy with run {}", a.run) });
                }
                _ => {}
            }
        }
        if let Some(why) = stopping {
            break why;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    children.stop_all(Duration::from_secs(5));
    stop.store(true, Ordering::Relaxed);
    let _ = down.join();
    let _ = up.join();
    ipc.cleanup_dead_nodes();
    drop(ipc);
    drop(runtime);
    report(HostReport::Stopped { run: a.run.clone() })?;
    // Until the orchestrator has heard it (it then closes the run), so that a host that exits
    // next is not taken for one lost before it said so.
    let until = Instant::now() + Duration::from_secs(10);
    while !gone.load(Ordering::Relaxed) && Instant::now() < until && !TERMINATED.load(Ordering::Relaxed) {
        std::thread::sleep(Duration::from_millis(20));
    }
    Ok(why)
}

/// The host's half of the bridge, inwards: each tick's batch of sensor frames to the local
/// agents, each on its own service, woken one by one, as the world does on its own host.
fn host_down(settings: &IpcSettings, agents: &[(u32, String)], from_orchestrator: Receiver<Vec<u8>>, expected: &Mutex<Expected>, stop: &AtomicBool) -> anyhow::Result<()> {
    let ipc = Ipc::new(settings, "bridge-down")?;
    let mut ports = BTreeMap::new();
    for (id, node) in agents {
        ports.insert(*id, (ipc.publisher(&names::sensors(node))?, ipc.notifier(&names::wake(node))?));
    }
    loop {
        if stop.load(Ordering::Relaxed) {
            return Ok(());
        }
        let bytes = match from_orchestrator.recv_timeout(Duration::from_millis(200)) {
            Ok(bytes) => bytes,
            Err(RecvTimeoutError::Timeout) => continue,
            Err(RecvTimeoutError::Disconnected) => return Ok(()),
        };
        let batch = match wire::decode::<HostSensors>(&bytes) {
            Ok(batch) => batch,
            Err(e) => {
                warn!("dropped a batch of sensor frames: {e}");
                continue;
            }
        };
        {
            let mut e = expected.lock().expect("expected lock");
            e.tick = Some(batch.tick);
            e.waiting = batch.frames.iter().map(|(i, _)| *i).filter(|i| ports.contains_key(i) && !e.dead.contains(i)).collect();
        }
        for (i, frame) in &batch.frames {
            match ports.get(i) {
                Some((tx, wake)) => {
                    tx.send(frame)?;
                    wake.notify()?;
                }
                None => warn!(node = i, "dropped a sensor frame for a buoy this host does not run"),
            }
        }
    }
}

/// The host's half of the bridge, outwards: the local agents' answers, batched: sent once every
/// agent given the tick's sensors has answered (one message a tick), or `hold` after the first
/// if one is late; "ready"s before the first tick go out within 20 ms.
fn host_up(settings: &IpcSettings, agents: &[(u32, String)], session: &zenoh::Session, key: &str, expected: &Mutex<Expected>, stop: &AtomicBool, hold: Duration) -> anyhow::Result<()> {
    let ipc = Ipc::new(settings, "bridge-up")?;
    let mut subscribers = BTreeMap::new();
    for (id, node) in agents {
        subscribers.insert(*id, ipc.subscriber(&names::actuators(node))?);
    }
    let wake = ipc.listener(names::WORLD_WAKE)?;
    let publisher = session.declare_publisher(key.to_owned()).congestion_control(CongestionControl::Block).express(true).wait().map_err(|e| zerr("publisher", e))?;
    let mut pending: Vec<(u32, ActuatorFrame)> = Vec::new();
    let mut since: Option<Instant> = None;
    let mut current = false;
    while !stop.load(Ordering::Relaxed) {
        let limit = if current { hold } else { Duration::from_millis(20) };
        let timeout = since.map_or(Duration::from_millis(200), |t| (t + limit).saturating_duration_since(Instant::now()).max(Duration::from_millis(1)));
        let ids = match wake.wait(&ipc, timeout) {
            Ok(ids) => ids,
            Err(LinkError::Terminated) => return Ok(()),
            Err(e) => return Err(e.into()),
        };
        for id in ids {
            if let Some(rx) = subscribers.get(&(id.as_value() as u32)) {
                while let Some(frame) = rx.try_recv::<ActuatorFrame>()? {
                    pending.push((id.as_value() as u32, frame));
                    since.get_or_insert_with(Instant::now);
                }
            }
        }
        if pending.is_empty() {
            continue;
        }
        let complete = {
            let mut e = expected.lock().expect("expected lock");
            let tick = e.tick;
            current = pending.iter().any(|(_, f)| Some(f.tick) == tick && f.tick != READY_TICK);
            for (i, f) in &pending {
                if Some(f.tick) == tick {
                    e.waiting.remove(i);
                }
            }
            e.waiting.is_empty()
        };
        let limit = if current { hold } else { Duration::from_millis(20) };
        if (complete && current) || since.is_some_and(|t| t.elapsed() >= limit) {
            let batch = HostAnswers { frames: std::mem::take(&mut pending) };
            publisher.put(wire::encode(&batch)).wait().map_err(|e| zerr(&format!("put on {key}"), e))?;
            since = None;
            current = false;
        }
    }
    Ok(())
}

/// Where a host daemon keeps its runs by default.
pub fn default_out(name: &str) -> PathBuf {
    Path::new("runs").join(format!("host-{name}"))
}

/// The assignment of `host`'s buoys in a run.
pub fn assignment(run: &str, radio_port: u16, max_nodes: usize, startup_s: f64, grace_s: f64, agents: Vec<AgentAssignment>) -> Assignment {
    Assignment { run: run.to_owned(), radio_port, max_nodes: max_nodes as u32, startup_s, grace_s, agents }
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
