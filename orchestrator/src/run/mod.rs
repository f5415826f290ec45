//! `orchestrator run`: one emulated experiment, end to end.
//!
//! [`run`] plans the run ([`crate::plan`]), then [`execute`] goes through its phases: the other
//! hosts join, the recording opens, the processes and the run's own participants start (the
//! ground station and the recorder, [`ground`]), the supervisor watches them until the world
//! ends or something fails ([`supervise`]), everything stops, and the summary is written
//! ([`summary`]).

mod ground;
pub mod summary;
mod supervise;

use std::time::{Duration, Instant};

use anyhow::Context;
use swarm_analysis::metrics::equal_area_radius;
use swarm_scenario::{HostLaunch, Loaded};

use crate::hosts::bridge::Hosts;
use crate::hosts::srun::{self, Allocation, Launched};
use crate::plan::options::{Hardware, RunOptions};
use crate::plan::{Plan, plan};
use crate::run::summary::{Summary, metrics_from_s};
use crate::run::supervise::Supervisor;
use swarm_recorder::Recorder;
use swarm_recorder::stats::BuoyStats;

/// Runs the scenario; the summary says how it ended. An error means the run could not be done.
pub fn run(scenario: &Loaded, opts: &RunOptions) -> anyhow::Result<Summary> {
    let plan = plan(scenario, opts)?;
    if let Some(crashed) = &plan.out_dir.crashed {
        // Said where the user looks first, and in the run's own log.
        eprintln!("note: {crashed}");
        tracing::warn!("{crashed}");
    }
    execute(scenario, opts, &plan)
}

/// The run's phases, from a plan to its summary. `summary.json` is there from the start, saying
/// the run is under way, and at the end says how it ended, even when the run could not be done.
fn execute(scenario: &Loaded, opts: &RunOptions, plan: &Plan) -> anyhow::Result<Summary> {
    let summary_path = plan.run_dir.join("summary.json");
    summary::reserve(&summary_path, plan.buoys.len())?;
    match phases(scenario, opts, plan) {
        Ok(summary) => {
            summary::write(&summary_path, &summary)?;
            Ok(summary)
        }
        Err(e) => {
            summary::write_failure(&summary_path, &e);
            Err(e)
        }
    }
}

fn phases(scenario: &Loaded, opts: &RunOptions, plan: &Plan) -> anyhow::Result<Summary> {
    let wall_start = Instant::now();
    // The other hosts first: a run whose hosts do not all join is refused before anything starts.
    let hosts = join_hosts(scenario, plan)?;
    let recorder = open_recorder(scenario, opts, plan)?;
    let mut supervisor = Supervisor::start(scenario, plan, hosts, recorder, opts.progress)?;
    let outcome = supervisor.supervise(wall_start)?;
    let stopped = supervisor.stop(wall_start)?;
    summary::summarise(scenario, opts, plan, outcome, stopped)
}

/// Opens the orchestrator's router for the run's other hosts and waits for each to offer itself;
/// a host that does not join, or cannot run its share, refuses the run. None without hosts.
fn join_hosts(scenario: &Loaded, plan: &Plan) -> anyhow::Result<Option<Hosts>> {
    let Some(listen) = &plan.listen else { return Ok(None) };
    let s = &scenario.scenario;
    let names: Vec<String> = plan.hosts.iter().map(|h| h.remote.name.clone()).collect();
    // In an allocation, or refused before the hosts' router opens.
    let allocation = (s.hosts.launch == HostLaunch::Srun).then(Allocation::of_this_process).transpose()?;
    let mut hosts = Hosts::listen(listen, plan.runtime_dir.name(), &plan.host_credentials, &names)?;
    eprintln!("waiting for host{} {} to join at {listen}", if names.len() > 1 { "s" } else { "" }, names.join(", "));
    match allocation {
        None => {
            let port = swarm_scenario::tcp_endpoint(listen).map_or(0, |(_, p)| p);
            let key = match &plan.host_key {
                Some((key, true)) => format!("--key {key}"),
                _ => format!("--key-file <{}>", s.hosts.key_file.as_ref().map(|f| f.display().to_string()).unwrap_or_default()),
            };
            for name in &names {
                eprintln!("  on {name}: orchestrator host --join tcp/<this machine's address>:{port} --name {name} {key}");
            }
        }
        Some(allocation) => hosts.keep(launch_with_srun(&allocation, plan, listen, &names)?),
    }
    let room = hosts.wait_for_offers(&names, Duration::from_secs_f64(s.hosts.join_timeout_s))?;
    // A host given more than it can run is refused here, before anything starts.
    for h in &plan.hosts {
        let (share, can) = (h.remote.nodes.len() as u64, room.get(&h.remote.name).copied().unwrap_or(0));
        anyhow::ensure!(share <= can, "host {} can run {can} agents (its memory, processes and file descriptors); the run gives it {share}: give it fewer with [hosts] buoys", h.remote.name);
    }
    Ok(Some(hosts))
}

/// The hosts' daemons started on the Slurm allocation's nodes, one job step each.
fn launch_with_srun(allocation: &Allocation, plan: &Plan, listen: &str, names: &[String]) -> anyhow::Result<Launched> {
    let join = srun::join_endpoint(listen, allocation)?;
    let placed = allocation.place(names);
    let key = plan.host_key.as_ref().map(|(k, _)| k.as_str()).context("a run over several hosts has a key")?;
    eprintln!("Slurm job {}: {} node(s) ({}); this one {}; the hosts join at {join}", allocation.job, allocation.nodes.len(), allocation.nodes.join(", "), allocation.this_node);
    let run_dir = std::path::absolute(&plan.run_dir)?;
    Launched::start(&placed, &join, key, &run_dir, &run_dir.join("logs"))
}

/// The run's recording, `run.mcap`, with the live view when `--live` asks for one.
fn open_recorder(scenario: &Loaded, opts: &RunOptions, plan: &Plan) -> anyhow::Result<Recorder> {
    let s = &scenario.scenario;
    let n = plan.buoys.len();
    let sensing_radius_m = s.metrics.sensing_radius_m.unwrap_or_else(|| equal_area_radius(plan.missions[0].target.surface_m2(), n));
    let stats: Vec<BuoyStats> = plan.buoys.iter().map(|b| BuoyStats { id: b.id, node: b.node.clone(), class: b.class.name().into(), final_position_m: b.start_m, ..Default::default() }).collect();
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
    .with_site(swarm_core::LocalFrame::new(scenario.origin()), swarm_recorder::view::SiteDrawing::of(scenario, plan.world.water.clone()))
    .with_means_from(metrics_from_s(scenario, plan)?)
    .with_start(scenario.start_unix_ns()?, &scenario.start_utc()?)?
    .with_detail_hz(scenario.run_section()?.detail_hz())
    .with_live(match &opts.live {
        Some(addr) => {
            let live = swarm_recorder::live::Live::start(addr, &s.scenario.name)?;
            eprintln!("live view: {} (Foxglove: open a connection, Foxglove WebSocket; layout foxglove/rehearsal-layout.json)", live.url);
            if !swarm_recorder::live::is_loopback(addr) {
                eprintln!(
                    "warning: the live view at {addr} is served beyond this machine without authentication or encryption: anyone who can reach it can watch the run (--live 127.0.0.1:PORT keeps it here)"
                );
            }
            std::fs::write(plan.run_dir.join("live.url"), format!("{}\n", live.url))?;
            Some(live)
        }
        None => None,
    });
    Ok(if opts.hardware == Hardware::Serial { recorder.without_telemetry() } else { recorder })
}
