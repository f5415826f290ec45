//! A scenario as a run reads it: the file's text and values, the site it stands on, and what the
//! commands ask of it (its area over time, its fleet's placement over hosts, its keys).

use std::path::{Path, PathBuf};

use swarm_core::{AlphaLaw, Disk, PolygonArea, TargetSpec, Vec2};

use crate::locate::{field_at, line_of, locate, reject_non_finite};
use crate::{AreaSection, DEFAULT_ORIGIN, LOCAL_HOST, RunSection, Scenario, ScenarioError, Shape, SweepSection, nmea_bytes_per_s, operator, site, valid_host_key};

/// A scenario loaded from a file, with what its errors need to point at lines.
#[derive(Debug, Clone)]
pub struct Loaded {
    pub path: PathBuf,
    pub text: String,
    pub scenario: Scenario,
    /// The site file, when `[site] geojson` names one: its area, launch points and ground
    /// station are already in `scenario`.
    pub site: Option<site::Site>,
    /// Settings that are legal but will not do what they seem to say, each saying what the run
    /// will do instead (`file:line: field: ...`).
    pub warnings: Vec<String>,
}

impl Loaded {
    /// An error about `field` (a dotted path), located at its line when the file has it.
    pub fn error(&self, field: &str, message: impl Into<String>) -> ScenarioError {
        ScenarioError { file: self.path.clone(), line: locate(&self.text, field), field: field.to_owned(), message: message.into() }
    }

    /// The target area, with the law's omega replaced by `omega_override` when given.
    pub fn target(&self, omega_override: Option<f64>) -> Result<TargetSpec, ScenarioError> {
        self.area_target(self.area()?, "area", omega_override)
    }

    /// `[area]`, or the site file's area.
    pub fn area(&self) -> Result<&AreaSection, ScenarioError> {
        self.scenario.area.as_ref().ok_or_else(|| self.error("area", "a scenario needs an [area] table (or a site file with an area feature)"))
    }

    /// The datum of the local frame: the site file's, `[site]`'s, or [`DEFAULT_ORIGIN`].
    pub fn origin(&self) -> swarm_core::LatLon {
        match (&self.site, self.scenario.site.origin_lat_deg, self.scenario.site.origin_lon_deg) {
            (Some(site), _, _) => site.datum,
            (None, Some(lat_deg), Some(lon_deg)) => swarm_core::LatLon { lat_deg, lon_deg },
            _ => DEFAULT_ORIGIN,
        }
    }

    /// Where the ground station stands, m.
    pub fn ground_station_m(&self) -> [f64; 2] {
        self.scenario.radio.ground_station_m.unwrap_or_default()
    }

    /// The target area of an `[area]`-like table at dotted path `at`.
    pub(crate) fn area_target(&self, a: &AreaSection, at: &str, omega_override: Option<f64>) -> Result<TargetSpec, ScenarioError> {
        let field = |name: &str| format!("{at}.{name}");
        match a.shape {
            Shape::Peanut => {
                let r0_m = a.r0_m.ok_or_else(|| self.error(&field("r0_m"), "required for shape = \"peanut\""))?;
                let law = match (omega_override, a.omega_rad_per_s, a.alpha) {
                    (Some(omega), _, _) => AlphaLaw::Oscillating { omega_rad_per_s: omega },
                    (None, Some(omega), _) => AlphaLaw::Oscillating { omega_rad_per_s: omega },
                    (None, None, Some(alpha)) => AlphaLaw::Fixed { alpha },
                    (None, None, None) => AlphaLaw::Fixed { alpha: 0.0 },
                };
                Ok(TargetSpec::Peanut { r0_m, axis_rad: a.axis_deg.to_radians(), center_m: a.center_m, law })
            }
            Shape::Disk => {
                let radius_m = a.radius_m.ok_or_else(|| self.error(&field("radius_m"), "required for shape = \"disk\""))?;
                Disk::new(radius_m, a.center_m).map(TargetSpec::Disk).map_err(|e| self.error(&field("radius_m"), e.to_string()))
            }
            Shape::Polygon => {
                let vertices = a.vertices_m.as_ref().ok_or_else(|| self.error(&field("vertices_m"), "required for shape = \"polygon\""))?;
                PolygonArea::new(vertices.iter().map(|v| Vec2::new(v[0], v[1])).collect()).map(TargetSpec::Polygon).map_err(|e| self.error(&field("vertices_m"), e.to_string()))
            }
        }
    }

    /// The mission plan: `[area]` from `mission.start_s`, then each `[[mission.plan]]` leg from
    /// its `at_s`, as (start in simulated seconds, area).
    pub fn legs(&self) -> Result<Vec<(f64, TargetSpec)>, ScenarioError> {
        let mut legs = vec![(self.scenario.mission.start_s, self.target(None)?)];
        for (i, leg) in self.scenario.mission.plan.iter().enumerate() {
            legs.push((leg.at_s, self.area_target(&leg.area, &format!("mission.plan.{i}.area"), None)?));
        }
        Ok(legs)
    }

