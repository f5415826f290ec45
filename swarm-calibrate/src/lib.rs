//! `orchestrator calibrate`: the world's models fitted to logs from the water (field logs and
//! receivers' NMEA captures) or from the testbed itself (its recordings), read alike
//! ([`logs`]): what each fit needs of them is in [`fits`] and [`radio`]. It writes
//! `calibration.json` (every fitted scenario field by its dotted path, its value, 95% interval
//! and residual, or why it is undetermined), `fragment.toml` (the fitted fields alone), with a
//! scenario the scenario itself calibrated (`scenario.toml`), and `report.svg`.

pub mod compare;
pub mod fits;
mod gps;
mod hull;
pub mod logs;
mod nmea;
mod plot;
pub mod radio;
pub mod stats;

use std::path::{Path, PathBuf};

use anyhow::Context;
use serde::Serialize;
use swarm_scenario::Loaded;
use world_model::class::ClassParams;

use crate::fits::Fitted;

/// What `calibrate` is asked.
pub struct Request<'a> {
    pub logs: &'a [PathBuf],
    /// The scenario the logs were made under (the trial's plan): its site's origin, its fleet's
    /// classes, its radio's link budget.
    pub scenario: Option<&'a Loaded>,
    /// Still segments named by hand: (node or file, from s, to s).
    pub still: &'a [(String, f64, f64)],
}

#[derive(Serialize)]
pub struct Calibration {
    pub logs: Vec<String>,
    pub scenario: Option<String>,
    pub still_segments: Vec<String>,
    pub fitted: Vec<Fitted>,
    pub links: Vec<radio::LinkRow>,
    pub notes: Vec<String>,
}

impl Calibration {
    pub fn get(&self, field: &str) -> Option<&Fitted> {
        self.fitted.iter().find(|f| f.field == field)
    }

    /// The table a terminal shows.
    pub fn text(&self) -> String {
        let mut s = String::new();
        for f in &self.fitted {
            match f.interval {
                Some(i) => s += &format!("  {:<36} {:>10.4}   95%: {:.4} to {:.4}   ({} estimates)\n", f.field, i.value, i.lo, i.hi, f.estimates),
                None => s += &format!("  {:<36} undetermined: {}\n", f.field, f.how),
            }
        }
        for n in &self.notes {
            s += &format!("  note: {n}\n");
        }
        s
    }
}

/// Fits every model the logs can tell.
pub fn calibrate(req: &Request) -> anyhow::Result<(Calibration, plot::Curves)> {
    let origin = req.scenario.map(Loaded::origin);
    let logs = logs::read(req.logs, origin)?;
    if let Some(s) = req.scenario {
        logs::check_scenario(&logs, s)?;
    }
    for (node, _, _) in req.still {
        anyhow::ensure!(
            logs.tracks.iter().any(|t| t.node == *node || t.source.ends_with(node.as_str())),
            "--still {node}: no log has a buoy or file of that name (logs of {})",
            logs.tracks.iter().map(|t| t.source.as_str()).collect::<Vec<_>>().join(", ")
        );
    }
    let segments = fits::still_segments(&logs, req.still);
    let waves = req.scenario.and_then(sea_of);
    let still = fits::still(&segments, waves.as_ref());
    let mut fitted = still.fitted;
    let mut notes = logs.notes.clone();
    if let Some(w) = &waves {
        let swing = w.config.fix_structure_m2(world_model::hull::ORBITAL_DEPTH_M, w.antenna_m, &[1e6])[0].sqrt();
        notes.push(format!(
            "the scenario's sea (Hs {:.2} m, Tp {:.2} s, towards {:.0} degrees): its swing of the fixes ({swing:.3} m RMS along it) is taken out of the GPS's fit and its drift of a free hull ({:.4} m/s) out of the current's; the calibrated scenario keeps the sea",
            w.config.hs_m,
            w.config.tp_s,
            w.config.towards_deg,
            w.config.hull_drift_mps(world_model::hull::ORBITAL_DEPTH_M)
        ));
    }
    let mut links = Vec::new();
    let mut radio_plot = (Vec::new(), Vec::new());
    match req.scenario {
        Some(s) => {
            let entries: Vec<(usize, ClassParams)> = s.scenario.fleet.iter().map(|e| (e.count, ClassParams::of(e.class))).collect();
            let entry_of = |node: &str| {
                let id: usize = node.strip_prefix('b')?.parse().ok()?;
                let mut end = 0;
                entries.iter().position(|(count, _)| {
                    end += count;
                    id < end
                })
            };
            fitted.extend(fits::battery(&logs, &entries, &entry_of));
            // The water the hull moves in: the still segments' drift, if they tell it.
            let drift = |axis: usize| fitted.iter().find(|f| f.field == format!("world.current.drift_mps.{axis}")).and_then(|f| f.interval).map(|i| i.value);
            // The sea's drift is the water's too, for the hull (its mean over the waves).
            let stokes = waves.as_ref().map_or(swarm_core::Vec2::zeros(), |w| {
                let a = w.config.towards_deg.to_radians();
                swarm_core::Vec2::new(a.cos(), a.sin()) * w.config.hull_drift_mps(world_model::hull::ORBITAL_DEPTH_M)
            });
            let water = drift(0).zip(drift(1)).map(|(x, y)| swarm_core::Vec2::new(x, y) + stokes);
            fitted.extend(hull::fit(&logs, &entries, &entry_of, water));
            // Between buoys, as the logs heard them: no station range, relays or scripted events.
            let config = radio_model::LinkConfig { station_range_m: None, relay_hops: 0, events: Vec::new(), ..s.scenario.radio.link_config() };
            let heard = fits::distances(&logs);
            let fit = radio::fit(&heard, &config, logs.beacon_bytes.unwrap_or(100) as usize);
            fitted.extend(fit.fitted);
            links = fit.links;
            radio_plot = (fit.bins, fit.curve);
        }
        None => notes.push("no --scenario: the battery and the radio are not fitted (the fleet's classes and the link budget come from it)".into()),
    }
    let calibration = Calibration {
        logs: req.logs.iter().map(|p| p.display().to_string()).collect(),
        scenario: req.scenario.map(|s| s.path.display().to_string()),
        still_segments: segments.iter().map(|s| format!("{} {:.1} to {:.1} s", s.track.source, s.from_s, s.to_s)).collect(),
        fitted,
        links,
        notes,
    };
    Ok((calibration, plot::Curves { gps: still.curves, radio_bins: radio_plot.0, radio_curve: radio_plot.1 }))
}

