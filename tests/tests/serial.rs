//! The field build of the agent (`--hardware serial --realtime 1`): its GPS and compass as NMEA
//! 0183 sentences and its motor controller's protocol, on pseudo-terminals that the world serves
//! at the lines' baud rates, so that the code path that goes on the water runs unchanged.

use std::path::Path;
use std::time::Duration;

use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;
use tests::*;

/// The numbers of one of `log`'s lines that starts with `marker`, in order.
fn numbers_after(log: &Path, marker: &str) -> Vec<u64> {
    let text = std::fs::read_to_string(log).unwrap_or_else(|e| panic!("{}: {e}", log.display()));
    let line = text.lines().rev().find(|l| l.contains(marker)).unwrap_or_else(|| panic!("{}: no line with {marker:?}", log.display()));
    let tail = &line[line.find(marker).unwrap() + marker.len()..];
    tail.split(|c: char| !c.is_ascii_digit()).filter(|w| !w.is_empty()).map(|w| w.parse().unwrap()).collect()
}

/// The quickstart fleet, once over iceoryx2 in lockstep and once in the field build over a line
/// that loses 5% of the NMEA sentences and garbles 5% more, with one agent paused for three
/// seconds (its motor controller's watchdog must stop its thrusters meanwhile). The field build
/// covers the area as the lockstep run does.
#[test]
fn the_field_build_covers_the_area_over_a_noisy_line_and_rides_out_a_pause() {
    let dir = TestDir::new("serial");
    let reference = run(&scenario("quickstart.toml"), &dir.path.join("iceoryx2"), &[]).unwrap();
    assert_eq!(reference["outcome"], "completed", "{reference}");

    // A grace period long enough that the pause below can never fail the buoy, however slow
    // this machine is: the assertions are about the watchdog and the coverage, not the clock.
    let text = std::fs::read_to_string(scenario("quickstart.toml")).unwrap().replace("seed = 1\n", "seed = 1\ngrace_s = 60.0\n");
    let file = dir.path.join("quickstart-serial.toml");
    std::fs::write(&file, format!("{text}\n[serial]\ngarbled = 0.05\ndropped = 0.05\n")).unwrap();
    let out = dir.path.join("serial");
    let mut o = Orchestrator::start(&file, &out, &["--hardware", "serial", "--realtime", "1"]);
    // From 10 s of simulated time on, b1's software stops for three seconds.
    wait_for_tick(&out, 100, WATCHDOG);
    let b1 = Pid::from_raw(o.agent("b1"));
    kill(b1, Signal::SIGSTOP).unwrap();
    std::thread::sleep(Duration::from_secs(3));
    kill(b1, Signal::SIGCONT).unwrap();
    // Someone with access to b3's motor controller line sends it noise: bytes, lines too long, bad
    // checksums, commands out of range. The controller refuses them and b3 goes on.
    let config = std::fs::read_to_string(out.join("config/agent-b3.toml")).unwrap();
    let motor = config.lines().skip_while(|l| *l != "[hardware.motor]").find_map(|l| l.strip_prefix("path = ")).unwrap().trim_matches('"').to_owned();
    let mode = std::os::unix::fs::PermissionsExt::mode(&std::fs::metadata(&motor).unwrap().permissions());
    assert_eq!(mode & 0o077, 0, "{motor} is open to others: {mode:o}");
    let mut device = std::fs::OpenOptions::new().write(true).open(&motor).unwrap();
    let mut x = 0x2545_f491_4f6c_dd1du64;
    let mut noise: Vec<u8> = (0..3000)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 24) as u8
        })
        .collect();
    noise.extend_from_slice(b"\n$PBSTT,1,0.5,0.5,0.5*00\r\n$PBSTT,2,9.0,0.0,0.0*00\r\n");
    noise.extend_from_slice(swarm_core::serial::frame("PBSTT,3,2.0000,0.0000,0.0000").as_bytes());
    std::io::Write::write_all(&mut device, &noise).unwrap();
    drop(device);
    assert!(o.wait(WATCHDOG).success(), "{}", std::fs::read_to_string(out.with_extension("stderr")).unwrap_or_default());
    let s = summary(&out).unwrap();
    assert_eq!(s["outcome"], "completed", "{s}");
    assert_eq!(s["agents_failed"], 0, "{s}");

    // Coverage as in lockstep.
    for metric in ["p_c_mean", "p_c_end"] {
        let (field, lockstep) = (s[metric].as_f64().unwrap(), reference[metric].as_f64().unwrap());
        assert!((field - lockstep).abs() <= 0.1, "{metric}: {field:.3} in the field build, {lockstep:.3} in lockstep");
    }
    assert!(s["p_c_end"].as_f64().unwrap() > 0.5, "the area is covered at the end: {s}");

    // Every buoy's software read garbled lines and went without some fixes, and carried on.
    for i in 0..6 {
        let world = numbers_after(&out.join("logs/world.log"), &format!("serial lines closed node=\"b{i}\""));
        let [sent, garbled, dropped, ..] = world[..] else { panic!("{world:?}") };
        assert!(garbled > 0 && dropped > 0 && sent > 2000, "b{i}: the world sent {sent}, garbled {garbled}, dropped {dropped}");
        let agent = numbers_after(&out.join(format!("logs/b{i}.log")), "serial lines closed; NMEA: ");
        let [used, bad_checksum, malformed, overlong, ..] = agent[..] else { panic!("{agent:?}") };
        assert!(bad_checksum + malformed + overlong > 0, "b{i} saw no garbled line: {agent:?}");
        assert!(used > sent / 2, "b{i} used {used} of {sent} sentences");
        let log = std::fs::read_to_string(out.join(format!("logs/b{i}.log"))).unwrap();
        assert!(log.contains("new mission"), "b{i} never heard the mission");
    }

    // Each buoy kept its field log, in the run's field/: whole, on the recording's schemas, with
    // every line its software read (the counts it said at the end), a command every cycle, the
    // motor controller's reports, its radio traffic and the mission; nothing dropped.
    for i in 0..6 {
        let node = format!("b{i}");
        let path = out.join(format!("field/{node}.mcap"));
        let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let topics = swarm_record::read_json(&bytes, true).unwrap_or_else(|e| panic!("{}: {e:#}", path.display()));
        let n = |channel: &str| topics.get(&format!("/{node}/{channel}")).map_or(0, |m| m.len() as u64);
        let said = numbers_after(&out.join(format!("logs/{node}.log")), "serial lines closed; NMEA: ");
        let [used, bad_checksum, malformed, _overlong, ignored, _, _, _, _, _, cycles, ..] = said[..] else { panic!("{said:?}") };
        assert_eq!(n("nmea"), used + bad_checksum + malformed + ignored, "{node}: every line read is in its field log: {said:?}");
        assert!(cycles - n("thrusters") <= 1 && n("sensors") == n("thrusters") && n("telemetry") == n("thrusters"), "{node}: {cycles} cycles, {} commands", n("thrusters"));
        assert!(n("motor") > 30 && n("mission") >= 1, "{node}: {} motor reports, {} missions", n("motor"), n("mission"));
        // The mission as numbers and names (it was a program's debug string).
        let mission = &topics[&format!("/{node}/mission")][0].1;
        assert_eq!((mission["mode"].as_str(), mission["target"]["shape"].as_str()), (Some("cover"), Some("peanut")), "{mission}");
        assert!(mission["target"]["size_m"].as_f64() > Some(0.0) && mission["target"]["center_m"].as_array().map(Vec::len) == Some(2), "{mission}");
        let radio = &topics[&format!("/{node}/radio")];
        let heard = radio.iter().filter(|(_, m)| m["direction"] == "heard").count();
        assert!(heard > 0 && radio.len() > heard, "{node}: {} radio messages, {heard} heard", radio.len());
        let dropped = swarm_record::metadata(&bytes, swarm_record::FIELD_LOG_METADATA).expect("the drop counts");
        assert_eq!(dropped.len(), 1, "{node} dropped nothing: {dropped:?}");
        // On the GPS's clock, as the recording: no message after the run's end.
        let last = topics.values().flat_map(|m| m.iter().map(|(t, _)| *t)).max().unwrap();
        assert!(last as f64 * 1e-9 <= s["ticks_run"].as_f64().unwrap() / 10.0 + 5.0, "{node}: a message at {last} ns");
    }

    // While b1 was stopped its motor controller held the thrusters at zero: no command recorded
    // for most of the pause. The others kept theirs.
    let topics = mcap_messages(&out.join("run.mcap")).unwrap();
    // The field build reports no telemetry: none is recorded, and the summary says unknown, not 0.
    assert!(topics.keys().all(|t| !t.ends_with("/telemetry")), "{:?}", topics.keys().collect::<Vec<_>>());
    for b in s["buoys"].as_array().unwrap() {
        assert!(b["beacons_received"].is_null() && b["neighbours_heard"].is_null(), "{b}");
    }
    assert!(reference["buoys"][0]["beacons_received"].as_u64().unwrap() > 0);
    let gap_s = |node: &str| {
        let times: Vec<f64> = topics[&format!("/{node}/thrusters")].iter().map(|(t, _)| *t as f64 * 1e-9).collect();
        times.windows(2).map(|w| w[1] - w[0]).fold(0.0, f64::max)
    };
    let b3 = numbers_after(&out.join("logs/world.log"), "serial lines closed node=\"b3\"");
    assert!(b3[6] >= 3, "b3's controller refused {} of the noise's lines, of at least 3", b3[6]);
    let b1_gap = gap_s("b1");
    assert!(b1_gap >= 2.0, "b1 was stopped for 3 s, yet its thrusters went without a command for {b1_gap:.2} s at most");
    assert!(dir.shm_left().is_empty(), "{:?}", dir.shm_left());

    // The field logs are what `calibrate` and `compare` read: the radio's delivery between the
    // buoys is fitted (the simple model: no loss set, none found within the range), and set
    // beside the lockstep run of the same mission, launched from the same points.
    let logs: Vec<std::path::PathBuf> = (0..6).map(|i| out.join(format!("field/b{i}.mcap"))).collect();
    let cal = dir.path.join("calibration");
    let done = std::process::Command::new(binary("orchestrator")).arg("calibrate").args(&logs).arg("--scenario").arg(&file).arg("--out").arg(&cal).output_noted().unwrap();
    assert!(done.status.success(), "{}", String::from_utf8_lossy(&done.stderr));
    let c: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(cal.join("calibration.json")).unwrap()).unwrap();
    let loss = c["fitted"].as_array().unwrap().iter().find(|f| f["field"] == "radio.loss").unwrap_or_else(|| panic!("{c}"));
    assert!(loss["interval"]["lo"].as_f64().unwrap() == 0.0 && loss["interval"]["hi"].as_f64().unwrap() < 0.05, "{loss}");
    assert_eq!(c["links"].as_array().unwrap().len(), 30, "every ordered pair of the six buoys: {}", c["links"]);
    // Known truth through the field build's own logs: the four v1's battery is the class's 74 Wh,
    // told from the motor controller's reports against the commands logged.
    let battery = c["fitted"].as_array().unwrap().iter().find(|f| f["field"] == "fleet.0.battery_wh").unwrap();
    let (lo, hi) = (battery["interval"]["lo"].as_f64().unwrap(), battery["interval"]["hi"].as_f64().unwrap());
    assert!(lo <= 74.0 && 74.0 <= hi && hi - lo < 10.0, "{battery}");
    let cmp = dir.path.join("compare");
    let done = std::process::Command::new(binary("orchestrator"))
        .arg("compare")
        .args(&logs)
        .arg("--run")
        .arg(dir.path.join("iceoryx2"))
        .arg("--scenario")
        .arg(&file)
        .arg("--out")
        .arg(&cmp)
        .output_noted()
        .unwrap();
    assert!(done.status.success(), "{}", String::from_utf8_lossy(&done.stderr));
    let r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(cmp.join("compare.json")).unwrap()).unwrap();
    assert_eq!(r["unmatched"].as_array().unwrap().len(), 0, "{}", r["unmatched"]);
    for (node, d) in r["launch_offset_m"].as_object().unwrap() {
        assert!(d.as_f64().unwrap() < 1.0, "{node} launched {d} m from its emulated twin");
    }
    let (f, e) = (r["field"]["mean_p_c"].as_f64().unwrap(), r["emulated"]["mean_p_c"].as_f64().unwrap());
    assert!((f - e).abs() < 0.1, "P_C over the mission: field {f:.3}, emulated {e:.3}");
    // Quickstart's GPS is perfect: the emulated side's P_C from its fixes is the recorder's own
    // from the truth (sampled each second, not at the recorder's rate).
    let truth = reference["p_c_mean"].as_f64().unwrap();
    assert!((e - truth).abs() < 0.02, "P_C of the run's fixes {e:.4}, of its truth {truth:.4}");
    assert!(r["field"]["delivery_ratio"].as_f64().unwrap() > 0.8 && r["emulated"]["delivery_ratio"].as_f64().unwrap() > 0.8, "{}", r["field"]);
    assert!(std::fs::read_to_string(cmp.join("compare.svg")).unwrap().starts_with("<svg"));
}

