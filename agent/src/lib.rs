//! The buoy's software: its behaviour (from `buoy-behaviour`, transport-free, so that the
//! analysis's ideal model runs the very same control law) on its hardware and radio.
//!
//! - [`hal`]: the hardware trait and its emulated backend;
//! - [`field`]: the field backend, NMEA 0183 and the motor controller over serial lines;
//! - [`field_log`]: the buoy's own log, the recording's format, bounded and safe on power loss;
//! - [`radio`]: the zenoh radio node;
//! - [`run`]: the binary's main loop.

pub mod config;
pub mod field;
pub mod field_log;
mod field_view;
pub mod hal;
pub mod radio;

use std::time::Duration;

use swarm_core::auth;
use swarm_core::rejection::Rejection;
use tracing::{debug, info, warn};

use crate::config::{AgentConfig, HardwareConfig};
use crate::field::Serial;
use crate::field_log::{Channel, FieldLog, When};
use crate::hal::{Emulated, Hardware};
use crate::radio::Radio;
use buoy_behaviour::buoy::{Buoy, CycleInput, Incoming};

/// The buoy's main loop: until its hardware says to stop.
pub fn run(config: &AgentConfig) -> anyhow::Result<()> {
    let keys = config.security.keys().map_err(|(field, e)| anyhow::anyhow!("{field}: {e}"))?;
    let beacon_key = BEACON_KEY;
    let fault = injected_fault(config.id);
    if fault == Some(Fault::HangBeforeJoin) {
        warn!("fault injected: hanging before joining");
        loop {
            std::thread::sleep(Duration::from_secs(3600));
        }
    }
    let mut radio = Radio::open(&config.zenoh_config, &[BEACON_KEY, MISSION_KEY])?;
    if fault == Some(Fault::ExitWhileJoining) {
        warn!("fault injected: exiting while joining, its radio up and its hardware not");
        std::process::exit(3);
    }
    let (log, log_writer, mut view) = open_field_log(config)?;
    let mut hardware: Box<dyn Hardware> = match &config.hardware {
        HardwareConfig::Iceoryx2 { ipc, node } => Box::new(Emulated::open(ipc, node, config.id as usize)?),
        HardwareConfig::Serial { nmea, motor, open_timeout_s, start_unix_ns } => {
            Box::new(Serial::open(nmea, motor, config.control_hz, Duration::from_secs_f64(*open_timeout_s), *start_unix_ns, log.clone())?)
        }
    };
    let mut buoy = Buoy::new(config.buoy_params());
    info!(class = config.class.name(), "buoy up");
    let mut started = false;
    while let Some(cycle) = hardware.next_cycle()? {
        let span = tracing::debug_span!("cycle", tick = cycle.tick);
        let _guard = span.enter();
        let Some(heard) = radio.take_unless(cycle.radio_delivered.as_deref(), DELIVERY_WAIT, swarm_link::process::termination_requested)? else { break };
        // Heard in its name, but never delivered by the radio: another session with its log-in.
        for _ in 0..heard.undelivered {
            buoy.reject(Rejection::NotAuthorised);
        }
        let inbox = take_heard(heard.messages, config.id, &keys, &mut buoy, log.as_ref(), cycle.t_ns);
        let mission_before = buoy.mission().map(|m| m.seq);
        let out = buoy.cycle(CycleInput { t_ns: cycle.t_ns, gps: cycle.gps, heading_rad: cycle.heading_rad }, inbox);
        if buoy.mission().map(|m| m.seq) != mission_before {
            info!(seq = ?buoy.mission().map(|m| m.seq), "new mission");
            if let (Some(log), Some(m)) = (&log, buoy.mission()) {
                log_mission(log, cycle.t_ns, m);
            }
        }
        if let Some(beacon) = &out.beacon {
            let sealed = auth::seal_beacon(beacon, &keys.swarm);
            if let Some(log) = &log {
                log_radio(log, cycle.t_ns, "sent", beacon_key, sealed.len(), None, Some((config.id, beacon.seq)));
            }
            radio.send(beacon_key, sealed)?;
        }
        let telemetry = swarm_core::wire::Telemetry { cpu_ns: swarm_link::process::cpu_ns(), ..out.telemetry };
        if let Some(log) = &log {
            let at = When::At(cycle.t_ns);
            let sensors = swarm_record::Sensors { gps: cycle.gps.as_ref().map(swarm_record::Gps::of), heading_rad: cycle.heading_rad, battery: cycle.battery_fraction };
            log.log(Channel::Sensors, at, &sensors);
            log.log(Channel::Thrusters, at, &swarm_record::Thrusters { commands: out.thrusters.to_vec() });
            log.log(Channel::Telemetry, at, &swarm_record::Telemetry::of(&telemetry));
            if let Some(view) = &mut view {
                view.cycle(log, cycle.t_ns, cycle.gps.as_ref(), telemetry.estimate_m, cycle.heading_rad, &buoy);
            }
        }
        hardware.command(out.thrusters, radio.take_sent(), &telemetry)?;
        if !started {
            // Start-up is over (the radio and the hardware up, a whole cycle run): what this
            // process goes on mapping of its code is what the steady state runs.
            started = true;
            let released = swarm_link::process::release_start_up_pages();
            debug!(released_kib = released / 1024, "start-up code released");
        }
    }
    info!("shutting down");
    // The hardware first: its lines' readers hold handles to the log.
    drop(hardware);
    drop(log);
    if let Some(writer) = log_writer {
        writer.close()?;
        info!("field log closed");
    }
    Ok(())
}

