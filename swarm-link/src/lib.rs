//! The testbed's transports, in one place so that every process names and sizes them alike.
//!
//! - iceoryx2 (shared memory, one host): the buoys' emulated hardware and the tick protocol.
//!   Every service of a run is named under the run's id and described under the run's own root
//!   directory, so two runs on one machine never see each other.
//! - zenoh: only the session configurations (as JSON5 text); the sessions themselves belong to
//!   the processes that open them.
//!
//! Every payload is a `swarm_core::wire` frame; no call site names the codec.

pub mod futex;

use std::path::PathBuf;
use std::time::{Duration, Instant};

use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use serde::{Deserialize, Serialize};
use swarm_core::wire::{self, Message};

pub use iceoryx2::prelude::EventId;

#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    #[error("iceoryx2 {what}: {detail}")]
    Ipc { what: String, detail: String },
    #[error(transparent)]
    Wire(#[from] wire::WireError),
    #[error("a frame of {bytes} bytes on {service}: the service takes at most {max_bytes}")]
    FrameTooLarge { service: String, bytes: usize, max_bytes: usize },
    #[error("termination requested")]
    Terminated,
    /// The field build's serial devices (`agent::field`).
    #[error("{0}")]
    Device(String),
}

fn ipc_err(what: impl Into<String>, e: impl std::fmt::Debug) -> LinkError {
    LinkError::Ipc { what: what.into(), detail: format!("{e:?}") }
}

/// Where a run's iceoryx2 resources live, and how large its services are. Written by the
/// orchestrator into every process's configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IpcSettings {
    /// Prefix of every file the testbed creates (in /dev/shm and under `root_dir`). The same for
    /// every run: iceoryx2 keeps one small node counter per prefix for good (`*.global_mgmt`).
    pub prefix: String,
    /// Prefix of every service name of the run, so that runs never share a service.
    pub run_id: String,
    /// Directory of node and service descriptions.
    pub root_dir: PathBuf,
    /// Radio nodes of the run (buoys and the ground station): sizes the shared services.
    pub max_nodes: usize,
}

impl IpcSettings {
    pub fn config(&self) -> Result<Config, LinkError> {
        let mut config = Config::default();
        config.global.prefix =
            FileName::new(self.prefix.as_bytes()).map_err(|e| ipc_err(format!("prefix {:?}", self.prefix), e))?;
        let mut root = self.root_dir.to_string_lossy().into_owned();
        if !root.ends_with('/') {
            root.push('/');
        }
        config.global.set_root_path(&Path::new(root.as_bytes()).map_err(|e| ipc_err(format!("root {root:?}"), e))?);
        // By default every node, as it is created and as it goes, reads every other node's
        // description to clean up after dead ones: with a thousand buoys, a million files parsed
        // at start-up and again at shut-down. The orchestrator cleans up once, at the end
        // (`Ipc::cleanup_dead_nodes`), and every run has a directory of its own.
        config.global.node.cleanup_dead_nodes_on_creation = false;
        config.global.node.cleanup_dead_nodes_on_destruction = false;
        // A subscriber keeps room for this many connections of publishers that went away while
        // it still held their samples, beside its live ones; each takes 3.6 KiB. iceoryx2's 128
        // made every subscriber 483 KiB (the world holds one a buoy). This testbed copies each
        // frame out at once: it never holds more than one sample.
        config.defaults.publish_subscribe.subscriber_expired_connection_buffer = 4;
        Ok(config)
    }
}

/// Service names of the tick protocol.
pub mod names {
    /// What every service of one node's own begins with.
    pub const NODE_PREFIX: &str = "node/";
    /// World to buoy `id`: `SensorFrame`s.
    pub fn sensors(node: &str) -> String {
        format!("{NODE_PREFIX}{node}/sensors")
    }
    /// Buoy `id` to world: `ActuatorFrame`s.
    pub fn actuators(node: &str) -> String {
        format!("{NODE_PREFIX}{node}/actuators")
    }
    /// World wakes a node for its tick.
    pub fn wake(node: &str) -> String {
        format!("{NODE_PREFIX}{node}/wake")
    }
    /// Nodes (event id = their index), the radio emulator and the orchestrator wake the world.
    pub const WORLD_WAKE: &str = "world/wake";
    /// World wakes the radio emulator once a tick is closed.
    pub const RADIO_WAKE: &str = "radio/wake";
    /// World's `WorldFrame`s.
    pub const WORLD_FRAMES: &str = "world/frames";
    /// Radio emulator's `RadioFrame`s.
    pub const RADIO_FRAMES: &str = "radio/frames";
    /// Orchestrator's `Control` messages to the world.
    pub const CONTROL: &str = "world/control";
    /// What every service of one remote host's bridge begins with.
    pub const HOST_PREFIX: &str = "host/";
    /// World to a remote host's bridge: `HostSensors`, once a tick.
    pub fn host_sensors(host: &str) -> String {
        format!("{HOST_PREFIX}{host}/sensors")
    }
    /// World wakes a remote host's bridge.
    pub fn host_wake(host: &str) -> String {
        format!("{HOST_PREFIX}{host}/wake")
    }
}

/// zenoh key expressions of the host daemons' control plane and the bridge (`orchestrator
/// host`), on the orchestrator's own router: every key of a host begins with `bst/host/<name>/`.
pub mod host_keys {
    /// Host to orchestrator: `HostReport`s.
    pub fn reports(host: &str) -> String {
        format!("bst/host/{host}/report")
    }
    /// Every host's reports, for the orchestrator's subscription.
    pub const ALL_REPORTS: &str = "bst/host/*/report";
    /// Orchestrator to host: `HostOrder`s.
    pub fn orders(host: &str) -> String {
        format!("bst/host/{host}/order")
    }
    /// Orchestrator to host, once a tick: `HostSensors`.
    pub fn sensors(host: &str) -> String {
        format!("bst/host/{host}/sensors")
    }
    /// Host to orchestrator: `HostAnswers`.
    pub fn answers(host: &str) -> String {
        format!("bst/host/{host}/answers")
    }
    /// A host's liveliness token: it goes when the host's session does.
    pub fn alive(host: &str) -> String {
        format!("bst/host/{host}/alive")
    }
    pub const ALL_ALIVE: &str = "bst/host/*/alive";
    /// The orchestrator's liveliness token while it runs `run`.
    pub fn run_alive(run: &str) -> String {
        format!("bst/run/{run}/alive")
    }
    /// The host's name in one of its keys.
    pub fn host_of(key: &str) -> Option<&str> {
        key.strip_prefix("bst/host/")?.split('/').next().filter(|h| !h.is_empty())
    }
    /// A host's name: what may appear in a key and a file name.
    pub fn valid_name(name: &str) -> bool {
        !name.is_empty() && name.len() <= 64 && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
    }
}

/// Nodes (iceoryx2's, one per process) and notifiers a node's own service admits: the world, the
/// node, and room for observers (a test, the bench).
const NODE_SERVICE_CAPACITY: usize = 8;

/// Event ids on `WORLD_WAKE` beyond the node indices.
pub fn radio_event(max_nodes: usize) -> EventId {
    EventId::new(max_nodes)
}
pub fn control_event(max_nodes: usize) -> EventId {
    EventId::new(max_nodes + 1)
}

/// One process's iceoryx2 node, and the factory of its ports.
pub struct Ipc {
    node: Node<futex::Service>,
    settings: IpcSettings,
}

