//! Site files: the real water of a trial, in GeoJSON (RFC 7946, longitude then latitude, WGS 84).
//!
//! A site is a `FeatureCollection` whose features say what they are in `properties.role`:
//!
//! | role | geometry | properties |
//! |---|---|---|
//! | `water` (one or more) | `Polygon` (islands as holes) or `MultiPolygon` | `name`, `source` |
//! | `area` (at most one) | `Polygon`, or a `Point` at the area's centre | the `[area]` keys: `shape`, `r0_m`, `axis_deg`, `omega_rad_per_s`, `alpha`, `radius_m` |
//! | `launch` (any) | `Point` | `name` (what `[[fleet]] launch` names) |
//! | `ground_station` (at most one) | `Point` | |
//! | `datum` (at most one) | `Point` | the local frame's origin; default: the ground station |
//!
//! Everything is turned into local east/north metres from the datum as it loads, so the rest of
//! the testbed never sees a latitude. `docs/site.md` has a worked example.

use std::path::{Path, PathBuf};

use geojson::{Feature, GeoJson, GeometryValue, Position};
use serde_json::{Map, Value};
use swarm_core::{LatLon, LocalFrame};
use world_model::shore::{Water, WaterBody};

use crate::{AreaSection, MAX_OFFSET_M, ScenarioError};

/// A named launch point.
#[derive(Debug, Clone, PartialEq)]
pub struct Launch {
    pub name: String,
    pub position_m: [f64; 2],
}

/// A site file, in the local frame of its datum.
#[derive(Debug, Clone)]
pub struct Site {
    pub file: PathBuf,
    /// The first water feature's `name`, or the file's stem.
    pub name: String,
    /// Where the outline comes from, as the file says (`source` of the water features).
    pub sources: Vec<String>,
    pub datum: LatLon,
    pub water: Water,
    pub area: Option<AreaSection>,
    pub launches: Vec<Launch>,
    pub ground_station_m: Option<[f64; 2]>,
}

impl Site {
    pub fn launch(&self, name: &str) -> Option<&Launch> {
        self.launches.iter().find(|l| l.name == name)
    }
}

fn error(file: &Path, field: impl Into<String>, message: impl Into<String>) -> ScenarioError {
    ScenarioError { file: file.to_owned(), line: None, field: field.into(), message: message.into() }
}

/// Reads and checks a site file.
pub fn load(file: &Path) -> Result<Site, ScenarioError> {
    let text = crate::read::read_text(file, "site file", crate::read::MAX_SITE_BYTES)?;
    parse(file, &text)
}

/// Parses a site file's text; `file` names it in errors.
pub fn parse(file: &Path, text: &str) -> Result<Site, ScenarioError> {
    let features = features(file, text)?;
    let roles = roles(file, &features)?;
    let only_one = |role: &str| -> Result<Option<usize>, ScenarioError> {
        let mut found = roles.iter().enumerate().filter(|(_, r)| **r == role).map(|(i, _)| i);
        let first = found.next();
        match found.next() {
            Some(second) => Err(error(file, format!("features.{second}.properties.role"), format!("a site has at most one {role} (the first is feature {})", first.unwrap_or(0)))),
            None => Ok(first),
        }
    };
    let datum_at = only_one("datum")?;
    let station_at = only_one("ground_station")?;
    let area_at = only_one("area")?;
    // The datum first: every other point is placed relative to it.
    let datum = match datum_at.or(station_at) {
        Some(i) => lat_lon(file, &coordinates_of(i), &point_of(file, i, &features[i])?)?,
        None => return Err(error(file, "features", "needs a datum or a ground_station point: the local frame's origin")),
    };
    let placer = Placer { file, frame: LocalFrame::new(datum) };
    let mut water = WaterFeatures::default();
    let mut launches: Vec<Launch> = Vec::new();
    for (i, f) in features.iter().enumerate() {
        match roles[i] {
            "water" => water.add(&placer, i, f)?,
            "launch" => launches.push(placer.launch(i, f, &launches)?),
            _ => {}
        }
    }
    if water.bodies.is_empty() {
        return Err(error(file, "features", "a site needs at least one water feature"));
    }
    let ground_station_m = station_at.map(|i| placer.local(&coordinates_of(i), &point_of(file, i, &features[i])?)).transpose()?;
    let area = area_at.map(|i| placer.area(i, &features[i])).transpose()?;
    Ok(Site {
        file: file.to_owned(),
        name: water.name.unwrap_or_else(|| file.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default()),
        sources: water.sources,
        datum,
        water: Water::new(water.bodies),
        area,
        launches,
        ground_station_m,
    })
}

