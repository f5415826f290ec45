//! The radio emulator in whole runs: scripted degradation, expectations, and the soak scenarios
//! of `scenarios/`, in accelerated time (the long soak in a shortened form).

use tests::*;

fn expectations_pass(s: &serde_json::Value) {
    let checked = s["expectations"].as_array().expect("expectations");
    assert!(!checked.is_empty(), "a soak scenario must expect something");
    for e in checked {
        assert_eq!(e["passed"], true, "{e}");
    }
}

#[test]
fn soak_loss_ramp_meets_its_expectations() {
    let dir = TestDir::new("soak-loss");
    expectations_pass(&run(&scenario("soak-loss-ramp.toml"), &dir.path.join("out"), &[]).unwrap());
}

#[test]
fn soak_latency_ramp_meets_its_expectations() {
    let dir = TestDir::new("soak-latency");
    expectations_pass(&run(&scenario("soak-latency-ramp.toml"), &dir.path.join("out"), &[]).unwrap());
}

#[test]
fn soak_long_meets_its_expectations_in_its_shortened_form() {
    let dir = TestDir::new("soak-long");
    expectations_pass(&run(&scenario("soak-long.toml"), &dir.path.join("out"), &["--until", "600"]).unwrap());
}

/// `(t_s, neighbours known)` of every buoy at every tick, from the recording's telemetry.
fn neighbours(out: &std::path::Path, buoys: usize) -> Vec<Vec<(f64, u64)>> {
    let topics = mcap_messages(&out.join("run.mcap")).unwrap();
    (0..buoys)
        .map(|b| {
            topics[&format!("/b{b}/telemetry")]
                .iter()
                .map(|(t, json)| {
                    let v: serde_json::Value = serde_json::from_slice(json).unwrap();
                    (*t as f64 * 1e-9, v["neighbours"].as_u64().unwrap())
                })
                .collect()
        })
        .collect()
}

#[test]
fn a_partition_splits_the_neighbour_tables_and_healing_merges_them() {
    let dir = TestDir::new("partition");
    let out = dir.path.join("out");
    let s = run(&scenario("soak-partition.toml"), &out, &[]).unwrap();
    expectations_pass(&s);
    let expiry = 5.0;
    for (b, series) in neighbours(&out, 10).iter().enumerate() {
        let at = |lo: f64, hi: f64| series.iter().filter(|(t, _)| *t >= lo && *t < hi).map(|(_, n)| *n).collect::<Vec<_>>();
        // A buoy may forget a neighbour of its own group for a few seconds when a burst of losses
        // outlasts the expiry (one such burst takes a sixth of a 30 s window); so the exact claim
        // is that it never knows anyone of the other group, and the rest is "most of the time":
        // all of its own group for more than half of each window.
        let share = |ns: &[u64], want: u64| ns.iter().filter(|n| **n == want).count() as f64 / ns.len() as f64;
        let before = at(30.0, 60.0);
        assert!(share(&before, 9) > 0.5, "b{b} before the partition: {before:?}");
        let during = at(60.0 + expiry + 1.0, 180.0);
        assert!(during.iter().all(|n| *n <= 4), "b{b} knew a buoy across the partition: {during:?}");
        assert!(share(&during, 4) > 0.5, "b{b} during: {during:?}");
        // Within twice the expiry, as the scenario expects of the whole swarm.
        let healed = series.iter().find(|(t, n)| *t >= 180.0 && *n == 9).map(|(t, _)| t - 180.0);
        assert!(healed.is_some_and(|h| h <= 2.0 * expiry), "b{b} merged again after {healed:?} s");
        assert!(share(&at(180.0 + 2.0 * expiry, 300.0), 9) > 0.5, "b{b} after the heal");
    }
    let dropped = s["dropped_by_reason"]["partition"].as_u64().unwrap();
    assert!(dropped > 0, "the recording must say why: {s}");
}

