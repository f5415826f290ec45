//! What a viewer draws, in the recording and the live view alike: the 3D panel's `/scene` (the
//! buoys), `/scene/area`, `/scene/shore` and `/scene/site` (the launch points and the ground
//! station, labelled); the Map panel's `/bN/location` (true), `/bN/location_believed` (the buoy's
//! own estimate), `/map/area` and `/map/site` (the water, filled, and the same points, named).
//!
//! Each thing drawn has a topic of its own so that a viewer's backfill after a seek, which takes
//! the latest message of every topic before the time sought, finds it: the shore and the site
//! are written once, with the first tick, and the area whenever it has moved. The site is drawn
//! to be read without map tiles (a reservoir has no internet): its water filled, each point with
//! its name and which buoys it launches. The buoys are
//! drawn `run.detail_hz` times a second of simulated time (5 by default), with their own
//! channels: a map needs no more, and every message costs the file sixteen bytes of message
//! index besides its own.

use foxglove::messages::{CubePrimitive, GeoJson, LinePrimitive, Point3, Pose, SceneEntity, SceneUpdate, TextPrimitive, Vector3};
use swarm_core::LocalFrame;
use swarm_core::Vec2;
use swarm_core::wire::{SimNanos, WorldFrame};
use swarm_record::view::{AREA_POINTS, AREA_REDRAW_M, BELIEF, MAP_HZ, area_geojson, area_scene, buoys_scene, class_colour, colour, flat, level, location, lon_lat, timestamp};

use crate::{BuoyTopic, Recorder};

/// A named point of the site.
#[derive(Debug, Clone, PartialEq)]
pub struct Mark {
    pub kind: MarkKind,
    /// What the label says: `launch jetty: b0-b17 (v1)`, `ground station`.
    pub label: String,
    pub position_m: Vec2,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MarkKind {
    Launch,
    GroundStation,
}

impl MarkKind {
    fn role(self) -> &'static str {
        match self {
            MarkKind::Launch => "launch",
            MarkKind::GroundStation => "ground_station",
        }
    }
}

/// What the site is drawn from: its water (none on open water), its name, its points.
#[derive(Debug, Clone, Default)]
pub struct SiteDrawing {
    pub name: Option<String>,
    pub water: Option<world_model::shore::Water>,
    pub marks: Vec<Mark>,
}

/// What the view has drawn, and what it has still to draw once.
pub(super) struct View {
    pub frame: LocalFrame,
    /// The site, drawn with the first tick (then taken).
    pub site: Option<SiteDrawing>,
    drawn_area: Vec<Vec2>,
    next_map_ns: swarm_core::wire::SimNanos,
}

impl View {
    pub fn new(frame: LocalFrame) -> Self {
        Self { frame, site: None, drawn_area: Vec::new(), next_map_ns: 0 }
    }
}

/// The site as the Map panel's GeoJSON: a polygon per body of water (its islands as holes),
/// filled so that it reads on a map with no tiles; a point per mark, its label the name a viewer
/// shows on hover. `style` is Foxglove's (Leaflet's path options) for each feature.
pub fn site_geojson(frame: &LocalFrame, site: &SiteDrawing) -> String {
    let name = site.name.as_deref().unwrap_or("water");
    let water = site.water.iter().flat_map(|w| w.bodies()).map(|b| {
        let rings: Vec<Vec<[f64; 2]>> = std::iter::once(&b.outline_m).chain(&b.islands_m).map(|r| lon_lat(frame, r.iter().map(|p| Vec2::from(*p)))).collect();
        let style = serde_json::json!({"color": "#7a4f1d", "weight": 2, "fillColor": "#9fc9e8", "fillOpacity": 0.55});
        serde_json::json!({"type": "Feature", "properties": {"role": "water", "name": name, "style": style}, "geometry": {"type": "Polygon", "coordinates": rings}})
    });
    let marks = site.marks.iter().map(|m| {
        let g = frame.to_geodetic(m.position_m);
        let at = [(g.lon_deg * 1e7).round() / 1e7, (g.lat_deg * 1e7).round() / 1e7];
        serde_json::json!({"type": "Feature", "properties": {"role": m.kind.role(), "name": m.label}, "geometry": {"type": "Point", "coordinates": at}})
    });
    let features: Vec<serde_json::Value> = water.chain(marks).collect();
    serde_json::json!({"type": "FeatureCollection", "features": features}).to_string()
}

