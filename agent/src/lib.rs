//! The buoy's software. The control law lives here so that the buoy binary and the orchestrator's
//! ideal simulation run the very same code.
//!
//! - [`control`]: the paper's cooperative control law;
//! - [`buoy`]: the behaviour, one cycle at a time (neighbour table, mission, beacons);
//! - [`thrust`]: desired velocity to three thruster commands;
//! - [`hal`]: the hardware trait and its emulated backend;
//! - [`radio`]: the zenoh radio node;
//! - [`run`]: the binary's main loop.

pub mod buoy;
pub mod config;
pub mod control;
pub mod hal;
pub mod radio;
pub mod thrust;

use std::time::Duration;

use swarm_core::wire::{self, Beacon, Mission};
use tracing::{info, warn};

use crate::buoy::{Buoy, BuoyParams, CycleInput, Incoming};
use crate::config::{AgentConfig, HardwareConfig};
use crate::hal::{Emulated, Hardware};
use crate::radio::Radio;

/// The buoy's main loop: until its hardware says to stop.
pub fn run(config: &AgentConfig) -> anyhow::Result<()> {
    let mut radio = Radio::open(&config.zenoh_config, "swarm/**")?;
    let mut hardware: Box<dyn Hardware> = match &config.hardware {
        HardwareConfig::Iceoryx2 { ipc, node } => Box::new(Emulated::open(ipc, node, config.id as usize)?),
    };
    let mut buoy = Buoy::new(BuoyParams {
        id: config.id,
        class: config.class,
        max_speed_mps: config.max_speed_mps,
        control_period_s: 1.0 / config.control_hz,
        beacon_period_s: 1.0 / config.beacon_hz,
        neighbour_expiry_s: config.neighbour_expiry_s,
        hull: config.hull,
    });
    let beacon_key = format!("swarm/beacon/{}", config.id);
    info!(class = config.class.name(), "buoy up");
    while let Some(cycle) = hardware.next_cycle()? {
        let span = tracing::info_span!("cycle", tick = cycle.tick);
        let _guard = span.enter();
        let heard = radio.take(cycle.radio_delivered, Duration::from_secs(60))?;
        let inbox = heard.into_iter().filter_map(|(key, bytes)| decode(&key, &bytes)).collect();
        let mission_before = buoy.mission().map(|m| m.seq);
        let out = buoy.cycle(CycleInput { t_ns: cycle.t_ns, gps: cycle.gps, heading_rad: cycle.heading_rad }, inbox);
        if buoy.mission().map(|m| m.seq) != mission_before {
            info!(seq = ?buoy.mission().map(|m| m.seq), "new mission");
        }
        if let Some(beacon) = &out.beacon {
            radio.send(&beacon_key, wire::encode(beacon))?;
        }
        hardware.command(out.thrusters, radio.sent(), &out.telemetry)?;
    }
    info!("shutting down");
    Ok(())
}

fn decode(key: &str, bytes: &[u8]) -> Option<Incoming> {
    let decoded = match wire::kind_of(bytes) {
        Some(k) if k == <Beacon as wire::Message>::KIND => wire::decode::<Beacon>(bytes).map(Incoming::Beacon),
        Some(k) if k == <Mission as wire::Message>::KIND => wire::decode::<Mission>(bytes).map(Incoming::Mission),
        _ => {
            warn!(key, "ignoring a radio message the buoy does not understand");
            return None;
        }
    };
    decoded.map_err(|e| warn!(key, "ignoring a malformed radio message: {e}")).ok()
}
