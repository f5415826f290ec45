//! The emulated swarm end to end: the real orchestrator, world, radio emulator and one agent
//! process per buoy, on the scenarios in `scenarios/`. Guards the lifecycle (nothing outlives a
//! run), determinism, the radio's range cutoff and failure handling.

use std::collections::BTreeSet;
use std::time::Duration;

use nix::sys::signal::Signal;
use testbed_e2e::*;

fn buoys(summary: &serde_json::Value) -> &Vec<serde_json::Value> {
    summary["buoys"].as_array().expect("buoys")
}

#[test]
fn quickstart_runs_to_the_end() {
    let dir = TestDir::new("quickstart");
    let s = run(&scenario("quickstart.toml"), &dir.path.join("out"), &[]).unwrap();
    assert_eq!(s["outcome"], "completed");
    assert_eq!(s["agents_started"], 6);
    assert_eq!(s["agents_failed"], 0);
    assert!((s["sim_time_s"].as_f64().unwrap() - 90.0).abs() < 1e-9, "{}", s["sim_time_s"]);

    // Every agent was its own OS process.
    let pids: BTreeSet<u64> = s["agent_pids"].as_array().unwrap().iter().map(|p| p.as_u64().unwrap()).collect();
    assert_eq!(pids.len(), 6, "{pids:?}");
    assert!(!pids.contains(&(std::process::id() as u64)));

    for b in buoys(&s) {
        // Beacons from every other buoy, and the ground station's mission.
        assert_eq!(b["neighbours_heard"], 5, "{b}");
        assert_eq!(b["beacon_senders_delivered"], 5, "{b}");
        assert_eq!(b["mission_seq"], 1, "{b}");
        assert_eq!(b["inside_area_at_end"], true, "{b}");
    }
    let (start, end) = (s["p_c_start"].as_f64().unwrap(), s["p_c_end"].as_f64().unwrap());
    assert!(end > start + 0.3, "P_C went from {start} to {end}");

    // The recording has each kind of record.
    let topics = mcap_messages(&dir.path.join("out/run.mcap")).unwrap();
    assert_eq!(topics["/truth"].len(), 901);
    for topic in ["/scene", "/metrics", "/radio/transmissions", "/b0/sensors", "/b0/thrusters", "/b5/telemetry"] {
        assert!(topics.get(topic).is_some_and(|m| !m.is_empty()), "no {topic} in the recording");
    }
    assert!(stale_shm().is_empty(), "{:?}", stale_shm());
}

#[test]
fn one_seed_one_digest() {
    let dir = TestDir::new("digest");
    let until = ["--until", "30"];
    let a = run(&scenario("quickstart.toml"), &dir.path.join("a"), &until).unwrap();
    let b = run(&scenario("quickstart.toml"), &dir.path.join("b"), &until).unwrap();
    let c = run(&scenario("quickstart.toml"), &dir.path.join("c"), &["--until", "30", "--seed", "7"]).unwrap();
    assert_eq!(a["truth_digest"], b["truth_digest"]);
    assert_ne!(a["truth_digest"], c["truth_digest"]);
    assert_eq!(a["ticks_recorded"], 301);
}

#[test]
fn radio_range_below_the_spacing_silences_the_swarm() {
    let dir = TestDir::new("range");
    let path = dir.scenario_from("quickstart.toml", &[("range_m = 300.0", "range_m = 1.0")]);
    let s = run(&path, &dir.path.join("out"), &["--until", "20"]).unwrap();
    for b in buoys(&s) {
        assert_eq!(b["beacons_received"], 0, "{b}");
        assert_eq!(b["neighbours_heard"], 0, "{b}");
    }
    let sent = s["messages_sent"].as_u64().unwrap();
    assert!(sent > 0);
    assert_eq!(s["messages_delivered"], 0);
    // Each transmission has 6 receivers (5 buoys and the ground station, or 6 buoys).
    assert_eq!(s["dropped_out_of_range"].as_u64().unwrap(), 6 * sent, "{s}");
}

#[test]
fn a_killed_agent_is_declared_failed_and_the_run_goes_on() {
    let dir = TestDir::new("kill-agent");
    let out = dir.path.join("out");
    let mut o = Orchestrator::start(&scenario("quickstart.toml"), &out, &["--realtime", "6"]);
    wait_for_text(&out.join("logs/world.log"), "all nodes ready", Duration::from_secs(60));
    std::thread::sleep(Duration::from_secs(2));
    let victim = o.children().into_iter().find(|(_, name)| name == "agent").expect("an agent process");
    nix::sys::signal::kill(nix::unistd::Pid::from_raw(victim.0), Signal::SIGKILL).unwrap();
    assert!(o.wait(WATCHDOG).success());
    let s = summary(&out).unwrap();
    assert_eq!(s["outcome"], "completed");
    assert_eq!(s["agents_failed"], 1, "{s}");
    let failed: Vec<_> = buoys(&s).iter().filter(|b| b["failed"] == true).collect();
    assert_eq!(failed.len(), 1);
    assert!(failed[0]["failure"].as_str().unwrap().contains("exited"), "{}", failed[0]);
    // The others keep covering the area.
    for b in buoys(&s).iter().filter(|b| b["failed"] == false) {
        assert_eq!(b["inside_area_at_end"], true, "{b}");
    }
    let (start, end) = (s["p_c_start"].as_f64().unwrap(), s["p_c_end"].as_f64().unwrap());
    assert!(end > start + 0.3, "P_C went from {start} to {end}");
    assert!(stale_shm().is_empty(), "{:?}", stale_shm());
}

