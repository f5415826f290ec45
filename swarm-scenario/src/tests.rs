use std::path::{Path, PathBuf};

use super::*;

const GOOD: &str = r#"
[scenario]
name = "t"

[area]
shape = "peanut"
r0_m = 1.0
omega_rad_per_s = 0.5

[sweep]
n = 20
v0_mps = 1.0
omega_bar = [0.1, 1.0]
rho_f = [0.0]
seeds = [1]

[sweep.protocol]
dt = 0.01
steps_per_period = 40
warmup = 10.0
warmup_periods = 1.0
window = 10.0
window_periods = 1.0
samples_per_period = 8
min_samples = 10
max_samples = 100
"#;

fn err(text: &str) -> ScenarioError {
    parse(Path::new("s.toml"), text.to_owned()).expect_err("must be rejected")
}

#[test]
fn the_serial_lines_are_checked_by_name() {
    let base = format!("{GOOD}\n[serial]\nnmea_baud = 38400\ngarbled = 0.1\ndropped = 0.1\n");
    parse(Path::new("s.toml"), base.clone()).unwrap();
    for (from, to, field, says) in [
        ("nmea_baud = 38400", "nmea_baud = 12345", "serial.nmea_baud", "not one of"),
        ("garbled = 0.1", "garbled = 1.5", "serial.garbled", "[0, 1]"),
        ("dropped = 0.1", "dropped = 0.95", "serial.dropped", "more than every sentence"),
    ] {
        let e = err(&base.replace(from, to));
        assert_eq!(e.field, field, "{e}");
        assert!(e.line.is_some() && e.message.contains(says), "{e}");
    }
}

#[test]
fn good_scenario_parses() {
    let l = parse(Path::new("s.toml"), GOOD.to_owned()).unwrap();
    assert_eq!(l.sweep().unwrap().n, 20);
}

#[test]
fn unknown_key_names_file_line_and_field() {
    let e = err(&GOOD.replace("v0_mps = 1.0", "v0_mps = 1.0\nspeed_limit = 3"));
    assert_eq!(e.line, Some(13), "{e}");
    assert!(e.message.contains("speed_limit"), "{e}");
    assert!(e.to_string().starts_with("s.toml:13: sweep.speed_limit: unknown field"), "{e}");
}

#[test]
fn wrong_type_names_the_field() {
    let e = err(&GOOD.replace("v0_mps = 1.0", "v0_mps = \"fast\""));
    assert_eq!((e.line, e.field.as_str()), (Some(12), "sweep.v0_mps"), "{e}");
}

#[test]
fn alpha_outside_range_is_rejected() {
    let e = err(&GOOD.replace("omega_rad_per_s = 0.5", "alpha = 2.5"));
    assert_eq!((e.line, e.field.as_str()), (Some(8), "area.alpha"), "{e}");
    assert!(e.message.contains("[0, 2]"), "{e}");
}

#[test]
fn n_below_one_is_rejected() {
    let e = err(&GOOD.replace("n = 20", "n = 0"));
    assert_eq!((e.line, e.field.as_str()), (Some(11), "sweep.n"), "{e}");
    let e = err(&GOOD.replace("n = 20", "n = -3"));
    assert_eq!((e.line, e.field.as_str()), (Some(11), "sweep.n"), "{e}");
}

#[test]
fn negative_speed_is_rejected() {
    let e = err(&GOOD.replace("v0_mps = 1.0", "v0_mps = -1.0"));
    assert_eq!((e.line, e.field.as_str()), (Some(12), "sweep.v0_mps"), "{e}");
}

#[test]
fn nested_field_is_located() {
    let e = err(&GOOD.replace("dt = 0.01", "dt = 0.0"));
    assert_eq!((e.line, e.field.as_str()), (Some(18), "sweep.protocol.dt"), "{e}");
}

fn run_scenario(extra: &str) -> String {
    format!(
        "[area]\nshape = \"disk\"\nradius_m = 10.0\n\n[run]\nduration_s = 10.0\n\n\
         [[fleet]]\nclass = \"v1\"\ncount = 3\nlaunch_m = [0.0, 0.0]\n\n{extra}"
    )
}

