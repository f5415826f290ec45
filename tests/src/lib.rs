//! Harness for the end-to-end tests: runs the real `orchestrator` binary (which starts the real
//! `world`, `radio-emu` and `agent` binaries) on a scenario in a fresh directory, with a watchdog
//! that kills it if it hangs, and reads back what it wrote.
//!
//! Every process a test starts is stopped when the test ends, pass or fail: [`Orchestrator`]
//! stops its whole process tree on drop (SIGCONT first, for stopped ones), and the orchestrator's
//! children die with it (they get SIGTERM on their parent's death). Shared memory is checked for
//! the files of this test's own runs (each run's files are named for it), new since a snapshot
//! each [`TestDir`] takes when it is made: what another run on the machine holds, or an earlier
//! failed test left, cannot fail this one.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use anyhow::Context;
use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;
use swarm_bench::slurm::Slurm;

/// The directory of the workspace's binaries, built in the same profile as this test.
pub fn bin_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    // target/<profile>/deps/<test> -> target/<profile>
    exe.parent().and_then(Path::parent).expect("target directory").to_owned()
}

pub fn binary(name: &str) -> PathBuf {
    let path = bin_dir().join(name);
    assert!(path.exists(), "{} is missing: run the tests with `cargo nextest run --release --workspace`", path.display());
    path
}

pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("workspace root").to_owned()
}

/// The topics the shipped layout's panels open (`foxglove/rehearsal-layout.json`), without a
/// field path; the Map panel, which takes every location and GeoJSON topic there is, names none.
pub fn layout_topics() -> Vec<String> {
    let layout: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(repo_root().join("foxglove/rehearsal-layout.json")).unwrap()).unwrap();
    // A panel is `<type>!<id>`, and a type the viewer does not register opens as "Unknown panel
    // type" (Lichtblick 1.19's registry, `packages/suite-base/src/panels/index.ts`, the types
    // Foxglove's own layouts use: the Log panel is `RosOut`).
    const PANEL_TYPES: [&str; 9] = ["3D", "map", "Plot", "RosOut", "RawMessages", "Tab", "Table", "StateTransitions", "Indicator"];
    for id in layout["configById"].as_object().unwrap().keys() {
        let kind = id.split('!').next().unwrap();
        assert!(PANEL_TYPES.contains(&kind), "the layout's panel {id}: no viewer has a panel of type {kind:?} ({PANEL_TYPES:?})");
    }
    let mut topics = std::collections::BTreeSet::new();
    for panel in layout["configById"].as_object().unwrap().values() {
        let paths = panel["paths"].as_array().into_iter().flatten().map(|p| p["value"].as_str().unwrap().to_owned());
        let named = panel["topics"].as_object().into_iter().flat_map(|t| t.keys().cloned());
        let single = ["topicPath", "topicToRender"].into_iter().filter_map(|k| panel[k].as_str().map(str::to_owned));
        for path in paths.chain(named).chain(single) {
            topics.insert(path.split('.').next().unwrap().to_owned());
        }
    }
    topics.into_iter().collect()
}

pub fn scenario(name: &str) -> PathBuf {
    repo_root().join("scenarios").join(name)
}

/// A fresh, empty directory for one test, removed when the test passes.
pub struct TestDir {
    pub path: PathBuf,
    /// iceoryx2's files in /dev/shm when the test began.
    shm_before: std::collections::BTreeSet<String>,
}

