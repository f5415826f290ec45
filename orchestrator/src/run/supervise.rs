//! The run's processes, from start to stop: the radio emulator, the world, the agents of this
//! host and the other hosts' bridges; the ground station and the recorder on threads of their
//! own. The supervisor watches them all until the world ends or something fails, carries out the
//! operator's kills and restarts, tells the world of every death, and stops everything at the
//! end, whatever the end is.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use indicatif::ProgressBar;
use swarm_core::wire::{self, Control};
use swarm_link::{Ipc, Tx, Wake, control_event, names};
use swarm_scenario::{Loaded, OnHostLoss};

use crate::hosts::Event;
use crate::hosts::bridge::Hosts;
use crate::operator::Console;
use crate::plan::Plan;
use crate::plan::fleet::GROUND;
use crate::run::ground::{Frame, GroundReport, PlanForGround, RECORDER_QUEUE, RecordingEnd, Shared, ground_station, record};
use crate::run::summary::{MemoryReport, Stopped};
use crate::runtime::launch::{Children, binary};
use swarm_recorder::Recorder;

/// The run under way: every process and thread it started, and what it has seen of them.
pub(super) struct Supervisor<'a> {
    plan: &'a Plan,
    children: Children,
    radio_idx: usize,
    world_idx: usize,
    /// Each buoy's process among `children`, None for a buoy on another host.
    agent_idx: Vec<Option<usize>>,
    agent_bin: PathBuf,
    agent_pids: Vec<u32>,
    hosts: Option<Hosts>,
    /// How each host's part ended (`completed`, `lost`, `refused: ...`), and whether it said it
    /// started its agents.
    host_states: Vec<String>,
    host_started: Vec<bool>,
    on_host_loss: OnHostLoss,
    ipc: Ipc,
    control: Tx,
    world_wake: Wake,
    shared: Arc<Shared>,
    ground: JoinHandle<anyhow::Result<GroundReport>>,
    recording: JoinHandle<RecordingEnd>,
    control_socket: Option<(JoinHandle<()>, PathBuf)>,
    memory: MemoryReport,
    /// The processes the run started with: an agent the operator restarts is a new process, not
    /// sampled (its memory starts afresh), and must not take the orchestrator's place in the list.
    first_procs: usize,
    next_sample_ms: u64,
    sampled_first_minute: bool,
    /// Deaths told to the world before its first tick, told again until it has surely heard.
    died_before_start: Vec<(u32, String)>,
    next_resend_ms: u64,
    restarts: usize,
    /// The longest a healthy run goes without a tick, and before its first one, ms.
    stalled_after_ms: u64,
    first_tick_by_ms: u64,
    logs: PathBuf,
    /// Whether to show progress bars (stderr is a terminal).
    progress: bool,
}

/// The message of the last ERROR line of a process's log, if any.
fn last_error(log: &Path) -> Option<String> {
    let text = std::fs::read_to_string(log).ok()?;
    let line = text.lines().rev().find(|l| l.contains(" ERROR "))?;
    Some(error_message(&line[line.find(" ERROR ")? + 7..]))
}

/// `span{..}: span{..}: target: message`, or `target: message`: the message (itself free to hold
/// `: `), after any spans and the target.
fn error_message(after_level: &str) -> String {
    let mut rest = after_level;
    while let Some((head, tail)) = rest.split_once(": ")
        && head.ends_with('}')
    {
        rest = tail;
    }
    let message = match rest.split_once(": ") {
        Some((target, message)) if !target.contains(' ') => message,
        _ => rest,
    };
    message.trim().to_owned()
}

