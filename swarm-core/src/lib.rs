//! What every process of the buoy-swarm testbed must agree on.
//!
//! This crate knows nothing of zenoh, iceoryx2 or the file system: it holds the target areas the
//! swarm covers, the datum conversions, and the wire types the processes exchange.

pub mod area;
pub mod geodesy;
pub mod wire;

pub use area::{AlphaLaw, Area, AreaError, Disk, Peanut, PolygonArea, SpeedRule, TargetSpec};
pub use geodesy::{LatLon, LocalFrame};

/// A point or vector in local east/north coordinates, metres.
pub type Vec2 = nalgebra::Vector2<f64>;
