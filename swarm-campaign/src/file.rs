//! A campaign file: a base scenario, axes of values for its fields by dotted path (as a grid or
//! zipped), seeds, and expectations over the whole. Checked as scenarios are: unknown keys,
//! wrong types and bad values are errors that name the file, the line and the field, and every
//! point's scenario is loaded with its settings before anything runs.

use std::path::{Path, PathBuf};

use serde::Deserialize;
use swarm_scenario::{Override, ScenarioError};

/// The most points a campaign may have: far beyond a cluster's day, and a typo's guard (`seeds`
/// of a million).
pub const MAX_POINTS: usize = 100_000;

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CampaignFile {
    pub campaign: Header,
    #[serde(default)]
    pub axis: Vec<Axis>,
    #[serde(default)]
    pub expect: Vec<Expectation>,
    #[serde(default)]
    pub slurm: SlurmSection,
}

/// `[campaign]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Header {
    pub name: String,
    /// The base scenario, relative to the campaign file.
    pub scenario: PathBuf,
    /// Each point runs once per seed (default: the scenario's own seed, once).
    #[serde(default)]
    pub seeds: Vec<u64>,
    #[serde(default)]
    pub combine: Combine,
    /// Every point stops at this simulated time (`orchestrator run --until`).
    pub until_s: Option<f64>,
    /// What each point's recording keeps (`orchestrator run --record`): default the scenario's.
    pub record: Option<String>,
    /// Tries after a point's first fails (default 1: retried once, then reported).
    #[serde(default = "one")]
    pub retries: u32,
}

fn one() -> u32 {
    1
}

/// How the axes make points.
#[derive(Debug, Clone, Copy, Default, Deserialize, PartialEq)]
#[serde(rename_all = "snake_case")]
pub enum Combine {
    /// Every combination of the axes' values, the first axis slowest.
    #[default]
    Grid,
    /// The axes' values side by side: the k-th point takes every axis's k-th value.
    Zip,
}

/// `[[axis]]`: a field of the scenario and the values it takes.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Axis {
    pub field: String,
    pub values: Vec<toml::Value>,
}

/// `[[expect]]`: over the whole campaign, a metric of the points' summaries within a bound in at
/// least a share of them; or, on a frequency axis, the fitted response's parameter in a range.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Expectation {
    /// A number of each point's `summary.json` (`p_c_mean`, `delivery_ratio`, `groundings`), or
    /// with `fit`, the metric whose response is fitted (`p_t` or `p_c`).
    pub metric: String,
    pub at_least: Option<f64>,
    pub at_most: Option<f64>,
    /// The share of points that must meet the bound (default 1: every one).
    #[serde(default = "all")]
    pub share: f64,
    /// A parameter of the response fitted over the frequency axis: `p0`, `pinf`, `omega_c`,
    /// `lambda`; then `at_least` and `at_most` bound it.
    pub fit: Option<String>,
}

fn all() -> f64 {
    1.0
}

/// `[slurm]`: what each point's task asks of the cluster.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SlurmSection {
    pub partition: Option<String>,
    /// CPUs a task: a run of a handful of buoys keeps two busy (its world, emulator, recorder
    /// and agents take turns in lockstep).
    #[serde(default = "two")]
    pub cpus_per_task: u32,
    #[serde(default = "mem_mb")]
    pub mem_mb: u64,
    /// A task's wall-time limit, Slurm's format (`HH:MM:SS`).
    #[serde(default = "time_limit")]
    pub time_limit: String,
    /// Tasks of the array running at once (`--array=...%N`).
    #[serde(default = "max_running")]
    pub max_running: u32,
}

impl Default for SlurmSection {
    fn default() -> Self {
        Self { partition: None, cpus_per_task: two(), mem_mb: mem_mb(), time_limit: time_limit(), max_running: max_running() }
    }
}

