use rand::SeedableRng;

use super::*;

fn rng() -> rand_chacha::ChaCha8Rng {
    rand_chacha::ChaCha8Rng::seed_from_u64(31)
}

/// `int S(w) w^n dw` of JONSWAP's shape between `a` and `b` rad/s, by the midpoint rule.
fn integral(n: i32, wp: f64, gamma: f64, a: f64, b: f64) -> f64 {
    let steps = 200_000;
    let dw = (b - a) / steps as f64;
    (0..steps).map(|i| a + (i as f64 + 0.5) * dw).map(|w| jonswap_shape(w, wp, gamma) * w.powi(n) * dw).sum()
}

#[test]
fn the_pierson_moskowitz_shape_has_its_closed_form_moments() {
    // With gamma = 1, int w^-5 exp(-b w^-4) w^n dw = Gamma((4 - n) / 4) / (4 b^((4 - n) / 4)),
    // b = 5/4 wp^4: m0 = 1 / (5 wp^4); m2 = sqrt(pi) / (4 sqrt(5/4) wp²). So the mean
    // zero-crossing period 2 pi sqrt(m0 / m2) = 0.7104 Tp (worked by hand).
    let wp = 2.0 * PI / 2.0;
    let m0 = integral(0, wp, 1.0, 1e-3, 200.0 * wp);
    let m2 = integral(2, wp, 1.0, 1e-3, 200.0 * wp);
    assert!((m0 - 1.0 / (5.0 * wp.powi(4))).abs() / m0 < 1e-4, "{m0}");
    assert!((m2 - PI.sqrt() / (4.0 * 1.25f64.sqrt() * wp * wp)).abs() / m2 < 1e-2, "{m2}");
    let tz = 2.0 * PI * (m0 / m2).sqrt();
    assert!((tz / 2.0 - 0.7104).abs() < 0.004, "Tz / Tp = {}", tz / 2.0);
    // The band the sea is drawn over leaves out 2e-9 below and 0.1 % above.
    let inside = integral(0, wp, 1.0, BAND.0 * wp, BAND.1 * wp);
    assert!((1.0 - inside / m0 - 1.25 / 6f64.powi(4)).abs() < 2e-4, "{}", 1.0 - inside / m0);
}

#[test]
fn the_jonswap_peak_is_at_the_peak_period_and_gamma_times_pm_there() {
    let wp = 2.0 * PI / 3.0;
    let peak = (1..4000).map(|i| wp * (0.5 + i as f64 * 1e-3)).max_by(|a, b| jonswap_shape(*a, wp, 3.3).total_cmp(&jonswap_shape(*b, wp, 3.3))).unwrap();
    assert!((peak - wp).abs() < 2e-3 * wp, "{peak} vs {wp}");
    assert!((jonswap_shape(wp, wp, 3.3) / jonswap_shape(wp, wp, 1.0) - 3.3).abs() < 1e-12);
}

/// The elevation at one point over `seconds`, at 20 Hz.
fn record(sea: &Sea, seconds: f64) -> Vec<f64> {
    (0..(seconds * 20.0) as usize).map(|i| sea.at(Vec2::new(3.0, -2.0), i as f64 / 20.0).elevation_m).collect()
}

