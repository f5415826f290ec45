//! The emulated swarm end to end: the real orchestrator, world, radio emulator and one agent
//! process per buoy, on the scenarios in `scenarios/`. Guards the lifecycle (nothing outlives a
//! run), determinism, the radio's range cutoff and failure handling. Faults are timed by the
//! simulated tick the recording has reached, never by a wall-clock sleep, and each assertion names
//! the victim.

use std::collections::BTreeSet;
use std::time::{Duration, Instant};

use nix::sys::signal::Signal;
use tests::*;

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
    assert!(dir.shm_left().is_empty(), "{:?}", dir.shm_left());
}

#[test]
fn the_metrics_mark_the_window_the_means_count() {
    let dir = TestDir::new("means-window");
    let path = dir.scenario_from("quickstart.toml", &[("[run]\n", "[run]\nmetrics_from_s = 30.0\n")]);
    let s = run(&path, &dir.path.join("out"), &["--until", "60"]).unwrap();
    let topics = mcap_messages(&dir.path.join("out/run.mcap")).unwrap();
    // Each sample says whether the summary's means count it, so that a plot marks the window:
    // the means are the means of the samples so marked.
    let from_s = s["metrics_from_s"].as_f64().unwrap();
    let samples: Vec<(f64, serde_json::Value)> = topics["/metrics"].iter().map(|(t, j)| (*t as f64 * 1e-9, serde_json::from_slice(j).unwrap())).collect();
    assert!(samples.iter().all(|(t, m)| m["counted"] == (*t >= from_s)), "counted from {from_s} s");
    let counted: Vec<f64> = samples.iter().filter(|(_, m)| m["counted"] == true).map(|(_, m)| m["p_t"].as_f64().unwrap()).collect();
    let mean = counted.iter().sum::<f64>() / counted.len() as f64;
    assert!((mean - s["p_t_mean"].as_f64().unwrap()).abs() < 1e-9, "{mean} from the marked samples, {} in the summary", s["p_t_mean"]);
    assert_eq!((counted.len(), samples.len()), (31, 61), "the window leaves the first 30 s out");
    assert!(dir.shm_left().is_empty(), "{:?}", dir.shm_left());
}

/// `paper-field-22.toml` with every random stream in use within a minute: GPS noise, bias and
/// dropouts, the compass, gusts, a current, and the physical radio with CSMA, bursts and mesh
/// relays.
fn every_stream(dir: &TestDir) -> std::path::PathBuf {
    dir.scenario_from(
        "paper-field-22.toml",
        &[
            ("dropouts_per_hour = 0.5", "dropouts_per_hour = 120.0"),
            ("[radio]                   # the mesh", "[world.current]\ndrift_mps = [0.03, -0.01]\n\n[radio]                   # the mesh"),
            ("model = \"physical\"", "model = \"physical\"\nrelay_hops = 2"),
        ],
    )
}

#[test]
fn one_seed_one_digest_alone_or_alongside_another_run() {
    let dir = TestDir::new("digest");
    let path = every_stream(&dir);
    let until = ["--until", "40"];
    let seed = |s: &'static str| ["--until", "40", "--seed", s];
    let a = run(&path, &dir.path.join("a"), &until).unwrap();
    let b = run(&path, &dir.path.join("b"), &seed("2")).unwrap();
    assert_ne!(a["truth_digest"], b["truth_digest"], "another seed must give another run");
    // The streams were all drawn from: relays, bursts and collisions on the air, GPS dropouts.
    assert!(a["relays_sent"].as_u64().unwrap() > 0, "{a}");
    for reason in ["burst", "collision", "channel_busy"] {
        assert!(a["dropped_by_reason"][reason].as_u64().is_some_and(|n| n > 0), "no {reason}: {}", a["dropped_by_reason"]);
    }
    let topics = mcap_messages(&dir.path.join("a/run.mcap")).unwrap();
    let outages = (0..22).flat_map(|b| topics[&format!("/b{b}/disturbance")].iter()).filter(|(_, json)| serde_json::from_slice::<serde_json::Value>(json).unwrap()["gps_outage"] == true).count();
    assert!(outages > 0, "no GPS dropout in the run: the stream went unused");
    // The same two runs at once, each against its own run alone: cross-talk between runs would
    // carry the other seed's content and change the digest.
    let mut a2 = Orchestrator::start(&path, &dir.path.join("a2"), &until);
    let mut b2 = Orchestrator::start(&path, &dir.path.join("b2"), &seed("2"));
    assert!(a2.wait(WATCHDOG).success());
    assert!(b2.wait(WATCHDOG).success());
    for (out, alone) in [("a2", &a), ("b2", &b)] {
        let s = summary(&dir.path.join(out)).unwrap();
        assert_eq!(s["outcome"], "completed");
        assert_eq!(s["truth_digest"], alone["truth_digest"], "run {out} alongside another differs from the same run alone");
    }
    assert_eq!(a["ticks_recorded"], 401);
    assert!(dir.shm_left().is_empty(), "{:?}", dir.shm_left());
}

