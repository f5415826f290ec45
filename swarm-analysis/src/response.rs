//! The frequency response of a sweep: fits per metric and `rho_f`, `fit.json`, the comparison
//! with the paper's Table I, and the response plot.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use anyhow::Context;
use plotters::prelude::*;

use crate::fit::{ResponseFit, fit, response};
use crate::sweep::RunResult;

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Metric {
    PT,
    PC,
}

impl Metric {
    pub const ALL: [Metric; 2] = [Metric::PT, Metric::PC];

    pub fn key(self) -> &'static str {
        match self {
            Metric::PT => "p_t",
            Metric::PC => "p_c",
        }
    }

    pub fn label(self) -> &'static str {
        match self {
            Metric::PT => "Tessellation P_T",
            Metric::PC => "Coverage P_C",
        }
    }

    pub fn of(self, r: &RunResult) -> f64 {
        match self {
            Metric::PT => r.p_t,
            Metric::PC => r.p_c,
        }
    }

    /// The paper's Table I (ideal homogeneous swarm, N = 20): `P0, Pinf, omega_c, lambda`.
    pub fn paper(self) -> ResponseFit {
        match self {
            Metric::PT => ResponseFit { p0: 0.758, pinf: 0.530, omega_c: 1.03, lambda: 1.37, rmse: f64::NAN },
            Metric::PC => ResponseFit { p0: 0.700, pinf: 0.526, omega_c: 300.44, lambda: 0.48, rmse: f64::NAN },
        }
    }
}

/// `rho_f` as a JSON key: `0.0`, `0.2`.
pub fn rho_key(rho: f64) -> String {
    format!("{rho:?}")
}

/// Fits of every metric for every `rho_f` that has enough frequencies.
pub type Fits = BTreeMap<Metric, BTreeMap<String, ResponseFit>>;

pub fn fit_all(results: &[RunResult]) -> Fits {
    let mut rhos: Vec<f64> = results.iter().map(|r| r.point.rho_f).collect();
    rhos.sort_by(f64::total_cmp);
    rhos.dedup();
    let mut fits = Fits::new();
    for metric in Metric::ALL {
        let per_rho = fits.entry(metric).or_default();
        for &rho in &rhos {
            let (omega, value): (Vec<f64>, Vec<f64>) = results.iter().filter(|r| r.point.rho_f == rho).map(|r| (r.point.omega_bar, metric.of(r))).unzip();
            if let Some(f) = fit(&omega, &value) {
                per_rho.insert(rho_key(rho), f);
            }
        }
    }
    fits
}

pub fn write_fit_json(path: &Path, fits: &Fits) -> anyhow::Result<()> {
    let json: BTreeMap<&str, &BTreeMap<String, ResponseFit>> = fits.iter().map(|(m, v)| (m.key(), v)).collect();
    std::fs::write(path, serde_json::to_string_pretty(&json)? + "\n").with_context(|| format!("cannot write {}", path.display()))
}

/// The fits side by side with the paper's Table I, and the heterogeneous claim
/// `omega_c(rho_f) = (1 + rho_f) omega_c(0)`.
pub fn table(fits: &Fits, omega_range: (f64, f64)) -> String {
    let mut s = String::new();
    for metric in Metric::ALL {
        let paper = metric.paper();
        let ours = &fits[&metric];
        let _ = write!(s, "{:<22}{:>10}", metric.label(), "paper");
        for rho in ours.keys() {
            let _ = write!(s, "{:>12}", format!("rho_f={rho}"));
        }
        s.push('\n');
        let rows: [(&str, fn(&ResponseFit) -> f64); 4] = [("P0", |f| f.p0), ("Pinf", |f| f.pinf), ("omega_c (R0/v0 units)", |f| f.omega_c), ("lambda", |f| f.lambda)];
        for (name, get) in rows {
            let _ = write!(s, "  {:<20}{:>10.3}", name, get(&paper));
            for f in ours.values() {
                let _ = write!(s, "{:>12.3}", get(f));
            }
            s.push('\n');
        }
        let _ = write!(s, "  {:<20}{:>10}", "rmse", "");
        for f in ours.values() {
            let _ = write!(s, "{:>12.4}", f.rmse);
        }
        s.push('\n');
        if let Some(base) = ours.get(&rho_key(0.0)) {
            let _ = write!(s, "  {:<20}{:>10}", "omega_c / omega_c(0)", "1+rho_f");
            for (rho, f) in ours {
                let predicted = 1.0 + rho.parse::<f64>().unwrap_or(0.0);
                let _ = write!(s, "{:>12}", format!("{:.2} ({:.2})", f.omega_c / base.omega_c, predicted));
            }
            s.push('\n');
        }
        for (rho, f) in ours {
            if !(omega_range.0..=omega_range.1).contains(&f.omega_c) {
                let _ = writeln!(s, "  note: rho_f={rho}: omega_c = {:.3} lies outside the measured range [{}, {}]; P0 and Pinf are extrapolated", f.omega_c, omega_range.0, omega_range.1);
            }
        }
        s.push('\n');
    }
    s
}

