//! The fits, each from the segments of the logs that can tell it: a still buoy's GPS error,
//! compass and drift, each fleet entry's battery draw, and the radio's delivery against
//! distance. Each gives, per scenario field, a value and its 95% interval, or says why the logs
//! cannot determine it.

use swarm_core::Vec2;
use world_model::class::ClassParams;

use super::gps;
use super::logs::{LinkWindow, Logs, Track};
use super::stats::{self, Interval};

/// Motors off this long, at least, make a still segment, s.
pub const MIN_STILL_S: f64 = 60.0;
/// After the motors stop, the hull coasts this long before it is still, s.
pub const SETTLE_S: f64 = 10.0;
/// Fewest fixes a still segment's GPS fit takes.
pub const MIN_FIXES: usize = 30;
/// Fewer still runs than an interval needs (one receiver's capture) are cut into blocks of at
/// least this many fixes.
pub const MIN_BLOCK: usize = 20;

/// One fitted scenario field.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Fitted {
    /// Its path in the scenario: `world.gps.noise_m`.
    pub field: String,
    /// Value and 95% interval; none: undetermined.
    pub interval: Option<Interval>,
    /// Why it is undetermined, or how it was found.
    pub how: String,
    /// The calibrated model's residual against the logs, and its unit.
    pub residual: Option<f64>,
    pub residual_unit: String,
    /// From how many independent estimates.
    pub estimates: usize,
}

impl Fitted {
    pub fn undetermined(field: &str, why: impl Into<String>) -> Self {
        Fitted { field: field.into(), interval: None, how: why.into(), residual: None, residual_unit: String::new(), estimates: 0 }
    }
}

/// A stretch of one track with the motors off and the hull settled: fixes and headings.
#[derive(Debug, Clone)]
pub struct Still<'a> {
    pub track: &'a Track,
    pub from_s: f64,
    pub to_s: f64,
}

/// The still segments of every track: the motors at 0 for [`MIN_STILL_S`] or more, less
/// [`SETTLE_S`] at the start; a track without motors (a receiver's capture) is one segment;
/// `named` (node, from, to) replaces what is found for the nodes it names.
pub fn still_segments<'a>(logs: &'a Logs, named: &[(String, f64, f64)]) -> Vec<Still<'a>> {
    let mut out = Vec::new();
    for track in &logs.tracks {
        let mine: Vec<_> = named.iter().filter(|(n, _, _)| *n == track.node || track.source.ends_with(n.as_str())).collect();
        if !mine.is_empty() {
            out.extend(mine.iter().map(|(_, a, b)| Still { track, from_s: *a, to_s: *b }));
            continue;
        }
        let Some(thrusts) = &track.thrusts else {
            let (a, b) = (track.fixes[0].0, track.fixes[track.fixes.len() - 1].0);
            out.push(Still { track, from_s: a, to_s: b });
            continue;
        };
        let mut start: Option<f64> = None;
        let mut push = |a: f64, b: f64| {
            if b - a >= MIN_STILL_S {
                out.push(Still { track, from_s: a + SETTLE_S, to_s: b });
            }
        };
        for (t, c) in thrusts {
            let off = c.iter().all(|x| x.abs() < 1e-9);
            match (off, start) {
                (true, None) => start = Some(*t),
                (false, Some(a)) => {
                    push(a, *t);
                    start = None;
                }
                _ => {}
            }
        }
        if let (Some(a), Some((t, _))) = (start, thrusts.last()) {
            push(a, *t);
        }
    }
    out
}

/// A still segment's fixes, cut where the fixes have a gap (an outage): runs of evenly spaced
/// fixes, with their spacing.
fn runs_of(s: &Still) -> Vec<(f64, Vec<Vec2>)> {
    let fixes: Vec<&(f64, Vec2)> = s.track.fixes.iter().filter(|(t, _)| *t >= s.from_s && *t <= s.to_s).collect();
    if fixes.len() < 2 {
        return Vec::new();
    }
    let mut gaps: Vec<f64> = fixes.windows(2).map(|w| w[1].0 - w[0].0).collect();
    let dt = stats::median(&mut gaps);
    let mut out = vec![(dt, vec![fixes[0].1])];
    for w in fixes.windows(2) {
        if w[1].0 - w[0].0 > 1.5 * dt {
            out.push((dt, Vec::new()));
        }
        out.last_mut().expect("one").1.push(w[1].1);
    }
    out.retain(|(_, r)| r.len() >= MIN_FIXES);
    out
}

