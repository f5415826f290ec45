//! The operator in the loop: commands sent with `orchestrator ctl` while a run goes on travel as
//! signed missions over the emulated radio (recall, hold) or act on the world and the radio
//! (kill, GPS outage, jam, partition); the run writes them to `operator.toml`, whose replay
//! reproduces the run's truth; the control socket survives garbage.

use std::io::{Read, Write};
use std::os::unix::net::UnixStream;
use std::path::Path;
use std::time::Duration;

use swarm_core::Vec2;
use tests::*;

fn ctl(run: &Path, args: &[&str]) -> (bool, String) {
    let o = std::process::Command::new(binary("orchestrator")).arg("ctl").arg(run).args(args).output().unwrap();
    (o.status.success(), format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr)))
}

/// Every buoy's position in every `/truth` frame, by tick.
fn tracks(out: &Path) -> Vec<Vec<Vec2>> {
    let topics = mcap_messages(&out.join("run.mcap")).unwrap();
    topics["/truth"]
        .iter()
        .map(|(_, json)| {
            let frame: serde_json::Value = serde_json::from_slice(json).unwrap();
            frame["buoys"].as_array().unwrap().iter().map(|b| Vec2::new(b["x"].as_f64().unwrap(), b["y"].as_f64().unwrap())).collect()
        })
        .collect()
}

#[test]
fn a_recall_sent_with_ctl_brings_every_buoy_home_and_its_replay_is_the_same_run() {
    let dir = TestDir::new("recall");
    let file = dir.scenario_from("quickstart.toml", &[("duration_s = 90.0", "duration_s = 200.0")]);
    let out = dir.path.join("live");
    // Paced, so that the command meets the run in its first minute; where exactly does not matter.
    let mut run = Orchestrator::start(&file, &out, &["--realtime", "8"]);
    wait_for_tick(&out, 400, WATCHDOG);
    let (ok, said) = ctl(&out, &["recall"]);
    assert!(ok && said.starts_with("ok: recall at t = "), "{said}");
    assert!(run.wait(WATCHDOG).success());
    let s = summary(&out).unwrap();
    assert_eq!((s["outcome"].as_str(), s["agents_failed"].as_u64()), (Some("completed"), Some(0)), "{s}");

    // Every buoy is back within 5 m of where it was launched, having left it.
    let track = tracks(&out);
    let (first, last) = (&track[0], track.last().unwrap());
    for (i, (home, end)) in first.iter().zip(last).enumerate() {
        let farthest = track.iter().map(|t| (t[i] - home).norm()).fold(0.0, f64::max);
        assert!(farthest > 8.0, "b{i} never left its launch point ({farthest:.1} m)");
        assert!((end - home).norm() < 5.0, "b{i} ends {:.1} m from its launch point", (end - home).norm());
    }
    // It reached them as a mission: each buoy holds the recall's sequence number.
    assert!(s["buoys"].as_array().unwrap().iter().all(|b| b["mission_seq"] == 2), "{s}");
    let topics = mcap_messages(&out.join("run.mcap")).unwrap();
    let recalls: Vec<f64> = events(&topics).into_iter().filter(|(_, e)| e["event"] == "operator" && e["reason"] == "recall").map(|(t, _)| t).collect();
    assert_eq!(recalls.len(), 1, "one recall on /events");

    // The run's operator.toml, replayed in lockstep, gives the same truth.
    let operator = std::fs::read_to_string(out.join("operator.toml")).unwrap();
    let at_s: f64 = operator.lines().find_map(|l| l.strip_prefix("at_s = ")).and_then(|v| v.parse().ok()).unwrap();
    assert!(operator.contains("command = \"recall\"") && (at_s - recalls[0]).abs() < 1e-9, "{operator}");
    let replay = dir.path.join("replay");
    let again = tests::run(&file, &replay, &["--replay-operator", out.join("operator.toml").to_str().unwrap()]).unwrap();
    assert_eq!(again["truth_digest"], s["truth_digest"], "the replay must reproduce the rehearsal");
    // Without the operator, another run.
    let plain = tests::run(&file, &dir.path.join("plain"), &[]).unwrap();
    assert_ne!(plain["truth_digest"], s["truth_digest"]);
    assert!(dir.shm_left().is_empty(), "{:?}", dir.shm_left());
}

