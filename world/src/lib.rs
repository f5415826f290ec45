//! The world process: ground truth for every buoy, and the clock.
//!
//! The models come from `world-model` (hulls, wind, current, sensors, battery, the two designs,
//! the shore). [`World`] puts them together for one tick; [`run`] is the
//! lockstep loop of the tick protocol over iceoryx2 (`docs/tick-protocol.md`). Sources:
//! `docs/world-models.md`.

pub mod serial;

use std::collections::BTreeSet;
use std::time::{Duration, Instant};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use swarm_core::wire::{
    ActuatorFrame, BuoyClass, BuoyTick, Control, Disturbance, Fault, NodeStatus, READY_TICK, RadioFrame, SensorFrame, SimNanos, WorldFrame, nanos,
};
use swarm_core::{LatLon, LocalFrame, Vec2};
use swarm_link::{Ipc, IpcSettings, LinkError, Rx, Tx, Wake, WakeListener, control_event, names};
use tracing::{info, warn};

use world_model::battery::Battery;
use world_model::class::ClassParams;
use world_model::current::CurrentConfig;
use world_model::hull::{Environment, Hull};
use world_model::sensors::{Compass, CompassConfig, Gps, GpsConfig};
use world_model::{shore, wind};
use world_model::wind::{Wind, WindConfig};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BuoySetup {
    pub id: u32,
    /// Its name on the hardware link and the radio.
    pub node: String,
    pub class: BuoyClass,
    pub params: ClassParams,
    pub start_m: [f64; 2],
    pub start_heading_rad: f64,
}

/// The world's configuration, written by the orchestrator.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldConfig {
    pub ipc: IpcSettings,
    pub seed: u64,
    pub tick_s: f64,
    /// The run ends after the tick at this time.
    pub duration_s: f64,
    /// Pace simulated time at this multiple of the wall clock; none: as fast as possible.
    pub realtime_factor: Option<f64>,
    /// Wall-clock time a node may take to answer a tick before it is declared failed.
    pub grace_s: f64,
    /// Hull integration steps per tick.
    pub substeps: u32,
    pub origin: LatLon,
    pub buoys: Vec<BuoySetup>,
    /// Radio nodes that take part in the tick without hardware (the ground station).
    pub stations: Vec<String>,
    pub gps: GpsConfig,
    pub compass: CompassConfig,
    pub wind: WindConfig,
    pub current: CurrentConfig,
    /// Wall-clock time the nodes and the radio emulator have to come up.
    pub startup_s: f64,
    /// The site's water (a site file's); none: open water everywhere.
    #[serde(default)]
    pub water: Option<shore::Water>,
    /// The field build: the buoys' devices on serial lines, not the tick protocol.
    #[serde(default)]
    pub serial: Option<serial::SerialConfig>,
    /// Buoys whose agents run on other hosts: their sensor frames go to that host's bridge, one
    /// message per host per tick (`docs/tick-protocol.md`, "Beyond one host").
    #[serde(default)]
    pub remote_hosts: Vec<RemoteHost>,
}

/// A host of the run other than the world's, and the buoys (node indices) its agents are.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RemoteHost {
    pub name: String,
    pub nodes: Vec<u32>,
}

/// Ground truth and environment models, free of any transport.
pub struct World {
    pub config: WorldConfig,
    frame: LocalFrame,
    hulls: Vec<Hull>,
    gps: Vec<Gps>,
    compasses: Vec<Compass>,
    batteries: Vec<Battery>,
    /// Buoys that have run aground: they stay where they hit the shore.
    grounded: Vec<bool>,
    disturbances: Vec<Disturbance>,
    wind: Wind,
    rng: ChaCha8Rng,
    tick: u64,
}

