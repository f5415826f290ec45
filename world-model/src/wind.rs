//! Wind: a mean vector plus gusts, each horizontal component of the gust an Ornstein-Uhlenbeck
//! process with standard deviation `gust_mps` and correlation time `gust_time_s`, the same over
//! the whole (small) site. It pushes each hull by its above-water area (windage),
//! `F = 1/2 rho_air C_d A |u - v| (u - v)`, and drags the surface water along at
//! `surface_drift` times its speed.
//!
//! The OU step is exact for any time step: `x' = x e^(-dt/tau) + sigma sqrt(1 - e^(-2 dt/tau)) n`.

use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};
use swarm_core::Vec2;

/// Density of air at 30 °C, sea level (a tropical reservoir), kg/m³.
pub const AIR_DENSITY_KG_M3: f64 = 1.164;

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WindConfig {
    /// Mean wind speed, m/s (at the buoys' height).
    pub speed_mps: f64,
    /// Direction the wind blows *towards*, degrees counter-clockwise from east.
    pub towards_deg: f64,
    /// Standard deviation of each gust component, m/s.
    pub gust_mps: f64,
    /// Correlation time of the gusts, s.
    pub gust_time_s: f64,
    /// Surface water drift as a fraction of the wind speed (about 0.03 at sea; less on a
    /// sheltered reservoir).
    pub surface_drift: f64,
}

impl Default for WindConfig {
    fn default() -> Self {
        Self { speed_mps: 0.0, towards_deg: 0.0, gust_mps: 0.0, gust_time_s: 10.0, surface_drift: 0.0 }
    }
}

#[derive(Debug, Clone)]
pub struct Wind {
    config: WindConfig,
    gust: Vec2,
}

impl Wind {
    pub fn new(config: WindConfig, rng: &mut impl Rng) -> Self {
        // Start in the stationary distribution, not at zero.
        let gust = Vec2::new(normal(rng), normal(rng)) * config.gust_mps;
        Self { config, gust }
    }

    pub fn mean(&self) -> Vec2 {
        let a = self.config.towards_deg.to_radians();
        self.config.speed_mps * Vec2::new(a.cos(), a.sin())
    }

    /// The wind now, m/s.
    pub fn velocity(&self) -> Vec2 {
        self.mean() + self.gust
    }

    /// The wind-driven surface drift, m/s.
    pub fn surface_drift(&self) -> Vec2 {
        self.config.surface_drift * self.velocity()
    }

    pub fn step(&mut self, dt_s: f64, rng: &mut impl Rng) {
        if self.config.gust_mps == 0.0 {
            return;
        }
        let decay = (-dt_s / self.config.gust_time_s).exp();
        let kick = self.config.gust_mps * (1.0 - decay * decay).sqrt();
        self.gust = self.gust * decay + Vec2::new(normal(rng), normal(rng)) * kick;
    }
}

fn normal(rng: &mut impl Rng) -> f64 {
    StandardNormal.sample(rng)
}

/// Force of the wind `wind` on a hull moving at `hull_velocity`, with windage `area_m2` and drag
/// coefficient `cd`, N.
pub fn windage_force(wind: Vec2, hull_velocity: Vec2, area_m2: f64, cd: f64) -> Vec2 {
    let relative = wind - hull_velocity;
    0.5 * AIR_DENSITY_KG_M3 * cd * area_m2 * relative.norm() * relative
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn gusts_have_the_set_variance_and_correlation_time() {
        let config = WindConfig { speed_mps: 5.0, towards_deg: 90.0, gust_mps: 1.5, gust_time_s: 8.0, surface_drift: 0.0 };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let mut wind = Wind::new(config, &mut rng);
        let dt = 0.5;
        let n = 400_000;
        let xs: Vec<f64> = (0..n)
            .map(|_| {
                wind.step(dt, &mut rng);
                wind.velocity().x
            })
            .collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        // 400,000 samples with tau/dt = 16 are about 12,500 independent ones: the variance is
        // good to about 2% (1 sigma), the lag-tau autocorrelation to about 0.01.
        assert!(mean.abs() < 0.1, "mean gust {mean}");
        assert!((var / 2.25 - 1.0).abs() < 0.08, "variance {var}");
        let lag = (8.0 / dt) as usize;
        let auto = xs.windows(lag + 1).map(|w| (w[0] - mean) * (w[lag] - mean)).sum::<f64>() / ((n - lag) as f64 * var);
        assert!((auto - (-1.0f64).exp()).abs() < 0.05, "autocorrelation at tau {auto}");
        assert!((wind.mean() - Vec2::new(0.0, 5.0)).norm() < 1e-12);
    }

    #[test]
    fn the_gusts_time_is_time_at_every_step() {
        // The OU step is exact for any step: stepped every 0.05, 0.5, 2 or 8 s, the gust is
        // correlated e^-1 at a lag of its 8 s, and keeps its variance. A gust that decayed once a
        // step whatever its length would be e^-(8 / dt) at that lag.
        let config = WindConfig { speed_mps: 0.0, towards_deg: 0.0, gust_mps: 1.0, gust_time_s: 8.0, surface_drift: 0.0 };
        for dt in [0.05, 0.5, 2.0, 8.0] {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
            let mut wind = Wind::new(config, &mut rng);
            let n = (160_000.0 / dt) as usize;
            let xs: Vec<f64> = (0..n)
                .map(|_| {
                    wind.step(dt, &mut rng);
                    wind.velocity().x
                })
                .collect();
            let mean = xs.iter().sum::<f64>() / n as f64;
            let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
            let lag = (8.0 / dt) as usize;
            let auto = xs.windows(lag + 1).map(|w| (w[0] - mean) * (w[lag] - mean)).sum::<f64>() / ((n - lag) as f64 * var);
            // 20,000 correlation times: the variance good to 1%, the correlation to 0.01.
            assert!((var - 1.0).abs() < 0.05, "step {dt} s: variance {var}");
            assert!((auto - (-1.0f64).exp()).abs() < 0.04, "step {dt} s: correlation {auto:.3} at 8 s");
        }
    }

    #[test]
    fn windage_pushes_along_the_relative_wind() {
        let f = windage_force(Vec2::new(10.0, 0.0), Vec2::zeros(), 0.04, 0.5);
        assert!((f.x - 0.5 * AIR_DENSITY_KG_M3 * 0.5 * 0.04 * 100.0).abs() < 1e-12 && f.y == 0.0);
        assert_eq!(windage_force(Vec2::new(1.0, 1.0), Vec2::new(1.0, 1.0), 0.04, 0.5), Vec2::zeros());
        // The surface drift: 3% of a steady 5 m/s wind towards the north.
        let steady = WindConfig { speed_mps: 5.0, towards_deg: 90.0, gust_mps: 0.0, gust_time_s: 8.0, surface_drift: 0.03 };
        let wind = Wind::new(steady, &mut rand_chacha::ChaCha8Rng::seed_from_u64(1));
        assert!((wind.surface_drift() - Vec2::new(0.0, 0.15)).norm() < 1e-12, "{}", wind.surface_drift());
    }
}
