//! The host daemon, `orchestrator host --join ENDPOINT`: offers this machine to runs, takes an
//! assignment, starts and supervises its agents on its own iceoryx2, and bridges them to the
//! orchestrator's router.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::Context;
use swarm_core::wire::{self, ActuatorFrame, Assignment, HostAnswers, HostOrder, HostReport, HostSensors, READY_TICK};
use swarm_link::process::{catch_termination, termination_requested};
use swarm_link::{Ipc, IpcSettings, LinkError, host_keys, names};
use tracing::{info, warn};
use zenoh::Wait;
use zenoh::qos::CongestionControl;
use zenoh::sample::SampleKind;

use crate::hosts::{Handoff, ORDER_QUEUE, SENSOR_QUEUE, put, zerr};
use crate::plan::configs::{iceoryx2_hardware, placed_on_host};
use crate::runtime::files::write_private;
use crate::runtime::launch::Children;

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
        let can = crate::runtime::launch::Capacity::of_this_host().buoys();
        self.max_buoys.map_or(can, |m| m.min(can))
    }
}

/// A host's machine name, for `--name`'s default.
pub fn machine_name() -> String {
    let raw = std::fs::read_to_string("/proc/sys/kernel/hostname").unwrap_or_default();
    let name: String = raw.trim().split('.').next().unwrap_or("").chars().filter(|c| c.is_ascii_alphanumeric() || *c == '-' || *c == '_').take(64).collect();
    if name.is_empty() { "host".into() } else { name }
}

/// A gap between two turns of a run's loop (20 ms apart) that means this process stood still.
const STALL: Duration = Duration::from_secs(2);

/// Offers this host to runs at `opts.join` and serves each one it is given, until SIGTERM or
/// SIGINT (or, with `once`, after one run).
pub fn serve(opts: &HostOptions) -> anyhow::Result<()> {
    anyhow::ensure!(host_keys::valid_name(&opts.name), "--name {:?}: letters, digits, '-' and '_', at most 64", opts.name);
    let (addr, _) = swarm_scenario::tcp_endpoint(&opts.join).with_context(|| format!("--join {:?} is not tcp/ADDR:PORT", opts.join))?;
    anyhow::ensure!(swarm_scenario::valid_host_key(&opts.key), "the key must be 16 to 256 printable characters without spaces");
    // What an earlier daemon on this machine, killed outright, left behind.
    crate::runtime::dir::remove_stale_runtime_dirs();
    catch_termination().context("installing the termination handler")?;
    let config = zenoh::Config::from_json5(&swarm_link::host_config::host(&opts.join, &opts.name, &opts.key)).map_err(|e| zerr("configuration", e))?;
    let session = join(opts, config)?;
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
        let Some(assignment) = offer_until_assigned(opts, &session, &orders, cpus, &mut offered)? else { return Ok(()) };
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
        offered = false;
        if opts.once || termination_requested() {
            return Ok(());
        }
    }
}

/// This host's session with the orchestrator's router, once in: said while it waits, and
/// refused if a daemon of the same name is in already.
fn join(opts: &HostOptions, config: zenoh::Config) -> anyhow::Result<zenoh::Session> {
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
                if termination_requested() {
                    eprintln!("host {name}: stopped before it got in");
                    std::process::exit(0);
                }
                if start.elapsed() >= next {
                    eprintln!("host {name}: still not in after {:.0} s: is a run listening on {join}, does it name this host, and is the key the one its joining command gives?", next.as_secs_f64());
                    next += every;
                }
                std::thread::sleep(Duration::from_millis(100));
            }
        })?;
    }
    let session = zenoh::open(config).wait().map_err(|e| zerr(&format!("session to {}", opts.join), e));
    joined.store(true, Ordering::Relaxed);
    let session = session?;
    // One daemon a name: a second would offer in the first one's name and never be answered.
    let others = session.liveliness().get(host_keys::alive(&opts.name)).timeout(Duration::from_secs(2)).wait().map_err(|e| zerr("liveliness query", e))?;
    if others.recv().is_ok() {
        anyhow::bail!(
            "another host daemon named {} is connected to {} already: give this one another --name (a daemon killed just now holds its name until its session lapses, {:.0} s)",
            opts.name,
            opts.join,
            swarm_link::host_config::LEASE.as_secs_f64()
        );
    }
    Ok(session)
}