/// A publisher of wire frames.
pub struct Tx {
    publisher: Publisher<futex::Service, [u8], ()>,
    name: String,
    /// The largest frame it takes, where its segment does not grow.
    max_bytes: Option<usize>,
}

/// The largest frame of a node's own services, bytes: a buoy's sensor frame carries the digests
/// of the tick's deliveries to it, 8 bytes each (8,000 deliveries to one buoy in one tick), and a
/// ground station's actuator frame the operator's faults. A larger one is refused by name
/// ([`LinkError::FrameTooLarge`]), never cut.
pub const NODE_FRAME_MAX_BYTES: usize = 64 * 1024;

/// A subscriber of wire frames.
pub struct Rx {
    subscriber: Subscriber<futex::Service, [u8], ()>,
}

pub struct Wake {
    notifier: Notifier<futex::Service>,
}

pub struct WakeListener {
    listener: Listener<futex::Service>,
}

impl Ipc {
    pub fn new(settings: &IpcSettings, name: &str) -> Result<Self, LinkError> {
        Self::with_config(settings, name, settings.config()?)
    }

    /// The same, for a process that outlives most of the run's others (the world): when it goes,
    /// it removes what the run's dead processes left (an orchestrator killed outright leaves its
    /// own node behind, which only another node can remove).
    pub fn new_cleaning_up(settings: &IpcSettings, name: &str) -> Result<Self, LinkError> {
        let mut config = settings.config()?;
        config.global.node.cleanup_dead_nodes_on_destruction = true;
        Self::with_config(settings, name, config)
    }

    fn with_config(settings: &IpcSettings, name: &str, config: Config) -> Result<Self, LinkError> {
        let node_name = NodeName::new(name).map_err(|e| ipc_err(format!("node name {name:?}"), e))?;
        let node = NodeBuilder::new()
            .name(&node_name)
            .config(&config)
            .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
            .create::<futex::Service>()
            .map_err(|e| ipc_err("node", e))?;
        Ok(Self { node, settings: settings.clone() })
    }

    pub fn settings(&self) -> &IpcSettings {
        &self.settings
    }

    /// True once SIGTERM or SIGINT has been received, in every thread from then on. (iceoryx2
    /// reports a signal once, to whichever thread asks first; this makes it stick.)
    pub fn terminated(&self) -> bool {
        static TERMINATED: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);
        if TERMINATED.load(std::sync::atomic::Ordering::Relaxed) {
            return true;
        }
        // What iceoryx2's handler caught (SIGTERM or SIGINT; the node installed it), read as
        // `Node::wait` reads it but without its `nanosleep`, a system call at every wait.
        let now = iceoryx2_bb_posix::signal::SignalHandler::termination_requested();
        if now {
            TERMINATED.store(true, std::sync::atomic::Ordering::Relaxed);
        }
        now
    }

    fn service_name(&self, name: &str) -> Result<ServiceName, LinkError> {
        let full = format!("{}/{name}", self.settings.run_id);
        ServiceName::new(&full).map_err(|e| ipc_err(format!("service name {full:?}"), e))
    }

    /// How many nodes (and, for an event, notifiers) a service takes: a node's own services
    /// (`node/...`) have the world, the node and a few observers; the shared ones every node. A
    /// thousand buoys' 3,000 own services sized for the fleet would be sized for N² in all.
    fn capacity(&self, name: &str) -> usize {
        if name.starts_with(names::NODE_PREFIX) || name.starts_with(names::HOST_PREFIX) { NODE_SERVICE_CAPACITY } else { self.settings.max_nodes + 8 }
    }

    fn pubsub(&self, name: &str) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<futex::Service, [u8], ()>, LinkError> {
        let n = self.capacity(name);
        self.node
            .service_builder(&self.service_name(name)?)
            .publish_subscribe::<[u8]>()
            .max_publishers(4)
            .max_subscribers(4)
            .max_nodes(n)
            .subscriber_max_buffer_size(16)
            .history_size(0)
            // Lockstep leaves at most a frame or two pending; overflow (a peer that stopped reading,
            // a dead process) must never block the sender.
            .enable_safe_overflow(true)
            .open_or_create()
            .map_err(|e| ipc_err(format!("service {name}"), e))
    }

    fn event(&self, name: &str) -> Result<iceoryx2::service::port_factory::event::PortFactory<futex::Service>, LinkError> {
        let n = self.capacity(name);
        self.node
            .service_builder(&self.service_name(name)?)
            .event()
            .max_notifiers(n)
            .max_listeners(4)
            .max_nodes(n)
            .event_id_max_value(n)
            .open_or_create()
            .map_err(|e| ipc_err(format!("event {name}"), e))
    }

    /// A publisher of frames on `name`. A node's own services (one buoy's sensor and actuator
    /// frames) take frames of at most [`NODE_FRAME_MAX_BYTES`], in one segment of shared memory
    /// made once; the others (a tick's radio frame, a host's frames) grow theirs as needed.
    /// (A growing segment's publisher, and each subscriber's view of it, keep a table of the
    /// 255 segments it may grow to: 288 KiB, in every agent and once a buoy in the world.)
    pub fn publisher(&self, name: &str) -> Result<Tx, LinkError> {
        let (strategy, initial, max_bytes) = if name.starts_with(names::NODE_PREFIX) {
            (AllocationStrategy::Static, NODE_FRAME_MAX_BYTES, Some(NODE_FRAME_MAX_BYTES))
        } else {
            (AllocationStrategy::PowerOfTwo, 4096, None)
        };
        let publisher = self
            .pubsub(name)?
            .publisher_builder()
            .initial_max_slice_len(initial)
            .allocation_strategy(strategy)
            .max_loaned_samples(2)
            .create()
            .map_err(|e| ipc_err(format!("publisher {name}"), e))?;
        Ok(Tx { publisher, name: name.to_owned(), max_bytes })
    }

    pub fn subscriber(&self, name: &str) -> Result<Rx, LinkError> {
        let subscriber = self
            .pubsub(name)?
            .subscriber_builder()
            .create()
            .map_err(|e| ipc_err(format!("subscriber {name}"), e))?;
        Ok(Rx { subscriber })
    }

    pub fn notifier(&self, name: &str) -> Result<Wake, LinkError> {
        let notifier = self.event(name)?.notifier_builder().create().map_err(|e| ipc_err(format!("notifier {name}"), e))?;
        Ok(Wake { notifier })
    }

    pub fn listener(&self, name: &str) -> Result<WakeListener, LinkError> {
        let listener = self.event(name)?.listener_builder().create().map_err(|e| ipc_err(format!("listener {name}"), e))?;
        Ok(WakeListener { listener })
    }

    /// Removes what processes of this run that died without cleaning up left behind.
    pub fn cleanup_dead_nodes(&self) {
        let _ = self.node.try_cleanup_dead_nodes();
    }
}

impl Tx {
    pub fn send<M: Message>(&self, msg: &M) -> Result<(), LinkError> {
        self.send_bytes(&wire::encode(msg))
    }

    /// Sends a frame already encoded.
    pub fn send_bytes(&self, bytes: &[u8]) -> Result<(), LinkError> {
        if let Some(max_bytes) = self.max_bytes.filter(|max| bytes.len() > *max) {
            return Err(LinkError::FrameTooLarge { service: self.name.clone(), bytes: bytes.len(), max_bytes });
        }
        let sample = self.publisher.loan_slice_uninit(bytes.len()).map_err(|e| ipc_err("loan", e))?;
        sample.write_from_slice(bytes).send().map_err(|e| ipc_err("send", e))?;
        Ok(())
    }
}

