//! The battery: a store of energy drained by a base load (computer, radio, GPS, fans) and by the
//! thrusters. Electrical power of a thruster grows with thrust to the power 3/2 (momentum theory
//! of an ideal propeller, `P = T^1.5 / sqrt(2 rho A)`, divided by an efficiency); the coefficient
//! per class is in `docs/world-models.md`. Empty, the buoy's thrusters stop.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BatteryParams {
    pub capacity_wh: f64,
    pub base_load_w: f64,
    /// Electrical power of one thruster per N^1.5 of thrust, W/N^1.5.
    pub thruster_w_per_n15: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Battery {
    pub params: BatteryParams,
    pub energy_j: f64,
}

impl Battery {
    pub fn full(params: BatteryParams) -> Self {
        Self { params, energy_j: params.capacity_wh * 3600.0 }
    }

    pub fn fraction(&self) -> f64 {
        (self.energy_j / (self.params.capacity_wh * 3600.0)).clamp(0.0, 1.0)
    }

    pub fn empty(&self) -> bool {
        self.energy_j <= 0.0
    }

    /// Electrical power drawn with these thruster forces, W.
    pub fn power_w(&self, thrusts_n: [f64; 3]) -> f64 {
        self.params.base_load_w + thrusts_n.iter().map(|t| self.params.thruster_w_per_n15 * t.abs().powf(1.5)).sum::<f64>()
    }

    pub fn drain(&mut self, thrusts_n: [f64; 3], dt_s: f64) {
        self.energy_j = (self.energy_j - self.power_w(thrusts_n) * dt_s).max(0.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn drains_at_base_load_and_thrust_power() {
        let params = BatteryParams { capacity_wh: 1.0, base_load_w: 3.6, thruster_w_per_n15: 2.0 };
        let mut b = Battery::full(params);
        assert!(!b.empty() && b.fraction() == 1.0);
        b.drain([0.0; 3], 500.0);
        assert!(!b.empty());
        assert!((b.fraction() - 0.5).abs() < 1e-12);
        // Three thrusters at 4 N: 3 * 2 * 8 = 48 W on top of 3.6 W.
        assert!((b.power_w([4.0, -4.0, 4.0]) - 51.6).abs() < 1e-12);
        b.drain([4.0; 3], 1000.0);
        assert!(b.empty() && b.fraction() == 0.0);
    }
}
