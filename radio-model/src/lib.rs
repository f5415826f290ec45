//! The link model: what happens to each transmission at each receiver, in simulated time.
//!
//! Two models:
//! - `simple`: a range cutoff, independent loss, a fixed latency. For tests and idealised runs.
//! - `physical`: the radio class such buoys carry (a 2.4 GHz 802.15.4 / DigiMesh module, Digi
//!   XBee 3 by default; numbers and sources in `docs/radio-model.md`): dual-slope log-distance path
//!   loss for antennas low over water (free space to the two-ray breakpoint, then exponent 4),
//!   log-normal shadowing per pair (a Gauss-Markov process in dB), received power against the
//!   noise floor, interference from overlapping transmissions, packet error rate from SINR by the
//!   IEEE 802.15.4 O-QPSK formula, burst losses from a Gilbert-Elliott chain per link, and a shared
//!   channel with unslotted CSMA-CA (so more buoys or more beacons mean more deferrals, channel
//!   access failures and collisions). Latency is backoff plus airtime plus processing plus jitter.
//!
//! Scripted events (`Event`) add loss, latency or attenuation, jam a region or partition the swarm,
//! on top of either model. Every random draw is taken in a fixed order and in fixed number per
//! transmission and reception, so the outcome of a tick depends only on the seed and the inputs.

use std::collections::HashMap;

use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};
use swarm_core::Vec2;
use swarm_core::wire::{Fate, nanos};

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
        let finite = [
            ("tx_power_dbm", self.tx_power_dbm),
            ("antenna_gain_dbi", self.antenna_gain_dbi),
            ("sensitivity_dbm", self.sensitivity_dbm),
            ("cca_threshold_dbm", self.cca_threshold_dbm),
        ];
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
        let non_negative = [
            ("shadowing_db", self.shadowing_db),
            ("overhead_bytes", self.overhead_bytes),
            ("processing_s", self.processing_s),
            ("jitter_s", self.jitter_s),
            ("turnaround_s", self.turnaround_s),
        ];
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

    fn active(&self, t_s: f64) -> bool {
        let (a, b) = self.window();
        t_s >= a && t_s < b
    }

    fn ramp(&self, t_s: f64, value: f64, to: Option<f64>) -> f64 {
        let (a, b) = self.window();
        let f = if b > a { ((t_s - a) / (b - a)).clamp(0.0, 1.0) } else { 0.0 };
        value + (to.unwrap_or(value) - value) * f
    }
}

/// A transmission offered to the channel in one tick.
#[derive(Debug, Clone)]
pub struct Offer {
    pub sender: usize,
    pub bytes: usize,
}

/// A node of the radio: where it is and whether it is up.
#[derive(Debug, Clone, Copy)]
pub struct Node {
    pub position: Vec2,
    pub antenna_m: f64,
    pub alive: bool,
}

/// The tick's conditions after the scripted events.
struct Conditions {
    t0_s: f64,
    loss: f64,
    latency_s: f64,
    attenuation_db: f64,
}

/// The outcome of one offer: its time on air, and the outcome at each other node within the
/// model's reach (index order).
#[derive(Debug, Clone)]
pub struct Sent {
    pub start_s: f64,
    pub end_s: f64,
    /// (receiver, distance, fate); never `Fate::Duplicate`, which only the relay knows.
    pub receptions: Vec<(usize, f64, Fate)>,
    /// Live nodes beyond the model's reach ([`Links::reach_m`]): out of range, not listed, so
    /// that a tick's work grows with the receptions that can happen, not with the fleet squared.
    pub out_of_range: u32,
}

/// The nodes of a tick in an R*-tree, for the receivers within reach of each sender. A receiver
/// `r` is within reach of `s` when their distance is at most `reach(antenna_s, antenna_r)`.
struct Within {
    tree: rstar::RTree<rstar::primitives::GeomWithData<[f64; 2], usize>>,
    /// The lowest antenna of the run (the buoys'); nodes with a higher one (the stations) are
    /// checked one by one, since they reach further.
    low_m: f64,
    tall: Vec<usize>,
    /// `reach(antenna_a, antenna_b)` for the antenna heights of the run; `None`: unlimited.
    reach: Vec<((u64, u64), Option<f64>)>,
    /// The live nodes of the tick.
    alive: usize,
}

impl Within {
    fn new(nodes: &[Node], reach: impl Fn(f64, f64) -> Option<f64>) -> Self {
        let mut heights: Vec<f64> = nodes.iter().map(|n| n.antenna_m).collect();
        heights.sort_by(f64::total_cmp);
        heights.dedup();
        let low_m = heights.first().copied().unwrap_or(0.0);
        let reach: Vec<_> = heights.iter().flat_map(|a| heights.iter().map(move |b| (*a, *b))).map(|(a, b)| ((a.to_bits(), b.to_bits()), reach(a, b))).collect();
        let tall = nodes.iter().enumerate().filter(|(_, n)| n.antenna_m > low_m).map(|(i, _)| i).collect();
        let points = nodes.iter().enumerate().map(|(i, n)| rstar::primitives::GeomWithData::new([n.position.x, n.position.y], i)).collect();
        let alive = nodes.iter().filter(|n| n.alive).count();
        Self { tree: rstar::RTree::bulk_load(points), low_m, tall, reach, alive }
    }