impl Rx {
    /// The next frame's bytes, undecoded (a bridge forwards them as they are).
    pub fn try_recv_bytes(&self) -> Result<Option<Vec<u8>>, LinkError> {
        Ok(self.subscriber.receive().map_err(|e| ipc_err("receive", e))?.map(|sample| sample.payload().to_vec()))
    }

    /// The next frame, if one is waiting.
    pub fn try_recv<M: Message>(&self) -> Result<Option<M>, LinkError> {
        match self.subscriber.receive().map_err(|e| ipc_err("receive", e))? {
            Some(sample) => Ok(Some(wire::decode(sample.payload())?)),
            None => Ok(None),
        }
    }
}

impl Wake {
    pub fn notify(&self) -> Result<(), LinkError> {
        self.notifier.notify().map(|_| ()).map_err(|e| ipc_err("notify", e))
    }

    pub fn notify_id(&self, id: EventId) -> Result<(), LinkError> {
        self.notifier.notify_with_custom_event_id(id).map(|_| ()).map_err(|e| ipc_err("notify", e))
    }
}

impl WakeListener {
    /// Blocks until woken (returning the event ids received), `timeout` passes (empty), or the
    /// process is asked to terminate. Waits in slices so that termination is seen promptly. A wait
    /// interrupted by a signal that is not a termination request (the SIGCONT that ends a
    /// `SIGSTOP`, a child's SIGCHLD) is simply resumed.
    pub fn wait(&self, ipc: &Ipc, timeout: Duration) -> Result<Vec<EventId>, LinkError> {
        let deadline = Instant::now() + timeout;
        let mut ids = Vec::new();
        loop {
            if ipc.terminated() {
                return Err(LinkError::Terminated);
            }
            let now = Instant::now();
            if now >= deadline {
                return Ok(ids);
            }
            // A signal interrupts the wait, so a termination request is seen at once; the slice
            // only bounds the wait for one that came just before it began. A second, not less: a
            // thousand idle processes waking ten times a second would cost a core.
            // (iceoryx2's own timed wait, on the futex trigger of `futex`, not a `poll`: a
            // notifier that races a drain can leave the listener marked notified with nothing
            // to read, and only iceoryx2's wait looks at that mark before it blocks. A `poll` on
            // iceoryx2's socket lost such wake-ups: a world waited out its grace period for an
            // answer already given.)
            let slice = (deadline - now).min(Duration::from_secs(1));
            match self.listener.timed_wait(|e| ids.push(e.id), slice) {
                Ok(_) | Err(ListenerWaitError::InterruptSignal) => {}
                Err(e) => return Err(ipc_err("wait", e)),
            }
            if !ids.is_empty() {
                return Ok(ids);
            }
        }
    }

    /// Event ids already pending, without blocking.
    pub fn drain(&self) -> Result<Vec<EventId>, LinkError> {
        let mut ids = Vec::new();
        loop {
            match self.listener.try_wait(|e| ids.push(e.id)) {
                Ok(_) => return Ok(ids),
                Err(ListenerWaitError::InterruptSignal) => continue,
                Err(e) => return Err(ipc_err("wait", e)),
            }
        }
    }
}

/// zenoh session configurations, as JSON5 text.
pub mod zenoh_config {
    /// The radio emulator's router: listens only on `endpoint`, no scouting, no gossip; every
    /// session must log in with a name and password from `dictionary_file` (`name:password` lines).
    /// Each radio node `(name, key)` of `nodes` may put only on its own outgoing key, `emu/<name>/<key>`,
    /// and subscribe only to its own deliveries, `emu/<name>/**`: it can neither speak in another
    /// node's name nor hear another node's deliveries, and a second session with its log-in can
    /// reach its own node only on the key that node itself sends on (which the node never counts
    /// as a delivery). The emulator's own session is inside the router and not subject to the rules.
    /// `endpoints`: every endpoint it listens on (its unix socket, and TCP for remote hosts'
    /// agents, under the same rules).
    pub fn router(endpoints: &[String], dictionary_file: &str, nodes: &[(String, String)]) -> String {
        let rule = |id: String, message: &str, flow: &str, key: String| {
            serde_json::json!({ "id": id, "messages": [message], "flows": [flow], "permission": "allow", "key_exprs": [key] })
        };
        let mut rules: Vec<serde_json::Value> = Vec::new();
        for (n, key) in nodes {
            rules.push(rule(format!("up-{n}"), "put", "ingress", format!("emu/{n}/{key}")));
            rules.push(rule(format!("down-{n}"), "put", "egress", format!("emu/{n}/**")));
            rules.push(rule(format!("listen-{n}"), "declare_subscriber", "ingress", format!("emu/{n}/**")));
        }
        // Every node learns of the emulator's subscription, without which its session would not
        // send at all; it learns no other node's.
        rules.push(rule("emulator-subscription".into(), "declare_subscriber", "egress", "emu/*/swarm/**".into()));
        let subjects: Vec<serde_json::Value> = nodes.iter().map(|(n, _)| serde_json::json!({ "id": n, "usernames": [n] })).collect();
        let policies: Vec<serde_json::Value> = nodes
            .iter()
            .map(|(n, _)| serde_json::json!({ "rules": [format!("up-{n}"), format!("down-{n}"), format!("listen-{n}"), "emulator-subscription"], "subjects": [n] }))
            .collect();
        serde_json::json!({
            "mode": "router",
            "listen": { "endpoints": endpoints },
            "connect": { "endpoints": [] },
            "scouting": { "multicast": { "enabled": false }, "gossip": { "enabled": false } },
            "timestamping": { "enabled": false },
            // zenoh admits 1,000 sessions by default: with a thousand buoys and the ground
            // station, the last to connect was refused (`INVALID`) until it gave up. Not raised:
            // the 100 links zenoh accepts at once. With room for every buoy at once, a thousand
            // handshakes at a time on the router's one thread left 270 to 630 of the buoys
            // never receiving a delivery (each run of three), failed at the first tick that
            // delivered to them; the cause inside zenoh was not found.
            "transport": {
                "unicast": { "max_sessions": nodes.len() + 16 },
                "auth": { "usrpwd": { "dictionary_file": dictionary_file } },
            },
            "access_control": {
                "enabled": true,
                "default_permission": "deny",
                "rules": rules,
                "subjects": subjects,
                "policies": policies,
            },
        })
        .to_string()
    }

    /// zenoh's runtime for a process with one session of modest traffic (a buoy's radio, the
    /// radio emulator): every one of zenoh's runtimes handed over to a single worker thread,
    /// instead of six threads that wake one another for each message. Measured at 100 buoys
    /// (`orchestrator bench run`), it cut each agent's CPU per tick from 119 to 94 us.
    pub const SMALL_RUNTIME: &str = "(rx: (handover: app), acc: (handover: app), tx: (handover: app), net: (handover: app), app: (worker_threads: 1))";

    /// Sets [`SMALL_RUNTIME`] unless `ZENOH_RUNTIME` is already set. Call it first thing in
    /// `main`, before the process has any other thread.
    pub fn use_small_runtime() {
        if std::env::var_os("ZENOH_RUNTIME").is_none() {
            // SAFETY: called before any other thread exists (the caller's contract), so nothing
            // reads the environment concurrently.
            unsafe { std::env::set_var("ZENOH_RUNTIME", SMALL_RUNTIME) };
        }
    }

