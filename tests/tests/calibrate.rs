//! `orchestrator calibrate` against known truth: a run of the testbed's own with a world the fit
//! is not told (`scenarios/calibration-known.toml`), each fitted value's interval holding the
//! value the world was given; and the bad logs a field crew brings back (cut, garbled, fix-less,
//! clock-jumping), each refused or read with a located error, never a panic.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use tests::*;

fn calibrate(logs: &[PathBuf], scenario: Option<&Path>, out: &Path) -> Output {
    let mut c = Command::new(binary("orchestrator"));
    c.arg("calibrate").args(logs).arg("--out").arg(out);
    if let Some(s) = scenario {
        c.arg("--scenario").arg(s);
    }
    c.output_noted().unwrap()
}

#[test]
fn calibrate_recovers_a_known_world_inside_its_intervals_and_names_what_it_cannot_tell() {
    let dir = TestDir::new("calibrate-known");
    let file = scenario("calibration-known.toml");
    let s = run(&file, &dir.path.join("run"), &[]).unwrap();
    assert_eq!(s["outcome"], "completed", "{s}");
    let out = dir.path.join("cal");
    let done = calibrate(&[dir.path.join("run/run.mcap")], Some(&file), &out);
    assert!(done.status.success(), "{}", String::from_utf8_lossy(&done.stderr));
    let c: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("calibration.json")).unwrap()).unwrap();
    let field = |name: &str| c["fitted"].as_array().unwrap().iter().find(|f| f["field"] == name).unwrap_or_else(|| panic!("no {name} in {c}")).clone();
    // What the scenario gave the world, and the fit was not told.
    let truth = [
        ("world.gps.noise_m", 1.2),
        ("world.gps.bias_m", 0.8),
        ("world.gps.bias_time_s", 20.0),
        ("world.current.drift_mps.0", 0.03),
        ("world.current.drift_mps.1", -0.02),
        ("world.compass.noise_deg", 3.0),
        ("fleet.0.battery_wh", 60.0),
        ("fleet.1.battery_wh", 90.0),
        ("fleet.0.drag_quadratic_n_s2_per_m2", 20.0),
        ("fleet.1.drag_quadratic_n_s2_per_m2", 8.0),
        ("radio.physical.far_exponent", 3.3),
        ("radio.physical.shadowing_db", 5.0),
    ];
    let given: toml::Value = toml::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
    assert_eq!(truth.map(|(name, _)| (name, dotted(&given, name))), truth.map(|(name, v)| (name, Some(v))), "the scenario gives the world other values than the test checks");
    for (name, value) in truth {
        let f = field(name);
        let i = &f["interval"];
        assert!(!i.is_null(), "{name} undetermined: {f}");
        let (lo, hi) = (i["lo"].as_f64().unwrap(), i["hi"].as_f64().unwrap());
        assert!(lo <= value && value <= hi, "{name}: the world's {value} is outside the fit's 95% interval {lo} to {hi}");
        // An interval that says something: narrower than the value itself.
        assert!(hi - lo < value.abs(), "{name}: {lo} to {hi} says little of {value}");
    }
    // What no log of a round buoy can tell is said to be undetermined, not guessed.
    for name in ["world.compass.bias_deg", "world.wind.surface_drift"] {
        assert!(field(name)["interval"].is_null(), "{}", field(name));
    }
    // The calibrated scenario loads and carries the fitted values.
    let check = Command::new(binary("orchestrator")).arg("check").arg(out.join("scenario.toml")).output_noted().unwrap();
    assert!(check.status.success(), "{}", String::from_utf8_lossy(&check.stderr));
    let calibrated: toml::Value = toml::from_str(&std::fs::read_to_string(out.join("scenario.toml")).unwrap()).unwrap();
    let noise = calibrated["world"]["gps"]["noise_m"].as_float().unwrap();
    assert_eq!(noise, field("world.gps.noise_m")["interval"]["value"].as_f64().unwrap());
    assert!(std::fs::read_to_string(out.join("report.svg")).unwrap().starts_with("<svg"));
}

