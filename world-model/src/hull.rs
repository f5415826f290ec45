//! Planar hull dynamics of one buoy (surge, sway, yaw), in the style of Fossen's
//! maneuvering models, for an axisymmetric hull.
//!
//! Both designs are round (v1 a sphere, v2 a cylinder), so the surge and sway coefficients are
//! equal. The rigid-body and added-mass Coriolis terms then cancel in the translational equations,
//! which can be integrated in the earth frame:
//!
//! ```text
//! (m + m_a) dv/dt = R(psi) tau_body - (d_lin + d_quad |v - v_c|) (v - v_c)
//! (I_z + I_a) dr/dt = L sum(f_i) - (n_lin + n_quad |r|) r
//! ```
//!
//! `v_c` is the water's velocity (current, and in a sea the waves' orbital motion: `step_in`). The three thrusters push tangentially at body angles
//! 0, 120 and 240 degrees, at arm `L`; each gives `f_i = T_max sign(c_i) |c_i|^k`. Coefficients
//! and their sources are in `docs/world-models.md`.

use serde::{Deserialize, Serialize};
use swarm_core::Vec2;
use swarm_core::wire::{BuoyClass, TruthState};

use crate::waves::Sea;

/// Depth at which a hull feels the waves' orbital motion, m: the centroid of the submerged
/// volume, 0.049 m for the v1 (a sphere of radius 0.175 m at a 0.135 m draft) and 0.030 m for the
/// v2 (half its 0.060 m draft). One value for both: at a 1 s period (k = 4 rad/m) `e^(-k d)` at
/// 0.04 m is within 4% of either's own.
pub const ORBITAL_DEPTH_M: f64 = 0.04;

/// Body angles of the thrusters' push directions (the agent's allocation assumes the same).
pub const THRUSTER_ANGLES_RAD: [f64; 3] = [0.0, 2.0 * std::f64::consts::PI / 3.0, 4.0 * std::f64::consts::PI / 3.0];

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HullParams {
    pub mass_kg: f64,
    pub added_mass_kg: f64,
    pub yaw_inertia_kg_m2: f64,
    pub added_yaw_inertia_kg_m2: f64,
    pub drag_linear_n_s_per_m: f64,
    pub drag_quadratic_n_s2_per_m2: f64,
    pub yaw_drag_linear_n_m_s: f64,
    pub yaw_drag_quadratic_n_m_s2: f64,
    /// Thrust of one thruster at command 1, N.
    pub max_thrust_n: f64,
    /// Thrust curve `T_max sign(c) |c|^k` (2: thrust grows with the square of the propeller's
    /// speed, which the ESC's command sets).
    pub thrust_curve_exponent: f64,
    /// Thruster arm about the yaw axis, m.
    pub thruster_arm_m: f64,
}

impl HullParams {
    /// The paper's two designs; see `docs/world-models.md` for every number and its source.
    pub fn of(class: BuoyClass) -> Self {
        match class {
            BuoyClass::V1 => HullParams {
                mass_kg: 7.4,
                added_mass_kg: 3.7,
                yaw_inertia_kg_m2: 0.091,
                added_yaw_inertia_kg_m2: 0.0,
                drag_linear_n_s_per_m: 1.0,
                drag_quadratic_n_s2_per_m2: 15.6,
                yaw_drag_linear_n_m_s: 0.05,
                yaw_drag_quadratic_n_m_s2: 0.02,
                max_thrust_n: 3.66,
                thrust_curve_exponent: 2.0,
                thruster_arm_m: 0.22,
            },
            BuoyClass::V2 => HullParams {
                mass_kg: 3.2,
                added_mass_kg: 3.2,
                yaw_inertia_kg_m2: 0.027,
                added_yaw_inertia_kg_m2: 0.0,
                drag_linear_n_s_per_m: 0.5,
                drag_quadratic_n_s2_per_m2: 6.3,
                yaw_drag_linear_n_m_s: 0.03,
                yaw_drag_quadratic_n_m_s2: 0.01,
                max_thrust_n: 23.1,
                thrust_curve_exponent: 2.0,
                thruster_arm_m: 0.10,
            },
        }
    }