    /// A radio node's session in emulation: a client of the radio emulator only, inside its own
    /// namespace `emu/<node>`, logged in as `node`, so that the emulator is the only path to any
    /// other node and the router knows who is speaking.
    /// It keeps trying to connect for `connect_s` (the run's start-up time: a thousand agents
    /// starting at once queue at the router for tens of seconds on two cores).
    pub fn emulated_node(endpoint: &str, node: &str, password: &str, connect_s: f64) -> String {
        serde_json::json!({
            "mode": "client",
            "namespace": format!("emu/{node}"),
            "connect": { "endpoints": [endpoint], "timeout_ms": (connect_s * 1e3).round() as u64, "exit_on_failure": true },
            "scouting": { "multicast": { "enabled": false }, "gossip": { "enabled": false } },
            "timestamping": { "enabled": false },
            "transport": { "auth": { "usrpwd": { "user": node, "password": password } } },
        })
        .to_string()
    }
}

/// zenoh session configurations of the host daemons' control plane.
pub mod host_config {
    use super::host_keys;

    /// The orchestrator's router for its hosts: listens on `endpoint` (TCP), no scouting. Every
    /// session logs in as one of `hosts` with the run's key (`dictionary_file`: `name:key` lines),
    /// and the router's access control confines each host to its own keys: it may put only its
    /// reports and answers, hear only its orders and sensor frames, hold only its own liveliness
    /// token, and learn only of the run's token and of the orchestrator's subscriptions to it.
    pub fn orchestrator(endpoint: &str, dictionary_file: &str, hosts: &[String]) -> String {
        let rule = |id: String, message: &str, flow: &str, keys: Vec<String>| {
            serde_json::json!({ "id": id, "messages": [message], "flows": [flow], "permission": "allow", "key_exprs": keys })
        };
        let mut rules = Vec::new();
        let mut policies = Vec::new();
        for h in hosts {
            let ids: Vec<String> = ["up", "down", "listen", "hear", "token", "run", "routes", "watch"].iter().map(|r| format!("{r}-{h}")).collect();
            rules.push(rule(ids[0].clone(), "put", "ingress", vec![host_keys::reports(h), host_keys::answers(h)]));
            rules.push(rule(ids[1].clone(), "put", "egress", vec![host_keys::orders(h), host_keys::sensors(h)]));
            rules.push(rule(ids[2].clone(), "declare_subscriber", "ingress", vec![host_keys::orders(h), host_keys::sensors(h)]));
            rules.push(rule(ids[3].clone(), "declare_subscriber", "egress", vec![host_keys::ALL_REPORTS.to_owned(), host_keys::answers(h)]));
            rules.push(rule(ids[4].clone(), "liveliness_token", "ingress", vec![host_keys::alive(h)]));
            rules.push(rule(ids[5].clone(), "liveliness_token", "egress", vec![host_keys::run_alive("*")]));
            rules.push(rule(ids[6].clone(), "declare_liveliness_subscriber", "ingress", vec![host_keys::run_alive("*")]));
            rules.push(rule(ids[7].clone(), "declare_liveliness_subscriber", "egress", vec![host_keys::ALL_ALIVE.to_owned()]));
            rules.push(rule(format!("ask-{h}"), "liveliness_query", "ingress", vec![host_keys::run_alive("*")]));
            rules.push(rule(format!("answer-{h}"), "reply", "egress", vec![host_keys::run_alive("*")]));
            let mut all = ids;
            all.extend([format!("ask-{h}"), format!("answer-{h}")]);
            policies.push(serde_json::json!({ "rules": all, "subjects": [h] }));
        }
        let subjects: Vec<serde_json::Value> = hosts.iter().map(|h| serde_json::json!({ "id": h, "usernames": [h] })).collect();
        serde_json::json!({
            "mode": "router",
            "listen": { "endpoints": [endpoint] },
            "connect": { "endpoints": [] },
            "scouting": { "multicast": { "enabled": false }, "gossip": { "enabled": false } },
            "timestamping": { "enabled": false },
            "transport": { "auth": { "usrpwd": { "dictionary_file": dictionary_file } } },
            "access_control": {
                "enabled": true,
                "default_permission": "deny",
                "rules": rules,
                "subjects": subjects,
                "policies": policies,
            },
        })
        .to_string()
    }

    /// A host daemon's session: a client of the orchestrator's router at `endpoint`, logged in as
    /// `name` with `key`, trying to connect for ever (the host is started before the run) and to
    /// reconnect when it loses it.
    pub fn host(endpoint: &str, name: &str, key: &str) -> String {
        serde_json::json!({
            "mode": "client",
            "connect": { "endpoints": [endpoint], "timeout_ms": -1, "exit_on_failure": false, "retry": { "period_init_ms": 250, "period_max_ms": 1000 } },
            "scouting": { "multicast": { "enabled": false }, "gossip": { "enabled": false } },
            "timestamping": { "enabled": false },
            "transport": { "auth": { "usrpwd": { "user": name, "password": key } } },
        })
        .to_string()
    }
}

/// What every testbed binary does first: log to stderr (its log file) with `filter`, or `BST_LOG`,
/// or `info`; and read its TOML configuration, naming the file in any error.
pub mod process {
    use std::path::Path;

    /// Raises this process's limit of open files as far as it may: to the kernel's ceiling
    /// (`fs.nr_open`) where the process is allowed to raise its hard limit (root), else its soft
    /// limit to its hard one. The world holds a couple of dozen iceoryx2 descriptors per buoy,
    /// more than the usual soft limit of 1,024 (and a hard limit of 20,000) allows for a thousand
    /// buoys. Children inherit the raised limits.
    pub fn raise_fd_limit() {
        use nix::sys::resource::{Resource, getrlimit, setrlimit};
        let ceiling = std::fs::read_to_string("/proc/sys/fs/nr_open").ok().and_then(|t| t.trim().parse::<u64>().ok());
        if let Ok((soft, hard)) = getrlimit(Resource::RLIMIT_NOFILE) {
            let raised = ceiling.filter(|c| *c > hard).is_some_and(|c| setrlimit(Resource::RLIMIT_NOFILE, c, c).is_ok());
            if !raised && soft < hard {
                let _ = setrlimit(Resource::RLIMIT_NOFILE, hard, hard);
            }
        }
    }

