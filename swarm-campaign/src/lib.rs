//! Campaigns: hundreds of runs as one experiment. A campaign file names a base scenario, axes of
//! values for its fields and seeds ([`file`]); each point is an ordinary `orchestrator run` of
//! the base with its settings into a folder of its own ([`point`]), on this machine
//! ([`local`]) or as a Slurm job array ([`slurm`]); a point done is never run again, a point
//! that fails is tried again and then reported; [`collect`] gathers the points into one table,
//! plots and fitted responses, and judges the campaign's expectations.

pub mod collect;
pub mod file;
pub mod local;
pub mod point;
pub mod slurm;
