//! The run's recording, `run.mcap`, and the figures of its summary.
//!
//! Protobuf messages, each channel with its real schema ([`crate::record`]), in zstd-compressed
//! chunks; `/scene` uses Foxglove's own `foxglove.SceneUpdate` so the 3D panel shows the buoys
//! and the target area (redrawn only when it has moved). Log times are simulated time. The file
//! is flushed (chunk closed) about once a second of wall time, so a run that is killed still
//! leaves a file readable up to the last flush. At the `truth` level only `/truth`, `/events`
//! and `/metrics` are written; the summary's figures are the same at every level.

use std::collections::{BTreeMap, BTreeSet};
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::Context;
use foxglove::Encode;
use foxglove::messages::{Color, LinePrimitive, Point3, Pose, Quaternion, SceneEntity, SceneUpdate, SpherePrimitive, Timestamp, Vector3};
use sha2::{Digest, Sha256};
use swarm_core::wire::{Fate, RadioFrame, SimNanos, WorldFrame, secs};
use swarm_core::{Area, TargetSpec, Vec2};

use swarm_analysis::metrics::MetricArea;
use crate::record::{self, Event};
use swarm_scenario::RecordLevel;

/// Per-buoy figures for the summary.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct BuoyStats {
    pub id: u32,
    pub node: String,
    pub class: String,
    pub failed: bool,
    pub failure: Option<String>,
    /// From the buoy's telemetry: null where it reported none (the field build has no channel
    /// for it, and a buoy that never answered said nothing).
    pub beacons_received: Option<u64>,
    pub neighbours_heard: Option<u32>,
    pub mission_seq: Option<u64>,
    pub final_position_m: [f64; 2],
    pub inside_area_at_end: bool,
    /// Distinct buoys the radio delivered a beacon from.
    pub beacon_senders_delivered: usize,
    pub battery_fraction_end: f64,
    pub battery_empty: bool,
    /// When it ran aground on the site's shore, simulated seconds (null: it did not).
    pub grounded_s: Option<f64>,
    /// Times the operator restarted it (`orchestrator ctl RUN restart bN`).
    pub restarts: u32,
    /// Radio messages the buoy dropped, by reason (`docs/security.md`).
    pub messages_rejected: BTreeMap<String, u64>,
}

/// The radio's figures over the whole run. Counts are per reception (one transmission, one
/// receiver), except `messages_sent` and `relays_sent`.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct RadioStats {
    /// Messages the nodes sent (not counting mesh relays).
    pub messages_sent: u64,
    pub relays_sent: u64,
    pub messages_delivered: u64,
    pub messages_dropped: u64,
    pub dropped_out_of_range: u64,
    pub dropped_lost: u64,
    pub dropped_receiver_down: u64,
    pub dropped_by_reason: BTreeMap<String, u64>,
    /// Receptions of a message a node already had (through a relay), suppressed.
    pub duplicates: u64,
    #[serde(skip)]
    pub latency_sum_s: f64,
    pub latency_max_s: f64,
}

/// Radio messages dropped, wherever they were stopped: by the buoys' own checks, or by the radio
/// emulator before anyone heard them.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct MessagesRejected {
    pub total: u64,
    pub by_reason: BTreeMap<String, u64>,
    /// Dropped by a buoy (or the ground station, `gs`), per node and reason.
    pub by_buoy: BTreeMap<String, BTreeMap<String, u64>>,
    /// Refused by the radio emulator, per node whose namespace it came in (`unknown` for none of
    /// the run's) and reason.
    pub at_emulator: BTreeMap<String, BTreeMap<String, u64>>,
}

impl MessagesRejected {
    pub(crate) fn add(&mut self, place: fn(&mut Self) -> &mut BTreeMap<String, BTreeMap<String, u64>>, who: &str, why: &str, n: u64) {
        self.total += n;
        *self.by_reason.entry(why.to_owned()).or_default() += n;
        *place(self).entry(who.to_owned()).or_default().entry(why.to_owned()).or_default() += n;
    }
}

#[derive(Debug, Clone, Copy, Default)]
struct RadioSecond {
    delivered: u64,
    considered: u64,
    beacon_delivered: u64,
    beacon_considered: u64,
    latency_sum_s: f64,
}

/// Sums over `[from_s, until_s)` of simulated time: of the metric samples, and of the receptions
/// (by the simulated second of their tick).
#[derive(Debug, Clone, Copy)]
struct Window {
    from_s: f64,
    until_s: f64,
    p_t_sum: f64,
    p_c_sum: f64,
    samples: u64,
    radio: RadioSecond,
}

impl Window {
    fn covers(&self, t_s: f64) -> bool {
        t_s >= self.from_s && t_s < self.until_s
    }
}

/// A process's CPU time (ns) at the first and the latest tick it reported.
#[derive(Debug, Clone, Copy, Default)]
struct CpuSpan {
    first: Option<(u64, u64)>,
    last: (u64, u64),
}

impl CpuSpan {
    /// At `tick`, the process had used `cpu_ns` (0: it did not say; the field build's agents
    /// have no channel to).
    fn see(&mut self, tick: u64, cpu_ns: u64) {
        if cpu_ns == 0 {
            return;
        }
        self.first.get_or_insert((tick, cpu_ns));
        self.last = (tick, cpu_ns);
    }

