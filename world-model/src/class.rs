//! The two buoy designs as the world models them: hull, windage and battery. Every number and
//! its source is in `docs/world-models.md`.

use serde::{Deserialize, Serialize};
use swarm_core::Vec2;
use swarm_core::wire::BuoyClass;

use crate::battery::BatteryParams;
use crate::hull::{Environment, Hull, HullParams, ORBITAL_DEPTH_M};
use crate::waves::Sea;

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClassParams {
    pub hull: HullParams,
    /// Above-water area facing the wind, m².
    pub windage_area_m2: f64,
    /// Its drag coefficient in air.
    pub windage_cd: f64,
    pub battery: BatteryParams,
    /// The speed of nominal operation (the control law's `v0`), m/s.
    pub nominal_speed_mps: f64,
}

impl ClassParams {
    pub fn of(class: BuoyClass) -> Self {
        match class {
            BuoyClass::V1 => ClassParams {
                hull: HullParams::of(class),
                windage_area_m2: 0.060,
                windage_cd: 0.8,
                battery: BatteryParams { capacity_wh: 74.0, base_load_w: 4.5, thruster_w_per_n15: 1.5 },
                nominal_speed_mps: 0.5,
            },
            BuoyClass::V2 => ClassParams {
                hull: HullParams::of(class),
                windage_area_m2: 0.048,
                windage_cd: 0.9,
                battery: BatteryParams { capacity_wh: 111.0, base_load_w: 6.0, thruster_w_per_n15: 1.24 },
                nominal_speed_mps: 0.9,
            },
        }
    }

    /// Where a free hull's GPS antenna is, tick by tick, in `sea`: the hull (of this class,
    /// unpowered, in still water and still air otherwise) stepped as the world steps it from the
    /// origin at time 0, its mast of `antenna_m` tilted with the surface (`World::sense`). What
    /// the waves alone do to a still buoy's fixes: its orbital excursion, its drift and the
    /// drift's slow swell with the wave groups, and its mast's swing.
    pub fn still_antenna_m(&self, sea: &Sea, antenna_m: f64, tick_s: f64, ticks: usize) -> Vec<Vec2> {
        let mut hull = Hull::new(self.hull, Vec2::zeros(), 0.0);
        (0..ticks)
            .map(|k| {
                let t = k as f64 * tick_s;
                let slope = sea.felt_by_hull(hull.position, ORBITAL_DEPTH_M, t).1;
                let at = hull.position + sea.towards() * (antenna_m * slope / slope.hypot(1.0));
                let env = Environment { current_mps: Vec2::zeros(), force_n: crate::wind::windage_force(Vec2::zeros(), hull.velocity, self.windage_area_m2, self.windage_cd) };
                hull.step_in([0.0; 3], &env, sea, t, tick_s, 10);
                at
            })
            .collect()
    }
}
