//! The paper's two coverage metrics, computed exactly on polygons with `geo`.
//!
//! - `P_T = S / (A_LVC N)`: `A_LVC` the largest Voronoi cell after clipping the tessellation to the
//!   (possibly non-convex) target area. Each clipped cell is the area polygon cut by the agent's
//!   bisector half-planes. `geo`'s own `Voronoi` (0.34) was tried first and rejected: it extends
//!   the unbounded cells by only twice the sites' own extent, so a swarm still bunched at its launch
//!   point inside a large area gets truncated outer cells and a wrong `P_T` (see the
//!   `bunched_swarm_in_a_large_area` test).
//! - `P_C`: the area of the union of the agents' sensing disks (radius `R_s`) within the target
//!   area, over `S`.
//!
//! Curved boundaries are polygons: the area with [`AREA_VERTICES`] vertices, each sensing disk
//! with [`DISK_VERTICES`], its radius scaled so that the polygon has the disk's exact area. The
//! tests below bound the error this leaves against exact cases.

use geo::{Area as _, BooleanOps, Coord, LineString, Polygon};
use swarm_core::area::shoelace;
use swarm_core::{Area, Vec2};

/// Vertices of a curved target area's boundary. The peanut's polygon area is within 1e-5 of
/// `pi R0^2` at this resolution (see `swarm_core::area` tests).
pub const AREA_VERTICES: usize = 720;
/// Vertices of each sensing disk.
pub const DISK_VERTICES: usize = 96;

/// The default sensing radius: the equal-area radius `sqrt(S / (pi N))`, at which the `N` disks
/// together have exactly the target's surface (`R_s = R0 / sqrt(N)` for the peanut).
pub fn equal_area_radius(surface_m2: f64, n_agents: usize) -> f64 {
    (surface_m2 / (std::f64::consts::PI * n_agents.max(1) as f64)).sqrt()
}

/// A target area prepared for metric evaluation.
pub struct MetricArea {
    boundary: Vec<Vec2>,
    polygon: Polygon<f64>,
    surface_m2: f64,
}

/// Both metrics at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Performance {
    pub p_t: f64,
    pub p_c: f64,
}

fn ring(points: impl IntoIterator<Item = Vec2>) -> Polygon<f64> {
    Polygon::new(LineString::from(points.into_iter().map(|p| Coord { x: p.x, y: p.y }).collect::<Vec<_>>()), vec![])
}

impl MetricArea {
    pub fn new(area: &Area) -> Self {
        let boundary = area.boundary(AREA_VERTICES);
        let polygon = ring(boundary.iter().copied());
        let surface_m2 = polygon.unsigned_area();
        Self { boundary, polygon, surface_m2 }
    }

    /// The surface of the polygon the metrics use (within 1e-5 of the exact `S`).
    pub fn surface_m2(&self) -> f64 {
        self.surface_m2
    }

    pub fn performance(&self, positions: &[Vec2], sensing_radius_m: f64) -> Performance {
        Performance { p_t: self.tessellation(positions), p_c: self.coverage(positions, sensing_radius_m) }
    }

    /// `P_T`. With no agents, 0.
    pub fn tessellation(&self, positions: &[Vec2]) -> f64 {
        if positions.is_empty() {
            return 0.0;
        }
        let tree = tree_of(positions);
        let largest = (0..positions.len()).map(|i| self.clipped_cell_area(positions, &tree, i)).fold(0.0, f64::max);
        if largest <= 0.0 {
            return 0.0;
        }
        self.surface_m2 / (largest * positions.len() as f64)
    }

    /// `P_C` for sensing radius `sensing_radius_m`.
    pub fn coverage(&self, positions: &[Vec2], sensing_radius_m: f64) -> f64 {
        if positions.is_empty() {
            return 0.0;
        }
        let disks: Vec<Polygon<f64>> = positions.iter().map(|p| disk_polygon(*p, sensing_radius_m)).collect();
        let union = geo::unary_union(&disks);
        union.intersection(&self.polygon).unsigned_area() / self.surface_m2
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
    fn clipped_cell_area(&self, positions: &[Vec2], tree: &Tree, i: usize) -> f64 {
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
            // Keep x with (x - m) . n <= 0: the side of the bisector nearer to `own`.
            let n = other - own;
            let m = 0.5 * (own + other);
            let side = |p: &Vec2| (p - m).dot(&n);
            next.clear();
            for k in 0..poly.len() {
                let (a, b) = (poly[k], poly[(k + 1) % poly.len()]);
                let (sa, sb) = (side(&a), side(&b));
                if sa <= 0.0 {
                    next.push(a);
                }
                if (sa < 0.0 && sb > 0.0) || (sa > 0.0 && sb < 0.0) {
                    next.push(a + (b - a) * (sa / (sa - sb)));
                }
            }
            std::mem::swap(&mut poly, &mut next);
            reach = poly.iter().map(|p| (p - own).norm()).fold(0.0, f64::max);
        }
        shoelace(&poly).abs()
    }
}