#[test]
fn the_papers_22_buoy_field_test_runs() {
    let dir = TestDir::new("field-22");
    let out = dir.path.join("out");
    let s = run(&scenario("paper-field-22.toml"), &out, &["--until", "120"]).unwrap();
    assert_eq!(s["outcome"], "completed");
    assert_eq!((s["agents_started"].as_u64(), s["agents_failed"].as_u64()), (Some(22), Some(0)), "{s}");
    // Every buoy got the mission and heard others, over the physical radio from the shore.
    for b in buoys(&s) {
        assert_eq!(b["mission_seq"], 1, "{b}");
        assert!(b["neighbours_heard"].as_u64().unwrap() >= 5, "{b}");
    }
    // World frames of 22 buoys span several 4 KiB slices; every buoy's state is in every tick.
    let topics = mcap_messages(&out.join("run.mcap")).unwrap();
    assert_eq!(truth_ticks_without_gap(&topics), 1201);
    for (_, json) in &topics["/truth"] {
        let frame: serde_json::Value = serde_json::from_slice(json).unwrap();
        assert_eq!(frame["buoys"].as_array().unwrap().len(), 22);
    }
    // The last buoy's own channels at every detail tick (5 Hz: 601 in 120 s, less the first
    // before it has answered). Its sensors at every GPS fix (5 Hz, out of phase with the detail
    // ticks), and not at the detail ticks besides: once a fix, not twice.
    for topic in ["/b21/sensors", "/b21/telemetry", "/b21/thrusters"] {
        assert!(topics.get(topic).is_some_and(|m| m.len() >= 600), "{topic}: {:?}", topics.get(topic).map(Vec::len));
    }
    let sensors = &topics["/b21/sensors"];
    let fixes = sensors.iter().filter(|(_, json)| !serde_json::from_slice::<serde_json::Value>(json).unwrap()["gps"].is_null()).count();
    assert!(sensors.len() <= 602 && fixes + 2 >= sensors.len(), "{} sensor messages, {fixes} with a fix", sensors.len());
    // Each reception's distance to 1/1024 m and its latency to 2^-30 s, binary fractions (their
    // low bits are zeros, which zstd removes). Within 1e-6 of a whole number of steps, since
    // serde_json's parser (without `float_roundtrip`) can miss a double by its last bit; an
    // exact distance or latency lands anywhere between two steps.
    let whole_steps = |x: f64, bits: i32| (x * f64::from(bits).exp2() - (x * f64::from(bits).exp2()).round()).abs() < 1e-6;
    let mut delivered = 0;
    for (_, json) in &topics["/radio/transmissions"] {
        let tick: serde_json::Value = serde_json::from_slice(json).unwrap();
        for r in tick["transmissions"].as_array().unwrap().iter().flat_map(|t| t["receptions"].as_array().unwrap()) {
            assert!(whole_steps(r["distance_m"].as_f64().unwrap(), 10), "{r}");
            if let Some(latency_s) = r["latency_s"].as_f64() {
                assert!(latency_s > 0.0 && whole_steps(latency_s, 30), "{r}");
                delivered += 1;
            }
        }
    }
    assert!(delivered > 1000, "{delivered} deliveries recorded");
    assert!(dir.shm_left().is_empty(), "{:?}", dir.shm_left());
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
    let at = wait_for_tick(&out, 100, Duration::from_secs(120));
    let victim = o.agent("b3");
    nix::sys::signal::kill(nix::unistd::Pid::from_raw(victim), Signal::SIGKILL).unwrap();
    assert!(o.wait(WATCHDOG).success());
    let s = summary(&out).unwrap();
    assert_eq!(s["outcome"], "completed");
    assert_eq!(s["agents_failed"], 1, "{s}");
    let failed: Vec<_> = buoys(&s).iter().filter(|b| b["failed"] == true).collect();
    assert_eq!((failed.len(), failed[0]["node"].as_str()), (1, Some("b3")), "{failed:?}");
    assert!(failed[0]["failure"].as_str().unwrap().contains("exited: signal: 9"), "{}", failed[0]);
    // Declared when it died, not at start-up or at the end: after the tick it was seen alive at.
    let topics = mcap_messages(&out.join("run.mcap")).unwrap();
    let died = events(&topics).into_iter().find(|(_, e)| e["event"] == "failed").expect("a failed event");
    assert_eq!(died.1["node"], "b3", "{died:?}");
    assert!(died.0 >= at as f64 * 0.1 && died.0 < 90.0, "declared failed at {} s, killed after {} s", died.0, at as f64 * 0.1);
    // The others keep covering the area.
    for b in buoys(&s).iter().filter(|b| b["failed"] == false) {
        assert_eq!(b["inside_area_at_end"], true, "{b}");
    }
    let (start, end) = (s["p_c_start"].as_f64().unwrap(), s["p_c_end"].as_f64().unwrap());
    assert!(end > start + 0.3, "P_C went from {start} to {end}");
    assert!(!alive(victim));
    assert!(dir.shm_left().is_empty(), "{:?}", dir.shm_left());
}

