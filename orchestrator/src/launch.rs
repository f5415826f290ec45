//! Starting, watching and stopping the run's processes.
//!
//! Every child gets `PR_SET_PDEATHSIG = SIGTERM`, so that it is told to stop even when the
//! orchestrator is killed with SIGKILL, and its own process group, so that a Ctrl-C at the terminal
//! reaches only the orchestrator, which then stops the children in order. A [`Children`] value
//! stops whatever it still holds when dropped: on success, on error, on panic.

use std::fs::File;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use anyhow::Context;
use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;

/// The directory of the testbed's binaries: the orchestrator's own.
pub fn bin_dir() -> anyhow::Result<PathBuf> {
    let exe = std::env::current_exe().context("cannot find the orchestrator's own path")?;
    Ok(exe.parent().context("the orchestrator has no directory")?.to_owned())
}

pub fn binary(name: &str) -> anyhow::Result<PathBuf> {
    let path = bin_dir()?.join(name);
    anyhow::ensure!(
        path.exists(),
        "{} not found: build the workspace's binaries first (cargo build --release --workspace)",
        path.display()
    );
    Ok(path)
}

pub struct Proc {
    pub name: String,
    child: Child,
    pub exit: Option<ExitStatus>,
}

impl Proc {
    pub fn pid(&self) -> u32 {
        self.child.id()
    }
}

#[derive(Default)]
pub struct Children {
    pub procs: Vec<Proc>,
}

impl Children {
    /// Starts `program args` with its output in `log`.
    pub fn spawn(&mut self, name: &str, program: &Path, args: &[&std::ffi::OsStr], log: &Path) -> anyhow::Result<usize> {
        let out = File::create(log).with_context(|| format!("cannot create {}", log.display()))?;
        let err = out.try_clone()?;
        let mut cmd = Command::new(program);
        cmd.args(args).stdin(Stdio::null()).stdout(out).stderr(err);
        // Safety: only async-signal-safe calls between fork and exec.
        unsafe {
            cmd.pre_exec(|| {
                nix::sys::prctl::set_pdeathsig(Signal::SIGTERM).map_err(std::io::Error::from)?;
                // The parent may have died between fork and prctl: then nobody would tell us.
                if nix::unistd::getppid() == Pid::from_raw(1) {
                    return Err(std::io::Error::other("parent gone"));
                }
                nix::unistd::setpgid(Pid::from_raw(0), Pid::from_raw(0)).map_err(std::io::Error::from)?;
                Ok(())
            });
        }
        let child = cmd.spawn().with_context(|| format!("cannot start {}", program.display()))?;
        self.procs.push(Proc { name: name.to_owned(), child, exit: None });
        Ok(self.procs.len() - 1)
    }

    /// Indices of the processes that have exited since the last call.
    pub fn reap(&mut self) -> Vec<usize> {
        let mut exited = Vec::new();
        for (i, p) in self.procs.iter_mut().enumerate() {
            if p.exit.is_none()
                && let Ok(Some(status)) = p.child.try_wait()
            {
                p.exit = Some(status);
                exited.push(i);
            }
        }
        exited
    }

    /// SIGTERM to every process still running (and SIGCONT, so that a stopped one wakes to see
    /// it and cleans up after itself), then SIGKILL to those that outlive `patience`.
    pub fn stop_all(&mut self, patience: Duration) {
        for p in self.procs.iter().filter(|p| p.exit.is_none()) {
            let pid = Pid::from_raw(p.child.id() as i32);
            let _ = kill(pid, Signal::SIGTERM);
            let _ = kill(pid, Signal::SIGCONT);
        }
        let deadline = Instant::now() + patience;
        while self.procs.iter().any(|p| p.exit.is_none()) && Instant::now() < deadline {
            self.reap();
            std::thread::sleep(Duration::from_millis(10));
        }
        for p in self.procs.iter_mut().filter(|p| p.exit.is_none()) {
            let _ = p.child.kill();
            p.exit = p.child.wait().ok();
        }
    }
}

impl Drop for Children {
    fn drop(&mut self) {
        self.stop_all(Duration::from_secs(5));
    }
}
