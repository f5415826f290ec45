//! Scenario files: parsing, validation, and errors that name the file, the line and the field.
//!
//! A scenario is one TOML file. Every section is optional in the file's grammar; each command
//! says which ones it needs (`sweep` needs `[sweep]`). Unknown keys are errors.

pub mod expect;
pub mod operator;
pub mod paths;
pub mod site;

use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

use swarm_core::SpeedRule;
use serde::Deserialize;
use swarm_core::{AlphaLaw, Disk, PolygonArea, TargetSpec, Vec2};

/// A scenario error: where it is and what is wrong.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioError {
    pub file: PathBuf,
    pub line: Option<usize>,
    /// Dotted path of the field, `sweep.protocol.dt`; empty when the error is the whole file's.
    pub field: String,
    pub message: String,
}

impl fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file.display())?;
        if let Some(line) = self.line {
            write!(f, ":{line}")?;
        }
        if !self.field.is_empty() {
            write!(f, ": {}", self.field)?;
        }
        write!(f, ": {}", self.message)
    }
}

impl std::error::Error for ScenarioError {}

#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct Meta {
    #[serde(default)]
    pub name: String,
    #[serde(default)]
    pub description: String,
}

#[derive(Debug, Clone, Copy, Deserialize, serde::Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Shape {
    Peanut,
    Disk,
    Polygon,
}

/// `[area]`: the target area and its time law.
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct AreaSection {
    pub shape: Shape,
    /// Peanut: the radius `R0` of the equal-area disk.
    pub r0_m: Option<f64>,
    /// Peanut: the principal axis, degrees counter-clockwise from east.
    #[serde(default)]
    pub axis_deg: f64,
    #[serde(default)]
    pub center_m: [f64; 2],
    /// Peanut: a fixed shape parameter in [0, 2] ...
    pub alpha: Option<f64>,
    /// ... or the paper's `alpha(t) = 1 - cos(omega t)`.
    pub omega_rad_per_s: Option<f64>,
    /// Disk.
    pub radius_m: Option<f64>,
    /// Polygon, in local east/north metres.
    pub vertices_m: Option<Vec<[f64; 2]>>,
}

/// `[control]`: the control law's options.
#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct ControlSection {
    #[serde(default)]
    pub speed_rule: SpeedRule,
}

/// `[metrics]`.
#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct MetricsSection {
    /// Sensing radius `R_s` of `P_C`; default: the equal-area radius `sqrt(S / (pi N))`.
    pub sensing_radius_m: Option<f64>,
}

/// `[sweep]`: an ideal-model frequency sweep.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepSection {
    pub n: usize,
    /// Speed of the slow (and, for `rho_f = 0`, every) agent; `omega_bar = omega R0 / v0_mps`.
    pub v0_mps: f64,
    /// Fast agents move at `fast_factor * v0_mps`.
    #[serde(default = "default_fast_factor")]
    pub fast_factor: f64,
    pub omega_bar: Vec<f64>,
    pub rho_f: Vec<f64>,
    pub seeds: Vec<u64>,
    pub protocol: Protocol,
}

fn default_fast_factor() -> f64 {
    2.0
}

/// How one ideal run is integrated and measured; times in units of `R0 / v0`.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Protocol {
    /// Largest time step.
    pub dt: f64,
    /// The step shrinks so that one period of the area has at least this many.
    pub steps_per_period: u32,
    /// Warm-up before measuring: at least `warmup` and at least `warmup_periods` periods.
    pub warmup: f64,
    pub warmup_periods: f64,
    /// Averaging window: at least `window` and at least `window_periods` periods.
    pub window: f64,
    pub window_periods: f64,
    /// Metric samples: `samples_per_period` a period, within [`min_samples`, `max_samples`].
    pub samples_per_period: u32,
    pub min_samples: u32,
    pub max_samples: u32,
}

/// `[site]`: where the trial is. Either the datum of the local east/north frame (open water
/// everywhere), or a site file in GeoJSON (`docs/site.md`) whose water, area, launch points and
/// ground station replace the scenario's own coordinates.
#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct SiteSection {
    /// Default: Bedok Reservoir, Singapore, where the paper's field tests ran.
    pub origin_lat_deg: Option<f64>,
    pub origin_lon_deg: Option<f64>,
    /// A site file, relative to the scenario's directory.
    pub geojson: Option<PathBuf>,
}

/// The datum when a scenario gives none: Bedok Reservoir, Singapore, where the paper's field
/// tests ran.
pub const DEFAULT_ORIGIN: swarm_core::LatLon = swarm_core::LatLon { lat_deg: 1.3404, lon_deg: 103.9306 };

/// `[run]`: an emulated run.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSection {
    pub duration_s: f64,
    #[serde(default = "default_tick_hz")]
    pub tick_hz: f64,
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// Wall-clock seconds a node may take to answer a tick before it is declared failed.
    #[serde(default = "default_grace_s")]
    pub grace_s: f64,
    /// How often the recording gets `P_T` and `P_C`, in simulated time.
    #[serde(default = "default_metrics_hz")]
    pub metrics_hz: f64,
    /// `p_t_mean` and `p_c_mean` average from this simulated time on (default: the mission's
    /// start), to leave out the swarm's arrival.
    pub metrics_from_s: Option<f64>,
    /// How long the world and the radio emulator wait for every agent to come up before they
    /// declare the missing ones failed and start, wall-clock seconds. Default: 60 s, or 0.12 s a
    /// buoy for a fleet of more than 500 (a thousand took 75 s on two cores).
    pub startup_s: Option<f64>,
    /// What the recording holds: `everything` (the default), or `truth` (`/truth`, `/events`
    /// and `/metrics` only, for long soaks). The summary is the same either way.
    #[serde(default)]
    pub record: RecordLevel,
}

/// How much of a run the recording keeps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RecordLevel {
    /// Truth, scene, events, metrics, each buoy's sensors, commands, telemetry and disturbances,
    /// every transmission.
    #[default]
    Everything,
    /// Truth, events and metrics.
    Truth,
}

impl std::str::FromStr for RecordLevel {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "everything" => Ok(Self::Everything),
            "truth" => Ok(Self::Truth),
            other => Err(format!("unknown recording level {other:?}: everything or truth")),
        }
    }
}

impl RunSection {
    /// The start-up time for a fleet of `buoys`: `startup_s`, or its default.
    pub fn startup_s(&self, buoys: usize) -> f64 {
        self.startup_s.unwrap_or((0.12 * buoys as f64).max(60.0))
    }
}

fn default_tick_hz() -> f64 {
    10.0
}
fn default_seed() -> u64 {
    1
}
fn default_grace_s() -> f64 {
    10.0
}
fn default_metrics_hz() -> f64 {
    1.0
}

/// `[mission]`: what the ground station sends.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MissionSection {
    /// Mission time zero (the area's `t = 0`), in simulated seconds.
    #[serde(default)]
    pub start_s: f64,
    /// The ground station repeats the mission this often, for buoys that missed it.
    #[serde(default = "default_rebroadcast_s")]
    pub rebroadcast_s: f64,
    /// Later legs of the mission plan: at `at_s` the ground station sends a new area.
    #[serde(default)]
    pub plan: Vec<PlanLeg>,
}

impl Default for MissionSection {
    fn default() -> Self {
        Self { start_s: 0.0, rebroadcast_s: default_rebroadcast_s(), plan: Vec::new() }
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlanLeg {
    pub at_s: f64,
    pub area: AreaSection,
}

/// `[trial]`: a speed trial. Each leg of the mission plan is a course of `course_m`; the run
/// reports every buoy's time over it.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrialSection {
    pub course_m: f64,
}

fn default_rebroadcast_s() -> f64 {
    10.0
}

/// `[agent]`: the buoys' software settings, the same for every buoy.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AgentSection {
    #[serde(default = "default_tick_hz")]
    pub control_hz: f64,
    #[serde(default = "default_beacon_hz")]
    pub beacon_hz: f64,
    #[serde(default = "default_expiry_s")]
    pub neighbour_expiry_s: f64,
}

impl Default for AgentSection {
    fn default() -> Self {
        Self { control_hz: default_tick_hz(), beacon_hz: default_beacon_hz(), neighbour_expiry_s: default_expiry_s() }
    }
}

fn default_beacon_hz() -> f64 {
    1.0
}
fn default_expiry_s() -> f64 {
    5.0
}

/// `[[fleet]]`: buoys of one class, at listed positions or on a grid around a launch point.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FleetEntry {
    pub class: swarm_core::wire::BuoyClass,
    pub count: usize,
    pub positions_m: Option<Vec<[f64; 2]>>,
    pub launch_m: Option<[f64; 2]>,
    /// A launch point of the site file, by name; with a site of one launch point, the default.
    pub launch: Option<String>,
    #[serde(default = "default_spacing_m")]
    pub spacing_m: f64,
    /// Start heading; default: drawn from the run's seed.
    pub heading_deg: Option<f64>,
    /// `v0_i` of the control law; default: the class's nominal speed.
    pub max_speed_mps: Option<f64>,
    /// A battery of this capacity instead of the class's, Wh (an endurance pack).
    pub battery_wh: Option<f64>,
}

fn default_spacing_m() -> f64 {
    3.0
}

/// `[world]`: the environment. Every model is off unless set; `docs/world-models.md` gives
/// realistic values and their sources (`scenarios/paper-field-22.toml` uses them).
#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct WorldSection {
    #[serde(default)]
    pub gps: GpsSection,
    #[serde(default)]
    pub compass: CompassSection,
    #[serde(default)]
    pub wind: WindSection,
    #[serde(default)]
    pub current: world_model::current::CurrentConfig,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GpsSection {
    #[serde(default = "default_tick_hz")]
    pub rate_hz: f64,
    #[serde(default)]
    pub noise_m: f64,
    #[serde(default)]
    pub bias_m: f64,
    #[serde(default = "default_bias_time_s")]
    pub bias_time_s: f64,
    #[serde(default)]
    pub latency_s: f64,
    #[serde(default)]
    pub velocity_noise_mps: f64,
    #[serde(default)]
    pub outages_s: Vec<[f64; 2]>,
    #[serde(default)]
    pub dropouts_per_hour: f64,
    #[serde(default = "default_dropout_mean_s")]
    pub dropout_mean_s: f64,
}

fn default_bias_time_s() -> f64 {
    60.0
}
fn default_dropout_mean_s() -> f64 {
    10.0
}

impl Default for GpsSection {
    fn default() -> Self {
        toml::from_str("").expect("every field has a default")
    }
}

impl GpsSection {
    pub fn config(&self) -> world_model::sensors::GpsConfig {
        world_model::sensors::GpsConfig {
            rate_hz: self.rate_hz,
            noise_m: self.noise_m,
            bias_m: self.bias_m,
            bias_time_s: self.bias_time_s,
            latency_s: self.latency_s,
            velocity_noise_mps: self.velocity_noise_mps,
            outages_s: self.outages_s.clone(),
            dropouts_per_hour: self.dropouts_per_hour,
            dropout_mean_s: self.dropout_mean_s,
        }
    }
}

