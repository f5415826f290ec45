//! The radio emulator: the only path between the radio nodes' zenoh sessions.
//!
//! Every node's session is a client of this process's zenoh router, inside its own namespace
//! `emu/<node>`. The emulator hears everything a node puts as `emu/<node>/swarm/...`, decides each
//! other node's fate with the [`link`] model at the true positions of the tick, and republishes a
//! delivered message as `emu/<receiver>/swarm/...` when it is due. No node hears another any
//! other way: scouting and gossip are off.
//!
//! In lockstep it accounts for every message of a tick before the world may advance: the world's
//! frame says how many messages each node has sent, and the emulator waits for exactly those.

pub mod link;

use std::collections::{BTreeMap, VecDeque};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use swarm_core::Vec2;
use swarm_core::wire::{Fate, READY_TICK, RadioFrame, Reception, Transmission, WorldFrame};
use swarm_link::{Ipc, IpcSettings, LinkError, names, radio_event};
use tracing::{info, warn};
use zenoh::Wait;
use zenoh::qos::CongestionControl;
use zenoh::sample::Locality;

use crate::link::{LinkConfig, Links, Node, Offer};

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
    pub link: LinkConfig,
    /// Buoy nodes in index order (as in the world's frames).
    pub buoys: Vec<String>,
    /// Then the stations.
    pub stations: Vec<Station>,
    /// Wall-clock time to wait for messages a node is said to have sent before giving up on them.
    pub wait_s: f64,
    /// Wall-clock time the nodes have to subscribe.
    pub startup_s: f64,
}

#[derive(Default)]
struct Heard {
    /// Per sender index, in arrival order (zenoh keeps one sender's order): key and payload.
    queues: BTreeMap<usize, VecDeque<(String, Vec<u8>)>>,
    received: BTreeMap<usize, u64>,
}

struct Delivery {
    receiver: usize,
    sender: usize,
    order: u64,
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
    key: Arc<str>,
    payload: Arc<Vec<u8>>,
}