const SCRIPT: &str = r#"
[[operator]]
at_s = 20.0
command = "hold"

[[operator]]
at_s = 25.0
command = "gps-outage"
buoy = "b1"
seconds = 5.0

[[operator]]
at_s = 30.0
command = "jam"
seconds = 3.0

[[operator]]
at_s = 35.0
command = "partition"
groups = [["b0", "b1", "b2"], ["b3", "b4", "b5", "gs"]]
seconds = 4.0

[[operator]]
at_s = 40.0
command = "kill"
buoy = "b3"

[[operator]]
at_s = 45.0
command = "resume"
"#;

#[test]
fn a_scripted_operator_holds_jams_partitions_kills_and_resumes() {
    let dir = TestDir::new("scripted-operator");
    let file = dir.scenario_from("quickstart.toml", &[("[radio]", &format!("{SCRIPT}\n[radio]"))]);
    let out = dir.path.join("run");
    let s = tests::run(&file, &out, &[]).unwrap();
    assert_eq!(s["outcome"], "completed", "{s}");

    // The kill: b3 is down from 40 s, its process gone, the reason on record.
    let failed: Vec<&serde_json::Value> = s["buoys"].as_array().unwrap().iter().filter(|b| b["failed"] == true).collect();
    assert_eq!(failed.len(), 1, "{s}");
    assert_eq!((failed[0]["node"].as_str(), failed[0]["failure"].as_str()), (Some("b3"), Some("killed by the operator")));
    let pid = s["agent_pids"][3].as_i64().unwrap() as i32;
    assert!(!alive(pid), "b3's process must be gone");

    let topics = mcap_messages(&out.join("run.mcap")).unwrap();
    let json = |topic: &str| -> Vec<(f64, serde_json::Value)> { topics[topic].iter().map(|(t, j)| (*t as f64 * 1e-9, serde_json::from_slice(j).unwrap())).collect() };
    // The GPS outage: b1 had no fix from 25 to 30 s, and had one on either side.
    let b1 = json("/b1/disturbance");
    let out_at = |t0: f64, t1: f64| b1.iter().filter(|(t, _)| *t >= t0 && *t < t1).all(|(_, d)| d["gps_outage"] == true);
    assert!(out_at(25.2, 29.9), "no fix during the outage");
    assert!(b1.iter().filter(|(t, _)| (20.0..24.9).contains(t) || (30.2..35.0).contains(t)).all(|(_, d)| d["gps_outage"] == false));
    // The jam and the partition: the radio dropped messages for each, within their windows.
    let dropped = &s["dropped_by_reason"];
    assert!(dropped["jammed"].as_u64().unwrap_or(0) > 0 && dropped["partition"].as_u64().unwrap_or(0) > 0, "{dropped}");
    // The hold: from 20 s (plus the radio's 0.1 s) until the resume at 45 s the buoys stay within
    // a couple of metres of where it found them; after the resume they move on.
    let track = tracks(&out);
    let at = |t: f64| &track[(t * 10.0).round() as usize];
    for i in [0usize, 1, 2, 4, 5] {
        let drift = (at(44.0)[i] - at(22.0)[i]).norm();
        assert!(drift < 3.0, "b{i} moved {drift:.1} m under the hold");
    }
    let moved: f64 = [0usize, 1, 2, 4, 5].iter().map(|&i| (at(80.0)[i] - at(45.0)[i]).norm()).sum();
    assert!(moved > 5.0, "the buoys must resume: {moved:.1} m in all");
    // Every command is on /events at its time.
    let taken: Vec<(f64, String)> = events(&topics).into_iter().filter(|(_, e)| e["event"] == "operator").map(|(t, e)| ((t * 10.0).round() / 10.0, e["reason"].as_str().unwrap().to_owned())).collect();
    let names: Vec<&str> = taken.iter().map(|(_, r)| r.split(' ').next().unwrap()).collect();
    assert_eq!(names, ["hold", "gps-outage", "jam", "partition", "kill", "resume"], "{taken:?}");
    assert_eq!(taken.iter().map(|(t, _)| *t).collect::<Vec<_>>(), [20.0, 25.0, 30.0, 35.0, 40.0, 45.0]);

    // The same entries, replayed into the plain scenario, are the same run.
    let plain = dir.scenario_from("quickstart.toml", &[]);
    let again = tests::run(&plain, &dir.path.join("replay"), &["--replay-operator", out.join("operator.toml").to_str().unwrap()]).unwrap();
    assert_eq!(again["truth_digest"], s["truth_digest"]);
    assert!(dir.shm_left().is_empty(), "{:?}", dir.shm_left());
}

