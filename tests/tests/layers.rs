//! The crates' layers point one way: what each workspace crate may depend on. A new arrow must be
//! a decision (and a line in ARCHITECTURE.md), not an accident. The members are read from the
//! workspace's `Cargo.toml`, so a new crate that is not in the table fails the test, and the
//! transport-free crates (the core, the behaviour and models, the scenario format, the analysis)
//! are checked on the resolved dependency graph (`Cargo.lock`), so that no crate brings zenoh,
//! iceoryx2 or tokio into them by the back door; and the binaries and the tests resolve one tree
//! of features, so that the README's two commands build once.

use std::collections::{BTreeMap, BTreeSet};

use tests::repo_root;

fn read_toml(path: &std::path::Path) -> toml::Table {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display())).parse().unwrap()
}

/// The workspace's members' directories, from its `Cargo.toml`.
fn members() -> Vec<String> {
    let root = read_toml(&repo_root().join("Cargo.toml"));
    root["workspace"]["members"].as_array().expect("workspace.members").iter().map(|m| m.as_str().unwrap().to_owned()).collect()
}

/// Each member's package name and the members it depends on, in any section.
fn workspace_deps() -> BTreeMap<String, BTreeSet<String>> {
    let docs: Vec<toml::Table> = members().iter().map(|m| read_toml(&repo_root().join(m).join("Cargo.toml"))).collect();
    let names: BTreeSet<String> = docs.iter().map(|d| d["package"]["name"].as_str().unwrap().to_owned()).collect();
    let mut out = BTreeMap::new();
    for doc in &docs {
        let mut deps = BTreeSet::new();
        for section in ["dependencies", "dev-dependencies", "build-dependencies"] {
            if let Some(t) = doc.get(section).and_then(|d| d.as_table()) {
                deps.extend(t.keys().filter(|d| names.contains(*d)).cloned());
            }
        }
        out.insert(doc["package"]["name"].as_str().unwrap().to_owned(), deps);
    }
    out
}

const ALLOWED: &[(&str, &[&str])] = &[
    ("swarm-core", &[]),
    ("swarm-link", &["swarm-core"]),
    ("buoy-behaviour", &["swarm-core"]),
    ("world-model", &["swarm-core"]),
    ("radio-model", &["swarm-core"]),
    ("swarm-scenario", &["swarm-core", "world-model", "radio-model"]),
    ("swarm-analysis", &["swarm-core", "buoy-behaviour", "swarm-scenario"]),
    ("swarm-record", &["swarm-core"]),
    ("agent", &["swarm-core", "swarm-link", "buoy-behaviour", "swarm-record"]),
    ("world", &["swarm-core", "swarm-link", "world-model"]),
    ("radio-emu", &["swarm-core", "swarm-link", "radio-model"]),
    // The fits read logs and recordings through the format, and know the models they fit; they
    // start no process.
    ("swarm-calibrate", &["swarm-core", "swarm-record", "swarm-scenario", "swarm-analysis", "world-model", "radio-model"]),
    // The recording and the live view: the format, the scenario, the metrics; no process either.
    ("swarm-recorder", &["swarm-core", "swarm-link", "swarm-record", "swarm-scenario", "swarm-analysis", "world-model"]),
    // Campaigns start runs as processes (`orchestrator run`), so they need none of its code:
    // the scenario to set fields of, the fits to gather, the signals to stop on.
    ("swarm-campaign", &["swarm-link", "swarm-scenario", "swarm-analysis"]),
    (
        "orchestrator",
        &[
            "swarm-core",
            "swarm-link",
            "buoy-behaviour",
            "world-model",
            "radio-model",
            "swarm-scenario",
            "swarm-analysis",
            "swarm-record",
            "swarm-calibrate",
            "swarm-recorder",
            "swarm-campaign",
            "agent",
            "world",
            "radio-emu",
        ],
    ),
    // Above the shipped command line: benchmarks run whole runs through it.
    ("swarm-bench", &["orchestrator", "agent", "buoy-behaviour", "swarm-analysis", "swarm-core", "swarm-link", "swarm-record", "swarm-recorder", "swarm-scenario", "swarm-campaign"]),
    ("tests", &["orchestrator", "swarm-bench", "swarm-core", "swarm-scenario", "swarm-record"]),
];

/// The crates that must build without any transport: the core, the behaviour and models, the
/// scenario format and the analysis (a notebook or another tool can use them alone).
const TRANSPORT_FREE: &[&str] = &["swarm-core", "buoy-behaviour", "world-model", "radio-model", "swarm-scenario", "swarm-analysis"];

