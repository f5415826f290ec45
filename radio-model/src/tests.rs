use rand::{Rng, SeedableRng};
use swarm_core::Vec2;
use swarm_core::wire::{Fate, nanos};

use super::*;
use crate::links::Within;

fn physical(events: Vec<Event>) -> LinkConfig {
    LinkConfig { model: ModelKind::Physical, range_m: None, station_range_m: None, loss: 0.0, latency_s: 0.0, physical: PhysicalConfig::default(), relay_hops: 0, events }
}

fn rng() -> rand_chacha::ChaCha8Rng {
    rand_chacha::ChaCha8Rng::seed_from_u64(5)
}

fn buoy(x: f64) -> Node {
    Node { position: Vec2::new(x, 0.0), antenna_m: 0.3, alive: true }
}

#[test]
fn per_curve_matches_the_sensitivity() {
    // 1% errors for 20 bytes at the sensitivity, by construction of the noise floor.
    assert!((per(SINR_AT_SENSITIVITY_DB, 20.0) - 0.01).abs() < 0.001, "{}", per(SINR_AT_SENSITIVITY_DB, 20.0));
    assert!(per(-3.0, 20.0) > 0.9 && per(3.0, 20.0) < 1e-4);
    assert!(per(0.0, 100.0) > per(0.0, 20.0), "longer packets fail more");
}

#[test]
fn path_loss_is_free_space_then_steeper() {
    let links = Links::new(physical(vec![]), vec![], 0.1);
    // Free space at 2.44 GHz: 40.2 dB at 1 m, +6 dB per doubling.
    assert!((links.path_loss_db(1.0, 0.3, 0.3) - 40.2).abs() < 0.1);
    let (a, b) = (links.path_loss_db(100.0, 0.3, 0.3), links.path_loss_db(200.0, 0.3, 0.3));
    assert!((b - a - 12.04).abs() < 0.01, "beyond the breakpoint, 12 dB per doubling");
    // A higher antenna (the shore station) moves the breakpoint out.
    assert!(links.path_loss_db(100.0, 0.3, 2.0) < a);
}

/// Delivery ratio of one link over many single-packet ticks.
fn measured_delivery(d: f64, config: LinkConfig, packets: usize) -> (f64, Vec<usize>, Vec<f64>) {
    let mut links = Links::new(config, vec!["a".into(), "b".into()], 0.1);
    let nodes = [buoy(0.0), buoy(d)];
    let mut r = rng();
    let (mut ok, mut run, mut bursts, mut latencies) = (0usize, 0usize, Vec::new(), Vec::new());
    for k in 0..packets {
        let t0 = k as f64 * 0.1;
        let sent = links.tick(t0, &[Offer { sender: 0, bytes: 60 }], &nodes, &mut r);
        match sent[0].receptions[0].2 {
            Fate::Delivered(at) => {
                ok += 1;
                latencies.push(swarm_core::wire::secs(at) - t0);
                if run > 0 {
                    bursts.push(run);
                }
                run = 0;
            }
            Fate::Burst => run += 1,
            _ => {}
        }
    }
    (ok as f64 / packets as f64, bursts, latencies)
}

#[test]
fn delivery_ratio_against_distance_matches_the_model() {
    // Close in, the link budget has tens of dB to spare and only the burst chain loses
    // packets: the share of time in the good state, burst_exit / (burst_enter + burst_exit)
    // = 0.25 / 0.26 = 0.9615, worked by hand and not by the model's code. 40,000 packets
    // hold about 385 bursts of mean length 4 (variance 12): the ratio is good to 0.0026
    // (1 sigma); the tolerance is 3 sigma. Without bursts it would be 1.
    let (close, _, _) = measured_delivery(20.0, physical(vec![]), 40_000);
    assert!((close - 0.9615).abs() < 0.008, "at 20 m: measured {close:.4}");
    let mut no_bursts = physical(vec![]);
    no_bursts.physical.burst_enter = 0.0;
    let (clean, _, _) = measured_delivery(20.0, no_bursts, 40_000);
    assert_eq!(clean, 1.0, "at 20 m without bursts nothing is lost");
    for d in [120.0, 180.0, 230.0, 300.0] {
        let config = physical(vec![]);
        let expected = Links::new(config.clone(), vec![], 0.1).expected_delivery(d, 60);
        let (got, _, _) = measured_delivery(d, config, 40_000);
        // The fade is correlated over 10 s (100 packets): 40,000 packets are about 400
        // independent fades, so the ratio is good to sqrt(p (1 - p) / 400) (1 sigma) at
        // most; the tolerance is 3 sigma of that, and never under 0.01.
        let tolerance = (3.0 * (expected * (1.0 - expected) / 400.0).sqrt()).max(0.01);
        assert!((got - expected).abs() < tolerance, "at {d} m: measured {got:.3}, model {expected:.3} (tolerance {tolerance:.3})");
    }
    let model = Links::new(physical(vec![]), vec![], 0.1);
    let curve: Vec<f64> = [20.0, 100.0, 150.0, 200.0, 250.0, 300.0, 400.0].iter().map(|d| model.expected_delivery(*d, 60)).collect();
    println!("expected delivery at 20, 100, 150, 200, 250, 300, 400 m: {curve:.3?}");
    assert!(curve.windows(2).all(|w| w[1] <= w[0]), "delivery must fall with distance: {curve:?}");
    assert!(curve[0] > 0.95 && curve[6] < 0.02, "{curve:?}");
}