/// The number at a dotted path of a TOML document (`world.current.drift_mps.0`, `fleet.1.battery_wh`).
fn dotted(v: &toml::Value, path: &str) -> Option<f64> {
    let mut at = v;
    for part in path.split('.') {
        at = match part.parse::<usize>() {
            Ok(i) => at.get(i)?,
            Err(_) => at.get(part)?,
        };
    }
    at.as_float().or_else(|| at.as_integer().map(|i| i as f64))
}

/// The most misses of the truth that a 95% interval makes in 99% of sets of `n` tries: beyond
/// it, the interval is narrower than it says (binomial, worked term by term).
fn misses_allowed(n: u64) -> u64 {
    let (p, mut term, mut sum) = (0.05f64, 0.95f64.powi(n as i32), 0.0);
    for m in 0..=n {
        sum += term;
        if sum >= 0.99 {
            return m;
        }
        term *= (n - m) as f64 / (m + 1) as f64 * p / (1.0 - p);
    }
    n
}

#[test]
fn the_misses_allowed_are_the_binomial_s() {
    // Worked by hand: P(X <= 2) for n = 20, p = 0.05 is 0.9245, P(X <= 3) is 0.9841, P(X <= 4)
    // is 0.9974; for n = 5, P(X = 0) = 0.7738, P(X <= 1) = 0.9774, P(X <= 2) = 0.9988.
    assert_eq!((misses_allowed(20), misses_allowed(5), misses_allowed(1)), (4, 2, 1));
}

