//! `orchestrator preflight`: before anyone drives to the water, whether a scenario's fleet will
//! work on its site. Each check is a figure from the testbed's own models against a limit:
//!
//! - **on water**: every buoy's start, and the target area's boundary over the whole mission
//!   (sampled in time and along every edge), lie on the site's water, with no island inside;
//! - **endurance**, per fleet entry: the energy of the transit from launch to the area at `v0`,
//!   then of holding the area for the rest of the mission, against the battery (hull drag,
//!   thruster power and base load of `world-model`, the agent's own thrust allocation);
//! - **transit**: how long each launch point's buoys take to reach the area;
//! - **radio**: the farthest any buoy will be from the ground station (its start, any point of
//!   the area at any time) against the distance at which the radio model delivers 90% of the
//!   ground station's missions.
//!
//! It writes `preflight.svg` (the site, area, launch points, ground station and that range) and
//! `preflight.json`, and exits non-zero when any check fails.

use std::fmt::Write as _;
use std::path::Path;

use plotters::prelude::*;
use serde::Serialize;
use swarm_core::{Area, Vec2};

use swarm_scenario::Loaded;

/// The delivery ratio the ground station's link must reach.
pub const LINK_DELIVERY: f64 = 0.9;
/// Energy left at the mission's end below which the endurance check warns, as a fraction of the
/// battery.
pub const ENERGY_MARGIN: f64 = 0.2;
/// Times the area is sampled at over the mission, and points along its boundary.
const AREA_TIMES: usize = 48;
const BOUNDARY_POINTS: usize = 240;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    Ok,
    Warning,
    Fail,
}

#[derive(Debug, Clone, Serialize)]
pub struct Check {
    pub name: String,
    pub verdict: Verdict,
    pub detail: String,
}

#[derive(Debug, Clone, Serialize)]
pub struct Endurance {
    pub fleet_entry: usize,
    pub class: String,
    pub buoys: usize,
    pub battery_wh: f64,
    /// The simulated window of the duty rehearsal, s, and the energy the entry's hungriest buoy
    /// drew over it, Wh.
    pub window_s: f64,
    pub energy_window_wh: f64,
    /// Its power over the window's second half, once on station, W.
    pub station_power_w: f64,
    pub mission_s: f64,
    /// The whole mission's energy: the window's, and the rest at the station power, Wh.
    pub energy_wh: f64,
    /// How long a full battery lasts at the station power, s.
    pub endurance_on_station_s: f64,
    /// The farthest buoy's distance from launch to the area's centre, m; when the last was
    /// first inside the area, s after the mission's start (null: not within the window).
    pub transit_m: f64,
    pub arrived_s: Option<f64>,
    /// When the first of the entry's batteries ran out in the rehearsal, s after the mission's
    /// start (null: none did within the window).
    pub battery_empty_s: Option<f64>,
}

#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub scenario: String,
    pub site: Option<String>,
    pub checks: Vec<Check>,
    pub endurance: Vec<Endurance>,
    /// The farthest a buoy will be from the ground station, and where.
    pub worst_link_m: f64,
    pub worst_link_at: String,
    /// Where the radio model delivers [`LINK_DELIVERY`] of the missions; null: everywhere.
    pub link_range_m: Option<f64>,
    pub mission_bytes: usize,
    pub passed: bool,
}

/// The area's boundary at time `t_s`, with points at most 2 m apart along every edge.
fn dense_boundary(area: &Area) -> Vec<Vec2> {
    let ring = area.boundary(BOUNDARY_POINTS);
    let mut out = Vec::with_capacity(ring.len());
    for (k, a) in ring.iter().enumerate() {
        let b = ring[(k + 1) % ring.len()];
        let steps = ((b - a).norm() / 2.0).ceil().max(1.0) as usize;
        out.extend((0..steps).map(|s| a + (b - a) * (s as f64 / steps as f64)));
    }
    out
}

/// Buoy-ticks the duty rehearsal simulates at most: its window shrinks for large fleets.
const REHEARSAL_BUOY_TICKS: f64 = 4.0e6;
/// The longest window the duty rehearsal simulates, s; a longer mission's remainder is
/// extrapolated at the power of the window's second half.
const REHEARSAL_MAX_S: f64 = 1800.0;