#[test]
fn bursts_have_the_chains_mean_length() {
    let (_, bursts, _) = measured_delivery(20.0, physical(vec![]), 200_000);
    let mean = bursts.iter().sum::<usize>() as f64 / bursts.len() as f64;
    // Geometric with mean 1 / burst_exit = 4; about 1,900 bursts: standard error 0.08.
    assert!((mean - 4.0).abs() < 0.3, "mean burst length {mean} over {} bursts", bursts.len());
}

#[test]
fn latency_is_backoff_airtime_processing_and_jitter() {
    let (_, _, lat) = measured_delivery(20.0, physical(vec![]), 20_000);
    let p = PhysicalConfig::default();
    let airtime = (60.0 + p.overhead_bytes) * 8.0 / p.data_rate_bps;
    // The send wish is uniform in the tick (mean 50 ms); the first backoff averages 3.5
    // slots; then turnaround, airtime, processing and half the jitter.
    let expected = 0.05 + 3.5 * p.backoff_unit_s + p.turnaround_s + airtime + p.processing_s + p.jitter_s / 2.0;
    let mean = lat.iter().sum::<f64>() / lat.len() as f64;
    assert!((mean - expected).abs() < 0.002, "mean latency {mean} vs {expected}");
    let min = lat.iter().copied().fold(f64::INFINITY, f64::min);
    assert!(min >= p.turnaround_s + airtime + p.processing_s - 1e-12);
    let max = lat.iter().copied().fold(0.0, f64::max);
    assert!(max <= 0.1 + 7.0 * p.backoff_unit_s + p.turnaround_s + airtime + p.processing_s + p.jitter_s + 1e-12);
}

/// Delivery ratio when `n` buoys within a few metres of each other each send one packet a tick.
fn crowded(n: usize, ticks: usize) -> f64 {
    let mut config = physical(vec![]);
    config.physical.burst_enter = 0.0;
    config.physical.shadowing_db = 0.0;
    let names: Vec<String> = (0..n).map(|i| format!("b{i}")).collect();
    let mut links = Links::new(config, names, 0.1);
    let nodes: Vec<Node> = (0..n).map(|i| buoy(i as f64 * 2.0)).collect();
    let offers: Vec<Offer> = (0..n).map(|i| Offer { sender: i, bytes: 60 }).collect();
    let mut r = rng();
    let (mut ok, mut all) = (0usize, 0usize);
    for k in 0..ticks {
        for s in links.tick(k as f64 * 0.1, &offers, &nodes, &mut r) {
            for (_, _, o) in s.receptions {
                all += 1;
                ok += matches!(o, Fate::Delivered(_)) as usize;
            }
        }
    }
    ok as f64 / all as f64
}

#[test]
fn contention_lowers_delivery_as_the_channel_model_predicts() {
    // Everyone hears everyone, so CSMA defers every send but those that start within one
    // turnaround `tau` of another (both then go on air, and collide at every receiver). With
    // k sends a tick of length T, a send is clean when no other starts within +-tau of it:
    // - if starts were uniform over the tick: (1 - 2 tau / T)^(k - 1), an upper bound;
    // - if all were squeezed into the idle part of the tick (busy fraction rho = k airtime /
    //   T, deferred sends retrying into it): (1 - 2 tau / (T (1 - rho)))^(k - 1), a lower one.
    let p = PhysicalConfig::default();
    let airtime = (60.0 + p.overhead_bytes) * 8.0 / p.data_rate_bps;
    let upper = |k: usize| (1.0 - 2.0 * p.turnaround_s / 0.1f64).powi(k as i32 - 1);
    let lower = |k: usize| (1.0 - 2.0 * p.turnaround_s / (0.1 * (1.0 - k as f64 * airtime / 0.1))).powi(k as i32 - 1);
    let (r10, r20) = (crowded(10, 3000), crowded(20, 3000));
    println!("10 senders: {r10:.4} in [{:.4}, {:.4}]; 20 senders: {r20:.4} in [{:.4}, {:.4}]", lower(10), upper(10), lower(20), upper(20));
    assert!(r20 < r10, "doubling the buoys must lower delivery: {r10} -> {r20}");
    // Capture (a near sender heard through a far one's collision) lets a few collided packets
    // through, which neither bound counts; 3000 ticks give 27,000 (k = 10) and 57,000
    // (k = 20) packets, a standard error under 0.002. The tolerance is 0.01.
    for (k, got) in [(10, r10), (20, r20)] {
        assert!(got > lower(k) - 0.01 && got < upper(k) + 0.01, "{k} senders: {got:.4} outside [{:.4}, {:.4}]", lower(k), upper(k));
    }
}

/// The range query returns exactly the nodes within reach, and counts the live ones beyond.
#[test]
fn receivers_within_reach_are_exactly_those_a_brute_force_finds() {
    let mut r = rng();
    let nodes: Vec<Node> = (0..300).map(|i| Node { position: Vec2::new(r.random::<f64>() * 200.0, r.random::<f64>() * 200.0), antenna_m: 0.3, alive: i % 7 != 0 }).collect();
    let within = Within::new(&nodes, |_, _| Some(30.0));
    for sender in [0, 1, 150, 299] {
        let (got, beyond) = within.receivers(sender, &nodes);
        let near = |j: usize| (nodes[j].position - nodes[sender].position).norm() <= 30.0;
        let want: Vec<usize> = (0..nodes.len()).filter(|j| *j != sender && near(*j)).collect();
        assert_eq!(got, want);
        let far = (0..nodes.len()).filter(|j| *j != sender && !near(*j) && nodes[*j].alive).count();
        assert_eq!(beyond as usize, far);
    }
    let (all, beyond) = Within::new(&nodes, |_, _| None).receivers(5, &nodes);
    assert_eq!((all.len(), beyond), (299, 0));
    // A taller antenna (a station's) reaches further, both ways.
    let mut nodes = nodes;
    nodes[7].antenna_m = 2.0;
    let within = Within::new(&nodes, |a, b| Some(if a.max(b) > 1.0 { 1000.0 } else { 30.0 }));
    assert_eq!(within.receivers(7, &nodes).0.len(), 299, "the station hears everyone");
    assert!(within.receivers(0, &nodes).0.contains(&7), "everyone hears the station");
}

