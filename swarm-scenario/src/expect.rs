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
    /// Buoys that ran aground on the site's shore within the window.
    Groundings,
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

    /// Whether `measured` satisfies `op value`; `==` allows 1e-9 of the value (absolute below 1).
    pub fn holds(self, measured: f64, value: f64) -> bool {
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

#[cfg(test)]
mod tests {
    use super::*;

    fn expect(metric: Metric, op: Op, value: f64, window: Option<(f64, f64)>) -> Expectation {
        Expectation { metric, op, value, from_s: window.map(|w| w.0), until_s: window.map(|w| w.1) }
    }

    #[test]
    fn operators_and_the_tolerance_of_equality() {
        assert!(Op::Ge.holds(1.0, 1.0) && !Op::Gt.holds(1.0, 1.0) && Op::Gt.holds(1.0 + 1e-12, 1.0));
        assert!(Op::Le.holds(1.0, 1.0) && !Op::Lt.holds(1.0, 1.0) && Op::Lt.holds(1.0 - 1e-12, 1.0));
        assert!(!Op::Ge.holds(0.999, 1.0) && !Op::Le.holds(1.001, 1.0));
        // `==` is equal to 1e-9 of the value (absolute 1e-9 below 1): floating sums that should be
        // exact pass, anything a person would call different does not.
        assert!(Op::Eq.holds(0.1 + 0.2, 0.3));
        assert!(Op::Eq.holds(1000.0 + 5e-7, 1000.0) && !Op::Eq.holds(1000.0 + 2e-6, 1000.0));
        assert!(Op::Eq.holds(0.0, 5e-10) && !Op::Eq.holds(0.0, 2e-9));
        assert!(!Op::Eq.holds(f64::NAN, f64::NAN), "a NaN measurement never passes");
    }

    #[test]
    fn descriptions_name_the_window() {
        assert_eq!(expect(Metric::PCMean, Op::Ge, 0.5, None).describe(), "p_c_mean >= 0.5");
        assert_eq!(expect(Metric::ReconnectS, Op::Le, 10.0, Some((180.0, 300.0))).describe(), "reconnect_s <= 10 over [180, 300) s");
        let open = Expectation { from_s: Some(60.0), ..expect(Metric::DeliveryRatio, Op::Gt, 0.9, None) };
        assert_eq!(open.describe(), "delivery_ratio > 0.9 over [60, end) s");
        assert_eq!(open.window(), (60.0, f64::INFINITY));
    }
}
