//! What a run leaves in `summary.json`: how it ended, what it measured, what it cost.

use std::io::Write;
use std::path::Path;

use anyhow::Context;
use serde::Serialize;
use swarm_core::wire;
use swarm_scenario::{Loaded, RecordLevel};

use crate::expect::Checked;
use crate::hosts::{DroppedCounts, HostSummary};
use crate::plan::Plan;
use crate::plan::fleet::GROUND;
use crate::plan::options::{Hardware, RunOptions};
use crate::run::ground::GroundReport;
use swarm_recorder::stats::{BuoyStats, CpuPerTick, MessagesRejected, RadioStats};
use swarm_recorder::{Recorder, Recording};

#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub scenario: String,
    pub outcome: String,
    pub seed: u64,
    /// The scenario's fields the run set otherwise (`--set`), as given.
    pub settings: Vec<String>,
    /// What the agents ran on: `iceoryx2` (lockstep) or `serial` (the field build, not lockstep).
    pub hardware: Hardware,
    pub sim_time_s: f64,
    pub wall_time_s: f64,
    /// Simulated over wall time, start-up and shut-down included.
    pub real_time_factor: f64,
    /// Wall time of the tick loop alone (first to last tick), and its real-time factor.
    pub tick_loop_wall_s: f64,
    pub tick_loop_real_time_factor: f64,
    /// Wall time the world spends in its models (sensors, wind, hulls) per tick, µs.
    pub world_model_us_per_tick: f64,
    /// Wall time the radio emulator spends per tick (link model, deliveries), µs; and per
    /// delivered message.
    pub radio_us_per_tick: f64,
    pub radio_us_per_delivery: f64,
    /// Where the tick loop's CPU time went, ms per tick, by process; and the radio emulator's CPU
    /// time (all its threads) per delivered message, µs.
    pub cpu_ms_per_tick: CpuPerTick,
    pub radio_cpu_us_per_delivery: f64,
    /// Delivered over attempted receptions by live nodes; and of beacons only.
    pub delivery_ratio: f64,
    pub beacon_delivery_ratio: f64,
    pub mean_latency_s: f64,
    /// The scenario's `[[expect]]`, checked.
    pub expectations: Vec<Checked>,
    /// Ticks the world closed, as the ground station saw them; and ticks in the recording. A
    /// completed run has recorded every tick it ran, or it is not `completed`.
    pub ticks_run: u64,
    pub ticks_recorded: u64,
    /// The recorder: ticks it fell behind at worst, and how often the barrier waited for it.
    pub recorder_max_lag_ticks: u64,
    pub recorder_backpressure_waits: u64,
    pub agents_started: usize,
    pub agents_failed: usize,
    /// Buoys that ran aground on the site's shore (each buoy's `grounded_s` says when).
    pub groundings: usize,
    /// Means over `[metrics_from_s, end]`; `null` (NaN) when the run ended before that window
    /// opened.
    pub p_t_mean: f64,
    pub p_c_mean: f64,
    /// Where the means' window starts, s: `[run] metrics_from_s`, or the mission's start.
    pub metrics_from_s: f64,
    pub p_t_start: f64,
    pub p_c_start: f64,
    pub p_t_end: f64,
    pub p_c_end: f64,
    #[serde(flatten)]
    pub radio: RadioStats,
    /// Resident memory of every process, after the first simulated minute and at the end.
    pub memory: MemoryReport,
    /// Radio messages dropped by the buoys' checks or refused by the radio emulator, by reason.
    pub messages_rejected: MessagesRejected,
    pub truth_digest: String,
    /// The recording: its level, its size, and its size per buoy and simulated second.
    pub record: RecordLevel,
    pub recording_bytes: u64,
    pub recording_bytes_per_buoy_second: f64,
    pub agent_pids: Vec<u32>,
    /// The other hosts of the run (`[hosts]`), each with its buoys and how it ended.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub hosts: Vec<HostSummary>,
    /// Messages on the hosts' control plane and bridges that were dropped: malformed, or not
    /// the sender's to send (an answer for another host's buoy, a report for another run).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub host_messages_dropped: Option<DroppedCounts>,
    /// Speed trial: per leg of the plan, per buoy, seconds over the course (null: did not finish).
    pub trial: Option<Vec<Vec<Option<f64>>>>,
    pub buoys: Vec<BuoyStats>,
}

