//! The run's recording, `run.mcap`, the figures of its summary, and the live view that mirrors it
//! ([`live`]).
//!
//! Protobuf messages, each channel with its real schema (`swarm_record`), in zstd-compressed
//! chunks, each followed by its message indexes; what a viewer draws uses Foxglove's own schemas
//! ([`view`]). Log times are UTC from the scenario's start (`run.start_utc`, said in the `clock`
//! metadata record). `/truth` has every tick; each buoy's own channels and the scene are written
//! at the detail rate (`run.detail_hz`). The file is flushed (chunk closed) about once a second
//! of wall time, so a run that is killed still leaves a file readable up to the last flush. At
//! the `truth` level only `/truth`, `/events` and `/metrics` are written; the summary's figures
//! are the same at every level.

mod buoy;
pub mod live;
mod questions;
mod radio;
pub mod stats;
pub mod view;

use std::collections::{BTreeMap, BTreeSet};
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::Context;
use foxglove::Encode;
use sha2::{Digest, Sha256};
use swarm_analysis::metrics::MetricArea;
use swarm_core::wire::{SimNanos, WorldFrame, secs};
use swarm_core::{Area, TargetSpec, Vec2};
use swarm_scenario::RecordLevel;

use crate::stats::{BuoyStats, CpuSpan, LinkWindow, MessagesRejected, RadioSecond, RadioStats, Window};
use swarm_record::{self as record, Event};

pub struct Recorder {
    path: std::path::PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    channels: BTreeMap<String, u16>,
    schemas: BTreeMap<String, u16>,
    /// Each buoy's channel ids, by [`BuoyTopic`], once written: no topic string is made per message.
    buoy_channels: Vec<[Option<u16>; BuoyTopic::ALL.len()]>,
    level: RecordLevel,
    /// What the viewers draw ([`view`]).
    view: view::View,
    /// Simulated time 0 in UTC, ns since the Unix epoch: log times are real times from it.
    start_unix_ns: u64,
    /// How often each buoy is drawn (its channels, the scene, the map), and whether this tick is
    /// one of those (`run.detail_hz`; by default every tick).
    detail_every_ns: SimNanos,
    next_detail_ns: SimNanos,
    detail_due: bool,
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
    /// World frames in the file for certain: as of the last flush that succeeded (a chunk still
    /// in memory is lost if the file cannot take it).
    pub durable_ticks: u64,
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
    /// Where the summary's means start, s of simulated time.
    means_from_s: f64,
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
    rejected_by_buoy: Vec<swarm_core::rejection::Rejections>,
    /// When each buoy's sensors were last written.
    sensors_written_ns: Vec<Option<SimNanos>>,
    pub rejected: MessagesRejected,
}