#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct CompassSection {
    #[serde(default)]
    pub bias_deg: f64,
    #[serde(default)]
    pub noise_deg: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WindSection {
    #[serde(default)]
    pub speed_mps: f64,
    /// Direction the wind blows towards, degrees counter-clockwise from east.
    #[serde(default)]
    pub towards_deg: f64,
    #[serde(default)]
    pub gust_mps: f64,
    #[serde(default = "default_gust_time_s")]
    pub gust_time_s: f64,
    #[serde(default)]
    pub surface_drift: f64,
}

fn default_gust_time_s() -> f64 {
    10.0
}

impl Default for WindSection {
    fn default() -> Self {
        toml::from_str("").expect("every field has a default")
    }
}

impl WindSection {
    pub fn config(&self) -> world_model::wind::WindConfig {
        world_model::wind::WindConfig {
            speed_mps: self.speed_mps,
            towards_deg: self.towards_deg,
            gust_mps: self.gust_mps,
            gust_time_s: self.gust_time_s,
            surface_drift: self.surface_drift,
        }
    }
}

/// `[radio]`: the link model (`docs/radio-model.md`).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RadioSection {
    /// `simple` (range, loss, latency) or `physical` (path loss, shadowing, bursts, a shared
    /// channel; parameters in `[radio.physical]`).
    #[serde(default)]
    pub model: radio_model::ModelKind,
    /// Simple model: omit for unlimited range.
    pub range_m: Option<f64>,
    /// Simple model: the range of links to and from the ground station, whose mast stands higher
    /// than a buoy's antenna (`[radio.physical] station_antenna_m`); omit for `range_m`.
    pub station_range_m: Option<f64>,
    #[serde(default = "default_latency_s")]
    pub latency_s: f64,
    #[serde(default)]
    pub loss: f64,
    /// Where the ground station stands; default: the site file's, or the origin.
    pub ground_station_m: Option<[f64; 2]>,
    #[serde(default)]
    pub physical: radio_model::PhysicalConfig,
    /// Mesh relaying, up to this many hops (0: off).
    #[serde(default)]
    pub relay_hops: u32,
    /// Scripted degradation: `[[radio.events]]` with `kind` = loss, latency, attenuation, jam or
    /// partition.
    #[serde(default)]
    pub events: Vec<radio_model::Event>,
}

impl Default for RadioSection {
    fn default() -> Self {
        toml::from_str("").expect("every field has a default")
    }
}

fn default_latency_s() -> f64 {
    0.1
}

/// `[security]`: the run's keys (`docs/security.md`). Each one left out is made afresh for the run;
/// a field crew rehearsing with the keys of its own buoys gives them here (they are secrets: keep
/// such a file as private as the buoys' configuration).
#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct SecuritySection {
    /// The swarm's beacon key, 32 bytes in hex.
    pub swarm_key: Option<String>,
    /// The ground station's Ed25519 signing key (its 32-byte seed), in hex.
    pub mission_signing_key: Option<String>,
    /// The public key the buoys check missions with, in hex; default: the signing key's own. A
    /// different one makes every buoy reject every mission (a rehearsal of a misconfigured fleet).
    pub mission_public_key: Option<String>,
}

/// A whole scenario file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    #[serde(default)]
    pub scenario: Meta,
    #[serde(default)]
    pub site: SiteSection,
    /// Required, unless the site file gives the area.
    pub area: Option<AreaSection>,
    #[serde(default)]
    pub control: ControlSection,
    #[serde(default)]
    pub metrics: MetricsSection,
    pub sweep: Option<SweepSection>,
    pub run: Option<RunSection>,
    #[serde(default)]
    pub mission: MissionSection,
    #[serde(default)]
    pub agent: AgentSection,
    #[serde(default)]
    pub fleet: Vec<FleetEntry>,
    #[serde(default)]
    pub world: WorldSection,
    #[serde(default)]
    pub radio: RadioSection,
    pub trial: Option<TrialSection>,
    #[serde(default)]
    pub expect: Vec<crate::expect::Expectation>,
    #[serde(default)]
    pub security: SecuritySection,
    /// What the operator does during the run (`operator`).
    #[serde(default)]
    pub operator: Vec<operator::OperatorEntry>,
    /// The serial lines of the field build (`orchestrator run --hardware serial`).
    #[serde(default)]
    pub serial: SerialSection,
    /// Other machines the run spreads over (`orchestrator host`).
    #[serde(default)]
    pub hosts: HostsSection,
}

/// `[hosts]`: one lockstep run over several machines (`docs/tick-protocol.md`, "Beyond one
/// host"). Each remote host runs `orchestrator host --join ENDPOINT --name NAME`.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct HostsSection {
    /// The hosts that must join, by the names their daemons give; none: the run is local.
    #[serde(default)]
    pub remote: Vec<String>,
    /// Where the orchestrator listens for them (`tcp/ADDR:PORT`); the radio emulator listens for
    /// their agents on the next port of the same address.
    #[serde(default = "default_listen")]
    pub listen: String,
    /// Buoys per host, by name (`local`: the orchestrator's own machine); default: an even split,
    /// in buoy order, the orchestrator's machine first.
    #[serde(default)]
    pub buoys: BTreeMap<String, usize>,
    /// How long to wait for every remote host to join before the run is refused, s.
    #[serde(default = "default_join_timeout_s")]
    pub join_timeout_s: f64,
    /// What a host lost during the run does: fail its buoys (the run goes on), or fail the run.
    #[serde(default)]
    pub on_loss: OnHostLoss,
    /// A file holding the key the hosts log in with (`orchestrator host --key-file`), relative to
    /// this file; none: a fresh key for each run, printed with the command that joins it.
    #[serde(default)]
    pub key_file: Option<PathBuf>,
}

#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum OnHostLoss {
    #[default]
    FailBuoys,
    FailRun,
}

impl Default for HostsSection {
    fn default() -> Self {
        Self { remote: Vec::new(), listen: default_listen(), buoys: BTreeMap::new(), join_timeout_s: default_join_timeout_s(), on_loss: OnHostLoss::default(), key_file: None }
    }
}

fn default_listen() -> String {
    "tcp/0.0.0.0:7447".into()
}
fn default_join_timeout_s() -> f64 {
    60.0
}

/// The name of the orchestrator's own machine in `[hosts] buoys`.
pub const LOCAL_HOST: &str = "local";

/// A host's name: what may appear in a zenoh key and a file name.
pub fn valid_host_name(name: &str) -> bool {
    !name.is_empty() && name.len() <= 64 && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
}

/// Whether `key` can be a hosts' key: 16 to 256 printable characters, none of them a space (it is a
/// zenoh password, one line of its dictionary file).
pub fn valid_host_key(key: &str) -> bool {
    (16..=256).contains(&key.len()) && key.chars().all(|c| c.is_ascii_graphic())
}

/// `tcp/ADDR:PORT` split into its address and port; the port must leave room for the radio's.
pub fn tcp_endpoint(endpoint: &str) -> Option<(&str, u16)> {
    let rest = endpoint.strip_prefix("tcp/")?;
    let (addr, port) = rest.rsplit_once(':')?;
    let port: u16 = port.parse().ok()?;
    (!addr.is_empty() && port > 0 && port < u16::MAX).then_some((addr, port))
}

/// `[serial]`: the field build's lines, as the rehearsal serves them (`docs/field-build.md`).
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SerialSection {
    /// The GPS receiver's and compass's NMEA 0183 line.
    #[serde(default = "default_nmea_baud")]
    pub nmea_baud: u32,
    /// The motor controller's line.
    #[serde(default = "default_motor_baud")]
    pub motor_baud: u32,
    /// Fraction of the NMEA sentences garbled on the line (a flipped bit, or cut short), and
    /// fraction lost.
    #[serde(default)]
    pub garbled: f64,
    #[serde(default)]
    pub dropped: f64,
    /// The motor controller stops the thrusters when no valid command has come for this long.
    #[serde(default = "default_watchdog_s")]
    pub watchdog_s: f64,
    /// How often the motor controller reports the battery.
    #[serde(default = "default_status_hz")]
    pub status_hz: f64,
}

impl Default for SerialSection {
    fn default() -> Self {
        Self { nmea_baud: default_nmea_baud(), motor_baud: default_motor_baud(), garbled: 0.0, dropped: 0.0, watchdog_s: default_watchdog_s(), status_hz: default_status_hz() }
    }
}

fn default_nmea_baud() -> u32 {
    38_400
}
fn default_motor_baud() -> u32 {
    115_200
}
fn default_watchdog_s() -> f64 {
    0.5
}
fn default_status_hz() -> f64 {
    1.0
}

/// The NMEA line's load at its longest sentences: GGA and RMC at the GPS's rate, HDT at the
/// compass's (every tick), bytes a second.
pub fn nmea_bytes_per_s(gps_hz: f64, compass_hz: f64) -> f64 {
    (swarm_core::serial::GGA_MAX_BYTES + swarm_core::serial::RMC_MAX_BYTES) as f64 * gps_hz + swarm_core::serial::HDT_MAX_BYTES as f64 * compass_hz
}

/// The most buoys one `[[fleet]]` entry may hold.
pub const MAX_FLEET_ENTRY: usize = 1_000_000;

/// How far from the site's origin a point of the scenario may lie, m, on either axis: the local
/// tangent frame is good to centimetres over tens of kilometres, not across a continent.
pub const MAX_OFFSET_M: f64 = 100_000.0;

/// The fastest water current a scenario may set, m/s: several times any buoy's speed.
pub const MAX_CURRENT_MPS: f64 = 10.0;

/// A scenario loaded from a file, with what its errors need to point at lines.
#[derive(Debug, Clone)]
pub struct Loaded {
    pub path: PathBuf,
    pub text: String,
    pub scenario: Scenario,
    /// The site file, when `[site] geojson` names one: its area, launch points and ground
    /// station are already in `scenario`.
    pub site: Option<site::Site>,
    /// Settings that are legal but will not do what they seem to say, each saying what the run
    /// will do instead (`file:line: field: ...`).
    pub warnings: Vec<String>,
}

impl Loaded {
    /// An error about `field` (a dotted path), located at its line when the file has it.
    pub fn error(&self, field: &str, message: impl Into<String>) -> ScenarioError {
        ScenarioError {
            file: self.path.clone(),
            line: locate(&self.text, field),
            field: field.to_owned(),
            message: message.into(),
        }
    }

    /// The target area, with the law's omega replaced by `omega_override` when given.
    pub fn target(&self, omega_override: Option<f64>) -> Result<TargetSpec, ScenarioError> {
        self.area_target(self.area()?, "area", omega_override)
    }

    /// `[area]`, or the site file's area.
    pub fn area(&self) -> Result<&AreaSection, ScenarioError> {
        self.scenario.area.as_ref().ok_or_else(|| self.error("area", "a scenario needs an [area] table (or a site file with an area feature)"))
    }

