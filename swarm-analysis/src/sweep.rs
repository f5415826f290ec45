//! `orchestrator sweep`: the ideal model's frequency response, run in-process and in parallel.
//!
//! Every run is one `(omega_bar, rho_f, seed)`. The seed alone fixes the start (uniform in the
//! area at `t = 0`), so every frequency and fraction starts from the same configurations. Times of
//! the protocol are in units of `R0 / v0`, which makes a run invariant under rescaling `v0` and
//! `omega` together.

use std::f64::consts::PI;
use std::io::Write;
use std::path::Path;

use anyhow::Context;
use buoy_behaviour::control::ControlParams;
use rayon::prelude::*;
use swarm_core::SpeedRule;
use swarm_core::{TargetSpec, Vec2};

use crate::ideal::{IdealSwarm, uniform_start};
use crate::metrics::{MetricArea, equal_area_radius};
use swarm_scenario::{Loaded, Protocol, ScenarioError};

/// Everything a run needs that does not change between runs.
#[derive(Debug, Clone)]
pub struct SweepSetup {
    pub scenario: Loaded,
    pub r0_m: f64,
    pub n: usize,
    pub v0_mps: f64,
    pub fast_factor: f64,
    pub speed_rule: SpeedRule,
    pub sensing_radius_m: f64,
    pub protocol: Protocol,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunPoint {
    pub omega_bar: f64,
    pub rho_f: f64,
    pub seed: u64,
}

/// How a run's time is split, in seconds and steps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunPlan {
    pub omega_rad_per_s: f64,
    pub dt_s: f64,
    pub warmup_s: f64,
    pub window_s: f64,
    pub samples: u32,
    pub steps: u64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunResult {
    pub point: RunPoint,
    pub plan: RunPlan,
    /// `omega R0 / <v>`, normalised by the swarm's mean speed (the paper's Fig. of the
    /// heterogeneous swarm).
    pub omega_bar_mean: f64,
    pub p_t: f64,
    pub p_c: f64,
    pub p_t_std: f64,
    pub p_c_std: f64,
}

impl SweepSetup {
    pub fn from_scenario(scenario: Loaded, speed_rule: Option<SpeedRule>) -> Result<Self, ScenarioError> {
        let sweep = scenario.sweep()?.clone();
        let r0_m = scenario.r0_m()?;
        let surface = scenario.target(None)?.surface_m2();
        let sensing_radius_m = scenario.scenario.metrics.sensing_radius_m.unwrap_or_else(|| equal_area_radius(surface, sweep.n));
        Ok(Self {
            speed_rule: speed_rule.unwrap_or(scenario.scenario.control.speed_rule),
            r0_m,
            n: sweep.n,
            v0_mps: sweep.v0_mps,
            fast_factor: sweep.fast_factor,
            sensing_radius_m,
            protocol: sweep.protocol,
            scenario,
        })
    }

    pub fn points(&self) -> Vec<RunPoint> {
        let sweep = self.scenario.scenario.sweep.as_ref().expect("validated");
        let mut points = Vec::new();
        for &rho_f in &sweep.rho_f {
            for &omega_bar in &sweep.omega_bar {
                for &seed in &sweep.seeds {
                    points.push(RunPoint { omega_bar, rho_f, seed });
                }
            }
        }
        points
    }

    pub fn fast_count(&self, rho_f: f64) -> usize {
        ((rho_f * self.n as f64).round() as usize).min(self.n)
    }

    pub fn speeds(&self, rho_f: f64) -> Vec<f64> {
        let fast = self.fast_count(rho_f);
        (0..self.n).map(|i| if i < fast { self.fast_factor * self.v0_mps } else { self.v0_mps }).collect()
    }

    pub fn plan(&self, point: &RunPoint) -> RunPlan {
        let p = &self.protocol;
        let t0 = self.r0_m / self.v0_mps;
        let omega = point.omega_bar / t0;
        let period = 2.0 * PI / omega;
        let dt_s = (p.dt * t0).min(period / p.steps_per_period as f64);
        let warmup_s = (p.warmup * t0).max(p.warmup_periods * period);
        let window_s = (p.window * t0).max(p.window_periods * period);
        let samples = ((p.samples_per_period as f64 * window_s / period).ceil() as u64).clamp(p.min_samples as u64, p.max_samples as u64) as u32;
        let steps = ((warmup_s + window_s) / dt_s).ceil() as u64;
        RunPlan { omega_rad_per_s: omega, dt_s, warmup_s, window_s, samples, steps }
    }

