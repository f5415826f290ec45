//! The orchestrator: scenario files, the ideal model and its sweeps, the coverage metrics.
//! `main.rs` only parses arguments and calls in here.

pub mod bench;
pub mod fit;
pub mod ideal;
pub mod metrics;
pub mod response;
pub mod scenario;
pub mod sweep;
