//! What the emulator's router hears from each node's session: admitted to the sender's queue
//! when it came in the sender's own namespace, on a key it may use, within size, or refused and
//! counted.

use std::collections::{BTreeMap, VecDeque};

use swarm_core::auth::MAX_MESSAGE_BYTES;
use swarm_core::rejection::Rejection;
use swarm_core::wire::Refused;

#[derive(Default)]
pub(crate) struct Heard {
    /// Per sender index, in arrival order: digest, key and payload of what came in its namespace
    /// on a key it may use.
    pub(crate) queues: BTreeMap<usize, VecDeque<(u64, String, Vec<u8>)>>,
    /// What came where it should not, since the last tick was accounted for.
    pub(crate) refused: Vec<Refused>,
    /// Whether the tick's accounting waits for a message: only then does an arrival wake it (a
    /// notify is a system call even when nobody waits).
    pub(crate) waiting: bool,
}

impl Heard {
    /// Whether everything `declared` (digests, with repeats) has arrived from `sender`.
    pub(crate) fn has_all(&self, sender: usize, declared: &[u64]) -> bool {
        let queue = self.queues.get(&sender);
        let mut wanted: BTreeMap<u64, usize> = BTreeMap::new();
        for d in declared {
            *wanted.entry(*d).or_default() += 1;
        }
        wanted.iter().all(|(d, n)| queue.map_or(0, |q| q.iter().filter(|(h, _, _)| h == d).count()) >= *n)
    }

    /// Takes everything that has come from `sender`, in arrival order: a node that declares
    /// nothing (the field build).
    pub(crate) fn take_all(&mut self, sender: usize) -> Vec<(u64, String, Vec<u8>)> {
        self.queues.remove(&sender).map(Vec::from).unwrap_or_default()
    }

    /// Takes the messages `declared` from `sender`, in the declared order; whatever else came in
    /// its name is refused: its own software never sent it.
    pub(crate) fn take_declared(&mut self, sender: usize, declared: &[u64], alive: bool) -> Vec<(u64, String, Vec<u8>)> {
        let mut queue = self.queues.remove(&sender).unwrap_or_default();
        let mut taken = Vec::with_capacity(declared.len());
        for d in declared {
            if let Some(at) = queue.iter().position(|(h, _, _)| h == d) {
                taken.push(queue.remove(at).expect("found"));
            }
        }
        // A failed node's last words (sent, never declared) are not an intrusion: dropped unsaid.
        if alive {
            for (_, key, payload) in queue {
                self.refused.push(Refused { node: Some(sender as u32), key, bytes: payload.len() as u32, why: Rejection::NotAuthorised });
            }
        }
        taken
    }
}

/// The keys each node may put on, by index: a buoy beacons, a station missions.
pub(crate) fn allowed_keys(buoys: usize, stations: usize) -> Vec<String> {
    std::iter::repeat_n(BEACON_KEY.to_owned(), buoys).chain(std::iter::repeat_n(MISSION_KEY.to_owned(), stations)).collect()
}

pub(crate) const BEACON_KEY: &str = "swarm/beacon";
pub(crate) const MISSION_KEY: &str = "swarm/mission";

