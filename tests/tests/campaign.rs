//! Campaigns through the real binaries: a campaign's points run once each and are gathered into
//! one table, judged and plotted; a point that fails is tried again, reported with its log, and
//! finished by a later run; a campaign stopped with SIGINT loses no finished point; and on a real
//! one-node Slurm cluster the same campaign gives the same digests as on this machine, and a
//! task cancelled with `scancel` is reported and resumed.

use std::ffi::OsStr;
use std::path::{Path, PathBuf};

use nix::sys::signal::Signal;
use tests::*;

/// A campaign file over quickstart.toml in `dir`.
fn campaign_file(dir: &TestDir, name: &str, body: &str) -> PathBuf {
    let path = dir.path.join(format!("{name}.toml"));
    let text = format!("[campaign]\nname = \"{name}\"\nscenario = {:?}\nrecord = \"truth\"\n{body}", scenario("quickstart.toml").display().to_string());
    std::fs::write(&path, text).unwrap();
    path
}

/// `orchestrator campaign ARGS` to its end: whether it succeeded, and its stdout and stderr.
fn campaign(dir: &TestDir, log: &str, args: &[&OsStr], env: &[(&str, &OsStr)]) -> (bool, String, String) {
    let log = dir.path.join(log);
    let mut full: Vec<&OsStr> = vec![OsStr::new("campaign")];
    full.extend_from_slice(args);
    let mut o = Orchestrator::command(&full, &log, env);
    let ok = o.wait(WATCHDOG).success();
    let read = |ext: &str| std::fs::read_to_string(log.with_extension(ext)).unwrap_or_default();
    (ok, read("stdout"), read("stderr"))
}

fn os(s: &str) -> &OsStr {
    OsStr::new(s)
}

/// results.csv as rows of columns by name.
fn results(out: &Path) -> Vec<std::collections::BTreeMap<String, String>> {
    let text = std::fs::read_to_string(out.join("results.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(str::to_owned).collect();
    lines.map(|l| header.iter().cloned().zip(l.split(',').map(str::to_owned)).collect()).collect()
}

#[test]
fn a_campaign_runs_its_points_once_each_and_gathers_them() {
    let dir = TestDir::new("campaign");
    let file = campaign_file(
        &dir,
        "loss",
        "seeds = [1, 2]\nuntil_s = 20.0\n[[axis]]\nfield = \"radio.loss\"\nvalues = [0.0, 0.3]\n\
         [[expect]]\nmetric = \"delivery_ratio\"\nat_least = 0.9\nshare = 0.5\n\
         [[expect]]\nmetric = \"delivery_ratio\"\nat_least = 0.9\nshare = 0.75\n",
    );
    let out = dir.path.join("out");
    let (ok, stdout, stderr) = campaign(&dir, "check", &[os("check"), file.as_os_str()], &[]);
    assert!(ok && stdout.contains("ok: 4 points"), "{stdout}{stderr}");
    let (ok, stdout, stderr) = campaign(&dir, "first", &[os("run"), file.as_os_str(), os("--out"), out.as_os_str(), os("--jobs"), os("2")], &[]);
    // Every point ran; the lossless half delivers 90%, the lossy half does not: the first
    // expectation holds, the second fails the campaign.
    assert!(!ok, "a failed expectation fails the campaign: {stdout}{stderr}");
    assert!(stdout.contains("4 points, 4 done, 0 failed, 0 not done"), "{stdout}{stderr}");
    assert!(stdout.contains("in at least 50% of points: passed") && stdout.contains("in at least 75% of points: FAILED"), "{stdout}");
    let rows = results(&out);
    assert_eq!(rows.len(), 4);
    for (k, (loss, seed)) in [("0.0", "1"), ("0.0", "2"), ("0.3", "1"), ("0.3", "2")].into_iter().enumerate() {
        assert_eq!((rows[k]["radio.loss"].as_str(), rows[k]["seed"].as_str(), rows[k]["outcome"].as_str()), (loss, seed, "completed"), "{:?}", rows[k]);
    }
    let ratio = |k: usize| rows[k]["delivery_ratio"].parse::<f64>().unwrap();
    assert!(ratio(0) > 0.9 && ratio(3) < 0.9, "the setting did not reach the runs: {rows:?}");
    // A point is an ordinary run of the base scenario with its settings.
    let single = run(&scenario("quickstart.toml"), &dir.path.join("single"), &["--set", "radio.loss=0.3", "--seed", "2", "--until", "20", "--record", "truth"]).unwrap();
    assert_eq!(single["truth_digest"].as_str(), Some(rows[3]["truth_digest"].as_str()));
    assert_eq!(single["settings"], serde_json::json!(["radio.loss=0.3"]));
    assert!(std::fs::read_to_string(out.join("plots/p_c_mean-vs-radio_loss.svg")).unwrap().starts_with("<svg"));
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("campaign.json")).unwrap()).unwrap();
    assert_eq!(report["done"], 4);
    // Run again: nothing runs, the points done are not touched.
    let stamp = |k: usize| std::fs::metadata(out.join(format!("points/{k:04}/run/summary.json"))).unwrap().modified().unwrap();
    let before: Vec<_> = (0..4).map(stamp).collect();
    let (_, stdout, stderr) = campaign(&dir, "again", &[os("run"), file.as_os_str(), os("--out"), out.as_os_str()], &[]);
    assert!(stderr.contains("4 of 4 points done already") && stdout.contains("4 done"), "{stdout}{stderr}");
    assert_eq!((0..4).map(stamp).collect::<Vec<_>>(), before);
    let (ok, stdout, _) = campaign(&dir, "status", &[os("status"), file.as_os_str(), os("--out"), out.as_os_str()], &[]);
    assert!(ok && stdout.contains("4 points, 4 done, 0 failed, 0 not done"), "{stdout}");
    assert!(dir.shm_left().is_empty(), "{:?}", dir.shm_left());
}

