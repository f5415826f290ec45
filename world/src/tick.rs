//! The lockstep loop of the tick protocol over iceoryx2 (`docs/tick-protocol.md`): one tick at a
//! time, each closed only when every live node has answered and the radio emulator has accounted
//! for the tick's traffic. [`run`] reads as the tick's phases; each is a method of [`Lockstep`].

use std::collections::{BTreeMap, BTreeSet};
use std::time::{Duration, Instant};

use swarm_core::wire::{ActuatorFrame, BuoyTick, Control, Fault, HostSensors, NodeStatus, READY_TICK, RadioFrame, SensorFrame, SimNanos, WorldFrame};
use swarm_link::{Ipc, LinkError, Rx, Tx, Wake, WakeListener, control_event, names};
use tracing::{info, warn};

use crate::serial::Lines;
use crate::{World, WorldConfig};

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ending {
    Completed,
    Terminated,
}

/// A node of the tick: a buoy, or a station (the ground station).
struct Participant {
    name: String,
    sensors: Tx,
    actuators: Rx,
    wake: Wake,
    alive: bool,
    /// What it declared sending this tick, by `wire::digest`.
    radio_sent: Vec<u64>,
    /// What the radio emulator delivered to it for the coming tick, by `wire::digest`.
    radio_delivered: Vec<u64>,
}

/// Waits, as the world goes, for an orchestrator that died before it to have finished exiting,
/// so that the world's clean-up finds the orchestrator's iceoryx2 nodes dead and removes them.
struct ParentGone(u32);

impl Drop for ParentGone {
    fn drop(&mut self) {
        if !swarm_link::process::wait_for_dead_parent(self.0, Duration::from_secs(10)) {
            warn!(pid = self.0, "the orchestrator has not finished exiting: its iceoryx2 files may be left behind");
        }
    }
}

/// The lockstep loop: join, then one tick at a time until the last, or until asked to stop.
pub fn run(config: WorldConfig) -> anyhow::Result<Ending> {
    let parent = nix::unistd::getppid().as_raw() as u32;
    let settings = config.ipc.clone();
    let ending = {
        let ipc = Ipc::new_cleaning_up(&config.ipc, "world")?;
        // Dropped before `ipc`, whose going removes what the run's dead processes left.
        let _parent = ParentGone(parent);
        let mut lockstep = Lockstep::open(&ipc, config)?;
        // A termination request ends every wait with `LinkError::Terminated`: the run ends there.
        match lockstep.run() {
            Err(e) if matches!(e.downcast_ref::<LinkError>(), Some(LinkError::Terminated)) => Ok(Ending::Terminated),
            other => other,
        }
    };
    // An orchestrator that died (killed outright) removes nothing of its run: what is left of the
    // run's files once the world's own node is gone (iceoryx2's node counter for the run's
    // prefix, a dead process's segments) goes with the world.
    if swarm_link::process::has_exited(parent) {
        settings.remove_run_files();
    }
    ending
}

/// The world and its end of every service of the tick protocol.
struct Lockstep<'a> {
    ipc: &'a Ipc,
    world: World,
    /// The buoys, then the stations.
    nodes: Vec<Participant>,
    n_buoys: usize,
    /// Buoys on other hosts: the index of their host's bridge, which gets one frame a tick with
    /// all of its buoys'.
    host_of: Vec<Option<usize>>,
    bridges: Vec<(Tx, Wake)>,
    wake: WakeListener,
    control: Rx,
    frames: Tx,
    radio_frames: Rx,
    radio_wake: Wake,
    grace: Duration,
    /// The field build: the buoys' devices are served on serial lines, and the buoys take no
    /// part in the barrier; their motor controllers hold what they were last told.
    lines: Option<Lines>,
    /// Failures to report in the next tick's frame.
    carried_failures: Vec<(u32, String)>,
    model_wall_ns: u64,
    /// Buoys restarted by the operator: the tick each rejoins at, and whether its new process has
    /// said it is ready.
    rejoining: BTreeMap<usize, (u64, bool)>,
    /// Where pacing counts from: the first tick, not start-up (a slow start must not be caught up
    /// on by running the first ticks faster than asked).
    wall_start: Instant,
    start_ns: SimNanos,
    /// The test suite's fault: (tick, buoy).
    spoil_at: Option<(u64, usize)>,
}

