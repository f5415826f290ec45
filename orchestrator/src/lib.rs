//! The orchestrator: scenario files, the ideal model and its sweeps, the coverage metrics, and
//! the emulated run (`run`): process supervision, the ground station and the recording.
//! `main.rs` only parses arguments and calls in here.

pub mod bench;
pub mod degrade;
pub mod expect;
pub mod fit;
pub mod ideal;
pub mod launch;
pub mod metrics;
pub mod outdir;
pub mod recorder;
pub mod replay;
pub mod response;
pub mod run;
pub mod scenario;
pub mod sweep;
