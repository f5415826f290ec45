//! Target areas as signed-distance-like functions `A(r)`, negative inside, with exact gradients.
//!
//! Every shape has the units of the paper's peanut, m², so that the control law's `beta = 40/S`
//! means the same for all of them: the disk is `|r - c|^2 - R^2` (the peanut at `alpha = 0`), and a
//! polygon is `2 L d(r)`, with `d` the signed Euclidean distance to its boundary and `L = sqrt(S/pi)`
//! its equal-area radius, which matches the disk's slope `2R` at the boundary.

use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

use crate::Vec2;

/// The paper's two-lobed area `A_{alpha,e}`: `A(r) = |r|^2 - R(r_hat)^2` around `center`, with
/// `R = (R0/2)(2 - alpha + 3 alpha (r_hat.e)^2) / sqrt(1 + alpha/2 + 11 alpha^2/32)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Peanut {
    pub r0_m: f64,
    pub alpha: f64,
    /// Direction of the principal axis `e`, counter-clockwise from east.
    pub axis_rad: f64,
    pub center_m: [f64; 2],
}

/// `|r - c|^2 - R^2`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Disk {
    pub radius_m: f64,
    pub center_m: [f64; 2],
}

/// A simple polygon (a site's shoreline, say); vertices in order, either orientation. Decoded
/// (from a mission, say) through [`PolygonArea::new`], so that a decoded polygon is as valid as a
/// constructed one.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "PolygonVertices", into = "PolygonVertices")]
pub struct PolygonArea {
    /// Counter-clockwise, without repeating the first vertex.
    vertices: Vec<Vec2>,
    surface_m2: f64,
}

/// A polygon as it travels: its vertices alone.
#[derive(Serialize, Deserialize)]
struct PolygonVertices {
    vertices: Vec<Vec2>,
}

impl TryFrom<PolygonVertices> for PolygonArea {
    type Error = AreaError;
    fn try_from(p: PolygonVertices) -> Result<Self, AreaError> {
        PolygonArea::new(p.vertices)
    }
}

impl From<PolygonArea> for PolygonVertices {
    fn from(p: PolygonArea) -> Self {
        Self { vertices: p.vertices }
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AreaError {
    #[error("a polygon needs at least 3 vertices, got {0}")]
    TooFewVertices(usize),
    #[error("the polygon has no area")]
    Degenerate,
    #[error("the polygon's edges {0} and {1} cross")]
    SelfIntersecting(usize, usize),
    #[error("{field} must be {expected}, got {got}")]
    OutOfRange { field: &'static str, expected: &'static str, got: f64 },
    #[error("vertex {0} is not a finite point")]
    NonFiniteVertex(usize),
}

/// One target area, as the agents and the metrics see it at one instant.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Area {
    Peanut(Peanut),
    Disk(Disk),
    Polygon(PolygonArea),
}

impl Peanut {
    pub fn new(r0_m: f64, alpha: f64, axis_rad: f64, center_m: [f64; 2]) -> Result<Self, AreaError> {
        if !(r0_m > 0.0 && r0_m.is_finite()) {
            return Err(AreaError::OutOfRange { field: "r0_m", expected: "positive", got: r0_m });
        }
        if !(0.0..=2.0).contains(&alpha) {
            return Err(AreaError::OutOfRange { field: "alpha", expected: "in [0, 2]", got: alpha });
        }
        Ok(Self { r0_m, alpha, axis_rad, center_m })
    }

    fn norm(&self) -> f64 {
        let a = self.alpha;
        (1.0 + a / 2.0 + 11.0 * a * a / 32.0).sqrt()
    }

    fn axis(&self) -> Vec2 {
        Vec2::new(self.axis_rad.cos(), self.axis_rad.sin())
    }

    /// `R(r_hat)` for `c = r_hat . e`.
    fn radius_at(&self, c: f64) -> f64 {
        0.5 * self.r0_m * (2.0 - self.alpha + 3.0 * self.alpha * c * c) / self.norm()
    }

