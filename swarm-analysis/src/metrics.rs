//! The paper's two coverage metrics, computed exactly on polygons.
//!
//! - `P_T = S / (A_LVC N)`: `A_LVC` the largest Voronoi cell after clipping the tessellation to the
//!   (possibly non-convex) target area. Each clipped cell is the area polygon cut by the agent's
//!   bisector half-planes. `geo`'s own `Voronoi` (0.34) was tried first and rejected: it extends
//!   the unbounded cells by only twice the sites' own extent, so a swarm still bunched at its launch
//!   point inside a large area gets truncated outer cells and a wrong `P_T` (see the
//!   `bunched_swarm_in_a_large_area` test).
//! - `P_C`: the area of the union of the agents' sensing disks (radius `R_s`) within the target
//!   area, over `S`. Every agent's disk has the same radius, so a point of the area is in the
//!   union exactly when it is within `R_s` of its nearest agent: the union within the area is
//!   each clipped Voronoi cell intersected with its own agent's disk, and those pieces do not
//!   overlap. Each piece is a polygon against an exact circle (summed edge by edge), so the
//!   disks are not approximated at all. (It was the union of 96-gons by `geo`'s boolean
//!   operations: 40 % of the recorder's time at 100 buoys, and the largest part of `P_C`'s cost;
//!   the test `coverage_is_the_union_of_the_disks` checks the two agree.)
//!
//! The curved target areas are polygons with [`AREA_VERTICES`] vertices. The tests below bound the
//! error this leaves against exact cases.

use swarm_core::shoelace;
use swarm_core::{Area, Vec2};

/// Vertices of a curved target area's boundary. The peanut's polygon area is within 1e-5 of
/// `pi R0^2` at this resolution (see `swarm_core::area` tests).
pub const AREA_VERTICES: usize = 720;

/// The default sensing radius: the equal-area radius `sqrt(S / (pi N))`, at which the `N` disks
/// together have exactly the target's surface (`R_s = R0 / sqrt(N)` for the peanut).
pub fn equal_area_radius(surface_m2: f64, n_agents: usize) -> f64 {
    (surface_m2 / (std::f64::consts::PI * n_agents.max(1) as f64)).sqrt()
}

/// A target area prepared for metric evaluation.
pub struct MetricArea {
    boundary: Vec<Vec2>,
    surface_m2: f64,
}

/// Both metrics at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Performance {
    pub p_t: f64,
    pub p_c: f64,
}

impl MetricArea {
    pub fn new(area: &Area) -> Self {
        let boundary = area.boundary(AREA_VERTICES);
        let surface_m2 = shoelace(&boundary).abs();
        Self { boundary, surface_m2 }
    }

    /// The surface of the polygon the metrics use (within 1e-5 of the exact `S`).
    pub fn surface_m2(&self) -> f64 {
        self.surface_m2
    }

    pub fn performance(&self, positions: &[Vec2], sensing_radius_m: f64) -> Performance {
        if positions.is_empty() {
            return Performance { p_t: 0.0, p_c: 0.0 };
        }
        let (tree, cells) = self.cells(positions);
        Performance { p_t: self.p_t(&cells), p_c: self.p_c(positions, &tree, &cells, sensing_radius_m) }
    }

    /// `P_T`. With no agents, 0.
    pub fn tessellation(&self, positions: &[Vec2]) -> f64 {
        if positions.is_empty() {
            return 0.0;
        }
        self.p_t(&self.cells(positions).1)
    }

    /// `P_C` for sensing radius `sensing_radius_m`.
    pub fn coverage(&self, positions: &[Vec2], sensing_radius_m: f64) -> f64 {
        if positions.is_empty() {
            return 0.0;
        }
        let (tree, cells) = self.cells(positions);
        self.p_c(positions, &tree, &cells, sensing_radius_m)
    }

    /// Every agent's clipped cell, and the tree of the agents it was found with.
    fn cells(&self, positions: &[Vec2]) -> (Tree, Vec<Vec<Vec2>>) {
        let tree = tree_of(positions);
        let cells = (0..positions.len()).map(|i| self.clipped_cell(positions, &tree, i)).collect();
        (tree, cells)
    }

    fn p_t(&self, cells: &[Vec<Vec2>]) -> f64 {
        let largest = cells.iter().map(|c| shoelace(c).abs()).fold(0.0, f64::max);
        if largest <= 0.0 {
            return 0.0;
        }
        self.surface_m2 / (largest * cells.len() as f64)
    }