impl Recorder {
    #[allow(clippy::too_many_arguments, reason = "each is one of the scenario's settings the recording and its sums are made with")]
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
        // One chunk a second of wall time (a flush closes it), a few kilobytes each: the writer
        // keeps every chunk's index entry, with an offset per channel, until the end, for the
        // file's summary.
        let mut writer = record::write_options(4 << 20).create(BufWriter::new(file))?;
        writer.write_metadata(&mcap::records::Metadata { name: "scenario".into(), metadata: BTreeMap::from([("scenario.toml".to_owned(), scenario_text.to_owned())]) })?;
        let n = buoys.len();
        let node_names = buoys.iter().map(|b| b.node.clone()).chain(["gs".to_owned()]).collect();
        Ok(Self {
            path: path.to_owned(),
            writer,
            channels: BTreeMap::new(),
            schemas: BTreeMap::new(),
            buoy_channels: vec![[None; BuoyTopic::ALL.len()]; n],
            level,
            view: view::View::new(swarm_core::LocalFrame::new(swarm_core::LatLon { lat_deg: 0.0, lon_deg: 0.0 })),
            start_unix_ns: 0,
            detail_every_ns: 0,
            next_detail_ns: 0,
            detail_due: false,
            telemetry: true,
            live: None,
            sequences: Vec::new(),
            last_flush: Instant::now(),
            digest: Sha256::new(),
            ticks: 0,
            durable_ticks: 0,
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
            means_from_s: 0.0,
            windows: windows.iter().map(|&(from_s, until_s)| Window { from_s, until_s, p_t_sum: 0.0, p_c_sum: 0.0, samples: 0, radio: RadioSecond::default() }).collect(),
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
            sensors_written_ns: vec![None; n],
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

    /// Where the site is (the local frame's origin, for the map) and what it holds, drawn once
    /// with the first tick (`/scene/shore`, `/scene/site`, `/map/site`).
    pub fn with_site(mut self, frame: swarm_core::LocalFrame, site: view::SiteDrawing) -> Self {
        self.view.frame = frame;
        self.view.site = Some(site);
        self
    }

    /// The summary's means count the samples from `from_s` on (`run.metrics_from_s`): each
    /// `/metrics` sample says whether it is counted, which a plot shows as the window.
    pub fn with_means_from(mut self, from_s: f64) -> Self {
        self.means_from_s = from_s;
        self
    }

    /// Simulated time 0 is `start_unix_ns` (ns since the Unix epoch, UTC): every log time, and
    /// every timestamp a message carries, is real time from it. Said in the file's metadata
    /// (`clock`: `start_unix_ns`, `start_utc`), so that a reader gets simulated time back.
    pub fn with_start(mut self, start_unix_ns: u64, start_utc: &str) -> anyhow::Result<Self> {
        self.start_unix_ns = start_unix_ns;
        self.writer.write_metadata(&mcap::records::Metadata {
            name: record::CLOCK_METADATA.into(),
            metadata: BTreeMap::from([("start_unix_ns".to_owned(), start_unix_ns.to_string()), ("start_utc".to_owned(), start_utc.to_owned())]),
        })?;
        Ok(self)
    }

    /// Draws each buoy `hz` times a second of simulated time (`run.detail_hz`), not every tick.
    pub fn with_detail_hz(mut self, hz: f64) -> Self {
        self.detail_every_ns = swarm_core::wire::nanos(1.0 / hz);
        self
    }

    /// The real time of simulated time `t_ns`, ns since the Unix epoch.
    fn utc(&self, t_ns: SimNanos) -> u64 {
        self.start_unix_ns + t_ns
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
        let at = self.utc(t_ns);
        let header = mcap::records::MessageHeader { channel_id: channel, sequence: self.sequences[index], log_time: at, publish_time: at };
        let bytes = record::encode(value);
        self.writer.write_to_known_channel(&header, &bytes)?;
        if let Some(live) = &self.live {
            live.log(channel, at, &bytes);
        }
        Ok(())
    }

    /// An event on `/events`, with its own time, and as a line on `/log` (`foxglove.Log`, which a
    /// Log panel shows at its own time, in UTC).
    fn event(&mut self, t_ns: SimNanos, mut event: Event) -> anyhow::Result<()> {
        event.t_s = secs(t_ns);
        event.utc = record::utc_text(self.utc(t_ns));
        let warn = matches!(event.event.as_str(), "failed" | "rejected" | "battery_empty" | "grounded" | "gap");
        let mut message = event.event.clone();
        for part in [&event.node, &event.reason, &event.key].into_iter().flatten() {
            message += &format!(" {part}");
        }
        if let Some(n) = event.count {
            message += &format!(" ({n})");
        }
        self.write("/events", t_ns, &event)?;
        let at = self.utc(t_ns);
        let line = foxglove::messages::Log {
            timestamp: Some(foxglove::messages::Timestamp::new((at / 1_000_000_000) as u32, (at % 1_000_000_000) as u32)),
            level: if warn { foxglove::messages::log::Level::Warning } else { foxglove::messages::log::Level::Info } as i32,
            message,
            name: event.node.clone().unwrap_or_else(|| "run".into()),
            file: String::new(),
            line: 0,
        };
        self.write("/log", t_ns, &line)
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
        if let Some(live) = &self.live {
            live.time(self.utc(t));
        }
        if self.ticks == 0 {
            // The event log opens with the run: a live view's event panel has its channel at once.
            self.event(t, Event { event: "started".into(), count: Some(frame.buoys.len() as u64), ..Default::default() })?;
        }
        if frame.tick != self.next_tick {
            self.gaps.push((self.next_tick, frame.tick));
            let missing = Event { event: "recording_gap".into(), from_tick: Some(self.next_tick), to_tick: Some(frame.tick), ..Default::default() };
            self.event(t, missing)?;
        }
        self.account(frame);
        self.truth(frame)?;
        for b in &frame.buoys {
            self.buoy(b, t)?;
        }
        self.trial(frame);
        self.track_reconnection(frame);
        self.failures(frame)?;
        if self.detail_due {
            self.view(frame)?;
        }
        if t >= self.next_metrics_ns {
            self.sample_metrics(frame)?;
        }
        self.ticks += 1;
        if self.last_flush.elapsed() > Duration::from_secs(1) {
            self.flush_now()?;
        }
        Ok(())
    }

    /// A tick's bookkeeping: its number, restarts, CPU and wall time, when the next detail is
    /// due, and the truth digest.
    fn account(&mut self, frame: &WorldFrame) {
        let t = frame.t_ns;
        self.next_tick = frame.tick + 1;
        self.last_t_ns = t;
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
        // A tick a little early (a tick period that does not divide the detail period) counts.
        self.detail_due = self.detailed() && t >= self.next_detail_ns;
        if self.detail_due {
            self.next_detail_ns = t + self.detail_every_ns.saturating_sub(1);
        }
        self.digest.update(frame.tick.to_le_bytes());
        for b in &frame.buoys {
            self.digest.update(b.id.to_le_bytes());
            for v in [b.truth.position_m[0], b.truth.position_m[1], b.truth.velocity_mps[0], b.truth.velocity_mps[1], b.truth.heading_rad, b.truth.yaw_rate_rad_s] {
                self.digest.update(v.to_le_bytes());
            }
        }
    }

    /// The tick's ground truth on `/truth`.
    fn truth(&mut self, frame: &WorldFrame) -> anyhow::Result<()> {
        let t = frame.t_ns;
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
                heave_m: b.disturbance.heave_m,
                surface_slope: b.disturbance.surface_slope,
            })
            .collect();
        self.write("/truth", t, &record::Truth { tick: frame.tick, t_s: secs(t), buoys })?;
        Ok(())
    }