    /// The command in [0, 1] at which one thruster gives `thrust_n`.
    pub fn command_for(&self, thrust_n: f64) -> f64 {
        (thrust_n / self.max_thrust_n).clamp(0.0, 1.0).powf(1.0 / self.thrust_curve_exponent)
    }

    pub fn thrust_n(&self, command: f64) -> f64 {
        let c = command.clamp(-1.0, 1.0);
        self.max_thrust_n * c.abs().powf(self.thrust_curve_exponent) * c.signum()
    }

    /// Steady speed under a constant force `force_n` in still water: the positive root of
    /// `d_quad v^2 + d_lin v = F`.
    pub fn terminal_speed_mps(&self, force_n: f64) -> f64 {
        let (a, b) = (self.drag_quadratic_n_s2_per_m2, self.drag_linear_n_s_per_m);
        if a == 0.0 {
            return force_n / b;
        }
        (-b + (b * b + 4.0 * a * force_n).sqrt()) / (2.0 * a)
    }

    /// The weakest direction's full-command force: pushing along a thruster's own axis, where
    /// the other two help at half strength (`1.5 T_max`).
    pub fn min_full_force_n(&self) -> f64 {
        1.5 * self.max_thrust_n
    }

    /// Calm-water drag at speed `v_mps`, N.
    pub fn drag_n(&self, v_mps: f64) -> f64 {
        self.drag_linear_n_s_per_m * v_mps + self.drag_quadratic_n_s2_per_m2 * v_mps * v_mps
    }
}

/// The state of one hull.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hull {
    pub params: HullParams,
    pub position: Vec2,
    pub velocity: Vec2,
    pub heading_rad: f64,
    pub yaw_rate_rad_s: f64,
}

/// External forces on a hull during a step, earth frame.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Environment {
    /// Water velocity at the hull, m/s.
    pub current_mps: Vec2,
    /// Any other force (wind, waves), N.
    pub force_n: Vec2,
}

impl Hull {
    pub fn new(params: HullParams, position: Vec2, heading_rad: f64) -> Self {
        Self { params, position, velocity: Vec2::zeros(), heading_rad, yaw_rate_rad_s: 0.0 }
    }

    /// Body-frame force and yaw moment of three thruster commands.
    pub fn thruster_wrench(&self, commands: [f64; 3]) -> (Vec2, f64) {
        let mut force = Vec2::zeros();
        let mut sum = 0.0;
        for (c, a) in commands.iter().zip(THRUSTER_ANGLES_RAD) {
            let f = self.params.thrust_n(*c);
            force += f * Vec2::new(a.cos(), a.sin());
            sum += f;
        }
        (force, self.params.thruster_arm_m * sum)
    }

    /// Advances by `dt_s` in `substeps` semi-implicit Euler steps, in calm water.
    pub fn step(&mut self, commands: [f64; 3], env: &Environment, dt_s: f64, substeps: u32) {
        self.step_in(commands, env, &Sea::flat(), 0.0, dt_s, substeps);
    }