impl World {
    pub fn new(config: WorldConfig) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
        let hulls = config
            .buoys
            .iter()
            .map(|b| Hull::new(b.params.hull, Vec2::from(b.start_m), b.start_heading_rad))
            .collect();
        // Each sensor has its own stream, so that what one does (an outage) changes no other.
        let stream = |buoy: u32, sensor: u64| config.seed ^ (u64::from(buoy) << 32) ^ (sensor << 56);
        let gps = config.buoys.iter().map(|b| Gps::new(config.gps.clone(), stream(b.id, 1))).collect();
        let compasses = config.buoys.iter().map(|b| Compass::new(config.compass, stream(b.id, 2))).collect();
        let batteries = config.buoys.iter().map(|b| Battery::full(b.params.battery)).collect();
        let wind = Wind::new(config.wind, &mut rng);
        // A buoy launched on land is aground from the start.
        let grounded = config.buoys.iter().map(|b| config.water.as_ref().is_some_and(|w| !w.contains(Vec2::from(b.start_m)))).collect();
        let mut world = Self {
            frame: LocalFrame::new(config.origin),
            disturbances: vec![Disturbance::default(); config.buoys.len()],
            rng,
            hulls,
            gps,
            compasses,
            batteries,
            grounded,
            wind,
            tick: 0,
            config,
        };
        world.update_environment();
        world
    }

    pub fn tick(&self) -> u64 {
        self.tick
    }

    pub fn now(&self) -> SimNanos {
        self.tick * nanos(self.config.tick_s)
    }

    pub fn last_tick(&self) -> u64 {
        (self.config.duration_s / self.config.tick_s).round() as u64
    }

    pub fn hulls(&self) -> &[Hull] {
        &self.hulls
    }

    /// The operator's GPS outage of buoy `i`: no fix from now for `seconds`.
    pub fn gps_outage(&mut self, i: usize, seconds: f64) {
        let now_s = swarm_core::wire::secs(self.now());
        self.gps[i].add_outage(now_s, now_s + seconds);
    }

    /// What the environment does to buoy `i` now.
    pub fn disturbance(&self, i: usize) -> Disturbance {
        self.disturbances[i]
    }

    fn water_at(&self, p: Vec2) -> Vec2 {
        self.config.current.at(p) + self.wind.surface_drift()
    }

    fn update_environment(&mut self) {
        let wind = self.wind.velocity();
        for i in 0..self.hulls.len() {
            let water = self.water_at(self.hulls[i].position);
            let d = &mut self.disturbances[i];
            d.wind_mps = [wind.x, wind.y];
            d.current_mps = [water.x, water.y];
            d.battery_fraction = self.batteries[i].fraction();
            d.battery_empty = self.batteries[i].empty();
            d.grounded = self.grounded[i];
        }
    }

    /// Sensor readings of buoy `i` at the current tick; `radio_delivered` is filled by the caller.
    pub fn sense(&mut self, i: usize) -> SensorFrame {
        let now = self.now();
        let hull = &self.hulls[i];
        let measured = self.gps[i].sample(now, hull.position, hull.velocity, &self.frame);
        let heading = self.compasses[i].read(hull.heading_rad);
        let d = &mut self.disturbances[i];
        d.gps_error_m = measured.map(|m| [m.error_m.x, m.error_m.y]);
        d.gps_outage = self.gps[i].in_outage(now);
        SensorFrame {
            tick: self.tick,
            t_ns: now,
            gps: measured.map(|m| m.fix),
            heading_rad: Some(heading),
            battery_fraction: self.batteries[i].fraction(),
            radio_delivered: Vec::new(),
        }
    }

    /// Advances every hull by one tick under its commands (none: idle). A buoy whose battery is
    /// empty gets no thrust; one whose path leaves the water stops where it meets the shore, and
    /// stays there aground.
    pub fn advance(&mut self, commands: &[Option<[f64; 3]>]) {
        let dt = self.config.tick_s;
        let wind = self.wind.velocity();
        for (i, cmd) in commands.iter().enumerate() {
            let params = self.config.buoys[i].params;
            let commands = if self.batteries[i].empty() { [0.0; 3] } else { cmd.unwrap_or([0.0; 3]) };
            let hull = &self.hulls[i];
            let env = Environment {
                current_mps: self.water_at(hull.position),
                force_n: wind::windage_force(wind, hull.velocity, params.windage_area_m2, params.windage_cd),
            };
            let thrusts = commands.map(|c| params.hull.thrust_n(c));
            self.batteries[i].drain(thrusts, dt);
            if self.grounded[i] {
                continue;
            }
            let before = self.hulls[i].position;
            self.hulls[i].step(commands, &env, dt, self.config.substeps);
            if let Some(water) = &self.config.water
                && !water.contains(self.hulls[i].position)
            {
                let hull = &mut self.hulls[i];
                hull.position = water.shoreline_on(before, hull.position);
                hull.velocity = Vec2::zeros();
                hull.yaw_rate_rad_s = 0.0;
                self.grounded[i] = true;
            }
        }
        self.wind.step(dt, &mut self.rng);
        self.tick += 1;
        self.update_environment();
    }
}

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ending {
    Completed,
    Terminated,
}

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
            tracing::warn!(pid = self.0, "the orchestrator has not finished exiting: its iceoryx2 files may be left behind");
        }
    }
}

