//! A run's output directory: claimed for one run at a time.
//!
//! `orchestrator run` writes into a directory it made itself (it leaves a `.bst-run` file there),
//! or into an empty one, or, with `--force`, into any other but `/`. While a run goes on it holds
//! an exclusive lock on `.bst-run`, which also names its pid: a second run into the same directory
//! is refused at once, naming the holder. The lock is the kernel's (`flock`), so it goes with the
//! process however that ends, SIGKILL included.
//!
//! A run that ended leaves its `summary.json`; one whose orchestrator died (SIGKILL, the OOM
//! killer, a power cut) leaves the placeholder, `"outcome": "running"`, and a recording cut
//! short. The next run into the directory never writes over those: it moves them into
//! `crashed-N/`, says so, and rewrites their summary as crashed with the time the recording
//! reached ([`Crashed`]); `orchestrator recover` makes the cut recording readable.

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};

/// The marker and lock file of a run's output directory.
pub const MARKER: &str = ".bst-run";

/// The files and directories one run writes; removed before the next run into the same directory
/// so that old logs and new never mix (a crashed run's are kept aside instead).
const RUN_OUTPUTS: [&str; 7] = ["run.mcap", "summary.json", "logs", "config", "operator.toml", "field", "ctl.sock"];

/// A claimed output directory; the claim ends when this is dropped.
#[derive(Debug)]
pub struct OutDir {
    pub path: PathBuf,
    /// The run before this one into the directory, if it crashed: what was kept of it, and where.
    pub crashed: Option<Crashed>,
    _lock: File,
}

/// A run found dead, its outputs kept.
#[derive(Debug, Clone, PartialEq)]
pub struct Crashed {
    /// Its orchestrator's pid, as its marker named it.
    pub pid: String,
    /// Where its outputs are now (`crashed-N/`).
    pub kept: PathBuf,
    /// The simulated time its recording reached, s, if it has one that reads.
    pub reached_s: Option<f64>,
}

impl std::fmt::Display for Crashed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let reached = self.reached_s.map_or_else(|| "before its recording held a whole chunk".to_owned(), |t| format!("at t = {t:.1} s"));
        write!(f, "the run before this one (pid {}) crashed {reached}: its recording, summary and logs are kept in {}", self.pid, self.kept.display())?;
        if self.kept.join("run.mcap").exists() {
            write!(f, " (`orchestrator recover {}` writes a closed, indexed copy of its cut recording)", self.kept.join("run.mcap").display())?;
        }
        Ok(())
    }
}

/// Whether the run whose outputs are in `dir` (its marker's lock free: nobody runs there) died
/// without finishing: its summary still the placeholder (or already told as crashed), or missing
/// beside a recording.
fn died(dir: &Path) -> bool {
    match std::fs::read_to_string(dir.join("summary.json")) {
        Ok(text) => serde_json::from_str::<serde_json::Value>(&text).ok().is_some_and(|v| v["outcome"] == "running" || v["outcome"].as_str().is_some_and(|o| o.starts_with("crashed"))),
        Err(_) => dir.join("run.mcap").exists(),
    }
}

/// The simulated time a (cut) recording reaches: its last whole chunk's last message, s.
pub fn reached_s(recording: &Path) -> Option<f64> {
    let file = std::io::BufReader::with_capacity(1 << 20, File::open(recording).ok()?);
    let ending = swarm_record::stream::stream(file, &|_| false, &mut |_| Ok(())).ok()?;
    (ending.messages > 0).then(|| ending.last_t_ns as f64 / 1e9)
}

/// Moves a dead run's outputs out of `dir` into the first free `crashed-N/`, and rewrites their
/// summary as crashed with what its recording reached.
fn keep_crashed(dir: &Path, pid: &str) -> Result<Crashed, ClaimError> {
    let kept = (1..).map(|n| dir.join(format!("crashed-{n}"))).find(|p| !p.exists()).expect("a free name");
    std::fs::create_dir(&kept).map_err(io(&kept))?;
    for name in RUN_OUTPUTS {
        let from = dir.join(name);
        if name == "ctl.sock" {
            let _ = std::fs::remove_file(&from);
            continue;
        }
        match std::fs::rename(&from, kept.join(name)) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => return Err(io(&from)(e)),
            _ => {}
        }
    }
    let reached = reached_s(&kept.join("run.mcap"));
    let crashed = Crashed { pid: pid.to_owned(), kept: kept.clone(), reached_s: reached };
    let outcome = match reached {
        Some(t) => format!("crashed: the orchestrator (pid {pid}) stopped without finishing, at t = {t:.1} s (the recording's last whole chunk); its recording is cut"),
        None => format!("crashed: the orchestrator (pid {pid}) stopped without finishing, before its recording held a whole chunk"),
    };
    let summary = serde_json::json!({ "outcome": outcome, "reached_s": reached, "pid": pid });
    std::fs::write(kept.join("summary.json"), summary.to_string() + "\n").map_err(io(&kept))?;
    Ok(crashed)
}

