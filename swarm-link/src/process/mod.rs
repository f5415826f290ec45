//! What every testbed process shares of its own running: its limits ([`raise_fd_limit`]), which
//! thread takes its signals ([`with_signals_for_this_thread`]), its memory ([`release_start_up_pages`],
//! [`resident_kib`]) and CPU time ([`cpu_ns`]), whether another has exited ([`has_exited`],
//! [`wait_for_dead_parent`]), and what it does first ([`init_logging`], [`read_config`]).

mod exit;
mod limits;
mod memory;
mod setup;
mod signals;
mod usage;

pub use exit::{has_exited, is_exiting, wait_for_dead_parent};
pub use limits::raise_fd_limit;
pub use memory::{FilePages, pristine_file_mappings, release_start_up_pages, return_free_heap};
pub use setup::{ConfigError, init_logging, read_config};
pub use signals::{catch_termination, termination_requested, with_signals_for_this_thread};
pub use usage::{cpu_ns, resident_bytes, resident_kib};

#[cfg(test)]
mod tests;
