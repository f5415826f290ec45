//! An intruder on the emulated radio: a zenoh session on the run's socket, while the swarm runs.
//! Without credentials, or with a wrong password, it cannot connect at all. With a buoy's stolen
//! credentials (the worst case short of owning the host) it tries everything: garbage, empty and
//! 1 MB payloads on every key shape, in its own namespace and in others', messages under another
//! node's name, eavesdropping on other nodes' deliveries, and a captured mission replayed and
//! forged; with the ground station's, the mission replayed. None of it may change what the swarm
//! does, and all of what reaches the emulator must be counted.

use std::sync::Arc;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;
use tests::*;
use zenoh::Wait;

fn client(endpoint: &str, auth: serde_json::Value) -> zenoh::Result<zenoh::Session> {
    let config = serde_json::json!({
        "mode": "client",
        "connect": { "endpoints": [endpoint], "timeout_ms": 3000, "exit_on_failure": true },
        "scouting": { "multicast": { "enabled": false }, "gossip": { "enabled": false } },
        "timestamping": { "enabled": false },
        "transport": { "auth": { "usrpwd": auth } },
    });
    zenoh::open(zenoh::Config::from_json5(&config.to_string()).expect("valid config")).wait()
}

/// The run's socket and b3's password, as a local attacker who can read the run's files has them.
fn stolen(out: &std::path::Path) -> (String, String) {
    let zenoh = std::fs::read_to_string(out.join("config/zenoh-b3.json5")).expect("b3's zenoh configuration");
    let v: serde_json::Value = serde_json::from_str(&zenoh).unwrap();
    (v["connect"]["endpoints"][0].as_str().unwrap().to_owned(), v["transport"]["auth"]["usrpwd"]["password"].as_str().unwrap().to_owned())
}

/// A session of `user`'s that waits to hear `payload` on `key`, as the router forwards it to
/// everyone who listens there: once it has, the swarm's own listeners have been sent it too.
struct Witness {
    heard: Arc<AtomicBool>,
    _session: zenoh::Session,
    _subscriber: zenoh::pubsub::Subscriber<()>,
}

impl Witness {
    fn new(endpoint: &str, user: &str, password: &str, key: &str, payload: Vec<u8>) -> Witness {
        let session = client(endpoint, serde_json::json!({ "user": user, "password": password })).expect("the witness's credentials");
        let heard = Arc::new(AtomicBool::new(false));
        let flag = heard.clone();
        let subscriber = session
            .declare_subscriber(key)
            .allowed_origin(zenoh::sample::Locality::Remote)
            .callback(move |s| {
                if s.payload().to_bytes() == payload.as_slice() {
                    flag.store(true, Ordering::Relaxed);
                }
            })
            .wait()
            .expect("the witness may listen in its own namespace");
        Witness { heard, _session: session, _subscriber: subscriber }
    }

    /// Waits up to `limit` to have heard it. Not heard is no verdict: a droppable put may be
    /// dropped on its way to any listener, which the counts below allow for.
    fn wait(&self, limit: Duration) -> bool {
        let deadline = Instant::now() + limit;
        while !self.heard.load(Ordering::Relaxed) && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(20));
        }
        self.heard.load(Ordering::Relaxed)
    }
}