    /// The datum of the local frame: the site file's, `[site]`'s, or [`DEFAULT_ORIGIN`].
    pub fn origin(&self) -> swarm_core::LatLon {
        match (&self.site, self.scenario.site.origin_lat_deg, self.scenario.site.origin_lon_deg) {
            (Some(site), _, _) => site.datum,
            (None, Some(lat_deg), Some(lon_deg)) => swarm_core::LatLon { lat_deg, lon_deg },
            _ => DEFAULT_ORIGIN,
        }
    }

    /// Where the ground station stands, m.
    pub fn ground_station_m(&self) -> [f64; 2] {
        self.scenario.radio.ground_station_m.unwrap_or_default()
    }

    /// The target area of an `[area]`-like table at dotted path `at`.
    fn area_target(&self, a: &AreaSection, at: &str, omega_override: Option<f64>) -> Result<TargetSpec, ScenarioError> {
        let field = |name: &str| format!("{at}.{name}");
        match a.shape {
            Shape::Peanut => {
                let r0_m = a.r0_m.ok_or_else(|| self.error(&field("r0_m"), "required for shape = \"peanut\""))?;
                let law = match (omega_override, a.omega_rad_per_s, a.alpha) {
                    (Some(omega), _, _) => AlphaLaw::Oscillating { omega_rad_per_s: omega },
                    (None, Some(omega), _) => AlphaLaw::Oscillating { omega_rad_per_s: omega },
                    (None, None, Some(alpha)) => AlphaLaw::Fixed { alpha },
                    (None, None, None) => AlphaLaw::Fixed { alpha: 0.0 },
                };
                Ok(TargetSpec::Peanut { r0_m, axis_rad: a.axis_deg.to_radians(), center_m: a.center_m, law })
            }
            Shape::Disk => {
                let radius_m = a.radius_m.ok_or_else(|| self.error(&field("radius_m"), "required for shape = \"disk\""))?;
                Disk::new(radius_m, a.center_m)
                    .map(TargetSpec::Disk)
                    .map_err(|e| self.error(&field("radius_m"), e.to_string()))
            }
            Shape::Polygon => {
                let vertices = a
                    .vertices_m
                    .as_ref()
                    .ok_or_else(|| self.error(&field("vertices_m"), "required for shape = \"polygon\""))?;
                PolygonArea::new(vertices.iter().map(|v| Vec2::new(v[0], v[1])).collect())
                    .map(TargetSpec::Polygon)
                    .map_err(|e| self.error(&field("vertices_m"), e.to_string()))
            }
        }
    }

    /// The mission plan: `[area]` from `mission.start_s`, then each `[[mission.plan]]` leg from
    /// its `at_s`, as (start in simulated seconds, area).
    pub fn legs(&self) -> Result<Vec<(f64, TargetSpec)>, ScenarioError> {
        let mut legs = vec![(self.scenario.mission.start_s, self.target(None)?)];
        for (i, leg) in self.scenario.mission.plan.iter().enumerate() {
            legs.push((leg.at_s, self.area_target(&leg.area, &format!("mission.plan.{i}.area"), None)?));
        }
        Ok(legs)
    }

    /// The characteristic length of the area: `R0` for the peanut, the equal-area radius otherwise.
    pub fn r0_m(&self) -> Result<f64, ScenarioError> {
        Ok((self.target(None)?.surface_m2() / std::f64::consts::PI).sqrt())
    }

    pub fn sweep(&self) -> Result<&SweepSection, ScenarioError> {
        self.scenario.sweep.as_ref().ok_or_else(|| ScenarioError {
            file: self.path.clone(),
            line: None,
            field: "sweep".into(),
            message: "this command needs a [sweep] section".into(),
        })
    }

    pub fn run_section(&self) -> Result<&RunSection, ScenarioError> {
        self.scenario.run.as_ref().ok_or_else(|| ScenarioError {
            file: self.path.clone(),
            line: None,
            field: "run".into(),
            message: "this command needs a [run] section".into(),
        })
    }

    /// The end of the last partition in the radio's events, if any.
    pub fn last_heal_s(&self) -> Option<f64> {
        self.scenario
            .radio
            .events
            .iter()
            .filter(|e| matches!(e, radio_model::Event::Partition { .. }))
            .map(|e| e.window().1)
            .reduce(f64::max)
    }

    /// Buoys in the fleet.
    pub fn fleet_size(&self) -> usize {
        self.scenario.fleet.iter().map(|f| f.count).sum()
    }

    fn check_positive(&self, field: &str, v: f64) -> Result<(), ScenarioError> {
        if v > 0.0 && v.is_finite() { Ok(()) } else { Err(self.error(field, format!("must be positive, got {v}"))) }
    }

    fn check_non_negative(&self, field: &str, v: f64) -> Result<(), ScenarioError> {
        if v >= 0.0 && v.is_finite() { Ok(()) } else { Err(self.error(field, format!("must not be negative, got {v}"))) }
    }

    /// The checks of an `[area]`-like table at dotted path `at`: `[area]` and each plan leg's.
    fn validate_area(&self, a: &AreaSection, at: &str) -> Result<(), ScenarioError> {
        let field = |name: &str| format!("{at}.{name}");
        let only_for = |name: &str, present: bool, shape: &str| -> Result<(), ScenarioError> {
            if present { Err(self.error(&field(name), format!("only applies to shape = \"{shape}\""))) } else { Ok(()) }
        };
        if a.shape != Shape::Peanut {
            only_for("r0_m", a.r0_m.is_some(), "peanut")?;
            only_for("alpha", a.alpha.is_some(), "peanut")?;
            only_for("omega_rad_per_s", a.omega_rad_per_s.is_some(), "peanut")?;
        }
        if a.shape != Shape::Disk {
            only_for("radius_m", a.radius_m.is_some(), "disk")?;
        }
        if a.shape != Shape::Polygon {
            only_for("vertices_m", a.vertices_m.is_some(), "polygon")?;
        }
        if let Some(r0) = a.r0_m {
            self.check_positive(&field("r0_m"), r0)?;
        }
        if let Some(r) = a.radius_m {
            self.check_positive(&field("radius_m"), r)?;
        }
        if let Some(alpha) = a.alpha {
            if !(0.0..=2.0).contains(&alpha) {
                return Err(self.error(&field("alpha"), format!("must be in [0, 2], got {alpha}")));
            }
            if a.omega_rad_per_s.is_some() {
                return Err(self.error(&field("alpha"), "give either a fixed alpha or omega_rad_per_s, not both"));
            }
        }
        if let Some(omega) = a.omega_rad_per_s {
            self.check_non_negative(&field("omega_rad_per_s"), omega)?;
        }
        self.check_angle(&field("axis_deg"), a.axis_deg)?;
        self.check_point(&field("center_m"), a.center_m)?;
        for (i, v) in a.vertices_m.iter().flatten().enumerate() {
            self.check_point(&format!("{at}.vertices_m.{i}"), *v)?;
        }
        Ok(())
    }

    /// A point of the local frame: within [`MAX_OFFSET_M`] of the site's origin on both axes.
    fn check_point(&self, field: &str, p: [f64; 2]) -> Result<(), ScenarioError> {
        if p.iter().all(|c| c.is_finite() && c.abs() <= MAX_OFFSET_M) {
            Ok(())
        } else {
            Err(self.error(field, format!("must be within {} km of the site's origin (the local frame's reach), got [{}, {}]", MAX_OFFSET_M / 1000.0, p[0], p[1])))
        }
    }

    fn check_angle(&self, field: &str, deg: f64) -> Result<(), ScenarioError> {
        if deg.is_finite() && deg.abs() <= 360.0 { Ok(()) } else { Err(self.error(field, format!("must be an angle in [-360, 360] degrees, got {deg}"))) }
    }

    /// The site, `[run]`, `[mission]`'s timing and `[agent]`, then each part of the scenario.
    fn validate_run(&self) -> Result<(), ScenarioError> {
        let s = &self.scenario;
        let positive = |field: &str, v: f64| self.check_positive(field, v);
        let non_negative = |field: &str, v: f64| self.check_non_negative(field, v);
        match (s.site.origin_lat_deg, s.site.origin_lon_deg) {
            (Some(lat), _) if !(-90.0..=90.0).contains(&lat) => return Err(self.error("site.origin_lat_deg", format!("must be in [-90, 90], got {lat}"))),
            (_, Some(lon)) if !(-180.0..=180.0).contains(&lon) => return Err(self.error("site.origin_lon_deg", format!("must be in [-180, 180], got {lon}"))),
            (Some(_), None) => return Err(self.error("site.origin_lat_deg", "give origin_lon_deg too")),
            (None, Some(_)) => return Err(self.error("site.origin_lon_deg", "give origin_lat_deg too")),
            _ => {}
        }
        if let Some(r) = &s.run {
            positive("run.duration_s", r.duration_s)?;
            positive("run.tick_hz", r.tick_hz)?;
            positive("run.grace_s", r.grace_s)?;
            if let Some(s) = r.startup_s {
                positive("run.startup_s", s)?;
            }
            positive("run.metrics_hz", r.metrics_hz)?;
            if let Some(from) = r.metrics_from_s {
                non_negative("run.metrics_from_s", from)?;
                if from >= r.duration_s {
                    return Err(self.error("run.metrics_from_s", format!("must be before the run's end ({} s)", r.duration_s)));
                }
            }
            if s.fleet.is_empty() {
                return Err(self.error("fleet", "a run needs at least one [[fleet]] entry"));
            }
        }
        if let Some(r) = &s.run
            && s.agent.control_hz > r.tick_hz
        {
            return Err(self.error(
                "agent.control_hz",
                format!("must not exceed run.tick_hz ({} Hz): the agent runs one cycle a tick, so it cannot control faster, got {}", r.tick_hz, s.agent.control_hz),
            ));
        }
        if let Some(r) = &s.run
            && s.agent.beacon_hz > r.tick_hz
        {
            return Err(self.error(
                "agent.beacon_hz",
                format!("must not exceed run.tick_hz ({} Hz): a buoy sends at most one beacon a tick, got {}", r.tick_hz, s.agent.beacon_hz),
            ));
        }
        non_negative("mission.start_s", s.mission.start_s)?;
        positive("mission.rebroadcast_s", s.mission.rebroadcast_s)?;
        positive("agent.control_hz", s.agent.control_hz)?;
        positive("agent.beacon_hz", s.agent.beacon_hz)?;
        positive("agent.neighbour_expiry_s", s.agent.neighbour_expiry_s)?;
        self.validate_fleet()?;
        self.validate_world()?;
        self.validate_serial()?;
        self.validate_plan_and_expectations()?;
        self.validate_radio()?;
        self.validate_security()?;
        self.validate_operator()
    }