/// How often calibrate's 95% intervals hold the truth: `scenarios/calibration-known.toml` run
/// under `BST_SEEDS` seeds (default 20: the world's draws change, its parameters do not), each
/// recording calibrated, and per fitted field the share of intervals that hold the value the
/// world was given. With `BST_SHORT=1`, a trial's short still stretch instead: the nine buoys
/// still for 300 s (their mission after the run), fixes at 2 Hz, a bias of 1.3 m and 40 s over
/// 0.5 m of noise. Fails where a field misses more often than a 95% interval would in 99% of
/// such sets of seeds. On demand (twenty seeds: about four minutes):
///
/// `BST_SEEDS=20 cargo nextest run --release -p tests --test calibrate --run-ignored only --no-capture`
#[test]
#[ignore = "on demand: calibrates twenty runs, about four minutes"]
fn calibrate_s_intervals_hold_the_truth_as_often_as_they_say() {
    let seeds: u64 = std::env::var("BST_SEEDS").map_or(20, |s| s.parse().expect("BST_SEEDS is a number"));
    let short = std::env::var_os("BST_SHORT").is_some();
    let dir = TestDir::new("calibration-coverage");
    let mut edits = vec![];
    if short {
        edits = vec![
            ("duration_s = 460.0", "duration_s = 300.0"),
            ("start_s = 400.0", "start_s = 1000.0"),
            ("rate_hz = 1.0", "rate_hz = 2.0"),
            ("noise_m = 1.2", "noise_m = 0.5"),
            ("bias_m = 0.8", "bias_m = 1.3"),
            ("bias_time_s = 20.0", "bias_time_s = 40.0"),
        ];
    }
    let base = dir.scenario_from("calibration-known.toml", &edits);
    let text = std::fs::read_to_string(&base).unwrap();
    let given: toml::Value = toml::from_str(&text).unwrap();
    let mut fields: Vec<String> = [
        "world.gps.noise_m",
        "world.gps.bias_m",
        "world.gps.bias_time_s",
        "world.current.drift_mps.0",
        "world.current.drift_mps.1",
        "world.compass.noise_deg",
        "radio.physical.far_exponent",
        "radio.physical.shadowing_db",
    ]
    .map(str::to_owned)
    .into();
    for i in 0..given["fleet"].as_array().map_or(0, Vec::len) {
        fields.extend(["battery_wh", "drag_quadratic_n_s2_per_m2", "added_mass_kg"].map(|k| format!("fleet.{i}.{k}")));
    }
    let truth: Vec<(String, f64)> = fields.into_iter().filter_map(|f| dotted(&given, &f).map(|v| (f, v))).collect();
    // Per field: determined, held, the fitted values.
    let mut counts: Vec<(u64, u64, Vec<f64>)> = vec![(0, 0, Vec::new()); truth.len()];
    let seed_line = seed_line(&text);
    for seed in 1..=seeds {
        let file = dir.path.join(format!("seed-{seed}.toml"));
        std::fs::write(&file, text.replacen(&seed_line, &format!("seed = {seed}"), 1)).unwrap();
        let s = run(&file, &dir.path.join(format!("run-{seed}")), &[]).unwrap();
        assert_eq!(s["outcome"], "completed", "seed {seed}: {s}");
        let out = dir.path.join(format!("cal-{seed}"));
        let done = calibrate(&[dir.path.join(format!("run-{seed}/run.mcap"))], Some(&file), &out);
        assert!(done.status.success(), "seed {seed}: {}", String::from_utf8_lossy(&done.stderr));
        let c: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("calibration.json")).unwrap()).unwrap();
        for ((name, value), (determined, held, values)) in truth.iter().zip(counts.iter_mut()) {
            let Some(f) = c["fitted"].as_array().unwrap().iter().find(|f| f["field"] == name.as_str()) else { continue };
            let i = &f["interval"];
            let (Some(lo), Some(hi)) = (i["lo"].as_f64(), i["hi"].as_f64()) else { continue };
            *determined += 1;
            *held += u64::from(lo <= *value && *value <= hi);
            values.extend(i["value"].as_f64());
        }
        eprintln!("seed {seed} done");
    }
    eprintln!("{:<36} {:>8} {:>9} {:>11} {:>6}", "field", "truth", "mean fit", "determined", "held");
    let mut narrow = Vec::new();
    for ((name, value), (determined, held, values)) in truth.iter().zip(&counts) {
        let mean = if values.is_empty() { "-".to_owned() } else { format!("{:.3}", values.iter().sum::<f64>() / values.len() as f64) };
        eprintln!("{name:<36} {value:>8.3} {mean:>9} {:>11} {:>6}", format!("{determined}/{seeds}"), format!("{held}/{determined}"));
        if determined - held > misses_allowed(*determined) {
            narrow.push(format!("{name}: held {held} of {determined}"));
        }
    }
    assert!(narrow.is_empty(), "intervals narrower than they say: {narrow:?}");
}

/// The scenario's `seed = N` line under `[run]`.
fn seed_line(text: &str) -> String {
    text.lines().find(|l| l.starts_with("seed = ")).expect("a seed line").to_owned()
}

