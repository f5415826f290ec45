//! What every process of the buoy-swarm testbed must agree on.
//!
//! This crate knows nothing of zenoh, iceoryx2 or the file system: it holds the target areas the
//! swarm covers, the datum conversions, the wire types the processes exchange, and the
//! authentication of the buoys' radio messages.

mod area;
pub mod auth;
mod geodesy;
pub mod rejection;
pub mod serial;
pub mod wire;

pub use area::{AlphaLaw, Area, AreaError, Disk, Peanut, PolygonArea, SpeedRule, TargetSpec, segments_cross, shoelace};
pub use geodesy::{LatLon, LocalFrame};

/// A point or vector in local east/north coordinates, metres.
pub type Vec2 = nalgebra::Vector2<f64>;
