//! `orchestrator run`: one emulated experiment, end to end.
//!
//! It validates the scenario, writes each process's configuration, starts the radio emulator, the
//! world and one agent process per buoy, takes part in every tick as the ground station (a radio
//! node on shore that sends the mission) and as the recorder, watches the processes, and stops
//! them all at the end, whatever the end is.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use agent::radio::Radio;
use anyhow::Context;
use rand::{Rng, SeedableRng};
use serde::Serialize;
use swarm_core::wire::{self, ActuatorFrame, Control, Mission, READY_TICK, RadioFrame, SensorFrame, Telemetry, WorldFrame};
use swarm_link::{EventId, Ipc, IpcSettings, LinkError, control_event, names};
use world_model::class::ClassParams;

use crate::launch::{Children, binary};
use swarm_analysis::metrics::equal_area_radius;
use crate::recorder::{BuoyStats, RadioStats, Recorder};
use swarm_scenario::Loaded;

pub const GROUND: &str = "gs";

/// The iceoryx2 file prefix of every run.
pub const IPC_PREFIX: &str = "iox2_bst_";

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

#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub scenario: String,
    pub outcome: String,
    pub seed: u64,
    /// What the agents ran on: `iceoryx2` (lockstep) or `serial` (the field build, not lockstep).
    pub hardware: Hardware,
    pub sim_time_s: f64,
    pub wall_time_s: f64,
    /// Simulated over wall time, start-up and shut-down included.
    pub real_time_factor: f64,
    /// Wall time of the tick loop alone (first to last tick), and its real-time factor.
    pub tick_loop_wall_s: f64,
    pub tick_loop_real_time_factor: f64,
    /// Wall time the world spends in its models (sensors, wind, hulls) per tick, µs.
    pub world_model_us_per_tick: f64,
    /// Wall time the radio emulator spends per tick (link model, deliveries), µs; and per
    /// delivered message.
    pub radio_us_per_tick: f64,
    pub radio_us_per_delivery: f64,
    /// Where the tick loop's CPU time went, ms per tick, by process; and the radio emulator's CPU
    /// time (all its threads) per delivered message, µs.
    pub cpu_ms_per_tick: crate::recorder::CpuPerTick,
    pub radio_cpu_us_per_delivery: f64,
    /// Delivered over attempted receptions by live nodes; and of beacons only.
    pub delivery_ratio: f64,
    pub beacon_delivery_ratio: f64,
    pub mean_latency_s: f64,
    /// The scenario's `[[expect]]`, checked.
    pub expectations: Vec<crate::expect::Checked>,
    /// Ticks the world closed, as the ground station saw them; and ticks in the recording. A
    /// completed run has recorded every tick it ran, or it is not `completed`.
    pub ticks_run: u64,
    pub ticks_recorded: u64,
    /// The recorder: ticks it fell behind at worst, and how often the barrier waited for it.
    pub recorder_max_lag_ticks: u64,
    pub recorder_backpressure_waits: u64,
    pub agents_started: usize,
    pub agents_failed: usize,
    /// Buoys that ran aground on the site's shore (each buoy's `grounded_s` says when).
    pub groundings: usize,
    pub p_t_mean: f64,
    pub p_c_mean: f64,
    pub p_t_start: f64,
    pub p_c_start: f64,
    pub p_t_end: f64,
    pub p_c_end: f64,
    #[serde(flatten)]
    pub radio: RadioStats,
    /// Resident memory of every process, after the first simulated minute and at the end.
    pub memory: MemoryReport,
    /// Radio messages dropped by the buoys' checks or refused by the radio emulator, by reason.
    pub messages_rejected: crate::recorder::MessagesRejected,
    pub truth_digest: String,
    /// The recording: its level, its size, and its size per buoy and simulated second.
    pub record: swarm_scenario::RecordLevel,
    pub recording_bytes: u64,
    pub recording_bytes_per_buoy_second: f64,
    pub agent_pids: Vec<u32>,
    /// The other hosts of the run (`[hosts]`), each with its buoys and how it ended.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub hosts: Vec<crate::hosts::HostSummary>,
    /// Messages on the hosts' control plane and bridges that were dropped: malformed, or not
    /// the sender's to send (an answer for another host's buoy, a report for another run).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub host_messages_dropped: Option<crate::hosts::DroppedCounts>,
    /// Speed trial: per leg of the plan, per buoy, seconds over the course (null: did not finish).
    pub trial: Option<Vec<Vec<Option<f64>>>>,
    pub buoys: Vec<BuoyStats>,
}

/// Resident memory of each of the run's processes: after the first simulated minute and at the
/// end (its last sample, taken about once a second of wall time), to show that a long run does
/// not grow.
#[derive(Debug, Clone, Default, Serialize)]
pub struct MemoryReport {
    /// The largest growth of any process from the first minute to the end (0.05: 5%); null for a
    /// run shorter than a minute.
    pub max_growth: Option<f64>,
    /// Every process within 10% of its size after the first minute.
    pub steady: Option<bool>,
    pub processes: Vec<ProcessMemory>,
}

#[derive(Debug, Clone, Default, Serialize)]
pub struct ProcessMemory {
    pub name: String,
    pub first_minute_kib: Option<u64>,
    pub end_kib: Option<u64>,
}

impl MemoryReport {
    fn new(names: impl Iterator<Item = String>) -> Self {
        Self { processes: names.map(|name| ProcessMemory { name, ..Default::default() }).collect(), ..Default::default() }
    }

    /// Samples every process still running (`None` for those that have exited), and the
    /// orchestrator itself last; `first_minute` marks the sample after the first minute.
    fn sample(&mut self, pids: impl Iterator<Item = Option<u32>>, first_minute: bool) {
        let own = std::process::id();
        for (p, pid) in self.processes.iter_mut().zip(pids.chain([Some(own)])) {
            if let Some(kib) = pid.and_then(swarm_link::process::resident_kib) {
                p.end_kib = Some(kib);
                if first_minute {
                    p.first_minute_kib = Some(kib);
                }
            }
        }
    }

    fn finish(&mut self) {
        let growth: Vec<f64> = self
            .processes
            .iter()
            .filter_map(|p| Some(p.end_kib? as f64 / p.first_minute_kib? as f64 - 1.0))
            .collect();
        self.max_growth = growth.iter().copied().reduce(f64::max);
        self.steady = self.max_growth.map(|g| g <= 0.10);
    }
}

/// Everything the processes of a run are told.
pub struct Plan {
    /// The output directory, locked for this run.
    pub out_dir: crate::outdir::OutDir,
    pub run_dir: PathBuf,
    pub runtime_dir: RuntimeDir,
    pub ipc: IpcSettings,
    pub endpoint: String,
    pub seed: u64,
    pub tick_s: f64,
    pub duration_s: f64,
    /// One mission per leg of the plan, in order.
    pub missions: Vec<Mission>,
    pub rebroadcast_s: f64,
    pub buoys: Vec<world::BuoySetup>,
    pub world: world::WorldConfig,
    pub radio: radio_emu::RadioConfig,
    pub agents: Vec<(PathBuf, PathBuf)>,
    /// This run's keys and the ground station's zenoh password (`docs/security.md`).
    pub secrets: Secrets,
    /// Whether each buoy's agent runs on this host (else on one of `hosts`).
    pub local: Vec<bool>,
    /// The other hosts of the run and what each is to run.
    pub hosts: Vec<PlannedHost>,
    /// Where the orchestrator listens for its hosts (`[hosts] listen`), with any.
    pub listen: Option<String>,
    /// The key the hosts log in with, and whether it was made for this run (else the scenario's
    /// `[hosts] key_file`); the log-ins' file for the orchestrator's router.
    pub host_key: Option<(String, bool)>,
    pub host_credentials: PathBuf,
}

/// A remote host of the run, with its buoys and its assignment.
pub struct PlannedHost {
    pub remote: crate::hosts::RemoteHost,
    pub assignment: wire::Assignment,
}