    /// Each agent's clipped cell within its own disk. Agents at one point share one cell (see
    /// [`Self::clipped_cell`]) and one disk: only the first of them counts it.
    fn p_c(&self, positions: &[Vec2], tree: &Tree, cells: &[Vec<Vec2>], sensing_radius_m: f64) -> f64 {
        let covered: f64 = (0..positions.len())
            .filter(|&i| tree.locate_all_at_point([positions[i].x, positions[i].y]).all(|other| other.data >= i))
            .map(|i| polygon_in_disk_area(&cells[i], positions[i], sensing_radius_m))
            .sum();
        covered / self.surface_m2
    }

    /// The area of agent `i`'s Voronoi cell within the target area: the area polygon clipped by
    /// the bisector half-plane of every other agent (Sutherland-Hodgman, which is exact for a
    /// non-convex subject against a convex clip: pieces that fall apart stay joined by zero-width
    /// bridges that add no area). Coincident agents split nothing and each get the shared cell.
    ///
    /// The others are taken nearest first (from `tree`), and the clipping stops at the first
    /// whose bisector lies beyond the cell's farthest vertex: it and every farther one leave the
    /// cell whole. So a cell costs its neighbours, not the swarm (at 300 buoys this was 41 % of
    /// the recorder's time).
    fn clipped_cell(&self, positions: &[Vec2], tree: &Tree, i: usize) -> Vec<Vec2> {
        let own = positions[i];
        let mut poly: Vec<Vec2> = self.boundary.clone();
        let mut next = Vec::with_capacity(poly.len() + 8);
        let mut reach = poly.iter().map(|p| (p - own).norm()).fold(0.0, f64::max);
        for neighbour in tree.nearest_neighbor_iter([own.x, own.y]) {
            let (j, other) = (neighbour.data, &positions[neighbour.data]);
            if j == i || *other == own {
                continue;
            }
            if poly.is_empty() || (other - own).norm() > 2.0 * reach {
                break;
            }
            clip_to_bisector(&poly, own, *other, &mut next);
            std::mem::swap(&mut poly, &mut next);
            reach = poly.iter().map(|p| (p - own).norm()).fold(0.0, f64::max);
        }
        poly
    }
}

/// `poly` cut to the side of the bisector of `own` and `other` nearer to `own`, into `out`
/// (cleared first): one step of Sutherland-Hodgman, keeping x with (x - m) . n <= 0.
fn clip_to_bisector(poly: &[Vec2], own: Vec2, other: Vec2, out: &mut Vec<Vec2>) {
    let n = other - own;
    let m = 0.5 * (own + other);
    let side = |p: &Vec2| (p - m).dot(&n);
    out.clear();
    for k in 0..poly.len() {
        let (a, b) = (poly[k], poly[(k + 1) % poly.len()]);
        let (sa, sb) = (side(&a), side(&b));
        if sa <= 0.0 {
            out.push(a);
        }
        if (sa < 0.0 && sb > 0.0) || (sa > 0.0 && sb < 0.0) {
            out.push(a + (b - a) * (sa / (sa - sb)));
        }
    }
}

type Tree = rstar::RTree<rstar::primitives::GeomWithData<[f64; 2], usize>>;

fn tree_of(positions: &[Vec2]) -> Tree {
    rstar::RTree::bulk_load(positions.iter().enumerate().map(|(i, p)| rstar::primitives::GeomWithData::new([p.x, p.y], i)).collect())
}

