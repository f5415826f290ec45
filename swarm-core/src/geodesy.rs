//! Latitude/longitude and the local east/north frame of a datum (WGS84, via `map_3d`).

use serde::{Deserialize, Serialize};

use crate::Vec2;

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LatLon {
    pub lat_deg: f64,
    pub lon_deg: f64,
}

/// A local tangent plane: east/north metres from `origin`, on the WGS84 ellipsoid's surface.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LocalFrame {
    pub origin: LatLon,
}

impl LocalFrame {
    pub fn new(origin: LatLon) -> Self {
        Self { origin }
    }

    pub fn to_local(&self, p: LatLon) -> Vec2 {
        let (e, n, _) = map_3d::geodetic2enu(p.lat_deg.to_radians(), p.lon_deg.to_radians(), 0.0, self.origin.lat_deg.to_radians(), self.origin.lon_deg.to_radians(), 0.0, map_3d::Ellipsoid::WGS84);
        Vec2::new(e, n)
    }

    pub fn to_geodetic(&self, p: Vec2) -> LatLon {
        let (lat, lon, _) = map_3d::enu2geodetic(p.x, p.y, 0.0, self.origin.lat_deg.to_radians(), self.origin.lon_deg.to_radians(), 0.0, map_3d::Ellipsoid::WGS84);
        LatLon { lat_deg: lat.to_degrees(), lon_deg: lon.to_degrees() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_within_a_millimetre_over_a_reservoir() {
        // Bedok Reservoir, Singapore.
        let frame = LocalFrame::new(LatLon { lat_deg: 1.3405, lon_deg: 103.9290 });
        for p in [Vec2::new(0.0, 0.0), Vec2::new(120.0, -80.0), Vec2::new(-950.0, 400.0)] {
            let back = frame.to_local(frame.to_geodetic(p));
            assert!((back - p).norm() < 1e-3, "{p:?} -> {back:?}");
        }
        // 1e-5 degrees of latitude is about 1.1 m.
        let north = frame.to_local(LatLon { lat_deg: 1.3405 + 1e-5, lon_deg: 103.9290 });
        assert!((north.y - 1.106).abs() < 0.01 && north.x.abs() < 1e-6, "{north:?}");
    }
}