    /// Mean CPU per tick between the first and the latest report, ms.
    fn ms_per_tick(&self) -> Option<f64> {
        let (t0, c0) = self.first?;
        let (t1, c1) = self.last;
        (t1 > t0).then(|| c1.saturating_sub(c0) as f64 * 1e-6 / (t1 - t0) as f64)
    }
}

/// Where a tick's CPU time went, ms per tick, between the first and the last tick recorded.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct CpuPerTick {
    /// Every agent process together, and the mean of one.
    pub agents: f64,
    pub agent_mean: f64,
    pub world: f64,
    /// The radio emulator, its zenoh router's threads included.
    pub radio_emulator: f64,
    /// The orchestrator: recorder, ground station, supervision.
    pub orchestrator: f64,
    pub total: f64,
}

#[derive(Debug, Clone, Copy, Default)]
struct LinkWindow {
    delivered: u64,
    dropped: u64,
    latency_sum_s: f64,
}

pub struct Recorder {
    writer: mcap::Writer<BufWriter<File>>,
    channels: BTreeMap<String, u16>,
    schemas: BTreeMap<String, u16>,
    /// Each buoy's channel ids, by [`BuoyTopic`], once written: no topic string is made per message.
    buoy_channels: Vec<[Option<u16>; BuoyTopic::ALL.len()]>,
    level: RecordLevel,
    /// The boundary last drawn on `/scene`, to redraw it only when it moves.
    drawn_area: Vec<Vec2>,
    /// The site's shorelines, drawn on the first `/scene` (then taken).
    shore: Option<world_model::shore::Water>,
    /// The buoys report their telemetry (not in the field build).
    telemetry: bool,
    /// The live view, which gets every message the recording does.
    live: Option<crate::live::Live>,
    /// Each channel's own message counter (by channel id), as a publisher numbers its messages:
    /// a gap in one channel's numbers shows a lost message, and a counter that steps by one per
    /// channel costs zstd about half of what one counter across all channels does (4 % of the
    /// recording, measured).
    sequences: Vec<u32>,
    last_flush: Instant,
    digest: Sha256,
    /// World frames recorded.
    pub ticks: u64,
    /// Ticks missing from the recording, as `[from, to)` ranges: never, unless something upstream
    /// lost frames; the run then says so.
    pub gaps: Vec<(u64, u64)>,
    next_tick: u64,
    pub last_t_ns: SimNanos,
    /// Wall-clock time the world spent in its models, summed over the ticks.
    pub world_model_wall_ns: u64,
    /// Wall-clock time of the first and the latest tick recorded.
    pub first_tick_at: Option<Instant>,
    pub last_tick_at: Option<Instant>,
    /// The mission plan: (start, area) of each leg.
    legs: Vec<(SimNanos, TargetSpec)>,
    /// The areas in force over the run, by start: the plan's legs and the operator's areas.
    in_force: Vec<(SimNanos, TargetSpec)>,
    /// Speed trial: the course length, and per leg and buoy the start position and finish time.
    course_m: Option<f64>,
    trial: Vec<Vec<(Vec2, Option<f64>)>>,
    battery_empty: Vec<bool>,
    metrics_every_ns: SimNanos,
    next_metrics_ns: SimNanos,
    sensing_radius_m: f64,
    /// Running sums over every window of simulated time the run will be asked about (the
    /// expectations', the summary's), so that a day-long soak keeps no series in memory.
    windows: Vec<Window>,
    /// The first and the latest `(t_s, P_T, P_C)` sample.
    pub first_metrics: Option<(f64, f64, f64)>,
    pub last_metrics: Option<(f64, f64, f64)>,
    pub buoys: Vec<BuoyStats>,
    pub radio: RadioStats,
    beacon_senders: Vec<BTreeSet<String>>,
    links: BTreeMap<(u32, u32), LinkWindow>,
    /// Receptions since the last `/metrics` sample, for its delivery ratio.
    radio_since_metrics: RadioSecond,
    /// Radio node names by index: the buoys, then the ground station.
    node_names: Vec<String>,
    next_links_ns: SimNanos,
    /// Wall-clock time the radio emulator spent on its ticks, summed.
    pub radio_work_ns: u64,
    /// The end of the last partition, and the first tick from then on at which every live buoy
    /// knew every other live buoy.
    heal_s: Option<f64>,
    reconnected_s: Option<f64>,
    cpu_world: CpuSpan,
    cpu_radio: CpuSpan,
    cpu_orchestrator: CpuSpan,
    cpu_agents: Vec<CpuSpan>,
    /// What each buoy said it had dropped, as of its latest telemetry.
    rejected_by_buoy: Vec<swarm_core::auth::Rejections>,
    pub rejected: MessagesRejected,
}

