//! The radio emulator in whole runs: scripted degradation, expectations, and the soak scenarios
//! of `scenarios/`, in accelerated time (the long soak in a shortened form).

use std::time::Duration;

use testbed_e2e::*;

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
        // outlasts the expiry; so: never anyone of the other group, and mostly all of its own.
        let share = |ns: &[u64], want: u64| ns.iter().filter(|n| **n == want).count() as f64 / ns.len() as f64;
        let before = at(30.0, 60.0);
        assert!(share(&before, 9) > 0.9, "b{b} before the partition: {before:?}");
        let during = at(60.0 + expiry + 1.0, 180.0);
        assert!(during.iter().all(|n| *n <= 4), "b{b} knew a buoy across the partition: {during:?}");
        assert!(share(&during, 4) > 0.9, "b{b} during: {during:?}");
        let healed = series.iter().find(|(t, n)| *t >= 180.0 && *n == 9).map(|(t, _)| t - 180.0);
        assert!(healed.is_some_and(|h| h <= expiry + 1.0), "b{b} merged again after {healed:?} s");
        assert!(share(&at(180.0 + expiry + 1.0, 300.0), 9) > 0.9, "b{b} after the heal");
    }
    let dropped = s["dropped_by_reason"]["partition"].as_u64().unwrap();
    assert!(dropped > 0, "the recording must say why: {s}");
}

#[test]
fn a_failed_expectation_fails_the_run_and_says_which() {
    let dir = TestDir::new("expect-fails");
    let path = dir.scenario_from("soak-partition.toml", &[("value = 6.0", "value = 0.1")]);
    let out = dir.path.join("out");
    let mut o = Orchestrator::start(&path, &out, &["--until", "200"]);
    let status = o.wait(Duration::from_secs(300));
    assert_eq!(status.code(), Some(1), "a failed expectation must exit non-zero");
    let stderr = std::fs::read_to_string(out.with_extension("stderr")).unwrap();
    assert!(stderr.contains("expectation(s) failed") && stderr.contains("reconnect_s <= 0.1 (measured 4."), "{stderr}");
    // The others passed, and the summary records all of them.
    let s = summary(&out).unwrap();
    let failed: Vec<_> = s["expectations"].as_array().unwrap().iter().filter(|e| e["passed"] == false).collect();
    assert_eq!(failed.len(), 1, "{s}");
}
