//! What the recording makes of each buoy's share of a tick, and of the whole scene: the buoys'
//! own channels, `/scene` for the 3D panel.

use foxglove::messages::{Color, LinePrimitive, Point3, Pose, Quaternion, SceneEntity, SceneUpdate, SpherePrimitive, Timestamp, Vector3};
use swarm_core::wire::{SimNanos, WorldFrame, secs};

use crate::record::{self, Event};
use crate::recorder::{BuoyTopic, Recorder};

impl Recorder {
    /// One buoy's share of a world frame: its topics, what it said it dropped, its figures for
    /// the summary, an empty battery.
    pub(super) fn buoy(&mut self, b: &swarm_core::wire::BuoyTick, t: SimNanos) -> anyhow::Result<()> {
        let id = b.id as usize;
        let node = self.buoys[id].node.clone();
        let detailed = self.detailed();
        if let Some(s) = b.sensors.as_ref().filter(|_| detailed) {
            let gps = s.gps.map(|g| record::Gps { lat_deg: g.position.lat_deg, lon_deg: g.position.lon_deg, quality: format!("{:?}", g.quality) });
            self.write_buoy(id, BuoyTopic::Sensors, t, &record::Sensors { gps, heading_rad: s.heading_rad, battery: s.battery_fraction })?;
        }
        if let Some(a) = &b.actuators {
            if detailed {
                let m = &a.telemetry;
                let telemetry = record::Telemetry {
                    estimate_m: m.estimate_m.map(Vec::from).unwrap_or_default(),
                    desired_velocity_mps: m.desired_velocity_mps.to_vec(),
                    neighbours: m.neighbours,
                    neighbours_heard: m.neighbours_heard,
                    beacons_received: m.beacons_received,
                    mission_seq: m.mission_seq,
                    rejected: m.rejected.by_reason().filter(|(_, n)| *n > 0).map(|(why, count)| record::Count { reason: why.name().into(), count }).collect(),
                };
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

    /// `/scene`: the buoys every tick (entity `buoys`); the target area (entity `area`, which
    /// Foxglove keeps until it is replaced) only when some point of its boundary has moved by
    /// more than `AREA_REDRAW_M`.
    pub(super) fn scene(&mut self, frame: &WorldFrame) -> anyhow::Result<()> {
        const AREA_REDRAW_M: f64 = 0.05;
        let t = frame.t_ns;
        let timestamp = Some(Timestamp::new((t / 1_000_000_000) as u32, (t % 1_000_000_000) as u32));
        let color = |r, g, b| Some(Color { r, g, b, a: 1.0 });
        let flat = |x, y| Some(Vector3 { x, y, z: 0.0 });
        let spheres = frame
            .buoys
            .iter()
            .map(|b| SpherePrimitive {
                pose: Some(Pose {
                    position: flat(b.truth.position_m[0], b.truth.position_m[1]),
                    orientation: Some(Quaternion { x: 0.0, y: 0.0, z: (b.truth.heading_rad / 2.0).sin(), w: (b.truth.heading_rad / 2.0).cos() }),
                }),
                size: Some(Vector3 { x: 1.0, y: 1.0, z: 1.0 }),
                color: match (b.alive, self.buoys[b.id as usize].class.as_str()) {
                    (false, _) => color(0.5, 0.5, 0.5),
                    (true, "v2") => color(0.85, 0.15, 0.15),
                    _ => color(0.1, 0.1, 0.1),
                },
            })
            .collect();
        let mut entities = vec![SceneEntity { timestamp, frame_id: "map".into(), id: "buoys".into(), spheres, ..Default::default() }];
        let ring = self.area_at(t).boundary(180);
        let moved = ring.len() != self.drawn_area.len() || ring.iter().zip(&self.drawn_area).any(|(a, b)| (a - b).norm() > AREA_REDRAW_M);
        if moved {
            // A closed line strip: the boundary, then its first point again.
            let points = ring.iter().chain(ring.first()).map(|p| Point3 { x: p.x, y: p.y, z: 0.0 }).collect();
            let line = LinePrimitive {
                pose: Some(Pose { position: flat(0.0, 0.0), orientation: Some(Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 }) }),
                thickness: 0.3,
                points,
                color: color(0.1, 0.4, 0.9),
                ..Default::default()
            };
            entities.push(SceneEntity { timestamp, frame_id: "map".into(), id: "area".into(), lines: vec![line], ..Default::default() });
            if let Some(live) = &mut self.live {
                live.area(&ring);
            }
            self.drawn_area = ring;
        }
        if let Some(water) = self.shore.take() {
            let lines = water
                .bodies()
                .iter()
                .flat_map(|b| std::iter::once(&b.outline_m).chain(&b.islands_m))
                .map(|ring| LinePrimitive {
                    pose: Some(Pose { position: flat(0.0, 0.0), orientation: Some(Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 }) }),
                    thickness: 0.5,
                    points: ring.iter().map(|p| Point3 { x: p[0], y: p[1], z: 0.0 }).collect(),
                    color: color(0.45, 0.3, 0.1),
                    ..Default::default()
                })
                .collect();
            entities.push(SceneEntity { timestamp, frame_id: "map".into(), id: "shore".into(), lines, ..Default::default() });
        }
        self.write("/scene", t, &SceneUpdate { deletions: vec![], entities })
    }
}
