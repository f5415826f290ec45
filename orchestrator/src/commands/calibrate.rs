//! `orchestrator calibrate LOG... --out DIR` and `orchestrator compare FIELD_LOG... --run RUN`:
//! the loop from the water back into the world.

use std::path::PathBuf;

#[derive(clap::Args)]
pub(super) struct CalibrateArgs {
    /// Field logs (`field/<node>.mcap`), recordings (`run.mcap`) or receivers' NMEA captures.
    #[arg(required = true)]
    logs: Vec<PathBuf>,
    /// The scenario the logs were made under (the trial's plan): its site, its fleet's classes
    /// and its radio's link budget; the battery and the radio are fitted only with it.
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// A still segment named by hand, `NODE:FROM:TO` (seconds on the log's clock): a buoy moored
    /// with its motors running, say. Replaces what is found in that node's log.
    #[arg(long, value_parser = still)]
    still: Vec<(String, f64, f64)>,
    #[arg(long, default_value = "out/calibration")]
    out: PathBuf,
}

fn still(s: &str) -> Result<(String, f64, f64), String> {
    let parts: Vec<&str> = s.rsplitn(3, ':').collect();
    let [to, from, node] = parts[..] else { return Err(format!("{s:?}: expected NODE:FROM:TO, e.g. b3:120:600")) };
    let num = |x: &str| x.parse::<f64>().ok().filter(|v| v.is_finite() && *v >= 0.0).ok_or_else(|| format!("{s:?}: {x:?} is not a time in seconds"));
    if node.is_empty() {
        return Err(format!("{s:?}: no buoy or file named before the first ':' (NODE:FROM:TO, e.g. b3:120:600)"));
    }
    let (from, to) = (num(from)?, num(to)?);
    if to <= from {
        return Err(format!("{s:?}: the segment ends ({to} s) before it starts ({from} s)"));
    }
    Ok((node.to_owned(), from, to))
}

pub(super) fn calibrate(args: CalibrateArgs) -> anyhow::Result<()> {
    let scenario = args.scenario.as_deref().map(super::load).transpose()?;
    let request = swarm_calibrate::Request { logs: &args.logs, scenario: scenario.as_ref(), still: &args.still };
    let (calibration, curves) = swarm_calibrate::calibrate(&request)?;
    swarm_calibrate::write(&args.out, &calibration, &curves, scenario.as_ref())?;
    println!("{} still segments in {} logs", calibration.still_segments.len(), args.logs.len());
    print!("{}", calibration.text());
    let scenario_file = if scenario.is_some() { ", scenario.toml" } else { "" };
    println!("wrote {}/{{calibration.json, fragment.toml{scenario_file}, report.svg}}", args.out.display());
    Ok(())
}

#[derive(clap::Args)]
pub(super) struct CompareArgs {
    /// The trial's field logs (one per buoy).
    #[arg(required = true)]
    field_logs: Vec<PathBuf>,
    /// The emulated run of the same mission (its output directory, holding run.mcap).
    #[arg(long)]
    run: PathBuf,
    /// The scenario both follow (its area and legs).
    #[arg(long)]
    scenario: PathBuf,
    /// The operator's commands on the day (a run's `operator.toml`): their area commands move
    /// the area the metrics are taken over, as they moved the mission.
    #[arg(long)]
    operator: Option<PathBuf>,
    #[arg(long, default_value = "out/compare")]
    out: PathBuf,
}

pub(super) fn compare(args: CompareArgs) -> anyhow::Result<()> {
    let mut scenario = super::load(&args.scenario)?;
    if let Some(file) = &args.operator {
        scenario.add_operator(swarm_scenario::operator::load_file(file)?, file)?;
    }
    let report = swarm_calibrate::compare::compare(&args.field_logs, &args.run.join("run.mcap"), &scenario)?;
    swarm_calibrate::compare::write(&args.out, &report)?;
    print!("{}", report.text());
    println!("wrote {}/{{compare.json, compare.svg}}", args.out.display());
    Ok(())
}
