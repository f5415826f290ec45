//! Campaigns' throughput: one campaign run with `--on local` at 1, 2, ... points side by side,
//! each into a folder of its own, timed from the outside; points an hour, the ratio to one at a
//! time, and whether every point's digest is the same at every width (runs side by side must not
//! disturb each other's verdicts). With `slurm`, the same campaign on a one-node Slurm cluster
//! started for the measurement: Slurm's own overhead a task (the whole against the local run of
//! one point at a time), from submission to the first task's start, and from the last point's
//! end to the collected table.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Instant, SystemTime};

/// One width's figures.
pub struct Width {
    pub jobs: usize,
    pub wall_s: f64,
    pub points_per_hour: f64,
    pub digests: Vec<String>,
}

/// The digests of results.csv, point by point.
fn digests(out: &Path) -> anyhow::Result<Vec<String>> {
    let text = std::fs::read_to_string(out.join("results.csv"))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    let at = header.iter().position(|h| *h == "truth_digest").ok_or_else(|| anyhow::anyhow!("results.csv has no truth_digest"))?;
    Ok(lines.map(|l| l.split(',').nth(at).unwrap_or_default().to_owned()).collect())
}

fn orchestrator() -> anyhow::Result<PathBuf> {
    orchestrator::runtime::launch::binary("orchestrator")
}

/// The campaign at each width in `jobs`, into `dir`.
pub fn widths(file: &Path, jobs: &[usize], dir: &Path) -> anyhow::Result<Vec<Width>> {
    let c = swarm_campaign::file::load(file)?;
    let mut out = Vec::new();
    for &j in jobs {
        let into = dir.join(format!("jobs-{j}"));
        let t = Instant::now();
        let o = Command::new(orchestrator()?).args(["campaign", "run"]).arg(file).arg("--out").arg(&into).arg("--jobs").arg(j.to_string()).output()?;
        let wall_s = t.elapsed().as_secs_f64();
        let d = digests(&into)?;
        anyhow::ensure!(d.iter().all(|d| d.len() == 64), "the campaign at {j} jobs left points undone: {}", String::from_utf8_lossy(&o.stderr));
        out.push(Width { jobs: j, wall_s, points_per_hour: c.points.len() as f64 / wall_s * 3600.0, digests: d });
        eprintln!("{j} side by side: {wall_s:.1} s");
    }
    Ok(out)
}

/// Slurm's figures for the campaign.
pub struct SlurmFigures {
    pub wall_s: f64,
    pub submit_to_first_start_s: f64,
    pub last_end_to_collected_s: f64,
    pub digests: Vec<String>,
}

fn modified(p: &Path) -> anyhow::Result<SystemTime> {
    Ok(std::fs::metadata(p)?.modified()?)
}

fn since(a: SystemTime, b: SystemTime) -> f64 {
    b.duration_since(a).map_or_else(|e| -e.duration().as_secs_f64(), |d| d.as_secs_f64())
}

/// The campaign on a one-node cluster started in `dir`, one task at a time (`max_running` 1, so
/// that its wall time against the local run at one job is Slurm's overhead alone).
pub fn on_slurm(file: &Path, dir: &Path) -> anyhow::Result<SlurmFigures> {
    let cluster = crate::slurm::Slurm::start(dir).map_err(|e| anyhow::anyhow!("no one-node Slurm cluster: {e}"))?;
    let text = std::fs::read_to_string(file)?;
    let base = file.parent().unwrap_or(Path::new("")).canonicalize()?;
    let c = swarm_campaign::file::load(file)?;
    // The same campaign, its scenario absolute, one task at a time.
    let mut doc: toml::Table = text.parse()?;
    doc.remove("slurm");
    let campaign = doc.get_mut("campaign").and_then(|c| c.as_table_mut()).ok_or_else(|| anyhow::anyhow!("no [campaign]"))?;
    campaign.insert("scenario".into(), toml::Value::String(base.join(&c.file.campaign.scenario).display().to_string()));
    let one_at_a_time = dir.join("one-at-a-time.toml");
    std::fs::write(&one_at_a_time, format!("{}\n[slurm]\ncpus_per_task = 2\nmax_running = 1\n", toml::to_string(&doc)?))?;
    let into = dir.join("on-slurm");
    let submitted = SystemTime::now();
    let t = Instant::now();
    let o = cluster.command(orchestrator()?).args(["campaign", "run"]).arg(&one_at_a_time).arg("--out").arg(&into).args(["--on", "slurm", "--wait"]).output()?;
    let wall_s = t.elapsed().as_secs_f64();
    anyhow::ensure!(o.status.success(), "the campaign on Slurm: {}", String::from_utf8_lossy(&o.stderr));
    let points = c.points.len();
    let starts: Vec<SystemTime> = (0..points).map(|k| modified(&into.join(format!("points/{k:04}/point.json")))).collect::<anyhow::Result<_>>()?;
    let ends: Vec<SystemTime> = (0..points).map(|k| modified(&into.join(format!("points/{k:04}/run/summary.json")))).collect::<anyhow::Result<_>>()?;
    let first_start = starts.iter().min().copied().unwrap_or(submitted);
    let last_end = ends.iter().max().copied().unwrap_or(submitted);
    Ok(SlurmFigures { wall_s, submit_to_first_start_s: since(submitted, first_start), last_end_to_collected_s: since(last_end, modified(&into.join("results.csv"))?), digests: digests(&into)? })
}