const PALETTE: [RGBColor; 5] = [RGBColor(31, 119, 180), RGBColor(214, 39, 40), RGBColor(44, 160, 44), RGBColor(148, 103, 189), RGBColor(255, 127, 14)];

/// `response.svg`: both metrics against `omega_bar`, points as the seeds' mean with their
/// min-max spread, the fitted curves, and the paper's Table I curve dashed.
pub fn plot(path: &Path, results: &[RunResult], fits: &Fits, title: &str) -> anyhow::Result<()> {
    let mut rhos: Vec<f64> = results.iter().map(|r| r.point.rho_f).collect();
    rhos.sort_by(f64::total_cmp);
    rhos.dedup();
    let (w_min, w_max) = results.iter().map(|r| r.point.omega_bar).fold((f64::INFINITY, 0.0f64), |(lo, hi), w| (lo.min(w), hi.max(w)));
    let (x_lo, x_hi) = (w_min / 2.0, w_max * 2.0);

    let root = SVGBackend::new(path, (900, 1000)).into_drawing_area();
    root.fill(&WHITE)?;
    let (top, rest) = root.split_vertically(40);
    top.draw(&Text::new(title.to_owned(), (20, 12), ("sans-serif", 20).into_font()))?;
    let panels = rest.split_evenly((2, 1));
    for (panel, metric) in panels.iter().zip(Metric::ALL) {
        let values: Vec<f64> = results.iter().map(|r| metric.of(r)).collect();
        let y_lo = values.iter().copied().fold(metric.paper().pinf, f64::min) - 0.05;
        let y_hi = values.iter().copied().fold(metric.paper().p0, f64::max) + 0.05;
        let mut chart =
            ChartBuilder::on(panel).caption(metric.label(), ("sans-serif", 18)).margin(12).x_label_area_size(42).y_label_area_size(56).build_cartesian_2d((x_lo..x_hi).log_scale(), y_lo..y_hi)?;
        chart.configure_mesh().x_desc("omega_bar = omega R0 / v0 (v0: the slow agents' speed)").y_desc(metric.key()).draw()?;
        let curve_x: Vec<f64> = (0..=200).map(|k| (x_lo.ln() + (x_hi.ln() - x_lo.ln()) * k as f64 / 200.0).exp()).collect();
        let paper = metric.paper();
        chart
            .draw_series(DashedLineSeries::new(curve_x.iter().map(|w| (*w, response(paper.p0, paper.pinf, paper.omega_c, paper.lambda, *w))), 6, 4, BLACK.mix(0.6).stroke_width(2)))?
            .label("paper, Table I (rho_f = 0)")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.mix(0.6).stroke_width(2)));
        for (k, rho) in rhos.iter().enumerate() {
            let color = PALETTE[k % PALETTE.len()];
            let mut by_omega: BTreeMap<u64, Vec<f64>> = BTreeMap::new();
            for r in results.iter().filter(|r| r.point.rho_f == *rho) {
                by_omega.entry(r.point.omega_bar.to_bits()).or_default().push(metric.of(r));
            }
            let points: Vec<(f64, f64, f64, f64)> = by_omega
                .iter()
                .map(|(w, vals)| {
                    let mean = vals.iter().sum::<f64>() / vals.len() as f64;
                    let lo = vals.iter().copied().fold(f64::INFINITY, f64::min);
                    let hi = vals.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                    (f64::from_bits(*w), mean, lo, hi)
                })
                .collect();
            chart.draw_series(points.iter().map(|(w, mean, lo, hi)| ErrorBar::new_vertical(*w, *lo, *mean, *hi, color.stroke_width(1), 8)))?;
            chart
                .draw_series(points.iter().map(|(w, mean, _, _)| Circle::new((*w, *mean), 4, color.filled())))?
                .label(format!("rho_f = {rho}: mean and spread of seeds"))
                .legend(move |(x, y)| Circle::new((x + 10, y), 4, color.filled()));
            if let Some(f) = fits[&metric].get(&rho_key(*rho)) {
                chart
                    .draw_series(LineSeries::new(curve_x.iter().filter(|w| (w_min..=w_max).contains(*w)).map(|w| (*w, f.eval(*w))), color.stroke_width(2)))?
                    .label(format!("rho_f = {rho}: fit, omega_c = {:.3}, lambda = {:.2}", f.omega_c, f.lambda))
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
            }
        }
        chart.configure_series_labels().position(SeriesLabelPosition::UpperRight).background_style(WHITE.mix(0.85)).border_style(BLACK).draw()?;
    }
    root.present().with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}
