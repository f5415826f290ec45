use std::path::PathBuf;

use clap::Parser;

/// The world process: ground truth and clock of one emulated run.
#[derive(Parser)]
#[command(version)]
struct Cli {
    /// The world's configuration (TOML, written by the orchestrator).
    config: PathBuf,
}

fn main() {
    let cli = Cli::parse();
    swarm_link::process::init_logging(None);
    let result = swarm_link::process::read_config(&cli.config).map_err(anyhow::Error::from).and_then(world::run);
    match result {
        Ok(world::Ending::Completed) => {}
        Ok(world::Ending::Terminated) => std::process::exit(3),
        Err(e) => {
            tracing::error!("{e:#}");
            std::process::exit(1);
        }
    }
}
