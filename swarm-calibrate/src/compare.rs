//! `orchestrator compare`: a trial's field logs beside the emulated run of the same mission. Both
//! are read alike (`calibrate::logs`): each buoy's own GPS fixes, never the run's ground truth, so
//! the two sides are measured the same way. P_T and P_C over time (the scenario's legs and the
//! operator's area commands, at each second, of the buoys' latest fixes), the delivery ratio of the beacons between logged
//! buoys, each buoy's track and how far apart the two launches were.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::Context;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use serde::Serialize;
use swarm_analysis::metrics::{MetricArea, equal_area_radius};
use swarm_core::Vec2;
use swarm_scenario::Loaded;

use crate::logs::{self, Logs};

/// The metrics' sampling period, s.
const EVERY_S: f64 = 1.0;
/// A fix older than this is no position, s.
const FIX_AGE_S: f64 = 5.0;

#[derive(Serialize, Default)]
pub struct Side {
    pub buoys: usize,
    pub mean_p_t: Option<f64>,
    pub mean_p_c: Option<f64>,
    pub delivery_ratio: Option<f64>,
    /// (t s, P_T, P_C).
    pub metrics: Vec<(f64, f64, f64)>,
    /// (t s, delivery ratio) per window.
    pub delivery: Vec<(f64, f64)>,
    #[serde(skip)]
    pub tracks: BTreeMap<String, Vec<(f64, Vec2)>>,
}

#[derive(Serialize)]
pub struct Report {
    pub field_logs: Vec<String>,
    pub run: String,
    pub field: Side,
    pub emulated: Side,
    /// Per buoy: how far the emulated launch is from the field's (first fixes), m.
    pub launch_offset_m: BTreeMap<String, f64>,
    /// Buoys in one and not the other.
    pub unmatched: Vec<String>,
    pub notes: Vec<String>,
}

impl Report {
    pub fn text(&self) -> String {
        let f = |x: Option<f64>| x.map_or("-".to_string(), |v| format!("{v:.3}"));
        let mut s = format!("{:<10} {:>6} {:>8} {:>8} {:>9}\n", "", "buoys", "P_T", "P_C", "delivery");
        for (name, side) in [("field", &self.field), ("emulated", &self.emulated)] {
            s += &format!("{name:<10} {:>6} {:>8} {:>8} {:>9}\n", side.buoys, f(side.mean_p_t), f(side.mean_p_c), f(side.delivery_ratio));
        }
        if let Some((node, d)) = self.launch_offset_m.iter().max_by(|a, b| a.1.total_cmp(b.1)) {
            s += &format!("launch points: at most {d:.1} m apart ({node})\n");
        }
        for n in &self.notes {
            s += &format!("note: {n}\n");
        }
        s
    }
}

pub fn compare(field_logs: &[PathBuf], run: &Path, scenario: &Loaded) -> anyhow::Result<Report> {
    let origin = Some(scenario.origin());
    let field = logs::read(field_logs, origin)?;
    logs::check_scenario(&field, scenario)?;
    let emulated = logs::read(&[run], origin).with_context(|| format!("the emulated run {}", run.display()))?;
    logs::check_scenario(&emulated, scenario).with_context(|| format!("the emulated run {}", run.display()))?;
    let field_side = side(&field, scenario)?;
    let emulated_side = side(&emulated, scenario)?;
    let mut launch_offset_m = BTreeMap::new();
    let mut unmatched = Vec::new();
    for (node, track) in &field_side.tracks {
        match emulated_side.tracks.get(node) {
            Some(e) => {
                launch_offset_m.insert(node.clone(), (track[0].1 - e[0].1).norm());
            }
            None => unmatched.push(format!("{node}: in the field logs, not in the run")),
        }
    }
    unmatched.extend(emulated_side.tracks.keys().filter(|n| !field_side.tracks.contains_key(*n)).map(|n| format!("{n}: in the run, not in the field logs")));
    let mut notes = field.notes;
    notes.push("P_T and P_C of the buoys' own GPS fixes on both sides, over the scenario's legs and the operator's area commands".into());
    Ok(Report {
        field_logs: field_logs.iter().map(|p| p.display().to_string()).collect(),
        run: run.display().to_string(),
        field: field_side,
        emulated: emulated_side,
        launch_offset_m,
        unmatched,
        notes,
    })
}

