//! The GPS's error from still runs, per axis: white noise `σw²` and a Gauss-Markov bias of
//! variance `σb²` and correlation time `τ` (the world's own model, `world_model::sensors`).
//!
//! Each run is first freed of its drift (a straight line, by least squares: water and wind carry
//! an unpowered buoy along), and that line takes some of the bias with it, the more the longer τ
//! is against the run. So the fit does not compare the runs' structure functions with the
//! model's but with what the model's would be *after the same detrending*: for a run of `n`
//! fixes, `E[D(k)] = σw² W(k) + σb² B(k; τ)`, where `W` and `B` are the structure functions
//! expected of unit white noise and of a unit AR(1) once the line is taken out (worked exactly:
//! `(I - P) Σ (I - P)`, `P` the projection on a constant and a slope). Over a grid of τ, the two
//! variances come by least squares over every run's lags at once. The intervals are a parametric
//! bootstrap's: the fitted model drawn again for runs of the same lengths and fitted again, 400
//! times, the refits' own 2.5th and 97.5th percentiles (measured over 200 worlds of the world's
//! own GPS model, short runs and long: each quantity's interval held the truth in 92% to 97% of
//! them; the basic bootstrap mirrored about the estimate, which this replaced, held a short
//! run's bias in 82% and its time in 78%; a jackknife over the runs in 75 to 85%).
//!
//! In a sea the fixes also move with the waves: the hull's orbital excursion, its mast's tilt,
//! and its drift's slow swell with the wave groups (a second-order motion of minutes, of the
//! GPS bias's own size and time). With the sea given ([`Waves`]), still hulls are stepped in
//! seas drawn from it as the world steps them (`ClassParams::still_antenna_m`), their structure function
//! is taken out of each run's before the fit, and the bootstrap's runs ride those tracks too, so
//! that the waves are not fitted as the GPS's bias.

use std::collections::HashMap;

use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, StandardNormal};

use super::stats::{self, Interval};

/// One axis of one still run: evenly spaced fixes, m.
pub struct Run {
    pub dt_s: f64,
    pub x: Vec<f64>,
    /// East (0) or north (1).
    pub axis: usize,
}

/// The sea the still runs rode, as the scenario gives it, and the hull that rode it.
pub struct Waves {
    pub config: world_model::waves::WaveConfig,
    pub class: world_model::class::ClassParams,
    /// The antenna's height above the hull, m, and the world's tick, s.
    pub antenna_m: f64,
    pub tick_s: f64,
}

/// Seas drawn, a still antenna's track in each.
const SEAS: usize = 12;
/// The longest still run fitted in a sea, s: a longer one is cut into runs of this (a bias's
/// time is minutes), and the seas are simulated this long and a minute more.
pub const MAX_RUN_IN_WAVES_S: f64 = 1800.0;

/// The waves' own motion of a still antenna, in [`SEAS`] seas drawn from the scenario's: what
/// is taken out of the GPS's fit, and the drift taken out of the current's.
pub struct Swing {
    tracks: Vec<Vec<swarm_core::Vec2>>,
    tick_s: f64,
}

impl Swing {
    /// Tracks `seconds` long, and a minute more.
    pub fn new(w: &Waves, seconds: f64) -> Self {
        let ticks = ((seconds + 60.0) / w.tick_s).ceil() as usize;
        let tracks = (0..SEAS)
            .map(|s| {
                let sea = world_model::waves::Sea::new(&w.config, &mut rand_chacha::ChaCha8Rng::seed_from_u64(0x7761_7665 + s as u64));
                w.class.still_antenna_m(&sea, w.antenna_m, w.tick_s, ticks)
            })
            .collect();
        Self { tracks, tick_s: w.tick_s }
    }

    /// The still hull's mean drift in each sea, m/s (east, north): what the waves carry it at,
    /// the second-order excess over linear theory's integral included.
    pub fn drifts_mps(&self) -> Vec<swarm_core::Vec2> {
        self.tracks.iter().map(|t| (t[t.len() - 1] - t[0]) / ((t.len() - 1) as f64 * self.tick_s)).collect()
    }