fn check_layers(deps: &BTreeMap<String, BTreeSet<String>>) -> Result<(), String> {
    let allowed: BTreeMap<&str, &[&str]> = ALLOWED.iter().copied().collect();
    for (krate, deps) in deps {
        let ok = allowed.get(krate.as_str()).ok_or_else(|| format!("{krate} is not in the layer table"))?;
        if let Some(d) = deps.iter().find(|d| !ok.contains(&d.as_str())) {
            return Err(format!("{krate} must not depend on {d}"));
        }
    }
    Ok(())
}

#[test]
fn layers_point_one_way() {
    let deps = workspace_deps();
    assert_eq!(deps.len(), members().len());
    assert!(deps.len() >= ALLOWED.len(), "a crate of the table is no longer a member: {:?}", deps.keys());
    check_layers(&deps).unwrap();
    // The check itself can fail: a back arrow and an unknown crate are caught.
    let mut back = deps.clone();
    back.get_mut("swarm-core").unwrap().insert("agent".into());
    assert_eq!(check_layers(&back).unwrap_err(), "swarm-core must not depend on agent");
    let mut stranger = deps;
    stranger.insert("new-crate".into(), BTreeSet::new());
    assert!(check_layers(&stranger).unwrap_err().contains("new-crate is not in the layer table"));
}

/// Every package `root` pulls in, directly or not, by name, from `Cargo.lock`.
fn closure(lock: &toml::Table, root: &str) -> BTreeSet<String> {
    let packages = lock["package"].as_array().expect("packages");
    let deps_of = |name: &str| -> Vec<String> {
        packages
            .iter()
            .filter(|p| p["name"].as_str() == Some(name))
            .flat_map(|p| p.get("dependencies").and_then(|d| d.as_array()).cloned().unwrap_or_default())
            // "name" or "name version" or "name version (source)"
            .map(|d| d.as_str().unwrap().split(' ').next().unwrap().to_owned())
            .collect()
    };
    let mut seen = BTreeSet::new();
    let mut todo = vec![root.to_owned()];
    while let Some(p) = todo.pop() {
        for d in deps_of(&p) {
            if seen.insert(d.clone()) {
                todo.push(d);
            }
        }
    }
    seen
}

#[test]
fn the_core_the_models_the_scenario_format_and_the_analysis_know_no_transport() {
    let lock = read_toml(&repo_root().join("Cargo.lock"));
    let transports = ["zenoh", "iceoryx2", "tokio", "swarm-link", "mio"];
    for krate in TRANSPORT_FREE {
        let closure = closure(&lock, krate);
        assert!(!closure.is_empty(), "{krate} has no dependencies in Cargo.lock: the check would be empty");
        for t in transports {
            assert!(!closure.contains(t), "{krate} pulls in {t}, through: {closure:?}");
        }
    }
    // The same walk finds them where they are.
    let agent = closure(&lock, "agent");
    for t in ["zenoh", "iceoryx2", "tokio", "swarm-link"] {
        assert!(agent.contains(t), "the agent's closure lacks {t}: the walk is broken");
    }
}

/// Each package's feature sets in the workspace's resolved tree (`cargo tree`), following
/// `edges` (a package built for the host and for the target appears twice).
fn feature_sets(edges: &str) -> BTreeMap<String, BTreeSet<String>> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = std::process::Command::new(cargo)
        .args(["tree", "--workspace", "--offline", "--locked", "--prefix", "none", "--format", "{p}|{f}", "-e", edges])
        .current_dir(repo_root())
        .output()
        .expect("cargo tree");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let mut sets: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for line in String::from_utf8_lossy(&out.stdout).lines() {
        let line = line.trim_end().trim_end_matches("(*)").trim_end();
        if let Some((package, features)) = line.split_once('|') {
            sets.entry(package.to_owned()).or_default().insert(features.trim().to_owned());
        }
    }
    sets
}

/// The README's two commands build one tree: no dev-dependency turns on a feature of a package
/// the binaries are built with. (One did: proptest's `std` turned on regex-syntax's Unicode
/// tables, and the test command built zenoh and most of the workspace a second time, about eight
/// minutes on 2 cores.)
#[test]
fn the_binaries_and_the_tests_build_one_tree() {
    let binaries = feature_sets("normal,build");
    let tests = feature_sets("normal,build,dev");
    assert!(binaries.len() > 100, "cargo tree listed {} packages: the check would be empty", binaries.len());
    let differ: Vec<String> = binaries.iter().filter(|(p, f)| tests.get(*p).is_some_and(|g| g != *f)).map(|(p, f)| format!("{p}: {f:?} for the binaries, {:?} for the tests", tests[p])).collect();
    assert!(differ.is_empty(), "{differ:#?}");
}
