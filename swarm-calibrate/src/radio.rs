//! The radio's delivery against distance. With the physical model, its path-loss exponent
//! (`radio.physical.far_exponent`) and shadowing (`radio.physical.shadowing_db`) by maximum
//! likelihood over a grid, every other figure of the link budget (power, gains, sensitivity,
//! antenna heights) taken from the scenario: delivery alone tells only their ratio to the
//! shadowing. Intervals by resampling whole links (a link's windows share its fade, so they are
//! not independent). With the simple model, its loss where the range allows.

use std::collections::BTreeMap;

use radio_model::{LinkConfig, Links, ModelKind};
use rand::{Rng, SeedableRng};

use super::fits::{Fitted, Heard};
use super::stats::{self, Interval};

/// Distance bins (log-spaced) the likelihood is summed over.
const BINS: usize = 64;
const EXPONENTS: (f64, f64, usize) = (1.5, 6.0, 46);
const SHADOWING_DB: (f64, f64, usize) = (0.5, 16.0, 32);
const RESAMPLES: usize = 200;

/// Per link: windows, messages sent and heard, mean distance and what the fitted model expects.
#[derive(Debug, Clone, serde::Serialize)]
pub struct LinkRow {
    pub from: String,
    pub to: String,
    pub sent: u64,
    pub heard: u64,
    pub mean_distance_m: f64,
    pub expected: Option<f64>,
    /// The physical model: this link's own path-loss exponent, the pooled shadowing kept, from
    /// its delivery ratio at its mean distance (Wilson's interval mapped through the model's
    /// curve); none where its delivery is all or nothing within the grid (it tells no exponent).
    /// The link's own fade is in it (what it behaves as, not the site's exponent), and its
    /// windows share that fade, so the interval is narrower than independent draws would make it.
    pub far_exponent: Option<Interval>,
}

pub struct RadioFit {
    pub fitted: Vec<Fitted>,
    pub links: Vec<LinkRow>,
    /// Observed (distance bin centre, sent, heard) and the fitted curve (distance, delivery).
    pub bins: Vec<(f64, u64, u64)>,
    pub curve: Vec<(f64, f64)>,
}

fn grid((a, b, n): (f64, f64, usize), i: usize) -> f64 {
    a + (b - a) * i as f64 / (n - 1) as f64
}

/// Log-spaced distance bins from the nearest hearing to the farthest.
#[derive(Clone, Copy)]
struct Bins {
    lo: f64,
    hi: f64,
}

impl Bins {
    fn bin(self, d: f64) -> usize {
        let Self { lo, hi } = self;
        ((((d.max(lo) / lo).ln() / (hi / lo).ln().max(1e-9)) * (BINS - 1) as f64).round() as usize).min(BINS - 1)
    }

    fn centre(self, b: usize) -> f64 {
        self.lo * (self.hi / self.lo).max(1.0).powf(b as f64 / (BINS - 1) as f64)
    }

    /// Messages sent and heard in each bin, over `links`.
    fn count(self, links: &[&Vec<&Heard>]) -> Vec<(u64, u64)> {
        let mut c = vec![(0u64, 0u64); BINS];
        for w in links.iter().flat_map(|l| l.iter()) {
            let b = self.bin(w.distance_m);
            c[b].0 += u64::from(w.sent);
            c[b].1 += u64::from(w.heard);
        }
        c
    }
}

type PerLink = Box<dyn Fn(f64, u64, u64) -> Option<Interval>>;

pub fn fit(heard: &[Heard], config: &LinkConfig, bytes: usize) -> RadioFit {
    let mut per_link: BTreeMap<(std::sync::Arc<str>, std::sync::Arc<str>), Vec<&Heard>> = BTreeMap::new();
    for h in heard.iter().filter(|h| h.sent > 0) {
        per_link.entry((h.from.clone(), h.to.clone())).or_default().push(h);
    }
    let sent: u64 = heard.iter().map(|h| u64::from(h.sent)).sum();
    let (lo, hi) = heard.iter().fold((f64::INFINITY, 0.0f64), |(a, b), h| (a.min(h.distance_m.max(0.5)), b.max(h.distance_m)));
    let bins = Bins { lo, hi };
    let all: Vec<&Vec<&Heard>> = per_link.values().collect();
    let observed = bins.count(&all);
    let observed_bins: Vec<(f64, u64, u64)> = observed.iter().enumerate().filter(|(_, c)| c.0 > 0).map(|(b, c)| (bins.centre(b), c.0, c.1)).collect();
    let mut out = RadioFit { fitted: Vec::new(), links: Vec::new(), bins: observed_bins, curve: Vec::new() };
    if sent == 0 {
        for f in ["radio.physical.far_exponent", "radio.physical.shadowing_db", "radio.loss"] {
            out.fitted.push(Fitted::undetermined(f, "no beacon sent by a buoy with a log, heard or not, by another with one"));
        }
        return out;
    }
    let (expected, link_exponent): (Box<dyn Fn(f64) -> f64>, Option<PerLink>) = match config.model {
        ModelKind::Physical => {
            let (expected, per_link) = physical(config, bytes, bins, &all, sent, &mut out);
            (expected, Some(per_link))
        }
        ModelKind::Simple => (simple_loss(config, &all, &mut out.fitted), None),
    };
    out.curve = (0..100).map(|i| lo * (hi / lo).max(1.0).powf(i as f64 / 99.0)).map(|d| (d, expected(d))).collect();
    out.links = per_link
        .iter()
        .map(|((from, to), w)| {
            let (n, k) = w.iter().fold((0u64, 0u64), |(n, k), h| (n + u64::from(h.sent), k + u64::from(h.heard)));
            let mean_d = w.iter().map(|h| h.distance_m * f64::from(h.sent)).sum::<f64>() / n as f64;
            let exp = w.iter().map(|h| expected(h.distance_m) * f64::from(h.sent)).sum::<f64>() / n as f64;
            let far_exponent = link_exponent.as_ref().and_then(|f| f(mean_d, n, k));
            LinkRow { from: from.to_string(), to: to.to_string(), sent: n, heard: k, mean_distance_m: mean_d, expected: Some(exp), far_exponent }
        })
        .collect();
    out
}