    /// `n` samples `dt_s` apart on `axis` of track `track`, from `start` ticks on.
    fn segment(&self, track: usize, start: usize, n: usize, dt_s: f64, axis: usize) -> Vec<f64> {
        let step = ((dt_s / self.tick_s).round() as usize).max(1);
        (0..n).map(|i| self.tracks[track][(start + i * step).min(self.tracks[track].len() - 1)][axis]).collect()
    }

    /// How many ticks a run of `n` samples `dt_s` apart leaves free at the start of a track.
    fn slack(&self, n: usize, dt_s: f64) -> usize {
        let step = ((dt_s / self.tick_s).round() as usize).max(1);
        self.tracks[0].len().saturating_sub(n * step)
    }

    /// The detrended structure function the waves alone give a run's axis, at `lags`: the mean
    /// over every sea and three starts in each.
    fn expected(&self, n: usize, dt_s: f64, axis: usize, lags: &[usize]) -> Vec<f64> {
        let mut sum = vec![0.0; lags.len()];
        let mut count = 0.0;
        for track in 0..self.tracks.len() {
            for third in 0..3 {
                let d = stats::structure(&detrend(&self.segment(track, self.slack(n, dt_s) * third / 3, n, dt_s, axis)), lags);
                sum.iter_mut().zip(&d).for_each(|(s, d)| *s += d);
                count += 1.0;
            }
        }
        sum.iter().map(|s| s / count).collect()
    }
}

#[derive(Debug, Clone, Copy)]
pub struct Fit {
    pub noise_var: f64,
    pub bias_var: f64,
    pub tau_s: f64,
    /// τ at an end of the grid: the runs cannot time the bias.
    pub tau_at_edge: bool,
    /// Relative RMS of the fit over every run's lags.
    pub residual: f64,
}

pub struct Pooled {
    pub fit: Fit,
    pub noise_var: Option<Interval>,
    pub bias_var: Option<Interval>,
    pub tau_s: Option<Interval>,
    /// Per run: lags (s), the detrended structure function, and the fit's expectation of it.
    pub curves: Vec<(Vec<f64>, Vec<f64>, Vec<f64>)>,
    /// The parametric bootstrap's refits (read by the coverage measurement).
    #[cfg(test)]
    pub draws: Vec<Fit>,
}

const TAUS: usize = 200;
/// Draws of the parametric bootstrap.
const RESAMPLES: usize = 400;

/// A run's drift taken out: the residuals of its straight line.
pub fn detrend(x: &[f64]) -> Vec<f64> {
    let n = x.len() as f64;
    let tm = (n - 1.0) / 2.0;
    let xm = x.iter().sum::<f64>() / n;
    let sxx: f64 = (0..x.len()).map(|i| (i as f64 - tm).powi(2)).sum();
    let sxy: f64 = x.iter().enumerate().map(|(i, v)| (i as f64 - tm) * (v - xm)).sum();
    let slope = if sxx > 0.0 { sxy / sxx } else { 0.0 };
    x.iter().enumerate().map(|(i, v)| v - xm - slope * (i as f64 - tm)).collect()
}

