//! The fleet and its missions, as a scenario gives them: what the run, the pre-flight check, the
//! operator's console and the ideal replay all start from.

use rand::{Rng, SeedableRng};
use swarm_core::wire::{self, Mission};
use swarm_scenario::Loaded;
use world_model::class::ClassParams;

/// The ground station's radio node.
pub const GROUND: &str = "gs";

/// Every buoy of the fleet, with its start and its `v0_i`: ids in the order of the `[[fleet]]`
/// entries; headings not given are drawn from `seed`.
pub fn fleet(scenario: &Loaded, seed: u64) -> (Vec<world::BuoySetup>, Vec<f64>) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x6865_6164);
    let mut buoys = Vec::new();
    let mut speeds = Vec::new();
    for entry in &scenario.scenario.fleet {
        let positions: Vec<[f64; 2]> = match (&entry.positions_m, entry.launch_m) {
            (Some(p), _) => p.clone(),
            (None, Some(launch)) => grid(launch, entry.count, entry.spacing_m),
            (None, None) => unreachable!("validated"),
        };
        let mut params = ClassParams::of(entry.class);
        if let Some(wh) = entry.battery_wh {
            params.battery.capacity_wh = wh;
        }
        if let Some(d) = entry.drag_quadratic_n_s2_per_m2 {
            params.hull.drag_quadratic_n_s2_per_m2 = d;
        }
        if let Some(m) = entry.added_mass_kg {
            params.hull.added_mass_kg = m;
        }
        for p in positions {
            let id = buoys.len() as u32;
            let heading = entry.heading_deg.map_or_else(|| rng.random_range(0.0..std::f64::consts::TAU), f64::to_radians);
            buoys.push(world::BuoySetup { id, node: format!("b{id}"), class: entry.class, params, start_m: p, start_heading_rad: heading });
            speeds.push(entry.max_speed_mps.unwrap_or(params.nominal_speed_mps));
        }
    }
    (buoys, speeds)
}

/// The ground station's missions, one per leg of the plan.
pub fn missions(scenario: &Loaded) -> anyhow::Result<Vec<Mission>> {
    let s = &scenario.scenario;
    Ok(scenario
        .legs()?
        .into_iter()
        .enumerate()
        .map(|(i, (start_s, target))| Mission {
            seq: i as u64 + 1,
            origin: scenario.origin(),
            target,
            swarm_size: scenario.fleet_size() as u32,
            speed_rule: s.control.speed_rule,
            start_ns: wire::nanos(start_s),
            mode: swarm_core::wire::MissionMode::Cover,
            issued_ns: 0,
        })
        .collect())
}

/// `count` positions on a square grid centred on `launch`.
fn grid(launch: [f64; 2], count: usize, spacing_m: f64) -> Vec<[f64; 2]> {
    let side = (count as f64).sqrt().ceil() as usize;
    let offset = (side as f64 - 1.0) / 2.0;
    (0..count)
        .map(|k| {
            let (row, col) = (k / side, k % side);
            [launch[0] + (col as f64 - offset) * spacing_m, launch[1] + (row as f64 - offset) * spacing_m]
        })
        .collect()
}

/// The agent's knowledge of its own hull, from calibration: the world's hull as it is.
pub fn hull_calibration(h: &world_model::hull::HullParams) -> buoy_behaviour::thrust::HullCalibration {
    buoy_behaviour::thrust::HullCalibration {
        effective_mass_kg: h.mass_kg + h.added_mass_kg,
        max_thrust_n: h.max_thrust_n,
        drag_linear_n_s_per_m: h.drag_linear_n_s_per_m,
        drag_quadratic_n_s2_per_m2: h.drag_quadratic_n_s2_per_m2,
        thrust_curve_exponent: h.thrust_curve_exponent,
    }
}