/// What the duty rehearsal measured of one buoy.
#[derive(Debug, Clone, Copy, Default)]
struct Duty {
    /// Energy drawn over the window, and over its second half, Wh.
    energy_wh: f64,
    second_half_wh: f64,
    /// When it first stood inside the area, s from the mission's start.
    arrived_s: Option<f64>,
    grounded: bool,
    /// When its battery ran out, s from the mission's start.
    emptied_s: Option<f64>,
}

/// The fleet in one process, as it will work: the world's models (GPS, compass, wind, current,
/// hull, battery, shore) and each buoy's own behaviour (`buoy_behaviour::buoy::Buoy`: the control law and
/// the speed controller), every beacon heard within `beacon_range_m` at once, each leg of the
/// mission delivered as it starts. Measures each buoy's energy from the battery model over the
/// first `window_s` of the mission.
fn rehearse(scenario: &Loaded, window_s: f64, beacon_range_m: Option<f64>) -> anyhow::Result<Vec<Duty>> {
    let s = &scenario.scenario;
    let run = scenario.run_section()?;
    let (buoys, speeds) = crate::plan::fleet::fleet(scenario, run.seed);
    let ipc = swarm_link::IpcSettings::unused(1);
    let start_s = s.mission.start_s;
    let mut world = world::World::new(crate::plan::configs::world_config(scenario, ipc.clone(), run.seed, start_s + window_s, buoys.clone()));
    // Each buoy as its configuration file makes it; the missions are handed over as each leg
    // starts, so none is ever stale.
    let secrets = crate::plan::secrets::Secrets::generate(&s.security, std::iter::empty())?;
    let mut agents: Vec<buoy_behaviour::buoy::Buoy> = buoys
        .iter()
        .zip(&speeds)
        .map(|(b, v0)| {
            let config = crate::plan::configs::agent_config(b, *v0, Path::new(""), crate::plan::configs::iceoryx2_hardware(&b.node, &ipc), scenario, &secrets);
            buoy_behaviour::buoy::Buoy::new(buoy_behaviour::buoy::BuoyParams { mission_max_age_s: f64::INFINITY, ..config.buoy_params() })
        })
        .collect();
    let missions = crate::plan::fleet::missions(scenario)?;
    let mut next_leg = 0;
    let mut duty = vec![Duty::default(); buoys.len()];
    let full_wh: Vec<f64> = buoys.iter().map(|b| b.params.battery.capacity_wh).collect();
    let mut half_mark = vec![None; buoys.len()];
    let mut beacons: Vec<swarm_core::wire::Beacon> = Vec::new();
    let end_tick = ((start_s + window_s) * run.tick_hz).round() as u64;
    while world.tick() <= end_tick {
        let now = world.now();
        let t_s = swarm_core::wire::secs(now);
        let mut leg = None;
        if next_leg < missions.len() && now >= missions[next_leg].start_ns {
            let mut m = missions[next_leg].clone();
            m.issued_ns = now;
            leg = Some(m);
            next_leg += 1;
        }
        let positions: Vec<Vec2> = world.hulls().iter().map(|h| h.position).collect();
        let mut sent = Vec::new();
        let mut commands = Vec::with_capacity(agents.len());
        for (i, a) in agents.iter_mut().enumerate() {
            let sensors = world.sense(i);
            let mut inbox: Vec<buoy_behaviour::buoy::Incoming> = leg.iter().cloned().map(buoy_behaviour::buoy::Incoming::Mission).collect();
            inbox.extend(
                beacons
                    .iter()
                    .filter(|b| b.id as usize != i && beacon_range_m.is_none_or(|r| (positions[b.id as usize] - positions[i]).norm() <= r))
                    .cloned()
                    .map(buoy_behaviour::buoy::Incoming::Beacon),
            );
            let out = a.cycle(buoy_behaviour::buoy::CycleInput { t_ns: now, gps: sensors.gps, heading_rad: sensors.heading_rad }, inbox);
            sent.extend(out.beacon);
            commands.push(Some(out.thrusters));
            let used_wh = (1.0 - sensors.battery_fraction) * full_wh[i];
            duty[i].energy_wh = used_wh;
            if t_s >= start_s + window_s / 2.0 && half_mark[i].is_none() {
                half_mark[i] = Some(used_wh);
            }
            duty[i].second_half_wh = used_wh - half_mark[i].unwrap_or(used_wh);
            if duty[i].arrived_s.is_none()
                && t_s >= start_s
                && let Some(m) = a.mission()
                && m.target.at(t_s - swarm_core::wire::secs(m.start_ns)).contains(positions[i])
            {
                duty[i].arrived_s = Some(t_s - start_s);
            }
            duty[i].grounded |= world.disturbance(i).grounded;
            if world.disturbance(i).battery_empty && duty[i].emptied_s.is_none() {
                duty[i].emptied_s = Some(t_s - start_s);
            }
        }
        beacons = sent;
        world.advance(&commands).map_err(|e| anyhow::anyhow!("the rehearsal's world: {e}"))?;
    }
    Ok(duty)
}