impl Recorder {
    pub fn create(
        path: &Path,
        scenario_text: &str,
        legs: Vec<(SimNanos, TargetSpec)>,
        course_m: Option<f64>,
        metrics_hz: f64,
        sensing_radius_m: f64,
        buoys: Vec<BuoyStats>,
        windows: &[(f64, f64)],
        heal_s: Option<f64>,
        level: RecordLevel,
    ) -> anyhow::Result<Self> {
        let file = File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
        let mut writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            // Large chunks, without per-chunk message indexes (optional in MCAP: a reader finds a
            // message in a chunk by reading it): the writer keeps every chunk's index entry until
            // the end, for the file's summary, and with a message-index offset per channel in
            // each, a six-hour soak grew the orchestrator by a tenth. A flush still closes the
            // chunk every second of wall time.
            .chunk_size(Some(4 << 20))
            .emit_message_indexes(false)
            .profile("")
            .create(BufWriter::new(file))?;
        writer.write_metadata(&mcap::records::Metadata {
            name: "scenario".into(),
            metadata: BTreeMap::from([("scenario.toml".to_owned(), scenario_text.to_owned())]),
        })?;
        let n = buoys.len();
        let node_names = buoys.iter().map(|b| b.node.clone()).chain(["gs".to_owned()]).collect();
        Ok(Self {
            writer,
            channels: BTreeMap::new(),
            schemas: BTreeMap::new(),
            buoy_channels: vec![[None; BuoyTopic::ALL.len()]; n],
            level,
            drawn_area: Vec::new(),
            shore: None,
            telemetry: true,
            live: None,
            sequences: Vec::new(),
            last_flush: Instant::now(),
            digest: Sha256::new(),
            ticks: 0,
            gaps: Vec::new(),
            next_tick: 0,
            last_t_ns: 0,
            world_model_wall_ns: 0,
            first_tick_at: None,
            last_tick_at: None,
            trial: Vec::new(),
            battery_empty: vec![false; n],
            in_force: legs.clone(),
            legs,
            course_m,
            metrics_every_ns: swarm_core::wire::nanos(1.0 / metrics_hz),
            next_metrics_ns: 0,
            sensing_radius_m,
            windows: windows
                .iter()
                .map(|&(from_s, until_s)| Window { from_s, until_s, p_t_sum: 0.0, p_c_sum: 0.0, samples: 0, radio: RadioSecond::default() })
                .collect(),
            first_metrics: None,
            last_metrics: None,
            buoys,
            radio: RadioStats::default(),
            beacon_senders: vec![BTreeSet::new(); n],
            links: BTreeMap::new(),
            radio_since_metrics: RadioSecond::default(),
            node_names,
            next_links_ns: 0,
            radio_work_ns: 0,
            heal_s,
            reconnected_s: None,
            rejected_by_buoy: vec![Default::default(); n],
            cpu_world: CpuSpan::default(),
            cpu_radio: CpuSpan::default(),
            cpu_orchestrator: CpuSpan::default(),
            cpu_agents: vec![CpuSpan::default(); n],
            rejected: MessagesRejected::default(),
        })
    }

    /// The buoys' answers carry no telemetry (the field build): their telemetry channels are not
    /// written, and the summary's figures from it are null, not zero.
    pub fn without_telemetry(mut self) -> Self {
        self.telemetry = false;
        self
    }

    /// Draws the site's shorelines on `/scene` (entity `shore`), once, with the first tick.
    pub fn with_shore(mut self, water: Option<world_model::shore::Water>) -> Self {
        self.shore = water;
        self
    }

    /// Mirrors the recording to a live view (`--live`).
    pub fn with_live(mut self, live: Option<crate::live::Live>) -> Self {
        self.live = live;
        self
    }

    fn write<T: Encode>(&mut self, topic: &str, t_ns: SimNanos, value: &T) -> anyhow::Result<()> {
        let channel = match self.channels.get(topic) {
            Some(c) => *c,
            None => self.add_channel::<T>(topic)?,
        };
        self.write_to(channel, t_ns, value)
    }

    /// Writes on one of a buoy's own channels, `/bN/<topic>`.
    fn write_buoy<T: Encode>(&mut self, id: usize, topic: BuoyTopic, t_ns: SimNanos, value: &T) -> anyhow::Result<()> {
        let channel = match self.buoy_channels[id][topic as usize] {
            Some(c) => c,
            None => {
                let c = self.add_channel::<T>(&format!("/{}/{}", self.buoys[id].node, topic.name()))?;
                self.buoy_channels[id][topic as usize] = Some(c);
                c
            }
        };
        self.write_to(channel, t_ns, value)
    }

    fn add_channel<T: Encode>(&mut self, topic: &str) -> anyhow::Result<u16> {
        let (name, encoding, data) = record::schema_of::<T>();
        let schema_id = match self.schemas.get(&name) {
            Some(s) => *s,
            None => {
                let id = self.writer.add_schema(&name, &encoding, &data)?;
                self.schemas.insert(name.clone(), id);
                id
            }
        };
        let id = self.writer.add_channel(schema_id, topic, "protobuf", &BTreeMap::new())?;
        self.channels.insert(topic.to_owned(), id);
        if let Some(live) = &mut self.live {
            live.add_channel(id, topic, &name, &encoding, &data)?;
        }
        Ok(id)
    }

    fn write_to<T: Encode>(&mut self, channel: u16, t_ns: SimNanos, value: &T) -> anyhow::Result<()> {
        let index = channel as usize;
        if index >= self.sequences.len() {
            self.sequences.resize(index + 1, 0);
        }
        self.sequences[index] += 1;
        let header = mcap::records::MessageHeader { channel_id: channel, sequence: self.sequences[index], log_time: t_ns, publish_time: t_ns };
        let bytes = record::encode(value);
        self.writer.write_to_known_channel(&header, &bytes)?;
        if let Some(live) = &self.live {
            live.log(channel, t_ns, &bytes);
        }
        Ok(())
    }

