//! What a buoy's GPS receiver and compass report, given the truth. The agent only ever sees this.
//!
//! The GPS is a consumer receiver's: a slowly wandering bias (a first-order Gauss-Markov process
//! per axis, standard deviation `bias_m`, correlation time `bias_time_s`), white noise on top, fixes
//! at `rate_hz`, delivered `latency_s` after they were measured, none during outages (scripted
//! windows, and random dropouts at `dropouts_per_hour` lasting `dropout_mean_s` on average), and a
//! Doppler velocity with its own white noise. The compass has a fixed bias per buoy and white noise.

use std::collections::VecDeque;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Exp, StandardNormal};
use serde::{Deserialize, Serialize};
use swarm_core::wire::{FixQuality, GpsFix, SimNanos, nanos, secs};
use swarm_core::{LocalFrame, Vec2};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GpsConfig {
    /// Fixes per second.
    pub rate_hz: f64,
    /// Standard deviation of the white position noise, per axis, m.
    pub noise_m: f64,
    /// Standard deviation of the wandering bias, per axis, m.
    pub bias_m: f64,
    /// Correlation time of the bias, s.
    pub bias_time_s: f64,
    /// Time from measurement to delivery, s.
    pub latency_s: f64,
    /// Standard deviation of the Doppler velocity's noise, per axis, m/s.
    pub velocity_noise_mps: f64,
    /// Scripted outages, `[start_s, end_s]`.
    pub outages_s: Vec<[f64; 2]>,
    /// Random dropouts: how often, and how long on average.
    pub dropouts_per_hour: f64,
    pub dropout_mean_s: f64,
    /// Height of the antenna above the hull's centre, m: a hull tilted by the waves swings it
    /// sideways by this times the sine of the tilt.
    #[serde(default = "default_antenna_height_m")]
    pub antenna_height_m: f64,
}

fn default_antenna_height_m() -> f64 {
    0.3
}

