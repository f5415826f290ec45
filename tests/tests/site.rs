//! A rehearsal on a real site: the GeoJSON site file places the fleet, the area and the ground
//! station, and the world knows the shore, so that buoys sent onto it run aground, stay there and
//! are counted.

use std::path::{Path, PathBuf};

use swarm_core::Vec2;
use testbed_e2e::*;

/// The practice reservoir with its target area moved from the open water onto the ground
/// station, on the south bank: about two thirds of the area is then on land.
fn site_with_area_on_the_bank(dir: &TestDir) -> PathBuf {
    let site = std::fs::read_to_string(repo_root().join("sites/practice-reservoir.geojson")).unwrap();
    let station = site.lines().find(|l| l.contains("\"ground_station\"")).unwrap();
    let at = &station[station.find("\"coordinates\": ").unwrap()..];
    let station_point = &at[..at.find(']').unwrap() + 1];
    let area = site.lines().find(|l| l.contains("\"role\": \"area\"")).unwrap();
    let at = &area[area.find("\"coordinates\": ").unwrap()..];
    let area_point = &at[..at.find(']').unwrap() + 1];
    let moved = site.replace(&area.to_owned(), &area.replace(area_point, station_point));
    assert_ne!(moved, site);
    std::fs::create_dir_all(dir.path.join("sites")).unwrap();
    std::fs::write(dir.path.join("sites/practice-reservoir.geojson"), moved).unwrap();
    std::fs::create_dir_all(dir.path.join("scenarios")).unwrap();
    let text = std::fs::read_to_string(scenario("rehearsal-site.toml"))
        .unwrap()
        .replace("metric = \"groundings\"\nop = \"==\"\nvalue = 0.0", "metric = \"groundings\"\nop = \">=\"\nvalue = 1.0");
    let path = dir.path.join("scenarios/rehearsal-site.toml");
    std::fs::write(&path, text).unwrap();
    path
}

fn truth_of(out: &Path, node: usize) -> Vec<(f64, Vec2)> {
    let topics = mcap_messages(&out.join("run.mcap")).unwrap();
    topics["/truth"]
        .iter()
        .map(|(t, json)| {
            let frame: serde_json::Value = serde_json::from_slice(json).unwrap();
            let b = &frame["buoys"][node];
            (*t as f64 * 1e-9, Vec2::new(b["x"].as_f64().unwrap(), b["y"].as_f64().unwrap()))
        })
        .collect()
}

#[test]
fn buoys_sent_onto_the_bank_run_aground_and_stay() {
    let dir = TestDir::new("aground");
    let file = site_with_area_on_the_bank(&dir);
    let out = dir.path.join("run");
    let s = run(&file, &out, &["--until", "150"]).unwrap();
    assert_eq!(s["outcome"], "completed", "{s}");
    let water = orchestrator::scenario::load(&file).unwrap().site.unwrap().water;

    let grounded: Vec<(usize, f64)> =
        s["buoys"].as_array().unwrap().iter().enumerate().filter_map(|(i, b)| b["grounded_s"].as_f64().map(|t| (i, t))).collect();
    assert!(grounded.len() >= 3, "most of the area is on land, yet only {grounded:?} ran aground");
    assert_eq!(s["groundings"].as_u64(), Some(grounded.len() as u64));
    let expectation = &s["expectations"][0];
    assert_eq!((expectation["passed"].as_bool(), expectation["measured"].as_f64()), (Some(true), Some(grounded.len() as f64)), "{expectation}");

    let topics = mcap_messages(&out.join("run.mcap")).unwrap();
    let events: Vec<(f64, String)> = events(&topics)
        .into_iter()
        .filter(|(_, e)| e["event"] == "grounded")
        .map(|(t, e)| (t, e["node"].as_str().unwrap().to_owned()))
        .collect();
    assert_eq!(events.len(), grounded.len(), "one event per grounding: {events:?}");
    for (i, t) in &grounded {
        assert!(events.iter().any(|(at, node)| (at - t).abs() < 1e-6 && *node == format!("b{i}")), "b{i} aground at {t} s: {events:?}");
        // From then on it does not move, and it sits on the shoreline.
        let track = truth_of(&out, *i);
        let at: Vec<Vec2> = track.iter().filter(|(time, _)| time >= t).map(|(_, p)| *p).collect();
        assert!(at.windows(2).all(|w| w[0] == w[1]), "b{i} moved after running aground");
        let shore_m = water.distance_to_shore_m(at[0]);
        assert!(water.contains(at[0]) && shore_m < 0.02, "b{i} aground {shore_m} m from the shore");
        // Before, it was moving on the water.
        assert!(track.iter().filter(|(time, _)| time < t).all(|(_, p)| water.contains(*p)), "b{i} was on land before it ran aground");
    }
    assert!(dir.shm_left().is_empty(), "{:?}", dir.shm_left());
}

#[test]
fn the_rehearsal_site_runs_clear_of_the_shore() {
    let dir = TestDir::new("rehearsal");
    let out = dir.path.join("run");
    let s = run(&scenario("rehearsal-site.toml"), &out, &["--until", "60"]).unwrap();
    assert_eq!((s["outcome"].as_str(), s["groundings"].as_u64(), s["agents_failed"].as_u64()), (Some("completed"), Some(0), Some(0)), "{s}");
    // The fleet starts at the site's launch points: the jetty (8 v1) and the east slip (4 v2).
    let loaded = orchestrator::scenario::load(&scenario("rehearsal-site.toml")).unwrap();
    let site = loaded.site.as_ref().unwrap();
    let start: Vec<Vec2> = (0..12).map(|i| truth_of(&out, i)[0].1).collect();
    for (i, p) in start.iter().enumerate() {
        let launch = Vec2::from(site.launch(if i < 8 { "jetty" } else { "east-slip" }).unwrap().position_m);
        assert!((p - launch).norm() < 8.0, "b{i} starts at {p}, {launch} is its launch point");
    }
    // The shore is on the scene once, with its island.
    let topics = mcap_messages(&out.join("run.mcap")).unwrap();
    let shore: Vec<serde_json::Value> = topics["/scene"]
        .iter()
        .filter_map(|(_, json)| {
            let update: serde_json::Value = serde_json::from_slice(json).unwrap();
            update["entities"].as_array().unwrap().iter().find(|e| e["id"] == "shore").cloned()
        })
        .collect();
    assert_eq!(shore.len(), 1, "the shore is drawn once");
    assert_eq!(shore[0]["lines"].as_array().unwrap().len(), 2, "the outline and the island");
}