fn raw(socket: &Path, bytes: &[u8]) -> String {
    let mut s = UnixStream::connect(socket).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(30))).unwrap();
    let _ = s.write_all(bytes);
    let _ = s.shutdown(std::net::Shutdown::Write);
    let mut answer = String::new();
    let _ = s.read_to_string(&mut answer);
    answer
}

#[test]
fn the_control_socket_refuses_garbage_and_the_run_goes_on() {
    use std::os::unix::fs::PermissionsExt;
    let dir = TestDir::new("ctl-garbage");
    let file = dir.scenario_from("quickstart.toml", &[("duration_s = 90.0", "duration_s = 60.0")]);
    let out = dir.path.join("run");
    let mut run = Orchestrator::start(&file, &out, &["--realtime", "3"]);
    wait_for_tick(&out, 20, WATCHDOG);
    let socket = out.join("ctl.sock");
    assert_eq!(std::fs::metadata(&socket).unwrap().permissions().mode() & 0o777, 0o600, "only its owner may command the swarm");
    let cases: Vec<(Vec<u8>, &str)> = vec![
        (b"garbage\n".to_vec(), "not a command"),
        (vec![0xff, 0xfe, 0x00, b'\n'], "error"),
        (b"".to_vec(), "no command"),
        (vec![b'{'; 20_000], "at most"),
        (b"{\"command\": \"self-destruct\"}\n".to_vec(), "unknown variant"),
        (b"{\"command\": \"kill\", \"buoy\": \"b99\"}\n".to_vec(), "no buoy"),
        (b"{\"command\": \"kill\"}\n".to_vec(), "needs buoy"),
        (b"{\"command\": \"jam\", \"seconds\": -1}\n".to_vec(), "positive"),
        (b"{\"command\": \"hold\", \"buoy\": \"b1\"}\n".to_vec(), "does not apply"),
        (b"{\"command\": \"area\", \"area\": {\"shape\": \"disk\", \"radius_m\": 0.0}}\n".to_vec(), "positive"),
        (b"{\"command\": \"partition\", \"groups\": [[\"b0\"], [\"mallory\"]], \"seconds\": 3}\n".to_vec(), "no radio node"),
        (b"{\"command\": \"partition\", \"groups\": [[\"b0\"], []], \"seconds\": 3}\n".to_vec(), "group 2 is empty"),
        (b"{\"command\": \"partition\", \"groups\": [[\"b0\"], [\"b1\", \"b0\"]], \"seconds\": 3}\n".to_vec(), "b0 is in two groups"),
        (b"{\"command\": \"gps-outage\", \"buoy\": \"b0\", \"seconds\": 1e308}\n".to_vec(), "at most the run's 60 s"),
        (b"{\"command\": \"restart\", \"buoy\": \"b1\", \"seconds\": 1e308}\n".to_vec(), "at most the run's 60 s"),
        // Once taken here and then refused by the replay of the run's own operator.toml; and an
        // area too large to measure (P_C came out NaN).
        (b"{\"command\": \"jam\", \"seconds\": 5, \"center_m\": [1e308, 1e308]}\n".to_vec(), "center_m: must be within 100 km"),
        (b"{\"command\": \"area\", \"area\": {\"shape\": \"disk\", \"radius_m\": 1e308}}\n".to_vec(), "area.radius_m: must be at most 100 km"),
        (b"{\"command\": \"area\", \"area\": {\"shape\": \"peanut\", \"r0_m\": 1e308}}\n".to_vec(), "area.r0_m: must be at most 100 km"),
    ];
    for (bytes, expected) in &cases {
        let answer = raw(&socket, bytes);
        assert!(answer.starts_with("error") && answer.contains(expected), "{:?}: {answer}", String::from_utf8_lossy(&bytes[..bytes.len().min(40)]));
    }
    // A connection that says nothing is dropped in time, and does not block the next.
    let silent = UnixStream::connect(&socket).unwrap();
    // A command sent with a time of its own is taken at the ground station's tick, not at that time.
    let answer = raw(&socket, b"{\"command\": \"hold\", \"at_s\": 0.5}\n");
    assert!(answer.starts_with("ok: hold at t = ") && !answer.contains("t = 0.5 s"), "{answer}");
    drop(silent);
    assert!(run.wait(WATCHDOG).success());
    let s = summary(&out).unwrap();
    assert_eq!((s["outcome"].as_str(), s["agents_failed"].as_u64()), (Some("completed"), Some(0)), "{s}");
    assert!(!socket.exists(), "the socket goes with the run");
    let operator = std::fs::read_to_string(out.join("operator.toml")).unwrap();
    assert_eq!(operator.matches("[[operator]]").count(), 1, "only the one good command: {operator}");
    let (ok, said) = ctl(&out, &["hold"]);
    assert!(!ok && said.contains("its run has ended"), "{said}");
}

