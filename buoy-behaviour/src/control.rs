//! The paper's cooperative control law for dynamic area coverage, exactly as printed:
//!
//! `dr_i/dt = v0_i T / max(1, |T|)`,
//! `T = s(beta A(r_i)) (-grad A / |grad A|) - sum_j (a_R / r_ij)^d (r_j - r_i) / r_ij`,
//! with `s(x) = 1 / (1 + exp(-x))`, `d = 6`, `a_R = 0.38 sqrt(S/N)` and `beta = 40/S`.
//!
//! The attraction's norm follows the formula (about 1 outside the area, about 0 deep inside), not
//! the paper's sentence that says the opposite; see DESIGN.md.

use serde::{Deserialize, Serialize};
use swarm_core::{Area, Vec2};

use swarm_core::SpeedRule;

/// The law's free parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ControlParams {
    /// Power of the repulsion, `d`.
    pub exponent: i32,
    /// Repulsion strength `a_R`, m.
    pub repulsion_m: f64,
    /// Steepness of the attraction's transition, `beta`, 1/m².
    pub beta_per_m2: f64,
    pub speed_rule: SpeedRule,
}

impl ControlParams {
    /// The paper's optimised values for a swarm of `n_agents` covering `surface_m2`.
    pub fn paper(surface_m2: f64, n_agents: usize, speed_rule: SpeedRule) -> Self {
        Self { exponent: 6, repulsion_m: 0.38 * (surface_m2 / n_agents.max(1) as f64).sqrt(), beta_per_m2: 40.0 / surface_m2, speed_rule }
    }
}

fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

/// The attraction term `s(beta A) (-grad A / |grad A|)`; zero where the gradient vanishes.
pub fn attraction(area: &Area, own: Vec2, params: &ControlParams) -> Vec2 {
    let grad = area.gradient(own);
    let norm = grad.norm();
    if norm == 0.0 {
        return Vec2::zeros();
    }
    -sigmoid(params.beta_per_m2 * area.value(own)) / norm * grad
}

/// The repulsion term `-sum_j (a_R / r_ij)^d (r_j - r_i) / r_ij`. A neighbour at the agent's own
/// position gives no direction and is skipped.
pub fn repulsion(own: Vec2, neighbours: impl IntoIterator<Item = Vec2>, params: &ControlParams) -> Vec2 {
    let mut sum = Vec2::zeros();
    for other in neighbours {
        let delta = other - own;
        let r = delta.norm();
        if r == 0.0 {
            continue;
        }
        sum -= (params.repulsion_m / r).powi(params.exponent) / r * delta;
    }
    sum
}

/// The area-coverage target `T` of one agent.
pub fn coverage_target(area: &Area, own: Vec2, neighbours: impl IntoIterator<Item = Vec2>, params: &ControlParams) -> Vec2 {
    attraction(area, own, params) + repulsion(own, neighbours, params)
}

/// The commanded velocity for target `t` and the agent's own speed limit `v0_mps`; its norm
/// never exceeds `v0_mps`.
pub fn velocity(t: Vec2, v0_mps: f64, rule: SpeedRule) -> Vec2 {
    let norm = t.norm();
    let scale = match rule {
        SpeedRule::Capped => norm.max(1.0),
        SpeedRule::Constant if norm > 0.0 => norm,
        SpeedRule::Constant => return Vec2::zeros(),
    };
    v0_mps / scale * t
}

/// One agent's commanded velocity: `coverage_target` then `velocity`.
pub fn control(area: &Area, own: Vec2, neighbours: impl IntoIterator<Item = Vec2>, v0_mps: f64, params: &ControlParams) -> Vec2 {
    velocity(coverage_target(area, own, neighbours, params), v0_mps, params.speed_rule)
}

#[cfg(test)]
mod tests {
    use super::*;
    use swarm_core::{Disk, Peanut};

    fn disk() -> Area {
        Area::Disk(Disk::new(10.0, [0.0, 0.0]).unwrap())
    }

