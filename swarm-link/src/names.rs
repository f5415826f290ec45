//! Service names of the tick protocol.

/// What every service of one node's own begins with.
pub const NODE_PREFIX: &str = "node/";
/// World to buoy `id`: `SensorFrame`s.
pub fn sensors(node: &str) -> String {
    format!("{NODE_PREFIX}{node}/sensors")
}
/// Buoy `id` to world: `ActuatorFrame`s.
pub fn actuators(node: &str) -> String {
    format!("{NODE_PREFIX}{node}/actuators")
}
/// World wakes a node for its tick.
pub fn wake(node: &str) -> String {
    format!("{NODE_PREFIX}{node}/wake")
}
/// Nodes (event id = their index), the radio emulator and the orchestrator wake the world.
pub const WORLD_WAKE: &str = "world/wake";
/// World wakes the radio emulator once a tick is closed.
pub const RADIO_WAKE: &str = "radio/wake";
/// World's `WorldFrame`s.
pub const WORLD_FRAMES: &str = "world/frames";
/// Radio emulator's `RadioFrame`s.
pub const RADIO_FRAMES: &str = "radio/frames";
/// Orchestrator's `Control` messages to the world.
pub const CONTROL: &str = "world/control";
/// What every service of one remote host's bridge begins with.
pub const HOST_PREFIX: &str = "host/";
/// World to a remote host's bridge: `HostSensors`, once a tick.
pub fn host_sensors(host: &str) -> String {
    format!("{HOST_PREFIX}{host}/sensors")
}
/// World wakes a remote host's bridge.
pub fn host_wake(host: &str) -> String {
    format!("{HOST_PREFIX}{host}/wake")
}
