//! What a viewer draws of a field log, from what the buoy believes, on the recording's topics and
//! schemas (`swarm_record::view`), so that the shipped layout opens a field log as it opens a
//! recording: the buoy's fixes and its estimate on the map, itself and its neighbours (where their
//! beacons put them) on the 3D panel, the mission's area, the coverage as far as one buoy can tell
//! (`buoy_behaviour::belief`), and its events. A recording draws the truth; a field log draws what
//! the buoy knew.

use buoy_behaviour::buoy::{Buoy, MAX_VELOCITY_AGE_S};
use swarm_core::wire::{GpsFix, SimNanos, nanos};
use swarm_core::{LocalFrame, Vec2};
use swarm_record::view::{AREA_POINTS, AREA_REDRAW_M, BELIEF, MAP_HZ, area_geojson, area_scene, buoys_scene, class_colour, colour, location};

use crate::field_log::{Channel, FieldLog, When};

/// How often the coverage is estimated, a second of the swarm's time (the recording's default
/// `metrics_hz`).
const METRICS_HZ: f64 = 1.0;

/// What the view has drawn.
pub struct FieldView {
    node: String,
    class: &'static str,
    start_unix_ns: u64,
    next_map_ns: SimNanos,
    next_metrics_ns: SimNanos,
    drawn_area: Vec<Vec2>,
    fix: FixWatch,
    mission_seq: Option<u64>,
}

impl FieldView {
    pub fn new(node: &str, class: &'static str, start_unix_ns: u64) -> Self {
        Self { node: node.to_owned(), class, start_unix_ns, next_map_ns: 0, next_metrics_ns: 0, drawn_area: Vec::new(), fix: FixWatch::default(), mission_seq: None }
    }

    /// After a cycle at `t_ns`: what changed, drawn.
    pub fn cycle(&mut self, log: &FieldLog, t_ns: SimNanos, gps: Option<&GpsFix>, estimate_m: Option<[f64; 2]>, heading_rad: Option<f64>, buoy: &Buoy) {
        let at = self.start_unix_ns + t_ns;
        self.events(log, t_ns, gps.is_some(), buoy);
        let Some(mission) = buoy.mission() else { return };
        let frame = LocalFrame::new(mission.origin);
        let area = mission.target.at(swarm_core::wire::secs(t_ns.saturating_sub(mission.start_ns)));
        let ring = area.boundary(AREA_POINTS);
        if ring.len() != self.drawn_area.len() || ring.iter().zip(&self.drawn_area).any(|(a, b)| (a - b).norm() > AREA_REDRAW_M) {
            log.log(Channel::SceneArea, When::At(t_ns), &area_scene(at, &ring));
            log.log(Channel::MapArea, When::At(t_ns), &area_geojson(&frame, &ring));
            self.drawn_area = ring;
        }
        let own = estimate_m.map(Vec2::from);
        let neighbours: Vec<Vec2> = buoy.neighbour_positions().map(|(_, p)| frame.to_local(p)).collect();
        if t_ns >= self.next_map_ns {
            self.next_map_ns = t_ns + nanos(1.0 / MAP_HZ).saturating_sub(1);
            if let Some(fix) = gps {
                log.log(Channel::Location, When::At(t_ns), &location(at, fix.position, heading_rad, class_colour(true, self.class)));
            }
            if let Some(p) = own {
                log.log(Channel::LocationBelieved, When::At(t_ns), &location(at, frame.to_geodetic(p), None, colour(BELIEF.0, BELIEF.1, BELIEF.2)));
            }
            let mut drawn: Vec<_> = own.map(|p| (p, heading_rad.unwrap_or(0.0), class_colour(true, self.class))).into_iter().collect();
            drawn.extend(neighbours.iter().map(|p| (*p, 0.0, colour(BELIEF.0, BELIEF.1, BELIEF.2))));
            log.log(Channel::Scene, When::At(t_ns), &buoys_scene(at, &drawn));
        }
        if t_ns >= self.next_metrics_ns {
            self.next_metrics_ns = t_ns + nanos(1.0 / METRICS_HZ).saturating_sub(1);
            let believed: Vec<Vec2> = own.into_iter().chain(neighbours.iter().copied()).collect();
            let radius = buoy_behaviour::belief::equal_area_radius(area.surface_m2(), mission.swarm_size as usize);
            if let Some((p_t, p_c)) = buoy_behaviour::belief::coverage(&area, &believed, radius) {
                // What one buoy can tell: itself and the neighbours it hears; not how many of
                // the swarm's messages were delivered.
                log.log(Channel::Metrics, When::At(t_ns), &swarm_record::Metrics { p_t, p_c, alive: believed.len() as u32, delivery_ratio: None, counted: None });
            }
        }
    }

