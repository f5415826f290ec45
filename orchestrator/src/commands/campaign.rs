//! `orchestrator campaign check|run|status|collect FILE`: many runs as one experiment
//! (`swarm_campaign`), on this machine or a Slurm cluster.

use std::path::{Path, PathBuf};

use swarm_campaign::file::Campaign;
use swarm_campaign::point::State;

#[derive(clap::Args)]
pub(super) struct CampaignArgs {
    #[command(subcommand)]
    command: CampaignCommand,
}

#[derive(clap::Subcommand)]
enum CampaignCommand {
    /// Checks the campaign file and every point's scenario; prints the points.
    Check { file: PathBuf },
    /// Runs every point not done yet, then collects.
    Run {
        file: PathBuf,
        #[command(flatten)]
        out: OutArg,
        /// Where: this machine, or a Slurm cluster (a job array, and a job that collects).
        #[arg(long, value_enum, default_value = "local")]
        on: Engine,
        /// Points side by side with `--on local` (default: 2, the best measured on 2 cores for
        /// trial-sized runs; see docs/performance.md, "Campaigns").
        #[arg(long)]
        jobs: Option<usize>,
        /// With `--on slurm`: wait for the jobs to end, then say how the campaign stands.
        #[arg(long)]
        wait: bool,
    },
    /// How many points are done, failed or not done; with a Slurm submission, its jobs' states.
    Status {
        file: PathBuf,
        #[command(flatten)]
        out: OutArg,
    },
    /// Gathers the points into results.csv, campaign.json (the expectations judged) and plots/.
    Collect {
        file: PathBuf,
        #[command(flatten)]
        out: OutArg,
    },
    /// Runs one point with its tries (a Slurm task's command).
    #[command(hide = true)]
    Point {
        file: PathBuf,
        #[command(flatten)]
        out: OutArg,
        #[arg(long)]
        index: usize,
    },
}

#[derive(clap::Args)]
struct OutArg {
    /// The campaign's folder (default: out/campaign-<name>).
    #[arg(long)]
    out: Option<PathBuf>,
}

#[derive(Clone, Copy, PartialEq, clap::ValueEnum)]
enum Engine {
    Local,
    Slurm,
}

/// Points side by side on this machine when `--jobs` is not given: of 1, 2, 3 and 4 measured on
/// 2 cores (`orchestrator bench campaign`), the best for 22-buoy runs (small ones gain more at 3).
const DEFAULT_JOBS: usize = 2;

fn load(file: &Path, out: OutArg) -> anyhow::Result<(Campaign, PathBuf)> {
    let c = swarm_campaign::file::load(file)?;
    let out = out.out.unwrap_or_else(|| PathBuf::from("out").join(format!("campaign-{}", c.file.campaign.name)));
    Ok((c, std::path::absolute(out)?))
}

pub(super) fn campaign(args: CampaignArgs) -> anyhow::Result<()> {
    let orchestrator = std::env::current_exe()?;
    match args.command {
        CampaignCommand::Check { file } => {
            let c = swarm_campaign::file::load(&file)?;
            println!("{}: ok: {} points of {} ({} axes, {} seeds)", file.display(), c.points.len(), c.scenario.display(), c.file.axis.len(), c.file.campaign.seeds.len().max(1));
            for p in c.points.iter().take(20) {
                println!("  point {:04}: {}", p.index, p.describe());
            }
            if c.points.len() > 20 {
                println!("  ... and {} more", c.points.len() - 20);
            }
            Ok(())
        }
        CampaignCommand::Run { file, out, on, jobs, wait } => {
            let (c, out) = load(&file, out)?;
            std::fs::create_dir_all(&out)?;
            swarm_link::process::catch_termination()?;
            match on {
                Engine::Local => {
                    let ran = swarm_campaign::local::run(&c, &out, &orchestrator, jobs.unwrap_or(DEFAULT_JOBS))?;
                    let report = swarm_campaign::collect::collect(&c, &out)?;
                    print!("{}", swarm_campaign::collect::describe(&report));
                    println!("wrote {}/{{results.csv, campaign.json, plots/}}", out.display());
                    anyhow::ensure!(!ran.interrupted, "stopped: {} of {} points done; `orchestrator campaign run {}` runs the rest", report.done, report.points, file.display());
                    finish(&report)
                }
                Engine::Slurm => {
                    let Some(jobs) = swarm_campaign::slurm::submit(&c, &out, &orchestrator)? else {
                        println!("campaign {}: every point is done", c.file.campaign.name);
                        return Ok(());
                    };
                    println!("submitted: array job {} ({} points), collecting job {} after it", jobs.array, jobs.points.len(), jobs.collect);
                    if !wait {
                        println!("`orchestrator campaign status {}` says how it stands", file.display());
                        return Ok(());
                    }
                    swarm_campaign::slurm::wait(&jobs)?;
                    let report = swarm_campaign::collect::report(&c, &swarm_campaign::collect::rows(&c, &out));
                    print!("{}", swarm_campaign::collect::describe(&report));
                    finish(&report)
                }
            }
        }
        CampaignCommand::Status { file, out } => {
            let (c, out) = load(&file, out)?;
            status(&c, &out)
        }
        CampaignCommand::Collect { file, out } => {
            let (c, out) = load(&file, out)?;
            let report = swarm_campaign::collect::collect(&c, &out)?;
            print!("{}", swarm_campaign::collect::describe(&report));
            println!("wrote {}/{{results.csv, campaign.json, plots/}}", out.display());
            Ok(())
        }
        CampaignCommand::Point { file, out, index } => {
            let (c, out) = load(&file, out)?;
            swarm_link::process::catch_termination()?;
            let done = swarm_campaign::point::run_one(&c, &out, &orchestrator, index)?;
            anyhow::ensure!(done, "point {index:04} failed");
            Ok(())
        }
    }
}

/// Fails where a point failed or an expectation did not hold.
fn finish(report: &swarm_campaign::collect::Report) -> anyhow::Result<()> {
    anyhow::ensure!(report.failed.is_empty(), "{} point(s) failed", report.failed.len());
    let failed = report.expectations.iter().filter(|e| !e.passed).count();
    anyhow::ensure!(failed == 0, "{failed} expectation(s) of the campaign failed");
    Ok(())
}

fn status(c: &Campaign, out: &Path) -> anyhow::Result<()> {
    let states: Vec<State> = c.points.iter().map(|p| p.state(c, out)).collect();
    let done = states.iter().filter(|s| **s == State::Done).count();
    let failed: Vec<(usize, &State)> = states.iter().enumerate().filter(|(_, s)| matches!(s, State::Failed { .. })).collect();
    println!("campaign {}: {} points, {done} done, {} failed, {} not done", c.file.campaign.name, c.points.len(), failed.len(), c.points.len() - done - failed.len());
    for (i, s) in failed {
        if let State::Failed { reason, log } = s {
            println!("  point {i:04} ({}) failed: {reason} (its log: {})", c.points[i].describe(), log.display());
        }
    }
    if let Some(jobs) = swarm_campaign::slurm::jobs(out) {
        match swarm_campaign::slurm::accounted(&jobs) {
            Some(states) if !states.is_empty() => {
                println!("slurm (sacct): array {} and collect {}", jobs.array, jobs.collect);
                for (id, state) in states {
                    println!("  {id} {state}");
                }
            }
            _ => {
                let queued = swarm_campaign::slurm::queued(&jobs)?;
                println!("slurm (squeue): array {} and collect {}: {} queued or running", jobs.array, jobs.collect, queued.len());
                for (id, state) in queued {
                    println!("  {id} {state}");
                }
            }
        }
    }
    Ok(())
}