    fn value(&self, r: Vec2) -> f64 {
        let d = r - Vec2::from(self.center_m);
        let rho = d.norm();
        // At the centre `R` depends on the direction of approach; take the smallest radius
        // (perpendicular to the axis), so the centre is inside unless alpha = 2 puts a node there.
        let c = if rho > 0.0 { d.dot(&self.axis()) / rho } else { 0.0 };
        let big_r = self.radius_at(c);
        rho * rho - big_r * big_r
    }

    /// `grad A = 2 r - 6 alpha R0 R c e_perp / (K rho)`, from the definition (the paper's printed
    /// gradient drops the `1/K` of its second term). Zero at the centre, where it is undefined.
    fn gradient(&self, r: Vec2) -> Vec2 {
        let d = r - Vec2::from(self.center_m);
        let rho = d.norm();
        if rho == 0.0 {
            return Vec2::zeros();
        }
        let e = self.axis();
        let r_hat = d / rho;
        let c = r_hat.dot(&e);
        let e_perp = e - c * r_hat;
        let big_r = self.radius_at(c);
        2.0 * d - (6.0 * self.alpha * self.r0_m * big_r * c / (self.norm() * rho)) * e_perp
    }

    fn boundary(&self, vertices: usize) -> Vec<Vec2> {
        let center = Vec2::from(self.center_m);
        // Half-step offset: no vertex falls on the node at the centre when alpha = 2.
        (0..vertices)
            .map(|k| {
                let phi = 2.0 * PI * (k as f64 + 0.5) / vertices as f64;
                let dir = Vec2::new((self.axis_rad + phi).cos(), (self.axis_rad + phi).sin());
                center + self.radius_at(phi.cos()) * dir
            })
            .collect()
    }
}

impl Disk {
    pub fn new(radius_m: f64, center_m: [f64; 2]) -> Result<Self, AreaError> {
        if !(radius_m > 0.0 && radius_m.is_finite()) {
            return Err(AreaError::OutOfRange { field: "radius_m", expected: "positive", got: radius_m });
        }
        Ok(Self { radius_m, center_m })
    }
}

impl PolygonArea {
    pub fn new(vertices: Vec<Vec2>) -> Result<Self, AreaError> {
        let mut vertices = vertices;
        if vertices.len() > 1 && vertices.first() == vertices.last() {
            vertices.pop();
        }
        if vertices.len() < 3 {
            return Err(AreaError::TooFewVertices(vertices.len()));
        }
        if let Some(i) = vertices.iter().position(|v| !(v.x.is_finite() && v.y.is_finite())) {
            return Err(AreaError::NonFiniteVertex(i));
        }
        let signed = shoelace(&vertices);
        if signed.abs() < 1e-12 {
            return Err(AreaError::Degenerate);
        }
        if signed < 0.0 {
            vertices.reverse();
        }
        let n = vertices.len();
        for i in 0..n {
            for j in i + 1..n {
                // Adjacent edges share a vertex; they may touch there.
                if j == i + 1 || (i == 0 && j == n - 1) {
                    continue;
                }
                let (a, b) = (vertices[i], vertices[(i + 1) % n]);
                let (c, d) = (vertices[j], vertices[(j + 1) % n]);
                if segments_cross(a, b, c, d) {
                    return Err(AreaError::SelfIntersecting(i, j));
                }
            }
        }
        Ok(Self { vertices, surface_m2: signed.abs() })
    }

    pub fn vertices(&self) -> &[Vec2] {
        &self.vertices
    }

    fn equal_area_radius(&self) -> f64 {
        (self.surface_m2 / PI).sqrt()
    }

