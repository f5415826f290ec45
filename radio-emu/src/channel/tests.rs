//! The radio's rules, worked by hand: a simple link model with a range of 100 m, no loss and no
//! latency unless said, ticks of 0.1 s.

use super::*;
use radio_model::{LinkConfig, ModelKind};
use swarm_core::Vec2;
use swarm_core::wire::nanos;

const TICK_S: f64 = 0.1;

fn channel(relay_hops: u32, latency_s: f64, names: &[&str]) -> Channel {
    let config = LinkConfig { model: ModelKind::Simple, range_m: Some(100.0), station_range_m: None, loss: 0.0, latency_s, physical: Default::default(), relay_hops, events: Vec::new() };
    let names: Vec<String> = names.iter().map(|n| n.to_string()).collect();
    let n = names.len();
    Channel::new(Links::new(config, names, TICK_S), 7, TICK_S, n)
}

fn nodes(xs: &[f64]) -> Vec<Node> {
    xs.iter().map(|x| Node { position: Vec2::new(*x, 0.0), antenna_m: 1.0, alive: true }).collect()
}

fn message(sender: usize, number: u64) -> Outgoing {
    Outgoing { sender, origin: sender, number, hops: 0, digest: 1000 * sender as u64 + number, key: Arc::from("swarm/beacon"), payload: Arc::new(vec![0; 20]) }
}

/// Each reception's (receiver, fate), in the link model's order.
fn fates(t: &Transmission) -> Vec<(u32, Fate)> {
    t.receptions.iter().map(|r| (r.receiver, r.fate)).collect()
}

/// (receiver, sender, order) of what is due.
fn due(c: &mut Channel, tick: u64, nodes: &[Node]) -> Vec<(usize, usize, u64)> {
    c.due(tick, nodes).iter().map(|d| (d.receiver, d.sender, d.order)).collect()
}

#[test]
fn a_delivery_is_due_at_the_first_boundary_after_it_and_never_before_the_next_tick() {
    // 0.35 s is in tick 3's interval: handed over at tick 4.
    assert_eq!(due_tick(nanos(0.35), TICK_S, 2), 4);
    // Exactly on a boundary (0.3 / 0.1 is 2.9999999999999996 in floating point): that tick.
    assert_eq!(due_tick(nanos(0.3), TICK_S, 2), 3);
    // A nanosecond past it (the clock's resolution) is the next.
    assert_eq!(due_tick(nanos(0.3) + 1, TICK_S, 2), 4);
    assert_eq!(due_tick(nanos(0.3) - 1, TICK_S, 2), 3);
    // The lookahead: a delivery the model puts within the same tick waits for the next.
    assert_eq!(due_tick(nanos(0.2), TICK_S, 2), 3);
    assert_eq!(due_tick(nanos(0.25), TICK_S, 2), 3);
    assert_eq!(due_tick(0, TICK_S, 9), 10);
}

#[test]
fn latency_is_time_at_every_tick_length() {
    // 0.25 s of latency for a send in tick 5, at other tick lengths (worked by hand): at 0.05 s
    // sent at 0.25 s, delivered 0.50 s, the boundary that starts tick 10: handed over by the end
    // of tick 9; at 0.2 s sent at 1.0 s, delivered 1.25 s, inside tick 6: by the end of tick 6;
    // at 0.25 s sent 1.25 s, delivered 1.5 s, the start of tick 6: by the end of tick 5.
    for (tick_s, due_at) in [(0.05, 9), (0.2, 6), (0.25, 5)] {
        let config = LinkConfig { model: ModelKind::Simple, range_m: Some(100.0), station_range_m: None, loss: 0.0, latency_s: 0.25, physical: Default::default(), relay_hops: 0, events: Vec::new() };
        let names = vec!["b0".to_owned(), "b1".to_owned()];
        let mut c = Channel::new(Links::new(config, names, tick_s), 7, tick_s, 2);
        let at = nodes(&[0.0, 50.0]);
        let sent = c.transmit(5, 0, &[], &[message(0, 0)], &at);
        assert_eq!(fates(&sent[0]), vec![(1, Fate::Delivered(nanos(5.0 * tick_s + 0.25)))], "tick {tick_s} s");
        for tick in 5..due_at {
            assert!(due(&mut c, tick, &at).is_empty(), "tick {tick_s} s: handed over at tick {tick}, before {due_at}");
        }
        assert_eq!(due(&mut c, due_at, &at), vec![(1, 0, 0)], "tick {tick_s} s");
    }
}