/// What `dir` holds, for a command other than `run` that finds it (`ctl`, `compare`): a run going
/// on (its pid), one that ended, or one that crashed (its summary then rewritten as crashed, in
/// place, with the time its recording reached).
pub fn state(dir: &Path) -> RunState {
    let marker = dir.join(MARKER);
    let Ok(mut lock) = OpenOptions::new().read(true).write(true).open(&marker) else { return RunState::NoRun };
    let mut pid = String::new();
    let _ = lock.read_to_string(&mut pid);
    let pid = pid.trim().to_owned();
    match lock.try_lock() {
        Err(std::fs::TryLockError::WouldBlock) => RunState::Running { pid },
        Err(std::fs::TryLockError::Error(_)) => RunState::NoRun,
        Ok(()) if died(dir) => {
            let reached = reached_s(&dir.join("run.mcap"));
            let outcome = format!(
                "crashed: the orchestrator (pid {pid}) stopped without finishing, at t = {} (the recording's last whole chunk)",
                reached.map_or_else(|| "an unknown time".to_owned(), |t| format!("{t:.1} s"))
            );
            let _ = std::fs::write(dir.join("summary.json"), serde_json::json!({ "outcome": outcome, "reached_s": reached, "pid": pid }).to_string() + "\n");
            RunState::Crashed { pid, reached_s: reached }
        }
        Ok(()) => RunState::Ended,
    }
}

/// See [`state`].
#[derive(Debug, Clone, PartialEq)]
pub enum RunState {
    NoRun,
    Running { pid: String },
    Ended,
    Crashed { pid: String, reached_s: Option<f64> },
}

#[derive(Debug, thiserror::Error)]
pub enum ClaimError {
    #[error("{0}: refusing to write a run into the root directory")]
    Root(PathBuf),
    #[error("{path} is in use by another run (pid {pid})")]
    InUse { path: PathBuf, pid: String },
    #[error("{0} is not empty and was not made by `orchestrator run`; give an empty or new directory, or --force to write into it anyway")]
    Foreign(PathBuf),
    /// The OS's reason follows, as the error's source (`{:#}` prints it once).
    #[error("cannot use {path} for the run")]
    Io { path: PathBuf, source: std::io::Error },
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> ClaimError + '_ {
    move |source| ClaimError::Io { path: path.to_owned(), source }
}