/// Still buoys in a sea under a precise receiver (`scenarios/waves-still.toml`): the waves'
/// swing of the fixes and their slow drift are taken out, not fitted as the GPS's bias or the
/// current (they once came out as a 0.32 m bias of 11 s and a 0.084 m/s current), and the
/// calibrated scenario keeps the sea with the current alone, counting nothing twice.
#[test]
fn calibrate_takes_the_sea_into_account_and_counts_nothing_twice() {
    let dir = TestDir::new("calibrate-waves");
    let file = scenario("waves-still.toml");
    let s = run(&file, &dir.path.join("run"), &[]).unwrap();
    assert_eq!(s["outcome"], "completed", "{s}");
    let out = dir.path.join("cal");
    let done = calibrate(&[dir.path.join("run/run.mcap")], Some(&file), &out);
    assert!(done.status.success(), "{}", String::from_utf8_lossy(&done.stderr));
    let c: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("calibration.json")).unwrap()).unwrap();
    let field = |name: &str| c["fitted"].as_array().unwrap().iter().find(|f| f["field"] == name).unwrap_or_else(|| panic!("no {name} in {c}")).clone();
    for (name, value) in [("world.gps.noise_m", 0.05), ("world.gps.bias_m", 0.15), ("world.gps.bias_time_s", 20.0), ("world.current.drift_mps.0", 0.03), ("world.current.drift_mps.1", -0.02)] {
        let i = field(name)["interval"].clone();
        assert!(!i.is_null(), "{name} undetermined: {}", field(name));
        let (lo, hi) = (i["lo"].as_f64().unwrap(), i["hi"].as_f64().unwrap());
        assert!(lo <= value && value <= hi, "{name}: the world's {value} is outside the fit's 95% interval {lo} to {hi}");
    }
    assert!(c["notes"].as_array().unwrap().iter().any(|n| n.as_str().unwrap().contains("the scenario's sea (Hs 0.30 m, Tp 2.00 s")), "{}", c["notes"]);
    let calibrated: toml::Value = toml::from_str(&std::fs::read_to_string(out.join("scenario.toml")).unwrap()).unwrap();
    assert_eq!(calibrated["world"]["waves"]["hs_m"].as_float(), Some(0.3), "the sea is kept");
    let current = calibrated["world"]["current"]["drift_mps"].as_array().unwrap();
    assert!((current[0].as_float().unwrap() - 0.03).abs() < 0.005 && (current[1].as_float().unwrap() + 0.02).abs() < 0.005, "the current alone, not the sea's drift again: {current:?}");
}