/// What the still segments say of the GPS, the compass and the drift, with the GPS's curves
/// for the report.
pub struct StillFits {
    pub fitted: Vec<Fitted>,
    /// Per still run and axis: its label, the lags (s), the structure function and the fit's.
    pub curves: Vec<(String, Vec<f64>, Vec<f64>, Vec<f64>)>,
}

/// A still run: its label, the time between its fixes (s) and its positions.
type LabelledRun = (String, f64, Vec<Vec2>);

/// `waves`: the sea the logs rode, as the scenario gives it: its swing is taken out of the GPS's
/// fit and its drift out of the water's, so that neither is counted as the GPS's or the
/// current's (a calibrated scenario that keeps the sea would count them twice).
pub fn still(segments: &[Still], waves: Option<&gps::Waves>) -> StillFits {
    let all = labelled_runs(segments, waves.is_some());
    // The sea's still hulls, as long as the longest run: their swing and their drift.
    let longest = all.iter().map(|(_, dt, r)| dt * r.len() as f64).fold(0.0, f64::max);
    let swing = waves.map(|w| gps::Swing::new(w, longest));
    let sea_drifts = swing.as_ref().map(gps::Swing::drifts_mps).unwrap_or_default();
    let wave_drift = if sea_drifts.is_empty() { Vec2::zeros() } else { sea_drifts.iter().sum::<Vec2>() / sea_drifts.len() as f64 };
    let mut runs = Vec::new();
    let mut labels = Vec::new();
    let mut drift = Drifts::default();
    for (label, dt, run) in in_blocks(all) {
        for (axis, name) in [(0, "east"), (1, "north")] {
            let x: Vec<f64> = run.iter().map(|p| p[axis]).collect();
            drift.add(axis, dt, &x, wave_drift[axis]);
            labels.push(format!("{label} {name}"));
            runs.push(gps::Run { dt_s: dt, x, axis });
        }
    }
    let compass: Vec<f64> = segments.iter().filter_map(compass_noise).collect();
    let pooled = gps::fit(&runs, swing.as_ref());
    let mut fitted = gps_fields(pooled.as_ref(), runs.len());
    let curves = pooled.map(|p| labels.into_iter().zip(p.curves).map(|(l, (t, d, f))| (l, t, d, f)).collect()).unwrap_or_default();
    for axis in [0, 1] {
        fitted.push(drift.field(axis, waves.is_some(), wave_drift[axis], &sea_drifts));
    }
    fitted.push(match stats::mean_interval(&compass) {
        Some(i) => Fitted {
            field: "world.compass.noise_deg".into(),
            interval: Some(i.map(|v| v.max(0.0).sqrt().to_degrees())),
            how: "the still segments' heading changes from one reading to the next".into(),
            residual: None,
            residual_unit: String::new(),
            estimates: compass.len(),
        },
        None => Fitted::undetermined("world.compass.noise_deg", format!("{} still segments with compass readings; {} needed", compass.len(), stats::MIN_ESTIMATES)),
    });
    fitted.push(Fitted::undetermined("world.compass.bias_deg", "a round hull moves in any direction, so the GPS's course is no reference for the compass: a bias needs a heading measured on shore"));
    fitted.push(Fitted::undetermined("world.wind.surface_drift", "the log has no anemometer: the wind's part of the drift cannot be told from the current's"));
    StillFits { fitted, curves }
}

