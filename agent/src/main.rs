use std::path::PathBuf;

use clap::Parser;

/// The buoy's software: reads its configuration and runs until its hardware says to stop.
#[derive(Parser)]
#[command(version)]
struct Cli {
    /// The buoy's configuration file (TOML).
    config: PathBuf,
}

fn main() {
    swarm_link::zenoh_config::use_small_runtime();
    let cli = Cli::parse();
    let config = match agent::config::AgentConfig::load(&cli.config) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("agent: {e}");
            std::process::exit(2);
        }
    };
    swarm_link::process::init_logging(Some(config.log.as_deref().unwrap_or("info")));
    let span = tracing::info_span!("buoy", id = config.id);
    let _guard = span.enter();
    if let Err(e) = agent::run(&config) {
        tracing::error!("{e:#}");
        std::process::exit(1);
    }
}