/// Claims `path` for a run: creates it if needed, refuses `/`, a directory another run holds, and
/// (unless `force`) a non-empty directory that no run made. Clears the previous run's outputs.
pub fn claim(path: &Path, force: bool) -> Result<OutDir, ClaimError> {
    std::fs::create_dir_all(path).map_err(io(path))?;
    let canonical = path.canonicalize().map_err(io(path))?;
    if canonical == Path::new("/") {
        return Err(ClaimError::Root(path.to_owned()));
    }
    let marker = canonical.join(MARKER);
    let ours = marker.exists();
    let empty = std::fs::read_dir(&canonical).map_err(io(path))?.next().is_none();
    if !ours && !empty && !force {
        return Err(ClaimError::Foreign(path.to_owned()));
    }
    let mut lock = OpenOptions::new().read(true).write(true).create(true).truncate(false).open(&marker).map_err(io(&marker))?;
    match lock.try_lock() {
        Ok(()) => {}
        Err(std::fs::TryLockError::WouldBlock) => {
            let mut pid = String::new();
            let _ = lock.read_to_string(&mut pid);
            let pid = pid.trim().to_owned();
            return Err(ClaimError::InUse { path: path.to_owned(), pid: if pid.is_empty() { "unknown".into() } else { pid } });
        }
        Err(std::fs::TryLockError::Error(e)) => return Err(io(&marker)(e)),
    }
    let mut previous_pid = String::new();
    let _ = lock.read_to_string(&mut previous_pid);
    let crashed = if ours && died(&canonical) { Some(keep_crashed(&canonical, previous_pid.trim())?) } else { None };
    lock.set_len(0).map_err(io(&marker))?;
    lock.rewind().map_err(io(&marker))?;
    writeln!(lock, "{}", std::process::id()).map_err(io(&marker))?;
    if ours {
        for name in RUN_OUTPUTS {
            let p = canonical.join(name);
            let removed = if p.is_dir() { std::fs::remove_dir_all(&p) } else { std::fs::remove_file(&p) };
            match removed {
                Err(e) if e.kind() != std::io::ErrorKind::NotFound => return Err(io(&p)(e)),
                _ => {}
            }
        }
    }
    Ok(OutDir { path: path.to_owned(), crashed, _lock: lock })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("bst-unit-outdir-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        dir
    }

    #[test]
    fn a_second_claim_is_refused_with_the_holders_pid_until_the_first_ends() {
        let dir = scratch("lock");
        let first = claim(&dir, false).unwrap();
        let err = claim(&dir, false).unwrap_err();
        assert!(matches!(&err, ClaimError::InUse { pid, .. } if *pid == std::process::id().to_string()), "{err}");
        drop(first);
        let again = claim(&dir, false).expect("free once the first run is over");
        drop(again);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_foreign_directory_needs_force_and_root_never_does() {
        let dir = scratch("foreign");
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("thesis.tex"), "precious").unwrap();
        assert!(matches!(claim(&dir, false), Err(ClaimError::Foreign(_))));
        let forced = claim(&dir, true).unwrap();
        drop(forced);
        assert_eq!(std::fs::read_to_string(dir.join("thesis.tex")).unwrap(), "precious", "only a run's own outputs are cleared");
        assert!(matches!(claim(Path::new("/"), true), Err(ClaimError::Root(_))));
        assert!(matches!(claim(Path::new("/tmp/.."), true), Err(ClaimError::Root(_))));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_crashed_runs_outputs_are_kept_aside_and_told_as_crashed_never_written_over() {
        let dir = scratch("crashed");
        drop(claim(&dir, false).unwrap());
        // What a run killed with SIGKILL leaves: the placeholder summary, logs, a recording.
        std::fs::write(dir.join("summary.json"), "{\"outcome\": \"running\"}\n          ").unwrap();
        std::fs::write(dir.join("run.mcap"), b"\x89MCAP0\r\nsome chunks").unwrap();
        std::fs::create_dir_all(dir.join("logs")).unwrap();
        std::fs::write(dir.join("logs/world.log"), "the world's").unwrap();
        std::fs::write(dir.join("ctl.sock"), "").unwrap();
        assert!(matches!(state(&dir), RunState::Crashed { reached_s: None, .. }), "{:?}", state(&dir));
        std::fs::write(dir.join("summary.json"), "{\"outcome\": \"running\"}\n").unwrap();
        let next = claim(&dir, false).unwrap();
        let crashed = next.crashed.clone().expect("the crash is found");
        assert_eq!(crashed.kept, dir.canonicalize().unwrap().join("crashed-1"));
        assert_eq!(std::fs::read(crashed.kept.join("run.mcap")).unwrap(), b"\x89MCAP0\r\nsome chunks");
        assert_eq!(std::fs::read_to_string(crashed.kept.join("logs/world.log")).unwrap(), "the world's");
        let told: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(crashed.kept.join("summary.json")).unwrap()).unwrap();
        assert!(told["outcome"].as_str().unwrap().starts_with("crashed: the orchestrator (pid "), "{told}");
        assert!(!dir.join("run.mcap").exists() && !dir.join("ctl.sock").exists() && !dir.join("summary.json").exists());
        assert!(crashed.to_string().contains("crashed-1"), "{crashed}");
        // While a run goes on, it is running; once it ended with a summary, it ended.
        assert!(matches!(state(&dir), RunState::Running { .. }));
        drop(next);
        std::fs::write(dir.join("summary.json"), "{\"outcome\": \"completed\"}").unwrap();
        assert_eq!(state(&dir), RunState::Ended);
        // A second crash goes beside the first.
        std::fs::write(dir.join("summary.json"), "{\"outcome\": \"running\"}").unwrap();
        assert_eq!(claim(&dir, false).unwrap().crashed.unwrap().kept.file_name().unwrap(), "crashed-2");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_previous_runs_outputs_are_cleared_and_nothing_else() {
        let dir = scratch("rerun");
        drop(claim(&dir, false).unwrap());
        std::fs::create_dir_all(dir.join("logs")).unwrap();
        std::fs::write(dir.join("logs/b0.log"), "old").unwrap();
        std::fs::write(dir.join("summary.json"), "{}").unwrap();
        std::fs::write(dir.join("notes.txt"), "mine").unwrap();
        drop(claim(&dir, false).unwrap());
        assert!(!dir.join("logs").exists() && !dir.join("summary.json").exists());
        assert!(dir.join("notes.txt").exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