/// Resident memory of each of the run's processes: after the first simulated minute and at the
/// end (its last sample, taken about once a second of wall time), to show that a long run does
/// not grow.
#[derive(Debug, Clone, Default, Serialize)]
pub struct MemoryReport {
    /// The largest growth of any process from the first minute to the end (0.05: 5%); null for a
    /// run shorter than a minute.
    pub max_growth: Option<f64>,
    /// Every process within 10% of its size after the first minute.
    pub steady: Option<bool>,
    pub processes: Vec<ProcessMemory>,
}

#[derive(Debug, Clone, Default, Serialize)]
pub struct ProcessMemory {
    pub name: String,
    pub first_minute_kib: Option<u64>,
    pub end_kib: Option<u64>,
}

impl MemoryReport {
    pub(super) fn new(names: impl Iterator<Item = String>) -> Self {
        Self { processes: names.map(|name| ProcessMemory { name, ..Default::default() }).collect(), ..Default::default() }
    }

    /// Samples every process still running (`None` for those that have exited), and the
    /// orchestrator itself last; `first_minute` marks the sample after the first minute.
    pub(super) fn sample(&mut self, pids: impl Iterator<Item = Option<u32>>, first_minute: bool) {
        let own = std::process::id();
        for (p, pid) in self.processes.iter_mut().zip(pids.chain([Some(own)])) {
            if let Some(kib) = pid.and_then(swarm_link::process::resident_kib) {
                p.end_kib = Some(kib);
                if first_minute {
                    p.first_minute_kib = Some(kib);
                }
            }
        }
    }

    pub(super) fn finish(&mut self) {
        let growth: Vec<f64> = self.processes.iter().filter_map(|p| Some(p.end_kib? as f64 / p.first_minute_kib? as f64 - 1.0)).collect();
        self.max_growth = growth.iter().copied().reduce(f64::max);
        self.steady = self.max_growth.map(|g| g <= 0.10);
    }
}

/// What is left of a run once everything has stopped: what the summary is made of.
pub(super) struct Stopped {
    pub(super) ground: anyhow::Result<GroundReport>,
    pub(super) recorder: Recorder,
    /// Ticks the world closed, as the ground station saw them.
    pub(super) ticks_run: u64,
    /// What stopped the recorder early (a full disk), naming the file and the tick.
    pub(super) recording_error: Option<anyhow::Error>,
    pub(super) memory: MemoryReport,
    pub(super) host_states: Vec<String>,
    pub(super) host_messages_dropped: Option<DroppedCounts>,
    pub(super) agent_pids: Vec<u32>,
    pub(super) wall_time_s: f64,
}

/// Where the summary's `p_t_mean` and `p_c_mean` start: `[run] metrics_from_s`, or the mission's start.
pub(super) fn metrics_from_s(scenario: &Loaded, plan: &Plan) -> anyhow::Result<f64> {
    Ok(scenario.run_section()?.metrics_from_s.unwrap_or(wire::secs(plan.missions[0].start_ns)))
}

/// A stopped run's outcome told with what stopped the recorder or the ground station, and the
/// ticks it ran and recorded.
struct Verdict {
    outcome: String,
    report: GroundReport,
    ticks_recorded: u64,
    ticks_run: u64,
}

