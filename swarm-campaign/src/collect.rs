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
use crate::point::{State, read_json};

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
            let state = p.state(c, out);
            let summary: Option<serde_json::Value> = read_json(&p.run_dir(out).join("summary.json"));
            let s = summary.unwrap_or_default();
            let number = |k: &str| match k {
                "groundings" | "agents_failed" => s[k].as_f64(),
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
}

/// The response of `metric` fitted over the frequency axis, every done point one sample.
fn response_fit(c: &Campaign, rows: &[Row], metric: Metric) -> Option<ResponseFit> {
    let axis = c.frequency_axis()?;
    let key = if metric == Metric::PT { "p_t_mean" } else { "p_c_mean" };
    let (omega, value): (Vec<f64>, Vec<f64>) = rows
        .iter()
        .filter(|r| r.state == State::Done)
        .filter_map(|r| Some((c.points[r.index].settings[axis].value.as_float().or_else(|| c.points[r.index].settings[axis].value.as_integer().map(|i| i as f64))?, *r.metrics.get(key)?)))
        .unzip();
    fit(&omega, &value)
}

pub fn report(c: &Campaign, rows: &[Row]) -> Report {
    let done: Vec<&Row> = rows.iter().filter(|r| r.state == State::Done).collect();
    let failed: Vec<(usize, String)> =
        rows.iter().filter_map(|r| if let State::Failed { reason, log } = &r.state { Some((r.index, format!("{reason} (log: {})", log.display()))) } else { None }).collect();
    let mut fits = BTreeMap::new();
    for m in Metric::ALL {
        if let Some(f) = response_fit(c, rows, m) {
            fits.insert(m.key().to_owned(), f);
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
                        detail: if v.is_none() { "no fit: too few points done, or the fit did not converge".into() } else { format!("over {} points", done.len()) },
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
    Report { name: c.file.campaign.name.clone(), points: rows.len(), done: done.len(), failed, pending: rows.iter().filter(|r| r.state == State::Pending).count(), expectations, fits }
}

/// `plots/<metric>-vs-<axis>.svg` for P_T and P_C (and the delivery ratio) against each numeric
/// axis: every point, and the mean of those at each value with the min-max spread (the seeds',
/// and the other axes'); on a frequency axis (log-scaled) the fit and the paper's Table I.
pub fn plot(c: &Campaign, rows: &[Row], report: &Report, dir: &Path) -> anyhow::Result<Vec<std::path::PathBuf>> {
    std::fs::create_dir_all(dir)?;
    let mut written = Vec::new();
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
    for e in &r.expectations {
        let _ =
            writeln!(s, "  expect {}: {} (measured {}; {})", e.expectation, if e.passed { "passed" } else { "FAILED" }, e.measured.map_or_else(|| "nothing".into(), |m| format!("{m:.4}")), e.detail);
    }
    s
}
