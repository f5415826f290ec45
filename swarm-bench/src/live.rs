//! What the live view costs a tick: off, served, and watched by a viewer.

use crate::RemovedOnDrop;
use crate::run::run_scenario_text;
use std::time::Duration;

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
                let opts = orchestrator::plan::options::RunOptions { out: run_dir.clone(), live, ..Default::default() };
                let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
                let viewer = (variant == "watched").then(|| {
                    let (stop, url_file) = (stop.clone(), run_dir.join("live.url"));
                    std::thread::spawn(move || -> anyhow::Result<(u64, u64)> {
                        while !url_file.exists() {
                            anyhow::ensure!(!stop.load(std::sync::atomic::Ordering::Relaxed), "the run never served");
                            std::thread::sleep(Duration::from_millis(20));
                        }
                        std::thread::sleep(Duration::from_millis(50));
                        swarm_recorder::live::watch(std::fs::read_to_string(&url_file)?.trim(), &stop)
                    })
                });
                let summary = orchestrator::run::run(&loaded, &opts);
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