#[test]
fn the_simulated_sea_has_the_spectrums_own_moments() {
    // Hs 0.4 m, Tp 2.5 s, JONSWAP: a long record at one point must show the variance (Hs / 4)²
    // and Rice's mean zero-upcrossing period 2 pi sqrt(m0 / m2) of the spectrum over the band,
    // integrated here and not drawn.
    let config = WaveConfig { hs_m: 0.4, tp_s: 2.5, gamma: 3.3, towards_deg: 30.0, components: 128 };
    let sea = Sea::new(&config, &mut rng());
    assert!((sea.moment(0) - 0.01).abs() < 1e-12, "drawn m0 {}", sea.moment(0));
    let eta = record(&sea, 3600.0);
    let mean = eta.iter().sum::<f64>() / eta.len() as f64;
    let var = eta.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / eta.len() as f64;
    assert!(mean.abs() < 0.005, "mean level {mean}");
    // 1,440 peak periods: the variance of a record this long is good to a few per cent.
    assert!((var / 0.01 - 1.0).abs() < 0.06, "Hs from the record {}", 4.0 * var.sqrt());
    let upcrossings = eta.windows(2).filter(|w| w[0] < 0.0 && w[1] >= 0.0).count();
    let tz_record = 3600.0 / upcrossings as f64;
    let wp = 2.0 * PI / 2.5;
    let (m0, m2) = (integral(0, wp, 3.3, BAND.0 * wp, BAND.1 * wp), integral(2, wp, 3.3, BAND.0 * wp, BAND.1 * wp));
    let tz = 2.0 * PI * (m0 / m2).sqrt();
    assert!((tz_record / tz - 1.0).abs() < 0.03, "Tz: record {tz_record:.3} s, spectrum {tz:.3} s");
    // The drawn sea's own ratio, too.
    assert!(((sea.moment(0) / sea.moment(2)).sqrt() * 2.0 * PI / tz - 1.0).abs() < 0.03);
}

#[test]
fn the_surface_quantities_are_one_anothers_derivatives() {
    // The displacement's time derivative is the orbital velocity; the elevation's space
    // derivative along the waves is the slope; across them, nothing changes.
    let config = WaveConfig { hs_m: 0.5, tp_s: 2.0, towards_deg: 60.0, ..WaveConfig::default() };
    let sea = Sea::new(&config, &mut rng());
    let d = Vec2::new(60f64.to_radians().cos(), 60f64.to_radians().sin());
    let across = Vec2::new(-d.y, d.x);
    let (p, h) = (Vec2::new(4.0, 1.0), 1e-5);
    for t in [0.0, 1.3, 17.9] {
        let s = sea.at(p, t);
        let dxi = (sea.at(p, t + h).displacement_m - sea.at(p, t - h).displacement_m) / (2.0 * h);
        assert!((dxi - s.orbital_mps).norm() < 1e-6, "{dxi:?} vs {:?}", s.orbital_mps);
        let deta = (sea.at(p + d * h, t).elevation_m - sea.at(p - d * h, t).elevation_m) / (2.0 * h);
        assert!((deta - s.slope).abs() < 1e-6, "{deta} vs {}", s.slope);
        assert!((sea.at(p + across * 3.0, t).elevation_m - s.elevation_m).abs() < 1e-12);
        let (u, _) = sea.orbital_at_depth(p, 0.0, t);
        assert!((u - s.orbital_mps).norm() < 1e-12);
    }
}

#[test]
fn a_floating_particle_drifts_at_the_stokes_drift() {
    // One wave, a 0.1 m and T 2 s: a particle carried by the orbital velocity (horizontal and
    // vertical, decaying with depth) drifts on at w k a² = 0.0318 m/s (worked by hand: w = pi,
    // k = w² / g = 1.0064 rad/m), the drift `stokes_drift` gives.
    let sea = Sea::regular(0.1, 2.0, 0.0);
    let (a, w) = (0.1, PI);
    let k = w * w / G_MPS2;
    let expected = w * k * a * a;
    assert!((sea.stokes_drift().x - expected).abs() < 1e-12 && sea.stokes_drift().y.abs() < 1e-15);
    // RK4 in the wave's vertical plane, over 100 periods.
    let velocity = |x: f64, z: f64, t: f64| {
        let (u, w) = sea.orbital_at_depth(Vec2::new(x, 0.0), -z, t);
        (u.x, w)
    };
    // It starts at the crest, at the top of an orbit centred on the mean surface.
    let (mut x, mut z, dt) = (0.0, a, 0.005);
    let periods = 100.0;
    let steps = (periods * 2.0 * PI / w / dt).round() as usize;
    for i in 0..steps {
        let t = i as f64 * dt;
        let k1 = velocity(x, z, t);
        let k2 = velocity(x + k1.0 * dt / 2.0, z + k1.1 * dt / 2.0, t + dt / 2.0);
        let k3 = velocity(x + k2.0 * dt / 2.0, z + k2.1 * dt / 2.0, t + dt / 2.0);
        let k4 = velocity(x + k3.0 * dt, z + k3.1 * dt, t + dt);
        x += dt / 6.0 * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0);
        z += dt / 6.0 * (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1);
    }
    let drift = x / (steps as f64 * dt);
    // The orbit's own excursion (a = 0.1 m over 628 s) and higher orders: under 2 %.
    assert!((drift / expected - 1.0).abs() < 0.02, "drift {drift:.5} m/s, Stokes {expected:.5} m/s");
    assert!((0.0314..0.0322).contains(&expected), "{expected}");
}