    /// The characteristic length of the area: `R0` for the peanut, the equal-area radius otherwise.
    pub fn r0_m(&self) -> Result<f64, ScenarioError> {
        Ok((self.target(None)?.surface_m2() / std::f64::consts::PI).sqrt())
    }

    pub fn sweep(&self) -> Result<&SweepSection, ScenarioError> {
        self.scenario.sweep.as_ref().ok_or_else(|| ScenarioError { file: self.path.clone(), line: None, field: "sweep".into(), message: "this command needs a [sweep] section".into() })
    }

    pub fn run_section(&self) -> Result<&RunSection, ScenarioError> {
        self.scenario.run.as_ref().ok_or_else(|| ScenarioError { file: self.path.clone(), line: None, field: "run".into(), message: "this command needs a [run] section".into() })
    }

    /// Simulated time 0 in UTC, as the scenario says (`run.start_utc`) or by default.
    pub fn start_utc(&self) -> Result<String, ScenarioError> {
        Ok(self.run_section()?.start_utc.clone().unwrap_or_else(|| crate::schema::DEFAULT_START_UTC.to_owned()))
    }

    /// Simulated time 0, ns since the Unix epoch (UTC).
    pub fn start_unix_ns(&self) -> Result<u64, ScenarioError> {
        let text = self.start_utc()?;
        crate::schema::parse_start_utc(&text).map_err(|message| ScenarioError { file: self.path.clone(), line: None, field: "run.start_utc".into(), message })
    }

    /// The end of the last partition in the radio's events, if any.
    pub fn last_heal_s(&self) -> Option<f64> {
        self.scenario.radio.events.iter().filter(|e| matches!(e, radio_model::Event::Partition { .. })).map(|e| e.window().1).reduce(f64::max)
    }

    /// Buoys in the fleet.
    pub fn fleet_size(&self) -> usize {
        self.scenario.fleet.iter().map(|f| f.count).sum()
    }

    /// Adds the entries of an `operator.toml` (`--replay-operator`), checked as the scenario's own;
    /// an error names `file` and the entry.
    pub fn add_operator(&mut self, entries: Vec<operator::OperatorEntry>, file: &Path) -> Result<(), ScenarioError> {
        let before = self.scenario.operator.len();
        self.scenario.operator.extend(entries);
        if let Err(mut e) = self.validate_operator() {
            if let Some(k) = e.field.strip_prefix("operator.").and_then(|rest| rest.split('.').next()).and_then(|k| k.parse::<usize>().ok())
                && k >= before
            {
                e.field = e.field.replacen(&format!("operator.{k}"), &format!("operator.{}", k - before), 1);
                e.file = file.to_owned();
                e.line = None;
            }
            return Err(e);
        }
        Ok(())
    }

    /// The operator's entries, in the order they take effect.
    pub fn operator_schedule(&self) -> Vec<operator::OperatorEntry> {
        let mut entries = self.scenario.operator.clone();
        entries.sort_by(|a, b| a.at_s.total_cmp(&b.at_s));
        entries
    }

    /// An `[area]`-like table's target area, checked as `[area]` is.
    pub fn target_of(&self, a: &AreaSection, at: &str) -> Result<TargetSpec, ScenarioError> {
        self.validate_area(a, at)?;
        self.area_target(a, at, None)
    }

    /// The hosts' key from `[hosts] key_file`, if it names one: read and checked, the error
    /// naming the file.
    pub fn host_key(&self) -> Result<Option<String>, ScenarioError> {
        let Some(file) = &self.scenario.hosts.key_file else { return Ok(None) };
        let path = self.path.parent().unwrap_or(Path::new("")).join(file);
        let text = std::fs::read_to_string(&path).map_err(|e| self.error("hosts.key_file", format!("cannot read {}: {e}", path.display())))?;
        let key = text.trim();
        if !valid_host_key(key) {
            return Err(self.error("hosts.key_file", format!("{} does not hold a key: 16 to 256 printable characters without spaces", path.display())));
        }
        Ok(Some(key.to_owned()))
    }

    /// The hosts of a run and each one's buoys (by index into the fleet): the orchestrator's own
    /// machine first, as `[hosts] buoys` says or in an even split in buoy order.
    pub fn placement(&self) -> Vec<(String, std::ops::Range<usize>)> {
        let h = &self.scenario.hosts;
        let names: Vec<String> = std::iter::once(LOCAL_HOST.to_owned()).chain(h.remote.iter().cloned()).collect();
        let n = self.fleet_size();
        let counts: Vec<usize> =
            if h.buoys.is_empty() { (0..names.len()).map(|k| n / names.len() + usize::from(k < n % names.len())).collect() } else { names.iter().map(|name| h.buoys[name]).collect() };
        let mut start = 0;
        names
            .into_iter()
            .zip(counts)
            .map(|(name, count)| {
                let range = start..start + count;
                start += count;
                (name, range)
            })
            .collect()
    }