/// The scenario's sea, if it has one: what the still buoys' fixes rode.
fn sea_of(scenario: &Loaded) -> Option<gps::Waves> {
    let w = &scenario.scenario.world;
    let config = w.waves.config(&w.wind);
    let class = ClassParams::of(scenario.scenario.fleet.first()?.class);
    let tick_s = scenario.scenario.run.as_ref().map_or(0.1, |r| 1.0 / r.tick_hz);
    (config.hs_m > 0.0).then_some(gps::Waves { config, class, antenna_m: w.gps.antenna_height_m, tick_s })
}

/// Writes `calibration.json`, `fragment.toml`, the calibrated `scenario.toml` (with a scenario)
/// and `report.svg` to `out`.
pub fn write(out: &Path, calibration: &Calibration, curves: &plot::Curves, scenario: Option<&Loaded>) -> anyhow::Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    std::fs::write(out.join("calibration.json"), serde_json::to_string_pretty(calibration)?)?;
    let mut fragment = toml::Value::Table(Default::default());
    for f in &calibration.fitted {
        if let Some(i) = f.interval {
            insert(&mut fragment, &f.field, i.value);
        }
    }
    let header = format!("# Fitted by `orchestrator calibrate` from {}: each value's 95% interval and residual\n# are in calibration.json.\n", calibration.logs.join(", "));
    std::fs::write(out.join("fragment.toml"), format!("{header}{}", toml::to_string_pretty(&fragment)?))?;
    if let Some(s) = scenario {
        let mut doc: toml::Value = toml::from_str(&s.text).with_context(|| format!("{}", s.path.display()))?;
        for f in &calibration.fitted {
            if let Some(i) = f.interval {
                insert(&mut doc, &f.field, i.value);
            }
        }
        // A site file named relative to the original is named absolutely, so that it is found from
        // the new file's place.
        if let Some(site) = doc.get_mut("site").and_then(|t| t.get_mut("geojson"))
            && let Some(relative) = site.as_str().map(Path::new).filter(|p| p.is_relative())
        {
            let base = s.path.parent().unwrap_or(Path::new("."));
            let absolute = std::fs::canonicalize(base.join(relative)).with_context(|| format!("the site file {} of {}", relative.display(), s.path.display()))?;
            *site = toml::Value::String(absolute.display().to_string());
        }
        let text = format!("# {} calibrated by `orchestrator calibrate` (fragment.toml); comments of the original are not kept.\n{}", s.path.display(), toml::to_string_pretty(&doc)?);
        let path = out.join("scenario.toml");
        // It must load as a scenario, from where it is written.
        swarm_scenario::parse(&path, text.clone()).map_err(|e| anyhow::anyhow!("the calibrated scenario does not load: {e}"))?;
        std::fs::write(&path, text)?;
    }
    plot::draw(&out.join("report.svg"), calibration, curves)
}

/// Sets a dotted path (`world.gps.noise_m`, `fleet.0.battery_wh`, `world.current.drift_mps.1`),
/// making the tables and arrays on its way.
pub fn insert(doc: &mut toml::Value, path: &str, value: f64) {
    let mut at = doc;
    for part in path.split('.') {
        at = match part.parse::<usize>() {
            Ok(i) => {
                if !at.is_array() {
                    *at = toml::Value::Array(Vec::new());
                }
                let a = at.as_array_mut().expect("an array");
                while a.len() <= i {
                    a.push(toml::Value::Float(0.0));
                }
                &mut a[i]
            }
            Err(_) => {
                if !at.is_table() {
                    *at = toml::Value::Table(Default::default());
                }
                at.as_table_mut().expect("a table").entry(part).or_insert(toml::Value::Table(Default::default()))
            }
        };
    }
    *at = toml::Value::Float(value);
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_dotted_path_makes_its_tables_and_arrays() {
        let mut doc: toml::Value = toml::from_str("[world.gps]\nrate_hz = 1.0\n[[fleet]]\nclass = \"v1\"\n").unwrap();
        super::insert(&mut doc, "world.gps.noise_m", 1.5);
        super::insert(&mut doc, "world.current.drift_mps.1", -0.02);
        super::insert(&mut doc, "fleet.0.battery_wh", 70.0);
        assert_eq!(doc["world"]["gps"]["rate_hz"].as_float(), Some(1.0));
        assert_eq!(doc["world"]["gps"]["noise_m"].as_float(), Some(1.5));
        assert_eq!(doc["world"]["current"]["drift_mps"].as_array().unwrap().len(), 2);
        assert_eq!(doc["fleet"][0]["battery_wh"].as_float(), Some(70.0));
        assert_eq!(doc["fleet"][0]["class"].as_str(), Some("v1"));
    }
}