#[test]
fn a_wind_over_a_fetch_raises_jonswaps_sea_and_no_more_than_a_full_one() {
    // 10 m/s over 2 km (worked by hand): chi = g F / U² = 196.1; Hs = 1.6e-3 sqrt(chi) U² / g
    // = 0.2285 m; Tp = 0.286 chi^(1/3) U / g = 1.694 s.
    let c = WaveConfig::from_wind(10.0, 2000.0, 45.0);
    assert!((c.hs_m - 0.2285).abs() < 1e-3 && (c.tp_s - 1.694).abs() < 2e-3, "{c:?}");
    assert_eq!((c.gamma, c.towards_deg), (3.3, 45.0));
    // Over an ocean's fetch the sea is fully developed: 0.243 U² / g = 2.478 m, 7.70 U / g.
    let full = WaveConfig::from_wind(10.0, 5.0e6, 0.0);
    assert!((full.hs_m - 2.478).abs() < 1e-3 && (full.tp_s - 7.852).abs() < 2e-3 && full.gamma == 1.0, "{full:?}");
    assert_eq!(WaveConfig::from_wind(0.0, 1000.0, 0.0).hs_m, 0.0);
    assert!(c.check().is_ok());
}

#[test]
fn a_bad_sea_is_named_by_its_field() {
    let with = |f: &dyn Fn(&mut WaveConfig)| {
        let mut c = WaveConfig { hs_m: 0.3, ..WaveConfig::default() };
        f(&mut c);
        c.check().map_err(|(field, _)| field)
    };
    assert_eq!(with(&|_| {}), Ok(()));
    assert_eq!(with(&|c| c.hs_m = -0.1), Err("hs_m"));
    assert_eq!(with(&|c| c.hs_m = f64::NAN), Err("hs_m"));
    assert_eq!(with(&|c| c.tp_s = 0.0), Err("tp_s"));
    assert_eq!(with(&|c| c.gamma = 0.9), Err("gamma"));
    assert_eq!(with(&|c| c.gamma = 1.0), Ok(()));
    assert_eq!(with(&|c| c.components = 0), Err("components"));
    assert_eq!(with(&|c| c.towards_deg = f64::INFINITY), Err("towards_deg"));
    // Seas that no water stands: steeper than breaking allows (at 2 s, 2 pi Hs / (g Tp²) = 1/15
    // is Hs = 0.4162 m, worked by hand), or periods outside the model's deep-water gravity waves.
    for hs in [1.0, 100.0, 1e308, 0.42] {
        assert_eq!(with(&|c| c.hs_m = hs), Err("hs_m"), "Hs {hs} at 2 s");
    }
    assert_eq!(with(&|c| c.hs_m = 0.41), Ok(()));
    assert_eq!(with(&|c| (c.hs_m, c.tp_s) = (5.0, 1.0)), Err("hs_m"));
    // The reservoir's own chop, a 3 m/s breeze over 1 km: 0.048 m at 0.89 s, in the model.
    assert_eq!(WaveConfig::from_wind(3.0, 1000.0, 0.0).check(), Ok(()));
    // From 15 s on the limit is 1/25: at 20 s, Hs = 9.81 x 400 / (25 x 2 pi) = 24.97 m.
    assert_eq!(with(&|c| (c.hs_m, c.tp_s) = (25.5, 20.0)), Err("hs_m"));
    assert_eq!(with(&|c| (c.hs_m, c.tp_s) = (24.5, 20.0)), Ok(()));
    for tp in [0.001, 0.79, 25.01, 1e308, f64::NAN] {
        assert_eq!(with(&|c| c.tp_s = tp), Err("tp_s"), "Tp {tp}");
    }
    assert!((max_steepness(11.5) - (1.0 / 15.0 + 1.0 / 25.0) / 2.0).abs() < 1e-15, "halfway from 8 to 15 s");
    let flat = Sea::new(&WaveConfig::default(), &mut rng());
    assert!(flat.is_flat() && flat.at(Vec2::new(1.0, 1.0), 3.0) == SurfaceState::default() && flat.stokes_drift() == Vec2::zeros());
}