fn two() -> u32 {
    2
}
fn mem_mb() -> u64 {
    2048
}
fn time_limit() -> String {
    "01:00:00".into()
}
fn max_running() -> u32 {
    16
}

/// The numbers of a summary a campaign can judge and tabulate.
pub const METRICS: &[&str] =
    &["p_t_mean", "p_c_mean", "p_t_end", "p_c_end", "delivery_ratio", "beacon_delivery_ratio", "mean_latency_s", "agents_failed", "groundings", "batteries_empty", "sim_time_s", "wall_time_s"];

/// The response's parameters an expectation can bound.
pub const FIT_PARAMETERS: &[&str] = &["p0", "pinf", "omega_c", "lambda"];

/// One point of a campaign: its settings and its seed.
#[derive(Debug, Clone, PartialEq)]
pub struct Point {
    pub index: usize,
    pub settings: Vec<Override>,
    pub seed: u64,
}

impl Point {
    /// Its folder under the campaign's output: `points/0007`.
    pub fn dir(&self, out: &Path) -> PathBuf {
        out.join("points").join(format!("{:04}", self.index))
    }
}

/// A campaign read and checked: the file, its base scenario and its points.
#[derive(Debug, Clone)]
pub struct Campaign {
    pub path: PathBuf,
    pub text: String,
    pub file: CampaignFile,
    /// The base scenario, absolute.
    pub scenario: PathBuf,
    pub points: Vec<Point>,
}

impl Campaign {
    pub fn error(&self, field: &str, message: impl Into<String>) -> ScenarioError {
        ScenarioError { file: self.path.clone(), line: line_of(&self.text, field), field: field.to_owned(), message: message.into() }
    }

    /// The axis that is the area's frequency, if one is: its response is fitted.
    pub fn frequency_axis(&self) -> Option<usize> {
        self.file.axis.iter().position(|a| a.field.ends_with("omega_rad_per_s"))
    }
}

/// The line of a dotted field of the campaign file (`axis.1.values`), where it can be found:
/// the n-th `[[axis]]` header, then the key under it.
fn line_of(text: &str, field: &str) -> Option<usize> {
    let parts: Vec<&str> = field.split('.').collect();
    let (table, index, key) = match parts.as_slice() {
        [t, i, k, ..] if i.parse::<usize>().is_ok() => (*t, i.parse::<usize>().ok(), Some(*k)),
        [t, i] if i.parse::<usize>().is_ok() => (*t, i.parse::<usize>().ok(), None),
        [t, k, ..] => (*t, None, Some(*k)),
        [t] => (*t, None, None),
        [] => return None,
    };
    let lines: Vec<&str> = text.lines().collect();
    let header = |l: &str| l.trim() == format!("[[{table}]]") || l.trim() == format!("[{table}]");
    let starts: Vec<usize> = lines.iter().enumerate().filter(|(_, l)| header(l)).map(|(i, _)| i).collect();
    let start = *starts.get(index.unwrap_or(0))?;
    let Some(key) = key else { return Some(start + 1) };
    let end = lines.iter().enumerate().skip(start + 1).find(|(_, l)| l.trim_start().starts_with('[')).map_or(lines.len(), |(i, _)| i);
    (start + 1..end).find(|&i| lines[i].trim_start().starts_with(key) && lines[i][lines[i].find(key).unwrap_or(0) + key.len()..].trim_start().starts_with('=')).map(|i| i + 1).or(Some(start + 1))
}

/// Reads and checks a campaign file: its grammar, its axes, its expectations, and every point's
/// scenario with its settings.
pub fn load(path: &Path) -> Result<Campaign, ScenarioError> {
    let text = std::fs::read_to_string(path).map_err(|e| ScenarioError { file: path.to_owned(), line: None, field: String::new(), message: format!("cannot read the campaign file: {e}") })?;
    parse(path, text)
}

