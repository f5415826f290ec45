//! The two buoy designs as the world models them: hull, windage and battery. Every number and
//! its source is in `docs/world-models.md`.

use serde::{Deserialize, Serialize};
use swarm_core::wire::BuoyClass;

use crate::battery::BatteryParams;
use crate::hull::HullParams;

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
}
