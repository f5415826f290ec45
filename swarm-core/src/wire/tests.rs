use super::*;
use crate::area::{AlphaLaw, TargetSpec};

#[test]
fn a_header_alone_is_a_malformed_message_and_less_is_none() {
    let bytes = encode(&Beacon { id: 1, class: BuoyClass::V1, seq: 0, t_ns: 0, position: LatLon { lat_deg: 0.0, lon_deg: 0.0 }, velocity_mps: [0.0; 2] });
    assert!(matches!(decode::<Beacon>(&bytes[..4]), Err(WireError::Malformed { .. })));
    assert_eq!(decode::<Beacon>(&bytes[..3]), Err(WireError::NotAMessage));
}

#[test]
fn the_digest_time_and_class_names_by_hand() {
    // SHA-256 over "swarm/beacon", a NUL and the bytes 1 2 3; its first 8 bytes, little-endian
    // (Python's hashlib gives 14484955737791413091).
    assert_eq!(digest("swarm/beacon", &[1, 2, 3]), 14_484_955_737_791_413_091);
    assert_ne!(digest("swarm/beacon", &[1, 2, 4]), digest("swarm/beacon", &[1, 2, 3]));
    assert_eq!(secs(1_500_000_000), 1.5);
    assert_eq!(nanos(2.25), 2_250_000_000);
    assert_eq!((nanos(0.4e-9), nanos(0.6e-9)), (0, 1), "to the nearest nanosecond");
    assert_eq!((BuoyClass::V1.name(), BuoyClass::V2.name()), ("v1", "v2"));
}

#[test]
fn a_mission_off_the_earth_for_no_swarm_or_with_a_bad_area_is_malformed() {
    let good = Mission {
        seq: 1,
        origin: LatLon { lat_deg: 1.33, lon_deg: 103.93 },
        target: TargetSpec::Disk(crate::area::Disk::new(10.0, [0.0, 0.0]).unwrap()),
        swarm_size: 4,
        speed_rule: SpeedRule::Capped,
        start_ns: 0,
        mode: MissionMode::Cover,
        issued_ns: 0,
    };
    assert_eq!(decode::<Mission>(&encode(&good)), Ok(good.clone()));
    let bad_area = TargetSpec::Peanut { r0_m: -1.0, axis_rad: 0.0, center_m: [0.0, 0.0], law: AlphaLaw::Fixed { alpha: 1.0 } };
    for bad in [Mission { swarm_size: 0, ..good.clone() }, Mission { origin: LatLon { lat_deg: 91.0, lon_deg: 0.0 }, ..good.clone() }, Mission { target: bad_area, ..good.clone() }] {
        assert!(matches!(decode::<Mission>(&encode(&bad)), Err(WireError::Malformed { .. })), "{bad:?}");
    }
}

#[test]
fn an_assignment_names_only_this_runs_buoys_and_positive_times() {
    let agent = |id: u32, node: &str| AgentAssignment { id, node: node.into(), config: String::new(), password: "p".into() };
    let good = Assignment { run: "bst-12-ab3".into(), radio_port: 7447, max_nodes: 4, startup_s: 60.0, grace_s: 10.0, agents: vec![agent(3, "b3")] };
    assert_eq!(decode::<Assignment>(&encode(&good)), Ok(good.clone()));
    for bad in [
        Assignment { startup_s: 0.0, ..good.clone() },
        Assignment { grace_s: 0.0, ..good.clone() },
        Assignment { grace_s: f64::NAN, ..good.clone() },
        Assignment { agents: vec![agent(3, "b2")], ..good.clone() },
        Assignment { agents: vec![agent(4, "b4")], ..good.clone() },
        Assignment { agents: vec![agent(3, "../b3")], ..good.clone() },
        Assignment { run: "bst/12".into(), ..good.clone() },
        Assignment { run: String::new(), ..good.clone() },
    ] {
        assert!(matches!(decode::<Assignment>(&encode(&bad)), Err(WireError::Malformed { .. })), "{bad:?}");
    }
}

