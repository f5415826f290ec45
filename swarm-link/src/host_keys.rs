//! zenoh key expressions of the host daemons' control plane and the bridge (`orchestrator
//! host`), on the orchestrator's own router: every key of a host begins with `bst/host/<name>/`.

/// Host to orchestrator: `HostReport`s.
pub fn reports(host: &str) -> String {
    format!("bst/host/{host}/report")
}
/// Every host's reports, for the orchestrator's subscription.
pub const ALL_REPORTS: &str = "bst/host/*/report";
/// Orchestrator to host: `HostOrder`s.
pub fn orders(host: &str) -> String {
    format!("bst/host/{host}/order")
}
/// Orchestrator to host, once a tick: `HostSensors`.
pub fn sensors(host: &str) -> String {
    format!("bst/host/{host}/sensors")
}
/// Host to orchestrator: `HostAnswers`.
pub fn answers(host: &str) -> String {
    format!("bst/host/{host}/answers")
}
/// A host's liveliness token: it goes when the host's session does.
pub fn alive(host: &str) -> String {
    format!("bst/host/{host}/alive")
}
pub const ALL_ALIVE: &str = "bst/host/*/alive";
/// The orchestrator's liveliness token while it runs `run`.
pub fn run_alive(run: &str) -> String {
    format!("bst/run/{run}/alive")
}
/// The host's name in one of its keys.
pub fn host_of(key: &str) -> Option<&str> {
    key.strip_prefix("bst/host/")?.split('/').next().filter(|h| !h.is_empty())
}
/// A host's name: what may appear in a key and a file name.
pub fn valid_name(name: &str) -> bool {
    !name.is_empty() && name.len() <= 64 && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
}
