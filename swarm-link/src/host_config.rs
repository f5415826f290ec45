//! zenoh session configurations of the host daemons' control plane.

use std::time::Duration;

use crate::host_keys;

/// How long the router and a host keep a silent session: zenoh's own default, written here
/// because the host-loss detection rests on it (a host paused or cut off longer is lost).
pub const LEASE: Duration = Duration::from_secs(10);

/// The orchestrator's router for its hosts: listens on `endpoint` (TCP), no scouting. Every
/// session logs in as one of `hosts` with the run's key (`dictionary_file`: `name:key` lines),
/// and the router's access control confines each host to its own keys: it may put only its
/// reports and answers, hear only its orders and sensor frames, hold only its own liveliness
/// token, and learn only of the run's token and of the orchestrator's subscriptions to it.
pub fn orchestrator(endpoint: &str, dictionary_file: &str, hosts: &[String]) -> String {
    let rule = |id: String, message: &str, flow: &str, keys: Vec<String>| serde_json::json!({ "id": id, "messages": [message], "flows": [flow], "permission": "allow", "key_exprs": keys });
    let mut rules = Vec::new();
    let mut policies = Vec::new();
    for h in hosts {
        let ids: Vec<String> = ["up", "down", "listen", "hear", "token", "run", "routes", "watch"].iter().map(|r| format!("{r}-{h}")).collect();
        rules.push(rule(ids[0].clone(), "put", "ingress", vec![host_keys::reports(h), host_keys::answers(h)]));
        rules.push(rule(ids[1].clone(), "put", "egress", vec![host_keys::orders(h), host_keys::sensors(h)]));
        rules.push(rule(ids[2].clone(), "declare_subscriber", "ingress", vec![host_keys::orders(h), host_keys::sensors(h)]));
        rules.push(rule(ids[3].clone(), "declare_subscriber", "egress", vec![host_keys::ALL_REPORTS.to_owned(), host_keys::answers(h)]));
        rules.push(rule(ids[4].clone(), "liveliness_token", "ingress", vec![host_keys::alive(h)]));
        rules.push(rule(ids[5].clone(), "liveliness_token", "egress", vec![host_keys::run_alive("*")]));
        rules.push(rule(ids[6].clone(), "declare_liveliness_subscriber", "ingress", vec![host_keys::run_alive("*")]));
        rules.push(rule(ids[7].clone(), "declare_liveliness_subscriber", "egress", vec![host_keys::ALL_ALIVE.to_owned()]));
        rules.push(rule(format!("ask-{h}"), "liveliness_query", "ingress", vec![host_keys::run_alive("*")]));
        rules.push(rule(format!("answer-{h}"), "reply", "egress", vec![host_keys::run_alive("*")]));
        // Whether another daemon holds its name already, asked before it declares its own token.
        rules.push(rule(format!("ask-self-{h}"), "liveliness_query", "ingress", vec![host_keys::alive(h)]));
        rules.push(rule(format!("answer-self-{h}"), "reply", "egress", vec![host_keys::alive(h)]));
        rules.push(rule(format!("see-self-{h}"), "liveliness_token", "egress", vec![host_keys::alive(h)]));
        let mut all = ids;
        all.extend([format!("ask-{h}"), format!("answer-{h}"), format!("ask-self-{h}"), format!("answer-self-{h}"), format!("see-self-{h}")]);
        policies.push(serde_json::json!({ "rules": all, "subjects": [h] }));
    }
    let subjects: Vec<serde_json::Value> = hosts.iter().map(|h| serde_json::json!({ "id": h, "usernames": [h] })).collect();
    let transport = serde_json::json!({ "auth": { "usrpwd": { "dictionary_file": dictionary_file } }, "link": crate::zenoh_config::link_for(LEASE) });
    crate::zenoh_config::locked_router(serde_json::json!([endpoint]), transport, serde_json::json!(rules), subjects, policies)
}

/// A host daemon's session: a client of the orchestrator's router at `endpoint`, logged in as
/// `name` with `key`, trying to connect for ever (the host is started before the run) and to
/// reconnect when it loses it.
pub fn host(endpoint: &str, name: &str, key: &str) -> String {
    serde_json::json!({
        "mode": "client",
        "connect": { "endpoints": [endpoint], "timeout_ms": -1, "exit_on_failure": false, "retry": { "period_init_ms": 250, "period_max_ms": 1000 } },
        "scouting": { "multicast": { "enabled": false }, "gossip": { "enabled": false } },
        "timestamping": { "enabled": false },
        "transport": { "auth": { "usrpwd": { "user": name, "password": key } }, "link": crate::zenoh_config::link_for(LEASE) },
    })
    .to_string()
}
