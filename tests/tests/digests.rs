//! Every shipped scenario that runs a swarm keeps its truth digest: run before and after a change
//! that must not change behaviour. The digests expected are in `tests/digests.txt`, a line a
//! case (`scenario arguments digest`); long scenarios are cut with `--until` (the digest covers
//! the ticks run), and `two-hosts.toml` runs with a host daemon on this machine. On demand (about
//! a minute here):
//!
//! `cargo nextest run --release -p tests --test digests --run-ignored only --no-capture`
//!
//! A change meant to change behaviour writes the file anew with `BST_WRITE_DIGESTS=1` (and says
//! why in its commit).

use std::path::Path;

use tests::*;

/// The cases: scenario and the extra arguments of its run.
const CASES: &[(&str, &[&str])] = &[
    ("quickstart.toml", &[]),
    ("paper-field-22.toml", &[]),
    ("rehearsal-site.toml", &["--until", "300"]),
    ("speed-trial-100m.toml", &[]),
    ("soak-loss-ramp.toml", &[]),
    ("soak-latency-ramp.toml", &[]),
    ("soak-partition.toml", &[]),
    ("soak-long.toml", &["--until", "600"]),
    ("soak-day-100.toml", &["--until", "120"]),
    ("waves-still.toml", &["--until", "300"]),
    ("two-hosts.toml", &["--until", "60"]),
];

fn expected_file() -> std::path::PathBuf {
    repo_root().join("tests").join("digests.txt")
}

/// The digest of one case, run in `dir`; a run whose expectations fail still has its digest (it
/// is the truth that must not change).
fn digest_of(dir: &TestDir, file: &str, args: &[&str]) -> String {
    let out = dir.path.join(file.trim_end_matches(".toml"));
    if file == "two-hosts.toml" {
        // Over two hosts on this machine: the orchestrator on a port of this test's own, the host
        // logging in with a key from a file.
        let port = 20000 + (std::process::id() % 20000) as u16;
        let scenario = dir.scenario_from(file, &[("listen = \"tcp/0.0.0.0:7447\"", &format!("listen = \"tcp/127.0.0.1:{port}\"\nkey_file = \"hosts.key\""))]);
        HostDaemon::key_file(&dir.path);
        let mut o = Orchestrator::start(&scenario, &out, args);
        let mut host = HostDaemon::start(&[], &format!("tcp/127.0.0.1:{port}"), "b", &dir.path);
        o.wait(WATCHDOG);
        host.wait(WATCHDOG);
    } else {
        Orchestrator::start(&scenario(file), &out, args).wait(WATCHDOG);
    }
    summary_digest(&out)
}

fn summary_digest(out: &Path) -> String {
    match summary(out) {
        Ok(s) => s["truth_digest"].as_str().map_or_else(|| format!("NONE ({})", s["outcome"]), str::to_owned),
        Err(e) => format!("FAILED ({e})"),
    }
}

#[test]
#[ignore = "on demand: runs every shipped scenario, a minute"]
fn every_shipped_scenario_keeps_its_truth_digest() {
    let dir = TestDir::new("digests");
    let mut lines = Vec::new();
    for (file, args) in CASES {
        let digest = digest_of(&dir, file, args);
        let line = format!("{file} {} {digest}", if args.is_empty() { "(whole)".to_owned() } else { args.join(" ") });
        eprintln!("{line}");
        lines.push(line);
    }
    let found = lines.join("\n") + "\n";
    if std::env::var_os("BST_WRITE_DIGESTS").is_some() {
        std::fs::write(expected_file(), &found).expect("write tests/digests.txt");
        return;
    }
    let expected = std::fs::read_to_string(expected_file()).expect("tests/digests.txt");
    let changed: Vec<String> = expected.lines().zip(found.lines()).filter(|(e, f)| e != f).map(|(e, f)| format!("expected {e}\n   found {f}")).collect();
    assert!(changed.is_empty() && expected.lines().count() == found.lines().count(), "digests changed:\n{}", changed.join("\n"));
    assert!(dir.shm_left().is_empty(), "{:?}", dir.shm_left());
}

#[test]
fn the_expected_digests_name_every_case_once() {
    // The file the on-demand test compares with is whole: a case a line, in order, each a digest.
    let expected = std::fs::read_to_string(expected_file()).expect("tests/digests.txt");
    let names: Vec<&str> = expected.lines().map(|l| l.split(' ').next().unwrap_or("")).collect();
    assert_eq!(names, CASES.iter().map(|(f, _)| *f).collect::<Vec<_>>());
    for line in expected.lines() {
        let digest = line.rsplit(' ').next().unwrap_or("");
        assert!(digest.len() == 64 && digest.chars().all(|c| c.is_ascii_hexdigit()), "{line}");
        assert!(scenario(line.split(' ').next().unwrap()).is_file(), "{line}: no such scenario");
    }
}
