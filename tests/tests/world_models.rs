//! The world's models seen through whole runs of the real binaries: the speed trial of the two
//! designs in wind, and a GPS outage.

use tests::*;

fn trial(s: &serde_json::Value) -> Vec<Vec<Option<f64>>> {
    s["trial"].as_array().unwrap().iter().map(|leg| leg.as_array().unwrap().iter().map(|t| t.as_f64()).collect()).collect()
}

#[test]
fn strong_wind_stops_v1_but_not_v2() {
    let dir = TestDir::new("speed-trial");
    let calm = dir.scenario_from("speed-trial-100m.toml", &[("speed_mps = 12.0 ", "speed_mps = 0.0 ")]);
    let calm = trial(&run(&calm, &dir.path.join("calm"), &[]).unwrap());
    let moderate = dir.scenario_from("speed-trial-100m.toml", &[("speed_mps = 12.0 ", "speed_mps = 6.0 ")]);
    let moderate = trial(&run(&moderate, &dir.path.join("moderate"), &[]).unwrap());
    let strong = trial(&run(&scenario("speed-trial-100m.toml"), &dir.path.join("strong"), &[]).unwrap());

    // Calm water: both finish both legs, v2 about 1.8 times as fast.
    for leg in &calm {
        let (v1, v2) = (leg[0].unwrap(), leg[1].unwrap());
        assert!((1.6..2.0).contains(&(v1 / v2)), "calm: v1 {v1} s, v2 {v2} s");
    }
    // Upwind (leg 2) in a moderate wind: v1 loses much more speed than v2.
    let loss = |calm: f64, windy: f64| 1.0 - calm / windy;
    let (l1, l2) = (loss(calm[1][0].unwrap(), moderate[1][0].unwrap()), loss(calm[1][1].unwrap(), moderate[1][1].unwrap()));
    assert!(l1 > 0.15 && l1 > 5.0 * l2, "upwind speed lost: v1 {l1:.3}, v2 {l2:.3}");
    // The strongest setting: v1 makes no headway, v2 finishes about as fast as in calm water.
    assert_eq!(strong[1][0], None, "v1 finished upwind in the strong wind: {strong:?}");
    let v2 = strong[1][1].expect("v2 must finish upwind");
    assert!(v2 < 1.1 * calm[1][1].unwrap(), "v2 upwind {v2} s against calm {} s", calm[1][1].unwrap());
}

/// Positions of every buoy at simulated time `t_s`, from the recording's `/truth`.
fn positions_at(out: &std::path::Path, t_s: f64) -> Vec<(f64, f64)> {
    let truth = &mcap_messages(&out.join("run.mcap")).unwrap()["/truth"];
    let (_, json) = truth.iter().find(|(t, _)| *t >= (t_s * 1e9) as u64).expect("time in the run");
    let frame: serde_json::Value = serde_json::from_slice(json).unwrap();
    frame["buoys"].as_array().unwrap().iter().map(|b| (b["x"].as_f64().unwrap(), b["y"].as_f64().unwrap())).collect()
}

#[test]
fn a_short_gps_outage_is_ridden_out() {
    // A settled swarm of six inside a 10 m disk, the printed speed rule, a consumer GPS; the
    // receivers lose their fix from 60 to 70 s.
    let dir = TestDir::new("gps-outage");
    let edits: &[(&str, &str)] = &[
        ("speed_rule = \"constant\"", "speed_rule = \"capped\""),
        ("launch_m = [-20.0, 0.0]\nspacing_m = 2.0", "launch_m = [-2.0, -2.0]\nspacing_m = 3.0"),
        ("launch_m = [-20.0, 6.0]\nspacing_m = 2.0", "launch_m = [3.0, 3.0]\nspacing_m = 3.0"),
        ("[radio]", "[world.gps]\nrate_hz = 5.0\nnoise_m = 0.5\nbias_m = 1.0\nvelocity_noise_mps = 0.05\nOUTAGE\n[radio]"),
    ];
    let with_edits = |outage: &str| {
        let e: Vec<(&str, String)> = edits.iter().map(|(a, b)| (*a, b.replace("OUTAGE", outage))).collect();
        e
    };
    let plain = with_edits("");
    let plain: Vec<(&str, &str)> = plain.iter().map(|(a, b)| (*a, b.as_str())).collect();
    let outage = with_edits("outages_s = [[60.0, 70.0]]");
    let outage: Vec<(&str, &str)> = outage.iter().map(|(a, b)| (*a, b.as_str())).collect();
    let a = dir.path.join("no-outage");
    let b = dir.path.join("outage");
    std::fs::create_dir_all(&a).unwrap();
    std::fs::create_dir_all(&b).unwrap();
    let path_a = dir.scenario_from("quickstart.toml", &plain);
    let sa = run(&path_a, &a.join("out"), &["--until", "80"]).unwrap();
    let path_b = dir.scenario_from("quickstart.toml", &outage);
    let sb = run(&path_b, &b.join("out"), &["--until", "80"]).unwrap();
    assert_eq!(sa["agents_failed"], 0);
    assert_eq!(sb["agents_failed"], 0);

    // No fix reached any buoy during the outage, and fixes came before and after it.
    let topics = mcap_messages(&b.join("out/run.mcap")).unwrap();
    for buoy in 0..6 {
        let sensors = &topics[&format!("/b{buoy}/sensors")];
        let has_fix = |lo: f64, hi: f64| {
            sensors.iter().any(|(t, json)| {
                let t = *t as f64 * 1e-9;
                t >= lo && t < hi && !serde_json::from_slice::<serde_json::Value>(json).unwrap()["gps"].is_null()
            })
        };
        assert!(!has_fix(60.0, 70.0), "b{buoy} got a fix during the outage");
        assert!(has_fix(50.0, 60.0) && has_fix(70.1, 80.0), "b{buoy} had no fixes around the outage");
    }

    // The formation holds: at the outage's end every buoy is within 2 m of where the same run
    // without an outage has it (every sensor has its own random stream, so the two runs differ by
    // the outage alone). Dead reckoning carries each buoy's last Doppler velocity, whose noise is
    // 0.05 m/s per axis: over 10 s the estimate drifts 0.5 m per axis (1 sigma), and the 2D drift
    // stays below 1.9 m with probability 0.999; the control law follows the estimate.
    let (pa, pb) = (positions_at(&a.join("out"), 70.0), positions_at(&b.join("out"), 70.0));
    let worst = pa.iter().zip(&pb).map(|(p, q)| ((p.0 - q.0).powi(2) + (p.1 - q.1).powi(2)).sqrt()).fold(0.0, f64::max);
    println!("largest difference at the outage's end: {worst:.3} m");
    assert!(worst < 2.0, "a buoy strayed {worst:.3} m from the run without the outage");
}