/// Whatever a run takes from the operator it writes, and what it writes replays to the same
/// truth: a scenario of 110,000 `[[operator]]` entries (its operator.toml, some 4.7 MB, was once
/// past what a replay read), commands sent live at a distant but valid point and over a
/// polygon of many vertices, each written at its tick's time to the nanosecond (`7.6`, once
/// `7.6000000000000005`).
#[test]
fn what_a_run_takes_from_the_operator_it_writes_and_replays_to_the_same_truth() {
    let dir = TestDir::new("operator-replays");
    let entries: String = (0..110_000).map(|k| format!("{{at_s = {:.1}, command = \"{}\"}},\n", 1.0 + (k % 880) as f64 * 0.1, if k % 2 == 0 { "hold" } else { "resume" })).collect();
    let text = format!("operator = [\n{entries}]\n\n{}", std::fs::read_to_string(scenario("quickstart.toml")).unwrap());
    let file = dir.path.join("many.toml");
    std::fs::write(&file, text).unwrap();
    let out = dir.path.join("live");
    let mut run = Orchestrator::start(&file, &out, &["--realtime", "4"]);
    wait_for_tick(&out, 100, WATCHDOG);
    let vertices: String = (0..400)
        .map(|k| {
            let a = k as f64 * std::f64::consts::TAU / 400.0;
            format!("[{:.3}, {:.3}], ", 12.0 * a.cos(), 12.0 * a.sin())
        })
        .collect();
    let polygon = dir.path.join("polygon.toml");
    std::fs::write(&polygon, format!("[area]\nshape = \"polygon\"\nvertices_m = [{vertices}]\n")).unwrap();
    for args in [&["jam", "3", "--center-m", "60000", "-40000", "--radius-m", "10"][..], &["area", "--file", polygon.to_str().unwrap()]] {
        let (ok, said) = ctl(&out, args);
        assert!(ok, "{args:?}: {said}");
    }
    assert!(run.wait(WATCHDOG).success());
    let s = summary(&out).unwrap();
    assert_eq!(s["outcome"], "completed", "{s}");
    let operator = std::fs::read_to_string(out.join("operator.toml")).unwrap();
    assert!(operator.len() > 4 << 20 && operator.matches("[[operator]]").count() == 110_002, "{} bytes", operator.len());
    for line in operator.lines().filter(|l| l.starts_with("at_s = ")) {
        let decimals = line.split('.').nth(1).map_or(0, str::len);
        assert!(decimals <= 9, "{line}: more than the nanosecond");
    }
    assert!(operator.contains("at_s = 7.6\n"), "the tick at 7.6 s, written as such");
    let again = tests::run(&scenario("quickstart.toml"), &dir.path.join("replay"), &["--replay-operator", out.join("operator.toml").to_str().unwrap()]).unwrap();
    assert_eq!(again["truth_digest"], s["truth_digest"], "the replay must reproduce the run");
    // The recording's words are names, not a program's debug strings.
    let sensors = &mcap_messages(&out.join("run.mcap")).unwrap()["/b0/sensors"];
    let fix: serde_json::Value = serde_json::from_slice(&sensors.last().unwrap().1).unwrap();
    assert_eq!(fix["gps"]["quality"], "fix_3d", "{fix}");
    assert!(dir.shm_left().is_empty(), "{:?}", dir.shm_left());
}