/// The structure function expected at `lags` of a detrended series of `n` samples whose
/// covariance is `φ^|i-j|` (`phi` = 0: white noise of unit variance).
fn expected(n: usize, phi: f64, lags: &[usize]) -> Vec<f64> {
    let nf = n as f64;
    let tm = (nf - 1.0) / 2.0;
    let norm = (0..n).map(|i| (i as f64 - tm).powi(2)).sum::<f64>().sqrt();
    let u: [Vec<f64>; 2] = [vec![1.0 / nf.sqrt(); n], (0..n).map(|i| (i as f64 - tm) / norm).collect()];
    // s_a = Σ u_a by a forward and a backward pass.
    let sigma_times = |v: &[f64]| -> Vec<f64> {
        let mut f = vec![0.0; n];
        let mut b = vec![0.0; n];
        for i in 0..n {
            f[i] = v[i] + if i > 0 { phi * f[i - 1] } else { 0.0 };
        }
        for i in (0..n).rev() {
            b[i] = v[i] + if i + 1 < n { phi * b[i + 1] } else { 0.0 };
        }
        (0..n).map(|i| f[i] + b[i] - v[i]).collect()
    };
    let s = [sigma_times(&u[0]), sigma_times(&u[1])];
    let c = [[dot(&u[0], &s[0]), dot(&u[0], &s[1])], [dot(&u[1], &s[0]), dot(&u[1], &s[1])]];
    // M_ij = Σ_ij - Σ_a (u_a,i s_a,j + s_a,i u_a,j) + Σ_ab u_a,i c_ab u_b,j
    let m = |i: usize, j: usize| -> f64 {
        let mut v = phi.powi((i as i64 - j as i64).unsigned_abs() as i32);
        if phi == 0.0 {
            v = if i == j { 1.0 } else { 0.0 };
        }
        for a in 0..2 {
            v -= u[a][i] * s[a][j] + s[a][i] * u[a][j];
            for b in 0..2 {
                v += u[a][i] * c[a][b] * u[b][j];
            }
        }
        v
    };
    let diag: Vec<f64> = (0..n).map(|i| m(i, i)).collect();
    lags.iter().map(|&k| (0..n - k).map(|i| diag[i + k] + diag[i] - 2.0 * m(i + k, i)).sum::<f64>() / (2.0 * (n - k) as f64)).collect()
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// A run of `n` fixes `dt_s` apart under the fitted model: its bias and white noise.
fn simulate(n: usize, dt_s: f64, f: &Fit, rng: &mut rand_chacha::ChaCha8Rng) -> Vec<f64> {
    let mut normal = || -> f64 { StandardNormal.sample(rng) };
    let (sb, sw) = (f.bias_var.sqrt(), f.noise_var.sqrt());
    let phi = (-dt_s / f.tau_s).exp();
    let mut b = sb * normal();
    (0..n)
        .map(|_| {
            b = phi * b + sb * (1.0 - phi * phi).sqrt() * normal();
            b + sw * normal()
        })
        .collect()
}

/// A run ready to fit: its lags, its detrended structure function, and the bases.
struct Prepared {
    lags_s: Vec<f64>,
    d: Vec<f64>,
    white: Vec<f64>,
    /// Per τ of the grid.
    bias: Vec<Vec<f64>>,
    /// Each lag's weight: `1/D²` of the mean over the runs of the same length (a run's own `D`
    /// would weigh its low draws up and bias the fit down).
    weight: Vec<f64>,
}

/// The grid of bias times the fit tries: [`TAUS`] of them, geometric, from the shortest run's
/// tick to a third of the longest run, s.
fn tau_grid(runs: &[Run]) -> Vec<f64> {
    let longest = runs.iter().map(|r| r.dt_s * r.x.len() as f64).fold(0.0, f64::max);
    let shortest_dt = runs.iter().map(|r| r.dt_s).fold(f64::INFINITY, f64::min);
    let (tau_min, tau_max) = (shortest_dt, (longest / 3.0).max(2.0 * shortest_dt));
    (0..TAUS).map(|g| tau_min * (tau_max / tau_min).powf(g as f64 / (TAUS - 1) as f64)).collect()
}

/// Each run's lag weights, `1/D²` of the mean structure function over the runs of its length.
fn weigh(prepared: &mut [Prepared]) {
    let mut means: HashMap<usize, (Vec<f64>, usize)> = HashMap::new();
    for p in prepared.iter() {
        let m = means.entry(p.d.len()).or_insert_with(|| (vec![0.0; p.d.len()], 0));
        m.0.iter_mut().zip(&p.d).for_each(|(a, d)| *a += d);
        m.1 += 1;
    }
    for p in prepared.iter_mut() {
        let (sum, n) = &means[&p.d.len()];
        p.weight = sum.iter().map(|s| if *s > 0.0 { (*n as f64 / s).powi(2) } else { 0.0 }).collect();
    }
}

/// The sea's share of a still run's structure function (none without a sea), for each length,
/// tick and axis once.
struct Known<'a> {
    swing: Option<&'a Swing>,
    cache: HashMap<(usize, u64, usize), Vec<f64>>,
}