/// The physical model: its exponent and shadowing fitted into `out`, the delivery the fit
/// expects at a distance, and each link's own exponent from its delivery.
fn physical(config: &LinkConfig, bytes: usize, bins: Bins, all: &[&Vec<&Heard>], sent: u64, out: &mut RadioFit) -> (Box<dyn Fn(f64) -> f64>, PerLink) {
    // The model's own delivery, at each grid point and distance bin: its delivery without
    // shadowing against the mean received power, averaged over the fade.
    let curve = Curve::of(config, bytes);
    let h = config.physical.buoy_antenna_m;
    let table: Vec<Vec<f64>> = (0..EXPONENTS.2 * SHADOWING_DB.2)
        .map(|g| {
            let mut c = config.clone();
            c.physical.far_exponent = grid(EXPONENTS, g / SHADOWING_DB.2);
            let links = Links::new(c, vec!["a".into(), "b".into()], 0.1);
            let sigma = grid(SHADOWING_DB, g % SHADOWING_DB.2);
            (0..BINS).map(|b| curve.faded(links.mean_rx_dbm(bins.centre(b), h, h, 0.0), sigma).clamp(1e-9, 1.0 - 1e-9)).collect()
        })
        .collect();
    let best = |c: &[(u64, u64)]| -> usize {
        let ll = |g: usize| -> f64 { c.iter().zip(&table[g]).map(|((n, k), p)| *k as f64 * p.ln() + (*n - *k) as f64 * (1.0 - p).ln()).sum() };
        (0..table.len()).max_by(|a, b| ll(*a).total_cmp(&ll(*b))).expect("a grid")
    };
    let g = best(&bins.count(all));
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0x6361_6c69);
    let (mut ns, mut ss) = (Vec::new(), Vec::new());
    for _ in 0..RESAMPLES {
        let pick: Vec<&Vec<&Heard>> = (0..all.len()).map(|_| all[rng.random_range(0..all.len())]).collect();
        let b = best(&bins.count(&pick));
        ns.push(grid(EXPONENTS, b / SHADOWING_DB.2));
        ss.push(grid(SHADOWING_DB, b % SHADOWING_DB.2));
    }
    let (n, s) = (grid(EXPONENTS, g / SHADOWING_DB.2), grid(SHADOWING_DB, g % SHADOWING_DB.2));
    let residual = Some(rms_residual(&out.bins, |d| table[g][bins.bin(d)]));
    let edge = |i: &Interval, (a, b, n): (f64, f64, usize)| {
        let half_step = (b - a) / (n - 1) as f64 / 2.0;
        i.lo <= a - half_step + 1e-9 || i.hi >= b + half_step - 1e-9
    };
    for (field, v, draws, range) in [("radio.physical.far_exponent", n, ns, EXPONENTS), ("radio.physical.shadowing_db", s, ss, SHADOWING_DB)] {
        let i = percentile_interval(v, draws, range);
        out.fitted.push(if edge(&i, range) || all.len() < stats::MIN_ESTIMATES {
            Fitted::undetermined(field, format!("the likelihood over {} links does not close inside {}..{} (distances {:.0} to {:.0} m)", all.len(), range.0, range.1, bins.lo, bins.hi))
        } else {
            Fitted {
                field: field.into(),
                interval: Some(i),
                how: format!(
                    "maximum likelihood of {sent} beacons' delivery against distance, the rest of the link budget from the scenario; interval from {RESAMPLES} resamplings of the {} links",
                    all.len()
                ),
                residual,
                residual_unit: "delivery ratio (RMS over distance bins, weighted by messages)".into(),
                estimates: all.len(),
            }
        });
    }
    let s_idx = g % SHADOWING_DB.2;
    let link_exponent: PerLink = Box::new(move |d: f64, n: u64, k: u64| {
        let b = bins.bin(d);
        let p = |i: usize| table[i * SHADOWING_DB.2 + s_idx][b];
        let w = stats::wilson(k, n)?;
        if w.hi >= p(0) || w.lo <= p(EXPONENTS.2 - 1) {
            return None;
        }
        // The delivery falls as the exponent grows: where it first drops to each ratio.
        let cross = |ratio: f64| (0..EXPONENTS.2).find(|&i| p(i) <= ratio).map(|i| grid(EXPONENTS, i));
        let half_step = (EXPONENTS.1 - EXPONENTS.0) / (EXPONENTS.2 - 1) as f64 / 2.0;
        Some(Interval { value: cross(w.value)?, lo: cross(w.hi)? - half_step, hi: cross(w.lo)? + half_step })
    });
    let mut c = config.clone();
    c.physical.far_exponent = n;
    c.physical.shadowing_db = s;
    let links = Links::new(c, vec!["a".into(), "b".into()], 0.1);
    (Box::new(move |d| links.expected_delivery(d, bytes)), link_exponent)
}

