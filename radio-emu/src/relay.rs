//! The relay's loop: a tick at a time, the messages each node declared sending are taken from
//! what its session put, put on the channel of the link model at the tick's true positions,
//! relayed through the mesh, and delivered to each receiver's session when due. [`run`] reads as
//! the tick's phases; each is a method of [`Relay`], or of its [`Channel`] for the radio's rules.

use std::collections::{BTreeMap, HashMap};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

use radio_model::{Links, Node};
use swarm_core::Vec2;
use swarm_core::wire::{Control, READY_TICK, RadioFrame, Refused, WorldFrame};
use swarm_link::{Ipc, LinkError, Rx, Tx, Wake, WakeListener, names, radio_event};
use tracing::{info, warn};
use zenoh::Wait;
use zenoh::qos::CongestionControl;
use zenoh::sample::Locality;

use crate::RadioConfig;
use crate::channel::{Channel, Outgoing};
use crate::heard::{BEACON_KEY, Heard, MISSION_KEY, admit, allowed_keys};

/// The emulator's publishers, by receiver and by (interned) key.
type Publishers = Vec<HashMap<usize, zenoh::pubsub::Publisher<'static>>>;

/// Opens the router every node's session logs in to, then relays tick by tick until asked to
/// stop.
pub fn run(config: RadioConfig) -> anyhow::Result<()> {
    let names_by_index: Vec<String> = config.buoys.iter().cloned().chain(config.stations.iter().map(|s| s.name.clone())).collect();
    let index_of: BTreeMap<String, usize> = names_by_index.iter().enumerate().map(|(i, n)| (n.clone(), i)).collect();
    let allowed = allowed_keys(config.buoys.len(), config.stations.len());
    let acl: Vec<(String, String)> = names_by_index.iter().cloned().zip(allowed.iter().cloned()).collect();
    let endpoints: Vec<String> = std::iter::once(config.endpoint.clone()).chain(config.tcp_endpoint.clone()).collect();
    let zconfig = zenoh::Config::from_json5(&swarm_link::zenoh_config::router(&endpoints, &config.credentials_file, &acl, config.wait_s, config.startup_s))
        .map_err(|e| anyhow::anyhow!("zenoh router configuration: {e}"))?;
    // zenoh's threads start here: the tick protocol's signals must find this thread instead.
    let session = swarm_link::process::with_signals_for_this_thread(|| zenoh::open(zconfig).wait()).map_err(|e| anyhow::anyhow!("zenoh router on {}: {e}", endpoints.join(" and ")))?;
    let heard: Arc<(Mutex<Heard>, Condvar)> = Arc::default();
    let sink = heard.clone();
    let _subscriber = session
        .declare_subscriber("emu/*/swarm/**")
        .allowed_origin(Locality::Remote)
        .callback(move |sample| {
            let (lock, cond) = &*sink;
            let mut heard = lock.lock().expect("heard lock");
            admit(sample.key_expr().as_str(), &sample.payload().to_bytes(), &index_of, &allowed, &mut heard);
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
    let mut relay = Relay::open(&ipc, &session, config, names_by_index, heard)?;
    relay.run()
}

/// The emulator's state between ticks, and its end of the tick protocol.
struct Relay<'a> {
    ipc: &'a Ipc,
    session: &'a zenoh::Session,
    config: RadioConfig,
    names_by_index: Vec<String>,
    heard: Arc<(Mutex<Heard>, Condvar)>,
    frames: Rx,
    wake: WakeListener,
    out: Tx,
    world: Wake,
    /// The radio's rules: the link model, the deliveries pending, the relays and what each node
    /// has heard.
    channel: Channel,
    /// Each node's antenna height, m.
    antennas: Vec<f64>,
    stations: Vec<Vec2>,
    /// Each node's messages taken so far: the number of its next.
    consumed: Vec<u64>,
    wait: Duration,
    /// Publishers by receiver and by (interned) key: every receiver's, for every key a node may
    /// send on, declared before the first tick, so that their cost is start-up's, not that of the
    /// tick that first delivers the mission to a thousand buoys.
    key_names: Vec<Arc<str>>,
    keys: HashMap<Arc<str>, usize>,
    publishers: Publishers,
    /// Whether each node was alive in the previous frame: one that comes back (a restart) gets no
    /// delivery until its new session's subscription has reached the router.
    was_alive: Vec<bool>,
}

impl<'a> Relay<'a> {
    /// Its end of the tick protocol; every receiver's publishers, once each node's subscription
    /// has reached the router.
    fn open(ipc: &'a Ipc, session: &'a zenoh::Session, config: RadioConfig, names_by_index: Vec<String>, heard: Arc<(Mutex<Heard>, Condvar)>) -> anyhow::Result<Self> {
        let frames = ipc.subscriber(names::WORLD_FRAMES)?;
        let wake = ipc.listener(names::RADIO_WAKE)?;
        let out = ipc.publisher(names::RADIO_FRAMES)?;
        // Only to stop waiting at start-up for a node that has died (the world frames say so later).
        let control = ipc.subscriber(names::CONTROL)?;
        let world = ipc.notifier(names::WORLD_WAKE)?;
        let links = Links::new(config.link.clone(), names_by_index.clone(), config.tick_s);
        let antennas: Vec<f64> = (0..names_by_index.len()).map(|i| if i < config.buoys.len() { config.link.physical.buoy_antenna_m } else { config.link.physical.station_antenna_m }).collect();
        let key_names: Vec<Arc<str>> = [BEACON_KEY, MISSION_KEY].map(Arc::from).to_vec();
        let keys: HashMap<Arc<str>, usize> = key_names.iter().cloned().zip(0..).collect();
        info!(endpoint = config.endpoint, model = ?config.link.model, "radio emulator up, waiting for the nodes");
        let publishers = wait_for_subscribers(session, &names_by_index, &key_names, &control, Duration::from_secs_f64(config.startup_s))?;
        info!("every node's subscription seen, its publishers declared");
        let n = names_by_index.len();
        Ok(Self {
            ipc,
            session,
            channel: Channel::new(links, config.seed, config.tick_s, n),
            stations: config.stations.iter().map(|s| Vec2::from(s.position_m)).collect(),
            wait: Duration::from_secs_f64(config.wait_s),
            config,
            names_by_index,
            heard,
            frames,
            wake,
            out,
            world,
            antennas,
            consumed: vec![0; n],
            key_names,
            keys,
            publishers,
            was_alive: vec![true; n],
        })
    }

    /// Says it is ready, then relays every tick the world closes, until asked to stop.
    fn run(&mut self) -> anyhow::Result<()> {
        self.say_ready()?;
        let mut started = false;
        loop {
            let Some(frame) = self.next_frame(&mut started)? else {
                info!("shutting down");
                return Ok(());
            };
            let tick = frame.tick;
            let span = tracing::debug_span!("tick", tick);
            let _guard = span.enter();
            self.revive_returning(&frame)?;
            let nodes: Vec<Node> = frame
                .buoys
                .iter()
                .map(|b| Vec2::from(b.truth.position_m))
                .chain(self.stations.iter().copied())
                .zip(&frame.nodes)
                .zip(&self.antennas)
                .map(|((position, status), antenna_m)| Node { position, antenna_m: *antenna_m, alive: status.alive })
                .collect();
            let (mut outgoing, refused) = self.take_declared(&frame);
            for r in &refused {
                tracing::debug!(node = ?r.node, key = r.key, bytes = r.bytes, reason = r.why.name(), "refused a message");
            }
            let work_start = Instant::now();
            outgoing.append(&mut self.channel.take_relays());
            let transmissions = self.channel.transmit(tick, frame.t_ns, &frame.faults, &outgoing, &nodes);
            let delivered = self.deliver_due(tick, &nodes)?;
            self.out.send(&RadioFrame { tick, work_wall_ns: work_start.elapsed().as_nanos() as u64, cpu_ns: swarm_link::process::cpu_ns(), delivered, transmissions, rejected: refused })?;
            self.world.notify_id(radio_event(self.config.ipc.max_nodes))?;
        }
    }

    fn say_ready(&self) -> Result<(), LinkError> {
        self.out.send(&RadioFrame { tick: READY_TICK, work_wall_ns: 0, cpu_ns: 0, delivered: Vec::new(), transmissions: Vec::new(), rejected: Vec::new() })?;
        self.world.notify_id(radio_event(self.config.ipc.max_nodes))
    }

    /// The world's next frame; None once asked to stop. Until the first tick, it keeps saying
    /// ready: the world may not have been listening.
    fn next_frame(&self, started: &mut bool) -> anyhow::Result<Option<WorldFrame>> {
        loop {
            if let Some(f) = self.frames.try_recv::<WorldFrame>()? {
                *started = true;
                return Ok(Some(f));
            }
            let timeout = if *started { Duration::from_secs(3600) } else { Duration::from_millis(100) };
            match self.wake.wait(self.ipc, timeout) {
                Ok(ids) if ids.is_empty() && !*started => self.say_ready()?,
                Ok(_) => {}
                Err(LinkError::Terminated) => return Ok(None),
                Err(e) => return Err(e.into()),
            }
        }
    }

    /// A node alive again (a restart) gets nothing until its new session's subscription has
    /// reached the router, or the emulator's wait is up.
    fn revive_returning(&mut self, frame: &WorldFrame) -> anyhow::Result<()> {
        for (i, status) in frame.nodes.iter().enumerate() {
            if status.alive && !self.was_alive[i] {
                let first = self.publishers[i].values().next();
                let deadline = Instant::now() + self.wait;
                while let Some(p) = first
                    && !p.matching_status().wait().map_err(|e| anyhow::anyhow!("zenoh matching status: {e}"))?.matching()
                    && Instant::now() < deadline
                {
                    std::thread::sleep(Duration::from_millis(5));
                }
                info!(node = status.name, "back on the radio");
            }
            self.was_alive[i] = status.alive;
        }
        Ok(())
    }

    /// Everything each node sent during this tick, in (sender, send order): exactly the messages
    /// each node declared on its hardware link, in its order (in the field build, whatever a buoy
    /// has put). Returns them, and what was refused since the last tick.
    fn take_declared(&mut self, frame: &WorldFrame) -> (Vec<Outgoing>, Vec<Refused>) {
        let mut outgoing: Vec<Outgoing> = Vec::new();
        let (lock, cond) = &*self.heard;
        let mut guard = lock.lock().expect("heard lock");
        let start = Instant::now();
        let mut push = |outgoing: &mut Vec<Outgoing>, i: usize, (digest, key, payload): (u64, String, Vec<u8>)| {
            outgoing.push(Outgoing { sender: i, origin: i, number: self.consumed[i], hops: 0, digest, key: Arc::from(key), payload: Arc::new(payload) });
            self.consumed[i] += 1;
        };
        for (i, status) in frame.nodes.iter().enumerate() {
            if self.config.free_running_buoys && i < frame.buoys.len() {
                for message in guard.take_all(i) {
                    if status.alive {
                        push(&mut outgoing, i, message);
                    }
                }
                continue;
            }
            let declared = &status.radio_sent;
            while status.alive && !guard.has_all(i, declared) {
                let left = self.wait.saturating_sub(start.elapsed());
                if left.is_zero() {
                    warn!(node = status.name, declared = declared.len(), "gave up waiting for messages the node sent");
                    break;
                }
                guard.waiting = true;
                guard = cond.wait_timeout(guard, left).expect("heard lock").0;
                guard.waiting = false;
            }
            for message in guard.take_declared(i, declared, status.alive) {
                push(&mut outgoing, i, message);
            }
        }
        (outgoing, std::mem::take(&mut guard.refused))
    }

    /// Delivers what is due at the next tick, in (receiver, sender, send order), to the live
    /// receivers; returns each receiver's deliveries, by digest.
    fn deliver_due(&mut self, tick: u64, nodes: &[Node]) -> anyhow::Result<Vec<Vec<u64>>> {
        let mut delivered: Vec<Vec<u64>> = vec![Vec::new(); self.names_by_index.len()];
        for d in self.channel.due(tick, nodes) {
            // A declared publisher per (receiver, key) keeps zenoh's route for it: a put on an
            // undeclared key is routed from scratch each time.
            let key_id = match self.keys.get(&d.key) {
                Some(id) => *id,
                None => {
                    self.keys.insert(d.key.clone(), self.key_names.len());
                    self.key_names.push(d.key.clone());
                    self.key_names.len() - 1
                }
            };
            let publisher = match self.publishers[d.receiver].entry(key_id) {
                std::collections::hash_map::Entry::Occupied(e) => e.into_mut(),
                std::collections::hash_map::Entry::Vacant(e) => e.insert(declare(self.session, &self.names_by_index[d.receiver], &self.key_names[key_id])?),
            };
            publisher.put(d.payload.as_slice()).wait().map_err(|e| anyhow::anyhow!("zenoh put {}: {e}", publisher.key_expr()))?;
            delivered[d.receiver].push(d.digest);
        }
        Ok(delivered)
    }
}

/// The emulator's publisher to `receiver` on `key`: not express, so that zenoh batches a tick's
/// deliveries to one receiver into few transport frames and the receiver wakes once for them.
fn declare(session: &zenoh::Session, receiver: &str, key: &str) -> anyhow::Result<zenoh::pubsub::Publisher<'static>> {
    let key = format!("emu/{receiver}/{key}");
    session.declare_publisher(key.clone()).congestion_control(CongestionControl::Block).allowed_destination(Locality::Remote).wait().map_err(|err| anyhow::anyhow!("zenoh publisher {key}: {err}"))
}

