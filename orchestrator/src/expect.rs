//! Checking a run's `[[expect]]` entries (their format is `swarm_scenario::expect`) against its
//! recording. A run whose expectation fails exits non-zero and says which, with the measured value.

use serde::Serialize;

use swarm_scenario::expect::{Expectation, Metric};

use swarm_recorder::Recorder;

#[derive(Debug, Clone, Serialize)]
pub struct Checked {
    pub expectation: String,
    /// `null` when the run never produced the metric (a swarm that never reconnected).
    pub measured: Option<f64>,
    pub passed: bool,
}

/// Checks every expectation against a finished run's recording, which was told their windows.
pub fn check(expectations: &[Expectation], recorder: &Recorder) -> Vec<Checked> {
    expectations
        .iter()
        .map(|e| {
            let (from, until) = e.window();
            let finite = |v: f64| v.is_finite().then_some(v);
            let measured = match e.metric {
                Metric::PTMean => recorder.mean_metrics(from, until).map(|m| m.0),
                Metric::PCMean => recorder.mean_metrics(from, until).map(|m| m.1),
                Metric::PTEnd => recorder.last_metrics.map(|m| m.1),
                Metric::PCEnd => recorder.last_metrics.map(|m| m.2),
                Metric::AgentsFailed => Some(recorder.buoys.iter().filter(|b| b.failed).count() as f64),
                Metric::Groundings => Some(recorder.buoys.iter().filter(|b| b.grounded_s.is_some_and(|t| t >= from && t < until)).count() as f64),
                Metric::DeliveryRatio => finite(recorder.delivery_ratio(from, until, false)),
                Metric::BeaconDeliveryRatio => finite(recorder.delivery_ratio(from, until, true)),
                Metric::MeanLatencyS => finite(recorder.mean_latency_s(from, until)),
                Metric::ReconnectS => recorder.reconnect_s(),
            };
            let passed = measured.is_some_and(|m| e.op.holds(m, e.value));
            Checked { expectation: e.describe(), measured, passed }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use swarm_core::wire::{ActuatorFrame, BuoyTick, Disturbance, Fate, RadioFrame, Reception, Telemetry, Transmission, TruthState, WorldFrame, nanos};
    use swarm_recorder::stats::BuoyStats;
    use swarm_scenario::expect::{Op, windows};

    fn expect(metric: Metric, op: Op, value: f64, window: Option<(f64, f64)>) -> Expectation {
        Expectation { metric, op, value, from_s: window.map(|w| w.0), until_s: window.map(|w| w.1) }
    }

    const TICK_S: f64 = 0.1;

    /// A temporary directory, removed however the test ends.
    struct TempDir(std::path::PathBuf);

    impl TempDir {
        fn new(name: &str) -> Self {
            let path = std::env::temp_dir().join(format!("bst-expect-{name}-{}", std::process::id()));
            std::fs::create_dir_all(&path).unwrap();
            Self(path)
        }
    }

    impl Drop for TempDir {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }

    fn recorder(dir: &std::path::Path, windows: &[(f64, f64)], heal_s: Option<f64>) -> Recorder {
        let buoys = (0..2).map(|i| BuoyStats { id: i, node: format!("b{i}"), class: "v1".into(), ..Default::default() }).collect();
        let area = swarm_core::TargetSpec::Disk(swarm_core::Disk::new(10.0, [0.0, 0.0]).unwrap());
        Recorder::create(&dir.join("run.mcap"), "", vec![(0, area)], None, 1.0, 1.0, buoys, windows, heal_s, Default::default()).unwrap()
    }

    /// One tick of radio: b0's beacon to b1 (delivered after 0.1 s; from 10 s to 20 s every other
    /// one is lost and the rest take 0.2 s) and to the ground station (down: not counted), and at
    /// tick 0 the ground station's mission to both buoys.
    fn radio_frame(tick: u64) -> RadioFrame {
        let sent = nanos(tick as f64 * TICK_S);
        let degraded = (100..200).contains(&tick);
        let fate = match (degraded, tick % 2) {
            (true, 1) => Fate::Lost,
            (true, _) => Fate::Delivered(sent + nanos(0.2)),
            (false, _) => Fate::Delivered(sent + nanos(0.1)),
        };
        let tx = |sender, key: &str, receptions| Transmission { sender, key: key.into(), bytes: 50, sent_ns: sent, start_ns: sent, end_ns: sent, relay_of: None, hops: 0, receptions, out_of_range: 0 };
        let mut transmissions = vec![tx(0, "swarm/beacon", vec![Reception { receiver: 1, distance_m: 5.0, fate }, Reception { receiver: 2, distance_m: 9.0, fate: Fate::ReceiverDown }])];
        if tick == 0 {
            let delivered = Fate::Delivered(sent + nanos(0.1));
            transmissions.push(tx(2, "swarm/mission", vec![Reception { receiver: 0, distance_m: 9.0, fate: delivered }, Reception { receiver: 1, distance_m: 9.0, fate: delivered }]));
        }
        RadioFrame { tick, work_wall_ns: 0, cpu_ns: 0, delivered: vec![], transmissions, rejected: vec![] }
    }

    /// One tick of world: two buoys that know each other only from 8 s on.
    fn world_frame(tick: u64) -> WorldFrame {
        let t_ns = nanos(tick as f64 * TICK_S);
        let neighbours = (tick >= 80) as u32;
        let buoy = |id: u32| BuoyTick {
            id,
            truth: TruthState { position_m: [id as f64 * 3.0, 0.0], velocity_mps: [0.0; 2], heading_rad: 0.0, yaw_rate_rad_s: 0.0 },
            disturbance: Disturbance::default(),
            alive: true,
            sensors: None,
            actuators: Some(ActuatorFrame { tick, thrusters: [0.0; 3], radio_sent: vec![], telemetry: Telemetry { neighbours, ..Default::default() }, faults: Vec::new() }),
        };
        WorldFrame { tick, t_ns, buoys: vec![buoy(0), buoy(1)], nodes: vec![], failures: vec![], model_wall_ns: 0, cpu_ns: 0, faults: Vec::new() }
    }

    #[test]
    fn the_recorder_measures_delivery_latency_and_reconnection_over_windows() {
        let tmp = TempDir::new("windows");
        let dir = &tmp.0;
        let expectations = [
            // Whole run: 250 of 300 beacons, 252 of 302 messages; mean latency (200 x 0.1 + 50 x 0.2 + 2 x 0.1) / 252.
            expect(Metric::DeliveryRatio, Op::Eq, 252.0 / 302.0, None),
            expect(Metric::BeaconDeliveryRatio, Op::Eq, 250.0 / 300.0, None),
            expect(Metric::MeanLatencyS, Op::Eq, 30.2 / 252.0, None),
            // From 10 s to 20 s: half the beacons, each 0.2 s late.
            expect(Metric::BeaconDeliveryRatio, Op::Eq, 0.5, Some((10.0, 20.0))),
            expect(Metric::MeanLatencyS, Op::Lt, 0.2, Some((10.0, 20.0))),
            // A window with no radio traffic has no ratio: the expectation fails, not passes.
            expect(Metric::DeliveryRatio, Op::Ge, 0.0, Some((40.0, 50.0))),
            // Healed at 5 s, every buoy knows every other from 8 s.
            expect(Metric::ReconnectS, Op::Eq, 3.0, None),
            expect(Metric::AgentsFailed, Op::Eq, 0.0, None),
            expect(Metric::PCMean, Op::Ge, 0.0, Some((10.0, 20.0))),
        ];
        let mut r = recorder(dir, &windows(&expectations), Some(5.0));
        for tick in 0..300 {
            r.world(&world_frame(tick)).unwrap();
            r.radio(&radio_frame(tick), TICK_S).unwrap();
        }
        let checked = check(&expectations, &r);
        let measured: Vec<Option<f64>> = checked.iter().map(|c| c.measured).collect();
        let passed: Vec<bool> = checked.iter().map(|c| c.passed).collect();
        assert_eq!(passed, [true, true, true, true, false, false, true, true, true], "{measured:?}");
        assert_eq!(measured[4], Some(0.2));
        assert_eq!(measured[5], None);
        // The window's mean P_C is the mean of the samples the recording holds for it.
        let mean = r.mean_metrics(10.0, 20.0).unwrap();
        r.finish().1.unwrap();
        let bytes = std::fs::read(dir.join("run.mcap")).unwrap();
        let samples: Vec<f64> =
            swarm_record::read_json(&bytes, true).unwrap()["/metrics"].iter().filter(|(t, _)| (10e9..20e9).contains(&(*t as f64))).map(|(_, m)| m["p_c"].as_f64().unwrap()).collect();
        assert_eq!(samples.len(), 10, "one sample a second");
        assert!((mean.1 - samples.iter().sum::<f64>() / 10.0).abs() < 1e-12);
    }

    #[test]
    fn a_swarm_that_never_reconnects_and_a_missing_tick_are_reported() {
        let tmp = TempDir::new("gap");
        let dir = &tmp.0;
        let never = [expect(Metric::ReconnectS, Op::Le, 100.0, None)];
        let mut r = recorder(dir, &windows(&never), Some(9.0));
        for tick in (0..79).filter(|t| *t != 50) {
            r.world(&world_frame(tick)).unwrap();
        }
        let checked = check(&never, &r);
        assert_eq!((checked[0].measured, checked[0].passed), (None, false));
        assert_eq!(r.gaps, vec![(50, 51)]);
        assert_eq!(r.ticks, 78);
        r.finish().1.unwrap();
    }
}