impl GpsConfig {
    /// A perfect receiver: every tick, no error.
    pub fn perfect(rate_hz: f64) -> Self {
        Self {
            rate_hz,
            noise_m: 0.0,
            bias_m: 0.0,
            bias_time_s: 60.0,
            latency_s: 0.0,
            velocity_noise_mps: 0.0,
            outages_s: Vec::new(),
            dropouts_per_hour: 0.0,
            dropout_mean_s: 10.0,
            antenna_height_m: default_antenna_height_m(),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CompassConfig {
    /// Standard deviation of each buoy's fixed heading bias, rad.
    pub bias_rad: f64,
    /// Standard deviation of the white heading noise, rad.
    pub noise_rad: f64,
}

fn normal(rng: &mut impl Rng) -> f64 {
    StandardNormal.sample(rng)
}

/// One fix as measured, with its error, for the recording.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measured {
    pub fix: GpsFix,
    pub error_m: Vec2,
}

/// One buoy's GPS receiver. It has its own random stream, and draws the same numbers whether or
/// not it has a fix, so that an outage changes nothing else in the run.
#[derive(Debug, Clone)]
pub struct Gps {
    config: GpsConfig,
    rng: ChaCha8Rng,
    next_fix_ns: SimNanos,
    bias: Vec2,
    last_bias_ns: SimNanos,
    in_flight: VecDeque<(SimNanos, Measured)>,
    dropout: Option<(SimNanos, SimNanos)>,
}

impl Gps {
    /// `seed` seeds this receiver's own random stream.
    pub fn new(config: GpsConfig, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let bias = Vec2::new(normal(&mut rng), normal(&mut rng)) * config.bias_m;
        let mut gps = Self { config, next_fix_ns: 0, bias, last_bias_ns: 0, in_flight: VecDeque::new(), dropout: None, rng };
        gps.dropout = Self::next_dropout(&gps.config, 0, &mut gps.rng);
        gps
    }

    fn next_dropout(config: &GpsConfig, after: SimNanos, rng: &mut impl Rng) -> Option<(SimNanos, SimNanos)> {
        if config.dropouts_per_hour <= 0.0 {
            return None;
        }
        let gap = Exp::new(config.dropouts_per_hour / 3600.0).expect("positive rate").sample(rng);
        let length = Exp::new(1.0 / config.dropout_mean_s).expect("positive mean").sample(rng);
        let start = after + nanos(gap);
        Some((start, start + nanos(length)))
    }

    /// True while the receiver has no fix.
    /// An outage from `from_s` to `until_s` on top of the configured ones (the operator's).
    pub fn add_outage(&mut self, from_s: f64, until_s: f64) {
        self.config.outages_s.push([from_s, until_s]);
    }

    pub fn in_outage(&self, now: SimNanos) -> bool {
        let t = secs(now);
        self.config.outages_s.iter().any(|[a, b]| t >= *a && t < *b) || self.dropout.is_some_and(|(a, b)| now >= a && now < b)
    }

    /// Advances the receiver to `now` and returns the fix delivered now, if any: of the hull at
    /// `truth`, its antenna `antenna_m` from it (a tilted mast's swing), which is part of the
    /// error the fix reports.
    pub fn sample(&mut self, now: SimNanos, truth: Vec2, antenna_m: Vec2, velocity: Vec2, frame: &LocalFrame) -> Option<Measured> {
        let rng = &mut self.rng;
        if self.config.bias_m > 0.0 {
            let dt = secs(now.saturating_sub(self.last_bias_ns));
            let decay = (-dt / self.config.bias_time_s).exp();
            self.bias = self.bias * decay + Vec2::new(normal(rng), normal(rng)) * self.config.bias_m * (1.0 - decay * decay).sqrt();
        }
        self.last_bias_ns = now;
        while let Some((_, end)) = self.dropout.filter(|(_, end)| now >= *end) {
            self.dropout = Self::next_dropout(&self.config, end, rng);
        }
        if now >= self.next_fix_ns {
            self.next_fix_ns += nanos(1.0 / self.config.rate_hz);
            let white = Vec2::new(normal(rng), normal(rng)) * self.config.noise_m;
            let v_noise = Vec2::new(normal(rng), normal(rng)) * self.config.velocity_noise_mps;
            if !self.in_outage(now) {
                let error_m = self.bias + white + antenna_m;
                let v = velocity + v_noise;
                let fix = GpsFix { position: frame.to_geodetic(truth + error_m), quality: FixQuality::Fix3D, t_ns: now, velocity_mps: [v.x, v.y] };
                self.in_flight.push_back((now + nanos(self.config.latency_s), Measured { fix, error_m }));
            }
        }
        // At most one fix a tick: the newest that is due.
        let mut delivered = None;
        while self.in_flight.front().is_some_and(|(due, _)| *due <= now) {
            delivered = self.in_flight.pop_front().map(|(_, m)| m);
        }
        delivered
    }
}

/// One buoy's compass, with its own random stream.
#[derive(Debug, Clone)]
pub struct Compass {
    config: CompassConfig,
    bias_rad: f64,
    rng: ChaCha8Rng,
}

impl Compass {
    pub fn new(config: CompassConfig, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        Self { config, bias_rad: normal(&mut rng) * config.bias_rad, rng }
    }

    pub fn read(&mut self, heading_rad: f64) -> f64 {
        let noise = normal(&mut self.rng) * self.config.noise_rad;
        (heading_rad + self.bias_rad + noise).rem_euclid(std::f64::consts::TAU)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use swarm_core::LatLon;

    fn frame() -> LocalFrame {
        LocalFrame::new(LatLon { lat_deg: 1.34, lon_deg: 103.93 })
    }

    fn errors(config: GpsConfig, seconds: u64, tick_s: f64) -> Vec<(SimNanos, Vec2)> {
        let mut gps = Gps::new(config, 1);
        let truth = Vec2::new(10.0, 20.0);
        let ticks = (seconds as f64 / tick_s) as u64;
        (0..ticks)
            .filter_map(|k| {
                let now = nanos(k as f64 * tick_s);
                gps.sample(now, truth, Vec2::zeros(), Vec2::zeros(), &frame()).map(|m| (now, frame().to_local(m.fix.position) - truth))
            })
            .collect()
    }

    #[test]
    fn white_noise_at_the_configured_rate() {
        let e = errors(GpsConfig { noise_m: 2.0, rate_hz: 5.0, ..GpsConfig::perfect(5.0) }, 2000, 0.1);
        assert_eq!(e.len(), 10_000, "5 Hz over 2000 s");
        let var_x = e.iter().map(|(_, e)| e.x * e.x).sum::<f64>() / e.len() as f64;
        // The sample variance of 10,000 normals is within 5% of sigma^2 = 4 with probability > 0.999.
        assert!((var_x / 4.0 - 1.0).abs() < 0.05, "variance {var_x}");
    }

    #[test]
    fn bias_has_the_set_variance_and_correlation_time() {
        let tau = 30.0;
        let e = errors(GpsConfig { bias_m: 1.5, bias_time_s: tau, ..GpsConfig::perfect(1.0) }, 200_000, 1.0);
        let xs: Vec<f64> = e.iter().map(|(_, e)| e.x).collect();
        let n = xs.len() as f64;
        let mean = xs.iter().sum::<f64>() / n;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
        // 200,000 s is about 6,700 correlation times: the variance is good to about 2.5% (1 sigma),
        // the lag-tau autocorrelation to about 0.015.
        assert!((var / 2.25 - 1.0).abs() < 0.1, "variance {var}");
        let lag = tau as usize;
        let auto = xs.windows(lag + 1).map(|w| (w[0] - mean) * (w[lag] - mean)).sum::<f64>() / ((xs.len() - lag) as f64 * var);
        assert!((auto - (-1.0f64).exp()).abs() < 0.06, "autocorrelation at tau {auto}");
    }

    /// The lag-`lag` autocorrelation of a series.
    fn autocorrelation(xs: &[f64], lag: usize) -> f64 {
        let n = xs.len() as f64;
        let mean = xs.iter().sum::<f64>() / n;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
        xs.windows(lag + 1).map(|w| (w[0] - mean) * (w[lag] - mean)).sum::<f64>() / ((xs.len() - lag) as f64 * var)
    }

    #[test]
    fn the_bias_decays_with_time_not_with_fixes_at_every_rate_and_tick() {
        // A Gauss-Markov bias of 10 s: its fixes, whatever their rate and the world's tick, are
        // correlated e^(-L / 10) at a lag of L seconds (worked by hand: e^-1 = 0.368 at 10 s,
        // e^-0.5 = 0.607 at 5 s). A bias that decayed once a fix, or once a tick, would be
        // e^-5 at 10 s with 5 Hz fixes, e^-0.05 at 2 s fixes.
        let tau = 10.0;
        for rate in [0.5, 2.0, 5.0] {
            for tick in [0.05, 0.1, 0.2] {
                let e = errors(GpsConfig { bias_m: 1.0, bias_time_s: tau, ..GpsConfig::perfect(rate) }, 20_000, tick);
                assert_eq!(e.len(), (20_000.0 * rate) as usize, "{rate} Hz, tick {tick} s: every fix");
                let xs: Vec<f64> = e.iter().map(|(_, e)| e.x).collect();
                // 2,000 correlation times: each correlation good to about 0.02 (1 sigma).
                for (lag_s, expected) in [(tau, (-1.0f64).exp()), (tau / 2.0, (-0.5f64).exp())] {
                    let r = autocorrelation(&xs, (lag_s * rate).round() as usize);
                    assert!((r - expected).abs() < 0.07, "{rate} Hz, tick {tick} s: correlation {r:.3} at {lag_s} s, e^(-lag / tau) = {expected:.3}");
                }
            }
        }
    }

    #[test]
    fn dropouts_last_their_mean_and_come_at_their_rate_at_every_tick() {
        // One a minute of 5 s on average, exponential both: 5 / 65 of the time without a fix,
        // and outages of 5 s on average, measured at the tick (a tick's length either side).
        for tick in [0.05, 0.2, 1.0] {
            let config = GpsConfig { dropouts_per_hour: 60.0, dropout_mean_s: 5.0, ..GpsConfig::perfect(1.0 / tick) };
            let mut gps = Gps::new(config, 9);
            let ticks = (72_000.0 / tick) as u64;
            let (mut lost, mut outages, mut in_outage) = (0u64, 0u64, false);
            for k in 0..ticks {
                let out = gps.sample(nanos(k as f64 * tick), Vec2::zeros(), Vec2::zeros(), Vec2::zeros(), &frame()).is_none();
                lost += u64::from(out);
                outages += u64::from(out && !in_outage);
                in_outage = out;
            }
            let share = lost as f64 / ticks as f64;
            let mean_s = lost as f64 * tick / outages as f64;
            // About 1,100 outages: the share good to 0.004, the mean length to 0.15 s (1 sigma).
            assert!((share - 5.0 / 65.0).abs() < 0.015, "tick {tick} s: {share:.4} of the time without a fix");
            assert!((mean_s - 5.0).abs() < 0.6 + tick, "tick {tick} s: outages of {mean_s:.2} s on average");
        }
    }

    #[test]
    fn latency_is_time_at_every_tick() {
        // 0.3 s of latency: a fix taken at t is delivered at the first tick at or after t + 0.3
        // (worked by hand): at 0.05 s ticks 0.30 s later, at 0.2 s ticks 0.4 s, at 0.25 s 0.5 s.
        for (tick, delay) in [(0.05, 0.3), (0.1, 0.3), (0.2, 0.4), (0.25, 0.5)] {
            let mut gps = Gps::new(GpsConfig { latency_s: 0.3, ..GpsConfig::perfect(1.0 / tick) }, 1);
            let got: Vec<(f64, f64)> = (0..40)
                .filter_map(|k| {
                    let now = nanos(k as f64 * tick);
                    gps.sample(now, Vec2::zeros(), Vec2::zeros(), Vec2::zeros(), &frame()).map(|m| (secs(now), secs(m.fix.t_ns)))
                })
                .collect();
            assert!(!got.is_empty());
            for (at, taken) in &got {
                assert!((at - taken - delay).abs() < 1e-9, "tick {tick} s: taken at {taken}, delivered at {at}");
            }
        }
    }

    #[test]
    fn latency_delays_the_fix() {
        let mut gps = Gps::new(GpsConfig { latency_s: 0.3, ..GpsConfig::perfect(10.0) }, 1);
        let got: Vec<Option<SimNanos>> = (0..6).map(|k| gps.sample(nanos(k as f64 * 0.1), Vec2::zeros(), Vec2::zeros(), Vec2::zeros(), &frame()).map(|m| m.fix.t_ns)).collect();
        assert_eq!(got, vec![None, None, None, Some(0), Some(nanos(0.1)), Some(nanos(0.2))]);
    }

    #[test]
    fn no_fix_during_outages() {
        let config = GpsConfig { outages_s: vec![[10.0, 20.0]], ..GpsConfig::perfect(1.0) };
        let times: Vec<f64> = errors(config, 30, 1.0).iter().map(|(t, _)| secs(*t)).collect();
        assert!(times.iter().all(|t| !(10.0..20.0).contains(t)));
        assert_eq!(times.len(), 20);
        let dropouts = GpsConfig { dropouts_per_hour: 60.0, dropout_mean_s: 5.0, ..GpsConfig::perfect(1.0) };
        let fixes = errors(dropouts, 36_000, 1.0).len() as f64;
        // One dropout a minute of 5 s on average: about 5/65 of the time without a fix.
        let lost = 1.0 - fixes / 36_000.0;
        assert!((lost - 5.0 / 65.0).abs() < 0.02, "fraction without fix {lost}");
    }

    #[test]
    fn the_compass_has_a_fixed_bias_per_buoy_and_white_noise_and_wraps() {
        let config = CompassConfig { bias_rad: 0.05, noise_rad: 0.02 };
        // Across 4,000 buoys the biases have the set spread (standard error 1.1%), and one buoy's
        // readings of a fixed heading scatter about its bias with the noise's spread.
        let biases: Vec<f64> = (0..4000)
            .map(|seed| {
                let mut c = Compass::new(CompassConfig { noise_rad: 0.0, ..config }, seed);
                let b = c.read(1.0) - 1.0;
                assert!((c.read(1.0) - 1.0 - b).abs() < 1e-12, "the bias is fixed");
                b
            })
            .collect();
        let rms = |xs: &[f64]| (xs.iter().map(|x| x * x).sum::<f64>() / xs.len() as f64).sqrt();
        assert!((rms(&biases) / 0.05 - 1.0).abs() < 0.05, "bias spread {}", rms(&biases));
        let mut c = Compass::new(config, 7);
        let readings: Vec<f64> = (0..4000).map(|_| c.read(1.0) - 1.0).collect();
        let mean = readings.iter().sum::<f64>() / readings.len() as f64;
        let spread: Vec<f64> = readings.iter().map(|r| r - mean).collect();
        assert!((rms(&spread) / 0.02 - 1.0).abs() < 0.05, "noise spread {}", rms(&spread));
        assert!((mean - biases[7]).abs() < 0.002, "buoy 7's readings centre on its bias: {mean} vs {}", biases[7]);
        // Headings stay in [0, 2 pi): just below zero reads near 2 pi.
        let mut exact = Compass::new(CompassConfig { bias_rad: 0.0, noise_rad: 0.0 }, 1);
        assert!((exact.read(-0.1) - (std::f64::consts::TAU - 0.1)).abs() < 1e-12);
        assert!((exact.read(std::f64::consts::TAU + 0.2) - 0.2).abs() < 1e-12);
    }

    #[test]
    fn the_fix_is_off_by_the_error_it_reports_and_its_velocity_by_the_set_noise() {
        let mut gps = Gps::new(GpsConfig { noise_m: 2.0, bias_m: 1.0, bias_time_s: 30.0, velocity_noise_mps: 0.1, ..GpsConfig::perfect(1.0) }, 3);
        let (truth, velocity) = (Vec2::new(10.0, 20.0), Vec2::new(0.3, -0.2));
        let mut v_errors = Vec::new();
        for k in 0..10_000u64 {
            let m = gps.sample(nanos(k as f64), truth, Vec2::zeros(), velocity, &frame()).expect("a fix every second");
            let off = frame().to_local(m.fix.position) - truth;
            assert!((off - m.error_m).norm() < 1e-6, "fix {off} against the error it reports {}", m.error_m);
            v_errors.push(Vec2::from(m.fix.velocity_mps) - velocity);
        }
        // 10,000 normals: the rms within 3% of 0.1 m/s with probability > 0.999.
        let rms = (v_errors.iter().map(|e| e.x * e.x).sum::<f64>() / v_errors.len() as f64).sqrt();
        assert!((rms / 0.1 - 1.0).abs() < 0.03, "velocity noise {rms}");
    }

    #[test]
    fn an_outage_added_on_the_way_holds_from_its_start_to_its_end() {
        let mut gps = Gps::new(GpsConfig::perfect(1.0), 1);
        gps.add_outage(5.0, 8.0);
        let times: Vec<u64> = (0..12u64).filter(|k| gps.sample(nanos(*k as f64), Vec2::zeros(), Vec2::zeros(), Vec2::zeros(), &frame()).is_some()).collect();
        assert_eq!(times, vec![0, 1, 2, 3, 4, 8, 9, 10, 11]);
    }

    #[test]
    fn zero_noise_is_exact() {
        let e = errors(GpsConfig::perfect(10.0), 1, 0.1);
        assert!(e.iter().all(|(_, e)| e.norm() < 1e-6));
    }
}
