//! What a viewer draws, in the recording and the live view alike: the 3D panel's `/scene` (the
//! buoys), `/scene/area` and `/scene/shore`; the Map panel's `/bN/location` (true),
//! `/bN/location_believed` (the buoy's own estimate), `/map/area` and `/map/site`.
//!
//! Each thing drawn has a topic of its own so that a viewer's backfill after a seek, which takes
//! the latest message of every topic before the time sought, finds it: the shore and the site
//! are written once, with the first tick, and the area whenever it has moved. The buoys are
//! drawn `run.detail_hz` times a second of simulated time (5 by default), with their own
//! channels: a map needs no more, and every message costs the file sixteen bytes of message
//! index besides its own.

use foxglove::messages::{Color, GeoJson, LinePrimitive, LocationFix, Point3, Pose, Quaternion, SceneEntity, SceneUpdate, SpherePrimitive, Timestamp, Vector3};
use swarm_core::wire::WorldFrame;
use swarm_core::{LocalFrame, Vec2};
use swarm_scenario::MAP_HZ;

use crate::recorder::{BuoyTopic, Recorder};

/// The area is drawn again when a point of its boundary has moved more than this, m: a tenth of
/// the smallest sensing radius the scenarios use, and the width of the line drawn.
const AREA_REDRAW_M: f64 = 0.25;

/// Points on the area's drawn boundary (the metrics use their own, finer).
const AREA_POINTS: usize = 120;

/// What the view has drawn, and what it has still to draw once.
pub(super) struct View {
    pub frame: LocalFrame,
    /// The site's water, drawn with the first tick (then taken).
    pub water: Option<world_model::shore::Water>,
    drawn_area: Vec<Vec2>,
    next_map_ns: swarm_core::wire::SimNanos,
}

impl View {
    pub fn new(frame: LocalFrame) -> Self {
        Self { frame, water: None, drawn_area: Vec::new(), next_map_ns: 0 }
    }
}

fn colour(r: f64, g: f64, b: f64) -> Option<Color> {
    Some(Color { r, g, b, a: 1.0 })
}

fn flat(x: f64, y: f64) -> Option<Vector3> {
    Some(Vector3 { x, y, z: 0.0 })
}

fn level() -> Option<Pose> {
    Some(Pose { position: flat(0.0, 0.0), orientation: Some(Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 }) })
}

/// A closed ring of local points as GeoJSON's `[lon, lat]` positions, first point again last.
fn lon_lat(frame: &LocalFrame, ring: impl IntoIterator<Item = Vec2>) -> Vec<[f64; 2]> {
    let mut out: Vec<[f64; 2]> = ring
        .into_iter()
        .map(|p| {
            let g = frame.to_geodetic(p);
            // To 1e-7 degrees (a centimetre): the text is half as long, and zstd's work too.
            [(g.lon_deg * 1e7).round() / 1e7, (g.lat_deg * 1e7).round() / 1e7]
        })
        .collect();
    if let Some(first) = out.first().copied()
        && out.last() != Some(&first)
    {
        out.push(first);
    }
    out
}

/// The site's water as GeoJSON: a polygon per body, its islands as holes.
pub fn water_geojson(frame: &LocalFrame, water: &world_model::shore::Water) -> String {
    let features: Vec<serde_json::Value> = water
        .bodies()
        .iter()
        .map(|b| {
            let rings: Vec<Vec<[f64; 2]>> = std::iter::once(&b.outline_m).chain(&b.islands_m).map(|r| lon_lat(frame, r.iter().map(|p| Vec2::from(*p)))).collect();
            serde_json::json!({"type": "Feature", "properties": {"role": "water"}, "geometry": {"type": "Polygon", "coordinates": rings}})
        })
        .collect();
    serde_json::json!({"type": "FeatureCollection", "features": features}).to_string()
}

/// The target area's boundary as GeoJSON.
pub fn area_geojson(frame: &LocalFrame, ring: &[Vec2]) -> String {
    let feature = serde_json::json!({"type": "Feature", "properties": {"role": "area"}, "geometry": {"type": "Polygon", "coordinates": [lon_lat(frame, ring.iter().copied())]}});
    serde_json::json!({"type": "FeatureCollection", "features": [feature]}).to_string()
}