impl<'a> Supervisor<'a> {
    /// Starts the radio emulator and the world, the other hosts' parts, the ground station and
    /// the recorder, then this host's agents.
    pub(super) fn start(scenario: &Loaded, plan: &'a Plan, mut hosts: Option<Hosts>, recorder: Recorder, progress: bool) -> anyhow::Result<Self> {
        let ipc = Ipc::new(&plan.ipc, "orchestrator")?;
        let control = ipc.publisher(names::CONTROL)?;
        let world_wake = ipc.notifier(names::WORLD_WAKE)?;
        let mut children = Children::default();
        let logs = plan.run_dir.join("logs");
        let config_dir = plan.run_dir.join("config");
        let radio_idx = children.spawn("radio-emu", &binary("radio-emu")?, &[config_dir.join("radio.toml").as_os_str()], &logs.join("radio-emu.log"))?;
        let world_idx = children.spawn("world", &binary("world")?, &[config_dir.join("world.toml").as_os_str()], &logs.join("world.log"))?;
        if let Some(hosts) = hosts.as_mut() {
            for h in &plan.hosts {
                hosts.start(&plan.ipc, &h.remote, &h.assignment)?;
            }
        }
        let shared = Arc::new(Shared {
            stop: AtomicBool::new(false),
            sim_ns: AtomicU64::new(0),
            last_tick_ms: AtomicU64::new(0),
            recorded: AtomicU64::new(0),
            ticks_run: AtomicU64::new(0),
            kills: std::sync::Mutex::new(Vec::new()),
            awaiting_radio_tick: AtomicU64::new(0),
        });
        let (ground, recording, control_socket) = start_stations(scenario, plan, recorder, &shared)?;
        // The agents after the ground station, so that its radio is first in the router's queue:
        // a thousand agents connecting at once keep it busy for tens of seconds.
        let agent_bin = binary("agent")?;
        let agent_idx = start_agents(plan, &mut children, &agent_bin, &logs, progress)?;
        let agent_pids: Vec<u32> = agent_idx.iter().flatten().map(|i| children.procs[*i].pid()).collect();
        // The longest a healthy run goes without a tick: the world waits up to one grace period
        // for a hung buoy and up to two for the radio emulator. Longer, and the world itself is
        // paused or hung.
        let grace_s = scenario.run_section()?.grace_s;
        let memory = MemoryReport::new(children.procs.iter().map(|p| p.name.clone()).chain(["orchestrator".to_owned()]));
        let first_procs = children.procs.len();
        Ok(Self {
            plan,
            radio_idx,
            world_idx,
            agent_idx,
            agent_bin,
            agent_pids,
            host_states: vec!["completed".to_owned(); plan.hosts.len()],
            host_started: vec![false; plan.hosts.len()],
            hosts,
            on_host_loss: scenario.scenario.hosts.on_loss,
            ipc,
            control,
            world_wake,
            shared,
            ground,
            recording,
            control_socket,
            memory,
            first_procs,
            next_sample_ms: 0,
            sampled_first_minute: false,
            died_before_start: Vec::new(),
            next_resend_ms: 0,
            restarts: 0,
            stalled_after_ms: stalled_after_ms(grace_s),
            first_tick_by_ms: ((plan.world.startup_s + 3.0 * grace_s + 5.0) * 1e3) as u64,
            logs,
            progress,
            children,
        })
    }

