//! The commands of the paper's analysis and of degradation studies: `sweep` and `trace` (the
//! ideal model), `degrade` (emulated runs over a radio parameter).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use clap::ValueEnum;
use indicatif::{ProgressBar, ProgressStyle};
use swarm_analysis::response;
use swarm_analysis::sweep::{self, RunPoint, SweepSetup};
use swarm_core::SpeedRule;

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

#[derive(clap::Args)]
pub(super) struct SweepArgs {
    file: PathBuf,
    #[arg(long, default_value = "out/sweep")]
    out: PathBuf,
    /// Worker threads (default: the machine's cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// Override the scenario's [control] speed_rule.
    #[arg(long, value_enum)]
    speed_rule: Option<Rule>,
}

#[derive(clap::Args)]
pub(super) struct TraceArgs {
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
}

#[derive(clap::Args)]
pub(super) struct DegradeArgs {
    file: PathBuf,
    #[arg(long, value_enum)]
    param: crate::degrade::Param,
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
}

pub(super) fn sweep(args: SweepArgs) -> anyhow::Result<()> {
    run_sweep(&args.file, &args.out, args.jobs, args.speed_rule.map(Into::into))
}

pub(super) fn trace(args: TraceArgs) -> anyhow::Result<()> {
    let TraceArgs { file, omega_bar, rho_f, seed, duration, every, speed_rule } = args;
    let setup = SweepSetup::from_scenario(swarm_scenario::load(&file)?, speed_rule.map(Into::into))?;
    let t0 = setup.r0_m / setup.v0_mps;
    println!("t_norm,p_t,p_c");
    for (t, p_t, p_c) in sweep::trace(&setup, RunPoint { omega_bar, rho_f, seed }, duration * t0, every * t0) {
        println!("{:.2},{p_t:.4},{p_c:.4}", t / t0);
    }
    Ok(())
}

pub(super) fn degrade(args: DegradeArgs) -> anyhow::Result<()> {
    let DegradeArgs { file, param, values, seeds, out, until } = args;
    let loaded = super::load(&file)?;
    loaded.run_section()?;
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    let points = crate::degrade::run(&loaded, param, &values, &seeds, &out, until)?;
    crate::degrade::write_csv(&out.join("degrade.csv"), &points)?;
    let name = loaded.scenario.scenario.name.clone();
    crate::degrade::plot(&out.join("degrade.svg"), &points, param, &format!("{name}: performance against {}", param.label()))?;
    println!("{:>10} {:>5} {:>8} {:>8} {:>10} {:>10}", "value", "seed", "P_T", "P_C", "delivery", "latency_s");
    for p in &points {
        let m = &p.summary;
        println!("{:>10} {:>5} {:>8.3} {:>8.3} {:>10.3} {:>10.3}", p.value, p.seed, m.p_t_mean, m.p_c_mean, m.beacon_delivery_ratio, m.mean_latency_s);
    }
    println!("wrote {}/{{degrade.csv, degrade.svg, runs/}}", out.display());
    Ok(())
}

/// The ideal model's sweep of `file`, with a progress bar: `sweep.csv`, `fit.json` and
/// `response.svg` in `out`, and the fits' table printed.
pub fn run_sweep(file: &Path, out: &Path, jobs: Option<usize>, speed_rule: Option<SpeedRule>) -> anyhow::Result<()> {
    let loaded = swarm_scenario::load(file)?;
    let name = loaded.scenario.scenario.name.clone();
    let setup = SweepSetup::from_scenario(loaded, speed_rule)?;
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let jobs = jobs.unwrap_or_else(|| std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1));
    let runs = setup.points().len();
    eprintln!("sweep {}: {runs} runs ({} agents, speed rule {:?}, R_s = {:.3} m) on {jobs} threads", file.display(), setup.n, setup.speed_rule, setup.sensing_radius_m);
    let bar = ProgressBar::new(setup.total_steps());
    bar.set_style(ProgressStyle::with_template("{elapsed_precise} [{bar:40}] {percent:>3}% of integration steps, eta {eta}").expect("valid template").progress_chars("=> "));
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
