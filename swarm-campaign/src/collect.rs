//! A campaign's results: one table (`results.csv`, a row a point: its settings, seed, outcome,
//! metrics, radio figures and digest), the expectations judged over the whole
//! (`campaign.json`), each metric plotted against each axis with the seeds' spread, and on a
//! frequency axis the paper's response fitted beside its Table I.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use plotters::prelude::*;
use serde::Serialize;
use swarm_analysis::fit::{ResponseFit, fit};
use swarm_analysis::response::Metric;
use swarm_scenario::inline_value as inline;

use crate::file::{Campaign, METRICS};
use crate::point::State;

/// One point's row.
#[derive(Debug, Clone)]
pub struct Row {
    pub index: usize,
    pub seed: u64,
    /// Its axes' values, as TOML writes them.
    pub values: Vec<String>,
    pub state: State,
    pub outcome: String,
    pub metrics: BTreeMap<&'static str, f64>,
    pub truth_digest: String,
}

/// Every point's row, from its folder.
pub fn rows(c: &Campaign, out: &Path) -> Vec<Row> {
    c.points
        .iter()
        .map(|p| {
            let summary = p.summary(out);
            let state = p.state_given(c, out, summary.as_ref());
            let s = summary.unwrap_or_default();
            let number = |k: &str| match k {
                "batteries_empty" => s["buoys"].as_array().map(|b| b.iter().filter(|b| b["battery_empty"] == true).count() as f64),
                _ => s[k].as_f64(),
            };
            let metrics = if state == State::Done { METRICS.iter().filter_map(|k| number(k).map(|v| (*k, v))).collect() } else { BTreeMap::new() };
            Row {
                index: p.index,
                seed: p.seed,
                values: p.settings.iter().map(|o| inline(&o.value)).collect(),
                outcome: match &state {
                    State::Done => "completed".into(),
                    State::Failed { reason, .. } => format!("failed: {reason}"),
                    State::Pending => s["outcome"].as_str().map_or_else(|| "not run".into(), |o| format!("pending ({o})")),
                },
                state,
                metrics,
                truth_digest: if s["outcome"] == "completed" { s["truth_digest"].as_str().unwrap_or_default().to_owned() } else { String::new() },
            }
        })
        .collect()
}

/// `results.csv`.
pub fn write_csv(c: &Campaign, rows: &[Row], path: &Path) -> anyhow::Result<()> {
    let quote = |s: &str| if s.contains([',', '"', '\n']) { format!("\"{}\"", s.replace('"', "\"\"")) } else { s.to_owned() };
    let mut text = String::new();
    let axes: Vec<String> = c.file.axis.iter().map(|a| quote(&a.field)).collect();
    writeln!(text, "point,seed,{}{}outcome,{},truth_digest", axes.join(","), if axes.is_empty() { "" } else { "," }, METRICS.join(","))?;
    for r in rows {
        let values: Vec<String> = r.values.iter().map(|v| quote(v)).collect();
        let metrics: Vec<String> = METRICS.iter().map(|k| r.metrics.get(k).map_or_else(String::new, |v| format!("{v}"))).collect();
        writeln!(text, "{},{},{}{}{},{},{}", r.index, r.seed, values.join(","), if values.is_empty() { "" } else { "," }, quote(&r.outcome), metrics.join(","), r.truth_digest)?;
    }
    std::fs::write(path, text)?;
    Ok(())
}

/// An expectation's verdict.
#[derive(Debug, Clone, Serialize)]
pub struct Verdict {
    pub expectation: String,
    pub passed: bool,
    /// The share of points that met it, or the fitted parameter.
    pub measured: Option<f64>,
    pub detail: String,
}

/// What the campaign says of itself: its points, its failures, its expectations and fits.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub name: String,
    pub points: usize,
    pub done: usize,
    pub failed: Vec<(usize, String)>,
    pub pending: usize,
    pub expectations: Vec<Verdict>,
    /// On a frequency axis: each metric's fitted response (omega in the axis's unit), beside the
    /// paper's Table I.
    pub fits: BTreeMap<String, ResponseFit>,
    /// On a frequency axis, each metric whose response could not be fitted, and why.
    pub unfitted: BTreeMap<String, String>,
}

