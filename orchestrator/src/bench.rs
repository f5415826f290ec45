//! `orchestrator bench model`: throughput of the model's hot paths, as medians over repeats.

use std::hint::black_box;
use std::time::{Duration, Instant};

use agent::control::{ControlParams, SpeedRule, control};
use swarm_core::{Area, Peanut, Vec2};

use crate::ideal::uniform_start;
use crate::metrics::{MetricArea, equal_area_radius};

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
    let mut rates: Vec<f64> = (0..repeats)
        .map(|_| {
            let t = Instant::now();
            for _ in 0..batch {
                f();
            }
            (batch * work) as f64 / t.elapsed().as_secs_f64()
        })
        .collect();
    rates.sort_by(f64::total_cmp);
    rates[rates.len() / 2]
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