/// A buoy's `[hardware]` section for the tick protocol over iceoryx2 (`ipc`).
pub(crate) fn iceoryx2_hardware(node: &str, ipc: &IpcSettings) -> anyhow::Result<String> {
    Ok(format!("[hardware]\nbackend = \"iceoryx2\"\nnode = \"{node}\"\n\n[hardware.ipc]\n{}", toml::to_string(ipc)?))
}

/// A run's keys, made afresh for each run from the operating system's randomness: they decide no
/// behaviour (signatures and tags are of fixed size), so the truth does not depend on them.
pub struct Secrets {
    pub swarm_key: swarm_core::auth::SwarmKey,
    pub mission_signer: swarm_core::auth::MissionSigner,
    /// What the buoys check missions with: the signer's own key unless the scenario says otherwise.
    pub mission_verifier: swarm_core::auth::MissionVerifier,
    /// zenoh password of each radio node, by name.
    pub passwords: Vec<(String, String)>,
}

impl Secrets {
    /// The scenario's keys where it gives them (validated when it was loaded), fresh ones otherwise.
    fn generate(given: &swarm_scenario::SecuritySection, nodes: impl Iterator<Item = String>) -> anyhow::Result<Self> {
        use rand::RngCore;
        use swarm_core::auth::{MissionSigner, MissionVerifier, SwarmKey};
        let bytes = || {
            let mut b = [0u8; 32];
            rand::rng().fill_bytes(&mut b);
            b
        };
        let swarm_key = given.swarm_key.as_deref().map_or_else(|| Ok(SwarmKey::from_bytes(bytes())), SwarmKey::from_hex)?;
        let mission_signer = given.mission_signing_key.as_deref().map_or_else(|| Ok(MissionSigner::from_seed(bytes())), MissionSigner::from_hex)?;
        let mission_verifier = given.mission_public_key.as_deref().map_or_else(|| Ok(mission_signer.verifier()), MissionVerifier::from_hex)?;
        Ok(Self {
            swarm_key,
            mission_signer,
            mission_verifier,
            passwords: nodes.map(|n| (n, swarm_core::auth::to_hex(&bytes()[..16]))).collect(),
        })
    }

    fn password(&self, node: &str) -> &str {
        self.passwords.iter().find(|(n, _)| n == node).map_or("", |(_, p)| p.as_str())
    }
}

/// Writes a file only its user can read.
pub(crate) fn write_private(path: &Path, text: &str) -> anyhow::Result<()> {
    use std::io::Write;
    use std::os::unix::fs::OpenOptionsExt;
    let mut file = std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .mode(0o600)
        .open(path)
        .with_context(|| format!("cannot write {}", path.display()))?;
    file.write_all(text.as_bytes()).with_context(|| format!("cannot write {}", path.display()))
}

/// Where iceoryx2 keeps a run's service descriptions: tmpfs. iceoryx2 syncs each description to
/// its file system as it creates it; on a disk that is a flush per service, three per buoy, and
/// a thousand buoys' world spent 47 s creating them.
fn ipc_parent_dir() -> PathBuf {
    let shm = Path::new("/dev/shm");
    if shm.is_dir() { shm.to_owned() } else { std::env::temp_dir() }
}

/// Removes the runtime directories of orchestrators and host daemons that died without cleaning
/// up (killed with SIGKILL: their children clean up their own files, but nobody is left to remove
/// the directory, nor, for a host daemon, its own iceoryx2 nodes). Before a directory goes, the
/// iceoryx2 resources of the dead nodes it describes are removed through iceoryx2 itself.
pub(crate) fn remove_stale_runtime_dirs() {
    for parent in [std::env::temp_dir(), ipc_parent_dir()] {
        let Ok(entries) = std::fs::read_dir(parent) else { continue };
        for entry in entries.flatten() {
            let name = entry.file_name().to_string_lossy().into_owned();
            let Some(pid) = name.strip_prefix("bst-").and_then(|rest| rest.split('-').next()).and_then(|p| p.parse::<u32>().ok()) else {
                continue;
            };
            if !Path::new(&format!("/proc/{pid}")).exists() {
                let root = entry.path().join("iceoryx2");
                if root.join("nodes").is_dir() {
                    let settings = IpcSettings { prefix: IPC_PREFIX.into(), run_id: name.clone(), root_dir: root, max_nodes: 1 };
                    if let Ok(janitor) = Ipc::new_cleaning_up(&settings, "janitor") {
                        janitor.cleanup_dead_nodes();
                    }
                }
                let _ = std::fs::remove_dir_all(entry.path());
            }
        }
    }
}

/// A unique, short directory for the run's sockets (a unix socket path must stay under 108
/// bytes, whatever `--out` is), and one of the same name on tmpfs for its iceoryx2 files, both
/// private to the user and removed when dropped: whatever happens, nothing of the run's own files
/// outlives it.
pub struct RuntimeDir {
    pub sockets: PathBuf,
    pub ipc_root: PathBuf,
}

impl RuntimeDir {
    pub(crate) fn create() -> anyhow::Result<Self> {
        remove_stale_runtime_dirs();
        let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH)?.subsec_nanos();
        let name = format!("bst-{}-{nanos:x}", std::process::id());
        let dir = Self { sockets: std::env::temp_dir().join(&name), ipc_root: ipc_parent_dir().join(&name).join("iceoryx2") };
        crate::outdir::private_dir(&dir.sockets)?;
        crate::outdir::private_dir(dir.ipc_root.parent().expect("a parent"))?;
        crate::outdir::private_dir(&dir.ipc_root)?;
        Ok(dir)
    }

    /// The run's name: the directories' own.
    pub fn name(&self) -> &str {
        self.sockets.file_name().and_then(|f| f.to_str()).unwrap_or("bst-run")
    }
}

impl Drop for RuntimeDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.sockets);
        if let Some(parent) = self.ipc_root.parent() {
            let _ = std::fs::remove_dir_all(parent);
        }
    }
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