#[test]
fn a_failed_expectation_fails_the_run_and_says_which() {
    let dir = TestDir::new("expect-fails");
    let path = dir.scenario_from("soak-partition.toml", &[("value = 10.0", "value = 0.1")]);
    let out = dir.path.join("out");
    let mut o = Orchestrator::start(&path, &out, &["--until", "200"]);
    let status = o.wait(WATCHDOG);
    assert_eq!(status.code(), Some(1), "a failed expectation must exit non-zero");
    let stderr = std::fs::read_to_string(out.with_extension("stderr")).unwrap();
    // The others passed, and the summary records all of them; the error names the failed one
    // with what was measured.
    let s = summary(&out).unwrap();
    let reconnect = s["expectations"].as_array().unwrap().iter().find(|e| e["expectation"] == "reconnect_s <= 0.1").expect("checked");
    let measured = reconnect["measured"].as_f64().unwrap();
    assert!(measured > 0.1, "{reconnect}");
    assert!(stderr.contains("expectation(s) failed") && stderr.contains(&format!("reconnect_s <= 0.1 (measured {measured:.4})")), "{stderr}");
    let failed: Vec<_> = s["expectations"].as_array().unwrap().iter().filter(|e| e["passed"] == false).collect();
    assert_eq!(failed.len(), 1, "{s}");
}

#[test]
fn mesh_relaying_carries_the_mission_beyond_the_ground_station() {
    // A line of buoys 15 m apart along the x axis, the ground station 25 m before the first, the
    // simple radio's range 20 m: only b0 hears the station directly.
    let dir = TestDir::new("relay");
    let edits = |hops: &str| {
        vec![
            ("count = 4\nlaunch_m = [-20.0, 0.0]\nspacing_m = 2.0", "count = 4\npositions_m = [[0.0, 0.0], [15.0, 0.0], [30.0, 0.0], [45.0, 0.0]]".to_owned()),
            ("count = 2\nlaunch_m = [-20.0, 6.0]\nspacing_m = 2.0", "count = 2\npositions_m = [[60.0, 0.0], [75.0, 0.0]]".to_owned()),
            ("range_m = 300.0", format!("range_m = 20.0\nrelay_hops = {hops}")),
            ("ground_station_m = [-30.0, 0.0]", "ground_station_m = [-15.0, 0.0]".to_owned()),
            ("duration_s = 90.0", "duration_s = 5.0".to_owned()),
        ]
    };
    let run_with = |hops: &str, name: &str| {
        let e = edits(hops);
        let e: Vec<(&str, &str)> = e.iter().map(|(a, b)| (*a, b.as_str())).collect();
        let path = dir.scenario_from("quickstart.toml", &e);
        let s = run(&path, &dir.path.join(name), &[]).unwrap();
        std::fs::remove_file(&path).ok();
        s
    };
    let direct = run_with("0", "direct");
    let with_mission = |s: &serde_json::Value| s["buoys"].as_array().unwrap().iter().filter(|b| b["mission_seq"] == 1).count();
    assert_eq!(with_mission(&direct), 1, "without relays only b0 hears the station: {direct}");
    assert_eq!(direct["relays_sent"], 0);
    // Station -> b0 direct, then b0 to b4 each relay once more: b5 is five relays away.
    let short = run_with("4", "four-hops");
    assert_eq!(with_mission(&short), 5, "four relays reach b4, not b5: {short}");
    assert_eq!(short["buoys"][5]["mission_seq"], serde_json::Value::Null, "{short}");
    let relayed = run_with("5", "relayed");
    assert_eq!(with_mission(&relayed), 6, "five relays reach every buoy: {relayed}");
    assert!(relayed["relays_sent"].as_u64().unwrap() > 0 && relayed["duplicates"].as_u64().unwrap() > 0, "{relayed}");
    // Relays cost airtime: each is a transmission of its own in the log.
    assert!(relayed["messages_delivered"].as_u64().unwrap() > direct["messages_delivered"].as_u64().unwrap());
}