/// The field log this buoy keeps, if its configuration asks for one: the log, its writer (closed
/// at the end) and the view drawn into it.
fn open_field_log(config: &AgentConfig) -> anyhow::Result<(Option<FieldLog>, Option<field_log::Writer>, Option<field_view::FieldView>)> {
    let Some(c) = &config.field_log else { return Ok((None, None, None)) };
    let start_unix_ns = match &config.hardware {
        HardwareConfig::Serial { start_unix_ns, .. } => *start_unix_ns,
        HardwareConfig::Iceoryx2 { .. } => 0,
    };
    let (log, writer) = FieldLog::open(c, &format!("b{}", config.id), start_unix_ns)?;
    info!(path = %c.path.display(), max_bytes = c.max_bytes, "field log open");
    let view = field_view::FieldView::new(&format!("b{}", config.id), config.class.name(), start_unix_ns);
    Ok((Some(log), Some(writer), Some(view)))
}

/// What the radio delivered this cycle, opened: the messages that are authentic and for this
/// buoy; each of the others counted as the buoy's rejection. Each is logged with its outcome.
fn take_heard(messages: Vec<(String, Vec<u8>)>, id: u32, keys: &auth::Keys, buoy: &mut Buoy, log: Option<&FieldLog>, t_ns: swarm_core::wire::SimNanos) -> Vec<Incoming> {
    let mut inbox = Vec::with_capacity(messages.len());
    for (key, bytes) in messages {
        let outcome = match open(&key, &bytes, id, keys) {
            Ok(msg) => {
                inbox.push(msg);
                "taken"
            }
            Err(why) => {
                debug!(key, bytes = bytes.len(), reason = why.name(), "dropped a radio message");
                buoy.reject(why);
                why.name()
            }
        };
        if let Some(log) = log {
            log_radio(log, t_ns, "heard", &key, bytes.len(), Some(outcome), swarm_core::auth::claimed_beacon(&bytes));
        }
    }
    inbox
}

/// A new mission taken, in the field log.
fn log_mission(log: &FieldLog, t_ns: swarm_core::wire::SimNanos, m: &swarm_core::wire::Mission) {
    let taken =
        swarm_record::MissionTaken { seq: m.seq, swarm_size: m.swarm_size, start_s: swarm_core::wire::secs(m.start_ns), mode: m.mode.name().into(), target: swarm_record::TargetArea::of(&m.target) };
    log.log(Channel::Mission, When::At(t_ns), &taken);
}

/// `beacon`: its sender and sequence number: the buoy itself for what it sent; for a beacon heard,
/// what it says (an authentic one's are its own), for the log only.
fn log_radio(log: &FieldLog, t_ns: swarm_core::wire::SimNanos, direction: &str, key: &str, bytes: usize, outcome: Option<&str>, beacon: Option<(u32, u64)>) {
    let (sender, sequence) = (beacon.map(|(id, _)| format!("b{id}")), beacon.map(|(_, seq)| seq));
    let message = swarm_record::RadioMessage { direction: direction.into(), key: key.into(), bytes: bytes as u32, outcome: outcome.map(Into::into), rssi_dbm: None, sender, sequence };
    log.log(Channel::Radio, When::At(t_ns), &message);
}

/// How long a cycle waits for the messages the emulator says it delivered: far beyond any pause
/// the run rides out (the world gives up on a silent buoy after its grace period).
const DELIVERY_WAIT: Duration = Duration::from_secs(60);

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

