//! Fitting the paper's response form `P(w) = (P0 wc^lam + Pinf w^lam) / (wc^lam + w^lam)` by
//! Levenberg-Marquardt, over `(P0, Pinf, ln wc, ln lam)` so that `wc` and `lam` stay positive.

use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt};
use nalgebra::{Dyn, OMatrix, Owned, U4, Vector4};
use serde::Serialize;

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ResponseFit {
    pub p0: f64,
    pub pinf: f64,
    pub omega_c: f64,
    pub lambda: f64,
    /// Root-mean-square residual over the points fitted.
    pub rmse: f64,
}

impl ResponseFit {
    pub fn eval(&self, omega: f64) -> f64 {
        response(self.p0, self.pinf, self.omega_c, self.lambda, omega)
    }
}

pub fn response(p0: f64, pinf: f64, omega_c: f64, lambda: f64, omega: f64) -> f64 {
    let u = (omega / omega_c).powf(lambda);
    (p0 + pinf * u) / (1.0 + u)
}

struct Problem<'a> {
    omega: &'a [f64],
    value: &'a [f64],
    x: Vector4<f64>,
}

impl LeastSquaresProblem<f64, Dyn, U4> for Problem<'_> {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, U4>;
    type ParameterStorage = Owned<f64, U4>;

    fn set_params(&mut self, x: &Vector4<f64>) {
        self.x = *x;
    }

    fn params(&self) -> Vector4<f64> {
        self.x
    }

    fn residuals(&self) -> Option<nalgebra::DVector<f64>> {
        let (p0, pinf, wc, lam) = (self.x[0], self.x[1], self.x[2].exp(), self.x[3].exp());
        let r = self.omega.iter().zip(self.value).map(|(w, y)| response(p0, pinf, wc, lam, *w) - y);
        let r = nalgebra::DVector::from_iterator(self.omega.len(), r);
        r.iter().all(|v| v.is_finite()).then_some(r)
    }

    fn jacobian(&self) -> Option<OMatrix<f64, Dyn, U4>> {
        let (p0, pinf, wc, lam) = (self.x[0], self.x[1], self.x[2].exp(), self.x[3].exp());
        let mut j = OMatrix::<f64, Dyn, U4>::zeros(self.omega.len());
        for (k, w) in self.omega.iter().enumerate() {
            let ln_ratio = (w / wc).ln();
            let u = (lam * ln_ratio).exp();
            let d_u = (pinf - p0) / (1.0 + u).powi(2);
            j[(k, 0)] = 1.0 / (1.0 + u);
            j[(k, 1)] = u / (1.0 + u);
            j[(k, 2)] = d_u * (-lam * u);
            j[(k, 3)] = d_u * (lam * u * ln_ratio);
        }
        j.iter().all(|v| v.is_finite()).then_some(j)
    }
}

/// Fits the response form to `(omega, value)` points; `None` with fewer than 4 distinct
/// frequencies. Several starting cutoffs are tried and the best fit kept.
pub fn fit(omega: &[f64], value: &[f64]) -> Option<ResponseFit> {
    let mut distinct: Vec<f64> = omega.to_vec();
    distinct.sort_by(f64::total_cmp);
    distinct.dedup();
    if distinct.len() < 4 || omega.len() != value.len() {
        return None;
    }
    let mean_at = |w: f64| {
        let vals: Vec<f64> = omega.iter().zip(value).filter(|(o, _)| **o == w).map(|(_, v)| *v).collect();
        vals.iter().sum::<f64>() / vals.len() as f64
    };
    let (lo, hi) = (distinct[0], distinct[distinct.len() - 1]);
    let (y_lo, y_hi) = (mean_at(lo), mean_at(hi));
    let mut best: Option<ResponseFit> = None;
    for k in 0..=8 {
        let wc0 = (lo.ln() + (hi.ln() - lo.ln()) * k as f64 / 8.0).exp();
        for lam0 in [0.5f64, 1.5] {
            let problem = Problem { omega, value, x: Vector4::new(y_lo, y_hi, wc0.ln(), lam0.ln()) };
            let (solved, report) = LevenbergMarquardt::new().with_patience(400).minimize(problem);
            if !report.objective_function.is_finite() {
                continue;
            }
            let x = solved.x;
            let candidate = ResponseFit { p0: x[0], pinf: x[1], omega_c: x[2].exp(), lambda: x[3].exp(), rmse: (2.0 * report.objective_function / omega.len() as f64).sqrt() };
            if best.is_none_or(|b| candidate.rmse < b.rmse) {
                best = Some(candidate);
            }
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_known_parameters() {
        let truth = ResponseFit { p0: 0.758, pinf: 0.53, omega_c: 1.03, lambda: 1.37, rmse: 0.0 };
        let omega: Vec<f64> = (0..15).map(|k| 10f64.powf(-2.0 + 0.35 * k as f64)).collect();
        let value: Vec<f64> = omega.iter().map(|w| truth.eval(*w)).collect();
        let f = fit(&omega, &value).unwrap();
        assert!((f.p0 - truth.p0).abs() < 1e-6, "{f:?}");
        assert!((f.pinf - truth.pinf).abs() < 1e-6, "{f:?}");
        assert!((f.omega_c / truth.omega_c - 1.0).abs() < 1e-5, "{f:?}");
        assert!((f.lambda - truth.lambda).abs() < 1e-5, "{f:?}");
    }

    #[test]
    fn needs_four_frequencies() {
        assert!(fit(&[1.0, 2.0, 3.0], &[0.5, 0.4, 0.3]).is_none());
    }
}