    fn reach(&self, a: f64, b: f64) -> Option<f64> {
        self.reach.iter().find(|(k, _)| *k == (a.to_bits(), b.to_bits())).and_then(|(_, r)| *r)
    }

    /// The other nodes within reach of `sender`, in index order, and how many live ones are not.
    fn receivers(&self, sender: usize, nodes: &[Node]) -> (Vec<usize>, u32) {
        let s = nodes[sender];
        let within = |r: usize| {
            r != sender && self.reach(s.antenna_m, nodes[r].antenna_m).is_none_or(|reach| (nodes[r].position - s.position).norm() <= reach)
        };
        let mut found: Vec<usize> = match self.reach(s.antenna_m, self.low_m) {
            None => (0..nodes.len()).filter(|r| within(*r)).collect(),
            Some(reach) => self
                .tree
                .locate_within_distance([s.position.x, s.position.y], reach * reach)
                .map(|g| g.data)
                .chain(self.tall.iter().copied())
                .filter(|r| within(*r))
                .collect(),
        };
        found.sort_unstable();
        found.dedup();
        let alive_others = self.alive - usize::from(s.alive);
        let alive_within = found.iter().filter(|r| nodes[**r].alive).count();
        (found, (alive_others - alive_within) as u32)
    }
}

/// A time that orders totally (no NaN reaches the channel).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Ordered(f64);

impl Eq for Ordered {}

impl PartialOrd for Ordered {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Ordered {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.0.total_cmp(&other.0)
    }
}

#[derive(Debug, Clone, Copy)]
struct Fade {
    db: f64,
    at_s: f64,
}

/// The link model with its per-pair state (fades, burst chains).
pub struct Links {
    pub config: LinkConfig,
    names: Vec<String>,
    tick_s: f64,
    fades: HashMap<(usize, usize), Fade>,
    bursts: HashMap<(usize, usize), bool>,
}

fn normal(rng: &mut impl Rng) -> f64 {
    StandardNormal.sample(rng)
}

/// IEEE 802.15.4-2006 (2.4 GHz O-QPSK), Annex E: bit error rate at `sinr_db`.
pub fn ber(sinr_db: f64) -> f64 {
    let s = 10f64.powf(sinr_db / 10.0);
    let mut sum = 0.0;
    let mut binom = 1.0f64; // C(16, k)
    for k in 1..=16u32 {
        binom = binom * (17 - k) as f64 / k as f64;
        if k >= 2 {
            let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
            sum += sign * binom * (20.0 * s * (1.0 / k as f64 - 1.0)).exp();
        }
    }
    (8.0 / 15.0 / 16.0 * sum).clamp(0.0, 0.5)
}

/// Packet error rate of `bytes` bytes on air at `sinr_db`.
pub fn per(sinr_db: f64, bytes: f64) -> f64 {
    1.0 - (1.0 - ber(sinr_db)).powf(8.0 * bytes)
}

impl Links {
    pub fn new(config: LinkConfig, names: Vec<String>, tick_s: f64) -> Self {
        Self { config, names, tick_s, fades: HashMap::new(), bursts: HashMap::new() }
    }

    fn p(&self) -> &PhysicalConfig {
        &self.config.physical
    }

    pub fn noise_floor_dbm(&self) -> f64 {
        self.p().sensitivity_dbm - SINR_AT_SENSITIVITY_DB
    }

    /// Mean path loss (dB) over `d` metres between antennas at `ha` and `hb`: free space to the
    /// two-ray breakpoint `4 pi ha hb / lambda`, exponent `far_exponent` beyond.
    pub fn path_loss_db(&self, d: f64, ha: f64, hb: f64) -> f64 {
        let p = self.p();
        let lambda = 299_792_458.0 / p.frequency_hz;
        let d = d.max(0.1);
        let fspl = |d: f64| 20.0 * (4.0 * std::f64::consts::PI * d / lambda).log10();
        let breakpoint = 4.0 * std::f64::consts::PI * ha * hb / lambda;
        if d <= breakpoint { fspl(d) } else { fspl(breakpoint) + 10.0 * p.far_exponent * (d / breakpoint).log10() }
    }

    /// Mean received power (dB m), without fading.
    pub fn mean_rx_dbm(&self, d: f64, ha: f64, hb: f64, extra_db: f64) -> f64 {
        let p = self.p();
        p.tx_power_dbm + 2.0 * p.antenna_gain_dbi - self.path_loss_db(d, ha, hb) - extra_db
    }

    /// Airtime of a payload, s.
    pub fn airtime_s(&self, bytes: usize) -> f64 {
        (bytes as f64 + self.p().overhead_bytes) * 8.0 / self.p().data_rate_bps
    }

    /// The probability that a packet is delivered at distance `d` between two buoys, averaged over
    /// the shadowing and the burst chain, with no interference: what the per-link statistics
    /// should converge to.
    pub fn expected_delivery(&self, d: f64, bytes: usize) -> f64 {
        let h = self.p().buoy_antenna_m;
        self.expected_delivery_between(d, bytes, h, h)
    }

