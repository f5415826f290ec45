//! The world process: ground truth, clock, hull dynamics and sensor errors (built with the emulated swarm).
