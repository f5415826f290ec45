//! Nothing lost on a busy machine, a full disk or a held socket: a run beside another judges and
//! cleans only its own files; a request to stop is never lost, whatever signal follows it; a
//! pause of any process for nine tenths of the grace period changes nothing; a full disk ends the
//! run with a summary that says so and names the file; the control socket answers the truth with
//! idle connections held open; a live view served beyond the machine is warned of; and a
//! read-only output directory's error gives the system's reason once. Each case is run once by
//! the suite; `the_fault_cases_hold_every_time_they_are_repeated` (on demand) repeats them and
//! counts.

use std::os::unix::net::UnixStream;
use std::path::Path;
use std::time::Duration;

use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;
use tests::*;

/// The files in /dev/shm of the runs of the process `pid` (`iox2_bst-<pid>-..._*`, `bst-<pid>-...`).
fn run_files_of(pid: i32) -> Vec<String> {
    let (shm, dir) = (format!("iox2_bst-{pid}-"), format!("bst-{pid}-"));
    std::fs::read_dir("/dev/shm").into_iter().flatten().flatten().map(|e| e.file_name().to_string_lossy().into_owned()).filter(|n| n.starts_with(&shm) || n.starts_with(&dir)).collect()
}

/// The names at the top of /dev/shm.
fn shm_names() -> std::collections::BTreeSet<String> {
    std::fs::read_dir("/dev/shm").into_iter().flatten().flatten().map(|e| e.file_name().to_string_lossy().into_owned()).collect()
}

#[test]
fn a_run_beside_another_judges_and_cleans_only_its_own_files() {
    let dir = TestDir::new("beside");
    let before = shm_names();
    // Another run on the machine, paced so that it outlasts this test's own.
    let other_out = dir.path.join("other");
    let mut other = Orchestrator::start(&scenario("quickstart.toml"), &other_out, &["--realtime", "1"]);
    wait_for_tick(&other_out, 10, WATCHDOG);
    let s = run(&scenario("paper-field-22.toml"), &dir.path.join("field"), &["--until", "60"]).unwrap();
    assert_eq!(s["outcome"], "completed", "{s}");
    // Every file of either run is named for its run: the other's are there, named for it, and
    // none of this run's are left.
    let unnamed: Vec<String> = shm_names().difference(&before).filter(|n| n.starts_with("iox2_") && !n.starts_with("iox2_bst-")).cloned().collect();
    assert!(unnamed.is_empty(), "files in /dev/shm that name no run: {unnamed:?}");
    assert!(!run_files_of(other.pid()).is_empty(), "the other run has no files of its own name: the test saw nothing");
    let ours: Vec<String> = dir.shm_left().into_iter().filter(|f| !run_files_of(other.pid()).iter().any(|o| f.contains(o.as_str()))).collect();
    assert!(ours.is_empty(), "{ours:?}");
    // Stopped, the other run removes its own, to the last (its node counter among them).
    other.signal(Signal::SIGTERM);
    other.wait(WATCHDOG);
    assert_eq!(run_files_of(other.pid()), Vec::<String>::new());
    assert!(dir.shm_left().is_empty(), "{:?}", dir.shm_left());
}

/// SIGTERM and at once SIGCONT, as the orchestrator stops a child that may be paused: the
/// SIGCONT must not take the place of the request to stop (it did, in about half of the tries, in
/// a handler that kept only the last signal).
fn term_then_cont(pid: i32) {
    kill(Pid::from_raw(pid), Signal::SIGTERM).unwrap();
    kill(Pid::from_raw(pid), Signal::SIGCONT).unwrap();
}

#[test]
fn sigterm_then_sigcont_stops_every_kind_of_process() {
    term_cont_case(&TestDir::new("term-cont"));
}