    /// As [`Links::expected_delivery`], between antennas at `ha` and `hb` m (a buoy and the
    /// ground station's mast).
    pub fn expected_delivery_between(&self, d: f64, bytes: usize, ha: f64, hb: f64) -> f64 {
        let p = self.p();
        let mean = self.mean_rx_dbm(d, ha, hb, 0.0);
        let on_air = bytes as f64 + p.overhead_bytes;
        // Gauss-Hermite-free: a fine quadrature of the normal over +-6 sigma.
        let steps = 2400;
        let mut ok = 0.0;
        for k in 0..steps {
            let z = -6.0 + 12.0 * (k as f64 + 0.5) / steps as f64;
            let w = (-z * z / 2.0).exp() / (2.0 * std::f64::consts::PI).sqrt() * 12.0 / steps as f64;
            ok += w * (1.0 - per(mean + p.shadowing_db * z - self.noise_floor_dbm(), on_air));
        }
        let good = p.burst_exit / (p.burst_enter + p.burst_exit);
        ok * good * (1.0 - self.config.loss)
    }

    fn sum_event(&self, t_s: f64, pick: impl Fn(&Event) -> Option<(f64, Option<f64>)>) -> f64 {
        self.config.events.iter().filter(|e| e.active(t_s)).filter_map(|e| pick(e).map(|(v, to)| e.ramp(t_s, v, to))).sum()
    }

    fn jammed(&self, t_s: f64, p: Vec2) -> bool {
        self.config.events.iter().any(|e| match e {
            Event::Jam { center_m, radius_m, .. } => e.active(t_s) && (p - Vec2::from(*center_m)).norm() <= *radius_m,
            _ => false,
        })
    }

    fn partitioned(&self, t_s: f64, a: usize, b: usize) -> bool {
        self.config.events.iter().any(|e| match e {
            Event::Partition { groups, .. } if e.active(t_s) => {
                let group_of = |i: usize| groups.iter().position(|g| g.iter().any(|n| *n == self.names[i]));
                matches!((group_of(a), group_of(b)), (Some(x), Some(y)) if x != y)
            }
            _ => false,
        })
    }

    /// The pair's shadowing fade now (dB), stepped exactly from its last value.
    fn fade(&mut self, a: usize, b: usize, t_s: f64, rng: &mut impl Rng) -> f64 {
        let key = (a.min(b), a.max(b));
        let (sigma, tau) = (self.p().shadowing_db, self.p().shadowing_time_s);
        let n = normal(rng);
        let fade = self.fades.entry(key).or_insert(Fade { db: sigma * n, at_s: t_s });
        let decay = (-(t_s - fade.at_s).max(0.0) / tau).exp();
        fade.db = fade.db * decay + sigma * (1.0 - decay * decay).sqrt() * n;
        fade.at_s = t_s;
        fade.db
    }

    /// Steps the link's burst chain for one packet; true while in the bad state.
    fn burst(&mut self, a: usize, b: usize, rng: &mut impl Rng) -> bool {
        let (enter, exit) = (self.p().burst_enter, self.p().burst_exit);
        let u: f64 = rng.random();
        let bad = self.bursts.entry((a, b)).or_insert(false);
        *bad = if *bad { u >= exit } else { u < enter };
        *bad
    }

    /// Decides the fate of every offer of the tick that starts at `t0_s` (offers in a fixed
    /// order), scheduling them on the shared channel.
    pub fn tick(&mut self, t0_s: f64, offers: &[Offer], nodes: &[Node], rng: &mut impl Rng) -> Vec<Sent> {
        let extra_loss = self.sum_event(t0_s, |e| match e {
            Event::Loss { value, to, .. } => Some((*value, *to)),
            _ => None,
        });
        let extra_latency = self.sum_event(t0_s, |e| match e {
            Event::Latency { value, to, .. } => Some((*value, *to)),
            _ => None,
        });
        let attenuation = self.sum_event(t0_s, |e| match e {
            Event::Attenuation { value, to, .. } => Some((*value, *to)),
            _ => None,
        });
        let c = Conditions {
            t0_s,
            loss: 1.0 - (1.0 - self.config.loss) * (1.0 - extra_loss.clamp(0.0, 1.0)),
            latency_s: self.config.latency_s + extra_latency,
            attenuation_db: attenuation,
        };
        match self.config.model {
            ModelKind::Simple => self.tick_simple(&c, offers, nodes, rng),
            ModelKind::Physical => self.tick_physical(&c, offers, nodes, rng),
        }
    }

    /// What scripted events (and a failed receiver) decide before any physics.
    fn blocked(&self, t0_s: f64, sender: usize, receiver: usize, nodes: &[Node]) -> Option<Fate> {
        if !nodes[receiver].alive {
            Some(Fate::ReceiverDown)
        } else if self.partitioned(t0_s, sender, receiver) {
            Some(Fate::Partition)
        } else if self.jammed(t0_s, nodes[receiver].position) || self.jammed(t0_s, nodes[sender].position) {
            Some(Fate::Jammed)
        } else {
            None
        }
    }