impl<'a> Lockstep<'a> {
    /// The world's publishers, subscribers and events, every node's and each host bridge's.
    fn open(ipc: &'a Ipc, config: WorldConfig) -> anyhow::Result<Self> {
        let n_buoys = config.buoys.len();
        let mut nodes = Vec::new();
        for name in config.buoys.iter().map(|b| b.node.clone()).chain(config.stations.iter().cloned()) {
            nodes.push(Participant {
                sensors: ipc.publisher(&names::sensors(&name))?,
                actuators: ipc.subscriber(&names::actuators(&name))?,
                wake: ipc.notifier(&names::wake(&name))?,
                name,
                alive: true,
                radio_sent: Vec::new(),
                radio_delivered: Vec::new(),
            });
        }
        let mut host_of: Vec<Option<usize>> = vec![None; nodes.len()];
        let mut bridges: Vec<(Tx, Wake)> = Vec::new();
        for (h, host) in config.remote_hosts.iter().enumerate() {
            for &i in &host.nodes {
                anyhow::ensure!((i as usize) < n_buoys, "host {} is given node {i}, not a buoy of this run", host.name);
                host_of[i as usize] = Some(h);
            }
            bridges.push((ipc.publisher(&names::host_sensors(&host.name))?, ipc.notifier(&names::host_wake(&host.name))?));
        }
        let wake = ipc.listener(names::WORLD_WAKE)?;
        let control = ipc.subscriber(names::CONTROL)?;
        let frames = ipc.publisher(names::WORLD_FRAMES)?;
        let radio_frames = ipc.subscriber(names::RADIO_FRAMES)?;
        let radio_wake = ipc.notifier(names::RADIO_WAKE)?;
        let lines = match &config.serial {
            Some(s) => Some(Lines::open(s, &nodes[..n_buoys].iter().map(|n| n.name.clone()).collect::<Vec<_>>(), config.seed)?),
            None => None,
        };
        let grace = Duration::from_secs_f64(config.grace_s);
        // The test suite's fault (`BST_INJECT_NONFINITE=TICK:NODE`, read by nothing else): that
        // buoy's hull made NaN at that tick, as a model pushed outside its range would.
        let spoil_at = std::env::var("BST_INJECT_NONFINITE").ok().and_then(|v| {
            let (tick, node) = v.split_once(':')?;
            Some((tick.parse().ok()?, nodes[..n_buoys].iter().position(|n| n.name == node)?))
        });
        Ok(Self {
            spoil_at,
            ipc,
            wake,
            control,
            frames,
            radio_frames,
            radio_wake,
            world: World::new(config),
            nodes,
            n_buoys,
            host_of,
            bridges,
            grace,
            lines,
            carried_failures: Vec::new(),
            model_wall_ns: 0,
            rejoining: BTreeMap::new(),
            wall_start: Instant::now(),
            start_ns: 0,
        })
    }

    fn control_event(&self) -> swarm_link::EventId {
        control_event(self.world.config.ipc.max_nodes)
    }

    /// Joins, then runs every tick: each one paced, its restarted buoys rejoined, its sensors
    /// sent, its barrier waited for, its frame published, the world advanced and the radio's
    /// account of the tick taken.
    fn run(&mut self) -> anyhow::Result<Ending> {
        info!(buoys = self.n_buoys, last_tick = self.world.last_tick(), "world up, waiting for the nodes");
        self.carried_failures = self.join()?;
        info!(alive = self.nodes.iter().filter(|n| n.alive).count(), "all nodes ready");
        self.wall_start = Instant::now();
        self.start_ns = self.world.now();
        loop {
            let tick = self.world.tick();
            let span = tracing::debug_span!("tick", tick);
            let _guard = span.enter();
            self.pace();
            self.rejoin_restarted(tick)?;
            let sensors = self.sense(tick)?;
            let (mut answers, mut failures) = self.barrier(tick)?;
            self.serial_answers(tick, &mut answers, &mut failures);
            let faults = self.publish(tick, sensors, &mut answers, failures)?;
            self.apply_faults(&faults);
            // The world moves on to the next tick while the radio emulator works (nothing of the
            // world's motion depends on the radio's frame), except after the last.
            if tick < self.world.last_tick() {
                self.advance(&answers)?;
            }
            self.await_radio(tick)?;
            if tick >= self.world.last_tick() {
                self.last_wake(tick)?;
                info!("run complete");
                return Ok(Ending::Completed);
            }
        }
    }