#[test]
fn a_failing_point_is_tried_again_then_reported_and_a_later_run_finishes_it() {
    let dir = TestDir::new("campaign-fail");
    let file = campaign_file(&dir, "fails", "seeds = [1, 2]\nuntil_s = 20.0\n");
    let out = dir.path.join("out");
    // The test suite's hook: every run's ground station fails at tick 40.
    let (ok, stdout, stderr) = campaign(&dir, "failing", &[os("run"), file.as_os_str(), os("--out"), out.as_os_str(), os("--jobs"), os("1")], &[("BST_INJECT_GROUND_FAULT_AT_TICK", os("40"))]);
    assert!(!ok && stdout.contains("2 points, 0 done, 2 failed"), "{stdout}{stderr}");
    assert!(stderr.contains("try 1 failed: ground station failed: fault injected") && stderr.contains("failed 2 times"), "{stderr}");
    for k in 0..2 {
        for attempt in 1..=2 {
            assert!(out.join(format!("points/{k:04}/attempt-{attempt}.log")).exists(), "point {k} try {attempt}");
        }
    }
    let (_, stdout, _) = campaign(&dir, "status", &[os("status"), file.as_os_str(), os("--out"), out.as_os_str()], &[]);
    assert!(stdout.contains("0 done, 2 failed") && stdout.contains("failed: ground station failed: fault injected") && stdout.contains("attempt-2.log"), "{stdout}");
    assert!(results(&out).iter().all(|r| r["outcome"].starts_with("failed: ground station failed")), "{:?}", results(&out));
    // The fault gone, a later run finishes what failed.
    let (ok, stdout, stderr) = campaign(&dir, "later", &[os("run"), file.as_os_str(), os("--out"), out.as_os_str()], &[]);
    assert!(ok && stdout.contains("2 points, 2 done, 0 failed"), "{stdout}{stderr}");
}

