//! From a desired velocity to three thruster commands.
//!
//! The three thrusters sit 120 degrees apart and push tangentially (thruster `i` along body angle
//! `a_i = 120 i` degrees, mounted at radius `L` so that each adds torque `L f_i`): a holonomic
//! "kiwi" layout. The allocation inverts
//!
//! ```text
//! [Fx]   [cos a_0  cos a_1  cos a_2] [f_0]
//! [Fy] = [sin a_0  sin a_1  sin a_2] [f_1]
//! [ N]   [   L        L        L   ] [f_2]
//! ```
//!
//! which gives `f_i = (2/3)(Fx cos a_i + Fy sin a_i) + N / (3L)`. Commands scale down together
//! when one would exceed 1, so the direction is kept.

use serde::{Deserialize, Serialize};
use swarm_core::Vec2;

/// Body angles of the thrusters' push directions, radians.
pub const THRUSTER_ANGLES_RAD: [f64; 3] = [0.0, 2.0 * std::f64::consts::PI / 3.0, 4.0 * std::f64::consts::PI / 3.0];

/// What the buoy knows of its own hull, from calibration runs in calm water.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct HullCalibration {
    /// Mass including the water it carries along, kg: sets the speed controller's gains.
    pub effective_mass_kg: f64,
    /// Force of one thruster at command 1, N.
    pub max_thrust_n: f64,
    /// Drag `d_lin v + d_quad v |v|`: linear coefficient, N s/m.
    pub drag_linear_n_s_per_m: f64,
    /// Quadratic coefficient, N s²/m².
    pub drag_quadratic_n_s2_per_m2: f64,
    /// Thrust is `max_thrust_n * c^curve_exponent` in command `c` (sign kept); 1 is linear.
    #[serde(default = "one")]
    pub thrust_curve_exponent: f64,
}

fn one() -> f64 {
    1.0
}

impl HullCalibration {
    pub fn validate(&self) -> Result<(), String> {
        if !(self.effective_mass_kg > 0.0) {
            return Err(format!("effective_mass_kg must be positive, got {}", self.effective_mass_kg));
        }
        if !(self.max_thrust_n > 0.0) {
            return Err(format!("max_thrust_n must be positive, got {}", self.max_thrust_n));
        }
        if self.drag_linear_n_s_per_m < 0.0 || self.drag_quadratic_n_s2_per_m2 < 0.0 {
            return Err("drag coefficients must not be negative".into());
        }
        if self.drag_linear_n_s_per_m + self.drag_quadratic_n_s2_per_m2 <= 0.0 {
            return Err("some drag is needed for a finite speed".into());
        }
        if !(self.thrust_curve_exponent >= 1.0) {
            return Err(format!("thrust_curve_exponent must be at least 1, got {}", self.thrust_curve_exponent));
        }
        Ok(())
    }

    /// Calm-water drag force at speed `v_mps`, N.
    pub fn drag_n(&self, v_mps: f64) -> f64 {
        self.drag_linear_n_s_per_m * v_mps + self.drag_quadratic_n_s2_per_m2 * v_mps * v_mps
    }

    /// The command that makes one thruster push `force_n` (signed).
    pub fn command_for(&self, force_n: f64) -> f64 {
        let frac = (force_n / self.max_thrust_n).abs().powf(1.0 / self.thrust_curve_exponent);
        frac.copysign(force_n)
    }
}

/// Thruster forces for body-frame force `(fx, fy)` and no torque.
pub fn allocate(force_body_n: Vec2) -> [f64; 3] {
    THRUSTER_ANGLES_RAD.map(|a| 2.0 / 3.0 * (force_body_n.x * a.cos() + force_body_n.y * a.sin()))
}

/// Commands in [-1, 1] for earth-frame force `force_enu` at heading `heading_rad`, and whether
/// they saturated (scaled down together, keeping the direction).
pub fn commands_for_force(force_enu: Vec2, heading_rad: f64, hull: &HullCalibration) -> ([f64; 3], bool) {
    let (s, c) = heading_rad.sin_cos();
    let force_body = Vec2::new(c * force_enu.x + s * force_enu.y, -s * force_enu.x + c * force_enu.y);
    let forces = allocate(force_body);
    let peak = forces.iter().fold(0.0f64, |m, f| m.max(f.abs()));
    if peak > hull.max_thrust_n { (forces.map(|f| hull.command_for(f * hull.max_thrust_n / peak)), true) } else { (forces.map(|f| hull.command_for(f)), false) }
}

/// Proportional-integral speed control over ground, on top of the calibrated feed-forward:
/// `F = D(|v_d|) v_d/|v_d| + Kp (v_d - v) + Ki integral(v_d - v)`, `Kp = m / 1 s`, `Ki = Kp / 4 s`.
/// The integral holds the speed against steady wind and current; it stops growing while the
/// thrusters saturate (no wind-up).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SpeedController {
    integral_n: Vec2,
}