/// The names `summary.json` counts drops by (`radio.dropped_by_reason`).
#[test]
fn every_fate_has_its_own_name() {
    let fates = [Fate::Delivered(0), Fate::OutOfRange, Fate::Shadowed, Fate::Burst, Fate::Collision, Fate::ChannelBusy, Fate::Jammed, Fate::Partition, Fate::Lost, Fate::ReceiverDown, Fate::Duplicate];
    let names: Vec<&str> = fates.iter().map(Fate::name).collect();
    assert_eq!(names, ["delivered", "out_of_range", "shadowed", "burst", "collision", "channel_busy", "jammed", "partition", "lost", "receiver_down", "duplicate"]);
}

#[test]
fn round_trip() {
    let m = Mission {
        seq: 3,
        origin: LatLon { lat_deg: 1.33, lon_deg: 103.93 },
        target: TargetSpec::Peanut { r0_m: 25.0, axis_rad: 0.0, center_m: [0.0, 0.0], law: AlphaLaw::Oscillating { omega_rad_per_s: 0.02 } },
        swarm_size: 22,
        speed_rule: SpeedRule::Capped,
        start_ns: 5,
        mode: MissionMode::Cover,
        issued_ns: 7,
    };
    assert_eq!(decode::<Mission>(&encode(&m)).unwrap(), m);
}

