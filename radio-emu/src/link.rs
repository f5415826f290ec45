//! The link model: what happens to one transmission at one receiver, in simulated time.
//!
//! For now: a range cutoff, independent random loss and a fixed latency of whole ticks (at least
//! one, the lookahead that lets the tick protocol be conservative).

use rand::Rng;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkConfig {
    /// Beyond this distance nothing is received; none: unlimited.
    pub range_m: Option<f64>,
    /// Probability that a transmission in range is lost, independently for each receiver.
    pub loss: f64,
    /// Delivery latency; rounded up to whole ticks, and at least one tick.
    pub latency_s: f64,
}

/// The fate of one transmission at one receiver, before it is scheduled.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// Deliver this many ticks after the tick it was sent in.
    After(u64),
    OutOfRange,
    Lost,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkModel {
    config: LinkConfig,
    latency_ticks: u64,
}

impl LinkModel {
    pub fn new(config: LinkConfig, tick_s: f64) -> Self {
        // A tolerance keeps 0.3 s at 0.1 s ticks at three ticks despite rounding.
        let latency_ticks = ((config.latency_s / tick_s - 1e-9).ceil() as u64).max(1);
        Self { config, latency_ticks }
    }

    pub fn latency_ticks(&self) -> u64 {
        self.latency_ticks
    }

    /// Draws exactly one random number per call, whatever the outcome, so that the sequence of
    /// draws (and so every later fate) does not depend on geometry.
    pub fn outcome(&self, distance_m: f64, rng: &mut impl Rng) -> Outcome {
        let draw: f64 = rng.random();
        if self.config.range_m.is_some_and(|r| distance_m > r) {
            Outcome::OutOfRange
        } else if draw < self.config.loss {
            Outcome::Lost
        } else {
            Outcome::After(self.latency_ticks)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn latency_is_whole_ticks_and_at_least_one() {
        let m = |latency_s| LinkModel::new(LinkConfig { range_m: None, loss: 0.0, latency_s }, 0.1).latency_ticks();
        assert_eq!(m(0.0), 1);
        assert_eq!(m(0.1), 1);
        assert_eq!(m(0.3), 3);
        assert_eq!(m(0.31), 4);
    }

    #[test]
    fn range_and_loss() {
        let model = LinkModel::new(LinkConfig { range_m: Some(50.0), loss: 0.25, latency_s: 0.1 }, 0.1);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        assert_eq!(model.outcome(60.0, &mut rng), Outcome::OutOfRange);
        let n = 40_000;
        let lost = (0..n).filter(|_| model.outcome(10.0, &mut rng) == Outcome::Lost).count();
        // Binomial(40000, 0.25): standard deviation 87, so 5 sigma is 0.011 in the ratio.
        assert!((lost as f64 / n as f64 - 0.25).abs() < 0.011, "{lost}");
    }
}
