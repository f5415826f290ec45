use std::path::PathBuf;

use clap::Parser;

/// The radio emulator of one emulated run: the only path between the buoys' zenoh sessions.
#[derive(Parser)]
#[command(version)]
struct Cli {
    /// The emulator's configuration (TOML, written by the orchestrator).
    config: PathBuf,
}

fn main() {
    swarm_link::zenoh_config::use_small_runtime();
    let cli = Cli::parse();
    swarm_link::process::init_logging(None);
    let result = swarm_link::process::read_config(&cli.config).map_err(anyhow::Error::from).and_then(radio_emu::run);
    if let Err(e) = result {
        tracing::error!("{e:#}");
        std::process::exit(1);
    }
}