    /// `[[operator]]`: each entry's command and its parameters, against the fleet and the run.
    fn validate_operator(&self) -> Result<(), ScenarioError> {
        let s = &self.scenario;
        let duration_s = s.run.as_ref().map_or(f64::INFINITY, |r| r.duration_s);
        for (i, e) in s.operator.iter().enumerate() {
            e.check(self.fleet_size(), duration_s).map_err(|(field, message)| self.error(&format!("operator.{i}.{field}"), message))?;
            if let Some(a) = &e.area {
                self.validate_area(a, &format!("operator.{i}.area"))?;
                self.area_target(a, &format!("operator.{i}.area"), None)?;
            }
            if let Some(c) = e.center_m {
                self.check_point(&format!("operator.{i}.center_m"), c)?;
            }
        }
        Ok(())
    }

    /// Adds the entries of an `operator.toml` (`--replay-operator`), checked as the scenario's own;
    /// an error names `file` and the entry.
    pub fn add_operator(&mut self, entries: Vec<operator::OperatorEntry>, file: &Path) -> Result<(), ScenarioError> {
        let before = self.scenario.operator.len();
        self.scenario.operator.extend(entries);
        if let Err(mut e) = self.validate_operator() {
            if let Some(k) = e.field.strip_prefix("operator.").and_then(|rest| rest.split('.').next()).and_then(|k| k.parse::<usize>().ok())
                && k >= before
            {
                e.field = e.field.replacen(&format!("operator.{k}"), &format!("operator.{}", k - before), 1);
                e.file = file.to_owned();
                e.line = None;
            }
            return Err(e);
        }
        Ok(())
    }

    /// The operator's entries, in the order they take effect.
    pub fn operator_schedule(&self) -> Vec<operator::OperatorEntry> {
        let mut entries = self.scenario.operator.clone();
        entries.sort_by(|a, b| a.at_s.total_cmp(&b.at_s));
        entries
    }

    /// An `[area]`-like table's target area, checked as `[area]` is.
    pub fn target_of(&self, a: &AreaSection, at: &str) -> Result<TargetSpec, ScenarioError> {
        self.validate_area(a, at)?;
        self.area_target(a, at, None)
    }

    /// Each `[[fleet]]` entry: its size, where it starts, its overrides.
    fn validate_fleet(&self) -> Result<(), ScenarioError> {
        let s = &self.scenario;
        let positive = |field: &str, v: f64| self.check_positive(field, v);
        for (i, f) in s.fleet.iter().enumerate() {
            let at = |field: &str| format!("fleet.{i}.{field}");
            if f.count < 1 {
                return Err(self.error(&at("count"), format!("must be at least 1, got {}", f.count)));
            }
            // Far beyond any host (`orchestrator run` checks the host's own limit before it starts),
            // and small enough that fleet sizes add up without overflow.
            if f.count > MAX_FLEET_ENTRY {
                return Err(self.error(&at("count"), format!("must be at most {MAX_FLEET_ENTRY}, got {}", f.count)));
            }
            if f.launch.is_some() {
                return Err(self.error(&at("launch"), "names a launch point of a site file: needs [site] geojson"));
            }
            match (&f.positions_m, &f.launch_m) {
                (Some(p), None) if p.len() != f.count => {
                    return Err(self.error(&at("positions_m"), format!("lists {} positions for count = {}", p.len(), f.count)));
                }
                (Some(_), Some(_)) => return Err(self.error(&at("launch_m"), "give positions_m or launch_m, not both")),
                (None, None) => return Err(self.error(&at("count"), "needs positions_m, launch_m or (a site file's launch point) launch")),
                _ => {}
            }
            positive(&at("spacing_m"), f.spacing_m)?;
            for (k, p) in f.positions_m.iter().flatten().enumerate() {
                self.check_point(&format!("fleet.{i}.positions_m.{k}"), *p)?;
            }
            if let Some(p) = f.launch_m {
                self.check_point(&at("launch_m"), p)?;
            }
            if let Some(h) = f.heading_deg {
                self.check_angle(&at("heading_deg"), h)?;
            }
            if let Some(v) = f.max_speed_mps {
                positive(&at("max_speed_mps"), v)?;
            }
            if let Some(v) = f.battery_wh {
                positive(&at("battery_wh"), v)?;
            }
        }
        Ok(())
    }

    /// `[world]`: GPS, compass, wind and current.
    fn validate_serial(&self) -> Result<(), ScenarioError> {
        let s = &self.scenario.serial;
        for (field, baud) in [("serial.nmea_baud", s.nmea_baud), ("serial.motor_baud", s.motor_baud)] {
            if !swarm_core::serial::BAUD_RATES.contains(&baud) {
                return Err(self.error(field, format!("{baud} is not one of {:?}", swarm_core::serial::BAUD_RATES)));
            }
        }
        for (field, f) in [("serial.garbled", s.garbled), ("serial.dropped", s.dropped)] {
            if !(0.0..=1.0).contains(&f) {
                return Err(self.error(field, format!("a fraction of the sentences, in [0, 1]; got {f}")));
            }
        }
        if s.garbled + s.dropped > 1.0 {
            return Err(self.error("serial.dropped", format!("garbled and dropped add up to more than every sentence: {} + {}", s.garbled, s.dropped)));
        }
        self.check_positive("serial.watchdog_s", s.watchdog_s)?;
        self.check_positive("serial.status_hz", s.status_hz)?;
        Ok(())
    }

    /// `[hosts]`: names, the endpoint, the split and the timeout.
    fn validate_hosts(&self) -> Result<(), ScenarioError> {
        let h = &self.scenario.hosts;
        let mut seen = std::collections::BTreeSet::new();
        for (i, name) in h.remote.iter().enumerate() {
            let field = format!("hosts.remote.{i}");
            if !valid_host_name(name) || name == LOCAL_HOST {
                return Err(self.error(&field, format!("{name:?} is not a host name: letters, digits, '-' and '_', at most 64, and not \"{LOCAL_HOST}\"")));
            }
            if !seen.insert(name) {
                return Err(self.error(&field, format!("host {name:?} is named twice")));
            }
        }
        if tcp_endpoint(&h.listen).is_none() {
            return Err(self.error("hosts.listen", format!("{:?} is not tcp/ADDR:PORT (with a port below 65535: the radio takes the next)", h.listen)));
        }
        self.check_positive("hosts.join_timeout_s", h.join_timeout_s)?;
        if h.key_file.is_some() && h.remote.is_empty() {
            return Err(self.error("hosts.key_file", "a key for hosts, but hosts.remote names none"));
        }
        if !h.buoys.is_empty() {
            for name in h.buoys.keys() {
                if name != LOCAL_HOST && !h.remote.contains(name) {
                    return Err(self.error(&format!("hosts.buoys.{name}"), format!("{name:?} is not in hosts.remote (nor \"{LOCAL_HOST}\")")));
                }
            }
            for name in std::iter::once(LOCAL_HOST).chain(h.remote.iter().map(String::as_str)) {
                if !h.buoys.contains_key(name) {
                    return Err(self.error("hosts.buoys", format!("gives no count for {name:?}: give every host's, or none for an even split")));
                }
            }
            let total: usize = h.buoys.values().sum();
            if self.scenario.run.is_some() && total != self.fleet_size() {
                return Err(self.error("hosts.buoys", format!("places {total} buoys; the fleet has {}", self.fleet_size())));
            }
        }
        Ok(())
    }

    /// The hosts' key from `[hosts] key_file`, if it names one: read and checked, the error
    /// naming the file.
    pub fn host_key(&self) -> Result<Option<String>, ScenarioError> {
        let Some(file) = &self.scenario.hosts.key_file else { return Ok(None) };
        let path = self.path.parent().unwrap_or(Path::new("")).join(file);
        let text = std::fs::read_to_string(&path).map_err(|e| self.error("hosts.key_file", format!("cannot read {}: {e}", path.display())))?;
        let key = text.trim();
        if !valid_host_key(key) {
            return Err(self.error("hosts.key_file", format!("{} does not hold a key: 16 to 256 printable characters without spaces", path.display())));
        }
        Ok(Some(key.to_owned()))
    }

    /// The hosts of a run and each one's buoys (by index into the fleet): the orchestrator's own
    /// machine first, as `[hosts] buoys` says or in an even split in buoy order.
    pub fn placement(&self) -> Vec<(String, std::ops::Range<usize>)> {
        let h = &self.scenario.hosts;
        let names: Vec<String> = std::iter::once(LOCAL_HOST.to_owned()).chain(h.remote.iter().cloned()).collect();
        let n = self.fleet_size();
        let counts: Vec<usize> = if h.buoys.is_empty() {
            (0..names.len()).map(|k| n / names.len() + usize::from(k < n % names.len())).collect()
        } else {
            names.iter().map(|name| h.buoys[name]).collect()
        };
        let mut start = 0;
        names
            .into_iter()
            .zip(counts)
            .map(|(name, count)| {
                let range = start..start + count;
                start += count;
                (name, range)
            })
            .collect()
    }

    /// Whether the field build's NMEA line can carry the sentences at the scenario's rates
    /// (checked only when a run uses it: the lockstep build has no line).
    pub fn check_serial_line(&self) -> Result<(), ScenarioError> {
        let s = &self.scenario.serial;
        if let Some(run) = &self.scenario.run {
            let needed = nmea_bytes_per_s(self.scenario.world.gps.rate_hz, run.tick_hz) * swarm_core::serial::BITS_PER_BYTE;
            if needed > f64::from(s.nmea_baud) {
                return Err(self.error(
                    "serial.nmea_baud",
                    format!(
                        "{} baud cannot carry GGA and RMC at {} Hz and HDT at {} Hz ({needed:.0} bit/s at their longest): use a faster line or a lower rate",
                        s.nmea_baud, self.scenario.world.gps.rate_hz, run.tick_hz
                    ),
                ));
            }
        }
        Ok(())
    }

    fn validate_world(&self) -> Result<(), ScenarioError> {
        let s = &self.scenario;
        let positive = |field: &str, v: f64| self.check_positive(field, v);
        let non_negative = |field: &str, v: f64| self.check_non_negative(field, v);
        let g = &s.world.gps;
        positive("world.gps.rate_hz", g.rate_hz)?;
        non_negative("world.gps.noise_m", g.noise_m)?;
        non_negative("world.gps.bias_m", g.bias_m)?;
        positive("world.gps.bias_time_s", g.bias_time_s)?;
        non_negative("world.gps.latency_s", g.latency_s)?;
        non_negative("world.gps.velocity_noise_mps", g.velocity_noise_mps)?;
        non_negative("world.gps.dropouts_per_hour", g.dropouts_per_hour)?;
        positive("world.gps.dropout_mean_s", g.dropout_mean_s)?;
        for (i, [a, b]) in g.outages_s.iter().enumerate() {
            if !(*a >= 0.0 && a < b && b.is_finite()) {
                return Err(self.error(&format!("world.gps.outages_s.{i}"), format!("an outage [{a}, {b}] must start at 0 s or later, before it ends")));
            }
        }
        non_negative("world.compass.noise_deg", s.world.compass.noise_deg)?;
        non_negative("world.compass.bias_deg", s.world.compass.bias_deg)?;
        let w = &s.world.wind;
        non_negative("world.wind.speed_mps", w.speed_mps)?;
        non_negative("world.wind.gust_mps", w.gust_mps)?;
        positive("world.wind.gust_time_s", w.gust_time_s)?;
        if !(0.0..=0.1).contains(&w.surface_drift) {
            return Err(self.error("world.wind.surface_drift", format!("must be in [0, 0.1], got {}", w.surface_drift)));
        }
        self.check_angle("world.wind.towards_deg", w.towards_deg)?;
        let c = &s.world.current;
        non_negative("world.current.gyre_radius_m", c.gyre_radius_m)?;
        self.check_point("world.current.gyre_center_m", c.gyre_center_m)?;
        for (field, v) in [("world.current.drift_mps", (c.drift_mps[0].hypot(c.drift_mps[1]))), ("world.current.gyre_speed_mps", c.gyre_speed_mps.abs())] {
            if !(v <= MAX_CURRENT_MPS) {
                return Err(self.error(field, format!("must be at most {MAX_CURRENT_MPS} m/s (faster than any buoy), got {v}")));
            }
        }
        Ok(())
    }