/// Checks the scenario's plan against its site, its fleet's batteries and its radio: each
/// check's verdict and what it found.
pub fn check(scenario: &Loaded) -> anyhow::Result<Report> {
    let s = &scenario.scenario;
    let run = scenario.run_section()?;
    let (buoys, speeds) = crate::plan::fleet::fleet(scenario, run.seed);
    let legs = scenario.legs()?;
    let mission_s = run.duration_s - s.mission.start_s.min(run.duration_s);
    let water = scenario.site.as_ref().map(|site| &site.water);
    // The area over the mission: every leg, sampled in time.
    let leg_at = |t: f64| legs.iter().rev().find(|(start, _)| *start <= t).unwrap_or(&legs[0]);
    let times: Vec<f64> = (0..=AREA_TIMES).map(|k| s.mission.start_s + mission_s * k as f64 / AREA_TIMES as f64).collect();
    let areas: Vec<(f64, Area)> = times.iter().map(|&t| (t, leg_at(t).1.at(t - leg_at(t).0))).collect();

    let mut checks = match water {
        None => vec![Check { name: "on water".into(), verdict: Verdict::Ok, detail: "no site file: open water everywhere".into() }],
        Some(water) => water_checks(water, &buoys, &areas),
    };
    // Transit and endurance, per fleet entry, from the duty rehearsal.
    let window_s = mission_s.min(REHEARSAL_MAX_S).min(REHEARSAL_BUOY_TICKS / (buoys.len() as f64 * run.tick_hz)).max(1.0);
    let duty = rehearse(scenario, window_s, buoy_link_range_m(scenario))?;
    let centre = {
        let ring = areas[0].1.boundary(BOUNDARY_POINTS);
        ring.iter().sum::<Vec2>() / ring.len() as f64
    };
    let mut endurance = Vec::new();
    let mut first = 0;
    for (i, entry) in s.fleet.iter().enumerate() {
        let members = first..first + entry.count;
        first += entry.count;
        let (e, found) = fleet_entry_checks(i, entry, &buoys[members.clone()], &duty[members.clone()], speeds[members.start], centre, window_s, mission_s);
        checks.extend(found);
        endurance.push(e);
    }
    let aground: Vec<String> = buoys.iter().zip(&duty).filter(|(_, d)| d.grounded).map(|(b, _)| b.node.clone()).collect();
    if water.is_some() {
        checks.push(if aground.is_empty() {
            Check { name: "shore".into(), verdict: Verdict::Ok, detail: format!("no buoy ran aground in the first {window_s:.0} s") }
        } else {
            Check { name: "shore".into(), verdict: Verdict::Fail, detail: format!("{} ran aground in the first {window_s:.0} s: {}", aground.len(), aground.join(", ")) }
        });
    }
    let (radio, worst, link_range_m, mission_bytes) = radio_check(scenario, &buoys, &areas)?;
    checks.push(radio);
    let passed = checks.iter().all(|c| c.verdict != Verdict::Fail);
    Ok(Report {
        scenario: scenario.path.display().to_string(),
        site: scenario.site.as_ref().map(|site| format!("{} ({})", site.name, site.file.display())),
        checks,
        endurance,
        worst_link_m: worst.0,
        worst_link_at: worst.1,
        link_range_m,
        mission_bytes,
        passed,
    })
}