pub fn plan(scenario: &Loaded, opts: &RunOptions) -> anyhow::Result<Plan> {
    opts.check()?;
    if opts.hardware == Hardware::Serial {
        scenario.check_serial_line()?;
    }
    let placement = scenario.placement();
    let remote_names: Vec<String> = placement.iter().skip(1).map(|(h, _)| h.clone()).collect();
    anyhow::ensure!(
        remote_names.is_empty() || opts.hardware == Hardware::Iceoryx2,
        "--hardware serial runs on one host: its buoys' serial lines are this host's pseudo-terminals ([hosts] remote names {})",
        remote_names.join(", ")
    );
    // First, so that a refused fleet or directory leaves nothing behind.
    crate::launch::Capacity::of_this_host().check(placement[0].1.len())?;
    let out_dir = crate::outdir::claim(&opts.out, opts.force)?;
    let s = &scenario.scenario;
    let run = scenario.run_section()?;
    let seed = opts.seed.unwrap_or(run.seed);
    let tick_s = 1.0 / run.tick_hz;
    let duration_s = opts.until_s.map_or(run.duration_s, |u| u.min(run.duration_s));
    let n = scenario.fleet_size();
    let runtime_dir = RuntimeDir::create()?;
    let run_dir = opts.out.clone();
    crate::outdir::private_dir(&run_dir.join("config"))?;
    std::fs::create_dir_all(run_dir.join("logs"))?;
    let ipc = IpcSettings {
        prefix: IPC_PREFIX.into(),
        run_id: runtime_dir.name().to_owned(),
        root_dir: runtime_dir.ipc_root.clone(),
        max_nodes: n + 1,
    };
    let endpoint = format!("unixsock-stream/{}", runtime_dir.sockets.join("radio.sock").display());
    // Remote hosts' agents reach the radio over TCP, on the port after the orchestrator's own.
    let listen = (!remote_names.is_empty()).then(|| s.hosts.listen.clone());
    let (listen_addr, listen_port) = listen.as_deref().and_then(swarm_scenario::tcp_endpoint).unwrap_or(("", 0));
    let radio_port = listen_port.wrapping_add(1);
    let tcp_endpoint = listen.as_ref().map(|_| format!("tcp/{listen_addr}:{radio_port}"));

    let (buoys, speeds) = fleet(scenario, seed);
    let secrets = Secrets::generate(&s.security, buoys.iter().map(|b| b.node.clone()).chain([GROUND.to_owned()]))?;
    let credentials = run_dir.join("config").join("zenoh-credentials.txt");
    write_private(&credentials, &secrets.passwords.iter().map(|(n, p)| format!("{n}:{p}\n")).collect::<String>())?;
    let missions = missions(scenario)?;
    // The hosts' log-ins: the scenario's key, or one made for this run.
    let host_key = match (remote_names.is_empty(), scenario.host_key()?) {
        (true, _) => None,
        (false, Some(key)) => Some((key, false)),
        (false, None) => {
            use rand::RngCore;
            let mut b = [0u8; 16];
            rand::rng().fill_bytes(&mut b);
            Some((swarm_core::auth::to_hex(&b), true))
        }
    };
    let host_credentials = run_dir.join("config").join("host-credentials.txt");
    if let Some((key, _)) = &host_key {
        write_private(&host_credentials, &remote_names.iter().map(|n| format!("{n}:{key}\n")).collect::<String>())?;
    }
    let devices = runtime_dir.sockets.join("dev");
    let serial = (opts.hardware == Hardware::Serial).then(|| {
        let c = &s.serial;
        world::serial::SerialConfig {
            dir: devices.clone(),
            nmea_baud: c.nmea_baud,
            motor_baud: c.motor_baud,
            garbled: c.garbled,
            dropped: c.dropped,
            watchdog_s: c.watchdog_s,
            status_hz: c.status_hz,
            gps_rate_hz: s.world.gps.rate_hz,
        }
    });
    let mut local = vec![true; n];
    let mut remote_hosts = Vec::new();
    for (name, range) in placement.iter().skip(1) {
        for k in range.clone() {
            local[k] = false;
        }
        remote_hosts.push(world::RemoteHost { name: name.clone(), nodes: range.clone().map(|k| k as u32).collect() });
    }
    let world = world::WorldConfig {
        realtime_factor: opts.realtime,
        startup_s: run.startup_s(n),
        serial: serial.clone(),
        remote_hosts,
        ..world_config(scenario, ipc.clone(), seed, duration_s, buoys.clone())
    };
    let radio = radio_emu::RadioConfig {
        ipc: ipc.clone(),
        seed,
        tick_s,
        endpoint: endpoint.clone(),
        tcp_endpoint,
        credentials_file: std::path::absolute(&credentials)?.display().to_string(),
        link: radio_model::LinkConfig {
            model: s.radio.model,
            range_m: s.radio.range_m,
            station_range_m: s.radio.station_range_m,
            loss: s.radio.loss,
            latency_s: s.radio.latency_s,
            physical: s.radio.physical,
            relay_hops: s.radio.relay_hops,
            events: s.radio.events.clone(),
        },
        buoys: buoys.iter().map(|b| b.node.clone()).collect(),
        stations: vec![radio_emu::Station { name: GROUND.into(), position_m: scenario.ground_station_m() }],
        wait_s: run.grace_s,
        startup_s: run.startup_s(n),
        free_running_buoys: serial.is_some(),
    };
    let config_dir = run_dir.join("config");
    std::fs::write(config_dir.join("world.toml"), toml::to_string(&world)?)?;
    std::fs::write(config_dir.join("radio.toml"), toml::to_string(&radio)?)?;
    let mut agents = Vec::with_capacity(n);
    let mut hosts: Vec<PlannedHost> = placement
        .iter()
        .skip(1)
        .map(|(name, range)| PlannedHost {
            remote: crate::hosts::RemoteHost { name: name.clone(), nodes: range.clone().map(|k| (k as u32, buoys[k].node.clone())).collect() },
            assignment: crate::hosts::assignment(runtime_dir.name(), radio_port, n + 1, run.startup_s(n), run.grace_s, Vec::new()),
        })
        .collect();
    for (k, (b, v0)) in buoys.iter().zip(&speeds).enumerate() {
        let zenoh_path = config_dir.join(format!("zenoh-{}.json5", b.node));
        if !local[k] {
            // Its host writes its files: its own hardware link and the radio over TCP.
            let host = hosts.iter_mut().find(|h| h.remote.nodes.iter().any(|(i, _)| *i as usize == k)).expect("placed");
            host.assignment.agents.push(wire::AgentAssignment {
                id: b.id,
                node: b.node.clone(),
                config: agent_config(b, *v0, &zenoh_path, "", scenario, &secrets),
                password: secrets.password(&b.node).to_owned(),
            });
            agents.push((config_dir.join(format!("agent-{}.toml", b.node)), zenoh_path));
            continue;
        }
        write_private(&zenoh_path, &swarm_link::zenoh_config::emulated_node(&endpoint, &b.node, secrets.password(&b.node), run.startup_s(n)))?;
        let agent_path = config_dir.join(format!("agent-{}.toml", b.node));
        let hardware = match &serial {
            None => iceoryx2_hardware(&b.node, &ipc)?,
            Some(c) => {
                let (nmea, motor) = world::serial::device_paths(&c.dir, &b.node);
                format!(
                    "[hardware]\nbackend = \"serial\"\nopen_timeout_s = {:?}\n\n[hardware.nmea]\npath = {:?}\nbaud = {}\n\n[hardware.motor]\npath = {:?}\nbaud = {}\n",
                    run.startup_s(n),
                    nmea.display().to_string(),
                    c.nmea_baud,
                    motor.display().to_string(),
                    c.motor_baud
                )
            }
        };
        write_private(&agent_path, &agent_config(b, *v0, &zenoh_path, &hardware, scenario, &secrets))?;
        agents.push((agent_path, zenoh_path));
    }
    Ok(Plan {
        out_dir,
        run_dir,
        runtime_dir,
        ipc,
        endpoint,
        seed,
        tick_s,
        duration_s,
        missions,
        rebroadcast_s: s.mission.rebroadcast_s,
        buoys,
        world,
        radio,
        agents,
        secrets,
        local,
        hosts,
        listen,
        host_key,
        host_credentials: std::path::absolute(&host_credentials)?,
    })
}

/// The world's configuration for `buoys` of `scenario`, paced as fast as it can go.
pub fn world_config(scenario: &Loaded, ipc: IpcSettings, seed: u64, duration_s: f64, buoys: Vec<world::BuoySetup>) -> world::WorldConfig {
    let s = &scenario.scenario;
    let run = scenario.run_section().expect("a run's scenario has [run]");
    world::WorldConfig {
        ipc,
        seed,
        tick_s: 1.0 / run.tick_hz,
        duration_s,
        realtime_factor: None,
        grace_s: run.grace_s,
        substeps: 10,
        origin: scenario.origin(),
        stations: vec![GROUND.into()],
        gps: s.world.gps.config(),
        compass: world_model::sensors::CompassConfig { bias_rad: s.world.compass.bias_deg.to_radians(), noise_rad: s.world.compass.noise_deg.to_radians() },
        wind: s.world.wind.config(),
        current: s.world.current,
        startup_s: run.startup_s(buoys.len()),
        water: scenario.site.as_ref().map(|site| site.water.clone()),
        serial: None,
        remote_hosts: Vec::new(),
        buoys,
    }
}

/// The agent's knowledge of its own hull, from calibration: the world's hull as it is.
pub fn hull_calibration(h: &world_model::hull::HullParams) -> buoy_behaviour::thrust::HullCalibration {
    buoy_behaviour::thrust::HullCalibration {
        effective_mass_kg: h.mass_kg + h.added_mass_kg,
        max_thrust_n: h.max_thrust_n,
        drag_linear_n_s_per_m: h.drag_linear_n_s_per_m,
        drag_quadratic_n_s2_per_m2: h.drag_quadratic_n_s2_per_m2,
        thrust_curve_exponent: h.thrust_curve_exponent,
    }
}