    fn event(&mut self, t_ns: SimNanos, event: Event) -> anyhow::Result<()> {
        self.write("/events", t_ns, &event)
    }

    /// Whether the per-buoy, scene and radio channels are written.
    fn detailed(&self) -> bool {
        self.level == RecordLevel::Everything
    }

    /// The leg of the plan in force at `t_ns`.
    fn leg_at(&self, t_ns: SimNanos) -> usize {
        self.legs.iter().rposition(|(start, _)| *start <= t_ns).unwrap_or(0)
    }

    /// The area at simulated time `t_ns`, in its leg's mission time.
    fn area_at(&self, t_ns: SimNanos) -> Area {
        let k = self.in_force.iter().rposition(|(start, _)| *start <= t_ns).unwrap_or(0);
        let (start, target) = &self.in_force[k];
        target.at(secs(t_ns.saturating_sub(*start)))
    }

    /// An operator's command, taken by the ground station at `t_ns`: on `/events`, and a new area
    /// in force for the metrics and the scene.
    pub fn operator(&mut self, t_ns: SimNanos, entry: &swarm_scenario::operator::OperatorEntry, area: Option<(SimNanos, TargetSpec)>) -> anyhow::Result<()> {
        if let Some((start, target)) = area {
            let at = self.in_force.iter().rposition(|(s, _)| *s <= start).map_or(0, |k| k + 1);
            self.in_force.insert(at, (start, target));
        }
        self.event(t_ns, Event { event: "operator".into(), node: entry.buoy.clone(), reason: Some(entry.describe()), ..Default::default() })
    }

    /// Speed trial: each leg is a course towards its area's centre; a buoy finishes when it has
    /// covered `course_m` in that direction from where the leg found it.
    fn trial(&mut self, frame: &WorldFrame) {
        let Some(course) = self.course_m else { return };
        let t = frame.t_ns;
        let leg = self.leg_at(t);
        if t < self.legs[leg].0 {
            return;
        }
        while self.trial.len() <= leg {
            let starts = frame.buoys.iter().map(|b| (Vec2::from(b.truth.position_m), None)).collect();
            self.trial.push(starts);
        }
        let (start_ns, target) = &self.legs[leg];
        let centre = target.at(0.0).boundary(64).iter().fold(Vec2::zeros(), |a, p| a + p) / 64.0;
        for (b, (from, done)) in frame.buoys.iter().zip(self.trial[leg].iter_mut()) {
            let along = (centre - *from).try_normalize(1e-9).unwrap_or_else(Vec2::zeros);
            if done.is_none() && (Vec2::from(b.truth.position_m) - *from).dot(&along) >= course {
                *done = Some(secs(t - start_ns));
            }
        }
    }

    /// Per leg, per buoy: seconds over the course, `None` for did not finish.
    pub fn trial_times(&self) -> Vec<Vec<Option<f64>>> {
        self.trial.iter().map(|leg| leg.iter().map(|(_, t)| *t).collect()).collect()
    }

    pub fn world(&mut self, frame: &WorldFrame) -> anyhow::Result<()> {
        let t = frame.t_ns;
        if self.ticks == 0 {
            // The event log opens with the run: a live view's event panel has its channel at once.
            self.event(t, Event { event: "started".into(), count: Some(frame.buoys.len() as u64), ..Default::default() })?;
        }
        if frame.tick != self.next_tick {
            self.gaps.push((self.next_tick, frame.tick));
            let missing = Event { event: "recording_gap".into(), from_tick: Some(self.next_tick), to_tick: Some(frame.tick), ..Default::default() };
            self.event(t, missing)?;
        }
        self.next_tick = frame.tick + 1;
        self.ticks += 1;
        self.last_t_ns = t;
        if let Some(live) = &mut self.live {
            live.world(frame);
        }
        for fault in &frame.faults {
            if let swarm_core::wire::Fault::Restart { id, .. } = fault
                && let Some(b) = self.buoys.get_mut(*id as usize)
            {
                b.restarts += 1;
            }
        }
        self.world_model_wall_ns += frame.model_wall_ns;
        self.cpu_world.see(frame.tick, frame.cpu_ns);
        self.cpu_orchestrator.see(frame.tick, swarm_link::process::cpu_ns());
        let now = Instant::now();
        self.first_tick_at.get_or_insert(now);
        self.last_tick_at = Some(now);
        self.digest.update(frame.tick.to_le_bytes());
        for b in &frame.buoys {
            self.digest.update(b.id.to_le_bytes());
            for v in [b.truth.position_m[0], b.truth.position_m[1], b.truth.velocity_mps[0], b.truth.velocity_mps[1], b.truth.heading_rad, b.truth.yaw_rate_rad_s] {
                self.digest.update(v.to_le_bytes());
            }
        }
        let buoys = frame
            .buoys
            .iter()
            .map(|b| record::BuoyTruth {
                id: b.id,
                alive: b.alive,
                x: b.truth.position_m[0],
                y: b.truth.position_m[1],
                vx: b.truth.velocity_mps[0],
                vy: b.truth.velocity_mps[1],
                heading_rad: b.truth.heading_rad,
            })
            .collect();
        self.write("/truth", t, &record::Truth { tick: frame.tick, t_s: secs(t), buoys })?;
        for b in &frame.buoys {
            self.buoy(b, t)?;
        }
        self.trial(frame);
        self.track_reconnection(frame);
        for (index, reason) in &frame.failures {
            let node = match self.buoys.get_mut(*index as usize) {
                Some(stats) => {
                    stats.failed = true;
                    stats.failure = Some(reason.clone());
                    stats.node.clone()
                }
                None => format!("node{index}"),
            };
            self.event(t, Event { event: "failed".into(), node: Some(node), reason: Some(reason.clone()), ..Default::default() })?;
        }
        if self.detailed() {
            self.scene(frame)?;
        }
        if t >= self.next_metrics_ns {
            self.sample_metrics(frame)?;
        }
        if self.last_flush.elapsed() > Duration::from_secs(1) {
            self.writer.flush()?;
            self.last_flush = Instant::now();
        }
        Ok(())
    }