/// The features of a site file's FeatureCollection, or where its text is not one.
fn features(file: &Path, text: &str) -> Result<Vec<Feature>, ScenarioError> {
    let geojson: GeoJson = text.parse().map_err(|e: geojson::Error| {
        let line = match &e {
            geojson::Error::MalformedGeoJson(j) if j.line() > 0 => Some(j.line()),
            _ => None,
        };
        ScenarioError { file: file.to_owned(), line, field: String::new(), message: format!("not GeoJSON: {e}") }
    })?;
    match geojson {
        GeoJson::FeatureCollection(collection) => Ok(collection.features),
        _ => Err(error(file, "", "a site file is a FeatureCollection")),
    }
}

fn coordinates_of(i: usize) -> String {
    format!("features.{i}.geometry.coordinates")
}

/// Feature `i`'s position, which its role makes a Point.
fn point_of(file: &Path, i: usize, f: &Feature) -> Result<Position, ScenarioError> {
    match f.geometry.as_ref().map(|g| &g.value) {
        Some(GeometryValue::Point { coordinates }) => Ok(coordinates.clone()),
        _ => Err(error(file, format!("features.{i}.geometry"), format!("a {} is a Point", role_of(f).unwrap_or("feature")))),
    }
}

/// The water features gathered: their bodies, the sources they cite and the first one's name.
#[derive(Default)]
struct WaterFeatures {
    bodies: Vec<WaterBody>,
    sources: Vec<String>,
    name: Option<String>,
}

impl WaterFeatures {
    fn add(&mut self, placer: &Placer, i: usize, f: &Feature) -> Result<(), ScenarioError> {
        let at = coordinates_of(i);
        match f.geometry.as_ref().map(|g| &g.value) {
            Some(GeometryValue::Polygon { coordinates }) => self.bodies.push(placer.polygon(&at, coordinates)?),
            Some(GeometryValue::MultiPolygon { coordinates }) => {
                for (k, p) in coordinates.iter().enumerate() {
                    self.bodies.push(placer.polygon(&format!("{at}.{k}"), p)?);
                }
            }
            _ => return Err(error(placer.file, format!("features.{i}.geometry"), "water is a Polygon or a MultiPolygon")),
        }
        if let Some(s) = f.property("source").and_then(Value::as_str) {
            self.sources.push(s.to_owned());
        }
        if self.name.is_none() {
            self.name = f.property("name").and_then(Value::as_str).map(str::to_owned);
        }
        Ok(())
    }
}

/// Places a site's positions in the local frame of its datum, naming the field of any it refuses.
struct Placer<'a> {
    file: &'a Path,
    frame: LocalFrame,
}

