//! The statistics the fits share: intervals over independent segments, the structure function
//! of a still buoy's positions, a least-squares solve and the normal and Student's t.

use serde::Serialize;

/// A fitted value and its 95% interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Interval {
    pub value: f64,
    pub lo: f64,
    pub hi: f64,
}

impl Interval {
    pub fn holds(&self, x: f64) -> bool {
        self.lo <= x && x <= self.hi
    }

    pub fn map(self, f: impl Fn(f64) -> f64) -> Interval {
        let (a, b) = (f(self.lo), f(self.hi));
        Interval { value: f(self.value), lo: a.min(b), hi: a.max(b) }
    }
}

/// Fewest independent estimates an interval is made from.
pub const MIN_ESTIMATES: usize = 3;

/// The mean of independent estimates and its 95% interval (Student's t), widened by float
/// rounding only; none from fewer than [`MIN_ESTIMATES`].
pub fn mean_interval(xs: &[f64]) -> Option<Interval> {
    if xs.len() < MIN_ESTIMATES {
        return None;
    }
    let n = xs.len() as f64;
    let mean = xs.iter().sum::<f64>() / n;
    let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    let half = t975(xs.len() - 1) * (var / n).sqrt() + mean.abs() * 1e-9;
    Some(Interval { value: mean, lo: mean - half, hi: mean + half })
}

/// Student's t, 97.5th percentile, for `dof` degrees of freedom: exact for 1 and 2, else the
/// Cornish-Fisher expansion (within 0.2% from 3 on).
pub fn t975(dof: usize) -> f64 {
    match dof {
        0 => f64::INFINITY,
        1 => 12.706_204_7,
        2 => 4.302_652_7,
        _ => {
            let z = 1.959_963_985_f64;
            let v = dof as f64;
            z + (z.powi(3) + z) / (4.0 * v) + (5.0 * z.powi(5) + 16.0 * z.powi(3) + 3.0 * z) / (96.0 * v * v) + (3.0 * z.powi(7) + 19.0 * z.powi(5) + 17.0 * z.powi(3) - 15.0 * z) / (384.0 * v.powi(3))
        }
    }
}

/// Least squares `A x = b` with weights, by the normal equations (a handful of columns); none
/// if they are singular.
pub fn least_squares(rows: &[Vec<f64>], b: &[f64], w: &[f64]) -> Option<Vec<f64>> {
    let m = rows.first()?.len();
    let mut ata = nalgebra::DMatrix::<f64>::zeros(m, m);
    let mut atb = nalgebra::DVector::<f64>::zeros(m);
    for ((r, y), wi) in rows.iter().zip(b).zip(w) {
        for i in 0..m {
            atb[i] += wi * r[i] * y;
            for j in 0..m {
                ata[(i, j)] += wi * r[i] * r[j];
            }
        }
    }
    let x = ata.lu().solve(&atb)?;
    x.iter().all(|v| v.is_finite()).then(|| x.iter().copied().collect())
}

/// The lags (in samples) at which a structure function is taken: every one to 10, then growing by
/// a quarter, up to `max`.
pub fn lags(max: usize) -> Vec<usize> {
    let mut out: Vec<usize> = (1..=max.min(10)).collect();
    let mut k = 10.0f64;
    loop {
        k *= 1.25;
        let l = k.round() as usize;
        if l > max {
            return out;
        }
        out.push(l);
    }
}

/// The structure function of a series at each lag: half the mean squared change,
/// `D(k) = E[(x_{i+k} - x_i)^2] / 2`. A constant offset does not enter it.
pub fn structure(x: &[f64], lags: &[usize]) -> Vec<f64> {
    lags.iter()
        .map(|&k| {
            let n = x.len() - k;
            x.windows(k + 1).map(|w| (w[k] - w[0]).powi(2)).sum::<f64>() / (2.0 * n as f64)
        })
        .collect()
}

/// The standard normal's distribution function.
/// The standard normal's quantile: the `x` at which [`normal_cdf`] is `p`, by bisection (to
/// 1e-12; `p` in (0, 1)).
pub fn normal_quantile(p: f64) -> f64 {
    let (mut lo, mut hi) = (-40.0, 40.0);
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if normal_cdf(mid) < p {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

pub fn normal_cdf(x: f64) -> f64 {
    0.5 * libm::erfc(-x / std::f64::consts::SQRT_2)
}

/// A binomial proportion's 95% interval (Wilson's score).
pub fn wilson(k: u64, n: u64) -> Option<Interval> {
    if n == 0 {
        return None;
    }
    let (k, n) = (k as f64, n as f64);
    let z: f64 = 1.959_963_985;
    let p = k / n;
    let centre = (p + z * z / (2.0 * n)) / (1.0 + z * z / n);
    let half = z / (1.0 + z * z / n) * (p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt();
    Some(Interval { value: p, lo: (centre - half).max(0.0), hi: (centre + half).min(1.0) })
}

/// Median of a non-empty list.
pub fn median(xs: &mut [f64]) -> f64 {
    xs.sort_by(f64::total_cmp);
    xs[xs.len() / 2]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn student_t_matches_its_table() {
        // Tables: 2.571 (5), 2.228 (10), 2.042 (30), 1.984 (100).
        for (dof, t) in [(5, 2.571), (10, 2.228), (30, 2.042), (100, 1.984)] {
            assert!((t975(dof) - t).abs() < 0.004, "t({dof}) = {}, table {t}", t975(dof));
        }
    }

    #[test]
    fn wilson_matches_a_worked_case() {
        // 8 of 10: Wilson's interval is 0.490 to 0.943.
        let i = wilson(8, 10).unwrap();
        assert!((i.lo - 0.490).abs() < 0.001 && (i.hi - 0.943).abs() < 0.001, "{i:?}");
    }
}