    /// One buoy's share of a world frame: its topics, what it said it dropped, its figures for
    /// the summary, an empty battery.
    fn buoy(&mut self, b: &swarm_core::wire::BuoyTick, t: SimNanos) -> anyhow::Result<()> {
        let id = b.id as usize;
        let node = self.buoys[id].node.clone();
        let detailed = self.detailed();
        if let Some(s) = b.sensors.as_ref().filter(|_| detailed) {
            let gps = s.gps.map(|g| record::Gps { lat_deg: g.position.lat_deg, lon_deg: g.position.lon_deg, quality: format!("{:?}", g.quality) });
            self.write_buoy(id, BuoyTopic::Sensors, t, &record::Sensors { gps, heading_rad: s.heading_rad, battery: s.battery_fraction })?;
        }
        if let Some(a) = &b.actuators {
            if detailed {
                let m = &a.telemetry;
                let telemetry = record::Telemetry {
                    estimate_m: m.estimate_m.map(Vec::from).unwrap_or_default(),
                    desired_velocity_mps: m.desired_velocity_mps.to_vec(),
                    neighbours: m.neighbours,
                    neighbours_heard: m.neighbours_heard,
                    beacons_received: m.beacons_received,
                    mission_seq: m.mission_seq,
                    rejected: m.rejected.by_reason().filter(|(_, n)| *n > 0).map(|(why, count)| record::Count { reason: why.name().into(), count }).collect(),
                };
                self.write_buoy(id, BuoyTopic::Thrusters, t, &record::Thrusters { commands: a.thrusters.to_vec() })?;
                if self.telemetry {
                    self.write_buoy(id, BuoyTopic::Telemetry, t, &telemetry)?;
                }
            }
            self.cpu_agents[b.id as usize].see(a.tick, a.telemetry.cpu_ns);
            if self.telemetry {
                let now = a.telemetry.rejected;
                let before = std::mem::replace(&mut self.rejected_by_buoy[b.id as usize], now);
                for ((why, n), (_, m)) in now.by_reason().zip(before.by_reason()).filter(|((_, n), (_, m))| n > m) {
                    self.rejected.add(|r| &mut r.by_buoy, &node, why.name(), n - m);
                    let event = Event { event: "rejected".into(), node: Some(node.clone()), reason: Some(why.name().into()), count: Some(n - m), ..Default::default() };
                    self.event(t, event)?;
                }
                let stats = &mut self.buoys[b.id as usize];
                stats.beacons_received = Some(a.telemetry.beacons_received);
                stats.neighbours_heard = Some(a.telemetry.neighbours_heard);
                stats.mission_seq = a.telemetry.mission_seq;
            }
        }
        let d = &b.disturbance;
        if detailed {
            let disturbance = record::Disturbance {
                wind_mps: d.wind_mps.to_vec(),
                current_mps: d.current_mps.to_vec(),
                gps_error_m: d.gps_error_m.map(Vec::from).unwrap_or_default(),
                gps_outage: d.gps_outage,
                battery_fraction: d.battery_fraction,
                battery_empty: d.battery_empty,
                grounded: d.grounded,
            };
            self.write_buoy(id, BuoyTopic::Disturbance, t, &disturbance)?;
        }
        if d.battery_empty && !self.battery_empty[b.id as usize] {
            self.battery_empty[b.id as usize] = true;
            self.event(t, Event { event: "battery_empty".into(), node: Some(node.clone()), ..Default::default() })?;
        }
        if d.grounded && self.buoys[b.id as usize].grounded_s.is_none() {
            self.buoys[b.id as usize].grounded_s = Some(secs(t));
            self.event(t, Event { event: "grounded".into(), node: Some(node), ..Default::default() })?;
        }
        let stats = &mut self.buoys[b.id as usize];
        stats.final_position_m = b.truth.position_m;
        stats.battery_fraction_end = d.battery_fraction;
        stats.battery_empty |= d.battery_empty;
        Ok(())
    }

    /// After the last partition heals: the first tick at which every live buoy knows every other.
    fn track_reconnection(&mut self, frame: &WorldFrame) {
        let t = frame.t_ns;
        let alive = frame.buoys.iter().filter(|b| b.alive).count() as u32;
        let knows_all = frame
            .buoys
            .iter()
            .filter(|b| b.alive)
            .all(|b| b.actuators.as_ref().is_some_and(|a| a.telemetry.neighbours + 1 >= alive));
        if let Some(heal) = self.heal_s
            && self.reconnected_s.is_none()
            && knows_all
            && secs(t) >= heal
        {
            self.reconnected_s = Some(secs(t));
        }
    }