    /// Advances by `dt_s` from time `t_s` in `substeps` semi-implicit Euler steps, floating in
    /// `sea`. The waves act three ways (`docs/world-models.md`, "Waves"): drag acts on the
    /// velocity relative to the water's orbital motion as well as the current; the water's
    /// acceleration along the hull's path carries the hull (Morison's inertia term: a floating
    /// body's displaced mass is its own, so with its added mass it takes the whole of `Du/Dt`),
    /// from which the Stokes drift follows without being added; and the hull tilts with the
    /// surface, so the thrust's part along the waves shrinks by the cosine of the slope. An
    /// axisymmetric hull feels no first-order yaw moment from waves: the heading is left alone.
    /// A flat sea gives `step`'s result to the last bit.
    pub fn step_in(&mut self, commands: [f64; 3], env: &Environment, sea: &Sea, t_s: f64, dt_s: f64, substeps: u32) {
        let p = self.params;
        let (body_force, moment) = self.thruster_wrench(commands);
        let h = dt_s / substeps as f64;
        let mass = p.mass_kg + p.added_mass_kg;
        let inertia = p.yaw_inertia_kg_m2 + p.added_yaw_inertia_kg_m2;
        let towards = sea.towards();
        let (mut orbital, mut slope) = sea.felt_by_hull(self.position, ORBITAL_DEPTH_M, t_s);
        for k in 0..substeps {
            let (s, c) = self.heading_rad.sin_cos();
            let mut thrust = Vec2::new(c * body_force.x - s * body_force.y, s * body_force.x + c * body_force.y);
            if slope != 0.0 {
                let along = thrust.dot(&towards);
                thrust -= towards * (along * (1.0 - 1.0 / slope.hypot(1.0)));
            }
            let relative = self.velocity - env.current_mps - orbital;
            let k_drag = p.drag_linear_n_s_per_m + p.drag_quadratic_n_s2_per_m2 * relative.norm();
            // Drag at most stops the hull in the water within a substep, never throws it back
            // (an explicit step with `k h / m > 1` would, and then diverge): for the designs'
            // coefficients and a 1 ms to 0.1 s substep it never binds, and changes no digest.
            let drag = if k_drag * h <= mass { -k_drag * relative } else { -(mass / h) * relative };
            self.velocity += h / mass * (thrust + drag + env.force_n);
            let r = self.yaw_rate_rad_s;
            let k_yaw = p.yaw_drag_linear_n_m_s + p.yaw_drag_quadratic_n_m_s2 * r.abs();
            let yaw_drag = if k_yaw * h <= inertia { -k_yaw * r } else { -(inertia / h) * r };
            self.yaw_rate_rad_s += h / inertia * (moment + yaw_drag);
            self.position += h * self.velocity;
            self.heading_rad = (self.heading_rad + h * self.yaw_rate_rad_s).rem_euclid(std::f64::consts::TAU);
            if !sea.is_flat() {
                let (next, next_slope) = sea.felt_by_hull(self.position, ORBITAL_DEPTH_M, t_s + f64::from(k + 1) * h);
                self.velocity += next - orbital;
                (orbital, slope) = (next, next_slope);
            }
        }
    }

