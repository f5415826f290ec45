//! The command line: `orchestrator <command>`, each command's arguments and what it prints, in a
//! file of its own. `main.rs` calls [`main`].

pub mod analysis;
mod calibrate;
mod campaign;
mod ctl;
mod host;
mod preflight;
mod run;

use std::path::PathBuf;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(version, about = "Runs buoy-swarm scenarios end to end")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Ideal-model frequency sweep: writes sweep.csv, fit.json and response.svg to DIR.
    Sweep(analysis::SweepArgs),
    /// P_T and P_C of one ideal run over time, from its start: how long a configuration settles.
    Trace(analysis::TraceArgs),
    /// One emulated experiment: world, radio emulator and one agent process per buoy.
    Run(run::RunArgs),
    /// Offers this machine to runs over several hosts: waits for the orchestrator at ENDPOINT
    /// (its scenario's `[hosts] listen`, as this machine reaches it), then starts, supervises
    /// and bridges the buoys it is given; a run that names this host by NAME uses it.
    Host(host::HostArgs),
    /// Commands a running run (RUN: its output directory), as the operator would on the day.
    Ctl(ctl::CtlArgs),
    /// Degradation report: one scenario over a range of a radio parameter; writes degrade.csv and
    /// degrade.svg (P_T, P_C and beacon delivery ratio against the parameter).
    Degrade(analysis::DegradeArgs),
    /// Parses and validates scenario files.
    Check { files: Vec<PathBuf> },
    /// Before the trial: whether the fleet will work on its site (water, endurance, transit,
    /// radio); writes preflight.svg and preflight.json to DIR and exits non-zero if not.
    Preflight(preflight::PreflightArgs),
    /// Fits the world's models to logs (field logs, recordings, receivers' NMEA captures): writes
    /// calibration.json, fragment.toml, scenario.toml (with --scenario) and report.svg to DIR.
    Calibrate(calibrate::CalibrateArgs),
    /// Sets a trial's field logs beside the emulated run of the same mission: P_T and P_C over
    /// time, tracks and delivery ratio; writes compare.json and compare.svg to DIR.
    Compare(calibrate::CompareArgs),
    /// A closed, indexed copy of a recording or field log that was cut short (a killed run's, a
    /// pulled card's): every whole chunk of it, which every reader then opens.
    Recover {
        file: PathBuf,
        /// The copy (default: FILE with `.recovered.mcap` for `.mcap`).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Many runs as one experiment: a campaign file's points (a base scenario's fields over axes
    /// and seeds) checked, run on this machine or a Slurm cluster, followed and gathered.
    Campaign(campaign::CampaignArgs),
    /// Benchmarks that print figures (the `swarm-bench` binary beside this one; `orchestrator
    /// bench --help` lists them).
    #[command(disable_help_flag = true)]
    Bench {
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<std::ffi::OsString>,
    },
}

/// Parses the command line and carries the command out; an error ends the process with 1.
pub fn main() {
    // Before any thread: what the host can run is judged on the raised limits, which every
    // process of the run inherits.
    swarm_link::process::raise_fd_limit();
    if let Err(e) = dispatch(Cli::parse()) {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

fn dispatch(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Sweep(args) => analysis::sweep(args),
        Command::Trace(args) => analysis::trace(args),
        Command::Run(args) => run::run(args),
        Command::Host(args) => host::host(args),
        Command::Ctl(args) => ctl::ctl(args),
        Command::Degrade(args) => analysis::degrade(args),
        Command::Check { files } => check(&files),
        Command::Preflight(args) => preflight::preflight(args),
        Command::Calibrate(args) => calibrate::calibrate(args),
        Command::Compare(args) => calibrate::compare(args),
        Command::Recover { file, out } => recover(&file, out),
        Command::Campaign(args) => campaign::campaign(args),
        Command::Bench { args } => bench(&args),
    }
}

fn recover(file: &std::path::Path, out: Option<PathBuf>) -> anyhow::Result<()> {
    use anyhow::Context;
    let out = out.unwrap_or_else(|| file.with_extension("recovered.mcap"));
    anyhow::ensure!(out != file, "{}: the copy must go elsewhere than the file it recovers", out.display());
    let meta = std::fs::metadata(file).with_context(|| format!("{}: cannot read it", file.display()))?;
    anyhow::ensure!(meta.is_file(), "{}: not a regular file ({})", file.display(), swarm_scenario::file_kind(&meta));
    let input = std::io::BufReader::with_capacity(1 << 20, std::fs::File::open(file).with_context(|| format!("{}: cannot read it", file.display()))?);
    let output = std::io::BufWriter::new(std::fs::File::create(&out).with_context(|| format!("cannot create {}", out.display()))?);
    let recovered = swarm_record::recover(input, output).with_context(|| format!("{}", file.display()));
    let (r, output) = match recovered {
        Ok(done) => done,
        Err(e) => {
            let _ = std::fs::remove_file(&out);
            return Err(e);
        }
    };
    output.into_inner().map_err(|e| e.into_error()).and_then(|f| f.sync_all()).with_context(|| format!("cannot write {}", out.display()))?;
    let how = r.cut.as_deref().unwrap_or("closed: copied whole");
    println!("{}: {how}", file.display());
    println!("wrote {}: {} messages on {} channels, {} metadata records, to t = {:.1} s; closed and indexed", out.display(), r.messages, r.channels, r.metadata, r.reached_ns as f64 / 1e9);
    Ok(())
}

/// Loads a scenario, saying its warnings.
fn load(file: &std::path::Path) -> anyhow::Result<swarm_scenario::Loaded> {
    let loaded = swarm_scenario::load(file)?;
    for w in &loaded.warnings {
        eprintln!("warning: {w}");
    }
    Ok(loaded)
}

fn check(files: &[PathBuf]) -> anyhow::Result<()> {
    for f in files {
        load(f)?;
        println!("{}: ok", f.display());
    }
    Ok(())
}

/// `orchestrator bench ARGS`: the `swarm-bench` binary, which holds the benchmarks apart from the
/// shipped command line's code, run with `ARGS` in this process's place.
fn bench(args: &[std::ffi::OsString]) -> anyhow::Result<()> {
    use std::os::unix::process::CommandExt;
    let binary = crate::runtime::launch::binary("swarm-bench")?;
    let e = std::process::Command::new(&binary).args(args).exec();
    Err(anyhow::anyhow!("{}: {e}", binary.display()))
}