    /// `P_T` and `P_C` of the live buoys now: on `/metrics`, and into every window that covers it.
    fn sample_metrics(&mut self, frame: &WorldFrame) -> anyhow::Result<()> {
        let t = frame.t_ns;
        self.next_metrics_ns = t + self.metrics_every_ns;
        let positions: Vec<Vec2> = frame.buoys.iter().filter(|b| b.alive).map(|b| Vec2::from(b.truth.position_m)).collect();
        let perf = MetricArea::new(&self.area_at(t)).performance(&positions, self.sensing_radius_m);
        let sample = (secs(t), perf.p_t, perf.p_c);
        self.first_metrics.get_or_insert(sample);
        self.last_metrics = Some(sample);
        for w in self.windows.iter_mut().filter(|w| w.covers(sample.0)) {
            w.p_t_sum += perf.p_t;
            w.p_c_sum += perf.p_c;
            w.samples += 1;
        }
        let radio = std::mem::take(&mut self.radio_since_metrics);
        let delivery_ratio = (radio.considered > 0).then(|| radio.delivered as f64 / radio.considered as f64);
        self.write("/metrics", t, &record::Metrics { p_t: perf.p_t, p_c: perf.p_c, alive: positions.len() as u32, delivery_ratio })?;
        Ok(())
    }