pub fn parse(path: &Path, text: String) -> Result<Campaign, ScenarioError> {
    let file: CampaignFile = toml::from_str(&text).map_err(|e| {
        let line = e.span().map(|s| text[..s.start].matches('\n').count() + 1);
        ScenarioError { file: path.to_owned(), line, field: String::new(), message: e.message().trim().to_owned() }
    })?;
    let given = path.parent().unwrap_or(Path::new("")).join(&file.campaign.scenario);
    let scenario = given.canonicalize().or_else(|_| std::path::absolute(&given)).unwrap_or(given);
    let mut c = Campaign { path: path.to_owned(), text, file, scenario, points: Vec::new() };
    check(&c)?;
    let base = swarm_scenario::load(&c.scenario).map_err(|e| c.error("campaign.scenario", e.to_string()))?;
    c.points = points(&c, &base)?;
    check_points(&c, &base)?;
    Ok(c)
}

fn check(c: &Campaign) -> Result<(), ScenarioError> {
    let f = &c.file;
    if f.campaign.name.is_empty() || !f.campaign.name.chars().all(|ch| ch.is_ascii_alphanumeric() || ch == '-' || ch == '_') {
        return Err(c.error("campaign.name", "a name of letters, digits, '-' and '_'"));
    }
    if let Some(u) = f.campaign.until_s
        && !(u > 0.0 && u.is_finite())
    {
        return Err(c.error("campaign.until_s", format!("a positive number of seconds, got {u}")));
    }
    if let Some(r) = &f.campaign.record
        && !["everything", "truth"].contains(&r.as_str())
    {
        return Err(c.error("campaign.record", format!("\"everything\" or \"truth\", got {r:?}")));
    }
    for (i, a) in f.axis.iter().enumerate() {
        if a.values.is_empty() {
            return Err(c.error(&format!("axis.{i}.values"), "an axis needs at least one value"));
        }
        if let Err(e) = format!("{}=0", a.field).parse::<Override>() {
            return Err(c.error(&format!("axis.{i}.field"), e));
        }
        if let Some(j) = f.axis[..i].iter().position(|b| b.field == a.field) {
            return Err(c.error(&format!("axis.{i}.field"), format!("{} is axis {j}'s field already", a.field)));
        }
    }
    if f.campaign.combine == Combine::Zip
        && let Some((i, a)) = f.axis.iter().enumerate().find(|(_, a)| a.values.len() != f.axis[0].values.len())
    {
        return Err(c.error(&format!("axis.{i}.values"), format!("zipped axes have as many values each: axis 0 has {}, this one {}", f.axis[0].values.len(), a.values.len())));
    }
    for (i, e) in f.expect.iter().enumerate() {
        check_expectation(c, i, e)?;
    }
    if f.slurm.cpus_per_task == 0 || f.slurm.max_running == 0 || f.slurm.mem_mb == 0 {
        return Err(c.error("slurm", "cpus_per_task, mem_mb and max_running are at least 1"));
    }
    Ok(())
}

fn check_expectation(c: &Campaign, i: usize, e: &Expectation) -> Result<(), ScenarioError> {
    let at = |k: &str| format!("expect.{i}.{k}");
    if e.at_least.is_none() && e.at_most.is_none() {
        return Err(c.error(&format!("expect.{i}"), "an expectation needs at_least, at_most or both"));
    }
    if !(0.0..=1.0).contains(&e.share) {
        return Err(c.error(&at("share"), format!("a share of the points, 0 to 1, got {}", e.share)));
    }
    match &e.fit {
        Some(p) => {
            if !FIT_PARAMETERS.contains(&p.as_str()) {
                return Err(c.error(&at("fit"), format!("one of {FIT_PARAMETERS:?}, got {p:?}")));
            }
            if !["p_t", "p_c"].contains(&e.metric.as_str()) {
                return Err(c.error(&at("metric"), format!("a response is fitted to p_t or p_c, got {:?}", e.metric)));
            }
            if c.frequency_axis().is_none() {
                return Err(c.error(&at("fit"), "a fitted response needs an axis of area.omega_rad_per_s"));
            }
        }
        None if !METRICS.contains(&e.metric.as_str()) => return Err(c.error(&at("metric"), format!("one of {METRICS:?}, got {:?}", e.metric))),
        None => {}
    }
    Ok(())
}