    /// The mission plan's order, the speed trial, and `[[expect]]`.
    fn validate_plan_and_expectations(&self) -> Result<(), ScenarioError> {
        let s = &self.scenario;
        let positive = |field: &str, v: f64| self.check_positive(field, v);
        let non_negative = |field: &str, v: f64| self.check_non_negative(field, v);
        let mut previous = s.mission.start_s;
        for (i, leg) in s.mission.plan.iter().enumerate() {
            if !(leg.at_s > previous) {
                return Err(self.error(&format!("mission.plan.{i}.at_s"), format!("legs must come in order, after {previous} s; got {}", leg.at_s)));
            }
            previous = leg.at_s;
        }
        if let Some(t) = &s.trial {
            positive("trial.course_m", t.course_m)?;
        }
        let partitioned = s.radio.events.iter().any(|e| matches!(e, radio_model::Event::Partition { .. }));
        for (i, e) in s.expect.iter().enumerate() {
            if e.metric == crate::expect::Metric::ReconnectS && !partitioned {
                return Err(self.error(&format!("expect.{i}.metric"), "reconnect_s needs a partition in [[radio.events]]"));
            }
            non_negative(&format!("expect.{i}.value"), e.value)?;
            for (name, t) in [("from_s", e.from_s), ("until_s", e.until_s)] {
                if let Some(t) = t {
                    non_negative(&format!("expect.{i}.{name}"), t)?;
                }
            }
            if let (Some(a), Some(b)) = (e.from_s, e.until_s)
                && a >= b
            {
                return Err(self.error(&format!("expect.{i}.until_s"), format!("must be after from_s: the window [{a}, {b}) must start before it ends")));
            }
        }
        Ok(())
    }

    /// `[radio]`: the model, its parameters and its scripted events.
    fn validate_radio(&self) -> Result<(), ScenarioError> {
        let s = &self.scenario;
        let positive = |field: &str, v: f64| self.check_positive(field, v);
        let non_negative = |field: &str, v: f64| self.check_non_negative(field, v);
        if let Some(r) = s.radio.range_m {
            non_negative("radio.range_m", r)?;
        }
        if let Some(r) = s.radio.station_range_m {
            non_negative("radio.station_range_m", r)?;
        }
        non_negative("radio.latency_s", s.radio.latency_s)?;
        self.check_point("radio.ground_station_m", self.ground_station_m())?;
        s.radio.physical.check().map_err(|(field, message)| self.error(&format!("radio.physical.{field}"), message))?;
        for (field, set) in [("radio.range_m", s.radio.range_m.is_some()), ("radio.station_range_m", s.radio.station_range_m.is_some())] {
            if s.radio.model == radio_model::ModelKind::Physical && set {
                return Err(self.error(field, "only applies to model = \"simple\"; the physical model's range follows from its link budget"));
            }
        }
        let names: Vec<String> = (0..self.fleet_size()).map(|i| format!("b{i}")).chain(["gs".to_owned()]).collect();
        for (i, e) in s.radio.events.iter().enumerate() {
            let at = |f: &str| format!("radio.events.{i}.{f}");
            let (from, until) = e.window();
            non_negative(&at("from_s"), from)?;
            if !(until > from) {
                return Err(self.error(&at("until_s"), format!("must be after from_s: the window [{from}, {until}) must start before it ends")));
            }
            match e {
                radio_model::Event::Loss { value, to, .. } => {
                    for (name, v) in std::iter::once(("value", value)).chain(to.iter().map(|t| ("to", t))) {
                        if !(0.0..=1.0).contains(v) {
                            return Err(self.error(&at(name), format!("a loss probability must be in [0, 1], got {v}")));
                        }
                    }
                }
                radio_model::Event::Latency { value, to, .. } => {
                    for (name, v) in std::iter::once(("value", value)).chain(to.iter().map(|t| ("to", t))) {
                        non_negative(&at(name), *v)?;
                    }
                }
                radio_model::Event::Attenuation { value, to, .. } => {
                    non_negative(&at("value"), *value)?;
                    if let Some(to) = to {
                        non_negative(&at("to"), *to)?;
                    }
                }
                radio_model::Event::Jam { radius_m, center_m, .. } => {
                    positive(&at("radius_m"), *radius_m)?;
                    self.check_point(&at("center_m"), *center_m)?;
                }
                radio_model::Event::Partition { groups, .. } => {
                    for n in groups.iter().flatten() {
                        if !names.contains(n) {
                            return Err(self.error(&at("groups"), format!("no radio node {n:?}: buoys are b0 to b{}, the ground station gs", names.len() - 2)));
                        }
                    }
                }
            }
        }
        if !(0.0..=1.0).contains(&s.radio.loss) {
            return Err(self.error("radio.loss", format!("must be in [0, 1], got {}", s.radio.loss)));
        }
        Ok(())
    }

    /// `[security]`: keys that parse.
    fn validate_security(&self) -> Result<(), ScenarioError> {
        let s = &self.scenario;
        let sec = &s.security;
        if let Some(k) = &sec.swarm_key {
            swarm_core::auth::SwarmKey::from_hex(k).map_err(|e| self.error("security.swarm_key", e.to_string()))?;
        }
        if let Some(k) = &sec.mission_signing_key {
            swarm_core::auth::MissionSigner::from_hex(k).map_err(|e| self.error("security.mission_signing_key", e.to_string()))?;
        }
        if let Some(k) = &sec.mission_public_key {
            swarm_core::auth::MissionVerifier::from_hex(k).map_err(|e| self.error("security.mission_public_key", e.to_string()))?;
        }
        Ok(())
    }

    /// What the run will do differently from what a setting seems to say.
    fn warnings(&self) -> Vec<String> {
        let s = &self.scenario;
        let mut out = Vec::new();
        let sec = &s.security;
        if let Some(public) = &sec.mission_public_key {
            let matches = sec.mission_signing_key.as_ref().and_then(|k| swarm_core::auth::MissionSigner::from_hex(k).ok()).map(|k| k.verifier().to_hex());
            if matches.as_deref() != Some(public.trim()) {
                out.push(self.error("security.mission_public_key", "is not the ground station's signing key's: every buoy will reject every mission").to_string());
            }
        }
        if let Some(site) = &self.site {
            let on_land = |p: [f64; 2]| !site.water.contains(Vec2::from(p));
            for (i, f) in s.fleet.iter().enumerate() {
                for (k, p) in f.launch_m.iter().chain(f.positions_m.iter().flatten()).enumerate() {
                    if on_land(*p) {
                        let field = if f.launch_m.is_some() { format!("fleet.{i}.launch_m") } else { format!("fleet.{i}.positions_m.{k}") };
                        out.push(self.error(&field, format!("[{:.1}, {:.1}] is not on the site's water: its buoys will be aground from the start", p[0], p[1])).to_string());
                    }
                }
            }
            if let Some(a) = &s.area
                && on_land(a.center_m)
                && a.vertices_m.is_none()
            {
                out.push(self.error("area.center_m", "the area's centre is not on the site's water (`orchestrator preflight` checks the whole area)").to_string());
            }
        }
        if let Some(r) = &s.run {
            let tick_s = 1.0 / r.tick_hz;
            if s.radio.model == radio_model::ModelKind::Simple && s.radio.latency_s < tick_s {
                out.push(self.error(
                    "radio.latency_s",
                    format!(
                        "{} s is below one tick ({tick_s} s): a message sent at one tick is delivered at the next at the earliest, so every message will take {tick_s} s",
                        s.radio.latency_s
                    ),
                )
                .to_string());
            }
        }
        out
    }

    /// Every check of a loaded scenario (again, after a program changed it: `degrade`).
    pub fn validate(&self) -> Result<(), ScenarioError> {
        self.validate_run()?;
        self.validate_hosts()?;
        let s = &self.scenario;
        let a = self.area()?;
        let positive = |field: &str, v: f64| self.check_positive(field, v);
        let non_negative = |field: &str, v: f64| self.check_non_negative(field, v);
        self.validate_area(a, "area")?;
        for (i, leg) in s.mission.plan.iter().enumerate() {
            self.validate_area(&leg.area, &format!("mission.plan.{i}.area"))?;
        }
        self.legs()?;
        if let Some(r) = s.metrics.sensing_radius_m {
            positive("metrics.sensing_radius_m", r)?;
        }
        if let Some(sw) = &s.sweep {
            if sw.n < 1 {
                return Err(self.error("sweep.n", format!("must be at least 1, got {}", sw.n)));
            }
            positive("sweep.v0_mps", sw.v0_mps)?;
            positive("sweep.fast_factor", sw.fast_factor)?;
            if sw.omega_bar.is_empty() {
                return Err(self.error("sweep.omega_bar", "must list at least one frequency"));
            }
            for w in &sw.omega_bar {
                positive("sweep.omega_bar", *w)?;
            }
            if sw.rho_f.is_empty() {
                return Err(self.error("sweep.rho_f", "must list at least one fraction"));
            }
            for rho in &sw.rho_f {
                if !(0.0..=1.0).contains(rho) {
                    return Err(self.error("sweep.rho_f", format!("must be in [0, 1], got {rho}")));
                }
            }
            if sw.seeds.is_empty() {
                return Err(self.error("sweep.seeds", "must list at least one seed"));
            }
            let p = &sw.protocol;
            positive("sweep.protocol.dt", p.dt)?;
            non_negative("sweep.protocol.warmup", p.warmup)?;
            non_negative("sweep.protocol.warmup_periods", p.warmup_periods)?;
            non_negative("sweep.protocol.window", p.window)?;
            non_negative("sweep.protocol.window_periods", p.window_periods)?;
            if p.window <= 0.0 && p.window_periods <= 0.0 {
                return Err(self.error("sweep.protocol.window", "window and window_periods cannot both be zero"));
            }
            for (field, v) in [
                ("sweep.protocol.steps_per_period", p.steps_per_period),
                ("sweep.protocol.samples_per_period", p.samples_per_period),
                ("sweep.protocol.min_samples", p.min_samples),
            ] {
                if v < 1 {
                    return Err(self.error(field, "must be at least 1"));
                }
            }
            if p.max_samples < p.min_samples {
                return Err(self.error("sweep.protocol.max_samples", "must be at least min_samples"));
            }
        }
        Ok(())
    }
}