#[test]
fn a_restarted_buoy_comes_back_with_no_memory_and_rejoins_the_mission() {
    let dir = TestDir::new("restart");
    let script = "[[operator]]\nat_s = 30.0\ncommand = \"restart\"\nbuoy = \"b2\"\n\n[radio]";
    // Every tick recorded (not the default detail): its first answer after the restart, at
    // 40.1 s, before it has heard anyone.
    let file = dir.scenario_from("quickstart.toml", &[("[radio]", script), ("seed = 1\n", "seed = 1\ndetail_hz = 10.0\n")]);
    let out = dir.path.join("run");
    let s = tests::run(&file, &out, &[]).unwrap();
    assert_eq!((s["outcome"].as_str(), s["agents_failed"].as_u64()), (Some("completed"), Some(0)), "{s}");
    let b2 = &s["buoys"][2];
    assert_eq!((b2["restarts"].as_u64(), b2["failed"].as_bool(), b2["mission_seq"].as_u64()), (Some(1), Some(false), Some(1)), "{b2}");
    // A new process ran it: its own log, from its start.
    let log = std::fs::read_to_string(out.join("logs/b2.restart-1.log")).unwrap();
    assert!(log.contains("buoy up"), "{log}");

    let topics = mcap_messages(&out.join("run.mcap")).unwrap();
    let truth: Vec<(f64, bool)> = topics["/truth"]
        .iter()
        .map(|(t, j)| {
            let frame: serde_json::Value = serde_json::from_slice(j).unwrap();
            (*t as f64 * 1e-9, frame["buoys"][2]["alive"].as_bool().unwrap())
        })
        .collect();
    // Down through its 10 s boot, from the tick after the restart; up again after.
    let down: Vec<f64> = truth.iter().filter(|(_, alive)| !alive).map(|(t, _)| (t * 10.0).round() / 10.0).collect();
    assert_eq!((down.first(), down.last(), down.len()), (Some(&30.1), Some(&40.0), 100), "b2 down at {down:?}");
    // Its first telemetry after the restart knows nothing: no mission, no neighbours. Then the
    // ground station's next rebroadcast (at 50 s: at 40 s it was still down) gives it the mission.
    let telemetry: Vec<(f64, serde_json::Value)> = topics["/b2/telemetry"].iter().map(|(t, j)| (*t as f64 * 1e-9, serde_json::from_slice(j).unwrap())).filter(|(t, _)| *t > 40.05).collect();
    let (first_t, first) = &telemetry[0];
    assert!(*first_t < 40.2 && first["mission_seq"].is_null() && first["neighbours"].as_u64() == Some(0), "{first_t}: {first}");
    let rejoined = telemetry.iter().find(|(_, m)| !m["mission_seq"].is_null()).map(|(t, _)| *t).expect("it must get the mission again");
    assert!((50.0..51.0).contains(&rejoined), "the mission again at {rejoined} s");
    assert!(telemetry.iter().filter(|(t, _)| *t > 55.0).all(|(_, m)| m["neighbours"].as_u64().unwrap() >= 3), "it hears the swarm again");

    // The same restart, replayed into the plain scenario, is the same run.
    let plain = dir.scenario_from("quickstart.toml", &[]);
    let again = tests::run(&plain, &dir.path.join("replay"), &["--replay-operator", out.join("operator.toml").to_str().unwrap()]).unwrap();
    assert_eq!(again["truth_digest"], s["truth_digest"]);
    assert!(dir.shm_left().is_empty(), "{:?}", dir.shm_left());
}

