//! One run over several hosts, emulated on this machine: each host a network namespace (joined
//! to the other by a veth pair) and, for the remote one, a mount namespace with its own tmpfs on
//! /dev/shm and its own temp directory, so that nothing can cross by shared memory. Where the
//! namespaces cannot be made (not root), each test says so and is skipped.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use nix::sys::signal::Signal;
use tests::*;

/// The quickstart's six buoys, b3 to b5 on host `b`, the orchestrator listening at `addr`.
fn two_host_scenario(dir: &TestDir, addr: &str, remote: &[&str], join_timeout_s: f64) -> PathBuf {
    let names: Vec<String> = remote.iter().map(|r| format!("{r:?}")).collect();
    let hosts = format!("\n[hosts]\nremote = [{}]\nlisten = \"tcp/{addr}:7447\"\njoin_timeout_s = {join_timeout_s:?}\nkey_file = \"hosts.key\"\n", names.join(", "));
    let text = std::fs::read_to_string(scenario("quickstart.toml")).expect("quickstart") + &hosts;
    let path = dir.path.join("two-hosts.toml");
    std::fs::write(&path, text).expect("write scenario");
    HostDaemon::key_file(&dir.path);
    path
}

fn net_hosts(test: &str) -> Option<NetHosts> {
    match NetHosts::create() {
        Ok(h) => Some(h),
        Err(why) => {
            eprintln!("SKIPPED {test}: cannot emulate hosts with network namespaces here ({why}); run the suite as root");
            None
        }
    }
}

/// What is left of a run's own files in a host's temp directory: nothing once it is over.
fn runtime_dirs_in(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir).into_iter().flatten().flatten().map(|e| e.file_name().to_string_lossy().into_owned()).filter(|n| n.starts_with("bst-")).collect()
}

#[test]
fn a_run_split_over_two_hosts_completes_and_matches_the_single_host_digest() {
    let dir = TestDir::new("two-hosts");
    let Some(net) = net_hosts("a_run_split_over_two_hosts") else { return };
    let single = run(&scenario("quickstart.toml"), &dir.path.join("single"), &["--until", "20"]).expect("the single-host run");

    let join = format!("tcp/{}:7447", net.addr(0));
    let mut host = HostDaemon::start(&net.exec(1, true), &join, "b", &dir.path);
    let file = two_host_scenario(&dir, &net.addr(0), &["b"], 60.0);
    let out = dir.path.join("split");
    let mut o = Orchestrator::start_under(&net.exec(0, false), &file, &out, &["--until", "20"], &[]);
    let status = o.wait(WATCHDOG);
    let stderr = std::fs::read_to_string(out.with_extension("stderr")).unwrap_or_default();
    assert!(status.success(), "{status}: {stderr}");
    let split = summary(&out).expect("summary");
    assert_eq!(split["outcome"], "completed", "{stderr}");
    assert_eq!(split["agents_failed"], 0, "{split:#}");
    assert_eq!(split["hosts"][0]["name"], "b");
    assert_eq!(split["hosts"][0]["buoys"], 3);
    assert_eq!(split["hosts"][0]["state"], "completed");
    // Only b0 to b2 ran here; b3 to b5 ran on the other host, with their radios over TCP.
    assert_eq!(split["agent_pids"].as_array().map(Vec::len), Some(3), "{split:#}");
    for b in split["buoys"].as_array().expect("buoys") {
        assert!(b["beacons_received"].as_u64().unwrap_or(0) > 0, "{b:#}");
    }
    assert_eq!(split["truth_digest"], single["truth_digest"], "the same scenario and seed over two hosts must give the same truth");
    assert_eq!(split["ticks_recorded"], single["ticks_recorded"]);
    // Its recording reads as a viewer reads it, every message through the index.
    let file = out.join("run.mcap");
    let read = foxglove_read(&[file.to_str().unwrap()]);
    let ours: usize = mcap_messages(&file).unwrap().values().map(Vec::len).sum();
    assert_eq!((&read["errors"], read["messages"].as_u64()), (&serde_json::json!([]), Some(ours as u64)), "{read}");

    // The host served its one run and is gone, with its agents and every file of the run.
    let status = host.wait(Duration::from_secs(60));
    let log = std::fs::read_to_string(&host.log).unwrap_or_default();
    assert!(status.success(), "{status}: {log}");
    assert!(log.contains("over (the run is over)"), "{log}");
    assert!(host.children().is_empty());
    assert_eq!(runtime_dirs_in(&dir.path.join("host-b-tmp")), Vec::<String>::new());
    assert!(dir.path.join("host-b").read_dir().expect("the host's run directory").next().is_some(), "the host keeps its agents' logs");
    assert_eq!(dir.shm_left(), Vec::<String>::new());
}