impl Placer<'_> {
    fn local(&self, field: &str, p: &Position) -> Result<[f64; 2], ScenarioError> {
        let v = self.frame.to_local(lat_lon(self.file, field, p)?);
        if v.x.abs() > MAX_OFFSET_M || v.y.abs() > MAX_OFFSET_M {
            return Err(error(self.file, field, format!("lies {:.1} km from the datum: a site spans at most {} km", v.norm() / 1000.0, MAX_OFFSET_M / 1000.0)));
        }
        Ok([v.x, v.y])
    }

    fn ring(&self, field: &str, positions: &[Position]) -> Result<Vec<[f64; 2]>, ScenarioError> {
        if positions.len() < 4 || positions.first() != positions.last() {
            return Err(error(
                self.file,
                field,
                format!("a ring is closed and has at least 4 positions (RFC 7946 3.1.6), got {} {}", positions.len(), if positions.first() != positions.last() { "not closed" } else { "positions" }),
            ));
        }
        positions.iter().enumerate().map(|(k, p)| self.local(&format!("{field}.{k}"), p)).collect()
    }

    fn polygon(&self, field: &str, rings: &[Vec<Position>]) -> Result<WaterBody, ScenarioError> {
        let (outline, islands) = rings.split_first().ok_or_else(|| error(self.file, field, "a polygon needs an outline"))?;
        let positions: usize = rings.iter().map(Vec::len).sum();
        if positions > MAX_SITE_POSITIONS {
            return Err(error(self.file, field, format!("{positions} positions: a water polygon has at most {MAX_SITE_POSITIONS}")));
        }
        let islands_m = islands.iter().enumerate().map(|(k, r)| self.ring(&format!("{field}.{}", k + 1), r)).collect::<Result<_, _>>()?;
        let body = WaterBody { outline_m: self.ring(&format!("{field}.0"), outline)?, islands_m };
        uncrossed(self.file, field, body)
    }

    /// Launch feature `i`, named uniquely among the `earlier` ones.
    fn launch(&self, i: usize, f: &Feature, earlier: &[Launch]) -> Result<Launch, ScenarioError> {
        let position_m = self.local(&coordinates_of(i), &point_of(self.file, i, f)?)?;
        let name = f.property("name").and_then(Value::as_str).map_or_else(|| format!("launch{}", earlier.len()), str::to_owned);
        if earlier.iter().any(|l| l.name == name) {
            return Err(error(self.file, format!("features.{i}.properties.name"), format!("two launch points are named {name:?}")));
        }
        Ok(Launch { name, position_m })
    }

    /// The area feature as an `[area]` table: its properties are the table's keys, its geometry
    /// the centre (a Point) or the vertices (a Polygon, shape `polygon`).
    fn area(&self, i: usize, f: &Feature) -> Result<AreaSection, ScenarioError> {
        let file = self.file;
        let at = coordinates_of(i);
        let mut table: Map<String, Value> = f.properties.clone().unwrap_or_default();
        table.remove("role");
        table.remove("name");
        match f.geometry.as_ref().map(|g| &g.value) {
            Some(GeometryValue::Point { coordinates }) => {
                table.insert("center_m".into(), serde_json::json!(self.local(&at, coordinates)?));
            }
            Some(GeometryValue::Polygon { coordinates }) => {
                if coordinates.len() != 1 {
                    return Err(error(file, &at, "a target area has no holes"));
                }
                let mut vertices = self.ring(&format!("{at}.0"), &coordinates[0])?;
                vertices.pop();
                table.entry("shape").or_insert_with(|| "polygon".into());
                table.insert("vertices_m".into(), serde_json::json!(vertices));
            }
            _ => return Err(error(file, format!("features.{i}.geometry"), "an area is a Point (its centre) or a Polygon")),
        }
        serde_json::from_value(Value::Object(table)).map_err(|e| error(file, format!("features.{i}.properties"), format!("not an [area] table: {e}")))
    }
}

/// `body` if its rings (outline and islands) cross nowhere; else where they do, as an error.
fn uncrossed(file: &Path, field: &str, body: WaterBody) -> Result<WaterBody, ScenarioError> {
    let rings: Vec<&[[f64; 2]]> = std::iter::once(body.outline_m.as_slice()).chain(body.islands_m.iter().map(Vec::as_slice)).collect();
    let Some(((ra, ea), (rb, eb), p)) = first_crossing(&rings) else { return Ok(body) };
    let edge = |r: usize, e: usize| format!("{field}.{r}, between positions {e} and {}", e + 1);
    let message = format!("the water's outline crosses itself near [{:.1}, {:.1}] m ({} and {}): a polygon's rings may not cross", p[0], p[1], edge(ra, ea), edge(rb, eb));
    Err(error(file, field, message))
}

/// The most positions a water polygon may have (its outline and islands together): the check
/// that its rings do not cross is quick far beyond, and a surveyed shore needs far fewer.
pub const MAX_SITE_POSITIONS: usize = 100_000;

/// The first two edges of `rings` (closed: each ring's last position is its first) that cross,
/// as (ring, edge) twice and a point near the crossing: a sweep along x, each edge against the
/// edges whose x-extents overlap its own.
fn first_crossing(rings: &[&[[f64; 2]]]) -> Option<((usize, usize), (usize, usize), [f64; 2])> {
    let v = |p: [f64; 2]| swarm_core::Vec2::new(p[0], p[1]);
    let mut edges: Vec<(f64, f64, usize, usize)> = Vec::new();
    for (r, ring) in rings.iter().enumerate() {
        for e in 0..ring.len().saturating_sub(1) {
            let (a, b) = (ring[e], ring[e + 1]);
            edges.push((a[0].min(b[0]), a[0].max(b[0]), r, e));
        }
    }
    edges.sort_by(|x, y| x.0.total_cmp(&y.0));
    let segment = |r: usize, e: usize| (rings[r][e], rings[r][e + 1]);
    for (i, &(_, x_max, ra, ea)) in edges.iter().enumerate() {
        for &(x_min, _, rb, eb) in &edges[i + 1..] {
            if x_min > x_max {
                break;
            }
            // Neighbours in one ring share a position: they may meet there.
            let last = rings[ra].len().saturating_sub(2);
            if ra == rb && (ea.abs_diff(eb) == 1 || (ea.min(eb) == 0 && ea.max(eb) == last)) {
                continue;
            }
            let ((a, b), (c, d)) = (segment(ra, ea), segment(rb, eb));
            if swarm_core::segments_cross(v(a), v(b), v(c), v(d)) {
                let near = [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0];
                return Some(((ra, ea), (rb, eb), near));
            }
        }
    }
    None
}

