//! A real one-node Slurm cluster for a test or a benchmark: Debian's `slurm-wlm` and `munge`, their daemons
//! started in the caller's own directory on ports of its own (so that another suite's cluster on
//! the machine is none of its business), and stopped when it is dropped. Needs root (the
//! daemons run as root, with `ProctrackType=proctrack/linuxproc` and `TaskPlugin=task/none`: no
//! cgroups here); `.ci/run` installs the packages.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// The daemons, and the configuration their clients need (`SLURM_CONF`).
pub struct Slurm {
    pub conf: PathBuf,
    dir: PathBuf,
    daemons: Vec<Child>,
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").and_then(|l| l.local_addr()).map(|a| a.port()).expect("a free port")
}

impl Slurm {
    /// Starts munged, slurmctld and slurmd under `dir`; waits (at most a minute: a start-up
    /// bound, not an outcome) until the node is idle. Err says why there can be no cluster.
    pub fn start(dir: &Path) -> Result<Self, String> {
        for bin in ["munged", "slurmctld", "slurmd", "sbatch", "squeue", "sinfo"] {
            let found = ["/usr/sbin", "/usr/bin", "/sbin", "/bin"].iter().any(|d| Path::new(d).join(bin).exists());
            if !found {
                return Err(format!("{bin} is not installed (apt-get install slurm-wlm munge; .ci/run does)"));
            }
        }
        let root = std::os::unix::fs::MetadataExt::uid(&std::fs::metadata("/proc/self").map_err(|e| e.to_string())?) == 0;
        if !root {
            return Err("the daemons need root".into());
        }
        let dir = dir.join("slurm-cluster");
        for d in ["state", "spool", "log", "munge"] {
            std::fs::create_dir_all(dir.join(d)).map_err(|e| e.to_string())?;
        }
        let host = std::fs::read_to_string("/proc/sys/kernel/hostname").map_err(|e| e.to_string())?.trim().split('.').next().unwrap_or("localhost").to_owned();
        let socket = dir.join("munge/munge.socket");
        let key = dir.join("munge/munge.key");
        std::fs::copy("/etc/munge/munge.key", &key).or_else(|_| std::fs::write(&key, [7u8; 1024]).map(|_| 0)).map_err(|e| e.to_string())?;
        let _ = Command::new("chmod").arg("400").arg(&key).status();
        let _ = Command::new("chmod").arg("700").arg(dir.join("munge")).status();
        let mut daemons = Vec::new();
        let munged = Command::new("munged")
            .args(["--foreground", "--force"])
            .arg(format!("--socket={}", socket.display()))
            .arg(format!("--key-file={}", key.display()))
            .arg(format!("--pid-file={}", dir.join("munge/munged.pid").display()))
            .arg(format!("--seed-file={}", dir.join("munge/seed").display()))
            .arg(format!("--log-file={}", dir.join("log/munged.log").display()))
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .map_err(|e| format!("munged: {e}"))?;
        daemons.push(munged);
        let cpus = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
        // The node's memory as Slurm may hand it out, MB: nine tenths of the machine's.
        let meminfo = std::fs::read_to_string("/proc/meminfo").unwrap_or_default();
        let total_kb: u64 = meminfo.lines().find_map(|l| l.strip_prefix("MemTotal:")).and_then(|v| v.split_whitespace().next()?.parse().ok()).unwrap_or(1 << 20);
        let memory_mb = total_kb / 1024 * 9 / 10;
        let conf = dir.join("slurm.conf");
        let text = format!(
            "ClusterName=bst\nSlurmctldHost={host}(127.0.0.1)\nSlurmctldPort={ctld}\nSlurmdPort={slurmd}\nAuthType=auth/munge\nCredType=cred/munge\nAuthInfo=socket={socket}\n\
             SlurmUser=root\nSlurmdUser=root\nStateSaveLocation={state}\nSlurmdSpoolDir={spool}\nSlurmctldPidFile={dir}/slurmctld.pid\nSlurmdPidFile={dir}/slurmd.pid\n\
             SlurmctldLogFile={dir}/log/slurmctld.log\nSlurmdLogFile={dir}/log/slurmd.log\nProctrackType=proctrack/linuxproc\nTaskPlugin=task/none\nMpiDefault=none\n\
             SchedulerType=sched/backfill\nSelectType=select/cons_tres\nSelectTypeParameters=CR_CPU\nReturnToService=2\nMinJobAge=3600\nAccountingStorageType=accounting_storage/none\n\
             JobCompType=jobcomp/none\nJobAcctGatherType=jobacct_gather/none\nSchedulerParameters=sched_interval=1\nKillWait=5\n\
             NodeName={host} NodeAddr=127.0.0.1 CPUs={cpus} RealMemory={memory_mb} State=UNKNOWN\nPartitionName=debug Nodes={host} Default=YES MaxTime=INFINITE State=UP OverSubscribe=NO\n",
            ctld = free_port(),
            slurmd = free_port(),
            socket = socket.display(),
            state = dir.join("state").display(),
            spool = dir.join("spool").display(),
            dir = dir.display(),
        );
        std::fs::write(&conf, text).map_err(|e| e.to_string())?;
        let mut cluster = Self { conf, dir, daemons };
        cluster.wait_for(|| socket.exists(), "munged's socket")?;
        for (daemon, args) in [("slurmctld", vec!["-D", "-i"]), ("slurmd", vec!["-D"])] {
            let child = Command::new(daemon)
                .args(&args)
                .arg("-f")
                .arg(&cluster.conf)
                .env("SLURM_CONF", &cluster.conf)
                .stdin(Stdio::null())
                .stdout(Stdio::null())
                .stderr(std::fs::File::create(cluster.dir.join(format!("log/{daemon}.stderr"))).map_err(|e| e.to_string())?)
                .spawn()
                .map_err(|e| format!("{daemon}: {e}"))?;
            cluster.daemons.push(child);
        }
        cluster.wait_for(|| cluster.sinfo().is_ok_and(|s| s.trim() == "idle"), "the node to be idle (sinfo)")?;
        Ok(cluster)
    }

