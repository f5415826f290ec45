//! A run spanning a Slurm allocation (`[hosts] launch = "srun"`): inside `salloc` or a batch
//! script, the orchestrator starts each host's daemon itself, as a job step on one of the
//! allocation's nodes, and stops the steps with the run. The run is then the multi-host run of
//! `docs/tick-protocol.md` ("Beyond one host"), placed by Slurm rather than by hand.

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use anyhow::Context;

use crate::runtime::launch::Children;

/// The Slurm allocation the orchestrator runs in: its job, its nodes, and this node.
#[derive(Debug, Clone, PartialEq)]
pub struct Allocation {
    pub job: String,
    pub nodes: Vec<String>,
    pub this_node: String,
}

impl Allocation {
    /// The allocation of this process, from the variables Slurm sets in `salloc`, `sbatch` and
    /// `srun` (`SLURM_JOB_ID`, `SLURM_JOB_NODELIST`), its node list expanded by `scontrol`.
    pub fn of_this_process() -> anyhow::Result<Self> {
        let job = std::env::var("SLURM_JOB_ID").map_err(|_| {
            anyhow::anyhow!(
                "[hosts] launch = \"srun\": this is not inside a Slurm allocation (no SLURM_JOB_ID): run it in salloc or a batch script (sbatch), or start the hosts by hand (launch = \"manual\")"
            )
        })?;
        let list = std::env::var("SLURM_JOB_NODELIST").or_else(|_| std::env::var("SLURM_NODELIST")).with_context(|| format!("Slurm job {job}: no SLURM_JOB_NODELIST"))?;
        let out = Command::new("scontrol").args(["show", "hostnames", &list]).output().context("cannot run scontrol (Slurm's client tools) to expand the allocation's node list")?;
        anyhow::ensure!(out.status.success(), "scontrol show hostnames {list}: {}", String::from_utf8_lossy(&out.stderr).trim());
        let nodes: Vec<String> = String::from_utf8_lossy(&out.stdout).split_whitespace().map(str::to_owned).collect();
        anyhow::ensure!(!nodes.is_empty(), "Slurm job {job}: its node list {list:?} names no node");
        let this_node = std::env::var("SLURMD_NODENAME").unwrap_or_else(|_| crate::hosts::daemon::machine_name());
        Ok(Self { job, nodes, this_node })
    }

    /// Where each host's daemon goes: the allocation's nodes other than this one, in turn; this
    /// node when the allocation has no other (a one-node allocation, or a test).
    pub fn place(&self, hosts: &[String]) -> Vec<(String, String)> {
        let others: Vec<&String> = self.nodes.iter().filter(|n| **n != self.this_node).collect();
        let nodes = if others.is_empty() { vec![&self.this_node] } else { others };
        hosts.iter().enumerate().map(|(i, h)| (h.clone(), nodes[i % nodes.len()].clone())).collect()
    }

    /// The address the other nodes reach this one at: Slurm's own for it (`NodeAddr`, which its
    /// daemons use), or its name.
    pub fn this_address(&self) -> String {
        let out = Command::new("scontrol").args(["show", "node", &self.this_node, "--oneliner"]).output();
        let addr = out.ok().filter(|o| o.status.success()).and_then(|o| String::from_utf8_lossy(&o.stdout).split_whitespace().find_map(|field| field.strip_prefix("NodeAddr=").map(str::to_owned)));
        addr.filter(|a| !a.is_empty() && a != "(null)").unwrap_or_else(|| self.this_node.clone())
    }
}

/// The endpoint the hosts join at: `[hosts] listen` when it names an address, this node's
/// address (as Slurm has it) when it listens on every interface.
pub fn join_endpoint(listen: &str, allocation: &Allocation) -> anyhow::Result<String> {
    let (addr, port) = swarm_scenario::tcp_endpoint(listen).with_context(|| format!("[hosts] listen {listen:?} is not tcp/ADDR:PORT"))?;
    let unspecified = addr.trim_matches(['[', ']']).parse::<std::net::IpAddr>().is_ok_and(|ip| ip.is_unspecified());
    Ok(if unspecified { format!("tcp/{}:{port}", allocation.this_address()) } else { format!("tcp/{addr}:{port}") })
}

/// The hosts' daemons, each a job step, started for one run and stopped with it.
pub struct Launched {
    children: Children,
    logs: Vec<(String, std::path::PathBuf)>,
}

