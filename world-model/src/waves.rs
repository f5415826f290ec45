//! Waves: a long-crested, deep-water sea drawn from the JONSWAP spectrum (Pierson-Moskowitz is
//! its `gamma = 1`), given a significant wave height and a peak period, or grown from the wind's
//! speed over a fetch. Linear (Airy) theory, a sum of sinusoids with random phases: the surface's
//! elevation, its slope, the water's orbital velocity and displacement at the surface, and the
//! Stokes drift, the mean forward drift of a floating body. Above the mean surface the
//! kinematics are carried by Wheeler's stretching, never by extrapolating the exponential (under
//! a crest a short component would grow by `e^(k eta)`). Sources: `docs/world-models.md`,
//! "Waves".

use std::f64::consts::PI;

use rand::Rng;
use serde::{Deserialize, Serialize};
use swarm_core::Vec2;

/// Standard gravity, m/s².
pub const G_MPS2: f64 = 9.80665;

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WaveConfig {
    /// Significant wave height, `H_s = 4 sqrt(m0)`, m (0: a flat sea, the default).
    #[serde(default)]
    pub hs_m: f64,
    /// Peak period, s.
    #[serde(default = "default_tp_s")]
    pub tp_s: f64,
    /// JONSWAP's peak enhancement: 1 is Pierson-Moskowitz's fully developed sea, 3.3 JONSWAP's
    /// mean for a growing one.
    #[serde(default = "default_gamma")]
    pub gamma: f64,
    /// The direction the waves travel towards, degrees counter-clockwise from east.
    #[serde(default)]
    pub towards_deg: f64,
    /// Sinusoids the sea is drawn with.
    #[serde(default = "default_components")]
    pub components: usize,
}

fn default_tp_s() -> f64 {
    2.0
}

fn default_gamma() -> f64 {
    3.3
}

fn default_components() -> usize {
    128
}

impl Default for WaveConfig {
    fn default() -> Self {
        Self { hs_m: 0.0, tp_s: default_tp_s(), gamma: default_gamma(), towards_deg: 0.0, components: default_components() }
    }
}

impl WaveConfig {
    /// The sea a wind of `speed_mps` (at 10 m) raises over `fetch_m` of open water: JONSWAP's
    /// fetch-limited growth (Hasselmann et al. 1973), `g H_s / U² = 1.6e-3 (g F / U²)^(1/2)` and
    /// `g T_p / U = 0.286 (g F / U²)^(1/3)`, capped at Pierson-Moskowitz's fully developed sea
    /// (`g H_s / U² = 0.243`, `g T_p / U = 7.70`, at 10 m). Peak enhancement 3.3 while growing,
    /// 1 once fully developed.
    pub fn from_wind(speed_mps: f64, fetch_m: f64, towards_deg: f64) -> Self {
        let u = speed_mps.max(0.0);
        if u == 0.0 || fetch_m <= 0.0 {
            return Self { towards_deg, ..Self::default() };
        }
        let chi = G_MPS2 * fetch_m / (u * u);
        let (hs, tp) = (1.6e-3 * chi.sqrt() * u * u / G_MPS2, 0.286 * chi.cbrt() * u / G_MPS2);
        let (hs_full, tp_full) = (0.243 * u * u / G_MPS2, 7.70 * u / G_MPS2);
        let developed = hs >= hs_full;
        Self { hs_m: hs.min(hs_full), tp_s: tp.min(tp_full), gamma: if developed { 1.0 } else { 3.3 }, towards_deg, ..Self::default() }
    }

    /// The sea's significant steepness `2 pi H_s / (g T_p²)`: its height over the peak's
    /// deep-water wavelength, times 2 pi.
    pub fn steepness(&self) -> f64 {
        2.0 * PI * self.hs_m / (G_MPS2 * self.tp_s * self.tp_s)
    }

    /// What is wrong with the configuration, by field name.
    pub fn check(&self) -> Result<(), (&'static str, String)> {
        let bad = |field, why: &str, v: f64| Err((field, format!("{why}, got {v}")));
        if !(self.hs_m >= 0.0 && self.hs_m.is_finite()) {
            return bad("hs_m", "must be a height in metres, 0 or more", self.hs_m);
        }
        if !(TP_RANGE_S.0..=TP_RANGE_S.1).contains(&self.tp_s) {
            return bad("tp_s", &format!("must be a peak period of {} to {} s (the model's deep-water gravity waves, long against the hull)", TP_RANGE_S.0, TP_RANGE_S.1), self.tp_s);
        }
        if self.hs_m > 0.0 {
            let (steepness, limit) = (self.steepness(), max_steepness(self.tp_s));
            if steepness > limit {
                let hs_max = limit * G_MPS2 * self.tp_s * self.tp_s / (2.0 * PI);
                return Err((
                    "hs_m",
                    format!(
                        "a sea of {} m at a {} s peak is steeper than waves stand (2 pi Hs / (g Tp²) = 1/{:.1}, the breaking limit 1/{:.0}: at most {hs_max:.2} m), got {}",
                        self.hs_m,
                        self.tp_s,
                        1.0 / steepness,
                        1.0 / limit,
                        self.hs_m
                    ),
                ));
            }
        }
        if !(1.0..=10.0).contains(&self.gamma) {
            return bad("gamma", "must be in [1, 10] (1: Pierson-Moskowitz, 3.3: JONSWAP)", self.gamma);
        }
        if !self.towards_deg.is_finite() {
            return bad("towards_deg", "must be an angle in degrees", self.towards_deg);
        }
        if !(1..=4096).contains(&self.components) {
            return Err(("components", format!("must be 1 to 4096, got {}", self.components)));
        }
        Ok(())
    }
}