impl Known<'_> {
    fn of(&mut self, r: &Run, lags: &[usize]) -> Vec<f64> {
        match self.swing {
            Some(s) => self.cache.entry((r.x.len(), r.dt_s.to_bits(), r.axis)).or_insert_with(|| s.expected(r.x.len(), r.dt_s, r.axis, lags)).clone(),
            None => vec![0.0; lags.len()],
        }
    }

    /// A run's structure function at `lags`, detrended, less the sea's share.
    fn structure(&mut self, r: &Run, x: &[f64], lags: &[usize]) -> Vec<f64> {
        stats::structure(&detrend(x), lags).iter().zip(self.of(r, lags)).map(|(d, k)| d - k).collect()
    }
}

pub fn fit(runs: &[Run], swing: Option<&Swing>) -> Option<Pooled> {
    if runs.is_empty() {
        return None;
    }
    let taus = tau_grid(runs);
    let mut known = Known { swing, cache: HashMap::new() };
    let mut prepared = prepare(runs, &taus, &mut known);
    weigh(&mut prepared);
    let all: Vec<usize> = (0..prepared.len()).collect();
    let best = solve(&prepared, &all, &taus)?;
    let draws = if prepared.len() >= stats::MIN_ESTIMATES { bootstrap(runs, &prepared, &best, &taus, &mut known) } else { Vec::new() };
    let g = taus.iter().position(|t| *t == best.tau_s).expect("from the grid");
    let curves = prepared.iter().map(|p| (p.lags_s.clone(), p.d.clone(), p.white.iter().zip(&p.bias[g]).map(|(w, b)| best.noise_var * w + best.bias_var * b).collect())).collect();
    let enough = draws.len() >= RESAMPLES / 2;
    let interval = |of: &dyn Fn(&Fit) -> f64| enough.then(|| bootstrap_interval(of(&best), &draws.iter().map(of).collect::<Vec<_>>(), METHOD));
    Some(Pooled {
        fit: best,
        noise_var: interval(&|f| f.noise_var),
        bias_var: interval(&|f| f.bias_var),
        tau_s: interval(&|f| f.tau_s),
        curves,
        #[cfg(test)]
        draws,
    })
}

/// Each run's structure function and the model's bases at its lags (for each length and tick
/// once), its weights still to come.
fn prepare(runs: &[Run], taus: &[f64], known: &mut Known) -> Vec<Prepared> {
    let mut cache: HashMap<(usize, u64), (Vec<f64>, Vec<Vec<f64>>)> = HashMap::new();
    runs.iter()
        .map(|r| {
            let lags = stats::lags(r.x.len() / 3);
            let d = known.structure(r, &r.x, &lags);
            let (white, bias) = cache
                .entry((r.x.len(), r.dt_s.to_bits()))
                .or_insert_with(|| (expected(r.x.len(), 0.0, &lags), taus.iter().map(|tau| expected(r.x.len(), (-r.dt_s / tau).exp(), &lags)).collect()))
                .clone();
            Prepared { lags_s: lags.iter().map(|k| *k as f64 * r.dt_s).collect(), d, white, bias, weight: Vec::new() }
        })
        .collect()
}

/// The parametric bootstrap: the fitted model drawn again for runs of the same lengths, each
/// detrended and fitted as the logs were. Its spread is the fit's own, grid and all.
fn bootstrap(runs: &[Run], prepared: &[Prepared], best: &Fit, taus: &[f64], known: &mut Known) -> Vec<Fit> {
    let all: Vec<usize> = (0..prepared.len()).collect();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0x6770_7366);
    let mut draws = Vec::new();
    for _ in 0..RESAMPLES {
        let again: Vec<Prepared> = runs
            .iter()
            .zip(prepared)
            .map(|(r, p)| {
                let mut x = simulate(r.x.len(), r.dt_s, best, &mut rng);
                let lags: Vec<usize> = p.lags_s.iter().map(|t| (t / r.dt_s).round() as usize).collect();
                if let Some(s) = known.swing {
                    // One of the seas' tracks, from a start drawn, taken out as the logs' were.
                    let (track, start) = (rng.random_range(0..s.tracks.len()), rng.random_range(0..=s.slack(r.x.len(), r.dt_s)));
                    x.iter_mut().zip(s.segment(track, start, r.x.len(), r.dt_s, r.axis)).for_each(|(x, w)| *x += w);
                }
                let d = known.structure(r, &x, &lags);
                Prepared { lags_s: Vec::new(), d, white: p.white.clone(), bias: p.bias.clone(), weight: p.weight.clone() }
            })
            .collect();
        draws.extend(solve(&again, &all, taus));
    }
    draws
}

