//! The crates' layers point one way: what each workspace crate may depend on. A new arrow must be
//! a decision (and a line in ARCHITECTURE.md), not an accident.

use std::collections::{BTreeMap, BTreeSet};

use testbed_e2e::repo_root;

fn workspace_deps() -> BTreeMap<String, BTreeSet<String>> {
    let members = ["swarm-core", "swarm-link", "agent", "world", "radio-emu", "orchestrator", "tests"];
    let mut out = BTreeMap::new();
    for m in members {
        let text = std::fs::read_to_string(repo_root().join(m).join("Cargo.toml")).unwrap();
        let doc: toml::Table = text.parse().unwrap();
        let name = doc["package"]["name"].as_str().unwrap().to_owned();
        let mut deps = BTreeSet::new();
        for section in ["dependencies", "dev-dependencies", "build-dependencies"] {
            if let Some(t) = doc.get(section).and_then(|d| d.as_table()) {
                for dep in t.keys().filter(|d| members.iter().any(|m| m == &d.as_str()) || *d == "testbed-e2e") {
                    deps.insert(dep.clone());
                }
            }
        }
        out.insert(name, deps);
    }
    out
}

#[test]
fn layers_point_one_way() {
    let allowed: BTreeMap<&str, &[&str]> = BTreeMap::from([
        ("swarm-core", &[][..]),
        ("swarm-link", &["swarm-core"][..]),
        ("agent", &["swarm-core", "swarm-link"][..]),
        ("world", &["swarm-core", "swarm-link"][..]),
        ("radio-emu", &["swarm-core", "swarm-link"][..]),
        ("orchestrator", &["swarm-core", "swarm-link", "agent", "world", "radio-emu"][..]),
        ("testbed-e2e", &["orchestrator", "swarm-core"][..]),
    ]);
    for (krate, deps) in workspace_deps() {
        let ok = allowed.get(krate.as_str()).unwrap_or_else(|| panic!("{krate} is not in the layer table"));
        for d in deps {
            assert!(ok.contains(&d.as_str()), "{krate} must not depend on {d}");
        }
    }
}
