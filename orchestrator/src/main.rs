use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use clap::{Parser, Subcommand, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use orchestrator::bench;
use swarm_analysis::sweep::{RunPoint, SweepSetup};
use swarm_analysis::{response, sweep};
use swarm_core::SpeedRule;

#[derive(Parser)]
#[command(version, about = "Runs buoy-swarm scenarios end to end")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Clone, Copy, ValueEnum)]
enum Rule {
    Capped,
    Constant,
}

impl From<Rule> for SpeedRule {
    fn from(r: Rule) -> Self {
        match r {
            Rule::Capped => SpeedRule::Capped,
            Rule::Constant => SpeedRule::Constant,
        }
    }
}

#[derive(Subcommand)]
enum Command {
    /// Ideal-model frequency sweep: writes sweep.csv, fit.json and response.svg to DIR.
    Sweep {
        file: PathBuf,
        #[arg(long, default_value = "out/sweep")]
        out: PathBuf,
        /// Worker threads (default: the machine's cores).
        #[arg(long)]
        jobs: Option<usize>,
        /// Override the scenario's [control] speed_rule.
        #[arg(long, value_enum)]
        speed_rule: Option<Rule>,
    },
    /// P_T and P_C of one ideal run over time, from its start: how long a configuration settles.
    Trace {
        file: PathBuf,
        #[arg(long)]
        omega_bar: f64,
        #[arg(long, default_value_t = 0.0)]
        rho_f: f64,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Duration in units of R0/v0.
        #[arg(long, default_value_t = 1000.0)]
        duration: f64,
        /// Sampling interval in units of R0/v0.
        #[arg(long, default_value_t = 10.0)]
        every: f64,
        #[arg(long, value_enum)]
        speed_rule: Option<Rule>,
    },
    /// One emulated experiment: world, radio emulator and one agent process per buoy.
    Run {
        file: PathBuf,
        /// Output directory (default: out/<scenario name>).
        #[arg(long)]
        out: Option<PathBuf>,
        #[arg(long)]
        seed: Option<u64>,
        /// Stop at this simulated time instead of the scenario's duration.
        #[arg(long)]
        until: Option<f64>,
        /// Pace simulated time at FACTOR times real time (default: as fast as possible).
        #[arg(long, value_name = "FACTOR")]
        realtime: Option<f64>,
        /// Write into a non-empty output directory that no run made (never `/`).
        #[arg(long)]
        force: bool,
        /// What the recording keeps: everything, or truth (truth, events and metrics only);
        /// default: the scenario's `[run] record`, else everything.
        #[arg(long, value_name = "LEVEL")]
        record: Option<swarm_scenario::RecordLevel>,
        /// Serve the run live to Foxglove (WebSocket) on HOST:PORT while it goes on.
        #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = "127.0.0.1:8765")]
        live: Option<String>,
        /// Repeat an earlier run's operator commands (its operator.toml) at the same ticks.
        #[arg(long, value_name = "OPERATOR_TOML")]
        replay_operator: Option<PathBuf>,
        /// The agents' hardware: the tick protocol over iceoryx2, or the field build's serial
        /// lines (NMEA 0183 and the motor controller) on pseudo-terminals, with `--realtime 1`.
        #[arg(long, value_enum, default_value = "iceoryx2")]
        hardware: orchestrator::run::Hardware,
    },
    /// Offers this machine to runs over several hosts: waits for the orchestrator at ENDPOINT
    /// (its scenario's `[hosts] listen`, as this machine reaches it), then starts, supervises
    /// and bridges the buoys it is given; a run that names this host by NAME uses it.
    Host {
        /// The orchestrator's endpoint, `tcp/ADDR:PORT`.
        #[arg(long, value_name = "ENDPOINT")]
        join: String,
        /// This host's name in the scenario's `[hosts] remote` (default: the machine's name).
        #[arg(long)]
        name: Option<String>,
        /// Where each run's configuration and logs go (default: runs/host-NAME).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Serve one run, then exit.
        #[arg(long)]
        once: bool,
        /// The key to log in with: the one the run prints while it waits for its hosts (or
        /// BST_HOST_KEY).
        #[arg(long, conflicts_with = "key_file")]
        key: Option<String>,
        /// A file holding the key (the scenario's `[hosts] key_file`).
        #[arg(long)]
        key_file: Option<PathBuf>,
        /// Offer to run at most this many agents (default: what the machine can).
        #[arg(long)]
        max_buoys: Option<u64>,
        /// While not yet in the orchestrator's router (not running yet, or a wrong key), say so
        /// every this many seconds.
        #[arg(long, value_name = "S", default_value_t = 30.0)]
        remind_s: f64,
    },
    /// Commands a running run (RUN: its output directory), as the operator would on the day.
    Ctl {
        run: PathBuf,
        #[command(subcommand)]
        command: CtlCommand,
    },
    /// Degradation report: one scenario over a range of a radio parameter; writes degrade.csv and
    /// degrade.svg (P_T, P_C and beacon delivery ratio against the parameter).
    Degrade {
        file: PathBuf,
        #[arg(long, value_enum)]
        param: orchestrator::degrade::Param,
        /// Values of the parameter, comma-separated.
        #[arg(long, value_delimiter = ',', required = true)]
        values: Vec<f64>,
        #[arg(long, value_delimiter = ',', default_value = "1")]
        seeds: Vec<u64>,
        #[arg(long, default_value = "out/degrade")]
        out: PathBuf,
        /// Stop each run at this simulated time.
        #[arg(long)]
        until: Option<f64>,
    },
    /// Parses and validates scenario files.
    Check { files: Vec<PathBuf> },
    /// Before the trial: whether the fleet will work on its site (water, endurance, transit,
    /// radio); writes preflight.svg and preflight.json to DIR and exits non-zero if not.
    Preflight {
        file: PathBuf,
        #[arg(long, default_value = "out/preflight")]
        out: PathBuf,
    },
    /// Benchmarks that print figures.
    Bench {
        #[command(subcommand)]
        what: BenchWhat,
    },
}

#[derive(Subcommand)]
enum CtlCommand {
    /// A new target area, covered from now: an [area] table from a file, or its keys here.
    Area {
        /// A TOML file with an [area] table (a scenario will do).
        #[arg(long, conflicts_with_all = ["shape"])]
        file: Option<PathBuf>,
        #[arg(long, value_enum)]
        shape: Option<ShapeArg>,
        #[arg(long)]
        radius_m: Option<f64>,
        #[arg(long)]
        r0_m: Option<f64>,
        /// East,north, m.
        #[arg(long, value_delimiter = ',', num_args = 2)]
        center_m: Option<Vec<f64>>,
        #[arg(long)]
        axis_deg: Option<f64>,
        #[arg(long)]
        omega_rad_per_s: Option<f64>,
    },
    /// Every buoy back to its launch point.
    Recall,
    /// Every buoy holds station where the order finds it.
    Hold,
    /// Back to covering the area in force.
    Resume,
    /// Thrusters off.
    Stop,
    /// Kill a buoy's agent process.
    Kill { buoy: String },
    /// Kill a buoy's agent process and start it again, with no memory: it rejoins the run
    /// --boot-s simulated seconds later (default 10) and must find the mission again.
    Restart {
        buoy: String,
        #[arg(long)]
        boot_s: Option<f64>,
    },
    /// A buoy's GPS gives no fix for SECONDS.
    GpsOutage { buoy: String, seconds: f64 },
    /// Jam the radio for SECONDS (everywhere, or within --radius-m of --center-m).
    Jam {
        seconds: f64,
        #[arg(long, value_delimiter = ',', num_args = 2)]
        center_m: Option<Vec<f64>>,
        #[arg(long)]
        radius_m: Option<f64>,
    },
    /// Split the radio into GROUPS for SECONDS: `b0,b1,gs/b2,b3`.
    Partition { groups: String, seconds: f64 },
}

#[derive(Clone, Copy, ValueEnum)]
enum ShapeArg {
    Peanut,
    Disk,
}

impl CtlCommand {
    fn entry(self) -> anyhow::Result<swarm_scenario::operator::OperatorEntry> {
        use swarm_scenario::operator::{CommandKind, OperatorEntry};
        let pair = |v: Option<Vec<f64>>| v.map(|v| [v[0], v[1]]);
        Ok(match self {
            CtlCommand::Area { file: Some(file), .. } => {
                #[derive(serde::Deserialize)]
                struct WithArea {
                    area: swarm_scenario::AreaSection,
                }
                let text = std::fs::read_to_string(&file).with_context(|| format!("cannot read {}", file.display()))?;
                let table: toml::Table = text.parse().with_context(|| format!("{}: not TOML", file.display()))?;
                let area = toml::Table::from_iter(table.get("area").cloned().map(|a| ("area".to_owned(), a)));
                let with: WithArea = area.try_into().with_context(|| format!("{}: no valid [area] table", file.display()))?;
                OperatorEntry { area: Some(with.area), ..OperatorEntry::new(CommandKind::Area) }
            }
            CtlCommand::Area { file: None, shape, radius_m, r0_m, center_m, axis_deg, omega_rad_per_s } => {
                let shape = shape.ok_or_else(|| anyhow::anyhow!("give --file or --shape"))?;
                let area = swarm_scenario::AreaSection {
                    shape: match shape {
                        ShapeArg::Peanut => swarm_scenario::Shape::Peanut,
                        ShapeArg::Disk => swarm_scenario::Shape::Disk,
                    },
                    r0_m,
                    axis_deg: axis_deg.unwrap_or(0.0),
                    center_m: pair(center_m).unwrap_or_default(),
                    alpha: None,
                    omega_rad_per_s,
                    radius_m,
                    vertices_m: None,
                };
                OperatorEntry { area: Some(area), ..OperatorEntry::new(CommandKind::Area) }
            }
            CtlCommand::Recall => OperatorEntry::new(CommandKind::Recall),
            CtlCommand::Hold => OperatorEntry::new(CommandKind::Hold),
            CtlCommand::Resume => OperatorEntry::new(CommandKind::Resume),
            CtlCommand::Stop => OperatorEntry::new(CommandKind::Stop),
            CtlCommand::Kill { buoy } => OperatorEntry { buoy: Some(buoy), ..OperatorEntry::new(CommandKind::Kill) },
            CtlCommand::Restart { buoy, boot_s } => OperatorEntry { buoy: Some(buoy), seconds: boot_s, ..OperatorEntry::new(CommandKind::Restart) },
            CtlCommand::GpsOutage { buoy, seconds } => OperatorEntry { buoy: Some(buoy), seconds: Some(seconds), ..OperatorEntry::new(CommandKind::GpsOutage) },
            CtlCommand::Jam { seconds, center_m, radius_m } => {
                OperatorEntry { seconds: Some(seconds), center_m: pair(center_m), radius_m, ..OperatorEntry::new(CommandKind::Jam) }
            }
            CtlCommand::Partition { groups, seconds } => OperatorEntry {
                groups: Some(groups.split('/').map(|g| g.split(',').map(|n| n.trim().to_owned()).filter(|n| !n.is_empty()).collect()).collect()),
                seconds: Some(seconds),
                ..OperatorEntry::new(CommandKind::Partition)
            },
        })
    }
}

#[derive(Subcommand)]
enum BenchWhat {
    /// What a wake-up costs: µs for one answered by another between two nodes, on iceoryx2's
    /// own inter-process event (a unix datagram socket) and on the testbed's (a futex in the
    /// event's shared memory).
    Wake {
        #[arg(long, default_value_t = 5_000)]
        rounds: usize,
        #[arg(long, default_value_t = 9)]
        repeats: usize,
    },
    /// What authenticating the radio's messages costs: µs to seal and open, bytes on the air.
    Auth,
    /// What the live view (--live) costs a tick: off, served without a viewer, and watched by one
    /// viewer subscribed to every channel.
    Live {
        #[arg(long, value_delimiter = ',', default_value = "22,100")]
        buoys: Vec<usize>,
        #[arg(long, default_value_t = 30.0)]
        duration: f64,
        #[arg(long, default_value_t = 3)]
        repeats: usize,
    },
    /// A run over several hosts (host daemons on this machine, over TCP on loopback): wall time
    /// per tick against one host, and the bridge's zenoh round trip for a tick's batch.
    Hosts {
        #[arg(long, default_value_t = 100)]
        buoys: usize,
        #[arg(long, value_delimiter = ',', default_value = "1,2,3")]
        hosts: Vec<usize>,
        #[arg(long, default_value_t = 30.0)]
        duration: f64,
        #[arg(long, default_value_t = 3)]
        repeats: usize,
    },
    /// Control-law and metric evaluations per second; with --sweep, the wall time of a whole sweep.
    Model {
        #[arg(long)]
        sweep: Option<PathBuf>,
    },
    /// The answering end of the wake-up floor's measurement (run by `bench run`).
    #[command(hide = true)]
    Echo { settings: PathBuf, index: usize },
    /// The emulated swarm in lockstep: real-time factor, wall time per tick, agent memory.
    Run {
        /// Swarm sizes.
        #[arg(long, value_delimiter = ',', default_value = "22,100")]
        buoys: Vec<usize>,
        /// Simulated seconds per run.
        #[arg(long, default_value_t = 60.0)]
        duration: f64,
        #[arg(long, default_value_t = 1.0)]
        beacon_hz: f64,
        /// The physical radio model instead of the simple one.
        #[arg(long)]
        physical: bool,
        /// The simple radio's range, m (0: unlimited). The default gives each buoy about 25
        /// others in range.
        #[arg(long)]
        range_m: Option<f64>,
        /// Runs per size; the median is reported.
        #[arg(long, default_value_t = 3)]
        repeats: usize,
    },
}

fn main() {
    // Before any thread: what the host can run is judged on the raised limits, which every
    // process of the run inherits.
    swarm_link::process::raise_fd_limit();
    if let Err(e) = run(Cli::parse()) {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Sweep { file, out, jobs, speed_rule } => run_sweep(&file, &out, jobs, speed_rule.map(Into::into)),
        Command::Trace { file, omega_bar, rho_f, seed, duration, every, speed_rule } => {
            let setup = SweepSetup::from_scenario(swarm_scenario::load(&file)?, speed_rule.map(Into::into))?;
            let t0 = setup.r0_m / setup.v0_mps;
            println!("t_norm,p_t,p_c");
            for (t, p_t, p_c) in sweep::trace(&setup, RunPoint { omega_bar, rho_f, seed }, duration * t0, every * t0) {
                println!("{:.2},{p_t:.4},{p_c:.4}", t / t0);
            }
            Ok(())
        }
        Command::Host { join, name, out, once, key, key_file, max_buoys, remind_s } => {
            let key = match (key, key_file) {
                (Some(key), _) => key,
                (None, Some(file)) => std::fs::read_to_string(&file).with_context(|| format!("cannot read {}", file.display()))?.trim().to_owned(),
                (None, None) => std::env::var("BST_HOST_KEY").map_err(|_| {
                    anyhow::anyhow!("give the key the run prints while it waits for its hosts: --key KEY, --key-file FILE or BST_HOST_KEY")
                })?,
            };
            anyhow::ensure!(remind_s.is_finite() && remind_s > 0.0, "--remind-s {remind_s}: a positive number of seconds");
            swarm_link::process::init_logging(None);
            let name = name.unwrap_or_else(orchestrator::hosts::machine_name);
            let out = out.unwrap_or_else(|| orchestrator::hosts::default_out(&name));
            orchestrator::hosts::serve(&orchestrator::hosts::HostOptions { join, name, out, once, key, max_buoys, remind: std::time::Duration::from_secs_f64(remind_s.max(0.1)) })
        }
        Command::Ctl { run, command } => {
            println!("{}", orchestrator::operator::send(&run, &command.entry()?)?);
            Ok(())
        }
        Command::Run { file, out, seed, until, realtime, force, record, live, replay_operator, hardware } => {
            let mut loaded = swarm_scenario::load(&file)?;
            loaded.run_section()?;
            if let Some(replay) = &replay_operator {
                loaded.add_operator(swarm_scenario::operator::load_file(replay)?, replay)?;
            }
            for w in &loaded.warnings {
                eprintln!("warning: {w}");
            }
            let name = if loaded.scenario.scenario.name.is_empty() {
                file.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "run".into())
            } else {
                loaded.scenario.scenario.name.clone()
            };
            let out = out.unwrap_or_else(|| PathBuf::from("out").join(name));
            let opts = orchestrator::run::RunOptions {
                out: out.clone(),
                seed,
                until_s: until,
                realtime,
                progress: std::io::IsTerminal::is_terminal(&std::io::stderr()),
                force,
                record,
                live,
                hardware,
            };
            eprintln!("run {}: {} buoys, output in {}", file.display(), loaded.fleet_size(), out.display());
            let s = orchestrator::run::run(&loaded, &opts)?;
            println!(
                "{}: {:.1} s simulated in {:.1} s ({:.1}x real time), {} agents, {} failed",
                s.outcome, s.sim_time_s, s.wall_time_s, s.real_time_factor, s.agents_started, s.agents_failed
            );
            println!(
                "P_T mean {:.3} (start {:.3}, end {:.3}); P_C mean {:.3} (start {:.3}, end {:.3})",
                s.p_t_mean, s.p_t_start, s.p_t_end, s.p_c_mean, s.p_c_start, s.p_c_end
            );
            println!(
                "radio: {} sent ({} relays), {} delivered (mean latency {:.3} s), {} dropped: {}",
                s.radio.messages_sent,
                s.radio.relays_sent,
                s.radio.messages_delivered,
                s.mean_latency_s,
                s.radio.messages_dropped,
                if s.radio.dropped_by_reason.is_empty() {
                    "none".to_owned()
                } else {
                    s.radio.dropped_by_reason.iter().map(|(k, v)| format!("{v} {k}")).collect::<Vec<_>>().join(", ")
                }
            );
            if let Some(trial) = &s.trial {
                let course = loaded.scenario.trial.as_ref().map_or(0.0, |t| t.course_m);
                println!("speed trial, {course} m per leg:");
                for (leg, times) in trial.iter().enumerate() {
                    for (b, t) in s.buoys.iter().zip(times) {
                        let time = t.map_or_else(|| "did not finish".to_owned(), |t| format!("{t:.1} s ({:.2} m/s)", course / t));
                        println!("  leg {}: {} ({}): {time}", leg + 1, b.node, b.class);
                    }
                }
            }
            println!("truth digest {}", s.truth_digest);
            println!("wrote {}/{{run.mcap, summary.json, logs/}}", out.display());
            anyhow::ensure!(s.outcome == "completed", "run did not complete: {}", s.outcome);
            for e in &s.expectations {
                let measured = e.measured.map_or_else(|| "never measured".to_owned(), |m| format!("{m:.4}"));
                println!("expect {}: {} (measured {measured})", e.expectation, if e.passed { "passed" } else { "FAILED" });
            }
            let failed: Vec<String> = s
                .expectations
                .iter()
                .filter(|e| !e.passed)
                .map(|e| format!("{} (measured {})", e.expectation, e.measured.map_or_else(|| "nothing".to_owned(), |m| format!("{m:.4}"))))
                .collect();
            anyhow::ensure!(failed.is_empty(), "{} expectation(s) failed: {}", failed.len(), failed.join("; "));
            Ok(())
        }
        Command::Bench { what: BenchWhat::Run { buoys, duration, beacon_hz, physical, range_m, repeats } } => {
            let range_m = match range_m {
                Some(r) if r <= 0.0 => None,
                Some(r) => Some(r),
                None => Some(bench::range_for_neighbours(25.0)),
            };
            let model = if physical { "physical" } else { "simple" };
            let range = range_m.map_or_else(|| "unlimited range".to_owned(), |r| format!("range {r:.1} m"));
            println!("emulated swarm, lockstep, control and ticks at 10 Hz, beacons at {beacon_hz} Hz, {model} radio ({range}), every world model on (median of {repeats} runs of {duration} s)");
            let runs = bench::emulated(&buoys, duration, beacon_hz, physical, range_m, repeats)?;
            println!(
                "| buoys | real-time factor | ms a tick | wake-up floor, ms a tick | CPU ms a tick: agents, world, radio, orchestrator | radio CPU us a delivery | deliveries a tick | agent RSS running / peak, PSS, MiB | host memory a buoy, MiB | recording, bytes a buoy-second | start-up + shut-down, s |"
            );
            println!("|---:|---:|---:|---:|---|---:|---:|---:|---:|---:|---:|");
            for b in &runs {
                let c = &b.cpu;
                println!(
                    "| {} | {:.1}x | {:.2} | {:.2} | {:.2}: {:.2}, {:.2}, {:.2}, {:.2} | {:.1} | {:.0} | {:.1} / {:.1}, {:.1} | {:.1} | {:.0} | {:.1} |",
                    b.buoys,
                    b.real_time_factor,
                    b.wall_per_tick_ms,
                    b.floor_ms_per_tick,
                    c.total,
                    c.agents,
                    c.world,
                    c.radio_emulator,
                    c.orchestrator,
                    b.radio_cpu_us_per_delivery,
                    b.deliveries_per_tick,
                    b.agent_rss_running_mib,
                    b.agent_rss_mib,
                    b.agent_pss_mib,
                    b.host_mib_per_buoy,
                    b.recording_bytes_per_buoy_s,
                    b.startup_and_shutdown_s,
                );
            }
            println!("(agent CPU per tick, each: {}; the radio emulator's wall time per delivery: {})",
                runs.iter().map(|b| format!("{:.0} us at {}", b.cpu.agent_mean * 1e3, b.buoys)).collect::<Vec<_>>().join(", "),
                runs.iter().map(|b| format!("{:.1} us at {}", b.radio_us_per_delivery, b.buoys)).collect::<Vec<_>>().join(", "));
            Ok(())
        }
        Command::Degrade { file, param, values, seeds, out, until } => {
            let loaded = swarm_scenario::load(&file)?;
            loaded.run_section()?;
            for w in &loaded.warnings {
                eprintln!("warning: {w}");
            }
            std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
            let points = orchestrator::degrade::run(&loaded, param, &values, &seeds, &out, until)?;
            orchestrator::degrade::write_csv(&out.join("degrade.csv"), &points)?;
            let name = loaded.scenario.scenario.name.clone();
            orchestrator::degrade::plot(&out.join("degrade.svg"), &points, param, &format!("{name}: performance against {}", param.label()))?;
            println!("{:>10} {:>5} {:>8} {:>8} {:>10} {:>10}", "value", "seed", "P_T", "P_C", "delivery", "latency_s");
            for p in &points {
                let m = &p.summary;
                println!("{:>10} {:>5} {:>8.3} {:>8.3} {:>10.3} {:>10.3}", p.value, p.seed, m.p_t_mean, m.p_c_mean, m.beacon_delivery_ratio, m.mean_latency_s);
            }
            println!("wrote {}/{{degrade.csv, degrade.svg, runs/}}", out.display());
            Ok(())
        }
        Command::Check { files } => {
            for f in &files {
                let loaded = swarm_scenario::load(f)?;
                for w in &loaded.warnings {
                    eprintln!("warning: {w}");
                }
                println!("{}: ok", f.display());
            }
            Ok(())
        }
        Command::Preflight { file, out } => {
            let loaded = swarm_scenario::load(&file)?;
            for w in &loaded.warnings {
                eprintln!("warning: {w}");
            }
            let report = orchestrator::preflight::check(&loaded)?;
            std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
            std::fs::write(out.join("preflight.json"), serde_json::to_string_pretty(&report)?)?;
            orchestrator::preflight::draw_map(&loaded, &report, &out.join("preflight.svg"))?;
            print!("{}", report.text());
            println!("wrote {}/{{preflight.svg, preflight.json}}", out.display());
            let failed: Vec<&str> = report.checks.iter().filter(|c| c.verdict == orchestrator::preflight::Verdict::Fail).map(|c| c.name.as_str()).collect();
            anyhow::ensure!(failed.is_empty(), "preflight failed: {}", failed.join(", "));
            println!("preflight passed");
            Ok(())
        }
        Command::Bench { what: BenchWhat::Echo { settings, index } } => bench::echo(&settings, index),
        Command::Bench { what: BenchWhat::Live { buoys, duration, repeats } } => {
            let rows = bench::live(&buoys, duration, repeats)?;
            println!("| buoys | live view | ms a tick | orchestrator CPU ms a tick | viewer messages/s | viewer kB/s |");
            println!("|---:|---|---:|---:|---:|---:|");
            for r in &rows {
                println!(
                    "| {} | {} | {:.2} | {:.2} | {:.0} | {:.0} |",
                    r.buoys, r.variant, r.wall_per_tick_ms, r.orchestrator_cpu_ms_per_tick, r.messages_per_s, r.bytes_per_s / 1e3
                );
            }
            Ok(())
        }
        Command::Bench { what: BenchWhat::Hosts { buoys, hosts, duration, repeats } } => {
            println!("the bridge's round trip over zenoh (TCP on loopback), median of 1000");
            println!("| buoys a host | batch bytes | round trip µs |");
            println!("|---:|---:|---:|");
            for n in [10, 100, 1000] {
                let (bytes, us) = bench::host_round_trip(n, 1000)?;
                println!("| {n} | {bytes} | {us:.0} |");
            }
            let rows = bench::hosts(buoys, &hosts, duration, repeats)?;
            let one = rows.iter().find(|r| r.hosts == 1).map(|r| r.wall_per_tick_ms);
            println!("\n{buoys} buoys split evenly over the hosts, {duration} s simulated, median of {repeats}");
            println!("| hosts | ms a tick | vs one host | CPU ms a tick | world | radio emulator | orchestrator (bridges included) |");
            println!("|---:|---:|---:|---:|---:|---:|---:|");
            for r in &rows {
                let ratio = one.map(|o| format!("{:.2}x", r.wall_per_tick_ms / o)).unwrap_or_else(|| "-".into());
                println!(
                    "| {} | {:.2} | {ratio} | {:.2} | {:.2} | {:.2} | {:.2} |",
                    r.hosts, r.wall_per_tick_ms, r.cpu_ms_per_tick, r.world_cpu_ms_per_tick, r.radio_cpu_ms_per_tick, r.orchestrator_cpu_ms_per_tick
                );
            }
            Ok(())
        }
        Command::Bench { what: BenchWhat::Wake { rounds, repeats } } => {
            anyhow::ensure!(rounds > 0 && repeats > 0, "--rounds and --repeats must be at least 1");
            println!("wake-up benchmark: a wake-up answered by another, two nodes (median of {repeats} batches of {rounds})");
            let mut figures = Vec::new();
            // In turns, so that a machine that changes speed meets both alike.
            for _ in 0..3 {
                let socket = bench::wake_round_trip::<iceoryx2::service::ipc::Service>("socket", rounds, repeats)?;
                let futex = bench::wake_round_trip::<swarm_link::futex::Service>("futex", rounds, repeats)?;
                figures.push((socket, futex));
            }
            for (socket, futex) in &figures {
                println!("  iceoryx2's event (unix datagram socket) {socket:>7.1} µs   testbed's (futex) {futex:>7.1} µs   ratio {:.2}", socket / futex);
            }
            Ok(())
        }
        Command::Bench { what: BenchWhat::Auth } => {
            let b = bench::auth();
            println!("authentication benchmark (median of 9 batches)");
            for (what, us) in &b.us_per_op {
                println!("  {what:<44} {us:>8.2} µs");
            }
            for (what, plain, sealed) in &b.bytes {
                println!("  {what:<44} {plain:>4} bytes, {sealed:>4} sealed (+{})", sealed - plain);
            }
            Ok(())
        }
        Command::Bench { what: BenchWhat::Model { sweep } } => {
            let b = bench::model(&[20, 200]);
            println!("model benchmark (median of 9 batches)");
            for (n, rate) in &b.control_evals_per_s {
                println!("  control law, N = {n:>3}: {:>12.0} agent evaluations/s ({:.0} swarm steps/s)", rate, rate / *n as f64);
            }
            println!("  P_T, N = 20:           {:>12.0} evaluations/s", b.p_t_evals_per_s);
            println!("  P_C, N = 20:           {:>12.0} evaluations/s", b.p_c_evals_per_s);
            if let Some(file) = sweep {
                let t = Instant::now();
                let out = std::env::temp_dir().join(format!("bench-sweep-{}", std::process::id()));
                run_sweep(&file, &out, None, None)?;
                println!("  full sweep of {}: {:.1} s wall on {} threads", file.display(), t.elapsed().as_secs_f64(), rayon::current_num_threads());
                std::fs::remove_dir_all(&out).ok();
            }
            Ok(())
        }
    }
}