/// Bins of the spectral integrals below, equal in `ln w` over [`BAND`]: fine enough that
/// `cos(w tau)` is resolved out to lags of minutes.
const INTEGRAL_BINS: usize = 20_000;

impl WaveConfig {
    /// The spectrum over [`BAND`] as `(w, S(w) dw)`, scaled so that it sums to `(H_s / 4)²`:
    /// what the sea is drawn from, integrated instead of drawn.
    fn bins(&self) -> Vec<(f64, f64)> {
        if self.hs_m == 0.0 {
            return Vec::new();
        }
        let wp = 2.0 * PI / self.tp_s;
        let ratio = (BAND.1 / BAND.0).ln() / INTEGRAL_BINS as f64;
        let mut bins: Vec<(f64, f64)> = (0..INTEGRAL_BINS)
            .map(|i| {
                let (lo, hi) = (BAND.0 * wp * (ratio * i as f64).exp(), BAND.0 * wp * (ratio * (i + 1) as f64).exp());
                let w = 0.5 * (lo + hi);
                (w, jonswap_shape(w, wp, self.gamma) * (hi - lo))
            })
            .collect();
        let m0: f64 = bins.iter().map(|b| b.1).sum();
        let scale = (self.hs_m / 4.0).powi(2) / m0;
        bins.iter_mut().for_each(|b| b.1 *= scale);
        bins
    }

    /// Linear theory's mean drift of a free hull `depth_m` below the surface, along the waves,
    /// m/s: `int S(w) w k (e^(-2 k d) + e^(-k d)) dw`, the horizontal excursion's share and the
    /// heave's (`Sea::felt_by_hull`). What an unpowered buoy drifts at in this sea beside the
    /// current and the wind.
    pub fn hull_drift_mps(&self, depth_m: f64) -> f64 {
        self.bins()
            .iter()
            .map(|(w, s)| {
                let k = w * w / G_MPS2;
                s * w * k * ((-2.0 * k * depth_m).exp() + (-k * depth_m).exp())
            })
            .sum()
    }

    /// What the waves add to a still hull's GPS fixes along their direction, as the structure
    /// function `D(tau) = int S_x(w) (1 - cos(w tau)) dw` at each lag (m², s): the hull's own
    /// orbital excursion `a e^(-k d)` and its mast's swing `h a k` (the tilt `a k` times the
    /// antenna's height), in phase, so `S_x = S (e^(-k d) + h k)²`.
    pub fn fix_structure_m2(&self, depth_m: f64, antenna_m: f64, lags_s: &[f64]) -> Vec<f64> {
        let motion: Vec<(f64, f64)> = self
            .bins()
            .iter()
            .map(|(w, s)| {
                let k = w * w / G_MPS2;
                (*w, s * ((-k * depth_m).exp() + antenna_m * k).powi(2))
            })
            .collect();
        lags_s.iter().map(|tau| motion.iter().map(|(w, s)| s * (1.0 - (w * tau).cos())).sum()).collect()
    }
}

/// The peak periods the model holds for, s: below 0.8 s the peak's waves are shorter than three
/// hull diameters (1 m), which a 0.35 m hull no longer follows as a wave follower, and the band's
/// shortest (six times the peak's frequency, 2.8 cm long at 0.8 s) are ripples that capillarity
/// rules; above 25 s, swell longer than any deep water a buoy swarm works in.
pub const TP_RANGE_S: (f64, f64) = (0.8, 25.0);

/// The steepest sea that stands, `2 pi H_s / (g T_p²)`: 1/15 for peak periods up to 8 s, 1/25
/// from 15 s, linear between (DNV-RP-C205, "Environmental conditions and environmental loads",
/// 2010, section 3.5.5.4: the limiting average steepness of a sea state, set by breaking).
pub fn max_steepness(tp_s: f64) -> f64 {
    let f = ((tp_s - 8.0) / 7.0).clamp(0.0, 1.0);
    1.0 / 15.0 + f * (1.0 / 25.0 - 1.0 / 15.0)
}

