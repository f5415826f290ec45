//! The live view: a real WebSocket client speaking Foxglove's protocol (`foxglove.sdk.v1`) connects to a run served
//! with `--live`, subscribes to every buoy's location, and sees them arrive while the run goes on.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use prost::Message as _;
use tests::*;
use tungstenite::Message;
use tungstenite::client::IntoClientRequest;

#[test]
fn a_foxglove_client_sees_every_buoy_on_the_map_while_the_run_goes_on() {
    let dir = TestDir::new("live");
    let file = dir.scenario_from("quickstart.toml", &[("duration_s = 90.0", "duration_s = 60.0")]);
    let out = dir.path.join("run");
    let mut run = Orchestrator::start(&file, &out, &["--realtime", "4", "--live", "127.0.0.1:0"]);
    wait_for_tick(&out, 10, WATCHDOG);
    let url = std::fs::read_to_string(out.join("live.url")).unwrap().trim().to_owned();
    assert!(url.starts_with("ws://127.0.0.1:"), "{url}");

    let mut request = url.as_str().into_client_request().unwrap();
    request.headers_mut().insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
    let stream = std::net::TcpStream::connect(url.trim_start_matches("ws://")).unwrap();
    stream.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    let (mut ws, response) = tungstenite::client(request, stream).unwrap();
    assert_eq!(response.headers()["Sec-WebSocket-Protocol"], "foxglove.sdk.v1");

    // The advertised channels: every buoy's location, true and believed, the map, and the
    // recording's own.
    let deadline = Instant::now() + Duration::from_secs(60);
    let mut channels: BTreeMap<String, (u64, String)> = BTreeMap::new();
    while !(0..6).all(|i| channels.contains_key(&format!("/b{i}/location"))) || !channels.contains_key("/truth") {
        assert!(Instant::now() < deadline, "advertised only {:?}", channels.keys().collect::<Vec<_>>());
        if let Message::Text(text) = ws.read().unwrap() {
            let msg: serde_json::Value = serde_json::from_str(&text).unwrap();
            if msg["op"] == "advertise" {
                for c in msg["channels"].as_array().unwrap() {
                    channels.insert(c["topic"].as_str().unwrap().to_owned(), (c["id"].as_u64().unwrap(), c["schemaName"].as_str().unwrap().to_owned()));
                }
            }
        }
    }
    assert_eq!(channels["/b0/location"].1, "foxglove.LocationFix");
    assert_eq!(channels["/b0/location_believed"].1, "foxglove.LocationFix");
    // Every topic the shipped layout opens is served.
    let mut wanted = [vec!["/map/area".to_owned(), "/map/site".to_owned()], layout_topics()].concat();
    // The quickstart has no site file: no shore to draw.
    wanted.retain(|t| t != "/scene/shore");
    while !wanted.iter().all(|t| channels.contains_key(t)) {
        assert!(Instant::now() < deadline, "the layout wants {wanted:?}; served {:?}", channels.keys().collect::<Vec<_>>());
        if let Message::Text(text) = ws.read().unwrap() {
            let msg: serde_json::Value = serde_json::from_str(&text).unwrap();
            for c in msg["channels"].as_array().into_iter().flatten() {
                channels.insert(c["topic"].as_str().unwrap().to_owned(), (c["id"].as_u64().unwrap(), c["schemaName"].as_str().unwrap().to_owned()));
            }
        }
    }
    assert!(wanted.len() >= 5, "{wanted:?}");

    // Subscribe to each buoy's true location; subscription k is buoy k.
    let subscriptions: Vec<serde_json::Value> = (0..6).map(|i| serde_json::json!({"id": i, "channelId": channels[&format!("/b{i}/location")].0})).collect();
    ws.send(Message::text(serde_json::json!({"op": "subscribe", "subscriptions": subscriptions}).to_string())).unwrap();
    let mut fixes: Vec<Vec<(u64, f64, f64)>> = vec![Vec::new(); 6];
    let mut times = Vec::new();
    while fixes.iter().any(|f| f.len() < 20) {
        assert!(Instant::now() < deadline, "fixes so far: {:?}", fixes.iter().map(Vec::len).collect::<Vec<_>>());
        if let Message::Binary(bytes) = ws.read().unwrap() {
            // The server's clock: op 2, the time (u64), before each tick's messages.
            if bytes[0] == 2 {
                times.push(u64::from_le_bytes(bytes[1..9].try_into().unwrap()));
                continue;
            }
            // Message data: op 1, subscription id (u32), log time (u64), payload.
            assert_eq!(bytes[0], 1);
            let sub = u32::from_le_bytes(bytes[1..5].try_into().unwrap()) as usize;
            let t = u64::from_le_bytes(bytes[5..13].try_into().unwrap());
            let fix = foxglove::messages::LocationFix::decode(&bytes[13..]).unwrap();
            fixes[sub].push((t, fix.latitude, fix.longitude));
        }
    }
    // The run was still going while they came, at the site (the default origin, Bedok), in order.
    assert_eq!(summary(&out).unwrap()["outcome"], "running", "the fixes must come while the run goes on");
    for (i, f) in fixes.iter().enumerate() {
        assert!(f.windows(2).all(|w| w[0].0 < w[1].0), "b{i}'s fixes in simulated-time order");
        // Each fix no later than the clock the server last sent: the tick's time came first.
        assert!(f.iter().all(|(t, _, _)| times.first().is_some_and(|first| first <= t)), "b{i}: {:?} before the first time {:?}", f[0], times.first());
        assert!(f.iter().all(|(_, lat, lon)| (lat - 1.3404).abs() < 0.001 && (lon - 103.9306).abs() < 0.001), "b{i}: {:?}", f[0]);
    }
    // The clock goes forward by ticks (10 Hz; a step of more than one only if the server's
    // queue for a slow reader overflowed), in the recording's UTC.
    assert!(times.len() >= 20 && times.windows(2).all(|w| w[1] > w[0] && (w[1] - w[0]) % 100_000_000 == 0), "{} times: {:?}", times.len(), &times[..times.len().min(5)]);
    assert!(times[0] >= 1_767_225_600_000_000_000, "{}", times[0]);
    let _ = ws.close(None);
    assert!(run.wait(WATCHDOG).success());
    let s = summary(&out).unwrap();
    assert_eq!(s["outcome"], "completed");
    assert!(dir.shm_left().is_empty());
}