/// The physical model's reach: nothing is ever delivered beyond it, something well inside it.
#[test]
fn the_physical_reach_is_where_delivery_has_become_hopeless() {
    let links = Links::new(physical(vec![]), vec![], 0.1);
    let p = PhysicalConfig::default();
    let reach = links.reach_m(p.buoy_antenna_m, p.buoy_antenna_m, 0.0).expect("a finite reach");
    assert!(links.expected_delivery(reach, 0) < 1e-7, "{}", links.expected_delivery(reach, 0));
    // Buoy to buoy (lower antennas than the station's, for which the reach is reckoned), half
    // of all packets get through well inside it.
    let half = (1..2000).map(|d| d as f64).find(|d| links.expected_delivery(*d, 0) < 0.5).expect("a distance of 50 % delivery");
    println!("reach {reach:.0} m; buoy to buoy 50 % delivery at {half:.0} m");
    assert!(half < reach / 2.0, "{half} {reach}");
    let weaker = links.reach_m(p.buoy_antenna_m, p.buoy_antenna_m, 12.0).expect("a finite reach");
    let station = links.reach_m(p.buoy_antenna_m, p.station_antenna_m, 0.0).expect("a finite reach");
    assert!(station > reach, "{station} {reach}");
    assert!((weaker / reach - 0.5).abs() < 0.02, "12 dB halves the reach at exponent 4: {reach} -> {weaker}");
}

/// The simple model's station range: a buoy 60 m from the station hears it and is heard by it
/// with `station_range_m = 80`, while buoys 25 m apart do not hear each other with 15.
#[test]
fn the_simple_station_range_is_for_links_with_the_station_only() {
    let p = PhysicalConfig::default();
    let config = LinkConfig { model: ModelKind::Simple, range_m: Some(15.0), station_range_m: Some(80.0), loss: 0.0, latency_s: 0.0, physical: p, relay_hops: 0, events: vec![] };
    let mut links = Links::new(config.clone(), vec!["b0".into(), "b1".into(), "gs".into()], 0.1);
    let station = Node { position: Vec2::new(-60.0, 0.0), antenna_m: p.station_antenna_m, alive: true };
    let nodes = [buoy(0.0), buoy(25.0), station];
    let sent = links.tick(0.0, &[Offer { sender: 2, bytes: 10 }, Offer { sender: 0, bytes: 10 }], &nodes, &mut rng());
    let heard = |k: usize| sent[k].receptions.iter().filter(|r| matches!(r.2, Fate::Delivered(_))).map(|r| r.0).collect::<Vec<_>>();
    assert_eq!(heard(0), vec![0], "the station reaches b0 at 60 m, not b1 at 85");
    assert_eq!(heard(1), vec![2], "b0 reaches the station, not b1 at 25 m");
    assert_eq!(links.reach_m(p.buoy_antenna_m, p.buoy_antenna_m, 0.0), Some(15.0));
    assert_eq!(links.reach_m(p.station_antenna_m, p.buoy_antenna_m, 0.0), Some(80.0));
    let without = Links::new(LinkConfig { station_range_m: None, ..config }, vec![], 0.1);
    assert_eq!(without.reach_m(p.station_antenna_m, p.buoy_antenna_m, 0.0), Some(15.0), "default: the buoys' range");
}

#[test]
fn scripted_events() {
    let nodes = [buoy(0.0), buoy(10.0), buoy(20.0)];
    let names = vec!["b0".to_string(), "b1".to_string(), "b2".to_string()];
    let simple = |events| LinkConfig { model: ModelKind::Simple, range_m: Some(100.0), station_range_m: None, loss: 0.0, latency_s: 0.1, physical: PhysicalConfig::default(), relay_hops: 0, events };
    let fates = |config: LinkConfig, t: f64| {
        let mut l = Links::new(config, names.clone(), 0.1);
        l.tick(t, &[Offer { sender: 0, bytes: 10 }], &nodes, &mut rng())[0].receptions.iter().map(|r| r.2).collect::<Vec<_>>()
    };
    let part = simple(vec![Event::Partition { from_s: 5.0, until_s: 10.0, groups: vec![vec!["b0".into()], vec!["b1".into(), "b2".into()]] }]);
    assert!(fates(part.clone(), 6.0).iter().all(|o| *o == Fate::Partition));
    assert!(fates(part, 10.0).iter().all(|o| matches!(o, Fate::Delivered(_))), "healed at until_s");
    let jam = simple(vec![Event::Jam { from_s: 0.0, until_s: 1.0, center_m: [20.0, 0.0], radius_m: 1.0 }]);
    let f = fates(jam, 0.5);
    assert!(matches!(f[0], Fate::Delivered(_)) && f[1] == Fate::Jammed);
    let late = simple(vec![Event::Latency { from_s: 0.0, until_s: 10.0, value: 0.0, to: Some(1.0) }]);
    assert!(matches!(fates(late, 5.0)[0], Fate::Delivered(at) if at == nanos(5.6)));
    let shrink = simple(vec![Event::Attenuation { from_s: 0.0, until_s: 10.0, value: 44.0, to: None }]);
    assert!(fates(shrink, 1.0).iter().all(|o| *o == Fate::OutOfRange), "under a tenth of the range");
    let mut lossy = simple(vec![Event::Loss { from_s: 0.0, until_s: 100.0, value: 0.0, to: Some(1.0) }]);
    lossy.range_m = None;
    let mut l = Links::new(lossy, names.clone(), 0.1);
    let mut r = rng();
    let lost_at =
        |l: &mut Links, r: &mut rand_chacha::ChaCha8Rng, t: f64| (0..4000).filter(|_| l.tick(t, &[Offer { sender: 0, bytes: 10 }], &nodes, r)[0].receptions[0].2 == Fate::Lost).count() as f64 / 4000.0;
    assert!((lost_at(&mut l, &mut r, 25.0) - 0.25).abs() < 0.03 && (lost_at(&mut l, &mut r, 75.0) - 0.75).abs() < 0.03);
}

