//! `orchestrator degrade`: one emulated scenario run over a range of one radio parameter, and
//! `P_T`, `P_C` and the beacon delivery ratio drawn against it.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Context;
use plotters::prelude::*;

use crate::plan::options::RunOptions;
use crate::run::summary::Summary;
use swarm_scenario::Loaded;

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Param {
    /// `[radio] loss`, independent loss probability.
    Loss,
    /// `[radio] latency_s`, extra latency.
    Latency,
    /// `[radio] range_m` (simple model).
    Range,
    /// `[radio.physical] tx_power_dbm` (physical model): its range.
    TxPower,
    /// `[agent] beacon_hz`.
    BeaconHz,
}

impl Param {
    pub fn label(self) -> &'static str {
        match self {
            Param::Loss => "radio loss probability",
            Param::Latency => "radio latency (s)",
            Param::Range => "radio range (m)",
            Param::TxPower => "transmit power (dBm)",
            Param::BeaconHz => "beacon rate (Hz)",
        }
    }

    /// The scenario with this parameter set to `value`, checked as a scenario file is.
    pub fn apply(self, scenario: &Loaded, value: f64) -> anyhow::Result<Loaded> {
        let s = self.set(scenario, value).map_err(|e| anyhow::anyhow!("--values {value}: {e}"))?;
        s.validate().map_err(|e| anyhow::anyhow!("--values {value}: {e}"))?;
        Ok(s)
    }

    fn set(self, scenario: &Loaded, value: f64) -> anyhow::Result<Loaded> {
        let mut s = scenario.clone();
        let radio = &mut s.scenario.radio;
        match self {
            Param::Loss => {
                anyhow::ensure!((0.0..=1.0).contains(&value), "a loss probability must be in [0, 1], got {value}");
                radio.loss = value;
            }
            Param::Latency => radio.latency_s = value,
            Param::Range => {
                anyhow::ensure!(radio.model == radio_model::ModelKind::Simple, "--param range needs [radio] model = \"simple\"");
                radio.range_m = Some(value);
            }
            Param::TxPower => {
                anyhow::ensure!(radio.model == radio_model::ModelKind::Physical, "--param tx-power needs [radio] model = \"physical\"");
                radio.physical.tx_power_dbm = value;
            }
            Param::BeaconHz => {
                anyhow::ensure!(value > 0.0, "a beacon rate must be positive, got {value}");
                s.scenario.agent.beacon_hz = value;
            }
        }
        Ok(s)
    }
}

pub struct Point {
    pub value: f64,
    pub seed: u64,
    pub summary: Summary,
}

/// Runs every `(value, seed)`, one after the other (each run is its own set of processes).
pub fn run(scenario: &Loaded, param: Param, values: &[f64], seeds: &[u64], out: &Path, until_s: Option<f64>) -> anyhow::Result<Vec<Point>> {
    // Every value first, so that a bad one at the end does not waste the runs before it.
    for &value in values {
        param.apply(scenario, value)?;
    }
    RunOptions { until_s, ..Default::default() }.check()?;
    let mut points = Vec::new();
    for &value in values {
        for &seed in seeds {
            let loaded = param.apply(scenario, value)?;
            let opts = RunOptions { out: out.join(format!("runs/{value}-seed{seed}")), seed: Some(seed), until_s, ..Default::default() };
            eprintln!("{} = {value}, seed {seed} ...", param.label());
            let summary = crate::run::run(&loaded, &opts)?;
            anyhow::ensure!(summary.outcome == "completed", "the run at {value} (seed {seed}) did not complete: {}", summary.outcome);
            points.push(Point { value, seed, summary });
        }
    }
    Ok(points)
}

pub fn write_csv(path: &Path, points: &[Point]) -> anyhow::Result<()> {
    let mut s = String::from("value,seed,p_t_mean,p_c_mean,delivery_ratio,beacon_delivery_ratio,mean_latency_s,agents_failed\n");
    for p in points {
        let m = &p.summary;
        let _ = writeln!(s, "{},{},{:.5},{:.5},{:.5},{:.5},{:.5},{}", p.value, p.seed, m.p_t_mean, m.p_c_mean, m.delivery_ratio, m.beacon_delivery_ratio, m.mean_latency_s, m.agents_failed);
    }
    std::fs::write(path, s).with_context(|| format!("cannot write {}", path.display()))
}

/// `degrade.svg`: the seeds' mean and spread of each figure against the parameter.
pub fn plot(path: &Path, points: &[Point], param: Param, title: &str) -> anyhow::Result<()> {
    let mut values: Vec<f64> = points.iter().map(|p| p.value).collect();
    values.sort_by(f64::total_cmp);
    values.dedup();
    let (lo, hi) = (values[0], values[values.len() - 1]);
    let pad = ((hi - lo) * 0.05).max(1e-3);
    let root = SVGBackend::new(path, (900, 560)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root).caption(title, ("sans-serif", 18)).margin(14).x_label_area_size(44).y_label_area_size(52).build_cartesian_2d((lo - pad)..(hi + pad), 0.0..1.05)?;
    chart.configure_mesh().x_desc(param.label()).y_desc("performance / delivery ratio").draw()?;
    let series: [(&str, RGBColor, fn(&Summary) -> f64); 3] =
        [("P_T mean", RGBColor(31, 119, 180), |s| s.p_t_mean), ("P_C mean", RGBColor(214, 39, 40), |s| s.p_c_mean), ("beacon delivery ratio", RGBColor(44, 160, 44), |s| s.beacon_delivery_ratio)];
    for (name, color, get) in series {
        let stats: Vec<(f64, f64, f64, f64)> = values
            .iter()
            .map(|v| {
                let ys: Vec<f64> = points.iter().filter(|p| p.value == *v).map(|p| get(&p.summary)).collect();
                let mean = ys.iter().sum::<f64>() / ys.len() as f64;
                (*v, mean, ys.iter().copied().fold(f64::INFINITY, f64::min), ys.iter().copied().fold(f64::NEG_INFINITY, f64::max))
            })
            .collect();
        chart
            .draw_series(LineSeries::new(stats.iter().map(|(x, y, _, _)| (*x, *y)), color.stroke_width(2)))?
            .label(name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
        chart.draw_series(stats.iter().map(|(x, y, _, _)| Circle::new((*x, *y), 4, color.filled())))?;
        chart.draw_series(stats.iter().map(|(x, y, a, b)| ErrorBar::new_vertical(*x, *a, *y, *b, color.stroke_width(1), 8)))?;
    }
    chart.configure_series_labels().position(SeriesLabelPosition::LowerLeft).background_style(WHITE.mix(0.85)).border_style(BLACK).draw()?;
    root.present().with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}
