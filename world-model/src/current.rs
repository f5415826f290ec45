//! Water current: a uniform drift plus an optional gyre, a vortex whose tangential speed rises
//! linearly from its centre to `gyre_speed_mps` at `gyre_radius_m` and decays as a Gaussian
//! beyond (a Lamb-Oseen-like profile), counter-clockwise for positive speeds.

use serde::{Deserialize, Serialize};
use swarm_core::Vec2;

#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CurrentConfig {
    /// Uniform drift, east/north, m/s.
    #[serde(default)]
    pub drift_mps: [f64; 2],
    #[serde(default)]
    pub gyre_center_m: [f64; 2],
    /// Radius of the gyre's fastest ring, m; 0: no gyre.
    #[serde(default)]
    pub gyre_radius_m: f64,
    /// Tangential speed at that ring, m/s (negative: clockwise).
    #[serde(default)]
    pub gyre_speed_mps: f64,
}

impl CurrentConfig {
    /// The current at `p`, m/s.
    pub fn at(&self, p: Vec2) -> Vec2 {
        let mut v = Vec2::from(self.drift_mps);
        if self.gyre_radius_m > 0.0 && self.gyre_speed_mps != 0.0 {
            let d = p - Vec2::from(self.gyre_center_m);
            let s = d.norm() / self.gyre_radius_m;
            // Peaks at s = 1 with value 1: s * exp((1 - s^2) / 2).
            let speed = self.gyre_speed_mps * s * ((1.0 - s * s) / 2.0).exp();
            if d.norm() > 0.0 {
                v += speed * Vec2::new(-d.y, d.x) / d.norm();
            }
        }
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uniform_drift_everywhere() {
        let c = CurrentConfig { drift_mps: [0.1, -0.05], ..Default::default() };
        assert_eq!(c.at(Vec2::new(100.0, -3.0)), Vec2::new(0.1, -0.05));
    }

    #[test]
    fn gyre_turns_counter_clockwise_and_peaks_at_its_radius() {
        let c = CurrentConfig { gyre_center_m: [10.0, 0.0], gyre_radius_m: 20.0, gyre_speed_mps: 0.2, ..Default::default() };
        let east_of_centre = c.at(Vec2::new(30.0, 0.0));
        assert!((east_of_centre - Vec2::new(0.0, 0.2)).norm() < 1e-12, "{east_of_centre:?}");
        assert!(c.at(Vec2::new(10.0, 0.0)).norm() == 0.0);
        assert!(c.at(Vec2::new(25.0, 0.0)).norm() < 0.2 && c.at(Vec2::new(40.0, 0.0)).norm() < 0.2);
        assert!(c.at(Vec2::new(200.0, 0.0)).norm() < 1e-6, "far away the gyre is gone");
        // North of the centre, at the fastest ring: westward (counter-clockwise), with the drift.
        let c = CurrentConfig { drift_mps: [0.05, 0.0], ..c };
        assert!((c.at(Vec2::new(10.0, 20.0)) - Vec2::new(-0.15, 0.0)).norm() < 1e-12, "{:?}", c.at(Vec2::new(10.0, 20.0)));
        // No gyre without both a radius and a speed: the drift alone.
        let no_radius = CurrentConfig { gyre_radius_m: 0.0, ..c };
        assert_eq!(no_radius.at(Vec2::new(30.0, 0.0)), Vec2::new(0.05, 0.0));
        let no_speed = CurrentConfig { gyre_speed_mps: 0.0, ..c };
        assert_eq!(no_speed.at(Vec2::new(30.0, 0.0)), Vec2::new(0.05, 0.0));
    }
}
