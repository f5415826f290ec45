//! `orchestrator host --join ENDPOINT`: this machine offered to runs over several hosts.

use std::path::PathBuf;

use anyhow::Context;

#[derive(clap::Args)]
pub(super) struct HostArgs {
    /// The orchestrator's endpoint, `tcp/ADDR:PORT`.
    #[arg(long, value_name = "ENDPOINT")]
    join: String,
    /// This host's name in the scenario's `[hosts] remote` (default: the machine's name).
    #[arg(long)]
    name: Option<String>,
    /// Where each run's configuration and logs go (default: runs/host-NAME).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Serve one run, then exit.
    #[arg(long)]
    once: bool,
    /// The key to log in with: the one the run prints while it waits for its hosts (or
    /// BST_HOST_KEY).
    #[arg(long, conflicts_with = "key_file")]
    key: Option<String>,
    /// A file holding the key (the scenario's `[hosts] key_file`).
    #[arg(long)]
    key_file: Option<PathBuf>,
    /// Offer to run at most this many agents (default: what the machine can).
    #[arg(long)]
    max_buoys: Option<u64>,
    /// While not yet in the orchestrator's router (not running yet, or a wrong key), say so
    /// every this many seconds.
    #[arg(long, value_name = "S", default_value_t = 30.0)]
    remind_s: f64,
}

pub(super) fn host(args: HostArgs) -> anyhow::Result<()> {
    let HostArgs { join, name, out, once, key, key_file, max_buoys, remind_s } = args;
    let key = match (key, key_file) {
        (Some(key), _) => key,
        (None, Some(file)) => std::fs::read_to_string(&file).with_context(|| format!("cannot read {}", file.display()))?.trim().to_owned(),
        (None, None) => std::env::var("BST_HOST_KEY").map_err(|_| anyhow::anyhow!("give the key the run prints while it waits for its hosts: --key KEY, --key-file FILE or BST_HOST_KEY"))?,
    };
    anyhow::ensure!(remind_s.is_finite() && remind_s > 0.0, "--remind-s {remind_s}: a positive number of seconds");
    swarm_link::process::init_logging(None);
    let name = name.unwrap_or_else(crate::hosts::daemon::machine_name);
    let out = out.unwrap_or_else(|| crate::hosts::daemon::default_out(&name));
    let remind = std::time::Duration::from_secs_f64(remind_s.max(0.1));
    crate::hosts::daemon::serve(&crate::hosts::daemon::HostOptions { join, name, out, once, key, max_buoys, remind })
}