#[test]
fn the_physical_check_names_the_first_field_out_of_range_and_takes_the_edges() {
    let with = |f: &dyn Fn(&mut PhysicalConfig)| {
        let mut p = PhysicalConfig::default();
        f(&mut p);
        p.check().map_err(|(field, _)| field)
    };
    assert_eq!(with(&|_| {}), Ok(()));
    // Finite dB figures.
    assert_eq!(with(&|p| p.tx_power_dbm = f64::NAN), Err("tx_power_dbm"));
    assert_eq!(with(&|p| p.sensitivity_dbm = f64::NEG_INFINITY), Err("sensitivity_dbm"));
    assert_eq!(with(&|p| p.cca_threshold_dbm = f64::INFINITY), Err("cca_threshold_dbm"));
    assert_eq!(with(&|p| p.tx_power_dbm = -20.0), Ok(()));
    // Positive and finite.
    for bad in [0.0, -1.0, f64::INFINITY, f64::NAN] {
        assert_eq!(with(&|p| p.data_rate_bps = bad), Err("data_rate_bps"), "{bad}");
        assert_eq!(with(&|p| p.buoy_antenna_m = bad), Err("buoy_antenna_m"), "{bad}");
    }
    assert_eq!(with(&|p| p.backoff_unit_s = 1e-9), Ok(()));
    // Not negative, and finite: zero is allowed.
    assert_eq!(with(&|p| p.shadowing_db = 0.0), Ok(()));
    assert_eq!(with(&|p| p.jitter_s = 0.0), Ok(()));
    for bad in [-1e-9, f64::INFINITY, f64::NAN] {
        assert_eq!(with(&|p| p.shadowing_db = bad), Err("shadowing_db"), "{bad}");
        assert_eq!(with(&|p| p.turnaround_s = bad), Err("turnaround_s"), "{bad}");
    }
    // The far exponent in [2, 8], both ends included.
    assert_eq!(with(&|p| p.far_exponent = 2.0), Ok(()));
    assert_eq!(with(&|p| p.far_exponent = 8.0), Ok(()));
    for bad in [1.99, 8.01, f64::NAN] {
        assert_eq!(with(&|p| p.far_exponent = bad), Err("far_exponent"), "{bad}");
    }
    // Burst probabilities: enter in [0, 1], exit in (0, 1].
    assert_eq!(with(&|p| p.burst_enter = 0.0), Ok(()));
    assert_eq!(with(&|p| p.burst_enter = 1.0), Ok(()));
    assert_eq!(with(&|p| p.burst_enter = 1.01), Err("burst_enter"));
    assert_eq!(with(&|p| p.burst_enter = -0.01), Err("burst_enter"));
    assert_eq!(with(&|p| p.burst_exit = 1.0), Ok(()));
    assert_eq!(with(&|p| p.burst_exit = 1e-6), Ok(()));
    assert_eq!(with(&|p| p.burst_exit = 0.0), Err("burst_exit"));
    assert_eq!(with(&|p| p.burst_exit = 1.01), Err("burst_exit"));
    // Backoff exponents: at most 10, min not above max.
    assert_eq!(with(&|p| p.max_backoff_exponent = 10), Ok(()));
    assert_eq!(with(&|p| p.max_backoff_exponent = 11), Err("max_backoff_exponent"));
    assert_eq!(with(&|p| p.min_backoff_exponent = 5), Ok(()));
    assert_eq!(with(&|p| p.min_backoff_exponent = 6), Err("min_backoff_exponent"));
}

#[test]
fn a_ramped_event_goes_linearly_from_its_value_to_its_end_over_its_window() {
    // Worked by hand: from 0.2 at 10 s to 0.6 at 20 s, so 0.2 + 0.4 * (t - 10) / 10.
    let loss = Event::Loss { from_s: 10.0, until_s: 20.0, value: 0.2, to: Some(0.6) };
    for (t_s, want) in [(5.0, 0.2), (10.0, 0.2), (12.5, 0.3), (15.0, 0.4), (20.0, 0.6), (25.0, 0.6)] {
        assert!((loss.ramp(t_s, 0.2, Some(0.6)) - want).abs() < 1e-12, "at {t_s} s: {} against {want}", loss.ramp(t_s, 0.2, Some(0.6)));
    }
    // Without an end the value holds; a window of no length holds its start value.
    assert_eq!(loss.ramp(15.0, 0.2, None), 0.2);
    let instant = Event::Latency { from_s: 10.0, until_s: 10.0, value: 0.5, to: Some(1.5) };
    assert_eq!(instant.ramp(10.0, 0.5, Some(1.5)), 0.5);
    // Downwards as well: 3 dB to 1 dB over [0, 4) s is 2.5 dB at 1 s.
    let fade = Event::Attenuation { from_s: 0.0, until_s: 4.0, value: 3.0, to: Some(1.0) };
    assert!((fade.ramp(1.0, 3.0, Some(1.0)) - 2.5).abs() < 1e-12);
}

