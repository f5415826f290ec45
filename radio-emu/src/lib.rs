//! The radio emulator: the only path between the radio nodes' zenoh sessions.
//!
//! Every node's session is a client of this process's zenoh router, inside its own namespace
//! `emu/<node>`. The emulator hears everything a node puts as `emu/<node>/swarm/...`, decides each
//! other node's fate with the link model (`radio-model`) at the true positions of the tick, and republishes a
//! delivered message as `emu/<receiver>/swarm/...` when it is due. No node hears another any
//! other way: scouting and gossip are off.
//!
//! In lockstep it accounts for every message of a tick before the world may advance: the world's
//! frame says how many messages each node has sent, and the emulator waits for exactly those.

use std::collections::{BTreeMap, VecDeque};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use swarm_core::Vec2;
use swarm_core::auth::{MAX_MESSAGE_BYTES, Rejection};
use swarm_core::wire::{Control, Fate, Fault, READY_TICK, RadioFrame, Reception, Refused, Transmission, WorldFrame};
use swarm_link::{Ipc, IpcSettings, LinkError, names, radio_event};
use tracing::{info, warn};
use zenoh::Wait;
use zenoh::qos::CongestionControl;
use zenoh::sample::Locality;

use radio_model::{LinkConfig, Links, Node, Offer};

/// A radio node with no hardware: the ground station, on shore.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Station {
    pub name: String,
    pub position_m: [f64; 2],
}

/// The emulator's configuration, written by the orchestrator.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RadioConfig {
    pub ipc: IpcSettings,
    pub seed: u64,
    pub tick_s: f64,
    /// zenoh endpoint the router listens on (`unixsock-stream/...`).
    pub endpoint: String,
    /// A TCP endpoint it listens on too, for the agents of remote hosts (`tcp/ADDR:PORT`).
    #[serde(default)]
    pub tcp_endpoint: Option<String>,
    /// The radio nodes' zenoh log-ins, `name:password` a line (in the run's private directory).
    pub credentials_file: String,
    pub link: LinkConfig,
    /// Buoy nodes in index order (as in the world's frames).
    pub buoys: Vec<String>,
    /// Then the stations.
    pub stations: Vec<Station>,
    /// Wall-clock time to wait for messages a node is said to have sent before giving up on them.
    pub wait_s: f64,
    /// Wall-clock time the nodes have to subscribe.
    pub startup_s: f64,
    /// The field build: the buoys' hardware knows nothing of their radios, so they declare
    /// nothing, and a tick takes whatever has come from a buoy by the time it is accounted for.
    #[serde(default)]
    pub free_running_buoys: bool,
}

#[derive(Default)]
struct Heard {
    /// Per sender index, in arrival order: digest, key and payload of what came in its namespace
    /// on a key it may use.
    queues: BTreeMap<usize, VecDeque<(u64, String, Vec<u8>)>>,
    /// What came where it should not, since the last tick was accounted for.
    refused: Vec<Refused>,
    /// Whether the tick's accounting waits for a message: only then does an arrival wake it (a
    /// notify is a system call even when nobody waits).
    waiting: bool,
}

impl Heard {
    /// Whether everything `declared` (digests, with repeats) has arrived from `sender`.
    fn has_all(&self, sender: usize, declared: &[u64]) -> bool {
        let queue = self.queues.get(&sender);
        let mut wanted: BTreeMap<u64, usize> = BTreeMap::new();
        for d in declared {
            *wanted.entry(*d).or_default() += 1;
        }
        wanted.iter().all(|(d, n)| queue.map_or(0, |q| q.iter().filter(|(h, _, _)| h == d).count()) >= *n)
    }

    /// Takes everything that has come from `sender`, in arrival order: a node that declares
    /// nothing (the field build).
    fn take_all(&mut self, sender: usize) -> Vec<(u64, String, Vec<u8>)> {
        self.queues.remove(&sender).map(Vec::from).unwrap_or_default()
    }