/// The site's points on the 3D panel: a ground station a red block of 3 m, a launch point an
/// orange slab of 2 m, each with its label above it, at a constant size on screen.
pub fn site_scene(unix_ns: u64, marks: &[Mark]) -> SceneUpdate {
    let cubes = marks
        .iter()
        .map(|m| {
            let (side, height, color) = match m.kind {
                MarkKind::GroundStation => (3.0, 3.0, colour(0.8, 0.1, 0.1)),
                MarkKind::Launch => (2.0, 0.4, colour(0.95, 0.55, 0.1)),
            };
            CubePrimitive {
                pose: Some(Pose { position: Some(Vector3 { x: m.position_m.x, y: m.position_m.y, z: height / 2.0 }), ..level().unwrap() }),
                size: Some(Vector3 { x: side, y: side, z: height }),
                color,
            }
        })
        .collect();
    let texts = marks
        .iter()
        .map(|m| TextPrimitive {
            pose: Some(Pose { position: flat(m.position_m.x, m.position_m.y + 4.0), ..level().unwrap() }),
            billboard: true,
            font_size: 14.0,
            scale_invariant: true,
            color: colour(0.1, 0.1, 0.1),
            text: m.label.clone(),
        })
        .collect();
    SceneUpdate { deletions: vec![], entities: vec![SceneEntity { timestamp: timestamp(unix_ns), frame_id: "map".into(), id: "site".into(), cubes, texts, ..Default::default() }] }
}

impl Recorder {
    /// The view's share of a tick that draws the buoys: the shore and the site with the first,
    /// the area when it has moved, the buoys.
    pub(super) fn view(&mut self, frame: &WorldFrame) -> anyhow::Result<()> {
        let t = frame.t_ns;
        let at = self.utc(t);
        if let Some(site) = self.view.site.take() {
            self.site_drawn(t, at, &site)?;
        }
        let ring = self.area_at(t).boundary(AREA_POINTS);
        let drawn = &self.view.drawn_area;
        if ring.len() != drawn.len() || ring.iter().zip(drawn).any(|(a, b)| (a - b).norm() > AREA_REDRAW_M) {
            self.write("/scene/area", t, &area_scene(at, &ring))?;
            self.write("/map/area", t, &area_geojson(&self.view.frame, &ring))?;
            self.view.drawn_area = ring;
        }
        self.buoys_drawn(frame, at)
    }

    /// The site, once: its shore on `/scene/shore` (when it has water), its points on
    /// `/scene/site`, all of it on `/map/site`.
    fn site_drawn(&mut self, t: SimNanos, at: u64, site: &SiteDrawing) -> anyhow::Result<()> {
        if let Some(water) = &site.water {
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
            let shore = SceneEntity { timestamp: timestamp(at), frame_id: "map".into(), id: "shore".into(), lines, ..Default::default() };
            self.write("/scene/shore", t, &SceneUpdate { deletions: vec![], entities: vec![shore] })?;
        }
        if !site.marks.is_empty() {
            self.write("/scene/site", t, &site_scene(at, &site.marks))?;
        }
        self.write("/map/site", t, &GeoJson { geojson: site_geojson(&self.view.frame, site) })
    }

    /// The buoys on `/scene`, and each buoy's true and believed location for the map.
    fn buoys_drawn(&mut self, frame: &WorldFrame, at: u64) -> anyhow::Result<()> {
        let t = frame.t_ns;
        let buoys: Vec<_> = frame.buoys.iter().map(|b| (Vec2::from(b.truth.position_m), b.truth.heading_rad, class_colour(b.alive, self.buoys[b.id as usize].class.as_str()))).collect();
        self.write("/scene", t, &buoys_scene(at, &buoys))?;
        if t < self.view.next_map_ns {
            return Ok(());
        }
        self.view.next_map_ns = t + swarm_core::wire::nanos(1.0 / MAP_HZ).saturating_sub(1);
        for b in &frame.buoys {
            let id = b.id as usize;
            let g = self.view.frame.to_geodetic(Vec2::from(b.truth.position_m));
            let truth = location(at, g, Some(b.truth.heading_rad), class_colour(b.alive, self.buoys[id].class.as_str()));
            self.write_buoy(id, BuoyTopic::Location, t, &truth)?;
            if let Some(estimate) = b.actuators.as_ref().and_then(|a| a.telemetry.estimate_m) {
                let believed = location(at, self.view.frame.to_geodetic(Vec2::from(estimate)), None, colour(BELIEF.0, BELIEF.1, BELIEF.2));
                self.write_buoy(id, BuoyTopic::LocationBelieved, t, &believed)?;
            }
        }
        Ok(())
    }
}