#[test]
fn a_broadcast_reaches_who_is_in_range_at_the_next_tick_once() {
    let mut c = channel(0, 0.0, &["b0", "b1", "b2"]);
    let at = nodes(&[0.0, 80.0, 160.0]);
    let sent = c.transmit(5, 123, &[], &[message(0, 0)], &at);
    assert_eq!(sent.len(), 1);
    let t = &sent[0];
    assert_eq!(fates(t), vec![(1, Fate::Delivered(nanos(0.5)))]);
    assert_eq!(t.receptions[0].distance_m, 80.0);
    assert_eq!((t.sender, t.bytes, t.sent_ns, t.hops, t.relay_of, t.out_of_range), (0, 20, 123, 0, None, 1));
    assert_eq!((t.start_ns, t.end_ns), (nanos(0.5), nanos(0.5)));
    assert!(due(&mut c, 4, &at).is_empty());
    assert_eq!(due(&mut c, 5, &at), vec![(1, 0, 0)]);
    assert!(due(&mut c, 5, &at).is_empty(), "handed over once");
    assert!(c.take_relays().is_empty(), "relaying is off");
    assert_eq!(c.remembered(), 0);
}

#[test]
fn latency_delays_the_handover_to_its_boundary() {
    let mut c = channel(0, 0.25, &["b0", "b1"]);
    let at = nodes(&[0.0, 50.0]);
    // Sent at 0.5 s, delivered at 0.75 s, in tick 7's interval: handed over at tick 8, that is
    // by the end of tick 7.
    let sent = c.transmit(5, 0, &[], &[message(0, 0)], &at);
    assert_eq!(fates(&sent[0]), vec![(1, Fate::Delivered(nanos(0.75)))]);
    assert!(due(&mut c, 5, &at).is_empty());
    assert!(due(&mut c, 6, &at).is_empty());
    assert_eq!(due(&mut c, 7, &at), vec![(1, 0, 0)]);
}

#[test]
fn what_is_due_comes_in_receiver_sender_order_and_only_to_the_living() {
    let mut c = channel(0, 0.0, &["b0", "b1", "b2"]);
    let mut at = nodes(&[0.0, 50.0, 90.0]);
    c.transmit(0, 0, &[], &[message(2, 0), message(2, 1), message(0, 0)], &at);
    assert_eq!(due(&mut c, 0, &at.clone()), vec![(0, 2, 0), (0, 2, 1), (1, 0, 0), (1, 2, 0), (1, 2, 1), (2, 0, 0)]);
    c.transmit(1, 0, &[], &[message(2, 2), message(0, 1)], &at);
    at[1].alive = false;
    assert_eq!(due(&mut c, 1, &at), vec![(0, 2, 2), (2, 0, 1)], "b1 died before the handover");
}

