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

use foxglove::messages::{GeoJson, LinePrimitive, Point3, SceneEntity, SceneUpdate};
use swarm_core::LocalFrame;
use swarm_core::Vec2;
use swarm_core::wire::WorldFrame;
use swarm_record::view::{AREA_POINTS, AREA_REDRAW_M, BELIEF, MAP_HZ, area_geojson, area_scene, buoys_scene, class_colour, colour, level, location, lon_lat, timestamp};

use crate::recorder::{BuoyTopic, Recorder};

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

impl Recorder {
    /// The view's share of a tick that draws the buoys: the shore and the site with the first,
    /// the area when it has moved, the buoys.
    pub(super) fn view(&mut self, frame: &WorldFrame) -> anyhow::Result<()> {
        let t = frame.t_ns;
        let at = self.utc(t);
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
            let shore = SceneEntity { timestamp: timestamp(at), frame_id: "map".into(), id: "shore".into(), lines, ..Default::default() };
            self.write("/scene/shore", t, &SceneUpdate { deletions: vec![], entities: vec![shore] })?;
            let site = water_geojson(&self.view.frame, &water);
            self.write("/map/site", t, &GeoJson { geojson: site })?;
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