/// Every buoy of the fleet, with its start and its `v0_i`: ids in the order of the `[[fleet]]`
/// entries; headings not given are drawn from `seed`.
pub fn fleet(scenario: &Loaded, seed: u64) -> (Vec<world::BuoySetup>, Vec<f64>) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x6865_6164);
    let mut buoys = Vec::new();
    let mut speeds = Vec::new();
    for entry in &scenario.scenario.fleet {
        let positions: Vec<[f64; 2]> = match (&entry.positions_m, entry.launch_m) {
            (Some(p), _) => p.clone(),
            (None, Some(launch)) => grid(launch, entry.count, entry.spacing_m),
            (None, None) => unreachable!("validated"),
        };
        let mut params = ClassParams::of(entry.class);
        if let Some(wh) = entry.battery_wh {
            params.battery.capacity_wh = wh;
        }
        for p in positions {
            let id = buoys.len() as u32;
            let heading = entry.heading_deg.map_or_else(|| rng.random_range(0.0..std::f64::consts::TAU), f64::to_radians);
            buoys.push(world::BuoySetup { id, node: format!("b{id}"), class: entry.class, params, start_m: p, start_heading_rad: heading });
            speeds.push(entry.max_speed_mps.unwrap_or(params.nominal_speed_mps));
        }
    }
    (buoys, speeds)
}

/// The ground station's missions, one per leg of the plan.
pub fn missions(scenario: &Loaded) -> anyhow::Result<Vec<Mission>> {
    let s = &scenario.scenario;
    Ok(scenario
        .legs()?
        .into_iter()
        .enumerate()
        .map(|(i, (start_s, target))| Mission {
            seq: i as u64 + 1,
            origin: scenario.origin(),
            target,
            swarm_size: scenario.fleet_size() as u32,
            speed_rule: s.control.speed_rule,
            start_ns: wire::nanos(start_s),
            mode: swarm_core::wire::MissionMode::Cover,
            issued_ns: 0,
        })
        .collect())
}

/// `count` positions on a square grid centred on `launch`.
fn grid(launch: [f64; 2], count: usize, spacing_m: f64) -> Vec<[f64; 2]> {
    let side = (count as f64).sqrt().ceil() as usize;
    let offset = (side as f64 - 1.0) / 2.0;
    (0..count)
        .map(|k| {
            let (row, col) = (k / side, k % side);
            [launch[0] + (col as f64 - offset) * spacing_m, launch[1] + (row as f64 - offset) * spacing_m]
        })
        .collect()
}

/// The buoy's own configuration file, as a field crew would write it for this buoy.
fn agent_config(b: &world::BuoySetup, v0: f64, zenoh: &Path, hardware: &str, scenario: &Loaded, secrets: &Secrets) -> String {
    let a = &scenario.scenario.agent;
    let h = &b.params.hull;
    let file = zenoh.file_name().map(|f| f.to_string_lossy().into_owned()).unwrap_or_default();
    format!(
        "# Buoy {id}, class {class}: generated by the orchestrator for this run.\n\
         id = {id}\nclass = \"{class}\"\nmax_speed_mps = {v0:?}\ncontrol_hz = {control:?}\nbeacon_hz = {beacon:?}\n\
         neighbour_expiry_s = {expiry:?}\nzenoh_config = \"{file}\"\n\n\
         [hull]\neffective_mass_kg = {mass:?}\nmax_thrust_n = {thrust:?}\ndrag_linear_n_s_per_m = {lin:?}\ndrag_quadratic_n_s2_per_m2 = {quad:?}\nthrust_curve_exponent = {exp:?}\n\n\
         [security]\nswarm_key = \"{swarm_key}\"\nmission_public_key = \"{mission_key}\"\n\n{hardware}",
        swarm_key = secrets.swarm_key.to_hex(),
        mission_key = secrets.mission_verifier.to_hex(),
        id = b.id,
        class = b.class.name(),
        control = a.control_hz,
        beacon = a.beacon_hz,
        expiry = a.neighbour_expiry_s,
        mass = h.mass_kg + h.added_mass_kg,
        thrust = h.max_thrust_n,
        lin = h.drag_linear_n_s_per_m,
        quad = h.drag_quadratic_n_s2_per_m2,
        exp = h.thrust_curve_exponent,
    )
}

/// Shared between the supervising main thread, the ground station's thread and the recorder's.
struct Shared {
    stop: AtomicBool,
    sim_ns: AtomicU64,
    /// Wall-clock milliseconds from the run's start to the latest tick the ground station answered
    /// (0: none yet): the supervisor's measure of progress.
    last_tick_ms: AtomicU64,
    /// World frames the recorder has written.
    recorded: AtomicU64,
    /// Buoys the operator killed or restarted, the tick, and whether to start them again: their
    /// processes are killed once the world has closed it.
    kills: std::sync::Mutex<Vec<(String, u64, bool)>>,
}

/// Frames on their way from the ground station's thread to the recorder's.
enum Frame {
    World(WorldFrame),
    Radio(RadioFrame),
    /// An operator's command the ground station took, and the area it put in force.
    Operator(wire::SimNanos, swarm_scenario::operator::OperatorEntry, Option<(wire::SimNanos, swarm_core::TargetSpec)>),
}

/// Frames the recorder may fall behind by (world and radio frames, two a tick) before the ground
/// station stops answering ticks, and so holds the barrier, until it catches up.
const RECORDER_QUEUE: usize = 64;
/// The recorder thread's nice value: below the tick's processes, so that one woken on its core
/// takes the core at once; its queue takes up the difference.
const RECORDER_NICE: libc::c_int = 10;

/// What the ground station saw of the run.
#[derive(Debug, Clone, Copy, Default)]
struct GroundReport {
    /// Ticks the world closed: the ground station answers tick `k` only after tick `k - 1` closed.
    ticks_run: u64,
    /// Times the recorder's queue was full, so that the barrier waited for the recorder.
    backpressure_waits: u64,
    /// The largest number of ticks the recorder was behind the ground station's answer.
    max_lag_ticks: u64,
    /// Messages its radio heard that the emulator never delivered (another session with its
    /// log-in), as a buoy counts them: `not_authorised`.
    undelivered: u64,
}