/// Whether every buoy starts on the water, and the area stays on it over the whole mission.
fn water_checks(water: &world_model::shore::Water, buoys: &[world::BuoySetup], areas: &[(f64, Area)]) -> Vec<Check> {
    let mut checks = Vec::new();
    let mut push = |name: &str, verdict: Verdict, detail: String| checks.push(Check { name: name.into(), verdict, detail });
    let aground: Vec<String> = buoys.iter().filter(|b| !water.contains(Vec2::from(b.start_m))).map(|b| b.node.clone()).collect();
    let nearest_start = buoys.iter().map(|b| water.distance_to_shore_m(Vec2::from(b.start_m))).fold(f64::INFINITY, f64::min);
    if aground.is_empty() {
        push("launch on water", Verdict::Ok, format!("all {} buoys start on the water, the nearest {nearest_start:.1} m from the shore", buoys.len()));
    } else {
        push("launch on water", Verdict::Fail, format!("{} of {} buoys start on land: {}", aground.len(), buoys.len(), aground.join(", ")));
    }
    let mut dry: Option<(f64, Vec2)> = None;
    let mut island_inside: Option<f64> = None;
    let mut nearest = f64::INFINITY;
    for (t, area) in areas {
        for p in dense_boundary(area) {
            if !water.contains(p) {
                dry.get_or_insert((*t, p));
            } else {
                nearest = nearest.min(water.distance_to_shore_m(p));
            }
        }
        let encloses_island = water.bodies().iter().flat_map(|b| &b.islands_m).any(|i| i.iter().any(|v| area.contains(Vec2::from(*v))));
        if encloses_island {
            island_inside.get_or_insert(*t);
        }
    }
    match (dry, island_inside) {
        (Some((t, p)), _) => push("area on water", Verdict::Fail, format!("the area reaches land at [{:.1}, {:.1}] m at t = {t:.0} s", p.x, p.y)),
        (None, Some(t)) => push("area on water", Verdict::Fail, format!("the area holds an island at t = {t:.0} s")),
        (None, None) => push("area on water", Verdict::Ok, format!("over the whole mission, its boundary is at least {nearest:.1} m from the shore")),
    }
    checks
}

/// One `[[fleet]]` entry's endurance and transit, from its buoys' duty in the rehearsal (the
/// hungriest and the last to arrive decide).
#[allow(clippy::too_many_arguments)]
fn fleet_entry_checks(i: usize, entry: &swarm_scenario::FleetEntry, buoys: &[world::BuoySetup], duty: &[Duty], v0: f64, centre: Vec2, window_s: f64, mission_s: f64) -> (Endurance, Vec<Check>) {
    let battery_wh = buoys[0].params.battery.capacity_wh;
    let d = *duty.iter().max_by(|a, b| a.energy_wh.total_cmp(&b.energy_wh)).expect("an entry has buoys");
    let late_power_w = d.second_half_wh * 3600.0 / (window_s / 2.0);
    let energy_wh = d.energy_wh + late_power_w * (mission_s - window_s) / 3600.0;
    let transit_m = buoys.iter().map(|b| (Vec2::from(b.start_m) - centre).norm()).fold(0.0, f64::max);
    let arrivals: Vec<Option<f64>> = duty.iter().map(|d| d.arrived_s).collect();
    let e = Endurance {
        fleet_entry: i,
        class: entry.class.name().into(),
        buoys: entry.count,
        battery_wh,
        window_s,
        energy_window_wh: d.energy_wh,
        station_power_w: late_power_w,
        mission_s,
        energy_wh,
        endurance_on_station_s: if late_power_w > 0.0 { battery_wh * 3600.0 / late_power_w } else { f64::INFINITY },
        transit_m,
        arrived_s: arrivals.iter().copied().try_fold(0.0f64, |m, a| a.map(|a| m.max(a))),
        battery_empty_s: duty.iter().filter_map(|d| d.emptied_s).reduce(f64::min),
    };
    let extrapolated = if window_s < mission_s { format!(" (the first {window_s:.0} s simulated, the rest at its second half's {late_power_w:.1} W)") } else { String::new() };
    let detail = match e.battery_empty_s {
        Some(t) => format!("fleet.{i} ({} {}, {battery_wh:.0} Wh): a battery runs out {t:.0} s into the {mission_s:.0} s mission", entry.count, entry.class.name()),
        None => format!(
            "fleet.{i} ({} {}, {battery_wh:.0} Wh): the hungriest needs {energy_wh:.1} Wh over the {mission_s:.0} s mission{extrapolated}; a full battery lasts {:.1} h at {late_power_w:.1} W",
            entry.count,
            entry.class.name(),
            e.endurance_on_station_s / 3600.0
        ),
    };
    let verdict = if energy_wh > battery_wh || e.battery_empty_s.is_some() {
        Verdict::Fail
    } else if energy_wh > (1.0 - ENERGY_MARGIN) * battery_wh {
        Verdict::Warning
    } else {
        Verdict::Ok
    };
    let endurance = Check { name: "endurance".into(), verdict, detail };
    let late = arrivals.iter().filter(|a| a.is_none()).count();
    let (verdict, detail) = match e.arrived_s {
        Some(t) => (Verdict::Ok, format!("fleet.{i}: every buoy inside the area {t:.0} s after the mission starts ({transit_m:.0} m from launch to its centre at {v0:.2} m/s)")),
        None => (
            if window_s < mission_s { Verdict::Warning } else { Verdict::Fail },
            format!("fleet.{i}: {late} of {} buoys not inside the area within {window_s:.0} s ({transit_m:.0} m from launch to its centre at {v0:.2} m/s)", entry.count),
        ),
    };
    (e, vec![endurance, Check { name: "transit".into(), verdict, detail }])
}