/// The areas in force over the mission: the plan's legs, and each operator's `area` command from
/// its time on (the scenario's `[[operator]]` and `--operator`'s, as the ground station takes
/// them); (start s, area), by start.
fn areas(scenario: &Loaded) -> anyhow::Result<Vec<(f64, swarm_core::TargetSpec)>> {
    let mut areas = scenario.legs()?;
    for e in scenario.operator_schedule() {
        if e.command == swarm_scenario::operator::CommandKind::Area
            && let Some(table) = &e.area
        {
            areas.push((e.at_s, scenario.target_of(table, "area")?));
        }
    }
    areas.sort_by(|a, b| a.0.total_cmp(&b.0));
    Ok(areas)
}

fn side(logs: &Logs, scenario: &Loaded) -> anyhow::Result<Side> {
    let legs = areas(scenario)?;
    let surface = legs.first().map(|(_, t)| t.surface_m2()).context("the scenario has no mission leg")?;
    let radius = scenario.scenario.metrics.sensing_radius_m.unwrap_or_else(|| equal_area_radius(surface, scenario.fleet_size()));
    let end = logs.tracks.iter().filter_map(|t| t.fixes.last()).map(|f| f.0).fold(0.0, f64::max);
    let start = legs[0].0;
    let mut metrics = Vec::new();
    let mut t = start;
    while t <= end {
        let positions: Vec<Vec2> = logs
            .tracks
            .iter()
            .filter_map(|tr| {
                let i = tr.fixes.partition_point(|(tf, _)| *tf <= t);
                let (tf, p) = tr.fixes.get(i.checked_sub(1)?)?;
                (t - tf <= FIX_AGE_S).then_some(*p)
            })
            .collect();
        if !positions.is_empty() {
            let k = legs.iter().rposition(|(s, _)| *s <= t).unwrap_or(0);
            let perf = MetricArea::new(&legs[k].1.at(t - legs[k].0)).performance(&positions, radius);
            metrics.push((t, perf.p_t, perf.p_c));
        }
        t += EVERY_S;
    }
    let mut windows: BTreeMap<i64, (u64, u64)> = BTreeMap::new();
    for w in &logs.links {
        let c = windows.entry((w.t_s / logs::LINK_WINDOW_S).round() as i64).or_default();
        c.0 += u64::from(w.sent);
        c.1 += u64::from(w.heard);
    }
    let delivery: Vec<(f64, f64)> = windows.iter().filter(|(_, c)| c.0 > 0).map(|(w, c)| (*w as f64 * logs::LINK_WINDOW_S, c.1 as f64 / c.0 as f64)).collect();
    let (sent, heard) = windows.values().fold((0u64, 0u64), |a, c| (a.0 + c.0, a.1 + c.1));
    // A restarted buoy's logs (`<node>.mcap`, `<node>-2.mcap`) are one track.
    let mut tracks: BTreeMap<String, Vec<(f64, Vec2)>> = BTreeMap::new();
    for t in &logs.tracks {
        tracks.entry(t.node.clone()).or_default().extend(t.fixes.iter().copied());
    }
    for fixes in tracks.values_mut() {
        fixes.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    let mean = |i: usize| (!metrics.is_empty()).then(|| metrics.iter().map(|m: &(f64, f64, f64)| [m.1, m.2][i]).sum::<f64>() / metrics.len() as f64);
    Ok(Side { buoys: tracks.len(), mean_p_t: mean(0), mean_p_c: mean(1), delivery_ratio: (sent > 0).then(|| heard as f64 / sent as f64), metrics, delivery, tracks })
}

pub fn write(out: &Path, report: &Report) -> anyhow::Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    std::fs::write(out.join("compare.json"), serde_json::to_string_pretty(report)?)?;
    let path = out.join("compare.svg");
    draw(&path, report).map_err(|e| anyhow::anyhow!("cannot draw {}: {e}", path.display()))
}