/// The segments' still runs, labelled; in a sea cut to half an hour at most, since the waves'
/// share is simulated as long as a run.
fn labelled_runs(segments: &[Still], in_waves: bool) -> Vec<LabelledRun> {
    let all = segments.iter().flat_map(|s| runs_of(s).into_iter().map(move |(dt, r)| (format!("{} {:.0}-{:.0} s", s.track.source, s.from_s, s.to_s), dt, r)));
    if !in_waves {
        return all.collect();
    }
    all.flat_map(|(label, dt, r)| {
        let size = ((gps::MAX_RUN_IN_WAVES_S / dt) as usize).max(MIN_FIXES);
        let parts = r.len().div_ceil(size);
        r.chunks(r.len().div_ceil(parts)).enumerate().map(|(k, c)| (if parts > 1 { format!("{label} part {}", k + 1) } else { label.clone() }, dt, c.to_vec())).collect::<Vec<_>>()
    })
    .filter(|(_, _, r)| r.len() >= MIN_FIXES)
    .collect()
}

/// Too few runs for an interval: each cut into equal blocks, where every block stays long enough.
fn in_blocks(all: Vec<LabelledRun>) -> Vec<LabelledRun> {
    if all.is_empty() || all.len() >= stats::MIN_ESTIMATES {
        return all;
    }
    let parts = stats::MIN_ESTIMATES.div_ceil(all.len());
    if !all.iter().all(|(_, _, r)| r.len() / parts >= MIN_BLOCK) {
        return all;
    }
    all.into_iter()
        .flat_map(|(label, dt, r)| {
            let size = r.len() / parts;
            (0..parts).map(move |k| (format!("{label} block {}", k + 1), dt, r[k * size..(k + 1) * size].to_vec())).collect::<Vec<_>>()
        })
        .collect()
}

/// Each still run's straight drift per axis (the sea's drift taken out) and its RMS about it.
#[derive(Default)]
struct Drifts {
    mps: [Vec<f64>; 2],
    residual_m: Vec<f64>,
}

impl Drifts {
    fn add(&mut self, axis: usize, dt: f64, x: &[f64], wave_drift_mps: f64) {
        let t: Vec<f64> = (0..x.len()).map(|i| i as f64 * dt).collect();
        let rows: Vec<Vec<f64>> = t.iter().map(|t| vec![1.0, *t]).collect();
        if let Some(c) = stats::least_squares(&rows, x, &vec![1.0; x.len()]) {
            self.mps[axis].push(c[1] - wave_drift_mps);
            let rms = (x.iter().zip(&t).map(|(x, t)| (x - c[0] - c[1] * t).powi(2)).sum::<f64>() / x.len() as f64).sqrt();
            self.residual_m.push(rms);
        }
    }

    /// The current along `axis`: the runs' mean drift, its interval widened by the spread of the
    /// sea's drift from one sea of its spectrum to the next (the real one is one of them).
    fn field(&self, axis: usize, in_waves: bool, wave_drift_mps: f64, sea_drifts: &[Vec2]) -> Fitted {
        let field = ["world.current.drift_mps.0", "world.current.drift_mps.1"][axis];
        let spread = if sea_drifts.len() > 1 { (sea_drifts.iter().map(|d| (d[axis] - wave_drift_mps).powi(2)).sum::<f64>() / (sea_drifts.len() - 1) as f64).sqrt() } else { 0.0 };
        let widened = stats::mean_interval(&self.mps[axis]).map(|i| {
            let half = ((i.hi - i.value).powi(2) + (1.96 * spread).powi(2)).sqrt();
            stats::Interval { value: i.value, lo: i.value - half, hi: i.value + half }
        });
        let Some(i) = widened else {
            return Fitted::undetermined(field, format!("{} still runs of {MIN_FIXES} fixes or more; {} needed", self.mps[axis].len(), stats::MIN_ESTIMATES));
        };
        let how = if in_waves {
            format!(
                "the still segments' mean velocity (water and the wind's push together: the log has no anemometer), less the sea's drift of a still hull ({wave_drift_mps:.4} m/s, the mean of {} seas of its spectrum, which spread by {spread:.4} m/s: in the interval)",
                sea_drifts.len()
            )
        } else {
            "the still segments' mean velocity (water and the wind's push together: the log has no anemometer)".into()
        };
        Fitted { field: field.into(), interval: Some(i), how, residual: Some(mean(&self.residual_m)), residual_unit: "m (RMS about a straight drift)".into(), estimates: self.mps[axis].len() }
    }
}