/// A restart whose new process hangs at boot (a bad build on the buoy): the world waits one grace
/// period at the rejoin tick, then fails that buoy, not the run; the hung process is stopped with
/// the rest at the end.
#[test]
fn a_restarted_buoy_that_never_comes_back_is_failed_and_the_run_goes_on() {
    let dir = TestDir::new("restart-hangs");
    let script = "[[operator]]\nat_s = 10.0\ncommand = \"restart\"\nbuoy = \"b2\"\n\n[radio]";
    let file = dir.scenario_from("quickstart.toml", &[("[radio]", script)]);
    let out = dir.path.join("run");
    let mut o = Orchestrator::start_with_env(&file, &out, &["--until", "40"], &[("BST_INJECT_RESTART_FAULT", "hang-before-join")]);
    wait_for_text(&out.join("logs/b2.restart-1.log"), "fault injected: hanging before joining", WATCHDOG);
    let children = o.children();
    assert!(o.wait(WATCHDOG).success(), "{}", std::fs::read_to_string(out.with_extension("stderr")).unwrap_or_default());
    let s = summary(&out).unwrap();
    assert_eq!((s["outcome"].as_str(), s["agents_failed"].as_u64()), (Some("completed"), Some(1)), "{s}");
    let b2 = &s["buoys"][2];
    assert_eq!((b2["restarts"].as_u64(), b2["failed"].as_bool()), (Some(1), Some(true)), "{b2}");
    assert!(b2["failure"].as_str().unwrap_or_default().contains("did not come back"), "{b2}");
    for b in s["buoys"].as_array().unwrap().iter().filter(|b| b["node"] != "b2") {
        assert_eq!(b["failed"], false, "{b}");
    }
    assert_eq!(truth_ticks_without_gap(&mcap_messages(&out.join("run.mcap")).unwrap()), 401);
    let left: Vec<_> = children.iter().filter(|(p, _)| alive(*p)).collect();
    assert!(left.is_empty(), "still running: {left:?}");
    assert!(dir.shm_left().is_empty(), "{:?}", dir.shm_left());
}

/// What `orchestrator ctl` refuses before it sends anything, by the command's own check (not the
/// argument parser's, and not turned into something else on the way: JSON has no NaN).
#[test]
fn malformed_commands_are_refused_by_their_own_check() {
    let nowhere = Path::new("/nonexistent/run");
    for (args, expected) in [
        (&["jam", "nan"][..], "jam: seconds: must be a positive number of seconds, got NaN"),
        (&["jam", "-5"], "jam: seconds: must be a positive number of seconds, got -5"),
        (&["jam", "inf"], "got inf"),
        (&["gps-outage", "b0", "0"], "gps-outage: seconds: must be a positive number of seconds, got 0"),
        (&["restart", "b1", "--boot-s", "-1"], "restart: seconds: must be a positive number of seconds, got -1"),
        (&["partition", "/", "5"], "group 1 is empty"),
        (&["partition", "b0/b0", "5"], "b0 is in two groups"),
        (&["partition", "b0", "5"], "at least two groups"),
    ] {
        let (ok, said) = ctl(nowhere, args);
        assert!(!ok && said.contains(expected), "{args:?}: {said}");
        assert!(!said.contains("no run is listening"), "{args:?} was refused only for want of a run: {said}");
    }
}