type Tree = rstar::RTree<rstar::primitives::GeomWithData<[f64; 2], usize>>;

fn tree_of(positions: &[Vec2]) -> Tree {
    rstar::RTree::bulk_load(positions.iter().enumerate().map(|(i, p)| rstar::primitives::GeomWithData::new([p.x, p.y], i)).collect())
}

/// A regular polygon with the area of the disk of radius `radius_m`.
fn disk_polygon(center: Vec2, radius_m: f64) -> Polygon<f64> {
    let n = DISK_VERTICES as f64;
    let step = 2.0 * std::f64::consts::PI / n;
    let scaled = radius_m * (step / step.sin()).sqrt();
    ring((0..DISK_VERTICES).map(|k| {
        let phi = step * (k as f64 + 0.5);
        center + scaled * Vec2::new(phi.cos(), phi.sin())
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;
    use swarm_core::{Disk, Peanut, PolygonArea};

    fn square(side: f64) -> Area {
        Area::Polygon(
            PolygonArea::new(vec![Vec2::zeros(), Vec2::new(side, 0.0), Vec2::new(side, side), Vec2::new(0.0, side)])
                .unwrap(),
        )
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
                let (n, mid) = (other - own, 0.5 * (own + other));
                let side = |p: &Vec2| (p - mid).dot(&n);
                let mut next = Vec::new();
                for k in 0..poly.len() {
                    let (a, b) = (poly[k], poly[(k + 1) % poly.len()]);
                    let (sa, sb) = (side(&a), side(&b));
                    if sa <= 0.0 {
                        next.push(a);
                    }
                    if (sa < 0.0 && sb > 0.0) || (sa > 0.0 && sb < 0.0) {
                        next.push(a + (b - a) * (sa / (sa - sb)));
                    }
                }
                poly = next;
            }
            shoelace(&poly).abs()
        }
        let area = Area::Peanut(Peanut::new(30.0, 1.3, 0.2, [0.0, 0.0]).unwrap());
        let m = MetricArea::new(&area);
        let mut state = 12345u64;
        let mut uniform = || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let positions: Vec<Vec2> = (0..150).map(|_| Vec2::new(uniform() * 120.0 - 60.0, uniform() * 80.0 - 40.0)).collect();
        let tree = tree_of(&positions);
        for i in 0..positions.len() {
            let (fast, slow) = (m.clipped_cell_area(&positions, &tree, i), brute(&m, &positions, i));
            assert!((fast - slow).abs() <= 1e-9 * slow.max(1.0), "cell {i}: {fast} against {slow}");
        }
    }

    #[test]
    fn bunched_swarm_in_a_large_area() {
        // Three agents within a metre of each other in a 100 m square: the outer cells reach the
        // far sides. Agent at the origin corner of the bunch owns the region x + y < 1.
        let m = MetricArea::new(&square(100.0));
        let agents = [Vec2::new(50.0, 50.0), Vec2::new(51.0, 50.0), Vec2::new(50.0, 51.0)];
        let cells: Vec<f64> = (0..3).map(|i| m.clipped_cell_area(&agents, &tree_of(&agents), i)).collect();
        assert!((cells.iter().sum::<f64>() - 10_000.0).abs() < 1e-6, "{cells:?}");
        // The bisector x = y + ... splits symmetrically: agents 1 and 2 are mirror images.
        assert!((cells[1] - cells[2]).abs() < 1e-6, "{cells:?}");
        assert!(cells[1] > 2_000.0, "{cells:?}");
    }

    #[test]
    fn default_sensing_radius() {
        assert!((equal_area_radius(PI * 25.0, 25) - 1.0).abs() < 1e-12);
    }
}