#[test]
fn a_free_hull_follows_the_water_and_drifts_at_the_stokes_drift() {
    // A regular wave, a = 0.05 m, T = 2 s, towards the north: w = pi, k = w² / g = 1.00642 rad/m,
    // a² w k = 0.0079043 m/s. A hull d = ORBITAL_DEPTH_M = 0.04 m down moves to and fro with the
    // water there (excursion a e^(-k d)) and up and down with the surface (excursion a): the
    // first gives a² w k e^(-2 k d) / 2, the second a² w k e^(-k d) / 2, together 0.0079043 x
    // (0.92264 + 0.96053) / 2 = 0.0074425 m/s (worked by hand; at d = 0, Stokes's a² w k).
    // Nothing adds that drift: it comes from the water's acceleration carrying the hull along
    // its own path. The theory is second order: the next terms add (k a)² of it, 0.5 % here (and
    // 1.6 % at a = 0.1 m, four times as much, when the test was written); the orbit's end points
    // move the mean by 0.05 m in 4,000 s.
    let sea = Sea::regular(0.05, 2.0, 90.0);
    let mut hull = crate::hull::Hull::new(crate::hull::HullParams::of(swarm_core::wire::BuoyClass::V1), Vec2::zeros(), 0.0);
    hull.velocity = sea.felt_by_hull(hull.position, crate::hull::ORBITAL_DEPTH_M, 0.0).0;
    let (ticks, dt) = (40_000, 0.1);
    for k in 0..ticks {
        hull.step_in([0.0; 3], &crate::hull::Environment::default(), &sea, k as f64 * dt, dt, 10);
    }
    let drift = hull.position / (ticks as f64 * dt);
    assert!((drift.y - 0.0074425).abs() < 0.01 * 0.0074425, "drift {drift:?}");
    assert!(drift.x.abs() < 1e-12, "nothing across the waves: {drift:?}");
    assert!((hull.velocity.y - sea.felt_by_hull(hull.position, crate::hull::ORBITAL_DEPTH_M, ticks as f64 * dt).0.y).abs() < 1e-3, "it moves with the water");
}

#[test]
fn a_hull_tilted_by_the_slope_loses_the_cosine_of_its_thrust_along_the_waves_only() {
    // A wave of slope a k = 0.75 where the hull is (k x = pi / 2 at t = 0: the slope is -a k):
    // tilted by atan(0.75), the thrust's part along the waves is cos = 1 / sqrt(1 + 0.75²) = 0.8
    // of itself, the part across them all of it. The hull moves with the water (no drag), so
    // over one substep its velocity changes by h F / m, tilted, plus the water's own change.
    let (w, h) = (PI, 1e-3);
    let k = w * w / G_MPS2;
    let sea = Sea::regular(0.75 / k, 2.0, 0.0);
    let params = crate::hull::HullParams::of(swarm_core::wire::BuoyClass::V2);
    let mass = params.mass_kg + params.added_mass_kg;
    let depth = crate::hull::ORBITAL_DEPTH_M;
    for (heading, along) in [(0.0, true), (PI / 2.0, false)] {
        let start = Vec2::new(PI / 2.0 / k, 0.0);
        let mut hull = crate::hull::Hull::new(params, start, heading);
        let (force, _) = hull.thruster_wrench([1.0, 0.0, 0.0]);
        assert!(force.y.abs() < 1e-12 && force.x > 0.0);
        let (u0, slope) = sea.felt_by_hull(start, depth, 0.0);
        assert!((slope + 0.75).abs() < 1e-12, "{slope}");
        hull.velocity = u0;
        hull.step_in([1.0, 0.0, 0.0], &crate::hull::Environment::default(), &sea, 0.0, h, 1);
        let water = sea.felt_by_hull(hull.position, depth, h).0 - u0;
        let pushed = hull.velocity - u0 - water;
        let expected = if along { Vec2::new(0.8 * h * force.x / mass, 0.0) } else { Vec2::new(0.0, h * force.x / mass) };
        assert!((pushed - expected).norm() < 1e-12, "heading {heading}: {pushed:?} vs {expected:?}");
    }
}