/// The outcome, checked against the recording: every tick the world closed is in it, in order,
/// or the outcome says it is not.
fn verdict(outcome: String, ground: anyhow::Result<GroundReport>, recording_error: Option<anyhow::Error>, recorder: &Recorder, ticks_seen: u64) -> Verdict {
    let recording_failed = recording_error.is_some();
    let (outcome, report) = match (ground, recording_error) {
        // The recorder stopped the run (the ground station then found it gone): say why.
        (ground, Some(e)) => (format!("recorder failed: {e:#}"), ground.unwrap_or_default()),
        (Ok(report), None) => (outcome, report),
        (Err(e), None) if outcome == "ground station stopped" => (format!("ground station failed: {e:#}"), GroundReport::default()),
        (Err(e), None) => (format!("{outcome}; ground station failed: {e:#}"), GroundReport::default()),
    };
    // A recorder that could not write has in its file only what its last flush put there.
    let ticks_recorded = if recording_failed { recorder.durable_ticks } else { recorder.ticks };
    let ticks_run = report.ticks_run.max(ticks_seen).max(if outcome == "completed" { 0 } else { ticks_recorded });
    let outcome = if recorder.gaps.is_empty() && ticks_recorded >= ticks_run {
        outcome
    } else if outcome == "completed" {
        format!("recording incomplete: {ticks_recorded} of {ticks_run} ticks recorded, gaps {:?}", recorder.gaps)
    } else {
        format!("{outcome}; recording incomplete: {ticks_recorded} of {ticks_run} ticks recorded")
    };
    Verdict { outcome, report, ticks_recorded, ticks_run }
}

/// The summary of a run that has stopped: its outcome, checked against the recording (every tick
/// the world closed is in it, in order, or the run says it is not), and what it measured.
pub(super) fn summarise(scenario: &Loaded, opts: &RunOptions, plan: &Plan, outcome: String, stopped: Stopped) -> anyhow::Result<Summary> {
    let Stopped { ground, recorder, ticks_run: ticks_seen, recording_error, memory, host_states, host_messages_dropped, agent_pids, wall_time_s } = stopped;
    let s = &scenario.scenario;
    let n = plan.buoys.len();
    let Verdict { outcome, report, ticks_recorded, ticks_run } = verdict(outcome, ground, recording_error, &recorder, ticks_seen);
    let ticks = ticks_recorded;
    let world_model_us_per_tick = recorder.world_model_wall_ns as f64 * 1e-3 / ticks.max(1) as f64;
    let sim_time_s = wire::secs(recorder.last_t_ns);
    let tick_loop_wall_s = match (recorder.first_tick_at, recorder.last_tick_at) {
        (Some(a), Some(b)) => (b - a).as_secs_f64(),
        _ => 0.0,
    };
    let looped_sim_s = sim_time_s - if ticks > 0 { 0.0 } else { sim_time_s };
    let expectations = crate::expect::check(&s.expect, &recorder);
    let radio_us_per_tick = recorder.radio_work_ns as f64 * 1e-3 / ticks.max(1) as f64;
    let delivery_ratio = recorder.delivery_ratio(0.0, f64::INFINITY, false);
    let beacon_delivery_ratio = recorder.delivery_ratio(0.0, f64::INFINITY, true);
    let from_s = metrics_from_s(scenario, plan)?;
    let (p_t_mean, p_c_mean) = recorder.mean_metrics(from_s, f64::INFINITY).unwrap_or((f64::NAN, f64::NAN));
    let (first, last) = [recorder.first_metrics, recorder.last_metrics].map(|m| m.unwrap_or((0.0, f64::NAN, f64::NAN))).into();
    let cpu_ms_per_tick = recorder.cpu_per_tick();
    let (Recording { truth_digest, buoys, radio, trial, mut rejected }, closed) = recorder.finish();
    let outcome = match closed {
        Err(e) if outcome == "completed" => format!("recording failed: {e:#}"),
        Err(e) if !outcome.starts_with("recorder failed") => format!("{outcome}; recording failed: {e:#}"),
        _ => outcome,
    };
    if report.undelivered > 0 {
        rejected.add(|r| &mut r.by_buoy, GROUND, swarm_core::rejection::Rejection::NotAuthorised.name(), report.undelivered);
    }
    let delivered = radio.messages_delivered.max(1) as f64;
    let recording_bytes = std::fs::metadata(plan.run_dir.join("run.mcap")).map(|m| m.len()).unwrap_or(0);
    Ok(Summary {
        scenario: scenario.path.display().to_string(),
        outcome,
        seed: plan.seed,
        settings: opts.settings.clone(),
        hardware: opts.hardware,
        sim_time_s,
        wall_time_s,
        real_time_factor: sim_time_s / wall_time_s,
        tick_loop_wall_s,
        tick_loop_real_time_factor: looped_sim_s / tick_loop_wall_s,
        world_model_us_per_tick,
        radio_us_per_tick,
        radio_us_per_delivery: radio_us_per_tick * ticks as f64 / delivered,
        radio_cpu_us_per_delivery: cpu_ms_per_tick.radio_emulator * 1e3 * ticks as f64 / delivered,
        cpu_ms_per_tick,
        delivery_ratio,
        beacon_delivery_ratio,
        mean_latency_s: radio.latency_sum_s / delivered,
        expectations,
        ticks_run,
        ticks_recorded,
        recorder_max_lag_ticks: report.max_lag_ticks,
        recorder_backpressure_waits: report.backpressure_waits,
        agents_started: n,
        agents_failed: buoys.iter().filter(|b| b.failed).count(),
        groundings: buoys.iter().filter(|b| b.grounded_s.is_some()).count(),
        p_t_mean,
        metrics_from_s: from_s,
        p_c_mean,
        p_t_start: first.1,
        p_c_start: first.2,
        p_t_end: last.1,
        p_c_end: last.2,
        radio,
        memory,
        messages_rejected: rejected,
        truth_digest,
        record: opts.record.unwrap_or(scenario.run_section()?.record),
        recording_bytes,
        recording_bytes_per_buoy_second: recording_bytes as f64 / (n.max(1) as f64 * sim_time_s.max(1e-9)),
        agent_pids,
        hosts: plan.hosts.iter().zip(host_states).map(|(h, state)| HostSummary { name: h.remote.name.clone(), buoys: h.remote.nodes.len(), state }).collect(),
        host_messages_dropped,
        trial,
        buoys,
    })
}