/// The ground station: a radio node that sends the mission and a participant of every tick. It
/// hands every world and radio frame to the recorder's queue before it answers the next tick, so
/// that iceoryx2's buffers never hold more than a tick's frames and a slow recorder holds up the
/// barrier rather than losing frames. Runs until told to stop, then forwards what is left.
fn ground_station(plan: &PlanForGround, mut console: crate::operator::Console, queue: std::sync::mpsc::SyncSender<Frame>, shared: &Shared) -> anyhow::Result<GroundReport> {
    let ipc = Ipc::new(&plan.ipc, "ground")?;
    let world_frames = ipc.subscriber(names::WORLD_FRAMES)?;
    let radio_frames = ipc.subscriber(names::RADIO_FRAMES)?;
    let mut radio = Radio::open_with(&swarm_link::zenoh_config::emulated_node(&plan.endpoint, GROUND, &plan.password, plan.connect_s), "ground station", &["swarm/**"])?;
    let sensors = ipc.subscriber(&names::sensors(GROUND))?;
    let actuators = ipc.publisher(&names::actuators(GROUND))?;
    let wake = ipc.listener(&names::wake(GROUND))?;
    let world = ipc.notifier(names::WORLD_WAKE)?;
    let index = EventId::new(plan.index);
    let say_ready = || -> anyhow::Result<()> {
        actuators.send(&ActuatorFrame { tick: READY_TICK, thrusters: [0.0; 3], radio_sent: Vec::new(), telemetry: Telemetry::default(), faults: Vec::new() })?;
        Ok(world.notify_id(index)?)
    };
    say_ready()?;
    let mut report = GroundReport::default();
    let mut started = false;
    let mut next_mission_ns = 0;
    let forward = |report: &mut GroundReport| -> anyhow::Result<()> {
        let mut hand = |frame: Frame| -> anyhow::Result<()> {
            match queue.try_send(frame) {
                Ok(()) => Ok(()),
                Err(std::sync::mpsc::TrySendError::Full(frame)) => {
                    report.backpressure_waits += 1;
                    queue.send(frame).map_err(|_| anyhow::anyhow!("the recorder stopped"))
                }
                Err(std::sync::mpsc::TrySendError::Disconnected(_)) => anyhow::bail!("the recorder stopped"),
            }
        };
        while let Some(f) = world_frames.try_recv::<WorldFrame>()? {
            hand(Frame::World(f))?;
        }
        while let Some(f) = radio_frames.try_recv::<RadioFrame>()? {
            if f.tick != READY_TICK {
                hand(Frame::Radio(f))?;
            }
        }
        Ok(())
    };
    let run_start = Instant::now();
    // For the test suite: the ground station fails at this tick (a test hook, like
    // BST_INJECT_AGENT_FAULT; see docs/tick-protocol.md).
    let fail_at_tick: Option<u64> = std::env::var("BST_INJECT_GROUND_FAULT_AT_TICK").ok().and_then(|t| t.parse().ok());
    while !shared.stop.load(Ordering::Relaxed) {
        match wake.wait(&ipc, Duration::from_millis(100)) {
            // Until the first tick, keep saying ready: the world may not have been listening.
            Ok(ids) if ids.is_empty() && !started => say_ready()?,
            Ok(_) => {}
            // The main thread decides when to stop: keep recording until it says so.
            Err(LinkError::Terminated) => std::thread::sleep(Duration::from_millis(10)),
            Err(e) => return Err(e.into()),
        }
        loop {
            // The frames of tick k - 1 were published before tick k's sensor frame: hand them on
            // first, so that no frame waits in iceoryx2's buffer while the world moves on.
            forward(&mut report)?;
            let Some(frame) = sensors.try_recv::<SensorFrame>()? else { break };
            started = true;
            if fail_at_tick == Some(frame.tick) {
                anyhow::bail!("fault injected: the ground station fails at tick {}", frame.tick);
            }
            let heard = radio.take(Some(&frame.radio_delivered), Duration::from_secs(60))?;
            report.undelivered += heard.undelivered;
            if heard.undelivered > 0 {
                eprintln!("warning: the ground station heard {} message(s) at tick {} that the radio never delivered", heard.undelivered, frame.tick);
            }
            // The leg of the plan now in force, and the operator's commands due: a new mission
            // goes out at once, the same one again every rebroadcast period.
            let orders = console.tick(frame.tick, frame.t_ns)?;
            for (entry, area) in orders.applied {
                let restart = entry.command == swarm_scenario::operator::CommandKind::Restart;
                if (entry.command == swarm_scenario::operator::CommandKind::Kill || restart)
                    && let Some(b) = &entry.buoy
                {
                    shared.kills.lock().expect("kills lock").push((b.clone(), frame.tick, restart));
                }
                eprintln!("operator: {} at t = {:.1} s", entry.describe(), entry.at_s);
                queue.send(Frame::Operator(frame.t_ns, entry, area)).map_err(|_| anyhow::anyhow!("the recorder stopped"))?;
            }
            let due = orders.mission.or_else(|| (frame.t_ns >= next_mission_ns).then(|| Mission { issued_ns: frame.t_ns, ..console.current().clone() }));
            if let Some(mission) = due {
                // Each copy signed as it goes out, with the time it was issued.
                radio.send("swarm/mission", swarm_core::auth::seal_mission(&mission, &plan.signer))?;
                next_mission_ns = frame.t_ns + wire::nanos(plan.rebroadcast_s);
            }
            actuators.send(&ActuatorFrame { tick: frame.tick, thrusters: [0.0; 3], radio_sent: radio.take_sent(), telemetry: Telemetry::default(), faults: orders.faults })?;
            world.notify_id(index)?;
            report.ticks_run = report.ticks_run.max(frame.tick);
            report.max_lag_ticks = report.max_lag_ticks.max(frame.tick.saturating_sub(shared.recorded.load(Ordering::Relaxed)));
            shared.sim_ns.store(frame.t_ns, Ordering::Relaxed);
            shared.last_tick_ms.store(run_start.elapsed().as_millis() as u64 + 1, Ordering::Relaxed);
        }
    }
    forward(&mut report)?;
    Ok(report)
}

struct PlanForGround {
    ipc: IpcSettings,
    endpoint: String,
    password: String,
    signer: swarm_core::auth::MissionSigner,
    rebroadcast_s: f64,
    index: usize,
    /// How long its radio keeps trying to connect to the emulator, s.
    connect_s: f64,
}

/// The recorder's thread: writes every frame the ground station hands it, in order. `delay` slows
/// it on purpose (`BST_RECORDER_DELAY_MS`), to test that a slow recorder loses nothing.
fn record(frames: std::sync::mpsc::Receiver<Frame>, mut recorder: Recorder, tick_s: f64, shared: &Shared, delay: Duration) -> anyhow::Result<Recorder> {
    // Linux keeps a nice value for each thread: this lowers the recorder's (and that of any
    // thread it starts), not the ground station's. A failure leaves it at the default.
    // SAFETY: plain system calls on this thread's own id.
    unsafe { libc::setpriority(libc::PRIO_PROCESS, libc::gettid() as libc::id_t, RECORDER_NICE) };
    for frame in frames {
        if !delay.is_zero() {
            std::thread::sleep(delay);
        }
        match frame {
            Frame::World(f) => {
                recorder.world(&f)?;
                shared.recorded.store(recorder.ticks, Ordering::Relaxed);
            }
            Frame::Radio(f) => recorder.radio(&f, tick_s)?,
            Frame::Operator(t_ns, entry, area) => recorder.operator(t_ns, &entry, area)?,
        }
    }
    Ok(recorder)
}

/// Where the summary's `p_t_mean` and `p_c_mean` start: `[run] metrics_from_s`, or the mission's start.
fn metrics_from_s(scenario: &Loaded, plan: &Plan) -> anyhow::Result<f64> {
    Ok(scenario.run_section()?.metrics_from_s.unwrap_or(wire::secs(plan.missions[0].start_ns)))
}

/// The message of the last ERROR line of a process's log, if any.
fn last_error(log: &Path) -> Option<String> {
    let text = std::fs::read_to_string(log).ok()?;
    let line = text.lines().rev().find(|l| l.contains(" ERROR "))?;
    // `2026-... ERROR span{..}: target: message`: the message follows the target's colon.
    let after = &line[line.find(" ERROR ")? + 7..];
    Some(after.splitn(3, ": ").last().unwrap_or(after).trim().to_owned())
}

/// Runs the scenario; the summary says how it ended. An error means the run could not be done.
pub fn run(scenario: &Loaded, opts: &RunOptions) -> anyhow::Result<Summary> {
    let plan = plan(scenario, opts)?;
    execute(scenario, opts, &plan)
}