/// Welch's estimate of the one-sided cross-spectrum of `x` and `y`, sampled every `dt_s`, at the
/// angular frequencies `ws` (its real part; `x = y`: the power spectrum, whose integral over `w`
/// is the variance): Hann-windowed segments of `seg` samples, half overlapping, each taken as
/// `dt |X|² / (pi sum window²)`.
fn welch(x: &[f64], y: &[f64], dt_s: f64, seg: usize, ws: &[f64]) -> Vec<f64> {
    let window: Vec<f64> = (0..seg).map(|i| 0.5 - 0.5 * (2.0 * PI * i as f64 / seg as f64).cos()).collect();
    let power: f64 = window.iter().map(|w| w * w).sum();
    let mut sums = vec![0.0; ws.len()];
    let mut segments = 0;
    let mut start = 0;
    while start + seg <= x.len() {
        let (mx, my) = (x[start..start + seg].iter().sum::<f64>() / seg as f64, y[start..start + seg].iter().sum::<f64>() / seg as f64);
        for (s, w) in sums.iter_mut().zip(ws) {
            let (mut xr, mut xi, mut yr, mut yi) = (0.0, 0.0, 0.0, 0.0);
            for i in 0..seg {
                let (sn, cs) = (w * i as f64 * dt_s).sin_cos();
                let (a, b) = ((x[start + i] - mx) * window[i], (y[start + i] - my) * window[i]);
                (xr, xi, yr, yi) = (xr + a * cs, xi - a * sn, yr + b * cs, yi - b * sn);
            }
            *s += dt_s * (xr * yr + xi * yi) / (PI * power);
        }
        segments += 1;
        start += seg / 2;
    }
    sums.iter().map(|s| s / segments as f64).collect()
}

/// A hull left to the sea, one tick at a time as the world steps it: its heave (the surface
/// under it), its velocity along the waves and its speed, after a minute to settle.
struct Floating {
    sea: Sea,
    heave_m: Vec<f64>,
    along_mps: Vec<f64>,
    speed_mps: Vec<f64>,
    /// Its mean velocity along the waves over the record, from where it went.
    drift_mps: f64,
}

fn float(config: &WaveConfig, class: swarm_core::wire::BuoyClass, dt_s: f64, seconds: f64, seed: u64) -> Floating {
    use crate::hull::{Environment, Hull, HullParams};
    let sea = Sea::new(config, &mut rand_chacha::ChaCha8Rng::seed_from_u64(seed));
    let mut hull = Hull::new(HullParams::of(class), Vec2::new(3.0, -4.0), 0.7);
    let settle = (60.0 / dt_s) as usize;
    let ticks = (seconds / dt_s) as usize + settle;
    let (mut heave_m, mut along_mps, mut speed_mps) = (Vec::new(), Vec::new(), Vec::new());
    let mut from = Vec2::zeros();
    for k in 0..ticks {
        let t = k as f64 * dt_s;
        if k == settle {
            from = hull.position;
        }
        if k >= settle {
            heave_m.push(sea.at(hull.position, t).elevation_m);
            along_mps.push(hull.velocity.dot(&sea.towards()));
            speed_mps.push(hull.velocity.norm());
        }
        hull.step_in([0.0; 3], &Environment::default(), &sea, t, dt_s, 10);
    }
    let drift_mps = (hull.position - from).dot(&sea.towards()) / (seconds + dt_s);
    Floating { sea, heave_m, along_mps, speed_mps, drift_mps }
}

