//! What every process of the buoy-swarm testbed must agree on.
//!
//! This crate knows nothing of zenoh, iceoryx2 or the file system: it holds the target areas the
//! swarm covers, and (as the processes appear) the wire types they exchange.

pub mod area;

pub use area::{AlphaLaw, Area, AreaError, Disk, Peanut, PolygonArea, TargetSpec};

/// A point or vector in local east/north coordinates, metres.
pub type Vec2 = nalgebra::Vector2<f64>;