#[test]
fn stopping_a_campaign_loses_no_finished_point() {
    let dir = TestDir::new("campaign-stop");
    // A short point, then one long enough (3600 s simulated) to be under way when asked to stop.
    let file = campaign_file(&dir, "stop", "seeds = [1]\n[[axis]]\nfield = \"run.duration_s\"\nvalues = [20.0, 3600.0]\n");
    let out = dir.path.join("out");
    let log = dir.path.join("stopped");
    let mut o = Orchestrator::command(&[os("campaign"), os("run"), file.as_os_str(), os("--out"), out.as_os_str(), os("--jobs"), os("1")], &log, &[]);
    // Once the first point is done and the second has recorded ticks of its own.
    let second = out.join("points/0001/run");
    wait_for_tick(&second, 50, WATCHDOG);
    // Its world paused, so that the run cannot end before the stop however fast it goes.
    let world = o.children().into_iter().find(|(_, name)| name == "world").expect("the second point's world").0;
    nix::sys::signal::kill(nix::unistd::Pid::from_raw(world), Signal::SIGSTOP).unwrap();
    o.signal(Signal::SIGINT);
    assert!(!o.wait(WATCHDOG).success());
    let stderr = std::fs::read_to_string(log.with_extension("stderr")).unwrap();
    assert!(stderr.contains("stopped: 1 of 2 points done"), "{stderr}");
    assert!(o.children().is_empty(), "{:?}", o.children());
    let interrupted = summary(&second).unwrap();
    assert!(interrupted["outcome"].as_str().unwrap().starts_with("interrupted"), "{interrupted}");
    let first = std::fs::metadata(out.join("points/0000/run/summary.json")).unwrap().modified().unwrap();
    let (ok, stdout, stderr) = campaign(&dir, "rest", &[os("run"), file.as_os_str(), os("--out"), out.as_os_str()], &[]);
    assert!(ok && stderr.contains("1 of 2 points done already") && stdout.contains("2 done"), "{stdout}{stderr}");
    assert_eq!(std::fs::metadata(out.join("points/0000/run/summary.json")).unwrap().modified().unwrap(), first, "the finished point ran again");
    assert!(dir.shm_left().is_empty(), "{:?}", dir.shm_left());
}