/// The response of `metric` fitted over the frequency axis, every done point one sample; or why
/// there is none. A fit whose plateaus leave 0..1, or whose cutoff lies more than a decade
/// beyond the frequencies measured, is refused: the data do not hold the roll-off it describes.
fn response_fit(c: &Campaign, rows: &[Row], metric: Metric) -> Option<Result<ResponseFit, String>> {
    let axis = c.frequency_axis()?;
    let key = if metric == Metric::PT { "p_t_mean" } else { "p_c_mean" };
    let number = |v: &toml::Value| v.as_float().or_else(|| v.as_integer().map(|i| i as f64));
    let (omega, value): (Vec<f64>, Vec<f64>) = rows.iter().filter(|r| r.state == State::Done).filter_map(|r| Some((number(&c.points[r.index].settings[axis].value)?, *r.metrics.get(key)?))).unzip();
    let (lo, hi) = omega.iter().fold((f64::INFINITY, 0.0f64), |(a, b), w| (a.min(*w), b.max(*w)));
    Some(match fit(&omega, &value) {
        None => Err(format!("the fit over {} points did not converge", omega.len())),
        Some(f) if !(0.0..=1.0).contains(&f.p0) || !(0.0..=1.0).contains(&f.pinf) => {
            Err(format!("the fit's plateaus (P0 {:.3}, Pinf {:.3}) leave 0..1: the response does not level off within the frequencies measured ({lo} to {hi})", f.p0, f.pinf))
        }
        Some(f) if !(lo / 10.0..=hi * 10.0).contains(&f.omega_c) => Err(format!("the fitted cutoff {:.3e} lies more than a decade beyond the frequencies measured ({lo} to {hi})", f.omega_c)),
        Some(f) => Ok(f),
    })
}

pub fn report(c: &Campaign, rows: &[Row]) -> Report {
    let done: Vec<&Row> = rows.iter().filter(|r| r.state == State::Done).collect();
    let failed: Vec<(usize, String)> =
        rows.iter().filter_map(|r| if let State::Failed { reason, log } = &r.state { Some((r.index, format!("{reason} (log: {})", log.display()))) } else { None }).collect();
    let (mut fits, mut unfitted) = (BTreeMap::new(), BTreeMap::new());
    for m in Metric::ALL {
        match response_fit(c, rows, m) {
            Some(Ok(f)) => drop(fits.insert(m.key().to_owned(), f)),
            Some(Err(why)) => drop(unfitted.insert(m.key().to_owned(), why)),
            None => {}
        }
    }
    let expectations = c
        .file
        .expect
        .iter()
        .map(|e| {
            let bounds = match (e.at_least, e.at_most) {
                (Some(lo), Some(hi)) => format!("within {lo} to {hi}"),
                (Some(lo), None) => format!(">= {lo}"),
                (None, Some(hi)) => format!("<= {hi}"),
                (None, None) => String::new(),
            };
            let within = |v: f64| e.at_least.is_none_or(|lo| v >= lo) && e.at_most.is_none_or(|hi| v <= hi);
            match &e.fit {
                Some(param) => {
                    let f = fits.get(&e.metric);
                    let v = f.map(|f| match param.as_str() {
                        "p0" => f.p0,
                        "pinf" => f.pinf,
                        "omega_c" => f.omega_c,
                        _ => f.lambda,
                    });
                    Verdict {
                        expectation: format!("{}'s fitted {param} {bounds}", e.metric),
                        passed: v.is_some_and(within) && failed.is_empty() && done.len() == rows.len(),
                        measured: v,
                        detail: match (v, unfitted.get(&e.metric)) {
                            (Some(_), _) => format!("over {} points", done.len()),
                            (None, Some(why)) => format!("no fit: {why}"),
                            (None, None) => "no fit: no points done".into(),
                        },
                    }
                }
                None => {
                    let met = done.iter().filter(|r| r.metrics.get(e.metric.as_str()).is_some_and(|v| within(*v))).count();
                    let share = met as f64 / rows.len().max(1) as f64;
                    Verdict {
                        expectation: format!("{} {bounds} in at least {:.0}% of points", e.metric, e.share * 100.0),
                        passed: share >= e.share - 1e-12,
                        measured: Some(share),
                        detail: format!("{met} of {} points ({} done)", rows.len(), done.len()),
                    }
                }
            }
        })
        .collect();
    Report { name: c.file.campaign.name.clone(), points: rows.len(), done: done.len(), failed, pending: rows.iter().filter(|r| r.state == State::Pending).count(), expectations, fits, unfitted }
}

