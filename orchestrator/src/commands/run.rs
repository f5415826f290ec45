//! `orchestrator run FILE`: one emulated experiment, and what it says of it.

use std::path::PathBuf;

use crate::plan::options::{Hardware, RunOptions};
use crate::run::summary::Summary;

#[derive(clap::Args)]
pub(super) struct RunArgs {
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
    hardware: Hardware,
    /// Sets a field of the scenario (its dotted path) for this run, `--set radio.loss=0.1`; the
    /// value is TOML (`0.1`, `"disk"`, `[1.0, 2.0]`). Repeat for more.
    #[arg(long = "set", value_name = "FIELD=VALUE")]
    settings: Vec<swarm_scenario::Override>,
}

pub(super) fn run(args: RunArgs) -> anyhow::Result<()> {
    let RunArgs { file, out, seed, until, realtime, force, record, live, replay_operator, hardware, settings } = args;
    let mut loaded = swarm_scenario::load_with(&file, &settings)?;
    loaded.run_section()?;
    if let Some(replay) = &replay_operator {
        loaded.add_operator(swarm_scenario::operator::load_file(replay)?, replay)?;
    }
    for w in &loaded.warnings {
        eprintln!("warning: {w}");
    }
    let name =
        if loaded.scenario.scenario.name.is_empty() { file.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "run".into()) } else { loaded.scenario.scenario.name.clone() };
    let out = out.unwrap_or_else(|| PathBuf::from("out").join(name));
    let settings = settings.iter().map(ToString::to_string).collect();
    let opts = RunOptions { out: out.clone(), seed, until_s: until, realtime, progress: std::io::IsTerminal::is_terminal(&std::io::stderr()), force, record, live, hardware, settings };
    eprintln!("run {}: {} buoys, output in {}", file.display(), loaded.fleet_size(), out.display());
    let s = crate::run::run(&loaded, &opts)?;
    print_summary(&s, loaded.scenario.trial.as_ref().map_or(0.0, |t| t.course_m));
    println!("wrote {}/{{run.mcap, summary.json, logs/}}", out.display());
    anyhow::ensure!(s.outcome == "completed", "run did not complete: {}", s.outcome);
    for e in &s.expectations {
        let measured = e.measured.map_or_else(|| "never measured".to_owned(), |m| format!("{m:.4}"));
        println!("expect {}: {} (measured {measured})", e.expectation, if e.passed { "passed" } else { "FAILED" });
    }
    let failed: Vec<String> =
        s.expectations.iter().filter(|e| !e.passed).map(|e| format!("{} (measured {})", e.expectation, e.measured.map_or_else(|| "nothing".to_owned(), |m| format!("{m:.4}")))).collect();
    anyhow::ensure!(failed.is_empty(), "{} expectation(s) failed: {}", failed.len(), failed.join("; "));
    Ok(())
}

/// The run's outcome, metrics, radio, speed trial and truth digest, a line each.
fn print_summary(s: &Summary, course_m: f64) {
    println!("{}: {:.1} s simulated in {:.1} s ({:.1}x real time), {} agents, {} failed", s.outcome, s.sim_time_s, s.wall_time_s, s.real_time_factor, s.agents_started, s.agents_failed);
    if s.p_t_mean.is_nan() {
        println!(
            "P_T and P_C means: none, the run ended at {:.1} s, before their window opens at {:.1} s ([run] metrics_from_s, or the mission's start); P_T start {:.3}, end {:.3}; P_C start {:.3}, end {:.3}",
            s.sim_time_s, s.metrics_from_s, s.p_t_start, s.p_t_end, s.p_c_start, s.p_c_end
        );
    } else {
        println!("P_T mean {:.3} (start {:.3}, end {:.3}); P_C mean {:.3} (start {:.3}, end {:.3})", s.p_t_mean, s.p_t_start, s.p_t_end, s.p_c_mean, s.p_c_start, s.p_c_end);
    }
    println!(
        "radio: {} sent ({} relays), {} delivered (mean latency {:.3} s), {} dropped: {}",
        s.radio.messages_sent,
        s.radio.relays_sent,
        s.radio.messages_delivered,
        s.mean_latency_s,
        s.radio.messages_dropped,
        if s.radio.dropped_by_reason.is_empty() { "none".to_owned() } else { s.radio.dropped_by_reason.iter().map(|(k, v)| format!("{v} {k}")).collect::<Vec<_>>().join(", ") }
    );
    if let Some(trial) = &s.trial {
        println!("speed trial, {course_m} m per leg:");
        for (leg, times) in trial.iter().enumerate() {
            for (b, t) in s.buoys.iter().zip(times) {
                let time = t.map_or_else(|| "did not finish".to_owned(), |t| format!("{t:.1} s ({:.2} m/s)", course_m / t));
                println!("  leg {}: {} ({}): {time}", leg + 1, b.node, b.class);
            }
        }
    }
    println!("truth digest {}", s.truth_digest);
}
