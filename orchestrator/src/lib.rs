//! The orchestrator: emulated runs end to end, and the commands around them. `main.rs` only
//! calls [`commands`].
//!
//! Its modules stand on floors, each using only those below it: the table is ARCHITECTURE.md's
//! ("The orchestrator's floors"), which `tests/tests/house.rs` reads and checks.

pub mod commands;
pub mod degrade;
pub mod expect;
pub mod hosts;
pub mod operator;
pub mod plan;
pub mod preflight;
pub mod replay;
pub mod run;
pub mod runtime;