/// The GPS's white noise, bias and its correlation time from the pooled fit.
fn gps_fields(pooled: Option<&gps::Pooled>, runs: usize) -> Vec<Fitted> {
    let too_few = |field: &str| Fitted::undetermined(field, format!("{runs} still runs (per axis) of {MIN_FIXES} fixes or more; {} needed", stats::MIN_ESTIMATES));
    let Some(p) = pooled else { return ["world.gps.noise_m", "world.gps.bias_m", "world.gps.bias_time_s"].map(too_few).into() };
    let residual = Some(p.fit.residual);
    let ru = "relative RMS of the structure function's fit".to_string();
    let sd = |i: Interval| i.map(|v| v.max(0.0).sqrt());
    let made = |field: &str, i: Interval, how: &str| Fitted { field: field.into(), interval: Some(i), how: how.into(), residual, residual_unit: ru.clone(), estimates: runs };
    vec![
        match p.noise_var {
            Some(i) => made("world.gps.noise_m", sd(i), "white noise per axis: the structure function's step at lag 0 (a parametric bootstrap's percentiles)"),
            None => too_few("world.gps.noise_m"),
        },
        match p.bias_var {
            Some(i) => made("world.gps.bias_m", sd(i), "Gauss-Markov bias per axis: the structure function's rise after lag 0, the runs' detrending allowed for"),
            None => too_few("world.gps.bias_m"),
        },
        match (p.bias_var, p.tau_s) {
            (Some(b), _) if b.lo <= 0.0 => Fitted::undetermined("world.gps.bias_time_s", "the bias's interval reaches 0: too small to time"),
            (_, _) if p.fit.tau_at_edge => Fitted::undetermined("world.gps.bias_time_s", "the fit's correlation time is at an end of what the runs can tell (one fix, or a third of the longest run)"),
            (_, Some(i)) => made("world.gps.bias_time_s", i, "where the structure function levels off"),
            (_, None) => too_few("world.gps.bias_time_s"),
        },
    ]
}

fn mean(xs: &[f64]) -> f64 {
    if xs.is_empty() { 0.0 } else { xs.iter().sum::<f64>() / xs.len() as f64 }
}