#[test]
fn a_campaign_on_a_one_node_slurm_cluster_gives_the_local_digests_retries_a_failure_and_resumes_a_cancelled_task() {
    let dir = TestDir::new("campaign-slurm");
    let Some(cluster) = slurm_or_skip(&dir, "a_campaign_on_a_one_node_slurm_cluster") else { return };
    let conf = cluster.conf.clone();
    let env = [("SLURM_CONF", conf.as_os_str())];
    let file = campaign_file(&dir, "cluster", "seeds = [1, 2, 3]\nuntil_s = 20.0\n[slurm]\ncpus_per_task = 1\nmax_running = 2\ntime_limit = \"00:10:00\"\n");
    let on_slurm = dir.path.join("on-slurm");
    let (ok, stdout, stderr) = campaign(&dir, "slurm", &[os("run"), file.as_os_str(), os("--out"), on_slurm.as_os_str(), os("--on"), os("slurm"), os("--wait")], &env);
    assert!(ok && stdout.contains("submitted: array job") && stdout.contains("3 points, 3 done, 0 failed"), "{stdout}{stderr}");
    // The collecting job ran after the array, on the cluster.
    assert!(on_slurm.join("results.csv").exists(), "no results.csv from the collecting job: {}", std::fs::read_to_string(on_slurm.join("slurm/collect.out")).unwrap_or_default());
    let local = dir.path.join("local");
    let (ok, stdout, stderr) = campaign(&dir, "local", &[os("run"), file.as_os_str(), os("--out"), local.as_os_str()], &[]);
    assert!(ok, "{stdout}{stderr}");
    let digests = |out: &Path| results(out).iter().map(|r| r["truth_digest"].clone()).collect::<Vec<_>>();
    assert_eq!(digests(&on_slurm), digests(&local));
    assert!(digests(&local).iter().all(|d| d.len() == 64));

    // A point that fails on the cluster is tried again in its task, then reported.
    let failing = campaign_file(&dir, "failing", "seeds = [1]\nuntil_s = 20.0\n[slurm]\ncpus_per_task = 1\n");
    let out = dir.path.join("failing");
    let fault = [("SLURM_CONF", conf.as_os_str()), ("BST_INJECT_GROUND_FAULT_AT_TICK", os("40"))];
    let (ok, stdout, stderr) = campaign(&dir, "failing", &[os("run"), failing.as_os_str(), os("--out"), out.as_os_str(), os("--on"), os("slurm"), os("--wait")], &fault);
    assert!(!ok && stdout.contains("1 points, 0 done, 1 failed"), "{stdout}{stderr}");
    let task = std::fs::read_to_string(out.join("slurm/task-0.out")).unwrap_or_default();
    assert!(task.contains("try 1 failed: ground station failed: fault injected") && task.contains("failed 2 times"), "{task}");

    // A task cancelled while its run goes on: reported as not done, and resumed by a later run.
    let long = campaign_file(&dir, "cancelled", "seeds = [1]\n[[axis]]\nfield = \"run.duration_s\"\nvalues = [3600.0]\n[slurm]\ncpus_per_task = 1\n");
    let out = dir.path.join("cancelled");
    let (ok, stdout, stderr) = campaign(&dir, "submit", &[os("run"), long.as_os_str(), os("--out"), out.as_os_str(), os("--on"), os("slurm")], &env);
    assert!(ok, "{stdout}{stderr}");
    let jobs: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("slurm/jobs.json")).unwrap()).unwrap();
    // The run's world paused first, so that the run cannot end before the cancel however fast it is.
    wait_for_tick(&out.join("points/0000/run"), 50, WATCHDOG);
    let world = processes_naming(&out.join("points/0000/run")).into_iter().find(|(_, name)| name == "world").expect("the point's world").0;
    nix::sys::signal::kill(nix::unistd::Pid::from_raw(world), Signal::SIGSTOP).unwrap();
    let cancel = cluster.command("scancel").arg(jobs["array"].as_str().unwrap()).status().unwrap();
    assert!(cancel.success());
    drained(&cluster);
    let (_, stdout, _) = campaign(&dir, "status", &[os("status"), long.as_os_str(), os("--out"), out.as_os_str()], &env);
    assert!(stdout.contains("1 points, 0 done, 0 failed, 1 not done"), "{stdout}");
    let cut = summary(&out.join("points/0000/run")).unwrap();
    assert_ne!(cut["outcome"], "completed", "{cut}");
    let (ok, stdout, stderr) = campaign(&dir, "resume", &[os("run"), long.as_os_str(), os("--out"), out.as_os_str(), os("--on"), os("slurm"), os("--wait")], &env);
    assert!(ok && stdout.contains("1 points, 1 done"), "{stdout}{stderr}");
    drop(cluster);
    assert!(dir.shm_left().is_empty(), "{:?}", dir.shm_left());
}

#[test]
fn every_shipped_campaign_checks() {
    let dir = TestDir::new("campaign-shipped");
    let shipped: Vec<PathBuf> = std::fs::read_dir(repo_root().join("campaigns")).unwrap().map(|e| e.unwrap().path()).filter(|p| p.extension().is_some_and(|e| e == "toml")).collect();
    assert!(shipped.len() >= 3, "{shipped:?}");
    for file in shipped {
        let (ok, stdout, stderr) = campaign(&dir, "check", &[os("check"), file.as_os_str()], &[]);
        assert!(ok && stdout.contains(": ok: "), "{}: {stdout}{stderr}", file.display());
    }
}