/// Kills the orchestrator outright; every one of its `children` must then go (waited for, at
/// most 30 s) and leave nothing in `/dev/shm`.
fn kill_and_expect_nothing_left(o: &Orchestrator, children: &[(i32, String)], dir: &TestDir) {
    o.signal(Signal::SIGKILL);
    let deadline = std::time::Instant::now() + Duration::from_secs(30);
    while children.iter().any(|(pid, _)| alive(*pid)) && std::time::Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(50));
    }
    let left: Vec<_> = children.iter().filter(|(pid, _)| alive(*pid)).collect();
    assert!(left.is_empty(), "still running after the orchestrator's death: {left:?}");
    assert!(dir.shm_left().is_empty(), "{:?}", dir.shm_left());
}

/// The quickstart started in `dir` (recording in `out/`) at half real time, once its tick 30 is
/// recorded, with the orchestrator's children then.
fn quickstart_under_way(dir: &TestDir) -> (Orchestrator, Vec<(i32, String)>) {
    let out = dir.path.join("out");
    let o = Orchestrator::start(&scenario("quickstart.toml"), &out, &["--realtime", "2"]);
    wait_for_tick(&out, 30, Duration::from_secs(120));
    let children = o.children();
    (o, children)
}

#[test]
fn killing_the_orchestrator_leaves_nothing_behind() {
    let dir = TestDir::new("kill-orchestrator");
    let (o, children) = quickstart_under_way(&dir);
    assert!(children.iter().filter(|(_, n)| n == "agent").count() == 6, "{children:?}");
    kill_and_expect_nothing_left(&o, &children, &dir);
    // What was recorded up to the kill is readable, in order, at least to the tick seen before.
    let topics = mcap_messages_so_far(&o.out.join("run.mcap")).unwrap();
    assert!(truth_ticks_without_gap(&topics) >= 31, "the recording lost what it had");
}

/// The same with the world paused (SIGSTOP) as the orchestrator dies: the kernel wakes a stopped
/// process whose parent is gone with SIGHUP and SIGCONT, and SIGHUP's default would kill the
/// world before it could clean up (60 iceoryx2 files left in /dev/shm, seen).
#[test]
fn killing_the_orchestrator_while_the_world_is_paused_leaves_nothing_behind() {
    let dir = TestDir::new("kill-orchestrator-paused-world");
    let (o, children) = quickstart_under_way(&dir);
    let world = children.iter().find(|(_, n)| n == "world").expect("a world").0;
    nix::sys::signal::kill(nix::unistd::Pid::from_raw(world), Signal::SIGSTOP).unwrap();
    kill_and_expect_nothing_left(&o, &children, &dir);
}

#[test]
fn sigterm_ends_the_run_cleanly_with_a_recording() {
    let dir = TestDir::new("sigterm");
    let out = dir.path.join("out");
    let mut o = Orchestrator::start(&scenario("quickstart.toml"), &out, &["--realtime", "2"]);
    let seen = wait_for_tick(&out, 20, Duration::from_secs(120));
    let children = o.children();
    o.signal(Signal::SIGTERM);
    let status = o.wait(Duration::from_secs(60));
    assert!(!status.success(), "an interrupted run must not report success");
    let s = summary(&out).unwrap();
    assert_eq!(s["outcome"], "interrupted");
    assert!(children.iter().all(|(pid, _)| !alive(*pid)));
    assert!(dir.shm_left().is_empty(), "{:?}", dir.shm_left());
    // The recording is closed properly (footer read strictly), and holds every tick from 0 to the
    // last the world closed, without a gap, past the one seen before the signal.
    let topics = mcap_messages(&out.join("run.mcap")).unwrap();
    let ticks = truth_ticks_without_gap(&topics);
    assert!(ticks > seen, "{ticks} ticks recorded, tick {seen} was seen before the signal");
    assert_eq!(s["ticks_run"], ticks, "{s}");
    assert_eq!(s["ticks_recorded"], ticks, "{s}");
}