/// `plots/<metric>-vs-<axis>.svg` for P_T and P_C (and the delivery ratio) against each numeric
/// axis: every point, and the mean of those at each value with the min-max spread (the seeds',
/// and the other axes'); on a frequency axis (log-scaled) the fit and the paper's Table I.
pub fn plot(c: &Campaign, rows: &[Row], report: &Report, dir: &Path) -> anyhow::Result<Vec<std::path::PathBuf>> {
    std::fs::create_dir_all(dir)?;
    let mut written = Vec::new();
    for metric in ["p_t_mean", "p_c_mean"] {
        let values: Vec<f64> = rows.iter().filter(|r| r.state == State::Done).filter_map(|r| r.metrics.get(metric).copied()).collect();
        if values.len() >= 2 {
            let path = dir.join(format!("{metric}-distribution.svg"));
            histogram(&path, &format!("{}: {metric} over {} runs", c.file.campaign.name, values.len()), metric, &values)?;
            written.push(path);
        }
    }
    for (a, axis) in c.file.axis.iter().enumerate() {
        let x_of = |r: &Row| c.points[r.index].settings[a].value.as_float().or_else(|| c.points[r.index].settings[a].value.as_integer().map(|i| i as f64));
        let samples: Vec<(f64, &Row)> = rows.iter().filter(|r| r.state == State::Done).filter_map(|r| Some((x_of(r)?, r))).collect();
        if samples.is_empty() {
            continue;
        }
        let log_x = c.frequency_axis() == Some(a) && samples.iter().all(|(x, _)| *x > 0.0);
        for metric in ["p_t_mean", "p_c_mean", "delivery_ratio"] {
            let points: Vec<(f64, f64)> = samples.iter().filter_map(|(x, r)| Some((*x, *r.metrics.get(metric)?))).collect();
            if points.is_empty() {
                continue;
            }
            let path = dir.join(format!("{metric}-vs-{}.svg", axis.field.replace('.', "_")));
            let fit = match metric {
                "p_t_mean" => report.fits.get("p_t").copied(),
                "p_c_mean" => report.fits.get("p_c").copied(),
                _ => None,
            };
            draw(&path, &format!("{}: {metric} against {}", c.file.campaign.name, axis.field), &axis.field, metric, &points, log_x, fit)?;
            written.push(path);
        }
    }
    Ok(written)
}

/// A histogram of `values` in bins of a twentieth of their range, with their mean and the 5th
/// and 95th percentiles marked.
fn histogram(path: &Path, title: &str, x_name: &str, values: &[f64]) -> anyhow::Result<()> {
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    let (lo, hi) = (sorted[0], sorted[sorted.len() - 1]);
    let width = ((hi - lo) / 20.0).max(1e-3);
    let bins = ((hi - lo) / width).floor() as usize + 1;
    let mut counts = vec![0u32; bins];
    for v in values {
        counts[(((v - lo) / width).floor() as usize).min(bins - 1)] += 1;
    }
    let q = |p: f64| sorted[((sorted.len() - 1) as f64 * p).round() as usize];
    let mean = values.iter().sum::<f64>() / values.len() as f64;
    let root = SVGBackend::new(path, (900, 520)).into_drawing_area();
    root.fill(&WHITE)?;
    let top = *counts.iter().max().unwrap_or(&1) + 1;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(42)
        .y_label_area_size(48)
        .build_cartesian_2d(lo - width..lo + width * (bins as f64 + 1.0), 0u32..top)?;
    chart.configure_mesh().x_desc(x_name).y_desc("runs").draw()?;
    let blue = RGBColor(31, 119, 180);
    chart.draw_series(counts.iter().enumerate().map(|(k, n)| Rectangle::new([(lo + width * k as f64, 0), (lo + width * (k as f64 + 1.0), *n)], blue.mix(0.6).filled())))?;
    let red = RGBColor(214, 39, 40);
    for (x, label) in [(mean, format!("mean {mean:.3}")), (q(0.05), format!("5th percentile {:.3}", q(0.05))), (q(0.95), format!("95th percentile {:.3}", q(0.95)))] {
        chart
            .draw_series(std::iter::once(PathElement::new(vec![(x, 0), (x, top)], red.stroke_width(if label.starts_with("mean") { 2 } else { 1 }))))?
            .label(label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], red));
    }
    chart.configure_series_labels().position(SeriesLabelPosition::UpperLeft).background_style(WHITE.mix(0.85)).border_style(BLACK).draw()?;
    root.present()?;
    Ok(())
}