    /// The distance beyond which the model delivers nothing between antennas at `ha` and `hb` m
    /// under `attenuation_db`: the simple model's range (none: unlimited); for the physical
    /// model, the distance at which even a fade of five standard deviations up (a chance of 3e-7)
    /// leaves the shortest packet an error rate above 99.99 % with no interference at all.
    pub fn reach_m(&self, ha: f64, hb: f64, attenuation_db: f64) -> Option<f64> {
        match self.config.model {
            ModelKind::Simple => {
                let buoy_m = self.p().buoy_antenna_m;
                let range_m = if ha > buoy_m || hb > buoy_m { self.config.station_range_m.or(self.config.range_m) } else { self.config.range_m };
                range_m.map(|r| r * 10f64.powf(-attenuation_db / 40.0))
            }
            ModelKind::Physical => {
                let p = *self.p();
                let hopeless = |d: f64| per(self.mean_rx_dbm(d, ha, hb, attenuation_db) + 5.0 * p.shadowing_db - self.noise_floor_dbm(), p.overhead_bytes) > 0.9999;
                let (mut near, mut far) = (1.0, 1.0e7);
                if !hopeless(far) {
                    return None;
                }
                for _ in 0..60 {
                    let mid = (near * far).sqrt();
                    if hopeless(mid) { far = mid } else { near = mid }
                }
                Some(far)
            }
        }
    }

    fn tick_simple(&mut self, c: &Conditions, offers: &[Offer], nodes: &[Node], rng: &mut impl Rng) -> Vec<Sent> {
        let within = Within::new(nodes, |a, b| self.reach_m(a, b, c.attenuation_db));
        offers
            .iter()
            .map(|o| {
                let from = nodes[o.sender];
                let (receivers, out_of_range) = within.receivers(o.sender, nodes);
                let receptions = receivers
                    .into_iter()
                    .map(|r| {
                        let d = (nodes[r].position - from.position).norm();
                        let draw: f64 = rng.random();
                        let outcome = if let Some(fate) = self.blocked(c.t0_s, o.sender, r, nodes) {
                            fate
                        } else if draw < c.loss {
                            Fate::Lost
                        } else {
                            Fate::Delivered(nanos(c.t0_s + c.latency_s))
                        };
                        (r, d, outcome)
                    })
                    .collect();
                Sent { start_s: c.t0_s, end_s: c.t0_s, receptions, out_of_range }
            })
            .collect()
    }