/// Reads, parses and validates a scenario file.
pub fn load(path: &Path) -> Result<Loaded, ScenarioError> {
    let text = std::fs::read_to_string(path).map_err(|e| ScenarioError {
        file: path.to_owned(),
        line: None,
        field: String::new(),
        message: format!("cannot read: {e}"),
    })?;
    parse(path, text)
}

/// Parses and validates scenario text; `path` names it in errors.
pub fn parse(path: &Path, text: String) -> Result<Loaded, ScenarioError> {
    let scenario: Scenario = toml::from_str(&text).map_err(|e| {
        let span = e.span();
        ScenarioError {
            file: path.to_owned(),
            line: span.as_ref().map(|s| line_of(&text, s.start)),
            field: span.map(|s| field_at(&text, s.start)).unwrap_or_default(),
            message: e.message().trim().to_owned(),
        }
    })?;
    reject_non_finite(path, &text)?;
    let mut loaded = Loaded { path: path.to_owned(), text, scenario, site: None, warnings: Vec::new() };
    loaded.place_on_site()?;
    loaded.validate()?;
    loaded.warnings = loaded.warnings();
    Ok(loaded)
}

impl Loaded {
    /// With `[site] geojson`: loads the site file and puts its area, launch points and ground
    /// station into the scenario, refusing any the scenario also gives.
    fn place_on_site(&mut self) -> Result<(), ScenarioError> {
        let Some(geojson) = self.scenario.site.geojson.clone() else { return Ok(()) };
        for (field, given) in [("site.origin_lat_deg", self.scenario.site.origin_lat_deg.is_some()), ("site.origin_lon_deg", self.scenario.site.origin_lon_deg.is_some())] {
            if given {
                return Err(self.error(field, "the site file's datum is the origin: give one or the other"));
            }
        }
        let file = self.path.parent().unwrap_or(Path::new("")).join(&geojson);
        let site = site::load(&file)?;
        let in_file = format!("the site file {} gives it", file.display());
        match (&self.scenario.area, &site.area) {
            (Some(_), Some(_)) => return Err(self.error("area", format!("{in_file}: give one or the other"))),
            (None, Some(a)) => self.scenario.area = Some(a.clone()),
            _ => {}
        }
        match (self.scenario.radio.ground_station_m, site.ground_station_m) {
            (Some(_), Some(_)) => return Err(self.error("radio.ground_station_m", format!("{in_file}: give one or the other"))),
            (None, Some(g)) => self.scenario.radio.ground_station_m = Some(g),
            _ => {}
        }
        let names = site.launches.iter().map(|l| format!("{:?}", l.name)).collect::<Vec<_>>().join(", ");
        for i in 0..self.scenario.fleet.len() {
            let f = &self.scenario.fleet[i];
            let name = match (&f.launch, &f.positions_m, &f.launch_m, site.launches.as_slice()) {
                (Some(name), None, None, _) => name.clone(),
                (Some(_), _, _, _) => return Err(self.error(&format!("fleet.{i}.launch"), "give launch, launch_m or positions_m, only one")),
                (None, None, None, [only]) => only.name.clone(),
                _ => continue,
            };
            let launch = site.launch(&name).ok_or_else(|| {
                self.error(&format!("fleet.{i}.launch"), format!("the site file {} has no launch point {name:?}; it has {}", file.display(), if names.is_empty() { "none".into() } else { names.clone() }))
            })?;
            let f = &mut self.scenario.fleet[i];
            f.launch_m = Some(launch.position_m);
            f.launch = None;
        }
        self.site = Some(site);
        Ok(())
    }
}

/// No number anywhere in a scenario may be `nan` or infinite: TOML allows them, and any one of
/// them, wherever it stands, would reach a model or a geometry routine as garbage. Checked on the
/// document itself, so that no field can be forgotten.
fn reject_non_finite(path: &Path, text: &str) -> Result<(), ScenarioError> {
    fn walk(value: &toml::Value, at: &mut Vec<String>) -> Option<(String, f64)> {
        match value {
            toml::Value::Float(f) if !f.is_finite() => Some((at.join("."), *f)),
            toml::Value::Array(items) => items.iter().enumerate().find_map(|(i, v)| {
                at.push(i.to_string());
                let found = walk(v, at);
                at.pop();
                found
            }),
            toml::Value::Table(t) => t.iter().find_map(|(k, v)| {
                at.push(k.clone());
                let found = walk(v, at);
                at.pop();
                found
            }),
            _ => None,
        }
    }
    let Ok(doc) = text.parse::<toml::Table>() else { return Ok(()) };
    match walk(&toml::Value::Table(doc), &mut Vec::new()) {
        None => Ok(()),
        Some((field, v)) => Err(ScenarioError {
            file: path.to_owned(),
            line: locate(text, &field),
            message: format!("must be a finite number, got {v}"),
            field,
        }),
    }
}

fn line_of(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())].bytes().filter(|b| *b == b'\n').count() + 1
}

type Doc<'a> = toml::de::DeTable<'a>;

/// The line of a dotted field path (`sweep.protocol.dt`, `fleet.2.count`), or of the nearest
/// enclosing table that the file has.
fn locate(text: &str, field: &str) -> Option<usize> {
    let doc = Doc::parse(text).ok()?;
    let mut table: &Doc = doc.get_ref();
    let mut value: Option<&toml::de::DeValue> = None;
    let mut found: Option<usize> = None;
    for part in field.split('.') {
        if let Some(v) = value {
            match v {
                toml::de::DeValue::Table(t) => table = t,
                toml::de::DeValue::Array(items) => {
                    let item = part.parse::<usize>().ok().and_then(|i| items.get(i))?;
                    found = Some(item.span().start);
                    match item.get_ref() {
                        toml::de::DeValue::Table(t) => {
                            table = t;
                            value = None;
                            continue;
                        }
                        _ => break,
                    }
                }
                _ => break,
            }
        }
        let Some((key, v)) = table.iter().find(|(k, _)| k.get_ref().as_ref() == part) else { break };
        found = Some(key.span().start);
        value = Some(v.get_ref());
    }
    found.map(|offset| line_of(text, offset))
}

/// Every key of the document with its dotted path, key span and value span (tables' value spans
/// cover only their header).
fn entries(text: &str) -> Vec<(String, std::ops::Range<usize>, std::ops::Range<usize>)> {
    fn walk(table: &Doc, prefix: &str, out: &mut Vec<(String, std::ops::Range<usize>, std::ops::Range<usize>)>) {
        for (key, value) in table.iter() {
            let path = if prefix.is_empty() { key.get_ref().to_string() } else { format!("{prefix}.{}", key.get_ref()) };
            out.push((path.clone(), key.span(), value.span()));
            match value.get_ref() {
                toml::de::DeValue::Table(t) => walk(t, &path, out),
                toml::de::DeValue::Array(items) => {
                    for (i, item) in items.iter().enumerate() {
                        if let toml::de::DeValue::Table(t) = item.get_ref() {
                            walk(t, &format!("{path}.{i}"), out);
                        }
                    }
                }
                _ => {}
            }
        }
    }
    let mut out = Vec::new();
    if let Ok(doc) = Doc::parse(text) {
        walk(doc.get_ref(), "", &mut out);
    }
    out
}