/// The points, in order: the axes' combinations (grid or zipped), each with every seed.
fn points(c: &Campaign, base: &swarm_scenario::Loaded) -> Result<Vec<Point>, ScenarioError> {
    let f = &c.file;
    let combos: Vec<Vec<Override>> = match f.campaign.combine {
        Combine::Zip => (0..f.axis.first().map_or(1, |a| a.values.len())).map(|k| f.axis.iter().map(|a| Override { field: a.field.clone(), value: a.values[k].clone() }).collect()).collect(),
        Combine::Grid => f
            .axis
            .iter()
            .fold(vec![Vec::new()], |acc, a| acc.iter().flat_map(|done| a.values.iter().map(move |v| [done.clone(), vec![Override { field: a.field.clone(), value: v.clone() }]].concat())).collect()),
    };
    let seeds: Vec<Option<u64>> = if f.campaign.seeds.is_empty() { vec![None] } else { f.campaign.seeds.iter().copied().map(Some).collect() };
    let total = combos.len().saturating_mul(seeds.len());
    if total > MAX_POINTS {
        return Err(c.error("axis", format!("{total} points: a campaign has at most {MAX_POINTS}")));
    }
    let base_seed = base.run_section().map(|r| r.seed).map_err(|e| c.error("campaign.scenario", e.to_string()))?;
    let mut out = Vec::with_capacity(total);
    for settings in combos {
        for seed in &seeds {
            out.push(Point { index: out.len(), settings: settings.clone(), seed: seed.unwrap_or(base_seed) });
        }
    }
    Ok(out)
}

