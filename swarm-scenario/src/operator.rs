//! `[[operator]]`: what the operator does during a run, at a simulated time. The same entries come
//! from three places: written by hand in a scenario, sent live with `orchestrator ctl`, and
//! replayed from a run's `operator.toml` (`orchestrator run FILE --replay-operator operator.toml`).
//!
//! ```toml
//! [[operator]]
//! at_s = 120.0
//! command = "hold"          # area, recall, hold, resume, stop, kill, restart, gps-outage, jam, partition
//!
//! [[operator]]
//! at_s = 300.0
//! command = "area"
//! area = { shape = "disk", radius_m = 15.0, center_m = [10.0, 0.0] }
//!
//! [[operator]]
//! at_s = 400.0
//! command = "gps-outage"
//! buoy = "b3"
//! seconds = 30.0
//! ```
//!
//! Mission commands (`area`, `recall`, `hold`, `resume`, `stop`) go out from the ground station
//! over the emulated radio, signed like any mission, so they can be lost, late or out of range.
//! Faults (`kill`, `gps-outage`, `jam`, `partition`) act on the world and the radio emulator.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::{AreaSection, ScenarioError};

/// How long a restarted buoy takes to boot and rejoin when the command does not say, simulated s.
pub const RESTART_BOOT_S: f64 = 10.0;

/// One operator command: at `at_s` (when sent live: the tick at which the ground station took it).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct OperatorEntry {
    /// Simulated time; the command takes effect at the first tick at or after it.
    #[serde(default)]
    pub at_s: f64,
    pub command: CommandKind,
    /// `area`: the new target area (an `[area]` table, local metres).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub area: Option<AreaSection>,
    /// `kill`, `restart`, `gps-outage`: the buoy (`b0`, `b1`, ...).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub buoy: Option<String>,
    /// `gps-outage`, `jam`, `partition`: how long, s; `restart`: its boot time.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub seconds: Option<f64>,
    /// `jam`: where and how far; default: everywhere (the whole site).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub center_m: Option<[f64; 2]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub radius_m: Option<f64>,
    /// `partition`: groups of radio nodes that cannot hear one another (`gs` is the station).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub groups: Option<Vec<Vec<String>>>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum CommandKind {
    /// A new target area, covered from now.
    Area,
    /// Every buoy back to its launch point.
    Recall,
    /// Every buoy holds station where the order finds it.
    Hold,
    /// Back to covering the area in force.
    Resume,
    /// Thrusters off.
    Stop,
    /// The buoy's agent process is killed.
    Kill,
    /// The buoy's agent process is killed and started again, with no memory, `seconds` later
    /// (its boot time; default [`RESTART_BOOT_S`]); it must rejoin the mission.
    Restart,
    /// The buoy's GPS receiver gives no fix for `seconds`.
    GpsOutage,
    /// The radio is jammed for `seconds`.
    Jam,
    /// The radio is split into `groups` for `seconds`.
    Partition,
}

impl CommandKind {
    pub fn name(self) -> &'static str {
        match self {
            CommandKind::Area => "area",
            CommandKind::Recall => "recall",
            CommandKind::Hold => "hold",
            CommandKind::Resume => "resume",
            CommandKind::Stop => "stop",
            CommandKind::Kill => "kill",
            CommandKind::Restart => "restart",
            CommandKind::GpsOutage => "gps-outage",
            CommandKind::Jam => "jam",
            CommandKind::Partition => "partition",
        }
    }

    /// Whether it travels as a mission from the ground station.
    pub fn is_mission(self) -> bool {
        matches!(self, CommandKind::Area | CommandKind::Recall | CommandKind::Hold | CommandKind::Resume | CommandKind::Stop)
    }
}

impl OperatorEntry {
    pub fn new(command: CommandKind) -> Self {
        Self { at_s: 0.0, command, area: None, buoy: None, seconds: None, center_m: None, radius_m: None, groups: None }
    }

    /// The entry in a line, for `/events` and the console: `gps-outage b3 30 s`.
    pub fn describe(&self) -> String {
        let mut out = self.command.name().to_owned();
        if let Some(b) = &self.buoy {
            out += &format!(" {b}");
        }
        if let Some(a) = &self.area {
            out += &format!(" {:?} at [{}, {}]", a.shape, a.center_m[0], a.center_m[1]).to_lowercase();
        }
        if let Some(g) = &self.groups {
            out += &format!(" {}", g.iter().map(|g| g.join(",")).collect::<Vec<_>>().join(" / "));
        }
        if let Some(s) = self.seconds {
            out += &format!(" {s} s");
        }
        out
    }

