//! Faults the testbed must survive without lying: a recorder that falls behind on a loaded
//! machine (pauses shorter than the grace period are in `nothing_lost.rs`), a world or radio emulator that hangs or dies, an agent that never comes up or dies
//! while joining, a ground station that fails, and two runs given the same output directory.
//! Each test synchronises on what a process logged, never on a wall-clock guess, and asserts on
//! what the run wrote.

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;
use tests::*;

/// Keeps both cores busy until dropped.
struct Load {
    stop: Arc<AtomicBool>,
    threads: Vec<std::thread::JoinHandle<()>>,
}

impl Load {
    fn start(threads: usize) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let threads = (0..threads)
            .map(|_| {
                let stop = stop.clone();
                std::thread::spawn(move || {
                    let mut x = 0u64;
                    while !stop.load(Ordering::Relaxed) {
                        x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
                    }
                })
            })
            .collect();
        Self { stop, threads }
    }
}

impl Drop for Load {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

/// Waits until every node has joined and the world has started its first tick.
fn wait_until_running(out: &Path) {
    wait_for_text(&out.join("logs/world.log"), "all nodes ready", Duration::from_secs(120));
}

#[test]
fn a_slow_recorder_on_a_loaded_machine_loses_no_frame() {
    let dir = TestDir::new("slow-recorder");
    let out = dir.path.join("out");
    let load = Load::start(2);
    // 3 ms a frame: far slower than the swarm's tick, so the recorder falls behind at once.
    let mut o = Orchestrator::start_with_env(&scenario("quickstart.toml"), &out, &["--until", "30"], &[("BST_RECORDER_DELAY_MS", "3")]);
    let status = o.wait(WATCHDOG);
    drop(load);
    let stderr = std::fs::read_to_string(out.with_extension("stderr")).unwrap_or_default();
    assert!(status.success(), "{stderr}");
    let s = summary(&out).unwrap();
    assert_eq!(s["outcome"], "completed");
    assert_eq!(s["ticks_run"], 301, "{s}");
    assert_eq!(s["ticks_recorded"], 301, "{s}");
    assert!(s["recorder_backpressure_waits"].as_u64().unwrap() > 0, "the recorder never fell behind: the test tested nothing");
    let topics = mcap_messages(&out.join("run.mcap")).unwrap();
    assert_eq!(truth_ticks_without_gap(&topics), 301);
    assert!(error_lines(&out).is_empty(), "{:?}", error_lines(&out));
}

/// Stops `victim` for good once the run is under way; the run must end as failed, promptly, with
/// a readable recording and nothing left running, and an outcome that says one of `expected`.
fn hang(victim: &str, expected: &[&str]) {
    let dir = TestDir::new(&format!("hung-{victim}"));
    let path = dir.scenario_from("quickstart.toml", &[("seed = 1\n", "seed = 1\ngrace_s = 2.0\n")]);
    let out = dir.path.join("out");
    let mut o = Orchestrator::start(&path, &out, &["--realtime", "5"]);
    wait_for_tick(&out, 30, Duration::from_secs(120));
    let pid = o.process(victim);
    let children = o.children();
    kill(Pid::from_raw(pid), Signal::SIGSTOP).unwrap();
    let stopped_at = Instant::now();
    let status = o.wait(WATCHDOG);
    let took = stopped_at.elapsed();
    assert!(!status.success(), "a run whose {victim} hung must fail");
    let s = summary(&out).unwrap();
    let outcome = s["outcome"].as_str().unwrap();
    assert!(expected.iter().any(|e| outcome.contains(e)), "hung {victim}: outcome {outcome:?}, took {took:?}");
    // Whole and readable, every tick the world closed in it.
    let topics = mcap_messages(&out.join("run.mcap")).unwrap();
    let recorded = truth_ticks_without_gap(&topics);
    assert_eq!(Some(recorded), s["ticks_recorded"].as_u64());
    assert!(recorded > 0 && s["ticks_recorded"].as_u64() >= s["ticks_run"].as_u64(), "{s}");
    let left: Vec<_> = children.iter().filter(|(p, _)| alive(*p)).collect();
    assert!(left.is_empty(), "still running: {left:?}");
    assert!(dir.shm_left().is_empty(), "{:?}", dir.shm_left());
    eprintln!("hung {victim}: the run ended {took:?} after the stop: {outcome}");
}

#[test]
fn a_hung_radio_emulator_fails_the_run() {
    // Where the stop finds it decides which wait runs out first: the world's, for the tick's
    // accounting, or the ground station's, for messages the emulator said it had delivered.
    // Either way the outcome names the radio emulator.
    hang("radio-emu", &["radio emulator did not account for tick", "the radio emulator is hung or lost them"]);
}

#[test]
fn a_hung_world_fails_the_run() {
    hang("world", &["the world stopped: no tick for"]);
}

#[test]
fn a_second_run_into_the_same_directory_is_refused_at_once() {
    let dir = TestDir::new("same-out");
    let out = dir.path.join("out");
    let mut first = Orchestrator::start(&scenario("quickstart.toml"), &out, &["--until", "20", "--realtime", "4"]);
    wait_until_running(&out);
    let second = std::process::Command::new(binary("orchestrator")).args(["run", scenario("quickstart.toml").to_str().unwrap(), "--out", out.to_str().unwrap()]).output_noted().unwrap();
    let stderr = String::from_utf8_lossy(&second.stderr);
    assert_eq!(second.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains(&format!("in use by another run (pid {})", first.pid())), "{stderr}");
    assert!(first.wait(WATCHDOG).success());
    let s = summary(&out).unwrap();
    assert_eq!(s["outcome"], "completed");
    let topics = mcap_messages(&out.join("run.mcap")).unwrap();
    assert_eq!(truth_ticks_without_gap(&topics), 201);

    // A directory no run made is left alone unless the user insists; `/` always.
    let foreign = dir.path.join("foreign");
    std::fs::create_dir_all(&foreign).unwrap();
    std::fs::write(foreign.join("data.csv"), "1,2,3").unwrap();
    let scenario_path = scenario("quickstart.toml");
    for (target, force, needle) in [(foreign.as_path(), false, "was not made by `orchestrator run`"), (Path::new("/"), true, "refusing to write a run into the root directory")] {
        let mut cmd = std::process::Command::new(binary("orchestrator"));
        cmd.arg("run").arg(&scenario_path).arg("--out").arg(target);
        if force {
            cmd.arg("--force");
        }
        let refused = cmd.output_noted().unwrap();
        let stderr = String::from_utf8_lossy(&refused.stderr);
        assert_eq!(refused.status.code(), Some(1), "{stderr}");
        assert!(stderr.contains(needle), "{stderr}");
    }
    assert_eq!(std::fs::read_to_string(foreign.join("data.csv")).unwrap(), "1,2,3");
    assert!(!Path::new("/run.mcap").exists() && !Path::new("/.bst-run").exists());
}

/// Kills `victim` (SIGKILL) once the run is under way, or injects a ground-station failure with
/// `env`; the run must end as failed, with `expected` in its outcome, a whole recording of every
/// tick the world closed, and nothing left running.
fn dies(victim: Option<&str>, env: &[(&str, &str)], expected: &str) {
    let dir = TestDir::new(&format!("dies-{}", victim.unwrap_or("ground")));
    let out = dir.path.join("out");
    let mut o = Orchestrator::start_with_env(&scenario("quickstart.toml"), &out, &["--realtime", "5"], env);
    let seen = wait_for_tick(&out, 30, Duration::from_secs(120));
    let children = o.children();
    if let Some(victim) = victim {
        kill(Pid::from_raw(o.process(victim)), Signal::SIGKILL).unwrap();
    }
    let status = o.wait(WATCHDOG);
    assert_eq!(status.code(), Some(1), "a run whose {victim:?} died must fail");
    let s = summary(&out).unwrap();
    let outcome = s["outcome"].as_str().unwrap();
    assert!(outcome.contains(expected), "{victim:?}: outcome {outcome:?}");
    let topics = mcap_messages(&out.join("run.mcap")).unwrap();
    let recorded = truth_ticks_without_gap(&topics);
    assert!(recorded > seen, "{recorded} ticks recorded, {seen} seen before");
    assert_eq!(s["ticks_recorded"].as_u64(), Some(recorded), "{s}");
    let left: Vec<_> = children.iter().filter(|(p, _)| alive(*p)).collect();
    assert!(left.is_empty(), "still running: {left:?}");
    assert!(dir.shm_left().is_empty(), "{:?}", dir.shm_left());
}

#[test]
fn a_world_that_dies_mid_run_fails_the_run() {
    dies(Some("world"), &[], "world failed (signal: 9");
}

#[test]
fn a_radio_emulator_that_dies_mid_run_fails_the_run() {
    dies(Some("radio-emu"), &[], "radio emulator failed (signal: 9");
}

#[test]
fn a_ground_station_that_fails_mid_run_fails_the_run() {
    dies(None, &[("BST_INJECT_GROUND_FAULT_AT_TICK", "40")], "ground station failed: fault injected: the ground station fails at tick 40");
}

/// A run with a start-up fault injected into buoy b2; returns its summary.
fn faulty_start(name: &str, fault: &str, startup_s: &str) -> (TestDir, serde_json::Value) {
    let dir = TestDir::new(name);
    let path = dir.scenario_from("quickstart.toml", &[("seed = 1\n", &format!("seed = 1\nstartup_s = {startup_s}\n"))]);
    let out = dir.path.join("out");
    let mut o = Orchestrator::start_with_env(&path, &out, &["--until", "20"], &[("BST_INJECT_AGENT_FAULT", fault)]);
    let status = o.wait(WATCHDOG);
    let stderr = std::fs::read_to_string(out.with_extension("stderr")).unwrap_or_default();
    assert!(status.success(), "{fault}: {stderr}");
    let s = summary(&out).unwrap();
    assert_eq!(s["outcome"], "completed", "{fault}");
    assert_eq!(s["agents_failed"], 1, "{fault}: {s}");
    let failed: Vec<_> = s["buoys"].as_array().unwrap().iter().filter(|b| b["failed"] == true).collect();
    assert_eq!(failed[0]["node"], "b2", "{fault}: {failed:?}");
    // The others ran the mission.
    for b in s["buoys"].as_array().unwrap().iter().filter(|b| b["failed"] == false) {
        assert_eq!(b["mission_seq"], 1, "{fault}: {b}");
        assert_eq!(b["neighbours_heard"], 4, "{fault}: the four other live buoys: {b}");
    }
    assert_eq!(truth_ticks_without_gap(&mcap_messages(&out.join("run.mcap")).unwrap()), 201);
    assert!(dir.shm_left().is_empty(), "{:?}", dir.shm_left());
    (dir, s)
}

#[test]
fn an_agent_that_never_comes_up_is_failed_after_the_start_up_time() {
    // 15 s: long enough for the five healthy agents to come up on a loaded machine, since the
    // test asserts that only b2 failed.
    let (dir, s) = faulty_start("never-up", "b2:hang-before-join", "15.0");
    assert_eq!(s["buoys"][2]["failure"], "did not come up within 15 s", "{}", s["buoys"][2]);
    let agents: Vec<u64> = s["agent_pids"].as_array().unwrap().iter().map(|p| p.as_u64().unwrap()).collect();
    assert!(agents.iter().all(|p| !alive(*p as i32)), "the hung agent outlived its run");
    drop(dir);
}

#[test]
fn an_agent_that_dies_while_joining_is_failed_at_once() {
    // With a minute of start-up: had the world waited it out instead, the reason would say so.
    let (_dir, s) = faulty_start("dies-joining", "b2:exit-while-joining", "60.0");
    assert_eq!(s["buoys"][2]["failure"], "process exited: exit status: 3", "{}", s["buoys"][2]);
}
