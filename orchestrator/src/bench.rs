//! `orchestrator bench model`: throughput of the model's hot paths, as medians over repeats.

use std::hint::black_box;
use std::time::{Duration, Instant};

use buoy_behaviour::control::{ControlParams, control};
use swarm_core::SpeedRule;
use swarm_core::{Area, Peanut, Vec2};

use swarm_analysis::ideal::uniform_start;
use swarm_analysis::metrics::{MetricArea, equal_area_radius};

/// The median of `values` (the upper of the two middle ones), NaN if there are none.
fn middle(mut values: Vec<f64>) -> f64 {
    values.sort_by(f64::total_cmp);
    values.get(values.len() / 2).copied().unwrap_or(f64::NAN)
}

/// Runs `f` (which does `work` units) repeatedly for about `budget`, and returns the median rate
/// in units per second over `repeats` timed batches.
pub fn median_rate(repeats: usize, budget: Duration, work: u64, mut f: impl FnMut()) -> f64 {
    // Calibrate the batch size so that one batch takes budget / repeats.
    let per_batch = budget / repeats as u32;
    let mut batch = 1u64;
    loop {
        let t = Instant::now();
        for _ in 0..batch {
            f();
        }
        if t.elapsed() >= per_batch / 4 || batch > 1 << 30 {
            let scale = per_batch.as_secs_f64() / t.elapsed().as_secs_f64().max(1e-9);
            batch = ((batch as f64 * scale).ceil() as u64).max(1);
            break;
        }
        batch *= 2;
    }
    let rates: Vec<f64> = (0..repeats)
        .map(|_| {
            let t = Instant::now();
            for _ in 0..batch {
                f();
            }
            (batch * work) as f64 / t.elapsed().as_secs_f64()
        })
        .collect();
    middle(rates)
}

pub struct ModelBench {
    pub control_evals_per_s: Vec<(usize, f64)>,
    pub p_t_evals_per_s: f64,
    pub p_c_evals_per_s: f64,
}