#[test]
fn killing_the_orchestrator_leaves_nothing_behind() {
    let dir = TestDir::new("kill-orchestrator");
    let out = dir.path.join("out");
    let o = Orchestrator::start(&scenario("quickstart.toml"), &out, &["--realtime", "2"]);
    wait_for_text(&out.join("logs/world.log"), "all nodes ready", Duration::from_secs(60));
    std::thread::sleep(Duration::from_secs(3));
    let children = o.children();
    assert!(children.iter().filter(|(_, n)| n == "agent").count() == 6, "{children:?}");
    o.signal(Signal::SIGKILL);
    let deadline = std::time::Instant::now() + Duration::from_secs(30);
    while children.iter().any(|(pid, _)| alive(*pid)) && std::time::Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(50));
    }
    let left: Vec<_> = children.iter().filter(|(pid, _)| alive(*pid)).collect();
    assert!(left.is_empty(), "still running after the orchestrator's death: {left:?}");
    assert!(stale_shm().is_empty(), "{:?}", stale_shm());
    // What was recorded up to the kill is readable.
    let topics = mcap_messages(&out.join("run.mcap")).unwrap();
    assert!(topics.get("/truth").is_some_and(|t| !t.is_empty()), "nothing readable in the recording");
}

#[test]
fn sigterm_ends_the_run_cleanly_with_a_recording() {
    let dir = TestDir::new("sigterm");
    let out = dir.path.join("out");
    let mut o = Orchestrator::start(&scenario("quickstart.toml"), &out, &["--realtime", "2"]);
    wait_for_text(&out.join("logs/world.log"), "all nodes ready", Duration::from_secs(60));
    std::thread::sleep(Duration::from_secs(2));
    let children = o.children();
    o.signal(Signal::SIGTERM);
    let status = o.wait(Duration::from_secs(60));
    assert!(!status.success(), "an interrupted run must not report success");
    let s = summary(&out).unwrap();
    assert_eq!(s["outcome"], "interrupted");
    assert!(children.iter().all(|(pid, _)| !alive(*pid)));
    assert!(stale_shm().is_empty(), "{:?}", stale_shm());
    let topics = mcap_messages(&out.join("run.mcap")).unwrap();
    let ticks = topics["/truth"].len() as u64;
    assert_eq!(ticks, s["ticks_recorded"].as_u64().unwrap());
    assert!(ticks > 0);
}

#[test]
fn two_runs_at_once_do_not_interfere() {
    let dir = TestDir::new("parallel");
    let until = ["--until", "20"];
    let solo = run(&scenario("quickstart.toml"), &dir.path.join("solo"), &until).unwrap();
    let mut a = Orchestrator::start(&scenario("quickstart.toml"), &dir.path.join("a"), &until);
    let mut b = Orchestrator::start(&scenario("quickstart.toml"), &dir.path.join("b"), &until);
    assert!(a.wait(WATCHDOG).success());
    assert!(b.wait(WATCHDOG).success());
    for out in ["a", "b"] {
        let s = summary(&dir.path.join(out)).unwrap();
        assert_eq!(s["outcome"], "completed");
        assert_eq!(s["truth_digest"], solo["truth_digest"], "run {out} differs from the same run alone");
    }
}

#[test]
fn a_hung_agent_is_declared_failed_after_the_grace_period() {
    let dir = TestDir::new("hung-agent");
    let path = dir.scenario_from("quickstart.toml", &[("seed = 1\n", "seed = 1\ngrace_s = 5.0\n")]);
    let out = dir.path.join("out");
    let mut o = Orchestrator::start(&path, &out, &["--until", "60", "--realtime", "10"]);
    wait_for_text(&out.join("logs/world.log"), "all nodes ready", Duration::from_secs(60));
    let victim = o.children().into_iter().find(|(_, name)| name == "agent").expect("an agent process");
    // Stopped, not dead: only the grace period can tell.
    nix::sys::signal::kill(nix::unistd::Pid::from_raw(victim.0), Signal::SIGSTOP).unwrap();
    assert!(o.wait(WATCHDOG).success());
    let s = summary(&out).unwrap();
    assert_eq!(s["agents_failed"], 1, "{s}");
    let failed = buoys(&s).iter().find(|b| b["failed"] == true).unwrap();
    assert!(failed["failure"].as_str().unwrap().contains("did not answer"), "{failed}");
    assert!(!alive(victim.0), "the stopped agent outlived its run");
    assert!(stale_shm().is_empty(), "{:?}", stale_shm());
}