pub fn run(config: RadioConfig) -> anyhow::Result<()> {
    let names_by_index: Vec<String> =
        config.buoys.iter().cloned().chain(config.stations.iter().map(|s| s.name.clone())).collect();
    let index_of: BTreeMap<String, usize> = names_by_index.iter().enumerate().map(|(i, n)| (n.clone(), i)).collect();

    let zconfig = zenoh::Config::from_json5(&swarm_link::zenoh_config::router(&config.endpoint))
        .map_err(|e| anyhow::anyhow!("zenoh router configuration: {e}"))?;
    let session = zenoh::open(zconfig).wait().map_err(|e| anyhow::anyhow!("zenoh router on {}: {e}", config.endpoint))?;
    let heard: Arc<(Mutex<Heard>, Condvar)> = Arc::default();
    let sink = heard.clone();
    let index = index_of.clone();
    let _subscriber = session
        .declare_subscriber("emu/*/swarm/**")
        .allowed_origin(Locality::Remote)
        .callback(move |sample| {
            let key = sample.key_expr().as_str();
            let mut parts = key.splitn(3, '/');
            let (_, node, rest) = (parts.next(), parts.next().unwrap_or(""), parts.next().unwrap_or(""));
            let Some(&i) = index.get(node) else {
                warn!(key, "message from a node that is not in the run");
                return;
            };
            let (lock, cond) = &*sink;
            let mut heard = lock.lock().expect("heard lock");
            heard.queues.entry(i).or_default().push_back((rest.to_owned(), sample.payload().to_bytes().into_owned()));
            *heard.received.entry(i).or_default() += 1;
            cond.notify_all();
        })
        .wait()
        .map_err(|e| anyhow::anyhow!("zenoh subscriber: {e}"))?;

    let ipc = Ipc::new(&config.ipc, "radio-emu")?;
    let frames = ipc.subscriber(names::WORLD_FRAMES)?;
    let wake = ipc.listener(names::RADIO_WAKE)?;
    let out = ipc.publisher(names::RADIO_FRAMES)?;
    let world = ipc.notifier(names::WORLD_WAKE)?;
    let mut links = Links::new(config.link.clone(), names_by_index.clone(), config.tick_s);
    let relay_hops = config.link.relay_hops;
    let antennas: Vec<f64> = (0..names_by_index.len())
        .map(|i| if i < config.buoys.len() { config.link.physical.buoy_antenna_m } else { config.link.physical.station_antenna_m })
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed ^ 0x7261_6469_6f00);
    let mut consumed: Vec<u64> = vec![0; names_by_index.len()];
    let mut delivered: Vec<u64> = vec![0; names_by_index.len()];
    let mut pending: BTreeMap<u64, Vec<Delivery>> = BTreeMap::new();
    // Relays to send at the next tick, and which messages each node has (for duplicate
    // suppression): (origin, origin's message number) -> the tick it was first heard.
    let mut relays: Vec<Outgoing> = Vec::new();
    let mut seen: Vec<BTreeMap<(usize, u64), u64>> = vec![BTreeMap::new(); names_by_index.len()];
    let stations: Vec<Vec2> = config.stations.iter().map(|s| Vec2::from(s.position_m)).collect();
    let wait = Duration::from_secs_f64(config.wait_s);
    // Publishers by receiver and by (interned) key.
    let mut publishers: Vec<std::collections::HashMap<usize, zenoh::pubsub::Publisher<'static>>> =
        (0..names_by_index.len()).map(|_| std::collections::HashMap::new()).collect();
    let mut keys: std::collections::HashMap<Arc<str>, usize> = std::collections::HashMap::new();
    let mut key_names: Vec<Arc<str>> = Vec::new();
    info!(endpoint = config.endpoint, model = ?config.link.model, "radio emulator up, waiting for the nodes");
    wait_for_subscribers(&session, &names_by_index, Duration::from_secs_f64(config.startup_s))?;
    let say_ready = || -> Result<(), LinkError> {
        out.send(&RadioFrame { tick: READY_TICK, work_wall_ns: 0, delivered: Vec::new(), transmissions: Vec::new() })?;
        world.notify_id(radio_event(config.ipc.max_nodes))
    };
    say_ready()?;
    let mut started = false;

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
        let span = tracing::info_span!("tick", tick);
        let _guard = span.enter();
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
        let mut outgoing: Vec<Outgoing> = Vec::new();
        {
            let (lock, cond) = &*heard;
            let mut guard = lock.lock().expect("heard lock");
            let start = Instant::now();
            for (i, status) in frame.nodes.iter().enumerate() {
                let want = status.radio_sent;
                while status.alive && guard.received.get(&i).copied().unwrap_or(0) < want {
                    let left = wait.saturating_sub(start.elapsed());
                    if left.is_zero() {
                        warn!(node = status.name, want, "gave up waiting for messages the node sent");
                        break;
                    }
                    guard = cond.wait_timeout(guard, left).expect("heard lock").0;
                }
                let queue = guard.queues.entry(i).or_default();
                while consumed[i] < want {
                    let Some((key, payload)) = queue.pop_front() else { break };
                    outgoing.push(Outgoing { sender: i, origin: i, number: consumed[i], hops: 0, key: Arc::from(key), payload: Arc::new(payload) });
                    consumed[i] += 1;
                }
            }
        }
        let work_start = Instant::now();
        outgoing.append(&mut relays);
        let offers: Vec<Offer> = outgoing.iter().map(|o| Offer { sender: o.sender, bytes: o.payload.len() }).collect();
        let t0_s = tick as f64 * config.tick_s;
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
        due.sort_by_key(|d| (d.receiver, d.sender, d.order));
        for d in due {
            if !nodes[d.receiver].alive {
                continue;
            }
            // A declared publisher per (receiver, key) keeps zenoh's route for it: a put on an
            // undeclared key is routed from scratch each time. Not express: zenoh then batches
            // the tick's deliveries to one receiver into few transport frames, so a receiver
            // wakes once for them rather than once each.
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
                std::collections::hash_map::Entry::Vacant(e) => {
                    let key = format!("emu/{}/{}", names_by_index[d.receiver], key_names[key_id]);
                    let p = session
                        .declare_publisher(key.clone())
                        .congestion_control(CongestionControl::Block)
                        .allowed_destination(Locality::Remote)
                        .wait()
                        .map_err(|err| anyhow::anyhow!("zenoh publisher {key}: {err}"))?;
                    e.insert(p)
                }
            };
            publisher
                .put(d.payload.as_slice())
                .wait()
                .map_err(|e| anyhow::anyhow!("zenoh put {}: {e}", publisher.key_expr()))?;
            delivered[d.receiver] += 1;
        }
        out.send(&RadioFrame {
            tick,
            work_wall_ns: work_start.elapsed().as_nanos() as u64,
            delivered: delivered.clone(),
            transmissions,
        })?;
        world.notify_id(radio_event(config.ipc.max_nodes))?;
    }
}

/// Waits until every node's session has subscribed, so that no delivery can precede its
/// subscription (zenoh routes a put only to subscriptions it already knows). Nodes that have not
/// subscribed by `timeout` are left to the world to declare failed.
fn wait_for_subscribers(session: &zenoh::Session, nodes: &[String], timeout: Duration) -> anyhow::Result<()> {
    let deadline = Instant::now() + timeout;
    for node in nodes {
        let probe = session
            .declare_publisher(format!("emu/{node}/swarm/mission"))
            .allowed_destination(Locality::Remote)
            .wait()
            .map_err(|e| anyhow::anyhow!("zenoh publisher: {e}"))?;
        tracing::debug!(node, "waiting for its subscription");
        loop {
            let matching = probe.matching_status().wait().map_err(|e| anyhow::anyhow!("zenoh matching status: {e}"))?.matching();
            if matching {
                break;
            }
            if Instant::now() >= deadline {
                warn!(node, "never subscribed");
                break;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }
    Ok(())
}
