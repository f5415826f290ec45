//! Every message the testbed's processes exchange, behind one `encode` and one `decode`.
//!
//! A frame is `b"BS"`, the protocol version, a one-byte message kind, then the postcard body. A
//! frame from another version or of another kind is an error that says so, never garbage.
//!
//! Two families travel here:
//! - the buoys' radio traffic over zenoh (`Beacon`, `Mission`), as on the water;
//! - the emulation's own traffic over iceoryx2: the buoy's hardware link (`SensorFrame`,
//!   `ActuatorFrame`) and the tick protocol between world, radio emulator and recorder.

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::area::{SpeedRule, TargetSpec};
use crate::geodesy::LatLon;

pub const MAGIC: [u8; 2] = *b"BS";
pub const VERSION: u8 = 3;

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum WireError {
    #[error("not a testbed message (no magic)")]
    NotAMessage,
    #[error("message of protocol version {0}; this build speaks version {VERSION}")]
    Version(u8),
    #[error("expected a {expected} message, got kind {got}")]
    Kind { expected: &'static str, got: u8 },
    #[error("malformed {kind} message: {reason}")]
    Malformed { kind: &'static str, reason: String },
}

/// A message type and its one-byte kind.
pub trait Message: Serialize + DeserializeOwned {
    const KIND: u8;
    const NAME: &'static str;

    /// Checks the values of a message that decoded: one that fails is malformed.
    fn check(&self) -> Result<(), String> {
        Ok(())
    }
}

pub fn encode<M: Message>(msg: &M) -> Vec<u8> {
    let mut out = vec![MAGIC[0], MAGIC[1], VERSION, M::KIND];
    postcard::to_io(msg, &mut out).expect("writing to a Vec cannot fail");
    out
}

pub fn decode<M: Message>(bytes: &[u8]) -> Result<M, WireError> {
    if bytes.len() < 4 || bytes[..2] != MAGIC {
        return Err(WireError::NotAMessage);
    }
    if bytes[2] != VERSION {
        return Err(WireError::Version(bytes[2]));
    }
    if bytes[3] != M::KIND {
        return Err(WireError::Kind { expected: M::NAME, got: bytes[3] });
    }
    let (msg, rest): (M, _) = postcard::take_from_bytes(&bytes[4..]).map_err(|e| WireError::Malformed { kind: M::NAME, reason: e.to_string() })?;
    if !rest.is_empty() {
        return Err(WireError::Malformed { kind: M::NAME, reason: format!("{} bytes after the message", rest.len()) });
    }
    msg.check().map_err(|reason| WireError::Malformed { kind: M::NAME, reason })?;
    Ok(msg)
}

/// What a node declares of each radio message it sends, on its hardware link: the first eight
/// bytes of SHA-256 over the key and the payload. The radio emulator accepts from a node exactly
/// the messages it declared, so that nothing else put in its name is ever relayed for it.
pub fn digest(key: &str, payload: &[u8]) -> u64 {
    use sha2::Digest;
    let mut h = sha2::Sha256::new();
    h.update(key.as_bytes());
    h.update([0]);
    h.update(payload);
    u64::from_le_bytes(h.finalize()[..8].try_into().expect("SHA-256 has 32 bytes"))
}

fn finite(field: &str, values: &[f64]) -> Result<(), String> {
    if values.iter().all(|v| v.is_finite()) { Ok(()) } else { Err(format!("{field} is not finite: {values:?}")) }
}

fn on_earth(p: &LatLon) -> Result<(), String> {
    finite("position", &[p.lat_deg, p.lon_deg])?;
    if (-90.0..=90.0).contains(&p.lat_deg) && (-180.0..=180.0).contains(&p.lon_deg) { Ok(()) } else { Err(format!("position ({}, {}) is not on Earth", p.lat_deg, p.lon_deg)) }
}

/// The kind byte of a frame, to dispatch on before decoding.
pub fn kind_of(bytes: &[u8]) -> Option<u8> {
    (bytes.len() >= 4 && bytes[..2] == MAGIC && bytes[2] == VERSION).then(|| bytes[3])
}

macro_rules! message {
    ($ty:ty, $kind:expr) => {
        impl Message for $ty {
            const KIND: u8 = $kind;
            const NAME: &'static str = stringify!($ty);
        }
    };
}

/// The tick number of a node's "ready" answer, before the first tick.
pub const READY_TICK: u64 = u64::MAX;

/// Simulated time: nanoseconds since the run started.
pub type SimNanos = u64;

pub fn secs(t: SimNanos) -> f64 {
    t as f64 * 1e-9
}

pub fn nanos(t_s: f64) -> SimNanos {
    (t_s * 1e9).round() as SimNanos
}

/// The two buoy designs of the paper.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BuoyClass {
    V1,
    V2,
}

impl BuoyClass {
    pub fn name(self) -> &'static str {
        match self {
            BuoyClass::V1 => "v1",
            BuoyClass::V2 => "v2",
        }
    }
}