/// Bad input is named before anything starts: the field build needs the wall clock, and a line
/// that cannot carry its sentences is refused with the field that says so.
#[test]
fn the_field_build_refuses_what_it_cannot_do() {
    let dir = TestDir::new("serial-refused");
    let out = dir.path.join("run");
    let mut o = Orchestrator::start(&scenario("quickstart.toml"), &out, &["--hardware", "serial", "--realtime", "4"]);
    assert!(!o.wait(WATCHDOG).success());
    let err = std::fs::read_to_string(out.with_extension("stderr")).unwrap();
    assert!(err.contains("--realtime 1") && err.contains("not 4"), "{err}");

    let text = std::fs::read_to_string(scenario("quickstart.toml")).unwrap();
    let file = dir.path.join("slow-line.toml");
    std::fs::write(&file, format!("{text}\n[serial]\nnmea_baud = 9600\n")).unwrap();
    let out = dir.path.join("slow");
    let mut o = Orchestrator::start(&file, &out, &["--hardware", "serial", "--realtime", "1"]);
    assert!(!o.wait(WATCHDOG).success());
    let err = std::fs::read_to_string(out.with_extension("stderr")).unwrap();
    assert!(err.contains("slow-line.toml") && err.contains("serial.nmea_baud") && err.contains("9600 baud cannot carry"), "{err}");
    assert!(dir.shm_left().is_empty(), "{:?}", dir.shm_left());
}