impl Recorder {
    /// The view's share of a tick that draws the buoys: the shore and the site with the first,
    /// the area when it has moved, the buoys.
    pub(super) fn view(&mut self, frame: &WorldFrame) -> anyhow::Result<()> {
        let t = frame.t_ns;
        let at = self.utc(t);
        let timestamp = Some(Timestamp::new((at / 1_000_000_000) as u32, (at % 1_000_000_000) as u32));
        if let Some(water) = self.view.water.take() {
            let lines = water
                .bodies()
                .iter()
                .flat_map(|b| std::iter::once(&b.outline_m).chain(&b.islands_m))
                .map(|ring| LinePrimitive {
                    pose: level(),
                    thickness: 0.5,
                    points: ring.iter().chain(ring.first()).map(|p| Point3 { x: p[0], y: p[1], z: 0.0 }).collect(),
                    color: colour(0.45, 0.3, 0.1),
                    ..Default::default()
                })
                .collect();
            let shore = SceneEntity { timestamp, frame_id: "map".into(), id: "shore".into(), lines, ..Default::default() };
            self.write("/scene/shore", t, &SceneUpdate { deletions: vec![], entities: vec![shore] })?;
            let site = water_geojson(&self.view.frame, &water);
            self.write("/map/site", t, &GeoJson { geojson: site })?;
        }
        let ring = self.area_at(t).boundary(AREA_POINTS);
        let drawn = &self.view.drawn_area;
        if ring.len() != drawn.len() || ring.iter().zip(drawn).any(|(a, b)| (a - b).norm() > AREA_REDRAW_M) {
            // A closed line strip: the boundary, then its first point again.
            let line = LinePrimitive {
                pose: level(),
                thickness: 0.3,
                points: ring.iter().chain(ring.first()).map(|p| Point3 { x: p.x, y: p.y, z: 0.0 }).collect(),
                color: colour(0.1, 0.4, 0.9),
                ..Default::default()
            };
            let area = SceneEntity { timestamp, frame_id: "map".into(), id: "area".into(), lines: vec![line], ..Default::default() };
            self.write("/scene/area", t, &SceneUpdate { deletions: vec![], entities: vec![area] })?;
            let geojson = area_geojson(&self.view.frame, &ring);
            self.write("/map/area", t, &GeoJson { geojson })?;
            self.view.drawn_area = ring;
        }
        self.buoys_drawn(frame, timestamp)
    }

    /// The buoys on `/scene`, and each buoy's true and believed location for the map.
    fn buoys_drawn(&mut self, frame: &WorldFrame, timestamp: Option<Timestamp>) -> anyhow::Result<()> {
        let t = frame.t_ns;
        let class_colour = |alive: bool, class: &str| match (alive, class) {
            (false, _) => colour(0.5, 0.5, 0.5),
            (true, "v2") => colour(0.85, 0.15, 0.15),
            _ => colour(0.1, 0.1, 0.1),
        };
        let spheres = frame
            .buoys
            .iter()
            .map(|b| SpherePrimitive {
                pose: Some(Pose {
                    position: flat(b.truth.position_m[0], b.truth.position_m[1]),
                    orientation: Some(Quaternion { x: 0.0, y: 0.0, z: (b.truth.heading_rad / 2.0).sin(), w: (b.truth.heading_rad / 2.0).cos() }),
                }),
                size: Some(Vector3 { x: 1.0, y: 1.0, z: 1.0 }),
                color: class_colour(b.alive, self.buoys[b.id as usize].class.as_str()),
            })
            .collect();
        let buoys = SceneEntity { timestamp, frame_id: "map".into(), id: "buoys".into(), spheres, ..Default::default() };
        self.write("/scene", t, &SceneUpdate { deletions: vec![], entities: vec![buoys] })?;
        if t < self.view.next_map_ns {
            return Ok(());
        }
        self.view.next_map_ns = t + swarm_core::wire::nanos(1.0 / MAP_HZ).saturating_sub(1);
        for b in &frame.buoys {
            let id = b.id as usize;
            let g = self.view.frame.to_geodetic(Vec2::from(b.truth.position_m));
            let color = class_colour(b.alive, self.buoys[id].class.as_str());
            let truth = LocationFix { timestamp, frame_id: "map".into(), latitude: g.lat_deg, longitude: g.lon_deg, heading: Some(b.truth.heading_rad), color, ..Default::default() };
            self.write_buoy(id, BuoyTopic::Location, t, &truth)?;
            if let Some(estimate) = b.actuators.as_ref().and_then(|a| a.telemetry.estimate_m) {
                let g = self.view.frame.to_geodetic(Vec2::from(estimate));
                let believed = LocationFix { timestamp, frame_id: "map".into(), latitude: g.lat_deg, longitude: g.lon_deg, color: colour(0.1, 0.5, 0.95), ..Default::default() };
                self.write_buoy(id, BuoyTopic::LocationBelieved, t, &believed)?;
            }
        }
        Ok(())
    }
}