/// Where a message heard on `key` goes: the sender's queue, or the refused list.
pub(crate) fn admit(key: &str, payload: &[u8], index: &BTreeMap<String, usize>, allowed: &[String], heard: &mut Heard) {
    let mut parts = key.splitn(3, '/');
    let (_, node, rest) = (parts.next(), parts.next().unwrap_or(""), parts.next().unwrap_or(""));
    let refuse = |heard: &mut Heard, node: Option<usize>, why| {
        heard.refused.push(Refused { node: node.map(|i| i as u32), key: key.to_owned(), bytes: payload.len() as u32, why });
    };
    match index.get(node) {
        None => refuse(heard, None, Rejection::NotAuthorised),
        Some(&i) if payload.len() > MAX_MESSAGE_BYTES => refuse(heard, Some(i), Rejection::TooLarge),
        Some(&i) if allowed[i] != rest => refuse(heard, Some(i), Rejection::NotAuthorised),
        // A beacon names its sender: a node may speak only in its own.
        Some(&i) if rest == BEACON_KEY && swarm_core::auth::claimed_beacon_sender(payload) != Some(i as u32) => refuse(heard, Some(i), Rejection::NotAuthorised),
        Some(&i) => heard.queues.entry(i).or_default().push_back((swarm_core::wire::digest(rest, payload), rest.to_owned(), payload.to_vec())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A sealed beacon from buoy `id`.
    fn beacon(id: u32, seq: u64) -> Vec<u8> {
        use swarm_core::wire::{Beacon, BuoyClass};
        let b = Beacon { id, class: BuoyClass::V1, seq, t_ns: 0, position: swarm_core::LatLon { lat_deg: 1.0, lon_deg: 103.0 }, velocity_mps: [0.0; 2] };
        swarm_core::auth::seal_beacon(&b, &swarm_core::auth::SwarmKey::from_bytes([1; 32]))
    }

    fn heard() -> (Heard, BTreeMap<String, usize>, Vec<String>) {
        let index = BTreeMap::from([("b0".to_owned(), 0), ("b1".to_owned(), 1), ("gs".to_owned(), 2)]);
        (Heard::default(), index, allowed_keys(2, 1))
    }

    #[test]
    fn a_message_injected_in_a_nodes_name_never_takes_the_real_ones_place() {
        let (mut h, index, allowed) = heard();
        let real = beacon(1, 0);
        // The intruder's message arrives first, on b1's own key; then b1's.
        admit("emu/b1/swarm/beacon", &beacon(1, 7), &index, &allowed, &mut h);
        admit("emu/b1/swarm/beacon", &real, &index, &allowed, &mut h);
        let declared = [swarm_core::wire::digest(BEACON_KEY, &real)];
        assert!(h.has_all(1, &declared));
        let taken = h.take_declared(1, &declared, true);
        assert_eq!(taken, vec![(declared[0], BEACON_KEY.to_owned(), real)]);
        assert_eq!(h.refused.len(), 1);
        assert_eq!((h.refused[0].node, h.refused[0].why, h.refused[0].key.as_str()), (Some(1), Rejection::NotAuthorised, BEACON_KEY));
    }

    #[test]
    fn the_emulator_waits_for_what_was_declared_not_for_a_count() {
        let (mut h, index, allowed) = heard();
        let real = b"mission".to_vec();
        let declared = [swarm_core::wire::digest("swarm/mission", &real)];
        admit("emu/gs/swarm/mission", b"something else", &index, &allowed, &mut h);
        assert!(!h.has_all(2, &declared), "one message heard, but not the declared one");
        admit("emu/gs/swarm/mission", &real, &index, &allowed, &mut h);
        assert!(h.has_all(2, &declared));
    }

    #[test]
    fn wrong_keys_strangers_and_oversized_payloads_are_refused_on_arrival() {
        let (mut h, index, allowed) = heard();
        admit("emu/b0/swarm/beacon", &beacon(1, 0), &index, &allowed, &mut h);
        admit("emu/b0/swarm/beacon/1", &beacon(0, 0), &index, &allowed, &mut h);
        admit("emu/b0/swarm/mission", b"a buoy sending a mission", &index, &allowed, &mut h);
        admit("emu/mallory/swarm/beacon", &beacon(0, 0), &index, &allowed, &mut h);
        admit("emu/b0/swarm/beacon", &vec![0; MAX_MESSAGE_BYTES + 1], &index, &allowed, &mut h);
        admit("emu/b0/swarm/beacon", b"not a beacon", &index, &allowed, &mut h);
        let why: Vec<_> = h.refused.iter().map(|r| (r.node, r.why)).collect();
        let not_authorised = (Some(0), Rejection::NotAuthorised);
        assert_eq!(
            why,
            vec![not_authorised, not_authorised, not_authorised, (None, Rejection::NotAuthorised), (Some(0), Rejection::TooLarge), not_authorised],
            "b0 in b1's name, on a key of its own making, sending a mission, a stranger, too large, not a beacon"
        );
        assert!(h.queues.is_empty(), "nothing refused may wait to be relayed");
        // A failed node's last, undeclared words are dropped without an accusation.
        admit("emu/b0/swarm/beacon", &beacon(0, 3), &index, &allowed, &mut h);
        assert!(h.take_declared(0, &[], false).is_empty());
        assert_eq!(h.refused.len(), 6);
    }
}