// ---- Radio traffic (zenoh) ----

/// A buoy's periodic broadcast on `swarm/beacon`, every buoy's key: the sender is `id`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Beacon {
    pub id: u32,
    pub class: BuoyClass,
    pub seq: u64,
    /// Sender's clock when sent.
    pub t_ns: SimNanos,
    /// Its own estimated position (from GPS).
    pub position: LatLon,
    /// Its estimated velocity, east/north, m/s.
    pub velocity_mps: [f64; 2],
}

impl Message for Beacon {
    const KIND: u8 = 1;
    const NAME: &'static str = "Beacon";
    fn check(&self) -> Result<(), String> {
        on_earth(&self.position)?;
        finite("velocity_mps", &self.velocity_mps)
    }
}

/// What a mission tells the buoys to do.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum MissionMode {
    /// Spread over the target area and track it (the paper's control law).
    #[default]
    Cover,
    /// Hold station where each buoy was when the order arrived.
    Hold,
    /// Return to each buoy's launch point (its first GPS fix) and hold there.
    Recall,
    /// Thrusters off.
    Stop,
}

impl MissionMode {
    /// Its name in a recording: `cover`, `hold`, `recall`, `stop`.
    pub fn name(self) -> &'static str {
        match self {
            MissionMode::Cover => "cover",
            MissionMode::Hold => "hold",
            MissionMode::Recall => "recall",
            MissionMode::Stop => "stop",
        }
    }
}

/// The ground station's command on `swarm/mission`; the newest `seq` wins.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Mission {
    pub seq: u64,
    /// Datum of the mission's local east/north frame.
    pub origin: LatLon,
    pub target: TargetSpec,
    /// `N` in the control law's `a_R = 0.38 sqrt(S/N)`.
    pub swarm_size: u32,
    pub speed_rule: SpeedRule,
    /// Mission time zero (the area's `t = 0`), on the swarm's clock.
    pub start_ns: SimNanos,
    /// What the buoys do: cover the area, or what the operator has told them instead.
    pub mode: MissionMode,
    /// When the ground station sent this copy, on the swarm's clock: signed with the rest, so a
    /// captured mission goes stale.
    pub issued_ns: SimNanos,
}

impl Message for Mission {
    const KIND: u8 = 2;
    const NAME: &'static str = "Mission";
    fn check(&self) -> Result<(), String> {
        on_earth(&self.origin)?;
        if self.swarm_size == 0 {
            return Err("swarm_size is 0".into());
        }
        self.target.check().map_err(|e| format!("target: {e}"))
    }
}

// ---- The buoy's hardware link (iceoryx2), one pair of services per buoy ----

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum FixQuality {
    NoFix,
    Fix2D,
    Fix3D,
}