#[test]
fn a_hung_agent_is_declared_failed_after_the_grace_period() {
    let dir = TestDir::new("hung-agent");
    let path = dir.scenario_from("quickstart.toml", &[("seed = 1\n", "seed = 1\ngrace_s = 5.0\n")]);
    let out = dir.path.join("out");
    let mut o = Orchestrator::start(&path, &out, &["--until", "60", "--realtime", "10"]);
    let seen = wait_for_tick(&out, 50, Duration::from_secs(120));
    let victim = o.agent("b2");
    // Stopped, not dead: only the grace period can tell.
    nix::sys::signal::kill(nix::unistd::Pid::from_raw(victim), Signal::SIGSTOP).unwrap();
    let stopped = Instant::now();
    wait_for_text(&out.join("logs/world.log"), "did not answer tick", Duration::from_secs(60));
    let noticed = stopped.elapsed();
    assert!(o.wait(WATCHDOG).success());
    let s = summary(&out).unwrap();
    assert_eq!(s["agents_failed"], 1, "{s}");
    let failed = buoys(&s).iter().find(|b| b["failed"] == true).unwrap();
    assert_eq!(failed["node"], "b2", "the stopped buoy is the failed one: {failed}");
    let reason = failed["failure"].as_str().unwrap();
    assert!(reason.contains("within 5.0 s"), "{reason}");
    // The grace period decided it: not before 5 s of wall-clock time had passed (it cannot be
    // sooner), at a tick after the one recorded before the stop.
    assert!(noticed >= Duration::from_secs(5), "declared failed {noticed:?} after the stop");
    let tick: u64 = reason.split("tick ").nth(1).and_then(|r| r.split(' ').next()).and_then(|t| t.parse().ok()).expect("the tick in the reason");
    assert!(tick > seen, "failed at tick {tick}, but tick {seen} was recorded before the stop");
    let topics = mcap_messages(&out.join("run.mcap")).unwrap();
    let event = events(&topics).into_iter().find(|(_, e)| e["event"] == "failed").expect("a failed event");
    assert_eq!(event.1["node"], "b2", "{event:?}");
    assert!((event.0 - tick as f64 * 0.1).abs() < 0.15, "the event at {} s, the reason says tick {tick}", event.0);
    assert!(!alive(victim), "the stopped agent outlived its run");
    assert!(dir.shm_left().is_empty(), "{:?}", dir.shm_left());
}

/// Three hundred buoy processes end to end, with the radio at a realistic range (about 25 others
/// in range): nothing fails, every tick the world ran is in the recording, and nothing is left.
#[test]
fn three_hundred_buoys_run_end_to_end_and_leave_nothing() {
    let dir = TestDir::new("fleet-300");
    let range = swarm_bench::run::range_for_neighbours(25.0);
    let path = dir.path.join("fleet-300.toml");
    std::fs::write(&path, swarm_bench::run::run_scenario_text(300, 5.0, 1.0, false, Some(range))).unwrap();
    let out = dir.path.join("out");
    let s = run(&path, &out, &[]).unwrap();
    assert_eq!(s["outcome"], "completed", "{}", s["outcome"]);
    assert_eq!((s["agents_started"].as_u64(), s["agents_failed"].as_u64()), (Some(300), Some(0)));
    assert_eq!(s["ticks_run"], s["ticks_recorded"]);
    let topics = mcap_messages(&out.join("run.mcap")).unwrap();
    assert_eq!(truth_ticks_without_gap(&topics), s["ticks_recorded"].as_u64().unwrap());
    assert_eq!(s["ticks_recorded"], 51, "5 s at 10 Hz, ticks 0 to 50");
    // Every buoy is in every truth frame.
    for (_, json) in &topics["/truth"] {
        let v: serde_json::Value = serde_json::from_slice(json).unwrap();
        assert_eq!(v["buoys"].as_array().unwrap().len(), 300);
    }
    // Every buoy heard its neighbours, not the fleet, and the ground station's mission.
    for b in buoys(&s) {
        let heard = b["beacon_senders_delivered"].as_u64().unwrap();
        assert!((5..=60).contains(&heard), "{b}");
        assert!(b["mission_seq"].is_u64(), "{b}");
    }
    assert!(s["dropped_out_of_range"].as_u64().unwrap() > 0);
    let pids: Vec<i32> = s["agent_pids"].as_array().unwrap().iter().map(|p| p.as_i64().unwrap() as i32).collect();
    assert!(pids.iter().all(|p| !alive(*p)), "an agent outlived the run");
    assert!(dir.shm_left().is_empty(), "{:?}", dir.shm_left());
}
