//! What the link model is told: which model, the physical radio's parameters, the simple model's
//! range and loss, and the scripted events.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ModelKind {
    #[default]
    Simple,
    Physical,
}

/// The physical model's parameters; defaults are a Digi XBee 3 with a dipole 0.3 m above water.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PhysicalConfig {
    pub frequency_hz: f64,
    pub tx_power_dbm: f64,
    pub antenna_gain_dbi: f64,
    /// Received power at which 20-byte packets see 1% errors.
    pub sensitivity_dbm: f64,
    /// Antenna heights above the water of buoys and of the ground station, m.
    pub buoy_antenna_m: f64,
    pub station_antenna_m: f64,
    /// Path-loss exponent beyond the two-ray breakpoint.
    pub far_exponent: f64,
    /// Shadowing: standard deviation (dB) and correlation time (s) of each pair's fade.
    pub shadowing_db: f64,
    pub shadowing_time_s: f64,
    /// Gilbert-Elliott burst losses, per packet on a link: P(good -> bad) and P(bad -> good).
    pub burst_enter: f64,
    pub burst_exit: f64,
    pub data_rate_bps: f64,
    /// PHY, MAC and mesh headers added to every payload, bytes.
    pub overhead_bytes: f64,
    /// Module to host: serial transfer and firmware, s.
    pub processing_s: f64,
    /// Uniform extra delay up to this, s.
    pub jitter_s: f64,
    /// Received power above which the channel is sensed busy (CCA).
    pub cca_threshold_dbm: f64,
    /// 802.15.4 unslotted CSMA-CA: backoff unit, exponents and attempts.
    pub backoff_unit_s: f64,
    pub min_backoff_exponent: u32,
    pub max_backoff_exponent: u32,
    pub max_backoffs: u32,
    /// Receive-to-transmit turnaround: the window in which two senders cannot hear each other.
    pub turnaround_s: f64,
}

impl Default for PhysicalConfig {
    fn default() -> Self {
        Self {
            frequency_hz: 2.44e9,
            tx_power_dbm: 8.0,
            antenna_gain_dbi: 2.1,
            sensitivity_dbm: -103.0,
            buoy_antenna_m: 0.3,
            station_antenna_m: 2.0,
            far_exponent: 4.0,
            shadowing_db: 4.0,
            shadowing_time_s: 10.0,
            burst_enter: 0.01,
            burst_exit: 0.25,
            data_rate_bps: 250_000.0,
            overhead_bytes: 30.0,
            processing_s: 0.005,
            jitter_s: 0.002,
            cca_threshold_dbm: -85.0,
            backoff_unit_s: 320e-6,
            min_backoff_exponent: 3,
            max_backoff_exponent: 5,
            max_backoffs: 4,
            turnaround_s: 192e-6,
        }
    }
}

impl PhysicalConfig {
    /// Values the model can work with, or the first field that is not, with why.
    pub fn check(&self) -> Result<(), (&'static str, String)> {
        let finite = [("tx_power_dbm", self.tx_power_dbm), ("antenna_gain_dbi", self.antenna_gain_dbi), ("sensitivity_dbm", self.sensitivity_dbm), ("cca_threshold_dbm", self.cca_threshold_dbm)];
        for (field, v) in finite {
            if !v.is_finite() {
                return Err((field, format!("must be a finite number of dB, got {v}")));
            }
        }
        let positive = [
            ("frequency_hz", self.frequency_hz),
            ("buoy_antenna_m", self.buoy_antenna_m),
            ("station_antenna_m", self.station_antenna_m),
            ("shadowing_time_s", self.shadowing_time_s),
            ("data_rate_bps", self.data_rate_bps),
            ("backoff_unit_s", self.backoff_unit_s),
        ];
        for (field, v) in positive {
            if !(v > 0.0 && v.is_finite()) {
                return Err((field, format!("must be positive, got {v}")));
            }
        }
        let non_negative =
            [("shadowing_db", self.shadowing_db), ("overhead_bytes", self.overhead_bytes), ("processing_s", self.processing_s), ("jitter_s", self.jitter_s), ("turnaround_s", self.turnaround_s)];
        for (field, v) in non_negative {
            if !(v >= 0.0 && v.is_finite()) {
                return Err((field, format!("must not be negative, got {v}")));
            }
        }
        if !(self.far_exponent >= 2.0 && self.far_exponent <= 8.0) {
            return Err(("far_exponent", format!("must be in [2, 8] (2: free space), got {}", self.far_exponent)));
        }
        if !(0.0..=1.0).contains(&self.burst_enter) {
            return Err(("burst_enter", format!("is a probability, in [0, 1], got {}", self.burst_enter)));
        }
        if !(self.burst_exit > 0.0 && self.burst_exit <= 1.0) {
            return Err(("burst_exit", format!("is a probability in (0, 1] (0 would never leave a burst), got {}", self.burst_exit)));
        }
        if self.max_backoff_exponent > 10 {
            return Err(("max_backoff_exponent", format!("must be at most 10, got {}", self.max_backoff_exponent)));
        }
        if self.min_backoff_exponent > self.max_backoff_exponent {
            return Err(("min_backoff_exponent", format!("must not exceed max_backoff_exponent ({}), got {}", self.max_backoff_exponent, self.min_backoff_exponent)));
        }
        Ok(())
    }
}