/// A field-build run in which the operator restarts b2 (its new process reopens its devices,
/// arms its controller and hears the mission again), then whose world is paused for two seconds,
/// then killed. Through the pause the agents run on their own clocks and the world, once resumed,
/// does not burst the missed seconds down the lines; when it dies the run fails saying so, its
/// recording is readable, and nothing is left: no process, no shared memory, no device.
#[test]
fn a_field_build_run_restarts_a_buoy_rides_out_a_paused_world_and_fails_cleanly_when_it_dies() {
    let dir = TestDir::new("serial-world");
    let script = "[[operator]]\nat_s = 3.0\ncommand = \"restart\"\nbuoy = \"b2\"\n\n[radio]";
    let file = dir.scenario_from("quickstart.toml", &[("[radio]", script)]);
    let out = dir.path.join("out");
    let mut o = Orchestrator::start(&file, &out, &["--hardware", "serial", "--realtime", "1"]);
    wait_for_text(&out.join("logs/b2.restart-1.log"), "new mission", WATCHDOG);
    wait_for_text(&out.join("logs/world.log"), "rejoined after a restart node=\"b2\"", WATCHDOG);
    let children = o.children();
    let world = Pid::from_raw(children.iter().find(|(_, n)| n == "world").expect("a world process").0);
    let config = std::fs::read_to_string(out.join("config/agent-b0.toml")).unwrap();
    let nmea = config.lines().skip_while(|l| *l != "[hardware.nmea]").find_map(|l| l.strip_prefix("path = ")).unwrap().trim_matches('"').to_owned();
    let devices = Path::new(&nmea).parent().unwrap().to_owned();
    assert!(std::fs::symlink_metadata(&nmea).is_ok(), "{nmea} is there while the run goes on");

    kill(world, Signal::SIGSTOP).unwrap();
    std::thread::sleep(Duration::from_secs(2));
    kill(world, Signal::SIGCONT).unwrap();
    let resumed = wait_for_tick(&out, recorded_tick(&out).unwrap_or(0) + 20, WATCHDOG);
    kill(world, Signal::SIGKILL).unwrap();

    let status = o.wait(WATCHDOG);
    assert_eq!(status.code(), Some(1), "a run whose world died must fail");
    let s = summary(&out).unwrap();
    assert!(s["outcome"].as_str().unwrap().contains("world failed (signal: 9"), "{}", s["outcome"]);
    let b2 = &s["buoys"][2];
    assert_eq!((b2["restarts"].as_u64(), b2["failed"].as_bool()), (Some(1), Some(false)), "{b2}");
    let recorded = truth_ticks_without_gap(&mcap_messages(&out.join("run.mcap")).unwrap());
    assert!(recorded >= resumed, "{recorded} ticks recorded, {resumed} seen before");
    let world_log = std::fs::read_to_string(out.join("logs/world.log")).unwrap();
    assert!(world_log.contains("fell behind the wall clock; not catching up"), "the pause was not noticed");
    // Through the pause each agent's control loop went on without fixes, on its own clock.
    for log in ["b0.log", "b1.log", "b2.restart-1.log", "b3.log", "b4.log", "b5.log"] {
        let without_fix = numbers_after(&out.join("logs").join(log), "cycles_without_fix=")[0];
        assert!(without_fix >= 5, "{log}: {without_fix} cycles without a fix through a 2 s pause of its GPS");
    }
    // The restarted buoy's second field log went beside its first, which reads up to the restart.
    let log_of = |name: &str| swarm_record::read_json(&std::fs::read(out.join("field").join(name)).unwrap(), false).unwrap();
    let (first, second) = (log_of("b2.mcap"), log_of("b2-2.mcap"));
    let last_s = first["/b2/nmea"].last().unwrap().0 as f64 * 1e-9;
    assert!(last_s > 1.0 && last_s < 10.0, "b2's first log ends at {last_s} s, at the restart (3 s)");
    assert!(second["/b2/nmea"].len() > 10 && second["/b2/thrusters"].last().unwrap().0 as f64 * 1e-9 > 4.0, "b2's second log");
    let left: Vec<_> = children.iter().filter(|(p, _)| alive(*p)).collect();
    assert!(left.is_empty(), "still running: {left:?}");
    assert!(!devices.exists(), "{} outlived the run", devices.display());
    assert!(dir.shm_left().is_empty(), "{:?}", dir.shm_left());
}