impl SiteDrawing {
    /// The site a scenario describes: its site file's water and name, its fleet's launch points
    /// (each labelled with the buoys it launches) and the ground station.
    pub fn of(scenario: &swarm_scenario::Loaded, water: Option<world_model::shore::Water>) -> Self {
        let mut marks: Vec<Mark> = Vec::new();
        let mut first_id = 0;
        for (i, f) in scenario.scenario.fleet.iter().enumerate() {
            let ids = match f.count {
                0 => String::new(),
                1 => format!("b{first_id}"),
                n => format!("b{first_id}-b{}", first_id + n - 1),
            };
            first_id += f.count;
            let (Some(p), false) = (f.launch_m, f.positions_m.is_some()) else { continue };
            let launches = format!("{ids} ({})", f.class.name());
            // A site file's launch point by its name (the scenario, loaded, holds its position).
            let named = scenario.site.iter().flat_map(|s| &s.launches).find(|l| l.position_m == p);
            let name = named.map_or_else(|| format!("fleet {i}"), |l| l.name.clone());
            let at = Vec2::from(p);
            // Fleets launched from one point share its mark.
            match marks.iter_mut().find(|m| (m.position_m - at).norm() < 0.5) {
                Some(m) => m.label = format!("{}, {launches}", m.label),
                None => marks.push(Mark { kind: MarkKind::Launch, label: format!("launch {name}: {launches}"), position_m: at }),
            }
        }
        marks.push(Mark { kind: MarkKind::GroundStation, label: "ground station".into(), position_m: Vec2::from(scenario.ground_station_m()) });
        Self { name: scenario.site.as_ref().map(|s| s.name.clone()), water, marks }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_site_names_its_launch_points_with_their_buoys_and_draws_its_station() {
        let text = r#"
[scenario]
name = "marks"
[area]
shape = "peanut"
r0_m = 20.0
[run]
duration_s = 10.0
[[fleet]]
class = "v1"
count = 3
launch_m = [-20.0, 0.0]
[[fleet]]
class = "v2"
count = 2
launch_m = [-20.0, 0.0]
[[fleet]]
class = "v1"
count = 1
positions_m = [[5.0, 5.0]]
[[fleet]]
class = "v2"
count = 1
launch_m = [0.0, 30.0]
[radio]
ground_station_m = [-30.0, 0.0]
"#;
        let scenario = swarm_scenario::parse(std::path::Path::new("marks.toml"), text.to_owned()).unwrap();
        let site = SiteDrawing::of(&scenario, None);
        let labels: Vec<(&str, [f64; 2])> = site.marks.iter().map(|m| (m.label.as_str(), [m.position_m.x, m.position_m.y])).collect();
        assert_eq!(labels, [("launch fleet 0: b0-b2 (v1), b3-b4 (v2)", [-20.0, 0.0]), ("launch fleet 3: b6 (v2)", [0.0, 30.0]), ("ground station", [-30.0, 0.0])]);
        let frame = LocalFrame::new(scenario.origin());
        let map: serde_json::Value = serde_json::from_str(&site_geojson(&frame, &site)).unwrap();
        let roles: Vec<&str> = map["features"].as_array().unwrap().iter().map(|f| f["properties"]["role"].as_str().unwrap()).collect();
        assert_eq!(roles, ["launch", "launch", "ground_station"]);
        let station = &map["features"][2]["geometry"]["coordinates"];
        let back = frame.to_local(swarm_core::LatLon { lat_deg: station[1].as_f64().unwrap(), lon_deg: station[0].as_f64().unwrap() });
        assert!((back - Vec2::new(-30.0, 0.0)).norm() < 0.02, "{back:?}");
        let scene = site_scene(0, &site.marks);
        assert_eq!(scene.entities[0].cubes.len(), 3);
        assert_eq!(scene.entities[0].texts.iter().map(|t| t.text.as_str()).collect::<Vec<_>>(), labels.iter().map(|l| l.0).collect::<Vec<_>>());
    }
}