pub const SPEED_RESPONSE_S: f64 = 1.0;
pub const SPEED_INTEGRAL_S: f64 = 4.0;

impl SpeedController {
    pub fn reset(&mut self) {
        self.integral_n = Vec2::zeros();
    }

    /// Commands for desired velocity `desired` given the measured ground velocity (none: feed-
    /// forward only), over a control step of `dt_s`.
    pub fn commands(&mut self, desired: Vec2, measured: Option<Vec2>, heading_rad: f64, hull: &HullCalibration, dt_s: f64) -> [f64; 3] {
        let speed = desired.norm();
        let feed_forward = if speed > 0.0 { hull.drag_n(speed) / speed * desired } else { Vec2::zeros() };
        let Some(v) = measured else {
            return commands_for_force(feed_forward, heading_rad, hull).0;
        };
        let kp = hull.effective_mass_kg / SPEED_RESPONSE_S;
        let error = desired - v;
        let force = feed_forward + kp * error + self.integral_n;
        let (commands, saturated) = commands_for_force(force, heading_rad, hull);
        if !saturated {
            self.integral_n += kp / SPEED_INTEGRAL_S * error * dt_s;
        }
        commands
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hull() -> HullCalibration {
        HullCalibration { effective_mass_kg: 10.0, max_thrust_n: 4.0, drag_linear_n_s_per_m: 1.0, drag_quadratic_n_s2_per_m2: 10.0, thrust_curve_exponent: 1.0 }
    }

    /// Net body force and torque (per unit arm) of thruster forces.
    fn wrench(f: [f64; 3]) -> (Vec2, f64) {
        let mut force = Vec2::zeros();
        for (fi, a) in f.iter().zip(THRUSTER_ANGLES_RAD) {
            force += *fi * Vec2::new(a.cos(), a.sin());
        }
        (force, f.iter().sum())
    }

    #[test]
    fn allocation_reproduces_the_force_without_torque() {
        for want in [Vec2::new(1.0, 0.0), Vec2::new(-0.3, 2.0), Vec2::new(0.0, -5.0)] {
            let (got, torque) = wrench(allocate(want));
            assert!((got - want).norm() < 1e-12, "{want:?} -> {got:?}");
            assert!(torque.abs() < 1e-12);
        }
    }

    #[test]
    fn heading_rotates_into_the_body_frame() {
        // Heading north (pi/2): an eastward velocity is a push to the body's right (-y).
        let c = SpeedController::default().commands(Vec2::new(0.3, 0.0), None, std::f64::consts::FRAC_PI_2, &hull(), 0.1);
        let f = c.map(|ci| ci * 4.0);
        let (body, _) = wrench(f);
        assert!(body.x.abs() < 1e-9 && body.y < 0.0, "{body:?}");
        assert!((body.norm() - hull().drag_n(0.3)).abs() < 1e-9);
    }

    #[test]
    fn integral_action_holds_the_speed_against_a_steady_push() {
        // A first-order hull pushed back by 1 N: feed-forward alone falls short, PI does not.
        let h = hull();
        let sim = |feedback: bool| {
            let (mut v, mut ctl) = (0.0f64, SpeedController::default());
            for _ in 0..3000 {
                let c = ctl.commands(Vec2::new(0.3, 0.0), feedback.then_some(Vec2::new(v, 0.0)), 0.0, &h, 0.01);
                let (f, _) = wrench(c.map(|ci| ci * h.max_thrust_n));
                v += 0.01 / h.effective_mass_kg * (f.x - h.drag_n(v) - 1.0);
            }
            v
        };
        assert!(sim(false) < 0.25, "open loop {}", sim(false));
        assert!((sim(true) - 0.3).abs() < 1e-3, "closed loop {}", sim(true));
    }

    #[test]
    fn saturation_keeps_the_direction() {
        let v = Vec2::new(3.0, 1.0);
        let c = SpeedController::default().commands(v, None, 0.3, &hull(), 0.1);
        assert!(c.iter().all(|ci| ci.abs() <= 1.0 + 1e-12));
        assert!(c.iter().any(|ci| (ci.abs() - 1.0).abs() < 1e-12));
        let (body, _) = wrench(c);
        let (s, co) = 0.3f64.sin_cos();
        let enu = Vec2::new(co * body.x - s * body.y, s * body.x + co * body.y);
        assert!((enu.normalize() - v.normalize()).norm() < 1e-9);
    }

    #[test]
    fn the_calibration_refuses_what_gives_no_finite_speed_and_takes_the_edges() {
        let with = |f: fn(&mut HullCalibration)| {
            let mut h = hull();
            f(&mut h);
            h.validate()
        };
        assert_eq!(hull().validate(), Ok(()));
        assert!(with(|h| h.effective_mass_kg = 0.0).is_err());
        assert!(with(|h| h.effective_mass_kg = f64::NAN).is_err());
        assert!(with(|h| h.effective_mass_kg = -1.0).is_err());
        assert!(with(|h| h.max_thrust_n = 0.0).is_err());
        assert!(with(|h| h.max_thrust_n = f64::NAN).is_err());
        assert!(with(|h| h.drag_linear_n_s_per_m = -0.1).is_err());
        assert!(with(|h| h.drag_quadratic_n_s2_per_m2 = -0.1).is_err());
        // Either drag alone is enough; none is not.
        assert_eq!(with(|h| h.drag_linear_n_s_per_m = 0.0), Ok(()));
        assert_eq!(with(|h| h.drag_quadratic_n_s2_per_m2 = 0.0), Ok(()));
        assert_eq!(
            with(|h| {
                h.drag_linear_n_s_per_m = 1.0;
                h.drag_quadratic_n_s2_per_m2 = 1.0
            }),
            Ok(())
        );
        assert_eq!(
            with(|h| {
                h.drag_linear_n_s_per_m = 0.0;
                h.drag_quadratic_n_s2_per_m2 = 0.0
            }),
            Err("some drag is needed for a finite speed".into())
        );
        // A linear thruster is the least curved allowed.
        assert_eq!(with(|h| h.thrust_curve_exponent = 1.0), Ok(()));
        assert_eq!(with(|h| h.thrust_curve_exponent = 2.5), Ok(()));
        assert!(with(|h| h.thrust_curve_exponent = 0.99).is_err());
        assert!(with(|h| h.thrust_curve_exponent = f64::NAN).is_err());
    }

    #[test]
    fn drag_and_the_thrust_curve_by_hand() {
        let h = HullCalibration { drag_linear_n_s_per_m: 3.0, drag_quadratic_n_s2_per_m2: 5.0, ..hull() };
        // 3 * 2 + 5 * 2 * 2 N.
        assert_eq!(h.drag_n(2.0), 26.0);
        assert_eq!(h.drag_n(0.0), 0.0);
        // Thrust 4 c^2 N: a quarter of full thrust is command 0.5, either way.
        let curved = HullCalibration { thrust_curve_exponent: 2.0, ..hull() };
        assert!((curved.command_for(1.0) - 0.5).abs() < 1e-12);
        assert!((curved.command_for(-1.0) + 0.5).abs() < 1e-12);
        assert_eq!(hull().command_for(1.0), 0.25);
        // Unset in a calibration file, the curve is linear.
        let decoded: HullCalibration = toml::from_str("effective_mass_kg = 10.0\nmax_thrust_n = 4.0\ndrag_linear_n_s_per_m = 1.0\ndrag_quadratic_n_s2_per_m2 = 10.0\n").unwrap();
        assert_eq!(decoded, hull());
    }

    #[test]
    fn a_thruster_at_exactly_full_thrust_is_not_saturated() {
        // 6 N forward at heading 0: thruster 0 takes 2/3 of it, 4 N, its maximum; the others -2 N.
        let (c, saturated) = commands_for_force(Vec2::new(6.0, 0.0), 0.0, &hull());
        assert!(!saturated);
        assert_eq!(c[0], 1.0);
        assert!((c[1] + 0.5).abs() < 1e-12 && (c[2] + 0.5).abs() < 1e-12, "{c:?}");
        let (_, saturated) = commands_for_force(Vec2::new(6.000_001, 0.0), 0.0, &hull());
        assert!(saturated);
    }

    #[test]
    fn standing_still_asks_for_nothing() {
        // No desired speed, no measurement: no force (not 0/0).
        assert_eq!(SpeedController::default().commands(Vec2::zeros(), None, 0.0, &hull(), 0.1), [0.0; 3]);
    }

    #[test]
    fn the_integral_grows_at_kp_over_4_s_and_a_reset_clears_it() {
        // m = 10 kg: Kp = 10 N s/m, Ki = 2.5 N/m. Short of 0.2 m/s by 0.1 m/s for 1 s: 0.25 N
        // (the force, 0.6 N of drag and 1 N of error, leaves the thrusters unsaturated).
        let h = hull();
        let mut ctl = SpeedController::default();
        ctl.commands(Vec2::new(0.2, 0.0), Some(Vec2::new(0.1, 0.0)), 0.0, &h, 1.0);
        assert!((ctl.integral_n - Vec2::new(0.25, 0.0)).norm() < 1e-12, "{:?}", ctl.integral_n);
        // At speed, the force is the feed-forward (drag at 0.2 m/s: 0.2 + 0.4 N) plus the 0.25 N.
        let c = ctl.commands(Vec2::new(0.2, 0.0), Some(Vec2::new(0.2, 0.0)), 0.0, &h, 1.0);
        let (force, _) = wrench(c.map(|ci| ci * h.max_thrust_n));
        assert!((force - Vec2::new(0.85, 0.0)).norm() < 1e-9, "{force:?}");
        ctl.reset();
        assert_eq!(ctl, SpeedController::default());
    }
}