#[test]
fn killing_the_remote_host_daemon_fails_its_buoys_and_the_run_goes_on() {
    let dir = TestDir::new("host-lost");
    let Some(net) = net_hosts("killing_the_remote_host_daemon") else { return };
    let join = format!("tcp/{}:7447", net.addr(0));
    let host = HostDaemon::start(&net.exec(1, true), &join, "b", &dir.path);
    let file = two_host_scenario(&dir, &net.addr(0), &["b"], 60.0);
    let out = dir.path.join("run");
    let mut o = Orchestrator::start_under(&net.exec(0, false), &file, &out, &["--until", "30", "--realtime", "2"], &[]);
    wait_for_tick(&out, 50, WATCHDOG);
    let agents: Vec<i32> = host.children().into_iter().filter(|(_, n)| n == "agent").map(|(p, _)| p).collect();
    assert_eq!(agents.len(), 3, "the host runs b3 to b5");
    host.signal(Signal::SIGKILL);
    let status = o.wait(WATCHDOG);
    let stderr = std::fs::read_to_string(out.with_extension("stderr")).unwrap_or_default();
    assert!(status.success(), "{status}: {stderr}");
    let s = summary(&out).expect("summary");
    assert_eq!(s["outcome"], "completed", "a lost host fails its buoys, not the run: {stderr}");
    assert_eq!(s["hosts"][0]["state"], "lost", "{s:#}");
    let failed: Vec<&str> = s["buoys"].as_array().expect("buoys").iter().filter(|b| b["failed"] == true).map(|b| b["node"].as_str().unwrap_or("")).collect();
    assert_eq!(failed, ["b3", "b4", "b5"], "{s:#}");
    // Its agents went with it (each is told when its parent dies), and the run's own are gone.
    for pid in agents {
        assert!(!alive(pid), "agent {pid} of the killed host is still running");
    }
    assert!(o.children().is_empty());
    assert_eq!(dir.shm_left(), Vec::<String>::new());
    let ticks = truth_ticks_without_gap(&mcap_messages(&out.join("run.mcap")).expect("a whole recording"));
    assert_eq!(Some(ticks), s["ticks_recorded"].as_u64());
}

#[test]
fn a_host_that_never_joins_or_cannot_take_its_share_is_named_and_nothing_starts() {
    let dir = TestDir::new("host-missing");
    let Some(net) = net_hosts("a_host_that_never_joins") else { return };
    let join = format!("tcp/{}:7447", net.addr(0));
    // A host that offers less than its share (here two agents, for three) is refused by name too.
    {
        let few = two_host_scenario(&dir, &net.addr(0), &["b"], 60.0);
        let mut small = HostDaemon::start_with(&net.exec(1, true), &join, "b", &dir.path, &["--max-buoys", "2"]);
        let out = dir.path.join("too-small");
        let mut o = Orchestrator::start_under(&net.exec(0, false), &few, &out, &[], &[]);
        assert!(!o.wait(WATCHDOG).success());
        let stderr = std::fs::read_to_string(out.with_extension("stderr")).unwrap_or_default();
        assert!(stderr.contains("host b can run 2 agents") && stderr.contains("the run gives it 3"), "{stderr}");
        small.signal(Signal::SIGTERM);
        assert!(small.wait(WATCHDOG).success(), "a host stops when told, while it waits for a run");
    }
    let _b = HostDaemon::start(&net.exec(1, true), &join, "b", &dir.path);
    let file = two_host_scenario(&dir, &net.addr(0), &["b", "c"], 5.0);
    let out = dir.path.join("run");
    let mut o = Orchestrator::start_under(&net.exec(0, false), &file, &out, &[], &[]);
    let status = o.wait(WATCHDOG);
    let stderr = std::fs::read_to_string(out.with_extension("stderr")).unwrap_or_default();
    assert!(!status.success());
    assert!(stderr.contains("host b joined"), "{stderr}");
    assert!(stderr.contains("host c did not join within 5 s"), "{stderr}");
    assert!(!stderr.contains("host b did not join"), "{stderr}");
    assert!(o.children().is_empty());
    assert!(!out.join("run.mcap").exists(), "nothing started");
    assert_eq!(dir.shm_left(), Vec::<String>::new());
}