/// SINR (dB) at which a 20-byte packet sees 1% errors under [`per`]: sets the noise floor from
/// the sensitivity.
pub const SINR_AT_SENSITIVITY_DB: f64 = 0.42;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkConfig {
    #[serde(default)]
    pub model: ModelKind,
    /// Simple model: nothing is received beyond this distance; none: unlimited.
    pub range_m: Option<f64>,
    /// Simple model: the range of a link with a station at one end (an antenna higher than the
    /// buoys', as a shore station's mast); none: `range_m`.
    #[serde(default)]
    pub station_range_m: Option<f64>,
    /// Independent loss probability at every receiver (both models).
    pub loss: f64,
    /// Extra delivery latency (both models); delivery is never before the next tick.
    pub latency_s: f64,
    #[serde(default)]
    pub physical: PhysicalConfig,
    /// Mesh relaying: broadcasts are repeated by the nodes that hear them, up to this many hops
    /// (0: off), each repeat once (duplicate suppression), each costing airtime.
    #[serde(default)]
    pub relay_hops: u32,
    #[serde(default)]
    pub events: Vec<Event>,
}

/// A scripted change of the radio, active over `[from_s, until_s)`. Ramped values go linearly
/// from `value` to `to` (default: `value`) over the window.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Event {
    /// Extra independent loss probability.
    Loss { from_s: f64, until_s: f64, value: f64, to: Option<f64> },
    /// Extra latency, s.
    Latency { from_s: f64, until_s: f64, value: f64, to: Option<f64> },
    /// Extra path loss, dB (shrinks the physical model's range; +12 dB halves it at exponent 4).
    /// With the simple model, scales its range by `10^(-dB/40)` likewise.
    Attenuation { from_s: f64, until_s: f64, value: f64, to: Option<f64> },
    /// No node inside the disk can receive or be heard.
    Jam { from_s: f64, until_s: f64, center_m: [f64; 2], radius_m: f64 },
    /// Nodes in different groups cannot hear each other; nodes in no group hear everyone.
    Partition { from_s: f64, until_s: f64, groups: Vec<Vec<String>> },
}

impl Event {
    pub fn window(&self) -> (f64, f64) {
        match self {
            Event::Loss { from_s, until_s, .. }
            | Event::Latency { from_s, until_s, .. }
            | Event::Attenuation { from_s, until_s, .. }
            | Event::Jam { from_s, until_s, .. }
            | Event::Partition { from_s, until_s, .. } => (*from_s, *until_s),
        }
    }

    pub(crate) fn active(&self, t_s: f64) -> bool {
        let (a, b) = self.window();
        t_s >= a && t_s < b
    }

    pub(crate) fn ramp(&self, t_s: f64, value: f64, to: Option<f64>) -> f64 {
        let (a, b) = self.window();
        let f = if b > a { ((t_s - a) / (b - a)).clamp(0.0, 1.0) } else { 0.0 };
        value + (to.unwrap_or(value) - value) * f
    }
}
