//! What the command line may change of a scenario's run, checked before anything starts.

use std::path::PathBuf;

use serde::Serialize;

/// Command-line overrides of the scenario.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    pub out: PathBuf,
    pub seed: Option<u64>,
    pub until_s: Option<f64>,
    pub realtime: Option<f64>,
    pub progress: bool,
    /// Write into a non-empty output directory that no run made.
    pub force: bool,
    /// The recording level, over the scenario's `[run] record`.
    pub record: Option<swarm_scenario::RecordLevel>,
    /// Serve the run live over the Foxglove WebSocket protocol on this `host:port`.
    pub live: Option<String>,
    pub hardware: Hardware,
    /// The scenario's fields this run set (`radio.loss=0.1`, `orchestrator run --set`), told
    /// in its summary.
    pub settings: Vec<String>,
}

/// What the agents run on.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Hardware {
    /// The tick protocol over iceoryx2: lockstep, deterministic.
    #[default]
    Iceoryx2,
    /// The field build: NMEA 0183 and the motor controller's protocol on pseudo-terminals, on the
    /// wall clock (`docs/field-build.md`).
    Serial,
}

impl RunOptions {
    /// The options a run can honour, or what is wrong with them (before anything is started).
    pub fn check(&self) -> anyhow::Result<()> {
        if let Some(u) = self.until_s {
            anyhow::ensure!(u > 0.0 && u.is_finite(), "--until must be a positive number of simulated seconds, got {u}");
        }
        if let Some(f) = self.realtime {
            anyhow::ensure!(f > 0.0 && f.is_finite(), "--realtime must be a positive factor, got {f}");
        }
        // The serial lines' baud rates, the motor controller's watchdog and the agent's own clock
        // are the wall clock's: the field build runs at real time or not at all.
        if self.hardware == Hardware::Serial {
            anyhow::ensure!(
                self.realtime == Some(1.0),
                "--hardware serial runs the field build on the wall clock, as on the water: give --realtime 1{}",
                self.realtime.map(|f| format!(" (not {f})")).unwrap_or_default()
            );
        }
        Ok(())
    }
}
