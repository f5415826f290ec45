//! The other hosts of a run (`[hosts]`): which buoys each runs, what it is told, and the key
//! they log in with.

use swarm_core::wire::{AgentAssignment, Assignment};
use swarm_scenario::Loaded;

/// A remote host in a run: its name and its buoys, by node index and name.
#[derive(Debug, Clone)]
pub struct RemoteHost {
    pub name: String,
    pub nodes: Vec<(u32, String)>,
}

/// A remote host of the run, with its buoys and its assignment.
pub struct PlannedHost {
    pub remote: RemoteHost,
    pub assignment: Assignment,
}

/// The assignment of `host`'s buoys in a run.
pub fn assignment(run: &str, radio_port: u16, max_nodes: usize, startup_s: f64, grace_s: f64, agents: Vec<AgentAssignment>) -> Assignment {
    Assignment { run: run.to_owned(), radio_port, max_nodes: max_nodes as u32, startup_s, grace_s, agents }
}

/// The key a run's hosts log in with, when it has any (`remote`): the scenario's
/// (`[hosts] key_file`), or one made for this run; and whether it was made.
pub fn host_key(scenario: &Loaded, remote: bool) -> anyhow::Result<Option<(String, bool)>> {
    Ok(match (remote, scenario.host_key()?) {
        (false, _) => None,
        (true, Some(key)) => Some((key, false)),
        (true, None) => {
            use rand::RngCore;
            let mut b = [0u8; 16];
            rand::rng().fill_bytes(&mut b);
            Some((swarm_core::auth::to_hex(&b), true))
        }
    })
}
