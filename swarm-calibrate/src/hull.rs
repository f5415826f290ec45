//! Each fleet entry's hull from its powered stretches: the quadratic drag and the water the hull
//! carries along (its speed response), by output error. For each buoy from the first thrust
//! step on (motors off, then on), the hull's own equation (`world_model::hull`, earth frame:
//! `(m + m_a) dv/dt = R(ψ) Σ f_i - (d_lin + d_quad |v - v_c|)(v - v_c)`) is integrated from the
//! logged thruster commands and compass, the water `v_c` the still segments' drift, and its track
//! compared with the GPS's fixes (the offset between them solved exactly). The class's mass,
//! linear drag and thrusters (datasheet figures: weighed, or bench-tested) are kept; the two that
//! the water decides are fitted over a grid, per buoy, and pooled per entry.

use swarm_core::Vec2;
use world_model::class::ClassParams;
use world_model::hull::Hull;

use super::fits::Fitted;
use super::logs::{Logs, Track};
use super::stats;

/// The stretch of powered motion fitted after each step, s.
pub const POWERED_S: f64 = 40.0;
// The logs keep the compass that long after a step.
const _: () = assert!(POWERED_S < super::logs::HEADINGS_AFTER_A_STEP_S);
const DRAG: (f64, f64, usize) = (1.0, 60.0, 60);
const ADDED_MASS: (f64, f64, usize) = (0.2, 20.0, 40);
const SUBSTEP_S: f64 = 0.02;

fn grid((a, b, n): (f64, f64, usize), i: usize) -> f64 {
    a * (b / a).powf(i as f64 / (n - 1) as f64)
}

/// One buoy's fit: each of (quadratic drag, added mass) with whether it is at the grid's edge
/// (not told by the track), and the RMS residual, m.
fn fit_track(track: &Track, p: &ClassParams, water: Vec2) -> Option<([(f64, bool); 2], f64)> {
    let thrusts = track.thrusts.as_ref()?;
    // The first step: motors at 0, then not.
    let step = thrusts.windows(2).position(|w| w[0].1.iter().all(|c| *c == 0.0) && w[1].1.iter().any(|c| *c != 0.0))? + 1;
    let (t0, t1) = (thrusts[step].0, thrusts[step].0 + POWERED_S);
    let commands: Vec<&(f64, [f64; 3])> = thrusts[step..].iter().take_while(|(t, _)| *t <= t1).collect();
    let fixes: Vec<&(f64, Vec2)> = track.fixes.iter().filter(|(t, _)| *t >= t0 && *t <= t1).collect();
    if fixes.len() < 10 || track.headings.is_empty() {
        return None;
    }
    let heading = |t: f64| {
        let i = track.headings.partition_point(|(th, _)| *th <= t);
        track.headings[i.saturating_sub(1)].1
    };
    let hull = Hull::new(p.hull, Vec2::zeros(), 0.0);
    let force = |c: &[f64; 3], psi: f64| {
        let body = hull.thruster_wrench(*c).0;
        let (s, co) = psi.sin_cos();
        Vec2::new(co * body.x - s * body.y, s * body.x + co * body.y)
    };
    let forces: Vec<(f64, Vec2)> = commands.iter().map(|(t, c)| (*t, force(c, heading(*t)))).collect();
    let mut best: Option<(f64, usize, usize, f64)> = None;
    for i in 0..DRAG.2 {
        for j in 0..ADDED_MASS.2 {
            let (d_quad, m_a) = (grid(DRAG, i), grid(ADDED_MASS, j));
            let sse = track_error(&forces, &fixes, p, d_quad, p.hull.mass_kg + m_a, water, t1);
            if best.is_none_or(|b| sse < b.0) {
                best = Some((sse, i, j, sse));
            }
        }
    }
    let (sse, i, j, _) = best?;
    let edge = |k: usize, (_, _, n): (f64, f64, usize)| k == 0 || k == n - 1;
    Some(([(grid(DRAG, i), edge(i, DRAG)), (grid(ADDED_MASS, j), edge(j, ADDED_MASS))], (sse / fixes.len() as f64).sqrt()))
}