fn draw(path: &Path, title: &str, x_name: &str, y_name: &str, points: &[(f64, f64)], log_x: bool, fit: Option<ResponseFit>) -> anyhow::Result<()> {
    let (x_lo, x_hi) = points.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), (x, _)| (lo.min(*x), hi.max(*x)));
    let (y_lo, y_hi) = points.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), (_, y)| (lo.min(*y), hi.max(*y)));
    let pad_y = ((y_hi - y_lo) * 0.1).max(0.02);
    let mut by_x: BTreeMap<u64, Vec<f64>> = BTreeMap::new();
    for (x, y) in points {
        by_x.entry(x.to_bits()).or_default().push(*y);
    }
    let spread: Vec<(f64, f64, f64, f64)> = by_x
        .iter()
        .map(|(x, ys)| (f64::from_bits(*x), ys.iter().sum::<f64>() / ys.len() as f64, ys.iter().copied().fold(f64::INFINITY, f64::min), ys.iter().copied().fold(f64::NEG_INFINITY, f64::max)))
        .collect();
    let root = SVGBackend::new(path, (900, 560)).into_drawing_area();
    root.fill(&WHITE)?;
    let blue = RGBColor(31, 119, 180);
    macro_rules! body {
        ($chart:expr) => {{
            let mut chart = $chart;
            chart.configure_mesh().x_desc(x_name).y_desc(y_name).draw()?;
            chart
                .draw_series(points.iter().map(|(x, y)| Circle::new((*x, *y), 2, blue.mix(0.35).filled())))?
                .label("each run")
                .legend(move |(x, y)| Circle::new((x + 10, y), 2, blue.mix(0.35).filled()));
            chart.draw_series(spread.iter().map(|(x, m, lo, hi)| ErrorBar::new_vertical(*x, *lo, *m, *hi, blue.stroke_width(1), 8)))?;
            chart
                .draw_series(LineSeries::new(spread.iter().map(|(x, m, _, _)| (*x, *m)), blue.stroke_width(2)))?
                .label("mean, and the spread of its runs")
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], blue.stroke_width(2)));
            if let Some(f) = fit {
                let curve: Vec<f64> = (0..=200).map(|k| (x_lo.ln() + (x_hi.ln() - x_lo.ln()) * k as f64 / 200.0).exp()).collect();
                let red = RGBColor(214, 39, 40);
                chart
                    .draw_series(LineSeries::new(curve.iter().map(|w| (*w, f.eval(*w))), red.stroke_width(2)))?
                    .label(format!("fit: P0 {:.3}, Pinf {:.3}, omega_c {:.4}, lambda {:.2}", f.p0, f.pinf, f.omega_c, f.lambda))
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], red.stroke_width(2)));
            }
            chart.configure_series_labels().position(SeriesLabelPosition::UpperRight).background_style(WHITE.mix(0.85)).border_style(BLACK).draw()?;
        }};
    }
    let (x0, x1) = if x_hi > x_lo { (x_lo, x_hi) } else { (x_lo - 0.5, x_hi + 0.5) };
    if log_x {
        body!(
            ChartBuilder::on(&root)
                .caption(title, ("sans-serif", 18))
                .margin(12)
                .x_label_area_size(42)
                .y_label_area_size(56)
                .build_cartesian_2d((x0 / 1.5..x1 * 1.5).log_scale(), y_lo - pad_y..y_hi + pad_y)?
        );
    } else {
        let pad_x = (x1 - x0) * 0.05;
        body!(
            ChartBuilder::on(&root).caption(title, ("sans-serif", 18)).margin(12).x_label_area_size(42).y_label_area_size(56).build_cartesian_2d(x0 - pad_x..x1 + pad_x, y_lo - pad_y..y_hi + pad_y)?
        );
    }
    root.present()?;
    Ok(())
}

/// Collects: the table, the report and the plots into `out`; the report.
pub fn collect(c: &Campaign, out: &Path) -> anyhow::Result<Report> {
    let rows = rows(c, out);
    write_csv(c, &rows, &out.join("results.csv"))?;
    let report = report(c, &rows);
    std::fs::write(out.join("campaign.json"), serde_json::to_string_pretty(&report)?)?;
    plot(c, &rows, &report, &out.join("plots"))?;
    Ok(report)
}

