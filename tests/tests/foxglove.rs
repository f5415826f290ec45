//! Recordings read with the readers Foxglove and Lichtblick themselves use, in Node
//! (`tests/node/read-mcap.mjs`): `@mcap/core`'s indexed reader, which reads every message through
//! the chunk and message indexes, protobufjs 7 decoding each from the file's own schemas, and a
//! viewer's backfill at seek times; a file cut by a killed orchestrator through `@mcap/core`'s
//! stream reader, as a viewer opens a file without an index; and the live view through
//! `@foxglove/ws-protocol`'s own client. `.ci/run` installs them (`npm ci`).

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use nix::sys::signal::Signal;
use tests::*;

/// Simulated time 0 of a scenario that names none (`run.start_utc`): 2026-01-01T00:00:00Z, ns
/// since the Unix epoch (20,454 days of 86,400 s).
const DEFAULT_START_NS: u64 = 20_454 * 86_400 * 1_000_000_000;

/// Reads `out/run.mcap` through the index: no error, every message of our own reader's count
/// on every topic, in time order, and at each seek the latest message of every topic that has
/// one by then, what a viewer draws among them (`drawn`: each buoy's topics end `/bN/...`).
/// Times are UTC from `start_ns`.
fn reads_like_a_viewer(out: &Path, start_ns: u64, drawn: &[&str]) -> serde_json::Value {
    let file = out.join("run.mcap");
    let ours = mcap_messages(&file).unwrap();
    let end_s = ours["/truth"].last().unwrap().0 as f64 * 1e-9;
    let seeks = [0.0, end_s / 2.0, end_s];
    let seek_args: Vec<String> = seeks.iter().map(|s| format!("{s}")).collect();
    let mut args = vec![file.to_str().unwrap()];
    args.extend(seek_args.iter().map(String::as_str));
    let read = foxglove_read(&args);
    assert_eq!(read["errors"], serde_json::json!([]), "{read}");
    assert_eq!(read["out_of_order"], 0, "{read}");
    let total: usize = ours.values().map(Vec::len).sum();
    assert_eq!(read["messages"], total, "{read}");
    assert_eq!(read["statistics_messages"], total);
    for (topic, messages) in &ours {
        assert_eq!(read["topics"][topic]["messages"], messages.len(), "{topic}");
    }
    assert_eq!(read["start_ns"], start_ns.to_string(), "the first message is at the scenario's start, in UTC");
    let buoys = summary(out).unwrap()["buoys"].as_array().unwrap().len();
    for (k, at_s) in seeks.iter().enumerate() {
        let at_ns = (at_s * 1e9).round() as u64;
        let found = &read["seeks"][k]["topics"];
        for (topic, messages) in &ours {
            let latest = messages.iter().rev().find(|(t, _)| *t <= at_ns).map(|(t, _)| t.to_string());
            assert_eq!(found[topic].as_str().map(str::to_owned), latest, "seek to {at_s} s, {topic}");
        }
        // What a viewer draws is there after any seek: the shore and the site drawn once at the
        // start among it.
        for topic in drawn {
            let each: Vec<String> = match topic.strip_prefix("/bN") {
                Some(rest) => (0..buoys).map(|i| format!("/b{i}{rest}")).collect(),
                None => vec![topic.to_string()],
            };
            for t in each {
                // A buoy's belief is drawn once it has one (from its first GPS fix, which a
                // dropout can delay): once its telemetry a detail tick before says so.
                if let Some(node) = t.strip_suffix("/location_believed") {
                    let before = at_ns.saturating_sub(250_000_000);
                    let telemetry = ours.get(&format!("{node}/telemetry")).and_then(|m| m.iter().rev().find(|(t, _)| *t <= before));
                    let believes = telemetry.is_some_and(|(_, json)| serde_json::from_slice::<serde_json::Value>(json).unwrap()["estimate_m"].as_array().is_some_and(|e| !e.is_empty()));
                    if !believes {
                        continue;
                    }
                }
                assert!(found[&t].is_string(), "seek to {at_s} s: nothing on {t} for the viewer: {}", found);
            }
        }
    }
    read
}

/// What a viewer draws of an emulated run: the 3D panel's and the map's topics.
/// The site's points and the map's site come with every scenario (its launch points and its ground
/// station); a site file adds the shore.
const DRAWN: [&str; 7] = ["/scene", "/scene/area", "/map/area", "/scene/site", "/map/site", "/bN/location", "/bN/location_believed"];