/// The squared distance between the fixes and the integrated track, its offset removed.
fn track_error(forces: &[(f64, Vec2)], fixes: &[&(f64, Vec2)], p: &ClassParams, d_quad: f64, mass: f64, water: Vec2, end: f64) -> f64 {
    let mut v = water;
    let mut x = Vec2::zeros();
    let mut t = forces[0].0;
    let mut k = 0;
    let mut track = Vec::with_capacity(fixes.len());
    let mut f = 0;
    while t <= end && f < fixes.len() {
        while k + 1 < forces.len() && forces[k + 1].0 <= t {
            k += 1;
        }
        while f < fixes.len() && fixes[f].0 <= t {
            track.push(x);
            f += 1;
        }
        let vr = v - water;
        let drag = (p.hull.drag_linear_n_s_per_m + d_quad * vr.norm()) * vr;
        v += (forces[k].1 - drag) / mass * SUBSTEP_S;
        x += v * SUBSTEP_S;
        t += SUBSTEP_S;
    }
    let n = track.len();
    if n == 0 {
        return f64::INFINITY;
    }
    let offset: Vec2 = fixes[..n].iter().zip(&track).map(|(fx, x)| fx.1 - x).sum::<Vec2>() / n as f64;
    fixes[..n].iter().zip(&track).map(|(fx, x)| (fx.1 - x - offset).norm_squared()).sum()
}

/// Per fleet entry: `fleet.N.drag_quadratic_n_s2_per_m2` and `fleet.N.added_mass_kg`.
pub fn fit(logs: &Logs, entries: &[(usize, ClassParams)], entry_of: &impl Fn(&str) -> Option<usize>, water: Option<Vec2>) -> Vec<Fitted> {
    let Some(water) = water else {
        // A hull's speed through the water is its speed over ground less the water's: unknown,
        // every drag would carry the current's error (a breeze's drift of 6 cm/s is 12% of 0.5 m/s).
        let why = "the water's own motion is undetermined (no still segment measured the drift), and the track's speed is over ground";
        return (0..entries.len()).flat_map(|e| [format!("fleet.{e}.drag_quadratic_n_s2_per_m2"), format!("fleet.{e}.added_mass_kg")]).map(|f| Fitted::undetermined(&f, why)).collect();
    };
    let mut per: Vec<Vec<([(f64, bool); 2], f64)>> = vec![Vec::new(); entries.len()];
    for track in &logs.tracks {
        if let Some(e) = entry_of(&track.node)
            && let Some(f) = fit_track(track, &entries[e].1, water)
        {
            per[e].push(f);
        }
    }
    let mut out = Vec::new();
    for (e, fits) in per.iter().enumerate() {
        let residual = Some(fits.iter().map(|f| f.1).sum::<f64>() / fits.len().max(1) as f64);
        for (field, pick, range) in [("drag_quadratic_n_s2_per_m2", 0, DRAG), ("added_mass_kg", 1, ADDED_MASS)] {
            let field = format!("fleet.{e}.{field}");
            let values: Vec<f64> = fits.iter().map(|f| f.0[pick]).filter(|(_, edge)| !edge).map(|(v, _)| v).collect();
            let i = stats::mean_interval(&values);
            out.push(match i {
                // An interval as wide as the value: the track does not tell it (a response faster
                // than the GPS's fixes can see, say).
                Some(i) if i.hi - i.lo < i.value.abs() => Fitted {
                    field,
                    interval: Some(i),
                    how: format!("the GPS track of {POWERED_S} s after the first thrust step, against the hull's equation from the commands logged"),
                    residual,
                    residual_unit: "m (RMS, fixes against the integrated track)".into(),
                    estimates: values.len(),
                },
                Some(i) => Fitted::undetermined(&field, format!("the buoys disagree: {:.3} to {:.3} over {} (the fixes cannot see the hull's response)", i.lo, i.hi, values.len())),
                None => Fitted::undetermined(
                    &field,
                    format!(
                        "{} of the entry's {} buoys with a thrust step and fixes after it are fitted inside {}..{}; {} needed{}",
                        values.len(),
                        fits.len(),
                        range.0,
                        range.1,
                        stats::MIN_ESTIMATES,
                        if pick == 1 { " (a hull's speed response, mass over drag, is often quicker than the GPS's fixes can see)" } else { "" }
                    ),
                ),
            });
        }
    }
    out
}
