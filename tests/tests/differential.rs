//! The emulated swarm against the ideal model: with GPS noise off, unlimited range, no loss and
//! the minimum latency, the real agents in the emulated world follow the ideal model's
//! trajectories (first-order kinematics, same start, same information delays) closely.
//!
//! What may differ is the hulls' dynamics. With the calibrated thrust alone (no feedback), a hull
//! starting from rest trails the kinematic model by `L = integral of (v0 - v(t)) dt`: integrating
//! each class's drag law gives 0.45 m for v1 (to 0.5 m/s) and 0.66 m for v2 (to 0.9 m/s), and
//! neighbours lagging alike put the geometry off by up to `2L` (1.32 m); without feedback the run
//! measures 0.59 m (v1) and 1.04 m (v2), within that bound. The agent's speed controller (feed-forward plus
//! PI on the GPS's Doppler velocity) shortens the lag to about 0.3 m for both classes; the
//! tolerances below are set from that measurement, so that a controller that stops working fails.

use tests::*;

/// Per class (v1, v2), m: half as much again as the run measures (0.304 m and 0.321 m; lockstep
/// runs are deterministic, so the margin is for legitimate changes, not noise). Without the speed
/// controller's feedback the run measures 0.589 m and 1.040 m and fails.
const TOLERANCE_M: [f64; 2] = [0.45, 0.48];

#[test]
fn emulated_run_follows_the_ideal_model() {
    let dir = TestDir::new("differential");
    // The paper's printed speed rule; the launch spacing (5 m) wider than the repulsion length
    // (a_R = 2.75 m here), so that the start is not a burst of r^-6 repulsion, which amplifies
    // any difference.
    let path = dir.scenario_from(
        "quickstart.toml",
        &[
            ("range_m = 300.0\n", ""),
            ("speed_rule = \"constant\"", "speed_rule = \"capped\""),
            ("launch_m = [-20.0, 0.0]\nspacing_m = 2.0", "launch_m = [-20.0, 0.0]\nspacing_m = 5.0"),
            ("launch_m = [-20.0, 6.0]\nspacing_m = 2.0", "launch_m = [-20.0, 9.0]\nspacing_m = 5.0"),
        ],
    );
    let out = dir.path.join("out");
    let mut o = Orchestrator::start(&path, &out, &["--until", "60"]);
    assert!(o.wait(WATCHDOG).success());

    let loaded = swarm_scenario::load(&path).unwrap();
    let ideal = orchestrator::replay::ideal_trajectories(&loaded, 1, Some(60.0)).unwrap();
    let truth = mcap_messages(&out.join("run.mcap")).unwrap().remove("/truth").unwrap();
    assert_eq!(truth.len(), ideal.len());

    // Buoys b0 to b3 are v1, b4 and b5 v2 (quickstart's fleet).
    let class = |i: usize| if i < 4 { 0 } else { 1 };
    let mut worst = [(0.0f64, 0usize, 0usize); 2];
    let mut travelled = 0.0f64;
    for (tick, (_, json)) in truth.iter().enumerate() {
        let frame: serde_json::Value = serde_json::from_slice(json).unwrap();
        for (i, b) in frame["buoys"].as_array().unwrap().iter().enumerate() {
            let (x, y) = (b["x"].as_f64().unwrap(), b["y"].as_f64().unwrap());
            let d = ((x - ideal[tick][i].x).powi(2) + (y - ideal[tick][i].y).powi(2)).sqrt();
            let w = &mut worst[class(i)];
            if d > w.0 {
                *w = (d, tick, i);
            }
            travelled = travelled.max((ideal[tick][i] - ideal[0][i]).norm());
        }
    }
    assert!(travelled > 10.0, "the buoys barely moved ({travelled} m): the comparison would be empty");
    for (name, (d, tick, i), tolerance_m) in [("v1", worst[0], TOLERANCE_M[0]), ("v2", worst[1], TOLERANCE_M[1])] {
        println!("{name}: largest difference {d:.3} m (buoy {i} at tick {tick}); tolerance {tolerance_m:.3} m");
        assert!(d < tolerance_m, "{name} buoy {i} is {d:.3} m from the ideal model at tick {tick}");
    }
}