/// The dotted path of the key at byte `offset`: the innermost whose key or value holds it, or else
/// the last key before it.
fn field_at(text: &str, offset: usize) -> String {
    let all = entries(text);
    let holding = all
        .iter()
        .filter(|(_, k, v)| k.contains(&offset) || (v.start <= offset && offset < v.end))
        .min_by_key(|(_, k, v)| (v.end - v.start).min(k.end - k.start));
    if let Some((path, _, _)) = holding {
        return path.clone();
    }
    all.iter().filter(|(_, k, _)| k.start <= offset).max_by_key(|(_, k, _)| k.start).map(|(p, _, _)| p.clone()).unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"
[scenario]
name = "t"

[area]
shape = "peanut"
r0_m = 1.0
omega_rad_per_s = 0.5

[sweep]
n = 20
v0_mps = 1.0
omega_bar = [0.1, 1.0]
rho_f = [0.0]
seeds = [1]

[sweep.protocol]
dt = 0.01
steps_per_period = 40
warmup = 10.0
warmup_periods = 1.0
window = 10.0
window_periods = 1.0
samples_per_period = 8
min_samples = 10
max_samples = 100
"#;

    fn err(text: &str) -> ScenarioError {
        parse(Path::new("s.toml"), text.to_owned()).expect_err("must be rejected")
    }

    #[test]
    fn the_serial_lines_are_checked_by_name() {
        let base = format!("{GOOD}\n[serial]\nnmea_baud = 38400\ngarbled = 0.1\ndropped = 0.1\n");
        parse(Path::new("s.toml"), base.clone()).unwrap();
        for (from, to, field, says) in [
            ("nmea_baud = 38400", "nmea_baud = 12345", "serial.nmea_baud", "not one of"),
            ("garbled = 0.1", "garbled = 1.5", "serial.garbled", "[0, 1]"),
            ("dropped = 0.1", "dropped = 0.95", "serial.dropped", "more than every sentence"),
        ] {
            let e = err(&base.replace(from, to));
            assert_eq!(e.field, field, "{e}");
            assert!(e.line.is_some() && e.message.contains(says), "{e}");
        }
    }

    #[test]
    fn good_scenario_parses() {
        let l = parse(Path::new("s.toml"), GOOD.to_owned()).unwrap();
        assert_eq!(l.sweep().unwrap().n, 20);
    }

    #[test]
    fn unknown_key_names_file_line_and_field() {
        let e = err(&GOOD.replace("v0_mps = 1.0", "v0_mps = 1.0\nspeed_limit = 3"));
        assert_eq!(e.line, Some(13), "{e}");
        assert!(e.message.contains("speed_limit"), "{e}");
        assert!(e.to_string().starts_with("s.toml:13: sweep.speed_limit: unknown field"), "{e}");
    }

    #[test]
    fn wrong_type_names_the_field() {
        let e = err(&GOOD.replace("v0_mps = 1.0", "v0_mps = \"fast\""));
        assert_eq!((e.line, e.field.as_str()), (Some(12), "sweep.v0_mps"), "{e}");
    }

    #[test]
    fn alpha_outside_range_is_rejected() {
        let e = err(&GOOD.replace("omega_rad_per_s = 0.5", "alpha = 2.5"));
        assert_eq!((e.line, e.field.as_str()), (Some(8), "area.alpha"), "{e}");
        assert!(e.message.contains("[0, 2]"), "{e}");
    }

    #[test]
    fn n_below_one_is_rejected() {
        let e = err(&GOOD.replace("n = 20", "n = 0"));
        assert_eq!((e.line, e.field.as_str()), (Some(11), "sweep.n"), "{e}");
        let e = err(&GOOD.replace("n = 20", "n = -3"));
        assert_eq!((e.line, e.field.as_str()), (Some(11), "sweep.n"), "{e}");
    }

    #[test]
    fn negative_speed_is_rejected() {
        let e = err(&GOOD.replace("v0_mps = 1.0", "v0_mps = -1.0"));
        assert_eq!((e.line, e.field.as_str()), (Some(12), "sweep.v0_mps"), "{e}");
    }

    #[test]
    fn nested_field_is_located() {
        let e = err(&GOOD.replace("dt = 0.01", "dt = 0.0"));
        assert_eq!((e.line, e.field.as_str()), (Some(18), "sweep.protocol.dt"), "{e}");
    }

    fn run_scenario(extra: &str) -> String {
        format!(
            "[area]\nshape = \"disk\"\nradius_m = 10.0\n\n[run]\nduration_s = 10.0\n\n\
             [[fleet]]\nclass = \"v1\"\ncount = 3\nlaunch_m = [0.0, 0.0]\n\n{extra}"
        )
    }

    #[test]
    fn hosts_are_checked_by_name_and_the_buoys_split_over_them() {
        let hosts = |body: &str| parse(Path::new("s.toml"), run_scenario(&format!("[hosts]\n{body}\n")));
        let l = hosts("remote = [\"b\", \"c\"]").unwrap();
        let split: Vec<(String, std::ops::Range<usize>)> = l.placement();
        assert_eq!(split, vec![("local".to_owned(), 0..1), ("b".to_owned(), 1..2), ("c".to_owned(), 2..3)]);
        let l = hosts("remote = [\"b\"]").unwrap();
        assert_eq!(l.placement(), vec![("local".to_owned(), 0..2), ("b".to_owned(), 2..3)], "the remainder on the first hosts");
        assert!(hosts("remote = [\"boat-2_b\"]").is_ok(), "letters, digits, '-' and '_'");
        let l = hosts("remote = [\"b\"]\nbuoys = { local = 0, b = 3 }").unwrap();
        assert_eq!(l.placement(), vec![("local".to_owned(), 0..0), ("b".to_owned(), 0..3)]);
        let local = parse(Path::new("s.toml"), run_scenario("")).unwrap();
        assert_eq!(local.placement(), vec![("local".to_owned(), 0..3)]);
        assert_eq!(local.host_key().unwrap(), None);
        // The key file, relative to the scenario; missing, or not a key, is an error naming it.
        struct Removed(PathBuf);
        impl Drop for Removed {
            fn drop(&mut self) {
                let _ = std::fs::remove_dir_all(&self.0);
            }
        }
        let dir = std::env::temp_dir().join(format!("bst-scenario-key-{}", std::process::id()));
        let _removed = Removed(dir.clone());
        std::fs::create_dir_all(&dir).unwrap();
        let keyed = |key: Option<&str>| {
            let _ = std::fs::remove_file(dir.join("hosts.key"));
            if let Some(k) = key {
                std::fs::write(dir.join("hosts.key"), k).unwrap();
            }
            parse(&dir.join("s.toml"), run_scenario("[hosts]\nremote = [\"b\"]\nkey_file = \"hosts.key\"\n")).unwrap().host_key()
        };
        assert_eq!(keyed(Some("a-key-of-twenty-chars\n")).unwrap().as_deref(), Some("a-key-of-twenty-chars"));
        for bad in [None, Some("short"), Some("has a space in it, sixteen+")] {
            let e = keyed(bad).unwrap_err();
            assert_eq!(e.field, "hosts.key_file", "{e}");
            assert!(e.to_string().contains("hosts.key"), "{e}");
        }
        for (body, field, says) in [
            ("remote = [\"b\", \"b\"]", "hosts.remote.1", "named twice"),
            ("remote = [\"local\"]", "hosts.remote.0", "not a host name"),
            ("remote = [\"../x\"]", "hosts.remote.0", "not a host name"),
            ("remote = [\"b\"]\nlisten = \"udp/1.2.3.4:7447\"", "hosts.listen", "tcp/ADDR:PORT"),
            ("remote = [\"b\"]\nlisten = \"tcp/1.2.3.4:65535\"", "hosts.listen", "next"),
            ("remote = [\"b\"]\nlisten = \"tcp/1.2.3.4:0\"", "hosts.listen", "tcp/ADDR:PORT"),
            ("remote = [\"b\"]\nbuoys = { local = 1, b = 1 }", "hosts.buoys", "places 2 buoys; the fleet has 3"),
            ("remote = [\"b\"]\nbuoys = { b = 3 }", "hosts.buoys", "no count for \"local\""),
            ("remote = [\"b\"]\nbuoys = { local = 1, b = 1, c = 1 }", "hosts.buoys.c", "not in hosts.remote"),
            ("remote = [\"b\"]\non_loss = \"shrug\"", "hosts.on_loss", "unknown variant"),
            ("key_file = \"hosts.key\"", "hosts.key_file", "names none"),
        ] {
            let e = hosts(body).unwrap_err();
            assert!(e.field.starts_with(field) && e.to_string().contains(says), "{body}: {e}");
            assert!(e.line.is_some(), "{e}");
        }
    }

    #[test]
    fn operator_entries_are_checked_and_name_the_entry() {
        let entry = |body: &str| run_scenario(&format!("[[operator]]\nat_s = 1.0\ncommand = \"hold\"\n\n[[operator]]\n{body}\n"));
        let ok = parse(Path::new("s.toml"), entry("at_s = 5.0\ncommand = \"gps-outage\"\nbuoy = \"b2\"\nseconds = 3.0")).unwrap();
        assert_eq!(ok.operator_schedule().iter().map(|e| e.command.name()).collect::<Vec<_>>(), ["hold", "gps-outage"]);
        let cases = [
            ("at_s = 5.0\ncommand = \"kill\"\nbuoy = \"b3\"", "operator.1.buoy", "b0 to b2"),
            ("at_s = 50.0\ncommand = \"recall\"", "operator.1.at_s", "within the run"),
            ("at_s = 5.0\ncommand = \"hold\"\nseconds = 3.0", "operator.1.seconds", "does not apply"),
            ("at_s = 5.0\ncommand = \"area\"", "operator.1.area", "needs area"),
            ("at_s = 5.0\ncommand = \"area\"\narea = { shape = \"disk\", radius_m = -1.0 }", "operator.1.area.radius_m", "positive"),
            ("at_s = 5.0\ncommand = \"jam\"\nseconds = 0.0", "operator.1.seconds", "positive"),
            ("at_s = 5.0\ncommand = \"partition\"\nseconds = 2.0\ngroups = [[\"b0\"]]", "operator.1.groups", "two groups"),
            ("at_s = 5.0\ncommand = \"explode\"", "operator.1.command", "unknown variant"),
        ];
        for (body, field, words) in cases {
            let e = err(&entry(body));
            assert_eq!(e.field, field, "{e}");
            assert!(e.message.contains(words), "{e}");
            assert!(e.line.is_some(), "located: {e}");
        }
        // A replayed file's entries are checked the same way, and an error names that file.
        let mut loaded = parse(Path::new("s.toml"), run_scenario("")).unwrap();
        let bad = operator::OperatorEntry { at_s: 2.0, buoy: Some("b7".into()), ..operator::OperatorEntry::new(operator::CommandKind::Kill) };
        let e = loaded.add_operator(vec![operator::OperatorEntry::new(operator::CommandKind::Hold), bad], Path::new("operator.toml")).unwrap_err();
        assert_eq!((e.file.as_path(), e.field.as_str()), (Path::new("operator.toml"), "operator.1.buoy"), "{e}");
    }

    #[test]
    fn an_operator_file_round_trips_and_garbage_is_an_error() {
        let dir = std::env::temp_dir().join(format!("bst-scenario-operator-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("operator.toml");
        let entries = vec![
            operator::OperatorEntry { at_s: 0.1 * 123.0, ..operator::OperatorEntry::new(operator::CommandKind::Recall) },
            operator::OperatorEntry { at_s: 20.0, groups: Some(vec![vec!["b0".into()], vec!["gs".into()]]), seconds: Some(4.0), ..operator::OperatorEntry::new(operator::CommandKind::Partition) },
        ];
        let text = entries.iter().map(operator::to_toml).collect::<Vec<_>>().join("\n");
        std::fs::write(&path, format!("{}{text}", operator::file_header(Path::new("s.toml")))).unwrap();
        assert_eq!(operator::load_file(&path).unwrap(), entries, "at_s survives to the last bit");
        use proptest::prelude::*;
        proptest!(ProptestConfig::with_cases(200), |(bytes in proptest::collection::vec(any::<u8>(), 0..300))| {
            std::fs::write(&path, &bytes).unwrap();
            let _ = operator::load_file(&path);
        });
        std::fs::write(&path, "[[operator]]\nat_s = 1.0\ncommand = \"hold\"\nwhen = 3\n").unwrap();
        let e = operator::load_file(&path).unwrap_err();
        assert_eq!((e.line, e.field.as_str()), (Some(4), "operator.0.when"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn radio_events_are_checked() {
        let bad_name = run_scenario("[[radio.events]]\nkind = \"partition\"\nfrom_s = 1.0\nuntil_s = 2.0\ngroups = [[\"b0\"], [\"b7\"]]\n");
        let e = err(&bad_name);
        assert_eq!(e.field, "radio.events.0.groups", "{e}");
        assert!(e.message.contains("\"b7\"") && e.message.contains("b0 to b2"), "{e}");
        let backwards = run_scenario("[[radio.events]]\nkind = \"loss\"\nfrom_s = 5.0\nuntil_s = 2.0\nvalue = 0.1\n");
        assert_eq!(err(&backwards).field, "radio.events.0.until_s");
        let unknown_kind = run_scenario("[[radio.events]]\nkind = \"storm\"\nfrom_s = 1.0\nuntil_s = 2.0\n");
        assert!(err(&unknown_kind).message.contains("storm"));
        let too_lossy = run_scenario("[[radio.events]]\nkind = \"loss\"\nfrom_s = 1.0\nuntil_s = 2.0\nvalue = 0.0\nto = 1.5\n");
        assert!(err(&too_lossy).message.contains("[0, 1]"));
    }

    #[test]
    fn expectations_are_checked() {
        let no_partition = run_scenario("[[expect]]\nmetric = \"reconnect_s\"\nop = \"<=\"\nvalue = 5.0\n");
        let e = err(&no_partition);
        assert_eq!((e.field.as_str(), e.line), ("expect.0.metric", Some(14)), "{e}");
        let bad_op = run_scenario("[[expect]]\nmetric = \"p_c_mean\"\nop = \"about\"\nvalue = 5.0\n");
        assert!(err(&bad_op).message.contains("about"));
        let ok = run_scenario("[[expect]]\nmetric = \"p_c_mean\"\nop = \">=\"\nvalue = 0.5\nfrom_s = 2.0\n");
        parse(Path::new("s.toml"), ok).unwrap();
    }

    #[test]
    fn every_scenario_file_parses_and_validates() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
        let mut count = 0;
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_some_and(|e| e == "toml") {
                load(&path).unwrap_or_else(|e| panic!("{e}"));
                count += 1;
            }
        }
        assert!(count >= 1, "no scenario files in {}", dir.display());
    }

    #[test]
    fn a_non_finite_number_anywhere_is_a_located_error() {
        let polygon = "[area]\nshape = \"polygon\"\nvertices_m = [[0.0, 0.0], [10.0, 0.0],\n  [nan, 8.0]]\n\n[run]\nduration_s = 10.0\n\n\
                       [[fleet]]\nclass = \"v1\"\ncount = 3\nlaunch_m = [0.0, 0.0]\n";
        let e = err(polygon);
        assert_eq!(e.field, "area.vertices_m.2.0", "{e}");
        assert_eq!(e.line, Some(4), "{e}");
        assert!(e.message.contains("finite") && e.message.contains("NaN"), "{e}");
        for (extra, field) in [
            ("[radio]\nground_station_m = [inf, 0.0]\n", "radio.ground_station_m.0"),
            ("[[radio.events]]\nkind = \"attenuation\"\nfrom_s = 1.0\nuntil_s = 2.0\nvalue = nan\n", "radio.events.0.value"),
            ("[world.current]\ndrift_mps = [-inf, 0.0]\n", "world.current.drift_mps.0"),
        ] {
            let e = err(&run_scenario(extra));
            assert_eq!(e.field, field, "{e}");
            assert!(e.line.is_some(), "{e}");
        }
    }

    #[test]
    fn control_faster_than_the_tick_is_refused_and_a_sub_tick_latency_explained() {
        let huge = run_scenario("").replace("count = 3", "count = 9223372036854775807");
        assert_eq!(err(&huge).field, "fleet.0.count");
        let e = err(&run_scenario("[agent]\ncontrol_hz = 20.0\n"));
        assert_eq!(e.field, "agent.control_hz", "{e}");
        assert!(e.message.contains("must not exceed run.tick_hz (10 Hz)"), "{e}");
        let l = parse(Path::new("s.toml"), run_scenario("[radio]\nlatency_s = 0.02\n")).unwrap();
        assert_eq!(l.warnings.len(), 1, "{:?}", l.warnings);
        assert!(l.warnings[0].contains("radio.latency_s") && l.warnings[0].contains("every message will take 0.1 s"), "{:?}", l.warnings);
        let l = parse(Path::new("s.toml"), run_scenario("[radio]\nlatency_s = 0.3\n")).unwrap();
        assert!(l.warnings.is_empty(), "{:?}", l.warnings);
    }

    /// A scenario that sets every numeric field there is (with the physical radio; the simple
    /// radio's fields are in [`EVERY_FIELD_SIMPLE`]).
    const EVERY_FIELD: &str = r#"
[site]
origin_lat_deg = 1.34
origin_lon_deg = 103.93

[area]
shape = "peanut"
r0_m = 20.0
axis_deg = 30.0
center_m = [1.0, 2.0]
omega_rad_per_s = 0.02

[metrics]
sensing_radius_m = 5.0

[run]
duration_s = 100.0
tick_hz = 10.0
seed = 3
grace_s = 5.0
metrics_hz = 1.0
metrics_from_s = 10.0
startup_s = 30.0

[mission]
start_s = 1.0
rebroadcast_s = 10.0

[[mission.plan]]
at_s = 50.0
[mission.plan.area]
shape = "disk"
radius_m = 15.0
center_m = [3.0, 4.0]

[[mission.plan]]
at_s = 60.0
[mission.plan.area]
shape = "polygon"
vertices_m = [[0.0, 0.0], [10.0, 0.0], [5.0, 8.0]]

[agent]
control_hz = 10.0
beacon_hz = 1.0
neighbour_expiry_s = 5.0

[[fleet]]
class = "v1"
count = 2
launch_m = [-20.0, 0.0]
spacing_m = 2.0
heading_deg = 90.0
max_speed_mps = 0.5
battery_wh = 50.0

[[fleet]]
class = "v2"
count = 2
positions_m = [[1.0, 1.0], [2.0, 2.0]]

[world.gps]
rate_hz = 5.0
noise_m = 0.5
bias_m = 1.0
bias_time_s = 60.0
latency_s = 0.1
velocity_noise_mps = 0.05
outages_s = [[10.0, 20.0]]
dropouts_per_hour = 0.5
dropout_mean_s = 10.0

[world.compass]
bias_deg = 2.0
noise_deg = 1.0

[world.wind]
speed_mps = 3.0
towards_deg = 45.0
gust_mps = 1.0
gust_time_s = 10.0
surface_drift = 0.02

[world.current]
drift_mps = [0.05, 0.0]
gyre_center_m = [10.0, 10.0]
gyre_radius_m = 30.0
gyre_speed_mps = 0.1

[radio]
model = "physical"
latency_s = 0.1
loss = 0.01
ground_station_m = [-30.0, 0.0]
relay_hops = 2

[radio.physical]
frequency_hz = 2.44e9
tx_power_dbm = 8.0
antenna_gain_dbi = 2.1
sensitivity_dbm = -103.0
buoy_antenna_m = 0.3
station_antenna_m = 2.0
far_exponent = 4.0
shadowing_db = 4.0
shadowing_time_s = 10.0
burst_enter = 0.01
burst_exit = 0.25
data_rate_bps = 250000.0
overhead_bytes = 30.0
processing_s = 0.005
jitter_s = 0.002
cca_threshold_dbm = -85.0
backoff_unit_s = 0.00032
min_backoff_exponent = 3
max_backoff_exponent = 5
max_backoffs = 4
turnaround_s = 0.000192

[[radio.events]]
kind = "loss"
from_s = 10.0
until_s = 20.0
value = 0.1
to = 0.2

[[radio.events]]
kind = "latency"
from_s = 10.0
until_s = 20.0
value = 0.1
to = 0.2

[[radio.events]]
kind = "attenuation"
from_s = 10.0
until_s = 20.0
value = 3.0
to = 6.0

[[radio.events]]
kind = "jam"
from_s = 10.0
until_s = 20.0
center_m = [0.0, 0.0]
radius_m = 5.0

[[radio.events]]
kind = "partition"
from_s = 30.0
until_s = 40.0
groups = [["b0", "b1"], ["b2", "b3"]]

[trial]
course_m = 100.0

[[expect]]
metric = "p_c_mean"
op = ">="
value = 0.5
from_s = 20.0
until_s = 90.0

[[expect]]
metric = "reconnect_s"
op = "<="
value = 10.0

[serial]
nmea_baud = 38400
motor_baud = 115200
garbled = 0.05
dropped = 0.05
watchdog_s = 0.5
status_hz = 1.0

[hosts]
remote = ["b"]
listen = "tcp/127.0.0.1:7447"
join_timeout_s = 30.0
"#;

    const EVERY_FIELD_SIMPLE: &str = "[area]\nshape = \"disk\"\nradius_m = 10.0\n\n[run]\nduration_s = 10.0\n\n\
        [[fleet]]\nclass = \"v1\"\ncount = 3\nlaunch_m = [0.0, 0.0]\n\n[radio]\nrange_m = 50.0\nlatency_s = 0.2\nloss = 0.1\n";

    /// Fields where -1 is a legal value: coordinates, angles and powers in dB.
    fn signed(path: &str) -> bool {
        let parts: Vec<&str> = path.split('.').collect();
        let named = |name: &str| parts.contains(&name);
        ["center_m", "vertices_m", "positions_m", "launch_m", "ground_station_m", "drift_mps", "gyre_center_m"].iter().any(|n| named(n))
            || ["origin_lat_deg", "origin_lon_deg", "axis_deg", "heading_deg", "towards_deg", "gyre_speed_mps"].iter().any(|n| path.ends_with(n))
            || ["tx_power_dbm", "antenna_gain_dbi", "sensitivity_dbm", "cca_threshold_dbm"].iter().any(|n| path.ends_with(n))
    }

    /// Every numeric field of a scenario set to `nan`, `inf` and `-1` in turn: each gives an error
    /// located at that field (file, line and dotted path), except -1 where it is legal.
    #[test]
    fn every_numeric_field_set_to_nan_inf_or_minus_one_is_a_located_error() {
        let (mut tried, mut wrong) = (0, Vec::new());
        for base in [EVERY_FIELD, EVERY_FIELD_SIMPLE] {
            parse(Path::new("s.toml"), base.to_owned()).unwrap_or_else(|e| panic!("the base scenario must be valid: {e}"));
            let doc: toml::Value = toml::from_str(base).unwrap();
            let mut paths = Vec::new();
            paths::leaves(&doc, String::new(), &mut paths);
            for path in paths {
                let keys: Vec<&str> = path.split('.').collect();
                let leaf = keys.iter().try_fold(&doc, |v, k| match v {
                    toml::Value::Table(t) => t.get(*k),
                    toml::Value::Array(a) => k.parse::<usize>().ok().and_then(|i| a.get(i)),
                    _ => None,
                });
                let replacements: Vec<toml::Value> = match leaf {
                    Some(toml::Value::Float(_)) => vec![toml::Value::Float(f64::NAN), toml::Value::Float(f64::INFINITY), toml::Value::Float(-1.0)],
                    Some(toml::Value::Integer(_)) => vec![toml::Value::Integer(-1)],
                    _ => continue,
                };
                for new in replacements {
                    let minus_one = matches!(new, toml::Value::Float(v) if v == -1.0) || matches!(new, toml::Value::Integer(-1));
                    let shown = new.to_string();
                    let mut edited = doc.clone();
                    paths::set(&mut edited, &keys, new);
                    let text = toml::to_string(&edited).unwrap();
                    tried += 1;
                    match parse(Path::new("s.toml"), text) {
                        Ok(_) if minus_one && signed(&path) => {}
                        Ok(_) => wrong.push(format!("{path} = {shown} was accepted")),
                        Err(e) if minus_one && signed(&path) => wrong.push(format!("{path} = -1 is legal, but: {e}")),
                        Err(e) if !path.starts_with(&e.field) => wrong.push(format!("{path} = {shown}: the error names {}: {e}", e.field)),
                        Err(e) if e.line.is_none() => wrong.push(format!("{path} = {shown}: no line in {e}")),
                        Err(_) => {}
                    }
                }
            }
        }
        assert!(wrong.is_empty(), "{} of {tried} cases wrong:\n{}", wrong.len(), wrong.join("\n"));
        assert!(tried > 200, "only {tried} cases");
        // Finite but absurd: a buoy 1,000 km away, a current faster than any boat.
        let far = parse(Path::new("s.toml"), EVERY_FIELD_SIMPLE.replace("launch_m = [0.0, 0.0]", "launch_m = [1e6, 0.0]")).unwrap_err();
        assert_eq!((far.field.as_str(), far.line), ("fleet.0.launch_m", Some(11)), "{far}");
        let fast = parse(Path::new("s.toml"), format!("{EVERY_FIELD_SIMPLE}\n[world.current]\ndrift_mps = [30.0, 0.0]\n")).unwrap_err();
        assert_eq!(fast.field, "world.current.drift_mps", "{fast}");
    }

}
