//! A run's output directory: claimed for one run at a time.
//!
//! `orchestrator run` writes into a directory it made itself (it leaves a `.bst-run` file there),
//! or into an empty one, or, with `--force`, into any other but `/`. While a run goes on it holds
//! an exclusive lock on `.bst-run`, which also names its pid: a second run into the same directory
//! is refused at once, naming the holder. The lock is the kernel's (`flock`), so it goes with the
//! process however that ends, SIGKILL included.

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};


/// The marker and lock file of a run's output directory.
pub const MARKER: &str = ".bst-run";

/// The files and directories one run writes; removed before the next run into the same directory
/// so that old logs and new never mix.
const RUN_OUTPUTS: [&str; 4] = ["run.mcap", "summary.json", "logs", "config"];

/// A claimed output directory; the claim ends when this is dropped.
#[derive(Debug)]
pub struct OutDir {
    pub path: PathBuf,
    _lock: File,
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
    Ok(OutDir { path: path.to_owned(), _lock: lock })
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
