//! The emulated swarm in lockstep: what a run costs a tick, by process, and in memory.

use crate::wake::wake_floor;
use crate::{RemovedOnDrop, middle};
use std::time::Duration;

/// One emulated run's cost.
#[derive(Debug, Clone)]
pub struct RunBench {
    pub buoys: usize,
    pub ticks: u64,
    /// The whole run, start-up and shut-down included.
    pub wall_s: f64,
    /// Of the tick loop alone.
    pub real_time_factor: f64,
    pub wall_per_tick_ms: f64,
    /// Median over the agent processes of their resident set as the tick loop ends (the run's own
    /// sample, `summary.json`'s `memory`), MiB: what a running buoy holds.
    pub agent_rss_running_mib: f64,
    /// Median over the agent processes of their peak resident and proportional set sizes, MiB
    /// (the peak comes in start-up, before an agent gives back its start-up code).
    pub agent_rss_mib: f64,
    pub agent_pss_mib: f64,
    /// What the whole run took from the machine at its peak (the fall of the kernel's
    /// `MemAvailable` from just before the run), divided by the buoys, MiB: the world's, the radio
    /// emulator's and the orchestrator's share included, the agents' shared code counted once.
    pub host_mib_per_buoy: f64,
    /// The run's wall time outside its tick loop: start-up (every agent up and joined) and
    /// shut-down, s.
    pub startup_and_shutdown_s: f64,
    /// The lockstep protocol's floor at this size ([`wake_floor`]), ms a tick.
    pub floor_ms_per_tick: f64,
    /// The world's models per tick, µs.
    pub world_model_us: f64,
    /// The radio emulator's work per tick and per delivered message, µs; messages delivered per
    /// tick.
    pub radio_us: f64,
    pub radio_us_per_delivery: f64,
    pub deliveries_per_tick: f64,
    /// The recording's size per buoy and simulated second, bytes.
    pub recording_bytes_per_buoy_s: f64,
    /// CPU time per tick by process, ms; the radio emulator's per delivered message, µs.
    pub cpu: swarm_recorder::stats::CpuPerTick,
    pub radio_cpu_us_per_delivery: f64,
}

/// The bench fleet's grid spacing, m: the swarm starts spread over its disk at about the density
/// it keeps.
pub const SPACING_M: f64 = 5.0;

/// The radio range that gives each buoy of the bench's grid about `neighbours` others in range.
pub fn range_for_neighbours(neighbours: f64) -> f64 {
    SPACING_M * (neighbours / std::f64::consts::PI).sqrt()
}

/// A scenario of `n` v1 buoys launched on a grid filling a disk, beacons at `beacon_hz`, control
/// and ticks at 10 Hz, the radio on with `range_m` (none: unlimited), every world model on. The
/// ground station, at the grid's centre, reaches the whole grid (with the simple model, a
/// `station_range_m` of 1 km), so that every buoy has the mission and works it.
pub fn run_scenario_text(n: usize, duration_s: f64, beacon_hz: f64, physical: bool, range_m: Option<f64>) -> String {
    let model = if physical { "physical" } else { "simple" };
    let radius = SPACING_M * (n as f64 / std::f64::consts::PI).sqrt();
    let range = range_m.map(|r| format!("range_m = {r:?}\nstation_range_m = 1000.0\n")).unwrap_or_default();
    format!(
        "[scenario]\nname = \"bench-{n}\"\n\n[area]\nshape = \"disk\"\nradius_m = {radius:?}\n\n\
         [run]\nduration_s = {duration_s:?}\ntick_hz = 10.0\n\n[agent]\ncontrol_hz = 10.0\nbeacon_hz = {beacon_hz:?}\n\n\
         [[fleet]]\nclass = \"v1\"\ncount = {n}\nlaunch_m = [0.0, 0.0]\nspacing_m = {SPACING_M:?}\n\n[radio]\nmodel = \"{model}\"\nlatency_s = 0.0\n{range}\n\
         [world.gps]\nrate_hz = 5.0\nnoise_m = 0.5\nbias_m = 1.5\nlatency_s = 0.1\nvelocity_noise_mps = 0.05\n\
         [world.compass]\nbias_deg = 3.0\nnoise_deg = 1.0\n[world.wind]\nspeed_mps = 3.0\ngust_mps = 1.0\nsurface_drift = 0.02\n\
         [world.current]\ngyre_radius_m = 20.0\ngyre_speed_mps = 0.05\n"
    )
}

/// The kernel's estimate of the memory available for new work (`MemAvailable`), MiB.
fn mem_available_mib() -> f64 {
    let text = std::fs::read_to_string("/proc/meminfo").unwrap_or_default();
    let kib = text.lines().find_map(|l| l.strip_prefix("MemAvailable:")).and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok());
    kib.map_or(f64::NAN, |k| k / 1024.0)
}

