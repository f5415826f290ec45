//! What the recording makes of each buoy's share of a tick: the buoys' own channels, what each
//! said it dropped, the summary's figures.

use swarm_core::wire::{SimNanos, secs};

use crate::{BuoyTopic, Recorder};
use swarm_record::{self as record, Event};

impl Recorder {
    /// One buoy's share of a world frame: its topics, what it said it dropped, its figures for
    /// the summary, an empty battery.
    pub(super) fn buoy(&mut self, b: &swarm_core::wire::BuoyTick, t: SimNanos) -> anyhow::Result<()> {
        let id = b.id as usize;
        let node = self.buoys[id].node.clone();
        // A buoy's channels at the detail ticks (`run.detail_hz`). Its sensors at every GPS fix,
        // so that no fix goes unrecorded, and at a detail tick only if none were written for a
        // detail period: a 5 Hz receiver out of phase with the detail ticks would otherwise
        // write them twice as often, a fifth of the file's messages and their index entries.
        let detailed = self.detail_due;
        let stale = self.sensors_written_ns[id].is_none_or(|at| t.saturating_sub(at) + 1 >= self.detail_every_ns);
        if let Some(s) = b.sensors.as_ref().filter(|s| self.detailed() && (s.gps.is_some() || (detailed && stale))) {
            self.sensors_written_ns[id] = Some(t);
            let gps = s.gps.as_ref().map(record::Gps::of);
            self.write_buoy(id, BuoyTopic::Sensors, t, &record::Sensors { gps, heading_rad: s.heading_rad, battery: s.battery_fraction })?;
        }
        if let Some(a) = &b.actuators {
            if detailed {
                let telemetry = record::Telemetry::of(&a.telemetry);
                self.write_buoy(id, BuoyTopic::Thrusters, t, &record::Thrusters { commands: a.thrusters.to_vec() })?;
                if self.telemetry {
                    self.write_buoy(id, BuoyTopic::Telemetry, t, &telemetry)?;
                }
            }
            self.cpu_agents[b.id as usize].see(a.tick, a.telemetry.cpu_ns);
            if self.telemetry {
                let now = a.telemetry.rejected;
                let before = std::mem::replace(&mut self.rejected_by_buoy[b.id as usize], now);
                for ((why, n), (_, m)) in now.by_reason().zip(before.by_reason()).filter(|((_, n), (_, m))| n > m) {
                    self.rejected.add(|r| &mut r.by_buoy, &node, why.name(), n - m);
                    let event = Event { event: "rejected".into(), node: Some(node.clone()), reason: Some(why.name().into()), count: Some(n - m), ..Default::default() };
                    self.event(t, event)?;
                }
                let stats = &mut self.buoys[b.id as usize];
                stats.beacons_received = Some(a.telemetry.beacons_received);
                stats.neighbours_heard = Some(a.telemetry.neighbours_heard);
                stats.mission_seq = a.telemetry.mission_seq;
            }
        }
        let d = &b.disturbance;
        if detailed {
            let disturbance = record::Disturbance {
                wind_mps: d.wind_mps.to_vec(),
                current_mps: d.current_mps.to_vec(),
                gps_error_m: d.gps_error_m.map(Vec::from).unwrap_or_default(),
                gps_outage: d.gps_outage,
                battery_fraction: d.battery_fraction,
                battery_empty: d.battery_empty,
                grounded: d.grounded,
            };
            self.write_buoy(id, BuoyTopic::Disturbance, t, &disturbance)?;
        }
        if d.battery_empty && !self.battery_empty[b.id as usize] {
            self.battery_empty[b.id as usize] = true;
            self.event(t, Event { event: "battery_empty".into(), node: Some(node.clone()), ..Default::default() })?;
        }
        if d.grounded && self.buoys[b.id as usize].grounded_s.is_none() {
            self.buoys[b.id as usize].grounded_s = Some(secs(t));
            self.event(t, Event { event: "grounded".into(), node: Some(node), ..Default::default() })?;
        }
        let stats = &mut self.buoys[b.id as usize];
        stats.final_position_m = b.truth.position_m;
        stats.battery_fraction_end = d.battery_fraction;
        stats.battery_empty |= d.battery_empty;
        Ok(())
    }
}