    /// Signed distance to the boundary (negative inside) and its gradient.
    fn signed_distance(&self, r: Vec2) -> (f64, Vec2) {
        let n = self.vertices.len();
        let mut best = (f64::INFINITY, Vec2::zeros(), 0usize);
        let mut inside = false;
        for i in 0..n {
            let a = self.vertices[i];
            let b = self.vertices[(i + 1) % n];
            let ab = b - a;
            let t = ((r - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0);
            let q = a + t * ab;
            let dist = (r - q).norm();
            if dist < best.0 {
                best = (dist, q, i);
            }
            if (a.y > r.y) != (b.y > r.y) && r.x < a.x + (r.y - a.y) * ab.x / ab.y {
                inside = !inside;
            }
        }
        let (dist, q, edge) = best;
        let outward = if dist > 0.0 {
            (r - q) / dist * if inside { -1.0 } else { 1.0 }
        } else {
            let ab = self.vertices[(edge + 1) % n] - self.vertices[edge];
            Vec2::new(ab.y, -ab.x).normalize()
        };
        (if inside { -dist } else { dist }, outward)
    }
}

impl Area {
    /// `A(r)`, m²: negative inside the area, increasing outward.
    pub fn value(&self, r: Vec2) -> f64 {
        match self {
            Area::Peanut(p) => p.value(r),
            Area::Disk(d) => (r - Vec2::from(d.center_m)).norm_squared() - d.radius_m * d.radius_m,
            Area::Polygon(p) => 2.0 * p.equal_area_radius() * p.signed_distance(r).0,
        }
    }

    /// `grad A(r)`, m; the zero vector where it is undefined (the peanut's centre, a disk's centre).
    pub fn gradient(&self, r: Vec2) -> Vec2 {
        match self {
            Area::Peanut(p) => p.gradient(r),
            Area::Disk(d) => 2.0 * (r - Vec2::from(d.center_m)),
            Area::Polygon(p) => 2.0 * p.equal_area_radius() * p.signed_distance(r).1,
        }
    }

    pub fn contains(&self, r: Vec2) -> bool {
        self.value(r) < 0.0
    }

    /// The exact surface `S`, m².
    pub fn surface_m2(&self) -> f64 {
        match self {
            Area::Peanut(p) => PI * p.r0_m * p.r0_m,
            Area::Disk(d) => PI * d.radius_m * d.radius_m,
            Area::Polygon(p) => p.surface_m2,
        }
    }

    /// The boundary as a counter-clockwise polygon; curved shapes are sampled at `vertices` points.
    pub fn boundary(&self, vertices: usize) -> Vec<Vec2> {
        match self {
            Area::Peanut(p) => p.boundary(vertices),
            Area::Disk(d) => (0..vertices)
                .map(|k| {
                    let phi = 2.0 * PI * (k as f64 + 0.5) / vertices as f64;
                    Vec2::from(d.center_m) + d.radius_m * Vec2::new(phi.cos(), phi.sin())
                })
                .collect(),
            Area::Polygon(p) => p.vertices.clone(),
        }
    }
}

/// Signed area of a closed polygon given without its closing vertex (positive counter-clockwise).
pub fn shoelace(vertices: &[Vec2]) -> f64 {
    let n = vertices.len();
    (0..n)
        .map(|i| {
            let (a, b) = (vertices[i], vertices[(i + 1) % n]);
            a.x * b.y - b.x * a.y
        })
        .sum::<f64>()
        / 2.0
}

/// Whether segments `ab` and `cd` cross at a point inside both (touching at an end, or lying
/// along one another, is not crossing).
pub fn segments_cross(a: Vec2, b: Vec2, c: Vec2, d: Vec2) -> bool {
    let orient = |p: Vec2, q: Vec2, r: Vec2| (q - p).perp(&(r - p));
    let (d1, d2) = (orient(c, d, a), orient(c, d, b));
    let (d3, d4) = (orient(a, b, c), orient(a, b, d));
    (d1 * d2 < 0.0) && (d3 * d4 < 0.0)
}

/// How the target area changes in time: the paper's `alpha(t) = 1 - cos(omega t)` for the peanut.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum AlphaLaw {
    Fixed { alpha: f64 },
    Oscillating { omega_rad_per_s: f64 },
}

impl AlphaLaw {
    pub fn alpha_at(&self, t_s: f64) -> f64 {
        match *self {
            AlphaLaw::Fixed { alpha } => alpha,
            AlphaLaw::Oscillating { omega_rad_per_s } => 1.0 - (omega_rad_per_s * t_s).cos(),
        }
    }
}

/// How the control law's coverage target `T` becomes a speed (see `buoy_behaviour::control`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SpeedRule {
    /// The paper's `v0_i T / max(1, |T|)`: slow where `|T|` is small (deep inside the area).
    #[default]
    Capped,
    /// `v0_i T / |T|`: always full speed.
    Constant,
}