/// Peak resident and proportional set sizes (RSS, PSS) of every live `agent` process that is a
/// child of this one, by pid, MiB. PSS shares each page among the processes that map it: what an
/// agent costs the host, where RSS counts the binary's code once for every agent.
fn sample_agent_rss(peaks: &mut std::collections::BTreeMap<i32, (f64, f64)>) {
    let me = std::process::id() as i32;
    let Ok(dir) = std::fs::read_dir("/proc") else { return };
    for entry in dir.flatten() {
        let Ok(pid) = entry.file_name().to_string_lossy().parse::<i32>() else { continue };
        let Ok(status) = std::fs::read_to_string(entry.path().join("status")) else { continue };
        let field = |name: &str| status.lines().find(|l| l.starts_with(name)).map(|l| l[name.len()..].trim().to_owned());
        if field("Name:").as_deref() != Some("agent") || field("PPid:").and_then(|p| p.parse::<i32>().ok()) != Some(me) {
            continue;
        }
        let Ok(rollup) = std::fs::read_to_string(entry.path().join("smaps_rollup")) else { continue };
        let mib = |name: &str| rollup.lines().find(|l| l.starts_with(name)).and_then(|l| l[name.len()..].trim().trim_end_matches("kB").trim().parse::<f64>().ok()).map(|k| k / 1024.0);
        if let (Some(rss), Some(pss)) = (mib("Rss:"), mib("Pss:")) {
            let peak = peaks.entry(pid).or_insert((0.0, 0.0));
            *peak = (peak.0.max(rss), peak.1.max(pss));
        }
    }
}

/// Runs the emulated swarm for each size, `repeats` times, and reports the median run.
pub fn emulated(sizes: &[usize], duration_s: f64, beacon_hz: f64, physical: bool, range_m: Option<f64>, repeats: usize) -> anyhow::Result<Vec<RunBench>> {
    let mut out = Vec::new();
    for &n in sizes {
        let mut runs = Vec::new();
        for k in 0..repeats {
            let dir = std::env::temp_dir().join(format!("bst-bench-{}-{n}-{k}", std::process::id()));
            let run_dir = RemovedOnDrop(dir.clone());
            let path = dir.join("bench.toml");
            std::fs::create_dir_all(&dir)?;
            std::fs::write(&path, run_scenario_text(n, duration_s, beacon_hz, physical, range_m))?;
            let loaded = swarm_scenario::load(&path)?;
            let opts = orchestrator::plan::options::RunOptions { out: dir.join("out"), ..Default::default() };
            let done = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
            let available_before = mem_available_mib();
            let sampler = {
                let done = done.clone();
                std::thread::spawn(move || {
                    let mut peaks = std::collections::BTreeMap::new();
                    let mut least_available = f64::INFINITY;
                    // Ten times a second for the first two seconds (a small fleet's whole run),
                    // then once a second (a thousand agents' /proc is not free to read).
                    for k in 0u32.. {
                        if done.load(std::sync::atomic::Ordering::Relaxed) {
                            break;
                        }
                        sample_agent_rss(&mut peaks);
                        least_available = least_available.min(mem_available_mib());
                        std::thread::sleep(Duration::from_millis(if k < 20 { 100 } else { 1000 }));
                    }
                    (peaks, least_available)
                })
            };
            let summary = orchestrator::run::run(&loaded, &opts);
            done.store(true, std::sync::atomic::Ordering::Relaxed);
            let (peaks, least_available) = sampler.join().expect("sampler");
            let summary = match summary {
                Ok(s) if s.outcome == "completed" && s.agents_failed == 0 => s,
                Ok(s) => {
                    anyhow::bail!("bench run with {n} buoys: {}, {} agents failed (its recording, summary and logs are kept in {})", s.outcome, s.agents_failed, run_dir.keep().join("out").display())
                }
                Err(e) => anyhow::bail!("bench run with {n} buoys: {e:#} (what it wrote is kept in {})", run_dir.keep().join("out").display()),
            };
            let median = |pick: fn(&(f64, f64)) -> f64| middle(peaks.values().map(pick).collect());
            let buoys: std::collections::BTreeSet<&str> = summary.buoys.iter().map(|b| b.node.as_str()).collect();
            runs.push(RunBench {
                buoys: n,
                ticks: summary.ticks_recorded,
                wall_s: summary.wall_time_s,
                real_time_factor: summary.tick_loop_real_time_factor,
                wall_per_tick_ms: summary.tick_loop_wall_s * 1e3 / (summary.ticks_recorded - 1) as f64,
                agent_rss_running_mib: middle(summary.memory.processes.iter().filter(|p| buoys.contains(p.name.as_str())).filter_map(|p| p.end_kib).map(|k| k as f64 / 1024.0).collect()),
                agent_rss_mib: median(|p| p.0),
                agent_pss_mib: median(|p| p.1),
                // NaN when /proc/meminfo could not be read (`f64::max` would hide it as 0).
                host_mib_per_buoy: {
                    let fall_mib = available_before - least_available;
                    if fall_mib.is_nan() { f64::NAN } else { fall_mib.max(0.0) / n as f64 }
                },
                startup_and_shutdown_s: summary.wall_time_s - summary.tick_loop_wall_s,
                floor_ms_per_tick: f64::NAN,
                world_model_us: summary.world_model_us_per_tick,
                radio_us: summary.radio_us_per_tick,
                radio_us_per_delivery: summary.radio_us_per_delivery,
                deliveries_per_tick: summary.radio.messages_delivered as f64 / summary.ticks_recorded as f64,
                recording_bytes_per_buoy_s: summary.recording_bytes_per_buoy_second,
                cpu: summary.cpu_ms_per_tick.clone(),
                radio_cpu_us_per_delivery: summary.radio_cpu_us_per_delivery,
            });
        }
        runs.sort_by(|a, b| a.wall_s.total_cmp(&b.wall_s));
        let mut median = runs.swap_remove(runs.len() / 2);
        median.floor_ms_per_tick = wake_floor(n, 200, repeats)?;
        out.push(median);
    }
    Ok(out)
}