/// The radio: the farthest a buoy will be from the ground station, against the range at which
/// the mission arrives. Returns the check, the worst link (m, where), the range and the
/// mission's size on the air.
fn radio_check(scenario: &Loaded, buoys: &[world::BuoySetup], areas: &[(f64, Area)]) -> anyhow::Result<(Check, (f64, String), Option<f64>, usize)> {
    let s = &scenario.scenario;
    let station = Vec2::from(scenario.ground_station_m());
    let mut worst = (0.0, String::new());
    for b in buoys {
        let d = (Vec2::from(b.start_m) - station).norm();
        if d > worst.0 {
            worst = (d, format!("{}'s launch", b.node));
        }
    }
    for (t, area) in areas {
        for p in area.boundary(BOUNDARY_POINTS) {
            let d = (p - station).norm();
            if d > worst.0 {
                worst = (d, format!("the area's edge at [{:.0}, {:.0}] m, t = {t:.0} s", p.x, p.y));
            }
        }
    }
    let missions = crate::plan::fleet::missions(scenario)?;
    let signer = swarm_core::auth::MissionSigner::from_seed([7; 32]);
    let mission_bytes = missions.iter().map(|m| swarm_core::auth::seal_mission(m, &signer).len()).max().unwrap_or(0);
    let link_range_m = link_range_m(scenario, mission_bytes);
    let (range_text, verdict) = match link_range_m {
        None => ("the radio reaches everywhere".to_owned(), Verdict::Ok),
        Some(r) if worst.0 <= r => (format!("{:.0}%-delivery range {r:.0} m", LINK_DELIVERY * 100.0), Verdict::Ok),
        Some(r) if s.radio.relay_hops > 0 => (format!("beyond the {r:.0} m of {}% delivery; the mesh relays up to {} hops", LINK_DELIVERY * 100.0, s.radio.relay_hops), Verdict::Warning),
        Some(r) => (format!("beyond the {r:.0} m at which {}% of missions arrive, and the mesh does not relay (relay_hops = 0)", LINK_DELIVERY * 100.0), Verdict::Fail),
    };
    let detail =
        format!("the worst link to the ground station is {:.0} m ({}), {range_text} ({} model, {mission_bytes}-byte mission)", worst.0, worst.1, format!("{:?}", s.radio.model).to_lowercase());
    Ok((Check { name: "radio".into(), verdict, detail }, worst, link_range_m, mission_bytes))
}

/// The distance at which the radio model delivers [`LINK_DELIVERY`] of beacons between two
/// buoys; none if everywhere.
fn buoy_link_range_m(scenario: &Loaded) -> Option<f64> {
    let r = &scenario.scenario.radio;
    match r.model {
        radio_model::ModelKind::Simple => r.range_m,
        radio_model::ModelKind::Physical => {
            let h = r.physical.buoy_antenna_m;
            delivery_range_m(scenario, 60, h, h)
        }
    }
}