/// Each buoy's field log of a rehearsal, through the same reader: every message, in order on
/// each channel, and where a channel is the recording's, the recording's schema.
fn field_logs_read_like_the_recording(out: &Path, recording: &serde_json::Value) {
    for i in 0..6 {
        let file = out.join(format!("field/b{i}.mcap"));
        let ours = swarm_record::read_json(&std::fs::read(&file).unwrap(), true).unwrap();
        let read = foxglove_read(&[file.to_str().unwrap()]);
        assert_eq!(read["errors"], serde_json::json!([]), "{read}");
        assert_eq!((read["out_of_order"].as_u64(), read["messages"].as_u64()), (Some(0), Some(ours.values().map(Vec::len).sum::<usize>() as u64)), "{read}");
        assert_eq!(read["start_ns"].as_str().map(|t| t.parse::<u64>().unwrap() >= DEFAULT_START_NS), Some(true), "on the scenario's clock: {read}");
        for channel in ["sensors", "thrusters"] {
            let topic = format!("/b{i}/{channel}");
            assert_eq!(read["topics"][&topic]["schema"], recording["topics"][&topic]["schema"], "{topic}");
        }
        for channel in ["nmea", "motor", "radio", "mission", "telemetry"] {
            assert!(read["topics"][&format!("/b{i}/{channel}")]["messages"].as_u64() > Some(0), "{channel}: {read}");
        }
        // On a map as a recording is: its fixes and its estimate as locations, the area, the
        // scene and the coverage as far as it can tell, every topic the shipped layout opens,
        // and its clock in UTC (once, none of these).
        for (topic, schema) in [(format!("/b{i}/location"), "foxglove.LocationFix"), (format!("/b{i}/location_believed"), "foxglove.LocationFix"), ("/map/area".into(), "foxglove.GeoJSON")] {
            assert_eq!(read["topics"][&topic]["schema"], schema, "{topic}: {read}");
            assert!(read["topics"][&topic]["messages"].as_u64() > Some(0), "{topic}: {read}");
        }
        for topic in field_layout_topics() {
            assert!(read["topics"][&topic]["messages"].as_u64() > Some(0), "b{i}'s field log has nothing on the layout's {topic}: {read}");
            assert_eq!(read["topics"][&topic]["schema"], recording["topics"][&topic]["schema"], "{topic}");
        }
        // What happened, not a line a cycle: the mission taken, and the GPS lost only after a
        // second without a fix (its fixes come at half the control loop's rate, and the gaps
        // between them are no loss: once, a line a cycle, 40 in these 8 s). A loaded machine
        // can hold a fix back for a second, so the bound is what 8 s allow, whatever the load.
        let events: Vec<String> = ours["/events"].iter().map(|(_, e)| e["event"].as_str().unwrap().to_owned()).collect();
        let lost = events.iter().filter(|e| *e == "gps-lost").count();
        assert!(events.contains(&"mission".to_owned()) && lost <= 8, "b{i}'s events: {events:?}");
        let clock = swarm_record::metadata(&std::fs::read(&file).unwrap(), swarm_record::CLOCK_METADATA).unwrap();
        assert_eq!(clock.get("start_utc").map(String::as_str), Some("2026-01-01T00:00:00.000Z"), "{clock:?}");
    }
}

/// The layout's topics that a field log has: not the site's shore and points, which come from the
/// scenario, not from what a buoy carries.
fn field_layout_topics() -> Vec<String> {
    layout_topics().into_iter().filter(|t| t != "/scene/shore" && t != "/scene/site").collect()
}

#[test]
fn every_kind_of_recording_reads_through_foxglove_s_indexed_reader() {
    let dir = TestDir::new("foxglove-readers");
    // Lockstep, everything recorded; paced, truth only; the field build (serial links, no
    // telemetry: no believed location); a site, with its shore; the bench's scenario (`bench
    // run`'s own text: 22 buoys on a grid, every world model on).
    let with_site = [&DRAWN[..], &["/scene/shore"]].concat();
    // The field build's GPS at half the control loop's rate, as a real receiver's often is.
    let field = dir.scenario_from("quickstart.toml", &[("[radio]", "[world.gps]\nrate_hz = 5.0\n\n[radio]")]);
    let bench = dir.path.join("bench.toml");
    std::fs::write(&bench, swarm_bench::run::run_scenario_text(22, 10.0, 1.0, false, Some(60.0))).unwrap();
    for (name, file, extra, drawn) in [
        ("lockstep", scenario("quickstart.toml"), vec!["--until", "20"], &DRAWN[..]),
        ("paced-truth", scenario("quickstart.toml"), vec!["--until", "10", "--realtime", "10", "--record", "truth"], &[][..]),
        ("field-build", field.clone(), vec!["--until", "8", "--realtime", "1", "--hardware", "serial"], &DRAWN[..6]),
        ("site", scenario("rehearsal-site.toml"), vec!["--until", "10"], &with_site[..]),
        ("bench", bench.clone(), vec![], &DRAWN[..]),
    ] {
        let out = dir.path.join(name);
        run(&file, &out, &extra).unwrap_or_else(|e| panic!("{name}: {e:#}"));
        let read = reads_like_a_viewer(&out, DEFAULT_START_NS, drawn);
        println!("{name}: {} messages on {} topics, {} chunk indexes", read["messages"], read["topics"].as_object().unwrap().len(), read["chunk_indexes"]);
        if name == "field-build" {
            field_logs_read_like_the_recording(&out, &read);
        }
    }
    assert!(dir.shm_left().is_empty(), "{:?}", dir.shm_left());
}