    pub fn truth(&self) -> TruthState {
        TruthState { position_m: [self.position.x, self.position.y], velocity_mps: [self.velocity.x, self.velocity.y], heading_rad: self.heading_rad, yaw_rate_rad_s: self.yaw_rate_rad_s }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::class::ClassParams;

    /// Commands that push along body x with all three thrusters, at force `1.5 f` on the axis.
    fn along_x(p: &HullParams, f: f64) -> [f64; 3] {
        [p.command_for(f), -p.command_for(f / 2.0), -p.command_for(f / 2.0)]
    }

    fn run_to_steady(class: BuoyClass, commands: [f64; 3]) -> Hull {
        let mut hull = Hull::new(HullParams::of(class), Vec2::zeros(), 0.0);
        for _ in 0..600 {
            hull.step(commands, &Environment::default(), 0.1, 10);
        }
        hull
    }

    #[test]
    fn terminal_speed_matches_the_closed_form() {
        for class in [BuoyClass::V1, BuoyClass::V2] {
            let p = HullParams::of(class);
            let hull = run_to_steady(class, along_x(&p, p.max_thrust_n));
            let expected = p.terminal_speed_mps(p.min_full_force_n());
            assert!((hull.velocity.norm() - expected).abs() < 1e-6, "{class:?}: {} vs {expected}", hull.velocity.norm());
            assert!(hull.velocity.y.abs() < 1e-9 && hull.yaw_rate_rad_s.abs() < 1e-9);
        }
    }

    /// The thruster command (thruster 0, along body x) that holds `speed_mps` in calm water, found
    /// by bisection on the simulated hull: a measurement, not the drag law solved backwards.
    fn measured_command_for(class: BuoyClass, speed_mps: f64) -> f64 {
        let p = HullParams::of(class);
        let (mut lo, mut hi) = (0.0, p.max_thrust_n);
        for _ in 0..40 {
            let f = 0.5 * (lo + hi);
            if run_to_steady(class, along_x(&p, f)).velocity.norm() < speed_mps {
                lo = f;
            } else {
                hi = f;
            }
        }
        p.command_for(0.5 * (lo + hi))
    }

    #[test]
    fn v2_is_about_80_percent_faster_in_nominal_operation() {
        // The paper: v1 runs at about 0.5 m/s, v2 "about 80% faster than v1 in nominal test
        // operations, although the thrusters are capable of performing at much higher intensity".
        let (v1, v2) = (ClassParams::of(BuoyClass::V1).nominal_speed_mps, ClassParams::of(BuoyClass::V2).nominal_speed_mps);
        assert_eq!(v1, 0.5);
        assert!((v2 / v1 - 1.8).abs() < 1e-12, "v2/v1 = {}", v2 / v1);
        // What each hull needs for it, worked by hand from docs/world-models.md's table (drag
        // d_lin v + d_quad v^2 on the 1.5 f of the along-x pattern, thrust T_max c^2): v1
        // (1.0 x 0.5 + 15.6 x 0.25) / 1.5 / 3.66 N = 0.801 of full thrust, c = 0.895, near its
        // limit, as the paper's v1 that "drastically underperformed"; v2 (0.5 x 0.9 + 6.3 x 0.81)
        // / 1.5 / 23.1 N (the T100's datasheet) = 0.160, c = 0.400, far below it.
        let (c1, c2) = (measured_command_for(BuoyClass::V1, v1), measured_command_for(BuoyClass::V2, v2));
        assert!((c1 - 0.895).abs() < 0.002, "v1 holds 0.5 m/s at command {c1:.4}");
        assert!((c2 - 0.400).abs() < 0.002, "v2 holds 0.9 m/s at command {c2:.4}");
    }

    #[test]
    fn heading_turns_the_thrust() {
        let mut hull = Hull::new(HullParams::of(BuoyClass::V1), Vec2::zeros(), std::f64::consts::FRAC_PI_2);
        let commands = along_x(&hull.params, hull.params.max_thrust_n);
        for _ in 0..100 {
            hull.step(commands, &Environment::default(), 0.1, 10);
        }
        assert!(hull.velocity.y > 0.4 && hull.velocity.x.abs() < 1e-9, "{:?}", hull.velocity);
    }

    #[test]
    fn equal_commands_spin_without_moving() {
        let mut hull = Hull::new(HullParams::of(BuoyClass::V2), Vec2::zeros(), 0.0);
        for _ in 0..50 {
            hull.step([0.3; 3], &Environment::default(), 0.1, 10);
        }
        assert!(hull.velocity.norm() < 1e-12 && hull.yaw_rate_rad_s > 0.1);
    }

    #[test]
    fn current_carries_an_idle_hull() {
        let mut hull = Hull::new(HullParams::of(BuoyClass::V1), Vec2::zeros(), 0.0);
        let env = Environment { current_mps: Vec2::new(0.2, 0.0), force_n: Vec2::zeros() };
        // Near the water's speed only the linear drag acts: time constant m / d_lin = 11 s.
        for _ in 0..3000 {
            hull.step([0.0; 3], &env, 0.1, 10);
        }
        assert!((hull.velocity - Vec2::new(0.2, 0.0)).norm() < 1e-6);
    }

    /// Round numbers for working the integration by hand: mass 3 + 1 kg, yaw inertia 1.5 + 0.5
    /// kg m², drag 1 N s/m and 2 N s²/m², yaw drag 0.1 and 0.2, thrust 4 c² N on an arm of 0.25 m.
    /// (Sums that are not also products, and a ratio that is not also a remainder.)
    fn round() -> HullParams {
        HullParams {
            mass_kg: 3.0,
            added_mass_kg: 1.0,
            yaw_inertia_kg_m2: 1.5,
            added_yaw_inertia_kg_m2: 0.5,
            drag_linear_n_s_per_m: 1.0,
            drag_quadratic_n_s2_per_m2: 2.0,
            yaw_drag_linear_n_m_s: 0.1,
            yaw_drag_quadratic_n_m_s2: 0.2,
            max_thrust_n: 4.0,
            thrust_curve_exponent: 2.0,
            thruster_arm_m: 0.25,
        }
    }

    #[test]
    fn two_substeps_worked_by_hand() {
        // 8 N east from rest, 0.02 s in two steps of 0.01 s, semi-implicit (velocity first):
        // v1 = 0.01 / 4 x 8 = 0.02, x1 = 0.0002; v2 = v1 + 0.0025 (8 - (1 + 2 x 0.02) 0.02)
        // = 0.039948, x2 = x1 + 0.01 v2 = 0.00059948.
        let mut hull = Hull::new(round(), Vec2::zeros(), 0.0);
        hull.step([0.0; 3], &Environment { current_mps: Vec2::zeros(), force_n: Vec2::new(8.0, 0.0) }, 0.02, 2);
        assert!((hull.velocity - Vec2::new(0.039948, 0.0)).norm() < 1e-12, "{:?}", hull.velocity);
        assert!((hull.position - Vec2::new(0.000_599_48, 0.0)).norm() < 1e-12, "{:?}", hull.position);
        // Equal commands 0.5: 1 N each, no net force, a moment of 0.25 x 3 = 0.75 N m on 2 kg m²:
        // r1 = 0.005 x 0.75 = 0.00375, a1 = 0.0000375; r2 = r1 + 0.005 (0.75 - (0.1 + 0.2 x
        // 0.00375) 0.00375) = 0.0074981109375, a2 = a1 + 0.01 r2 = 0.000112481109375.
        let mut hull = Hull::new(round(), Vec2::zeros(), 0.0);
        hull.step([0.5; 3], &Environment::default(), 0.02, 2);
        assert!((hull.yaw_rate_rad_s - 0.007_498_110_937_5).abs() < 1e-12, "{}", hull.yaw_rate_rad_s);
        assert!((hull.heading_rad - 0.000_112_481_109_375).abs() < 1e-12, "{}", hull.heading_rad);
        assert!(hull.velocity.norm() < 1e-12);
        // Commands (0, 0.5, -0.5): +1 N at 120 degrees and -1 N at 240, sqrt(3) N along body y and
        // no moment. At heading 45 degrees body y points north-west: one step of 0.01 s from rest
        // gives 0.01 / 4 x sqrt(1.5) = 0.00306186 m/s west and as much north.
        let mut hull = Hull::new(round(), Vec2::zeros(), std::f64::consts::FRAC_PI_4);
        hull.step([0.0, 0.5, -0.5], &Environment::default(), 0.01, 1);
        let v = 0.003_061_862_178_478_972;
        assert!((hull.velocity - Vec2::new(-v, v)).norm() < 1e-12, "{:?}", hull.velocity);
        assert!(hull.yaw_rate_rad_s.abs() < 1e-12);
    }

    #[test]
    fn drag_thrust_and_terminal_speed_by_hand() {
        let p = HullParams { drag_linear_n_s_per_m: 3.0, drag_quadratic_n_s2_per_m2: 5.0, ..round() };
        // 3 x 2 + 5 x 2 x 2 N.
        assert_eq!(p.drag_n(2.0), 26.0);
        assert_eq!(p.drag_n(0.0), 0.0);
        // Its inverse: 26 N holds 2 m/s.
        assert!((p.terminal_speed_mps(26.0) - 2.0).abs() < 1e-12);
        // Linear drag only: F / d_lin.
        let linear = HullParams { drag_quadratic_n_s2_per_m2: 0.0, ..p };
        assert_eq!(linear.terminal_speed_mps(6.0), 2.0);
        // 4 c² N, sign kept.
        assert_eq!(p.thrust_n(0.5), 1.0);
        assert_eq!(p.thrust_n(-0.5), -1.0);
        assert_eq!(p.thrust_n(2.0), 4.0, "commands are clamped to [-1, 1]");
    }
}
