//! What the recording makes of the radio emulator's frame of a tick: every transmission and each
//! receiver's fate on `/radio/transmissions`, the emulator's refusals on `/events`, per-link
//! figures on `/radio/links`, and the running sums of deliveries.

use swarm_core::wire::{Fate, RadioFrame, Refused, SimNanos, Transmission, secs};

use crate::Recorder;
use crate::stats::RadioSecond;
use swarm_record::{self as record, Event};

/// Simulated time between two `/radio/links` samples.
const LINKS_EVERY_NS: SimNanos = 10_000_000_000;

/// Node `i`'s name: the run's buoys, then the ground station; `nodeI` for one not of the run.
fn node_name(names: &[String], i: u32) -> String {
    names.get(i as usize).cloned().unwrap_or_else(|| format!("node{i}"))
}

impl Recorder {
    pub fn radio(&mut self, frame: &RadioFrame, tick_s: f64) -> anyhow::Result<()> {
        let t = swarm_core::wire::nanos(frame.tick as f64 * tick_s);
        let second = (frame.tick as f64 * tick_s).floor();
        self.radio_work_ns += frame.work_wall_ns;
        self.cpu_radio.see(frame.tick, frame.cpu_ns);
        self.refusals(t, &frame.rejected)?;
        let mut tally = RadioSecond::default();
        let log: Vec<record::Transmission> = frame.transmissions.iter().map(|tx| self.transmission(tx, &mut tally)).collect();
        for w in self.windows.iter_mut().filter(|w| w.covers(second)) {
            w.radio.delivered += tally.delivered;
            w.radio.considered += tally.considered;
            w.radio.beacon_delivered += tally.beacon_delivered;
            w.radio.beacon_considered += tally.beacon_considered;
            w.radio.latency_sum_s += tally.latency_sum_s;
        }
        self.radio_since_metrics.delivered += tally.delivered;
        self.radio_since_metrics.considered += tally.considered;
        if !log.is_empty() && self.detailed() {
            self.write("/radio/transmissions", t, &record::Transmissions { tick: frame.tick, transmissions: log })?;
        }
        if t >= self.next_links_ns {
            self.next_links_ns = t + LINKS_EVERY_NS;
            self.sample_links(t)?;
        }
        Ok(())
    }

    /// Messages the emulator refused before anyone heard them: counted, and on `/events`.
    fn refusals(&mut self, t: SimNanos, refused: &[Refused]) -> anyhow::Result<()> {
        for r in refused {
            let who = r.node.map_or_else(|| "unknown".to_owned(), |i| node_name(&self.node_names, i));
            self.rejected.add(|m| &mut m.at_emulator, &who, r.why.name(), 1);
            let event = Event { event: "refused_by_radio".into(), node: Some(who), reason: Some(r.why.name().into()), key: Some(r.key.clone()), bytes: Some(r.bytes), ..Default::default() };
            self.event(t, event)?;
        }
        Ok(())
    }

    /// One transmission and each receiver's fate: into the run's radio figures, its link's and
    /// the tick's `tally`; and as the recording writes it.
    fn transmission(&mut self, tx: &Transmission, tally: &mut RadioSecond) -> record::Transmission {
        let name = |i: u32| node_name(&self.node_names, i);
        let (sender, origin, origin_index) = (name(tx.sender), name(tx.relay_of.unwrap_or(tx.sender)), tx.relay_of.unwrap_or(tx.sender));
        if tx.hops == 0 {
            self.radio.messages_sent += 1;
        } else {
            self.radio.relays_sent += 1;
        }
        let beacon = tx.key == "swarm/beacon";
        let mut fates = Vec::with_capacity(tx.receptions.len());
        for r in &tx.receptions {
            let receiver = name(r.receiver);
            let link = self.links.entry((origin_index, r.receiver)).or_default();
            let distance_m = record::binary_rounded(r.distance_m, 10);
            let fate = match r.fate {
                Fate::Delivered(at) => {
                    let latency_s = secs(at) - secs(tx.sent_ns);
                    self.radio.messages_delivered += 1;
                    self.radio.latency_sum_s += latency_s;
                    self.radio.latency_max_s = self.radio.latency_max_s.max(latency_s);
                    tally.delivered += 1;
                    tally.latency_sum_s += latency_s;
                    link.delivered += 1;
                    link.latency_sum_s += latency_s;
                    if beacon {
                        tally.beacon_delivered += 1;
                        if let Some(senders) = self.beacon_senders.get_mut(r.receiver as usize) {
                            senders.insert(origin.clone());
                        }
                    }
                    record::Reception { to: receiver, distance_m, fate: "delivered".into(), reason: None, latency_s: Some(record::binary_rounded(latency_s, 30)) }
                }
                Fate::Duplicate => {
                    self.radio.duplicates += 1;
                    record::Reception { to: receiver, distance_m, fate: "duplicate".into(), reason: None, latency_s: None }
                }
                other => {
                    if other != Fate::ReceiverDown {
                        link.dropped += 1;
                    }
                    self.radio.messages_dropped += 1;
                    *self.radio.dropped_by_reason.entry(other.name().to_owned()).or_default() += 1;
                    match other {
                        Fate::OutOfRange => self.radio.dropped_out_of_range += 1,
                        Fate::Lost => self.radio.dropped_lost += 1,
                        Fate::ReceiverDown => self.radio.dropped_receiver_down += 1,
                        _ => {}
                    }
                    record::Reception { to: receiver, distance_m, fate: "dropped".into(), reason: Some(other.name().into()), latency_s: None }
                }
            };
            if !matches!(r.fate, Fate::ReceiverDown | Fate::Duplicate) {
                tally.considered += 1;
                tally.beacon_considered += beacon as u64;
            }
            fates.push(fate);
        }
        // Beyond the model's reach: out of range, counted as dropped receptions like any other.
        let far = tx.out_of_range as u64;
        self.radio.messages_dropped += far;
        self.radio.dropped_out_of_range += far;
        if far > 0 {
            *self.radio.dropped_by_reason.entry(Fate::OutOfRange.name().to_owned()).or_default() += far;
        }
        tally.considered += far;
        tally.beacon_considered += if beacon { far } else { 0 };
        record::Transmission {
            from: sender,
            key: tx.key.clone(),
            bytes: tx.bytes,
            relay_of: tx.relay_of.map(|_| origin),
            hops: tx.hops,
            start_s: secs(tx.start_ns),
            end_s: secs(tx.end_ns),
            receptions: fates,
            out_of_range: tx.out_of_range,
        }
    }

    /// Each link's delivery ratio and latency since the last sample, on `/radio/links`.
    fn sample_links(&mut self, t: SimNanos) -> anyhow::Result<()> {
        let names = &self.node_names;
        let links: Vec<_> = self
            .links
            .iter()
            .filter(|(_, l)| l.delivered + l.dropped > 0)
            .map(|((from, to), l)| {
                let n = l.delivered + l.dropped;
                record::Link {
                    from: node_name(names, *from),
                    to: node_name(names, *to),
                    delivery_ratio: l.delivered as f64 / n as f64,
                    packets: n,
                    mean_latency_s: if l.delivered > 0 { l.latency_sum_s / l.delivered as f64 } else { f64::NAN },
                }
            })
            .collect();
        self.links.clear();
        if !links.is_empty() && self.detailed() {
            self.write("/radio/links", t, &record::Links { window_s: secs(LINKS_EVERY_NS), links })?;
        }
        Ok(())
    }
}
