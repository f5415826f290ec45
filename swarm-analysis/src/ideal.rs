//! The paper's ideal model: first-order kinematics (`dr/dt` is the commanded velocity) and perfect
//! information (every agent knows every other's position), integrated with forward Euler. The
//! velocities come from `buoy_behaviour::control`, the code the buoy binary runs.

use buoy_behaviour::control::{ControlParams, control};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use swarm_core::{Area, TargetSpec, Vec2};

pub struct IdealSwarm {
    pub target: TargetSpec,
    pub params: ControlParams,
    /// Each agent's own speed limit `v0_i`.
    pub speeds_mps: Vec<f64>,
    pub positions: Vec<Vec2>,
    pub t_s: f64,
    velocities: Vec<Vec2>,
}

impl IdealSwarm {
    pub fn new(target: TargetSpec, params: ControlParams, speeds_mps: Vec<f64>, positions: Vec<Vec2>) -> Self {
        assert_eq!(speeds_mps.len(), positions.len(), "one speed per agent");
        let velocities = vec![Vec2::zeros(); positions.len()];
        Self { target, params, speeds_mps, positions, t_s: 0.0, velocities }
    }

    pub fn area(&self) -> Area {
        self.target.at(self.t_s)
    }

    /// Velocities of every agent for the current positions, as seen through `view`: `view[j]` is
    /// what each agent knows of agent `j` (the true positions in the ideal model).
    pub fn velocities_seen(&self, area: &Area, view: &[Vec2], out: &mut Vec<Vec2>) {
        out.clear();
        for (i, own) in self.positions.iter().enumerate() {
            let others = view.iter().enumerate().filter(|(j, _)| *j != i).map(|(_, p)| *p);
            out.push(control(area, *own, others, self.speeds_mps[i], &self.params));
        }
    }

    /// One Euler step of `dt_s` with perfect information.
    pub fn step(&mut self, dt_s: f64) {
        let area = self.area();
        let mut velocities = std::mem::take(&mut self.velocities);
        self.velocities_seen(&area, &self.positions, &mut velocities);
        for (p, v) in self.positions.iter_mut().zip(&velocities) {
            *p += dt_s * v;
        }
        self.velocities = velocities;
        self.t_s += dt_s;
    }
}

/// `n` positions drawn uniformly inside `area` (rejection sampling in its bounding box).
pub fn uniform_start(area: &Area, n: usize, seed: u64) -> Vec<Vec2> {
    let boundary = area.boundary(360);
    let lo = boundary.iter().fold(Vec2::repeat(f64::INFINITY), |a, p| a.inf(p));
    let hi = boundary.iter().fold(Vec2::repeat(f64::NEG_INFINITY), |a, p| a.sup(p));
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = Vec::with_capacity(n);
    while out.len() < n {
        let p = Vec2::new(rng.random_range(lo.x..hi.x), rng.random_range(lo.y..hi.y));
        if area.contains(p) {
            out.push(p);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use swarm_core::AlphaLaw;
    use swarm_core::SpeedRule;

    #[test]
    fn swarm_spreads_inside_a_static_disk() {
        let target = TargetSpec::Peanut { r0_m: 1.0, axis_rad: 0.0, center_m: [0.0, 0.0], law: AlphaLaw::Fixed { alpha: 0.0 } };
        let n = 10;
        let params = ControlParams::paper(target.surface_m2(), n, SpeedRule::Constant);
        let start: Vec<Vec2> = (0..n).map(|k| Vec2::new(0.01 * k as f64, 0.0)).collect();
        let mut swarm = IdealSwarm::new(target, params, vec![1.0; n], start);
        for _ in 0..2000 {
            swarm.step(0.01);
        }
        let min_gap = (0..n).flat_map(|i| (0..i).map(move |j| (i, j))).map(|(i, j)| (swarm.positions[i] - swarm.positions[j]).norm()).fold(f64::INFINITY, f64::min);
        assert!(min_gap > 0.5 * params.repulsion_m, "agents still bunched: {min_gap}");
        assert!(swarm.positions.iter().all(|p| p.norm() < 1.1), "agents left the area");
    }

    #[test]
    fn uniform_start_is_inside_and_seeded() {
        let area = Area::Peanut(swarm_core::Peanut::new(2.0, 1.5, 0.0, [0.0, 0.0]).unwrap());
        let a = uniform_start(&area, 50, 7);
        assert!(a.iter().all(|p| area.contains(*p)));
        assert_eq!(a, uniform_start(&area, 50, 7));
        assert_ne!(a, uniform_start(&area, 50, 8));
    }
}