    /// Each buoy the world reports failed, as an event and in its statistics.
    fn failures(&mut self, frame: &WorldFrame) -> anyhow::Result<()> {
        let t = frame.t_ns;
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
        Ok(())
    }

    /// The recording flushed: a chunk closes, and the ticks so far are durable.
    fn flush_now(&mut self) -> anyhow::Result<()> {
        self.writer.flush()?;
        // Once a second of wall time (a chunk closes at each flush): what the threads' arenas
        // freed goes back, so that the orchestrator's resident set follows its heap, which
        // grows only by the chunk index (docs/performance.md, "Long runs").
        swarm_link::process::return_free_heap();
        self.last_flush = Instant::now();
        self.durable_ticks = self.ticks;
        Ok(())
    }

    /// After the last partition heals: the first tick at which every live buoy knows every other.
    fn track_reconnection(&mut self, frame: &WorldFrame) {
        let t = frame.t_ns;
        let alive = frame.buoys.iter().filter(|b| b.alive).count() as u32;
        let knows_all = frame.buoys.iter().filter(|b| b.alive).all(|b| b.actuators.as_ref().is_some_and(|a| a.telemetry.neighbours + 1 >= alive));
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
        self.write("/metrics", t, &record::Metrics { p_t: perf.p_t, p_c: perf.p_c, alive: positions.len() as u32, delivery_ratio, counted: Some(sample.0 >= self.means_from_s) })?;
        Ok(())
    }

    /// The recording's file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Closes the file (summary and footer) and returns what the summary needs, with the error
    /// of closing it, if any (naming the file): the figures stand either way.
    pub fn finish(mut self) -> (Recording, anyhow::Result<()>) {
        let closed = self.writer.finish().map(|_| ()).with_context(|| format!("cannot finish {}", self.path.display()));
        let area = self.area_at(self.last_t_ns);
        for ((stats, senders), rejected) in self.buoys.iter_mut().zip(&self.beacon_senders).zip(&self.rejected_by_buoy) {
            stats.messages_rejected = rejected.by_reason().filter(|(_, n)| *n > 0).map(|(r, n)| (r.name().to_owned(), n)).collect();
            stats.beacon_senders_delivered = senders.len();
            stats.inside_area_at_end = area.contains(Vec2::from(stats.final_position_m));
        }
        let trial = self.course_m.is_some().then(|| self.trial_times());
        let truth_digest = self.digest.finalize().iter().map(|b| format!("{b:02x}")).collect();
        (Recording { truth_digest, buoys: self.buoys, radio: self.radio, trial, rejected: self.rejected }, closed)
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
pub(crate) enum BuoyTopic {
    Sensors,
    Thrusters,
    Telemetry,
    Disturbance,
    Location,
    LocationBelieved,
}

impl BuoyTopic {
    const ALL: [BuoyTopic; 6] = [BuoyTopic::Sensors, BuoyTopic::Thrusters, BuoyTopic::Telemetry, BuoyTopic::Disturbance, BuoyTopic::Location, BuoyTopic::LocationBelieved];

    fn name(self) -> &'static str {
        match self {
            BuoyTopic::Sensors => "sensors",
            BuoyTopic::Thrusters => "thrusters",
            BuoyTopic::Telemetry => "telemetry",
            BuoyTopic::Disturbance => "disturbance",
            BuoyTopic::Location => "location",
            BuoyTopic::LocationBelieved => "location_believed",
        }
    }
}
