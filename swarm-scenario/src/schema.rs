//! The scenario file's schema: its sections, their fields and their defaults. Every key is
//! checked (`deny_unknown_fields`); what the values must be is in `validate`.

use std::collections::BTreeMap;
use std::path::PathBuf;

use serde::Deserialize;
use swarm_core::SpeedRule;

use crate::area::AreaSection;
use crate::operator;

#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct Meta {
    #[serde(default)]
    pub name: String,
    #[serde(default)]
    pub description: String,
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
    /// Simulated time 0 in UTC, RFC 3339 (`2018-06-20T09:30:00Z`; default [`DEFAULT_START_UTC`]):
    /// the recording's times and the field build's GPS clock are real times from it, so that a
    /// viewer shows the day of the trial. Nothing the swarm does depends on it.
    pub start_utc: Option<String>,
    /// How often the recording draws each buoy, per second of simulated time: its own channels
    /// (thrusters, telemetry, disturbance; sensors at every GPS fix besides), `/scene` and the
    /// map's locations (at most twice a second, `swarm_record::view::MAP_HZ`). Default [`DEFAULT_DETAIL_HZ`], or `tick_hz` if
    /// slower; `tick_hz` records every tick. `/truth`, `/events`, `/metrics` and the radio's
    /// channels keep their own rates.
    pub detail_hz: Option<f64>,
}

/// How often the recording draws each buoy by default, Hz of simulated time.
pub const DEFAULT_DETAIL_HZ: f64 = 5.0;

impl RunSection {
    /// `detail_hz`, or its default.
    pub fn detail_hz(&self) -> f64 {
        self.detail_hz.unwrap_or(DEFAULT_DETAIL_HZ.min(self.tick_hz))
    }
}

/// Simulated time 0 of a scenario that gives no `run.start_utc`: fixed, so that every run of a
/// scenario is the same file.
pub const DEFAULT_START_UTC: &str = "2026-01-01T00:00:00Z";

/// `start_utc` as ns since the Unix epoch, or why it is not a time this testbed can run from:
/// RFC 3339, in 1970 to 2099 (Foxglove's timestamps count seconds in 32 bits, to 2106).
pub fn parse_start_utc(text: &str) -> Result<u64, String> {
    /// 2100-01-01T00:00:00Z.
    const END_NS: u64 = 4_102_444_800_000_000_000;
    let t = chrono::DateTime::parse_from_rfc3339(text).map_err(|e| format!("{text:?} is not an RFC 3339 time such as \"{DEFAULT_START_UTC}\": {e}"))?;
    t.timestamp_nanos_opt().and_then(|ns| u64::try_from(ns).ok()).filter(|ns| *ns < END_NS).ok_or_else(|| format!("{text:?} is outside 1970 to 2099"))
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
    /// The hull's quadratic drag instead of the class's, N s²/m² (a calibrated hull:
    /// `orchestrator calibrate`).
    pub drag_quadratic_n_s2_per_m2: Option<f64>,
    /// The water the hull carries along instead of the class's, kg (the hull's mass itself is
    /// weighed on land; this is what calibration can tell).
    pub added_mass_kg: Option<f64>,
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
    #[serde(default)]
    pub waves: WavesSection,
}

/// `[world.waves]`: a sea drawn from the JONSWAP spectrum (`docs/world-models.md`, "Waves"):
/// either `hs_m` and `tp_s`, or `fetch_m`, the sea `[world.wind]` raises over that much open
/// water. Neither: a flat sea.
#[derive(Debug, Clone, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct WavesSection {
    /// Significant wave height, m.
    pub hs_m: Option<f64>,
    /// Peak period, s.
    pub tp_s: Option<f64>,
    /// Open water upwind, m: the sea grows from the wind's mean speed over it.
    pub fetch_m: Option<f64>,
    /// Peak enhancement (1: Pierson-Moskowitz; default 3.3, or the wind's growth law's).
    pub gamma: Option<f64>,
    /// The direction the waves travel towards, degrees counter-clockwise from east (default 0, or
    /// the wind's).
    pub towards_deg: Option<f64>,
    /// Sinusoids the sea is drawn with (default 128).
    pub components: Option<usize>,
}