/// JONSWAP's spectral shape at angular frequency `w` (rad/s) for a peak at `wp`, unnormalised:
/// `w^-5 exp(-5/4 (wp/w)^4) gamma^r`, `r = exp(-(w - wp)² / (2 sigma² wp²))`, sigma 0.07 below
/// the peak and 0.09 above it.
pub fn jonswap_shape(w: f64, wp: f64, gamma: f64) -> f64 {
    if w <= 0.0 {
        return 0.0;
    }
    let sigma = if w <= wp { 0.07 } else { 0.09 };
    let r = (-(w - wp).powi(2) / (2.0 * sigma * sigma * wp * wp)).exp();
    w.powi(-5) * (-1.25 * (wp / w).powi(4)).exp() * gamma.powf(r)
}

/// The band the sea is drawn over, in multiples of the peak frequency: below half the peak the
/// spectrum holds 2e-9 of the energy; above six times it, 0.1 % of the energy and 3.5 % of
/// `m2` (for Pierson-Moskowitz), left out (and `H_s` kept by scaling the rest).
pub const BAND: (f64, f64) = (0.5, 6.0);

/// One sinusoid of the sea: amplitude (m), angular frequency (rad/s), wavenumber (rad/m), phase.
#[derive(Debug, Clone, Copy)]
struct Component {
    amplitude_m: f64,
    w: f64,
    k: f64,
    phase: f64,
}

/// A realised sea: the same over the whole site for a run, from its seed.
#[derive(Debug, Clone)]
pub struct Sea {
    components: Vec<Component>,
    /// Unit vector the waves travel towards.
    towards: Vec2,
}

/// What a point on the surface feels of the waves at an instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SurfaceState {
    /// Elevation above the mean surface, m.
    pub elevation_m: f64,
    /// Horizontal displacement of the water (and a small floating body) from its mean place, m.
    pub displacement_m: Vec2,
    /// Horizontal orbital velocity, m/s.
    pub orbital_mps: Vec2,
    /// The surface's slope along the waves' direction (rise over run).
    pub slope: f64,
}

impl Sea {
    /// Draws a sea: `components` bins over [`BAND`], of equal width in the logarithm of the
    /// frequency (finest at the narrow peak), a frequency drawn uniformly within each (so that the
    /// sea never repeats), amplitudes `sqrt(2 S(w) dw)`, scaled so that the variance of the
    /// elevation is exactly `(H_s / 4)²`, and uniform random phases.
    pub fn new(config: &WaveConfig, rng: &mut impl Rng) -> Self {
        let a = config.towards_deg.to_radians();
        let towards = Vec2::new(a.cos(), a.sin());
        if config.hs_m == 0.0 {
            return Self { components: Vec::new(), towards };
        }
        let wp = 2.0 * PI / config.tp_s;
        let n = config.components.max(1);
        let ratio = (BAND.1 / BAND.0).ln() / n as f64;
        let mut components: Vec<Component> = (0..n)
            .map(|i| {
                let (lo, hi) = (BAND.0 * wp * (ratio * i as f64).exp(), BAND.0 * wp * (ratio * (i + 1) as f64).exp());
                let w = lo + rng.random::<f64>() * (hi - lo);
                let amplitude_m = (2.0 * jonswap_shape(w, wp, config.gamma) * (hi - lo)).sqrt();
                Component { amplitude_m, w, k: w * w / G_MPS2, phase: 2.0 * PI * rng.random::<f64>() }
            })
            .collect();
        let m0: f64 = components.iter().map(|c| c.amplitude_m * c.amplitude_m / 2.0).sum();
        let scale = (config.hs_m / 4.0) / m0.sqrt();
        for c in &mut components {
            c.amplitude_m *= scale;
        }
        Self { components, towards }
    }

    /// A single regular wave of amplitude `amplitude_m` and period `period_s` (a wave tank's),
    /// crest at the origin at time 0.
    pub fn regular(amplitude_m: f64, period_s: f64, towards_deg: f64) -> Self {
        let a = towards_deg.to_radians();
        let w = 2.0 * PI / period_s;
        Self { components: vec![Component { amplitude_m, w, k: w * w / G_MPS2, phase: 0.0 }], towards: Vec2::new(a.cos(), a.sin()) }
    }

    /// No waves: what a run without `[world.waves]` floats on.
    pub fn flat() -> Self {
        Self { components: Vec::new(), towards: Vec2::new(1.0, 0.0) }
    }

    /// Unit vector the waves travel towards.
    pub fn towards(&self) -> Vec2 {
        self.towards
    }

    pub fn is_flat(&self) -> bool {
        self.components.is_empty()
    }

