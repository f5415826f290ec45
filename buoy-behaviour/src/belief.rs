//! What one buoy can tell of the swarm's coverage from what it believes: its own estimate and
//! its neighbours' beaconed positions, over the mission's area. The paper's two measures
//! (`P_T = S / (A_LVC N)`, `P_C` the area within the sensing radius of a buoy, over `S`),
//! estimated on a grid over the area rather than with the recorder's exact polygons: the field
//! log's `/metrics`, drawn on the plots a recording's are.

use swarm_core::Area;
use swarm_core::Vec2;

/// Grid points along the area's longer side: about 3,000 inside a round area, within a percent
/// or two of the exact figures.
pub const GRID: usize = 64;

/// The sensing radius the recorder takes when a scenario names none: the radius of a disk of
/// the area's surface over the swarm's size.
pub fn equal_area_radius(surface_m2: f64, n: usize) -> f64 {
    (surface_m2 / (std::f64::consts::PI * n.max(1) as f64)).sqrt()
}

/// `(P_T, P_C)` of `positions` over `area`, for a sensing radius `radius_m`; `None` without a
/// position or an area to measure.
pub fn coverage(area: &Area, positions: &[Vec2], radius_m: f64) -> Option<(f64, f64)> {
    if positions.is_empty() {
        return None;
    }
    let ring = area.boundary(256);
    let (lo, hi) = ring.iter().fold((Vec2::repeat(f64::INFINITY), Vec2::repeat(f64::NEG_INFINITY)), |(lo, hi), p| (lo.inf(p), hi.sup(p)));
    let side = (hi - lo).max() / GRID as f64;
    if !(side > 0.0 && side.is_finite()) {
        return None;
    }
    let (nx, ny) = (((hi.x - lo.x) / side).ceil() as usize, ((hi.y - lo.y) / side).ceil() as usize);
    let (mut inside, mut covered) = (0usize, 0usize);
    let mut cells = vec![0usize; positions.len()];
    for i in 0..nx {
        for j in 0..ny {
            let p = lo + Vec2::new((i as f64 + 0.5) * side, (j as f64 + 0.5) * side);
            if !area.contains(p) {
                continue;
            }
            inside += 1;
            let (nearest, d) = positions.iter().enumerate().map(|(k, q)| (k, (q - p).norm())).min_by(|a, b| a.1.total_cmp(&b.1)).expect("a position");
            cells[nearest] += 1;
            covered += usize::from(d <= radius_m);
        }
    }
    if inside == 0 {
        return None;
    }
    let largest = *cells.iter().max().expect("a position") as f64;
    Some((inside as f64 / (largest * positions.len() as f64), covered as f64 / inside as f64))
}

#[cfg(test)]
mod tests {
    use super::*;
    use swarm_core::Disk;

    #[test]
    fn the_grid_estimates_are_the_closed_forms_of_hand_worked_cases() {
        let disk = Area::Disk(Disk::new(10.0, [0.0, 0.0]).unwrap());
        // One buoy at the centre of a disk of 10 m: its cell is the whole disk, P_T = 1; a
        // sensing radius of 5 m covers a quarter of it (pi 25 / pi 100).
        let (p_t, p_c) = coverage(&disk, &[Vec2::zeros()], 5.0).unwrap();
        assert!((p_t - 1.0).abs() < 1e-12 && (p_c - 0.25).abs() < 0.01, "{p_t} {p_c}");
        // Two buoys at (+-5, 0): the disk halves, P_T = S / (S/2 x 2) = 1; a radius over 15 m
        // covers it all; both at one point, the cells 1 and 0: P_T = 1/2.
        let pair = [Vec2::new(5.0, 0.0), Vec2::new(-5.0, 0.0)];
        let (p_t, p_c) = coverage(&disk, &pair, 15.1).unwrap();
        assert!((p_t - 1.0).abs() < 0.01 && p_c == 1.0, "{p_t} {p_c}");
        let (p_t, _) = coverage(&disk, &[Vec2::zeros(), Vec2::zeros()], 1.0).unwrap();
        assert!((p_t - 0.5).abs() < 1e-12, "{p_t}");
        // Far outside the area: nothing covered; none believed: nothing to tell.
        assert_eq!(coverage(&disk, &[Vec2::new(100.0, 0.0)], 5.0).map(|c| c.1), Some(0.0));
        assert_eq!(coverage(&disk, &[], 5.0), None);
        assert!((equal_area_radius(std::f64::consts::PI * 100.0, 4) - 5.0).abs() < 1e-12);
    }
}