#[test]
fn beyond_the_breakpoint_the_path_loss_is_the_two_ray_models_own() {
    // The two-ray model's far field (Rappaport, *Wireless Communications*, 2nd ed., sec. 4.6):
    // PL = 40 log10 d - 20 log10(ha hb), whatever the wavelength. Antennas at 0.5 m and 2 m
    // (ha hb = 1 m^2): the breakpoint is 4 pi / lambda = 102.3 m at 2.44 GHz, and at 1 km
    // PL = 120 dB exactly.
    let links = Links::new(physical(vec![]), vec!["a".into(), "b".into()], 0.1);
    assert!((links.path_loss_db(1000.0, 0.5, 2.0) - 120.0).abs() < 1e-9, "{}", links.path_loss_db(1000.0, 0.5, 2.0));
    // 2 km: 6.02 dB more (40 log10 2).
    assert!((links.path_loss_db(2000.0, 0.5, 2.0) - 120.0 - 40.0 * 2f64.log10()).abs() < 1e-9);
    // Inside it, free space: 20 log10(4 pi d / lambda), lambda = c / 2.44 GHz; at 10 m, 60.195 dB.
    let lambda = 299_792_458.0 / 2.44e9;
    assert!((links.path_loss_db(10.0, 0.5, 2.0) - 20.0 * (4.0 * std::f64::consts::PI * 10.0 / lambda).log10()).abs() < 1e-9);
    assert!((links.path_loss_db(10.0, 0.5, 2.0) - 60.195).abs() < 1e-3);
    // Received: 8 dBm out, 2.1 dBi at each end, 120 dB lost, 3 dB more of an event's
    // attenuation: 8 + 4.2 - 120 - 3 = -110.8 dBm.
    assert!((links.mean_rx_dbm(1000.0, 0.5, 2.0, 3.0) - (-110.8)).abs() < 1e-9, "{}", links.mean_rx_dbm(1000.0, 0.5, 2.0, 3.0));
    // The noise floor sits the SINR that sensitivity needs below the sensitivity: -103 - 0.42.
    assert!((links.noise_floor_dbm() - (-103.42)).abs() < 1e-12, "{}", links.noise_floor_dbm());
}

#[test]
fn a_partition_cuts_between_its_groups_and_leaves_the_unnamed_alone() {
    // b0 and b1 on one side, b2 on the other, b3 in no group (it hears everyone).
    let nodes = [buoy(0.0), buoy(10.0), buoy(20.0), buoy(30.0)];
    let names: Vec<String> = (0..4).map(|i| format!("b{i}")).collect();
    let groups = vec![vec!["b0".to_string(), "b1".to_string()], vec!["b2".to_string()]];
    let config = LinkConfig { model: ModelKind::Simple, range_m: None, events: vec![Event::Partition { from_s: 0.0, until_s: 10.0, groups }], ..physical(vec![]) };
    let mut links = Links::new(config, names, 0.1);
    let fates = |links: &mut Links, sender: usize| -> Vec<(usize, bool)> {
        let sent = links.tick(1.0, &[Offer { sender, bytes: 10 }], &nodes, &mut rng());
        sent[0].receptions.iter().map(|r| (r.0, r.2 == Fate::Partition)).collect()
    };
    assert_eq!(fates(&mut links, 0), vec![(1, false), (2, true), (3, false)]);
    assert_eq!(fates(&mut links, 2), vec![(0, true), (1, true), (3, false)]);
    assert_eq!(fates(&mut links, 3), vec![(0, false), (1, false), (2, false)]);
}

#[test]
fn the_expected_delivery_takes_the_burst_chains_good_share_and_the_extra_loss() {
    // At 1 m the link budget has some 60 dB to spare: only the chain and the independent loss
    // lose packets. Worked by hand: good share 0.3 / (0.1 + 0.3) = 0.75, times 1 - 0.2.
    let mut config = physical(vec![]);
    config.loss = 0.2;
    config.physical.burst_enter = 0.1;
    config.physical.burst_exit = 0.3;
    let links = Links::new(config, vec![], 0.1);
    let p = links.expected_delivery(1.0, 60);
    // The quadrature stops at 6 sigma, leaving out 2e-9 of the normal's mass.
    assert!((p - 0.6).abs() < 1e-8, "{p}");
}

#[test]
fn a_loss_event_compounds_with_the_links_own_loss() {
    // Independent: delivered with probability (1 - 0.2) (1 - 0.5) = 0.4. 20,000 packets: the
    // ratio is good to 0.0035 (1 sigma); the tolerance is 4 sigma.
    let config = LinkConfig { model: ModelKind::Simple, range_m: None, loss: 0.2, events: vec![Event::Loss { from_s: 0.0, until_s: 100.0, value: 0.5, to: None }], ..physical(vec![]) };
    let mut links = Links::new(config, vec!["b0".into(), "b1".into()], 0.1);
    let nodes = [buoy(0.0), buoy(10.0)];
    let mut r = rng();
    let n = 20_000;
    let delivered = (0..n).filter(|_| matches!(links.tick(5.0, &[Offer { sender: 0, bytes: 10 }], &nodes, &mut r)[0].receptions[0].2, Fate::Delivered(_))).count();
    let ratio = delivered as f64 / n as f64;
    assert!((ratio - 0.4).abs() < 0.014, "{ratio}");
}