/// Room kept for `summary.json` from the start of a run, bytes: a disk that fills during the run
/// still takes the summary, which says so (a buoy's figures are under a kilobyte).
fn reserved_bytes(buoys: usize) -> usize {
    64 * 1024 + 4096 * buoys
}

/// Writes the run's `summary.json` as a placeholder (`"outcome": "running"`) padded with
/// whitespace to the room the summary will take, before the run starts.
pub(super) fn reserve(path: &Path, buoys: usize) -> anyhow::Result<()> {
    let mut text = b"{\"outcome\": \"running\"}\n".to_vec();
    text.resize(reserved_bytes(buoys), b' ');
    std::fs::write(path, &text).with_context(|| format!("cannot write {}", path.display()))
}

/// Writes `summary` over the placeholder [`reserve`] left, in the room it kept (then cut to its
/// length), so that a full disk does not stop it.
pub(super) fn write(path: &Path, summary: &Summary) -> anyhow::Result<()> {
    let text = serde_json::to_string_pretty(summary)? + "\n";
    let mut file = std::fs::OpenOptions::new().write(true).create(true).truncate(false).open(path).with_context(|| format!("cannot write {}", path.display()))?;
    file.write_all(text.as_bytes()).and_then(|()| file.set_len(text.len() as u64)).with_context(|| format!("cannot write {}", path.display()))
}

/// What a run that could not be done leaves in `summary.json`: its outcome, the error.
pub(super) fn write_failure(path: &Path, error: &anyhow::Error) {
    let text = serde_json::json!({ "outcome": format!("failed: {error:#}") }).to_string() + "\n";
    let _ = std::fs::OpenOptions::new().write(true).open(path).and_then(|mut f| f.write_all(text.as_bytes()).and_then(|()| f.set_len(text.len() as u64)));
}