impl FixQuality {
    /// Its name in a recording: `no_fix`, `fix_2d`, `fix_3d`.
    pub fn name(self) -> &'static str {
        match self {
            FixQuality::NoFix => "no_fix",
            FixQuality::Fix2D => "fix_2d",
            FixQuality::Fix3D => "fix_3d",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GpsFix {
    pub position: LatLon,
    pub quality: FixQuality,
    /// When the receiver measured it.
    pub t_ns: SimNanos,
    /// Doppler velocity over ground, east/north, m/s.
    pub velocity_mps: [f64; 2],
}

/// World to buoy, once a tick: the clock, and whatever sensors have to say.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SensorFrame {
    pub tick: u64,
    pub t_ns: SimNanos,
    pub gps: Option<GpsFix>,
    /// Compass heading, radians counter-clockwise from east.
    pub heading_rad: Option<f64>,
    pub battery_fraction: f64,
    /// Lockstep only: the radio messages delivered to this node for this tick, by `wire::digest`
    /// of (key, payload), in delivery order. The node processes a tick only once it holds them
    /// all; whatever else it heard was never delivered by the radio (an impostor's).
    pub radio_delivered: Vec<u64>,
}
message!(SensorFrame, 10);

/// What a buoy reports each tick, besides its commands: for the recording only.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Telemetry {
    pub estimate_m: Option<[f64; 2]>,
    pub desired_velocity_mps: [f64; 2],
    pub neighbours: u32,
    /// Distinct buoys ever heard from.
    pub neighbours_heard: u32,
    pub beacons_received: u64,
    pub mission_seq: Option<u64>,
    /// Radio messages dropped since start, by reason.
    pub rejected: crate::rejection::Rejections,
    /// CPU time the buoy's software has used since it started, ns (its load).
    #[serde(default)]
    pub cpu_ns: u64,
}

/// Buoy to world, once a tick: the answer that lets the world advance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ActuatorFrame {
    pub tick: u64,
    /// Thruster commands, each in [-1, 1].
    pub thrusters: [f64; 3],
    /// Lockstep only: the radio messages this node sent during the tick, by [`digest`], in order.
    pub radio_sent: Vec<u64>,
    pub telemetry: Telemetry,
    /// The ground station only (the world ignores a buoy's): the operator's faults, from the end
    /// of this tick.
    pub faults: Vec<Fault>,
}

/// A fault the operator injects (`orchestrator ctl`), acting from the end of the tick the ground
/// station sent it with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Fault {
    /// The buoy's node is down from the next tick (its process is then killed).
    Kill { id: u32 },
    /// As `Kill`, and a new process of the buoy joins at `rejoin_tick` (the world waits for it).
    Restart { id: u32, rejoin_tick: u64 },
    /// The buoy's GPS gives no fix for `seconds`.
    GpsOutage { id: u32, seconds: f64 },
    /// The radio is jammed within `radius_m` of `center_m` for `seconds`.
    Jam { seconds: f64, center_m: [f64; 2], radius_m: f64 },
    /// The radio nodes are split into `groups` for `seconds`.
    Partition { groups: Vec<Vec<String>>, seconds: f64 },
}
message!(ActuatorFrame, 11);

// ---- Tick protocol between world, radio emulator and recorder (iceoryx2) ----

/// One buoy's ground truth at a tick.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TruthState {
    pub position_m: [f64; 2],
    pub velocity_mps: [f64; 2],
    pub heading_rad: f64,
    pub yaw_rate_rad_s: f64,
}

