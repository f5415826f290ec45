//! What authenticating a radio message costs: µs to seal and open, bytes on the air.

use std::hint::black_box;

use std::time::Duration;
use swarm_core::SpeedRule;

use crate::median_rate;

/// What authentication costs a message: wall time to seal and to open one, and bytes on the air.
pub struct AuthBench {
    /// `(what, µs per operation)`.
    pub us_per_op: Vec<(&'static str, f64)>,
    /// `(message, bytes without authenticator, bytes with it)`.
    pub bytes: Vec<(&'static str, usize, usize)>,
}

/// Seals and opens a beacon and the paper's field mission, median of 9 batches each.
pub fn auth() -> AuthBench {
    use swarm_core::auth::{Keys, MissionSigner, SwarmKey, open, seal_beacon, seal_mission};
    use swarm_core::wire::{self, Beacon, BuoyClass, Mission};
    let signer = MissionSigner::from_seed([7; 32]);
    let keys = Keys { swarm: SwarmKey::from_bytes([3; 32]), missions: signer.verifier() };
    let origin = swarm_core::LatLon { lat_deg: 1.3404, lon_deg: 103.9306 };
    let beacon = Beacon { id: 17, class: BuoyClass::V2, seq: 1234, t_ns: 600_000_000_000, position: origin, velocity_mps: [0.41, -0.12] };
    let mission = Mission {
        seq: 1,
        origin,
        target: swarm_core::TargetSpec::Peanut { r0_m: 25.0, axis_rad: 0.0, center_m: [0.0, 0.0], law: swarm_core::AlphaLaw::Oscillating { omega_rad_per_s: 0.02 } },
        swarm_size: 22,
        speed_rule: SpeedRule::Capped,
        start_ns: 0,
        mode: swarm_core::wire::MissionMode::Cover,
        issued_ns: 600_000_000_000,
    };
    let sealed_beacon = seal_beacon(&beacon, &keys.swarm);
    let sealed_mission = seal_mission(&mission, &signer);
    let budget = Duration::from_millis(900);
    let time = |f: &mut dyn FnMut()| 1e6 / median_rate(9, budget, 1, f);
    let us_per_op = vec![
        ("beacon: seal (encode + HMAC-SHA256)", time(&mut || drop(black_box(seal_beacon(black_box(&beacon), &keys.swarm))))),
        ("beacon: open (HMAC check + decode)", time(&mut || drop(black_box(open(black_box(&sealed_beacon), &keys))))),
        ("beacon: decode alone (no authentication)", time(&mut || drop(black_box(wire::decode::<Beacon>(black_box(&sealed_beacon[..sealed_beacon.len() - 8])))))),
        ("mission: seal (encode + Ed25519 sign)", time(&mut || drop(black_box(seal_mission(black_box(&mission), &signer))))),
        ("mission: open (Ed25519 verify + decode)", time(&mut || drop(black_box(open(black_box(&sealed_mission), &keys))))),
    ];
    let bytes = vec![("beacon", wire::encode(&beacon).len(), sealed_beacon.len()), ("mission (peanut area)", wire::encode(&mission).len(), sealed_mission.len())];
    AuthBench { us_per_op, bytes }
}
