//! The buoy's behaviour, free of any transport: the paper's cooperative control law
//! ([`control`]), thrust allocation and speed control ([`thrust`]), and what the buoy does with one
//! cycle's sensor readings and radio messages ([`buoy`]: neighbour table, mission, beacons, GPS
//! estimate), and what it can tell of the swarm's coverage from what it believes ([`belief`]).
//! The `agent` binary runs it on its hardware and radio; the analysis's ideal model runs the same
//! control law; tests feed it directly.

pub mod belief;
pub mod buoy;
pub mod control;
pub mod thrust;