/// Linear theory's own figures for a hull `d` below the surface of the spectrum `config` gives,
/// integrated over the band the sea is drawn from (not drawn; `S` scaled so that
/// `m0 = (H_s / 4)²`).
struct Theory {
    /// The variance of its velocity, `int S(w) w² e^(-2 k d) dw`.
    velocity_var: f64,
    /// Its mean drift, `int S(w) w k (e^(-2 k d) + e^(-k d)) dw`: the horizontal excursion's
    /// half and the heave's.
    drift_mps: f64,
    /// Its mean heave, `int S(w) k e^(-k d) dw`: a float carried to and fro by the water meets
    /// each crest a little forward of its mean place and each trough behind it, so on average it
    /// rides `<xi d(eta)/dx>` above the mean surface (the Lagrangian mean level, `k a² / 2` for
    /// one wave at the surface: M. S. Longuet-Higgins, "Eulerian and Lagrangian aspects of
    /// surface waves", *J. Fluid Mech.* 173, 1986).
    level_m: f64,
    /// The surface's mean-square slope, `int S(w) k² dw`: the size, relative to what linear
    /// theory gives, of the terms it leaves out. A float is carried by the long waves' orbital
    /// motion through the short ones, which it meets Doppler-shifted by `k u`: its own
    /// statistics differ from the water's at a fixed point by that order.
    slope_var: f64,
}

fn linear_theory(config: &WaveConfig, d: f64) -> Theory {
    let wp = 2.0 * PI / config.tp_s;
    let (a, b) = (BAND.0 * wp, BAND.1 * wp);
    let steps = 100_000;
    let dw = (b - a) / steps as f64;
    let (mut m0, mut var, mut drift, mut level, mut slope) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for i in 0..steps {
        let w = a + (i as f64 + 0.5) * dw;
        let (s, k) = (jonswap_shape(w, wp, config.gamma) * dw, w * w / G_MPS2);
        m0 += s;
        var += s * w * w * (-2.0 * k * d).exp();
        drift += s * w * k * ((-2.0 * k * d).exp() + (-k * d).exp());
        level += s * k * (-k * d).exp();
        slope += s * k * k;
    }
    let scale = (config.hs_m / 4.0).powi(2) / m0;
    Theory { velocity_var: var * scale, drift_mps: drift * scale, level_m: level * scale, slope_var: slope * scale }
}

fn mean_and_variance(xs: &[f64]) -> (f64, f64) {
    let mean = xs.iter().sum::<f64>() / xs.len() as f64;
    (mean, xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / xs.len() as f64)
}

/// The peak period of a record of the heave: Young's estimate, the centroid of the fourth power
/// of its spectrum (I. R. Young, "The determination of confidence limits associated with
/// estimates of the spectral peak frequency", *Ocean Engineering* 22(7), 1995), which a sea of
/// discrete components does not throw from one line to the next as the highest point does.
/// `config`: the spectrum itself instead (what the estimate should give, which for an asymmetric
/// peak is not quite `T_p`).
fn peak_period_s(heave_m: &[f64], dt_s: f64, config: &WaveConfig, from_the_spectrum: bool) -> f64 {
    let wp = 2.0 * PI / config.tp_s;
    let grid: Vec<f64> = (0..=200).map(|i| wp * (0.5 + i as f64 * 0.01)).collect();
    let s = if from_the_spectrum { grid.iter().map(|w| jonswap_shape(*w, wp, config.gamma)).collect() } else { welch(heave_m, heave_m, dt_s, (32.0 * config.tp_s / dt_s) as usize, &grid) };
    let centroid = grid.iter().zip(&s).map(|(w, s)| w * s.powi(4)).sum::<f64>() / s.iter().map(|s| s.powi(4)).sum::<f64>();
    2.0 * PI / centroid
}