/// The report, a line each: counts, failures, expectations, fits.
pub fn describe(r: &Report) -> String {
    let mut s = format!("campaign {}: {} points, {} done, {} failed, {} not done\n", r.name, r.points, r.done, r.failed.len(), r.pending);
    for (i, why) in &r.failed {
        let _ = writeln!(s, "  point {i:04} failed: {why}");
    }
    for (metric, f) in &r.fits {
        let paper = if metric == "p_t" { Metric::PT.paper() } else { Metric::PC.paper() };
        let _ = writeln!(
            s,
            "  {metric} response: P0 {:.3}, Pinf {:.3}, omega_c {:.4}, lambda {:.2} (RMSE {:.4}); the paper's Table I, ideal swarm in omega_bar: P0 {:.3}, Pinf {:.3}, omega_c {:.2}, lambda {:.2}",
            f.p0, f.pinf, f.omega_c, f.lambda, f.rmse, paper.p0, paper.pinf, paper.omega_c, paper.lambda
        );
    }
    for (metric, why) in &r.unfitted {
        let _ = writeln!(s, "  {metric} response: no fit: {why}");
    }
    for e in &r.expectations {
        let _ =
            writeln!(s, "  expect {}: {} (measured {}; {})", e.expectation, if e.passed { "passed" } else { "FAILED" }, e.measured.map_or_else(|| "nothing".into(), |m| format!("{m:.4}")), e.detail);
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A campaign over quickstart's area frequency, and rows of done points whose `p_t_mean` is
    /// `p_t(omega)` at each frequency (three seeds each, `noise` apart).
    fn frequency_rows(omegas: &[f64], p_t: impl Fn(f64) -> f64, noise: f64) -> (Campaign, Vec<Row>) {
        let dir = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
        let values: Vec<String> = omegas.iter().map(|w| format!("{w:?}")).collect();
        let text = format!("[campaign]\nname = \"f\"\nscenario = \"quickstart.toml\"\nseeds = [1, 2, 3]\n[[axis]]\nfield = \"area.omega_rad_per_s\"\nvalues = [{}]\n", values.join(", "));
        let c = crate::file::parse(&dir.join("f.toml"), text).unwrap();
        let rows = c
            .points
            .iter()
            .map(|p| {
                let w = p.settings[0].value.as_float().unwrap();
                let v = p_t(w) + noise * (p.seed as f64 - 2.0);
                Row {
                    index: p.index,
                    seed: p.seed,
                    values: vec![format!("{w:?}")],
                    state: State::Done,
                    outcome: "completed".into(),
                    metrics: [("p_t_mean", v), ("p_c_mean", v)].into(),
                    truth_digest: String::new(),
                }
            })
            .collect();
        (c, rows)
    }

    #[test]
    fn a_response_sampled_across_its_cutoff_is_fitted_and_one_that_never_levels_off_is_refused() {
        // The paper's form with P0 0.8, Pinf 0.5, omega_c 0.02, lambda 2, sampled from a decade
        // below the cutoff to a decade and a half above.
        let truth = |w: f64| swarm_analysis::fit::response(0.8, 0.5, 0.02, 2.0, w);
        let omegas = [0.002, 0.005, 0.01, 0.02, 0.04, 0.08, 0.16, 0.64];
        let (c, rows) = frequency_rows(&omegas, truth, 0.002);
        let f = response_fit(&c, &rows, Metric::PT).unwrap().unwrap();
        assert!((f.omega_c / 0.02 - 1.0).abs() < 0.1 && (f.p0 - 0.8).abs() < 0.01 && (f.pinf - 0.5).abs() < 0.01, "{f:?}");
        // Still falling at the highest frequency measured, along a straight line in log omega:
        // no plateau to fit, whatever the optimiser returns.
        let falling = |w: f64| 0.7 - 0.05 * (w / 0.002).ln();
        let (c, rows) = frequency_rows(&omegas[..5], falling, 0.0);
        let refused = response_fit(&c, &rows, Metric::PT).unwrap();
        assert!(refused.is_err(), "{refused:?}");
        let report = report(&c, &rows);
        assert!(report.fits.is_empty() && report.unfitted.contains_key("p_t"), "{report:?}");
    }
}
