//! `[area]`: the target area's table, as a scenario, a mission plan's leg, a site file or an
//! operator's command gives it.

use serde::Deserialize;

#[derive(Debug, Clone, Copy, Deserialize, serde::Serialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Shape {
    Peanut,
    Disk,
    Polygon,
}

/// `[area]`: the target area and its time law.
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct AreaSection {
    pub shape: Shape,
    /// Peanut: the radius `R0` of the equal-area disk.
    pub r0_m: Option<f64>,
    /// Peanut: the principal axis, degrees counter-clockwise from east.
    #[serde(default)]
    pub axis_deg: f64,
    #[serde(default)]
    pub center_m: [f64; 2],
    /// Peanut: a fixed shape parameter in [0, 2] ...
    pub alpha: Option<f64>,
    /// ... or the paper's `alpha(t) = 1 - cos(omega t)`.
    pub omega_rad_per_s: Option<f64>,
    /// Disk.
    pub radius_m: Option<f64>,
    /// Polygon, in local east/north metres.
    pub vertices_m: Option<Vec<[f64; 2]>>,
}