    #[test]
    fn agent_outside_is_pulled_in_at_full_speed() {
        let area = disk();
        let params = ControlParams::paper(area.surface_m2(), 10, SpeedRule::Capped);
        let own = Vec2::new(30.0, 40.0);
        let v = control(&area, own, [], 0.5, &params);
        assert!((v.norm() - 0.5).abs() < 1e-6, "speed {}", v.norm());
        let inward = -own.normalize();
        assert!((v.normalize() - inward).norm() < 1e-9, "direction {v:?}");
    }

    #[test]
    fn agent_deep_inside_alone_barely_moves_with_the_printed_rule() {
        let area = disk();
        let params = ControlParams::paper(area.surface_m2(), 10, SpeedRule::Capped);
        let v = control(&area, Vec2::new(1.0, 0.0), [], 0.5, &params);
        assert!(v.norm() < 0.5 * 1e-3, "speed {}", v.norm());
        let constant = ControlParams { speed_rule: SpeedRule::Constant, ..params };
        let v = control(&area, Vec2::new(1.0, 0.0), [], 0.5, &constant);
        assert!((v.norm() - 0.5).abs() < 1e-12);
    }

    #[test]
    fn two_close_agents_push_apart() {
        let area = disk();
        let params = ControlParams::paper(area.surface_m2(), 4, SpeedRule::Capped);
        let a = Vec2::new(-0.5, 0.0);
        let b = Vec2::new(0.5, 0.0);
        assert!(b.x - a.x < params.repulsion_m);
        let va = control(&area, a, [b], 1.0, &params);
        let vb = control(&area, b, [a], 1.0, &params);
        assert!(va.x < 0.0 && vb.x > 0.0, "va {va:?} vb {vb:?}");
        assert!((va + vb).norm() < 1e-9, "symmetric pair must move symmetrically");
    }

    #[test]
    fn speed_never_exceeds_v0() {
        let area = Area::Peanut(Peanut::new(5.0, 1.7, 0.3, [0.0, 0.0]).unwrap());
        for rule in [SpeedRule::Capped, SpeedRule::Constant] {
            let params = ControlParams::paper(area.surface_m2(), 20, rule);
            let mut seed = 12345u64;
            let mut next = || {
                seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                (seed >> 11) as f64 / (1u64 << 53) as f64 * 20.0 - 10.0
            };
            for _ in 0..2000 {
                let own = Vec2::new(next(), next());
                let others: Vec<Vec2> = (0..5).map(|_| own + Vec2::new(next(), next()) * 0.02).collect();
                let v = control(&area, own, others, 0.7, &params);
                assert!(v.norm() <= 0.7 * (1.0 + 1e-12), "{rule:?}: speed {}", v.norm());
            }
        }
    }

    /// Closed-form values of the printed law, each worked by hand from the formula: the ideal
    /// model, the replay and the differential test all run this code, so only these can tell a
    /// misprinted law.
    #[test]
    fn repulsion_at_half_a_r_is_64_times_the_unit_vector_away() {
        let params = ControlParams::paper(400.0, 16, SpeedRule::Capped);
        let a_r = params.repulsion_m;
        // (a_R / (a_R/2))^6 = 2^6 = 64, along (r_i - r_j) / r_ij.
        let r = repulsion(Vec2::zeros(), [Vec2::new(a_r / 2.0, 0.0)], &params);
        assert!((r - Vec2::new(-64.0, 0.0)).norm() < 1e-9, "{r:?}");
        // At a_R exactly: 1; at 2 a_R: 2^-6; from two sides: they cancel; they add up linearly.
        let r = repulsion(Vec2::zeros(), [Vec2::new(0.0, a_r)], &params);
        assert!((r - Vec2::new(0.0, -1.0)).norm() < 1e-12, "{r:?}");
        let r = repulsion(Vec2::zeros(), [Vec2::new(-2.0 * a_r, 0.0)], &params);
        assert!((r - Vec2::new(1.0 / 64.0, 0.0)).norm() < 1e-12, "{r:?}");
        let r = repulsion(Vec2::zeros(), [Vec2::new(a_r, 0.0), Vec2::new(-a_r, 0.0)], &params);
        assert!(r.norm() < 1e-12, "{r:?}");
        let r = repulsion(Vec2::new(1.0, 1.0), [Vec2::new(1.0 + a_r, 1.0), Vec2::new(1.0, 1.0 + a_r)], &params);
        assert!((r - Vec2::new(-1.0, -1.0)).norm() < 1e-12, "{r:?}");
    }

