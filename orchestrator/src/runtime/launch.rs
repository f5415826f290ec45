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
    anyhow::ensure!(path.exists(), "{} not found: build the workspace's binaries first (cargo build --release --workspace)", path.display());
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
        self.spawn_with_env(name, program, args, log, &[])
    }

    /// As [`Children::spawn`], with extra environment variables for the child.
    pub fn spawn_with_env(&mut self, name: &str, program: &Path, args: &[&std::ffi::OsStr], log: &Path, env: &[(String, String)]) -> anyhow::Result<usize> {
        let out = File::create(log).with_context(|| format!("cannot create {}", log.display()))?;
        let err = out.try_clone()?;
        let mut cmd = Command::new(program);
        cmd.args(args).envs(env.iter().map(|(k, v)| (k, v))).stdin(Stdio::null()).stdout(out).stderr(err);
        // Safety: only async-signal-safe calls between fork and exec.
        unsafe {
            cmd.pre_exec(|| {
                nix::sys::prctl::set_pdeathsig(Signal::SIGTERM).map_err(std::io::Error::from)?;
                // The parent may have died between fork and prctl: then nobody would tell us.
                if nix::unistd::getppid() == Pid::from_raw(1) {
                    return Err(std::io::Error::other("parent gone"));
                }
                nix::unistd::setpgid(Pid::from_raw(0), Pid::from_raw(0)).map_err(std::io::Error::from)?;
                // Its own process group is orphaned when the orchestrator dies; if the child is
                // stopped then (SIGSTOP), the kernel sends it SIGHUP and SIGCONT, and SIGHUP's
                // default would kill it on the spot, leaving its shared memory behind. Ignored
                // (which survives the exec), the child resumes and takes the SIGTERM its
                // parent's death left pending, and shuts down as from any stop request.
                nix::sys::signal::signal(Signal::SIGHUP, nix::sys::signal::SigHandler::SigIgn).map_err(std::io::Error::from)?;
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

/// What one buoy costs this host, measured on the project's machine with `orchestrator run` and
/// `/proc` (`docs/tick-protocol.md`, "Start-up"), with a margin.
pub mod cost {
    /// An agent's own memory: its proportional set size is 3.0 MiB (2.9 MiB of it private) at 200
    /// buoys. Its resident set (16.3 MiB) also counts the 13 MiB of the binary's code that every
    /// agent shares, which the host holds once.
    pub const AGENT_BYTES: u64 = 6 << 20;
    /// An agent's tasks (threads, each taking a pid): 2 measured (zenoh on one worker thread).
    pub const AGENT_TASKS: u64 = 4;
    /// The world's file descriptors per radio node (iceoryx2 ports, their segments and port
    /// tags): 17.2 measured at 200 buoys (3,462 for 201 nodes). Under a hard limit of 20,000 that
    /// allows 1,100 buoys.
    pub const WORLD_FDS_PER_NODE: u64 = 18;
    /// Memory left for the world, the radio emulator, the orchestrator and the rest of the host.
    pub const RESERVE_BYTES: u64 = 1 << 30;
}

/// How many buoys this host can run, by each of its limits.
#[derive(Debug, Clone, Copy)]
pub struct Capacity {
    pub by_memory: u64,
    pub available_bytes: u64,
    pub by_pids: u64,
    pub free_pids: u64,
    pub by_fds: u64,
    pub fd_limit: u64,
}

impl Capacity {
    pub fn of_this_host() -> Self {
        let meminfo = std::fs::read_to_string("/proc/meminfo").unwrap_or_default();
        let available_bytes = meminfo.lines().find_map(|l| l.strip_prefix("MemAvailable:")).and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok()).map_or(u64::MAX, |kib| kib * 1024);
        let read_u64 = |path: &str| std::fs::read_to_string(path).ok().and_then(|t| t.trim().parse::<u64>().ok());
        let pid_max = read_u64("/proc/sys/kernel/pid_max").unwrap_or(u64::MAX);
        let threads_max = read_u64("/proc/sys/kernel/threads-max").unwrap_or(u64::MAX);
        // `/proc/loadavg`: "0.1 0.2 0.3 running/total last-pid".
        let tasks = std::fs::read_to_string("/proc/loadavg").ok().and_then(|t| t.split_whitespace().nth(3).and_then(|f| f.split('/').nth(1)).and_then(|n| n.parse::<u64>().ok())).unwrap_or(0);
        let free_pids = pid_max.min(threads_max).saturating_sub(tasks);
        // The world raises its soft limit to the hard one; a child inherits ours.
        let limits = std::fs::read_to_string("/proc/self/limits").unwrap_or_default();
        let fd_limit = limits.lines().find(|l| l.starts_with("Max open files")).and_then(|l| l.split_whitespace().nth(4)).and_then(|v| v.parse::<u64>().ok()).unwrap_or(u64::MAX);
        Self {
            by_memory: available_bytes.saturating_sub(cost::RESERVE_BYTES) / cost::AGENT_BYTES,
            available_bytes,
            by_pids: free_pids / cost::AGENT_TASKS,
            free_pids,
            by_fds: (fd_limit.saturating_sub(64) / cost::WORLD_FDS_PER_NODE).saturating_sub(1),
            fd_limit,
        }
    }

    pub fn buoys(&self) -> u64 {
        self.by_memory.min(self.by_pids).min(self.by_fds)
    }

    /// An error naming every limit, when `buoys` is more than the host can run.
    pub fn check(&self, buoys: usize) -> anyhow::Result<()> {
        anyhow::ensure!(
            buoys as u64 <= self.buoys(),
            "a fleet of {buoys} buoys is more than this host can run ({} at most): memory allows {} ({} MiB an agent of {:.1} GiB available), \
             processes {} ({} tasks an agent, {} pids free), the world's file descriptors {} ({} a buoy, limit {}); \
             iceoryx2's services are sized from the fleet and set no limit of their own",
            self.buoys(),
            self.by_memory,
            cost::AGENT_BYTES >> 20,
            self.available_bytes as f64 / (1u64 << 30) as f64,
            self.by_pids,
            cost::AGENT_TASKS,
            self.free_pids,
            self.by_fds,
            cost::WORLD_FDS_PER_NODE,
            self.fd_limit,
        );
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_fleet_beyond_every_limit_is_refused_naming_them() {
        let host = Capacity { by_memory: 1400, available_bytes: 23 << 30, by_pids: 4000, free_pids: 32000, by_fds: 800, fd_limit: 20000 };
        assert!(host.check(800).is_ok());
        let e = host.check(100_000).unwrap_err().to_string();
        assert!(e.contains("100000 buoys") && e.contains("(800 at most)") && e.contains("memory allows 1400"), "{e}");
        assert!(e.contains("processes 4000") && e.contains("file descriptors 800"), "{e}");
        // This machine can run the suite's own fleets.
        assert!(Capacity::of_this_host().buoys() >= 22, "{:?}", Capacity::of_this_host());
    }
}