fn term_cont_case(dir: &TestDir) {
    // Paced over five minutes: a process that ignored the request would keep the run going far
    // beyond the point at which it was asked to stop (and the watchdog would end the test).
    let long = ["--realtime", "2", "--until", "300"];
    for (k, victim) in ["world", "radio-emu", "orchestrator", "world", "world"].into_iter().enumerate() {
        let out = dir.path.join(format!("{victim}-{k}"));
        let mut o = Orchestrator::start(&scenario("quickstart.toml"), &out, &long);
        wait_for_tick(&out, 50, WATCHDOG);
        term_then_cont(if victim == "orchestrator" { o.pid() } else { o.process(victim) });
        let status = o.wait(WATCHDOG);
        assert!(!status.success(), "stopping the {victim}: the run went on to complete");
        let s = summary(&out).unwrap();
        let outcome = s["outcome"].as_str().unwrap_or_default().to_owned();
        let expected = match victim {
            "world" => "world failed (exit status: 3)",
            "radio-emu" => "radio emulator failed",
            _ => "interrupted",
        };
        assert!(outcome.starts_with(expected), "stopping the {victim}: {outcome}");
        assert!(s["sim_time_s"].as_f64().unwrap() < 100.0, "stopping the {victim}: it ran on to {} s", s["sim_time_s"]);
        assert!(o.children().is_empty(), "stopping the {victim}: {:?} still running", o.children());
    }
    // An agent: it stops, and the run fails it and goes on to its end.
    let out = dir.path.join("agent");
    let mut o = Orchestrator::start(&scenario("quickstart.toml"), &out, &["--realtime", "4", "--until", "30"]);
    wait_for_tick(&out, 50, WATCHDOG);
    term_then_cont(o.agent("b3"));
    assert!(o.wait(WATCHDOG).success());
    let s = summary(&out).unwrap();
    assert_eq!((s["outcome"].as_str(), s["agents_failed"].as_u64()), (Some("completed"), Some(1)), "{s}");
    assert!(s["buoys"][3]["failure"].as_str().unwrap_or_default().starts_with("process exited"), "{}", s["buoys"][3]);
    // The field build's agent, on its serial lines: the same.
    let out = dir.path.join("field-agent");
    let mut o = Orchestrator::start(&scenario("quickstart.toml"), &out, &["--realtime", "1", "--until", "20", "--hardware", "serial"]);
    wait_for_tick(&out, 50, WATCHDOG);
    term_then_cont(o.agent("b3"));
    o.wait(WATCHDOG);
    let s = summary(&out).unwrap();
    assert!(s["buoys"][3]["failure"].as_str().unwrap_or_default().starts_with("process exited"), "the field build's agent: {}", s["buoys"][3]);
    assert!(dir.shm_left().is_empty(), "{:?}", dir.shm_left());
}

/// `SIGSTOP`, `seconds`, `SIGCONT`.
fn pause(pid: i32, seconds: f64) {
    kill(Pid::from_raw(pid), Signal::SIGSTOP).unwrap();
    std::thread::sleep(Duration::from_secs_f64(seconds));
    kill(Pid::from_raw(pid), Signal::SIGCONT).unwrap();
}

#[test]
fn pausing_any_process_for_nine_tenths_of_the_grace_period_changes_nothing() {
    pause_case(&TestDir::new("pause"));
}

fn pause_case(dir: &TestDir) {
    // The default grace period (10 s), and twice it for the radio emulator: zenoh's own lease
    // (10 s) lapsed under an 18-second pause of the emulator every time, its sessions dropped
    // and a message with them.
    for (grace_s, victims) in [(10.0, &["agent", "world", "orchestrator"][..]), (20.0, &["radio-emu"][..])] {
        let file = dir.scenario_from("quickstart.toml", &[("duration_s = 90.0", &format!("duration_s = 90.0\ngrace_s = {grace_s:?}"))]);
        // Paced, so that the pause lands in the run: 20 simulated seconds in 4 of wall time.
        let args = ["--until", "20", "--realtime", "5"];
        let baseline = run(&file, &dir.path.join(format!("baseline-{grace_s}")), &args).unwrap();
        for victim in victims {
            let out = dir.path.join(victim);
            let mut o = Orchestrator::start(&file, &out, &args);
            wait_for_tick(&out, 30, WATCHDOG);
            pause(if *victim == "orchestrator" { o.pid() } else { o.process(victim) }, 0.9 * grace_s);
            let status = o.wait(WATCHDOG);
            let stderr = std::fs::read_to_string(out.with_extension("stderr")).unwrap_or_default();
            assert!(status.success(), "pausing the {victim} for {} s: {stderr}", 0.9 * grace_s);
            let s = summary(&out).unwrap();
            assert_eq!((s["outcome"].as_str(), s["agents_failed"].as_u64()), (Some("completed"), Some(0)), "pausing the {victim}: {s}");
            assert_eq!(s["truth_digest"], baseline["truth_digest"], "pausing the {victim} changed the run");
            assert!(error_lines(&out).is_empty(), "pausing the {victim}: {:?}", error_lines(&out));
        }
    }
    assert!(dir.shm_left().is_empty(), "{:?}", dir.shm_left());
}