#[test]
fn the_shadowing_fade_is_gauss_markov_with_the_configured_size_and_time() {
    // sigma 4 dB, tau 10 s (the defaults). The first fade of each pair is N(0, sigma^2); one
    // pair sampled every tau / 2 is an AR(1) series with lag-one correlation exp(-1/2) = 0.6065.
    let mut links = Links::new(physical(vec![]), vec![], 0.1);
    let mut r = rng();
    let moments = |xs: &[f64]| {
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (xs.len() - 1) as f64;
        (mean, var)
    };
    let first: Vec<f64> = (0..4000).map(|i| links.fade(i, i + 10_000, 0.0, &mut r)).collect();
    let (mean, var) = moments(&first);
    // 4,000 draws: the mean is good to 0.063 dB and the variance to 0.36 dB^2 (1 sigma).
    assert!(mean.abs() < 0.3 && (var - 16.0).abs() < 1.6, "first fades: mean {mean}, variance {var}");
    let series: Vec<f64> = (0..20_000).map(|k| links.fade(0, 1, k as f64 * 5.0, &mut r)).collect();
    let (mean, var) = moments(&series);
    let lag1 = series.windows(2).map(|w| (w[0] - mean) * (w[1] - mean)).sum::<f64>() / ((series.len() - 1) as f64 * var);
    // About 9,000 effective samples: the variance to 2.4 %, the correlation to 0.006 (1 sigma).
    assert!((var - 16.0).abs() < 1.6, "stepped variance {var}");
    assert!((lag1 - (-0.5f64).exp()).abs() < 0.03, "lag-one correlation {lag1}");
}

#[test]
fn the_shadowing_fades_time_is_time_however_often_it_is_sampled() {
    // Sampled every tick of 0.05 s or 0.2 s, every second, or at irregular times (a link's
    // packets), the fade keeps its 10 s: correlated e^-1 = 0.368 at 10 s apart, e^-0.5 at 5 s.
    // One that decayed once a packet would be e^-(10 / dt) at 10 s.
    let mut r = rng();
    for step in [0.05, 0.2, 1.0] {
        let mut links = Links::new(physical(vec![]), vec![], step);
        let series: Vec<f64> = (0..(100_000.0 / step) as usize).map(|k| links.fade(0, 1, k as f64 * step, &mut r)).collect();
        let n = series.len() as f64;
        let mean = series.iter().sum::<f64>() / n;
        let var = series.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
        for (lag_s, expected) in [(10.0, (-1.0f64).exp()), (5.0, (-0.5f64).exp())] {
            let lag = (lag_s / step) as usize;
            let c = series.windows(lag + 1).map(|w| (w[0] - mean) * (w[lag] - mean)).sum::<f64>() / ((series.len() - lag) as f64 * var);
            // 10,000 correlation times: good to about 0.015 (1 sigma).
            assert!((c - expected).abs() < 0.05, "every {step} s: correlation {c:.3} at {lag_s} s");
        }
        assert!((var - 16.0).abs() < 1.6, "every {step} s: variance {var}");
    }
    // Irregular: pairs of samples exactly 10 s apart, each pair after a gap drawn from 0.01 to
    // 30 s; the pairs' correlation is e^-1 whatever came before.
    let mut links = Links::new(physical(vec![]), vec![], 0.1);
    let (mut t, mut pairs) = (0.0, Vec::new());
    for _ in 0..20_000 {
        t += 0.01 + 30.0 * rand::Rng::random::<f64>(&mut r);
        let a = links.fade(0, 1, t, &mut r);
        t += 10.0;
        pairs.push((a, links.fade(0, 1, t, &mut r)));
    }
    let c = pairs.iter().map(|(a, b)| a * b).sum::<f64>() / pairs.iter().map(|(a, _)| a * a).sum::<f64>();
    assert!((c - (-1.0f64).exp()).abs() < 0.03, "irregular: correlation {c:.3} at 10 s");
}

#[test]
fn attenuation_shrinks_the_simple_range_as_path_loss_at_exponent_four_would() {
    // 12 dB at exponent 4: the range times 10^(-12 / 40) = 0.501187 (worked by hand), 100 m
    // to 50.12 m; 40 dB: a tenth.
    let config = LinkConfig { model: ModelKind::Simple, range_m: Some(100.0), ..physical(vec![]) };
    let links = Links::new(config, vec![], 0.1);
    let h = PhysicalConfig::default().buoy_antenna_m;
    let at = |db: f64| links.reach_m(h, h, db).expect("a range");
    assert!((at(12.0) - 50.1187).abs() < 1e-3, "{}", at(12.0));
    assert!((at(40.0) - 10.0).abs() < 1e-9, "{}", at(40.0));
    assert_eq!(at(0.0), 100.0);
}