    fn target(&self, omega: f64) -> TargetSpec {
        self.scenario.target(Some(omega)).expect("validated")
    }

    /// Runs one point; `progress` is told of every block of steps done.
    pub fn run(&self, point: RunPoint, progress: &(dyn Fn(u64) + Sync)) -> RunResult {
        let plan = self.plan(&point);
        let target = self.target(plan.omega_rad_per_s);
        let start = uniform_start(&target.at(0.0), self.n, point.seed);
        let speeds = self.speeds(point.rho_f);
        let mean_speed = speeds.iter().sum::<f64>() / self.n as f64;
        let params = ControlParams::paper(target.surface_m2(), self.n, self.speed_rule);
        let mut swarm = IdealSwarm::new(target, params, speeds, start);

        let sample_steps: Vec<u64> = (0..plan.samples)
            .map(|k| {
                let t = plan.warmup_s + (k as f64 + 0.5) * plan.window_s / plan.samples as f64;
                ((t / plan.dt_s).round() as u64).min(plan.steps)
            })
            .collect();
        let mut p_t = Vec::with_capacity(sample_steps.len());
        let mut p_c = Vec::with_capacity(sample_steps.len());
        let mut next_sample = sample_steps.iter().peekable();
        const BLOCK: u64 = 4096;
        for step in 0..=plan.steps {
            while next_sample.peek().is_some_and(|s| **s == step) {
                next_sample.next();
                let m = MetricArea::new(&swarm.area());
                let perf = m.performance(&swarm.positions, self.sensing_radius_m);
                p_t.push(perf.p_t);
                p_c.push(perf.p_c);
            }
            if step == plan.steps {
                break;
            }
            swarm.step(plan.dt_s);
            if (step + 1) % BLOCK == 0 {
                progress(BLOCK);
            }
        }
        progress(plan.steps % BLOCK);
        let (p_t_mean, p_t_std) = mean_std(&p_t);
        let (p_c_mean, p_c_std) = mean_std(&p_c);
        RunResult { point, plan, omega_bar_mean: point.omega_bar * mean_speed.recip() * self.v0_mps, p_t: p_t_mean, p_c: p_c_mean, p_t_std, p_c_std }
    }

    /// Runs every point on `jobs` threads, longest first, reporting progress in steps.
    pub fn run_all(&self, jobs: usize, progress: &(dyn Fn(u64) + Sync)) -> anyhow::Result<Vec<RunResult>> {
        let mut points = self.points();
        points.sort_by_key(|p| std::cmp::Reverse(self.plan(p).steps));
        let pool = rayon::ThreadPoolBuilder::new().num_threads(jobs.max(1)).build()?;
        let mut results: Vec<RunResult> = pool.install(|| points.par_iter().map(|p| self.run(*p, progress)).collect());
        results.sort_by(|a, b| (a.point.rho_f, a.point.omega_bar, a.point.seed).partial_cmp(&(b.point.rho_f, b.point.omega_bar, b.point.seed)).expect("finite"));
        Ok(results)
    }