fn draw(path: &Path, r: &Report) -> Result<(), Box<dyn std::error::Error>> {
    let root = SVGBackend::new(path, (1200, 900)).into_drawing_area();
    root.fill(&WHITE)?;
    let (left, tracks) = root.split_horizontally(700);
    let (top, bottom) = left.split_vertically(500);
    let end = [&r.field, &r.emulated].iter().flat_map(|s| s.metrics.last()).map(|m| m.0).fold(1.0, f64::max);
    let start = [&r.field, &r.emulated].iter().flat_map(|s| s.metrics.first()).map(|m| m.0).fold(end, f64::min);
    let end = end.max(start + 1.0);
    let mut chart = ChartBuilder::on(&top)
        .caption("P_T and P_C over time (solid: field; dashed: emulated)", ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(50)
        .build_cartesian_2d(start..end, 0f64..1.05)?;
    chart.configure_mesh().x_desc("t (s)").y_desc("performance").draw()?;
    for (side, dashed) in [(&r.field, false), (&r.emulated, true)] {
        for (i, (name, colour)) in [("P_T", BLUE), ("P_C", RED)].into_iter().enumerate() {
            let pts: Vec<(f64, f64)> = side.metrics.iter().map(|m| (m.0, [m.1, m.2][i])).collect();
            let label = format!("{name} {}", if dashed { "emulated" } else { "field" });
            if dashed {
                chart.draw_series(std::iter::once(DashedPathElement::new(pts, 6, 4, colour.stroke_width(2))))?.label(label).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], colour));
            } else {
                chart.draw_series(LineSeries::new(pts, colour.stroke_width(2)))?.label(label).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], colour));
            }
        }
    }
    chart.configure_series_labels().position(SeriesLabelPosition::LowerRight).background_style(WHITE.mix(0.8)).border_style(BLACK).draw()?;
    let mut chart = ChartBuilder::on(&bottom)
        .caption("Beacons delivered between logged buoys, per 10 s", ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(50)
        .build_cartesian_2d(start..end, 0f64..1.05)?;
    chart.configure_mesh().x_desc("t (s)").y_desc("delivery ratio").draw()?;
    chart.draw_series(LineSeries::new(r.field.delivery.iter().copied(), BLUE.stroke_width(2)))?;
    chart.draw_series(std::iter::once(DashedPathElement::new(r.emulated.delivery.clone(), 6, 4, BLUE.stroke_width(2))))?;
    let all: Vec<Vec2> = [&r.field, &r.emulated].iter().flat_map(|s| s.tracks.values()).flatten().map(|f| f.1).collect();
    let (lo, hi) = all.iter().fold((Vec2::repeat(f64::INFINITY), Vec2::repeat(f64::NEG_INFINITY)), |(lo, hi), p| (lo.inf(p), hi.sup(p)));
    let pad = ((hi - lo).max() * 0.05).max(1.0);
    let side_m = (hi - lo).max() + 2.0 * pad;
    let mut chart = ChartBuilder::on(&tracks)
        .caption("Tracks (solid: field; dashed: emulated)", ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(50)
        .build_cartesian_2d(lo.x - pad..lo.x - pad + side_m, lo.y - pad..lo.y - pad + side_m)?;
    chart.configure_mesh().x_desc("east (m)").y_desc("north (m)").draw()?;
    for (i, (node, fixes)) in r.field.tracks.iter().enumerate() {
        let colour = Palette99::pick(i).to_rgba();
        chart.draw_series(LineSeries::new(fixes.iter().map(|f| (f.1.x, f.1.y)), colour.stroke_width(1)))?;
        if let Some(e) = r.emulated.tracks.get(node) {
            chart.draw_series(std::iter::once(DashedPathElement::new(e.iter().map(|f| (f.1.x, f.1.y)).collect::<Vec<_>>(), 4, 3, colour.stroke_width(1))))?;
        }
    }
    root.present()?;
    Ok(())
}