    /// Paced to the wall clock (`--realtime`): sleeps until the tick is due.
    fn pace(&mut self) {
        let Some(factor) = self.world.config.realtime_factor else { return };
        let due = self.wall_start + Duration::from_secs_f64(swarm_core::wire::secs(self.world.now() - self.start_ns) / factor);
        let now = Instant::now();
        if due > now {
            std::thread::sleep(due - now);
        } else if self.lines.is_some() && now - due > Duration::from_secs_f64(self.world.config.tick_s / factor) {
            // Behind by more than a tick (the world was paused, or starved): in the field build it
            // does not catch up, which would burst seconds of sentences at lines that carry one
            // tick's worth a tick. Simulated time falls behind instead.
            warn!(behind_s = (now - due).as_secs_f64(), "fell behind the wall clock; not catching up on the serial lines");
            self.wall_start += now - due;
        }
    }

    /// A restarted buoy rejoins at its tick exactly: the world waits for its new process.
    fn rejoin_restarted(&mut self, tick: u64) -> anyhow::Result<()> {
        let due: Vec<usize> = self.rejoining.iter().filter(|(_, (at, _))| *at <= tick).map(|(i, _)| *i).collect();
        for i in due {
            let (_, mut ready) = self.rejoining.remove(&i).expect("due");
            // One grace period, as for any answer: the orchestrator takes a world silent for three
            // as stopped, and would end the run under a misleading reason.
            let deadline = Instant::now() + self.grace;
            // On serial lines only a command from now on counts: the old process may have sent
            // some before it was killed. The new one keeps its controller armed until it has the
            // GPS's time, which the world sends it only once it is back.
            if let Some(lines) = &self.lines {
                lines.forget(i);
            }
            let died = |failures: &[(u32, String)]| failures.iter().any(|(id, _)| *id as usize == i);
            while !ready {
                while let Some(frame) = self.nodes[i].actuators.try_recv::<ActuatorFrame>()? {
                    ready |= frame.tick == READY_TICK;
                }
                // On a serial line, ready is the motor controller armed again.
                ready |= self.lines.as_ref().is_some_and(|l| l.silent_for(i).is_some());
                if ready || Instant::now() >= deadline {
                    break;
                }
                let ids = self.wake.wait(self.ipc, Duration::from_millis(100))?;
                if ids.contains(&self.control_event()) {
                    while let Some(Control::NodeDied { id, reason }) = self.control.try_recv::<Control>()? {
                        if id as usize == i {
                            self.carried_failures.push((id, format!("died while restarting: {reason}")));
                            break;
                        }
                    }
                }
                if died(&self.carried_failures) {
                    break;
                }
            }
            if ready {
                info!(node = self.nodes[i].name, "rejoined after a restart");
                self.nodes[i].alive = true;
            } else if !died(&self.carried_failures) {
                let reason = format!("did not come back within {:.1} s of its rejoin tick", self.grace.as_secs_f64());
                warn!(node = self.nodes[i].name, "{reason}");
                self.carried_failures.push((i as u32, reason));
            }
        }
        Ok(())
    }

    /// Every live node's sensor frame for the tick, sent and woken: on its own service, on its
    /// serial lines, or in its host's one batch a tick. Returns them for the world's frame.
    fn sense(&mut self, tick: u64) -> anyhow::Result<Vec<Option<SensorFrame>>> {
        let n_buoys = self.n_buoys;
        let mut sensors: Vec<Option<SensorFrame>> = vec![None; self.nodes.len()];
        let mut batches: Vec<Vec<(u32, SensorFrame)>> = vec![Vec::new(); self.bridges.len()];
        for (i, node) in self.nodes.iter_mut().enumerate().filter(|(_, n)| n.alive) {
            let mut frame = if i < n_buoys {
                let start = Instant::now();
                let f = self.world.sense(i);
                self.model_wall_ns += start.elapsed().as_nanos() as u64;
                f
            } else {
                SensorFrame { tick, t_ns: self.world.now(), gps: None, heading_rad: None, battery_fraction: 1.0, radio_delivered: Vec::new() }
            };
            if let Some(lines) = self.lines.as_mut().filter(|_| i < n_buoys) {
                lines.tick(i, self.world.now(), &frame, self.world.disturbance(i).battery_empty);
                node.radio_delivered.clear();
                sensors[i] = Some(frame);
                continue;
            }
            frame.radio_delivered = std::mem::take(&mut node.radio_delivered);
            if let Some(h) = self.host_of[i] {
                batches[h].push((i as u32, frame.clone()));
                sensors[i] = Some(frame);
                continue;
            }
            node.sensors.send(&frame)?;
            node.wake.notify()?;
            sensors[i] = Some(frame);
        }
        for ((tx, wake), frames) in self.bridges.iter().zip(batches) {
            if !frames.is_empty() {
                tx.send(&HostSensors { tick, frames })?;
                wake.notify()?;
            }
        }
        Ok(sensors)
    }