    pub fn total_steps(&self) -> u64 {
        self.points().iter().map(|p| self.plan(p).steps).sum()
    }
}

fn mean_std(xs: &[f64]) -> (f64, f64) {
    let n = xs.len() as f64;
    let mean = xs.iter().sum::<f64>() / n;
    let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
    (mean, var.sqrt())
}

pub const CSV_HEADER: &str = "omega_bar,rho_f,seed,p_t,p_c,omega_bar_mean,p_t_std,p_c_std,samples,dt_norm,warmup_norm,window_norm";

pub fn write_csv(path: &Path, setup: &SweepSetup, results: &[RunResult]) -> anyhow::Result<()> {
    let t0 = setup.r0_m / setup.v0_mps;
    let mut out = std::io::BufWriter::new(std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?);
    writeln!(out, "{CSV_HEADER}")?;
    for r in results {
        writeln!(
            out,
            "{},{},{},{:.6},{:.6},{},{:.6},{:.6},{},{:.6e},{:.3},{:.3}",
            r.point.omega_bar,
            r.point.rho_f,
            r.point.seed,
            r.p_t,
            r.p_c,
            r.omega_bar_mean,
            r.p_t_std,
            r.p_c_std,
            r.plan.samples,
            r.plan.dt_s / t0,
            r.plan.warmup_s / t0,
            r.plan.window_s / t0
        )?;
    }
    out.flush()?;
    Ok(())
}

/// `(t_s, P_T, P_C)` of one run every `every_s` seconds, from its start: how long a configuration
/// takes to settle, which is what the protocol's warm-up must cover.
pub fn trace(setup: &SweepSetup, point: RunPoint, duration_s: f64, every_s: f64) -> Vec<(f64, f64, f64)> {
    let plan = setup.plan(&point);
    let target = setup.target(plan.omega_rad_per_s);
    let start: Vec<Vec2> = uniform_start(&target.at(0.0), setup.n, point.seed);
    let params = ControlParams::paper(target.surface_m2(), setup.n, setup.speed_rule);
    let mut swarm = IdealSwarm::new(target, params, setup.speeds(point.rho_f), start);
    let steps_per_sample = (every_s / plan.dt_s).round().max(1.0) as u64;
    let total = (duration_s / plan.dt_s).ceil() as u64;
    let mut out = Vec::new();
    for step in 0..=total {
        if step % steps_per_sample == 0 {
            let perf = MetricArea::new(&swarm.area()).performance(&swarm.positions, setup.sensing_radius_m);
            out.push((swarm.t_s, perf.p_t, perf.p_c));
        }
        swarm.step(plan.dt_s);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use swarm_scenario::parse;

    fn setup(v0: f64) -> SweepSetup {
        let text = format!(
            r#"
[area]
shape = "peanut"
r0_m = 3.0
axis_deg = 20.0

[sweep]
n = 8
v0_mps = {v0}
omega_bar = [0.7, 40.0]
rho_f = [0.25]
seeds = [3]

[sweep.protocol]
dt = 0.02
steps_per_period = 32
warmup = 4.0
warmup_periods = 0.5
window = 4.0
window_periods = 1.0
samples_per_period = 8
min_samples = 8
max_samples = 32
"#
        );
        SweepSetup::from_scenario(parse(Path::new("t.toml"), text).unwrap(), None).unwrap()
    }

    #[test]
    fn time_rescaling_leaves_the_metrics_unchanged() {
        // Doubling v0 doubles omega at the same omega_bar: the same run in half the time.
        let (slow, fast) = (setup(0.5), setup(1.0));
        for point in slow.points() {
            let a = slow.run(point, &|_| {});
            let b = fast.run(point, &|_| {});
            assert!((b.plan.omega_rad_per_s / a.plan.omega_rad_per_s - 2.0).abs() < 1e-12);
            assert!((a.p_t - b.p_t).abs() < 1e-9, "P_T {} vs {}", a.p_t, b.p_t);
            assert!((a.p_c - b.p_c).abs() < 1e-9, "P_C {} vs {}", a.p_c, b.p_c);
            assert!(a.p_t > 0.0 && a.p_c > 0.0);
        }
    }

    #[test]
    fn plan_resolves_the_period_and_honours_the_window() {
        let s = setup(0.5);
        let t0 = 3.0 / 0.5;
        let high = s.plan(&RunPoint { omega_bar: 40.0, rho_f: 0.0, seed: 1 });
        let period = 2.0 * PI / high.omega_rad_per_s;
        assert!((high.dt_s - period / 32.0).abs() < 1e-12);
        assert!((high.window_s - 4.0 * t0).abs() < 1e-9);
        assert_eq!(high.samples, 32);
        let low = s.plan(&RunPoint { omega_bar: 0.7, rho_f: 0.0, seed: 1 });
        assert!((low.dt_s - 0.02 * t0).abs() < 1e-12);
        assert!((low.window_s - 2.0 * PI / low.omega_rad_per_s).abs() < 1e-9);
    }

    #[test]
    fn fast_agents_follow_rho_f() {
        let s = setup(0.5);
        assert_eq!(s.speeds(0.25).iter().filter(|v| **v == 1.0).count(), 2);
        assert_eq!(s.speeds(0.0).iter().filter(|v| **v == 0.5).count(), 8);
    }
}