/// The simple model: the loss inside its range (every message beyond it lost), and the delivery
/// it then expects at a distance.
fn simple_loss(config: &LinkConfig, all: &[&Vec<&Heard>], fitted: &mut Vec<Fitted>) -> Box<dyn Fn(f64) -> f64> {
    let range = config.range_m.unwrap_or(f64::INFINITY);
    let inside: Vec<&&Heard> = all.iter().flat_map(|l| l.iter()).filter(|h| h.distance_m < range * 0.95).collect();
    let (n, k) = inside.iter().fold((0u64, 0u64), |(n, k), h| (n + u64::from(h.sent), k + u64::from(h.heard)));
    fitted.push(match stats::wilson(n - k, n) {
        Some(i) => Fitted {
            field: "radio.loss".into(),
            interval: Some(i),
            how: format!("messages lost within 95% of the range ({n} sent)"),
            residual: None,
            residual_unit: String::new(),
            estimates: inside.len(),
        },
        None => Fitted::undetermined("radio.loss", "no message sent within the range"),
    });
    let loss = fitted[0].interval.map_or(0.0, |i| i.value);
    Box::new(move |d| if d < range { 1.0 - loss } else { 0.0 })
}

/// The resamplings' 2.5th to 97.5th percentiles, widened by half the grid's step each way (the
/// fit's own resolution).
fn percentile_interval(value: f64, mut draws: Vec<f64>, (a, b, n): (f64, f64, usize)) -> Interval {
    draws.sort_by(f64::total_cmp);
    let at = |q: f64| draws[((draws.len() - 1) as f64 * q).round() as usize];
    let half_step = (b - a) / (n - 1) as f64 / 2.0;
    Interval { value, lo: at(0.025).min(value) - half_step, hi: at(0.975).max(value) + half_step }
}

fn rms_residual(bins: &[(f64, u64, u64)], model: impl Fn(f64) -> f64) -> f64 {
    let n: u64 = bins.iter().map(|b| b.1).sum();
    (bins.iter().map(|(d, s, h)| *s as f64 * (*h as f64 / *s as f64 - model(*d)).powi(2)).sum::<f64>() / n.max(1) as f64).sqrt()
}

/// The model's delivery without shadowing, against the mean received power: the rest of the
/// physical model (packet errors, bursts, loss) as it is.
struct Curve {
    /// (received power dB m, delivery), by power.
    points: Vec<(f64, f64)>,
}

/// Quadrature points over the normal fade, ±4 σ.
const FADE_POINTS: usize = 48;

impl Curve {
    fn of(config: &LinkConfig, bytes: usize) -> Self {
        let mut c = config.clone();
        c.physical.shadowing_db = 1e-3;
        let links = Links::new(c, vec!["a".into(), "b".into()], 0.1);
        let h = config.physical.buoy_antenna_m;
        let mut points: Vec<(f64, f64)> = (0..800).map(|i| 0.1 * 1e5f64.powf(i as f64 / 799.0)).map(|d| (links.mean_rx_dbm(d, h, h, 0.0), links.expected_delivery(d, bytes))).collect();
        points.sort_by(|a, b| a.0.total_cmp(&b.0));
        Curve { points }
    }

    fn at(&self, p: f64) -> f64 {
        let i = self.points.partition_point(|q| q.0 < p);
        match (i.checked_sub(1).map(|j| self.points[j]), self.points.get(i)) {
            (Some(a), Some(b)) if b.0 > a.0 => a.1 + (b.1 - a.1) * (p - a.0) / (b.0 - a.0),
            (Some(a), _) => a.1,
            (None, Some(b)) => b.1,
            (None, None) => 0.0,
        }
    }

    /// Mean delivery at mean power `p` under a normal fade of `sigma_db`.
    fn faded(&self, p: f64, sigma_db: f64) -> f64 {
        let mut sum = 0.0;
        let mut weights = 0.0;
        for k in 0..FADE_POINTS {
            let z = -4.0 + 8.0 * (k as f64 + 0.5) / FADE_POINTS as f64;
            let w = (-z * z / 2.0).exp();
            sum += w * self.at(p + sigma_db * z);
            weights += w;
        }
        sum / weights
    }
}