#[test]
fn a_killed_orchestrators_cut_recording_streams_to_its_last_chunk() {
    let dir = TestDir::new("foxglove-cut");
    let out = dir.path.join("out");
    let o = Orchestrator::start(&scenario("quickstart.toml"), &out, &["--realtime", "2"]);
    wait_for_tick(&out, 30, Duration::from_secs(120));
    o.signal(Signal::SIGKILL);
    drop(o);
    let file = out.join("run.mcap");
    let ours = mcap_messages_so_far(&file).unwrap();
    // No summary, no footer: the indexed reader refuses it, the stream reader reads what is whole.
    let read = foxglove_read(&["--stream", file.to_str().unwrap()]);
    assert_eq!(read["errors"], serde_json::json!([]), "{read}");
    assert_eq!(read["complete"], false);
    let total: usize = ours.values().map(Vec::len).sum();
    assert!(ours["/truth"].len() >= 30, "{} ticks", ours["/truth"].len());
    assert_eq!(read["messages"], total, "{read}");
    assert!(dir.shm_left().is_empty(), "{:?}", dir.shm_left());

    // The dead run is told as crashed by the next command that finds it, and the next run into
    // the directory keeps it aside instead of writing over it (it once overwrote the cut file,
    // exit 0, not a word).
    assert_eq!(summary(&out).unwrap()["outcome"], "running", "what a SIGKILL leaves");
    let cut = std::fs::read(&file).unwrap();
    let ctl = Command::new(binary("orchestrator")).arg("ctl").arg(&out).arg("hold").output_noted().unwrap();
    let said = String::from_utf8_lossy(&ctl.stderr);
    assert!(!ctl.status.success() && said.contains("its run crashed") && said.contains("orchestrator recover"), "{said}");
    let told = summary(&out).unwrap();
    assert!(told["outcome"].as_str().unwrap().starts_with("crashed: the orchestrator (pid ") && told["reached_s"].as_f64() > Some(2.9), "{told}");
    let again = run(&scenario("quickstart.toml"), &out, &["--until", "5"]).unwrap();
    assert_eq!(again["outcome"], "completed");
    let stderr = std::fs::read_to_string(out.with_extension("stderr")).unwrap();
    assert!(stderr.contains("note: the run before this one (pid ") && stderr.contains("crashed-1"), "{stderr}");
    let kept = out.join("crashed-1/run.mcap");
    assert_eq!(std::fs::read(&kept).unwrap(), cut, "the cut recording, kept as it was");
    assert!(summary(&out.join("crashed-1")).unwrap()["outcome"].as_str().unwrap().starts_with("crashed"));
    assert!(!out.join("crashed-1/ctl.sock").exists() && !out.join("ctl.sock").exists());

    // `recover` makes it whole: the indexed reader, which refuses the cut file, and Python's
    // `mcap` read every message of its whole chunks.
    let recovered = out.join("crashed-1/run.recovered.mcap");
    let done = Command::new(binary("orchestrator")).arg("recover").arg(&kept).output_noted().unwrap();
    assert!(done.status.success(), "{}", String::from_utf8_lossy(&done.stderr));
    let read = foxglove_read(&[recovered.to_str().unwrap()]);
    assert_eq!(read["errors"], serde_json::json!([]), "{read}");
    assert_eq!(read["messages"], total, "{read}");
    assert!(read["chunk_indexes"].as_u64() > Some(0), "{read}");
    let python = Command::new("python3")
        .arg("-c")
        .arg("import sys\nfrom mcap.reader import make_reader\nr = make_reader(open(sys.argv[1], 'rb'))\nprint(r.get_summary().statistics.message_count, sum(1 for _ in r.iter_messages()))")
        .arg(&recovered)
        .output_noted()
        .unwrap();
    assert!(python.status.success(), "python's mcap: {}", String::from_utf8_lossy(&python.stderr));
    assert_eq!(String::from_utf8_lossy(&python.stdout).trim(), format!("{total} {total}"), "python's mcap reader");
    let refused = Command::new("python3").arg("-c").arg("import sys\nfrom mcap.reader import make_reader\nmake_reader(open(sys.argv[1], 'rb')).get_summary()").arg(&kept).output_noted().unwrap();
    assert!(!refused.status.success(), "python's mcap reads the cut file's summary: the test no longer tests recover");
}