/// What the environment did to one buoy at a tick: why it drifted.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Disturbance {
    pub wind_mps: [f64; 2],
    /// Water velocity at the buoy (current and wind drift).
    pub current_mps: [f64; 2],
    /// Error of the GPS fix delivered this tick, if one was.
    pub gps_error_m: Option<[f64; 2]>,
    pub gps_outage: bool,
    pub battery_fraction: f64,
    pub battery_empty: bool,
    /// It has run aground on the site's shore.
    pub grounded: bool,
    /// The hull's heave, m above the mean surface: a wave follower's, the surface's elevation
    /// under it (0 on a flat sea).
    pub heave_m: f64,
    /// The surface's slope under the hull along the waves (rise over run): the hull's tilt.
    pub surface_slope: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BuoyTick {
    pub id: u32,
    pub truth: TruthState,
    pub disturbance: Disturbance,
    pub alive: bool,
    pub sensors: Option<SensorFrame>,
    pub actuators: Option<ActuatorFrame>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NodeStatus {
    pub name: String,
    /// The radio messages it declared sending during the tick, by [`digest`], in order.
    pub radio_sent: Vec<u64>,
    pub alive: bool,
}

/// World to radio emulator and recorder, after every live node answered tick `tick`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WorldFrame {
    pub tick: u64,
    pub t_ns: SimNanos,
    pub buoys: Vec<BuoyTick>,
    /// Every radio node: buoys by index, then the stations.
    pub nodes: Vec<NodeStatus>,
    /// Nodes (by index) declared failed at this tick, and why.
    pub failures: Vec<(u32, String)>,
    /// The operator's faults taken at this tick (the radio emulator applies jams and partitions
    /// from this tick's time).
    pub faults: Vec<Fault>,
    /// Wall-clock time the world spent in its models for the previous tick (sensors and
    /// dynamics), for the benchmark; not part of the truth.
    pub model_wall_ns: u64,
    /// CPU time the world process has used so far, ns.
    pub cpu_ns: u64,
}
message!(WorldFrame, 20);

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Fate {
    /// Delivered to the node at this time (the radio's exact time, before the tick).
    Delivered(SimNanos),
    OutOfRange,
    /// Lost to a shadowing fade.
    Shadowed,
    /// Lost in a burst (the link's Gilbert-Elliott chain in its bad state).
    Burst,
    /// Lost to another transmission on air (or the receiver's own).
    Collision,
    /// The sender never got the channel.
    ChannelBusy,
    Jammed,
    Partition,
    /// Lost at random (independent loss, or a weak link).
    Lost,
    /// The receiver had failed.
    ReceiverDown,
    /// Heard again through a relay, and suppressed.
    Duplicate,
}

impl Fate {
    pub fn name(&self) -> &'static str {
        match self {
            Fate::Delivered(_) => "delivered",
            Fate::OutOfRange => "out_of_range",
            Fate::Shadowed => "shadowed",
            Fate::Burst => "burst",
            Fate::Collision => "collision",
            Fate::ChannelBusy => "channel_busy",
            Fate::Jammed => "jammed",
            Fate::Partition => "partition",
            Fate::Lost => "lost",
            Fate::ReceiverDown => "receiver_down",
            Fate::Duplicate => "duplicate",
        }
    }
}

/// One transmission to one receiver.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Reception {
    /// Index of the receiving node (buoys by index, then the stations, as in `WorldFrame`).
    pub receiver: u32,
    pub distance_m: f64,
    pub fate: Fate,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Transmission {
    /// Index of the transmitting node.
    pub sender: u32,
    /// Key expression as the origin put it, `swarm/beacon`.
    pub key: String,
    pub bytes: u32,
    /// The tick's time: when the node handed it to its radio.
    pub sent_ns: SimNanos,
    /// On air.
    pub start_ns: SimNanos,
    pub end_ns: SimNanos,
    /// A mesh relay: the node whose message this repeats, and the hop count.
    pub relay_of: Option<u32>,
    pub hops: u32,
    /// The receivers within the link model's reach, in index order.
    pub receptions: Vec<Reception>,
    /// Live nodes beyond its reach: out of range, not listed one by one.
    pub out_of_range: u32,
}

/// Radio emulator to world and recorder, once it has accounted for tick `tick`'s traffic and
/// delivered what is due at `tick + 1`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RadioFrame {
    pub tick: u64,
    /// Wall-clock time the emulator spent on this tick (link model and deliveries), for the
    /// benchmark; not part of the truth.
    pub work_wall_ns: u64,
    /// CPU time the emulator process has used so far (every thread, zenoh's included), ns.
    pub cpu_ns: u64,
    /// Messages delivered to each radio node (by index) due at `tick + 1`, by `wire::digest`, in
    /// delivery order.
    pub delivered: Vec<Vec<u64>>,
    pub transmissions: Vec<Transmission>,
    /// Messages the emulator refused during the tick: never relayed, never counted as sent.
    pub rejected: Vec<Refused>,
}
message!(RadioFrame, 21);

