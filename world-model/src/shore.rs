//! The shore: where the water of a site is, in the local east/north frame. A buoy that would
//! leave the water runs aground at the shoreline and stays there (`world` stops it and says so).
//! The outlines come from a site file (`docs/site.md`); without one the water has no shore.

use geo::{Contains, Coord, Distance, Euclidean, LineString, MultiPolygon, Point, Polygon};
use serde::{Deserialize, Serialize};
use swarm_core::Vec2;

/// One body of water: its outline and its islands, each a closed ring of local metres.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WaterBody {
    pub outline_m: Vec<[f64; 2]>,
    #[serde(default)]
    pub islands_m: Vec<Vec<[f64; 2]>>,
}

/// The water of a site: one or more bodies.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(from = "Vec<WaterBody>", into = "Vec<WaterBody>")]
pub struct Water {
    bodies: Vec<WaterBody>,
    shape: MultiPolygon<f64>,
}

impl From<Vec<WaterBody>> for Water {
    fn from(bodies: Vec<WaterBody>) -> Self {
        let ring = |r: &[[f64; 2]]| LineString::from(r.iter().map(|p| Coord { x: p[0], y: p[1] }).collect::<Vec<_>>());
        let shape = MultiPolygon::new(bodies.iter().map(|b| Polygon::new(ring(&b.outline_m), b.islands_m.iter().map(|i| ring(i)).collect())).collect());
        Self { bodies, shape }
    }
}

impl From<Water> for Vec<WaterBody> {
    fn from(w: Water) -> Self {
        w.bodies
    }
}

/// How finely [`Water::shoreline_on`] finds where a path leaves the water, m.
const SHORELINE_RESOLUTION_M: f64 = 0.01;

impl Water {
    pub fn new(bodies: Vec<WaterBody>) -> Self {
        bodies.into()
    }

    pub fn bodies(&self) -> &[WaterBody] {
        &self.bodies
    }

    /// Whether `p` is on the water (strictly inside an outline and outside its islands).
    pub fn contains(&self, p: Vec2) -> bool {
        self.shape.contains(&Point::new(p.x, p.y))
    }

    /// The last point on the water of the straight path from `from` (on the water) to `to` (not),
    /// to within a centimetre: where a buoy on that path runs aground.
    pub fn shoreline_on(&self, from: Vec2, to: Vec2) -> Vec2 {
        let (mut wet, mut dry) = (0.0, 1.0);
        let length = (to - from).norm();
        while (dry - wet) * length > SHORELINE_RESOLUTION_M {
            let mid = 0.5 * (wet + dry);
            if self.contains(from + (to - from) * mid) {
                wet = mid;
            } else {
                dry = mid;
            }
        }
        from + (to - from) * wet
    }

    /// Distance from `p` to the nearest shoreline (an outline or an island's), m.
    pub fn distance_to_shore_m(&self, p: Vec2) -> f64 {
        let point = Point::new(p.x, p.y);
        self.shape.iter().flat_map(|poly| std::iter::once(poly.exterior()).chain(poly.interiors())).map(|ring| Euclidean.distance(&point, ring)).fold(f64::INFINITY, f64::min)
    }

    /// The bounding box of every outline, `[min, max]`.
    pub fn bounds_m(&self) -> [Vec2; 2] {
        let mut lo = Vec2::repeat(f64::INFINITY);
        let mut hi = Vec2::repeat(f64::NEG_INFINITY);
        for p in self.bodies.iter().flat_map(|b| &b.outline_m) {
            lo = lo.inf(&Vec2::from(*p));
            hi = hi.sup(&Vec2::from(*p));
        }
        [lo, hi]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 100 m square lake with a 20 m square island in its middle.
    fn lake() -> Water {
        Water::new(vec![WaterBody {
            outline_m: vec![[0.0, 0.0], [100.0, 0.0], [100.0, 100.0], [0.0, 100.0], [0.0, 0.0]],
            islands_m: vec![vec![[40.0, 40.0], [60.0, 40.0], [60.0, 60.0], [40.0, 60.0], [40.0, 40.0]]],
        }])
    }

    #[test]
    fn the_island_and_the_land_around_are_not_water() {
        let w = lake();
        assert!(w.contains(Vec2::new(10.0, 10.0)));
        assert!(!w.contains(Vec2::new(50.0, 50.0)), "the island");
        assert!(!w.contains(Vec2::new(-1.0, 50.0)), "beyond the shore");
        assert!(!w.contains(Vec2::new(100.0, 50.0)), "the shoreline itself");
    }

    #[test]
    fn a_path_onto_the_shore_ends_at_the_shoreline() {
        let w = lake();
        let p = w.shoreline_on(Vec2::new(90.0, 50.0), Vec2::new(110.0, 50.0));
        assert!((p.x - 100.0).abs() <= SHORELINE_RESOLUTION_M && p.x < 100.0 && p.y == 50.0, "{p}");
        let q = w.shoreline_on(Vec2::new(30.0, 50.0), Vec2::new(45.0, 50.0));
        assert!((q.x - 40.0).abs() <= SHORELINE_RESOLUTION_M && w.contains(q), "onto the island: {q}");
        // Out through the corner at the origin, on a path whose ends are opposite about it.
        let r = w.shoreline_on(Vec2::new(2.0, 50.0), Vec2::new(-2.0, -50.0));
        assert!(r.norm() <= 2.0 * SHORELINE_RESOLUTION_M && w.contains(r), "through the corner: {r}");
        assert_eq!(w.bodies().len(), 1);
        assert_eq!(w.bodies()[0].islands_m.len(), 1);
    }

    #[test]
    fn distances_to_the_outline_and_to_the_island() {
        let w = lake();
        assert!((w.distance_to_shore_m(Vec2::new(10.0, 50.0)) - 10.0).abs() < 1e-12);
        assert!((w.distance_to_shore_m(Vec2::new(35.0, 50.0)) - 5.0).abs() < 1e-12, "the island is nearer");
        assert_eq!(w.bounds_m(), [Vec2::new(0.0, 0.0), Vec2::new(100.0, 100.0)]);
    }

    #[test]
    fn survives_its_own_serialisation() {
        let w = lake();
        let text = serde_json::to_string(&w).unwrap();
        let back: Water = serde_json::from_str(&text).unwrap();
        assert_eq!(back, w);
        assert!(!back.contains(Vec2::new(50.0, 50.0)));
    }
}