/// A WebSocket viewer of `url`, handshaken under `foxglove.sdk.v1`, that has subscribed to every
/// channel advertised in its first seconds.
fn greedy_viewer(url: &str) -> tungstenite::WebSocket<std::net::TcpStream> {
    let mut request = url.into_client_request().unwrap();
    request.headers_mut().insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
    let stream = std::net::TcpStream::connect(url.trim_start_matches("ws://")).unwrap();
    stream.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    let (mut ws, _) = tungstenite::client(request, stream).unwrap();
    // The server advertises its channels at once: the first advertisement is nearly all of them.
    let mut subscriptions = Vec::new();
    while subscriptions.is_empty() {
        if let Message::Text(text) = ws.read().unwrap() {
            let msg: serde_json::Value = serde_json::from_str(&text).unwrap();
            for c in msg["channels"].as_array().into_iter().flatten() {
                subscriptions.push(serde_json::json!({"id": subscriptions.len(), "channelId": c["id"]}));
            }
        }
    }
    ws.send(Message::text(serde_json::json!({"op": "subscribe", "subscriptions": subscriptions}).to_string())).unwrap();
    ws
}

/// Sixty-four viewers that subscribe to everything and then read nothing, and sixty-four `ctl`
/// connections that say nothing: once they held every slot, a new viewer was closed during its
/// handshake and the operator's real command was refused ("64 connections are open already").
/// A viewer that has stopped reading loses its slot before a new one is refused, and a silent
/// connection before the operator's command.
#[test]
fn viewers_that_stop_reading_and_silent_connections_give_up_their_slots() {
    let dir = TestDir::new("live-slots");
    let out = dir.path.join("run");
    let file = dir.scenario_from("quickstart.toml", &[("duration_s = 90.0", "duration_s = 900.0")]);
    let mut run = Orchestrator::start(&file, &out, &["--realtime", "4", "--live", "127.0.0.1:0"]);
    wait_for_tick(&out, 10, WATCHDOG);
    let url = std::fs::read_to_string(out.join("live.url")).unwrap().trim().to_owned();
    let stalled: Vec<_> = (0..64).map(|_| greedy_viewer(&url)).collect();
    // What they are sent piles up until the door's writes to them block; until then a newcomer
    // may be turned away, after it must not be.
    let admitted_by = Instant::now() + Duration::from_secs(120);
    let mut late = loop {
        match std::panic::catch_unwind(|| greedy_viewer(&url)) {
            Ok(ws) => break ws,
            Err(_) => {
                assert!(Instant::now() < admitted_by, "a new viewer was turned away for two minutes by viewers that read nothing");
                std::thread::sleep(Duration::from_millis(500));
            }
        }
    };
    let deadline = Instant::now() + Duration::from_secs(20);
    let mut got = 0;
    while got < 10 {
        assert!(Instant::now() < deadline, "the new viewer got {got} messages");
        if let Ok(Message::Binary(_)) = late.read() {
            got += 1;
        }
    }
    let socket = out.join("ctl.sock");
    let silent: Vec<_> = (0..64).map(|_| std::os::unix::net::UnixStream::connect(&socket).unwrap()).collect();
    let done = std::process::Command::new(binary("orchestrator")).arg("ctl").arg(&out).arg("hold").output().unwrap();
    let said = String::from_utf8_lossy(&done.stdout);
    assert!(done.status.success() && said.starts_with("ok: hold"), "{said}{}", String::from_utf8_lossy(&done.stderr));
    drop((stalled, silent, late));
    run.signal(nix::sys::signal::Signal::SIGTERM);
    run.wait(WATCHDOG);
    assert!(dir.shm_left().is_empty(), "{:?}", dir.shm_left());
}