    /// The spectral moment `m_n = sum a² w^n / 2` of the drawn sea (`m0` is the elevation's
    /// variance).
    pub fn moment(&self, n: i32) -> f64 {
        self.components.iter().map(|c| c.amplitude_m * c.amplitude_m / 2.0 * c.w.powi(n)).sum()
    }

    /// The surface at `p` (m, site frame) and time `t_s`.
    pub fn at(&self, p: Vec2, t_s: f64) -> SurfaceState {
        let x = p.dot(&self.towards);
        let (mut eta, mut xi, mut u, mut slope) = (0.0, 0.0, 0.0, 0.0);
        for c in &self.components {
            let (s, co) = (c.k * x - c.w * t_s + c.phase).sin_cos();
            eta += c.amplitude_m * co;
            // Deep water, at the surface: the particle's orbit is a circle of radius a.
            xi -= c.amplitude_m * s;
            u += c.amplitude_m * c.w * co;
            slope -= c.amplitude_m * c.k * s;
        }
        SurfaceState { elevation_m: eta, displacement_m: self.towards * xi, orbital_mps: self.towards * u, slope }
    }

    /// The water's orbital velocity `depth_m` below the mean surface at `p`, horizontal and
    /// upward (m/s): each component's decays as `e^(-k depth)`.
    pub fn orbital_at_depth(&self, p: Vec2, depth_m: f64, t_s: f64) -> (Vec2, f64) {
        let x = p.dot(&self.towards);
        let (mut u, mut w) = (0.0, 0.0);
        for c in &self.components {
            let (s, co) = (c.k * x - c.w * t_s + c.phase).sin_cos();
            let speed = c.amplitude_m * c.w * (-c.k * depth_m).exp();
            u += speed * co;
            w += speed * s;
        }
        (self.towards * u, w)
    }

    /// What a hull at `p` feels at `t_s`: the water's horizontal orbital velocity `depth_m` below
    /// the instantaneous surface (m/s), for the hull heaves with it, and the surface's slope along
    /// the waves (the hull, a wave follower, tilts with it).
    ///
    /// Above the mean surface linear theory says nothing; extrapolating its `e^(k z)` to the
    /// surface under a crest would grow a short component by `e^(k eta)`, with `eta` the whole
    /// sea's. Wheeler's stretching (J. D. Wheeler, "Method for calculating forces produced by
    /// irregular waves", *J. Petroleum Technology* 22(3), 1970) maps the water column between
    /// the bed and the instantaneous surface onto the one below the mean surface; in deep water a
    /// point `depth_m` below the instantaneous surface takes the kinematics of `depth_m` below the
    /// mean one: each component gives `a w e^(-k depth) cos(theta)`, under a crest or a trough
    /// alike, so the hull can never outrun `sum a w e^(-k depth)`.
    ///
    /// The stretching drops the second-order term that heaving with the surface adds (a body
    /// riding up into the faster water under each crest): `eta du/dz`, whose mean is the heave's
    /// share of the Stokes drift, `a² w k e^(-k depth) / 2` per component (the cross terms
    /// between components average out; Stokes 1847, for a spectrum K. E. Kenyon, "Stokes drift
    /// for random gravity waves", *J. Geophys. Res.* 74(28), 1969). That mean is added along the
    /// waves; the horizontal excursion's share comes out of the hull's own path through the field
    /// (`Hull::step_in`).
    pub fn felt_by_hull(&self, p: Vec2, depth_m: f64, t_s: f64) -> (Vec2, f64) {
        let x = p.dot(&self.towards);
        let (mut u, mut slope) = (0.0, 0.0);
        for c in &self.components {
            let (s, co) = (c.k * x - c.w * t_s + c.phase).sin_cos();
            u += c.amplitude_m * c.w * (-c.k * depth_m).exp() * co;
            slope -= c.amplitude_m * c.k * s;
        }
        (self.towards * (u + self.heave_drift(depth_m)), slope)
    }

    /// The heave's share of the Stokes drift a body `depth_m` below the surface makes, m/s:
    /// `sum a² w k e^(-k depth) / 2` (see [`Sea::felt_by_hull`]).
    pub fn heave_drift(&self, depth_m: f64) -> f64 {
        self.components.iter().map(|c| c.amplitude_m * c.amplitude_m * c.w * c.k * (-c.k * depth_m).exp() / 2.0).sum()
    }

    /// The Stokes drift at the surface, m/s: `sum a² w k` along the waves (deep water, each
    /// component's own `w k a²`).
    pub fn stokes_drift(&self) -> Vec2 {
        self.towards * self.components.iter().map(|c| c.amplitude_m * c.amplitude_m * c.w * c.k).sum::<f64>()
    }
}

#[cfg(test)]
#[path = "waves_tests.rs"]
mod tests;