/// Offers this host, once a second, until a run assigns it work; none if told to stop first.
fn offer_until_assigned(opts: &HostOptions, session: &zenoh::Session, orders: &std::sync::mpsc::Receiver<HostOrder>, cpus: u32, offered: &mut bool) -> anyhow::Result<Option<Assignment>> {
    loop {
        if termination_requested() {
            return Ok(None);
        }
        let offer = HostReport::Offer { name: opts.name.clone(), cpus, max_buoys: opts.room() };
        put(session, &host_keys::reports(&opts.name), wire::encode(&offer))?;
        if !*offered {
            eprintln!("host {}: offered to the orchestrator at {}", opts.name, opts.join);
            *offered = true;
        }
        match orders.recv_timeout(Duration::from_secs(1)) {
            Ok(HostOrder::Assign(a)) => return Ok(Some(a)),
            // A stale order of a run that is over.
            Ok(_) | Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => anyhow::bail!("the control plane closed"),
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
fn run_assignment(opts: &HostOptions, addr: &str, session: &zenoh::Session, a: &Assignment, orders: &Receiver<HostOrder>, report: &dyn Fn(HostReport) -> anyhow::Result<()>) -> anyhow::Result<String> {
    crate::runtime::launch::Capacity::of_this_host().check(a.agents.len())?;
    anyhow::ensure!(a.agents.len() as u64 <= opts.room(), "{} agents are more than this host offers ({})", a.agents.len(), opts.room());
    let runtime = crate::runtime::dir::RuntimeDir::create()?;
    let dir = opts.out.join(&a.run);
    let config_dir = dir.join("config");
    crate::runtime::files::private_dir(&config_dir)?;
    let logs = dir.join("logs");
    std::fs::create_dir_all(&logs).with_context(|| format!("cannot create {}", logs.display()))?;
    let ipc_settings = runtime.ipc_settings(a.max_nodes as usize);
    let configs = write_configs(a, &config_dir, addr, &ipc_settings)?;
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
    let mut local = LocalAgents { bin: crate::runtime::launch::binary("agent")?, children: Children::default(), proc_of: BTreeMap::new(), configs, logs, restarts: 0 };
    for (id, node) in &agents {
        let log = local.logs.join(format!("{node}.log"));
        local.start(*id, node, &log)?;
    }
    report(HostReport::Started { run: a.run.clone() })?;
    info!(run = a.run, agents = agents.len(), "agents started");
    let why = supervise(&mut local, &ipc, &expected, a, orders, report, &gone, &seen)?;
    local.children.stop_all(Duration::from_secs(5));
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
    while !gone.load(Ordering::Relaxed) && Instant::now() < until && !termination_requested() {
        std::thread::sleep(Duration::from_millis(20));
    }
    Ok(why)
}

/// Watches the run's agents here until the run ends, carrying out the orchestrator's orders;
/// returns why it ended.
#[allow(clippy::too_many_arguments)]
fn supervise(
    local: &mut LocalAgents,
    ipc: &Ipc,
    expected: &Mutex<Expected>,
    a: &Assignment,
    orders: &Receiver<HostOrder>,
    report: &dyn Fn(HostReport) -> anyhow::Result<()>,
    gone: &AtomicBool,
    seen: &AtomicBool,
) -> anyhow::Result<String> {
    let started = Instant::now();
    // The longest this loop went without a turn, and when it ended: a host paused (or starved)
    // past its session's lease loses the run, which then fails its buoys; that is not the
    // orchestrator going away.
    let mut last_turn = Instant::now();
    let mut stalled: Option<(Instant, Duration)> = None;
    let why = loop {
        let now = Instant::now();
        if now - last_turn > STALL {
            stalled = Some((now, now - last_turn));
        }
        last_turn = now;
        if termination_requested() || ipc.terminated() {
            break "interrupted".to_owned();
        }
        if gone.load(Ordering::Relaxed) {
            break match stalled.filter(|(at, _)| at.elapsed() < 2 * swarm_link::host_config::LEASE) {
                Some((_, gap)) => format!(
                    "this host stood still for {:.1} s (paused, or starved of CPU), its session to the orchestrator lapsed and the run went on without it: its buoys were failed",
                    gap.as_secs_f64()
                ),
                None => "the orchestrator is gone".to_owned(),
            };
        }
        if !seen.load(Ordering::Relaxed) && started.elapsed().as_secs_f64() > a.startup_s {
            break format!("the orchestrator's run was not seen within {:.0} s", a.startup_s);
        }
        local.reap(ipc, expected, a, report)?;
        let mut stopping = None;
        for order in orders.try_iter() {
            match order {
                HostOrder::Stop { run } if run == a.run => stopping = Some("the run is over".to_owned()),
                HostOrder::Kill { run, id } if run == a.run && local.proc_of.contains_key(&id) => local.kill(id),
                HostOrder::Restart { run, id } if run == a.run && local.proc_of.contains_key(&id) => {
                    local.kill(id);
                    local.restart(id, a, expected)?;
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
    Ok(why)
}

/// Each assigned agent's configuration, written for this host: its own hardware link on this
/// host's iceoryx2 and its radio over TCP to the orchestrator's machine at `addr`.
fn write_configs(a: &Assignment, config_dir: &Path, addr: &str, ipc_settings: &IpcSettings) -> anyhow::Result<BTreeMap<u32, PathBuf>> {
    let radio = format!("tcp/{addr}:{}", a.radio_port);
    let mut configs: BTreeMap<u32, PathBuf> = BTreeMap::new();
    for agent in &a.agents {
        let zenoh = config_dir.join(format!("zenoh-{}.json5", agent.node));
        write_private(&zenoh, &swarm_link::zenoh_config::emulated_node(&radio, &agent.node, &agent.password, a.startup_s, a.grace_s))?;
        let path = config_dir.join(format!("agent-{}.toml", agent.node));
        write_private(&path, &placed_on_host(&agent.config, &iceoryx2_hardware(&agent.node, ipc_settings))?)?;
        configs.insert(agent.id, path);
    }
    Ok(configs)
}

/// This host's agents of a run: their processes by buoy, and how to start one again.
struct LocalAgents {
    bin: PathBuf,
    children: Children,
    proc_of: BTreeMap<u32, usize>,
    configs: BTreeMap<u32, PathBuf>,
    logs: PathBuf,
    restarts: usize,
}

impl LocalAgents {
    fn start(&mut self, id: u32, node: &str, log: &Path) -> anyhow::Result<()> {
        let p = self.children.spawn(node, &self.bin, &[self.configs[&id].as_os_str()], log)?;
        self.proc_of.insert(id, p);
        Ok(())
    }

    /// Reaps the agents that have exited; each death is reported, and nobody waits for it.
    fn reap(&mut self, ipc: &Ipc, expected: &Mutex<Expected>, a: &Assignment, report: &dyn Fn(HostReport) -> anyhow::Result<()>) -> anyhow::Result<()> {
        for i in self.children.reap() {
            ipc.cleanup_dead_nodes();
            let Some((&id, _)) = self.proc_of.iter().find(|(_, p)| **p == i) else { continue };
            let reason = format!("process exited: {}", self.children.procs[i].exit.map(|e| e.to_string()).unwrap_or_default());
            {
                let mut e = expected.lock().expect("expected lock");
                e.dead.insert(id);
                e.waiting.remove(&id);
            }
            report(HostReport::Died { run: a.run.clone(), id, reason })?;
        }
        Ok(())
    }

    /// The operator's kill, carried out here.
    fn kill(&self, id: u32) {
        let p = self.proc_of[&id];
        if self.children.procs[p].exit.is_none() {
            let _ = nix::sys::signal::kill(nix::unistd::Pid::from_raw(self.children.procs[p].pid() as i32), nix::sys::signal::Signal::SIGKILL);
        }
    }

    /// The operator's restart: a new process for the buoy, with the same configuration.
    fn restart(&mut self, id: u32, a: &Assignment, expected: &Mutex<Expected>) -> anyhow::Result<()> {
        self.restarts += 1;
        let node = &a.agents.iter().find(|g| g.id == id).expect("assigned").node;
        let log = self.logs.join(format!("{node}.restart-{}.log", self.restarts));
        // The old process's death is its own: the new one is this buoy.
        self.children.reap();
        self.start(id, node, &log)?;
        expected.lock().expect("expected lock").dead.remove(&id);
        Ok(())
    }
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