/// The distance from the ground station at which the radio model delivers [`LINK_DELIVERY`] of
/// `bytes`-byte messages to a buoy; none if it does everywhere.
pub fn link_range_m(scenario: &Loaded, bytes: usize) -> Option<f64> {
    let r = &scenario.scenario.radio;
    match r.model {
        radio_model::ModelKind::Simple => {
            let range = r.station_range_m.or(r.range_m);
            if 1.0 - r.loss < LINK_DELIVERY { Some(0.0) } else { range }
        }
        radio_model::ModelKind::Physical => delivery_range_m(scenario, bytes, r.physical.buoy_antenna_m, r.physical.station_antenna_m),
    }
}

/// The physical model: the distance between antennas at `ha` and `hb` m within which it
/// delivers [`LINK_DELIVERY`] of `bytes`-byte packets; none if everywhere.
fn delivery_range_m(scenario: &Loaded, bytes: usize, ha: f64, hb: f64) -> Option<f64> {
    // The link alone: no range cut, relays or scripted events.
    let config = radio_model::LinkConfig { range_m: None, station_range_m: None, relay_hops: 0, events: Vec::new(), ..scenario.scenario.radio.link_config() };
    let links = radio_model::Links::new(config, vec!["b0".into(), "gs".into()], 0.1);
    let delivers = |d: f64| links.expected_delivery_between(d, bytes, ha, hb) >= LINK_DELIVERY;
    if !delivers(0.5) {
        return Some(0.0);
    }
    let (mut near, mut far) = (0.5f64, 1.0e6f64);
    if delivers(far) {
        return None;
    }
    for _ in 0..50 {
        let mid = (near * far).sqrt();
        if delivers(mid) { near = mid } else { far = mid }
    }
    Some(near)
}

impl Report {
    pub fn text(&self) -> String {
        let mut out = String::new();
        let _ = writeln!(out, "preflight {}{}", self.scenario, self.site.as_ref().map(|s| format!(" on {s}")).unwrap_or_default());
        for c in &self.checks {
            let mark = match c.verdict {
                Verdict::Ok => "ok  ",
                Verdict::Warning => "warn",
                Verdict::Fail => "FAIL",
            };
            let _ = writeln!(out, "  {mark} {:<16} {}", c.name, c.detail);
        }
        out
    }
}

/// The map's square frame, in metres, with a margin: the water, the buoys' starts, the area at
/// the start and (with no site) the station's range. Its side and its x and y extents.
fn map_frame(scenario: &Loaded, report: &Report, buoys: &[world::BuoySetup], start_area: &Area, station: Vec2) -> (f64, (f64, f64, f64, f64)) {
    let mut lo = station;
    let mut hi = station;
    let mut include = |p: Vec2| {
        lo = lo.inf(&p);
        hi = hi.sup(&p);
    };
    if let Some(site) = &scenario.site {
        let [a, b] = site.water.bounds_m();
        include(a);
        include(b);
    }
    for b in buoys {
        include(Vec2::from(b.start_m));
    }
    for p in start_area.boundary(BOUNDARY_POINTS) {
        include(p);
    }
    if let Some(r) = report.link_range_m
        && scenario.site.is_none()
    {
        include(station + Vec2::new(r, r));
        include(station - Vec2::new(r, r));
    }
    // Square, with a margin: metres look like metres.
    let span = (hi - lo).max() * 1.1 + 10.0;
    let mid = (hi + lo) / 2.0;
    (span, (mid.x - span / 2.0, mid.x + span / 2.0, mid.y - span / 2.0, mid.y + span / 2.0))
}