    #[test]
    fn attraction_weighs_one_half_on_the_boundary_and_follows_the_sigmoid_elsewhere() {
        // Disk of radius 10: A = |r|^2 - 100, S = 100 pi, beta = 40 / S.
        let area = disk();
        let params = ControlParams::paper(area.surface_m2(), 10, SpeedRule::Capped);
        assert!((params.beta_per_m2 - 40.0 / (100.0 * std::f64::consts::PI)).abs() < 1e-15);
        // On the boundary A = 0 and s(0) = 1/2, pointing inward.
        let a = attraction(&area, Vec2::new(0.0, 10.0), &params);
        assert!((a - Vec2::new(0.0, -0.5)).norm() < 1e-12, "{a:?}");
        // At radius 5: A = -75, weight 1 / (1 + e^(75 beta)) = 7.125e-5 (worked by hand: 75 beta = 9.549).
        let a = attraction(&area, Vec2::new(-5.0, 0.0), &params);
        assert!((a.x - 7.125e-5).abs() < 0.001e-5 && a.y.abs() < 1e-15, "{a:?}");
        // At radius 15: A = 125, weight 1 / (1 + e^(-15.915)) = 1 - 1.225e-7.
        let a = attraction(&area, Vec2::new(15.0, 0.0), &params);
        assert!((a.x + 1.0 - 1.225e-7).abs() < 0.001e-7, "{a:?}");
    }

    #[test]
    fn the_speed_rule_caps_or_normalises_the_target() {
        let t = Vec2::new(0.3, 0.4);
        // |T| = 0.5: capped keeps it (v0 T), constant brings it to v0.
        assert!((velocity(t, 2.0, SpeedRule::Capped) - Vec2::new(0.6, 0.8)).norm() < 1e-12);
        assert!((velocity(t, 2.0, SpeedRule::Constant) - Vec2::new(1.2, 1.6)).norm() < 1e-12);
        // |T| = 64: both give v0 along T.
        let t = Vec2::new(-64.0, 0.0);
        for rule in [SpeedRule::Capped, SpeedRule::Constant] {
            assert!((velocity(t, 0.5, rule) - Vec2::new(-0.5, 0.0)).norm() < 1e-12, "{rule:?}");
        }
        // No target: no velocity under either rule (not 0/0).
        for rule in [SpeedRule::Capped, SpeedRule::Constant] {
            assert_eq!(velocity(Vec2::zeros(), 0.5, rule), Vec2::zeros(), "{rule:?}");
        }
        // On the boundary with a neighbour at a_R/2 straight inward: T = (64 - 0.5, 0),
        // the repulsion outward, the attraction inward.
        let area = disk();
        let params = ControlParams::paper(area.surface_m2(), 10, SpeedRule::Capped);
        let own = Vec2::new(10.0, 0.0);
        let t = coverage_target(&area, own, [own - Vec2::new(params.repulsion_m / 2.0, 0.0)], &params);
        assert!((t - Vec2::new(64.0 - 0.5, 0.0)).norm() < 1e-9, "{t:?}");
    }

    #[test]
    fn paper_parameters() {
        let p = ControlParams::paper(400.0, 16, SpeedRule::Capped);
        assert_eq!(p.exponent, 6);
        assert!((p.repulsion_m - 0.38 * 5.0).abs() < 1e-12);
        assert!((p.beta_per_m2 - 0.1).abs() < 1e-12);
    }
}