impl WavesSection {
    /// The sea's configuration, grown from `wind` where `fetch_m` is set.
    pub fn config(&self, wind: &WindSection) -> world_model::waves::WaveConfig {
        let mut c = match self.fetch_m {
            Some(fetch_m) => world_model::waves::WaveConfig::from_wind(wind.speed_mps, fetch_m, wind.towards_deg),
            None => world_model::waves::WaveConfig { hs_m: self.hs_m.unwrap_or(0.0), ..Default::default() },
        };
        c.tp_s = self.tp_s.unwrap_or(c.tp_s);
        c.gamma = self.gamma.unwrap_or(c.gamma);
        c.towards_deg = self.towards_deg.unwrap_or(c.towards_deg);
        c.components = self.components.unwrap_or(c.components);
        c
    }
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
    #[serde(default = "default_antenna_height_m")]
    pub antenna_height_m: f64,
}

fn default_antenna_height_m() -> f64 {
    0.3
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
            antenna_height_m: self.antenna_height_m,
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

impl CompassSection {
    /// The compass model this section describes, in radians.
    pub fn config(&self) -> world_model::sensors::CompassConfig {
        world_model::sensors::CompassConfig { bias_rad: self.bias_deg.to_radians(), noise_rad: self.noise_deg.to_radians() }
    }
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
        world_model::wind::WindConfig { speed_mps: self.speed_mps, towards_deg: self.towards_deg, gust_mps: self.gust_mps, gust_time_s: self.gust_time_s, surface_drift: self.surface_drift }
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

impl RadioSection {
    /// The link model this section describes, every field of it: the one conversion of
    /// `[radio]` (a user that wants less says what it leaves out, with `..`).
    pub fn link_config(&self) -> radio_model::LinkConfig {
        radio_model::LinkConfig {
            model: self.model,
            range_m: self.range_m,
            station_range_m: self.station_range_m,
            loss: self.loss,
            latency_s: self.latency_s,
            physical: self.physical,
            relay_hops: self.relay_hops,
            events: self.events.clone(),
        }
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
    /// Who starts the hosts' daemons: their users, by hand (`manual`), or the orchestrator, with
    /// `srun` on the nodes of the Slurm allocation it runs in (`srun`).
    #[serde(default)]
    pub launch: HostLaunch,
}

/// `[hosts] launch`: how the hosts' daemons are started.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq, Default)]
#[serde(rename_all = "snake_case")]
pub enum HostLaunch {
    /// Each remote machine's user runs `orchestrator host --join ...`.
    #[default]
    Manual,
    /// Inside `salloc` or a batch script: the orchestrator starts each host's daemon as a job
    /// step (`srun`), on the allocation's other nodes in turn (on its own node when it has no
    /// other), and stops them with the run.
    Srun,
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
        Self {
            remote: Vec::new(),
            listen: default_listen(),
            buoys: BTreeMap::new(),
            join_timeout_s: default_join_timeout_s(),
            on_loss: OnHostLoss::default(),
            key_file: None,
            launch: HostLaunch::default(),
        }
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
/// The strongest wind a scenario may set, mean or gust, m/s (the strongest gust measured on
/// Earth, Barrow Island 1996, was 113 m/s).
pub const MAX_WIND_MPS: f64 = 100.0;
/// The most operator commands a run takes, from its scenario and its control socket together: its
/// `operator.toml` then replays ([`operator::MAX_OPERATOR_BYTES`](crate::operator::MAX_OPERATOR_BYTES)).
pub const MAX_OPERATOR_ENTRIES: usize = 200_000;
/// The largest GPS error a scenario may set, per axis, m.
pub const MAX_GPS_ERROR_M: f64 = 1000.0;