#[test]
fn foxglove_s_own_client_connects_to_the_live_view_under_either_name_of_the_protocol() {
    let dir = TestDir::new("foxglove-live");
    let out = dir.path.join("out");
    let mut run = Orchestrator::start(&scenario("quickstart.toml"), &out, &["--realtime", "2", "--until", "60", "--live", "127.0.0.1:0"]);
    wait_for_tick(&out, 10, WATCHDOG);
    let url = std::fs::read_to_string(out.join("live.url")).unwrap().trim().to_owned();
    // `foxglove.websocket.v1` is @foxglove/ws-protocol's own (and Lichtblick's to 1.21);
    // `foxglove.sdk.v1` is the Foxglove SDK's.
    for subprotocol in ["foxglove.websocket.v1", "foxglove.sdk.v1"] {
        let seen = foxglove_read_live(&url, subprotocol);
        assert_eq!(seen["errors"], serde_json::json!([]), "{seen}");
        assert_eq!(seen["subprotocol"], subprotocol, "{seen}");
        for i in 0..6 {
            for topic in [format!("/b{i}/location"), format!("/b{i}/location_believed")] {
                assert!(seen["topics"][&topic].as_u64().unwrap_or(0) > 0, "{subprotocol}: nothing on {topic}: {seen}");
            }
        }
        assert!(seen["topics"]["/truth"].as_u64().unwrap_or(0) > 0, "{seen}");
        // The server keeps the scenario's time (2026-01-01T00:00:00Z, the default start, plus
        // the simulated seconds), which viewers stamp live messages with, not their own clock.
        assert!(seen["capabilities"].as_array().unwrap().contains(&serde_json::json!("time")), "{seen}");
        let time_ns = |k: &str| seen[k].as_str().and_then(|s| s.parse::<u64>().ok()).unwrap_or_else(|| panic!("no {k}: {seen}"));
        let start = 1_767_225_600_000_000_000;
        assert!(seen["times"].as_u64().unwrap() >= 10, "{seen}");
        assert!(start + 1_000_000_000 <= time_ns("first_time_ns") && time_ns("first_time_ns") < time_ns("last_time_ns") && time_ns("last_time_ns") <= start + 60_000_000_000, "{seen}");
        // Joining late, a viewer gets what a seek would give it: the area, drawn when it moves,
        // and the events so far (the run's start, at t = 0, among them).
        for topic in ["/scene/area", "/map/area", "/events", "/log"] {
            assert!(seen["topics"][topic].as_u64().unwrap_or(0) > 0, "{subprotocol}: nothing on {topic} for a late viewer: {seen}");
        }
        // Each event carries its own time: the start's is 0 s, 2026-01-01T00:00:00.000Z, though
        // the viewer joined seconds later and stamps what it gets with the server's latest time
        // (the events once all read as the moment it joined).
        let started = seen["events"].as_array().unwrap().iter().find(|e| e["event"] == "started").unwrap_or_else(|| panic!("no start among {}", seen["events"]));
        assert_eq!((started["t_s"].as_f64(), started["utc"].as_str()), (Some(0.0), Some("2026-01-01T00:00:00.000Z")), "{started}");
    }
    run.signal(Signal::SIGTERM);
    run.wait(WATCHDOG);
    assert_eq!(summary(&out).unwrap()["outcome"], "interrupted");
    assert!(dir.shm_left().is_empty(), "{:?}", dir.shm_left());
}

/// What `watch-live.mjs` (@foxglove/ws-protocol's client) sees of `url` in three seconds.
fn foxglove_read_live(url: &str, subprotocol: &str) -> serde_json::Value {
    let node = repo_root().join("tests/node");
    let done = Command::new("node").arg(node.join("watch-live.mjs")).args([url, "3", subprotocol]).output().expect("node is on the PATH");
    let said = String::from_utf8_lossy(&done.stdout);
    serde_json::from_str(&said).unwrap_or_else(|e| panic!("watch-live.mjs {url} {subprotocol}: {e}: {said} {}", String::from_utf8_lossy(&done.stderr)))
}
