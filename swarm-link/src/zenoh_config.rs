//! zenoh session configurations, as JSON5 text.

/// The radio emulator's router: listens only on `endpoint`, no scouting, no gossip; every
/// session must log in with a name and password from `dictionary_file` (`name:password` lines).
/// Each radio node `(name, key)` of `nodes` may put only on its own outgoing key, `emu/<name>/<key>`,
/// and subscribe only to its own deliveries, `emu/<name>/**`: it can neither speak in another
/// node's name nor hear another node's deliveries, and a second session with its log-in can
/// reach its own node only on the key that node itself sends on (which the node never counts
/// as a delivery). The emulator's own session is inside the router and not subject to the rules.
/// `endpoints`: every endpoint it listens on (its unix socket, and TCP for remote hosts'
/// agents, under the same rules).
pub fn router(endpoints: &[String], dictionary_file: &str, nodes: &[(String, String)], grace_s: f64) -> String {
    let rule = |id: String, message: &str, flow: &str, key: String| {
        serde_json::json!({ "id": id, "messages": [message], "flows": [flow], "permission": "allow", "key_exprs": [key] })
    };
    let mut rules: Vec<serde_json::Value> = Vec::new();
    for (n, key) in nodes {
        rules.push(rule(format!("up-{n}"), "put", "ingress", format!("emu/{n}/{key}")));
        rules.push(rule(format!("down-{n}"), "put", "egress", format!("emu/{n}/**")));
        rules.push(rule(format!("listen-{n}"), "declare_subscriber", "ingress", format!("emu/{n}/**")));
    }
    // Every node learns of the emulator's subscription, without which its session would not
    // send at all; it learns no other node's.
    rules.push(rule("emulator-subscription".into(), "declare_subscriber", "egress", "emu/*/swarm/**".into()));
    let subjects: Vec<serde_json::Value> = nodes.iter().map(|(n, _)| serde_json::json!({ "id": n, "usernames": [n] })).collect();
    let policies: Vec<serde_json::Value> = nodes
        .iter()
        .map(|(n, _)| serde_json::json!({ "rules": [format!("up-{n}"), format!("down-{n}"), format!("listen-{n}"), "emulator-subscription"], "subjects": [n] }))
        .collect();
    serde_json::json!({
        "mode": "router",
        "listen": { "endpoints": endpoints },
        "connect": { "endpoints": [] },
        "scouting": { "multicast": { "enabled": false }, "gossip": { "enabled": false } },
        "timestamping": { "enabled": false },
        // zenoh admits 1,000 sessions by default: with a thousand buoys and the ground
        // station, the last to connect was refused (`INVALID`) until it gave up. Not raised:
        // the 100 links zenoh accepts at once. With room for every buoy at once, a thousand
        // handshakes at a time on the router's one thread left 270 to 630 of the buoys
        // never receiving a delivery (each run of three), failed at the first tick that
        // delivered to them; the cause inside zenoh was not found.
        "transport": {
            "unicast": { "max_sessions": nodes.len() + 16 },
            "auth": { "usrpwd": { "dictionary_file": dictionary_file } },
            "link": link_for(lease(grace_s)),
        },
        "access_control": {
            "enabled": true,
            "default_permission": "deny",
            "rules": rules,
            "subjects": subjects,
            "policies": policies,
        },
    })
    .to_string()
}

/// zenoh's runtime for a process with one session of modest traffic (a buoy's radio, the
/// radio emulator): every one of zenoh's runtimes handed over to a single worker thread,
/// instead of six threads that wake one another for each message. Measured at 100 buoys
/// (`orchestrator bench run`), it cut each agent's CPU per tick from 119 to 94 us.
pub const SMALL_RUNTIME: &str = "(rx: (handover: app), acc: (handover: app), tx: (handover: app), net: (handover: app), app: (worker_threads: 1))";

/// Sets [`SMALL_RUNTIME`] unless `ZENOH_RUNTIME` is already set. Call it first thing in
/// `main`, before the process has any other thread.
pub fn use_small_runtime() {
    if std::env::var_os("ZENOH_RUNTIME").is_none() {
        // SAFETY: called before any other thread exists (the caller's contract), so nothing
        // reads the environment concurrently.
        unsafe { std::env::set_var("ZENOH_RUNTIME", SMALL_RUNTIME) };
    }
}

/// A radio node's session in emulation: a client of the radio emulator only, inside its own
/// namespace `emu/<node>`, logged in as `node`, so that the emulator is the only path to any
/// other node and the router knows who is speaking.
/// It keeps trying to connect for `connect_s` (the run's start-up time: a thousand agents
/// starting at once queue at the router for tens of seconds on two cores).
pub fn emulated_node(endpoint: &str, node: &str, password: &str, connect_s: f64, grace_s: f64) -> String {
    serde_json::json!({
        "mode": "client",
        "namespace": format!("emu/{node}"),
        "connect": { "endpoints": [endpoint], "timeout_ms": (connect_s * 1e3).round() as u64, "exit_on_failure": true },
        "scouting": { "multicast": { "enabled": false }, "gossip": { "enabled": false } },
        "timestamping": { "enabled": false },
        "transport": { "auth": { "usrpwd": { "user": node, "password": password } }, "link": link_for(lease(grace_s)) },
    })
    .to_string()
}

/// How long the emulator's router and a radio node keep a silent session, for a run whose grace
/// period is `grace_s`: well beyond it, so that a process paused for less than the grace period
/// (which the run rides out) does not lose its session, and with it the messages in flight.
/// zenoh's default, 10 s, is the default grace itself: a radio emulator paused for 9 s lost the
/// ground station's session in one try of three.
pub fn lease(grace_s: f64) -> std::time::Duration {
    std::time::Duration::from_secs_f64((3.0 * grace_s + 10.0).max(30.0))
}

/// zenoh's `transport.link` settings for a session that keeps a silent peer for `lease`.
pub(crate) fn link_for(lease: std::time::Duration) -> serde_json::Value {
    serde_json::json!({ "tx": { "lease": lease.as_millis() as u64, "keep_alive": 4 } })
}