fn execute(scenario: &Loaded, opts: &RunOptions, plan: &Plan) -> anyhow::Result<Summary> {
    let wall_start = Instant::now();
    let s = &scenario.scenario;
    let n = plan.buoys.len();
    let sensing_radius_m = s.metrics.sensing_radius_m.unwrap_or_else(|| equal_area_radius(plan.missions[0].target.surface_m2(), n));
    let stats: Vec<BuoyStats> = plan
        .buoys
        .iter()
        .map(|b| BuoyStats { id: b.id, node: b.node.clone(), class: b.class.name().into(), final_position_m: b.start_m, ..Default::default() })
        .collect();
    // The other hosts first: a run whose hosts do not all join is refused before anything starts.
    let mut hosts = match &plan.listen {
        Some(listen) => {
            let names: Vec<String> = plan.hosts.iter().map(|h| h.remote.name.clone()).collect();
            let hosts = crate::hosts::Hosts::listen(listen, plan.runtime_dir.name(), &plan.host_credentials, &names)?;
            eprintln!("waiting for host{} {} to join at {listen}", if names.len() > 1 { "s" } else { "" }, names.join(", "));
            let port = swarm_scenario::tcp_endpoint(listen).map_or(0, |(_, p)| p);
            let key = match &plan.host_key {
                Some((key, true)) => format!("--key {key}"),
                _ => format!("--key-file <{}>", s.hosts.key_file.as_ref().map(|f| f.display().to_string()).unwrap_or_default()),
            };
            for name in &names {
                eprintln!("  on {name}: orchestrator host --join tcp/<this machine's address>:{port} --name {name} {key}");
            }
            let room = hosts.wait_for_offers(&names, Duration::from_secs_f64(s.hosts.join_timeout_s))?;
            // A host given more than it can run is refused here, before anything starts.
            for h in &plan.hosts {
                let (share, can) = (h.remote.nodes.len() as u64, room.get(&h.remote.name).copied().unwrap_or(0));
                anyhow::ensure!(
                    share <= can,
                    "host {} can run {can} agents (its memory, processes and file descriptors); the run gives it {share}: give it fewer with [hosts] buoys",
                    h.remote.name
                );
            }
            Some(hosts)
        }
        None => None,
    };
    let mut host_states: Vec<String> = vec!["completed".to_owned(); plan.hosts.len()];
    let mut host_started = vec![false; plan.hosts.len()];
    let record_level = opts.record.unwrap_or(scenario.run_section()?.record);
    let recorder = Recorder::create(
        &plan.run_dir.join("run.mcap"),
        &scenario.text,
        plan.missions.iter().map(|m| (m.start_ns, m.target.clone())).collect(),
        s.trial.as_ref().map(|t| t.course_m),
        scenario.run_section()?.metrics_hz,
        sensing_radius_m,
        stats,
        &[vec![(0.0, f64::INFINITY), (metrics_from_s(scenario, plan)?, f64::INFINITY)], swarm_scenario::expect::windows(&s.expect)].concat(),
        scenario.last_heal_s(),
        record_level,
    )?
    .with_shore(plan.world.water.clone())
    .with_live(match &opts.live {
        Some(addr) => {
            let nodes: Vec<(String, String)> = plan.buoys.iter().map(|b| (b.node.clone(), b.class.name().to_owned())).collect();
            let live = crate::live::Live::start(addr, scenario, &nodes)?;
            eprintln!("live view: {} (Foxglove: open a connection, Foxglove WebSocket; layout foxglove/rehearsal-layout.json)", live.url);
            std::fs::write(plan.run_dir.join("live.url"), format!("{}\n", live.url))?;
            Some(live)
        }
        None => None,
    });
    let recorder = if opts.hardware == Hardware::Serial { recorder.without_telemetry() } else { recorder };
    let ipc = Ipc::new(&plan.ipc, "orchestrator")?;
    let control = ipc.publisher(names::CONTROL)?;
    let world_wake = ipc.notifier(names::WORLD_WAKE)?;

    let mut children = Children::default();
    let logs = plan.run_dir.join("logs");
    let config_dir = plan.run_dir.join("config");
    let radio_idx = children.spawn("radio-emu", &binary("radio-emu")?, &[config_dir.join("radio.toml").as_os_str()], &logs.join("radio-emu.log"))?;
    let world_idx = children.spawn("world", &binary("world")?, &[config_dir.join("world.toml").as_os_str()], &logs.join("world.log"))?;
    if let Some(hosts) = hosts.as_mut() {
        for h in &plan.hosts {
            hosts.start(&plan.ipc, &h.remote, &h.assignment)?;
        }
    }

    let shared = Arc::new(Shared {
        stop: AtomicBool::new(false),
        sim_ns: AtomicU64::new(0),
        last_tick_ms: AtomicU64::new(0),
        recorded: AtomicU64::new(0),
        kills: std::sync::Mutex::new(Vec::new()),
    });
    let ground_plan = PlanForGround {
        ipc: plan.ipc.clone(),
        endpoint: plan.endpoint.clone(),
        password: plan.secrets.password(GROUND).to_owned(),
        signer: swarm_core::auth::MissionSigner::from_hex(&plan.secrets.mission_signer.to_hex())?,
        rebroadcast_s: plan.rebroadcast_s,
        index: n,
        connect_s: plan.world.startup_s,
    };
    let (queue, frames) = std::sync::mpsc::sync_channel(RECORDER_QUEUE);
    let delay = Duration::from_millis(std::env::var("BST_RECORDER_DELAY_MS").ok().and_then(|v| v.parse().ok()).unwrap_or(0));
    let recording = {
        let (shared, tick_s) = (shared.clone(), plan.tick_s);
        std::thread::Builder::new().name("recorder".into()).spawn(move || record(frames, recorder, tick_s, &shared, delay))?
    };
    // The operator: the scenario's and a replayed file's entries, and the run's control socket.
    let (to_ground, live) = std::sync::mpsc::channel();
    let console = crate::operator::Console::new(scenario, plan.missions.clone(), plan.tick_s, Some(live), Some(&plan.run_dir.join("operator.toml")))?;
    let control_socket = match crate::operator::listen(&plan.run_dir) {
        Ok((listener, path)) => {
            let (shared, scenario) = (shared.clone(), scenario.clone());
            let thread = std::thread::Builder::new().name("ctl".into()).spawn(move || crate::operator::serve(listener, scenario, to_ground, &shared.stop))?;
            Some((thread, path))
        }
        Err(e) => {
            eprintln!("warning: {e:#}; the run cannot be commanded with `orchestrator ctl`");
            None
        }
    };
    let ground = {
        let shared = shared.clone();
        std::thread::Builder::new().name("ground".into()).spawn(move || ground_station(&ground_plan, console, queue, &shared))?
    };
    // The agents after the ground station, so that its radio is first in the router's queue:
    // a thousand agents connecting at once keep it busy for tens of seconds.
    let agent_bin = binary("agent")?;
    let mut agent_idx = Vec::with_capacity(n);
    // A large fleet takes a while to start: say how far it has got, on a bar at a terminal and
    // every tenth of the fleet otherwise.
    // Only this host's: the others start their own.
    let here = plan.local.iter().filter(|l| **l).count();
    let starting = opts.progress.then(|| {
        let bar = indicatif::ProgressBar::new(here as u64);
        bar.set_style(indicatif::ProgressStyle::with_template("starting agents [{bar:40}] {pos}/{len}").expect("valid template").progress_chars("=> "));
        bar
    });
    let report_every = if opts.progress || here < 100 { usize::MAX } else { here.div_ceil(10) };
    let mut started = 0;
    for (k, (b, (cfg, _))) in plan.buoys.iter().zip(&plan.agents).enumerate() {
        if !plan.local[k] {
            agent_idx.push(None);
            continue;
        }
        agent_idx.push(Some(children.spawn(&b.node, &agent_bin, &[cfg.as_os_str()], &logs.join(format!("{}.log", b.node)))?));
        started += 1;
        if let Some(bar) = &starting {
            bar.inc(1);
        }
        if started % report_every == 0 {
            eprintln!("started {started} of {here} agents{}", if here < n { " on this host" } else { "" });
        }
    }
    if let Some(bar) = starting {
        bar.finish_and_clear();
    }
    if report_every != usize::MAX {
        eprintln!("waiting for {n} agents to join");
    }
    let agent_pids: Vec<u32> = agent_idx.iter().flatten().map(|i| children.procs[*i].pid()).collect();
    let on_host_loss = s.hosts.on_loss;

    let bar = opts.progress.then(|| {
        let bar = indicatif::ProgressBar::new((plan.duration_s * 10.0).round() as u64);
        bar.set_style(
            indicatif::ProgressStyle::with_template("[{bar:40}] sim {msg}").expect("valid template").progress_chars("=> "),
        );
        bar
    });
    // The longest a healthy run goes without a tick: the world waits up to one grace period for a
    // hung buoy and up to two for the radio emulator. Longer, and the world itself is paused or hung.
    let grace_s = scenario.run_section()?.grace_s;
    let stalled_after_ms = ((3.0 * grace_s + 2.0) * 1e3) as u64;
    let first_tick_by_ms = ((plan.world.startup_s + 3.0 * grace_s + 5.0) * 1e3) as u64;
    let mut memory = MemoryReport::new(children.procs.iter().map(|p| p.name.clone()).chain(["orchestrator".to_owned()]));
    // The processes the run started with: an agent the operator restarts is a new process, not
    // sampled (its memory starts afresh), and must not take the orchestrator's place in the list.
    let first_procs = children.procs.len();
    let mut next_sample_ms = 0;
    let mut sampled_first_minute = false;
    let mut died_before_start: Vec<(u32, String)> = Vec::new();
    let mut next_resend_ms = 0;
    let report_every_s = plan.duration_s / 10.0;
    let mut next_report_s = report_every_s;
    let mut restarts = 0;
    let outcome;
    loop {
        let now_ms = wall_start.elapsed().as_millis() as u64;
        let past_first_minute = wire::secs(shared.sim_ns.load(Ordering::Relaxed)) >= 60.0;
        if now_ms >= next_sample_ms || (past_first_minute && !sampled_first_minute) {
            let first_minute = past_first_minute && !sampled_first_minute;
            memory.sample(children.procs.iter().take(first_procs).map(|p| p.exit.is_none().then(|| p.pid())), first_minute);
            sampled_first_minute |= first_minute;
            next_sample_ms = now_ms + 1000;
        }
        if ipc.terminated() {
            outcome = "interrupted".to_owned();
            break;
        }
        // The operator's kills: once the world has closed the tick, so that the buoy is down from
        // the next one whenever its process goes.
        let ticked = wire::secs(shared.sim_ns.load(Ordering::Relaxed)) / plan.tick_s;
        let due: Vec<(String, u64, bool)> = {
            let mut kills = shared.kills.lock().expect("kills lock");
            let (due, later) = kills.drain(..).partition(|(_, tick, _)| ticked >= *tick as f64 + 0.5);
            *kills = later;
            due
        };
        for (node, _, restart) in due {
            let Some(k) = plan.buoys.iter().position(|b| b.node == node) else { continue };
            let Some(idx) = agent_idx[k] else {
                // A remote buoy: its host kills it, or starts it again.
                if let (Some(hosts), Some(h)) = (hosts.as_ref(), plan.hosts.iter().find(|h| h.remote.nodes.iter().any(|(i, _)| *i as usize == k))) {
                    let (run, id) = (plan.runtime_dir.name().to_owned(), k as u32);
                    let order = if restart { wire::HostOrder::Restart { run, id } } else { wire::HostOrder::Kill { run, id } };
                    if let Err(e) = hosts.order(&h.remote.name, &order) {
                        eprintln!("warning: cannot reach host {} for {node}: {e:#}", h.remote.name);
                    }
                }
                continue;
            };
            if children.procs[idx].exit.is_none() {
                let _ = nix::sys::signal::kill(nix::unistd::Pid::from_raw(children.procs[idx].pid() as i32), nix::sys::signal::Signal::SIGKILL);
            }
            if restart {
                // The same configuration, no memory: a new process that joins at the tick the
                // world waits for it. The old one, once reaped, is no longer this buoy's.
                restarts += 1;
                let log = logs.join(format!("{node}.restart-{restarts}.log"));
                // The test suite's fault for a restarted process only (`BST_INJECT_RESTART_FAULT`,
                // an agent fault such as `hang-before-join`): a new build that hangs at boot.
                // Nothing else sets it.
                let fault: Vec<(String, String)> =
                    std::env::var("BST_INJECT_RESTART_FAULT").ok().map(|f| ("BST_INJECT_AGENT_FAULT".to_owned(), format!("{node}:{f}"))).into_iter().collect();
                agent_idx[k] = Some(children.spawn_with_env(&node, &agent_bin, &[plan.agents[k].0.as_os_str()], &log, &fault)?);
            }
        }
        for i in children.reap() {
            ipc.cleanup_dead_nodes();
            if let Some(k) = agent_idx.iter().position(|a| *a == Some(i)) {
                let reason = format!("process exited: {}", children.procs[i].exit.map(|e| e.to_string()).unwrap_or_default());
                control.send(&Control::NodeDied { id: k as u32, reason: reason.clone() })?;
                world_wake.notify_id(control_event(plan.ipc.max_nodes))?;
                ipc.cleanup_dead_nodes();
                died_before_start.push((k as u32, reason));
            }
        }
        // What the other hosts report: a remote agent's death, as a local one's; a host lost (or
        // refusing the run) fails its buoys, or the run if the scenario says so.
        let mut host_failed = None;
        for event in hosts.as_ref().map(|h| h.poll()).unwrap_or_default() {
            let event_reason = match &event {
                crate::hosts::Event::Refused { reason, .. } => Some(reason.clone()),
                _ => None,
            };
            let (host, failed): (String, Vec<(u32, String)>) = match event {
                crate::hosts::Event::Died { host, id, reason } => {
                    let ours = plan.hosts.iter().any(|h| h.remote.name == host && h.remote.nodes.iter().any(|(i, _)| *i == id));
                    if !ours {
                        continue;
                    }
                    let why = format!("{reason} (on host {host})");
                    (host, vec![(id, why)])
                }
                crate::hosts::Event::Started { host } => {
                    if let Some(h) = plan.hosts.iter().position(|h| h.remote.name == host) {
                        host_started[h] = true;
                    }
                    continue;
                }
                crate::hosts::Event::Lost { host } | crate::hosts::Event::Refused { host, .. } if plan.hosts.iter().any(|h| h.remote.name == host) => {
                    let h = plan.hosts.iter().position(|h| h.remote.name == host).expect("named");
                    if host_states[h] != "completed" {
                        continue;
                    }
                    let (state, why) = match &event_reason {
                        Some(reason) => (format!("refused: {reason}"), format!("host {host} refused the run: {reason}")),
                        None => ("lost".to_owned(), format!("host {host} lost")),
                    };
                    host_states[h] = state;
                    eprintln!("warning: {why}: its {} buoys have failed", plan.hosts[h].remote.nodes.len());
                    (host, plan.hosts[h].remote.nodes.iter().map(|(i, _)| (*i, why.clone())).collect())
                }
                _ => continue,
            };
            for (id, reason) in failed {
                control.send(&Control::NodeDied { id, reason: reason.clone() })?;
                died_before_start.push((id, reason));
            }
            world_wake.notify_id(control_event(plan.ipc.max_nodes))?;
            if on_host_loss == swarm_scenario::OnHostLoss::FailRun && host_states.iter().any(|s| s != "completed") {
                host_failed = Some(host);
            }
        }
        if let Some(host) = host_failed {
            outcome = format!("host {host} lost ([hosts] on_loss = \"fail_run\")");
            break;
        }
        // An agent that died before the world subscribed to its control channel (a crash at
        // start-up): iceoryx2 dropped that message, so it is sent again until the first tick
        // (the world ignores a death it already knows).
        if shared.last_tick_ms.load(Ordering::Relaxed) > 0 {
            died_before_start.clear();
        } else if !died_before_start.is_empty() && now_ms >= next_resend_ms {
            for (id, reason) in &died_before_start {
                control.send(&Control::NodeDied { id: *id, reason: reason.clone() })?;
            }
            world_wake.notify_id(control_event(plan.ipc.max_nodes))?;
            next_resend_ms = now_ms + 200;
        }
        if let Some(status) = children.procs[world_idx].exit {
            outcome = if status.success() {
                "completed".to_owned()
            } else {
                let why = last_error(&logs.join("world.log")).map(|e| format!(": {e}")).unwrap_or_default();
                format!("world failed ({status}){why}")
            };
            break;
        }
        if let Some(status) = children.procs[radio_idx].exit {
            let why = last_error(&logs.join("radio-emu.log")).map(|e| format!(": {e}")).unwrap_or_default();
            outcome = format!("radio emulator failed ({status}){why}");
            break;
        }
        if ground.is_finished() || recording.is_finished() {
            outcome = if ipc.terminated() { "interrupted".to_owned() } else { "ground station stopped".to_owned() };
            break;
        }
        let last_ms = shared.last_tick_ms.load(Ordering::Relaxed);
        if last_ms == 0 && now_ms > first_tick_by_ms {
            outcome = format!("the world never started: no tick within {:.0} s", first_tick_by_ms as f64 * 1e-3);
            break;
        }
        if last_ms > 0 && now_ms.saturating_sub(last_ms) > stalled_after_ms {
            outcome = format!(
                "the world stopped: no tick for {:.0} s after tick {} (a paused or hung world process)",
                stalled_after_ms as f64 * 1e-3,
                wire::secs(shared.sim_ns.load(Ordering::Relaxed)) / plan.tick_s
            );
            break;
        }
        // Without a terminal, a line every tenth of a long run: a day-long soak says how far it
        // has got.
        if bar.is_none() && last_ms > 0 && plan.duration_s >= 600.0 {
            let t = wire::secs(shared.sim_ns.load(Ordering::Relaxed));
            if t >= next_report_s && t < plan.duration_s {
                eprintln!("simulated {t:.0} of {:.0} s, {:.1}x real time", plan.duration_s, t / wall_start.elapsed().as_secs_f64().max(1e-9));
                next_report_s = (t / report_every_s).floor() * report_every_s + report_every_s;
            }
        }
        if let Some(bar) = &bar
            && last_ms == 0
        {
            bar.set_message(format!("waiting for {n} agents, the world and the radio emulator to join ({:.0} s)", now_ms as f64 * 1e-3));
        } else if let Some(bar) = &bar {
            let t = wire::secs(shared.sim_ns.load(Ordering::Relaxed));
            let wall = wall_start.elapsed().as_secs_f64();
            bar.set_position((t * 10.0).round() as u64);
            bar.set_message(format!("{t:.1} / {:.0} s, {:.1}x real time", plan.duration_s, t / wall.max(1e-9)));
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    if let Some(bar) = bar {
        bar.finish_and_clear();
    }
    // The end: every process still running, as the run leaves it.
    memory.sample(children.procs.iter().take(first_procs).map(|p| p.exit.is_none().then(|| p.pid())), false);
    memory.finish();
    children.stop_all(Duration::from_secs(5));
    let host_messages_dropped = hosts.as_ref().map(|h| h.dropped.counts());
    for (state, started) in host_states.iter_mut().zip(&host_started) {
        if !started && state == "completed" {
            *state = "did not start its agents".to_owned();
        }
    }
    if let Some(hosts) = hosts.take() {
        let names: Vec<String> = plan.hosts.iter().zip(&host_states).filter(|(_, s)| *s == "completed").map(|(h, _)| h.remote.name.clone()).collect();
        for (host, state) in hosts.stop(&names, Duration::from_secs(10)) {
            eprintln!("warning: host {host} {}", if state == "lost" { "was lost at the end of the run" } else { "did not say it had stopped its agents" });
            if let Some(h) = plan.hosts.iter().position(|h| h.remote.name == host) {
                host_states[h] = state.to_owned();
            }
        }
    }
    shared.stop.store(true, Ordering::Relaxed);
    if let Some((thread, path)) = control_socket {
        let _ = thread.join();
        let _ = std::fs::remove_file(path);
    }
    let ground = ground.join().map_err(|_| anyhow::anyhow!("the ground station's thread panicked"))?;
    // The ground station's end drops the queue's sender: the recorder writes what is left and ends.
    let recorder = recording.join().map_err(|_| anyhow::anyhow!("the recorder's thread panicked"))?.context("recorder")?;
    let wall_time_s = wall_start.elapsed().as_secs_f64();
    ipc.cleanup_dead_nodes();
    drop(control);
    drop(world_wake);
    drop(ipc);

    let (outcome, report) = match ground {
        Ok(report) => (outcome, report),
        Err(e) if outcome == "ground station stopped" => (format!("ground station failed: {e:#}"), GroundReport::default()),
        Err(e) => (format!("{outcome}; ground station failed: {e:#}"), GroundReport::default()),
    };
    // Every tick the world closed is in the recording, in order, or the run says it is not.
    let ticks_recorded = recorder.ticks;
    let ticks_run = report.ticks_run.max(if outcome == "completed" { 0 } else { ticks_recorded });
    let outcome = if recorder.gaps.is_empty() && ticks_recorded >= ticks_run {
        outcome
    } else if outcome == "completed" {
        format!("recording incomplete: {ticks_recorded} of {ticks_run} ticks recorded, gaps {:?}", recorder.gaps)
    } else {
        format!("{outcome}; recording incomplete: {ticks_recorded} of {ticks_run} ticks recorded")
    };
    let ticks = ticks_recorded;
    let world_model_us_per_tick = recorder.world_model_wall_ns as f64 * 1e-3 / ticks.max(1) as f64;
    let sim_time_s = wire::secs(recorder.last_t_ns);
    let tick_loop_wall_s = match (recorder.first_tick_at, recorder.last_tick_at) {
        (Some(a), Some(b)) => (b - a).as_secs_f64(),
        _ => 0.0,
    };
    let looped_sim_s = sim_time_s - if ticks > 0 { 0.0 } else { sim_time_s };
    let expectations = crate::expect::check(&s.expect, &recorder);
    let radio_us_per_tick = recorder.radio_work_ns as f64 * 1e-3 / ticks.max(1) as f64;
    let delivery_ratio = recorder.delivery_ratio(0.0, f64::INFINITY, false);
    let beacon_delivery_ratio = recorder.delivery_ratio(0.0, f64::INFINITY, true);
    let from_s = metrics_from_s(scenario, plan)?;
    let (p_t_mean, p_c_mean) = recorder.mean_metrics(from_s, f64::INFINITY).unwrap_or((f64::NAN, f64::NAN));
    let first = recorder.first_metrics.unwrap_or((0.0, f64::NAN, f64::NAN));
    let last = recorder.last_metrics.unwrap_or((0.0, f64::NAN, f64::NAN));
    let cpu_ms_per_tick = recorder.cpu_per_tick();
    let crate::recorder::Recording { truth_digest, buoys, radio, trial, mut rejected } = recorder.finish()?;
    if report.undelivered > 0 {
        rejected.add(|r| &mut r.by_buoy, GROUND, swarm_core::auth::Rejection::NotAuthorised.name(), report.undelivered);
    }
    let delivered = radio.messages_delivered.max(1) as f64;
    let radio_us_per_delivery = radio_us_per_tick * ticks as f64 / delivered;
    let radio_cpu_us_per_delivery = cpu_ms_per_tick.radio_emulator * 1e3 * ticks as f64 / delivered;
    let mean_latency_s = radio.latency_sum_s / delivered;
    let recording_bytes = std::fs::metadata(plan.run_dir.join("run.mcap")).map(|m| m.len()).unwrap_or(0);
    let summary = Summary {
        scenario: scenario.path.display().to_string(),
        outcome,
        seed: plan.seed,
        hardware: opts.hardware,
        sim_time_s,
        wall_time_s,
        real_time_factor: sim_time_s / wall_time_s,
        tick_loop_wall_s,
        tick_loop_real_time_factor: looped_sim_s / tick_loop_wall_s,
        world_model_us_per_tick,
        radio_us_per_tick,
        radio_us_per_delivery,
        cpu_ms_per_tick,
        radio_cpu_us_per_delivery,
        delivery_ratio,
        beacon_delivery_ratio,
        mean_latency_s,
        expectations,
        ticks_run,
        ticks_recorded,
        recorder_max_lag_ticks: report.max_lag_ticks,
        recorder_backpressure_waits: report.backpressure_waits,
        agents_started: n,
        agents_failed: buoys.iter().filter(|b| b.failed).count(),
        groundings: buoys.iter().filter(|b| b.grounded_s.is_some()).count(),
        p_t_mean,
        p_c_mean,
        p_t_start: first.1,
        p_c_start: first.2,
        p_t_end: last.1,
        p_c_end: last.2,
        radio,
        memory,
        messages_rejected: rejected,
        truth_digest,
        record: record_level,
        recording_bytes,
        recording_bytes_per_buoy_second: recording_bytes as f64 / (n.max(1) as f64 * sim_time_s.max(1e-9)),
        agent_pids,
        hosts: plan
            .hosts
            .iter()
            .zip(host_states)
            .map(|(h, state)| crate::hosts::HostSummary { name: h.remote.name.clone(), buoys: h.remote.nodes.len(), state })
            .collect(),
        host_messages_dropped,
        trial,
        buoys,
    };
    std::fs::write(plan.run_dir.join("summary.json"), serde_json::to_string_pretty(&summary)? + "\n")?;
    Ok(summary)
}
