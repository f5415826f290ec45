//! The radio emulator: the only path between the radio nodes' zenoh sessions.
//!
//! Every node's session is a client of this process's zenoh router, inside its own namespace
//! `emu/<node>`. The emulator hears everything a node puts as `emu/<node>/swarm/...`, decides each
//! other node's fate with the link model (`radio-model`) at the true positions of the tick, and
//! republishes a delivered message as `emu/<receiver>/swarm/...` when it is due. No node hears
//! another any other way: scouting and gossip are off. What the router hears is sorted in
//! `heard`; the tick's loop is `relay`; what becomes of each transmission, and when a delivery is
//! due, is `channel`, apart from zenoh.
//!
//! In lockstep it accounts for every message of a tick before the world may advance: the world's
//! frame says how many messages each node has sent, and the emulator waits for exactly those.

mod channel;
mod heard;
mod relay;

pub use relay::run;

use radio_model::LinkConfig;
use serde::{Deserialize, Serialize};
use swarm_link::IpcSettings;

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
