//! The radio's rules between the link model and the receivers' sessions, in simulated time and
//! without zenoh: what each transmission's receptions become (a delivery due at a later tick, a
//! duplicate, a relay for the next tick) and what is due at each tick, in a fixed order. The
//! relay ([`crate::relay`]) takes the declared messages from the nodes' sessions and puts what
//! [`Channel::due`] returns on the receivers'; everything that decides a delivery is here.

use std::collections::BTreeMap;
use std::sync::Arc;

use radio_model::{Links, Node, Offer};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use swarm_core::wire::{Fate, Fault, Reception, Transmission};

/// A message due at a receiver at a later tick.
pub(crate) struct Delivery {
    pub(crate) receiver: usize,
    pub(crate) sender: usize,
    pub(crate) order: u64,
    pub(crate) digest: u64,
    pub(crate) key: Arc<str>,
    pub(crate) payload: Arc<Vec<u8>>,
}

/// A transmission to put on the channel this tick: a node's own message, or a relay of one.
#[derive(Clone)]
pub(crate) struct Outgoing {
    pub(crate) sender: usize,
    pub(crate) origin: usize,
    /// The origin's message number, for duplicate suppression and delivery order.
    pub(crate) number: u64,
    pub(crate) hops: u32,
    /// `wire::digest` of key and payload: how the receiver's radio knows a delivery.
    pub(crate) digest: u64,
    pub(crate) key: Arc<str>,
    pub(crate) payload: Arc<Vec<u8>>,
}

/// The tick at which a reception the link model delivers at `at_ns` is handed over, for a
/// transmission in tick `tick`: the first tick boundary at or after it (to the nanosecond: the
/// tolerance of a billionth of a tick only absorbs the division's rounding), and never before the
/// next tick (the protocol's lookahead).
pub(crate) fn due_tick(at_ns: u64, tick_s: f64, tick: u64) -> u64 {
    let at_s = swarm_core::wire::secs(at_ns);
    ((at_s / tick_s - 1e-9).ceil() as u64).max(tick + 1)
}

/// The channel's state between ticks.
pub(crate) struct Channel {
    pub(crate) links: Links,
    rng: ChaCha8Rng,
    tick_s: f64,
    /// Deliveries by the tick they are due at.
    pending: BTreeMap<u64, Vec<Delivery>>,
    /// Relays to send at the next tick.
    relays: Vec<Outgoing>,
    /// Which messages each node has (for duplicate suppression): (origin, origin's message
    /// number) -> the tick it was first heard.
    seen: Vec<BTreeMap<(usize, u64), u64>>,
}

impl Channel {
    pub(crate) fn new(links: Links, seed: u64, tick_s: f64, nodes: usize) -> Self {
        Self { links, rng: ChaCha8Rng::seed_from_u64(seed ^ 0x7261_6469_6f00), tick_s, pending: BTreeMap::new(), relays: Vec::new(), seen: vec![BTreeMap::new(); nodes] }
    }

    /// The relays heard last tick, to go out this tick after the nodes' own messages.
    pub(crate) fn take_relays(&mut self) -> Vec<Outgoing> {
        std::mem::take(&mut self.relays)
    }

    /// The tick's transmissions on the channel: the operator's jams and partitions from this tick
    /// on, the link model's fate for each receiver, mesh relays for the next tick, and the
    /// deliveries due, never before the next tick.
    pub(crate) fn transmit(&mut self, tick: u64, sent_ns: u64, faults: &[Fault], outgoing: &[Outgoing], nodes: &[Node]) -> Vec<Transmission> {
        let relay_hops = self.links.config.relay_hops;
        let t0_s = tick as f64 * self.tick_s;
        // The operator's jams and partitions, from this tick on (`orchestrator ctl`).
        for fault in faults {
            match fault {
                Fault::Jam { seconds, center_m, radius_m } => {
                    self.links.config.events.push(radio_model::Event::Jam { from_s: t0_s, until_s: t0_s + seconds, center_m: *center_m, radius_m: *radius_m });
                }
                Fault::Partition { groups, seconds } => {
                    self.links.config.events.push(radio_model::Event::Partition { from_s: t0_s, until_s: t0_s + seconds, groups: groups.clone() });
                }
                Fault::Kill { .. } | Fault::Restart { .. } | Fault::GpsOutage { .. } => {}
            }
        }
        let offers: Vec<Offer> = outgoing.iter().map(|o| Offer { sender: o.sender, bytes: o.payload.len() }).collect();
        let sent = self.links.tick(t0_s, &offers, nodes, &mut self.rng);
        let mut transmissions = Vec::with_capacity(outgoing.len());
        for (o, s) in outgoing.iter().zip(sent) {
            let receptions =
                s.receptions.into_iter().map(|(receiver, distance_m, outcome)| Reception { receiver: receiver as u32, distance_m, fate: self.receive(tick, o, receiver, outcome) }).collect();
            transmissions.push(Transmission {
                sender: o.sender as u32,
                key: o.key.to_string(),
                bytes: o.payload.len() as u32,
                sent_ns,
                start_ns: swarm_core::wire::nanos(s.start_s),
                end_ns: swarm_core::wire::nanos(s.end_s),
                relay_of: (o.hops > 0).then_some(o.origin as u32),
                hops: o.hops,
                receptions,
                out_of_range: s.out_of_range,
            });
        }
        if relay_hops > 0 {
            // A duplicate can only arrive within the hop limit's ticks of the original.
            let horizon = tick.saturating_sub(relay_hops as u64 + 2);
            for s in &mut self.seen {
                s.retain(|_, at| *at >= horizon);
            }
        }
        transmissions
    }

    /// What one reception of `o` at `receiver` becomes: a delivery the link model gave is a
    /// duplicate if the receiver sent or already has the message; otherwise it is due at a later
    /// tick and, with relaying on, remembered and repeated by the receiver within the hop limit.
    fn receive(&mut self, tick: u64, o: &Outgoing, receiver: usize, outcome: Fate) -> Fate {
        let Fate::Delivered(at_ns) = outcome else {
            return outcome;
        };
        let relay_hops = self.links.config.relay_hops;
        let id = (o.origin, o.number);
        if receiver == o.origin || self.seen[receiver].contains_key(&id) {
            return Fate::Duplicate;
        }
        if relay_hops > 0 {
            self.seen[receiver].insert(id, tick);
            if o.hops < relay_hops {
                self.relays.push(Outgoing { sender: receiver, hops: o.hops + 1, ..o.clone() });
            }
        }
        self.pending.entry(due_tick(at_ns, self.tick_s, tick)).or_default().push(Delivery {
            receiver,
            sender: o.origin,
            order: o.number,
            digest: o.digest,
            key: o.key.clone(),
            payload: o.payload.clone(),
        });
        outcome
    }

    /// What is due at the tick after `tick`, to the receivers alive now, in (receiver, sender,
    /// send order).
    pub(crate) fn due(&mut self, tick: u64, nodes: &[Node]) -> Vec<Delivery> {
        let mut due = self.pending.remove(&(tick + 1)).unwrap_or_default();
        due.retain(|d| nodes[d.receiver].alive);
        due.sort_by_key(|d| (d.receiver, d.sender, d.order));
        due
    }

    /// Messages remembered for duplicate suppression, all nodes together.
    #[cfg(test)]
    fn remembered(&self) -> usize {
        self.seen.iter().map(BTreeMap::len).sum()
    }
}

#[cfg(test)]
mod tests;
