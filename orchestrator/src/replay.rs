//! The ideal model (first-order kinematics) under the information an emulated run gives its
//! agents: the same start, the mission from the tick the radio delivers it, and each neighbour
//! known only through its beacons, on the agents' own beacon schedule and the radio's latency.
//! With GPS noise off, unlimited range and no loss, an emulated run should follow this closely;
//! what is left is the hulls' dynamics (see `docs/tick-protocol.md`, "Differential test").

use buoy_behaviour::buoy::beacon_phase_s;
use buoy_behaviour::control::{ControlParams, control};
use swarm_core::Vec2;
use swarm_core::wire::{nanos, secs};

use crate::plan::fleet::{fleet, missions};
use swarm_scenario::Loaded;

/// Positions of every buoy at every tick, `[tick][buoy]`, from tick 0 to the scenario's end (or
/// `until_s`).
pub fn ideal_trajectories(scenario: &Loaded, seed: u64, until_s: Option<f64>) -> anyhow::Result<Vec<Vec<Vec2>>> {
    let run = scenario.run_section()?;
    let agent = &scenario.scenario.agent;
    let tick_s = 1.0 / run.tick_hz;
    let tick_ns = nanos(tick_s);
    let duration_s = until_s.map_or(run.duration_s, |u| u.min(run.duration_s));
    let last_tick = (duration_s / tick_s).round() as u64;
    // The simple link model delivers `latency_s` after the tick, and never before the next one.
    let latency_ticks = ((scenario.scenario.radio.latency_s / tick_s - 1e-9).ceil() as u64).max(1);
    let (buoys, speeds) = fleet(scenario, seed);
    let mission = missions(scenario)?.remove(0);
    let n = buoys.len();
    let beacon_period_ns = nanos(1.0 / agent.beacon_hz);
    let expiry_ns = nanos(agent.neighbour_expiry_s);
    let mut next_beacon_ns: Vec<u64> = buoys.iter().map(|b| nanos(beacon_phase_s(b.id, 1.0 / agent.beacon_hz))).collect();
    // Beacons in flight: (delivery tick, sender, position, send time).
    let mut in_flight: Vec<(u64, usize, Vec2, u64)> = Vec::new();
    // What every agent knows of each other (the same for all: no loss, unlimited range).
    let mut known: Vec<Option<(Vec2, u64)>> = vec![None; n];
    let mut positions: Vec<Vec2> = buoys.iter().map(|b| Vec2::from(b.start_m)).collect();
    let mut out = Vec::with_capacity(last_tick as usize + 1);
    let mission_from_tick = latency_ticks;
    for tick in 0..=last_tick {
        let now = tick * tick_ns;
        out.push(positions.clone());
        in_flight.retain(|(due, sender, p, sent)| {
            if *due == tick {
                known[*sender] = Some((*p, *sent));
                false
            } else {
                true
            }
        });
        for k in known.iter_mut() {
            if k.is_some_and(|(_, sent)| now.saturating_sub(sent) > expiry_ns) {
                *k = None;
            }
        }
        let mut velocities = vec![Vec2::zeros(); n];
        if tick >= mission_from_tick && now >= mission.start_ns {
            let area = mission.target.at(secs(now - mission.start_ns));
            let params = ControlParams::paper(area.surface_m2(), mission.swarm_size as usize, mission.speed_rule);
            for i in 0..n {
                let others = known.iter().enumerate().filter(|(j, _)| *j != i).filter_map(|(_, k)| k.map(|(p, _)| p));
                velocities[i] = control(&area, positions[i], others, speeds[i], &params);
            }
        }
        for i in 0..n {
            if now >= next_beacon_ns[i] {
                next_beacon_ns[i] += beacon_period_ns;
                in_flight.push((tick + latency_ticks, i, positions[i], now));
            }
        }
        for (p, v) in positions.iter_mut().zip(&velocities) {
            *p += tick_s * v;
        }
    }
    Ok(out)
}