/// A tmpfs of `size` mounted on `dir` (read-only with `ro`), unmounted when dropped: None where
/// mounting is not allowed (not root).
struct Mounted(std::path::PathBuf);

impl Mounted {
    fn tmpfs(dir: &Path, options: &str) -> Option<Self> {
        std::fs::create_dir_all(dir).ok()?;
        let ok = std::process::Command::new("mount").args(["-t", "tmpfs", "-o", options, "tmpfs"]).arg(dir).status().is_ok_and(|s| s.success());
        ok.then(|| Self(dir.to_owned()))
    }
}

impl Drop for Mounted {
    fn drop(&mut self) {
        let _ = std::process::Command::new("umount").arg("-l").arg(&self.0).status();
    }
}

#[test]
fn a_full_disk_ends_the_run_with_a_summary_that_names_the_file() {
    full_disk_case(&TestDir::new("full-disk"));
}

fn full_disk_case(dir: &TestDir) {
    let Some(disk) = Mounted::tmpfs(&dir.path.join("disk"), "size=380k") else {
        eprintln!("SKIPPED a_full_disk_ends_the_run: cannot mount a tmpfs here; run the suite as root");
        return;
    };
    let out = disk.0.join("out");
    let mut o = Orchestrator::start(&scenario("quickstart.toml"), &out, &["--realtime", "10"]);
    let status = o.wait(WATCHDOG);
    let stderr = std::fs::read_to_string(out.with_extension("stderr")).unwrap_or_default();
    assert_eq!(status.code(), Some(1), "{stderr}");
    let mcap = out.join("run.mcap").display().to_string();
    assert!(stderr.contains(&format!("cannot write {mcap} at tick")) && stderr.contains("No space left on device"), "{stderr}");
    let s = summary(&out).unwrap();
    let outcome = s["outcome"].as_str().unwrap_or_default();
    assert!(outcome.starts_with(&format!("recorder failed: cannot write {mcap} at tick")), "{outcome}");
    assert!(s["ticks_recorded"].as_u64() < s["ticks_run"].as_u64(), "{s}");
    // What is in the file reads as far as it is whole.
    let topics = mcap_messages_so_far(&out.join("run.mcap")).unwrap();
    assert!(truth_ticks_without_gap(&topics) > 0);
    assert!(o.children().is_empty(), "{:?}", o.children());
    assert!(dir.shm_left().is_empty(), "{:?}", dir.shm_left());
}

#[test]
fn the_control_socket_answers_the_truth_with_idle_connections_held_open() {
    ctl_held_case(&TestDir::new("ctl-held"));
}

fn ctl_held_case(dir: &TestDir) {
    let out = dir.path.join("run");
    let mut o = Orchestrator::start(&scenario("quickstart.toml"), &out, &["--realtime", "2", "--until", "60"]);
    wait_for_tick(&out, 20, WATCHDOG);
    let socket = out.join("ctl.sock");
    // Fifty connections that say nothing, and one that trickles a byte a second.
    let idle: Vec<UnixStream> = (0..50).map(|_| UnixStream::connect(&socket).unwrap()).collect();
    let mut trickle = UnixStream::connect(&socket).unwrap();
    std::io::Write::write_all(&mut trickle, b"{").unwrap();
    let done = std::process::Command::new(binary("orchestrator")).arg("ctl").arg(&out).arg("hold").output().unwrap();
    let said = String::from_utf8_lossy(&done.stdout).into_owned() + &String::from_utf8_lossy(&done.stderr);
    assert!(done.status.success() && said.starts_with("ok: hold at t = "), "{said}");
    // The trickle is cut off within its two seconds, however it goes on.
    let mut answer = String::new();
    for _ in 0..4 {
        let _ = std::io::Write::write_all(&mut trickle, b" ");
        std::thread::sleep(Duration::from_millis(800));
    }
    let _ = std::io::Read::read_to_string(&mut trickle, &mut answer);
    assert!(answer.starts_with("error: no whole command within 2 s"), "{answer:?}");
    drop(idle);
    assert!(o.wait(WATCHDOG).success());
    // The hold the operator was told of is the one the run carried out, at the time it said.
    let operator = std::fs::read_to_string(out.join("operator.toml")).unwrap();
    let at = said.trim().trim_start_matches("ok: hold at t = ").split(' ').next().unwrap().to_owned();
    assert_eq!(operator.matches("command = \"hold\"").count(), 1, "{operator}");
    assert!(operator.contains(&format!("at_s = {at}")), "told t = {at}, recorded: {operator}");
}