impl TestDir {
    pub fn new(name: &str) -> Self {
        remove_stale_test_dirs();
        let path = std::env::temp_dir().join(format!("bst-e2e-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&path);
        std::fs::create_dir_all(&path).expect("create test directory");
        Self { path, shm_before: shm_files() }
    }

    /// The files this test's own runs left in /dev/shm: every file named for a run of an
    /// orchestrator or host daemon this test process started ([`started`]) that was not there
    /// when the test began. Another run or suite on the machine has files of its own names,
    /// which are none of this test's business.
    pub fn shm_left(&self) -> Vec<String> {
        let ours = started_pids();
        shm_files().difference(&self.shm_before).filter(|f| run_pid(f).is_some_and(|pid| ours.contains(&pid))).cloned().collect()
    }

    /// Writes a scenario derived from `base` with `edits` (text replacements) applied.
    pub fn scenario_from(&self, base: &str, edits: &[(&str, &str)]) -> PathBuf {
        let mut text = std::fs::read_to_string(scenario(base)).expect("read scenario");
        for (from, to) in edits {
            assert!(text.contains(from), "scenario {base} has no {from:?} to replace");
            text = text.replace(from, to);
        }
        // The copy names the scenario's site file where it is: a relative path would be taken
        // from the copy's folder.
        let site_from = scenario(base).parent().expect("the scenarios folder").to_path_buf();
        let text = text.replace("geojson = \"../", &format!("geojson = \"{}/../", site_from.display()));
        let path = self.path.join(base);
        std::fs::write(&path, text).expect("write scenario");
        path
    }
}

/// A failed test keeps its directory for inspection; a later test removes those whose test
/// process is gone (`bst-e2e-<pid>-...`) once they are an hour old, so nothing piles up in the
/// temp directory.
fn remove_stale_test_dirs() {
    let Ok(entries) = std::fs::read_dir(std::env::temp_dir()) else { return };
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        let pid = name.strip_prefix("bst-e2e-").and_then(|rest| rest.split('-').next()).and_then(|p| p.parse::<i32>().ok());
        // An hour old: a failed test's directory stays for inspection through the rest of
        // its run (nextest runs each test in a process of its own, soon dead).
        let old = entry.metadata().and_then(|m| m.modified()).ok().and_then(|t| t.elapsed().ok()).is_some_and(|age| age > Duration::from_secs(3600));
        if let Some(pid) = pid
            && pid != std::process::id() as i32
            && !Path::new(&format!("/proc/{pid}")).exists()
            && old
        {
            let _ = std::fs::remove_dir_all(entry.path());
        }
    }
}

impl Drop for TestDir {
    fn drop(&mut self) {
        if std::thread::panicking() {
            eprintln!("kept for inspection: {} (removed by a test an hour from now)", self.path.display());
        } else {
            let _ = std::fs::remove_dir_all(&self.path);
        }
    }
}

/// The orchestrator's command, run through `prefix` (`ip netns exec NS`: on an emulated host;
/// the prefix must exec it, so that the child is the orchestrator itself). If this test process
/// dies (a watchdog kills it), the orchestrator and, through it, every testbed process go too.
fn orchestrator_under(prefix: &[String]) -> Command {
    let mut cmd = match prefix.split_first() {
        Some((program, args)) => {
            let mut cmd = Command::new(program);
            cmd.args(args).arg(binary("orchestrator"));
            cmd
        }
        None => Command::new(binary("orchestrator")),
    };
    unsafe {
        std::os::unix::process::CommandExt::pre_exec(&mut cmd, || nix::sys::prctl::set_pdeathsig(Signal::SIGTERM).map_err(std::io::Error::from));
    }
    cmd
}

/// Waits for `child` to exit; kills it and panics, naming `what`, after `watchdog`.
fn wait_or_kill(child: &mut Child, watchdog: Duration, what: &str) -> ExitStatus {
    let deadline = Instant::now() + watchdog;
    loop {
        if let Some(status) = child.try_wait().unwrap_or_else(|e| panic!("wait for {what}: {e}")) {
            return status;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            panic!("{what} hung for {watchdog:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// A running orchestrator.
pub struct Orchestrator {
    child: Child,
    pub out: PathBuf,
}

impl Orchestrator {
    pub fn start(scenario: &Path, out: &Path, extra: &[&str]) -> Self {
        Self::start_with_env(scenario, out, extra, &[])
    }

    /// As [`Orchestrator::start`], with extra environment variables for the orchestrator.
    pub fn start_with_env(scenario: &Path, out: &Path, extra: &[&str], env: &[(&str, &str)]) -> Self {
        Self::start_under(&[], scenario, out, extra, env)
    }

    /// As [`Orchestrator::start`], run through `prefix` (`ip netns exec NS`: on an emulated host;
    /// the command must exec the orchestrator, so that this is its process).
    pub fn start_under(prefix: &[String], scenario: &Path, out: &Path, extra: &[&str], env: &[(&str, &str)]) -> Self {
        let mut cmd = orchestrator_under(prefix);
        cmd.envs(env.iter().copied()).arg("run").arg(scenario).arg("--out").arg(out).args(extra);
        Self::spawn(cmd, out)
    }

    /// `cmd` started, its output into `log`.stdout and `log`.stderr.
    fn spawn(mut cmd: Command, log: &Path) -> Self {
        let child = cmd
            .stdin(Stdio::null())
            .stdout(std::fs::File::create(log.with_extension("stdout")).expect("stdout file"))
            .stderr(std::fs::File::create(log.with_extension("stderr")).expect("stderr file"))
            .spawn()
            .expect("start the orchestrator");
        started(child.id());
        Self { child, out: log.to_owned() }
    }

    /// `orchestrator ARGS` (a command other than `run`: `campaign run ...`), its output into
    /// `log`.stdout and `log`.stderr, with `env`; stopped with its whole tree as a run is.
    pub fn command(args: &[&std::ffi::OsStr], log: &Path, env: &[(&str, &std::ffi::OsStr)]) -> Self {
        let mut cmd = orchestrator_under(&[]);
        cmd.envs(env.iter().copied()).args(args);
        Self::spawn(cmd, log)
    }

    pub fn pid(&self) -> i32 {
        self.child.id() as i32
    }

    pub fn signal(&self, signal: Signal) {
        let _ = kill(Pid::from_raw(self.pid()), signal);
    }

    /// Waits for the orchestrator to exit; kills it and panics after `watchdog`.
    pub fn wait(&mut self, watchdog: Duration) -> ExitStatus {
        wait_or_kill(&mut self.child, watchdog, &format!("the orchestrator (output in {})", self.out.display()))
    }

    /// The testbed processes it has started, as (pid, name), from /proc.
    pub fn children(&self) -> Vec<(i32, String)> {
        descendants_of(self.pid())
    }

    /// The pid of the run's process named `name` (`world`, `radio-emu`, `ground-station`...).
    pub fn process(&self, name: &str) -> i32 {
        self.children().into_iter().find(|(_, n)| n == name).unwrap_or_else(|| panic!("no {name} process")).0
    }

    /// The pid of the agent process of buoy `node` (`b3`), from its command line.
    pub fn agent(&self, node: &str) -> i32 {
        let config = format!("agent-{node}.toml");
        self.children()
            .into_iter()
            .filter(|(_, name)| name == "agent")
            .find(|(pid, _)| std::fs::read(format!("/proc/{pid}/cmdline")).is_ok_and(|c| String::from_utf8_lossy(&c).contains(&config)))
            .unwrap_or_else(|| panic!("no agent process for {node}"))
            .0
    }
}

impl Drop for Orchestrator {
    /// Stops the whole tree, whatever state the test left it in: SIGTERM to the orchestrator (it
    /// stops its children and cleans up), SIGCONT to every process of the tree (a stopped one
    /// cannot act on a signal), and SIGKILL to whatever is left after a while.
    fn drop(&mut self) {
        if matches!(self.child.try_wait(), Ok(Some(_))) {
            return;
        }
        let tree: Vec<i32> = std::iter::once(self.pid()).chain(self.children().into_iter().map(|(p, _)| p)).collect();
        let signal_all = |signal: Signal| {
            for pid in &tree {
                let _ = kill(Pid::from_raw(*pid), signal);
            }
        };
        let _ = kill(Pid::from_raw(self.pid()), Signal::SIGTERM);
        signal_all(Signal::SIGCONT);
        let deadline = Instant::now() + Duration::from_secs(15);
        while Instant::now() < deadline && tree.iter().any(|p| alive(*p)) {
            let _ = self.child.try_wait();
            std::thread::sleep(Duration::from_millis(20));
        }
        signal_all(Signal::SIGKILL);
        let _ = self.child.wait();
    }
}

/// How long a test waits for a run before it kills it: inside nextest's own limit for a test
/// (`.config/nextest.toml`), so that the test's own clean-up runs.
pub const WATCHDOG: Duration = Duration::from_secs(240);

/// Runs a scenario to its end and returns its summary.
pub fn run(scenario: &Path, out: &Path, extra: &[&str]) -> anyhow::Result<serde_json::Value> {
    let mut o = Orchestrator::start(scenario, out, extra);
    let status = o.wait(WATCHDOG);
    let stderr = std::fs::read_to_string(out.with_extension("stderr")).unwrap_or_default();
    anyhow::ensure!(status.success(), "orchestrator failed ({status}):\n{stderr}");
    summary(out)
}

pub fn summary(out: &Path) -> anyhow::Result<serde_json::Value> {
    let path = out.join("summary.json");
    let text = std::fs::read_to_string(&path).with_context(|| format!("no {}", path.display()))?;
    Ok(serde_json::from_str(&text)?)
}

/// (pid, ppid, comm) of every process.
fn processes() -> Vec<(i32, i32, String)> {
    let mut out = Vec::new();
    let Ok(dir) = std::fs::read_dir("/proc") else { return out };
    for entry in dir.flatten() {
        let Ok(pid) = entry.file_name().to_string_lossy().parse::<i32>() else { continue };
        let Ok(stat) = std::fs::read_to_string(entry.path().join("stat")) else { continue };
        // pid (comm) state ppid ...
        let (Some(open), Some(close)) = (stat.find('('), stat.rfind(')')) else { continue };
        let comm = stat[open + 1..close].to_owned();
        let ppid = stat[close + 2..].split_whitespace().nth(1).and_then(|p| p.parse().ok()).unwrap_or(0);
        out.push((pid, ppid, comm));
    }
    out
}

/// The processes whose command line names `path`, with their names: a run's that this test did
/// not start itself (a Slurm task's), or whatever of it is left.
pub fn processes_naming(path: &Path) -> Vec<(i32, String)> {
    let path = path.display().to_string();
    processes()
        .into_iter()
        .filter(|(pid, _, _)| std::fs::read(format!("/proc/{pid}/cmdline")).is_ok_and(|c| String::from_utf8_lossy(&c).replace('\0', " ").contains(&path)))
        .map(|(pid, _, comm)| (pid, comm))
        .collect()
}

pub fn descendants_of(root: i32) -> Vec<(i32, String)> {
    let all = processes();
    let mut found = Vec::new();
    let mut frontier = vec![root];
    while let Some(p) = frontier.pop() {
        for (pid, ppid, comm) in &all {
            if *ppid == p {
                found.push((*pid, comm.clone()));
                frontier.push(*pid);
            }
        }
    }
    found
}

pub fn alive(pid: i32) -> bool {
    // A zombie has exited; only its entry is left for its (new) parent to reap.
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Ok(stat) => stat.rfind(')').and_then(|c| stat[c + 2..].chars().next()).is_some_and(|state| state != 'Z'),
        Err(_) => false,
    }
}

/// The testbed's iceoryx2 files in /dev/shm, other than its persistent per-prefix node counter.
fn shm_files() -> std::collections::BTreeSet<String> {
    fn files_under(dir: &std::path::Path, out: &mut std::collections::BTreeSet<String>) {
        for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
            let path = e.path();
            if path.is_dir() {
                files_under(&path, out)
            } else {
                out.insert(path.display().to_string());
            }
        }
    }
    let mut found = std::collections::BTreeSet::new();
    for e in std::fs::read_dir("/dev/shm").into_iter().flatten().flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        // A run's shared memory (`iox2_bst-<pid>-<id>_...`, its node counter among it), and the
        // files in its directory of iceoryx2 descriptions (`bst-<pid>-<id>/`).
        if name.starts_with("iox2_bst-") {
            found.insert(e.path().display().to_string());
        } else if name.starts_with("bst-") {
            files_under(&e.path(), &mut found);
        }
    }
    found
}

/// The pid of the process whose run a file of [`shm_files`] belongs to (`bst-<pid>-<id>` in its
/// name).
fn run_pid(path: &str) -> Option<u32> {
    let name = path.strip_prefix("/dev/shm/")?;
    let rest = name.strip_prefix("iox2_bst-").or_else(|| name.strip_prefix("bst-"))?;
    rest.split('-').next()?.parse().ok()
}

/// The processes this test process has started that may hold runs: orchestrators and host
/// daemons (their runs' files are named for them).
static STARTED: std::sync::Mutex<Vec<u32>> = std::sync::Mutex::new(Vec::new());

/// Notes that `pid` (an orchestrator or host daemon) was started by this test.
pub fn started(pid: u32) {
    STARTED.lock().expect("started lock").push(pid);
}

fn started_pids() -> Vec<u32> {
    STARTED.lock().expect("started lock").clone()
}

/// `Command::output`, noting the child's pid for [`TestDir::shm_left`]: for a command that may
/// start runs (`orchestrator degrade`, `bench run`).
pub trait NotedOutput {
    fn output_noted(&mut self) -> std::io::Result<std::process::Output>;
}

impl NotedOutput for Command {
    fn output_noted(&mut self) -> std::io::Result<std::process::Output> {
        let child = self.stdin(Stdio::null()).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn()?;
        started(child.id());
        child.wait_with_output()
    }
}

/// Waits until `path` contains `needle` (for synchronising with a running test's logs); panics
/// after `watchdog`.
pub fn wait_for_text(path: &Path, needle: &str, watchdog: Duration) {
    let deadline = Instant::now() + watchdog;
    while Instant::now() < deadline {
        if std::fs::read_to_string(path).is_ok_and(|t| t.contains(needle)) {
            return;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    panic!("{} never said {needle:?}", path.display());
}

/// Messages per topic, `(log time, payload)`.
pub type Topics = std::collections::BTreeMap<String, Vec<(u64, Vec<u8>)>>;

/// Messages of a completed recording, which must be whole (footer present and every record
/// readable), per topic, each decoded by its channel's schema and given as JSON bytes.
pub fn mcap_messages(path: &Path) -> anyhow::Result<Topics> {
    decoded(path, true)
}

fn decoded(path: &Path, whole: bool) -> anyhow::Result<Topics> {
    let bytes = std::fs::read(path)?;
    let topics = swarm_record::read_json(&bytes, whole).map_err(|e| anyhow::anyhow!("{}: {e:#}", path.display()))?;
    Ok(topics.into_iter().map(|(topic, messages)| (topic, messages.into_iter().map(|(t, v)| (t, serde_json::to_vec(&v).expect("JSON"))).collect())).collect())
}

/// The tick numbers of `/truth` in a recording, which must run 0, 1, 2, ... without a gap.
pub fn truth_ticks_without_gap(topics: &Topics) -> u64 {
    let truth = topics.get("/truth").map(Vec::as_slice).unwrap_or_default();
    for (i, (_, json)) in truth.iter().enumerate() {
        let v: serde_json::Value = serde_json::from_slice(json).expect("truth is JSON");
        assert_eq!(v["tick"].as_u64(), Some(i as u64), "/truth message {i} is not tick {i}");
    }
    truth.len() as u64
}

/// Lines at ERROR level in a run's logs, as `file: line`.
pub fn error_lines(out: &Path) -> Vec<String> {
    let mut found = Vec::new();
    for entry in std::fs::read_dir(out.join("logs")).into_iter().flatten().flatten() {
        let text = std::fs::read_to_string(entry.path()).unwrap_or_default();
        for line in text.lines().filter(|l| l.contains(" ERROR ")) {
            found.push(format!("{}: {line}", entry.file_name().to_string_lossy()));
        }
    }
    found
}

/// Messages of a recording that is still being written or was cut short (no footer), as far
/// as it is intact, per topic.
pub fn mcap_messages_so_far(path: &Path) -> anyhow::Result<Topics> {
    decoded(path, false)
}

/// The newest tick a running recording holds so far (its chunks are closed every second).
pub fn recorded_tick(out: &Path) -> Option<u64> {
    let topics = mcap_messages_so_far(&out.join("run.mcap")).ok()?;
    let (_, json) = topics.get("/truth")?.last()?;
    serde_json::from_slice::<serde_json::Value>(json).ok()?["tick"].as_u64()
}

/// Waits until a running recording holds tick `tick`: a point of the run in simulated time, not
/// a guess in wall-clock time. Panics after `watchdog`, or at once when the run has ended (its
/// summary no longer says `running`) without reaching it.
pub fn wait_for_tick(out: &Path, tick: u64, watchdog: Duration) -> u64 {
    let deadline = Instant::now() + watchdog;
    while Instant::now() < deadline {
        // The summary read first: a run that ends between the two reads has its last tick seen.
        let ended = summary(out).ok().map(|s| s["outcome"].as_str().unwrap_or_default().to_owned()).filter(|o| o != "running");
        if let Some(t) = recorded_tick(out).filter(|t| *t >= tick) {
            return t;
        }
        if let Some(outcome) = ended {
            panic!("{} ended ({outcome}) before tick {tick} (its recording reached {:?})", out.display(), recorded_tick(out));
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    panic!("{} never reached tick {tick}", out.display());
}

/// `/events` of a completed recording, as JSON, with their simulated time in seconds.
pub fn events(topics: &Topics) -> Vec<(f64, serde_json::Value)> {
    topics.get("/events").map(|e| e.iter().map(|(t, json)| (*t as f64 * 1e-9, serde_json::from_slice(json).expect("events are JSON"))).collect()).unwrap_or_default()
}

/// Emulated hosts on this machine: two network namespaces joined by a veth pair, created here
/// and removed on drop (with whatever an earlier, killed test left). Host `k` is at `addr(k)`.
pub struct NetHosts {
    names: [String; 2],
    subnet: String,
}

fn ip(args: &[&str]) -> Result<(), String> {
    let out = Command::new("ip").args(args).output().map_err(|e| format!("cannot run ip: {e}"))?;
    if out.status.success() { Ok(()) } else { Err(format!("ip {}: {}", args.join(" "), String::from_utf8_lossy(&out.stderr).trim())) }
}

impl NetHosts {
    /// The namespaces, or why this machine cannot make them (not root, no `ip`): the caller
    /// skips its test, saying so.
    pub fn create() -> Result<Self, String> {
        // Namespaces of test processes that are gone.
        if let Ok(list) = Command::new("ip").args(["netns", "list"]).output() {
            for line in String::from_utf8_lossy(&list.stdout).lines() {
                let name = line.split_whitespace().next().unwrap_or("");
                let pid = name.strip_prefix("bst").and_then(|r| r.strip_suffix(['a', 'b'])).and_then(|p| p.parse::<u32>().ok());
                if let Some(pid) = pid
                    && !Path::new(&format!("/proc/{pid}")).exists()
                {
                    let _ = ip(&["netns", "del", name]);
                }
            }
        }
        let pid = std::process::id();
        let hosts = Self { names: [format!("bst{pid}a"), format!("bst{pid}b")], subnet: format!("10.231.{}", pid % 250) };
        let [a, b] = &hosts.names;
        let (va, vb) = (format!("bv{pid}a"), format!("bv{pid}b"));
        ip(&["netns", "add", a])?;
        ip(&["netns", "add", b])?;
        ip(&["link", "add", &va, "netns", a, "type", "veth", "peer", "name", &vb, "netns", b])?;
        for (ns, dev, k) in [(a, &va, 0), (b, &vb, 1)] {
            ip(&["-n", ns, "addr", "add", &format!("{}/24", hosts.addr(k)), "dev", dev])?;
            ip(&["-n", ns, "link", "set", dev, "up"])?;
            ip(&["-n", ns, "link", "set", "lo", "up"])?;
        }
        Ok(hosts)
    }

    pub fn addr(&self, k: usize) -> String {
        format!("{}.{}", self.subnet, k + 1)
    }

    /// The command prefix that runs a program on host `k`. With `own_shm`, in a mount namespace
    /// of its own with a fresh tmpfs on /dev/shm: nothing it has can reach another host by
    /// shared memory, as on two machines.
    pub fn exec(&self, k: usize, own_shm: bool) -> Vec<String> {
        let mut prefix: Vec<String> = ["ip", "netns", "exec", &self.names[k]].iter().map(|s| s.to_string()).collect();
        if own_shm {
            prefix.extend(["unshare", "--mount", "--propagation", "private", "sh", "-c", "mount -t tmpfs bst-shm /dev/shm && exec \"$0\" \"$@\""].map(String::from));
        }
        prefix
    }
}

impl Drop for NetHosts {
    fn drop(&mut self) {
        for name in &self.names {
            let _ = ip(&["netns", "del", name]);
        }
    }
}

/// A host daemon (`orchestrator host`), stopped with its agents when dropped.
pub struct HostDaemon {
    child: Child,
    pub log: PathBuf,
}

impl HostDaemon {
    /// The hosts' key the tests' scenarios name (`[hosts] key_file = "hosts.key"`), written into
    /// `dir`: its path.
    pub fn key_file(dir: &Path) -> PathBuf {
        let path = dir.join("hosts.key");
        std::fs::write(&path, "test-hosts-key-0123456789\n").expect("write the hosts' key");
        path
    }

    /// `orchestrator host --join ENDPOINT --name NAME --key-file DIR/hosts.key --out
    /// DIR/host-NAME --once`, through `prefix`, with its own temp directory under `dir`.
    pub fn start(prefix: &[String], join: &str, name: &str, dir: &Path) -> Self {
        Self::start_with(prefix, join, name, dir, &[])
    }

    /// As [`HostDaemon::start`], with more of `orchestrator host`'s options.
    pub fn start_with(prefix: &[String], join: &str, name: &str, dir: &Path, extra: &[&str]) -> Self {
        let key = Self::key_file(dir);
        let tmp = dir.join(format!("host-{name}-tmp"));
        std::fs::create_dir_all(&tmp).expect("host temp directory");
        let log = dir.join(format!("host-{name}.log"));
        let out = dir.join(format!("host-{name}"));
        let mut cmd = orchestrator_under(prefix);
        let file = std::fs::File::create(&log).expect("host log");
        let child = cmd
            .args(["host", "--join", join, "--name", name, "--once", "--key-file"])
            .arg(&key)
            .arg("--out")
            .arg(&out)
            .args(extra)
            .env("TMPDIR", &tmp)
            .stdin(Stdio::null())
            .stdout(file.try_clone().expect("log"))
            .stderr(file)
            .spawn()
            .expect("start the host daemon");
        started(child.id());
        Self { child, log }
    }

    pub fn pid(&self) -> i32 {
        self.child.id() as i32
    }

    /// Its agents and anything else it started.
    pub fn children(&self) -> Vec<(i32, String)> {
        descendants_of(self.pid())
    }

    /// Waits for it to exit (it serves one run); kills it and panics after `watchdog`.
    pub fn wait(&mut self, watchdog: Duration) -> ExitStatus {
        wait_or_kill(&mut self.child, watchdog, &format!("the host daemon (its log: {})", self.log.display()))
    }

    pub fn signal(&self, signal: Signal) {
        let _ = kill(Pid::from_raw(self.pid()), signal);
    }
}

impl Drop for HostDaemon {
    fn drop(&mut self) {
        let tree: Vec<i32> = std::iter::once(self.pid()).chain(self.children().into_iter().map(|(p, _)| p)).collect();
        if matches!(self.child.try_wait(), Ok(Some(_))) && tree.len() == 1 {
            return;
        }
        let _ = kill(Pid::from_raw(self.pid()), Signal::SIGTERM);
        for pid in &tree {
            let _ = kill(Pid::from_raw(*pid), Signal::SIGCONT);
        }
        let deadline = Instant::now() + Duration::from_secs(15);
        while Instant::now() < deadline && tree.iter().any(|p| alive(*p)) {
            let _ = self.child.try_wait();
            std::thread::sleep(Duration::from_millis(20));
        }
        for pid in &tree {
            let _ = kill(Pid::from_raw(*pid), Signal::SIGKILL);
        }
        let _ = self.child.wait();
    }
}

/// What `tests/node/read-mcap.mjs` says of a recording: read as Foxglove and Lichtblick read it,
/// with `@mcap/core`'s indexed reader (`args`: the file, then seek times in seconds; or
/// `--stream` and the file, for a file cut short). Panics if the Node readers are not installed
/// (the README's test command, `.ci/run`, installs them).
pub fn foxglove_read(args: &[&str]) -> serde_json::Value {
    let node = repo_root().join("tests/node");
    assert!(node.join("node_modules/@mcap/core").is_dir(), "the Node readers are not installed: npm ci --prefix tests/node (the README's test command, .ci/run, does)");
    let done = Command::new("node").arg(node.join("read-mcap.mjs")).args(args).output().expect("node is on the PATH");
    let said = String::from_utf8_lossy(&done.stdout);
    serde_json::from_str(&said).unwrap_or_else(|e| panic!("read-mcap.mjs {args:?}: {e}: {said} {}", String::from_utf8_lossy(&done.stderr)))
}

/// A one-node Slurm cluster of the test's own (`swarm_bench::slurm`), or none where this machine
/// cannot have one (no packages, not root): the test says it is skipped.
pub fn slurm_or_skip(dir: &TestDir, test: &str) -> Option<Slurm> {
    match Slurm::start(&dir.path) {
        Ok(s) => Some(s),
        Err(why) => {
            eprintln!("SKIPPED {test}: no one-node Slurm cluster here: {why}");
            None
        }
    }
}

/// Waits until Slurm lists no job: they have all ended.
pub fn drained(cluster: &Slurm) {
    let start = Instant::now();
    loop {
        let o = cluster.command("squeue").args(["--noheader", "--format=%i"]).output().unwrap();
        if o.status.success() && o.stdout.is_empty() {
            return;
        }
        assert!(start.elapsed() < WATCHDOG, "jobs still queued: {}", String::from_utf8_lossy(&o.stdout));
        std::thread::sleep(Duration::from_millis(500));
    }
}