/// Every kind of frame, with every optional part present and values that are not defaults,
/// comes back as it went.
#[test]
fn every_frame_kind_round_trips() {
    fn same<M: Message + PartialEq + std::fmt::Debug>(m: M) {
        let bytes = encode(&m);
        assert_eq!(kind_of(&bytes), Some(M::KIND), "{}", M::NAME);
        assert_eq!(decode::<M>(&bytes).unwrap(), m, "{}", M::NAME);
    }
    let at = LatLon { lat_deg: -33.9, lon_deg: 151.2 };
    let fix = GpsFix { position: at, quality: FixQuality::Fix2D, t_ns: 123_456_789, velocity_mps: [0.25, -0.5] };
    same(Beacon { id: 21, class: BuoyClass::V2, seq: u64::MAX, t_ns: 9, position: at, velocity_mps: [-0.1, 0.2] });
    let targets = [
        TargetSpec::Peanut { r0_m: 25.0, axis_rad: 0.3, center_m: [1.0, -2.0], law: AlphaLaw::Fixed { alpha: 1.5 } },
        TargetSpec::Disk(crate::area::Disk::new(7.5, [3.0, 4.0]).unwrap()),
        TargetSpec::Polygon(crate::area::PolygonArea::new(vec![crate::Vec2::new(0.0, 0.0), crate::Vec2::new(10.0, 0.0), crate::Vec2::new(5.0, 8.0)]).unwrap()),
    ];
    for target in targets {
        same(Mission { seq: 4, origin: at, target, swarm_size: 1000, speed_rule: SpeedRule::Constant, start_ns: 1, mode: MissionMode::Stop, issued_ns: 2 });
    }
    let sensors = SensorFrame { tick: 77, t_ns: 7_700_000_000, gps: Some(fix), heading_rad: Some(6.2), battery_fraction: 0.42, radio_delivered: vec![12, 13] };
    same(sensors.clone());
    same(SensorFrame { gps: None, heading_rad: None, ..sensors.clone() });
    let mut rejected = crate::rejection::Rejections::default();
    rejected.count(crate::rejection::Rejection::Replayed);
    let telemetry =
        Telemetry { cpu_ns: 12_345, estimate_m: Some([1.5, -2.5]), desired_velocity_mps: [0.1, 0.2], neighbours: 3, neighbours_heard: 9, beacons_received: 99, mission_seq: Some(2), rejected };
    let actuators = ActuatorFrame { tick: 77, thrusters: [1.0, -0.5, 0.25], radio_sent: vec![1, u64::MAX], telemetry, faults: vec![] };
    same(actuators.clone());
    let faults = vec![
        Fault::Kill { id: 3 },
        Fault::Restart { id: 2, rejoin_tick: 500 },
        Fault::GpsOutage { id: 1, seconds: 30.0 },
        Fault::Jam { seconds: 5.0, center_m: [1.0, 2.0], radius_m: f64::MAX },
        Fault::Partition { groups: vec![vec!["b0".into()], vec!["b1".into(), "gs".into()]], seconds: 20.0 },
    ];
    same(ActuatorFrame { faults: faults.clone(), ..actuators.clone() });
    let truth = TruthState { position_m: [10.0, -20.0], velocity_mps: [0.3, 0.4], heading_rad: 1.0, yaw_rate_rad_s: -0.1 };
    let disturbance = Disturbance {
        wind_mps: [5.0, 1.0],
        current_mps: [0.1, 0.0],
        gps_error_m: Some([0.5, -0.5]),
        gps_outage: true,
        grounded: true,
        battery_fraction: 0.9,
        battery_empty: true,
        heave_m: 0.25,
        surface_slope: -0.125,
    };
    let buoys = (0..40).map(|id| BuoyTick { id, truth, disturbance, alive: id % 3 != 0, sensors: Some(sensors.clone()), actuators: (id % 2 == 0).then(|| actuators.clone()) }).collect();
    let nodes = vec![NodeStatus { name: "b0".into(), radio_sent: vec![5], alive: true }, NodeStatus { name: "gs".into(), radio_sent: vec![], alive: false }];
    same(WorldFrame { tick: 77, t_ns: 7_700_000_000, buoys, nodes, failures: vec![(3, "exited (signal 9)".into())], faults, model_wall_ns: 1234, cpu_ns: 99 });
    let fates = [Fate::Delivered(5), Fate::OutOfRange, Fate::Shadowed, Fate::Burst, Fate::Collision, Fate::ChannelBusy, Fate::Jammed, Fate::Partition, Fate::Lost, Fate::ReceiverDown, Fate::Duplicate];
    let receptions = fates.iter().enumerate().map(|(i, fate)| Reception { receiver: i as u32, distance_m: i as f64 * 1.5, fate: *fate }).collect();
    let tx = Transmission { sender: 2, key: "swarm/beacon".into(), bytes: 54, sent_ns: 1, start_ns: 2, end_ns: 3, relay_of: Some(7), hops: 2, receptions, out_of_range: 4 };
    let refused = Refused { node: Some(3), key: "swarm/beacon/4".into(), bytes: 54, why: crate::rejection::Rejection::NotAuthorised };
    same(RadioFrame {
        tick: 77,
        work_wall_ns: 5,
        cpu_ns: 6,
        delivered: vec![vec![1, 2], vec![], vec![3]],
        transmissions: vec![tx],
        rejected: vec![refused, Refused { node: None, key: "x".into(), bytes: 0, why: crate::rejection::Rejection::TooLarge }],
    });
    same(Control::NodeDied { id: 5, reason: "did not answer".into() });
    same(HostSensors { tick: 77, frames: vec![(3, sensors.clone()), (9, sensors)] });
    same(HostAnswers { frames: vec![(3, actuators.clone()), (9, ActuatorFrame { tick: READY_TICK, ..actuators })] });
    same(HostReport::Offer { name: "b".into(), cpus: 2, max_buoys: 300 });
    same(HostReport::Died { run: "bst-1-a".into(), id: 3, reason: "signal 9".into() });
    let assignment = Assignment {
        run: "bst-1-a".into(),
        radio_port: 7448,
        max_nodes: 11,
        startup_s: 60.0,
        grace_s: 10.0,
        agents: vec![AgentAssignment { id: 3, node: "b3".into(), config: "id = 3".into(), password: "x".into() }],
    };
    same(assignment.clone());
    same(HostOrder::Assign(assignment.clone()));
    same(HostOrder::Restart { run: "bst-1-a".into(), id: 3 });
    for bad in [
        Assignment { run: "../x".into(), ..assignment.clone() },
        Assignment { grace_s: f64::NAN, ..assignment.clone() },
        Assignment { agents: vec![AgentAssignment { id: 3, node: "../b3".into(), config: String::new(), password: String::new() }], ..assignment.clone() },
        Assignment { max_nodes: 3, ..assignment.clone() },
    ] {
        assert!(matches!(decode::<Assignment>(&encode(&bad)), Err(WireError::Malformed { .. })), "{bad:?}");
        assert!(matches!(decode::<HostOrder>(&encode(&HostOrder::Assign(bad.clone()))), Err(WireError::Malformed { .. })), "{bad:?}");
    }
}