/// The cases above repeated, each try in a directory of its own, and counted: a line a try and
/// a count a case; fails if any try failed. On demand (an hour and more):
///
/// `cargo nextest run --release -p tests --test nothing_lost --run-ignored only --no-capture`
///
/// `BST_TRIES=N` gives every case N tries (default: 20 full disks, 50 of SIGTERM and SIGCONT, 20
/// pauses, 5 held sockets); `BST_CASE=NAME` runs one (`full-disk`, `term-cont`, `pause`,
/// `ctl-held`).
#[test]
#[ignore = "on demand: repeats the fault cases for their counts, an hour and more"]
fn the_fault_cases_hold_every_time_they_are_repeated() {
    let cases: [(&str, fn(&TestDir), usize); 4] = [("full-disk", full_disk_case, 20), ("term-cont", term_cont_case, 50), ("pause", pause_case, 20), ("ctl-held", ctl_held_case, 5)];
    let tries: Option<usize> = std::env::var("BST_TRIES").ok().map(|t| t.parse().expect("BST_TRIES is a number"));
    let only = std::env::var("BST_CASE").ok();
    let mut failed = Vec::new();
    for (name, case, default) in cases.into_iter().filter(|(n, _, _)| only.as_deref().is_none_or(|o| o == *n)) {
        let n = tries.unwrap_or(default);
        if name == "full-disk" && std::os::unix::fs::MetadataExt::uid(&std::fs::metadata("/proc/self").unwrap()) != 0 {
            eprintln!("{name}: not run: mounting a tmpfs needs root");
            continue;
        }
        let mut ok = 0;
        for k in 0..n {
            let dir = TestDir::new(&format!("{name}-{k}"));
            match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| case(&dir))) {
                Ok(()) => ok += 1,
                Err(e) => {
                    let why = e.downcast_ref::<String>().cloned().or_else(|| e.downcast_ref::<&str>().map(|s| s.to_string())).unwrap_or_default();
                    eprintln!("{name} try {}: FAILED: {why}", k + 1);
                    failed.push(format!("{name} try {}", k + 1));
                }
            }
        }
        eprintln!("{name}: {ok} of {n} held");
    }
    assert!(failed.is_empty(), "failed: {failed:?}");
}

#[test]
fn a_live_view_served_beyond_this_machine_is_warned_of() {
    let dir = TestDir::new("live-open");
    let out = dir.path.join("run");
    let mut o = Orchestrator::start(&scenario("quickstart.toml"), &out, &["--until", "5", "--live", "0.0.0.0:0"]);
    assert!(o.wait(WATCHDOG).success());
    let stderr = std::fs::read_to_string(out.with_extension("stderr")).unwrap_or_default();
    assert!(stderr.contains("warning: the live view at 0.0.0.0:0 is served beyond this machine without authentication"), "{stderr}");
    let out = dir.path.join("local");
    let mut o = Orchestrator::start(&scenario("quickstart.toml"), &out, &["--until", "5", "--live", "127.0.0.1:0"]);
    assert!(o.wait(WATCHDOG).success());
    let stderr = std::fs::read_to_string(out.with_extension("stderr")).unwrap_or_default();
    assert!(!stderr.contains("warning: the live view"), "{stderr}");
}

#[test]
fn a_read_only_output_directory_says_the_systems_reason_once() {
    let dir = TestDir::new("read-only");
    let Some(ro) = Mounted::tmpfs(&dir.path.join("ro"), "ro,size=64k") else {
        eprintln!("SKIPPED a_read_only_output_directory: cannot mount a tmpfs here; run the suite as root");
        return;
    };
    let done = std::process::Command::new(binary("orchestrator")).arg("run").arg(scenario("quickstart.toml")).arg("--out").arg(ro.0.join("out")).output_noted().unwrap();
    let stderr = String::from_utf8_lossy(&done.stderr);
    assert_eq!(done.status.code(), Some(1), "{stderr}");
    assert_eq!(stderr.matches("Read-only file system").count(), 1, "{stderr}");
    assert!(stderr.contains(&ro.0.join("out").display().to_string()), "{stderr}");
}