#[test]
fn an_intruder_changes_nothing_and_what_it_tries_is_counted() {
    let dir = TestDir::new("intruder");
    // A grace period long enough for the world's pause below on a loaded machine; the clean run
    // has it too, so that the two differ only in the intruder.
    let args = ["--until", "60", "--realtime", "4", "--set", "run.grace_s=120"];
    let clean = run(&scenario("quickstart.toml"), &dir.path.join("clean"), &args).unwrap();

    let out = dir.path.join("attacked");
    let mut o = Orchestrator::start(&scenario("quickstart.toml"), &out, &args);
    wait_for_text(&out.join("logs/world.log"), "all nodes ready", Duration::from_secs(120));
    let (endpoint, password) = stolen(&out);

    // With b3's credentials: what can it hear? Only what is delivered to b3, never another node's.
    let session = client(&endpoint, serde_json::json!({ "user": "b3", "password": password })).expect("b3's credentials");
    let foreign = Arc::new(AtomicU64::new(0));
    let counter = foreign.clone();
    let _eavesdrop = session
        .declare_subscriber("emu/**")
        .allowed_origin(zenoh::sample::Locality::Remote)
        .callback(move |s| {
            if !s.key_expr().as_str().starts_with("emu/b3/") {
                counter.fetch_add(1, Ordering::Relaxed);
            }
        })
        .wait()
        .expect("a declaration is sent, whatever the router does with it");
    let other = foreign.clone();
    let _b4 = session
        .declare_subscriber("emu/b4/**")
        .allowed_origin(zenoh::sample::Locality::Remote)
        .callback(move |_| {
            other.fetch_add(1, Ordering::Relaxed);
        })
        .wait()
        .expect("a declaration is sent, whatever the router does with it");
    let captured: Arc<Mutex<Option<Vec<u8>>>> = Arc::default();
    let sink = captured.clone();
    let _b3 = session
        .declare_subscriber("emu/b3/swarm/mission")
        .callback(move |s| {
            *sink.lock().unwrap() = Some(s.payload().to_bytes().into_owned());
        })
        .wait()
        .expect("b3 may subscribe to its own deliveries");
    let deadline = Instant::now() + Duration::from_secs(60);
    let mission = loop {
        if let Some(m) = captured.lock().unwrap().clone() {
            break m;
        }
        assert!(Instant::now() < deadline, "never heard a mission delivered to b3");
        std::thread::sleep(Duration::from_millis(20));
    };
    // Simulated time stands still from here while the intruder works: the world is paused
    // (SIGSTOP), as a loaded host might pause it, which the run rides out up to its grace period
    // and which changes nothing the swarm does (faults.rs). So everything below reaches the swarm
    // while the run is still going, however slowly this machine opens the sessions, and no race
    // against the wall clock decides what is counted.
    let world = Pid::from_raw(o.process("world"));
    kill(world, Signal::SIGSTOP).unwrap();
    // No credentials, or the wrong ones: no session at all.
    assert!(client(&endpoint, serde_json::json!({})).is_err(), "a session without credentials was let in");
    assert!(client(&endpoint, serde_json::json!({ "user": "b3", "password": "guess" })).is_err(), "a wrong password was let in");
    // A forgery: the captured mission with its seq (the first body byte) raised.
    let mut forged = mission.clone();
    forged[4] = forged[4].wrapping_add(5);

    let credentials = std::fs::read_to_string(out.join("config/zenoh-credentials.txt")).expect("the run's credentials");
    let gs_password = credentials.lines().find_map(|l| l.strip_prefix("gs:")).expect("the ground station's log-in").to_owned();
    // Witnesses of the station's replay and of the last put let through to b3's namespace before
    // the 1 MB one (after which the router drops droppable puts to the witness, as it may to b3).
    let b3_witness = Witness::new(&endpoint, "b3", &password, "emu/b3/swarm/beacon", Vec::new());
    let gs_witness = Witness::new(&endpoint, "gs", &gs_password, "emu/gs/swarm/mission", mission.clone());

    let payloads: Vec<(&str, Vec<u8>)> =
        vec![("garbage", b"\x00\xffnot a message at all".to_vec()), ("empty", Vec::new()), ("1 MB", vec![0x42; 1 << 20]), ("replayed mission", mission.clone()), ("forged mission", forged)];
    // b3's log-in may put only on b3's own beacon key; the router's access control drops the rest.
    let keys = [
        "emu/b4/swarm/beacon",
        "emu/gs/swarm/mission",
        "emu/b4/swarm/mission",
        "emu/nobody/swarm/beacon",
        "emu/b3/swarm/beacon/4",
        "emu/b3/swarm/beacon/3",
        "emu/b3/swarm/mission",
        "emu/b3/swarm/other/thing",
        // Let through: the emulator refuses it (b3's agent never declared it) and b3's agent
        // counts it as heard but never delivered.
        "emu/b3/swarm/beacon",
    ];
    for key in keys {
        for (_, payload) in &payloads {
            session.put(key, payload.clone()).wait().expect("a put is sent, whatever the router does with it");
        }
    }
    let let_through = payloads.len() as u64;
    // The ground station's log-in, from the run's credentials file, replaying the captured
    // mission on the station's own key: the emulator refuses it, and the station, which hears its
    // own namespace, counts it as heard but never delivered.
    let station = client(&endpoint, serde_json::json!({ "user": "gs", "password": gs_password })).expect("the station's credentials");
    // Blocking, not droppable: the count below expects it to arrive, on a loaded machine too.
    station.put("emu/gs/swarm/mission", mission.clone()).congestion_control(zenoh::qos::CongestionControl::Block).wait().expect("a put is sent");
    // Once the router has forwarded both, time may go on: the run has 15 s of the wall clock
    // left in which its listeners read what they were sent.
    let (b3_heard, gs_heard) = (b3_witness.wait(Duration::from_secs(30)), gs_witness.wait(Duration::from_secs(30)));
    eprintln!("the witnesses heard the puts to b3: {b3_heard}; the station's replay: {gs_heard}");
    kill(world, Signal::SIGCONT).unwrap();
    let status = o.wait(WATCHDOG);
    drop(station);
    drop(session);
    assert!(status.success(), "{}", std::fs::read_to_string(out.with_extension("stderr")).unwrap_or_default());

    let s = summary(&out).unwrap();
    assert_eq!(s["outcome"], "completed");
    assert_eq!(s["truth_digest"], clean["truth_digest"], "the intruder changed what the swarm did");
    assert_eq!(foreign.load(Ordering::Relaxed), 0, "the intruder heard another node's deliveries");
    // Only b3 heard anything, on its own beacon key, and dropped all it heard. zenoh may drop the
    // intruder's droppable puts on their way to b3 once the 1 MB one loads b3's link (it did
    // with zenoh on one thread in the agent): what b3 never hears it cannot count, so b3 counts
    // at least the two sent before the 1 MB one, and at most all of them.
    let mut b3_counted = 0;
    for b in s["buoys"].as_array().unwrap() {
        if b["node"] == "b3" {
            let reasons = b["messages_rejected"].as_object().unwrap();
            assert_eq!(reasons.keys().collect::<Vec<_>>(), ["not_authorised"], "{b}");
            b3_counted = reasons["not_authorised"].as_u64().unwrap();
            assert!((2..=let_through).contains(&b3_counted), "{b}");
        } else {
            assert_eq!(b["messages_rejected"], serde_json::json!({}), "{b}");
        }
    }
    // What was let into b3's namespace reached the emulator, was refused, and said so.
    let at_emulator = &s["messages_rejected"]["at_emulator"];
    assert_eq!(at_emulator, &serde_json::json!({ "b3": { "not_authorised": let_through - 1, "too_large": 1 }, "gs": { "not_authorised": 1 } }), "{}", s["messages_rejected"]);
    assert_eq!(s["messages_rejected"]["by_buoy"]["gs"], serde_json::json!({ "not_authorised": 1 }), "{}", s["messages_rejected"]);
    assert_eq!(s["messages_rejected"]["total"], let_through + b3_counted + 2);
    let events = mcap_messages(&out.join("run.mcap")).unwrap().remove("/events").unwrap_or_default();
    let logged = events.iter().filter(|(_, json)| serde_json::from_slice::<serde_json::Value>(json).unwrap()["event"] == "refused_by_radio").count() as u64;
    assert_eq!(logged, let_through + 1, "every refusal is on /events with its simulated time");
    assert!(dir.shm_left().is_empty(), "{:?}", dir.shm_left());
}

