//! The plan of a run: everything its processes are told, worked out from the scenario and the
//! command line before anything starts, and written into the run's `config/` directory. What
//! the pre-flight check, the operator's console and the ideal replay need of it (the fleet and
//! its missions) is in [`fleet`], which starts nothing.

pub mod configs;
pub mod fleet;
pub mod hosts;
pub mod options;
pub mod secrets;

use std::path::PathBuf;

use swarm_core::wire::{self, Mission};
use swarm_link::IpcSettings;
use swarm_scenario::Loaded;

use crate::plan::configs::{agent_config, agent_file, agent_file_for_host, iceoryx2_hardware, radio_config, serial_hardware, world_config};
use crate::plan::fleet::{GROUND, fleet, missions};
use crate::plan::hosts::{PlannedHost, RemoteHost, assignment};
use crate::plan::options::{Hardware, RunOptions};
use crate::plan::secrets::Secrets;
use crate::runtime::dir::RuntimeDir;
use crate::runtime::files::{private_dir, write_private};
use crate::runtime::launch::Capacity;
use crate::runtime::outdir::{self, OutDir};

/// Everything the processes of a run are told.
pub struct Plan {
    /// The output directory, locked for this run.
    pub out_dir: OutDir,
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

/// Plans the run of `scenario` under `opts`: claims the output directory, makes the run's own
/// directories and keys, and writes every process's configuration. Nothing is started; a plan
/// refused leaves nothing behind.
pub fn plan(scenario: &Loaded, opts: &RunOptions) -> anyhow::Result<Plan> {
    let (placement, remote_names) = placement(scenario, opts)?;
    let out_dir = outdir::claim(&opts.out, opts.force)?;
    let s = &scenario.scenario;
    let run = scenario.run_section()?;
    let seed = opts.seed.unwrap_or(run.seed);
    let tick_s = 1.0 / run.tick_hz;
    let duration_s = opts.until_s.map_or(run.duration_s, |u| u.min(run.duration_s));
    let n = scenario.fleet_size();
    let runtime_dir = RuntimeDir::create()?;
    let run_dir = opts.out.clone();
    let config_dir = run_dir.join("config");
    private_dir(&config_dir)?;
    std::fs::create_dir_all(run_dir.join("logs"))?;
    let ipc = runtime_dir.ipc_settings(n + 1);
    let endpoint = format!("unixsock-stream/{}", runtime_dir.sockets.join("radio.sock").display());
    // Remote hosts' agents reach the radio over TCP, on the port after the orchestrator's own.
    let listen = (!remote_names.is_empty()).then(|| s.hosts.listen.clone());
    let (listen_addr, listen_port) = listen.as_deref().and_then(swarm_scenario::tcp_endpoint).unwrap_or(("", 0));
    let radio_port = listen_port.wrapping_add(1);
    let tcp_endpoint = listen.as_ref().map(|_| format!("tcp/{listen_addr}:{radio_port}"));

    let (buoys, speeds) = fleet(scenario, seed);
    let secrets = Secrets::generate(&s.security, buoys.iter().map(|b| b.node.clone()).chain([GROUND.to_owned()]))?;
    let credentials = config_dir.join("zenoh-credentials.txt");
    write_private(&credentials, &secrets.passwords.iter().map(|(n, p)| format!("{n}:{p}\n")).collect::<String>())?;
    let missions = missions(scenario)?;
    let host_key = hosts::host_key(scenario, !remote_names.is_empty())?;
    let host_credentials = config_dir.join("host-credentials.txt");
    if let Some((key, _)) = &host_key {
        write_private(&host_credentials, &remote_names.iter().map(|n| format!("{n}:{key}\n")).collect::<String>())?;
    }
    let serial = (opts.hardware == Hardware::Serial).then(|| configs::serial_config(scenario, runtime_dir.sockets.join("dev"))).transpose()?;
    let (local, remote_hosts) = split(&placement, n);
    let world = world::WorldConfig {
        realtime_factor: opts.realtime,
        startup_s: run.startup_s(n),
        serial: serial.clone(),
        remote_hosts,
        ..world_config(scenario, ipc.clone(), seed, duration_s, buoys.clone())
    };
    let radio = radio_config(scenario, &ipc, seed, &endpoint, tcp_endpoint, std::path::absolute(&credentials)?, &buoys, serial.is_some());
    std::fs::write(config_dir.join("world.toml"), toml::to_string(&world)?)?;
    std::fs::write(config_dir.join("radio.toml"), toml::to_string(&radio)?)?;
    let mut hosts: Vec<PlannedHost> = placement
        .iter()
        .skip(1)
        .map(|(name, range)| PlannedHost {
            remote: RemoteHost { name: name.clone(), nodes: range.clone().map(|k| (k as u32, buoys[k].node.clone())).collect() },
            assignment: assignment(runtime_dir.name(), radio_port, n + 1, run.startup_s(n), run.grace_s, Vec::new()),
        })
        .collect();
    let agents = agent_files(scenario, &config_dir, &buoys, &speeds, &local, &mut hosts, &secrets, &endpoint, &ipc, serial.as_ref())?;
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

/// Where the scenario places its buoys, by host (this one first), and the other hosts' names;
/// refused before anything is made if this host cannot take its share, or serial lines are
/// asked of several hosts.
fn placement(scenario: &Loaded, opts: &RunOptions) -> anyhow::Result<(Vec<(String, std::ops::Range<usize>)>, Vec<String>)> {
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
    Capacity::of_this_host().check(placement[0].1.len())?;
    Ok((placement, remote_names))
}

/// Which of `n` buoys run on this host, and the other hosts with theirs.
fn split(placement: &[(String, std::ops::Range<usize>)], n: usize) -> (Vec<bool>, Vec<world::RemoteHost>) {
    let mut local = vec![true; n];
    let mut remote_hosts = Vec::new();
    for (name, range) in placement.iter().skip(1) {
        for k in range.clone() {
            local[k] = false;
        }
        remote_hosts.push(world::RemoteHost { name: name.clone(), nodes: range.clone().map(|k| k as u32).collect() });
    }
    (local, remote_hosts)
}

/// Each buoy's configuration files (its own and its zenoh session's), written here for a buoy
/// of this host; for one of another host, its configuration goes into that host's assignment
/// and its host writes the files. Returns every buoy's two paths, in order.
#[allow(clippy::too_many_arguments)]
fn agent_files(
    scenario: &Loaded,
    config_dir: &std::path::Path,
    buoys: &[world::BuoySetup],
    speeds: &[f64],
    local: &[bool],
    hosts: &mut [PlannedHost],
    secrets: &Secrets,
    endpoint: &str,
    ipc: &IpcSettings,
    serial: Option<&world::serial::SerialConfig>,
) -> anyhow::Result<Vec<(PathBuf, PathBuf)>> {
    let startup_s = scenario.run_section()?.startup_s(buoys.len());
    let grace_s = scenario.run_section()?.grace_s;
    let mut agents = Vec::with_capacity(buoys.len());
    for (k, (b, v0)) in buoys.iter().zip(speeds).enumerate() {
        let zenoh_path = config_dir.join(format!("zenoh-{}.json5", b.node));
        let agent_path = config_dir.join(format!("agent-{}.toml", b.node));
        if !local[k] {
            // Its host writes its files: its own hardware link and the radio over TCP.
            let host = hosts.iter_mut().find(|h| h.remote.nodes.iter().any(|(i, _)| *i as usize == k)).expect("placed");
            host.assignment.agents.push(wire::AgentAssignment {
                id: b.id,
                node: b.node.clone(),
                config: agent_file_for_host(&agent_config(b, *v0, &zenoh_path, iceoryx2_hardware(&b.node, ipc), scenario, secrets))?,
                password: secrets.password(&b.node).to_owned(),
            });
        } else {
            write_private(&zenoh_path, &swarm_link::zenoh_config::emulated_node(endpoint, &b.node, secrets.password(&b.node), startup_s, grace_s))?;
            let mut config = match serial {
                None => agent_config(b, *v0, &zenoh_path, iceoryx2_hardware(&b.node, ipc), scenario, secrets),
                Some(c) => agent_config(b, *v0, &zenoh_path, serial_hardware(c, &b.node, startup_s), scenario, secrets),
            };
            if serial.is_some() {
                // The field build keeps its field log, which lands in the run's `field/`.
                let log = std::path::absolute(config_dir.parent().unwrap_or(config_dir).join("field").join(format!("{}.mcap", b.node)))?;
                config.field_log = Some(agent::field_log::FieldLogConfig::at(log));
            }
            write_private(&agent_path, &agent_file(&config)?)?;
        }
        agents.push((agent_path, zenoh_path));
    }
    Ok(agents)
}
