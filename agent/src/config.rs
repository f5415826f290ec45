//! The buoy's own configuration file, as the field crew writes it.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use swarm_core::wire::BuoyClass;

use buoy_behaviour::buoy::BuoyParams;
use buoy_behaviour::thrust::HullCalibration;

/// Which hardware the buoy talks to.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(tag = "backend", rename_all = "snake_case", deny_unknown_fields)]
pub enum HardwareConfig {
    /// The testbed's world process over iceoryx2.
    Iceoryx2 {
        ipc: swarm_link::IpcSettings,
        /// The buoy's name on the hardware link and the radio, `b<id>`.
        node: String,
    },
    /// The field build: GPS and compass as NMEA 0183 on one serial line, the motor controller on
    /// another (`docs/field-build.md`).
    Serial {
        nmea: crate::field::PortConfig,
        motor: crate::field::PortConfig,
        /// How long to wait at power-up for a device to appear, s.
        #[serde(default = "crate::field::default_open_timeout_s")]
        open_timeout_s: f64,
        /// The mission's time 0 in UTC, ns since the Unix epoch: the swarm's clock is the GPS's
        /// UTC less this (default 2026-01-01T00:00:00Z).
        #[serde(default = "crate::field::default_start_unix_ns")]
        start_unix_ns: u64,
    },
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct AgentConfig {
    pub id: u32,
    pub class: BuoyClass,
    /// `v0_i` of the control law.
    pub max_speed_mps: f64,
    pub control_hz: f64,
    pub beacon_hz: f64,
    /// Neighbour-table entries older than this (by their beacon's send time) are forgotten.
    pub neighbour_expiry_s: f64,
    /// zenoh session configuration (JSON5), relative to this file.
    pub zenoh_config: PathBuf,
    pub hull: HullCalibration,
    pub hardware: HardwareConfig,
    pub security: SecurityConfig,
    /// Log filter (`tracing` syntax), default `info`.
    #[serde(default)]
    pub log: Option<String>,
    /// `[field_log]`: the buoy's own log of what it saw and did (`agent::field_log`); none: no
    /// log.
    #[serde(default)]
    pub field_log: Option<crate::field_log::FieldLogConfig>,
}

/// `[security]`: the keys the buoy checks its radio messages with (`docs/security.md`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SecurityConfig {
    /// The swarm's beacon key, 32 bytes in hex: shared by every buoy and the ground station.
    pub swarm_key: String,
    /// The ground station's Ed25519 public key, 32 bytes in hex: missions must be signed by it.
    pub mission_public_key: String,
    /// A mission issued longer ago than this (on the swarm's clock) is stale.
    #[serde(default = "default_mission_max_age_s")]
    pub mission_max_age_s: f64,
}

/// How old a mission may be by default, s.
pub fn default_mission_max_age_s() -> f64 {
    60.0
}

impl SecurityConfig {
    pub fn keys(&self) -> Result<swarm_core::auth::Keys, (&'static str, swarm_core::auth::KeyError)> {
        Ok(swarm_core::auth::Keys {
            swarm: swarm_core::auth::SwarmKey::from_hex(&self.swarm_key).map_err(|e| ("security.swarm_key", e))?,
            missions: swarm_core::auth::MissionVerifier::from_hex(&self.mission_public_key).map_err(|e| ("security.mission_public_key", e))?,
        })
    }
}

#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error(transparent)]
    File(#[from] swarm_link::process::ConfigError),
    #[error("{path}: {field}: {message}")]
    Invalid { path: PathBuf, field: &'static str, message: String },
}

impl AgentConfig {
    /// What the buoy's behaviour needs of this configuration: the one conversion, for the agent
    /// and for the preflight's fleet in one process alike.
    pub fn buoy_params(&self) -> BuoyParams {
        BuoyParams {
            id: self.id,
            class: self.class,
            max_speed_mps: self.max_speed_mps,
            control_period_s: 1.0 / self.control_hz,
            beacon_period_s: 1.0 / self.beacon_hz,
            neighbour_expiry_s: self.neighbour_expiry_s,
            mission_max_age_s: self.security.mission_max_age_s,
            hull: self.hull,
        }
    }

    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let mut config: AgentConfig = swarm_link::process::read_config(path)?;
        let invalid = |field, message: String| ConfigError::Invalid { path: path.into(), field, message };
        for (field, v) in [("max_speed_mps", config.max_speed_mps), ("control_hz", config.control_hz), ("beacon_hz", config.beacon_hz), ("neighbour_expiry_s", config.neighbour_expiry_s)] {
            if !(v > 0.0 && v.is_finite()) {
                return Err(invalid(field, format!("must be positive, got {v}")));
            }
        }
        config.hull.validate().map_err(|m| invalid("hull", m))?;
        if let HardwareConfig::Serial { nmea, motor, open_timeout_s, .. } = &mut config.hardware {
            for (field, port) in [("hardware.nmea.baud", &*nmea), ("hardware.motor.baud", &*motor)] {
                if crate::field::baud_rate(port.baud).is_none() {
                    return Err(invalid(field, format!("{} is not one of {:?}", port.baud, swarm_core::serial::BAUD_RATES)));
                }
            }
            if !(*open_timeout_s >= 0.0 && open_timeout_s.is_finite()) {
                return Err(invalid("hardware.open_timeout_s", format!("must be a number of seconds, got {open_timeout_s}")));
            }
            let dir = path.parent().unwrap_or(Path::new("."));
            for port in [nmea, motor] {
                if port.path.is_relative() {
                    port.path = dir.join(&port.path);
                }
            }
        }
        config.security.keys().map_err(|(field, e)| invalid(field, e.to_string()))?;
        let age = config.security.mission_max_age_s;
        if !(age > 0.0 && age.is_finite()) {
            return Err(invalid("security.mission_max_age_s", format!("must be positive, got {age}")));
        }
        if let Some(log) = &mut config.field_log {
            if log.max_bytes < 1 << 20 {
                return Err(invalid("field_log.max_bytes", format!("must be at least 1 MiB (1048576), got {}", log.max_bytes)));
            }
            if log.path.is_relative() {
                log.path = path.parent().unwrap_or(Path::new(".")).join(&log.path);
            }
        }
        if config.zenoh_config.is_relative() {
            config.zenoh_config = path.parent().unwrap_or(Path::new(".")).join(&config.zenoh_config);
        }
        Ok(config)
    }
}