/// How an interval is made of a bootstrap's draws (the others than [`METHOD`] are measured
/// beside it).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(not(test), allow(dead_code))]
pub enum Method {
    /// The basic bootstrap: the draws' spread about the fit, mirrored about the estimate
    /// (`2 v - q975` to `2 v - q025`), floored at 0.
    Basic,
    /// The basic bootstrap on the logarithm (`v² / q975` to `v² / q025`): for a scale, whose
    /// draws are skewed and never cross 0.
    BasicLog,
    /// The percentile bootstrap: the draws' own 2.5th and 97.5th percentiles.
    Percentile,
    /// The bias-corrected percentile bootstrap (B. Efron, "Nonparametric standard errors and
    /// confidence intervals", *Canadian J. Statistics* 9(2), 1981): the percentiles moved by how
    /// far the draws' median sits from the estimate, `z0 = Phi^-1(share of draws below it)`,
    /// to `Phi(2 z0 -+ 1.96)`. For an estimator that leans one way, as the bias's does when a
    /// short run's line takes part of it.
    BiasCorrected,
}

/// The method the fit's intervals use, chosen by its measured coverage
/// (`coverage_of_the_gps_intervals`, `docs/calibration.md`).
pub const METHOD: Method = Method::Percentile;

/// A 95% interval for `value` from its bootstrap `draws`, by `method`; a value or draw of 0 (a
/// variance fitted at nothing) leaves the logarithm's methods the percentile's.
pub fn bootstrap_interval(value: f64, draws: &[f64], method: Method) -> Interval {
    let mut xs: Vec<f64> = draws.to_vec();
    xs.sort_by(f64::total_cmp);
    let q = |p: f64| xs[((xs.len() - 1) as f64 * p).round() as usize];
    let (q025, q975) = (q(0.025), q(0.975));
    let (lo, hi) = match method {
        Method::Basic => ((2.0 * value - q975).max(0.0), 2.0 * value - q025),
        Method::BasicLog if value > 0.0 && q025 > 0.0 => (value * value / q975, value * value / q025),
        Method::BasicLog | Method::Percentile => (q025, q975),
        Method::BiasCorrected => {
            // Ties at the estimate count half: a variance fitted at 0 with half its draws at 0.
            let below = xs.iter().filter(|x| **x < value).count() as f64 + 0.5 * xs.iter().filter(|x| **x == value).count() as f64;
            let share = (below / xs.len() as f64).clamp(0.5 / xs.len() as f64, 1.0 - 0.5 / xs.len() as f64);
            let z0 = stats::normal_quantile(share);
            (q(stats::normal_cdf(2.0 * z0 - 1.959_964)), q(stats::normal_cdf(2.0 * z0 + 1.959_964)))
        }
    };
    Interval { value, lo: lo.min(value), hi: hi.max(value) }
}

