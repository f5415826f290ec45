use std::path::PathBuf;

use anyhow::Context;
use clap::Parser;

/// The radio emulator of one emulated run: the only path between the buoys' zenoh sessions.
#[derive(Parser)]
#[command(version)]
struct Cli {
    /// The emulator's configuration (TOML, written by the orchestrator).
    config: PathBuf,
}

fn main() {
    let cli = Cli::parse();
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::try_from_env("BST_LOG").unwrap_or_else(|_| "info".into()))
        .with_writer(std::io::stderr)
        .with_ansi(false)
        .init();
    let result = std::fs::read_to_string(&cli.config)
        .with_context(|| format!("cannot read {}", cli.config.display()))
        .and_then(|text| toml::from_str(&text).with_context(|| format!("{}", cli.config.display())))
        .and_then(radio_emu::run);
    if let Err(e) = result {
        tracing::error!("{e:#}");
        std::process::exit(1);
    }
}