/// A host daemon that cannot get in (nothing listens where it joins; a wrong key looks the same
/// to it, zenoh retrying either way) says so while it waits, and stops when told.
#[test]
fn a_host_that_cannot_get_in_says_so_and_stops_when_told() {
    let dir = TestDir::new("host-cannot-join");
    let port = std::net::TcpListener::bind("127.0.0.1:0").and_then(|l| l.local_addr()).expect("a free port").port();
    let mut host = HostDaemon::start_with(&[], &format!("tcp/127.0.0.1:{port}"), "b", &dir.path, &["--remind-s", "1"]);
    wait_for_text(&host.log, "host b: still not in after 1 s", WATCHDOG);
    host.signal(Signal::SIGTERM);
    assert!(host.wait(WATCHDOG).success(), "{}", std::fs::read_to_string(&host.log).unwrap_or_default());
    let log = std::fs::read_to_string(&host.log).unwrap_or_default();
    assert!(log.contains("stopped before it got in"), "{log}");
    assert!(host.children().is_empty());
}

/// An intruder on the orchestrator's router for its hosts (here on loopback, which needs no
/// namespaces). Without the hosts' key it gets no session at all. With a stolen log-in of host
/// `b`: garbage and answers for a buoy that is not b's are dropped and counted, a report for
/// another run is ignored, and what only the orchestrator may send to b (an order to kill b3,
/// sensor frames) is refused by the router's access control before it reaches b. The run's
/// truth is what it is without the intruder.
#[test]
fn an_intruder_on_the_hosts_control_plane_changes_nothing() {
    use swarm_core::wire::{self, ActuatorFrame, HostAnswers, HostOrder, HostReport, Telemetry};
    use zenoh::Wait;
    let dir = TestDir::new("host-intruder");
    let port = 20000 + (std::process::id() % 20000) as u16;
    let text = std::fs::read_to_string(scenario("quickstart.toml")).expect("quickstart") + &format!("\n[hosts]\nremote = [\"b\"]\nlisten = \"tcp/127.0.0.1:{port}\"\nkey_file = \"hosts.key\"\n");
    let file = dir.path.join("intruded.toml");
    std::fs::write(&file, text).expect("write scenario");
    let single = run(&scenario("quickstart.toml"), &dir.path.join("single"), &["--until", "20"]).expect("the single-host run");

    let join = format!("tcp/127.0.0.1:{port}");
    let mut host = HostDaemon::start(&[], &join, "b", &dir.path);
    let out = dir.path.join("run");
    let mut o = Orchestrator::start(&file, &out, &["--until", "20", "--realtime", "2"]);
    wait_for_tick(&out, 20, WATCHDOG);
    let session = |login: Option<(&str, &str)>| {
        let auth = login.map(|(user, password)| format!(r#", transport: {{ auth: {{ usrpwd: {{ user: "{user}", password: "{password}" }} }} }}"#)).unwrap_or_default();
        let config = format!(
            r#"{{ mode: "client", connect: {{ endpoints: ["{join}"], timeout_ms: 2000, exit_on_failure: true }}, scouting: {{ multicast: {{ enabled: false }} }}, timestamping: {{ enabled: false }}{auth} }}"#
        );
        zenoh::open(zenoh::Config::from_json5(&config).expect("config")).wait()
    };
    assert!(session(None).is_err(), "no session without a log-in");
    assert!(session(Some(("b", "not-the-key-0123456789"))).is_err(), "no session with a wrong key");
    assert!(session(Some(("mallory", "test-hosts-key-0123456789"))).is_err(), "no session as a host the run does not name");
    let stolen = session(Some(("b", "test-hosts-key-0123456789"))).expect("a session with b's stolen log-in");
    let run_id = std::fs::read_dir(dir.path.join("host-b")).expect("host runs").flatten().next().expect("a run").file_name().to_string_lossy().into_owned();
    let answer = ActuatorFrame { tick: 30, thrusters: [1.0; 3], radio_sent: vec![], telemetry: Telemetry::default(), faults: vec![] };
    let puts: Vec<(&str, Vec<u8>)> = vec![
        ("bst/host/b/answers", b"garbage".to_vec()),
        // b0 runs on the orchestrator's own host, not on b.
        ("bst/host/b/answers", wire::encode(&HostAnswers { frames: vec![(0, answer.clone())] })),
        ("bst/host/b/report", b"\x00\x01garbage".to_vec()),
        ("bst/host/b/report", wire::encode(&HostReport::Died { run: "bst-1-another-run".into(), id: 3, reason: "forged".into() })),
        // Only the orchestrator may give b orders or sensor frames.
        ("bst/host/b/order", wire::encode(&HostOrder::Kill { run: run_id, id: 3 })),
        ("bst/host/b/sensors", b"garbage".to_vec()),
    ];
    for (key, bytes) in puts {
        stolen.put(key, bytes).wait().expect("put");
    }
    let status = o.wait(WATCHDOG);
    let stderr = std::fs::read_to_string(out.with_extension("stderr")).unwrap_or_default();
    assert!(status.success(), "{status}: {stderr}");
    let s = summary(&out).expect("summary");
    assert_eq!(s["outcome"], "completed", "{stderr}");
    assert_eq!(s["agents_failed"], 0, "the forged order to kill b3 must not reach b: {s:#}");
    let dropped = &s["host_messages_dropped"];
    assert_eq!(dropped["malformed"], 2, "{dropped}");
    assert_eq!(dropped["not_its_own"], 2, "{dropped}");
    assert_eq!(dropped["overflow"], 0, "no queue overflowed: {dropped}");
    assert_eq!(s["truth_digest"], single["truth_digest"], "nothing the intruder sent changed the run");
    assert!(host.wait(Duration::from_secs(60)).success());
    let log = std::fs::read_to_string(&host.log).unwrap_or_default();
    assert!(!log.contains("dropped a batch of sensor frames"), "the router let the intruder's sensor frames through: {log}");
    drop(stolen);
    assert_eq!(dir.shm_left(), Vec::<String>::new());
}

/// The operator's kill and restart of buoys on the remote host (orders to its daemon) act at the
/// same ticks as on one host: the same truth.
#[test]
fn the_operators_kill_and_restart_of_remote_buoys_act_as_on_one_host() {
    const SCRIPT: &str = "\n[[operator]]\nat_s = 5.0\ncommand = \"restart\"\nbuoy = \"b4\"\nseconds = 2.0\n\n[[operator]]\nat_s = 8.0\ncommand = \"kill\"\nbuoy = \"b5\"\n";
    let dir = TestDir::new("host-operator");
    let Some(net) = net_hosts("the_operators_kill_and_restart_of_remote_buoys") else { return };
    let local = dir.path.join("local.toml");
    std::fs::write(&local, std::fs::read_to_string(scenario("quickstart.toml")).expect("quickstart") + SCRIPT).expect("write");
    let single = run(&local, &dir.path.join("single"), &["--until", "20"]).expect("the single-host run");

    let join = format!("tcp/{}:7447", net.addr(0));
    let _host = HostDaemon::start(&net.exec(1, true), &join, "b", &dir.path);
    let file = two_host_scenario(&dir, &net.addr(0), &["b"], 60.0);
    std::fs::write(&file, std::fs::read_to_string(&file).expect("read") + SCRIPT).expect("write");
    let out = dir.path.join("split");
    let mut o = Orchestrator::start_under(&net.exec(0, false), &file, &out, &["--until", "20"], &[]);
    let status = o.wait(WATCHDOG);
    let stderr = std::fs::read_to_string(out.with_extension("stderr")).unwrap_or_default();
    assert!(status.success(), "{status}: {stderr}");
    let s = summary(&out).expect("summary");
    let buoy = |node: &str| s["buoys"].as_array().expect("buoys").iter().find(|b| b["node"] == node).cloned().expect("buoy");
    assert_eq!(buoy("b5")["failure"], "killed by the operator", "{s:#}");
    assert_eq!((buoy("b4")["failed"].as_bool(), buoy("b4")["restarts"].as_u64()), (Some(false), Some(1)), "{s:#}");
    assert_eq!(s["truth_digest"], single["truth_digest"]);
    assert_eq!(single["buoys"][5]["failure"], "killed by the operator");
    let log = std::fs::read_dir(dir.path.join("host-b")).expect("host runs").flatten().next().expect("a run").path().join("logs");
    assert!(log.join("b4.restart-1.log").exists(), "the host started b4 again");
}

/// A host daemon paused (SIGSTOP) for less than the grace period changes nothing; an agent killed
/// on the remote host is reported by its host at once, with the host's name.
#[test]
fn a_paused_host_changes_nothing_and_a_remote_agents_death_is_reported_by_its_host() {
    let dir = TestDir::new("host-paused");
    let Some(net) = net_hosts("a_paused_host_changes_nothing") else { return };
    let single = run(&scenario("quickstart.toml"), &dir.path.join("single"), &["--until", "20"]).expect("the single-host run");
    let join = format!("tcp/{}:7447", net.addr(0));
    let file = two_host_scenario(&dir, &net.addr(0), &["b"], 60.0);

    let host = HostDaemon::start(&net.exec(1, true), &join, "b", &dir.path);
    let out = dir.path.join("paused");
    let mut o = Orchestrator::start_under(&net.exec(0, false), &file, &out, &["--until", "20", "--realtime", "2"], &[]);
    wait_for_tick(&out, 50, WATCHDOG);
    host.signal(Signal::SIGSTOP);
    std::thread::sleep(Duration::from_secs(1));
    host.signal(Signal::SIGCONT);
    assert!(o.wait(WATCHDOG).success());
    let s = summary(&out).expect("summary");
    assert_eq!((s["outcome"].as_str(), s["agents_failed"].as_u64()), (Some("completed"), Some(0)), "{s:#}");
    assert_eq!(s["truth_digest"], single["truth_digest"], "a pause of the host shorter than the grace period must not change the run");
    drop(host);

    let host = HostDaemon::start(&net.exec(1, true), &join, "b", &dir.path);
    let out = dir.path.join("killed");
    let mut o = Orchestrator::start_under(&net.exec(0, false), &file, &out, &["--until", "20", "--realtime", "2"], &[]);
    wait_for_tick(&out, 50, WATCHDOG);
    let b3 = host
        .children()
        .into_iter()
        .find(|(pid, name)| name == "agent" && std::fs::read(format!("/proc/{pid}/cmdline")).is_ok_and(|c| String::from_utf8_lossy(&c).contains("agent-b3.toml")))
        .expect("b3 runs on host b")
        .0;
    nix::sys::signal::kill(nix::unistd::Pid::from_raw(b3), Signal::SIGKILL).expect("kill b3");
    assert!(o.wait(WATCHDOG).success());
    let s = summary(&out).expect("summary");
    assert_eq!(s["outcome"], "completed");
    let failed: Vec<(&str, &str)> =
        s["buoys"].as_array().expect("buoys").iter().filter(|b| b["failed"] == true).map(|b| (b["node"].as_str().unwrap_or(""), b["failure"].as_str().unwrap_or(""))).collect();
    assert_eq!(failed.len(), 1, "{failed:?}");
    assert_eq!(failed[0].0, "b3");
    assert!(failed[0].1.contains("process exited") && failed[0].1.contains("(on host b)"), "{failed:?}");
    assert_eq!(s["hosts"][0]["state"], "completed");
    drop(host);
    assert_eq!(dir.shm_left(), Vec::<String>::new());
}

/// The orchestrator killed outright (SIGKILL) in the middle of a run over two hosts: its own
/// processes go with it, and the remote host, seeing the run's liveliness go, stops its agents,
/// removes the run's files and exits.
#[test]
fn killing_the_orchestrator_stops_the_remote_hosts_agents_too() {
    let dir = TestDir::new("host-orphaned");
    let Some(net) = net_hosts("killing_the_orchestrator_stops_the_remote_hosts_agents") else { return };
    let join = format!("tcp/{}:7447", net.addr(0));
    let mut host = HostDaemon::start(&net.exec(1, true), &join, "b", &dir.path);
    let file = two_host_scenario(&dir, &net.addr(0), &["b"], 60.0);
    let out = dir.path.join("run");
    let mut o = Orchestrator::start_under(&net.exec(0, false), &file, &out, &["--until", "60", "--realtime", "2"], &[]);
    wait_for_tick(&out, 30, WATCHDOG);
    let agents: Vec<i32> = host.children().into_iter().filter(|(_, n)| n == "agent").map(|(p, _)| p).collect();
    assert_eq!(agents.len(), 3);
    o.signal(Signal::SIGKILL);
    o.wait(WATCHDOG);
    let status = host.wait(WATCHDOG);
    let log = std::fs::read_to_string(&host.log).unwrap_or_default();
    assert!(status.success(), "{status}: {log}");
    assert!(log.contains("over (the orchestrator is gone)"), "{log}");
    for pid in agents {
        assert!(!alive(pid), "agent {pid} outlived the run");
    }
    assert_eq!(runtime_dirs_in(&dir.path.join("host-b-tmp")), Vec::<String>::new());
    // The recording is readable up to where it was cut.
    let topics = mcap_messages_so_far(&out.join("run.mcap")).expect("a readable recording");
    assert!(truth_ticks_without_gap(&topics) >= 30);
}

/// Three hosts on loopback (each its own iceoryx2 directory and run id): the same truth as one.
#[test]
fn a_run_over_three_hosts_matches_the_single_host_digest() {
    let dir = TestDir::new("three-hosts");
    let port = 21000 + (std::process::id() % 20000) as u16;
    let text =
        std::fs::read_to_string(scenario("quickstart.toml")).expect("quickstart") + &format!("\n[hosts]\nremote = [\"b\", \"c\"]\nlisten = \"tcp/127.0.0.1:{port}\"\nkey_file = \"hosts.key\"\n");
    let file = dir.path.join("three.toml");
    std::fs::write(&file, text).expect("write scenario");
    let single = run(&scenario("quickstart.toml"), &dir.path.join("single"), &["--until", "20"]).expect("the single-host run");
    let join = format!("tcp/127.0.0.1:{port}");
    let _b = HostDaemon::start(&[], &join, "b", &dir.path);
    let _c = HostDaemon::start(&[], &join, "c", &dir.path);
    let s = run(&file, &dir.path.join("three"), &["--until", "20"]).expect("the run over three hosts");
    assert_eq!((s["outcome"].as_str(), s["agents_failed"].as_u64()), (Some("completed"), Some(0)), "{s:#}");
    let hosts: Vec<(&str, u64)> = s["hosts"].as_array().expect("hosts").iter().map(|h| (h["name"].as_str().unwrap_or(""), h["buoys"].as_u64().unwrap_or(0))).collect();
    assert_eq!(hosts, [("b", 2), ("c", 2)]);
    assert_eq!(s["agent_pids"].as_array().map(Vec::len), Some(2), "b0 and b1 here");
    assert_eq!(s["truth_digest"], single["truth_digest"]);
    assert_eq!(dir.shm_left(), Vec::<String>::new());
}

/// With `[hosts] on_loss = "fail_run"`, a lost host ends the run, which says so, exits non-zero
/// and leaves its recording and nothing else.
#[test]
fn a_lost_host_fails_the_run_when_the_scenario_says_so() {
    let dir = TestDir::new("host-fail-run");
    let port = 22000 + (std::process::id() % 20000) as u16;
    let text = std::fs::read_to_string(scenario("quickstart.toml")).expect("quickstart")
        + &format!("\n[hosts]\nremote = [\"b\"]\nlisten = \"tcp/127.0.0.1:{port}\"\nkey_file = \"hosts.key\"\non_loss = \"fail_run\"\n");
    let file = dir.path.join("fail-run.toml");
    std::fs::write(&file, text).expect("write scenario");
    let join = format!("tcp/127.0.0.1:{port}");
    let host = HostDaemon::start(&[], &join, "b", &dir.path);
    let out = dir.path.join("run");
    let mut o = Orchestrator::start(&file, &out, &["--realtime", "2"]);
    wait_for_tick(&out, 30, WATCHDOG);
    host.signal(Signal::SIGKILL);
    let status = o.wait(WATCHDOG);
    assert!(!status.success());
    let s = summary(&out).expect("summary");
    assert_eq!(s["outcome"], "host b lost ([hosts] on_loss = \"fail_run\")", "{s:#}");
    assert_eq!(s["hosts"][0]["state"], "lost");
    let ticks = truth_ticks_without_gap(&mcap_messages(&out.join("run.mcap")).expect("a whole recording"));
    assert_eq!(Some(ticks), s["ticks_recorded"].as_u64());
    assert!(o.children().is_empty());
    // The killed daemon could not remove its own iceoryx2 nodes; the next one on this machine
    // does, as it starts.
    drop(host);
    let next = HostDaemon::start(&[], &join, "b", &dir.path);
    wait_for_text(&next.log, "joining", WATCHDOG);
    drop(next);
    assert_eq!(dir.shm_left(), Vec::<String>::new());
}

/// The field build's serial lines are one machine's pseudo-terminals: a run over several hosts
/// with `--hardware serial` is refused before anything starts, and says why.
#[test]
fn the_field_build_over_several_hosts_is_refused_before_anything_starts() {
    let dir = TestDir::new("host-serial");
    let text = std::fs::read_to_string(scenario("quickstart.toml")).expect("quickstart") + "\n[hosts]\nremote = [\"b\"]\n";
    let file = dir.path.join("serial.toml");
    std::fs::write(&file, text).expect("write scenario");
    let out = dir.path.join("run");
    let mut o = Orchestrator::start(&file, &out, &["--hardware", "serial", "--realtime", "1"]);
    assert!(!o.wait(WATCHDOG).success());
    let stderr = std::fs::read_to_string(out.with_extension("stderr")).unwrap_or_default();
    assert!(stderr.contains("--hardware serial runs on one host") && stderr.contains("names b"), "{stderr}");
    assert!(!out.join("run.mcap").exists());
}

/// A second host daemon under a name another already holds is told so and stops; the first
/// serves the run.
#[test]
fn a_second_host_daemon_under_a_taken_name_is_told_and_stops() {
    let dir = TestDir::new("host-name-taken");
    let Some(net) = net_hosts("a_second_host_daemon_under_a_taken_name") else { return };
    let join = format!("tcp/{}:7447", net.addr(0));
    let file = two_host_scenario(&dir, &net.addr(0), &["b"], 60.0);
    let out = dir.path.join("run");
    let mut o = Orchestrator::start_under(&net.exec(0, false), &file, &out, &["--until", "10", "--realtime", "2"], &[]);
    let mut first = HostDaemon::start(&net.exec(1, true), &join, "b", &dir.path);
    wait_for_text(&first.log, "offered to the orchestrator", WATCHDOG);
    let second_dir = dir.path.join("second");
    std::fs::create_dir_all(&second_dir).unwrap();
    let mut second = HostDaemon::start(&net.exec(1, true), &join, "b", &second_dir);
    let status = second.wait(WATCHDOG);
    let log = std::fs::read_to_string(&second.log).unwrap_or_default();
    assert!(!status.success() && log.contains("another host daemon named b is connected"), "{status}: {log}");
    assert!(o.wait(WATCHDOG).success());
    let s = summary(&out).expect("summary");
    assert_eq!((s["outcome"].as_str(), s["agents_failed"].as_u64()), (Some("completed"), Some(0)), "{s:#}");
    assert!(first.wait(WATCHDOG).success());
    assert_eq!(dir.shm_left(), Vec::<String>::new());
}

/// A host daemon paused past its session's lease (15 s) loses the run, which fails its buoys and
/// goes on; the daemon, resumed, says what happened to it, not that the orchestrator is gone.
#[test]
fn a_host_paused_past_its_lease_says_what_happened_to_it() {
    let dir = TestDir::new("host-stood-still");
    let Some(net) = net_hosts("a_host_paused_past_its_lease") else { return };
    let join = format!("tcp/{}:7447", net.addr(0));
    let file = two_host_scenario(&dir, &net.addr(0), &["b"], 60.0);
    let mut host = HostDaemon::start(&net.exec(1, true), &join, "b", &dir.path);
    let out = dir.path.join("run");
    let mut o = Orchestrator::start_under(&net.exec(0, false), &file, &out, &["--until", "60", "--realtime", "2"], &[]);
    wait_for_tick(&out, 30, WATCHDOG);
    host.signal(Signal::SIGSTOP);
    std::thread::sleep(Duration::from_secs(15));
    host.signal(Signal::SIGCONT);
    assert!(o.wait(WATCHDOG).success());
    let s = summary(&out).expect("summary");
    assert_eq!((s["outcome"].as_str(), s["agents_failed"].as_u64()), (Some("completed"), Some(3)), "{s:#}");
    host.wait(WATCHDOG);
    let log = std::fs::read_to_string(&host.log).unwrap_or_default();
    assert!(log.contains("this host stood still for 1") && !log.contains("the orchestrator is gone"), "{log}");
    assert_eq!(dir.shm_left(), Vec::<String>::new());
}

/// A run spanning a Slurm allocation (`[hosts] launch = "srun"`): a batch script runs the
/// orchestrator, which starts its two hosts' daemons as job steps (both on the one node here)
/// and stops them with the run; the truth is the single host's. Outside an allocation, or where
/// `srun` cannot start a step, the run says so before anything starts.
#[test]
fn a_run_in_a_slurm_allocation_starts_its_hosts_with_srun_and_matches_the_single_host_digest() {
    let dir = TestDir::new("srun-hosts");
    let port = 24000 + (std::process::id() % 20000) as u16;
    // Listening on every interface: the hosts join at this node's address as Slurm has it.
    let text = std::fs::read_to_string(scenario("quickstart.toml")).expect("quickstart")
        + &format!("\n[hosts]\nremote = [\"b\", \"c\"]\nlisten = \"tcp/0.0.0.0:{port}\"\nlaunch = \"srun\"\njoin_timeout_s = 120.0\n");
    let file = dir.path.join("srun.toml");
    std::fs::write(&file, text).expect("write scenario");
    let orchestrator = binary("orchestrator");
    let outside = Command::new(&orchestrator).arg("run").arg(&file).arg("--out").arg(dir.path.join("outside")).env_remove("SLURM_JOB_ID").output().unwrap();
    let said = String::from_utf8_lossy(&outside.stderr);
    assert!(!outside.status.success() && said.contains("not inside a Slurm allocation"), "{said}");

    let Some(cluster) = slurm_or_skip(&dir, "a_run_in_a_slurm_allocation_starts_its_hosts_with_srun") else { return };
    // In the name of a job that is not there: srun cannot start the steps, and the run says why.
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname").unwrap().trim().split('.').next().unwrap().to_owned();
    let mut no_job = cluster.command(&orchestrator);
    no_job.arg("run").arg(&file).arg("--out").arg(dir.path.join("no-job")).env("SLURM_JOB_ID", "4242424").env("SLURM_JOB_NODELIST", &host);
    let refused = no_job.output().unwrap();
    let said = String::from_utf8_lossy(&refused.stderr);
    assert!(!refused.status.success() && said.contains("job step ended") && said.contains("before the run began"), "{said}");
    assert!(dir.shm_left().is_empty(), "{:?}", dir.shm_left());

    let single = run(&scenario("quickstart.toml"), &dir.path.join("single"), &["--until", "20"]).expect("the single-host run");
    let out = dir.path.join("in-allocation");
    let script = dir.path.join("run.sh");
    std::fs::write(&script, format!("#!/bin/sh\nexec {} run {} --out {} --until 20\n", orchestrator.display(), file.display(), out.display())).unwrap();
    let job_out = dir.path.join("job.out");
    let submitted =
        cluster.command("sbatch").args(["--parsable", "--ntasks=1", "--cpus-per-task=1", "--job-name=bst-srun-test"]).arg(format!("--output={}", job_out.display())).arg(&script).output().unwrap();
    assert!(submitted.status.success(), "{}", String::from_utf8_lossy(&submitted.stderr));
    drained(&cluster);
    let said = std::fs::read_to_string(&job_out).unwrap_or_default();
    eprintln!("the batch job said:\n{said}");
    let s = summary(&out).unwrap_or_else(|e| panic!("no summary from the job: {e}\n{said}"));
    assert_eq!((s["outcome"].as_str(), s["agents_failed"].as_u64()), (Some("completed"), Some(0)), "{s:#}\n{said}");
    let hosts: Vec<(&str, u64, &str)> =
        s["hosts"].as_array().expect("hosts").iter().map(|h| (h["name"].as_str().unwrap_or(""), h["buoys"].as_u64().unwrap_or(0), h["state"].as_str().unwrap_or(""))).collect();
    assert_eq!(hosts, [("b", 2, "completed"), ("c", 2, "completed")], "{said}");
    assert_eq!(s["truth_digest"], single["truth_digest"]);
    eprintln!("in the allocation: {} s of wall time, {} s of it the tick loop; on one host: {} s, {} s", s["wall_time_s"], s["tick_loop_wall_s"], single["wall_time_s"], single["tick_loop_wall_s"]);
    assert!(said.contains("started on node") && said.contains("with srun") && !said.contains("warning: host"), "{said}");
    // Each daemon served its one run and its step ended with it: the job ended, its files are gone.
    for h in ["b", "c"] {
        assert!(out.join(format!("logs/srun-{h}.log")).exists());
    }

    // The job cancelled mid-run (scancel): the orchestrator and the steps are told to stop; the
    // run says it was cut, its recording reads, and no process or file of it is left anywhere.
    // Its world is paused before the cancel, so that the run cannot end first however fast it is.
    let out = dir.path.join("cancelled");
    std::fs::write(&script, format!("#!/bin/sh\nexec {} run {} --out {} --set run.duration_s=600 --realtime 4\n", orchestrator.display(), file.display(), out.display())).unwrap();
    let submitted = cluster.command("sbatch").args(["--parsable", "--ntasks=1", "--cpus-per-task=1"]).arg(format!("--output={}", job_out.display())).arg(&script).output().unwrap();
    assert!(submitted.status.success(), "{}", String::from_utf8_lossy(&submitted.stderr));
    let job = String::from_utf8_lossy(&submitted.stdout).trim().to_owned();
    wait_for_tick(&out, 50, WATCHDOG);
    let world = processes_naming(&out).into_iter().find(|(_, name)| name == "world").expect("the run's world").0;
    nix::sys::signal::kill(nix::unistd::Pid::from_raw(world), Signal::SIGSTOP).unwrap();
    assert!(cluster.command("scancel").arg(&job).status().unwrap().success());
    drained(&cluster);
    let cut = summary(&out).unwrap_or_else(|e| panic!("no summary from the cancelled job: {e}\n{}", std::fs::read_to_string(&job_out).unwrap_or_default()));
    assert_ne!(cut["outcome"], "completed", "{cut}");
    eprintln!("the cancelled run: {} at {} s", cut["outcome"], cut["sim_time_s"]);
    assert!(mcap_messages(&out.join("run.mcap")).is_ok(), "the cut recording does not read");
    let left: Vec<(i32, String)> = [dir.path.join("cancelled"), dir.path.join("in-allocation")].iter().flat_map(|p| processes_naming(p)).collect();
    assert!(left.is_empty(), "left running after the job: {left:?}");
    drop(cluster);
    assert!(dir.shm_left().is_empty(), "{:?}", dir.shm_left());
}