/// The best τ of the grid for the runs `use_runs`, and its two variances (non-negative): weighted
/// least squares on the white and bias bases, both or either alone, from the normal equations'
/// sums (no matrix is built: the bootstrap solves this hundreds of times over every lag).
fn solve(runs: &[Prepared], use_runs: &[usize], taus: &[f64]) -> Option<Fit> {
    let mut best: Option<(f64, Fit)> = None;
    let rows: usize = use_runs.iter().map(|r| runs[*r].d.len()).sum();
    for (g, tau) in taus.iter().enumerate() {
        // Σ w a², Σ w a b, Σ w b², Σ w a y, Σ w b y, Σ w y² for a the white basis, b the bias's.
        let (mut aa, mut ab, mut bb, mut ay, mut by, mut yy) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        for &r in use_runs {
            let p = &runs[r];
            for (k, y) in p.d.iter().enumerate() {
                let (a, b, w) = (p.white[k], p.bias[g][k], p.weight[k]);
                aa += w * a * a;
                ab += w * a * b;
                bb += w * b * b;
                ay += w * a * y;
                by += w * b * y;
                yy += w * y * y;
            }
        }
        let det = aa * bb - ab * ab;
        let candidates = [(det != 0.0).then(|| ((bb * ay - ab * by) / det, (aa * by - ab * ay) / det)), (aa != 0.0).then(|| (ay / aa, 0.0)), (bb != 0.0).then(|| (0.0, by / bb))];
        for (noise_var, bias_var) in candidates.into_iter().flatten() {
            if !(noise_var >= 0.0 && bias_var >= 0.0 && noise_var.is_finite() && bias_var.is_finite()) {
                continue;
            }
            let sse = (noise_var * noise_var * aa + 2.0 * noise_var * bias_var * ab + bias_var * bias_var * bb - 2.0 * (noise_var * ay + bias_var * by) + yy).max(0.0);
            if best.as_ref().is_none_or(|(s, _)| sse < *s) {
                let fit = Fit { noise_var, bias_var, tau_s: *tau, tau_at_edge: g == 0 || g == taus.len() - 1, residual: (sse / rows.max(1) as f64).sqrt() };
                best = Some((sse, fit));
            }
        }
    }
    best.map(|(_, f)| f)
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};

    use super::*;

    /// Still runs of the world's own GPS model (`world_model::sensors::Gps`, not this fit's
    /// simulation) at `rate_hz`, `seconds` long, `buoys` of them, each axis a run.
    fn world_runs(buoys: usize, seconds: f64, rate_hz: f64, noise: f64, bias: f64, tau: f64, seed: u64) -> Vec<Run> {
        let frame = swarm_core::LocalFrame::new(swarm_core::LatLon { lat_deg: 1.34, lon_deg: 103.93 });
        let config = world_model::sensors::GpsConfig { noise_m: noise, bias_m: bias, bias_time_s: tau, ..world_model::sensors::GpsConfig::perfect(rate_hz) };
        (0..buoys)
            .flat_map(|b| {
                let mut gps = world_model::sensors::Gps::new(config.clone(), seed * 1000 + b as u64);
                let truth = swarm_core::Vec2::new(10.0 * b as f64, 0.0);
                let fixes: Vec<swarm_core::Vec2> = (0..(seconds * 10.0) as u64)
                    .filter_map(|k| gps.sample(swarm_core::wire::nanos(k as f64 * 0.1), truth, swarm_core::Vec2::zeros(), swarm_core::Vec2::zeros(), &frame))
                    .map(|m| frame.to_local(m.fix.position) - truth)
                    .collect();
                [0, 1].map(|axis| Run { dt_s: 1.0 / rate_hz, x: fixes.iter().map(|p| p[axis]).collect(), axis })
            })
            .collect()
    }

    /// How often each method's 95% intervals hold the world's noise, bias and bias time, over
    /// `seeds` worlds of still runs: the measurement `METHOD` was chosen by (`docs/calibration.md`).
    /// Slow (about a second a seed): `cargo test --release -p swarm-calibrate -- --ignored coverage`.
    #[test]
    #[ignore]
    fn coverage_of_the_gps_intervals() {
        let seeds: u64 = std::env::var("BST_COVERAGE_SEEDS").ok().and_then(|s| s.parse().ok()).unwrap_or(100);
        // (what, buoys, seconds, rate, noise, bias, tau): the short stretch (six buoys
        // still for five minutes at 2 Hz, a 40 s bias), and calibration-known's long one.
        let cases = [
            ("short: 6 buoys, 300 s at 2 Hz, bias 1.3 m of 40 s, noise 0.5 m", 6, 300.0, 2.0, 0.5, 1.3, 40.0),
            ("long: 9 buoys, 400 s at 1 Hz, bias 0.8 m of 20 s, noise 1.2 m", 9, 400.0, 1.0, 1.2, 0.8, 20.0),
        ];
        let methods = [Method::Basic, Method::BasicLog, Method::Percentile, Method::BiasCorrected];
        let mut worst = 1.0f64;
        for (what, buoys, seconds, rate, noise, bias, tau) in cases {
            let mut held = [[0u32; 3]; 4];
            let mut given = [[0u32; 3]; 4];
            for seed in 1..=seeds {
                let Some(p) = fit(&world_runs(buoys, seconds, rate, noise, bias, tau, seed), None) else { continue };
                for (m, method) in methods.iter().enumerate() {
                    for (q, (value, truth, of)) in
                        [(p.fit.noise_var, noise * noise, (|f: &Fit| f.noise_var) as fn(&Fit) -> f64), (p.fit.bias_var, bias * bias, |f: &Fit| f.bias_var), (p.fit.tau_s, tau, |f: &Fit| f.tau_s)]
                            .into_iter()
                            .enumerate()
                    {
                        let i = bootstrap_interval(value, &p.draws.iter().map(of).collect::<Vec<_>>(), *method);
                        given[m][q] += 1;
                        held[m][q] += u32::from(i.holds(truth));
                    }
                }
            }
            println!("{what}, {seeds} seeds: held / given");
            for (m, method) in methods.iter().enumerate() {
                let share = |q: usize| f64::from(held[m][q]) / f64::from(given[m][q].max(1));
                println!(
                    "  {method:?}: noise {}/{} ({:.0}%), bias {}/{} ({:.0}%), bias time {}/{} ({:.0}%)",
                    held[m][0],
                    given[m][0],
                    100.0 * share(0),
                    held[m][1],
                    given[m][1],
                    100.0 * share(1),
                    held[m][2],
                    given[m][2],
                    100.0 * share(2)
                );
                if *method == METHOD {
                    worst = worst.min(share(0)).min(share(1)).min(share(2));
                }
            }
        }
        assert!(worst >= 0.9, "the chosen method's intervals held the truth in {:.0}% at worst", 100.0 * worst);
    }

    #[test]
    fn detrending_white_noise_leaves_what_the_projection_says() {
        // Unit white noise less its line: D(k) = 1 - (stuff of order 1/n); at n = 2 the two
        // residuals are both 0, so D(1) = 0.
        assert!(expected(2, 0.0, &[1])[0].abs() < 1e-12);
        let d = expected(400, 0.0, &[1, 10, 100]);
        assert!(d.iter().all(|v| (v - 1.0).abs() < 0.02), "{d:?}");
    }

    #[test]
    fn drifting_runs_give_back_their_noise_bias_and_time_inside_the_intervals() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let (noise, bias, tau, dt) = (1.2f64, 0.8f64, 20.0f64, 1.0f64);
        let runs: Vec<Run> = (0..24)
            .map(|r| {
                let phi = (-dt / tau).exp();
                let normal = |rng: &mut rand_chacha::ChaCha8Rng| -> f64 { StandardNormal.sample(rng) };
                let mut b: f64 = bias * normal(&mut rng);
                let v = 0.01 * r as f64;
                (0..400)
                    .map(|i| {
                        b = phi * b + bias * (1.0 - phi * phi).sqrt() * normal(&mut rng);
                        v * i as f64 * dt + b + noise * normal(&mut rng)
                    })
                    .collect()
            })
            .map(|x| Run { dt_s: dt, x, axis: 0 })
            .collect();
        let p = fit(&runs, None).unwrap();
        let (n, b, t) = (p.noise_var.unwrap(), p.bias_var.unwrap(), p.tau_s.unwrap());
        assert!(n.holds(noise * noise) && b.holds(bias * bias) && t.holds(tau), "{n:?} {b:?} {t:?}");
        // And they mean something: not wider than the values themselves.
        assert!(n.hi - n.lo < 0.3 * noise * noise && b.hi - b.lo < bias * bias, "{n:?} {b:?}");
    }
}
