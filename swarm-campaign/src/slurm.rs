//! `--on slurm`: the points not done yet as one job array (a task a point, at most
//! `[slurm] max_running` at once, each asking what `[slurm]` states), and a job that collects
//! once the array has ended, however it ended (`afterany`). Each task is `orchestrator campaign
//! point`: the same run, with the same tries, as `--on local` makes, so the digests are the same.
//! What Slurm says of the jobs comes from its own tools (`squeue`, `sacct` where accounting is
//! kept). A task cancelled (`scancel`) leaves its point's run interrupted, and a later `run`
//! submits what is not done.

use std::fmt::Write as _;
use std::path::Path;
use std::process::Command;

use crate::file::Campaign;
use crate::point::State;

/// The jobs of a submission, kept in `slurm/jobs.json`.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Jobs {
    pub array: String,
    pub collect: String,
    /// The points the array runs, by task id.
    pub points: Vec<usize>,
}

/// `0-3,7,9-10`: Slurm's array ranges of sorted indices.
pub fn ranges(indices: &[usize]) -> String {
    let mut out: Vec<String> = Vec::new();
    let mut k = 0;
    while k < indices.len() {
        let start = indices[k];
        while k + 1 < indices.len() && indices[k + 1] == indices[k] + 1 {
            k += 1;
        }
        out.push(if indices[k] == start { start.to_string() } else { format!("{start}-{}", indices[k]) });
        k += 1;
    }
    out.join(",")
}

fn quote(p: &Path) -> String {
    format!("'{}'", p.display().to_string().replace('\'', r"'\''"))
}

/// The array's batch script: a task runs the point its array index names.
pub fn array_script(c: &Campaign, out: &Path, orchestrator: &Path, points: &[usize]) -> String {
    let s = &c.file.slurm;
    let mut t = String::from("#!/bin/sh\n");
    let _ = writeln!(t, "# Campaign {}: a task a point, written by `orchestrator campaign run --on slurm`.", c.file.campaign.name);
    let _ = writeln!(t, "#SBATCH --job-name=bst-{}", c.file.campaign.name);
    let _ = writeln!(t, "#SBATCH --array={}%{}", ranges(points), s.max_running);
    let _ = writeln!(t, "#SBATCH --cpus-per-task={}", s.cpus_per_task);
    let _ = writeln!(t, "#SBATCH --mem={}M", s.mem_mb);
    let _ = writeln!(t, "#SBATCH --time={}", s.time_limit);
    let _ = writeln!(t, "#SBATCH --output={}", out.join("slurm").join("task-%a.out").display());
    if let Some(p) = &s.partition {
        let _ = writeln!(t, "#SBATCH --partition={p}");
    }
    let _ = writeln!(t, "exec {} campaign point {} --out {} --index \"$SLURM_ARRAY_TASK_ID\"", quote(orchestrator), quote(&std::path::absolute(&c.path).unwrap_or_default()), quote(out));
    t
}

fn run(cmd: &mut Command) -> anyhow::Result<String> {
    let shown = format!("{cmd:?}");
    let o = cmd.output().map_err(|e| anyhow::anyhow!("{shown}: {e} (is Slurm installed, and SLURM_CONF set if its configuration is not in /etc/slurm?)"))?;
    anyhow::ensure!(o.status.success(), "{shown}: {}", String::from_utf8_lossy(&o.stderr).trim());
    Ok(String::from_utf8_lossy(&o.stdout).trim().to_owned())
}

/// Submits the points not done as an array, and the collecting job after it.
pub fn submit(c: &Campaign, out: &Path, orchestrator: &Path) -> anyhow::Result<Option<Jobs>> {
    let points: Vec<usize> = c.points.iter().filter(|p| p.state(c, out) != State::Done).map(|p| p.index).collect();
    if points.is_empty() {
        return Ok(None);
    }
    let dir = out.join("slurm");
    std::fs::create_dir_all(&dir)?;
    let script = dir.join("array.sh");
    std::fs::write(&script, array_script(c, out, orchestrator, &points))?;
    let array = run(Command::new("sbatch").arg("--parsable").arg(&script))?;
    let array = array.split(';').next().unwrap_or_default().to_owned();
    let collect_cmd = format!("{} campaign collect {} --out {}", quote(orchestrator), quote(&std::path::absolute(&c.path)?), quote(out));
    let mut sb = Command::new("sbatch");
    sb.arg("--parsable")
        .arg(format!("--dependency=afterany:{array}"))
        .arg(format!("--job-name=bst-{}-collect", c.file.campaign.name))
        .arg(format!("--output={}", dir.join("collect.out").display()))
        .arg("--cpus-per-task=1")
        .arg(format!("--time={}", c.file.slurm.time_limit));
    if let Some(p) = &c.file.slurm.partition {
        sb.arg(format!("--partition={p}"));
    }
    let collect = run(sb.arg(format!("--wrap={collect_cmd}")))?.split(';').next().unwrap_or_default().to_owned();
    let jobs = Jobs { array, collect, points };
    std::fs::write(dir.join("jobs.json"), serde_json::to_string_pretty(&jobs)?)?;
    Ok(Some(jobs))
}

pub fn jobs(out: &Path) -> Option<Jobs> {
    crate::point::read_json(&out.join("slurm").join("jobs.json"))
}

/// Each job and task of the submission Slurm still lists, and its state (`squeue`).
pub fn queued(jobs: &Jobs) -> anyhow::Result<Vec<(String, String)>> {
    let listed = run(Command::new("squeue").args(["--noheader", "--array", "--format=%i %T", "--jobs"]).arg(format!("{},{}", jobs.array, jobs.collect)))?;
    Ok(listed.lines().filter_map(|l| l.split_once(' ')).map(|(id, state)| (id.to_owned(), state.to_owned())).collect())
}

/// What accounting says of every task, where the cluster keeps it (`sacct`); none otherwise.
pub fn accounted(jobs: &Jobs) -> Option<Vec<(String, String)>> {
    let listed = run(Command::new("sacct").args(["--noheader", "--parsable2", "--format=JobID,State", "--jobs"]).arg(format!("{},{}", jobs.array, jobs.collect))).ok()?;
    Some(listed.lines().filter_map(|l| l.split_once('|')).filter(|(id, _)| !id.contains('.')).map(|(id, s)| (id.to_owned(), s.to_owned())).collect())
}

/// Waits until Slurm lists none of the submission's jobs.
pub fn wait(jobs: &Jobs) -> anyhow::Result<()> {
    let mut last = String::new();
    loop {
        let q = queued(jobs)?;
        if q.is_empty() {
            return Ok(());
        }
        let running = q.iter().filter(|(_, s)| s == "RUNNING").count();
        let now = format!("{} job(s) and task(s) queued, {running} running", q.len());
        if now != last {
            eprintln!("slurm: {now}");
            last = now;
        }
        if swarm_link::process::termination_requested() {
            anyhow::bail!("stopped waiting; the jobs go on (scancel {} {} stops them)", jobs.array, jobs.collect);
        }
        std::thread::sleep(std::time::Duration::from_secs(1));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn indices_become_slurm_s_ranges() {
        assert_eq!(ranges(&[0, 1, 2, 3, 7, 9, 10]), "0-3,7,9-10");
        assert_eq!(ranges(&[5]), "5");
        assert_eq!(ranges(&[]), "");
    }
}