    /// Watches the run until it ends; returns how (`completed`, or why not).
    pub(super) fn supervise(&mut self, wall_start: Instant) -> anyhow::Result<String> {
        let n = self.plan.buoys.len();
        let duration_s = self.plan.duration_s;
        let bar = self.progress_bar();
        let report_every_s = duration_s / 10.0;
        let mut next_report_s = report_every_s;
        let outcome = loop {
            let now_ms = wall_start.elapsed().as_millis() as u64;
            self.sample_memory(now_ms);
            if self.ipc.terminated() {
                break "interrupted".to_owned();
            }
            self.carry_out_kills()?;
            self.reap()?;
            if let Some(outcome) = self.host_events()? {
                break outcome;
            }
            self.resend_early_deaths(now_ms)?;
            if let Some(outcome) = self.ended(now_ms) {
                break outcome;
            }
            let last_ms = self.shared.last_tick_ms.load(Ordering::Relaxed);
            let t = wire::secs(self.shared.sim_ns.load(Ordering::Relaxed));
            let rate = t / wall_start.elapsed().as_secs_f64().max(1e-9);
            // Without a terminal, a line every tenth of a long run: a day-long soak says how far
            // it has got.
            if bar.is_none() && last_ms > 0 && duration_s >= 600.0 && t >= next_report_s && t < duration_s {
                eprintln!("simulated {t:.0} of {duration_s:.0} s, {rate:.1}x real time");
                next_report_s = (t / report_every_s).floor() * report_every_s + report_every_s;
            }
            if let Some(bar) = &bar {
                if last_ms == 0 {
                    bar.set_message(format!("waiting for {n} agents, the world and the radio emulator to join ({:.0} s)", now_ms as f64 * 1e-3));
                } else {
                    bar.set_position((t * 10.0).round() as u64);
                    bar.set_message(format!("{t:.1} / {duration_s:.0} s, {rate:.1}x real time"));
                }
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        if let Some(bar) = bar {
            bar.finish_and_clear();
        }
        Ok(outcome)
    }

    fn progress_bar(&self) -> Option<ProgressBar> {
        self.progress.then(|| {
            let bar = ProgressBar::new((self.plan.duration_s * 10.0).round() as u64);
            bar.set_style(indicatif::ProgressStyle::with_template("[{bar:40}] sim {msg}").expect("valid template").progress_chars("=> "));
            bar
        })
    }

    /// Samples every process's memory about once a second, and once just after the first
    /// simulated minute.
    fn sample_memory(&mut self, now_ms: u64) {
        let past_first_minute = wire::secs(self.shared.sim_ns.load(Ordering::Relaxed)) >= 60.0;
        if now_ms >= self.next_sample_ms || (past_first_minute && !self.sampled_first_minute) {
            let first_minute = past_first_minute && !self.sampled_first_minute;
            self.memory.sample(self.children.procs.iter().take(self.first_procs).map(|p| p.exit.is_none().then(|| p.pid())), first_minute);
            self.sampled_first_minute |= first_minute;
            self.next_sample_ms = now_ms + 1000;
        }
    }

    /// The operator's kills and restarts: once the world has closed the tick, so that the buoy is
    /// down from the next one whenever its process goes.
    fn carry_out_kills(&mut self) -> anyhow::Result<()> {
        let ticked = wire::secs(self.shared.sim_ns.load(Ordering::Relaxed)) / self.plan.tick_s;
        let due: Vec<(String, u64, bool)> = {
            let mut kills = self.shared.kills.lock().expect("kills lock");
            let (due, later) = kills.drain(..).partition(|(_, tick, _)| ticked >= *tick as f64 + 0.5);
            *kills = later;
            due
        };
        for (node, _, restart) in due {
            let Some(k) = self.plan.buoys.iter().position(|b| b.node == node) else { continue };
            let Some(idx) = self.agent_idx[k] else {
                self.order_remote(k, &node, restart);
                continue;
            };
            if self.children.procs[idx].exit.is_none() {
                let _ = nix::sys::signal::kill(nix::unistd::Pid::from_raw(self.children.procs[idx].pid() as i32), nix::sys::signal::Signal::SIGKILL);
            }
            if restart {
                // The same configuration, no memory: a new process that joins at the tick the
                // world waits for it. The old one, once reaped, is no longer this buoy's.
                self.restarts += 1;
                let log = self.logs.join(format!("{node}.restart-{}.log", self.restarts));
                // The test suite's fault for a restarted process only (`BST_INJECT_RESTART_FAULT`,
                // an agent fault such as `hang-before-join`): a new build that hangs at boot.
                // Nothing else sets it.
                let fault: Vec<(String, String)> = std::env::var("BST_INJECT_RESTART_FAULT").ok().map(|f| ("BST_INJECT_AGENT_FAULT".to_owned(), format!("{node}:{f}"))).into_iter().collect();
                self.agent_idx[k] = Some(self.children.spawn_with_env(&node, &self.agent_bin, &[self.plan.agents[k].0.as_os_str()], &log, &fault)?);
            }
        }
        Ok(())
    }

    /// A remote buoy killed or restarted: its host carries it out.
    fn order_remote(&self, k: usize, node: &str, restart: bool) {
        let plan = self.plan;
        if let (Some(hosts), Some(h)) = (self.hosts.as_ref(), plan.hosts.iter().find(|h| h.remote.nodes.iter().any(|(i, _)| *i as usize == k))) {
            let (run, id) = (plan.runtime_dir.name().to_owned(), k as u32);
            let order = if restart { wire::HostOrder::Restart { run, id } } else { wire::HostOrder::Kill { run, id } };
            if let Err(e) = hosts.order(&h.remote.name, &order) {
                eprintln!("warning: cannot reach host {} for {node}: {e:#}", h.remote.name);
            }
        }
    }

    /// Reaps the processes that have exited; an agent's death is told to the world at once.
    fn reap(&mut self) -> anyhow::Result<()> {
        for i in self.children.reap() {
            self.ipc.cleanup_dead_nodes();
            if let Some(k) = self.agent_idx.iter().position(|a| *a == Some(i)) {
                let reason = format!("process exited: {}", self.children.procs[i].exit.map(|e| e.to_string()).unwrap_or_default());
                self.control.send(&Control::NodeDied { id: k as u32, reason: reason.clone() })?;
                self.world_wake.notify_id(control_event(self.plan.ipc.max_nodes))?;
                self.ipc.cleanup_dead_nodes();
                self.died_before_start.push((k as u32, reason));
            }
        }
        Ok(())
    }

    /// What the other hosts report: a remote agent's death, as a local one's; a host lost (or
    /// refusing the run) fails its buoys, or the run if the scenario says so (then its outcome).
    fn host_events(&mut self) -> anyhow::Result<Option<String>> {
        let plan = self.plan;
        let mut host_failed = None;
        for event in self.hosts.as_ref().map(|h| h.poll()).unwrap_or_default() {
            let event_reason = match &event {
                Event::Refused { reason, .. } => Some(reason.clone()),
                _ => None,
            };
            let (host, failed): (String, Vec<(u32, String)>) = match event {
                Event::Died { host, id, reason } => {
                    let ours = plan.hosts.iter().any(|h| h.remote.name == host && h.remote.nodes.iter().any(|(i, _)| *i == id));
                    if !ours {
                        continue;
                    }
                    let why = format!("{reason} (on host {host})");
                    (host, vec![(id, why)])
                }
                Event::Started { host } => {
                    if let Some(h) = plan.hosts.iter().position(|h| h.remote.name == host) {
                        self.host_started[h] = true;
                    }
                    continue;
                }
                Event::Lost { host } | Event::Refused { host, .. } if plan.hosts.iter().any(|h| h.remote.name == host) => {
                    let h = plan.hosts.iter().position(|h| h.remote.name == host).expect("named");
                    if self.host_states[h] != "completed" {
                        continue;
                    }
                    let (state, why) = match &event_reason {
                        Some(reason) => (format!("refused: {reason}"), format!("host {host} refused the run: {reason}")),
                        None => ("lost".to_owned(), format!("host {host} lost")),
                    };
                    self.host_states[h] = state;
                    eprintln!("warning: {why}: its {} buoys have failed", plan.hosts[h].remote.nodes.len());
                    (host, plan.hosts[h].remote.nodes.iter().map(|(i, _)| (*i, why.clone())).collect())
                }
                _ => continue,
            };
            for (id, reason) in failed {
                self.control.send(&Control::NodeDied { id, reason: reason.clone() })?;
                self.died_before_start.push((id, reason));
            }
            self.world_wake.notify_id(control_event(plan.ipc.max_nodes))?;
            if self.on_host_loss == OnHostLoss::FailRun && self.host_states.iter().any(|s| s != "completed") {
                host_failed = Some(host);
            }
        }
        Ok(host_failed.map(|host| format!("host {host} lost ([hosts] on_loss = \"fail_run\")")))
    }

    /// An agent that died before the world subscribed to its control channel (a crash at
    /// start-up): iceoryx2 dropped that message, so it is sent again until the first tick (the
    /// world ignores a death it already knows).
    fn resend_early_deaths(&mut self, now_ms: u64) -> anyhow::Result<()> {
        if self.shared.last_tick_ms.load(Ordering::Relaxed) > 0 {
            self.died_before_start.clear();
        } else if !self.died_before_start.is_empty() && now_ms >= self.next_resend_ms {
            for (id, reason) in &self.died_before_start {
                self.control.send(&Control::NodeDied { id: *id, reason: reason.clone() })?;
            }
            self.world_wake.notify_id(control_event(self.plan.ipc.max_nodes))?;
            self.next_resend_ms = now_ms + 200;
        }
        Ok(())
    }

    /// How the run has ended, if it has: the world done or failed, the radio emulator failed, the
    /// ground station or recorder stopped, or the world silent for too long.
    fn ended(&self, now_ms: u64) -> Option<String> {
        if let Some(status) = self.children.procs[self.world_idx].exit {
            return Some(if status.success() {
                "completed".to_owned()
            } else {
                let why = last_error(&self.logs.join("world.log")).map(|e| format!(": {e}")).unwrap_or_default();
                // A station that did not answer because the radio emulator's deliveries never
                // came: the emulator is the cause, whichever of the two waits ran out first.
                let awaiting = match self.shared.awaiting_radio_tick.load(Ordering::Relaxed) {
                    t if t > 0 && why.contains("did not answer tick") => {
                        format!("; the ground station was still waiting for the radio messages the radio emulator said it had delivered at tick {}: the radio emulator is hung or lost them", t - 1)
                    }
                    _ => String::new(),
                };
                format!("world failed ({status}){why}{awaiting}")
            });
        }
        if let Some(status) = self.children.procs[self.radio_idx].exit {
            let why = last_error(&self.logs.join("radio-emu.log")).map(|e| format!(": {e}")).unwrap_or_default();
            return Some(format!("radio emulator failed ({status}){why}"));
        }
        if self.ground.is_finished() || self.recording.is_finished() {
            return Some(if self.ipc.terminated() { "interrupted".to_owned() } else { "ground station stopped".to_owned() });
        }
        let last_ms = self.shared.last_tick_ms.load(Ordering::Relaxed);
        if last_ms == 0 && now_ms > self.first_tick_by_ms {
            return Some(format!("the world never started: no tick within {:.0} s", self.first_tick_by_ms as f64 * 1e-3));
        }
        if last_ms > 0 && now_ms.saturating_sub(last_ms) > self.stalled_after_ms {
            return Some(format!(
                "the world stopped: no tick for {:.0} s after tick {} (a paused or hung world process)",
                self.stalled_after_ms as f64 * 1e-3,
                wire::secs(self.shared.sim_ns.load(Ordering::Relaxed)) / self.plan.tick_s
            ));
        }
        None
    }

    /// Stops every process and thread, as the run leaves them, and gathers what the summary
    /// needs.
    pub(super) fn stop(mut self, wall_start: Instant) -> anyhow::Result<Stopped> {
        let plan = self.plan;
        // The end: every process still running, as the run leaves it.
        self.memory.sample(self.children.procs.iter().take(self.first_procs).map(|p| p.exit.is_none().then(|| p.pid())), false);
        self.memory.finish();
        self.children.stop_all(Duration::from_secs(5));
        let host_messages_dropped = self.hosts.as_ref().map(|h| h.dropped.counts());
        for (state, started) in self.host_states.iter_mut().zip(&self.host_started) {
            if !started && state == "completed" {
                *state = "did not start its agents".to_owned();
            }
        }
        if let Some(hosts) = self.hosts.take() {
            let names: Vec<String> = plan.hosts.iter().zip(&self.host_states).filter(|(_, s)| *s == "completed").map(|(h, _)| h.remote.name.clone()).collect();
            for (host, state) in hosts.stop(&names, Duration::from_secs(10)) {
                eprintln!("warning: host {host} {}", if state == "lost" { "was lost at the end of the run" } else { "did not say it had stopped its agents" });
                if let Some(h) = plan.hosts.iter().position(|h| h.remote.name == host) {
                    self.host_states[h] = state.to_owned();
                }
            }
        }
        self.shared.stop.store(true, Ordering::Relaxed);
        if let Some((thread, path)) = self.control_socket {
            let _ = thread.join();
            let _ = std::fs::remove_file(path);
        }
        let ground = self.ground.join().unwrap_or_else(|_| Err(anyhow::anyhow!("the ground station's thread panicked")));
        // The ground station's end drops the queue's sender: the recorder writes what is left and
        // ends. Its figures are kept however it ended; only a panic leaves none.
        let recording = self.recording.join();
        let wall_time_s = wall_start.elapsed().as_secs_f64();
        self.ipc.cleanup_dead_nodes();
        drop(self.control);
        drop(self.world_wake);
        drop(self.ipc);
        let RecordingEnd { recorder, error: recording_error } = recording.map_err(|_| anyhow::anyhow!("the recorder's thread panicked"))?;
        Ok(Stopped {
            ticks_run: self.shared.ticks_run.load(Ordering::Relaxed),
            ground,
            recorder,
            recording_error,
            memory: self.memory,
            host_states: self.host_states,
            host_messages_dropped,
            agent_pids: self.agent_pids,
            wall_time_s,
        })
    }
}

type Stations = (JoinHandle<anyhow::Result<GroundReport>>, JoinHandle<RecordingEnd>, Option<(JoinHandle<()>, PathBuf)>);

/// The ground station's and the recorder's threads, with the queue between them, and the run's
/// control socket for the operator (`orchestrator ctl`).
fn start_stations(scenario: &Loaded, plan: &Plan, recorder: Recorder, shared: &Arc<Shared>) -> anyhow::Result<Stations> {
    let ground_plan = PlanForGround {
        ipc: plan.ipc.clone(),
        endpoint: plan.endpoint.clone(),
        password: plan.secrets.password(GROUND).to_owned(),
        signer: swarm_core::auth::MissionSigner::from_hex(&plan.secrets.mission_signer.to_hex())?,
        rebroadcast_s: plan.rebroadcast_s,
        index: plan.buoys.len(),
        connect_s: plan.world.startup_s,
        grace_s: plan.world.grace_s,
    };
    let (queue, frames) = std::sync::mpsc::sync_channel::<Frame>(RECORDER_QUEUE);
    let delay = Duration::from_millis(std::env::var("BST_RECORDER_DELAY_MS").ok().and_then(|v| v.parse().ok()).unwrap_or(0));
    let recording = {
        let (shared, tick_s) = (shared.clone(), plan.tick_s);
        std::thread::Builder::new().name("recorder".into()).spawn(move || record(frames, recorder, tick_s, &shared, delay))?
    };
    // The operator: the scenario's and a replayed file's entries, and the run's control socket.
    let (to_ground, live) = std::sync::mpsc::channel();
    let console = Console::new(scenario, plan.missions.clone(), plan.tick_s, Some(live), Some(&plan.run_dir.join("operator.toml")))?;
    let control_socket = match crate::operator::listen(&plan.run_dir) {
        Ok((listener, path)) => {
            let (shared, scenario) = (shared.clone(), scenario.clone());
            let thread = std::thread::Builder::new().name("ctl".into()).spawn(move || crate::operator::serve(listener, scenario, to_ground, &shared.stop))?;
            Some((thread, path))
        }
        Err(e) => {
            eprintln!("warning: {e:#}; the run cannot be commanded with `orchestrator ctl`");
            None
        }
    };
    let ground = {
        let shared = shared.clone();
        std::thread::Builder::new().name("ground".into()).spawn(move || ground_station(&ground_plan, console, queue, &shared))?
    };
    Ok((ground, recording, control_socket))
}

/// This host's agents, one process each; a large fleet says how far it has got, on a bar at a
/// terminal and every tenth of the fleet otherwise. Returns each buoy's process, None for a
/// buoy on another host.
fn start_agents(plan: &Plan, children: &mut Children, agent_bin: &Path, logs: &Path, progress: bool) -> anyhow::Result<Vec<Option<usize>>> {
    let n = plan.buoys.len();
    let here = plan.local.iter().filter(|l| **l).count();
    let starting = progress.then(|| {
        let bar = ProgressBar::new(here as u64);
        bar.set_style(indicatif::ProgressStyle::with_template("starting agents [{bar:40}] {pos}/{len}").expect("valid template").progress_chars("=> "));
        bar
    });
    let report_every = if progress || here < 100 { usize::MAX } else { here.div_ceil(10) };
    let mut agent_idx = Vec::with_capacity(n);
    let mut started = 0;
    for (k, (b, (cfg, _))) in plan.buoys.iter().zip(&plan.agents).enumerate() {
        if !plan.local[k] {
            agent_idx.push(None);
            continue;
        }
        agent_idx.push(Some(children.spawn(&b.node, agent_bin, &[cfg.as_os_str()], &logs.join(format!("{}.log", b.node)))?));
        started += 1;
        if let Some(bar) = &starting {
            bar.inc(1);
        }
        if started % report_every == 0 {
            eprintln!("started {started} of {here} agents{}", if here < n { " on this host" } else { "" });
        }
    }
    if let Some(bar) = starting {
        bar.finish_and_clear();
    }
    if report_every != usize::MAX {
        eprintln!("waiting for {n} agents to join");
    }
    Ok(agent_idx)
}

/// How long a world may go without a tick before the run takes it as stopped: longer than the
/// longest tick a working world can take, so that a world that is slow, not stopped, always
/// fails or goes on by its own waits first. One tick may wait a grace period for a restarted
/// buoy to rejoin, one for the buoys' answers and two for the radio emulator (`world/src/tick.rs`);
/// 5 s more for the model and the frames on a loaded machine. It was three grace periods and
/// 2 s, which left out the rejoin, and a 1,000-buoy run on a loaded machine ended "the world
/// stopped" after tick 0 with no node failed (docs/performance.md, December 22).
pub(super) fn stalled_after_ms(grace_s: f64) -> u64 {
    ((4.0 * grace_s + 5.0) * 1e3) as u64
}

#[cfg(test)]
mod tests {
    /// A working world's longest tick, worked from `world/src/tick.rs`'s waits: a grace period
    /// for a rejoining buoy, one for the answers, two for the radio emulator. The watchdog must
    /// wait longer, with room for the model on a loaded machine.
    #[test]
    fn the_stall_watchdog_outwaits_a_working_worlds_longest_tick() {
        for grace_s in [2.0, 10.0, 30.0] {
            let longest_tick_ms = (4.0 * grace_s * 1e3) as u64;
            assert!(super::stalled_after_ms(grace_s) >= longest_tick_ms + 5_000, "grace {grace_s} s");
        }
        assert_eq!(super::stalled_after_ms(10.0), 45_000);
    }

    #[test]
    fn an_error_lines_message_is_what_follows_its_spans_and_target_however_many_colons_it_has() {
        let m = super::error_message;
        assert_eq!(m("world: b3's hull is no longer finite at tick 51 (t = 5.100 s): position [NaN]"), "b3's hull is no longer finite at tick 51 (t = 5.100 s): position [NaN]");
        assert_eq!(m("tick{tick=5}: world::tick: the station gs did not answer tick 5 within 10.0 s"), "the station gs did not answer tick 5 within 10.0 s");
        assert_eq!(m("run{id=1}:tick{tick=5}: radio_emu::relay: cannot: deliver"), "cannot: deliver");
        assert_eq!(m("no target here"), "no target here");
    }
}