    /// Whether the field build's NMEA line can carry the sentences at the scenario's rates
    /// (checked only when a run uses it: the lockstep build has no line).
    pub fn check_serial_line(&self) -> Result<(), ScenarioError> {
        let s = &self.scenario.serial;
        if let Some(run) = &self.scenario.run {
            let needed = nmea_bytes_per_s(self.scenario.world.gps.rate_hz, run.tick_hz) * swarm_core::serial::BITS_PER_BYTE;
            if needed > f64::from(s.nmea_baud) {
                return Err(self.error(
                    "serial.nmea_baud",
                    format!(
                        "{} baud cannot carry GGA and RMC at {} Hz and HDT at {} Hz ({needed:.0} bit/s at their longest): use a faster line or a lower rate",
                        s.nmea_baud, self.scenario.world.gps.rate_hz, run.tick_hz
                    ),
                ));
            }
        }
        Ok(())
    }
}

/// Reads, parses and validates a scenario file.
pub fn load(path: &Path) -> Result<Loaded, ScenarioError> {
    let text = crate::read::read_text(path, "scenario", crate::read::MAX_SCENARIO_BYTES)?;
    parse(path, text)
}

/// Parses and validates scenario text; `path` names it in errors.
pub fn parse(path: &Path, text: String) -> Result<Loaded, ScenarioError> {
    let scenario: Scenario = toml::from_str(&text).map_err(|e| {
        let span = e.span();
        ScenarioError {
            file: path.to_owned(),
            line: span.as_ref().map(|s| line_of(&text, s.start)),
            field: span.map(|s| field_at(&text, s.start)).unwrap_or_default(),
            message: e.message().trim().to_owned(),
        }
    })?;
    reject_non_finite(path, &text)?;
    let mut loaded = Loaded { path: path.to_owned(), text, scenario, site: None, warnings: Vec::new() };
    loaded.place_on_site()?;
    loaded.validate()?;
    loaded.warnings = loaded.warnings();
    Ok(loaded)
}

impl Loaded {
    /// With `[site] geojson`: loads the site file and puts its area, launch points and ground
    /// station into the scenario, refusing any the scenario also gives.
    fn place_on_site(&mut self) -> Result<(), ScenarioError> {
        let Some(geojson) = self.scenario.site.geojson.clone() else { return Ok(()) };
        for (field, given) in [("site.origin_lat_deg", self.scenario.site.origin_lat_deg.is_some()), ("site.origin_lon_deg", self.scenario.site.origin_lon_deg.is_some())] {
            if given {
                return Err(self.error(field, "the site file's datum is the origin: give one or the other"));
            }
        }
        let file = self.path.parent().unwrap_or(Path::new("")).join(&geojson);
        let site = site::load(&file)?;
        let in_file = format!("the site file {} gives it", file.display());
        match (&self.scenario.area, &site.area) {
            (Some(_), Some(_)) => return Err(self.error("area", format!("{in_file}: give one or the other"))),
            (None, Some(a)) => self.scenario.area = Some(a.clone()),
            _ => {}
        }
        match (self.scenario.radio.ground_station_m, site.ground_station_m) {
            (Some(_), Some(_)) => return Err(self.error("radio.ground_station_m", format!("{in_file}: give one or the other"))),
            (None, Some(g)) => self.scenario.radio.ground_station_m = Some(g),
            _ => {}
        }
        let names = site.launches.iter().map(|l| format!("{:?}", l.name)).collect::<Vec<_>>().join(", ");
        for i in 0..self.scenario.fleet.len() {
            let f = &self.scenario.fleet[i];
            let name = match (&f.launch, &f.positions_m, &f.launch_m, site.launches.as_slice()) {
                (Some(name), None, None, _) => name.clone(),
                (Some(_), _, _, _) => return Err(self.error(&format!("fleet.{i}.launch"), "give launch, launch_m or positions_m, only one")),
                (None, None, None, [only]) => only.name.clone(),
                _ => continue,
            };
            let launch = site.launch(&name).ok_or_else(|| {
                self.error(
                    &format!("fleet.{i}.launch"),
                    format!("the site file {} has no launch point {name:?}; it has {}", file.display(), if names.is_empty() { "none".into() } else { names.clone() }),
                )
            })?;
            let f = &mut self.scenario.fleet[i];
            f.launch_m = Some(launch.position_m);
            f.launch = None;
        }
        self.site = Some(site);
        Ok(())
    }
}