    /// The barrier: every live node answers this tick, or is declared failed after a grace
    /// period (a station that does not answer ends the run). Returns the answers and the tick's
    /// failures.
    #[allow(clippy::type_complexity)]
    fn barrier(&mut self, tick: u64) -> anyhow::Result<(Vec<Option<ActuatorFrame>>, Vec<(u32, String)>)> {
        let n_buoys = self.n_buoys;
        for node in self.nodes.iter_mut() {
            node.radio_sent.clear();
        }
        let mut answers: Vec<Option<ActuatorFrame>> = vec![None; self.nodes.len()];
        let field = self.lines.is_some();
        let mut pending: BTreeSet<usize> = (0..self.nodes.len()).filter(|i| self.nodes[*i].alive && !(field && *i < n_buoys)).collect();
        let mut failures = std::mem::take(&mut self.carried_failures);
        let deadline = Instant::now() + self.grace;
        while !pending.is_empty() {
            let left = deadline.saturating_duration_since(Instant::now());
            let ids = self.wake.wait(self.ipc, left)?;
            if ids.is_empty() {
                // A station is the orchestrator's own ground station and recorder: without it the
                // run can neither be commanded nor recorded, so it ends here, as failed.
                if let Some(i) = pending.iter().find(|i| **i >= n_buoys) {
                    anyhow::bail!("the station {} did not answer tick {tick} within {:.1} s", self.nodes[*i].name, self.grace.as_secs_f64());
                }
                for i in std::mem::take(&mut pending) {
                    let reason = format!("did not answer tick {tick} within {:.1} s", self.grace.as_secs_f64());
                    warn!(node = self.nodes[i].name, "{reason}");
                    self.nodes[i].alive = false;
                    failures.push((i as u32, reason));
                }
                break;
            }
            for id in ids {
                if id == self.control_event() {
                    for i in handle_control(&self.control, &mut self.nodes, &mut failures)? {
                        pending.remove(&i);
                    }
                } else if id.as_value() < self.nodes.len() {
                    let i = id.as_value();
                    while let Some(frame) = self.nodes[i].actuators.try_recv::<ActuatorFrame>()? {
                        if frame.tick == tick && pending.remove(&i) {
                            self.nodes[i].radio_sent = frame.radio_sent.clone();
                            answers[i] = Some(frame);
                        } else if frame.tick == READY_TICK
                            && let Some((_, ready)) = self.rejoining.get_mut(&i)
                        {
                            *ready = true;
                        }
                    }
                }
            }
        }
        Ok((answers, failures))
    }

    /// After the stations (a few milliseconds for the agents to act on this tick's sentences), a
    /// buoy on serial lines answers with what its motor controller drives: the last command it
    /// took. One that has sent nothing valid for a grace period has failed.
    fn serial_answers(&mut self, tick: u64, answers: &mut [Option<ActuatorFrame>], failures: &mut Vec<(u32, String)>) {
        let Some(lines) = &self.lines else { return };
        for (i, answer) in answers.iter_mut().enumerate().take(self.n_buoys) {
            if !self.nodes[i].alive {
                continue;
            }
            if lines.silent_for(i).is_none_or(|s| s > self.grace) {
                let reason = format!("sent its motor controller no valid command for {:.1} s", self.grace.as_secs_f64());
                warn!(node = self.nodes[i].name, "{reason}");
                self.nodes[i].alive = false;
                failures.push((i as u32, reason));
                continue;
            }
            *answer = lines.command(i).map(|thrusters| ActuatorFrame { tick, thrusters, radio_sent: Vec::new(), telemetry: swarm_core::wire::Telemetry::default(), faults: Vec::new() });
        }
    }