/// The map: water, islands, the area at the mission's start and its envelope over the mission,
/// launch points, every buoy's start, the ground station and its 90%-delivery range.
pub fn draw_map(scenario: &Loaded, report: &Report, path: &Path) -> anyhow::Result<()> {
    let s = &scenario.scenario;
    let run = scenario.run_section()?;
    let (buoys, _) = crate::plan::fleet::fleet(scenario, run.seed);
    let legs = scenario.legs()?;
    let station = Vec2::from(scenario.ground_station_m());
    let start_area = legs[0].1.at(0.0);
    let (span, (x0, x1, y0, y1)) = map_frame(scenario, report, &buoys, &start_area, station);

    let root = SVGBackend::new(path, (900, 960)).into_drawing_area();
    root.fill(&WHITE)?;
    let failed: Vec<&str> = report.checks.iter().filter(|c| c.verdict == Verdict::Fail).map(|c| c.name.as_str()).collect();
    let title = match (&scenario.site, failed.is_empty()) {
        (Some(site), true) => format!("{}: preflight passed", site.name),
        (Some(site), false) => format!("{}: FAILS {}", site.name, failed.join(", ")),
        (None, true) => format!("{}: preflight passed", s.scenario.name),
        (None, false) => format!("{}: FAILS {}", s.scenario.name, failed.join(", ")),
    };
    let mut chart = ChartBuilder::on(&root).caption(title, ("sans-serif", 22)).margin(12).x_label_area_size(40).y_label_area_size(56).build_cartesian_2d(x0..x1, y0..y1)?;
    chart.configure_mesh().x_desc("east (m)").y_desc("north (m)").draw()?;
    let water_blue = RGBColor(200, 225, 245);
    let land = RGBColor(222, 205, 170);
    chart.plotting_area().fill(&land)?;
    if let Some(site) = &scenario.site {
        for body in site.water.bodies() {
            chart.draw_series(std::iter::once(Polygon::new(body.outline_m.iter().map(|p| (p[0], p[1])).collect::<Vec<_>>(), water_blue.filled())))?;
            for island in &body.islands_m {
                chart.draw_series(std::iter::once(Polygon::new(island.iter().map(|p| (p[0], p[1])).collect::<Vec<_>>(), land.filled())))?;
            }
        }
    } else {
        chart.plotting_area().fill(&water_blue)?;
    }
    // The area's envelope over the mission (thin), then at its start (bold).
    let mission_s = run.duration_s - s.mission.start_s.min(run.duration_s);
    for k in 0..=AREA_TIMES {
        let t = s.mission.start_s + mission_s * k as f64 / AREA_TIMES as f64;
        let (start, target) = legs.iter().rev().find(|(start, _)| *start <= t).unwrap_or(&legs[0]);
        let ring = target.at(t - start).boundary(BOUNDARY_POINTS);
        chart.draw_series(std::iter::once(PathElement::new(ring.iter().chain(ring.first()).map(|p| (p.x, p.y)).collect::<Vec<_>>(), RGBColor(120, 160, 220).stroke_width(1))))?;
    }
    let ring = start_area.boundary(BOUNDARY_POINTS);
    chart
        .draw_series(std::iter::once(PathElement::new(ring.iter().chain(ring.first()).map(|p| (p.x, p.y)).collect::<Vec<_>>(), BLUE.stroke_width(3))))?
        .label("target area (at the start; thin: over the mission)")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], BLUE.stroke_width(3)));
    chart
        .draw_series(buoys.iter().map(|b| Circle::new((b.start_m[0], b.start_m[1]), 3, if b.class.name() == "v2" { RED.filled() } else { BLACK.filled() })))?
        .label("buoys at launch (black v1, red v2)")
        .legend(|(x, y)| Circle::new((x + 9, y), 3, BLACK.filled()));
    if let Some(site) = &scenario.site {
        for l in &site.launches {
            chart.draw_series(std::iter::once(Text::new(l.name.clone(), (l.position_m[0], l.position_m[1]), ("sans-serif", 15))))?;
        }
    }
    chart
        .draw_series(std::iter::once(Rectangle::new([(station.x - span / 150.0, station.y - span / 150.0), (station.x + span / 150.0, station.y + span / 150.0)], RED.filled())))?
        .label("ground station")
        .legend(|(x, y)| Rectangle::new([(x + 4, y - 5), (x + 14, y + 5)], RED.filled()));
    if let Some(r) = report.link_range_m {
        let circle: Vec<(f64, f64)> = (0..=180)
            .map(|k| {
                let a = std::f64::consts::TAU * k as f64 / 180.0;
                (station.x + r * a.cos(), station.y + r * a.sin())
            })
            .collect();
        chart
            .draw_series(std::iter::once(plotters::element::DashedPathElement::new(circle, 6, 4, RED.stroke_width(2))))?
            .label(format!("{:.0}% of missions delivered within {r:.0} m", LINK_DELIVERY * 100.0))
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], RED.stroke_width(2)));
    }
    chart.configure_series_labels().background_style(WHITE.mix(0.85)).border_style(BLACK).position(SeriesLabelPosition::LowerRight).draw()?;
    root.present()?;
    Ok(())
}
