//! The orchestrator's subcommands that start the testbed's processes: `degrade`, `bench run`, and
//! `run --realtime`'s pacing. (Those that start none are in `orchestrator/tests/cli.rs`.)

use std::process::Command;

use tests::*;

fn orchestrator() -> Command {
    Command::new(binary("orchestrator"))
}

#[test]
fn degrade_runs_each_value_and_draws_what_it_measured() {
    let dir = TestDir::new("degrade");
    let out = dir.path.join("out");
    let done = orchestrator().arg("degrade").arg(scenario("quickstart.toml")).args(["--param", "loss", "--values", "0,0.6", "--until", "15", "--out"]).arg(&out).output_noted().unwrap();
    let stderr = String::from_utf8_lossy(&done.stderr);
    assert!(done.status.success(), "{stderr}");
    let csv = std::fs::read_to_string(out.join("degrade.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap_or_else(|| panic!("no {name} in {header:?}"));
    let rows: Vec<Vec<f64>> = lines.map(|l| l.split(',').map(|x| x.parse().unwrap_or(f64::NAN)).collect()).collect();
    assert_eq!(rows.len(), 2, "{csv}");
    let delivery: Vec<f64> = rows.iter().map(|r| r[col("beacon_delivery_ratio")]).collect();
    // No loss: every beacon delivered; 60% loss: about 40% of them (1 of 6 x 150 beacons each).
    assert_eq!(delivery[0], 1.0, "{csv}");
    assert!((delivery[1] - 0.4).abs() < 0.08, "{csv}");
    let svg = std::fs::read_to_string(out.join("degrade.svg")).unwrap();
    assert!(svg.starts_with("<svg"), "not an SVG");
    for value in ["0", "0.6"] {
        let s = summary(&out.join(format!("runs/{value}-seed1"))).unwrap();
        assert_eq!(s["outcome"], "completed");
    }
    assert!(dir.shm_left().is_empty(), "{:?}", dir.shm_left());
}

#[test]
fn bench_run_prints_its_figures() {
    let dir = TestDir::new("bench-run");
    let done = orchestrator().args(["bench", "run", "--buoys", "4", "--duration", "5", "--repeats", "1"]).output_noted().unwrap();
    let stdout = String::from_utf8_lossy(&done.stdout);
    assert!(done.status.success(), "{}", String::from_utf8_lossy(&done.stderr));
    let row = stdout.lines().find(|l| l.starts_with("| 4 |")).unwrap_or_else(|| panic!("no row for 4 buoys:\n{stdout}"));
    let cells: Vec<&str> = row.trim_matches('|').split('|').map(str::trim).collect();
    assert_eq!(cells.len(), 11, "{row}");
    let number = |cell: &str| cell.trim_end_matches('x').parse::<f64>().unwrap_or_else(|_| panic!("{cell:?} in {row}"));
    let (factor, ms, floor) = (number(cells[1]), number(cells[2]), number(cells[3]));
    assert!(factor > 0.0 && ms > 0.0, "{row}");
    assert!(floor > 0.0 && floor < ms, "the floor is part of a tick: {row}");
    let cpu: Vec<f64> = cells[4].split([':', ',']).map(|c| number(c.trim())).collect();
    assert_eq!(cpu.len(), 5, "{row}");
    assert!((cpu[0] - cpu[1..].iter().sum::<f64>()).abs() < 0.02, "the total is the sum of the parts: {row}");
    let (running, rest) = cells[7].split_once('/').expect("RSS running / peak, PSS");
    let (peak, pss) = rest.split_once(',').expect("RSS running / peak, PSS");
    let (running, peak, pss) = (number(running.trim()), number(peak.trim()), number(pss.trim()));
    assert!(running > 0.0 && running <= peak, "an agent's resident set as it runs is within its peak: {row}");
    assert!(pss > 0.0 && pss <= peak, "{row}");
    // What the run took from the machine: a figure (NaN if the kernel's count could not be
    // read), at least zero (another process may free memory meanwhile), not asserted against
    // the agents' own.
    let host = number(cells[8]);
    assert!(host.is_finite() && host >= 0.0, "host memory a buoy: {row}");
    assert!(number(cells[9]) > 0.0, "recording bytes: {row}");
    assert!(dir.shm_left().is_empty(), "{:?}", dir.shm_left());
}

/// `--realtime F` paces the ticks to F times the wall clock: never faster (the tick loop's
/// factor, start-up excluded, is at most F, give or take the 3% that a late record of the first
/// tick can add over 5 s), and on an idle enough machine close to it. The lower bound is loose
/// (half of F) so that a loaded machine cannot fail it; the measured figure is printed. Pacing
/// that counted from start-up instead of the first tick ran the first ticks unpaced to catch up:
/// a clock started 0.6 s early measured 4.55x here.
#[test]
fn realtime_pacing_holds_the_requested_factor() {
    let dir = TestDir::new("realtime");
    let s = run(&scenario("quickstart.toml"), &dir.path.join("out"), &["--until", "20", "--realtime", "4"]).unwrap();
    let factor = s["tick_loop_real_time_factor"].as_f64().unwrap();
    println!("requested 4x, measured {factor:.3}x over {:.2} s of ticks", s["tick_loop_wall_s"].as_f64().unwrap());
    assert!(factor <= 4.0 * 1.03, "ran faster than asked: {factor}x");
    assert!(factor > 2.0, "far slower than asked: {factor}x");
}

/// A run that ends before the window of its means opens says so, rather than printing NaN.
#[test]
fn a_run_shorter_than_its_metrics_window_says_the_means_are_undefined() {
    let dir = TestDir::new("short-window");
    let scen = dir.scenario_from("quickstart.toml", &[("seed = 1", "seed = 1\nmetrics_from_s = 60.0")]);
    let out = dir.path.join("out");
    let done = orchestrator().args(["run", scen.to_str().unwrap(), "--out", out.to_str().unwrap(), "--until", "5"]).output_noted().unwrap();
    let said = String::from_utf8_lossy(&done.stdout);
    assert!(done.status.success(), "{said}");
    assert!(said.contains("P_T and P_C means: none, the run ended at 5.0 s, before their window opens at 60.0 s"), "{said}");
    assert!(!said.contains("NaN"), "{said}");
    let s = summary(&out).unwrap();
    assert!(s["p_t_mean"].is_null() && s["metrics_from_s"] == 60.0, "{s}");
}