#[test]
fn a_saturated_channel_defers_sends_within_the_tick_and_gives_up_on_some() {
    // 40 buoys a metre apart (all within carrier sense: -85 dBm is some 80 m between 0.3 m
    // antennas), each with 200 bytes (7.36 ms on air at 250 kb/s): 294 ms of traffic for a
    // 100 ms tick. CSMA must place none before the tick, each for exactly its airtime, none over
    // another unless both started within one turnaround (neither could hear the other yet), and
    // give up on some after its backoffs (channel busy).
    let mut config = physical(vec![]);
    config.physical.burst_enter = 0.0;
    let names: Vec<String> = (0..40).map(|i| format!("b{i}")).collect();
    let mut links = Links::new(config, names, 0.1);
    let nodes: Vec<Node> = (0..40).map(|i| buoy(100.0 + i as f64)).collect();
    let offers: Vec<Offer> = (0..40).map(|i| Offer { sender: i, bytes: 200 }).collect();
    let p = PhysicalConfig::default();
    let airtime = 230.0 * 8.0 / 250_000.0;
    let t0 = 10.0;
    let sent = links.tick(t0, &offers, &nodes, &mut rng());
    let busy = sent.iter().filter(|s| s.receptions.iter().all(|r| r.2 == Fate::ChannelBusy)).count();
    assert!(busy > 0 && busy < 40, "{busy} of 40 gave up");
    let placed: Vec<&Sent> = sent.iter().filter(|s| s.receptions.iter().any(|r| r.2 != Fate::ChannelBusy)).collect();
    for s in &placed {
        assert!(s.start_s >= t0 + p.turnaround_s - 1e-12, "on air at {} before the tick at {t0}", s.start_s);
        assert!((s.end_s - s.start_s - airtime).abs() < 1e-12);
    }
    for (i, a) in placed.iter().enumerate() {
        for b in &placed[i + 1..] {
            let overlap = a.start_s < b.end_s && b.start_s < a.end_s;
            assert!(!overlap || (a.start_s - b.start_s).abs() < p.turnaround_s + 1e-12, "{:?} and {:?} overlap", (a.start_s, a.end_s), (b.start_s, b.end_s));
        }
    }
}

#[test]
fn the_reception_records_the_pairs_own_distance() {
    let nodes = [Node { position: Vec2::new(50.0, 20.0), antenna_m: 0.3, alive: true }, Node { position: Vec2::new(56.0, 28.0), antenna_m: 0.3, alive: true }];
    let simple = LinkConfig { model: ModelKind::Simple, range_m: None, ..physical(vec![]) };
    for config in [physical(vec![]), simple] {
        let mut links = Links::new(config, vec!["a".into(), "b".into()], 0.1);
        let sent = links.tick(0.0, &[Offer { sender: 0, bytes: 10 }], &nodes, &mut rng());
        assert_eq!(sent[0].receptions[0].1, 10.0, "a 6-8-10 triangle");
    }
}

/// The fates of `packets` single packets between two buoys `d` m apart, by kind.
fn fates_at(d: f64, packets: usize) -> std::collections::HashMap<&'static str, usize> {
    let mut links = Links::new(physical(vec![]), vec!["a".into(), "b".into()], 0.1);
    let nodes = [buoy(0.0), buoy(d)];
    let mut r = rng();
    let mut counts = std::collections::HashMap::new();
    for k in 0..packets {
        let sent = links.tick(k as f64 * 0.1, &[Offer { sender: 0, bytes: 60 }], &nodes, &mut r);
        let kind = match sent[0].receptions[0].2 {
            Fate::Delivered(_) => "delivered",
            Fate::OutOfRange => "out of range",
            Fate::Lost => "lost",
            Fate::Shadowed => "shadowed",
            Fate::Burst => "burst",
            _ => "other",
        };
        *counts.entry(kind).or_insert(0) += 1;
    }
    counts
}

#[test]
fn a_packet_lost_where_the_mean_signal_is_hopeless_is_out_of_range_and_only_there() {
    let links = Links::new(physical(vec![]), vec![], 0.1);
    let h = PhysicalConfig::default().buoy_antenna_m;
    let reach = links.reach_m(h, h, 0.0).expect("a reach");
    // At 80 % of the reach the mean signal is some 16 dB below what a packet needs: nearly
    // every packet is out of range (a fade of 4 sigma up, or the burst chain, aside).
    let far = fates_at(0.8 * reach, 4000);
    let out = far.get("out of range").copied().unwrap_or(0);
    assert!(out > 3600, "at 80 % of the reach: {far:?}");
    // Where the model delivers half, the mean signal is not hopeless: losses are fades and
    // errors, never out of range.
    let (mut near, mut farther) = (1.0, reach);
    for _ in 0..50 {
        let mid = (near + farther) / 2.0;
        if links.expected_delivery(mid, 60) > 0.5 { near = mid } else { farther = mid }
    }
    let half = fates_at(near, 4000);
    assert_eq!(half.get("out of range"), None, "at {near:.0} m: {half:?}");
    let delivered = half.get("delivered").copied().unwrap_or(0) as f64 / 4000.0;
    // 400 s of packets hold about 40 independent fades (10 s each): good to 0.08 (1 sigma).
    assert!((delivered - 0.5).abs() < 0.25, "at {near:.0} m: {half:?}");
}

#[test]
fn a_near_sender_is_heard_through_a_far_hidden_ones_packet() {
    // R at 0 hears A at 5 m (free space: 54.2 dB of loss, -42 dBm); C at 200 m is hidden from A
    // (-100 dBm between them, under the -85 dBm of carrier sense), so the two often overlap on
    // air, and C reaches R at about -101 dBm: some 59 dB under A. A's packet must get through
    // every overlap (capture); only a receiver's own transmission would make it deaf.
    let mut config = physical(vec![]);
    config.physical.burst_enter = 0.0;
    config.physical.shadowing_db = 0.0;
    let mut links = Links::new(config, vec!["r".into(), "a".into(), "c".into()], 0.1);
    let nodes = [buoy(0.0), buoy(5.0), buoy(200.0)];
    let mut r = rng();
    let mut overlaps = 0;
    for k in 0..3000 {
        let sent = links.tick(k as f64 * 0.1, &[Offer { sender: 1, bytes: 60 }, Offer { sender: 2, bytes: 60 }], &nodes, &mut r);
        let (a, c) = (&sent[0], &sent[1]);
        if a.start_s < c.end_s && c.start_s < a.end_s {
            overlaps += 1;
            let at_r = a.receptions.iter().find(|x| x.0 == 0).expect("R is in A's reach").2;
            assert!(matches!(at_r, Fate::Delivered(_)), "tick {k}: A at R {at_r:?} through C's packet");
        }
    }
    // About 2 x 2.88 ms of a 100 ms tick: some 170 overlaps in 3,000 ticks.
    assert!(overlaps > 60, "{overlaps} overlaps");
}