#[test]
fn in_irregular_seas_a_free_hull_moves_as_linear_theory_says_at_every_tick_length() {
    // Seas from a short chop to a swell, with the steepest near the breaking limit (a 0.4 m sea
    // at 2 s is 1/15.6 steep, the limit 1/15), each at three tick lengths. Against linear
    // theory's figures, integrated here: the hull's velocity variance, drift and mean level,
    // to within twice the mean-square slope, the order of what linear theory leaves out (three
    // times for the level, which weighs the short waves more), and 2% for the record; its
    // transfer function, velocity over heave, `w² e^(-2 k d)`, over the waves that carry the
    // energy; Hs and Tp from its heave. No tick is faster than every component's orbital speed
    // and drift together, nor than 7 standard deviations of linear theory's velocity (the
    // extrapolated kinematics this replaced threw hulls at 120).
    use swarm_core::wire::BuoyClass;
    let d = crate::hull::ORBITAL_DEPTH_M;
    let seas = [
        (WaveConfig { hs_m: 0.3, tp_s: 2.0, gamma: 3.3, ..WaveConfig::default() }, BuoyClass::V1, 7),
        (WaveConfig { hs_m: 0.4, tp_s: 2.0, gamma: 3.3, towards_deg: 135.0, ..WaveConfig::default() }, BuoyClass::V2, 8),
        (WaveConfig { hs_m: 0.1, tp_s: 1.2, gamma: 1.0, towards_deg: -40.0, ..WaveConfig::default() }, BuoyClass::V1, 9),
        (WaveConfig { hs_m: 1.0, tp_s: 4.5, gamma: 3.3, towards_deg: 200.0, ..WaveConfig::default() }, BuoyClass::V2, 10),
    ];
    for (config, class, seed) in seas {
        assert!(config.check().is_ok(), "{config:?}");
        let theory = linear_theory(&config, d);
        let within = 0.02 + 2.0 * theory.slope_var;
        for dt_s in [0.05, 0.1, 0.2] {
            let f = float(&config, class, dt_s, 1800.0, seed);
            let at = format!("Hs {} m, Tp {} s, tick {dt_s} s", config.hs_m, config.tp_s);
            let bound = f.sea.components.iter().map(|c| c.amplitude_m * c.w * ((-c.k * d).exp() + c.amplitude_m * c.k)).sum::<f64>();
            let fastest = f.speed_mps.iter().fold(0.0f64, |a, b| a.max(*b));
            assert!(fastest <= bound && fastest < 7.0 * theory.velocity_var.sqrt(), "{at}: a tick at {fastest:.3} m/s (the sea's most {bound:.3} m/s, sigma {:.3} m/s)", theory.velocity_var.sqrt());
            let (_, var) = mean_and_variance(&f.along_mps);
            assert!((var / theory.velocity_var - 1.0).abs() < within, "{at}: velocity variance {var:.5} against linear theory's {:.5}", theory.velocity_var);
            assert!((f.drift_mps / theory.drift_mps - 1.0).abs() < within, "{at}: drift {:.5} m/s against {:.5}", f.drift_mps, theory.drift_mps);
            let (level, heave_var) = mean_and_variance(&f.heave_m);
            assert!((level / theory.level_m - 1.0).abs() < 1.5 * within, "{at}: mean heave {level:.5} m, linear theory's {:.5} m", theory.level_m);
            let hs = 4.0 * heave_var.sqrt();
            assert!((hs / config.hs_m - 1.0).abs() < 0.01 + theory.slope_var, "{at}: Hs from the heave {hs:.4} m");
            let (tp, tp_theory) = (peak_period_s(&f.heave_m, dt_s, &config, false), peak_period_s(&[], dt_s, &config, true));
            assert!((tp / tp_theory - 1.0).abs() < 0.02 + theory.slope_var, "{at}: Tp from the heave {tp:.3} s, from the spectrum {tp_theory:.3} s");
            let wp = 2.0 * PI / config.tp_s;
            let ws: Vec<f64> = (0..9).map(|i| wp * (0.9 + 0.1 * i as f64)).filter(|w| *w < 0.8 * PI / dt_s).collect();
            let seg = (32.0 * config.tp_s / dt_s) as usize;
            let (suu, shh) = (welch(&f.along_mps, &f.along_mps, dt_s, seg, &ws), welch(&f.heave_m, &f.heave_m, dt_s, seg, &ws));
            for ((w, u), h) in ws.iter().zip(&suu).zip(&shh) {
                let theory = w * w * (-2.0 * w * w / G_MPS2 * d).exp();
                assert!((u / h / theory - 1.0).abs() < 2.0 * within, "{at}: |H({w:.2})|² = {:.3}, linear theory's {theory:.3}", u / h);
            }
            eprintln!(
                "{at}: fastest {fastest:.3} m/s ({:.1} sigma), velocity variance {:.3}, drift {:.3}, level {:.3} of linear theory's (within {within:.3}); Hs {hs:.3} m, Tp {tp:.3} s of {tp_theory:.3}",
                fastest / theory.velocity_var.sqrt(),
                var / theory.velocity_var,
                f.drift_mps / theory.drift_mps,
                level / theory.level_m
            );
        }
    }
}

