//! A rehearsal on a real site: the GeoJSON site file places the fleet, the area and the ground
//! station, and the world knows the shore, so that buoys sent onto it run aground, stay there and
//! are counted.

use std::path::{Path, PathBuf};

use swarm_core::Vec2;
use tests::*;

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
    let text = std::fs::read_to_string(scenario("rehearsal-site.toml")).unwrap().replace("metric = \"groundings\"\nop = \"==\"\nvalue = 0.0", "metric = \"groundings\"\nop = \">=\"\nvalue = 1.0");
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
    let water = swarm_scenario::load(&file).unwrap().site.unwrap().water;

    let grounded: Vec<(usize, f64)> = s["buoys"].as_array().unwrap().iter().enumerate().filter_map(|(i, b)| b["grounded_s"].as_f64().map(|t| (i, t))).collect();
    assert!(grounded.len() >= 3, "most of the area is on land, yet only {grounded:?} ran aground");
    assert_eq!(s["groundings"].as_u64(), Some(grounded.len() as u64));
    let expectation = &s["expectations"][0];
    assert_eq!((expectation["passed"].as_bool(), expectation["measured"].as_f64()), (Some(true), Some(grounded.len() as f64)), "{expectation}");

    let topics = mcap_messages(&out.join("run.mcap")).unwrap();
    let events: Vec<(f64, String)> = events(&topics).into_iter().filter(|(_, e)| e["event"] == "grounded").map(|(t, e)| (t, e["node"].as_str().unwrap().to_owned())).collect();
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
    let loaded = swarm_scenario::load(&scenario("rehearsal-site.toml")).unwrap();
    let site = loaded.site.as_ref().unwrap();
    let start: Vec<Vec2> = (0..12).map(|i| truth_of(&out, i)[0].1).collect();
    for (i, p) in start.iter().enumerate() {
        let launch = Vec2::from(site.launch(if i < 8 { "jetty" } else { "east-slip" }).unwrap().position_m);
        assert!((p - launch).norm() < 8.0, "b{i} starts at {p}, {launch} is its launch point");
    }
    // The shore is drawn once, at the start, on a topic of its own (a viewer's seek finds it),
    // with its island; and on the map, the water a polygon with the island its hole.
    let topics = mcap_messages(&out.join("run.mcap")).unwrap();
    let json = |topic: &str| -> Vec<(u64, serde_json::Value)> { topics[topic].iter().map(|(t, j)| (*t, serde_json::from_slice(j).unwrap())).collect() };
    let shore = json("/scene/shore");
    assert_eq!(shore.len(), 1, "the shore is drawn once");
    assert_eq!(shore[0].0, 0, "at the start");
    let entities = shore[0].1["entities"].as_array().unwrap();
    assert_eq!((entities.len(), entities[0]["id"].as_str()), (1, Some("shore")));
    assert_eq!(entities[0]["lines"].as_array().unwrap().len(), 2, "the outline and the island");
    assert!(json("/scene").iter().all(|(_, u)| u["entities"].as_array().unwrap().iter().all(|e| e["id"] == "buoys")));
    let map = json("/map/site");
    assert_eq!(map.len(), 1);
    let geojson: serde_json::Value = serde_json::from_str(map[0].1["geojson"].as_str().unwrap()).unwrap();
    let rings = geojson["features"][0]["geometry"]["coordinates"].as_array().unwrap();
    assert_eq!(rings.len(), 2, "the outline and the island as its hole: {geojson}");
    let first = &rings[0][0];
    assert_eq!(first, rings[0].as_array().unwrap().last().unwrap(), "a closed ring");
    let datum = site.datum;
    assert!((first[0].as_f64().unwrap() - datum.lon_deg).abs() < 0.01 && (first[1].as_f64().unwrap() - datum.lat_deg).abs() < 0.01, "[lon, lat] near the datum: {first}");
    // The site's own points, where its file puts them, named for the crew, with the buoys each
    // launches: on the map (a name a viewer shows) and on the 3D panel (a label).
    let features = geojson["features"].as_array().unwrap();
    let frame = swarm_core::LocalFrame::new(datum);
    let point = |role: &str| -> Vec<(String, Vec2)> {
        features
            .iter()
            .filter(|f| f["properties"]["role"] == role)
            .map(|f| {
                let at = &f["geometry"]["coordinates"];
                let g = swarm_core::LatLon { lat_deg: at[1].as_f64().unwrap(), lon_deg: at[0].as_f64().unwrap() };
                (f["properties"]["name"].as_str().unwrap().to_owned(), frame.to_local(g))
            })
            .collect()
    };
    let launches = point("launch");
    assert_eq!(launches.iter().map(|(n, _)| n.as_str()).collect::<Vec<_>>(), ["launch jetty: b0-b7 (v1)", "launch east-slip: b8-b11 (v2)"], "{geojson}");
    for (name, at) in &launches {
        let file = Vec2::from(site.launch(name.split(' ').nth(1).unwrap().trim_end_matches(':')).unwrap().position_m);
        assert!((at - file).norm() < 0.05, "{name} drawn at {at}, the site file has {file}");
    }
    let station = point("ground_station");
    assert_eq!(station.len(), 1, "{geojson}");
    assert!((station[0].1 - Vec2::from(site.ground_station_m.unwrap())).norm() < 0.05, "{station:?}");
    assert!(features.iter().filter(|f| f["properties"]["role"] == "water").all(|f| f["properties"]["style"]["fillOpacity"].as_f64() > Some(0.0)), "the water is filled: it reads with no map tiles");
    let scene = json("/scene/site");
    assert_eq!(scene.len(), 1, "the site's points are drawn once");
    let texts: Vec<&str> = scene[0].1["entities"][0]["texts"].as_array().unwrap().iter().map(|t| t["text"].as_str().unwrap()).collect();
    assert_eq!(texts, ["launch jetty: b0-b7 (v1)", "launch east-slip: b8-b11 (v2)", "ground station"]);
}