/// The fates, by kind, of `ticks` ticks in which `senders` each offer 60 bytes, at `receiver`.
fn fates_with(config: LinkConfig, nodes: &[Node], senders: &[usize], receiver: usize, ticks: usize) -> std::collections::HashMap<&'static str, usize> {
    let names = (0..nodes.len()).map(|i| format!("n{i}")).collect();
    let latency_s = config.latency_s;
    let mut links = Links::new(config, names, 0.1);
    let offers: Vec<Offer> = senders.iter().map(|s| Offer { sender: *s, bytes: 60 }).collect();
    let mut r = rng();
    let mut counts = std::collections::HashMap::new();
    for k in 0..ticks {
        let t0 = k as f64 * 0.1;
        for s in links.tick(t0, &offers, nodes, &mut r).iter().take(1) {
            let Some(fate) = s.receptions.iter().find(|x| x.0 == receiver).map(|x| x.2) else { continue };
            let kind = match fate {
                Fate::Delivered(at) => {
                    let p = PhysicalConfig::default();
                    let floor = p.turnaround_s + 90.0 * 8.0 / p.data_rate_bps + p.processing_s;
                    if swarm_core::wire::secs(at) - t0 < floor + latency_s - 1e-9 { "early" } else { "delivered" }
                }
                Fate::OutOfRange => "out of range",
                Fate::Lost => "lost",
                Fate::Shadowed => "shadowed",
                Fate::Collision => "collision",
                _ => "other",
            };
            *counts.entry(kind).or_insert(0) += 1;
        }
    }
    counts
}

/// The distance at which a clean link (no fade, no bursts) loses half its packets to noise.
fn half_way_m() -> f64 {
    let mut config = physical(vec![]);
    config.physical.shadowing_db = 0.0;
    config.physical.burst_enter = 0.0;
    let links = Links::new(config, vec![], 0.1);
    let (mut near, mut far) = (1.0, 1000.0);
    for _ in 0..60 {
        let mid = (near + far) / 2.0;
        if links.expected_delivery(mid, 60) > 0.5 { near = mid } else { far = mid }
    }
    near
}

#[test]
fn each_loss_has_its_own_fate_and_the_links_loss_and_latency_come_on_top() {
    // No fade, no bursts, at the distance where noise alone loses half: lost to the signal
    // with probability 0.5, then to the link's own loss (0.3) of the rest, 0.65 in all; the
    // delivered come 0.4 s of latency late. Worked by hand: 0.5 x 0.7 = 0.35 delivered.
    let d = half_way_m();
    let mut config = physical(vec![]);
    config.physical.shadowing_db = 0.0;
    config.physical.burst_enter = 0.0;
    config.loss = 0.3;
    config.latency_s = 0.4;
    let f = fates_with(config.clone(), &[buoy(0.0), buoy(d)], &[0], 1, 4000);
    let share = |k: &str| f.get(k).copied().unwrap_or(0) as f64 / 4000.0;
    assert!((share("delivered") - 0.35).abs() < 0.03 && (share("lost") - 0.65).abs() < 0.03, "at {d:.0} m: {f:?}");
    assert_eq!((share("early"), share("shadowed"), share("collision"), share("out of range")), (0.0, 0.0, 0.0, 0.0), "{f:?}");
    // With the fade, a packet the mean signal would carry but the fade does not is shadowed.
    config.physical.shadowing_db = 4.0;
    let f = fates_with(config, &[buoy(0.0), buoy(d)], &[0], 1, 4000);
    assert!(f.get("shadowed").copied().unwrap_or(0) > 100, "{f:?}");
}

#[test]
fn two_hidden_senders_of_equal_power_collide_at_the_receiver_between_them() {
    // R halfway between A and C, 100 m from each (-88.7 dBm, 14.7 dB over the noise), A and C
    // 200 m apart and deaf to each other's carrier. A packet of A's that overlaps one of C's
    // reaches R at 0 dB of SINR, where 802.15.4's spreading still carries most of them: some
    // collide, and only those that overlap.
    let mut config = physical(vec![]);
    config.physical.shadowing_db = 0.0;
    config.physical.burst_enter = 0.0;
    let mut links = Links::new(config, vec!["r".into(), "a".into(), "c".into()], 0.1);
    let nodes = [buoy(0.0), buoy(-100.0), buoy(100.0)];
    let mut r = rng();
    let (mut overlaps, mut collisions) = (0, 0);
    for k in 0..3000 {
        let sent = links.tick(k as f64 * 0.1, &[Offer { sender: 1, bytes: 60 }, Offer { sender: 2, bytes: 60 }], &nodes, &mut r);
        let (a, c) = (&sent[0], &sent[1]);
        let overlap = a.start_s < c.end_s && c.start_s < a.end_s;
        overlaps += overlap as usize;
        let at_r = a.receptions.iter().find(|x| x.0 == 0).expect("R in reach").2;
        match at_r {
            Fate::Collision => {
                assert!(overlap, "tick {k}: a collision without an overlap");
                collisions += 1;
            }
            Fate::Delivered(_) => {}
            other => panic!("tick {k}: {other:?}"),
        }
    }
    // Overlap about 2 x 2.88 ms of 100 ms: some 170 of 3,000.
    assert!((60..400).contains(&overlaps), "{overlaps} overlaps");
    assert!(collisions >= 5 && collisions < overlaps, "{collisions} collisions in {overlaps} overlaps");
}