/// The key every buoy sends its beacon on, and hears the others' on: the sender is named in the
/// authenticated payload.
pub const BEACON_KEY: &str = "swarm/beacon";
/// The key of the ground station's missions.
pub const MISSION_KEY: &str = "swarm/mission";

/// A received radio message, authenticated and decoded, for buoy `own_id`: a message on the key
/// of its kind, and never a beacon in the buoy's own name (no radio hands a node back its own
/// beacon: another radio is using its id).
pub fn open(key: &str, bytes: &[u8], own_id: u32, keys: &auth::Keys) -> Result<Incoming, Rejection> {
    match auth::open(bytes, keys)? {
        auth::Opened::Mission(m) if key == MISSION_KEY => Ok(Incoming::Mission(m)),
        auth::Opened::Beacon(b) if key == BEACON_KEY && b.id != own_id => Ok(Incoming::Beacon(b)),
        _ => Err(Rejection::NotAuthorised),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use swarm_core::LatLon;
    use swarm_core::wire::{Beacon, BuoyClass};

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
        assert!(matches!(open(BEACON_KEY, &auth::seal_beacon(&good, &keys.swarm), 5, &keys), Ok(Incoming::Beacon(_))));
        for bad in [
            Beacon { position: LatLon { lat_deg: f64::NAN, lon_deg: 103.93 }, ..good.clone() },
            Beacon { position: LatLon { lat_deg: 1.34, lon_deg: f64::NEG_INFINITY }, ..good.clone() },
            Beacon { velocity_mps: [f64::INFINITY, 0.0], ..good.clone() },
        ] {
            let sealed = auth::seal_beacon(&bad, &keys.swarm);
            assert_eq!(open(BEACON_KEY, &sealed, 5, &keys).unwrap_err(), Rejection::Malformed, "{bad:?}");
        }
        // A beacon in the receiver's own name is another radio using its id; a beacon on the
        // missions' key is out of place.
        assert_eq!(open(BEACON_KEY, &auth::seal_beacon(&good, &keys.swarm), 3, &keys).unwrap_err(), Rejection::NotAuthorised);
        assert_eq!(open(MISSION_KEY, &auth::seal_beacon(&good, &keys.swarm), 5, &keys).unwrap_err(), Rejection::NotAuthorised);
    }

    /// Where the buoy opens what it hears: every byte of a beacon's MIC and of a mission's
    /// signature changed, the frames cut short and lengthened, each refused and never taken.
    #[test]
    fn the_buoy_refuses_any_byte_of_a_tag_changed_and_any_frame_cut_or_lengthened() {
        let keys = keys();
        let signer = auth::MissionSigner::from_seed([8; 32]);
        let beacon = Beacon { id: 3, class: BuoyClass::V1, seq: 9, t_ns: 0, position: LatLon { lat_deg: 1.34, lon_deg: 103.93 }, velocity_mps: [0.0; 2] };
        let mission = swarm_core::wire::Mission {
            seq: 1,
            origin: LatLon { lat_deg: 1.34, lon_deg: 103.93 },
            target: swarm_core::TargetSpec::Disk(swarm_core::Disk::new(20.0, [0.0, 0.0]).unwrap()),
            swarm_size: 6,
            speed_rule: swarm_core::SpeedRule::Capped,
            start_ns: 0,
            mode: swarm_core::wire::MissionMode::Cover,
            issued_ns: 0,
        };
        for (key, sealed) in [(BEACON_KEY, auth::seal_beacon(&beacon, &keys.swarm)), (MISSION_KEY, auth::seal_mission(&mission, &signer))] {
            assert!(open(key, &sealed, 5, &keys).is_ok(), "{key}");
            let tag = if key == BEACON_KEY { 8 } else { 64 };
            for at in sealed.len() - tag..sealed.len() {
                for flip in [0x01u8, 0x80, 0xff] {
                    let mut forged = sealed.clone();
                    forged[at] ^= flip;
                    assert!(open(key, &forged, 5, &keys).is_err(), "{key}: byte {at} ^ {flip:#04x} taken");
                }
            }
            for len in [sealed.len() - 1, sealed.len() - tag / 2, sealed.len() + 1] {
                let mut changed = sealed.clone();
                changed.resize(len, 0);
                assert!(open(key, &changed, 5, &keys).is_err(), "{key}: {len} bytes of {} taken", sealed.len());
            }
        }
    }
}