    /// Takes the messages `declared` from `sender`, in the declared order; whatever else came in
    /// its name is refused: its own software never sent it.
    fn take_declared(&mut self, sender: usize, declared: &[u64], alive: bool) -> Vec<(u64, String, Vec<u8>)> {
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
fn allowed_keys(buoys: usize, stations: usize) -> Vec<String> {
    std::iter::repeat_n(BEACON_KEY.to_owned(), buoys).chain(std::iter::repeat_n(MISSION_KEY.to_owned(), stations)).collect()
}

const BEACON_KEY: &str = "swarm/beacon";
const MISSION_KEY: &str = "swarm/mission";

/// Where a message heard on `key` goes: the sender's queue, or the refused list.
fn admit(key: &str, payload: &[u8], index: &BTreeMap<String, usize>, allowed: &[String], heard: &mut Heard) {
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
        Some(&i) if rest == BEACON_KEY && swarm_core::auth::claimed_beacon_sender(payload) != Some(i as u32) => {
            refuse(heard, Some(i), Rejection::NotAuthorised)
        }
        Some(&i) => heard.queues.entry(i).or_default().push_back((swarm_core::wire::digest(rest, payload), rest.to_owned(), payload.to_vec())),
    }
}

struct Delivery {
    receiver: usize,
    sender: usize,
    order: u64,
    digest: u64,
    key: Arc<str>,
    payload: Arc<Vec<u8>>,
}

/// A transmission to put on the channel this tick: a node's own message, or a relay of one.
#[derive(Clone)]
struct Outgoing {
    sender: usize,
    origin: usize,
    /// The origin's message number, for duplicate suppression and delivery order.
    number: u64,
    hops: u32,
    /// `wire::digest` of key and payload: how the receiver's radio knows a delivery.
    digest: u64,
    key: Arc<str>,
    payload: Arc<Vec<u8>>,
}

pub fn run(config: RadioConfig) -> anyhow::Result<()> {
    let names_by_index: Vec<String> =
        config.buoys.iter().cloned().chain(config.stations.iter().map(|s| s.name.clone())).collect();
    let index_of: BTreeMap<String, usize> = names_by_index.iter().enumerate().map(|(i, n)| (n.clone(), i)).collect();

    let allowed = allowed_keys(config.buoys.len(), config.stations.len());
    let acl: Vec<(String, String)> = names_by_index.iter().cloned().zip(allowed.iter().cloned()).collect();
    let endpoints: Vec<String> = std::iter::once(config.endpoint.clone()).chain(config.tcp_endpoint.clone()).collect();
    let zconfig = zenoh::Config::from_json5(&swarm_link::zenoh_config::router(&endpoints, &config.credentials_file, &acl))
        .map_err(|e| anyhow::anyhow!("zenoh router configuration: {e}"))?;
    // zenoh's threads start here: the tick protocol's signals must find this thread instead.
    let session = swarm_link::process::with_signals_for_this_thread(|| zenoh::open(zconfig).wait())
        .map_err(|e| anyhow::anyhow!("zenoh router on {}: {e}", endpoints.join(" and ")))?;
    let heard: Arc<(Mutex<Heard>, Condvar)> = Arc::default();
    let sink = heard.clone();
    let index = index_of.clone();
    let _subscriber = session
        .declare_subscriber("emu/*/swarm/**")
        .allowed_origin(Locality::Remote)
        .callback(move |sample| {
            let (lock, cond) = &*sink;
            let mut heard = lock.lock().expect("heard lock");
            admit(sample.key_expr().as_str(), &sample.payload().to_bytes(), &index, &allowed, &mut heard);
            let wake = heard.waiting;
            // Woken under the lock, the waiter would block again at once on it.
            drop(heard);
            if wake {
                cond.notify_all();
            }
        })
        .wait()
        .map_err(|e| anyhow::anyhow!("zenoh subscriber: {e}"))?;

    let ipc = Ipc::new(&config.ipc, "radio-emu")?;
    let frames = ipc.subscriber(names::WORLD_FRAMES)?;
    let wake = ipc.listener(names::RADIO_WAKE)?;
    let out = ipc.publisher(names::RADIO_FRAMES)?;
    // Only to stop waiting at start-up for a node that has died (the world frames say so later).
    let control = ipc.subscriber(names::CONTROL)?;
    let world = ipc.notifier(names::WORLD_WAKE)?;
    let mut links = Links::new(config.link.clone(), names_by_index.clone(), config.tick_s);
    let relay_hops = config.link.relay_hops;
    let antennas: Vec<f64> = (0..names_by_index.len())
        .map(|i| if i < config.buoys.len() { config.link.physical.buoy_antenna_m } else { config.link.physical.station_antenna_m })
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed ^ 0x7261_6469_6f00);
    let mut consumed: Vec<u64> = vec![0; names_by_index.len()];
    let mut pending: BTreeMap<u64, Vec<Delivery>> = BTreeMap::new();
    // Relays to send at the next tick, and which messages each node has (for duplicate
    // suppression): (origin, origin's message number) -> the tick it was first heard.
    let mut relays: Vec<Outgoing> = Vec::new();
    let mut seen: Vec<BTreeMap<(usize, u64), u64>> = vec![BTreeMap::new(); names_by_index.len()];
    let stations: Vec<Vec2> = config.stations.iter().map(|s| Vec2::from(s.position_m)).collect();
    let wait = Duration::from_secs_f64(config.wait_s);
    // Publishers by receiver and by (interned) key: every receiver's, for every key a node may
    // send on, declared before the first tick, so that their cost is start-up's, not that of the
    // tick that first delivers the mission to a thousand buoys.
    let mut key_names: Vec<Arc<str>> = [BEACON_KEY, MISSION_KEY].map(Arc::from).to_vec();
    let mut keys: std::collections::HashMap<Arc<str>, usize> = key_names.iter().cloned().zip(0..).collect();
    info!(endpoint = config.endpoint, model = ?config.link.model, "radio emulator up, waiting for the nodes");
    let mut publishers = wait_for_subscribers(&session, &names_by_index, &key_names, &control, Duration::from_secs_f64(config.startup_s))?;
    info!("every node's subscription seen, its publishers declared");
    let say_ready = || -> Result<(), LinkError> {
        out.send(&RadioFrame { tick: READY_TICK, work_wall_ns: 0, cpu_ns: 0, delivered: Vec::new(), transmissions: Vec::new(), rejected: Vec::new() })?;
        world.notify_id(radio_event(config.ipc.max_nodes))
    };
    say_ready()?;
    let mut started = false;
    // Whether each node was alive in the previous frame: one that comes back (a restart) gets no
    // delivery until its new session's subscription has reached the router.
    let mut was_alive: Vec<bool> = vec![true; names_by_index.len()];