#[test]
fn the_start_in_utc_and_the_detail_rate_are_checked_by_name() {
    let with = |line: &str| parse(Path::new("s.toml"), run_scenario("").replace("duration_s = 10.0\n", &format!("duration_s = 10.0\n{line}\n")));
    let l = with("").unwrap();
    // 2026-01-01T00:00:00Z, the default: 20,454 days after the Unix epoch.
    assert_eq!((l.start_utc().unwrap().as_str(), l.start_unix_ns().unwrap()), (DEFAULT_START_UTC, 20_454 * 86_400 * 1_000_000_000));
    assert_eq!(l.run_section().unwrap().detail_hz(), DEFAULT_DETAIL_HZ);
    // Offsets are UTC after all: 11:30 at +02:00 is 09:30Z, 2018-06-20 (17,702 days).
    let l = with("start_utc = \"2018-06-20T11:30:00+02:00\"\ndetail_hz = 10.0").unwrap();
    assert_eq!(l.start_unix_ns().unwrap(), (17_702 * 86_400 + 9 * 3600 + 1800) * 1_000_000_000);
    assert_eq!(l.run_section().unwrap().detail_hz(), 10.0);
    for (line, field, says) in [
        ("start_utc = \"2018-06-20 09:30\"", "run.start_utc", "not an RFC 3339 time"),
        ("start_utc = \"1969-12-31T23:59:59Z\"", "run.start_utc", "outside 1970 to 2099"),
        ("start_utc = \"2100-01-01T00:00:00Z\"", "run.start_utc", "outside 1970 to 2099"),
        ("start_utc = \"9999-12-31T23:59:59Z\"", "run.start_utc", "outside 1970 to 2099"),
        ("detail_hz = 0.0", "run.detail_hz", "positive"),
        ("detail_hz = 20.0", "run.detail_hz", "must not exceed run.tick_hz"),
    ] {
        let e = with(line).expect_err(line);
        assert_eq!(e.field, field, "{e}");
        assert!(e.line == Some(7) && e.message.contains(says), "{line}: {e}");
    }
}

