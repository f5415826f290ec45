//! The orchestrator's command line: every subcommand that needs no testbed process (those that
//! do are in `tests/`), and bad input, whose errors name the file, the line and the field, and
//! start nothing.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn orchestrator() -> Command {
    Command::new(env!("CARGO_BIN_EXE_orchestrator"))
}

fn scenarios() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios")
}

/// A fresh directory for one test, removed when it ends.
struct Dir(PathBuf);

impl Dir {
    fn new(name: &str) -> Self {
        let path = std::env::temp_dir().join(format!("bst-orch-cli-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&path);
        std::fs::create_dir_all(&path).unwrap();
        Self(path)
    }

    /// Writes `base` from `scenarios/` with `edits` (text replacements) applied.
    fn scenario(&self, base: &str, edits: &[(&str, &str)]) -> PathBuf {
        let mut text = std::fs::read_to_string(scenarios().join(base)).unwrap();
        for (from, to) in edits {
            assert!(text.contains(from), "{base} has no {from:?}");
            text = text.replace(from, to);
        }
        let path = self.0.join(base);
        std::fs::write(&path, text).unwrap();
        path
    }
}

impl Drop for Dir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn stdout(out: &Output) -> String {
    String::from_utf8_lossy(&out.stdout).into_owned()
}

#[test]
fn bad_scenario_names_file_line_and_field() {
    let dir = Dir::new("bad");
    let path = dir.scenario("quickstart.toml", &[("count = 4", "count = 0")]);
    let out = orchestrator().arg("run").arg(&path).arg("--out").arg(dir.0.join("out")).output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = stderr(&out);
    assert!(err.contains("quickstart.toml:") && err.contains("fleet.0.count") && err.contains("at least 1"), "{err}");
    assert!(!dir.0.join("out").exists(), "a refused run must leave nothing behind");
}

#[test]
fn run_needs_a_run_section() {
    let out = orchestrator().args(["run", concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/paper-ideal-n20.toml")]).output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("needs a [run] section"));
}

#[test]
fn a_fleet_larger_than_the_host_is_refused_before_anything_starts() {
    let dir = Dir::new("huge");
    let path = dir.scenario("quickstart.toml", &[("count = 4", "count = 100000")]);
    let out = orchestrator().arg("run").arg(&path).arg("--out").arg(dir.0.join("out")).output().unwrap();
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("a fleet of 100002 buoys is more than this host can run"), "{err}");
    assert!(err.contains("memory allows") && err.contains("processes") && err.contains("file descriptors"), "{err}");
    assert!(!dir.0.join("out").exists(), "a refused run must leave nothing behind");
}

#[test]
fn bad_until_and_realtime_values_are_refused_before_anything_starts() {
    let dir = Dir::new("until");
    let quickstart = scenarios().join("quickstart.toml");
    for (flag, value) in [("--until", "nan"), ("--until", "inf"), ("--until", "-1"), ("--until", "0"), ("--realtime", "nan"), ("--realtime", "-2"), ("--realtime", "0")] {
        let out = orchestrator().arg("run").arg(&quickstart).arg("--out").arg(dir.0.join("out")).arg(format!("{flag}={value}")).output().unwrap();
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(1), "{flag} {value}: {err}");
        assert!(err.contains(flag) && err.contains("positive"), "{flag} {value}: {err}");
        assert!(!dir.0.join("out").exists(), "{flag} {value}: a refused run must leave nothing behind");
    }
}

#[test]
fn degrade_refuses_a_bad_value_before_the_first_run() {
    let dir = Dir::new("degrade");
    let quickstart = scenarios().join("quickstart.toml");
    let out_dir = dir.0.join("out");
    for (param, values, says) in [
        ("loss", "0.1,1.5", "--values 1.5"),
        ("latency", "0.2,nan", "--values NaN"),
        ("latency", "0.2,-1", "radio.latency_s"),
        ("range", "50,-3", "radio.range_m"),
        ("beacon-hz", "1,0", "must be positive"),
        ("beacon-hz", "20", "agent.beacon_hz"),
        ("tx-power", "0", "needs [radio] model = \"physical\""),
    ] {
        let out = orchestrator().arg("degrade").arg(&quickstart).args(["--param", param, &format!("--values={values}"), "--until", "5", "--out"]).arg(&out_dir).output().unwrap();
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(1), "{param} {values}: {err}");
        assert!(err.contains(says), "{param} {values}: {err}");
        assert!(!out_dir.join("runs").exists(), "{param} {values}: a run was started");
    }
    let out = orchestrator().arg("degrade").arg(&quickstart).args(["--param", "loss", "--values", "0.1", "--until=-5", "--out"]).arg(&out_dir).output().unwrap();
    assert!(stderr(&out).contains("--until"), "{}", stderr(&out));
    assert!(!out_dir.join("runs").exists());
}

#[test]
fn check_says_ok_per_file_and_names_the_bad_one() {
    let dir = Dir::new("check");
    let good: Vec<PathBuf> = std::fs::read_dir(scenarios()).unwrap().flatten().map(|e| e.path()).filter(|p| p.extension().is_some_and(|e| e == "toml")).collect();
    let out = orchestrator().arg("check").args(&good).output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(stdout(&out).lines().filter(|l| l.ends_with(": ok")).count(), good.len(), "{}", stdout(&out));
    let bad = dir.scenario("soak-partition.toml", &[("value = 10.0", "value = -10.0")]);
    let out = orchestrator().arg("check").arg(&good[0]).arg(&bad).output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert_eq!(stdout(&out).lines().count(), 1, "the good file first: {}", stdout(&out));
    let err = stderr(&out);
    assert!(err.contains("soak-partition.toml:") && err.contains("expect.") && err.contains("value"), "{err}");
    let out = orchestrator().arg("check").arg(dir.0.join("missing.toml")).output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(stderr(&out).contains("missing.toml"), "{}", stderr(&out));
}

/// A sweep small enough for a test: 6 agents, three frequencies, short windows.
fn tiny_sweep(dir: &Dir) -> PathBuf {
    dir.scenario(
        "paper-ideal-n20.toml",
        &[
            ("n = 20\n", "n = 6\n"),
            ("omega_bar = [0.0003, 0.001, 0.003, 0.01, 0.03, 0.1, 0.3, 1.0, 2.0, 4.0, 10.0, 30.0, 100.0, 1000.0]", "omega_bar = [0.1, 1.0, 10.0]"),
            ("rho_f = [0.0, 0.2]", "rho_f = [0.0, 0.5]"),
            ("seeds = [1, 2, 3, 4]", "seeds = [1]"),
            ("warmup = 500.0", "warmup = 20.0"),
            ("window = 50.0", "window = 10.0"),
            ("min_samples = 50", "min_samples = 10"),
            ("max_samples = 200", "max_samples = 20"),
        ],
    )
}

#[test]
fn sweep_writes_a_row_per_point_a_fit_and_a_plot() {
    let dir = Dir::new("sweep");
    let path = tiny_sweep(&dir);
    let out_dir = dir.0.join("out");
    let out = orchestrator().arg("sweep").arg(&path).arg("--out").arg(&out_dir).output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let csv = std::fs::read_to_string(out_dir.join("sweep.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let rows: Vec<Vec<f64>> = lines.map(|l| l.split(',').map(|x| x.parse().unwrap()).collect()).collect();
    assert_eq!(rows.len(), 6, "3 frequencies x 2 fractions x 1 seed: {csv}");
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap_or_else(|| panic!("no {name} in {header:?}"));
    for r in &rows {
        for m in ["p_t", "p_c"] {
            assert!((0.0..=1.0).contains(&r[col(m)]), "{m} out of [0, 1]: {r:?}");
        }
        assert!(r[col("samples")] >= 10.0, "{r:?}");
    }
    let fit: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out_dir.join("fit.json")).unwrap()).unwrap();
    assert!(fit.get("p_t").is_some() && fit.get("p_c").is_some(), "{fit}");
    let svg = std::fs::read_to_string(out_dir.join("response.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("</svg>"), "not an SVG");
    // The same points and seeds give the same numbers.
    let again = orchestrator().arg("sweep").arg(&path).arg("--out").arg(dir.0.join("again")).output().unwrap();
    assert!(again.status.success());
    assert_eq!(std::fs::read_to_string(dir.0.join("again/sweep.csv")).unwrap(), csv);
}

#[test]
fn trace_prints_p_t_and_p_c_at_every_sample() {
    let dir = Dir::new("trace");
    let path = tiny_sweep(&dir);
    let out = orchestrator().arg("trace").arg(&path).args(["--omega-bar", "1", "--duration", "20", "--every", "5"]).output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let text = stdout(&out);
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines[0], "t_norm,p_t,p_c");
    let times: Vec<f64> = lines[1..].iter().map(|l| l.split(',').next().unwrap().parse().unwrap()).collect();
    assert_eq!(times, vec![0.0, 5.0, 10.0, 15.0, 20.0], "{text}");
    for l in &lines[1..] {
        let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
        assert!(v[1..].iter().all(|p| (0.0..=1.0).contains(p)), "{l}");
    }
}

/// `calibrate` on the real receivers' captures (no process to start): each fitted or said to be
/// undetermined, the files written; and its bad arguments named.
#[test]
fn calibrate_reads_a_receivers_capture_and_names_bad_arguments() {
    let dir = Dir::new("calibrate");
    let capture = Path::new(env!("CARGO_MANIFEST_DIR")).join("../agent/tests/nmea/telit-he910.log");
    let out = orchestrator().arg("calibrate").arg(&capture).arg("--out").arg(dir.0.join("cal")).output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(stdout(&out).contains("world.gps.bias_m"), "{}", stdout(&out));
    for f in ["calibration.json", "fragment.toml", "report.svg"] {
        assert!(dir.0.join("cal").join(f).exists(), "no {f}");
    }
    let c: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.0.join("cal/calibration.json")).unwrap()).unwrap();
    assert!(c["fitted"].as_array().unwrap().iter().any(|f| f["field"] == "world.gps.bias_m" && !f["interval"].is_null()), "{c}");
    let missing = orchestrator().args(["calibrate", "/nonexistent/b0.mcap", "--out"]).arg(dir.0.join("x")).output().unwrap();
    assert!(!missing.status.success() && stderr(&missing).contains("/nonexistent/b0.mcap: cannot read it"), "{}", stderr(&missing));
    // Not a file: a device read until memory runs out, a pipe that hangs the reader. Refused
    // before reading, by what they are.
    let fifo = dir.0.join("pipe");
    assert!(std::process::Command::new("mkfifo").arg(&fifo).status().unwrap().success());
    for (path, kind) in [(Path::new("/dev/zero"), "a character device"), (Path::new("/dev/urandom"), "a character device"), (fifo.as_path(), "a named pipe")] {
        let refused = orchestrator().arg("calibrate").arg(path).arg("--out").arg(dir.0.join("z")).output().unwrap();
        assert!(!refused.status.success() && stderr(&refused).contains(&format!("not a regular file ({kind})")), "{}: {}", path.display(), stderr(&refused));
    }
    // A ZED-F9P's GGA and RMC merged by epoch: once read as RMC alone, 2 fixes and every field
    // undetermined; now the 141 epochs that start a line (grep -c '^$GNGGA', 2 of them with an RMC
    // too).
    let f9p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../agent/tests/nmea/ublox-zed-f9p-hpg1.11-head.log");
    let out = orchestrator().arg("calibrate").arg(&f9p).arg("--out").arg(dir.0.join("f9p")).output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(stdout(&out).contains("141 fixes (2 epochs with both a GGA and an RMC, 139 with a GGA alone, 0 with an RMC alone)"), "{}", stdout(&out));
    let c: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.0.join("f9p/calibration.json")).unwrap()).unwrap();
    assert!(c["fitted"].as_array().unwrap().iter().any(|f| f["field"] == "world.gps.bias_m" && !f["interval"].is_null()), "{c}");
    let nobody = orchestrator().arg("calibrate").arg(&capture).args(["--still", ":0:80"]).output().unwrap();
    assert!(!nobody.status.success() && stderr(&nobody).contains("no buoy or file named"), "{}", stderr(&nobody));
    let bad = orchestrator().arg("calibrate").arg(&capture).args(["--still", "b1:30:10"]).output().unwrap();
    assert!(!bad.status.success() && stderr(&bad).contains("ends (10 s) before it starts (30 s)"), "{}", stderr(&bad));
    let stranger = orchestrator().arg("calibrate").arg(&capture).args(["--still", "b7:0:60", "--out"]).arg(dir.0.join("y")).output().unwrap();
    assert!(!stranger.status.success() && stderr(&stranger).contains("--still b7: no log has a buoy or file of that name"), "{}", stderr(&stranger));
}
