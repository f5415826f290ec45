//! The buoy's software. The control law lives here so that the buoy binary and the orchestrator's
//! ideal simulation run the very same code.

pub mod control;