/// Control-law evaluations (one agent against all its neighbours) per second for each swarm size,
/// and metric evaluations (one whole swarm of 20) per second.
pub fn model(sizes: &[usize]) -> ModelBench {
    let area = Area::Peanut(Peanut::new(1.0, 1.3, 0.2, [0.0, 0.0]).expect("valid"));
    let budget = Duration::from_millis(1500);
    let control_evals_per_s = sizes
        .iter()
        .map(|&n| {
            let params = ControlParams::paper(area.surface_m2(), n, SpeedRule::Capped);
            let positions = uniform_start(&area, n, 1);
            let rate = median_rate(9, budget, n as u64, || {
                for (i, own) in positions.iter().enumerate() {
                    let others = positions.iter().enumerate().filter(|(j, _)| *j != i).map(|(_, p)| *p);
                    black_box(control(&area, black_box(*own), others, 1.0, &params));
                }
            });
            (n, rate)
        })
        .collect();
    let positions: Vec<Vec2> = uniform_start(&area, 20, 2);
    let m = MetricArea::new(&area);
    let rs = equal_area_radius(area.surface_m2(), 20);
    let p_t_evals_per_s = median_rate(9, budget, 1, || {
        black_box(m.tessellation(black_box(&positions)));
    });
    let p_c_evals_per_s = median_rate(9, budget, 1, || {
        black_box(m.coverage(black_box(&positions), rs));
    });
    ModelBench { control_evals_per_s, p_t_evals_per_s, p_c_evals_per_s }
}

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
    pub cpu: crate::recorder::CpuPerTick,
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
        let mib = |name: &str| {
            rollup.lines().find(|l| l.starts_with(name)).and_then(|l| l[name.len()..].trim().trim_end_matches("kB").trim().parse::<f64>().ok()).map(|k| k / 1024.0)
        };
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
            let opts = crate::run::RunOptions { out: dir.join("out"), ..Default::default() };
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
            let summary = crate::run::run(&loaded, &opts);
            done.store(true, std::sync::atomic::Ordering::Relaxed);
            let (peaks, least_available) = sampler.join().expect("sampler");
            let summary = match summary {
                Ok(s) if s.outcome == "completed" && s.agents_failed == 0 => s,
                Ok(s) => anyhow::bail!(
                    "bench run with {n} buoys: {}, {} agents failed (its recording, summary and logs are kept in {})",
                    s.outcome,
                    s.agents_failed,
                    run_dir.keep().join("out").display()
                ),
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
                agent_rss_running_mib: middle(
                    summary.memory.processes.iter().filter(|p| buoys.contains(p.name.as_str())).filter_map(|p| p.end_kib).map(|k| k as f64 / 1024.0).collect(),
                ),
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

/// The live view's cost at one size, medians over repeats.
#[derive(Debug, Clone, serde::Serialize)]
pub struct LiveBench {
    pub buoys: usize,
    /// `off`, `served` (no viewer), `watched` (one viewer subscribed to every channel).
    pub variant: &'static str,
    pub wall_per_tick_ms: f64,
    pub orchestrator_cpu_ms_per_tick: f64,
    /// What the viewer received, per simulated second.
    pub messages_per_s: f64,
    pub bytes_per_s: f64,
}

/// Runs the bench scenario with the live view off, served without a viewer, and watched by a
/// viewer subscribed to every channel.
pub fn live(sizes: &[usize], duration_s: f64, repeats: usize) -> anyhow::Result<Vec<LiveBench>> {
    let mut out = Vec::new();
    for &n in sizes {
        for variant in ["off", "served", "watched"] {
            let mut runs = Vec::new();
            for k in 0..repeats {
                let dir = std::env::temp_dir().join(format!("bst-bench-live-{}-{n}-{variant}-{k}", std::process::id()));
                let _removed = RemovedOnDrop(dir.clone());
                std::fs::create_dir_all(&dir)?;
                let path = dir.join("bench.toml");
                std::fs::write(&path, run_scenario_text(n, duration_s, 1.0, false, None))?;
                let loaded = swarm_scenario::load(&path)?;
                let run_dir = dir.join("out");
                let live = (variant != "off").then(|| "127.0.0.1:0".to_owned());
                let opts = crate::run::RunOptions { out: run_dir.clone(), live, ..Default::default() };
                let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
                let viewer = (variant == "watched").then(|| {
                    let (stop, url_file) = (stop.clone(), run_dir.join("live.url"));
                    std::thread::spawn(move || -> anyhow::Result<(u64, u64)> {
                        while !url_file.exists() {
                            anyhow::ensure!(!stop.load(std::sync::atomic::Ordering::Relaxed), "the run never served");
                            std::thread::sleep(Duration::from_millis(20));
                        }
                        std::thread::sleep(Duration::from_millis(50));
                        crate::live::watch(std::fs::read_to_string(&url_file)?.trim(), &stop)
                    })
                });
                let summary = crate::run::run(&loaded, &opts);
                stop.store(true, std::sync::atomic::Ordering::Relaxed);
                let seen = match viewer {
                    Some(v) => v.join().map_err(|_| anyhow::anyhow!("the viewer panicked"))??,
                    None => (0, 0),
                };
                let summary = summary?;
                anyhow::ensure!(summary.outcome == "completed", "live bench with {n} buoys: {}", summary.outcome);
                runs.push(LiveBench {
                    buoys: n,
                    variant,
                    wall_per_tick_ms: summary.tick_loop_wall_s * 1e3 / (summary.ticks_recorded - 1) as f64,
                    orchestrator_cpu_ms_per_tick: summary.cpu_ms_per_tick.orchestrator,
                    messages_per_s: seen.0 as f64 / summary.sim_time_s,
                    bytes_per_s: seen.1 as f64 / summary.sim_time_s,
                });
            }
            runs.sort_by(|a, b| a.wall_per_tick_ms.total_cmp(&b.wall_per_tick_ms));
            out.push(runs.swap_remove(runs.len() / 2));
        }
    }
    Ok(out)
}

/// What authentication costs a message: wall time to seal and to open one, and bytes on the air.
pub struct AuthBench {
    /// `(what, µs per operation)`.
    pub us_per_op: Vec<(&'static str, f64)>,
    /// `(message, bytes without authenticator, bytes with it)`.
    pub bytes: Vec<(&'static str, usize, usize)>,
}

/// Seals and opens a beacon and the paper's field mission, median of 9 batches each.
pub fn auth() -> AuthBench {
    use swarm_core::auth::{Keys, MissionSigner, SwarmKey, open, seal_beacon, seal_mission};
    use swarm_core::wire::{self, Beacon, BuoyClass, Mission};
    let signer = MissionSigner::from_seed([7; 32]);
    let keys = Keys { swarm: SwarmKey::from_bytes([3; 32]), missions: signer.verifier() };
    let origin = swarm_core::LatLon { lat_deg: 1.3404, lon_deg: 103.9306 };
    let beacon = Beacon { id: 17, class: BuoyClass::V2, seq: 1234, t_ns: 600_000_000_000, position: origin, velocity_mps: [0.41, -0.12] };
    let mission = Mission {
        seq: 1,
        origin,
        target: swarm_core::TargetSpec::Peanut { r0_m: 25.0, axis_rad: 0.0, center_m: [0.0, 0.0], law: swarm_core::AlphaLaw::Oscillating { omega_rad_per_s: 0.02 } },
        swarm_size: 22,
        speed_rule: SpeedRule::Capped,
        start_ns: 0,
        mode: swarm_core::wire::MissionMode::Cover,
        issued_ns: 600_000_000_000,
    };
    let sealed_beacon = seal_beacon(&beacon, &keys.swarm);
    let sealed_mission = seal_mission(&mission, &signer);
    let budget = Duration::from_millis(900);
    let time = |f: &mut dyn FnMut()| 1e6 / median_rate(9, budget, 1, f);
    let us_per_op = vec![
        ("beacon: seal (encode + HMAC-SHA256)", time(&mut || drop(black_box(seal_beacon(black_box(&beacon), &keys.swarm))))),
        ("beacon: open (HMAC check + decode)", time(&mut || drop(black_box(open(black_box(&sealed_beacon), &keys))))),
        ("beacon: decode alone (no authentication)", time(&mut || drop(black_box(wire::decode::<Beacon>(black_box(&sealed_beacon[..sealed_beacon.len() - 8])))))),
        ("mission: seal (encode + Ed25519 sign)", time(&mut || drop(black_box(seal_mission(black_box(&mission), &signer))))),
        ("mission: open (Ed25519 verify + decode)", time(&mut || drop(black_box(open(black_box(&sealed_mission), &keys))))),
    ];
    let bytes = vec![
        ("beacon", wire::encode(&beacon).len(), sealed_beacon.len()),
        ("mission (peanut area)", wire::encode(&mission).len(), sealed_mission.len()),
    ];
    AuthBench { us_per_op, bytes }
}

/// Removes a directory when dropped, on every way out, unless it is to be kept.
struct RemovedOnDrop(std::path::PathBuf);

impl RemovedOnDrop {
    /// Keeps the directory (a failed run's recording and logs, for the user to read).
    fn keep(self) -> std::path::PathBuf {
        let kept = self.0.clone();
        std::mem::forget(self);
        kept
    }
}

impl Drop for RemovedOnDrop {
    fn drop(&mut self) {
        std::fs::remove_dir_all(&self.0).ok();
    }
}

/// The lockstep protocol's floor: wall time per tick for the world's side of the tick (a sensor
/// frame and a wake-up to each of `n` processes, and their answers) when those processes do
/// nothing else: the agent's own hardware link ([`agent::hal::Emulated`]) answering every cycle
/// with no radio, no control law, no recorder and no world models. Median of `repeats` runs of
/// `ticks` ticks, ms.
pub fn wake_floor(n: usize, ticks: u64, repeats: usize) -> anyhow::Result<f64> {
    use swarm_core::wire::{ActuatorFrame, READY_TICK, SensorFrame};
    use swarm_link::{Ipc, IpcSettings, names};
    let dir = std::env::temp_dir().join(format!("bst-floor-{}-{n}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let settings = IpcSettings {
        prefix: crate::run::IPC_PREFIX.into(),
        run_id: format!("bst-floor-{}-{n}", std::process::id()),
        root_dir: dir.join("iceoryx2"),
        max_nodes: n + 1,
    };
    let settings_path = dir.join("ipc.toml");
    std::fs::write(&settings_path, toml::to_string(&settings)?)?;
    let result = (|| -> anyhow::Result<f64> {
        let ipc = Ipc::new(&settings, "floor-world")?;
        let wake = ipc.listener(names::WORLD_WAKE)?;
        let mut nodes = Vec::with_capacity(n);
        for i in 0..n {
            let node = format!("f{i}");
            nodes.push((ipc.publisher(&names::sensors(&node))?, ipc.subscriber(&names::actuators(&node))?, ipc.notifier(&names::wake(&node))?));
        }
        let mut children = crate::launch::Children::default();
        let exe = std::env::current_exe()?;
        for i in 0..n {
            let index = i.to_string();
            let args: [&std::ffi::OsStr; 4] = ["bench".as_ref(), "echo".as_ref(), settings_path.as_os_str(), index.as_ref()];
            children.spawn(&format!("f{i}"), &exe, &args, &dir.join(format!("f{i}.log")))?;
        }
        // Every process says ready; then ticks, each closed when all have answered it.
        let answered = |tick: u64, nodes: &[(swarm_link::Tx, swarm_link::Rx, swarm_link::Wake)], got: &mut Vec<bool>| -> anyhow::Result<()> {
            let deadline = Instant::now() + Duration::from_secs(120);
            while got.iter().any(|g| !g) {
                anyhow::ensure!(Instant::now() < deadline, "wake floor: {} of {n} processes never answered tick {tick}", got.iter().filter(|g| !**g).count());
                wake.wait(&ipc, Duration::from_millis(200))?;
                for (i, (_, rx, _)) in nodes.iter().enumerate() {
                    while let Some(a) = rx.try_recv::<ActuatorFrame>()? {
                        got[i] |= a.tick == tick;
                    }
                }
            }
            Ok(())
        };
        answered(READY_TICK, &nodes, &mut vec![false; n])?;
        let mut per_tick_ms = Vec::new();
        for _ in 0..repeats {
            let start = Instant::now();
            for tick in 0..ticks {
                for (tx, _, notify) in &nodes {
                    tx.send(&SensorFrame { tick, t_ns: tick * 100_000_000, gps: None, heading_rad: None, battery_fraction: 1.0, radio_delivered: Vec::new() })?;
                    notify.notify()?;
                }
                answered(tick, &nodes, &mut vec![false; n])?;
            }
            per_tick_ms.push(start.elapsed().as_secs_f64() * 1e3 / ticks as f64);
        }
        children.stop_all(Duration::from_secs(10));
        Ok(middle(per_tick_ms))
    })();
    std::fs::remove_dir_all(&dir).ok();
    result
}

/// One wake-up answered by another between two nodes, on `S`'s event: µs a round trip, the
/// median of `repeats` batches of `rounds`. The nodes are two threads, each with its own node
/// and its own mapping of the events' shared memory, as two processes have.
pub fn wake_round_trip<S: iceoryx2::service::Service>(label: &str, rounds: usize, repeats: usize) -> anyhow::Result<f64> {
    use iceoryx2::prelude::*;
    let dir = std::env::temp_dir().join(format!("bst-wake-{}-{label}", std::process::id()));
    let settings = swarm_link::IpcSettings {
        prefix: crate::run::IPC_PREFIX.into(),
        run_id: format!("bst-wake-{}-{label}", std::process::id()),
        root_dir: dir.clone(),
        max_nodes: 2,
    };
    let result = (|| -> anyhow::Result<f64> {
        let config = settings.config()?;
        let ipc = |e: &dyn std::fmt::Debug| anyhow::anyhow!("iceoryx2: {e:?}");
        let event = |node: &Node<S>, name: &str| -> anyhow::Result<iceoryx2::service::port_factory::event::PortFactory<S>> {
            let name = ServiceName::new(&format!("{}/{name}", settings.run_id)).map_err(|e| ipc(&e))?;
            node.service_builder(&name).event().open_or_create().map_err(|e| ipc(&e))
        };
        let node = NodeBuilder::new().config(&config).create::<S>().map_err(|e| ipc(&e))?;
        let to_a = event(&node, "a")?.listener_builder().create().map_err(|e| ipc(&e))?;
        let bound = Duration::from_secs(20);
        std::thread::scope(|s| {
            let (ready, b_is_ready) = std::sync::mpsc::channel();
            let (config, event) = (&config, &event);
            let b_side = s.spawn(move || -> anyhow::Result<()> {
                let node = NodeBuilder::new().config(config).create::<S>().map_err(|e| ipc(&e))?;
                let to_b = event(&node, "b")?.listener_builder().create().map_err(|e| ipc(&e))?;
                let b_to_a = event(&node, "a")?.notifier_builder().create().map_err(|e| ipc(&e))?;
                ready.send(()).ok();
                for _ in 0..rounds * repeats {
                    anyhow::ensure!(to_b.timed_wait(|_| {}, bound).map_err(|e| ipc(&e))? > 0, "wake bench: a wake-up was lost");
                    b_to_a.notify().map_err(|e| ipc(&e))?;
                }
                Ok(())
            });
            b_is_ready.recv().map_err(|_| anyhow::anyhow!("wake bench: the other side failed"))?;
            let a_to_b = event(&node, "b")?.notifier_builder().create().map_err(|e| ipc(&e))?;
            let mut us = Vec::with_capacity(repeats);
            for _ in 0..repeats {
                let start = Instant::now();
                for _ in 0..rounds {
                    a_to_b.notify().map_err(|e| ipc(&e))?;
                    anyhow::ensure!(to_a.timed_wait(|_| {}, bound).map_err(|e| ipc(&e))? > 0, "wake bench: a wake-up was lost");
                }
                us.push(start.elapsed().as_secs_f64() * 1e6 / rounds as f64);
            }
            b_side.join().map_err(|_| anyhow::anyhow!("wake bench: the other side panicked"))??;
            Ok(middle(us))
        })
    })();
    std::fs::remove_dir_all(&dir).ok();
    result
}

/// The other end of [`wake_floor`]: a buoy's hardware link answering every cycle at once.
pub fn echo(settings_path: &std::path::Path, index: usize) -> anyhow::Result<()> {
    use agent::hal::Hardware;
    let settings: swarm_link::IpcSettings = swarm_link::process::read_config(settings_path)?;
    let mut hw = agent::hal::Emulated::open(&settings, &format!("f{index}"), index)?;
    while hw.next_cycle()?.is_some() {
        hw.command([0.0; 3], Vec::new(), &swarm_core::wire::Telemetry::default())?;
    }
    Ok(())
}

/// One run over `hosts` hosts (the orchestrator's own and `hosts - 1` host daemons on this
/// machine, over TCP on loopback), medians over repeats.
#[derive(Debug, Clone, serde::Serialize)]
pub struct HostsBench {
    pub hosts: usize,
    pub buoys: usize,
    pub wall_per_tick_ms: f64,
    pub cpu_ms_per_tick: f64,
    pub orchestrator_cpu_ms_per_tick: f64,
    pub world_cpu_ms_per_tick: f64,
    pub radio_cpu_ms_per_tick: f64,
}

/// The bench scenario at `buoys`, split evenly over 1, 2, 3, ... hosts: the host daemons run on
/// this machine, each with its own iceoryx2 directory and run id, joined over TCP on loopback.
/// On one machine the hosts share its two cores: what this measures is what the bridges and the
/// round trips add to a tick, not what more machines would gain.
pub fn hosts(buoys: usize, host_counts: &[usize], duration_s: f64, repeats: usize) -> anyhow::Result<Vec<HostsBench>> {
    let mut out = Vec::new();
    let base = 30_000 + (std::process::id() % 1000) as u16 * 20;
    let mut port = base;
    for &h in host_counts {
        anyhow::ensure!(h >= 1, "a run has at least one host");
        let mut runs = Vec::new();
        for k in 0..repeats {
            port += 2;
            let dir = std::env::temp_dir().join(format!("bst-bench-hosts-{}-{h}-{k}", std::process::id()));
            let _removed = RemovedOnDrop(dir.clone());
            std::fs::create_dir_all(&dir)?;
            let names: Vec<String> = (1..h).map(|i| format!("h{i}")).collect();
            let mut text = run_scenario_text(buoys, duration_s, 1.0, false, Some(range_for_neighbours(25.0)));
            let key_file = dir.join("hosts.key");
            crate::run::write_private(&key_file, "bench-key-0123456789\n")?;
            if h > 1 {
                let quoted: Vec<String> = names.iter().map(|n| format!("{n:?}")).collect();
                text += &format!("\n[hosts]\nremote = [{}]\nlisten = \"tcp/127.0.0.1:{port}\"\nkey_file = \"hosts.key\"\n", quoted.join(", "));
            }
            let path = dir.join("bench.toml");
            std::fs::write(&path, text)?;
            let mut daemons = crate::launch::Children::default();
            let orchestrator = crate::launch::binary("orchestrator")?;
            for name in &names {
                let join = format!("tcp/127.0.0.1:{port}");
                let host_out = dir.join(format!("host-{name}"));
                let words = ["host", "--join", &join, "--name", name, "--once", "--key-file"];
                let args: Vec<&std::ffi::OsStr> =
                    words.iter().map(std::ffi::OsStr::new).chain([key_file.as_os_str(), std::ffi::OsStr::new("--out"), host_out.as_os_str()]).collect();
                daemons.spawn(name, &orchestrator, &args, &dir.join(format!("host-{name}.log")))?;
            }
            let loaded = swarm_scenario::load(&path)?;
            let opts = crate::run::RunOptions { out: dir.join("out"), ..Default::default() };
            let summary = crate::run::run(&loaded, &opts)?;
            daemons.stop_all(Duration::from_secs(15));
            anyhow::ensure!(summary.outcome == "completed", "hosts bench with {h} hosts: {}", summary.outcome);
            anyhow::ensure!(summary.agents_failed == 0, "hosts bench with {h} hosts: {} agents failed", summary.agents_failed);
            let ticks = summary.ticks_recorded as f64;
            runs.push(HostsBench {
                hosts: h,
                buoys,
                wall_per_tick_ms: summary.tick_loop_wall_s * 1e3 / (ticks - 1.0),
                cpu_ms_per_tick: summary.cpu_ms_per_tick.total,
                orchestrator_cpu_ms_per_tick: summary.cpu_ms_per_tick.orchestrator,
                world_cpu_ms_per_tick: summary.cpu_ms_per_tick.world,
                radio_cpu_ms_per_tick: summary.cpu_ms_per_tick.radio_emulator,
            });
        }
        runs.sort_by(|a, b| a.wall_per_tick_ms.total_cmp(&b.wall_per_tick_ms));
        out.push(runs.swap_remove(runs.len() / 2));
    }
    Ok(out)
}

/// One bridge round trip over zenoh: the orchestrator's router puts a tick's `HostSensors` for
/// `buoys` buoys (each frame with 25 deliveries named) to a host's client session over TCP on
/// loopback, which hands it to a thread that puts it back. Median over `rounds`, µs, and the
/// batch's size, bytes.
pub fn host_round_trip(buoys: usize, rounds: usize) -> anyhow::Result<(usize, f64)> {
    use zenoh::Wait;
    let port = 29_000 + (std::process::id() % 1000) as u16;
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let open = |json: String| -> anyhow::Result<zenoh::Session> {
        let config = zenoh::Config::from_json5(&json).map_err(|e| anyhow::anyhow!("zenoh configuration: {e}"))?;
        zenoh::open(config).wait().map_err(|e| anyhow::anyhow!("zenoh: {e}"))
    };
    // The real configuration: the host logged in, under the router's access control.
    let dir = std::env::temp_dir().join(format!("bst-bench-rtt-{}", std::process::id()));
    let _removed = RemovedOnDrop(dir.clone());
    std::fs::create_dir_all(&dir)?;
    let credentials = dir.join("credentials.txt");
    let key = "bench-key-0123456789";
    crate::run::write_private(&credentials, &format!("h1:{key}\n"))?;
    let router = open(swarm_link::host_config::orchestrator(&endpoint, &credentials.display().to_string(), &["h1".to_owned()]))?;
    let client = open(swarm_link::host_config::host(&endpoint, "h1", key))?;
    let (ping_key, pong_key) = (swarm_link::host_keys::sensors("h1"), swarm_link::host_keys::answers("h1"));
    let (ping_tx, ping_rx) = std::sync::mpsc::channel::<Vec<u8>>();
    let _ping = client.declare_subscriber(ping_key.clone()).callback(move |s| {
        let _ = ping_tx.send(s.payload().to_bytes().into_owned());
    }).wait().map_err(|e| anyhow::anyhow!("zenoh: {e}"))?;
    let echo = {
        let client = client.clone();
        std::thread::spawn(move || {
            while let Ok(bytes) = ping_rx.recv() {
                if bytes.is_empty() || client.put(pong_key.clone(), bytes).express(true).wait().is_err() {
                    break;
                }
            }
        })
    };
    let (pong_tx, pong_rx) = std::sync::mpsc::channel::<Vec<u8>>();
    let _pong = router.declare_subscriber(swarm_link::host_keys::answers("h1")).callback(move |s| {
        let _ = pong_tx.send(s.payload().to_bytes().into_owned());
    }).wait().map_err(|e| anyhow::anyhow!("zenoh: {e}"))?;
    let frame = swarm_core::wire::SensorFrame {
        tick: 1,
        t_ns: 100_000_000,
        gps: Some(swarm_core::wire::GpsFix { position: swarm_core::LatLon { lat_deg: 1.3, lon_deg: 103.9 }, quality: swarm_core::wire::FixQuality::Fix3D, t_ns: 1, velocity_mps: [0.1, 0.2] }),
        heading_rad: Some(1.0),
        battery_fraction: 0.9,
        // Digests are eight random-looking bytes: postcard spends ten on each.
        radio_delivered: (1..=25u64).map(|i| i.wrapping_mul(0x9E37_79B9_7F4A_7C15)).collect(),
    };
    let batch = swarm_core::wire::encode(&swarm_core::wire::HostSensors { tick: 1, frames: (0..buoys as u32).map(|i| (i, frame.clone())).collect() });
    // Until the routes are in place: the first pongs.
    let mut times = Vec::with_capacity(rounds);
    let deadline = Instant::now() + Duration::from_secs(10);
    while Instant::now() < deadline {
        router.put(ping_key.clone(), batch.clone()).express(true).wait().map_err(|e| anyhow::anyhow!("zenoh: {e}"))?;
        if pong_rx.recv_timeout(Duration::from_millis(100)).is_ok() {
            break;
        }
    }
    while pong_rx.try_recv().is_ok() {}
    for _ in 0..rounds {
        let start = Instant::now();
        router.put(ping_key.clone(), batch.clone()).express(true).wait().map_err(|e| anyhow::anyhow!("zenoh: {e}"))?;
        pong_rx.recv_timeout(Duration::from_secs(5)).map_err(|_| anyhow::anyhow!("no pong within 5 s"))?;
        times.push(start.elapsed().as_secs_f64() * 1e6);
    }
    let _ = router.put(ping_key, Vec::<u8>::new()).wait();
    drop(_ping);
    let _ = echo.join();
    Ok((batch.len(), middle(times)))
}