/// The buoys' own check, end to end: a fleet given the wrong ground-station key (a field crew's
/// mistake) must refuse every mission, say why, and stay where it is.
#[test]
fn buoys_holding_the_wrong_mission_key_refuse_every_mission() {
    use swarm_core::auth::{MissionSigner, to_hex};
    let dir = TestDir::new("wrong-key");
    let signing = to_hex(&[1; 32]);
    let other = MissionSigner::from_seed([2; 32]).verifier().to_hex();
    let text = std::fs::read_to_string(scenario("quickstart.toml")).unwrap() + &format!("\n[security]\nmission_signing_key = \"{signing}\"\nmission_public_key = \"{other}\"\n");
    let path = dir.path.join("wrong-key.toml");
    std::fs::write(&path, text).unwrap();
    let out = dir.path.join("out");
    let s = run(&path, &out, &["--until", "25"]).unwrap();
    let stderr = std::fs::read_to_string(out.with_extension("stderr")).unwrap();
    assert!(stderr.contains("security.mission_public_key: is not the ground station's signing key's"), "{stderr}");
    assert_eq!(s["outcome"], "completed");
    // Missions go out at 0, 10 and 20 s: three, each refused by every buoy.
    for b in s["buoys"].as_array().unwrap() {
        assert_eq!(b["mission_seq"], serde_json::Value::Null, "{b}");
        assert_eq!(b["messages_rejected"], serde_json::json!({ "bad_signature": 3 }), "{b}");
    }
    assert!(s["p_c_end"].as_f64().unwrap() < 0.05, "the swarm moved without a mission: {}", s["p_c_end"]);
}