/// The field crew's bad logs. Each gets an error that names the file and where in it, or (a cut
/// file) is read up to the cut and says so; none makes the command panic.
#[test]
fn bad_logs_get_located_errors_never_a_panic() {
    let dir = TestDir::new("calibrate-bad");
    let file = scenario("calibration-known.toml");
    let s = run(&file, &dir.path.join("run"), &[]).unwrap();
    assert_eq!(s["outcome"], "completed", "{s}");
    let whole = std::fs::read(dir.path.join("run/run.mcap")).unwrap();
    let write = |name: &str, bytes: &[u8]| {
        let p = dir.path.join(name);
        std::fs::write(&p, bytes).unwrap();
        p
    };
    let failed = |p: &Path| {
        let done = calibrate(&[p.to_path_buf()], None, &dir.path.join("out"));
        let stderr = String::from_utf8_lossy(&done.stderr).into_owned();
        assert!(!stderr.contains("panicked"), "{}: {stderr}", p.display());
        assert!(!done.status.success(), "{} was taken: {}", p.display(), String::from_utf8_lossy(&done.stdout));
        assert!(stderr.contains(&p.display().to_string()), "the error names the file: {stderr}");
        stderr
    };

    // Cut short (the power went): read up to the cut, and said.
    let cut = write("cut.mcap", &whole[..whole.len() / 2]);
    let done = calibrate(std::slice::from_ref(&cut), None, &dir.path.join("out-cut"));
    assert!(done.status.success(), "{}", String::from_utf8_lossy(&done.stderr));
    assert!(String::from_utf8_lossy(&done.stdout).contains("not closed (cut short)"), "{}", String::from_utf8_lossy(&done.stdout));

    // Garbled in four places (messages are most of the file: some chunk is hit): its checksum
    // or its records fail, named.
    let mut garbled = whole.clone();
    for k in 1..5 {
        let at = garbled.len() * k / 5;
        for b in &mut garbled[at..at + 512] {
            *b ^= 0x5a;
        }
    }
    let e = failed(&write("garbled.mcap", &garbled));
    assert!(e.contains("garbled.mcap") && e.contains("garbled at byte "), "{e}");
    // What was once called a fix-less log or a cut record, named for what it is and where: cut
    // after 3,000 bytes (before any fix), the magic followed by random bytes, 20 KB garbled in
    // the middle.
    let e = failed(&write("short.mcap", &whole[..3000]));
    assert!(e.contains("not closed (cut short): it ends at byte 3000, inside the record that starts at byte ") && e.contains("no GPS fix before that"), "{e}");
    let mut random = mcap::MAGIC.to_vec();
    random.extend((0..20_000u32).map(|i| (i.wrapping_mul(2_654_435_761) >> 11) as u8));
    let e = failed(&write("random.mcap", &random));
    assert!(e.contains("garbled at byte 8:"), "{e}");
    let mut middle = whole.clone();
    let from = whole.len() / 2;
    for b in &mut middle[from..from + 20_000] {
        *b = b.wrapping_mul(31).wrapping_add(7);
    }
    let e = failed(&write("middle.mcap", &middle));
    let at: u64 = e.split("garbled at byte ").nth(1).and_then(|r| r.split(':').next()).and_then(|n| n.parse().ok()).unwrap_or_else(|| panic!("{e}"));
    assert!(at <= from as u64 + 20_000 && at + (4 << 20) >= from as u64, "garbled at byte {at}, the damage at {from}: {e}");

    // Not a log at all.
    let e = failed(&write("noise.log", &(0..20_000u32).map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8).collect::<Vec<u8>>()));
    assert!(e.contains("neither an MCAP file nor an NMEA log"), "{e}");

    // NMEA captures: fix-less (a receiver that never got a fix), and a clock that jumped back.
    let line = |t: &str, status: &str| swarm_core::serial::frame(&format!("GPRMC,{t},{status},5050.4122,N,00420.8266,E,0.1,0.0,120319,,,A"));
    let fixless: String = (0..100).map(|k| line(&format!("10{:02}{:02}.00", 51 + k / 60, k % 60), "V")).collect();
    let e = failed(&write("fixless.nmea", fixless.as_bytes()));
    assert!(e.contains("no fix in its 0 GGA and 100 RMC sentences"), "{e}");
    let mut jumping: String = (0..50).map(|k| line(&format!("1051{:02}.00", k), "A")).collect();
    jumping += &line("105030.00", "A");
    let e = failed(&write("jumping.nmea", jumping.as_bytes()));
    assert!(e.contains("line 51") && e.contains("goes back 79.0 s"), "{e}");

    // A recording whose GPS never gave a fix.
    let fixless_run = dir.scenario_from("calibration-known.toml", &[("[world.gps]\n", "[world.gps]\noutages_s = [[0.0, 1000.0]]\n")]);
    let s = run(&fixless_run, &dir.path.join("run-fixless"), &[]).unwrap();
    assert_eq!(s["outcome"], "completed", "{s}");
    let e = failed(&dir.path.join("run-fixless/run.mcap"));
    assert!(e.contains("a fix-less log"), "{e}");

    // One log given twice, or two recordings of one run: refused, not counted twice (it once
    // took the radio's loss from 0 to 0.14 and narrowed every interval).
    let copy = write("copy.mcap", &whole);
    let done = calibrate(&[dir.path.join("run/run.mcap"), copy.clone()], Some(&file), &dir.path.join("out-twice"));
    let e = String::from_utf8_lossy(&done.stderr);
    assert!(!done.status.success() && e.contains("b0 is in ") && e.contains("over the same time") && e.contains("copy.mcap"), "{e}");
    // Another run's scenario: refused, naming both fleets.
    let other = calibrate(&[dir.path.join("run/run.mcap")], Some(&scenario("paper-field-22.toml")), &dir.path.join("out-other"));
    let e = String::from_utf8_lossy(&other.stderr);
    assert!(!other.status.success() && e.contains("was made under another scenario than") && e.contains("6 v1 + 3 v2") && e.contains("18 v1 + 4 v2"), "{e}");
    let compared = Command::new(binary("orchestrator"))
        .arg("compare")
        .arg(dir.path.join("run/run.mcap"))
        .arg("--run")
        .arg(dir.path.join("run"))
        .arg("--scenario")
        .arg(scenario("paper-field-22.toml"))
        .arg("--out")
        .arg(dir.path.join("cmp"))
        .output_noted()
        .unwrap();
    let e = String::from_utf8_lossy(&compared.stderr);
    assert!(!compared.status.success() && e.contains("was made under another scenario than"), "{e}");
}