/// Still buoys in a sea, through the real binaries: the recording's `/truth` carries each hull's
/// heave, from which the sea state is read back (Hs from its variance, Tp from its mean
/// zero-upcrossing period), and no hull moves faster than the sea allows. Linear theory's
/// figures for this sea (JONSWAP, Hs 0.3 m, Tp 2 s, gamma 3.3, over the band 0.5 to 6 times the
/// peak), integrated by hand: Tz = 2 pi sqrt(m0 / m2) = 0.788 Tp; the hull's velocity along the
/// waves, `int S w² e^(-2 k d) dw`, has a standard deviation of 0.267 m/s.
#[test]
fn a_sea_is_read_back_from_the_recorded_heave() {
    let dir = TestDir::new("waves-still");
    let out = dir.path.join("run");
    let s = run(&scenario("waves-still.toml"), &out, &["--until", "600"]).unwrap();
    assert_eq!(s["outcome"], "completed", "{s}");
    let truth = &mcap_messages(&out.join("run.mcap")).unwrap()["/truth"];
    let frames: Vec<serde_json::Value> = truth.iter().map(|(_, j)| serde_json::from_slice(j).unwrap()).collect();
    let buoys = frames[0]["buoys"].as_array().unwrap().len();
    assert_eq!(buoys, 8);
    let (mut var, mut upcrossings, mut samples, mut fastest) = (0.0, 0usize, 0usize, 0.0f64);
    for b in 0..buoys {
        // After a minute to settle.
        let heave: Vec<f64> = frames[600..].iter().map(|f| f["buoys"][b]["heave_m"].as_f64().unwrap()).collect();
        let mean = heave.iter().sum::<f64>() / heave.len() as f64;
        var += heave.iter().map(|h| (h - mean).powi(2)).sum::<f64>();
        upcrossings += heave.windows(2).filter(|w| w[0] < mean && w[1] >= mean).count();
        samples += heave.len();
        for f in &frames {
            let v = &f["buoys"][b];
            fastest = fastest.max(v["vx"].as_f64().unwrap().hypot(v["vy"].as_f64().unwrap()));
        }
    }
    let hs = 4.0 * (var / samples as f64).sqrt();
    let tz = samples as f64 * 0.1 / upcrossings as f64;
    let tp = tz / 0.788;
    assert!((hs / 0.3 - 1.0).abs() < 0.05, "Hs from the recorded heave {hs:.4} m, the scenario's 0.3 m");
    assert!((tp / 2.0 - 1.0).abs() < 0.05, "Tp from the recorded heave {tp:.3} s (Tz {tz:.3} s), the scenario's 2 s");
    assert!(fastest < 7.0 * 0.267, "a hull at {fastest:.3} m/s in /truth");
    assert!(dir.shm_left().is_empty(), "{:?}", dir.shm_left());
}

/// A world state that is no longer a number (a model pushed outside what it holds for; the
/// checks leave no scenario that does it, so the test suite's fault makes one) stops the run at
/// that tick, naming the buoy and the tick, with a recording readable up to it: once, NaN hulls
/// made each beacon wait 10 s and the run crawl on at a simulated second a minute, unsaid.
#[test]
fn a_world_that_is_no_longer_finite_fails_the_run_at_once_naming_the_buoy() {
    let dir = TestDir::new("nonfinite");
    let out = dir.path.join("run");
    let mut o = Orchestrator::start_with_env(&scenario("quickstart.toml"), &out, &[], &[("BST_INJECT_NONFINITE", "50:b3")]);
    let status = o.wait(WATCHDOG);
    assert_eq!(status.code(), Some(1), "{}", std::fs::read_to_string(out.with_extension("stderr")).unwrap_or_default());
    let s = summary(&out).unwrap();
    let outcome = s["outcome"].as_str().unwrap();
    assert!(outcome.contains("world failed") && outcome.contains("b3's hull is no longer finite at tick 51 (t = 5.100 s)"), "{outcome}");
    assert!(s["ticks_run"].as_u64().unwrap() <= 52, "{s}");
    let recorded = truth_ticks_without_gap(&mcap_messages(&out.join("run.mcap")).unwrap());
    assert!(recorded >= 50, "{recorded} ticks recorded");
    assert!(dir.shm_left().is_empty(), "{:?}", dir.shm_left());
}
