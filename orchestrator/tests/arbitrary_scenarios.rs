//! Every shipped scenario with any of its values replaced by anything TOML can hold: the loader,
//! and what a run derives from a loaded scenario (its fleet and missions), give errors, never a
//! panic. The same for every shipped campaign, and for its bytes changed anywhere.

use std::path::Path;

use swarm_scenario::parse;
use swarm_scenario::paths::{leaves, set};

/// Leaf values of every kind TOML has, for the property test below.
fn any_value() -> impl proptest::strategy::Strategy<Value = toml::Value> {
    use proptest::prelude::*;
    let leaf = prop_oneof![
        any::<f64>().prop_map(toml::Value::Float),
        prop_oneof![Just(f64::NAN), Just(f64::INFINITY), Just(-1.0), Just(0.0), Just(1e308), Just(-1e308)].prop_map(toml::Value::Float),
        any::<i64>().prop_map(toml::Value::Integer),
        prop_oneof![Just(-1i64), Just(0), Just(1), Just(i64::MAX)].prop_map(toml::Value::Integer),
        any::<bool>().prop_map(toml::Value::Boolean),
        "[a-z0-9_ ]{0,12}".prop_map(toml::Value::String),
    ];
    leaf.prop_recursive(2, 8, 4, |inner| {
        prop_oneof![
            proptest::collection::vec(inner.clone(), 0..4).prop_map(toml::Value::Array),
            proptest::collection::btree_map("[a-z_]{1,8}", inner, 0..3).prop_map(|m| toml::Value::Table(m.into_iter().collect())),
        ]
    })
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(300))]

    /// Every shipped scenario with any of its values replaced by anything TOML can hold: the
    /// loader, and what a run derives from a loaded scenario, give errors, never a panic.
    #[test]
    fn arbitrary_values_in_real_scenarios_never_panic_the_loader(pick in 0usize..1000, replacement in any_value(), extra in any_value()) {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
        let mut files: Vec<_> = std::fs::read_dir(&dir).unwrap().flatten().map(|e| e.path()).filter(|p| p.extension().is_some_and(|e| e == "toml")).collect();
        files.sort();
        let file = &files[pick % files.len()];
        let mut doc: toml::Value = toml::from_str(&std::fs::read_to_string(file).unwrap()).unwrap();
        let mut paths = Vec::new();
        leaves(&doc, String::new(), &mut paths);
        let path = &paths[(pick / files.len()) % paths.len()];
        set(&mut doc, &path.split('.').collect::<Vec<_>>(), replacement).expect("a leaf of the document itself");
        if let toml::Value::Table(t) = &mut doc {
            t.insert("unexpected".into(), extra);
        }
        let Ok(text) = toml::to_string(&doc) else { return Ok(()) };
        if let Ok(l) = parse(file, text.clone()) {
            let _ = l.legs();
            let _ = l.r0_m();
            let _ = l.target(None);
        }
        // And without the stray key, so that validation, not only the grammar, is reached.
        if let toml::Value::Table(t) = &mut doc {
            t.remove("unexpected");
        }
        if let Ok(text) = toml::to_string(&doc)
            && let Ok(l) = parse(file, text)
        {
            let _ = l.legs();
            let _ = l.r0_m();
            if l.scenario.run.is_some() {
                let _ = orchestrator::plan::fleet::fleet(&l, 1);
                let _ = orchestrator::plan::fleet::missions(&l);
            }
        }
    }
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(200))]

    /// Every shipped campaign with any of its values replaced by anything TOML can hold, and
    /// with any of its bytes changed: the campaign's loader (which loads the base scenario and
    /// checks every point's) gives errors, never a panic.
    #[test]
    fn arbitrary_values_and_bytes_in_real_campaigns_never_panic_the_loader(pick in 0usize..1000, replacement in any_value(), at in 0usize..10_000, byte in proptest::prelude::any::<u8>()) {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../campaigns");
        let mut files: Vec<_> = std::fs::read_dir(&dir).unwrap().flatten().map(|e| e.path()).filter(|p| p.extension().is_some_and(|e| e == "toml")).collect();
        files.sort();
        let file = &files[pick % files.len()];
        let text = std::fs::read_to_string(file).unwrap();
        let mut doc: toml::Value = toml::from_str(&text).unwrap();
        let mut paths = Vec::new();
        leaves(&doc, String::new(), &mut paths);
        let path = &paths[(pick / files.len()) % paths.len()];
        set(&mut doc, &path.split('.').collect::<Vec<_>>(), replacement).expect("a leaf of the document itself");
        if let Ok(edited) = toml::to_string(&doc) {
            let _ = swarm_campaign::file::parse(file, edited);
        }
        let mut bytes = text.into_bytes();
        let i = at % bytes.len();
        bytes[i] = byte;
        let _ = swarm_campaign::file::parse(file, String::from_utf8_lossy(&bytes).into_owned());
    }
}
