//! What a viewer draws, made once for the recording (the orchestrator's, from the truth) and the
//! field log (the buoy's, from what it believes), so that one layout opens both: the 3D panel's
//! scene of buoys and the area's boundary, the Map panel's locations and GeoJSON.

use foxglove::messages::{Color, GeoJson, LinePrimitive, LocationFix, Point3, Pose, Quaternion, SceneEntity, SceneUpdate, SpherePrimitive, Timestamp, Vector3};
use swarm_core::{LatLon, LocalFrame, Vec2};

/// How often a viewer's map gets each buoy's location, a second of simulated time.
pub const MAP_HZ: f64 = 2.0;

/// The area is drawn again when a point of its boundary has moved more than this, m: a tenth of
/// the smallest sensing radius the scenarios use, and the width of the line drawn.
pub const AREA_REDRAW_M: f64 = 0.25;

/// Points on the area's drawn boundary (the metrics use their own, finer).
pub const AREA_POINTS: usize = 120;

/// A foxglove timestamp of ns since the Unix epoch.
pub fn timestamp(unix_ns: u64) -> Option<Timestamp> {
    Some(Timestamp::new((unix_ns / 1_000_000_000) as u32, (unix_ns % 1_000_000_000) as u32))
}

pub fn colour(r: f64, g: f64, b: f64) -> Option<Color> {
    Some(Color { r, g, b, a: 1.0 })
}

/// A v1 black, a v2 red, a buoy out of the run grey; a buoy's belief blue.
pub fn class_colour(alive: bool, class: &str) -> Option<Color> {
    match (alive, class) {
        (false, _) => colour(0.5, 0.5, 0.5),
        (true, "v2") => colour(0.85, 0.15, 0.15),
        _ => colour(0.1, 0.1, 0.1),
    }
}

pub const BELIEF: (f64, f64, f64) = (0.1, 0.5, 0.95);

pub fn flat(x: f64, y: f64) -> Option<Vector3> {
    Some(Vector3 { x, y, z: 0.0 })
}

pub fn level() -> Option<Pose> {
    Some(Pose { position: flat(0.0, 0.0), orientation: Some(Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 }) })
}

/// A closed ring of local points as GeoJSON's `[lon, lat]` positions, first point again last.
pub fn lon_lat(frame: &LocalFrame, ring: impl IntoIterator<Item = Vec2>) -> Vec<[f64; 2]> {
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

/// The target area's boundary (local metres) as the map's GeoJSON.
pub fn area_geojson(frame: &LocalFrame, ring: &[Vec2]) -> GeoJson {
    let feature = serde_json::json!({"type": "Feature", "properties": {"role": "area", "name": "target area"}, "geometry": {"type": "Polygon", "coordinates": [lon_lat(frame, ring.iter().copied())]}});
    GeoJson { geojson: serde_json::json!({"type": "FeatureCollection", "features": [feature]}).to_string() }
}

/// The target area's boundary as the 3D panel's closed line.
pub fn area_scene(unix_ns: u64, ring: &[Vec2]) -> SceneUpdate {
    let line = LinePrimitive {
        pose: level(),
        thickness: 1.0,
        points: ring.iter().chain(ring.first()).map(|p| Point3 { x: p.x, y: p.y, z: 0.0 }).collect(),
        color: colour(0.1, 0.4, 0.9),
        ..Default::default()
    };
    SceneUpdate { deletions: vec![], entities: vec![SceneEntity { timestamp: timestamp(unix_ns), frame_id: "map".into(), id: "area".into(), lines: vec![line], ..Default::default() }] }
}

/// Buoys on the 3D panel: each at a local position, heading, in its colour.
pub fn buoys_scene(unix_ns: u64, buoys: &[(Vec2, f64, Option<Color>)]) -> SceneUpdate {
    let spheres = buoys
        .iter()
        .map(|(p, heading, color)| SpherePrimitive {
            pose: Some(Pose { position: flat(p.x, p.y), orientation: Some(Quaternion { x: 0.0, y: 0.0, z: (heading / 2.0).sin(), w: (heading / 2.0).cos() }) }),
            size: Some(Vector3 { x: 1.0, y: 1.0, z: 1.0 }),
            color: *color,
        })
        .collect();
    SceneUpdate { deletions: vec![], entities: vec![SceneEntity { timestamp: timestamp(unix_ns), frame_id: "map".into(), id: "buoys".into(), spheres, ..Default::default() }] }
}

/// A location for the Map panel.
pub fn location(unix_ns: u64, at: LatLon, heading_rad: Option<f64>, color: Option<Color>) -> LocationFix {
    LocationFix { timestamp: timestamp(unix_ns), frame_id: "map".into(), latitude: at.lat_deg, longitude: at.lon_deg, heading: heading_rad, color, ..Default::default() }
}
