//! The benchmarks' binary, alone and as `orchestrator bench` runs it.

use std::process::{Command, Output};

fn swarm_bench() -> Command {
    Command::new(env!("CARGO_BIN_EXE_swarm-bench"))
}

/// The orchestrator beside it (the workspace's binaries are built together).
fn orchestrator() -> Command {
    let path = std::path::Path::new(env!("CARGO_BIN_EXE_swarm-bench")).with_file_name("orchestrator");
    assert!(path.exists(), "{} not built: cargo build --release --workspace", path.display());
    Command::new(path)
}

fn text(out: &Output) -> String {
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

#[test]
fn the_model_and_auth_benchmarks_print_their_figures() {
    let auth = text(&swarm_bench().arg("auth").output().unwrap());
    for what in ["beacon: seal", "mission: open", "bytes"] {
        assert!(auth.contains(what), "no {what:?} in:\n{auth}");
    }
    let model = text(&swarm_bench().arg("model").output().unwrap());
    assert!(model.contains("control law, N =  20") && model.contains("P_C, N = 20"), "{model}");
}

#[test]
fn orchestrator_bench_runs_the_benchmarks_binary_with_its_arguments_and_its_help() {
    let auth = text(&orchestrator().args(["bench", "auth"]).output().unwrap());
    assert!(auth.contains("beacon: seal"), "{auth}");
    let help = text(&orchestrator().args(["bench", "--help"]).output().unwrap());
    assert!(help.contains("Usage: orchestrator bench") && help.contains("logs"), "{help}");
    let wrong = orchestrator().args(["bench", "nonesuch"]).output().unwrap();
    assert!(!wrong.status.success() && String::from_utf8_lossy(&wrong.stderr).contains("nonesuch"), "{wrong:?}");
}

/// `bench wake` prints a round trip for each of the two events, three turns, and leaves none of
/// its iceoryx2 directories behind.
#[test]
fn the_wake_benchmark_prints_both_events_round_trips_and_leaves_no_directory() {
    let text = text(&swarm_bench().args(["wake", "--rounds", "200", "--repeats", "2"]).output().unwrap());
    let turns: Vec<&str> = text.lines().filter(|l| l.contains("unix datagram socket") && l.contains("futex") && l.contains("ratio")).collect();
    assert_eq!(turns.len(), 3, "{text}");
    for turn in turns {
        let figures: Vec<f64> = turn.split_whitespace().filter_map(|w| w.parse().ok()).collect();
        assert!(figures.len() == 3 && figures.iter().all(|f| f.is_finite() && *f > 0.0), "{turn}");
    }
    let left: Vec<_> = std::fs::read_dir(std::env::temp_dir()).unwrap().filter_map(|e| e.ok()).map(|e| e.file_name().to_string_lossy().into_owned()).filter(|n| n.starts_with("bst-wake-")).collect();
    assert!(left.is_empty(), "left behind: {left:?}");
}

/// `bench logs` at its smallest: the logs written, `orchestrator calibrate` run over them as a
/// child (the benchmark's own binary has no `calibrate`), a row of figures.
#[test]
fn the_logs_benchmark_runs_calibrate_over_the_logs_it_wrote() {
    let out = text(&swarm_bench().args(["logs", "--buoys", "2", "--hours", "0.01"]).output().unwrap());
    let row = out.lines().find(|l| l.starts_with("| 0.01 |")).unwrap_or_else(|| panic!("no row:\n{out}"));
    let cells: Vec<f64> = row.trim_matches('|').split('|').map(|c| c.trim().trim_end_matches('x').parse().unwrap()).collect();
    assert_eq!(cells.len(), 9, "{row}");
    assert!(cells[2] > 0.0 && cells[7] > 0.0, "bytes a buoy-second and calibrate's peak memory: {row}");
}