    /// A mission taken, the GPS lost or back: on `/events` and `/log`, at their own time.
    fn events(&mut self, log: &FieldLog, t_ns: SimNanos, new_fix: bool, buoy: &Buoy) {
        let mut said = Vec::new();
        if let Some(change) = self.fix.cycle(t_ns, new_fix) {
            said.push((change, None, change == "gps-lost"));
        }
        let seq = buoy.mission().map(|m| m.seq);
        if seq != self.mission_seq {
            self.mission_seq = seq;
            if let Some(m) = buoy.mission() {
                said.push(("mission", Some(format!("{} (seq {})", m.mode.name(), m.seq)), false));
            }
        }
        let at = self.start_unix_ns + t_ns;
        for (event, reason, warn) in said {
            let e = swarm_record::Event {
                event: event.into(),
                t_s: swarm_core::wire::secs(t_ns),
                utc: swarm_record::utc_text(at),
                node: Some(self.node.clone()),
                reason: reason.clone(),
                ..Default::default()
            };
            log.log(Channel::Events, When::At(t_ns), &e);
            let line = foxglove::messages::Log {
                timestamp: swarm_record::view::timestamp(at),
                level: if warn { foxglove::messages::log::Level::Warning } else { foxglove::messages::log::Level::Info } as i32,
                message: format!("{event}{}", reason.map(|r| format!(" {r}")).unwrap_or_default()),
                name: self.node.clone(),
                file: String::new(),
                line: 0,
            };
            log.log(Channel::Log, When::At(t_ns), &line);
        }
    }
}

/// Whether the buoy has a GPS: a fix within [`MAX_VELOCITY_AGE_S`], the age past which its speed
/// controller stops acting on the fix's velocity. A cycle without a new fix is not a loss: the
/// control loop runs faster than the receiver gives fixes.
#[derive(Debug, Default)]
struct FixWatch {
    last_fix_ns: Option<SimNanos>,
    had: Option<bool>,
}

impl FixWatch {
    /// After a cycle at `t_ns` (`new_fix`: whether it brought a fix): `gps-lost` or `gps-back` when
    /// that changed; `gps-lost` once at the start, if the buoy starts without a fix.
    fn cycle(&mut self, t_ns: SimNanos, new_fix: bool) -> Option<&'static str> {
        if new_fix {
            self.last_fix_ns = Some(t_ns);
        }
        let has = self.last_fix_ns.is_some_and(|t| t_ns.saturating_sub(t) <= nanos(MAX_VELOCITY_AGE_S));
        let before = self.had.replace(has);
        match (before, has) {
            (Some(b), h) if b == h => None,
            (None, true) => None,
            (_, true) => Some("gps-back"),
            (_, false) => Some("gps-lost"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The changes over cycles at `control_hz` for `seconds`, with a fix on the cycles `fix` says.
    fn changes(control_hz: f64, seconds: f64, fix: impl Fn(u64, f64) -> bool) -> Vec<(f64, &'static str)> {
        let mut w = FixWatch::default();
        (0..(seconds * control_hz) as u64)
            .filter_map(|k| {
                let t = k as f64 / control_hz;
                w.cycle(nanos(t), fix(k, t)).map(|c| (t, c))
            })
            .collect()
    }

    #[test]
    fn a_gps_slower_than_the_control_loop_is_not_lost_between_fixes_and_an_outage_is_told_once_each_way() {
        // 5 Hz fixes in a 10 Hz loop, 1 Hz fixes in a 50 Hz loop: no event at all.
        assert_eq!(changes(10.0, 60.0, |k, _| k % 2 == 0), vec![]);
        assert_eq!(changes(50.0, 60.0, |k, _| k % 50 == 0), vec![]);
        // A 5 s outage from 20 s: the last fix at 19.8 s, lost at the first cycle more than 1 s
        // after it, back at the first fix after the outage.
        let outage = changes(10.0, 60.0, |k, t| k % 2 == 0 && !(20.0..25.0).contains(&t));
        assert_eq!(outage.iter().map(|(_, c)| *c).collect::<Vec<_>>(), vec!["gps-lost", "gps-back"]);
        assert!((outage[0].0 - 20.9).abs() < 1e-9 && (outage[1].0 - 25.0).abs() < 1e-9, "{outage:?}");
        // No fix at the start: lost at once, back with the first fix.
        assert_eq!(changes(10.0, 10.0, |_, t| t >= 3.0), vec![(0.0, "gps-lost"), (3.0, "gps-back")]);
    }
}
