//! iceoryx2 for the tick protocol: a run's settings, each process's node, and typed publishers,
//! subscribers and events of wire frames.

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

use crate::{LinkError, futex, ipc_err, names};

/// Where a run's iceoryx2 resources live, and how large its services are. Written by the
/// orchestrator into every process's configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IpcSettings {
    /// Prefix of every file the run's iceoryx2 creates (in /dev/shm and under `root_dir`):
    /// [`run_prefix`] of its id.
    pub prefix: String,
    /// Prefix of every service name of the run, so that runs never share a service.
    pub run_id: String,
    /// Directory of node and service descriptions.
    pub root_dir: PathBuf,
    /// Radio nodes of the run (buoys and the ground station): sizes the shared services.
    pub max_nodes: usize,
}

/// The prefix of every file iceoryx2 makes for run `run_id`: its shared memory at the top of
/// `/dev/shm`, its descriptions under the run's root directory, and the node counter iceoryx2
/// keeps for each prefix (`*.global_mgmt`, which it never removes: [`IpcSettings::remove_run_files`]
/// does). Named for the run, so that two runs on one machine, or a suite beside a run, each see
/// and clean only their own.
pub fn run_prefix(run_id: &str) -> String {
    format!("iox2_{run_id}_")
}

/// Where iceoryx2 puts shared memory on this system.
const SHM_DIR: &str = "/dev/shm";

impl IpcSettings {
    /// The settings of a `World` stepped inside another process (the pre-flight's rehearsal, a
    /// test), which opens no port: they name nothing that exists.
    pub fn unused(max_nodes: usize) -> Self {
        Self { prefix: "unused_".into(), run_id: "unused".into(), root_dir: "/nonexistent".into(), max_nodes }
    }

    /// A run's settings: its id, its root directory of descriptions, its fleet's size; its
    /// files' prefix from its id ([`run_prefix`]).
    pub fn for_run(run_id: &str, root_dir: PathBuf, max_nodes: usize) -> Self {
        Self { prefix: run_prefix(run_id), run_id: run_id.to_owned(), root_dir, max_nodes }
    }

    /// This run's files at the top of `/dev/shm`.
    pub fn run_files(&self) -> Vec<PathBuf> {
        run_files(&self.prefix)
    }

    /// Removes this run's files at the top of `/dev/shm`, once no process of the run has a node
    /// left (what is left then is iceoryx2's node counter, and whatever a killed process left):
    /// how many it removed.
    pub fn remove_run_files(&self) -> usize {
        self.run_files().iter().filter(|p| std::fs::remove_file(p).is_ok()).count()
    }

    pub fn config(&self) -> Result<Config, LinkError> {
        let mut config = Config::default();
        config.global.prefix = FileName::new(self.prefix.as_bytes()).map_err(|e| ipc_err(format!("prefix {:?}", self.prefix), e))?;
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
    pub(crate) listener: Listener<futex::Service>,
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
        let node =
            NodeBuilder::new().name(&node_name).config(&config).signal_handling_mode(SignalHandlingMode::HandleTerminationRequests).create::<futex::Service>().map_err(|e| ipc_err("node", e))?;
        // In front of the handler the node installed: a stop request that sticks.
        crate::process::catch_termination().map_err(|e| ipc_err("termination handler", e))?;
        Ok(Self { node, settings: settings.clone() })
    }

    pub fn settings(&self) -> &IpcSettings {
        &self.settings
    }

    /// True once SIGTERM or SIGINT has been received, in every thread from then on, whatever
    /// signal came after it (`process::termination_requested`; iceoryx2's own record, which
    /// keeps only the last signal, is read too, for one that came before the node's handler
    /// was put behind ours).
    pub fn terminated(&self) -> bool {
        static TERMINATED: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);
        if TERMINATED.load(std::sync::atomic::Ordering::Relaxed) || crate::process::termination_requested() {
            return true;
        }
        // Read as `Node::wait` reads it but without its `nanosleep`, a system call at every wait.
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
        let (strategy, initial, max_bytes) =
            if name.starts_with(names::NODE_PREFIX) { (AllocationStrategy::Static, NODE_FRAME_MAX_BYTES, Some(NODE_FRAME_MAX_BYTES)) } else { (AllocationStrategy::PowerOfTwo, 4096, None) };
        let publisher =
            self.pubsub(name)?.publisher_builder().initial_max_slice_len(initial).allocation_strategy(strategy).max_loaned_samples(2).create().map_err(|e| ipc_err(format!("publisher {name}"), e))?;
        Ok(Tx { publisher, name: name.to_owned(), max_bytes })
    }

    pub fn subscriber(&self, name: &str) -> Result<Rx, LinkError> {
        let subscriber = self.pubsub(name)?.subscriber_builder().create().map_err(|e| ipc_err(format!("subscriber {name}"), e))?;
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

/// The files at the top of `/dev/shm` whose names begin with `prefix`.
pub fn run_files(prefix: &str) -> Vec<PathBuf> {
    let mut out: Vec<PathBuf> = std::fs::read_dir(SHM_DIR).into_iter().flatten().flatten().filter(|e| e.file_name().to_string_lossy().starts_with(prefix)).map(|e| e.path()).collect();
    out.sort();
    out
}
