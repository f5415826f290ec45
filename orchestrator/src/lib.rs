//! The orchestrator: the emulated run (`run`: configuration, keys, process supervision, the
//! ground station and the recording), the checks of its expectations, degradation reports and
//! benchmarks. The scenario format and the analysis are crates of their own, re-exported here as
//! [`scenario`] and [`ideal`], [`metrics`], [`sweep`], [`fit`], [`response`]. `main.rs` only
//! parses arguments and calls in here.

pub mod bench;
pub mod degrade;
pub mod expect;
pub mod hosts;
pub mod launch;
pub mod live;
pub mod operator;
pub mod outdir;
pub mod preflight;
pub mod record;
pub mod recorder;
pub mod replay;
pub mod run;