    fn tick_physical(&mut self, c: &Conditions, offers: &[Offer], nodes: &[Node], rng: &mut impl Rng) -> Vec<Sent> {
        let (t0_s, attenuation_db) = (c.t0_s, c.attenuation_db);
        let p = *self.p();
        // Received power of every pair now (mean, dBm), fades applied per reception below.
        let rx_mean = |a: usize, b: usize, links: &Links| {
            let d = (nodes[a].position - nodes[b].position).norm();
            links.mean_rx_dbm(d, nodes[a].antenna_m, nodes[b].antenna_m, attenuation_db)
        };
        // 1. Channel access: unslotted CSMA-CA as a discrete-event simulation. Each sender wishes
        // to send at a uniform time within the tick; every clear-channel assessment is taken in
        // time order, so a sender sees exactly what is on air at that instant.
        let mut on_air: Vec<Option<(f64, f64)>> = vec![None; offers.len()];
        let mut placed: Vec<(f64, f64, usize)> = Vec::new();
        // (time of the next assessment, offer, backoff exponent, attempts so far)
        let mut queue: std::collections::BinaryHeap<std::cmp::Reverse<(Ordered, usize, u32, u32)>> = offers
            .iter()
            .enumerate()
            .map(|(i, _)| {
                let wish = t0_s + rng.random::<f64>() * self.tick_s;
                let slots = rng.random_range(0..(1u32 << p.min_backoff_exponent));
                std::cmp::Reverse((Ordered(wish + slots as f64 * p.backoff_unit_s), i, p.min_backoff_exponent, 0))
            })
            .collect();
        while let Some(std::cmp::Reverse((Ordered(t), i, exponent, attempts))) = queue.pop() {
            let sender = offers[i].sender;
            let busy = placed.iter().any(|(s, e, j)| *s <= t && t < *e && rx_mean(offers[*j].sender, sender, self) > p.cca_threshold_dbm);
            if !busy {
                let start = t + p.turnaround_s;
                let end = start + self.airtime_s(offers[i].bytes);
                on_air[i] = Some((start, end));
                placed.push((start, end, i));
            } else if attempts < p.max_backoffs {
                let exponent = (exponent + 1).min(p.max_backoff_exponent);
                let slots = rng.random_range(0..(1u32 << exponent));
                queue.push(std::cmp::Reverse((Ordered(t + slots as f64 * p.backoff_unit_s), i, exponent, attempts + 1)));
            }
        }
        // 2. Reception at every other node.
        let noise_mw = 10f64.powf(self.noise_floor_dbm() / 10.0);
        let within = Within::new(nodes, |a, b| self.reach_m(a, b, attenuation_db));
        let mut out = Vec::with_capacity(offers.len());
        for (i, offer) in offers.iter().enumerate() {
            let sender = offer.sender;
            let bytes = offer.bytes as f64 + p.overhead_bytes;
            let (receivers, out_of_range) = within.receivers(sender, nodes);
            let mut receptions = Vec::with_capacity(receivers.len());
            for r in receivers {
                let d = (nodes[r].position - nodes[sender].position).norm();
                // Fixed draws per reception, whatever the outcome: fade, burst, loss, jitter.
                let fade = self.fade(sender, r, t0_s, rng);
                let bad = self.burst(sender, r, rng);
                let u: f64 = rng.random();
                let jitter: f64 = rng.random::<f64>() * p.jitter_s;
                let outcome = match on_air[i] {
                    _ if let Some(fate) = self.blocked(t0_s, sender, r, nodes) => fate,
                    None => Fate::ChannelBusy,
                    Some((start, end)) => {
                        let mean = rx_mean(sender, r, self);
                        let signal = mean + fade;
                        let p_mean = per(mean - self.noise_floor_dbm(), bytes);
                        if bad {
                            Fate::Burst
                        } else {
                            // Interference: everything else on air during this packet, and the
                            // receiver's own transmission (half duplex) ruins it outright.
                            let mut interference_mw = 0.0;
                            let mut deaf = false;
                            for (s, e, j) in &placed {
                                if *j == i || *e <= start || *s >= end {
                                    continue;
                                }
                                let other = offers[*j].sender;
                                if other == r {
                                    deaf = true;
                                } else {
                                    interference_mw += 10f64.powf(rx_mean(other, r, self) / 10.0);
                                }
                            }
                            let p_fade = per(signal - self.noise_floor_dbm(), bytes);
                            let sinr = signal - 10.0 * (noise_mw + interference_mw).log10();
                            let p_all = if deaf { 1.0 } else { per(sinr, bytes) };
                            if u < p_all && p_mean >= 0.99 {
                                // Lost where even the mean signal is hopeless: out of range.
                                Fate::OutOfRange
                            } else if u < p_mean.min(p_fade) {
                                Fate::Lost
                            } else if u < p_fade {
                                Fate::Shadowed
                            } else if u < p_all {
                                Fate::Collision
                            } else if u < p_all + (1.0 - p_all) * c.loss {
                                Fate::Lost
                            } else {
                                Fate::Delivered(nanos(end + p.processing_s + jitter + c.latency_s))
                            }
                        }
                    }
                };
                receptions.push((r, d, outcome));
            }
            let (start_s, end_s) = on_air[i].unwrap_or((t0_s, t0_s));
            out.push(Sent { start_s, end_s, receptions, out_of_range });
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn physical(events: Vec<Event>) -> LinkConfig {
        LinkConfig {
            model: ModelKind::Physical,
            range_m: None,
            station_range_m: None,
            loss: 0.0,
            latency_s: 0.0,
            physical: PhysicalConfig::default(),
            relay_hops: 0,
            events,
        }
    }

    fn rng() -> rand_chacha::ChaCha8Rng {
        rand_chacha::ChaCha8Rng::seed_from_u64(5)
    }

    fn buoy(x: f64) -> Node {
        Node { position: Vec2::new(x, 0.0), antenna_m: 0.3, alive: true }
    }

    #[test]
    fn per_curve_matches_the_sensitivity() {
        // 1% errors for 20 bytes at the sensitivity, by construction of the noise floor.
        assert!((per(SINR_AT_SENSITIVITY_DB, 20.0) - 0.01).abs() < 0.001, "{}", per(SINR_AT_SENSITIVITY_DB, 20.0));
        assert!(per(-3.0, 20.0) > 0.9 && per(3.0, 20.0) < 1e-4);
        assert!(per(0.0, 100.0) > per(0.0, 20.0), "longer packets fail more");
    }

    #[test]
    fn path_loss_is_free_space_then_steeper() {
        let links = Links::new(physical(vec![]), vec![], 0.1);
        // Free space at 2.44 GHz: 40.2 dB at 1 m, +6 dB per doubling.
        assert!((links.path_loss_db(1.0, 0.3, 0.3) - 40.2).abs() < 0.1);
        let (a, b) = (links.path_loss_db(100.0, 0.3, 0.3), links.path_loss_db(200.0, 0.3, 0.3));
        assert!((b - a - 12.04).abs() < 0.01, "beyond the breakpoint, 12 dB per doubling");
        // A higher antenna (the shore station) moves the breakpoint out.
        assert!(links.path_loss_db(100.0, 0.3, 2.0) < a);
    }

    /// Delivery ratio of one link over many single-packet ticks.
    fn measured_delivery(d: f64, config: LinkConfig, packets: usize) -> (f64, Vec<usize>, Vec<f64>) {
        let mut links = Links::new(config, vec!["a".into(), "b".into()], 0.1);
        let nodes = [buoy(0.0), buoy(d)];
        let mut r = rng();
        let (mut ok, mut run, mut bursts, mut latencies) = (0usize, 0usize, Vec::new(), Vec::new());
        for k in 0..packets {
            let t0 = k as f64 * 0.1;
            let sent = links.tick(t0, &[Offer { sender: 0, bytes: 60 }], &nodes, &mut r);
            match sent[0].receptions[0].2 {
                Fate::Delivered(at) => {
                    ok += 1;
                    latencies.push(swarm_core::wire::secs(at) - t0);
                    if run > 0 {
                        bursts.push(run);
                    }
                    run = 0;
                }
                Fate::Burst => run += 1,
                _ => {}
            }
        }
        (ok as f64 / packets as f64, bursts, latencies)
    }

    #[test]
    fn delivery_ratio_against_distance_matches_the_model() {
        // Close in, the link budget has tens of dB to spare and only the burst chain loses
        // packets: the share of time in the good state, burst_exit / (burst_enter + burst_exit)
        // = 0.25 / 0.26 = 0.9615, worked by hand and not by the model's code. 40,000 packets
        // hold about 385 bursts of mean length 4 (variance 12): the ratio is good to 0.0026
        // (1 sigma); the tolerance is 3 sigma. Without bursts it would be 1.
        let (close, _, _) = measured_delivery(20.0, physical(vec![]), 40_000);
        assert!((close - 0.9615).abs() < 0.008, "at 20 m: measured {close:.4}");
        let mut no_bursts = physical(vec![]);
        no_bursts.physical.burst_enter = 0.0;
        let (clean, _, _) = measured_delivery(20.0, no_bursts, 40_000);
        assert_eq!(clean, 1.0, "at 20 m without bursts nothing is lost");
        for d in [120.0, 180.0, 230.0, 300.0] {
            let config = physical(vec![]);
            let expected = Links::new(config.clone(), vec![], 0.1).expected_delivery(d, 60);
            let (got, _, _) = measured_delivery(d, config, 40_000);
            // The fade is correlated over 10 s (100 packets): 40,000 packets are about 400
            // independent fades, so the ratio is good to sqrt(p (1 - p) / 400) (1 sigma) at
            // most; the tolerance is 3 sigma of that, and never under 0.01.
            let tolerance = (3.0 * (expected * (1.0 - expected) / 400.0).sqrt()).max(0.01);
            assert!((got - expected).abs() < tolerance, "at {d} m: measured {got:.3}, model {expected:.3} (tolerance {tolerance:.3})");
        }
        let model = Links::new(physical(vec![]), vec![], 0.1);
        let curve: Vec<f64> = [20.0, 100.0, 150.0, 200.0, 250.0, 300.0, 400.0].iter().map(|d| model.expected_delivery(*d, 60)).collect();
        println!("expected delivery at 20, 100, 150, 200, 250, 300, 400 m: {curve:.3?}");
        assert!(curve.windows(2).all(|w| w[1] <= w[0]), "delivery must fall with distance: {curve:?}");
        assert!(curve[0] > 0.95 && curve[6] < 0.02, "{curve:?}");
    }

    #[test]
    fn bursts_have_the_chains_mean_length() {
        let (_, bursts, _) = measured_delivery(20.0, physical(vec![]), 200_000);
        let mean = bursts.iter().sum::<usize>() as f64 / bursts.len() as f64;
        // Geometric with mean 1 / burst_exit = 4; about 1,900 bursts: standard error 0.08.
        assert!((mean - 4.0).abs() < 0.3, "mean burst length {mean} over {} bursts", bursts.len());
    }

    #[test]
    fn latency_is_backoff_airtime_processing_and_jitter() {
        let (_, _, lat) = measured_delivery(20.0, physical(vec![]), 20_000);
        let p = PhysicalConfig::default();
        let airtime = (60.0 + p.overhead_bytes) * 8.0 / p.data_rate_bps;
        // The send wish is uniform in the tick (mean 50 ms); the first backoff averages 3.5
        // slots; then turnaround, airtime, processing and half the jitter.
        let expected = 0.05 + 3.5 * p.backoff_unit_s + p.turnaround_s + airtime + p.processing_s + p.jitter_s / 2.0;
        let mean = lat.iter().sum::<f64>() / lat.len() as f64;
        assert!((mean - expected).abs() < 0.002, "mean latency {mean} vs {expected}");
        let min = lat.iter().copied().fold(f64::INFINITY, f64::min);
        assert!(min >= p.turnaround_s + airtime + p.processing_s - 1e-12);
        let max = lat.iter().copied().fold(0.0, f64::max);
        assert!(max <= 0.1 + 7.0 * p.backoff_unit_s + p.turnaround_s + airtime + p.processing_s + p.jitter_s + 1e-12);
    }

    /// Delivery ratio when `n` buoys within a few metres of each other each send one packet a tick.
    fn crowded(n: usize, ticks: usize) -> f64 {
        let mut config = physical(vec![]);
        config.physical.burst_enter = 0.0;
        config.physical.shadowing_db = 0.0;
        let names: Vec<String> = (0..n).map(|i| format!("b{i}")).collect();
        let mut links = Links::new(config, names, 0.1);
        let nodes: Vec<Node> = (0..n).map(|i| buoy(i as f64 * 2.0)).collect();
        let offers: Vec<Offer> = (0..n).map(|i| Offer { sender: i, bytes: 60 }).collect();
        let mut r = rng();
        let (mut ok, mut all) = (0usize, 0usize);
        for k in 0..ticks {
            for s in links.tick(k as f64 * 0.1, &offers, &nodes, &mut r) {
                for (_, _, o) in s.receptions {
                    all += 1;
                    ok += matches!(o, Fate::Delivered(_)) as usize;
                }
            }
        }
        ok as f64 / all as f64
    }

    #[test]
    fn contention_lowers_delivery_as_the_channel_model_predicts() {
        // Everyone hears everyone, so CSMA defers every send but those that start within one
        // turnaround `tau` of another (both then go on air, and collide at every receiver). With
        // k sends a tick of length T, a send is clean when no other starts within +-tau of it:
        // - if starts were uniform over the tick: (1 - 2 tau / T)^(k - 1), an upper bound;
        // - if all were squeezed into the idle part of the tick (busy fraction rho = k airtime /
        //   T, deferred sends retrying into it): (1 - 2 tau / (T (1 - rho)))^(k - 1), a lower one.
        let p = PhysicalConfig::default();
        let airtime = (60.0 + p.overhead_bytes) * 8.0 / p.data_rate_bps;
        let upper = |k: usize| (1.0 - 2.0 * p.turnaround_s / 0.1f64).powi(k as i32 - 1);
        let lower = |k: usize| (1.0 - 2.0 * p.turnaround_s / (0.1 * (1.0 - k as f64 * airtime / 0.1))).powi(k as i32 - 1);
        let (r10, r20) = (crowded(10, 3000), crowded(20, 3000));
        println!("10 senders: {r10:.4} in [{:.4}, {:.4}]; 20 senders: {r20:.4} in [{:.4}, {:.4}]", lower(10), upper(10), lower(20), upper(20));
        assert!(r20 < r10, "doubling the buoys must lower delivery: {r10} -> {r20}");
        // Capture (a near sender heard through a far one's collision) lets a few collided packets
        // through, which neither bound counts; 3000 ticks give 27,000 (k = 10) and 57,000
        // (k = 20) packets, a standard error under 0.002. The tolerance is 0.01.
        for (k, got) in [(10, r10), (20, r20)] {
            assert!(got > lower(k) - 0.01 && got < upper(k) + 0.01, "{k} senders: {got:.4} outside [{:.4}, {:.4}]", lower(k), upper(k));
        }
    }

    /// The range query returns exactly the nodes within reach, and counts the live ones beyond.
    #[test]
    fn receivers_within_reach_are_exactly_those_a_brute_force_finds() {
        let mut r = rng();
        let nodes: Vec<Node> = (0..300)
            .map(|i| Node { position: Vec2::new(r.random::<f64>() * 200.0, r.random::<f64>() * 200.0), antenna_m: 0.3, alive: i % 7 != 0 })
            .collect();
        let within = Within::new(&nodes, |_, _| Some(30.0));
        for sender in [0, 1, 150, 299] {
            let (got, beyond) = within.receivers(sender, &nodes);
            let near = |j: usize| (nodes[j].position - nodes[sender].position).norm() <= 30.0;
            let want: Vec<usize> = (0..nodes.len()).filter(|j| *j != sender && near(*j)).collect();
            assert_eq!(got, want);
            let far = (0..nodes.len()).filter(|j| *j != sender && !near(*j) && nodes[*j].alive).count();
            assert_eq!(beyond as usize, far);
        }
        let (all, beyond) = Within::new(&nodes, |_, _| None).receivers(5, &nodes);
        assert_eq!((all.len(), beyond), (299, 0));
        // A taller antenna (a station's) reaches further, both ways.
        let mut nodes = nodes;
        nodes[7].antenna_m = 2.0;
        let within = Within::new(&nodes, |a, b| Some(if a.max(b) > 1.0 { 1000.0 } else { 30.0 }));
        assert_eq!(within.receivers(7, &nodes).0.len(), 299, "the station hears everyone");
        assert!(within.receivers(0, &nodes).0.contains(&7), "everyone hears the station");
    }

    /// The physical model's reach: nothing is ever delivered beyond it, something well inside it.
    #[test]
    fn the_physical_reach_is_where_delivery_has_become_hopeless() {
        let links = Links::new(physical(vec![]), vec![], 0.1);
        let p = PhysicalConfig::default();
        let reach = links.reach_m(p.buoy_antenna_m, p.buoy_antenna_m, 0.0).expect("a finite reach");
        assert!(links.expected_delivery(reach, 0) < 1e-7, "{}", links.expected_delivery(reach, 0));
        // Buoy to buoy (lower antennas than the station's, for which the reach is reckoned), half
        // of all packets get through well inside it.
        let half = (1..2000).map(|d| d as f64).find(|d| links.expected_delivery(*d, 0) < 0.5).expect("a distance of 50 % delivery");
        println!("reach {reach:.0} m; buoy to buoy 50 % delivery at {half:.0} m");
        assert!(half < reach / 2.0, "{half} {reach}");
        let weaker = links.reach_m(p.buoy_antenna_m, p.buoy_antenna_m, 12.0).expect("a finite reach");
        let station = links.reach_m(p.buoy_antenna_m, p.station_antenna_m, 0.0).expect("a finite reach");
        assert!(station > reach, "{station} {reach}");
        assert!((weaker / reach - 0.5).abs() < 0.02, "12 dB halves the reach at exponent 4: {reach} -> {weaker}");
    }

    /// The simple model's station range: a buoy 60 m from the station hears it and is heard by it
    /// with `station_range_m = 80`, while buoys 25 m apart do not hear each other with 15.
    #[test]
    fn the_simple_station_range_is_for_links_with_the_station_only() {
        let p = PhysicalConfig::default();
        let config = LinkConfig { model: ModelKind::Simple, range_m: Some(15.0), station_range_m: Some(80.0), loss: 0.0, latency_s: 0.0, physical: p, relay_hops: 0, events: vec![] };
        let mut links = Links::new(config.clone(), vec!["b0".into(), "b1".into(), "gs".into()], 0.1);
        let station = Node { position: Vec2::new(-60.0, 0.0), antenna_m: p.station_antenna_m, alive: true };
        let nodes = [buoy(0.0), buoy(25.0), station];
        let sent = links.tick(0.0, &[Offer { sender: 2, bytes: 10 }, Offer { sender: 0, bytes: 10 }], &nodes, &mut rng());
        let heard = |k: usize| sent[k].receptions.iter().filter(|r| matches!(r.2, Fate::Delivered(_))).map(|r| r.0).collect::<Vec<_>>();
        assert_eq!(heard(0), vec![0], "the station reaches b0 at 60 m, not b1 at 85");
        assert_eq!(heard(1), vec![2], "b0 reaches the station, not b1 at 25 m");
        assert_eq!(links.reach_m(p.buoy_antenna_m, p.buoy_antenna_m, 0.0), Some(15.0));
        assert_eq!(links.reach_m(p.station_antenna_m, p.buoy_antenna_m, 0.0), Some(80.0));
        let without = Links::new(LinkConfig { station_range_m: None, ..config }, vec![], 0.1);
        assert_eq!(without.reach_m(p.station_antenna_m, p.buoy_antenna_m, 0.0), Some(15.0), "default: the buoys' range");
    }

    #[test]
    fn scripted_events() {
        let nodes = [buoy(0.0), buoy(10.0), buoy(20.0)];
        let names = vec!["b0".to_string(), "b1".to_string(), "b2".to_string()];
        let simple = |events| LinkConfig { model: ModelKind::Simple, range_m: Some(100.0), station_range_m: None, loss: 0.0, latency_s: 0.1, physical: PhysicalConfig::default(), relay_hops: 0, events };
        let fates = |config: LinkConfig, t: f64| {
            let mut l = Links::new(config, names.clone(), 0.1);
            l.tick(t, &[Offer { sender: 0, bytes: 10 }], &nodes, &mut rng())[0].receptions.iter().map(|r| r.2).collect::<Vec<_>>()
        };
        let part = simple(vec![Event::Partition { from_s: 5.0, until_s: 10.0, groups: vec![vec!["b0".into()], vec!["b1".into(), "b2".into()]] }]);
        assert!(fates(part.clone(), 6.0).iter().all(|o| *o == Fate::Partition));
        assert!(fates(part, 10.0).iter().all(|o| matches!(o, Fate::Delivered(_))), "healed at until_s");
        let jam = simple(vec![Event::Jam { from_s: 0.0, until_s: 1.0, center_m: [20.0, 0.0], radius_m: 1.0 }]);
        let f = fates(jam, 0.5);
        assert!(matches!(f[0], Fate::Delivered(_)) && f[1] == Fate::Jammed);
        let late = simple(vec![Event::Latency { from_s: 0.0, until_s: 10.0, value: 0.0, to: Some(1.0) }]);
        assert!(matches!(fates(late, 5.0)[0], Fate::Delivered(at) if at == nanos(5.6)));
        let shrink = simple(vec![Event::Attenuation { from_s: 0.0, until_s: 10.0, value: 44.0, to: None }]);
        assert!(fates(shrink, 1.0).iter().all(|o| *o == Fate::OutOfRange), "under a tenth of the range");
        let mut lossy = simple(vec![Event::Loss { from_s: 0.0, until_s: 100.0, value: 0.0, to: Some(1.0) }]);
        lossy.range_m = None;
        let mut l = Links::new(lossy, names.clone(), 0.1);
        let mut r = rng();
        let lost_at = |l: &mut Links, r: &mut rand_chacha::ChaCha8Rng, t: f64| {
            (0..4000).filter(|_| l.tick(t, &[Offer { sender: 0, bytes: 10 }], &nodes, r)[0].receptions[0].2 == Fate::Lost).count() as f64 / 4000.0
        };
        assert!((lost_at(&mut l, &mut r, 25.0) - 0.25).abs() < 0.03 && (lost_at(&mut l, &mut r, 75.0) - 0.75).abs() < 0.03);
    }
}
