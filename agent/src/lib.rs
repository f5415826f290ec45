//! The buoy's software: its behaviour (from `buoy-behaviour`, transport-free, so that the
//! analysis's ideal model runs the very same control law) on its hardware and radio.
//!
//! - [`control`], [`buoy`], [`thrust`]: the behaviour, re-exported from `buoy-behaviour`;
//! - [`hal`]: the hardware trait and its emulated backend;
//! - [`radio`]: the zenoh radio node;
//! - [`run`]: the binary's main loop.

pub use buoy_behaviour::{buoy, control, thrust};

pub mod config;
pub mod hal;
pub mod radio;

use std::time::Duration;

use swarm_core::auth::{self, Rejection};
use tracing::{debug, info, warn};

use crate::buoy::{Buoy, BuoyParams, CycleInput, Incoming};
use crate::config::{AgentConfig, HardwareConfig};
use crate::hal::{Emulated, Hardware};
use crate::radio::Radio;

/// The buoy's main loop: until its hardware says to stop.
pub fn run(config: &AgentConfig) -> anyhow::Result<()> {
    let keys = config.security.keys().map_err(|(field, e)| anyhow::anyhow!("{field}: {e}"))?;
    let beacon_key = format!("swarm/beacon/{}", config.id);
    let fault = injected_fault(config.id);
    if fault == Some(Fault::HangBeforeJoin) {
        warn!("fault injected: hanging before joining");
        loop {
            std::thread::sleep(Duration::from_secs(3600));
        }
    }
    let mut radio = Radio::open(&config.zenoh_config, "swarm/**", &beacon_key)?;
    if fault == Some(Fault::ExitWhileJoining) {
        warn!("fault injected: exiting while joining, its radio up and its hardware not");
        std::process::exit(3);
    }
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
        mission_max_age_s: config.security.mission_max_age_s,
        hull: config.hull,
    });
    info!(class = config.class.name(), "buoy up");
    while let Some(cycle) = hardware.next_cycle()? {
        let span = tracing::info_span!("cycle", tick = cycle.tick);
        let _guard = span.enter();
        let heard = radio.take(cycle.radio_delivered, Duration::from_secs(60))?;
        for _ in 0..radio.take_impostors() {
            buoy.reject(Rejection::NotAuthorised);
        }
        let mut inbox = Vec::with_capacity(heard.len());
        for (key, bytes) in heard {
            match open(&key, &bytes, &keys) {
                Ok(msg) => inbox.push(msg),
                Err(why) => {
                    debug!(key, bytes = bytes.len(), reason = why.name(), "dropped a radio message");
                    buoy.reject(why);
                }
            }
        }
        let mission_before = buoy.mission().map(|m| m.seq);
        let out = buoy.cycle(CycleInput { t_ns: cycle.t_ns, gps: cycle.gps, heading_rad: cycle.heading_rad }, inbox);
        if buoy.mission().map(|m| m.seq) != mission_before {
            info!(seq = ?buoy.mission().map(|m| m.seq), "new mission");
        }
        if let Some(beacon) = &out.beacon {
            radio.send(&beacon_key, auth::seal_beacon(beacon, &keys.swarm))?;
        }
        hardware.command(out.thrusters, radio.take_sent(), &out.telemetry)?;
    }
    info!("shutting down");
    Ok(())
}

/// Faults the test suite injects into one buoy's start, named in `BST_INJECT_AGENT_FAULT` as
/// `b<id>:<fault>`: what a broken build or a buoy that browns out at power-on does. Nothing else
/// reads the variable, and a buoy on the water never has it set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fault {
    /// `hang-before-join`: never opens its radio or its hardware.
    HangBeforeJoin,
    /// `exit-while-joining`: opens its radio, then exits (status 3) before its hardware is up.
    ExitWhileJoining,
}

fn injected_fault(id: u32) -> Option<Fault> {
    let spec = std::env::var("BST_INJECT_AGENT_FAULT").ok()?;
    let (node, fault) = spec.split_once(':')?;
    (node == format!("b{id}")).then_some(())?;
    match fault {
        "hang-before-join" => Some(Fault::HangBeforeJoin),
        "exit-while-joining" => Some(Fault::ExitWhileJoining),
        _ => None,
    }
}

/// A received radio message, authenticated and decoded; a beacon must be on its own sender's key.
pub fn open(key: &str, bytes: &[u8], keys: &auth::Keys) -> Result<Incoming, Rejection> {
    match auth::open(bytes, keys)? {
        auth::Opened::Mission(m) if key == "swarm/mission" => Ok(Incoming::Mission(m)),
        auth::Opened::Beacon(b) if key.strip_prefix("swarm/beacon/") == Some(b.id.to_string().as_str()) => Ok(Incoming::Beacon(b)),
        _ => Err(Rejection::NotAuthorised),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use swarm_core::wire::{Beacon, BuoyClass};
    use swarm_core::LatLon;

    fn keys() -> auth::Keys {
        auth::Keys { swarm: auth::SwarmKey::from_bytes([7; 32]), missions: auth::MissionSigner::from_seed([8; 32]).verifier() }
    }

    /// A beacon from a buoy with the swarm's key (a faulty GPS, a bug in a new firmware) that
    /// authenticates but carries a position that is not a number: dropped as malformed, before
    /// it can reach the control law as NaN thrust.
    #[test]
    fn an_authentic_beacon_with_a_non_finite_position_is_dropped_as_malformed() {
        let keys = keys();
        let good = Beacon { id: 3, class: BuoyClass::V1, seq: 0, t_ns: 0, position: LatLon { lat_deg: 1.34, lon_deg: 103.93 }, velocity_mps: [0.0; 2] };
        assert!(matches!(open("swarm/beacon/3", &auth::seal_beacon(&good, &keys.swarm), &keys), Ok(Incoming::Beacon(_))));
        for bad in [
            Beacon { position: LatLon { lat_deg: f64::NAN, lon_deg: 103.93 }, ..good.clone() },
            Beacon { position: LatLon { lat_deg: 1.34, lon_deg: f64::NEG_INFINITY }, ..good.clone() },
            Beacon { velocity_mps: [f64::INFINITY, 0.0], ..good.clone() },
        ] {
            let sealed = auth::seal_beacon(&bad, &keys.swarm);
            assert_eq!(open("swarm/beacon/3", &sealed, &keys).unwrap_err(), Rejection::Malformed, "{bad:?}");
        }
        // On its own key only: b3's beacon on b4's key is another's name.
        assert_eq!(open("swarm/beacon/4", &auth::seal_beacon(&good, &keys.swarm), &keys).unwrap_err(), Rejection::NotAuthorised);
    }
}