/// `orchestrator preflight` on a copy of the rehearsal's site and scenario, edited: its exit
/// status, its report, and the verdict of each named check.
fn preflight(dir: &TestDir, name: &str, site_edit: Option<(&str, &str)>, scenario_edit: Option<(&str, &str)>) -> (bool, String, serde_json::Value) {
    let root = dir.path.join(name);
    std::fs::create_dir_all(root.join("sites")).unwrap();
    std::fs::create_dir_all(root.join("scenarios")).unwrap();
    let mut site = std::fs::read_to_string(repo_root().join("sites/practice-reservoir.geojson")).unwrap();
    if let Some((from, to)) = site_edit {
        assert!(site.contains(from), "{from}");
        site = site.replace(from, to);
    }
    std::fs::write(root.join("sites/practice-reservoir.geojson"), site).unwrap();
    let mut text = std::fs::read_to_string(scenario("rehearsal-site.toml")).unwrap();
    if let Some((from, to)) = scenario_edit {
        assert!(text.contains(from), "{from}");
        text = text.replace(from, to);
    }
    let file = root.join("scenarios/rehearsal-site.toml");
    std::fs::write(&file, text).unwrap();
    let out = root.join("preflight");
    let o = std::process::Command::new(binary("orchestrator")).arg("preflight").arg(&file).arg("--out").arg(&out).output().unwrap();
    let printed = format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("preflight.json")).unwrap()).unwrap();
    let svg = std::fs::read_to_string(out.join("preflight.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("ground station") && svg.contains("jetty"), "the map");
    (o.status.success(), printed, report)
}

fn verdict(report: &serde_json::Value, check: &str) -> Vec<String> {
    report["checks"].as_array().unwrap().iter().filter(|c| c["name"] == check).map(|c| c["verdict"].as_str().unwrap().to_owned()).collect()
}

#[test]
fn preflight_passes_the_rehearsal_and_fails_what_will_not_work() {
    let dir = TestDir::new("preflight");
    let (ok, printed, report) = preflight(&dir, "as-shipped", None, None);
    assert!(ok && report["passed"] == true, "{printed}");
    for check in ["launch on water", "area on water", "endurance", "transit", "shore", "radio"] {
        assert!(!verdict(&report, check).is_empty() && verdict(&report, check).iter().all(|v| v == "ok"), "{check}: {printed}");
    }
    // The energy is the fleet's own, measured on the battery model: v2 draws more than v1.
    let e = report["endurance"].as_array().unwrap();
    assert!(e[1]["station_power_w"].as_f64().unwrap() > e[0]["station_power_w"].as_f64().unwrap(), "{printed}");

    // The ground station moved 2.2 km east, on the same bank: beyond any 2.4 GHz link here.
    let station = r#""ground_station", "name": "control tent on the south bank"}, "geometry": {"type": "Point", "coordinates": [103.9306"#;
    let (ok, printed, report) = preflight(&dir, "far-station", Some((station, &station.replace("103.9306", "103.9506"))), None);
    assert!(!ok && printed.contains("preflight failed: radio"), "{printed}");
    assert_eq!(verdict(&report, "radio"), ["fail"], "{printed}");
    assert!(report["worst_link_m"].as_f64().unwrap() > 2000.0, "{printed}");

    // Batteries of 2 Wh: neither class lasts the 15 minutes.
    let (ok, printed, report) = preflight(&dir, "small-batteries", None, Some(("launch = \"jetty\"\n", "launch = \"jetty\"\nbattery_wh = 2.0\n")));
    assert!(!ok && printed.contains("endurance"), "{printed}");
    assert_eq!(verdict(&report, "endurance"), ["fail", "ok"], "{printed}");

    // The v2 launched from a point on land, south of the bank.
    let (ok, printed, report) = preflight(&dir, "launch-on-land", None, Some(("launch = \"east-slip\"", "launch_m = [200.0, -40.0]")));
    assert!(!ok, "{printed}");
    assert_eq!(verdict(&report, "launch on water"), ["fail"], "{printed}");
    assert!(printed.contains("4 of 12 buoys start on land"), "{printed}");
}

#[test]
fn preflight_energy_is_what_the_emulated_fleet_draws() {
    // The quickstart fleet, emulated (real agents, radio emulator) and then rehearsed in-process
    // by preflight: the hungriest buoy of each class should draw the same energy within 15%.
    let dir = TestDir::new("preflight-energy");
    let s = run(&scenario("quickstart.toml"), &dir.path.join("run"), &[]).unwrap();
    let out = dir.path.join("preflight");
    let o = std::process::Command::new(binary("orchestrator")).arg("preflight").arg(scenario("quickstart.toml")).arg("--out").arg(&out).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stdout));
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("preflight.json")).unwrap()).unwrap();
    for (entry, (class, capacity_wh)) in [("v1", 74.0), ("v2", 111.0)].into_iter().enumerate() {
        let drawn = s["buoys"].as_array().unwrap().iter().filter(|b| b["class"] == class).map(|b| (1.0 - b["battery_fraction_end"].as_f64().unwrap()) * capacity_wh).fold(0.0, f64::max);
        let predicted = report["endurance"][entry]["energy_wh"].as_f64().unwrap();
        assert!((predicted / drawn - 1.0).abs() < 0.15, "{class}: preflight {predicted:.3} Wh, emulated {drawn:.3} Wh");
    }
}
