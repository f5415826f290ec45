//! Fields of a TOML document by dotted path (`radio.events.0.value`), as scenario errors name
//! them: every leaf's path, and setting one. For tools and tests that edit scenarios.

/// Every leaf of a TOML document, by dotted path.
pub fn leaves(value: &toml::Value, at: String, out: &mut Vec<String>) {
    match value {
        toml::Value::Table(t) => t.iter().for_each(|(k, v)| leaves(v, if at.is_empty() { k.clone() } else { format!("{at}.{k}") }, out)),
        toml::Value::Array(a) => a.iter().enumerate().for_each(|(i, v)| leaves(v, format!("{at}.{i}"), out)),
        _ => out.push(at),
    }
}

pub fn set(value: &mut toml::Value, path: &[&str], new: toml::Value) {
    match (value, path) {
        (v, []) => *v = new,
        (toml::Value::Table(t), [k, rest @ ..]) => {
            if let Some(v) = t.get_mut(*k) {
                set(v, rest, new)
            }
        }
        (toml::Value::Array(a), [i, rest @ ..]) => {
            if let Some(v) = i.parse::<usize>().ok().and_then(|i| a.get_mut(i)) {
                set(v, rest, new)
            }
        }
        _ => {}
    }
}