/// The lockstep loop: one tick at a time, each closed only when every live node has answered and
/// the radio emulator has accounted for the tick's traffic.
pub fn run(config: WorldConfig) -> anyhow::Result<Ending> {
    let ipc = Ipc::new_cleaning_up(&config.ipc, "world")?;
    // Dropped before `ipc`, whose going removes what the run's dead processes left.
    let _parent = ParentGone(nix::unistd::getppid().as_raw() as u32);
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
    // Buoys on other hosts: each host's bridge gets one frame a tick with all of its buoys'.
    let mut host_of: Vec<Option<usize>> = vec![None; nodes.len()];
    let mut bridges: Vec<(Tx, Wake)> = Vec::new();
    for (h, host) in config.remote_hosts.iter().enumerate() {
        for &i in &host.nodes {
            anyhow::ensure!((i as usize) < n_buoys, "host {} is given node {i}, not a buoy of this run", host.name);
            host_of[i as usize] = Some(h);
        }
        bridges.push((ipc.publisher(&names::host_sensors(&host.name))?, ipc.notifier(&names::host_wake(&host.name))?));
    }
    let wake: WakeListener = ipc.listener(names::WORLD_WAKE)?;
    let control: Rx = ipc.subscriber(names::CONTROL)?;
    let frames: Tx = ipc.publisher(names::WORLD_FRAMES)?;
    let radio_frames: Rx = ipc.subscriber(names::RADIO_FRAMES)?;
    let radio_wake: Wake = ipc.notifier(names::RADIO_WAKE)?;
    let max_nodes = config.ipc.max_nodes;
    let grace = Duration::from_secs_f64(config.grace_s);
    let pace = config.realtime_factor;
    // The field build: the buoys' devices are served on serial lines, and the buoys take no part
    // in the barrier; their motor controllers hold what they were last told.
    let field = config.serial.is_some();
    let mut lines = match &config.serial {
        Some(s) => Some(serial::Lines::open(s, &nodes[..n_buoys].iter().map(|n| n.name.clone()).collect::<Vec<_>>(), config.seed)?),
        None => None,
    };
    let mut world = World::new(config);
    let mut carried_failures: Vec<(u32, String)>;
    let mut model_wall_ns = 0u64;
    // Buoys restarted by the operator: the tick each rejoins at, and whether its new process has
    // said it is ready.
    let mut rejoining: std::collections::BTreeMap<usize, (u64, bool)> = std::collections::BTreeMap::new();
    info!(buoys = n_buoys, last_tick = world.last_tick(), "world up, waiting for the nodes");
    match join(&ipc, &wake, &radio_frames, &control, &mut nodes, lines.as_ref(), Duration::from_secs_f64(world.config.startup_s), 2 * grace)? {
        None => return Ok(Ending::Terminated),
        Some(failed) => carried_failures = failed,
    }
    info!(alive = nodes.iter().filter(|n| n.alive).count(), "all nodes ready");
    // Paced from the first tick, not from start-up: a slow start must not be caught up on by
    // running the first ticks faster than asked.
    let mut wall_start = Instant::now();
    let start_ns = world.now();

    loop {
        let tick = world.tick();
        let span = tracing::debug_span!("tick", tick);
        let _guard = span.enter();
        if let Some(factor) = pace {
            let due = wall_start + Duration::from_secs_f64(swarm_core::wire::secs(world.now() - start_ns) / factor);
            let now = Instant::now();
            if due > now {
                std::thread::sleep(due - now);
            } else if field && now - due > Duration::from_secs_f64(world.config.tick_s / factor) {
                // Behind by more than a tick (the world was paused, or starved): in the field
                // build it does not catch up, which would burst seconds of sentences at lines
                // that carry one tick's worth a tick. Simulated time falls behind instead.
                warn!(behind_s = (now - due).as_secs_f64(), "fell behind the wall clock; not catching up on the serial lines");
                wall_start += now - due;
            }
        }
        // A restarted buoy rejoins at its tick exactly: the world waits for its new process.
        let due: Vec<usize> = rejoining.iter().filter(|(_, (at, _))| *at <= tick).map(|(i, _)| *i).collect();
        for i in due {
            let (_, mut ready) = rejoining.remove(&i).expect("due");
            // One grace period, as for any answer: the orchestrator takes a world silent for three
            // as stopped, and would end the run under a misleading reason.
            let deadline = Instant::now() + grace;
            // On serial lines only a command from now on counts: the old process may have sent
            // some before it was killed. The new one keeps its controller armed until it has the
            // GPS's time, which the world sends it only once it is back.
            if let Some(lines) = &lines {
                lines.forget(i);
            }
            while !ready {
                while let Some(frame) = nodes[i].actuators.try_recv::<ActuatorFrame>()? {
                    ready |= frame.tick == READY_TICK;
                }
                // On a serial line, ready is the motor controller armed again.
                ready |= lines.as_ref().is_some_and(|l| l.silent_for(i).is_some());
                if ready || Instant::now() >= deadline {
                    break;
                }
                match wake.wait(&ipc, Duration::from_millis(100)) {
                    Ok(ids) if ids.contains(&control_event(max_nodes)) => {
                        while let Some(Control::NodeDied { id, reason }) = control.try_recv::<Control>()? {
                            if id as usize == i {
                                carried_failures.push((id, format!("died while restarting: {reason}")));
                                break;
                            }
                        }
                    }
                    Ok(_) => {}
                    Err(LinkError::Terminated) => return Ok(Ending::Terminated),
                    Err(e) => return Err(e.into()),
                }
                if carried_failures.iter().any(|(id, _)| *id as usize == i) {
                    break;
                }
            }
            if ready {
                info!(node = nodes[i].name, "rejoined after a restart");
                nodes[i].alive = true;
            } else if !carried_failures.iter().any(|(id, _)| *id as usize == i) {
                let reason = format!("did not come back within {:.1} s of its rejoin tick", grace.as_secs_f64());
                warn!(node = nodes[i].name, "{reason}");
                carried_failures.push((i as u32, reason));
            }
        }
        let mut sensors: Vec<Option<SensorFrame>> = vec![None; nodes.len()];
        let mut batches: Vec<Vec<(u32, SensorFrame)>> = vec![Vec::new(); bridges.len()];
        for (i, node) in nodes.iter_mut().enumerate().filter(|(_, n)| n.alive) {
            let mut frame = if i < n_buoys {
                let start = Instant::now();
                let f = world.sense(i);
                model_wall_ns += start.elapsed().as_nanos() as u64;
                f
            } else {
                SensorFrame { tick, t_ns: world.now(), gps: None, heading_rad: None, battery_fraction: 1.0, radio_delivered: Vec::new() }
            };
            if let Some(lines) = lines.as_mut().filter(|_| i < n_buoys) {
                lines.tick(i, world.now(), &frame, world.disturbance(i).battery_empty);
                node.radio_delivered.clear();
                sensors[i] = Some(frame);
                continue;
            }
            frame.radio_delivered = std::mem::take(&mut node.radio_delivered);
            if let Some(h) = host_of[i] {
                batches[h].push((i as u32, frame.clone()));
                sensors[i] = Some(frame);
                continue;
            }
            node.sensors.send(&frame)?;
            node.wake.notify()?;
            sensors[i] = Some(frame);
        }
        for ((tx, wake), frames) in bridges.iter().zip(batches) {
            if !frames.is_empty() {
                tx.send(&swarm_core::wire::HostSensors { tick, frames })?;
                wake.notify()?;
            }
        }

        // Barrier: every live node answers this tick, or is declared failed.
        for node in nodes.iter_mut() {
            node.radio_sent.clear();
        }
        let mut answers: Vec<Option<ActuatorFrame>> = vec![None; nodes.len()];
        let mut pending: BTreeSet<usize> = (0..nodes.len()).filter(|i| nodes[*i].alive && !(field && *i < n_buoys)).collect();
        let mut failures = std::mem::take(&mut carried_failures);
        let deadline = Instant::now() + grace;
        while !pending.is_empty() {
            let left = deadline.saturating_duration_since(Instant::now());
            let ids = match wake.wait(&ipc, left) {
                Ok(ids) => ids,
                Err(LinkError::Terminated) => return Ok(Ending::Terminated),
                Err(e) => return Err(e.into()),
            };
            if ids.is_empty() {
                // A station is the orchestrator's own ground station and recorder: without it the
                // run can neither be commanded nor recorded, so it ends here, as failed.
                if let Some(i) = pending.iter().find(|i| **i >= n_buoys) {
                    anyhow::bail!("the station {} did not answer tick {tick} within {:.1} s", nodes[*i].name, grace.as_secs_f64());
                }
                for i in std::mem::take(&mut pending) {
                    let reason = format!("did not answer tick {tick} within {:.1} s", grace.as_secs_f64());
                    warn!(node = nodes[i].name, "{reason}");
                    nodes[i].alive = false;
                    failures.push((i as u32, reason));
                }
                break;
            }
            for id in ids {
                if id == control_event(max_nodes) {
                    for i in handle_control(&control, &mut nodes, &mut failures)? {
                        pending.remove(&i);
                    }
                } else if id.as_value() < nodes.len() {
                    let i = id.as_value();
                    while let Some(frame) = nodes[i].actuators.try_recv::<ActuatorFrame>()? {
                        if frame.tick == tick && pending.remove(&i) {
                            nodes[i].radio_sent = frame.radio_sent.clone();
                            answers[i] = Some(frame);
                        } else if frame.tick == READY_TICK
                            && let Some((_, ready)) = rejoining.get_mut(&i)
                        {
                            *ready = true;
                        }
                    }
                }
            }
        }

        // After the stations (a few milliseconds for the agents to act on this tick's sentences),
        // a buoy on serial lines answers with what its motor controller drives: the last command
        // it took. One that has sent nothing valid for a grace period has failed.
        if let Some(lines) = &lines {
            for i in 0..n_buoys {
                if !nodes[i].alive {
                    continue;
                }
                if lines.silent_for(i).is_none_or(|s| s > grace) {
                    let reason = format!("sent its motor controller no valid command for {:.1} s", grace.as_secs_f64());
                    warn!(node = nodes[i].name, "{reason}");
                    nodes[i].alive = false;
                    failures.push((i as u32, reason));
                    continue;
                }
                answers[i] = lines.command(i).map(|thrusters| ActuatorFrame {
                    tick,
                    thrusters,
                    radio_sent: Vec::new(),
                    telemetry: swarm_core::wire::Telemetry::default(),
                    faults: Vec::new(),
                });
            }
        }
        // The operator's faults come with the ground station's answer; a buoy's are ignored.
        let faults: Vec<Fault> = answers[n_buoys..].iter_mut().flatten().flat_map(|a| std::mem::take(&mut a.faults)).collect();
        let buoys = (0..n_buoys)
            .map(|i| BuoyTick {
                id: world.config.buoys[i].id,
                truth: world.hulls()[i].truth(),
                disturbance: world.disturbance(i),
                alive: nodes[i].alive,
                sensors: sensors[i].clone(),
                actuators: answers[i].clone(),
            })
            .collect();
        let frame = WorldFrame {
            tick,
            t_ns: world.now(),
            buoys,
            nodes: nodes
                .iter()
                .map(|n| NodeStatus { name: n.name.clone(), radio_sent: n.radio_sent.clone(), alive: n.alive })
                .collect(),
            failures,
            model_wall_ns,
            cpu_ns: swarm_link::process::cpu_ns(),
            faults: faults.clone(),
        };
        model_wall_ns = 0;
        frames.send(&frame)?;
        radio_wake.notify()?;
        for fault in &faults {
            match *fault {
                Fault::Kill { id } if (id as usize) < n_buoys && nodes[id as usize].alive => {
                    let reason = "killed by the operator".to_owned();
                    warn!(node = nodes[id as usize].name, "{reason}");
                    nodes[id as usize].alive = false;
                    carried_failures.push((id, reason));
                }
                Fault::Restart { id, rejoin_tick } if (id as usize) < n_buoys && nodes[id as usize].alive => {
                    info!(node = nodes[id as usize].name, rejoin_tick, "restarted by the operator");
                    nodes[id as usize].alive = false;
                    rejoining.insert(id as usize, (rejoin_tick, false));
                }
                Fault::GpsOutage { id, seconds } if (id as usize) < n_buoys => world.gps_outage(id as usize, seconds),
                _ => {}
            }
        }

        // The world moves on to the next tick while the radio emulator works (nothing of the
        // world's motion depends on the radio's frame), except after the last.
        if tick < world.last_tick() {
            let commands: Vec<Option<[f64; 3]>> =
                (0..n_buoys).map(|i| answers[i].as_ref().filter(|_| nodes[i].alive).map(|a| a.thrusters)).collect();
            let start = Instant::now();
            world.advance(&commands);
            model_wall_ns += start.elapsed().as_nanos() as u64;
        }

        // The radio emulator accounts for this tick's traffic and delivers what is due next. It
        // may itself wait up to one grace period for messages still in zenoh's transport; a radio
        // emulator silent for longer than twice that is hung, and the run cannot go on.
        let radio_deadline = Instant::now() + 2 * grace;
        let radio = loop {
            let left = radio_deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                anyhow::bail!("the radio emulator did not account for tick {tick} within {:.1} s", 2.0 * grace.as_secs_f64());
            }
            match wake.wait(&ipc, left) {
                Ok(ids) => {
                    // Drain: earlier frames (the emulator's repeated "ready") may be queued first.
                    let mut found = None;
                    while let Some(r) = radio_frames.try_recv::<RadioFrame>()? {
                        if r.tick == tick {
                            found = Some(r);
                        }
                    }
                    if let Some(r) = found {
                        break r;
                    }
                    // A control message meanwhile: its failures go into the next tick's frame.
                    if ids.contains(&control_event(max_nodes)) {
                        handle_control(&control, &mut nodes, &mut carried_failures)?;
                    }
                }
                Err(LinkError::Terminated) => return Ok(Ending::Terminated),
                Err(e) => return Err(e.into()),
            }
        };
        for (node, delivered) in nodes.iter_mut().zip(radio.delivered) {
            node.radio_delivered = delivered;
        }

        if tick >= world.last_tick() {
            // One more wake for the stations (the recorder among them), so that they have the
            // last frames before the world goes away.
            let mut pending: BTreeSet<usize> = (n_buoys..nodes.len()).filter(|i| nodes[*i].alive).collect();
            for i in &pending {
                let node = &nodes[*i];
                node.sensors.send(&SensorFrame {
                    tick: tick + 1,
                    t_ns: world.now(),
                    gps: None,
                    heading_rad: None,
                    battery_fraction: 1.0,
                    radio_delivered: node.radio_delivered.clone(),
                })?;
                node.wake.notify()?;
            }
            let deadline = Instant::now() + grace;
            while !pending.is_empty() && Instant::now() < deadline {
                let ids = match wake.wait(&ipc, deadline.saturating_duration_since(Instant::now())) {
                    Ok(ids) => ids,
                    Err(LinkError::Terminated) => return Ok(Ending::Terminated),
                    Err(e) => return Err(e.into()),
                };
                for id in ids {
                    let i = id.as_value();
                    if pending.contains(&i) {
                        while let Some(frame) = nodes[i].actuators.try_recv::<ActuatorFrame>()? {
                            if frame.tick == tick + 1 {
                                pending.remove(&i);
                            }
                        }
                    }
                }
            }
            info!("run complete");
            return Ok(Ending::Completed);
        }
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

/// Waits until every node and the radio emulator have said they are ready. A node the
/// orchestrator reports dead meanwhile is failed at once, with its reason; nodes that have not
/// come up by `timeout` are declared failed. The radio emulator waits as long for the nodes'
/// radios, so it gets `timeout + radio_extra` before its absence is an error. `None`: terminated.
#[allow(clippy::too_many_arguments)]
fn join(
    ipc: &Ipc,
    wake: &WakeListener,
    radio_frames: &Rx,
    control: &Rx,
    nodes: &mut [Participant],
    lines: Option<&serial::Lines>,
    timeout: Duration,
    radio_extra: Duration,
) -> anyhow::Result<Option<Vec<(u32, String)>>> {
    let mut pending: BTreeSet<usize> = (0..nodes.len()).collect();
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
        let woken = match wake.wait(ipc, Duration::from_millis(100)) {
            Ok(ids) => ids,
            Err(LinkError::Terminated) => return Ok(None),
            Err(e) => return Err(e.into()),
        };
        while let Some(r) = radio_frames.try_recv::<RadioFrame>()? {
            radio_ready |= r.tick == READY_TICK;
        }
        for i in handle_control(control, nodes, &mut failures)? {
            pending.remove(&i);
        }
        // A buoy on serial lines is ready once it has armed its motor controller.
        if let Some(lines) = lines {
            pending.retain(|i| *i >= lines.len() || lines.silent_for(*i).is_none());
        }
        // The nodes that woke the world, and once a second everyone: a node may have said ready
        // before this listener existed. Polling every pending node at every wake-up would cost
        // a thousand polls for each of a thousand agents' ready.
        let sweep = now >= next_sweep;
        if sweep {
            next_sweep = now + Duration::from_secs(1);
        }
        let polled: Vec<usize> = if sweep { pending.iter().copied().collect() } else { woken.iter().map(|id| id.as_value()).filter(|i| pending.contains(i)).collect() };
        for i in polled {
            while let Some(frame) = nodes[i].actuators.try_recv::<ActuatorFrame>()? {
                if frame.tick == READY_TICK {
                    pending.remove(&i);
                }
            }
        }
    }
    anyhow::ensure!(radio_ready, "the radio emulator did not come up within {:.0} s", (timeout + radio_extra).as_secs_f64());
    for i in pending {
        let reason = format!("did not come up within {:.0} s", timeout.as_secs_f64());
        warn!(node = nodes[i].name, "{reason}");
        nodes[i].alive = false;
        failures.push((i as u32, reason));
    }
    Ok(Some(failures))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config(battery_wh: f64) -> WorldConfig {
        let mut params = ClassParams::of(BuoyClass::V2);
        params.battery.capacity_wh = battery_wh;
        WorldConfig {
            ipc: IpcSettings { prefix: "unused_".into(), run_id: "unused".into(), root_dir: "/nonexistent".into(), max_nodes: 2 },
            seed: 1,
            tick_s: 0.1,
            duration_s: 100.0,
            realtime_factor: None,
            grace_s: 1.0,
            substeps: 10,
            origin: LatLon { lat_deg: 1.34, lon_deg: 103.93 },
            buoys: vec![BuoySetup { id: 0, node: "b0".into(), class: BuoyClass::V2, params, start_m: [0.0, 0.0], start_heading_rad: 0.0 }],
            stations: vec![],
            gps: GpsConfig::perfect(10.0),
            compass: CompassConfig { bias_rad: 0.0, noise_rad: 0.0 },
            wind: WindConfig::default(),
            current: CurrentConfig::default(),
            startup_s: 1.0,
            water: None,
            serial: None,
            remote_hosts: Vec::new(),
        }
    }

    #[test]
    fn an_empty_battery_stops_the_thrusters_and_says_so() {
        // 0.01 Wh is 36 J: about a second and a half of full thrust.
        let mut world = World::new(config(0.01));
        // Full thrust along body x without torque: the others at half thrust (command 0.5^(1/2)).
        let full = Some([1.0, -std::f64::consts::FRAC_1_SQRT_2, -std::f64::consts::FRAC_1_SQRT_2]);
        for _ in 0..20 {
            world.advance(&[full]);
        }
        let d = world.disturbance(0);
        assert!(d.battery_empty && d.battery_fraction == 0.0, "{d:?}");
        assert_eq!(world.sense(0).battery_fraction, 0.0);
        let moving = world.hulls()[0].velocity.norm();
        assert!(moving > 0.1, "it had been thrusting: {moving}");
        for _ in 0..300 {
            world.advance(&[full]);
        }
        let coasting = world.hulls()[0].velocity.norm();
        assert!(coasting < 0.02, "commands must do nothing once empty: {coasting} m/s");
        // With charge left the same commands keep it going.
        let mut charged = World::new(config(100.0));
        for _ in 0..320 {
            charged.advance(&[full]);
        }
        assert!(charged.hulls()[0].velocity.norm() > 1.0 && !charged.disturbance(0).battery_empty);
    }

    #[test]
    fn a_buoy_driven_onto_the_shore_stays_at_the_shoreline() {
        // The shore 5 m east of the buoy, which heads east at full thrust.
        let mut with_shore = config(100.0);
        with_shore.water = Some(shore::Water::new(vec![shore::WaterBody {
            outline_m: vec![[-50.0, -50.0], [5.0, -50.0], [5.0, 50.0], [-50.0, 50.0], [-50.0, -50.0]],
            islands_m: vec![],
        }]));
        let mut world = World::new(with_shore);
        let full = Some([1.0, -std::f64::consts::FRAC_1_SQRT_2, -std::f64::consts::FRAC_1_SQRT_2]);
        let mut aground_at = None;
        for k in 0..200 {
            world.advance(&[full]);
            if aground_at.is_none() && world.disturbance(0).grounded {
                aground_at = Some((k, world.hulls()[0].position));
            }
        }
        let (k, p) = aground_at.expect("it must run aground");
        assert!(k > 5, "v2 needs more than half a second to cover 5 m: tick {k}");
        assert!(p.x < 5.0 && p.x > 4.98 && p.y.abs() < 0.5, "at the shoreline: {p}");
        assert_eq!(world.hulls()[0].position, p, "it must not move once aground");
        assert_eq!(world.hulls()[0].velocity.norm(), 0.0);
        // Without the shore it goes on.
        let mut open = World::new(config(100.0));
        for _ in 0..200 {
            open.advance(&[full]);
        }
        assert!(open.hulls()[0].position.x > 10.0 && !open.disturbance(0).grounded);
    }
}
