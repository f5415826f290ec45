//! Fields of a TOML document by dotted path (`radio.events.0.value`), as scenario errors name
//! them: every leaf's path, and setting one (`--set`, a campaign's points, tests that edit
//! scenarios).

/// Every leaf of a TOML document, by dotted path.
pub fn leaves(value: &toml::Value, at: String, out: &mut Vec<String>) {
    match value {
        toml::Value::Table(t) => t.iter().for_each(|(k, v)| leaves(v, if at.is_empty() { k.clone() } else { format!("{at}.{k}") }, out)),
        toml::Value::Array(a) => a.iter().enumerate().for_each(|(i, v)| leaves(v, format!("{at}.{i}"), out)),
        _ => out.push(at),
    }
}

/// Sets `path` in `doc` to `new`, making the tables on the way that the document lacks; an
/// array's index must exist.
pub fn set(doc: &mut toml::Value, path: &[&str], new: toml::Value) -> Result<(), String> {
    let Some((first, rest)) = path.split_first() else {
        *doc = new;
        return Ok(());
    };
    match doc {
        toml::Value::Table(t) => {
            let next = t.entry(first.to_string()).or_insert_with(|| if rest.is_empty() { new.clone() } else { toml::Value::Table(toml::Table::new()) });
            set(next, rest, new)
        }
        toml::Value::Array(a) => {
            let len = a.len();
            let i: usize = first.parse().map_err(|_| format!("{first:?} is not an index: this is an array"))?;
            let next = a.get_mut(i).ok_or_else(|| format!("index {i} is past the array's end ({len} items)"))?;
            set(next, rest, new)
        }
        other => Err(format!("{first:?} is inside a {}, which has no fields", other.type_str())),
    }
}
