//! What a buoy's GPS receiver and compass report, given the truth. The agent only ever sees this.

use rand::Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};
use swarm_core::wire::{FixQuality, GpsFix, SimNanos, nanos};
use swarm_core::{LocalFrame, Vec2};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GpsConfig {
    /// Fixes per second.
    pub rate_hz: f64,
    /// Standard deviation of the white position noise, per axis, m.
    pub noise_m: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CompassConfig {
    /// Standard deviation of the white heading noise, rad.
    pub noise_rad: f64,
}

/// One buoy's GPS receiver.
#[derive(Debug, Clone)]
pub struct Gps {
    config: GpsConfig,
    next_fix_ns: SimNanos,
}

impl Gps {
    pub fn new(config: GpsConfig) -> Self {
        Self { config, next_fix_ns: 0 }
    }

    /// A fix if one is due at `now`.
    pub fn sample(&mut self, now: SimNanos, truth: Vec2, frame: &LocalFrame, rng: &mut impl Rng) -> Option<GpsFix> {
        if now < self.next_fix_ns {
            return None;
        }
        self.next_fix_ns += nanos(1.0 / self.config.rate_hz);
        let noise = if self.config.noise_m > 0.0 {
            let n = Normal::new(0.0, self.config.noise_m).expect("finite noise");
            Vec2::new(n.sample(rng), n.sample(rng))
        } else {
            Vec2::zeros()
        };
        Some(GpsFix { position: frame.to_geodetic(truth + noise), quality: FixQuality::Fix3D, t_ns: now })
    }
}

pub fn compass(config: &CompassConfig, heading_rad: f64, rng: &mut impl Rng) -> f64 {
    let noise = if config.noise_rad > 0.0 { Normal::new(0.0, config.noise_rad).expect("finite noise").sample(rng) } else { 0.0 };
    (heading_rad + noise).rem_euclid(std::f64::consts::TAU)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use swarm_core::LatLon;

    #[test]
    fn fixes_at_the_configured_rate_and_noise() {
        let frame = LocalFrame::new(LatLon { lat_deg: 1.34, lon_deg: 103.93 });
        let mut gps = Gps::new(GpsConfig { rate_hz: 5.0, noise_m: 2.0 });
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut errors = Vec::new();
        for k in 0..20_000u64 {
            if let Some(fix) = gps.sample(k * 100_000_000, Vec2::new(10.0, 20.0), &frame, &mut rng) {
                errors.push(frame.to_local(fix.position) - Vec2::new(10.0, 20.0));
            }
        }
        assert_eq!(errors.len(), 10_000, "5 Hz over 2000 s");
        let var_x = errors.iter().map(|e| e.x * e.x).sum::<f64>() / errors.len() as f64;
        // The sample variance of 10,000 normals is within 3% of sigma^2 = 4 with probability > 0.99.
        assert!((var_x / 4.0 - 1.0).abs() < 0.05, "variance {var_x}");
    }

    #[test]
    fn zero_noise_is_exact() {
        let frame = LocalFrame::new(LatLon { lat_deg: 1.34, lon_deg: 103.93 });
        let mut gps = Gps::new(GpsConfig { rate_hz: 10.0, noise_m: 0.0 });
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let fix = gps.sample(0, Vec2::new(-3.0, 4.0), &frame, &mut rng).unwrap();
        assert!((frame.to_local(fix.position) - Vec2::new(-3.0, 4.0)).norm() < 1e-6);
    }
}