#[test]
fn other_version_or_kind_is_a_clear_error() {
    let b = Beacon { id: 1, class: BuoyClass::V2, seq: 0, t_ns: 0, position: LatLon { lat_deg: 0.0, lon_deg: 0.0 }, velocity_mps: [0.0; 2] };
    let mut bytes = encode(&b);
    assert!(matches!(decode::<Mission>(&bytes), Err(WireError::Kind { expected: "Mission", got: 1 })));
    bytes[2] = 9;
    let e = decode::<Beacon>(&bytes).unwrap_err();
    assert_eq!(e, WireError::Version(9));
    assert!(e.to_string().contains("version 9"));
    assert_eq!(decode::<Beacon>(b"hello"), Err(WireError::NotAMessage));
    let truncated = &encode(&b)[..8];
    assert!(matches!(decode::<Beacon>(truncated), Err(WireError::Malformed { .. })));
}

#[test]
fn a_beacon_that_decodes_with_a_nan_position_or_velocity_is_malformed() {
    let good = Beacon { id: 1, class: BuoyClass::V1, seq: 0, t_ns: 0, position: LatLon { lat_deg: 1.3, lon_deg: 103.9 }, velocity_mps: [0.1, 0.0] };
    assert!(decode::<Beacon>(&encode(&good)).is_ok());
    for bad in [
        Beacon { position: LatLon { lat_deg: f64::NAN, lon_deg: 103.9 }, ..good.clone() },
        Beacon { position: LatLon { lat_deg: 1.3, lon_deg: f64::INFINITY }, ..good.clone() },
        Beacon { position: LatLon { lat_deg: 91.0, lon_deg: 0.0 }, ..good.clone() },
        Beacon { velocity_mps: [f64::NAN, 0.0], ..good.clone() },
    ] {
        assert!(matches!(decode::<Beacon>(&encode(&bad)), Err(WireError::Malformed { kind: "Beacon", .. })), "{bad:?}");
    }
}

/// Every decoder of the wire, given the same bytes: an error or a message, never a panic.
fn decode_every_kind(bytes: &[u8]) {
    let _ = decode::<Beacon>(bytes);
    let _ = decode::<Mission>(bytes);
    let _ = decode::<SensorFrame>(bytes);
    let _ = decode::<ActuatorFrame>(bytes);
    let _ = decode::<WorldFrame>(bytes);
    let _ = decode::<RadioFrame>(bytes);
    let _ = decode::<Control>(bytes);
    let _ = decode::<HostSensors>(bytes);
    let _ = decode::<HostAnswers>(bytes);
    let _ = decode::<HostReport>(bytes);
    let _ = decode::<HostOrder>(bytes);
    let _ = decode::<Assignment>(bytes);
    let _ = kind_of(bytes);
    let keys = crate::auth::Keys { swarm: crate::auth::SwarmKey::from_bytes([1; 32]), missions: crate::auth::MissionSigner::from_seed([2; 32]).verifier() };
    let _ = crate::auth::open(bytes, &keys);
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(2000))]

    #[test]
    fn arbitrary_bytes_never_panic_a_decoder(bytes in proptest::collection::vec(proptest::prelude::any::<u8>(), 0..600)) {
        decode_every_kind(&bytes);
    }

    #[test]
    fn arbitrary_bodies_behind_a_valid_header_never_panic_a_decoder(
        kind in proptest::prelude::any::<u8>(),
        body in proptest::collection::vec(proptest::prelude::any::<u8>(), 0..600),
    ) {
        let mut bytes = vec![MAGIC[0], MAGIC[1], VERSION, kind];
        bytes.extend(body);
        decode_every_kind(&bytes);
    }

    #[test]
    fn a_real_frame_with_bytes_flipped_never_panics_a_decoder(flips in proptest::collection::vec((0usize..4096, proptest::prelude::any::<u8>()), 1..8)) {
        let m = Mission {
            seq: 3,
            origin: LatLon { lat_deg: 1.33, lon_deg: 103.93 },
            target: TargetSpec::Polygon(crate::area::PolygonArea::new(vec![
                crate::Vec2::new(0.0, 0.0), crate::Vec2::new(10.0, 0.0), crate::Vec2::new(5.0, 8.0),
            ]).unwrap()),
            swarm_size: 22,
            speed_rule: SpeedRule::Capped,
            start_ns: 5,
            mode: MissionMode::Cover,
            issued_ns: 7,
        };
        let mut bytes = encode(&m);
        for (at, x) in flips {
            let i = at % bytes.len();
            bytes[i] ^= x;
        }
        decode_every_kind(&bytes);
    }
}
