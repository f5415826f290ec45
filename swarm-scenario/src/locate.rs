//! Errors that name the file, the line and the field: where a dotted field path stands in a
//! scenario's text, and the check that no number anywhere is NaN or infinite.

use std::fmt;
use std::path::{Path, PathBuf};

/// A scenario error: where it is and what is wrong.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioError {
    pub file: PathBuf,
    pub line: Option<usize>,
    /// Dotted path of the field, `sweep.protocol.dt`; empty when the error is the whole file's.
    pub field: String,
    pub message: String,
}

impl fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file.display())?;
        if let Some(line) = self.line {
            write!(f, ":{line}")?;
        }
        if !self.field.is_empty() {
            write!(f, ": {}", self.field)?;
        }
        write!(f, ": {}", self.message)
    }
}

impl std::error::Error for ScenarioError {}

/// No number anywhere in a scenario may be `nan` or infinite: TOML allows them, and any one of
/// them, wherever it stands, would reach a model or a geometry routine as garbage. Checked on the
/// document itself, so that no field can be forgotten.
pub(crate) fn reject_non_finite(path: &Path, text: &str) -> Result<(), ScenarioError> {
    fn walk(value: &toml::Value, at: &mut Vec<String>) -> Option<(String, f64)> {
        match value {
            toml::Value::Float(f) if !f.is_finite() => Some((at.join("."), *f)),
            toml::Value::Array(items) => items.iter().enumerate().find_map(|(i, v)| {
                at.push(i.to_string());
                let found = walk(v, at);
                at.pop();
                found
            }),
            toml::Value::Table(t) => t.iter().find_map(|(k, v)| {
                at.push(k.clone());
                let found = walk(v, at);
                at.pop();
                found
            }),
            _ => None,
        }
    }
    let Ok(doc) = text.parse::<toml::Table>() else { return Ok(()) };
    match walk(&toml::Value::Table(doc), &mut Vec::new()) {
        None => Ok(()),
        Some((field, v)) => Err(ScenarioError { file: path.to_owned(), line: locate(text, &field), message: format!("must be a finite number, got {v}"), field }),
    }
}

pub(crate) fn line_of(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())].bytes().filter(|b| *b == b'\n').count() + 1
}

type Doc<'a> = toml::de::DeTable<'a>;

/// The line of a dotted field path (`sweep.protocol.dt`, `fleet.2.count`), or of the nearest
/// enclosing table that the file has.
pub(crate) fn locate(text: &str, field: &str) -> Option<usize> {
    let doc = Doc::parse(text).ok()?;
    let mut table: &Doc = doc.get_ref();
    let mut value: Option<&toml::de::DeValue> = None;
    let mut found: Option<usize> = None;
    for part in field.split('.') {
        if let Some(v) = value {
            match v {
                toml::de::DeValue::Table(t) => table = t,
                toml::de::DeValue::Array(items) => {
                    let item = part.parse::<usize>().ok().and_then(|i| items.get(i))?;
                    found = Some(item.span().start);
                    match item.get_ref() {
                        toml::de::DeValue::Table(t) => {
                            table = t;
                            value = None;
                            continue;
                        }
                        _ => break,
                    }
                }
                _ => break,
            }
        }
        let Some((key, v)) = table.iter().find(|(k, _)| k.get_ref().as_ref() == part) else { break };
        found = Some(key.span().start);
        value = Some(v.get_ref());
    }
    found.map(|offset| line_of(text, offset))
}

/// Every key of the document with its dotted path, key span and value span (tables' value spans
/// cover only their header).
fn entries(text: &str) -> Vec<(String, std::ops::Range<usize>, std::ops::Range<usize>)> {
    fn walk(table: &Doc, prefix: &str, out: &mut Vec<(String, std::ops::Range<usize>, std::ops::Range<usize>)>) {
        for (key, value) in table.iter() {
            let path = if prefix.is_empty() { key.get_ref().to_string() } else { format!("{prefix}.{}", key.get_ref()) };
            out.push((path.clone(), key.span(), value.span()));
            match value.get_ref() {
                toml::de::DeValue::Table(t) => walk(t, &path, out),
                toml::de::DeValue::Array(items) => {
                    for (i, item) in items.iter().enumerate() {
                        if let toml::de::DeValue::Table(t) = item.get_ref() {
                            walk(t, &format!("{path}.{i}"), out);
                        }
                    }
                }
                _ => {}
            }
        }
    }
    let mut out = Vec::new();
    if let Ok(doc) = Doc::parse(text) {
        walk(doc.get_ref(), "", &mut out);
    }
    out
}

/// The dotted path of the key at byte `offset`: the innermost whose key or value holds it, or else
/// the last key before it.
pub(crate) fn field_at(text: &str, offset: usize) -> String {
    let all = entries(text);
    let holding = all.iter().filter(|(_, k, v)| k.contains(&offset) || (v.start <= offset && offset < v.end)).min_by_key(|(_, k, v)| (v.end - v.start).min(k.end - k.start));
    if let Some((path, _, _)) = holding {
        return path.clone();
    }
    all.iter().filter(|(_, k, _)| k.start <= offset).max_by_key(|(_, k, _)| k.start).map(|(p, _, _)| p.clone()).unwrap_or_default()
}