    /// The tick's world frame, to the recorder and the radio emulator (which it wakes); returns
    /// the operator's faults, which come with the ground station's answer (a buoy's are ignored).
    fn publish(&mut self, tick: u64, sensors: Vec<Option<SensorFrame>>, answers: &mut [Option<ActuatorFrame>], failures: Vec<(u32, String)>) -> anyhow::Result<Vec<Fault>> {
        let n_buoys = self.n_buoys;
        let faults: Vec<Fault> = answers[n_buoys..].iter_mut().flatten().flat_map(|a| std::mem::take(&mut a.faults)).collect();
        let buoys = (0..n_buoys)
            .map(|i| BuoyTick {
                id: self.world.config.buoys[i].id,
                truth: self.world.hulls()[i].truth(),
                disturbance: self.world.disturbance(i),
                alive: self.nodes[i].alive,
                sensors: sensors[i].clone(),
                actuators: answers[i].clone(),
            })
            .collect();
        let frame = WorldFrame {
            tick,
            t_ns: self.world.now(),
            buoys,
            nodes: self.nodes.iter().map(|n| NodeStatus { name: n.name.clone(), radio_sent: n.radio_sent.clone(), alive: n.alive }).collect(),
            failures,
            model_wall_ns: self.model_wall_ns,
            cpu_ns: swarm_link::process::cpu_ns(),
            faults: faults.clone(),
        };
        self.model_wall_ns = 0;
        self.frames.send(&frame)?;
        self.radio_wake.notify()?;
        Ok(faults)
    }

    /// The operator's kills, restarts and GPS outages, from the next tick on (jams and
    /// partitions are the radio emulator's).
    fn apply_faults(&mut self, faults: &[Fault]) {
        let n_buoys = self.n_buoys;
        for fault in faults {
            match *fault {
                Fault::Kill { id } if (id as usize) < n_buoys && self.nodes[id as usize].alive => {
                    let reason = "killed by the operator".to_owned();
                    warn!(node = self.nodes[id as usize].name, "{reason}");
                    self.nodes[id as usize].alive = false;
                    self.carried_failures.push((id, reason));
                }
                Fault::Restart { id, rejoin_tick } if (id as usize) < n_buoys && self.nodes[id as usize].alive => {
                    info!(node = self.nodes[id as usize].name, rejoin_tick, "restarted by the operator");
                    self.nodes[id as usize].alive = false;
                    self.rejoining.insert(id as usize, (rejoin_tick, false));
                }
                Fault::GpsOutage { id, seconds } if (id as usize) < n_buoys => self.world.gps_outage(id as usize, seconds),
                _ => {}
            }
        }
    }

    /// The world's models one tick on, under each live buoy's thrust commands.
    fn advance(&mut self, answers: &[Option<ActuatorFrame>]) -> anyhow::Result<()> {
        let commands: Vec<Option<[f64; 3]>> = (0..self.n_buoys).map(|i| answers[i].as_ref().filter(|_| self.nodes[i].alive).map(|a| a.thrusters)).collect();
        let start = Instant::now();
        if let Some((tick, i)) = self.spoil_at
            && tick == self.world.tick()
        {
            self.world.spoil(i);
        }
        let advanced = self.world.advance(&commands);
        self.model_wall_ns += start.elapsed().as_nanos() as u64;
        Ok(advanced?)
    }