#[test]
fn a_relay_repeats_a_message_once_and_its_origin_and_second_copies_are_duplicates() {
    let mut c = channel(1, 0.0, &["b0", "b1", "b2"]);
    let at = nodes(&[0.0, 80.0, 160.0]);
    let sent = c.transmit(0, 0, &[], &[message(0, 0)], &at);
    assert_eq!(fates(&sent[0]), vec![(1, Fate::Delivered(0))]);
    let relays = c.take_relays();
    assert_eq!(relays.len(), 1);
    assert_eq!((relays[0].sender, relays[0].origin, relays[0].number, relays[0].hops), (1, 0, 0, 1));
    // Tick 1: b1 repeats it; b0 sent it, b2 hears it for the first time, from its origin b0.
    let sent = c.transmit(1, 0, &[], &relays, &at);
    assert_eq!(fates(&sent[0]), vec![(0, Fate::Duplicate), (2, Fate::Delivered(nanos(0.1)))]);
    assert_eq!((sent[0].sender, sent[0].relay_of, sent[0].hops), (1, Some(0), 1));
    assert!(c.take_relays().is_empty(), "one hop only");
    assert_eq!(due(&mut c, 0, &at), vec![(1, 0, 0)]);
    assert_eq!(due(&mut c, 1, &at), vec![(2, 0, 0)]);

    // All three in range, two hops: both hearers repeat, and every copy of a repeat is a duplicate.
    let mut c = channel(2, 0.0, &["b0", "b1", "b2"]);
    let at = nodes(&[0.0, 50.0, 90.0]);
    c.transmit(0, 0, &[], &[message(0, 0)], &at);
    let relays = c.take_relays();
    assert_eq!(relays.iter().map(|r| (r.sender, r.hops)).collect::<Vec<_>>(), vec![(1, 1), (2, 1)]);
    let sent = c.transmit(1, 0, &[], &relays, &at);
    for t in &sent {
        assert!(fates(t).iter().all(|(_, f)| *f == Fate::Duplicate), "{:?}", fates(t));
    }
    assert!(c.take_relays().is_empty());
    assert_eq!(due(&mut c, 0, &at), vec![(1, 0, 0), (2, 0, 0)]);
    assert!(due(&mut c, 1, &at).is_empty());
}

#[test]
fn what_each_node_has_heard_is_forgotten_past_the_hop_limit() {
    // b0 sends a new message every tick; b1 hears each at its tick, b2 from b1's repeat a tick
    // later. At the end of tick T each keeps what it heard in ticks T-3..=T (hop limit + 2): four
    // messages each.
    let mut c = channel(1, 0.0, &["b0", "b1", "b2"]);
    let at = nodes(&[0.0, 80.0, 160.0]);
    for tick in 0..100 {
        let mut outgoing = vec![message(0, tick)];
        outgoing.append(&mut c.take_relays());
        c.transmit(tick, 0, &[], &outgoing, &at);
        due(&mut c, tick, &at);
        if tick >= 4 {
            assert_eq!(c.remembered(), 8, "tick {tick}");
        }
    }
}

#[test]
fn the_operators_jam_and_partition_hold_from_their_tick_for_their_seconds() {
    let mut c = channel(0, 0.0, &["b0", "b1"]);
    let at = nodes(&[0.0, 50.0]);
    let delivered = |c: &mut Channel, tick: u64, faults: &[Fault]| fates(&c.transmit(tick, 0, faults, &[message(0, tick)], &at)[0]);
    assert_eq!(delivered(&mut c, 9, &[]), vec![(1, Fate::Delivered(nanos(0.9)))]);
    // A jam over b1 given at tick 10 for 0.5 s: [1.0 s, 1.5 s).
    let jam = Fault::Jam { seconds: 0.5, center_m: [50.0, 0.0], radius_m: 10.0 };
    assert_eq!(delivered(&mut c, 10, &[jam]), vec![(1, Fate::Jammed)]);
    assert_eq!(delivered(&mut c, 14, &[]), vec![(1, Fate::Jammed)]);
    assert_eq!(delivered(&mut c, 15, &[]), vec![(1, Fate::Delivered(nanos(1.5)))]);
    // A partition given at tick 20 for 0.2 s: [2.0 s, 2.2 s).
    let split = Fault::Partition { groups: vec![vec!["b0".into()], vec!["b1".into()]], seconds: 0.2 };
    assert_eq!(delivered(&mut c, 20, &[split]), vec![(1, Fate::Partition)]);
    assert_eq!(delivered(&mut c, 21, &[]), vec![(1, Fate::Partition)]);
    assert_eq!(delivered(&mut c, 22, &[]), vec![(1, Fate::Delivered(nanos(2.2)))]);
    // The other faults are the world's: the radio carries on.
    let world = [Fault::Kill { id: 1 }, Fault::GpsOutage { id: 1, seconds: 5.0 }, Fault::Restart { id: 1, rejoin_tick: 40 }];
    assert_eq!(delivered(&mut c, 30, &world), vec![(1, Fate::Delivered(nanos(3.0)))]);
}
