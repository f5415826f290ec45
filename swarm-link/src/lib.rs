//! The testbed's transports, in one place so that every process names and sizes them alike.
//!
//! - iceoryx2 (shared memory, one host): the buoys' emulated hardware and the tick protocol.
//!   Every service of a run is named under the run's id and described under the run's own root
//!   directory, so two runs on one machine never see each other.
//! - zenoh: only the session configurations (as JSON5 text); the sessions themselves belong to
//!   the processes that open them.
//!
//! Every payload is a `swarm_core::wire` frame; no call site names the codec.
//!
//! Its files: `ipc` (a run's [`IpcSettings`], each process's [`Ipc`] node and its typed ports),
//! [`futex`] (the events' futex trigger), [`names`] (the tick protocol's services),
//! [`host_keys`] and [`host_config`] (the hosts' control plane), [`zenoh_config`] (the radio's
//! sessions), [`process`] (what every process shares of its own running).

pub mod futex;
pub mod host_config;
pub mod host_keys;
mod ipc;
pub mod names;
pub mod process;
pub mod zenoh_config;

pub use ipc::{EventId, Ipc, IpcSettings, NODE_FRAME_MAX_BYTES, Rx, Tx, Wake, WakeListener, control_event, radio_event, run_files, run_prefix};

use swarm_core::wire;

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

pub(crate) fn ipc_err(what: impl Into<String>, e: impl std::fmt::Debug) -> LinkError {
    LinkError::Ipc { what: what.into(), detail: format!("{e:?}") }
}

#[cfg(test)]
mod tests;
