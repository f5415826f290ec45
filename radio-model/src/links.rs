//! The link model at work: each tick, the channel's contention, and each transmission's fate at
//! every receiver within reach.

use std::collections::HashMap;

use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use swarm_core::Vec2;
use swarm_core::wire::{Fate, nanos};

use crate::{Event, LinkConfig, ModelKind, PhysicalConfig, SINR_AT_SENSITIVITY_DB};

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
pub(crate) struct Within {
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
    pub(crate) fn new(nodes: &[Node], reach: impl Fn(f64, f64) -> Option<f64>) -> Self {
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
    pub(crate) fn receivers(&self, sender: usize, nodes: &[Node]) -> (Vec<usize>, u32) {
        let s = nodes[sender];
        let within = |r: usize| r != sender && self.reach(s.antenna_m, nodes[r].antenna_m).is_none_or(|reach| (nodes[r].position - s.position).norm() <= reach);
        let mut found: Vec<usize> = match self.reach(s.antenna_m, self.low_m) {
            None => (0..nodes.len()).filter(|r| within(*r)).collect(),
            Some(reach) => self.tree.locate_within_distance([s.position.x, s.position.y], reach * reach).map(|g| g.data).chain(self.tall.iter().copied()).filter(|r| within(*r)).collect(),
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
    pub(crate) fn fade(&mut self, a: usize, b: usize, t_s: f64, rng: &mut impl Rng) -> f64 {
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
        let c = Conditions { t0_s, loss: 1.0 - (1.0 - self.config.loss) * (1.0 - extra_loss.clamp(0.0, 1.0)), latency_s: self.config.latency_s + extra_latency, attenuation_db: attenuation };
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
        let t0_s = c.t0_s;
        let p = *self.p();
        let (on_air, placed) = self.channel_access(c, offers, nodes, rng);
        let noise_mw = 10f64.powf(self.noise_floor_dbm() / 10.0);
        // Then reception at every other node.
        let within = Within::new(nodes, |a, b| self.reach_m(a, b, c.attenuation_db));
        let mut out = Vec::with_capacity(offers.len());
        for (i, offer) in offers.iter().enumerate() {
            let sender = offer.sender;
            let (receivers, out_of_range) = within.receivers(sender, nodes);
            let mut receptions = Vec::with_capacity(receivers.len());
            for r in receivers {
                let d = (nodes[r].position - nodes[sender].position).norm();
                // Fixed draws per reception, whatever the outcome: fade, burst, loss, jitter.
                let draws = Draws { fade_db: self.fade(sender, r, t0_s, rng), burst: self.burst(sender, r, rng), u: rng.random(), jitter_s: rng.random::<f64>() * p.jitter_s };
                let outcome = match on_air[i] {
                    _ if let Some(fate) = self.blocked(t0_s, sender, r, nodes) => fate,
                    None => Fate::ChannelBusy,
                    Some(_) if draws.burst => Fate::Burst,
                    Some(air) => self.heard(c, Air { offers, nodes, placed: &placed, noise_mw }, (i, air), r, &draws),
                };
                receptions.push((r, d, outcome));
            }
            let (start_s, end_s) = on_air[i].unwrap_or((t0_s, t0_s));
            out.push(Sent { start_s, end_s, receptions, out_of_range });
        }
        out
    }

    /// Received power (mean, dBm) from node `a` at node `b` now; fades are applied per reception.
    fn rx_mean_dbm(&self, nodes: &[Node], a: usize, b: usize, attenuation_db: f64) -> f64 {
        let d = (nodes[a].position - nodes[b].position).norm();
        self.mean_rx_dbm(d, nodes[a].antenna_m, nodes[b].antenna_m, attenuation_db)
    }

    /// Channel access, a tick's first step: unslotted CSMA-CA as a discrete-event simulation.
    /// Each sender wishes to send at a uniform time within the tick; every clear-channel
    /// assessment is taken in time order, so a sender sees exactly what is on air at that
    /// instant. Each offer's time on air (none where the channel stayed busy), and every
    /// transmission placed as (start, end, offer).
    fn channel_access(&self, c: &Conditions, offers: &[Offer], nodes: &[Node], rng: &mut impl Rng) -> (Vec<Option<(f64, f64)>>, Vec<(f64, f64, usize)>) {
        let p = *self.p();
        let mut on_air: Vec<Option<(f64, f64)>> = vec![None; offers.len()];
        let mut placed: Vec<(f64, f64, usize)> = Vec::new();
        // (time of the next assessment, offer, backoff exponent, attempts so far)
        let mut queue: std::collections::BinaryHeap<std::cmp::Reverse<(Ordered, usize, u32, u32)>> = offers
            .iter()
            .enumerate()
            .map(|(i, _)| {
                let wish = c.t0_s + rng.random::<f64>() * self.tick_s;
                let slots = rng.random_range(0..(1u32 << p.min_backoff_exponent));
                std::cmp::Reverse((Ordered(wish + slots as f64 * p.backoff_unit_s), i, p.min_backoff_exponent, 0))
            })
            .collect();
        while let Some(std::cmp::Reverse((Ordered(t), i, exponent, attempts))) = queue.pop() {
            let sender = offers[i].sender;
            let busy = placed.iter().any(|(s, e, j)| *s <= t && t < *e && self.rx_mean_dbm(nodes, offers[*j].sender, sender, c.attenuation_db) > p.cca_threshold_dbm);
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
        (on_air, placed)
    }

    /// The fate at node `r` of offer `i`, on air over `(start, end)` and no burst on its link.
    fn heard(&self, c: &Conditions, air: Air, (i, (start, end)): (usize, (f64, f64)), r: usize, draws: &Draws) -> Fate {
        let p = *self.p();
        let sender = air.offers[i].sender;
        let bytes = air.offers[i].bytes as f64 + p.overhead_bytes;
        let mean = self.rx_mean_dbm(air.nodes, sender, r, c.attenuation_db);
        let signal = mean + draws.fade_db;
        let p_mean = per(mean - self.noise_floor_dbm(), bytes);
        // Interference: everything else on air during this packet, and the receiver's own
        // transmission (half duplex) ruins it outright.
        let mut interference_mw = 0.0;
        let mut deaf = false;
        for (s, e, j) in air.placed {
            if *j == i || *e <= start || *s >= end {
                continue;
            }
            let other = air.offers[*j].sender;
            if other == r {
                deaf = true;
            } else {
                interference_mw += 10f64.powf(self.rx_mean_dbm(air.nodes, other, r, c.attenuation_db) / 10.0);
            }
        }
        let p_fade = per(signal - self.noise_floor_dbm(), bytes);
        let sinr = signal - 10.0 * (air.noise_mw + interference_mw).log10();
        let p_all = if deaf { 1.0 } else { per(sinr, bytes) };
        let u = draws.u;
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
            Fate::Delivered(nanos(end + p.processing_s + draws.jitter_s + c.latency_s))
        }
    }
}

/// What is on air in a tick: the offers, the nodes, every transmission placed, and the noise
/// floor (mW), worked out once a tick.
#[derive(Clone, Copy)]
struct Air<'a> {
    offers: &'a [Offer],
    nodes: &'a [Node],
    placed: &'a [(f64, f64, usize)],
    noise_mw: f64,
}

/// The draws a reception takes whatever its outcome, so that one link's fate does not shift the
/// stream of another's.
struct Draws {
    fade_db: f64,
    burst: bool,
    u: f64,
    jitter_s: f64,
}