    /// `/scene`: the buoys every tick (entity `buoys`); the target area (entity `area`, which
    /// Foxglove keeps until it is replaced) only when some point of its boundary has moved by
    /// more than `AREA_REDRAW_M`.
    fn scene(&mut self, frame: &WorldFrame) -> anyhow::Result<()> {
        const AREA_REDRAW_M: f64 = 0.05;
        let t = frame.t_ns;
        let timestamp = Some(Timestamp::new((t / 1_000_000_000) as u32, (t % 1_000_000_000) as u32));
        let color = |r, g, b| Some(Color { r, g, b, a: 1.0 });
        let flat = |x, y| Some(Vector3 { x, y, z: 0.0 });
        let spheres = frame
            .buoys
            .iter()
            .map(|b| SpherePrimitive {
                pose: Some(Pose {
                    position: flat(b.truth.position_m[0], b.truth.position_m[1]),
                    orientation: Some(Quaternion { x: 0.0, y: 0.0, z: (b.truth.heading_rad / 2.0).sin(), w: (b.truth.heading_rad / 2.0).cos() }),
                }),
                size: Some(Vector3 { x: 1.0, y: 1.0, z: 1.0 }),
                color: match (b.alive, self.buoys[b.id as usize].class.as_str()) {
                    (false, _) => color(0.5, 0.5, 0.5),
                    (true, "v2") => color(0.85, 0.15, 0.15),
                    _ => color(0.1, 0.1, 0.1),
                },
            })
            .collect();
        let mut entities = vec![SceneEntity { timestamp, frame_id: "map".into(), id: "buoys".into(), spheres, ..Default::default() }];
        let ring = self.area_at(t).boundary(180);
        let moved = ring.len() != self.drawn_area.len() || ring.iter().zip(&self.drawn_area).any(|(a, b)| (a - b).norm() > AREA_REDRAW_M);
        if moved {
            // A closed line strip: the boundary, then its first point again.
            let points = ring.iter().chain(ring.first()).map(|p| Point3 { x: p.x, y: p.y, z: 0.0 }).collect();
            let line = LinePrimitive {
                pose: Some(Pose { position: flat(0.0, 0.0), orientation: Some(Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 }) }),
                thickness: 0.3,
                points,
                color: color(0.1, 0.4, 0.9),
                ..Default::default()
            };
            entities.push(SceneEntity { timestamp, frame_id: "map".into(), id: "area".into(), lines: vec![line], ..Default::default() });
            if let Some(live) = &mut self.live {
                live.area(&ring);
            }
            self.drawn_area = ring;
        }
        if let Some(water) = self.shore.take() {
            let lines = water
                .bodies()
                .iter()
                .flat_map(|b| std::iter::once(&b.outline_m).chain(&b.islands_m))
                .map(|ring| LinePrimitive {
                    pose: Some(Pose { position: flat(0.0, 0.0), orientation: Some(Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 }) }),
                    thickness: 0.5,
                    points: ring.iter().map(|p| Point3 { x: p[0], y: p[1], z: 0.0 }).collect(),
                    color: color(0.45, 0.3, 0.1),
                    ..Default::default()
                })
                .collect();
            entities.push(SceneEntity { timestamp, frame_id: "map".into(), id: "shore".into(), lines, ..Default::default() });
        }
        self.write("/scene", t, &SceneUpdate { deletions: vec![], entities })
    }

    pub fn radio(&mut self, frame: &RadioFrame, tick_s: f64) -> anyhow::Result<()> {
        let t = swarm_core::wire::nanos(frame.tick as f64 * tick_s);
        let second = (frame.tick as f64 * tick_s).floor();
        let mut tally = RadioSecond::default();
        self.radio_work_ns += frame.work_wall_ns;
        self.cpu_radio.see(frame.tick, frame.cpu_ns);
        let mut log = Vec::with_capacity(frame.transmissions.len());
        // Taken out for the frame (and put back below), so that naming nodes needs no copy.
        let names = std::mem::take(&mut self.node_names);
        let name = |i: u32| names.get(i as usize).cloned().unwrap_or_else(|| format!("node{i}"));
        for r in &frame.rejected {
            let who = r.node.map_or_else(|| "unknown".to_owned(), name);
            self.rejected.add(|m| &mut m.at_emulator, &who, r.why.name(), 1);
            let event = Event {
                event: "refused_by_radio".into(),
                node: Some(who),
                reason: Some(r.why.name().into()),
                key: Some(r.key.clone()),
                bytes: Some(r.bytes),
                ..Default::default()
            };
            if let Err(e) = self.event(t, event) {
                self.node_names = names;
                return Err(e);
            }
        }
        for tx in &frame.transmissions {
            let (sender, origin, origin_index) = (name(tx.sender), name(tx.relay_of.unwrap_or(tx.sender)), tx.relay_of.unwrap_or(tx.sender));
            if tx.hops == 0 {
                self.radio.messages_sent += 1;
            } else {
                self.radio.relays_sent += 1;
            }
            let beacon = tx.key == "swarm/beacon";
            let mut fates = Vec::with_capacity(tx.receptions.len());
            for r in &tx.receptions {
                let bucket = &mut tally;
                let receiver = name(r.receiver);
                let link = self.links.entry((origin_index, r.receiver)).or_default();
                let fate = match r.fate {
                    Fate::Delivered(at) => {
                        let latency_s = secs(at) - secs(tx.sent_ns);
                        self.radio.messages_delivered += 1;
                        self.radio.latency_sum_s += latency_s;
                        self.radio.latency_max_s = self.radio.latency_max_s.max(latency_s);
                        bucket.delivered += 1;
                        bucket.latency_sum_s += latency_s;
                        link.delivered += 1;
                        link.latency_sum_s += latency_s;
                        if beacon {
                            bucket.beacon_delivered += 1;
                            if let Some(senders) = self.beacon_senders.get_mut(r.receiver as usize) {
                                senders.insert(origin.clone());
                            }
                        }
                        record::Reception { to: receiver, distance_m: r.distance_m, fate: "delivered".into(), reason: None, at_s: Some(secs(at)), latency_s: Some(latency_s) }
                    }
                    Fate::Duplicate => {
                        self.radio.duplicates += 1;
                        record::Reception { to: receiver, distance_m: r.distance_m, fate: "duplicate".into(), reason: None, at_s: None, latency_s: None }
                    }
                    other => {
                        if other != Fate::ReceiverDown {
                            link.dropped += 1;
                        }
                        self.radio.messages_dropped += 1;
                        *self.radio.dropped_by_reason.entry(other.name().to_owned()).or_default() += 1;
                        match other {
                            Fate::OutOfRange => self.radio.dropped_out_of_range += 1,
                            Fate::Lost => self.radio.dropped_lost += 1,
                            Fate::ReceiverDown => self.radio.dropped_receiver_down += 1,
                            _ => {}
                        }
                        record::Reception { to: receiver, distance_m: r.distance_m, fate: "dropped".into(), reason: Some(other.name().into()), at_s: None, latency_s: None }
                    }
                };
                if !matches!(r.fate, Fate::ReceiverDown | Fate::Duplicate) {
                    let bucket = &mut tally;
                    bucket.considered += 1;
                    bucket.beacon_considered += beacon as u64;
                }
                fates.push(fate);
            }
            // Beyond the model's reach: out of range, counted as dropped receptions like any other.
            let far = tx.out_of_range as u64;
            self.radio.messages_dropped += far;
            self.radio.dropped_out_of_range += far;
            if far > 0 {
                *self.radio.dropped_by_reason.entry(Fate::OutOfRange.name().to_owned()).or_default() += far;
            }
            tally.considered += far;
            tally.beacon_considered += if beacon { far } else { 0 };
            log.push(record::Transmission {
                from: sender,
                key: tx.key.clone(),
                bytes: tx.bytes,
                relay_of: tx.relay_of.map(|_| origin.clone()),
                hops: tx.hops,
                start_s: secs(tx.start_ns),
                end_s: secs(tx.end_ns),
                receptions: fates,
                out_of_range: tx.out_of_range,
            });
        }
        for w in self.windows.iter_mut().filter(|w| w.covers(second)) {
            w.radio.delivered += tally.delivered;
            w.radio.considered += tally.considered;
            w.radio.beacon_delivered += tally.beacon_delivered;
            w.radio.beacon_considered += tally.beacon_considered;
            w.radio.latency_sum_s += tally.latency_sum_s;
        }
        {
            let r = &mut self.radio_since_metrics;
            r.delivered += tally.delivered;
            r.considered += tally.considered;
        }
        let written = if log.is_empty() || !self.detailed() {
            Ok(())
        } else {
            self.write("/radio/transmissions", t, &record::Transmissions { tick: frame.tick, transmissions: log })
        };
        // Per-link delivery ratio and latency, every 10 s of simulated time.
        if t >= self.next_links_ns {
            self.next_links_ns = t + 10_000_000_000;
            let links: Vec<_> = self
                .links
                .iter()
                .filter(|(_, l)| l.delivered + l.dropped > 0)
                .map(|((from, to), l)| {
                    let n = l.delivered + l.dropped;
                    record::Link {
                        from: name(*from),
                        to: name(*to),
                        delivery_ratio: l.delivered as f64 / n as f64,
                        packets: n,
                        mean_latency_s: if l.delivered > 0 { l.latency_sum_s / l.delivered as f64 } else { f64::NAN },
                    }
                })
                .collect();
            self.links.clear();
            if !links.is_empty() && self.detailed() {
                self.node_names = names;
                written?;
                return self.write("/radio/links", t, &record::Links { window_s: 10.0, links });
            }
        }
        self.node_names = names;
        written
    }

    /// The window `[from_s, until_s)`, which must have been named when the recorder was created.
    fn window(&self, from_s: f64, until_s: f64) -> Option<&Window> {
        self.windows.iter().find(|w| w.from_s == from_s && w.until_s == until_s)
    }

    /// Mean `(P_T, P_C)` over `[from_s, until_s)`, if it has a sample.
    pub fn mean_metrics(&self, from_s: f64, until_s: f64) -> Option<(f64, f64)> {
        let w = self.window(from_s, until_s)?;
        (w.samples > 0).then(|| (w.p_t_sum / w.samples as f64, w.p_c_sum / w.samples as f64))
    }

    /// Delivery ratio over `[from_s, until_s)`: of every reception (not to a failed node), or of
    /// beacons only.
    pub fn delivery_ratio(&self, from_s: f64, until_s: f64, beacons_only: bool) -> f64 {
        let Some(w) = self.window(from_s, until_s) else { return f64::NAN };
        let (ok, all) = if beacons_only { (w.radio.beacon_delivered, w.radio.beacon_considered) } else { (w.radio.delivered, w.radio.considered) };
        if all == 0 { f64::NAN } else { ok as f64 / all as f64 }
    }

    /// Mean delivery latency over `[from_s, until_s)`, s.
    pub fn mean_latency_s(&self, from_s: f64, until_s: f64) -> f64 {
        match self.window(from_s, until_s) {
            Some(w) if w.radio.delivered > 0 => w.radio.latency_sum_s / w.radio.delivered as f64,
            _ => f64::NAN,
        }
    }

    /// Seconds from the end of the last partition until every live buoy again knew every other.
    pub fn reconnect_s(&self) -> Option<f64> {
        Some(self.reconnected_s? - self.heal_s?)
    }

    /// Where the tick loop's CPU time went.
    pub fn cpu_per_tick(&self) -> CpuPerTick {
        let agents: Vec<f64> = self.cpu_agents.iter().filter_map(CpuSpan::ms_per_tick).collect();
        let sum: f64 = agents.iter().sum();
        let (world, radio, orch) = (self.cpu_world.ms_per_tick(), self.cpu_radio.ms_per_tick(), self.cpu_orchestrator.ms_per_tick());
        let [world, radio_emulator, orchestrator] = [world, radio, orch].map(|v| v.unwrap_or(f64::NAN));
        // The field build's agents do not report their CPU: unknown, not zero.
        let sum = if agents.is_empty() && !self.cpu_agents.is_empty() { f64::NAN } else { sum };
        CpuPerTick {
            agents: sum,
            agent_mean: if agents.is_empty() { f64::NAN } else { sum / agents.len() as f64 },
            world,
            radio_emulator,
            orchestrator,
            total: sum + world + radio_emulator + orchestrator,
        }
    }

    /// Closes the file (summary and footer) and returns what the summary needs.
    pub fn finish(mut self) -> anyhow::Result<Recording> {
        self.writer.finish()?;
        let area = self.area_at(self.last_t_ns);
        for ((stats, senders), rejected) in self.buoys.iter_mut().zip(&self.beacon_senders).zip(&self.rejected_by_buoy) {
            stats.messages_rejected = rejected.by_reason().filter(|(_, n)| *n > 0).map(|(r, n)| (r.name().to_owned(), n)).collect();
            stats.beacon_senders_delivered = senders.len();
            stats.inside_area_at_end = area.contains(Vec2::from(stats.final_position_m));
        }
        let trial = self.course_m.is_some().then(|| self.trial_times());
        let truth_digest = self.digest.finalize().iter().map(|b| format!("{b:02x}")).collect();
        Ok(Recording { truth_digest, buoys: self.buoys, radio: self.radio, trial, rejected: self.rejected })
    }
}

/// What a finished recording tells the summary.
pub struct Recording {
    /// SHA-256 of every recorded truth state, hex.
    pub truth_digest: String,
    pub buoys: Vec<BuoyStats>,
    pub radio: RadioStats,
    /// Speed trial: per leg, per buoy, seconds over the course (`None`: did not finish).
    pub trial: Option<Vec<Vec<Option<f64>>>>,
    pub rejected: MessagesRejected,
}

/// The channels each buoy has of its own, `/bN/<name>`.
#[derive(Debug, Clone, Copy)]
enum BuoyTopic {
    Sensors,
    Thrusters,
    Telemetry,
    Disturbance,
}

impl BuoyTopic {
    const ALL: [BuoyTopic; 4] = [BuoyTopic::Sensors, BuoyTopic::Thrusters, BuoyTopic::Telemetry, BuoyTopic::Disturbance];

    fn name(self) -> &'static str {
        match self {
            BuoyTopic::Sensors => "sensors",
            BuoyTopic::Thrusters => "thrusters",
            BuoyTopic::Telemetry => "telemetry",
            BuoyTopic::Disturbance => "disturbance",
        }
    }
}
