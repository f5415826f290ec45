//! A scenario with some of its fields set otherwise, by dotted path (`radio.loss=0.1`,
//! `fleet.0.count=12`, `world.waves.hs_m=0.3`): what `orchestrator run --set` and a campaign's
//! points run. The base file is checked first, so that its own errors name its lines; then the
//! fields are set on its document and the whole is checked again, an error then naming the
//! setting that made it.

use std::fmt;
use std::path::Path;

use crate::paths::set;
use crate::{Loaded, ScenarioError};

/// One field set: its dotted path and its value.
#[derive(Debug, Clone, PartialEq)]
pub struct Override {
    pub field: String,
    pub value: toml::Value,
}

impl fmt::Display for Override {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}={}", self.field, inline(&self.value))
    }
}

/// A value as TOML writes it inline (`0.1`, `"peanut"`, `[1.0, 2.0]`).
pub fn inline(v: &toml::Value) -> String {
    let mut t = toml::Table::new();
    t.insert("v".into(), v.clone());
    toml::to_string(&t).map(|s| s.trim().trim_start_matches("v = ").to_owned()).unwrap_or_default()
}

impl std::str::FromStr for Override {
    type Err = String;

    /// `FIELD=VALUE`, the value as TOML (`0.1`, `true`, `[1, 2]`, `"disk"`), else a bare string.
    fn from_str(s: &str) -> Result<Self, String> {
        let (field, value) = s.split_once('=').ok_or_else(|| format!("{s:?}: a setting is FIELD=VALUE (radio.loss=0.1)"))?;
        let field = field.trim();
        if field.is_empty() || field.split('.').any(str::is_empty) {
            return Err(format!("{s:?}: the field is a dotted path, such as radio.loss"));
        }
        let value = value.trim();
        let parsed = toml::from_str::<toml::Table>(&format!("v = {value}")).ok().and_then(|mut t| t.remove("v"));
        Ok(Self { field: field.to_owned(), value: parsed.unwrap_or_else(|| toml::Value::String(value.to_owned())) })
    }
}

/// Reads and checks `path`, then the scenario with `overrides` set.
pub fn load_with(path: &Path, overrides: &[Override]) -> Result<Loaded, ScenarioError> {
    crate::load(path)?.with(overrides)
}

impl Loaded {
    /// This scenario (checked already) with `overrides` set on its document, checked again: an
    /// error then names the setting that made it.
    pub fn with(&self, overrides: &[Override]) -> Result<Loaded, ScenarioError> {
        if overrides.is_empty() {
            return Ok(self.clone());
        }
        let path = &self.path;
        let mut doc: toml::Value = toml::from_str(&self.text).map_err(|e| self.error("", e.to_string()))?;
        let told = overrides.iter().map(ToString::to_string).collect::<Vec<_>>().join(" ");
        let error = |field: &str, message: String| ScenarioError { file: path.clone(), line: None, field: field.to_owned(), message: format!("{message} (with {told})") };
        for o in overrides {
            let parts: Vec<&str> = o.field.split('.').collect();
            set(&mut doc, &parts, o.value.clone()).map_err(|m| error(&o.field, m))?;
        }
        let text = format!("# {} with {told}\n{}", path.display(), toml::to_string(&doc).map_err(|e| error("", e.to_string()))?);
        crate::parse(path, text).map_err(|e| error(&e.field, e.message))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn o(s: &str) -> Override {
        s.parse().unwrap()
    }

    #[test]
    fn a_setting_reads_its_value_as_toml_else_as_a_string() {
        assert_eq!(o("radio.loss=0.1").value, toml::Value::Float(0.1));
        assert_eq!(o("fleet.0.count = 12").value, toml::Value::Integer(12));
        assert_eq!(o("area.shape=disk").value, toml::Value::String("disk".into()));
        assert_eq!(o("area.center_m=[1.0, 2.0]").value, toml::Value::Array(vec![1.0.into(), 2.0.into()]));
        assert_eq!(o("radio.loss=0.1").to_string(), "radio.loss=0.1");
        for bad in ["radio.loss", "=1", "radio..loss=1", ".x=1"] {
            assert!(bad.parse::<Override>().is_err(), "{bad}");
        }
    }

    #[test]
    fn setting_makes_missing_tables_and_refuses_what_is_not_there() {
        let mut doc: toml::Value = toml::from_str("[radio]\nloss = 0.0\n[[fleet]]\ncount = 3\n").unwrap();
        set(&mut doc, &["radio", "loss"], 0.5.into()).unwrap();
        set(&mut doc, &["world", "waves", "hs_m"], 0.3.into()).unwrap();
        set(&mut doc, &["fleet", "0", "count"], 7.into()).unwrap();
        assert_eq!(doc["radio"]["loss"].as_float(), Some(0.5));
        assert_eq!(doc["world"]["waves"]["hs_m"].as_float(), Some(0.3));
        assert_eq!(doc["fleet"][0]["count"].as_integer(), Some(7));
        assert!(set(&mut doc, &["fleet", "1", "count"], 1.into()).unwrap_err().contains("past the array's end"));
        assert!(set(&mut doc, &["fleet", "x"], 1.into()).unwrap_err().contains("not an index"));
        assert!(set(&mut doc, &["radio", "loss", "x"], 1.into()).unwrap_err().contains("has no fields"));
    }

    #[test]
    fn a_scenario_with_settings_runs_them_and_an_error_names_the_setting() {
        let base = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios/quickstart.toml");
        let plain = crate::load(&base).unwrap();
        let set = load_with(&base, &[o("radio.loss=0.25"), o("fleet.0.count=4")]).unwrap();
        assert_eq!(set.scenario.radio.loss, 0.25);
        assert_ne!(plain.scenario.radio.loss, 0.25);
        assert_eq!(set.scenario.fleet[0].count, 4);
        assert!(set.text.contains("with radio.loss=0.25 fleet.0.count=4"));
        let e = load_with(&base, &[o("radio.loss=1.5")]).unwrap_err();
        assert_eq!(e.field, "radio.loss");
        assert!(e.message.contains("with radio.loss=1.5"), "{e}");
        let e = load_with(&base, &[o("radio.no_such_field=1")]).unwrap_err();
        assert!(e.to_string().contains("no_such_field") && e.message.contains("(with radio.no_such_field=1)"), "{e}");
    }
}
