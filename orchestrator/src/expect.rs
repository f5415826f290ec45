//! `[[expect]]`: what a scenario expects of its run, checked at the end. A run whose expectation
//! fails exits non-zero and says which, with the measured value.
//!
//! ```toml
//! [[expect]]
//! metric = "p_c_mean"      # see Metric
//! op = ">="
//! value = 0.5
//! from_s = 60.0            # window, for metrics over time (default: the whole run)
//! ```

use serde::{Deserialize, Serialize};

use crate::recorder::Recorder;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Metric {
    /// Mean `P_T` / `P_C` over the window.
    PTMean,
    PCMean,
    /// At the end of the run.
    PTEnd,
    PCEnd,
    AgentsFailed,
    /// Delivered over attempted receptions (to live nodes), over the window; and of beacons only.
    DeliveryRatio,
    BeaconDeliveryRatio,
    /// Mean latency of delivered messages over the window, s.
    MeanLatencyS,
    /// Seconds from the end of the last partition until every live buoy knows every other again.
    ReconnectS,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
pub enum Op {
    #[serde(rename = ">=")]
    Ge,
    #[serde(rename = "<=")]
    Le,
    #[serde(rename = ">")]
    Gt,
    #[serde(rename = "<")]
    Lt,
    #[serde(rename = "==")]
    Eq,
}

impl Op {
    pub fn symbol(self) -> &'static str {
        match self {
            Op::Ge => ">=",
            Op::Le => "<=",
            Op::Gt => ">",
            Op::Lt => "<",
            Op::Eq => "==",
        }
    }

    fn holds(self, measured: f64, value: f64) -> bool {
        match self {
            Op::Ge => measured >= value,
            Op::Le => measured <= value,
            Op::Gt => measured > value,
            Op::Lt => measured < value,
            Op::Eq => (measured - value).abs() <= 1e-9 * value.abs().max(1.0),
        }
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Expectation {
    pub metric: Metric,
    pub op: Op,
    pub value: f64,
    pub from_s: Option<f64>,
    pub until_s: Option<f64>,
}

impl Expectation {
    pub fn describe(&self) -> String {
        let metric = serde_json::to_value(self.metric).ok().and_then(|v| v.as_str().map(str::to_owned)).unwrap_or_default();
        let window = match (self.from_s, self.until_s) {
            (None, None) => String::new(),
            (a, b) => format!(" over [{}, {}) s", a.unwrap_or(0.0), b.map_or("end".to_owned(), |b| b.to_string())),
        };
        format!("{metric} {} {}{window}", self.op.symbol(), self.value)
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct Checked {
    pub expectation: String,
    /// `null` when the run never produced the metric (a swarm that never reconnected).
    pub measured: Option<f64>,
    pub passed: bool,
}

/// Checks every expectation against a finished run's recording. `heal_s` is the end of the last
/// partition, if the scenario has one.
impl Expectation {
    /// The window of simulated time it is measured over, `[from, until)`.
    pub fn window(&self) -> (f64, f64) {
        (self.from_s.unwrap_or(0.0), self.until_s.unwrap_or(f64::INFINITY))
    }
}

/// The windows a run must keep sums for, to check these expectations.
pub fn windows(expectations: &[Expectation]) -> Vec<(f64, f64)> {
    expectations.iter().map(Expectation::window).collect()
}

/// Checks every expectation against a finished run's recording, which was told their windows.
pub fn check(expectations: &[Expectation], recorder: &Recorder) -> Vec<Checked> {
    expectations
        .iter()
        .map(|e| {
            let (from, until) = e.window();
            let finite = |v: f64| v.is_finite().then_some(v);
            let measured = match e.metric {
                Metric::PTMean => recorder.mean_metrics(from, until).map(|m| m.0),
                Metric::PCMean => recorder.mean_metrics(from, until).map(|m| m.1),
                Metric::PTEnd => recorder.last_metrics.map(|m| m.1),
                Metric::PCEnd => recorder.last_metrics.map(|m| m.2),
                Metric::AgentsFailed => Some(recorder.buoys.iter().filter(|b| b.failed).count() as f64),
                Metric::DeliveryRatio => finite(recorder.delivery_ratio(from, until, false)),
                Metric::BeaconDeliveryRatio => finite(recorder.delivery_ratio(from, until, true)),
                Metric::MeanLatencyS => finite(recorder.mean_latency_s(from, until)),
                Metric::ReconnectS => recorder.reconnect_s(),
            };
            let passed = measured.is_some_and(|m| e.op.holds(m, e.value));
            Checked { expectation: e.describe(), measured, passed }
        })
        .collect()
}
