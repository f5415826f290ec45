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
/// `startup_s`: the run's start-up time, within which every handshake must be let finish (see
/// [`handshake_ms`]).
pub fn router(endpoints: &[String], dictionary_file: &str, nodes: &[(String, String)], grace_s: f64, startup_s: f64) -> String {
    let rule = |id: String, message: &str, flow: &str, key: String| serde_json::json!({ "id": id, "messages": [message], "flows": [flow], "permission": "allow", "key_exprs": [key] });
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
    let policies: Vec<serde_json::Value> =
        nodes.iter().map(|(n, _)| serde_json::json!({ "rules": [format!("up-{n}"), format!("down-{n}"), format!("listen-{n}"), "emulator-subscription"], "subjects": [n] })).collect();
    let transport = serde_json::json!({
        // zenoh admits 1,000 sessions by default: with a thousand buoys and the ground
        // station, the last to connect was refused (`INVALID`) until it gave up. Not raised:
        // the 100 links zenoh accepts at once. With room for every buoy at once, a thousand
        // handshakes at a time on the router's one thread left 270 to 630 of the buoys
        // never receiving a delivery (each run of three), failed at the first tick that
        // delivered to them: each handshake took longer than `accept_timeout`, the cause
        // (`handshake_ms`).
        "unicast": { "max_sessions": nodes.len() + 16, "accept_timeout": handshake_ms(startup_s) },
        "auth": { "usrpwd": { "dictionary_file": dictionary_file } },
        "link": link_for(lease(grace_s)),
    });
    locked_router(serde_json::json!(endpoints), transport, serde_json::json!(rules), subjects, policies)
}

/// A router of the testbed's: listening on `endpoints` only, never scouting, its `transport`
/// as given, and nothing admitted but what the access-control `rules` allow their `subjects`
/// (by `policies`). The radio emulator's and the hosts' routers are both this.
pub fn locked_router(endpoints: serde_json::Value, transport: serde_json::Value, rules: serde_json::Value, subjects: Vec<serde_json::Value>, policies: Vec<serde_json::Value>) -> String {
    serde_json::json!({
        "mode": "router",
        "listen": { "endpoints": endpoints },
        "connect": { "endpoints": [] },
        "scouting": { "multicast": { "enabled": false }, "gossip": { "enabled": false } },
        "timestamping": { "enabled": false },
        "transport": transport,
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

/// How long, in ms, zenoh may take over one session's handshake, on the router's side
/// (`accept_timeout`) and the node's (`open_timeout`): the run's whole start-up time, instead of
/// zenoh's 10 s. zenoh 1.10.2 runs a handshake under a timeout that cancels it at whatever
/// `.await` it has reached (`TransportManager::handle_new_link_unicast`, and `open_transport_unicast`
/// for the node). Cancelled after the transport has been registered and its sending started but
/// before its reading starts (`init_new_transport_unicast`: `start_tx()`, then an `.await` on
/// `notify_new_link_unicast`, then `start_rx()`), the session is left half open for good: the
/// router sends it keep-alives, so it looks connected to the node, and never reads what it
/// sends, so the node's subscription never reaches the router. That was the 1,000-buoy
/// "never subscribed" agents: on a loaded machine, with a thousand handshakes queued 100 at a
/// time, some took more than 10 s. Shrinking the router's timeout to 20 ms made 100 buoys fail
/// the same way on an idle machine. A handshake that outlasts the start-up time fails the run
/// anyway, so none is cut short before it would.
pub fn handshake_ms(startup_s: f64) -> u64 {
    (startup_s.max(10.0) * 1e3).round() as u64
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
        "transport": {
            "unicast": { "open_timeout": handshake_ms(connect_s) },
            "auth": { "usrpwd": { "user": node, "password": password } },
            "link": link_for(lease(grace_s)),
        },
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

#[cfg(test)]
mod tests {
    use super::*;

    fn field(text: &str, path: &[&str]) -> serde_json::Value {
        let mut v: serde_json::Value = serde_json::from_str(text).expect("JSON");
        for p in path {
            v = v[*p].take();
        }
        v
    }

    /// Neither side of a handshake cuts it short within the start-up time (`handshake_ms`): a
    /// thousand buoys' start-up on a loaded machine took more than zenoh's 10 s for some.
    #[test]
    fn a_handshake_may_take_the_whole_start_up_time() {
        assert_eq!(handshake_ms(120.0), 120_000);
        assert_eq!(handshake_ms(2.5), 10_000, "never below zenoh's own default");
        let node = emulated_node("unixsock-stream//tmp/r.sock", "b3", "pw", 95.0, 10.0);
        assert_eq!(field(&node, &["transport", "unicast", "open_timeout"]), 95_000);
        assert_eq!(field(&node, &["connect", "timeout_ms"]), 95_000);
        let router = router(&["unixsock-stream//tmp/r.sock".to_owned()], "/tmp/c.txt", &[("b3".to_owned(), "swarm/beacon".to_owned())], 10.0, 95.0);
        assert_eq!(field(&router, &["transport", "unicast", "accept_timeout"]), 95_000);
        assert_eq!(field(&router, &["transport", "unicast", "max_sessions"]), 17);
    }
}
