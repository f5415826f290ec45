//! The model's hot paths: control-law and metric evaluations per second.

use std::hint::black_box;
use std::time::Duration;

use buoy_behaviour::control::{ControlParams, control};
use swarm_analysis::ideal::uniform_start;
use swarm_analysis::metrics::{MetricArea, equal_area_radius};
use swarm_core::{Area, Peanut, SpeedRule, Vec2};

use crate::median_rate;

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