/// A message that reached the radio emulator where it should not have.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Refused {
    /// The node whose namespace it came in (by index), if it is one of the run's.
    pub node: Option<u32>,
    /// The key it was put on, as the emulator heard it.
    pub key: String,
    pub bytes: u32,
    pub why: crate::rejection::Rejection,
}

/// Orchestrator to world.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Control {
    /// A buoy process has exited: stop waiting for it.
    NodeDied { id: u32, reason: String },
}
message!(Control, 30);

// ---- Beyond one host: the bridge and the host daemons' control plane (zenoh) ----

/// World to one remote host's bridge, once a tick: the sensor frames of that host's live buoys,
/// by node index, in index order. One message per host per tick, however many buoys it runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HostSensors {
    pub tick: u64,
    pub frames: Vec<(u32, SensorFrame)>,
}
message!(HostSensors, 40);

/// A remote host's bridge to the world: its buoys' answers (and "ready"s), by node index, as many
/// as were in when it sent them (normally every one of the tick's).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HostAnswers {
    pub frames: Vec<(u32, ActuatorFrame)>,
}
message!(HostAnswers, 41);

/// A host daemon (`orchestrator host`) to the orchestrator.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum HostReport {
    /// The host is free and offers itself to a run: its cores and how many agents it can run.
    Offer { name: String, cpus: u32, max_buoys: u64 },
    /// It has started the run's agents.
    Started { run: String },
    /// It cannot take the run (its capacity, a file it cannot write): the run fails its buoys.
    Refused { run: String, reason: String },
    /// One of its agents' processes exited.
    Died { run: String, id: u32, reason: String },
    /// It has stopped every agent of the run and removed its files.
    Stopped { run: String },
}
message!(HostReport, 42);

/// The orchestrator to one host daemon.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum HostOrder {
    Assign(Assignment),
    /// Kill the buoy's process (the operator's kill, once the world has moved on).
    Kill {
        run: String,
        id: u32,
    },
    /// Kill it and start a new process of it, with the same configuration.
    Restart {
        run: String,
        id: u32,
    },
    /// The run is over: stop its agents and clean up.
    Stop {
        run: String,
    },
}
impl Message for HostOrder {
    const KIND: u8 = 43;
    const NAME: &'static str = "HostOrder";
    fn check(&self) -> Result<(), String> {
        match self {
            HostOrder::Assign(a) => a.check(),
            _ => Ok(()),
        }
    }
}

/// What a host runs for one run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Assignment {
    pub run: String,
    /// The radio emulator's TCP port, on the address the host joined at.
    pub radio_port: u16,
    /// Radio nodes of the run: sizes the host's own iceoryx2 services as the world's.
    pub max_nodes: u32,
    /// How long the agents may take to come up, and how long a bridge holds a tick's answers
    /// for one that is late, s.
    pub startup_s: f64,
    pub grace_s: f64,
    pub agents: Vec<AgentAssignment>,
}

/// One buoy of an [`Assignment`]: its configuration file without the `[hardware]` section (the
/// host's own) and its radio log-in.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AgentAssignment {
    pub id: u32,
    pub node: String,
    pub config: String,
    pub password: String,
}

impl Message for Assignment {
    const KIND: u8 = 44;
    const NAME: &'static str = "Assignment";
    fn check(&self) -> Result<(), String> {
        finite("startup_s and grace_s", &[self.startup_s, self.grace_s])?;
        if self.startup_s <= 0.0 || self.grace_s <= 0.0 {
            return Err("startup_s and grace_s must be positive".into());
        }
        // Node names become file names on the host: nothing but the run's own shape.
        for a in &self.agents {
            if a.node != format!("b{}", a.id) || a.id >= self.max_nodes {
                return Err(format!("agent {} named {:?}: not a buoy of this run", a.id, a.node));
            }
        }
        if !self.run.chars().all(|c| c.is_ascii_alphanumeric() || c == '-') || self.run.is_empty() {
            return Err(format!("run id {:?}", self.run));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests;