    /// The radio emulator accounts for this tick's traffic and delivers what is due next. It may
    /// itself wait up to one grace period for messages still in zenoh's transport; a radio
    /// emulator silent for longer than twice that is hung, and the run cannot go on.
    fn await_radio(&mut self, tick: u64) -> anyhow::Result<()> {
        let radio_deadline = Instant::now() + 2 * self.grace;
        let radio = loop {
            let left = radio_deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                anyhow::bail!("the radio emulator did not account for tick {tick} within {:.1} s", 2.0 * self.grace.as_secs_f64());
            }
            let ids = self.wake.wait(self.ipc, left)?;
            // Drain: earlier frames (the emulator's repeated "ready") may be queued first.
            let mut found = None;
            while let Some(r) = self.radio_frames.try_recv::<RadioFrame>()? {
                if r.tick == tick {
                    found = Some(r);
                }
            }
            if let Some(r) = found {
                break r;
            }
            // A control message meanwhile: its failures go into the next tick's frame.
            if ids.contains(&self.control_event()) {
                handle_control(&self.control, &mut self.nodes, &mut self.carried_failures)?;
            }
        };
        for (node, delivered) in self.nodes.iter_mut().zip(radio.delivered) {
            node.radio_delivered = delivered;
        }
        Ok(())
    }

    /// After the last tick, one more wake for the stations (the recorder among them), so that
    /// they have the last frames before the world goes away.
    fn last_wake(&mut self, tick: u64) -> anyhow::Result<()> {
        let mut pending: BTreeSet<usize> = (self.n_buoys..self.nodes.len()).filter(|i| self.nodes[*i].alive).collect();
        for i in &pending {
            let node = &self.nodes[*i];
            node.sensors.send(&SensorFrame { tick: tick + 1, t_ns: self.world.now(), gps: None, heading_rad: None, battery_fraction: 1.0, radio_delivered: node.radio_delivered.clone() })?;
            node.wake.notify()?;
        }
        let deadline = Instant::now() + self.grace;
        while !pending.is_empty() && Instant::now() < deadline {
            let ids = self.wake.wait(self.ipc, deadline.saturating_duration_since(Instant::now()))?;
            for id in ids {
                let i = id.as_value();
                if pending.contains(&i) {
                    while let Some(frame) = self.nodes[i].actuators.try_recv::<ActuatorFrame>()? {
                        if frame.tick == tick + 1 {
                            pending.remove(&i);
                        }
                    }
                }
            }
        }
        Ok(())
    }

    /// Waits until every node and the radio emulator have said they are ready. A node the
    /// orchestrator reports dead meanwhile is failed at once, with its reason; nodes that have
    /// not come up within start-up are declared failed. The radio emulator waits as long for the
    /// nodes' radios, so it gets two grace periods more before its absence is an error. Returns
    /// the failures, for the first tick's frame.
    fn join(&mut self) -> anyhow::Result<Vec<(u32, String)>> {
        let timeout = Duration::from_secs_f64(self.world.config.startup_s);
        let radio_extra = 2 * self.grace;
        let mut pending: BTreeSet<usize> = (0..self.nodes.len()).collect();
        let mut radio_ready = false;
        let mut failures = Vec::new();
        let start = Instant::now();
        let (nodes_deadline, radio_deadline) = (start + timeout, start + timeout + radio_extra);
        let mut next_sweep = start;
        loop {
            let now = Instant::now();
            if (pending.is_empty() || now >= nodes_deadline) && (radio_ready || now >= radio_deadline) {
                break;
            }
            let woken = self.wake.wait(self.ipc, Duration::from_millis(100))?;
            while let Some(r) = self.radio_frames.try_recv::<RadioFrame>()? {
                radio_ready |= r.tick == READY_TICK;
            }
            for i in handle_control(&self.control, &mut self.nodes, &mut failures)? {
                pending.remove(&i);
            }
            // A buoy on serial lines is ready once it has armed its motor controller.
            if let Some(lines) = &self.lines {
                pending.retain(|i| *i >= lines.len() || lines.silent_for(*i).is_none());
            }
            // The nodes that woke the world, and once a second everyone: a node may have said
            // ready before this listener existed. Polling every pending node at every wake-up
            // would cost a thousand polls for each of a thousand agents' ready.
            let sweep = now >= next_sweep;
            if sweep {
                next_sweep = now + Duration::from_secs(1);
            }
            let polled: Vec<usize> = if sweep { pending.iter().copied().collect() } else { woken.iter().map(|id| id.as_value()).filter(|i| pending.contains(i)).collect() };
            for i in polled {
                while let Some(frame) = self.nodes[i].actuators.try_recv::<ActuatorFrame>()? {
                    if frame.tick == READY_TICK {
                        pending.remove(&i);
                    }
                }
            }
        }
        anyhow::ensure!(radio_ready, "the radio emulator did not come up within {:.0} s", (timeout + radio_extra).as_secs_f64());
        for i in pending {
            let reason = format!("did not come up within {:.0} s", timeout.as_secs_f64());
            warn!(node = self.nodes[i].name, "{reason}");
            self.nodes[i].alive = false;
            failures.push((i as u32, reason));
        }
        Ok(failures)
    }
}

/// Applies the orchestrator's control messages; returns the nodes newly declared failed.
fn handle_control(control: &Rx, nodes: &mut [Participant], failures: &mut Vec<(u32, String)>) -> Result<Vec<usize>, LinkError> {
    let mut failed = Vec::new();
    while let Some(Control::NodeDied { id, reason }) = control.try_recv::<Control>()? {
        let i = id as usize;
        if i < nodes.len() && nodes[i].alive {
            warn!(node = nodes[i].name, "failed: {reason}");
            nodes[i].alive = false;
            failures.push((id, reason));
            failed.push(i);
        }
    }
    Ok(failed)
}