/// Every distinct setting of the points loads as a scenario: an error names the axis value.
fn check_points(c: &Campaign, base: &swarm_scenario::Loaded) -> Result<(), ScenarioError> {
    let mut seen = std::collections::BTreeSet::new();
    for p in &c.points {
        let key: Vec<String> = p.settings.iter().map(ToString::to_string).collect();
        if !seen.insert(key) {
            continue;
        }
        if let Err(e) = base.with(&p.settings) {
            let axis = c.file.axis.iter().position(|a| a.field == e.field);
            let field = match axis {
                Some(i) => {
                    let value = &p.settings[i].value;
                    let k = c.file.axis[i].values.iter().position(|v| v == value).unwrap_or(0);
                    format!("axis.{i}.values.{k}")
                }
                None => "campaign.scenario".to_owned(),
            };
            return Err(ScenarioError { line: line_of(&c.text, &field), field, ..c.error("", e.to_string()) });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn campaign(body: &str) -> Result<Campaign, ScenarioError> {
        let dir = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
        parse(&dir.join("test-campaign.toml"), format!("[campaign]\nname = \"t\"\nscenario = \"quickstart.toml\"\n{body}"))
    }

    #[test]
    fn a_grid_makes_every_combination_with_every_seed_and_a_zip_walks_the_axes_together() {
        let c = campaign("seeds = [1, 2]\n[[axis]]\nfield = \"radio.loss\"\nvalues = [0.0, 0.1, 0.2]\n[[axis]]\nfield = \"radio.latency_s\"\nvalues = [0.1, 0.5]\n").unwrap();
        assert_eq!(c.points.len(), 3 * 2 * 2);
        let p = &c.points[5];
        assert_eq!((p.settings.iter().map(ToString::to_string).collect::<Vec<_>>(), p.seed), (vec!["radio.loss=0.1".to_owned(), "radio.latency_s=0.1".to_owned()], 2));
        let z = campaign("combine = \"zip\"\n[[axis]]\nfield = \"radio.loss\"\nvalues = [0.0, 0.1]\n[[axis]]\nfield = \"radio.latency_s\"\nvalues = [0.1, 0.5]\n").unwrap();
        assert_eq!(z.points.len(), 2);
        assert_eq!(z.points[1].settings.iter().map(ToString::to_string).collect::<Vec<_>>(), ["radio.loss=0.1", "radio.latency_s=0.5"]);
        // No axes and no seeds: the base scenario once, at its own seed.
        let one = campaign("").unwrap();
        assert_eq!(one.points.len(), 1);
        assert!(one.points[0].settings.is_empty());
    }

    #[test]
    fn bad_campaigns_name_the_line_and_field() {
        let e = campaign("[[axis]]\nfield = \"radio.loss\"\nvalues = [0.0, 1.5]\n").unwrap_err();
        assert_eq!((e.line, e.field.as_str()), (Some(6), "axis.0.values.1"));
        assert!(e.message.contains("radio.loss=1.5"), "{e}");
        let e = campaign("combine = \"zip\"\n[[axis]]\nfield = \"radio.loss\"\nvalues = [0.0]\n[[axis]]\nfield = \"radio.latency_s\"\nvalues = [0.1, 0.5]\n").unwrap_err();
        assert_eq!(e.field, "axis.1.values");
        assert_eq!(e.line, Some(10));
        let e = campaign("colour = 1\n").unwrap_err();
        assert!(e.message.contains("colour") && e.line == Some(4), "{e:?}");
        let e = campaign("[[expect]]\nmetric = \"p_c_mean\"\n").unwrap_err();
        assert!(e.message.contains("at_least"), "{e}");
        let e = campaign("[[expect]]\nmetric = \"pc\"\nat_least = 0.5\n").unwrap_err();
        assert_eq!(e.field, "expect.0.metric");
        let e = campaign("[[expect]]\nmetric = \"p_c\"\nfit = \"omega_c\"\nat_least = 0.5\n").unwrap_err();
        assert!(e.message.contains("omega_rad_per_s"), "{e}");
        let e = campaign("[[axis]]\nfield = \"radio.no_such\"\nvalues = [1]\n").unwrap_err();
        assert!(e.message.contains("no_such"), "{e}");
        let e = campaign("seeds = [1]\n[[axis]]\nfield = \"radio.loss\"\nvalues = []\n").unwrap_err();
        assert_eq!(e.field, "axis.0.values");
    }

    /// The defaults the docs give (docs/campaigns.md), and every rule of the file refused at its
    /// field and its line: the header is lines 1 to 3, the body from line 4.
    #[test]
    fn every_rule_is_checked_at_its_field_and_line() {
        let c = campaign("[[expect]]\nmetric = \"p_c_mean\"\nat_least = 0.1\n").unwrap();
        assert_eq!((c.file.campaign.retries, c.file.expect[0].share), (1, 1.0));
        let s = &c.file.slurm;
        assert_eq!((s.cpus_per_task, s.mem_mb, s.time_limit.as_str(), s.max_running, s.partition.as_deref()), (2, 2048, "01:00:00", 16, None));
        let at = |body: &str| campaign(body).map(|_| ()).map_err(|e| (e.field, e.line, e.message));
        let refused = |body: &str, field: &str, line: usize, says: &str| {
            let (f, l, m) = at(body).expect_err(body);
            assert_eq!((f.as_str(), l), (field, Some(line)), "{body}: {m}");
            assert!(m.contains(says), "{body}: {m}");
        };
        refused("until_s = 0.0\n", "campaign.until_s", 4, "positive");
        refused("seeds = [1]\nuntil_s = -1.0\n", "campaign.until_s", 5, "positive");
        refused("until_s = inf\n", "campaign.until_s", 4, "positive");
        refused("until_s=nan\n", "campaign.until_s", 4, "positive");
        refused("record = \"all\"\n", "campaign.record", 4, "\"everything\" or \"truth\"");
        // A key the line finder cannot see (quoted) is placed at its table's header.
        refused("\"until_s\" = 0.0\n", "campaign.until_s", 1, "positive");
        assert!(at("until_s = 5.0\nrecord = \"truth\"\n").is_ok());
        refused("[[axis]]\nfield = \"radio.loss\"\nvalues = [0.1]\n[[axis]]\nfield = \"radio.loss\"\nvalues = [0.2]\n", "axis.1.field", 8, "axis 0's field already");
        refused("[[axis]]\nfield = \"radio..loss\"\nvalues = [0.1]\n", "axis.0.field", 5, "");
        refused(
            "[[axis]]\nfield = \"radio.loss\"\nvalues = [0.1]\n[[axis]]\nfield = \"radio.latency_s\"\nvalues = [0.1, 0.2]\n[[axis]]\nfield = \"radio.range_m\"\nvalues = [50.0]\n"
                .replace("[[axis]]\nfield = \"radio.loss\"", "combine = \"zip\"\n[[axis]]\nfield = \"radio.loss\"")
                .as_str(),
            "axis.1.values",
            10,
            "as many values",
        );
        refused("[[expect]]\nmetric = \"p_c_mean\"\nat_least = 0.1\nshare = 1.5\n", "expect.0.share", 7, "0 to 1");
        refused("[[expect]]\nmetric = \"p_c_mean\"\nat_most = 0.9\nshare = -0.1\n", "expect.0.share", 7, "0 to 1");
        refused("[[expect]]\nmetric = \"p_c_mean\"\n", "expect.0", 4, "at_least, at_most");
        refused("[[expect]]\nmetric = \"p_c_mean\"\nat_least = 0.1\n[[expect]]\nmetric = \"p_t\"\nfit = \"omega_c\"\nat_least = 0.01\n", "expect.1.fit", 9, "needs an axis");
        refused("[[axis]]\nfield = \"area.omega_rad_per_s\"\nvalues = [0.01]\n[[expect]]\nmetric = \"p_t\"\nfit = \"cutoff\"\nat_least = 0.01\n", "expect.0.fit", 9, "one of");
        refused("[[expect]]\nmetric = \"p_t\"\nat_least = 0.1\n", "expect.0.metric", 5, "one of");
        assert!(at("[[axis]]\nfield = \"area.omega_rad_per_s\"\nvalues = [0.01, 0.02]\n[[expect]]\nmetric = \"p_t\"\nfit = \"omega_c\"\nat_least = 0.001\nshare = 0.0\n").is_ok());
        for key in ["cpus_per_task", "mem_mb", "max_running"] {
            refused(&format!("seeds = [1]\n[slurm]\n{key} = 0\n"), "slurm", 5, "at least 1");
        }
        let dir = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
        let e = parse(&dir.join("t.toml"), "[campaign]\nname = \"a b\"\nscenario = \"quickstart.toml\"\n".into()).unwrap_err();
        assert_eq!((e.field.as_str(), e.line), ("campaign.name", Some(2)), "{e}");
        assert!(parse(&dir.join("t.toml"), "[campaign]\nname = \"soak-matrix_2\"\nscenario = \"quickstart.toml\"\n".into()).is_ok());
        // The second of two tables is found as the second.
        refused("[[expect]]\nmetric = \"p_c_mean\"\nat_least = 0.1\n[[expect]]\nmetric = \"p_t_mean\"\n", "expect.1", 7, "at_least, at_most");
    }

    /// The most points a campaign may have, and one more.
    #[test]
    fn a_campaign_of_more_than_the_most_points_is_refused() {
        let seeds = |n: usize| format!("seeds = [{}]\n", (0..n).map(|k| k.to_string()).collect::<Vec<_>>().join(", "));
        assert_eq!(campaign(&seeds(MAX_POINTS)).unwrap().points.len(), MAX_POINTS);
        let e = campaign(&seeds(MAX_POINTS + 1)).unwrap_err();
        assert!(e.message.contains("100001 points"), "{e}");
    }
}
