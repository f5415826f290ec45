//! `swarm-bench` (also run as `orchestrator bench ...`): the benchmarks, and the tables they print.

use std::path::PathBuf;
use std::time::Instant;

use clap::{Parser, Subcommand};

use swarm_bench as bench;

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
    /// Reading a trial's field logs: `calibrate`'s wall time and peak memory against the logs'
    /// size, beside only decompressing them (logs made here at a field build's rates).
    Logs {
        #[arg(long, default_value_t = 22)]
        buoys: usize,
        /// Hours of trial, each size measured in turn.
        #[arg(long, value_delimiter = ',', default_value = "0.375,1.5,6")]
        hours: Vec<f64>,
        /// Where the logs are made and kept, to be read again by a later measurement (default: a
        /// temporary directory, removed after each size).
        #[arg(long)]
        dir: Option<PathBuf>,
    },
    /// Campaigns: points an hour with `--on local` at each width against one at a time, the
    /// digests at every width compared; with --slurm, the same on a one-node Slurm cluster
    /// started for it (root, slurm-wlm and munge installed): Slurm's overhead a task.
    Campaign {
        /// The campaign (default: campaigns/soak-matrix.toml).
        #[arg(long)]
        file: Option<PathBuf>,
        #[arg(long, value_delimiter = ',', default_value = "1,2,3,4")]
        jobs: Vec<usize>,
        #[arg(long)]
        slurm: bool,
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

/// Benchmarks that print figures.
#[derive(Parser)]
#[command(name = "orchestrator bench", bin_name = "orchestrator bench", about = "Benchmarks that print figures: medians and ratios, never timed assertions")]
struct Args {
    #[command(subcommand)]
    what: BenchWhat,
}

fn main() {
    let args = Args::parse();
    if let Err(e) = bench(args.what) {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

fn bench(what: BenchWhat) -> anyhow::Result<()> {
    match what {
        BenchWhat::Run { buoys, duration, beacon_hz, physical, range_m, repeats } => run(&buoys, duration, beacon_hz, physical, range_m, repeats),
        BenchWhat::Echo { settings, index } => bench::wake::echo(&settings, index),
        BenchWhat::Live { buoys, duration, repeats } => live(&buoys, duration, repeats),
        BenchWhat::Hosts { buoys, hosts, duration, repeats } => over_hosts(buoys, &hosts, duration, repeats),
        BenchWhat::Wake { rounds, repeats } => wake(rounds, repeats),
        BenchWhat::Auth => auth(),
        BenchWhat::Model { sweep } => model(sweep),
        BenchWhat::Logs { buoys, hours, dir } => logs(buoys, &hours, dir),
        BenchWhat::Campaign { file, jobs, slurm } => campaign(file, &jobs, slurm),
    }
}

fn run(buoys: &[usize], duration: f64, beacon_hz: f64, physical: bool, range_m: Option<f64>, repeats: usize) -> anyhow::Result<()> {
    let range_m = match range_m {
        Some(r) if r <= 0.0 => None,
        Some(r) => Some(r),
        None => Some(bench::run::range_for_neighbours(25.0)),
    };
    let model = if physical { "physical" } else { "simple" };
    let range = range_m.map_or_else(|| "unlimited range".to_owned(), |r| format!("range {r:.1} m"));
    println!("emulated swarm, lockstep, control and ticks at 10 Hz, beacons at {beacon_hz} Hz, {model} radio ({range}), every world model on (median of {repeats} runs of {duration} s)");
    let runs = bench::run::emulated(buoys, duration, beacon_hz, physical, range_m, repeats)?;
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
    println!(
        "(agent CPU per tick, each: {}; the radio emulator's wall time per delivery: {})",
        runs.iter().map(|b| format!("{:.0} us at {}", b.cpu.agent_mean * 1e3, b.buoys)).collect::<Vec<_>>().join(", "),
        runs.iter().map(|b| format!("{:.1} us at {}", b.radio_us_per_delivery, b.buoys)).collect::<Vec<_>>().join(", ")
    );
    Ok(())
}

fn live(buoys: &[usize], duration: f64, repeats: usize) -> anyhow::Result<()> {
    let rows = bench::live::live(buoys, duration, repeats)?;
    println!("| buoys | live view | ms a tick | orchestrator CPU ms a tick | viewer messages/s | viewer kB/s |");
    println!("|---:|---|---:|---:|---:|---:|");
    for r in &rows {
        println!("| {} | {} | {:.2} | {:.2} | {:.0} | {:.0} |", r.buoys, r.variant, r.wall_per_tick_ms, r.orchestrator_cpu_ms_per_tick, r.messages_per_s, r.bytes_per_s / 1e3);
    }
    Ok(())
}

fn over_hosts(buoys: usize, hosts: &[usize], duration: f64, repeats: usize) -> anyhow::Result<()> {
    println!("the bridge's round trip over zenoh (TCP on loopback), median of 1000");
    println!("| buoys a host | batch bytes | round trip µs |");
    println!("|---:|---:|---:|");
    for n in [10, 100, 1000] {
        let (bytes, us) = bench::hosts::host_round_trip(n, 1000)?;
        println!("| {n} | {bytes} | {us:.0} |");
    }
    let rows = bench::hosts::hosts(buoys, hosts, duration, repeats)?;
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

fn wake(rounds: usize, repeats: usize) -> anyhow::Result<()> {
    anyhow::ensure!(rounds > 0 && repeats > 0, "--rounds and --repeats must be at least 1");
    println!("wake-up benchmark: a wake-up answered by another, two nodes (median of {repeats} batches of {rounds})");
    let mut figures = Vec::new();
    // In turns, so that a machine that changes speed meets both alike.
    for _ in 0..3 {
        let socket = bench::wake::wake_round_trip::<iceoryx2::service::ipc::Service>("socket", rounds, repeats)?;
        let futex = bench::wake::wake_round_trip::<swarm_link::futex::Service>("futex", rounds, repeats)?;
        figures.push((socket, futex));
    }
    for (socket, futex) in &figures {
        println!("  iceoryx2's event (unix datagram socket) {socket:>7.1} µs   testbed's (futex) {futex:>7.1} µs   ratio {:.2}", socket / futex);
    }
    Ok(())
}

fn auth() -> anyhow::Result<()> {
    let b = bench::auth::auth();
    println!("authentication benchmark (median of 9 batches)");
    for (what, us) in &b.us_per_op {
        println!("  {what:<44} {us:>8.2} µs");
    }
    for (what, plain, sealed) in &b.bytes {
        println!("  {what:<44} {plain:>4} bytes, {sealed:>4} sealed (+{})", sealed - plain);
    }
    Ok(())
}

fn model(sweep: Option<PathBuf>) -> anyhow::Result<()> {
    let b = bench::model::model(&[20, 200]);
    println!("model benchmark (median of 9 batches)");
    for (n, rate) in &b.control_evals_per_s {
        println!("  control law, N = {n:>3}: {:>12.0} agent evaluations/s ({:.0} swarm steps/s)", rate, rate / *n as f64);
    }
    println!("  P_T, N = 20:           {:>12.0} evaluations/s", b.p_t_evals_per_s);
    println!("  P_C, N = 20:           {:>12.0} evaluations/s", b.p_c_evals_per_s);
    if let Some(file) = sweep {
        let t = Instant::now();
        let out = std::env::temp_dir().join(format!("bench-sweep-{}", std::process::id()));
        orchestrator::commands::analysis::run_sweep(&file, &out, None, None)?;
        println!("  full sweep of {}: {:.1} s wall on {} threads", file.display(), t.elapsed().as_secs_f64(), rayon::current_num_threads());
        std::fs::remove_dir_all(&out).ok();
    }
    Ok(())
}

fn logs(buoys: usize, hours: &[f64], dir: Option<PathBuf>) -> anyhow::Result<()> {
    anyhow::ensure!(buoys >= 1 && hours.iter().all(|h| *h > 0.0), "--buoys must be at least 1 and every --hours above 0");
    let keep = dir.is_some();
    let dir = dir.unwrap_or_else(|| std::env::temp_dir().join(format!("bst-bench-logs-{}", std::process::id())));
    let removed = bench::RemovedOnDrop(dir.clone());
    println!("calibrate over a trial's field logs ({buoys} buoys, made at a field build's rates), one process each size");
    println!("| hours | logs, MB | bytes a buoy-second | decompress only, s | calibrate, s | MB/s | vs decompressing | peak memory, MB | memory / logs |");
    println!("|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    let rows = bench::logs::logs(&dir, buoys, hours, keep)?;
    if keep {
        removed.keep();
    }
    for r in rows {
        let mb = r.bytes as f64 / 1e6;
        println!(
            "| {} | {mb:.0} | {:.0} | {:.1} | {:.1} | {:.0} | {:.2}x | {:.0} | {:.3} |",
            r.hours,
            r.bytes as f64 / (r.buoys as f64 * r.hours * 3600.0),
            r.decompress_s,
            r.calibrate_s,
            mb / r.calibrate_s,
            r.calibrate_s / r.decompress_s,
            r.peak_rss_bytes as f64 / 1e6,
            r.peak_rss_bytes as f64 / r.bytes as f64,
        );
    }
    Ok(())
}

fn campaign(file: Option<PathBuf>, jobs: &[usize], slurm: bool) -> anyhow::Result<()> {
    let file = file.unwrap_or_else(|| PathBuf::from("campaigns/soak-matrix.toml"));
    let points = swarm_campaign::file::load(&file)?.points.len();
    let dir = bench::RemovedOnDrop(std::env::temp_dir().join(format!("bst-bench-campaign-{}", std::process::id())));
    std::fs::create_dir_all(&dir.0)?;
    println!("campaign {} ({points} points), on this machine ({} cores):", file.display(), std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1));
    let widths = bench::campaign::widths(&file, jobs, &dir.0)?;
    let one = widths.iter().find(|w| w.jobs == 1).map(|w| w.points_per_hour);
    println!("{:>6} {:>9} {:>12} {:>12} {:>10}", "jobs", "wall s", "points/hour", "against 1", "digests");
    for w in &widths {
        let same = widths[0].digests == w.digests;
        println!(
            "{:>6} {:>9.1} {:>12.0} {:>12} {:>10}",
            w.jobs,
            w.wall_s,
            w.points_per_hour,
            one.map_or_else(|| "-".into(), |o| format!("{:.2}x", w.points_per_hour / o)),
            if same { "same" } else { "DIFFER" }
        );
    }
    if slurm {
        let s = bench::campaign::on_slurm(&file, &dir.0)?;
        let local_one = widths.iter().find(|w| w.jobs == 1).map(|w| w.wall_s);
        println!("on a one-node Slurm cluster, one task at a time: {:.1} s for {points} points ({:.0} points/hour)", s.wall_s, points as f64 / s.wall_s * 3600.0);
        if let Some(l) = local_one {
            println!("  Slurm's overhead a task: {:.2} s (its wall time less the local run's at one job, over {points} points)", (s.wall_s - l) / points as f64);
        }
        println!("  submission to the first task's start: {:.2} s; the last point's end to the collected table: {:.2} s", s.submit_to_first_start_s, s.last_end_to_collected_s);
        println!("  digests: {}", if s.digests == widths[0].digests { "the same as on this machine" } else { "DIFFER from this machine's" });
    }
    Ok(())
}