#[test]
fn hosts_are_checked_by_name_and_the_buoys_split_over_them() {
    let hosts = |body: &str| parse(Path::new("s.toml"), run_scenario(&format!("[hosts]\n{body}\n")));
    let l = hosts("remote = [\"b\", \"c\"]").unwrap();
    let split: Vec<(String, std::ops::Range<usize>)> = l.placement();
    assert_eq!(split, vec![("local".to_owned(), 0..1), ("b".to_owned(), 1..2), ("c".to_owned(), 2..3)]);
    let l = hosts("remote = [\"b\"]").unwrap();
    assert_eq!(l.placement(), vec![("local".to_owned(), 0..2), ("b".to_owned(), 2..3)], "the remainder on the first hosts");
    assert!(hosts("remote = [\"boat-2_b\"]").is_ok(), "letters, digits, '-' and '_'");
    let l = hosts("remote = [\"b\"]\nbuoys = { local = 0, b = 3 }").unwrap();
    assert_eq!(l.placement(), vec![("local".to_owned(), 0..0), ("b".to_owned(), 0..3)]);
    let local = parse(Path::new("s.toml"), run_scenario("")).unwrap();
    assert_eq!(local.placement(), vec![("local".to_owned(), 0..3)]);
    assert_eq!(local.host_key().unwrap(), None);
    // The key file, relative to the scenario; missing, or not a key, is an error naming it.
    struct Removed(PathBuf);
    impl Drop for Removed {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
    let dir = std::env::temp_dir().join(format!("bst-scenario-key-{}", std::process::id()));
    let _removed = Removed(dir.clone());
    std::fs::create_dir_all(&dir).unwrap();
    let keyed = |key: Option<&str>| {
        let _ = std::fs::remove_file(dir.join("hosts.key"));
        if let Some(k) = key {
            std::fs::write(dir.join("hosts.key"), k).unwrap();
        }
        parse(&dir.join("s.toml"), run_scenario("[hosts]\nremote = [\"b\"]\nkey_file = \"hosts.key\"\n")).unwrap().host_key()
    };
    assert_eq!(keyed(Some("a-key-of-twenty-chars\n")).unwrap().as_deref(), Some("a-key-of-twenty-chars"));
    for bad in [None, Some("short"), Some("has a space in it, sixteen+")] {
        let e = keyed(bad).unwrap_err();
        assert_eq!(e.field, "hosts.key_file", "{e}");
        assert!(e.to_string().contains("hosts.key"), "{e}");
    }
    for (body, field, says) in [
        ("remote = [\"b\", \"b\"]", "hosts.remote.1", "named twice"),
        ("remote = [\"local\"]", "hosts.remote.0", "not a host name"),
        ("remote = [\"../x\"]", "hosts.remote.0", "not a host name"),
        ("remote = [\"b\"]\nlisten = \"udp/1.2.3.4:7447\"", "hosts.listen", "tcp/ADDR:PORT"),
        ("remote = [\"b\"]\nlisten = \"tcp/1.2.3.4:65535\"", "hosts.listen", "next"),
        ("remote = [\"b\"]\nlisten = \"tcp/1.2.3.4:0\"", "hosts.listen", "tcp/ADDR:PORT"),
        ("remote = [\"b\"]\nbuoys = { local = 1, b = 1 }", "hosts.buoys", "places 2 buoys; the fleet has 3"),
        ("remote = [\"b\"]\nbuoys = { b = 3 }", "hosts.buoys", "no count for \"local\""),
        ("remote = [\"b\"]\nbuoys = { local = 1, b = 1, c = 1 }", "hosts.buoys.c", "not in hosts.remote"),
        ("remote = [\"b\"]\non_loss = \"shrug\"", "hosts.on_loss", "unknown variant"),
        ("key_file = \"hosts.key\"", "hosts.key_file", "names none"),
    ] {
        let e = hosts(body).unwrap_err();
        assert!(e.field.starts_with(field) && e.to_string().contains(says), "{body}: {e}");
        assert!(e.line.is_some(), "{e}");
    }
}

#[test]
fn operator_entries_are_checked_and_name_the_entry() {
    let entry = |body: &str| run_scenario(&format!("[[operator]]\nat_s = 1.0\ncommand = \"hold\"\n\n[[operator]]\n{body}\n"));
    let ok = parse(Path::new("s.toml"), entry("at_s = 5.0\ncommand = \"gps-outage\"\nbuoy = \"b2\"\nseconds = 3.0")).unwrap();
    assert_eq!(ok.operator_schedule().iter().map(|e| e.command.name()).collect::<Vec<_>>(), ["hold", "gps-outage"]);
    let cases = [
        ("at_s = 5.0\ncommand = \"kill\"\nbuoy = \"b3\"", "operator.1.buoy", "b0 to b2"),
        ("at_s = 50.0\ncommand = \"recall\"", "operator.1.at_s", "within the run"),
        ("at_s = 5.0\ncommand = \"hold\"\nseconds = 3.0", "operator.1.seconds", "does not apply"),
        ("at_s = 5.0\ncommand = \"area\"", "operator.1.area", "needs area"),
        ("at_s = 5.0\ncommand = \"area\"\narea = { shape = \"disk\", radius_m = -1.0 }", "operator.1.area.radius_m", "positive"),
        ("at_s = 5.0\ncommand = \"jam\"\nseconds = 0.0", "operator.1.seconds", "positive"),
        ("at_s = 5.0\ncommand = \"partition\"\nseconds = 2.0\ngroups = [[\"b0\"]]", "operator.1.groups", "two groups"),
        ("at_s = 5.0\ncommand = \"explode\"", "operator.1.command", "unknown variant"),
    ];
    for (body, field, words) in cases {
        let e = err(&entry(body));
        assert_eq!(e.field, field, "{e}");
        assert!(e.message.contains(words), "{e}");
        assert!(e.line.is_some(), "located: {e}");
    }
    // A replayed file's entries are checked the same way, and an error names that file.
    let mut loaded = parse(Path::new("s.toml"), run_scenario("")).unwrap();
    let bad = operator::OperatorEntry { at_s: 2.0, buoy: Some("b7".into()), ..operator::OperatorEntry::new(operator::CommandKind::Kill) };
    let e = loaded.add_operator(vec![operator::OperatorEntry::new(operator::CommandKind::Hold), bad], Path::new("operator.toml")).unwrap_err();
    assert_eq!((e.file.as_path(), e.field.as_str()), (Path::new("operator.toml"), "operator.1.buoy"), "{e}");
}

#[test]
fn an_operator_file_round_trips_and_garbage_is_an_error() {
    let dir = std::env::temp_dir().join(format!("bst-scenario-operator-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("operator.toml");
    let entries = vec![
        operator::OperatorEntry { at_s: 0.1 * 123.0, ..operator::OperatorEntry::new(operator::CommandKind::Recall) },
        operator::OperatorEntry { at_s: 20.0, groups: Some(vec![vec!["b0".into()], vec!["gs".into()]]), seconds: Some(4.0), ..operator::OperatorEntry::new(operator::CommandKind::Partition) },
    ];
    let text = entries.iter().map(operator::to_toml).collect::<Vec<_>>().join("\n");
    std::fs::write(&path, format!("{}{text}", operator::file_header(Path::new("s.toml")))).unwrap();
    assert_eq!(operator::load_file(&path).unwrap(), entries, "at_s survives to the last bit");
    use proptest::prelude::*;
    proptest!(ProptestConfig::with_cases(200), |(bytes in proptest::collection::vec(any::<u8>(), 0..300))| {
        std::fs::write(&path, &bytes).unwrap();
        let _ = operator::load_file(&path);
    });
    std::fs::write(&path, "[[operator]]\nat_s = 1.0\ncommand = \"hold\"\nwhen = 3\n").unwrap();
    let e = operator::load_file(&path).unwrap_err();
    assert_eq!((e.line, e.field.as_str()), (Some(4), "operator.0.when"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_sea_is_set_by_its_height_and_period_or_by_the_wind_and_its_fetch() {
    let calm = parse(Path::new("s.toml"), run_scenario("")).unwrap();
    assert_eq!(calm.scenario.world.waves.config(&calm.scenario.world.wind).hs_m, 0.0, "no [world.waves]: a flat sea");
    let grown = parse(Path::new("s.toml"), run_scenario("[world.wind]\nspeed_mps = 8.0\ntowards_deg = 200.0\n\n[world.waves]\nfetch_m = 1000.0\n")).unwrap();
    let w = &grown.scenario.world;
    assert_eq!(w.waves.config(&w.wind), world_model::waves::WaveConfig::from_wind(8.0, 1000.0, 200.0));
    for (waves, field, says) in [
        ("fetch_m = 1000.0\nhs_m = 0.3", "world.waves.hs_m", "not both"),
        ("fetch_m = 1000.0\ntp_s = 2.0", "world.waves.tp_s", "not both"),
        ("hs_m = 0.3", "world.waves.tp_s", "needs both"),
        ("tp_s = 2.0", "world.waves.hs_m", "needs both"),
        ("hs_m = 0.3\ntp_s = 2.0\ngamma = 0.5", "world.waves.gamma", "[1, 10]"),
        ("hs_m = 0.3\ntp_s = 2.0\ncomponents = 0", "world.waves.components", "1 to 4096"),
        // Accepted once, then NaN from the first tick: steeper than breaking, or outside the
        // model's periods.
        ("hs_m = 1.0\ntp_s = 2.0", "world.waves.hs_m", "steeper than waves stand"),
        ("hs_m = 1e308\ntp_s = 2.0", "world.waves.hs_m", "steeper than waves stand"),
        ("hs_m = 5.0\ntp_s = 1.0", "world.waves.hs_m", "steeper than waves stand"),
        ("hs_m = 0.3\ntp_s = 0.001", "world.waves.tp_s", "0.8 to 25 s"),
        ("hs_m = 0.3\ntp_s = 1e308", "world.waves.tp_s", "0.8 to 25 s"),
        // A fetch with no wind was a silent flat sea.
        ("fetch_m = 1000.0", "world.waves.fetch_m", "needs a wind"),
    ] {
        let e = err(&run_scenario(&format!("[world.waves]\n{waves}\n")));
        assert_eq!(e.field, field, "{waves}: {e}");
        assert!(e.line.is_some() && e.message.contains(says), "{waves}: {e}");
    }
    // A grown sea outside the model is the fetch's fault, or the wind's, never a tp_s the file
    // does not set: 40 m/s over 5,000 km grows a fully developed 31 s sea; 20 m/s over 815 m a
    // 0.29 m, 1.6 s one, steeper than stands.
    for (wind, fetch, says) in [("40.0", "5000000.0", "tp_s must be a peak period"), ("20.0", "815.0", "hs_m a sea of")] {
        let e = err(&run_scenario(&format!("[world.wind]\nspeed_mps = {wind}\n\n[world.waves]\nfetch_m = {fetch}\n")));
        assert_eq!(e.field, "world.waves.fetch_m", "{e}");
        assert!(e.message.contains(says) && e.message.contains(&format!("{} m/s wind", wind.trim_end_matches(".0"))), "{e}");
    }
    let e = err(&run_scenario("[world.wind]\nspeed_mps = 1e300\n"));
    assert_eq!(e.field, "world.wind.speed_mps", "{e}");
    let e = err(&run_scenario("[world.gps]\nnoise_m = 1e300\n"));
    assert_eq!(e.field, "world.gps.noise_m", "{e}");
}

#[test]
fn radio_events_are_checked() {
    let bad_name = run_scenario("[[radio.events]]\nkind = \"partition\"\nfrom_s = 1.0\nuntil_s = 2.0\ngroups = [[\"b0\"], [\"b7\"]]\n");
    let e = err(&bad_name);
    assert_eq!(e.field, "radio.events.0.groups", "{e}");
    assert!(e.message.contains("\"b7\"") && e.message.contains("b0 to b2"), "{e}");
    let backwards = run_scenario("[[radio.events]]\nkind = \"loss\"\nfrom_s = 5.0\nuntil_s = 2.0\nvalue = 0.1\n");
    assert_eq!(err(&backwards).field, "radio.events.0.until_s");
    let unknown_kind = run_scenario("[[radio.events]]\nkind = \"storm\"\nfrom_s = 1.0\nuntil_s = 2.0\n");
    assert!(err(&unknown_kind).message.contains("storm"));
    let too_lossy = run_scenario("[[radio.events]]\nkind = \"loss\"\nfrom_s = 1.0\nuntil_s = 2.0\nvalue = 0.0\nto = 1.5\n");
    assert!(err(&too_lossy).message.contains("[0, 1]"));
}

#[test]
fn expectations_are_checked() {
    let no_partition = run_scenario("[[expect]]\nmetric = \"reconnect_s\"\nop = \"<=\"\nvalue = 5.0\n");
    let e = err(&no_partition);
    assert_eq!((e.field.as_str(), e.line), ("expect.0.metric", Some(14)), "{e}");
    let bad_op = run_scenario("[[expect]]\nmetric = \"p_c_mean\"\nop = \"about\"\nvalue = 5.0\n");
    assert!(err(&bad_op).message.contains("about"));
    let ok = run_scenario("[[expect]]\nmetric = \"p_c_mean\"\nop = \">=\"\nvalue = 0.5\nfrom_s = 2.0\n");
    parse(Path::new("s.toml"), ok).unwrap();
}

#[test]
fn every_scenario_file_parses_and_validates() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
    let mut count = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            load(&path).unwrap_or_else(|e| panic!("{e}"));
            count += 1;
        }
    }
    assert!(count >= 1, "no scenario files in {}", dir.display());
}

#[test]
fn a_non_finite_number_anywhere_is_a_located_error() {
    let polygon = "[area]\nshape = \"polygon\"\nvertices_m = [[0.0, 0.0], [10.0, 0.0],\n  [nan, 8.0]]\n\n[run]\nduration_s = 10.0\n\n\
                   [[fleet]]\nclass = \"v1\"\ncount = 3\nlaunch_m = [0.0, 0.0]\n";
    let e = err(polygon);
    assert_eq!(e.field, "area.vertices_m.2.0", "{e}");
    assert_eq!(e.line, Some(4), "{e}");
    assert!(e.message.contains("finite") && e.message.contains("NaN"), "{e}");
    for (extra, field) in [
        ("[radio]\nground_station_m = [inf, 0.0]\n", "radio.ground_station_m.0"),
        ("[[radio.events]]\nkind = \"attenuation\"\nfrom_s = 1.0\nuntil_s = 2.0\nvalue = nan\n", "radio.events.0.value"),
        ("[world.current]\ndrift_mps = [-inf, 0.0]\n", "world.current.drift_mps.0"),
    ] {
        let e = err(&run_scenario(extra));
        assert_eq!(e.field, field, "{e}");
        assert!(e.line.is_some(), "{e}");
    }
}

#[test]
fn control_faster_than_the_tick_is_refused_and_a_sub_tick_latency_explained() {
    let huge = run_scenario("").replace("count = 3", "count = 9223372036854775807");
    assert_eq!(err(&huge).field, "fleet.0.count");
    let e = err(&run_scenario("[agent]\ncontrol_hz = 20.0\n"));
    assert_eq!(e.field, "agent.control_hz", "{e}");
    assert!(e.message.contains("must not exceed run.tick_hz (10 Hz)"), "{e}");
    let l = parse(Path::new("s.toml"), run_scenario("[radio]\nlatency_s = 0.02\n")).unwrap();
    assert_eq!(l.warnings.len(), 1, "{:?}", l.warnings);
    assert!(l.warnings[0].contains("radio.latency_s") && l.warnings[0].contains("every message will take 0.1 s"), "{:?}", l.warnings);
    let l = parse(Path::new("s.toml"), run_scenario("[radio]\nlatency_s = 0.3\n")).unwrap();
    assert!(l.warnings.is_empty(), "{:?}", l.warnings);
}

/// A scenario that sets every numeric field there is (with the physical radio; the simple
/// radio's fields are in [`EVERY_FIELD_SIMPLE`]).
const EVERY_FIELD: &str = r#"
[site]
origin_lat_deg = 1.34
origin_lon_deg = 103.93

[area]
shape = "peanut"
r0_m = 20.0
axis_deg = 30.0
center_m = [1.0, 2.0]
omega_rad_per_s = 0.02

[metrics]
sensing_radius_m = 5.0

[run]
duration_s = 100.0
tick_hz = 10.0
seed = 3
grace_s = 5.0
metrics_hz = 1.0
metrics_from_s = 10.0
startup_s = 30.0

[mission]
start_s = 1.0
rebroadcast_s = 10.0

[[mission.plan]]
at_s = 50.0
[mission.plan.area]
shape = "disk"
radius_m = 15.0
center_m = [3.0, 4.0]

[[mission.plan]]
at_s = 60.0
[mission.plan.area]
shape = "polygon"
vertices_m = [[0.0, 0.0], [10.0, 0.0], [5.0, 8.0]]

[agent]
control_hz = 10.0
beacon_hz = 1.0
neighbour_expiry_s = 5.0

[[fleet]]
class = "v1"
count = 2
launch_m = [-20.0, 0.0]
spacing_m = 2.0
heading_deg = 90.0
max_speed_mps = 0.5
battery_wh = 50.0

[[fleet]]
class = "v2"
count = 2
positions_m = [[1.0, 1.0], [2.0, 2.0]]

[world.gps]
rate_hz = 5.0
noise_m = 0.5
bias_m = 1.0
bias_time_s = 60.0
latency_s = 0.1
velocity_noise_mps = 0.05
outages_s = [[10.0, 20.0]]
dropouts_per_hour = 0.5
dropout_mean_s = 10.0
antenna_height_m = 0.3

[world.waves]
hs_m = 0.2
tp_s = 2.0
gamma = 3.3
towards_deg = 225.0
components = 64

[world.compass]
bias_deg = 2.0
noise_deg = 1.0

[world.wind]
speed_mps = 3.0
towards_deg = 45.0
gust_mps = 1.0
gust_time_s = 10.0
surface_drift = 0.02

[world.current]
drift_mps = [0.05, 0.0]
gyre_center_m = [10.0, 10.0]
gyre_radius_m = 30.0
gyre_speed_mps = 0.1

[radio]
model = "physical"
latency_s = 0.1
loss = 0.01
ground_station_m = [-30.0, 0.0]
relay_hops = 2

[radio.physical]
frequency_hz = 2.44e9
tx_power_dbm = 8.0
antenna_gain_dbi = 2.1
sensitivity_dbm = -103.0
buoy_antenna_m = 0.3
station_antenna_m = 2.0
far_exponent = 4.0
shadowing_db = 4.0
shadowing_time_s = 10.0
burst_enter = 0.01
burst_exit = 0.25
data_rate_bps = 250000.0
overhead_bytes = 30.0
processing_s = 0.005
jitter_s = 0.002
cca_threshold_dbm = -85.0
backoff_unit_s = 0.00032
min_backoff_exponent = 3
max_backoff_exponent = 5
max_backoffs = 4
turnaround_s = 0.000192

[[radio.events]]
kind = "loss"
from_s = 10.0
until_s = 20.0
value = 0.1
to = 0.2

[[radio.events]]
kind = "latency"
from_s = 10.0
until_s = 20.0
value = 0.1
to = 0.2

[[radio.events]]
kind = "attenuation"
from_s = 10.0
until_s = 20.0
value = 3.0
to = 6.0

[[radio.events]]
kind = "jam"
from_s = 10.0
until_s = 20.0
center_m = [0.0, 0.0]
radius_m = 5.0

[[radio.events]]
kind = "partition"
from_s = 30.0
until_s = 40.0
groups = [["b0", "b1"], ["b2", "b3"]]

[trial]
course_m = 100.0

[[expect]]
metric = "p_c_mean"
op = ">="
value = 0.5
from_s = 20.0
until_s = 90.0

[[expect]]
metric = "reconnect_s"
op = "<="
value = 10.0

[serial]
nmea_baud = 38400
motor_baud = 115200
garbled = 0.05
dropped = 0.05
watchdog_s = 0.5
status_hz = 1.0

[hosts]
remote = ["b"]
listen = "tcp/127.0.0.1:7447"
join_timeout_s = 30.0
"#;

const EVERY_FIELD_SIMPLE: &str = "[area]\nshape = \"disk\"\nradius_m = 10.0\n\n[run]\nduration_s = 10.0\n\n\
    [[fleet]]\nclass = \"v1\"\ncount = 3\nlaunch_m = [0.0, 0.0]\n\n[radio]\nrange_m = 50.0\nlatency_s = 0.2\nloss = 0.1\n\n\
    [world.wind]\nspeed_mps = 5.0\n\n[world.waves]\nfetch_m = 1000.0\n";

/// Fields where -1 is a legal value: coordinates, angles and powers in dB.
fn signed(path: &str) -> bool {
    let parts: Vec<&str> = path.split('.').collect();
    let named = |name: &str| parts.contains(&name);
    ["center_m", "vertices_m", "positions_m", "launch_m", "ground_station_m", "drift_mps", "gyre_center_m"].iter().any(|n| named(n))
        || ["origin_lat_deg", "origin_lon_deg", "axis_deg", "heading_deg", "towards_deg", "gyre_speed_mps"].iter().any(|n| path.ends_with(n))
        || ["tx_power_dbm", "antenna_gain_dbi", "sensitivity_dbm", "cca_threshold_dbm"].iter().any(|n| path.ends_with(n))
}

/// Every numeric field of a scenario set to `nan`, `inf` and `-1` in turn: each gives an error
/// located at that field (file, line and dotted path), except -1 where it is legal.
#[test]
fn every_numeric_field_set_to_nan_inf_or_minus_one_is_a_located_error() {
    let (mut tried, mut wrong) = (0, Vec::new());
    for base in [EVERY_FIELD, EVERY_FIELD_SIMPLE] {
        parse(Path::new("s.toml"), base.to_owned()).unwrap_or_else(|e| panic!("the base scenario must be valid: {e}"));
        let doc: toml::Value = toml::from_str(base).unwrap();
        let mut paths = Vec::new();
        paths::leaves(&doc, String::new(), &mut paths);
        for path in paths {
            let keys: Vec<&str> = path.split('.').collect();
            let leaf = keys.iter().try_fold(&doc, |v, k| match v {
                toml::Value::Table(t) => t.get(*k),
                toml::Value::Array(a) => k.parse::<usize>().ok().and_then(|i| a.get(i)),
                _ => None,
            });
            let replacements: Vec<toml::Value> = match leaf {
                Some(toml::Value::Float(_)) => vec![toml::Value::Float(f64::NAN), toml::Value::Float(f64::INFINITY), toml::Value::Float(-1.0)],
                Some(toml::Value::Integer(_)) => vec![toml::Value::Integer(-1)],
                _ => continue,
            };
            for new in replacements {
                let minus_one = matches!(new, toml::Value::Float(v) if v == -1.0) || matches!(new, toml::Value::Integer(-1));
                let shown = new.to_string();
                let mut edited = doc.clone();
                paths::set(&mut edited, &keys, new).unwrap();
                let text = toml::to_string(&edited).unwrap();
                tried += 1;
                match parse(Path::new("s.toml"), text) {
                    Ok(_) if minus_one && signed(&path) => {}
                    Ok(_) => wrong.push(format!("{path} = {shown} was accepted")),
                    Err(e) if minus_one && signed(&path) => wrong.push(format!("{path} = -1 is legal, but: {e}")),
                    Err(e) if !path.starts_with(&e.field) => wrong.push(format!("{path} = {shown}: the error names {}: {e}", e.field)),
                    Err(e) if e.line.is_none() => wrong.push(format!("{path} = {shown}: no line in {e}")),
                    Err(_) => {}
                }
            }
        }
    }
    assert!(wrong.is_empty(), "{} of {tried} cases wrong:\n{}", wrong.len(), wrong.join("\n"));
    assert!(tried > 200, "only {tried} cases");
    // Finite but absurd: a buoy 1,000 km away, a current faster than any boat.
    let far = parse(Path::new("s.toml"), EVERY_FIELD_SIMPLE.replace("launch_m = [0.0, 0.0]", "launch_m = [1e6, 0.0]")).unwrap_err();
    assert_eq!((far.field.as_str(), far.line), ("fleet.0.launch_m", Some(11)), "{far}");
    let fast = parse(Path::new("s.toml"), format!("{EVERY_FIELD_SIMPLE}\n[world.current]\ndrift_mps = [30.0, 0.0]\n")).unwrap_err();
    assert_eq!(fast.field, "world.current.drift_mps", "{fast}");
    // An area larger than the local frame (a P_C of NaN), or a sensing disk.
    for (from, to, field) in [("radius_m = 10.0", "radius_m = 1e308", "area.radius_m"), ("radius_m = 10.0", "radius_m = 100001.0", "area.radius_m")] {
        let e = parse(Path::new("s.toml"), EVERY_FIELD_SIMPLE.replace(from, to)).unwrap_err();
        assert_eq!(e.field, field, "{e}");
        assert!(e.message.contains("at most 100 km"), "{e}");
    }
    let peanut = EVERY_FIELD_SIMPLE.replace("shape = \"disk\"\nradius_m = 10.0", "shape = \"peanut\"\nr0_m = 1e308");
    assert_eq!(parse(Path::new("s.toml"), peanut).unwrap_err().field, "area.r0_m");
    let sensing = format!("{EVERY_FIELD_SIMPLE}\n[metrics]\nsensing_radius_m = 1e308\n");
    assert_eq!(parse(Path::new("s.toml"), sensing).unwrap_err().field, "metrics.sensing_radius_m");
}