/// The compass's white noise variance (rad²) over one still segment: the structure function of
/// its unwrapped headings at lags 1 to 5, less the hull's own slow turn.
fn compass_noise(s: &Still) -> Option<f64> {
    let h: Vec<(f64, f64)> = s.track.headings.iter().filter(|(t, _)| *t >= s.from_s && *t <= s.to_s).copied().collect();
    if h.len() < MIN_FIXES {
        return None;
    }
    let mut unwrapped = vec![h[0].1];
    for w in h.windows(2) {
        let step = (w[1].1 - w[0].1 + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
        unwrapped.push(unwrapped.last().expect("one") + step);
    }
    let dt = (h[h.len() - 1].0 - h[0].0) / (h.len() - 1) as f64;
    let lags: Vec<usize> = (1..=5).collect();
    let d = stats::structure(&unwrapped, &lags);
    let rows: Vec<Vec<f64>> = lags.iter().map(|k| vec![1.0, (*k as f64 * dt).powi(2)]).collect();
    let c = stats::least_squares(&rows, &d, &[1.0; 5])?;
    Some(c[0].max(0.0))
}

/// Each fleet entry's battery: the capacity that makes the class's draw model (its base load and
/// thrusters, from the commands logged) empty the battery as fast as the logs saw it.
pub fn battery(logs: &Logs, entries: &[(usize, ClassParams)], entry_of: &impl Fn(&str) -> Option<usize>) -> Vec<Fitted> {
    let mut per_entry: Vec<Vec<(f64, f64)>> = vec![Vec::new(); entries.len()];
    for track in &logs.tracks {
        let (Some(e), Some(thrusts)) = (entry_of(&track.node), &track.thrusts) else { continue };
        let Some((_, params)) = entries.get(e) else { continue };
        if let Some(fit) = capacity_wh(track, thrusts, params) {
            per_entry[e].push(fit);
        }
    }
    per_entry
        .iter()
        .enumerate()
        .map(|(e, fits)| {
            let field = format!("fleet.{e}.battery_wh");
            let caps: Vec<f64> = fits.iter().map(|f| f.0).collect();
            match stats::mean_interval(&caps) {
                Some(i) => Fitted {
                    field,
                    interval: Some(i),
                    how: "the battery's fall against the class's draw (base load and thrusters) over the commands logged".into(),
                    residual: Some(mean(&fits.iter().map(|f| f.1).collect::<Vec<_>>())),
                    residual_unit: "battery fraction (RMS)".into(),
                    estimates: caps.len(),
                },
                None => Fitted::undetermined(&field, format!("{} of the entry's buoys have a battery that fell measurably; {} needed", caps.len(), stats::MIN_ESTIMATES)),
            }
        })
        .collect()
}

/// One buoy's capacity (Wh) and the RMS residual of its battery fraction.
fn capacity_wh(track: &Track, thrusts: &[(f64, [f64; 3])], p: &ClassParams) -> Option<(f64, f64)> {
    let power = |c: &[f64; 3]| p.battery.base_load_w + c.iter().map(|c| p.battery.thruster_w_per_n15 * (p.hull.max_thrust_n * c.abs().powf(p.hull.thrust_curve_exponent)).powf(1.5)).sum::<f64>();
    // Energy drawn by each command's time, J: each command holds until the next.
    let mut energy = vec![(thrusts.first()?.0, 0.0)];
    for w in thrusts.windows(2) {
        let e = energy.last().expect("one").1 + power(&w[0].1) * (w[1].0 - w[0].0);
        energy.push((w[1].0, e));
    }
    // Each command holds until the next: the energy drawn by `t` within it grows at its power.
    let at = |t: f64| {
        let i = energy.partition_point(|(te, _)| *te <= t).checked_sub(1)?;
        Some(energy[i].1 + power(&thrusts[i].1) * (t - energy[i].0))
    };
    let pts: Vec<(f64, f64)> = track.battery.iter().filter_map(|(t, f)| at(*t).map(|e| (e, *f))).collect();
    let (first, last) = (pts.first()?, pts.last()?);
    if first.1 - last.1 < 1e-4 {
        return None;
    }
    let rows: Vec<Vec<f64>> = pts.iter().map(|(e, _)| vec![1.0, *e]).collect();
    let f: Vec<f64> = pts.iter().map(|p| p.1).collect();
    let c = stats::least_squares(&rows, &f, &vec![1.0; f.len()])?;
    if c[1] >= 0.0 {
        return None;
    }
    let rms = (pts.iter().map(|(e, f)| (f - c[0] - c[1] * e).powi(2)).sum::<f64>() / pts.len() as f64).sqrt();
    Some((-1.0 / (3600.0 * c[1]), rms))
}

/// A link's window with the distance between its ends, from their own GPS fixes.
#[derive(Debug, Clone)]
pub struct Heard {
    pub from: std::sync::Arc<str>,
    pub to: std::sync::Arc<str>,
    pub distance_m: f64,
    pub sent: u32,
    pub heard: u32,
}

/// Each window's distance: between the two ends' fixes nearest its middle (within a window).
pub fn distances(logs: &Logs) -> Vec<Heard> {
    let tracks: std::collections::BTreeMap<&str, &Track> = logs.tracks.iter().map(|t| (t.node.as_str(), t)).collect();
    let at = |node: &str, t: f64| -> Option<Vec2> {
        let track = tracks.get(node)?;
        let i = track.fixes.partition_point(|(tf, _)| *tf < t);
        let near = [i.checked_sub(1), Some(i)].into_iter().flatten().filter_map(|j| track.fixes.get(j)).min_by(|a, b| (a.0 - t).abs().total_cmp(&(b.0 - t).abs()))?;
        ((near.0 - t).abs() <= super::logs::LINK_WINDOW_S).then_some(near.1)
    };
    logs.links
        .iter()
        .filter_map(|w: &LinkWindow| {
            let mid = w.t_s + super::logs::LINK_WINDOW_S / 2.0;
            let d = (at(&w.from, mid)? - at(&w.to, mid)?).norm();
            Some(Heard { from: w.from.clone(), to: w.to.clone(), distance_m: d, sent: w.sent, heard: w.heard })
        })
        .collect()
}
