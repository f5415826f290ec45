//! The paper's analysis, free of any transport, usable as a library for studies: the ideal model
//! (first-order kinematics under the very control law the buoys run, [`ideal`]), the coverage
//! metrics `P_T` and `P_C` ([`metrics`]), frequency sweeps of the ideal model ([`sweep`]), their
//! fit to the paper's response model ([`fit`]) and the plots and tables ([`response`]).

pub mod fit;
pub mod ideal;
pub mod metrics;
pub mod response;
pub mod sweep;