/// Declares every node's publishers, one per key of `keys` (their ids are the indices), and waits
/// until each node's subscription is seen on the first, up to `timeout` in all, so that no
/// delivery can precede its subscription (zenoh routes a put only to subscriptions it already
/// knows); a node that has died or never subscribes is given up on (the world fails it).
fn wait_for_subscribers(session: &zenoh::Session, nodes: &[String], keys: &[Arc<str>], control: &Rx, timeout: Duration) -> anyhow::Result<Publishers> {
    let deadline = Instant::now() + timeout;
    // Past the deadline, a publisher declared just now still gets a moment to see a subscription
    // the router already has: without it, at 1,000 buoys on a loaded machine, every node the
    // loop reached after the deadline whose publisher's matching status had not yet been
    // computed (the first check comes microseconds after the declaration) was given up on.
    const SETTLE: Duration = Duration::from_secs(1);
    let settle_ends = deadline + Duration::from_secs(30);
    let mut dead = std::collections::BTreeSet::new();
    let mut publishers = Vec::with_capacity(nodes.len());
    for (index, node) in nodes.iter().enumerate() {
        let declared: HashMap<usize, zenoh::pubsub::Publisher<'static>> = keys.iter().enumerate().map(|(id, key)| Ok((id, declare(session, node, key)?))).collect::<anyhow::Result<_>>()?;
        let give_up = deadline.max((Instant::now() + SETTLE).min(settle_ends));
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
            if Instant::now() >= give_up {
                warn!(node, waited_s = timeout.as_secs_f64(), "never subscribed: its subscription did not reach the router in the start-up time; it will fail at the first tick that delivers to it");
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
    /// a thousand buoys' start-up fail, see `zenoh_config::router`). A handshake is not cut
    /// short within the start-up time: zenoh's 10 s left sessions half open at 1,000 buoys
    /// (`zenoh_config::handshake_ms`).
    #[test]
    fn the_router_admits_every_node() {
        let nodes: Vec<(String, String)> = (0..1001).map(|i| (format!("b{i}"), BEACON_KEY.to_owned())).collect();
        let text = swarm_link::zenoh_config::router(&["unixsock-stream//tmp/radio.sock".to_owned()], "/tmp/credentials.txt", &nodes, 10.0, 120.0);
        let config = zenoh::Config::from_json5(&text).expect("a valid router configuration");
        let get = |key: &str| config.get_json(key).expect(key).parse::<usize>().expect(key);
        assert!(get("transport/unicast/max_sessions") > 1001);
        assert_eq!(get("transport/unicast/accept_pending"), 100, "zenoh's default");
        assert_eq!(get("transport/unicast/accept_timeout"), 120_000, "the start-up time");
    }
}