/// The area of `polygon` (a closed ring, either orientation; zero-width bridges add nothing)
/// within the disk of radius `radius_m` at `center`: edge by edge, the signed area of the
/// triangle (centre, edge) within the circle. Each edge is cut where it crosses the circle; a
/// piece inside adds its triangle, a piece outside the circular sector it subtends.
pub fn polygon_in_disk_area(polygon: &[Vec2], center: Vec2, radius_m: f64) -> f64 {
    let r2 = radius_m * radius_m;
    let cross = |p: Vec2, q: Vec2| p.x * q.y - p.y * q.x;
    let mut twice: f64 = 0.0;
    for k in 0..polygon.len() {
        let (a, b) = (polygon[k] - center, polygon[(k + 1) % polygon.len()] - center);
        let d = b - a;
        // |a + t d|^2 = r^2: t^2 (d.d) + 2 t (a.d) + a.a - r^2 = 0.
        let (qa, qb, qc) = (d.dot(&d), a.dot(&d), a.dot(&a) - r2);
        let mut cuts = [0.0, 1.0, 1.0, 1.0];
        let mut n = 1;
        let disc = qb * qb - qa * qc;
        if qa > 0.0 && disc > 0.0 {
            let root = disc.sqrt();
            for t in [(-qb - root) / qa, (-qb + root) / qa] {
                if t > 0.0 && t < 1.0 {
                    cuts[n] = t;
                    n += 1;
                }
            }
        }
        cuts[n] = 1.0;
        for w in cuts[..=n].windows(2) {
            let (p, q) = (a + d * w[0], a + d * w[1]);
            let mid = a + d * (0.5 * (w[0] + w[1]));
            // Strictly inside: an edge that only touches the circle is outside but for a point.
            // (For a tiny chord the two formulas agree, so rounding at the cuts does not matter.)
            twice += if mid.dot(&mid) < r2 { cross(p, q) } else { r2 * cross(p, q).atan2(p.dot(&q)) };
        }
    }
    0.5 * twice.abs()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;
    use swarm_core::{Disk, Peanut, PolygonArea};

    /// Reproducible numbers uniform in [0, 1).
    fn uniform_from(seed: u64) -> impl FnMut() -> f64 {
        let mut state = seed;
        move || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    fn square(side: f64) -> Area {
        Area::Polygon(PolygonArea::new(vec![Vec2::zeros(), Vec2::new(side, 0.0), Vec2::new(side, side), Vec2::new(0.0, side)]).unwrap())
    }

    #[test]
    fn one_agent_in_a_disk() {
        let m = MetricArea::new(&Area::Disk(Disk::new(2.0, [0.0, 0.0]).unwrap()));
        let agent = [Vec2::new(0.3, -0.2)];
        assert!((m.tessellation(&agent) - 1.0).abs() < 1e-12);
        // A sensing disk of radius 1 wholly inside: P_C = 1 / 4.
        assert!((m.coverage(&agent, 1.0) - 0.25).abs() < 1e-5, "{}", m.coverage(&agent, 1.0));
        // A sensing disk larger than the area covers all of it.
        assert!((m.coverage(&agent, 5.0) - 1.0).abs() < 1e-9);
    }

    #[test]
    fn four_agents_symmetric_in_a_square() {
        let m = MetricArea::new(&square(4.0));
        let agents = [Vec2::new(1.0, 1.0), Vec2::new(3.0, 1.0), Vec2::new(3.0, 3.0), Vec2::new(1.0, 3.0)];
        assert!((m.tessellation(&agents) - 1.0).abs() < 1e-9, "{}", m.tessellation(&agents));
        // Disks of radius 1 touch each other and the sides: 4 pi / 16.
        assert!((m.coverage(&agents, 1.0) - PI / 4.0).abs() < 1e-5, "{}", m.coverage(&agents, 1.0));
        // Shift one agent to the corner: its cell shrinks, the largest grows.
        let skewed = [Vec2::new(0.2, 0.2), agents[1], agents[2], agents[3]];
        let largest = 16.0 / (4.0 * m.tessellation(&skewed));
        assert!(largest > 4.0 + 0.1, "largest cell {largest}");
    }

    #[test]
    fn two_agents_and_a_collinear_line() {
        let m = MetricArea::new(&square(4.0));
        // Two agents split the square at x = 1.5: the larger cell is 2.5 x 4.
        let pair = [Vec2::new(1.0, 2.0), Vec2::new(2.0, 2.0)];
        assert!((m.tessellation(&pair) - 16.0 / (10.0 * 2.0)).abs() < 1e-9, "{}", m.tessellation(&pair));
        let line = [Vec2::new(0.5, 2.0), Vec2::new(1.5, 2.0), Vec2::new(2.5, 2.0), Vec2::new(3.5, 2.0)];
        assert!((m.tessellation(&line) - 1.0).abs() < 1e-9, "{}", m.tessellation(&line));
    }

    #[test]
    fn sensing_disk_wholly_inside_the_peanut() {
        let peanut = Area::Peanut(Peanut::new(10.0, 1.0, 0.0, [0.0, 0.0]).unwrap());
        let m = MetricArea::new(&peanut);
        let rs = 1.5;
        let expected = PI * rs * rs / (PI * 100.0);
        let got = m.coverage(&[Vec2::new(6.0, 0.0)], rs);
        assert!((got / expected - 1.0).abs() < 1e-4, "{got} vs {expected}");
        // Overlapping disks count once.
        let twice = m.coverage(&[Vec2::new(6.0, 0.0), Vec2::new(6.0, 0.0)], rs);
        assert!((twice - got).abs() < 1e-9);
    }

    #[test]
    fn half_disk_on_the_boundary() {
        // A disk centred on a straight side: exactly half of it is inside.
        let m = MetricArea::new(&square(4.0));
        let got = m.coverage(&[Vec2::new(2.0, 0.0)], 1.0);
        assert!((got - PI / 2.0 / 16.0).abs() < 1e-4, "{got}");
    }

    #[test]
    fn voronoi_clipped_to_a_non_convex_area() {
        // At alpha = 2 the peanut's lobes meet at the centre; one agent per lobe owns its lobe.
        let peanut = Area::Peanut(Peanut::new(1.0, 2.0, 0.0, [0.0, 0.0]).unwrap());
        let m = MetricArea::new(&peanut);
        let agents = [Vec2::new(0.8, 0.0), Vec2::new(-0.8, 0.0)];
        assert!((m.tessellation(&agents) - 1.0).abs() < 1e-6, "{}", m.tessellation(&agents));
        // Both agents in one lobe: the inner one owns everything left of x = 0.6, the other lobe
        // included. Check against counting grid cells of the area on each side.
        let crowded = [Vec2::new(0.8, 0.0), Vec2::new(0.4, 0.0)];
        let (mut left, mut total) = (0usize, 0usize);
        let h = 0.002;
        for i in 0..1700 {
            for j in 0..1000 {
                let p = Vec2::new(-1.7 + (i as f64 + 0.5) * h, -1.0 + (j as f64 + 0.5) * h);
                if peanut.contains(p) {
                    total += 1;
                    left += (p.x < 0.6) as usize;
                }
            }
        }
        let expected = total as f64 / (2.0 * left as f64);
        let got = m.tessellation(&crowded);
        assert!((got - expected).abs() < 2e-3, "{got} vs grid {expected}");
    }

    #[test]
    fn cells_clipped_by_their_neighbours_alone_are_the_cells_clipped_by_everyone() {
        // The reference: every cell clipped by every other agent, in index order.
        fn brute(m: &MetricArea, positions: &[Vec2], i: usize) -> f64 {
            let own = positions[i];
            let mut poly = m.boundary.clone();
            for other in positions.iter().filter(|o| **o != own) {
                let mut next = Vec::new();
                clip_to_bisector(&poly, own, *other, &mut next);
                poly = next;
            }
            shoelace(&poly).abs()
        }
        let m = MetricArea::new(&Area::Peanut(Peanut::new(30.0, 1.3, 0.2, [0.0, 0.0]).unwrap()));
        let mut uniform = uniform_from(12345);
        let positions: Vec<Vec2> = (0..150).map(|_| Vec2::new(uniform() * 120.0 - 60.0, uniform() * 80.0 - 40.0)).collect();
        let tree = tree_of(&positions);
        for i in 0..positions.len() {
            let (fast, slow) = (shoelace(&m.clipped_cell(&positions, &tree, i)).abs(), brute(&m, &positions, i));
            assert!((fast - slow).abs() <= 1e-9 * slow.max(1.0), "cell {i}: {fast} against {slow}");
        }
    }

    #[test]
    fn bunched_swarm_in_a_large_area() {
        // Three agents within a metre of each other in a 100 m square: the outer cells reach the
        // far sides. Agent at the origin corner of the bunch owns the region x + y < 1.
        let m = MetricArea::new(&square(100.0));
        let agents = [Vec2::new(50.0, 50.0), Vec2::new(51.0, 50.0), Vec2::new(50.0, 51.0)];
        let cells: Vec<f64> = (0..3).map(|i| shoelace(&m.clipped_cell(&agents, &tree_of(&agents), i)).abs()).collect();
        assert!((cells.iter().sum::<f64>() - 10_000.0).abs() < 1e-6, "{cells:?}");
        // The bisector x = y + ... splits symmetrically: agents 1 and 2 are mirror images.
        assert!((cells[1] - cells[2]).abs() < 1e-6, "{cells:?}");
        assert!(cells[1] > 2_000.0, "{cells:?}");
    }

    #[test]
    fn a_polygon_within_a_disk() {
        let sq = |h: f64| vec![Vec2::new(-h, -h), Vec2::new(h, -h), Vec2::new(h, h), Vec2::new(-h, h)];
        let o = Vec2::zeros();
        // A square wholly inside; a disk wholly inside a square; either orientation.
        assert!((polygon_in_disk_area(&sq(1.0), o, 2.0) - 4.0).abs() < 1e-12);
        assert!((polygon_in_disk_area(&sq(3.0), o, 2.0) - 4.0 * PI).abs() < 1e-12);
        let reversed: Vec<Vec2> = sq(3.0).into_iter().rev().collect();
        assert!((polygon_in_disk_area(&reversed, o, 2.0) - 4.0 * PI).abs() < 1e-12);
        // A disk centred on a side: half of it; on a corner: a quarter.
        assert!((polygon_in_disk_area(&sq(3.0), Vec2::new(3.0, 0.0), 1.0) - PI / 2.0).abs() < 1e-12);
        assert!((polygon_in_disk_area(&sq(3.0), Vec2::new(3.0, 3.0), 1.0) - PI / 4.0).abs() < 1e-12);
        // The square's corners outside, its sides' middles inside: the disk minus four segments
        // of height r - h (area r^2 acos(h/r) - h sqrt(r^2 - h^2) each).
        let (r, h) = (1.0_f64, 0.8_f64);
        let segment = r * r * (h / r).acos() - h * (r * r - h * h).sqrt();
        assert!((polygon_in_disk_area(&sq(h), o, r) - (PI * r * r - 4.0 * segment)).abs() < 1e-12);
        assert_eq!(polygon_in_disk_area(&sq(1.0), Vec2::new(10.0, 0.0), 1.0), 0.0);
    }

    #[test]
    fn coverage_is_the_union_of_the_disks() {
        use geo::{Area as _, BooleanOps, Coord, LineString, Polygon};
        fn ring(points: impl IntoIterator<Item = Vec2>) -> Polygon<f64> {
            Polygon::new(LineString::from(points.into_iter().map(|p| Coord { x: p.x, y: p.y }).collect::<Vec<_>>()), vec![])
        }
        // The reference: the union of fine polygonal disks (equal area to the circle), by geo's
        // boolean operations, within the area polygon.
        fn by_union(m: &MetricArea, positions: &[Vec2], rs: f64) -> f64 {
            let n = 2000;
            let step = 2.0 * PI / n as f64;
            let scaled = rs * (step / step.sin()).sqrt();
            let disks: Vec<Polygon<f64>> = positions.iter().map(|c| ring((0..n).map(|k| c + scaled * Vec2::new((step * k as f64).cos(), (step * k as f64).sin())))).collect();
            geo::unary_union(&disks).intersection(&ring(m.boundary.iter().copied())).unsigned_area() / m.surface_m2
        }
        let m = MetricArea::new(&Area::Peanut(Peanut::new(30.0, 1.3, 0.2, [0.0, 0.0]).unwrap()));
        let mut uniform = uniform_from(99);
        for (count, rs) in [(5, 12.0), (40, 6.0), (120, 4.0), (120, 1.0)] {
            let mut positions: Vec<Vec2> = (0..count).map(|_| Vec2::new(uniform() * 120.0 - 60.0, uniform() * 80.0 - 40.0)).collect();
            // Two agents at one point, and one far outside the area.
            positions.push(positions[0]);
            positions.push(Vec2::new(500.0, 0.0));
            let (fast, slow) = (m.coverage(&positions, rs), by_union(&m, &positions, rs));
            assert!((fast - slow).abs() < 1e-5, "{count} agents, R_s {rs}: {fast} against {slow}");
            assert!(fast > 0.0 && fast <= 1.0 + 1e-12);
            assert_eq!(m.performance(&positions, rs), Performance { p_t: m.tessellation(&positions), p_c: fast });
        }
    }

    #[test]
    fn default_sensing_radius() {
        assert!((equal_area_radius(PI * 25.0, 25) - 1.0).abs() < 1e-12);
    }
}
