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
//! bootstrap's: the fitted model drawn again for runs of the same lengths and fitted again (the
//! jackknife over the runs held the truth in only 75 to 85% of known worlds).
//!
//! In a sea the fixes also move with the waves: the hull's orbital excursion, its mast's tilt,
//! and its drift's slow swell with the wave groups (a second-order motion of minutes, of the
//! GPS bias's own size and time). With the sea given ([`Waves`]), still hulls are stepped in
//! seas drawn from it as the world steps them (`Sea::still_antenna_m`), their structure function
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
                sea.still_antenna_m(&w.class, w.antenna_m, w.tick_s, ticks)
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
}

const TAUS: usize = 200;
/// Draws of the parametric bootstrap.
const RESAMPLES: usize = 200;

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

pub fn fit(runs: &[Run], swing: Option<&Swing>) -> Option<Pooled> {
    if runs.is_empty() {
        return None;
    }
    let longest = runs.iter().map(|r| r.dt_s * r.x.len() as f64).fold(0.0, f64::max);
    let shortest_dt = runs.iter().map(|r| r.dt_s).fold(f64::INFINITY, f64::min);
    let (tau_min, tau_max) = (shortest_dt, (longest / 3.0).max(2.0 * shortest_dt));
    let taus: Vec<f64> = (0..TAUS).map(|g| tau_min * (tau_max / tau_min).powf(g as f64 / (TAUS - 1) as f64)).collect();
    let mut cache: HashMap<(usize, u64), (Vec<f64>, Vec<Vec<f64>>)> = HashMap::new();
    let mut known: HashMap<(usize, u64, usize), Vec<f64>> = HashMap::new();
    let mut known_of = |r: &Run, lags: &[usize]| -> Vec<f64> {
        match swing {
            Some(s) => known.entry((r.x.len(), r.dt_s.to_bits(), r.axis)).or_insert_with(|| s.expected(r.x.len(), r.dt_s, r.axis, lags)).clone(),
            None => vec![0.0; lags.len()],
        }
    };
    let prepared: Vec<Prepared> = runs
        .iter()
        .map(|r| {
            let lags = stats::lags(r.x.len() / 3);
            let d = stats::structure(&detrend(&r.x), &lags).iter().zip(known_of(r, &lags)).map(|(d, k)| d - k).collect();
            let (white, bias) = cache
                .entry((r.x.len(), r.dt_s.to_bits()))
                .or_insert_with(|| (expected(r.x.len(), 0.0, &lags), taus.iter().map(|tau| expected(r.x.len(), (-r.dt_s / tau).exp(), &lags)).collect()))
                .clone();
            Prepared { lags_s: lags.iter().map(|k| *k as f64 * r.dt_s).collect(), d, white, bias, weight: Vec::new() }
        })
        .collect();
    let mut prepared = prepared;
    let mut means: HashMap<usize, (Vec<f64>, usize)> = HashMap::new();
    for p in &prepared {
        let m = means.entry(p.d.len()).or_insert_with(|| (vec![0.0; p.d.len()], 0));
        m.0.iter_mut().zip(&p.d).for_each(|(a, d)| *a += d);
        m.1 += 1;
    }
    for p in &mut prepared {
        let (sum, n) = &means[&p.d.len()];
        p.weight = sum.iter().map(|s| if *s > 0.0 { (*n as f64 / s).powi(2) } else { 0.0 }).collect();
    }
    let all: Vec<usize> = (0..prepared.len()).collect();
    let best = solve(&prepared, &all, &taus)?;
    // The parametric bootstrap: the fitted model drawn again for runs of the same lengths, each
    // detrended and fitted as the logs were. Its spread is the fit's own, grid and all.
    let mut draws = Vec::new();
    if prepared.len() >= stats::MIN_ESTIMATES {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0x6770_7366);
        for _ in 0..RESAMPLES {
            let again: Vec<Prepared> = runs
                .iter()
                .zip(&prepared)
                .map(|(r, p)| {
                    let mut x = simulate(r.x.len(), r.dt_s, &best, &mut rng);
                    let lags: Vec<usize> = p.lags_s.iter().map(|t| (t / r.dt_s).round() as usize).collect();
                    if let Some(s) = swing {
                        // One of the seas' tracks, from a start drawn, taken out as the logs' were.
                        let (track, start) = (rng.random_range(0..s.tracks.len()), rng.random_range(0..=s.slack(r.x.len(), r.dt_s)));
                        x.iter_mut().zip(s.segment(track, start, r.x.len(), r.dt_s, r.axis)).for_each(|(x, w)| *x += w);
                    }
                    let d = stats::structure(&detrend(&x), &lags).iter().zip(known_of(r, &lags)).map(|(d, k)| d - k).collect();
                    Prepared { lags_s: Vec::new(), d, white: p.white.clone(), bias: p.bias.clone(), weight: p.weight.clone() }
                })
                .collect();
            draws.extend(solve(&again, &all, &taus));
        }
    }
    // `floor`: the least the quantity can be (a variance 0).
    let interval = |value: f64, of: &dyn Fn(&Fit) -> f64, floor: f64| -> Option<Interval> {
        if draws.len() < RESAMPLES / 2 {
            return None;
        }
        let mut xs: Vec<f64> = draws.iter().map(of).collect();
        xs.sort_by(f64::total_cmp);
        let q = |p: f64| xs[((xs.len() - 1) as f64 * p).round() as usize];
        // The basic bootstrap: the draws' spread about the fit, mirrored about the estimate.
        let lo = 2.0 * value - q(0.975);
        Some(Interval { value, lo: lo.max(floor).min(value), hi: (2.0 * value - q(0.025)).max(value) })
    };
    let g = taus.iter().position(|t| *t == best.tau_s).expect("from the grid");
    let curves = prepared.iter().map(|p| (p.lags_s.clone(), p.d.clone(), p.white.iter().zip(&p.bias[g]).map(|(w, b)| best.noise_var * w + best.bias_var * b).collect())).collect();
    // τ is a scale, its draws skewed: its interval is worked on its logarithm.
    let tau_s = interval(best.tau_s.ln(), &|f| f.tau_s.ln(), f64::NEG_INFINITY).map(|i| Interval { value: best.tau_s, lo: i.lo.exp(), hi: i.hi.exp() });
    Some(Pooled { fit: best, noise_var: interval(best.noise_var, &|f| f.noise_var, 0.0), bias_var: interval(best.bias_var, &|f| f.bias_var, 0.0), tau_s, curves })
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
        let candidates = [
            (det != 0.0).then(|| ((bb * ay - ab * by) / det, (aa * by - ab * ay) / det)),
            (aa != 0.0).then(|| (ay / aa, 0.0)),
            (bb != 0.0).then(|| (0.0, by / bb)),
        ];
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
