//! The orchestrator: emulated runs end to end, and the commands around them. `main.rs` only
//! calls [`commands`].
//!
//! Its modules stand on floors, each using only those below it (`tests/tests/house.rs` checks):
//!
//! | floor | modules | what they are |
//! |---|---|---|
//! | 0 | [`runtime`] | a run's directories, private files, output directory and processes, knowing nothing of scenarios |
//! | 1 | [`plan`], [`live`] | the plan of a run (fleet, missions, every process's configuration); the live view (the recording's format and reader are `swarm-record`'s) |
//! | 2 | [`recorder`], [`operator`], [`replay`], [`preflight`], [`hosts`] | the recording's writer and running sums; the operator's console and socket; the ideal replay; the pre-flight check; runs over several hosts |
//! | 3 | [`expect`] | the scenario's expectations, checked against the recorder |
//! | 4 | [`run`], [`calibrate`] | one emulated run, as its phases; the world's models fitted to logs |
//! | 5 | [`degrade`], [`bench`], [`compare`] | what is made of many runs; a trial beside its emulation |
//! | 6 | [`commands`] | the command line |

pub mod bench;
pub mod calibrate;
pub mod compare;
pub mod commands;
pub mod degrade;
pub mod expect;
pub mod hosts;
pub mod live;
pub mod operator;
pub mod plan;
pub mod preflight;
pub mod recorder;
pub mod replay;
pub mod run;
pub mod runtime;
