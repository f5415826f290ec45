//! The orchestrator's command line on bad input: errors name the file, the line and the field,
//! and nothing is started.

use std::process::Command;

fn orchestrator() -> Command {
    Command::new(env!("CARGO_BIN_EXE_orchestrator"))
}

#[test]
fn bad_scenario_names_file_line_and_field() {
    let dir = std::env::temp_dir().join(format!("orch-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("bad.toml");
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/quickstart.toml")).unwrap();
    std::fs::write(&path, text.replace("count = 4", "count = 0")).unwrap();
    let out = orchestrator().arg("run").arg(&path).arg("--out").arg(dir.join("out")).output().unwrap();
    std::fs::remove_dir_all(&dir).ok();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.toml:") && err.contains("fleet.0.count") && err.contains("at least 1"), "{err}");
}

#[test]
fn run_needs_a_run_section() {
    let out = orchestrator().args(["run", concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/paper-ideal-n20.toml")]).output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("needs a [run] section"));
}

#[test]
fn a_fleet_larger_than_the_host_is_refused_before_anything_starts() {
    let dir = std::env::temp_dir().join(format!("bst-orch-cli-huge-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("huge.toml");
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/quickstart.toml")).unwrap();
    std::fs::write(&path, text.replace("count = 4", "count = 100000")).unwrap();
    let started = std::time::Instant::now();
    let out = orchestrator().arg("run").arg(&path).arg("--out").arg(dir.join("out")).output().unwrap();
    let took = started.elapsed();
    let made_output = dir.join("out").exists();
    std::fs::remove_dir_all(&dir).ok();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("a fleet of 100002 buoys is more than this host can run"), "{err}");
    assert!(err.contains("memory allows") && err.contains("processes") && err.contains("file descriptors"), "{err}");
    assert!(!made_output, "a refused run must leave nothing behind");
    eprintln!("refused in {took:?}");
}
