//! `orchestrator bench ...` (the `swarm-bench` binary): benchmarks that print figures, never timed assertions: the model's
//! hot paths ([`model`]), the emulated swarm ([`run`]), the live view ([`live`]), the radio's
//! authentication ([`auth`]), the tick protocol's wake-ups ([`wake`]), runs over several hosts
//! ([`hosts`]), reading a trial's logs ([`logs`]) and campaigns' throughput and Slurm's overhead
//! ([`campaign`], on a one-node cluster of its own: [`slurm`]). Medians over repeats: the machine is noisy.

pub mod auth;
pub mod campaign;
pub mod hosts;
pub mod live;
pub mod logs;
pub mod model;
pub mod run;
pub mod slurm;
pub mod wake;

use std::time::{Duration, Instant};

/// The median of `values` (the upper of the two middle ones), NaN if there are none.
pub fn middle(mut values: Vec<f64>) -> f64 {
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

/// Removes a directory when dropped, on every way out, unless it is to be kept.
pub struct RemovedOnDrop(pub std::path::PathBuf);

impl RemovedOnDrop {
    /// Keeps the directory (a failed run's recording and logs, for the user to read).
    pub fn keep(self) -> std::path::PathBuf {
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