    /// What is wrong with its form, whatever the run, as (field, message): the fields its
    /// command needs and no others, every number finite and positive, a partition's groups
    /// non-empty and apart. (`orchestrator ctl` checks this before it sends: JSON has no NaN.)
    pub fn check_form(&self) -> Result<(), (&'static str, String)> {
        let needs = |field: &'static str, present: bool| if present { Ok(()) } else { Err((field, format!("{} needs {field}", self.command.name()))) };
        let refuses = |field: &'static str, present: bool| if present { Err((field, format!("does not apply to {}", self.command.name()))) } else { Ok(()) };
        let c = self.command;
        needs("area", self.area.is_some() || c != CommandKind::Area)?;
        refuses("area", self.area.is_some() && c != CommandKind::Area)?;
        let with_buoy = matches!(c, CommandKind::Kill | CommandKind::Restart | CommandKind::GpsOutage);
        needs("buoy", self.buoy.is_some() || !with_buoy)?;
        refuses("buoy", self.buoy.is_some() && !with_buoy)?;
        let timed = matches!(c, CommandKind::GpsOutage | CommandKind::Jam | CommandKind::Partition);
        needs("seconds", self.seconds.is_some() || !timed)?;
        refuses("seconds", self.seconds.is_some() && !timed && c != CommandKind::Restart)?;
        refuses("center_m", self.center_m.is_some() && c != CommandKind::Jam)?;
        refuses("radius_m", self.radius_m.is_some() && c != CommandKind::Jam)?;
        needs("groups", self.groups.is_some() || c != CommandKind::Partition)?;
        refuses("groups", self.groups.is_some() && c != CommandKind::Partition)?;
        if let Some(s) = self.seconds
            && !(s > 0.0 && s.is_finite())
        {
            return Err(("seconds", format!("must be a positive number of seconds, got {s}")));
        }
        if let Some(r) = self.radius_m
            && !(r > 0.0 && r.is_finite())
        {
            return Err(("radius_m", format!("must be positive, got {r}")));
        }
        if let Some(c) = self.center_m
            && !c.iter().all(|v| v.is_finite())
        {
            return Err(("center_m", format!("must be a finite point, got [{}, {}]", c[0], c[1])));
        }
        if let Some(groups) = &self.groups {
            if groups.len() < 2 {
                return Err(("groups", "a partition needs at least two groups".into()));
            }
            if let Some(k) = groups.iter().position(Vec::is_empty) {
                return Err(("groups", format!("group {} is empty: each group names at least one radio node", k + 1)));
            }
            let mut seen = std::collections::BTreeSet::new();
            if let Some(n) = groups.iter().flatten().find(|n| !seen.insert(n.as_str())) {
                return Err(("groups", format!("{n} is in two groups: a node is on one side of a partition")));
            }
        }
        Ok(())
    }

    /// What is wrong with it for a fleet of `buoys` and a run of `duration_s`, as (field,
    /// message): its form, then when it acts, for how long, and on whom.
    pub fn check(&self, buoys: usize, duration_s: f64) -> Result<(), (&'static str, String)> {
        if !(self.at_s >= 0.0 && self.at_s <= duration_s) {
            return Err(("at_s", format!("must be within the run, [0, {duration_s}] s, got {}", self.at_s)));
        }
        self.check_form()?;
        if let Some(s) = self.seconds
            && s > duration_s
        {
            return Err(("seconds", format!("must be at most the run's {duration_s} s, got {s}")));
        }
        let node_ok = |n: &str| n == "gs" || n.strip_prefix('b').and_then(|k| k.parse::<usize>().ok()).is_some_and(|k| k < buoys && n == format!("b{k}"));
        if let Some(b) = &self.buoy
            && (b == "gs" || !node_ok(b))
        {
            return Err(("buoy", format!("no buoy {b:?}: the fleet is b0 to b{}", buoys.saturating_sub(1))));
        }
        if let Some(n) = self.groups.iter().flatten().flatten().find(|n| !node_ok(n)) {
            return Err(("groups", format!("no radio node {n:?}: buoys are b0 to b{}, the ground station gs", buoys.saturating_sub(1))));
        }
        Ok(())
    }
}

/// An `operator.toml`: nothing but `[[operator]]` entries.
#[derive(Debug, Clone, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct OperatorFile {
    #[serde(default)]
    pub operator: Vec<OperatorEntry>,
}

/// The largest `operator.toml` read, bytes: what a run writes is less (a scenario's own entries
/// are within its 4 MiB of text, and a run takes no live command that would write past this or
/// past [`crate::MAX_OPERATOR_ENTRIES`] commands), so that whatever a run wrote replays.
pub const MAX_OPERATOR_BYTES: u64 = 256 << 20;

/// Reads an `operator.toml`; errors name the file, the line and the field.
pub fn load_file(path: &Path) -> Result<Vec<OperatorEntry>, ScenarioError> {
    let text = crate::read::read_text(path, "operator file", MAX_OPERATOR_BYTES)?;
    let file: OperatorFile = toml::from_str(&text).map_err(|e| {
        let span = e.span();
        ScenarioError {
            file: path.to_owned(),
            line: span.as_ref().map(|s| crate::locate::line_of(&text, s.start)),
            field: span.map(|s| crate::locate::field_at(&text, s.start)).unwrap_or_default(),
            message: e.message().trim().to_owned(),
        }
    })?;
    Ok(file.operator)
}

/// The header of a run's `operator.toml`.
pub fn file_header(scenario: &Path) -> String {
    format!(
        "# The operator's commands of a run of {}, as scenario entries: replay them with\n#   orchestrator run {} --replay-operator operator.toml\n# or paste them into the scenario.\n",
        scenario.display(),
        scenario.display()
    )
}

/// One entry as an `[[operator]]` table.
pub fn to_toml(entry: &OperatorEntry) -> String {
    let file = OperatorFile { operator: vec![entry.clone()] };
    toml::to_string(&file).unwrap_or_default()
}