impl Launched {
    /// Starts, for each `(host, node)`, `srun` of this very orchestrator's `host --join JOIN
    /// --name HOST --once` on `node`, the key in its environment (not on a command line that `ps`
    /// shows), its output in `logs/srun-HOST.log`; the daemon keeps each run's files under
    /// `out/hosts/HOST`. A step may share the allocation's CPUs (`--overlap`): the buoys' own
    /// agents, not the daemons, are the load.
    pub fn start(placed: &[(String, String)], join: &str, key: &str, out: &Path, logs: &Path) -> anyhow::Result<Self> {
        let exe = std::env::current_exe().context("cannot find the orchestrator's own path")?;
        let srun = which("srun").context("[hosts] launch = \"srun\": srun (Slurm's) is not on PATH")?;
        let mut children = Children::default();
        let mut kept = Vec::new();
        for (host, node) in placed {
            let log = logs.join(format!("srun-{host}.log"));
            let host_out = out.join("hosts").join(host);
            let args: Vec<std::ffi::OsString> = [
                "--nodes=1",
                "--ntasks=1",
                "--overlap",
                "--kill-on-bad-exit=1",
                "--quiet",
                &format!("--nodelist={node}"),
                &format!("--job-name=bst-host-{host}"),
                &exe.display().to_string(),
                "host",
                "--join",
                join,
                "--name",
                host,
                "--once",
                "--out",
                &host_out.display().to_string(),
            ]
            .iter()
            .map(std::ffi::OsString::from)
            .collect();
            let args: Vec<&std::ffi::OsStr> = args.iter().map(|a| a.as_os_str()).collect();
            children.spawn_with_env(&format!("srun-{host}"), &srun, &args, &log, &[("BST_HOST_KEY".to_owned(), key.to_owned())])?;
            eprintln!("host {host}: started on node {node} with srun (its log: {})", log.display());
            kept.push((host.clone(), log));
        }
        Ok(Self { children, logs: kept })
    }

    /// A step that has already ended, while the run still needs its host: its host, and why,
    /// with the end of its log (srun's own errors are there: no such node, no resources).
    pub fn ended(&mut self) -> Option<String> {
        let exited = self.children.reap();
        let i = *exited.first()?;
        let (host, log) = &self.logs[i];
        let status = self.children.procs[i].exit.map(|s| s.to_string()).unwrap_or_default();
        let text = std::fs::read_to_string(log).unwrap_or_default();
        let tail: Vec<&str> = text.lines().rev().take(6).collect::<Vec<_>>().into_iter().rev().collect();
        Some(format!("host {host}'s job step ended ({status}) before the run began; {}:\n{}", log.display(), tail.join("\n")))
    }

    /// The end of the run: each daemon, told to stop, serves one run (`--once`) and exits, and
    /// its step with it; up to `patience` for that, then the steps that remain are stopped.
    /// Says which step ended badly.
    pub fn finish(mut self, patience: Duration) {
        let deadline = Instant::now() + patience;
        while self.children.procs.iter().any(|p| p.exit.is_none()) && Instant::now() < deadline {
            self.children.reap();
            std::thread::sleep(Duration::from_millis(20));
        }
        for (p, (host, log)) in self.children.procs.iter().zip(&self.logs) {
            match p.exit {
                Some(status) if status.success() => {}
                Some(status) => eprintln!("warning: host {host}'s job step ended with {status} (its log: {})", log.display()),
                None => eprintln!("warning: host {host}'s job step had not ended {:.0} s after the run: stopped (its log: {})", patience.as_secs_f64(), log.display()),
            }
        }
        self.children.stop_all(Duration::from_secs(10));
    }
}

fn which(program: &str) -> Option<std::path::PathBuf> {
    std::env::var_os("PATH").and_then(|paths| std::env::split_paths(&paths).map(|d| d.join(program)).find(|p| p.is_file()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn allocation(nodes: &[&str], this: &str) -> Allocation {
        Allocation { job: "7".into(), nodes: nodes.iter().map(|n| n.to_string()).collect(), this_node: this.into() }
    }

    #[test]
    fn hosts_go_to_the_other_nodes_in_turn_or_to_this_one_alone() {
        let hosts: Vec<String> = ["a", "b", "c"].iter().map(|h| h.to_string()).collect();
        let placed = allocation(&["n1", "n2", "n3"], "n1").place(&hosts);
        assert_eq!(placed, [("a".into(), "n2".into()), ("b".into(), "n3".into()), ("c".into(), "n2".into())]);
        let alone = allocation(&["n1"], "n1").place(&hosts[..2]);
        assert_eq!(alone, [("a".into(), "n1".into()), ("b".into(), "n1".into())]);
    }

    #[test]
    fn a_named_listen_address_is_joined_as_it_is() {
        let a = allocation(&["n1"], "n1");
        assert_eq!(join_endpoint("tcp/10.1.2.3:7447", &a).unwrap(), "tcp/10.1.2.3:7447");
        assert!(join_endpoint("udp/x", &a).is_err());
    }
}