/// A target area and its time law, as a mission carries it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum TargetSpec {
    Peanut { r0_m: f64, axis_rad: f64, center_m: [f64; 2], law: AlphaLaw },
    Disk(Disk),
    Polygon(PolygonArea),
}

impl TargetSpec {
    /// The area at simulated time `t_s` (mission time: `t = 0` is the mission's start).
    pub fn at(&self, t_s: f64) -> Area {
        match self {
            TargetSpec::Peanut { r0_m, axis_rad, center_m, law } => Area::Peanut(Peanut { r0_m: *r0_m, alpha: law.alpha_at(t_s).clamp(0.0, 2.0), axis_rad: *axis_rad, center_m: *center_m }),
            TargetSpec::Disk(d) => Area::Disk(*d),
            TargetSpec::Polygon(p) => Area::Polygon(p.clone()),
        }
    }

    /// `S`, m², the same at every instant.
    pub fn surface_m2(&self) -> f64 {
        self.at(0.0).surface_m2()
    }

    /// Checks that every parameter is one the area's constructors accept: for a spec that was
    /// decoded rather than built (a polygon is checked as it is decoded).
    pub fn check(&self) -> Result<(), AreaError> {
        let finite_centre = |c: &[f64; 2], field| {
            if c.iter().all(|v| v.is_finite()) { Ok(()) } else { Err(AreaError::OutOfRange { field, expected: "finite", got: c[0] + c[1] }) }
        };
        match self {
            TargetSpec::Peanut { r0_m, axis_rad, center_m, law } => {
                let alpha = match law {
                    AlphaLaw::Fixed { alpha } => *alpha,
                    AlphaLaw::Oscillating { omega_rad_per_s } if omega_rad_per_s.is_finite() && *omega_rad_per_s >= 0.0 => 0.0,
                    AlphaLaw::Oscillating { omega_rad_per_s } => {
                        return Err(AreaError::OutOfRange { field: "omega_rad_per_s", expected: "finite and not negative", got: *omega_rad_per_s });
                    }
                };
                if !axis_rad.is_finite() {
                    return Err(AreaError::OutOfRange { field: "axis_rad", expected: "finite", got: *axis_rad });
                }
                finite_centre(center_m, "center_m")?;
                Peanut::new(*r0_m, alpha, *axis_rad, *center_m).map(|_| ())
            }
            TargetSpec::Disk(d) => {
                finite_centre(&d.center_m, "center_m")?;
                Disk::new(d.radius_m, d.center_m).map(|_| ())
            }
            TargetSpec::Polygon(_) => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn peanut(alpha: f64) -> Area {
        Area::Peanut(Peanut::new(2.5, alpha, 0.4, [1.0, -3.0]).unwrap())
    }

    /// Counts grid cells with `A < 0`: independent of the polar form the boundary uses.
    fn grid_area(area: &Area, half_width: f64, cells: usize) -> f64 {
        let h = 2.0 * half_width / cells as f64;
        let c = Vec2::new(1.0, -3.0);
        let mut inside = 0usize;
        for i in 0..cells {
            for j in 0..cells {
                let p = c + Vec2::new(-half_width + (i as f64 + 0.5) * h, -half_width + (j as f64 + 0.5) * h);
                inside += area.contains(p) as usize;
            }
        }
        inside as f64 * h * h
    }

    #[test]
    fn peanut_area_is_pi_r0_squared_for_every_alpha() {
        for alpha in [0.0, 0.5, 1.0, 1.5, 2.0] {
            let area = peanut(alpha);
            let exact = PI * 2.5 * 2.5;
            let polygon = shoelace(&area.boundary(4096));
            assert!((polygon / exact - 1.0).abs() < 1e-5, "alpha {alpha}: polygon {polygon} vs {exact}");
            let counted = grid_area(&area, 2.5 * 2.2, 1500);
            assert!((counted / exact - 1.0).abs() < 2e-3, "alpha {alpha}: grid {counted} vs {exact}");
        }
    }

    #[test]
    fn peanut_gradient_matches_central_differences() {
        let h = 1e-6;
        for alpha in [0.0, 0.5, 1.0, 1.5, 2.0] {
            let area = peanut(alpha);
            for k in 0..37 {
                for radius in [0.3, 1.7, 2.5, 4.0] {
                    let phi = 0.17 * k as f64;
                    let p = Vec2::new(1.0, -3.0) + radius * Vec2::new(phi.cos(), phi.sin());
                    let fd = Vec2::new((area.value(p + Vec2::x() * h) - area.value(p - Vec2::x() * h)) / (2.0 * h), (area.value(p + Vec2::y() * h) - area.value(p - Vec2::y() * h)) / (2.0 * h));
                    let g = area.gradient(p);
                    let rel = (g - fd).norm() / g.norm().max(1e-3);
                    assert!(rel < 1e-6, "alpha {alpha} at {p:?}: exact {g:?} vs fd {fd:?} ({rel:e})");
                }
            }
        }
    }

    #[test]
    fn peanut_printed_gradient_is_not_the_definition() {
        // The erratum: the paper's printed gradient omits 1/K; at alpha = 2 it turns the direction.
        let p = Peanut::new(1.0, 2.0, 0.0, [0.0, 0.0]).unwrap();
        let r = Vec2::new(0.5f64.cos(), 0.5f64.sin()) * 0.8;
        let (rho, r_hat) = (r.norm(), r.normalize());
        let c = r_hat.x;
        let printed = 2.0 * r - 6.0 * 2.0 * p.radius_at(c) / rho * c * (Vec2::x() - c * r_hat);
        let exact = p.gradient(r);
        let angle = (printed.dot(&exact) / (printed.norm() * exact.norm())).acos();
        assert!(angle > 0.05, "printed and exact gradients differ by only {angle} rad");
    }

    #[test]
    fn peanut_centre_is_handled() {
        let a = Area::Peanut(Peanut::new(1.0, 1.0, 0.0, [0.0, 0.0]).unwrap());
        assert_eq!(a.gradient(Vec2::zeros()), Vec2::zeros());
        assert!(a.contains(Vec2::zeros()));
        let node = Area::Peanut(Peanut::new(1.0, 2.0, 0.0, [0.0, 0.0]).unwrap());
        assert_eq!(node.value(Vec2::zeros()), 0.0);
    }

    #[test]
    fn peanut_at_alpha_zero_is_the_disk() {
        let p = Area::Peanut(Peanut::new(3.0, 0.0, 1.0, [0.5, 0.5]).unwrap());
        let d = Area::Disk(Disk::new(3.0, [0.5, 0.5]).unwrap());
        for q in [Vec2::new(0.1, 2.0), Vec2::new(-4.0, 1.0), Vec2::new(3.0, 3.0)] {
            assert!((p.value(q) - d.value(q)).abs() < 1e-12);
            assert!((p.gradient(q) - d.gradient(q)).norm() < 1e-12);
        }
    }

    #[test]
    fn alpha_outside_range_is_rejected() {
        assert!(Peanut::new(1.0, 2.5, 0.0, [0.0, 0.0]).is_err());
        assert!(Peanut::new(1.0, -0.1, 0.0, [0.0, 0.0]).is_err());
        assert!(Peanut::new(0.0, 1.0, 0.0, [0.0, 0.0]).is_err());
    }

    #[test]
    fn polygon_is_a_signed_distance_scaled_to_m2() {
        // A 4 x 2 rectangle, given clockwise: it is reoriented.
        let rect = PolygonArea::new(vec![Vec2::new(0.0, 0.0), Vec2::new(0.0, 2.0), Vec2::new(4.0, 2.0), Vec2::new(4.0, 0.0)]).unwrap();
        let l = (8.0 / PI).sqrt();
        let area = Area::Polygon(rect);
        assert!((area.surface_m2() - 8.0).abs() < 1e-12);
        assert!((area.value(Vec2::new(1.0, 1.0)) + 2.0 * l * 1.0).abs() < 1e-12);
        assert!((area.value(Vec2::new(6.0, 1.0)) - 2.0 * l * 2.0).abs() < 1e-12);
        let g_in = area.gradient(Vec2::new(3.5, 1.0));
        assert!((g_in - Vec2::new(2.0 * l, 0.0)).norm() < 1e-12, "{g_in:?}");
        let g_out = area.gradient(Vec2::new(2.0, -1.0));
        assert!((g_out - Vec2::new(0.0, -2.0 * l)).norm() < 1e-12, "{g_out:?}");
    }

    #[test]
    fn polygon_gradient_matches_central_differences_off_the_medial_axis() {
        let l_shape = Area::Polygon(PolygonArea::new(vec![Vec2::new(0.0, 0.0), Vec2::new(3.0, 0.0), Vec2::new(3.0, 1.0), Vec2::new(1.0, 1.0), Vec2::new(1.0, 3.0), Vec2::new(0.0, 3.0)]).unwrap());
        let h = 1e-6;
        for p in [Vec2::new(2.0, 0.3), Vec2::new(0.2, 2.0), Vec2::new(4.0, 0.5), Vec2::new(2.2, 1.5), Vec2::new(-1.0, -1.0)] {
            let fd = Vec2::new((l_shape.value(p + Vec2::x() * h) - l_shape.value(p - Vec2::x() * h)) / (2.0 * h), (l_shape.value(p + Vec2::y() * h) - l_shape.value(p - Vec2::y() * h)) / (2.0 * h));
            let g = l_shape.gradient(p);
            assert!((g - fd).norm() / g.norm() < 1e-6, "at {p:?}: {g:?} vs {fd:?}");
        }
    }

    #[test]
    fn bad_polygons_are_rejected() {
        let bowtie = vec![Vec2::new(0.0, 0.0), Vec2::new(2.0, 2.0), Vec2::new(2.0, 0.0), Vec2::new(0.0, 1.0)];
        assert!(matches!(PolygonArea::new(bowtie), Err(AreaError::SelfIntersecting(..))));
        assert!(matches!(PolygonArea::new(vec![Vec2::zeros(), Vec2::x()]), Err(AreaError::TooFewVertices(2))));
        let line = vec![Vec2::zeros(), Vec2::x(), 2.0 * Vec2::x()];
        assert!(matches!(PolygonArea::new(line), Err(AreaError::Degenerate)));
    }

    #[test]
    fn oscillating_law_follows_the_paper() {
        let law = AlphaLaw::Oscillating { omega_rad_per_s: 0.5 };
        assert_eq!(law.alpha_at(0.0), 0.0);
        assert!((law.alpha_at(PI / 0.5) - 2.0).abs() < 1e-12);
        assert!((law.alpha_at(PI / 1.0) - 1.0).abs() < 1e-12);
    }
}