/// Each feature's role, which every feature must have, and of the five a site knows.
fn roles<'a>(file: &Path, features: &'a [Feature]) -> Result<Vec<&'a str>, ScenarioError> {
    features
        .iter()
        .enumerate()
        .map(|(i, f)| {
            let role = role_of(f).ok_or_else(|| error(file, format!("features.{i}.properties.role"), "every feature needs a role: water, area, launch, ground_station or datum"))?;
            if !["water", "area", "launch", "ground_station", "datum"].contains(&role) {
                return Err(error(file, format!("features.{i}.properties.role"), format!("unknown role {role:?}: water, area, launch, ground_station or datum")));
            }
            Ok(role)
        })
        .collect()
}

fn role_of(f: &Feature) -> Option<&str> {
    f.property("role").and_then(Value::as_str)
}

fn lat_lon(file: &Path, field: &str, p: &Position) -> Result<LatLon, ScenarioError> {
    let &[lon, lat, ..] = p.as_slice() else {
        return Err(error(file, field, "a position has a longitude and a latitude"));
    };
    if !(-180.0..=180.0).contains(&lon) || !(-90.0..=90.0).contains(&lat) {
        return Err(error(file, field, format!("[{lon}, {lat}] is not a longitude and a latitude (RFC 7946 puts longitude first)")));
    }
    Ok(LatLon { lat_deg: lat, lon_deg: lon })
}

#[cfg(test)]
mod tests {
    use super::*;
    use swarm_core::Vec2;