    loop {
        let frame = loop {
            if let Some(f) = frames.try_recv::<WorldFrame>()? {
                started = true;
                break f;
            }
            // Until the first tick, keep saying ready: the world may not have been listening.
            let timeout = if started { Duration::from_secs(3600) } else { Duration::from_millis(100) };
            match wake.wait(&ipc, timeout) {
                Ok(ids) if ids.is_empty() && !started => say_ready()?,
                Ok(_) => {}
                Err(LinkError::Terminated) => {
                    info!("shutting down");
                    return Ok(());
                }
                Err(e) => return Err(e.into()),
            }
        };
        let tick = frame.tick;
        let span = tracing::debug_span!("tick", tick);
        let _guard = span.enter();
        for (i, status) in frame.nodes.iter().enumerate() {
            if status.alive && !was_alive[i] {
                let first = publishers[i].values().next();
                let deadline = Instant::now() + wait;
                while let Some(p) = first
                    && !p.matching_status().wait().map_err(|e| anyhow::anyhow!("zenoh matching status: {e}"))?.matching()
                    && Instant::now() < deadline
                {
                    std::thread::sleep(Duration::from_millis(5));
                }
                info!(node = status.name, "back on the radio");
            }
            was_alive[i] = status.alive;
        }
        let nodes: Vec<Node> = frame
            .buoys
            .iter()
            .map(|b| Vec2::from(b.truth.position_m))
            .chain(stations.iter().copied())
            .zip(&frame.nodes)
            .zip(&antennas)
            .map(|((position, status), antenna_m)| Node { position, antenna_m: *antenna_m, alive: status.alive })
            .collect();

        // Everything each node sent during this tick, in (sender, send order), then the relays.
        // Exactly the messages each node declared on its hardware link, in its order.
        let mut outgoing: Vec<Outgoing> = Vec::new();
        let refused = {
            let (lock, cond) = &*heard;
            let mut guard = lock.lock().expect("heard lock");
            let start = Instant::now();
            for (i, status) in frame.nodes.iter().enumerate() {
                if config.free_running_buoys && i < frame.buoys.len() {
                    for (digest, key, payload) in guard.take_all(i) {
                        if status.alive {
                            outgoing.push(Outgoing { sender: i, origin: i, number: consumed[i], hops: 0, digest, key: Arc::from(key), payload: Arc::new(payload) });
                            consumed[i] += 1;
                        }
                    }
                    continue;
                }
                let declared = &status.radio_sent;
                while status.alive && !guard.has_all(i, declared) {
                    let left = wait.saturating_sub(start.elapsed());
                    if left.is_zero() {
                        warn!(node = status.name, declared = declared.len(), "gave up waiting for messages the node sent");
                        break;
                    }
                    guard.waiting = true;
                    guard = cond.wait_timeout(guard, left).expect("heard lock").0;
                    guard.waiting = false;
                }
                for (digest, key, payload) in guard.take_declared(i, declared, status.alive) {
                    outgoing.push(Outgoing { sender: i, origin: i, number: consumed[i], hops: 0, digest, key: Arc::from(key), payload: Arc::new(payload) });
                    consumed[i] += 1;
                }
            }
            std::mem::take(&mut guard.refused)
        };
        for r in &refused {
            tracing::debug!(node = ?r.node, key = r.key, bytes = r.bytes, reason = r.why.name(), "refused a message");
        }
        let work_start = Instant::now();
        outgoing.append(&mut relays);
        let offers: Vec<Offer> = outgoing.iter().map(|o| Offer { sender: o.sender, bytes: o.payload.len() }).collect();
        let t0_s = tick as f64 * config.tick_s;
        // The operator's jams and partitions, from this tick on (`orchestrator ctl`).
        for fault in &frame.faults {
            match fault {
                Fault::Jam { seconds, center_m, radius_m } => {
                    links.config.events.push(radio_model::Event::Jam { from_s: t0_s, until_s: t0_s + seconds, center_m: *center_m, radius_m: *radius_m });
                }
                Fault::Partition { groups, seconds } => {
                    links.config.events.push(radio_model::Event::Partition { from_s: t0_s, until_s: t0_s + seconds, groups: groups.clone() });
                }
                Fault::Kill { .. } | Fault::Restart { .. } | Fault::GpsOutage { .. } => {}
            }
        }
        let sent = links.tick(t0_s, &offers, &nodes, &mut rng);

        let mut transmissions = Vec::with_capacity(outgoing.len());
        for (o, s) in outgoing.iter().zip(sent) {
            let mut receptions = Vec::with_capacity(s.receptions.len());
            for (receiver, distance_m, outcome) in s.receptions {
                let fate = match outcome {
                    Fate::Delivered(at_ns) => {
                        let id = (o.origin, o.number);
                        if receiver == o.origin || seen[receiver].contains_key(&id) {
                            Fate::Duplicate
                        } else {
                            if relay_hops > 0 {
                                seen[receiver].insert(id, tick);
                                if o.hops < relay_hops {
                                    relays.push(Outgoing { sender: receiver, hops: o.hops + 1, ..o.clone() });
                                }
                            }
                            // Never before the next tick: the protocol's lookahead.
                            let at_s = swarm_core::wire::secs(at_ns);
                            let due = ((at_s / config.tick_s - 1e-9).ceil() as u64).max(tick + 1);
                            pending.entry(due).or_default().push(Delivery {
                                receiver,
                                sender: o.origin,
                                order: o.number,
                                digest: o.digest,
                                key: o.key.clone(),
                                payload: o.payload.clone(),
                            });
                            outcome
                        }
                    }
                    other => other,
                };
                receptions.push(Reception { receiver: receiver as u32, distance_m, fate });
            }
            transmissions.push(Transmission {
                sender: o.sender as u32,
                key: o.key.to_string(),
                bytes: o.payload.len() as u32,
                sent_ns: frame.t_ns,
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
            for s in &mut seen {
                s.retain(|_, at| *at >= horizon);
            }
        }

        // Deliver what is due at the next tick, in (receiver, sender, send order).
        let mut due = pending.remove(&(tick + 1)).unwrap_or_default();
        let mut delivered: Vec<Vec<u64>> = vec![Vec::new(); names_by_index.len()];
        due.sort_by_key(|d| (d.receiver, d.sender, d.order));
        for d in due {
            if !nodes[d.receiver].alive {
                continue;
            }
            // A declared publisher per (receiver, key) keeps zenoh's route for it: a put on an
            // undeclared key is routed from scratch each time.
            let key_id = match keys.get(&d.key) {
                Some(id) => *id,
                None => {
                    keys.insert(d.key.clone(), key_names.len());
                    key_names.push(d.key.clone());
                    key_names.len() - 1
                }
            };
            let publisher = match publishers[d.receiver].entry(key_id) {
                std::collections::hash_map::Entry::Occupied(e) => e.into_mut(),
                std::collections::hash_map::Entry::Vacant(e) => e.insert(declare(&session, &names_by_index[d.receiver], &key_names[key_id])?),
            };
            publisher
                .put(d.payload.as_slice())
                .wait()
                .map_err(|e| anyhow::anyhow!("zenoh put {}: {e}", publisher.key_expr()))?;
            delivered[d.receiver].push(d.digest);
        }
        out.send(&RadioFrame {
            tick,
            work_wall_ns: work_start.elapsed().as_nanos() as u64,
            cpu_ns: swarm_link::process::cpu_ns(),
            delivered,
            transmissions,
            rejected: refused,
        })?;
        world.notify_id(radio_event(config.ipc.max_nodes))?;
    }
}

type Publishers = Vec<std::collections::HashMap<usize, zenoh::pubsub::Publisher<'static>>>;

/// The emulator's publisher to `receiver` on `key`: not express, so that zenoh batches a tick's
/// deliveries to one receiver into few transport frames and the receiver wakes once for them.
fn declare(session: &zenoh::Session, receiver: &str, key: &str) -> anyhow::Result<zenoh::pubsub::Publisher<'static>> {
    let key = format!("emu/{receiver}/{key}");
    session
        .declare_publisher(key.clone())
        .congestion_control(CongestionControl::Block)
        .allowed_destination(Locality::Remote)
        .wait()
        .map_err(|err| anyhow::anyhow!("zenoh publisher {key}: {err}"))
}

/// Declares every node's publishers, one per key of `keys` (their ids are the indices), and waits
/// until each node's subscription is seen on the first, up to `timeout` in all, so that no
/// delivery can precede its subscription (zenoh routes a put only to subscriptions it already
/// knows); a node that has died or never subscribes is given up on (the world fails it).
fn wait_for_subscribers(session: &zenoh::Session, nodes: &[String], keys: &[Arc<str>], control: &swarm_link::Rx, timeout: Duration) -> anyhow::Result<Publishers> {
    let deadline = Instant::now() + timeout;
    let mut dead = std::collections::BTreeSet::new();
    let mut publishers = Vec::with_capacity(nodes.len());
    for (index, node) in nodes.iter().enumerate() {
        let declared: std::collections::HashMap<usize, zenoh::pubsub::Publisher<'static>> =
            keys.iter().enumerate().map(|(id, key)| Ok((id, declare(session, node, key)?))).collect::<anyhow::Result<_>>()?;
        tracing::debug!(node, "waiting for its subscription");
        loop {
            while let Some(Control::NodeDied { id, .. }) = control.try_recv::<Control>()? {
                dead.insert(id as usize);
            }
            if dead.contains(&index) {
                warn!(node, "died before it subscribed");
                break;
            }
            let matching = declared[&0].matching_status().wait().map_err(|e| anyhow::anyhow!("zenoh matching status: {e}"))?.matching();
            if matching {
                break;
            }
            if Instant::now() >= deadline {
                warn!(node, "never subscribed");
                break;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        publishers.push(declared);
    }
    Ok(publishers)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// zenoh admits 1,000 sessions by default: the router must take a thousand buoys and the
    /// ground station, and keep zenoh's defaults otherwise (100 links accepted at once: more made
    /// a thousand buoys' start-up fail, see `zenoh_config::router`).
    #[test]
    fn the_router_admits_every_node() {
        let nodes: Vec<(String, String)> = (0..1001).map(|i| (format!("b{i}"), BEACON_KEY.to_owned())).collect();
        let text = swarm_link::zenoh_config::router(&["unixsock-stream//tmp/radio.sock".to_owned()], "/tmp/credentials.txt", &nodes);
        let config = zenoh::Config::from_json5(&text).expect("a valid router configuration");
        let get = |key: &str| config.get_json(key).expect(key).parse::<usize>().expect(key);
        assert!(get("transport/unicast/max_sessions") > 1001);
        assert_eq!(get("transport/unicast/accept_pending"), 100, "zenoh's default");
        assert_eq!(get("transport/unicast/accept_timeout"), 10_000, "zenoh's default");
    }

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