/// The field build's GPS clock and the recording keep the scenario's start in UTC: a mission
/// that starts four seconds before midnight on 28 February 2026 runs over the change of date,
/// every buoy taking its clock from its GPS's sentences, and the recording's times are that
/// night's.
#[test]
fn the_field_builds_gps_clock_and_the_recording_keep_the_scenarios_utc_over_midnight() {
    let dir = TestDir::new("serial-utc");
    let file = dir.scenario_from("quickstart.toml", &[("seed = 1\n", "seed = 1\nstart_utc = \"2026-02-28T23:59:56Z\"\n")]);
    let out = dir.path.join("out");
    let s = run(&file, &out, &["--until", "12", "--realtime", "1", "--hardware", "serial"]).unwrap();
    assert_eq!((s["outcome"].as_str(), s["agents_failed"].as_u64()), (Some("completed"), Some(0)), "{s}");
    // 2026-02-28T23:59:56Z: 20,512 days (2026-01-01 is day 20,454, and 58 days on) and 86,396 s.
    let start_ns = (20_512 * 86_400 + 86_396) * 1_000_000_000u64;
    let bytes = std::fs::read(out.join("run.mcap")).unwrap();
    assert_eq!(swarm_record::start_unix_ns(&bytes).unwrap(), start_ns);
    for b in 0..6 {
        let log = out.join(format!("logs/b{b}.log"));
        // The first time the GPS gave is the mission's, not a day off (a receiver's date read
        // against another start), and it kept giving fixes over midnight: a cycle without a
        // fix is one whose time did not move on.
        let first_ms = numbers_after(&log, "the GPS gave the time")[0];
        assert!(first_ms < 12_000, "b{b}'s GPS first said {first_ms} ms into the mission");
        let counts = numbers_after(&log, " cycles=");
        let (cycles, without_fix) = (counts[0], counts[1]);
        assert!(cycles >= 40 && without_fix * 4 < cycles, "b{b}: {cycles} cycles, {without_fix} without a fix");
    }
    assert!(dir.shm_left().is_empty(), "{:?}", dir.shm_left());
}