    /// Runs `start` (which starts threads: a zenoh session's runtime) on a short-lived thread that
    /// blocks SIGTERM, SIGINT and SIGCONT, so that every thread it starts inherits the mask and
    /// those signals always go to the caller, and waits for it. The process-wide signals of the
    /// tick protocol (a request to stop, the SIGCONT that ends a pause) must interrupt the thread
    /// that waits in [`super::WakeListener::wait`]; the kernel gives a process's signal to
    /// whichever thread does not block it, and a zenoh thread that took it would leave the wait to
    /// run out its slice (a second a shut-down). The caller itself blocks nothing meanwhile: a
    /// stop request while zenoh connects (which can take the run's whole start-up time) is taken
    /// at once.
    pub fn with_signals_for_this_thread<T: Send>(start: impl FnOnce() -> T + Send) -> T {
        use nix::sys::signal::{SigSet, SigmaskHow, Signal, pthread_sigmask};
        std::thread::scope(|scope| {
            let starter = scope.spawn(|| {
                let mut set = SigSet::empty();
                for signal in [Signal::SIGTERM, Signal::SIGINT, Signal::SIGCONT] {
                    set.add(signal);
                }
                // Fails only for an invalid argument; the threads would then merely take
                // signals as before.
                let _ = pthread_sigmask(SigmaskHow::SIG_BLOCK, Some(&set), None);
                start()
            });
            starter.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic))
        })
    }

    /// A mapping of this process whose pages are the file's own (never written: code, read-only
    /// data), from `/proc/self/smaps`.
    #[derive(Debug, Clone, PartialEq, Eq)]
    pub struct FilePages {
        pub start: usize,
        pub end: usize,
        pub resident_bytes: u64,
    }

    /// The mappings of `smaps` (the text of `/proc/<pid>/smaps`) that may be dropped from the
    /// process and faulted in again from the file with the same bytes: private, not writable,
    /// backed by a file, and none of their pages copied (`Anonymous: 0 kB`; a read-only segment
    /// that the loader relocated, such as `.data.rel.ro`, has copies and is left alone).
    pub fn pristine_file_mappings(smaps: &str) -> Vec<FilePages> {
        let mut found = Vec::new();
        let mut current: Option<(FilePages, bool)> = None;
        let finish = |m: Option<(FilePages, bool)>, found: &mut Vec<FilePages>| {
            if let Some((pages, true)) = m {
                found.push(pages);
            }
        };
        for line in smaps.lines() {
            let mut fields = line.split_whitespace();
            let Some(first) = fields.next() else { continue };
            if let Some((start, end)) = first.split_once('-').filter(|_| !first.ends_with(':')) {
                finish(current.take(), &mut found);
                let (Ok(start), Ok(end)) = (usize::from_str_radix(start, 16), usize::from_str_radix(end, 16)) else { continue };
                let perms = fields.next().unwrap_or("");
                let inode = fields.nth(2).unwrap_or("0");
                let path = fields.next().unwrap_or("");
                let candidate = perms.len() == 4
                    && perms.as_bytes()[0] == b'r'
                    && perms.as_bytes()[1] == b'-'
                    && perms.as_bytes()[3] == b'p'
                    && inode != "0"
                    && path.starts_with('/')
                    && fields.next().is_none();
                current = Some((FilePages { start, end, resident_bytes: 0 }, candidate));
                continue;
            }
            let Some((pages, candidate)) = current.as_mut() else { continue };
            let kib = fields.next().and_then(|v| v.parse::<u64>().ok());
            match (first, kib) {
                ("Rss:", Some(kib)) => pages.resident_bytes = kib * 1024,
                ("Anonymous:", Some(kib)) if kib > 0 => *candidate = false,
                ("Anonymous:", None) => *candidate = false,
                _ => {}
            }
        }
        finish(current.take(), &mut found);
        found
    }

    /// Gives back what start-up left this process holding and the steady state does not use,
    /// returning the resident bytes given back: the code and read-only data touched so far
    /// (dropped from its page tables: the next touch maps a page again from the page cache, a
    /// minor fault, so that what stays mapped is what the process goes on running; parsing a
    /// zenoh configuration alone is over a megabyte of code), the free memory inside `malloc`'s
    /// heaps, and the calling thread's stack below where it now is (to be called from the main
    /// thread, at the top of its loop). The code's memory is the page cache's, shared by every
    /// process of the binary: what changes there is what each one maps, its resident set.
    pub fn release_start_up_pages() -> u64 {
        let Ok(smaps) = std::fs::read_to_string("/proc/self/smaps") else { return 0 };
        let rss_before = resident_bytes();
        for m in pristine_file_mappings(&smaps) {
            // SAFETY: the range is one whole private, read-only file mapping of this process
            // with no page of its own (checked above): dropping its pages loses nothing, the
            // next access reads the same bytes from the file. Nothing unmaps it meanwhile: the
            // loader's mappings stay for the process's life.
            let _ = unsafe { dont_need(m.start, m.end) };
        }
        // SAFETY: glibc's own call (other C libraries have none); it only returns free memory
        // to the kernel.
        #[cfg(target_env = "gnu")]
        unsafe {
            libc::malloc_trim(0)
        };
        let here = 0u8;
        let sp = std::ptr::addr_of!(here) as usize;
        // 4 KiB on x86-64; 16 or 64 KiB on some ARM boards.
        // SAFETY: a query of a constant of the system.
        let page = usize::try_from(unsafe { libc::sysconf(libc::_SC_PAGESIZE) }).ok().filter(|p| p.is_power_of_two()).unwrap_or(4096);
        if let Some((start, cut)) = stack_of(&smaps, sp).and_then(|(start, _)| stack_below(start, sp, STACK_KEPT_BYTES, page)) {
            // SAFETY: anonymous stack pages below the live part of this thread's stack (nothing
            // of a thread lives below its stack pointer: x86-64 and AArch64 keep at most a
            // 128-byte red zone there, and a signal's handler runs after the call, not during
            // it): they read as zeros when next touched.
            let _ = unsafe { dont_need(start, cut) };
        }
        rss_before.saturating_sub(resident_bytes())
    }

    /// What is kept of the stack below where [`release_start_up_pages`] runs, for the calls to come.
    const STACK_KEPT_BYTES: usize = 64 * 1024;

    /// The pages of a stack that starts (its lowest address) at `start` that lie more than `keep`
    /// bytes below `sp`, whole pages of `page` bytes (a power of two): `[start, cut)`, if any.
    pub(crate) fn stack_below(start: usize, sp: usize, keep: usize, page: usize) -> Option<(usize, usize)> {
        let cut = sp.saturating_sub(keep) & !(page - 1);
        (cut > start).then_some((start, cut))
    }

    /// `madvise(MADV_DONTNEED)` over `[start, end)`.
    unsafe fn dont_need(start: usize, end: usize) -> nix::Result<()> {
        let Some(addr) = std::ptr::NonNull::new(start as *mut std::ffi::c_void) else { return Ok(()) };
        // SAFETY: the caller's.
        unsafe { nix::sys::mman::madvise(addr, end - start, nix::sys::mman::MmapAdvise::MADV_DONTNEED) }
    }

    /// The `[stack]` mapping of `smaps` if it holds `sp`: `(start, end)`.
    pub(crate) fn stack_of(smaps: &str, sp: usize) -> Option<(usize, usize)> {
        smaps.lines().filter(|l| l.ends_with("[stack]")).find_map(|l| {
            let (start, end) = l.split_whitespace().next()?.split_once('-')?;
            let (start, end) = (usize::from_str_radix(start, 16).ok()?, usize::from_str_radix(end, 16).ok()?);
            (start..end).contains(&sp).then_some((start, end))
        })
    }

    /// The resident set of process `pid` (`VmRSS`), KiB, if it could be read.
    pub fn resident_kib(pid: u32) -> Option<u64> {
        let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
        status.lines().find_map(|l| l.strip_prefix("VmRSS:")).and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
    }

    /// Whether process `pid` has finished exiting: each of its threads gone or a zombie (a
    /// thread releases its files, and with the last of them the process's file locks, before it
    /// becomes one). True for a process that does not exist.
    pub fn has_exited(pid: u32) -> bool {
        let Ok(tasks) = std::fs::read_dir(format!("/proc/{pid}/task")) else { return true };
        tasks.flatten().all(|task| ended(&task.path().join("stat")))
    }

    /// Whether the task of a `/proc/.../stat` file has ended: a zombie, dead, or gone.
    fn ended(stat: &Path) -> bool {
        std::fs::read_to_string(stat).map_or(true, |stat| matches!(state_of(&stat), Some('Z' | 'X')))
    }

    /// The state letter of a `/proc/.../stat` line (after the command's name, which may hold
    /// spaces and parentheses).
    pub(crate) fn state_of(stat: &str) -> Option<char> {
        stat.rsplit_once(')').and_then(|(_, rest)| rest.trim_start().chars().next())
    }

    /// Whether process `pid` is dying or gone: its main thread has ended (a zombie, kept as the
    /// process's leader until its last thread ends) or the process no longer exists.
    pub fn is_exiting(pid: u32) -> bool {
        ended(Path::new(&format!("/proc/{pid}/stat")))
    }

    /// For a process whose parent (`parent`, read at its start) may die before it: if the parent
    /// is dying, waits up to `timeout` until it has finished exiting; returns whether it has (or
    /// was not dying). A parent killed outright sends its children their death signal
    /// (`PR_SET_PDEATHSIG`) as its main thread ends, while its other threads may still hold its
    /// files and the locks that tell iceoryx2 its nodes are alive: what a child then cleans up of
    /// the dead must wait for them, or the parent's nodes are left behind as alive. (The parent's
    /// pid does not tell: the kernel first hands the child to another of the parent's threads.)
    pub fn wait_for_dead_parent(parent: u32, timeout: std::time::Duration) -> bool {
        if !is_exiting(parent) {
            return true;
        }
        let deadline = std::time::Instant::now() + timeout;
        while !has_exited(parent) {
            if std::time::Instant::now() >= deadline {
                return false;
            }
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        true
    }

    /// This process's resident set, bytes, 0 if unknown.
    pub fn resident_bytes() -> u64 {
        resident_kib(std::process::id()).map_or(0, |k| k * 1024)
    }

    /// CPU time this process has used so far, all threads, ns: what the run's figures of where
    /// a tick's time goes are made of (wall time on a busy machine includes waiting for a core).
    pub fn cpu_ns() -> u64 {
        use nix::time::{ClockId, clock_gettime};
        clock_gettime(ClockId::CLOCK_PROCESS_CPUTIME_ID).map(|t| t.tv_sec() as u64 * 1_000_000_000 + t.tv_nsec() as u64).unwrap_or(0)
    }

    pub fn init_logging(filter: Option<&str>) {
        raise_fd_limit();
        let filter = match filter {
            Some(f) => tracing_subscriber::EnvFilter::new(f),
            None => tracing_subscriber::EnvFilter::try_from_env("BST_LOG").unwrap_or_else(|_| "info".into()),
        };
        tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).with_ansi(false).init();
    }

    #[derive(Debug, thiserror::Error)]
    pub enum ConfigError {
        #[error("cannot read {path}: {source}")]
        Read { path: String, source: std::io::Error },
        #[error("{path}:{line}: {message}")]
        Parse { path: String, line: usize, message: String },
    }

    pub fn read_config<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, ConfigError> {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read { path: name.clone(), source })?;
        toml::from_str(&text).map_err(|e| ConfigError::Parse {
            path: name,
            line: e.span().map(|s| text[..s.start].matches('\n').count() + 1).unwrap_or(0),
            message: e.message().trim().to_owned(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Removes a test's iceoryx2 directory, even when an assertion fails.
    struct RemovedDir(std::path::PathBuf);
    impl Drop for RemovedDir {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }

    /// A test's own iceoryx2 run, `tag` naming it among the tests, in a directory of its own
    /// that goes with the guard.
    fn test_ipc(tag: &str) -> (IpcSettings, RemovedDir) {
        let run = format!("bst-link-{tag}-{}", std::process::id());
        let root = std::env::temp_dir().join(&run);
        (IpcSettings { prefix: "iox2_bst_".into(), run_id: run, root_dir: root.clone(), max_nodes: 4 }, RemovedDir(root))
    }

    /// Notifies `id` on the world's wake-up event from another node (another process's, here a
    /// thread's), 50 ms after the call: while the caller's wait blocks, whatever it waits with.
    fn notify_from_another_node<'scope>(s: &'scope std::thread::Scope<'scope, '_>, settings: &'scope IpcSettings, id: EventId) {
        s.spawn(move || {
            let other = Ipc::new(settings, "notifier").expect("node");
            let notifier = other.notifier(names::WORLD_WAKE).expect("notifier");
            std::thread::sleep(Duration::from_millis(50));
            notifier.notify_id(id).expect("notify");
        });
    }

    #[test]
    fn a_wait_returns_what_was_notified_and_nothing_once_its_time_is_up() {
        let (settings, _removed) = test_ipc("test");
        {
            let ipc = Ipc::new(&settings, "waiter").expect("node");
            let listener = ipc.listener(names::WORLD_WAKE).expect("listener");
            let notifier = ipc.notifier(names::WORLD_WAKE).expect("notifier");
            assert_eq!(listener.wait(&ipc, Duration::from_millis(20)).expect("wait"), Vec::<EventId>::new());
            notifier.notify_id(EventId::new(3)).expect("notify");
            assert_eq!(listener.wait(&ipc, Duration::from_secs(60)).expect("wait"), vec![EventId::new(3)]);
            // Several notifications before the wait: every id, at once; then none is left over.
            notifier.notify_id(EventId::new(1)).expect("notify");
            notifier.notify_id(EventId::new(2)).expect("notify");
            let mut ids = listener.wait(&ipc, Duration::from_secs(60)).expect("wait");
            ids.sort_by_key(|id| id.as_value());
            assert_eq!(ids, vec![EventId::new(1), EventId::new(2)]);
            assert_eq!(listener.drain().expect("drain"), Vec::<EventId>::new());
            // From another process's node (here a thread's), while the wait blocks.
            let late = std::thread::scope(|s| {
                notify_from_another_node(s, &settings, EventId::new(2));
                listener.wait(&ipc, Duration::from_secs(60)).expect("wait")
            });
            assert_eq!(late, vec![EventId::new(2)]);
        }
    }

    /// The futex trigger (`futex`) under the protocol's own pattern, a wake-up answered by a
    /// wake-up, thousands of times between two nodes (each its own mapping of the events' shared
    /// memory, as two processes have): a wake-up lost anywhere leaves one side waiting, and its
    /// wait comes back empty (the bound only keeps a failure from hanging the suite).
    #[test]
    fn no_wake_up_is_lost_in_thousands_of_wake_ups_answered_by_wake_ups() {
        let (settings, _removed) = test_ipc("pingpong");
        const ROUNDS: usize = 5_000;
        let bound = Duration::from_secs(20);
        let a = Ipc::new(&settings, "a").expect("node");
        let to_a = a.listener("ping/a").expect("listener");
        let answered = std::thread::scope(|s| {
            let (ready, b_is_ready) = std::sync::mpsc::channel();
            let settings = &settings;
            let b_side = s.spawn(move || {
                let b = Ipc::new(settings, "b").expect("node");
                let to_b = b.listener("ping/b").expect("listener");
                let b_to_a = b.notifier("ping/a").expect("notifier");
                ready.send(()).expect("ready");
                for round in 0..ROUNDS {
                    let ids = to_b.wait(&b, bound).expect("wait");
                    assert_eq!(ids, vec![EventId::new(round % 3)], "round {round}: b's wake-up");
                    b_to_a.notify_id(EventId::new((round + 1) % 3)).expect("notify");
                }
            });
            b_is_ready.recv().expect("b ready");
            let a_to_b = a.notifier("ping/b").expect("notifier");
            let mut answered = 0;
            for round in 0..ROUNDS {
                a_to_b.notify_id(EventId::new(round % 3)).expect("notify");
                if to_a.wait(&a, bound).expect("wait") != vec![EventId::new((round + 1) % 3)] {
                    break;
                }
                answered += 1;
            }
            b_side.join().expect("b");
            answered
        });
        assert_eq!(answered, ROUNDS, "a wake-up was lost after {answered} rounds");
    }

    /// "Blocking, never polling": a wait that nothing wakes sleeps, so its thread takes next to
    /// no CPU for it however long it lasts (a trigger that looked again and again would take a
    /// good part of the wait's time in CPU, even on a machine loaded enough to give it a tenth).
    /// And iceoryx2's untimed wait on the same trigger returns what a later notify sent.
    #[test]
    fn a_wait_that_nothing_wakes_sleeps_and_an_untimed_wait_is_woken() {
        fn thread_cpu() -> Duration {
            let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
            // SAFETY: a valid timespec for the call.
            assert_eq!(unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) }, 0);
            Duration::new(ts.tv_sec as u64, ts.tv_nsec as u32)
        }
        let (settings, _removed) = test_ipc("sleep");
        let ipc = Ipc::new(&settings, "sleeper").expect("node");
        let listener = ipc.listener(names::WORLD_WAKE).expect("listener");
        let notifier = ipc.notifier(names::WORLD_WAKE).expect("notifier");
        // Woken once and drained, so that the trigger has a past to compare with.
        notifier.notify_id(EventId::new(1)).expect("notify");
        assert_eq!(listener.wait(&ipc, Duration::from_secs(60)).expect("wait"), vec![EventId::new(1)]);
        let before = thread_cpu();
        assert_eq!(listener.wait(&ipc, Duration::from_millis(500)).expect("wait"), Vec::<EventId>::new());
        let spent = thread_cpu() - before;
        assert!(spent < Duration::from_millis(25), "a 500 ms wait with nothing to wake it took {spent:?} of CPU");
        let woken = std::thread::scope(|s| {
            notify_from_another_node(s, &settings, EventId::new(2));
            let mut ids = Vec::new();
            listener.listener.blocking_wait(|e| ids.push(e.id)).expect("blocking wait");
            ids
        });
        assert_eq!(woken, vec![EventId::new(2)]);
    }

    #[test]
    fn threads_started_for_zenoh_leave_the_protocols_signals_to_the_caller() {
        use nix::sys::signal::{SigSet, SigmaskHow, Signal, pthread_sigmask};
        fn blocked() -> SigSet {
            let mut mask = SigSet::empty();
            pthread_sigmask(SigmaskHow::SIG_BLOCK, None, Some(&mut mask)).expect("mask");
            mask
        }
        let caller = std::thread::current().id();
        let (started, on_the_caller) = process::with_signals_for_this_thread(|| {
            (std::thread::spawn(blocked).join().expect("thread"), std::thread::current().id() == caller)
        });
        let after = blocked();
        // Not on the caller's thread: the caller can take a stop request while zenoh connects.
        assert!(!on_the_caller, "started on the caller's thread");
        for signal in [Signal::SIGTERM, Signal::SIGINT, Signal::SIGCONT] {
            assert!(started.contains(signal), "{signal:?} not blocked in a thread started inside");
            assert!(!after.contains(signal), "{signal:?} blocked in the caller");
        }
    }

    #[test]
    fn a_node_frame_up_to_its_limit_arrives_whole_and_a_larger_one_is_refused_by_name() {
        let (settings, _removed) = test_ipc("frame");
        let ipc = Ipc::new(&settings, "framer").expect("node");
        let service = names::sensors("b7");
        let tx = ipc.publisher(&service).expect("publisher");
        let rx = ipc.subscriber(&service).expect("subscriber");
        for len in [0, 1, 4096, 4097, NODE_FRAME_MAX_BYTES] {
            let frame: Vec<u8> = (0..len).map(|i| (i * 7 + len) as u8).collect();
            tx.send_bytes(&frame).expect("send");
            assert_eq!(rx.try_recv_bytes().expect("receive").as_deref(), Some(&frame[..]), "a frame of {len} bytes");
        }
        match tx.send_bytes(&vec![0; NODE_FRAME_MAX_BYTES + 1]) {
            Err(LinkError::FrameTooLarge { service: named, bytes, max_bytes }) => {
                assert_eq!((named.as_str(), bytes, max_bytes), (service.as_str(), NODE_FRAME_MAX_BYTES + 1, NODE_FRAME_MAX_BYTES));
            }
            other => panic!("a frame over the limit: {other:?}"),
        }
        assert_eq!(rx.try_recv_bytes().expect("receive"), None, "nothing of the refused frame arrives");
        // A shared service's frames (a tick's whole radio frame) grow as they must.
        let shared = ipc.publisher(names::RADIO_FRAMES).expect("publisher");
        let shared_rx = ipc.subscriber(names::RADIO_FRAMES).expect("subscriber");
        let big = vec![5u8; 3 * NODE_FRAME_MAX_BYTES];
        shared.send_bytes(&big).expect("send");
        assert_eq!(shared_rx.try_recv_bytes().expect("receive"), Some(big));
    }

    const SMAPS: &str = "\
00400000-00452000 r-xp 00000000 08:02 173521      /usr/bin/agent
Size:                328 kB
Rss:                 300 kB
Anonymous:             0 kB
VmFlags: rd ex mr mw me dw
00652000-00653000 r--p 00052000 08:02 173521      /usr/bin/agent
Size:                  4 kB
Rss:                   4 kB
Anonymous:             4 kB
00653000-00654000 rw-p 00053000 08:02 173521      /usr/bin/agent
Rss:                   4 kB
Anonymous:             0 kB
00e03000-00e24000 rw-p 00000000 00:00 0           [heap]
Rss:                 132 kB
Anonymous:           132 kB
7f1c00000000-7f1c00021000 r--p 00000000 08:02 5001 /usr/lib/locale/locale-archive
Rss:                  64 kB
Anonymous:             0 kB
7f1c10000000-7f1c10001000 r--s 00000000 00:1a 77  /dev/shm/iox2_segment
Rss:                   4 kB
Anonymous:             0 kB
7f1c20000000-7f1c20008000 r-xp 00000000 08:02 9001 /opt/old/lib.so (deleted)
Rss:                  32 kB
Anonymous:             0 kB
7f1c30000000-7f1c30002000 r-xp 00000000 00:00 0
Rss:                   8 kB
Anonymous:             0 kB
7ffd4a2b0000-7ffd4a2d1000 rw-p 00000000 00:00 0   [stack]
Rss:                  24 kB
Anonymous:            24 kB
";

    #[test]
    fn only_read_only_private_file_mappings_with_no_copied_page_may_be_dropped() {
        let found = process::pristine_file_mappings(SMAPS);
        assert_eq!(
            found,
            vec![
                process::FilePages { start: 0x400000, end: 0x452000, resident_bytes: 300 * 1024 },
                process::FilePages { start: 0x7f1c00000000, end: 0x7f1c00021000, resident_bytes: 64 * 1024 },
            ],
            "code and a read-only file; not the relocated read-only data, the writable data, the heap, \
             a shared mapping, a deleted file, anonymous code or the stack"
        );
        // A block without its `Anonymous:` line cannot be shown pristine.
        assert_eq!(process::pristine_file_mappings("00400000-00452000 r-xp 00000000 08:02 1 /bin/x\nRss: 8 kB\nAnonymous: x kB\n"), vec![]);
        for garbage in ["", "\n\n", "zz-yy r-xp 0 0 1 /x\nAnonymous: 0 kB", "Rss: 4 kB\nAnonymous: 0 kB\n", "00400000-00452000\n"] {
            assert_eq!(process::pristine_file_mappings(garbage), vec![], "{garbage:?}");
        }
    }

    #[test]
    fn only_the_stack_well_below_where_it_runs_is_given_back() {
        assert_eq!(process::stack_of(SMAPS, 0x7ffd4a2c0010), Some((0x7ffd4a2b0000, 0x7ffd4a2d1000)));
        assert_eq!(process::stack_of(SMAPS, 0x7ffd4a2d1000), None, "past its end");
        assert_eq!(process::stack_of(SMAPS, 0x7ffd4a2affff), None, "below its start");
        assert_eq!(process::stack_of(SMAPS, 0x00e03000), None, "the heap is not the stack");
        // Whole pages, `keep` bytes and the rest of the current page below `sp` kept.
        let page = 0x1000;
        assert_eq!(process::stack_below(0x10000, 0x40123, 0x1000, page), Some((0x10000, 0x3f000)));
        assert_eq!(process::stack_below(0x10000, 0x41000, 0x1000, page), Some((0x10000, 0x40000)));
        assert_eq!(process::stack_below(0x10000, 0x11fff, 0x1000, page), None, "less than a page to give");
        assert_eq!(process::stack_below(0x10000, 0x12000, 0x1000, page), Some((0x10000, 0x11000)));
        assert_eq!(process::stack_below(0x10000, 0x10800, 0x10000, page), None, "sp within what is kept");
        assert_eq!(process::stack_below(0, 0x800, 0x10000, page), None, "no underflow");
        // With 16 KiB pages (some ARM boards): the cut falls to a whole page.
        assert_eq!(process::stack_below(0x10000, 0x47fff, 0x1000, 0x4000), Some((0x10000, 0x44000)));
    }

    #[test]
    fn the_resident_set_is_read_in_bytes() {
        let rollup = std::fs::read_to_string("/proc/self/smaps_rollup").expect("smaps_rollup");
        let kib: u64 = rollup.lines().find_map(|l| l.strip_prefix("Rss:")).and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok()).expect("Rss");
        let bytes = process::resident_bytes();
        // Read moments apart: the same within a quarter.
        assert!(bytes * 4 > kib * 1024 * 3 && bytes * 3 < kib * 1024 * 4, "VmRSS {bytes} B, smaps_rollup {kib} KiB");
    }

    #[test]
    fn a_process_has_exited_once_it_is_a_zombie_or_gone_not_while_it_runs() {
        assert_eq!(process::state_of("42 (sleep) S 1 42 42 0"), Some('S'));
        // A command's name may hold spaces and parentheses: the state follows the last one.
        assert_eq!(process::state_of("42 (a) b (c)) Z 1 42"), Some('Z'));
        assert_eq!(process::state_of("no state"), None);
        let mut child = std::process::Command::new("/bin/sleep").arg("30").spawn().expect("sleep");
        /// Kills and reaps the child, even when an assertion fails.
        struct Reaped<'a>(&'a mut std::process::Child);
        impl Drop for Reaped<'_> {
            fn drop(&mut self) {
                let _ = self.0.kill();
                let _ = self.0.wait();
            }
        }
        let pid = child.id();
        let guard = Reaped(&mut child);
        assert!(!process::has_exited(pid), "a sleeping process");
        nix::sys::signal::kill(nix::unistd::Pid::from_raw(pid as i32), nix::sys::signal::Signal::SIGKILL).expect("kill");
        // Not reaped yet: a zombie, which holds no file any more.
        let zombie = |pid: u32| std::fs::read_to_string(format!("/proc/{pid}/stat")).ok().and_then(|s| process::state_of(&s)) == Some('Z');
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
        while !zombie(pid) {
            assert!(std::time::Instant::now() < deadline, "the child never became a zombie");
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        assert!(process::has_exited(pid), "a zombie");
        assert!(process::is_exiting(pid), "a zombie");
        assert!(process::wait_for_dead_parent(pid, std::time::Duration::ZERO), "a zombie has finished exiting");
        drop(guard);
        assert!(process::has_exited(pid) && process::is_exiting(pid), "a process reaped");
        // A process whose main thread runs is neither, even with other threads running: nothing
        // to wait for.
        let me = std::process::id();
        let other = std::thread::spawn(|| std::thread::sleep(std::time::Duration::from_millis(200)));
        assert!(!process::is_exiting(me) && !process::has_exited(me));
        assert!(process::wait_for_dead_parent(me, std::time::Duration::ZERO));
        other.join().expect("thread");
    }

    #[test]
    fn a_process_whose_main_thread_has_ended_is_waited_for_until_its_last_thread_ends() {
        use nix::unistd::{ForkResult, fork};
        // A child whose main thread ends while another runs on: what a parent killed outright
        // looks like to its children for a moment.
        // SAFETY: the child only starts a thread and ends threads; it never returns here.
        let child = match unsafe { fork() }.expect("fork") {
            ForkResult::Child => {
                std::thread::spawn(|| std::thread::sleep(std::time::Duration::from_millis(500)));
                // SAFETY: ends this thread only; the process ends with its last thread.
                unsafe { libc::syscall(libc::SYS_exit, 0) };
                unreachable!("the thread has ended");
            }
            ForkResult::Parent { child } => child,
        };
        /// Reaps the child, even when an assertion fails.
        struct Reaped(nix::unistd::Pid);
        impl Drop for Reaped {
            fn drop(&mut self) {
                let _ = nix::sys::signal::kill(self.0, nix::sys::signal::Signal::SIGKILL);
                let _ = nix::sys::wait::waitpid(self.0, None);
            }
        }
        let _reaped = Reaped(child);
        let pid = child.as_raw() as u32;
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
        while !process::is_exiting(pid) {
            assert!(std::time::Instant::now() < deadline, "the child's main thread never ended");
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        assert!(!process::has_exited(pid), "its other thread runs on");
        assert!(!process::wait_for_dead_parent(pid, std::time::Duration::from_millis(50)), "not finished within 50 ms");
        assert!(process::wait_for_dead_parent(pid, std::time::Duration::from_secs(60)), "finished once its last thread ended");
        assert!(process::has_exited(pid));
    }

    #[test]
    fn what_start_up_held_is_given_back_and_the_code_runs_on() {
        // The code this test binary has run so far, now dropped from its page tables, must come
        // back as it was: the same results from the same functions, computed again after.
        let digest = |n: u64| (0..n).fold(0xcbf2_9ce4_8422_2325u64, |h, i| (h ^ i).wrapping_mul(0x100_0000_01b3));
        let before = (digest(10_000), format!("{:?}", std::collections::BTreeMap::from([(1, "one"), (2, "two")])));
        let resident = process::resident_bytes();
        assert!(resident > 0, "VmRSS read");
        let released = process::release_start_up_pages();
        assert!(released > 0, "nothing given back of {resident} resident bytes");
        assert!(process::resident_bytes() < resident, "the resident set did not fall");
        let after = (digest(10_000), format!("{:?}", std::collections::BTreeMap::from([(1, "one"), (2, "two")])));
        assert_eq!(before, after);
        // A second call finds (nearly) nothing more to give, and breaks nothing either.
        process::release_start_up_pages();
        assert_eq!(digest(10_000), before.0);
    }
}