#[test]
fn the_seas_drift_integral_is_what_its_hulls_show_and_its_antenna_swings_with_the_orbits() {
    // The drift integral `calibrate` takes out, against the hull in a drawn sea; and the still
    // antenna's track: on a flat sea it stays at the origin, in a sea its swing about its drift
    // has the first-order structure function `int S (e^(-k d) + h k)² (1 - cos w tau) dw` at
    // lags up to a period, to within 15% and twice the mean-square slope (a float meets the
    // short waves that swing its mast Doppler-shifted by the long ones' orbital speed, and the
    // drift's slow swell with the wave groups adds to it at longer lags).
    use swarm_core::wire::BuoyClass;
    let d = crate::hull::ORBITAL_DEPTH_M;
    let config = WaveConfig { hs_m: 0.3, tp_s: 2.0, towards_deg: 60.0, ..WaveConfig::default() };
    let theory = linear_theory(&config, d);
    assert!((config.hull_drift_mps(d) / theory.drift_mps - 1.0).abs() < 1e-3, "{} vs {}", config.hull_drift_mps(d), theory.drift_mps);
    let f = float(&config, BuoyClass::V1, 0.1, 1800.0, 5);
    assert!((f.drift_mps / config.hull_drift_mps(d) - 1.0).abs() < 0.02 + 2.0 * theory.slope_var, "{} vs {}", f.drift_mps, config.hull_drift_mps(d));
    let params = crate::class::ClassParams::of(BuoyClass::V1);
    assert!(params.still_antenna_m(&Sea::flat(), 0.3, 0.1, 100).iter().all(|p| *p == Vec2::zeros()));
    let sea = Sea::new(&config, &mut rand_chacha::ChaCha8Rng::seed_from_u64(5));
    let track = params.still_antenna_m(&sea, 0.3, 0.05, 72_000);
    // About its mean drift (the hull's, from where it went).
    let drift = track[track.len() - 1].dot(&sea.towards()) / (track.len() - 1) as f64;
    let along: Vec<f64> = track.iter().enumerate().map(|(i, p)| p.dot(&sea.towards()) - drift * i as f64).collect();
    let across = track.iter().map(|p| (p - sea.towards() * p.dot(&sea.towards())).norm()).fold(0.0, f64::max);
    assert!(across < 1e-9, "nothing across the waves: {across}");
    for (k, lag) in [(1usize, 0.05), (2, 0.1), (4, 0.2), (6, 0.3), (10, 0.5), (20, 1.0)] {
        let expected = config.fix_structure_m2(d, 0.3, &[lag])[0];
        let measured = along.windows(k + 1).map(|w| (w[k] - w[0]).powi(2)).sum::<f64>() / (2.0 * (along.len() - k) as f64);
        assert!((measured / expected - 1.0).abs() < 0.15 + 2.0 * theory.slope_var, "lag {lag} s: {measured:.6} against {expected:.6}");
    }
}