    /// A square lake about 200 m across, an island in it, its datum at its south-west corner.
    const LAKE: &str = r#"{"type": "FeatureCollection", "features": [
      {"type": "Feature", "properties": {"role": "water", "name": "Test lake", "source": "drawn for the test"},
       "geometry": {"type": "Polygon", "coordinates": [
         [[103.9300, 1.3400], [103.9318, 1.3400], [103.9318, 1.3418], [103.9300, 1.3418], [103.9300, 1.3400]],
         [[103.9308, 1.3408], [103.9310, 1.3408], [103.9310, 1.3410], [103.9308, 1.3410], [103.9308, 1.3408]]]}},
      {"type": "Feature", "properties": {"role": "datum"}, "geometry": {"type": "Point", "coordinates": [103.9300, 1.3400]}},
      {"type": "Feature", "properties": {"role": "ground_station"}, "geometry": {"type": "Point", "coordinates": [103.9301, 1.3401]}},
      {"type": "Feature", "properties": {"role": "launch", "name": "jetty"}, "geometry": {"type": "Point", "coordinates": [103.9302, 1.3402]}},
      {"type": "Feature", "properties": {"role": "area", "shape": "peanut", "r0_m": 20.0, "omega_rad_per_s": 0.01},
       "geometry": {"type": "Point", "coordinates": [103.9313, 1.3413]}}
    ]}"#;

    fn parse_text(text: &str) -> Result<Site, ScenarioError> {
        parse(Path::new("lake.geojson"), text)
    }

    #[test]
    fn a_site_is_placed_in_metres_from_its_datum() {
        let site = parse_text(LAKE).unwrap();
        assert_eq!(site.name, "Test lake");
        assert_eq!(site.datum, LatLon { lat_deg: 1.34, lon_deg: 103.93 });
        // 0.0001 degree is 11.13 m of longitude at 1.34 N (cos 1.34 deg = 0.99973) and 11.06 m of
        // latitude (WGS 84 meridian arc near the equator): hand figures from the ellipsoid.
        let [x, y] = site.ground_station_m.unwrap();
        assert!((x - 11.13).abs() < 0.01 && (y - 11.06).abs() < 0.01, "{x} {y}");
        assert_eq!(site.launch("jetty").unwrap().position_m.map(|c| (c / 2.0 * 100.0).round() / 100.0), [11.13, 11.06]);
        let area = site.area.unwrap();
        assert_eq!(area.shape, crate::Shape::Peanut);
        assert!((area.center_m[0] - 144.7).abs() < 0.1 && (area.center_m[1] - 143.8).abs() < 0.1, "{:?}", area.center_m);
        assert!(site.water.contains(Vec2::new(50.0, 50.0)));
        assert!(!site.water.contains(Vec2::new(100.0, 100.0)), "the island");
        assert!(!site.water.contains(Vec2::new(-5.0, 50.0)), "west of the shore");
    }

    #[test]
    fn a_bad_site_says_which_feature() {
        let cases = [
            (LAKE.replace(r#""role": "launch""#, r#""role": "pier""#), "features.3.properties.role", "unknown role"),
            (LAKE.replace("[103.9302, 1.3402]", "[1.3402, 103.9302]"), "features.3.geometry.coordinates", "longitude first"),
            (
                LAKE.replace(r#"{"type": "Point", "coordinates": [103.9300, 1.3400]}"#, r#"{"type": "LineString", "coordinates": [[103.93, 1.34], [103.9301, 1.34]]}"#),
                "features.1.geometry",
                "is a Point",
            ),
            (LAKE.replace(", [103.9300, 1.3400]]", "]"), "features.0.geometry.coordinates.0", "closed"),
            (LAKE.replace(r#""r0_m": 20.0"#, r#""r0": 20.0"#), "features.4.properties", "unknown field"),
            (LAKE.replace(r#""role": "datum""#, r#""role": "ground_station""#), "features.2.properties.role", "at most one"),
        ];
        for (text, field, words) in cases {
            let e = parse_text(&text).expect_err(field);
            assert_eq!(e.field, field, "{e}");
            assert!(e.message.contains(words), "{field}: {e}");
            assert!(e.to_string().starts_with("lake.geojson"), "{e}");
        }
        assert!(parse_text("{\"type\": \"Point\", \"coordinates\": [0, 0]}").unwrap_err().message.contains("FeatureCollection"));
        assert!(parse_text("not json").unwrap_err().message.contains("not GeoJSON"));
    }

    #[test]
    fn arbitrary_bytes_are_an_error_not_a_panic() {
        use proptest::prelude::*;
        proptest!(|(bytes in proptest::collection::vec(any::<u8>(), 0..400))| {
            let _ = parse_text(&String::from_utf8_lossy(&bytes));
        });
        // Mutations of a good file: each position's byte replaced.
        for k in (0..LAKE.len()).step_by(7) {
            let mut b = LAKE.as_bytes().to_vec();
            b[k] = b'9';
            let _ = parse_text(&String::from_utf8_lossy(&b));
        }
    }

    #[test]
    fn water_whose_rings_cross_is_refused_with_where() {
        // A bow tie: the outline's second and fourth edges cross at the lake's middle.
        let bowtie = LAKE.replacen(
            "[[103.9300, 1.3400], [103.9318, 1.3400], [103.9318, 1.3418], [103.9300, 1.3418], [103.9300, 1.3400]],",
            "[[103.9300, 1.3400], [103.9318, 1.3400], [103.9300, 1.3418], [103.9318, 1.3418], [103.9300, 1.3400]],",
            1,
        );
        let e = parse_text(&bowtie).unwrap_err();
        assert_eq!(e.field, "features.0.geometry.coordinates");
        assert!(e.message.contains("crosses itself") && e.message.contains("features.0.geometry.coordinates.0, between positions 1 and 2"), "{e}");
        // An island that reaches across the shore.
        let island_across = LAKE.replacen("[103.9308, 1.3408], [103.9310, 1.3408]", "[103.9308, 1.3408], [103.9330, 1.3408]", 1);
        let e = parse_text(&island_across).unwrap_err();
        assert!(e.message.contains("coordinates.0") && e.message.contains("coordinates.1"), "{e}");
        // The lake itself, with its island inside, is fine.
        assert!(parse_text(LAKE).is_ok());
    }

    #[test]
    fn a_site_file_is_read_only_if_it_is_a_regular_file_of_sensible_size() {
        for (path, says) in [("/dev/zero", "a character device"), ("/", "a directory")] {
            let e = load(Path::new(path)).unwrap_err();
            assert!(e.message.contains(says) && e.file == Path::new(path), "{e}");
        }
        let dir = std::env::temp_dir().join(format!("bst-site-read-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let fifo = dir.join("pipe.geojson");
        nix_mkfifo(&fifo);
        // Opening a named pipe for reading would block until a writer came: it is refused first.
        let e = load(&fifo).unwrap_err();
        assert!(e.message.contains("a named pipe"), "{e}");
        let big = dir.join("big.geojson");
        std::fs::File::create(&big).unwrap().set_len(crate::read::MAX_SITE_BYTES + 1).unwrap();
        let e = load(&big).unwrap_err();
        assert!(e.message.contains("bytes: at most"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    fn nix_mkfifo(path: &Path) {
        let status = std::process::Command::new("mkfifo").arg(path).status().expect("mkfifo");
        assert!(status.success());
    }
}