    fn wait_for(&self, ready: impl Fn() -> bool, what: &str) -> Result<(), String> {
        let start = Instant::now();
        while start.elapsed() < Duration::from_secs(60) {
            if ready() {
                return Ok(());
            }
            std::thread::sleep(Duration::from_millis(200));
        }
        let logs: String = ["slurmctld.log", "slurmd.log", "slurmctld.stderr", "slurmd.stderr", "munged.log"]
            .iter()
            .map(|f| format!("--- {f}\n{}", std::fs::read_to_string(self.dir.join("log").join(f)).unwrap_or_default().lines().rev().take(8).collect::<Vec<_>>().join("\n")))
            .collect::<Vec<_>>()
            .join("\n");
        Err(format!("no {what} within a minute:\n{logs}"))
    }

    /// The node's state, as `sinfo` says it.
    pub fn sinfo(&self) -> Result<String, String> {
        let o = self.command("sinfo").args(["--noheader", "--format=%T"]).output().map_err(|e| e.to_string())?;
        Ok(String::from_utf8_lossy(&o.stdout).into_owned())
    }

    /// A Slurm client (`sbatch`, `squeue`, `scancel`) or the orchestrator, speaking to this
    /// cluster.
    pub fn command(&self, program: impl AsRef<std::ffi::OsStr>) -> Command {
        let mut c = Command::new(program);
        c.env("SLURM_CONF", &self.conf);
        c
    }
}

impl Drop for Slurm {
    fn drop(&mut self) {
        // Whatever a test left queued first, then the daemons, the last started first.
        let _ = self.command("scancel").args(["--full", "--user=root"]).status();
        for d in self.daemons.iter_mut().rev() {
            let _ = nix::sys::signal::kill(nix::unistd::Pid::from_raw(d.id() as i32), nix::sys::signal::Signal::SIGTERM);
            let deadline = Instant::now() + Duration::from_secs(10);
            while Instant::now() < deadline && matches!(d.try_wait(), Ok(None)) {
                std::thread::sleep(Duration::from_millis(50));
            }
            let _ = d.kill();
            let _ = d.wait();
        }
    }
}