fn run_sweep(file: &Path, out: &Path, jobs: Option<usize>, speed_rule: Option<SpeedRule>) -> anyhow::Result<()> {
    let loaded = swarm_scenario::load(file)?;
    let name = loaded.scenario.scenario.name.clone();
    let setup = SweepSetup::from_scenario(loaded, speed_rule)?;
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let jobs = jobs.unwrap_or_else(|| std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1));
    let runs = setup.points().len();
    eprintln!(
        "sweep {}: {runs} runs ({} agents, speed rule {:?}, R_s = {:.3} m) on {jobs} threads",
        file.display(),
        setup.n,
        setup.speed_rule,
        setup.sensing_radius_m
    );
    let bar = ProgressBar::new(setup.total_steps());
    bar.set_style(
        ProgressStyle::with_template("{elapsed_precise} [{bar:40}] {percent:>3}% of integration steps, eta {eta}")
            .expect("valid template")
            .progress_chars("=> "),
    );
    let t = Instant::now();
    let results = setup.run_all(jobs, &|n| bar.inc(n))?;
    bar.finish_and_clear();
    eprintln!("{runs} runs in {:.1} s", t.elapsed().as_secs_f64());

    sweep::write_csv(&out.join("sweep.csv"), &setup, &results)?;
    let fits = response::fit_all(&results);
    response::write_fit_json(&out.join("fit.json"), &fits)?;
    let rule = format!("{:?}", setup.speed_rule).to_lowercase();
    response::plot(&out.join("response.svg"), &results, &fits, &format!("{name}: ideal model, N = {}, speed rule {rule}", setup.n))?;
    let omegas = results.iter().map(|r| r.point.omega_bar);
    let range = (omegas.clone().fold(f64::INFINITY, f64::min), omegas.fold(0.0, f64::max));
    println!("{}", response::table(&fits, range));
    println!("wrote {}/{{sweep.csv, fit.json, response.svg}}", out.display());
    Ok(())
}
