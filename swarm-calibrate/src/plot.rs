//! `report.svg`: what the fits saw and what they made of it, beside each other. Above, the GPS's
//! structure function per still run and axis (points) with its fit (line); below, the radio's
//! delivery ratio per distance bin (points, their size the messages) with the fitted model's
//! curve.

use std::path::Path;

use anyhow::Context;
use plotters::prelude::*;

use super::Calibration;

/// The curves a report draws.
#[derive(Default)]
pub struct Curves {
    /// (label, lags s, structure function m², the fit's).
    pub gps: Vec<(String, Vec<f64>, Vec<f64>, Vec<f64>)>,
    /// (distance m, sent, heard) per bin.
    pub radio_bins: Vec<(f64, u64, u64)>,
    /// The fitted delivery against distance.
    pub radio_curve: Vec<(f64, f64)>,
}

/// Most GPS runs drawn (the rest are in the fit all the same).
const MAX_RUNS_DRAWN: usize = 8;

pub fn draw(path: &Path, calibration: &Calibration, curves: &Curves) -> anyhow::Result<()> {
    let root = SVGBackend::new(path, (900, 1000)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow::anyhow!("{e}"))?;
    let (top, bottom) = root.split_vertically(520);
    gps(&top, calibration, curves).map_err(|e| anyhow::anyhow!("{e}"))?;
    radio(&bottom, curves).map_err(|e| anyhow::anyhow!("{e}"))?;
    root.present().map_err(|e| anyhow::anyhow!("{e}")).with_context(|| format!("cannot write {}", path.display()))
}

type Area<'a> = DrawingArea<SVGBackend<'a>, plotters::coord::Shift>;

fn gps(area: &Area, calibration: &Calibration, curves: &Curves) -> Result<(), Box<dyn std::error::Error>> {
    let runs = &curves.gps[..curves.gps.len().min(MAX_RUNS_DRAWN)];
    let (mut xmax, mut ymin, mut ymax) = (10.0f64, f64::INFINITY, 0.0f64);
    for (_, t, d, _) in runs {
        xmax = xmax.max(t.last().copied().unwrap_or(1.0));
        for v in d.iter().filter(|v| **v > 0.0) {
            ymin = ymin.min(*v);
            ymax = ymax.max(*v);
        }
    }
    if !ymin.is_finite() {
        (ymin, ymax) = (1e-3, 1.0);
    }
    let title = match calibration.get("world.gps.noise_m").and_then(|f| f.interval) {
        Some(i) => format!("GPS error, still segments: noise {:.2} m per axis (95%: {:.2} to {:.2})", i.value, i.lo, i.hi),
        None => "GPS error, still segments: noise undetermined".to_string(),
    };
    let mut chart = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d((0.05f64..xmax * 1.2).log_scale(), (ymin * 0.5..ymax * 2.0).log_scale())?;
    chart.configure_mesh().x_desc("lag (s)").y_desc("half the mean squared change (m²)").draw()?;
    for (i, (label, t, d, fit)) in runs.iter().enumerate() {
        let colour = Palette99::pick(i).to_rgba();
        chart
            .draw_series(t.iter().zip(d).filter(|(_, d)| **d > 0.0).map(|(t, d)| Circle::new((*t, *d), 2, colour.filled())))?
            .label(label.clone())
            .legend(move |(x, y)| Circle::new((x + 8, y), 3, colour.filled()));
        chart.draw_series(LineSeries::new(t.iter().zip(fit).map(|(t, f)| (*t, f.max(ymin * 0.5))), colour.stroke_width(1)))?;
    }
    chart.configure_series_labels().position(SeriesLabelPosition::LowerRight).background_style(WHITE.mix(0.8)).border_style(BLACK).label_font(("sans-serif", 11)).draw()?;
    Ok(())
}

fn radio(area: &Area, curves: &Curves) -> Result<(), Box<dyn std::error::Error>> {
    let xmax = curves.radio_bins.iter().map(|b| b.0).fold(10.0f64, f64::max) * 1.1;
    let mut chart = ChartBuilder::on(area)
        .caption("Radio: beacons delivered against distance (points: logs; line: the fitted model)", ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0f64..xmax, 0f64..1.05)?;
    chart.configure_mesh().x_desc("distance between the two buoys' fixes (m)").y_desc("delivery ratio").draw()?;
    let most = curves.radio_bins.iter().map(|b| b.1).max().unwrap_or(1).max(1) as f64;
    chart.draw_series(curves.radio_bins.iter().map(|(d, n, k)| Circle::new((*d, *k as f64 / *n as f64), (3.0 + 9.0 * (*n as f64 / most).sqrt()) as i32, BLUE.mix(0.6).filled())))?;
    chart.draw_series(LineSeries::new(curves.radio_curve.iter().copied(), RED.stroke_width(2)))?;
    if curves.radio_bins.is_empty() {
        area.draw(&Text::new("no radio traffic between logged buoys (or no --scenario)", (200, 200), ("sans-serif", 16)))?;
    }
    Ok(())
}
