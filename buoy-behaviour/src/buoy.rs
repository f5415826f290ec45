//! The buoy's behaviour, one cycle at a time, free of any transport: what it does with a cycle's
//! sensor readings and radio messages. The binary feeds it from its hardware and radio; tests feed
//! it directly.

use std::collections::{BTreeMap, BTreeSet};

use swarm_core::rejection::{Rejection, Rejections};
use swarm_core::wire::{Beacon, BuoyClass, GpsFix, Mission, MissionMode, SimNanos, Telemetry, secs};
use swarm_core::{LatLon, LocalFrame, Vec2};

use crate::control::{ControlParams, control};
use crate::thrust::{HullCalibration, SpeedController};

/// The parts of the configuration the behaviour needs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BuoyParams {
    pub id: u32,
    pub class: BuoyClass,
    pub max_speed_mps: f64,
    pub control_period_s: f64,
    pub beacon_period_s: f64,
    pub neighbour_expiry_s: f64,
    /// A mission issued longer ago than this is stale.
    pub mission_max_age_s: f64,
    pub hull: HullCalibration,
}

/// One cycle's inputs from the hardware.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleInput {
    pub t_ns: SimNanos,
    pub gps: Option<GpsFix>,
    pub heading_rad: Option<f64>,
}

/// A radio message, decoded.
#[derive(Debug, Clone, PartialEq)]
pub enum Incoming {
    Beacon(Beacon),
    Mission(Mission),
}

impl Incoming {
    /// Messages due at one cycle are processed in this order, never in arrival order.
    pub fn order_key(&self) -> (u8, u32, u64) {
        match self {
            Incoming::Mission(m) => (0, 0, m.seq),
            Incoming::Beacon(b) => (1, b.id, b.seq),
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct CycleOutput {
    pub thrusters: [f64; 3],
    pub beacon: Option<Beacon>,
    pub telemetry: Telemetry,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Neighbour {
    position: LatLon,
    /// `position` in the mission's frame, converted once when heard (or when the mission's
    /// datum changes) rather than at every control step.
    local: Option<Vec2>,
    sent_ns: SimNanos,
}

/// Position and velocity from GPS fixes alone: the newest fix, and its Doppler velocity, carried
/// forward (dead reckoning) while no new fix comes, for up to `MAX_DEAD_RECKONING_S`.
#[derive(Debug, Clone, Default)]
struct Estimator {
    frame: Option<LocalFrame>,
    last: Option<(SimNanos, Vec2)>,
    velocity: Vec2,
}

const MAX_DEAD_RECKONING_S: f64 = 30.0;
/// A Doppler velocity older than this is not acted on (the speed controller falls back to
/// feed-forward).
pub const MAX_VELOCITY_AGE_S: f64 = 1.0;

impl Estimator {
    fn update(&mut self, fix: &GpsFix) {
        let frame = *self.frame.get_or_insert(LocalFrame::new(fix.position));
        self.last = Some((fix.t_ns, frame.to_local(fix.position)));
        self.velocity = Vec2::from(fix.velocity_mps);
    }

    /// The position estimate at `now`, if any.
    fn position(&self, now: SimNanos) -> Option<LatLon> {
        let (t, p) = self.last?;
        // Ages compare in whole nanoseconds: 30 s is 30 s, not 30.000000000000004.
        let age_ns = now.saturating_sub(t);
        (age_ns <= swarm_core::wire::nanos(MAX_DEAD_RECKONING_S)).then(|| self.frame.expect("set with last").to_geodetic(p + secs(age_ns) * self.velocity))
    }

    /// The velocity estimate at `now`, if fresh enough to act on.
    fn velocity(&self, now: SimNanos) -> Option<Vec2> {
        let (t, _) = self.last?;
        (now.saturating_sub(t) <= swarm_core::wire::nanos(MAX_VELOCITY_AGE_S)).then_some(self.velocity)
    }
}

/// When in its beacon period buoy `id` sends: the swarm's beacons are spread over the period
/// (golden-ratio phases) instead of all going out at once.
pub fn beacon_phase_s(id: u32, period_s: f64) -> f64 {
    (id as f64 * 0.618_033_988_75).fract() * period_s
}

/// Hold and recall: the speed towards the point held is this gain times the distance, up to
/// `v0` (so a buoy slows as it arrives rather than overshooting), 1/s.
pub const HOMING_GAIN_PER_S: f64 = 0.25;

pub struct Buoy {
    params: BuoyParams,
    estimator: Estimator,
    /// Its launch point: the first GPS fix it had since it powered up.
    home: Option<LatLon>,
    /// Under a hold: where it was when the hold arrived (set at the first fix after).
    hold_at: Option<LatLon>,
    heading_rad: Option<f64>,
    neighbours: BTreeMap<u32, Neighbour>,
    mission: Option<Mission>,
    next_control_ns: SimNanos,
    next_beacon_ns: SimNanos,
    beacon_seq: u64,
    desired_velocity: Vec2,
    speed: SpeedController,
    last_cycle_ns: Option<SimNanos>,
    beacons_received: u64,
    heard: BTreeSet<u32>,
    /// The send time of the newest beacon accepted from each buoy: an older or equal one is a replay.
    newest_beacon_ns: BTreeMap<u32, SimNanos>,
    /// Messages dropped, by reason.
    rejected: Rejections,
}

impl Buoy {
    pub fn new(params: BuoyParams) -> Self {
        let phase = beacon_phase_s(params.id, params.beacon_period_s);
        Self {
            params,
            estimator: Estimator::default(),
            home: None,
            hold_at: None,
            heading_rad: None,
            neighbours: BTreeMap::new(),
            mission: None,
            next_control_ns: 0,
            next_beacon_ns: swarm_core::wire::nanos(phase),
            beacon_seq: 0,
            desired_velocity: Vec2::zeros(),
            speed: SpeedController::default(),
            last_cycle_ns: None,
            beacons_received: 0,
            heard: BTreeSet::new(),
            newest_beacon_ns: BTreeMap::new(),
            rejected: Rejections::default(),
        }
    }

    /// Counts a message dropped before it reached the behaviour (it failed its authenticator).
    pub fn reject(&mut self, why: Rejection) {
        self.rejected.count(why);
    }

    /// Messages dropped so far, by reason.
    pub fn rejected(&self) -> &Rejections {
        &self.rejected
    }

    /// Whether an authentic mission is one to act on: not stale, not older than the one in force,
    /// and not a copy already seen (a newer copy of the mission in force refreshes it).
    fn judge_mission(&self, m: &Mission, now: SimNanos) -> Result<bool, Rejection> {
        if now.saturating_sub(m.issued_ns) > swarm_core::wire::nanos(self.params.mission_max_age_s) {
            return Err(Rejection::Stale);
        }
        match &self.mission {
            Some(cur) if (m.seq, m.issued_ns) <= (cur.seq, cur.issued_ns) => Err(Rejection::Replayed),
            Some(cur) => Ok(m.seq > cur.seq),
            None => Ok(true),
        }
    }

    /// Whether an authentic beacon is news: newer than the last from its sender, and not stale.
    fn judge_beacon(&self, b: &Beacon, now: SimNanos) -> Result<(), Rejection> {
        if self.newest_beacon_ns.get(&b.id).is_some_and(|t| b.t_ns <= *t) {
            return Err(Rejection::Replayed);
        }
        if now.saturating_sub(b.t_ns) > swarm_core::wire::nanos(self.params.neighbour_expiry_s) {
            return Err(Rejection::Stale);
        }
        Ok(())
    }

    /// Ids of every buoy it has ever heard a beacon from.
    pub fn heard(&self) -> &BTreeSet<u32> {
        &self.heard
    }

    pub fn mission(&self) -> Option<&Mission> {
        self.mission.as_ref()
    }

    /// Its neighbours as it last heard them: id and beaconed position.
    pub fn neighbour_positions(&self) -> impl Iterator<Item = (u32, LatLon)> + '_ {
        self.neighbours.iter().map(|(id, n)| (*id, n.position))
    }

    pub fn cycle(&mut self, input: CycleInput, mut inbox: Vec<Incoming>) -> CycleOutput {
        let now = input.t_ns;
        inbox.sort_by_key(Incoming::order_key);
        for msg in inbox {
            self.take(msg, now);
        }
        if let Some(fix) = &input.gps {
            self.estimator.update(fix);
            self.home.get_or_insert(fix.position);
        }
        if input.heading_rad.is_some() {
            self.heading_rad = input.heading_rad;
        }
        let expiry_ns = swarm_core::wire::nanos(self.params.neighbour_expiry_s);
        self.neighbours.retain(|_, n| now.saturating_sub(n.sent_ns) <= expiry_ns);

        let active = self.mission.as_ref().is_some_and(|m| Self::acting(m, now));
        if now >= self.next_control_ns {
            self.next_control_ns = now + swarm_core::wire::nanos(self.params.control_period_s);
            self.desired_velocity = self.control(now).unwrap_or_else(Vec2::zeros);
        }
        let thrusters = match self.heading_rad {
            Some(h) if active => {
                let dt = self.last_cycle_ns.map_or(0.0, |t| secs(now.saturating_sub(t)));
                self.speed.commands(self.desired_velocity, self.estimator.velocity(now), h, &self.params.hull, dt)
            }
            _ => {
                self.speed.reset();
                [0.0; 3]
            }
        };
        self.last_cycle_ns = Some(now);
        let beacon = self.beacon_due(now);
        CycleOutput { thrusters, beacon, telemetry: self.telemetry(now) }
    }

    /// One message from the inbox: a mission judged and taken, or a neighbour's beacon.
    fn take(&mut self, msg: Incoming, now: SimNanos) {
        match msg {
            Incoming::Mission(m) => match self.judge_mission(&m, now) {
                Ok(true) => {
                    let frame = LocalFrame::new(m.origin);
                    for n in self.neighbours.values_mut() {
                        n.local = Some(frame.to_local(n.position));
                    }
                    // A new hold is held where the order finds the buoy, even if it was
                    // already holding elsewhere.
                    self.hold_at = None;
                    self.mission = Some(m);
                }
                // A newer copy of the mission in force: the same orders, freshly issued.
                Ok(false) => {
                    if let Some(cur) = &mut self.mission {
                        cur.issued_ns = m.issued_ns;
                    }
                }
                Err(why) => self.rejected.count(why),
            },
            // Its own beacon, heard back: another radio speaking in its name.
            Incoming::Beacon(b) if b.id == self.params.id => self.rejected.count(Rejection::NotAuthorised),
            Incoming::Beacon(b) => match self.judge_beacon(&b, now) {
                Ok(()) => {
                    self.beacons_received += 1;
                    self.heard.insert(b.id);
                    self.newest_beacon_ns.insert(b.id, b.t_ns);
                    let local = self.mission.as_ref().map(|m| LocalFrame::new(m.origin).to_local(b.position));
                    self.neighbours.insert(b.id, Neighbour { position: b.position, local, sent_ns: b.t_ns });
                }
                Err(why) => self.rejected.count(why),
            },
        }
    }

    /// Its beacon, when one is due and it knows where it is.
    fn beacon_due(&mut self, now: SimNanos) -> Option<Beacon> {
        if now < self.next_beacon_ns {
            return None;
        }
        self.next_beacon_ns += swarm_core::wire::nanos(self.params.beacon_period_s);
        let position = self.estimator.position(now)?;
        let beacon = Beacon { id: self.params.id, class: self.params.class, seq: self.beacon_seq, t_ns: now, position, velocity_mps: [self.estimator.velocity.x, self.estimator.velocity.y] };
        self.beacon_seq += 1;
        Some(beacon)
    }

    fn telemetry(&self, now: SimNanos) -> Telemetry {
        let estimate = match (&self.mission, self.estimator.position(now)) {
            (Some(m), Some(p)) => Some(LocalFrame::new(m.origin).to_local(p)),
            _ => None,
        };
        Telemetry {
            estimate_m: estimate.map(|p| [p.x, p.y]),
            desired_velocity_mps: [self.desired_velocity.x, self.desired_velocity.y],
            neighbours: self.neighbours.len() as u32,
            neighbours_heard: self.heard.len() as u32,
            beacons_received: self.beacons_received,
            mission_seq: self.mission.as_ref().map(|m| m.seq),
            rejected: self.rejected,
            cpu_ns: 0,
        }
    }

    /// Whether a mission has the buoy under way: covering from the mission's start, holding or
    /// returning at once.
    fn acting(m: &Mission, now: SimNanos) -> bool {
        match m.mode {
            MissionMode::Cover => now >= m.start_ns,
            MissionMode::Hold | MissionMode::Recall => true,
            MissionMode::Stop => false,
        }
    }

    /// The velocity the mission asks for, when there is one to act on and a position to act
    /// from: the control law's while covering, towards the point held otherwise.
    fn control(&mut self, now: SimNanos) -> Option<Vec2> {
        let mission = self.mission.as_ref().filter(|m| Self::acting(m, now))?;
        let fix = self.estimator.position(now)?;
        let frame = LocalFrame::new(mission.origin);
        let own = frame.to_local(fix);
        let v0 = self.params.max_speed_mps;
        let toward = |point: LatLon| {
            let offset = frame.to_local(point) - own;
            let d = offset.norm();
            if d < 1e-9 { Vec2::zeros() } else { offset / d * (HOMING_GAIN_PER_S * d).min(v0) }
        };
        match mission.mode {
            MissionMode::Cover => {
                let area = mission.target.at(secs(now - mission.start_ns));
                let params = ControlParams::paper(area.surface_m2(), mission.swarm_size as usize, mission.speed_rule);
                let others = self.neighbours.values().filter_map(|n| n.local);
                Some(control(&area, own, others, v0, &params))
            }
            MissionMode::Hold => Some(toward(*self.hold_at.get_or_insert(fix))),
            MissionMode::Recall => Some(toward(self.home.unwrap_or(fix))),
            MissionMode::Stop => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use swarm_core::wire::FixQuality;
    use swarm_core::{SpeedRule, TargetSpec};

    const ORIGIN: LatLon = LatLon { lat_deg: 1.34, lon_deg: 103.93 };

    fn params(id: u32) -> BuoyParams {
        BuoyParams {
            id,
            class: BuoyClass::V1,
            max_speed_mps: 0.5,
            control_period_s: 0.1,
            beacon_period_s: 1.0,
            neighbour_expiry_s: 3.0,
            mission_max_age_s: 60.0,
            hull: HullCalibration { effective_mass_kg: 10.0, max_thrust_n: 4.0, drag_linear_n_s_per_m: 1.0, drag_quadratic_n_s2_per_m2: 10.0, thrust_curve_exponent: 1.0 },
        }
    }

    fn input(t_s: f64, at: Vec2) -> CycleInput {
        let position = LocalFrame::new(ORIGIN).to_geodetic(at);
        let t_ns = swarm_core::wire::nanos(t_s);
        CycleInput { t_ns, gps: Some(GpsFix { position, quality: FixQuality::Fix3D, t_ns, velocity_mps: [0.0; 2] }), heading_rad: Some(0.0) }
    }

    fn mission() -> Mission {
        Mission {
            seq: 1,
            origin: ORIGIN,
            target: TargetSpec::Disk(swarm_core::Disk::new(10.0, [0.0, 0.0]).unwrap()),
            swarm_size: 4,
            speed_rule: SpeedRule::Capped,
            start_ns: 0,
            mode: swarm_core::wire::MissionMode::Cover,
            issued_ns: 0,
        }
    }

    #[test]
    fn holds_still_without_a_mission_and_heads_in_with_one() {
        let mut b = Buoy::new(params(0));
        let out = b.cycle(input(0.0, Vec2::new(40.0, 0.0)), vec![]);
        assert_eq!(out.thrusters, [0.0; 3]);
        let out = b.cycle(input(0.1, Vec2::new(40.0, 0.0)), vec![Incoming::Mission(mission())]);
        let v = Vec2::from(out.telemetry.desired_velocity_mps);
        assert!((v - Vec2::new(-0.5, 0.0)).norm() < 1e-6, "{v:?}");
        assert!(out.thrusters.iter().any(|c| c.abs() > 0.0));
    }

    #[test]
    fn beacons_fill_and_expire_the_neighbour_table() {
        let mut b = Buoy::new(params(0));
        let other = Beacon { id: 7, class: BuoyClass::V2, seq: 0, t_ns: 0, position: LocalFrame::new(ORIGIN).to_geodetic(Vec2::new(1.0, 0.0)), velocity_mps: [0.0; 2] };
        let out = b.cycle(input(0.0, Vec2::zeros()), vec![Incoming::Beacon(other.clone())]);
        assert_eq!(out.telemetry.neighbours, 1);
        assert_eq!(b.heard().iter().copied().collect::<Vec<_>>(), vec![7]);
        // Kept up to the 3 s expiry exactly, gone one cycle after; still counted as heard.
        let out = b.cycle(input(3.0, Vec2::zeros()), vec![]);
        assert_eq!(out.telemetry.neighbours, 1, "an entry as old as the expiry is kept");
        let out = b.cycle(input(3.1, Vec2::zeros()), vec![]);
        assert_eq!(out.telemetry.neighbours, 0, "entry older than the expiry must go");
        assert_eq!(out.telemetry.neighbours_heard, 1);
        // A fresh beacon brings it back, and it is what the control law sees: alone in a disk's
        // centre a buoy has no reason to move; with a neighbour 1 m east it is pushed west.
        let mut m = Buoy::new(params(0));
        let at = |t: f64| input(t, Vec2::zeros());
        m.cycle(at(0.0), vec![Incoming::Mission(mission())]);
        let alone = Vec2::from(m.cycle(at(0.1), vec![]).telemetry.desired_velocity_mps);
        assert!(alone.norm() < 1e-5, "{alone:?}");
        let beacon = |t: f64| Incoming::Beacon(Beacon { t_ns: swarm_core::wire::nanos(t), ..other.clone() });
        let pushed = m.cycle(at(0.2), vec![beacon(0.2)]).telemetry.desired_velocity_mps;
        assert!(pushed[0] < -0.1 && pushed[1].abs() < 1e-6, "{pushed:?}");
        // Once it expires the push goes with it.
        let after = Vec2::from(m.cycle(at(3.3), vec![]).telemetry.desired_velocity_mps);
        assert!(after.norm() < 1e-5, "{after:?}");
    }

    fn fix(t_s: f64, at: Vec2, velocity: Vec2) -> GpsFix {
        GpsFix { position: LocalFrame::new(ORIGIN).to_geodetic(at), quality: FixQuality::Fix3D, t_ns: swarm_core::wire::nanos(t_s), velocity_mps: [velocity.x, velocity.y] }
    }

    #[test]
    fn the_estimator_dead_reckons_for_30_s_and_trusts_velocity_for_1_s() {
        let mut e = Estimator::default();
        let t = swarm_core::wire::nanos;
        assert_eq!(e.position(t(0.0)), None);
        assert_eq!(e.velocity(t(0.0)), None);
        e.update(&fix(10.0, Vec2::new(5.0, -2.0), Vec2::new(0.5, 0.25)));
        let local = |p: LatLon| LocalFrame::new(ORIGIN).to_local(p);
        // Extrapolated along the Doppler velocity: 4 s later, 2 m east and 1 m north of the fix.
        let p = local(e.position(t(14.0)).unwrap());
        assert!((p - Vec2::new(7.0, -1.0)).norm() < 1e-6, "{p:?}");
        let p = local(e.position(t(40.0)).unwrap());
        assert!((p - Vec2::new(20.0, 5.5)).norm() < 1e-5, "30 s after the fix: {p:?}");
        assert_eq!(e.position(t(40.1)), None, "beyond 30 s of dead reckoning there is no estimate");
        // The velocity is acted on for 1 s after its fix only.
        assert_eq!(e.velocity(t(11.0)), Some(Vec2::new(0.5, 0.25)));
        assert_eq!(e.velocity(t(11.1)), None);
        // A new fix replaces both, in the frame of the first.
        e.update(&fix(50.0, Vec2::new(-3.0, 1.0), Vec2::zeros()));
        let p = local(e.position(t(55.0)).unwrap());
        assert!((p - Vec2::new(-3.0, 1.0)).norm() < 1e-6, "{p:?}");
        assert_eq!(e.velocity(t(50.5)), Some(Vec2::zeros()));
    }

    #[test]
    fn without_gps_the_buoy_beacons_its_dead_reckoning_then_falls_silent() {
        let mut b = Buoy::new(params(0));
        let no_gps = |t_s: f64| CycleInput { t_ns: swarm_core::wire::nanos(t_s), gps: None, heading_rad: Some(0.0) };
        let first = CycleInput { gps: Some(fix(0.0, Vec2::new(1.0, 0.0), Vec2::new(0.1, 0.0))), ..no_gps(0.0) };
        let mut beacons = vec![];
        for k in 0..400 {
            let out = b.cycle(if k == 0 { first } else { no_gps(k as f64 * 0.1) }, vec![]);
            beacons.extend(out.beacon.map(|b| (secs(b.t_ns), LocalFrame::new(ORIGIN).to_local(b.position))));
        }
        // Buoy 0 beacons at phase 0: at 0, 1, ..., 30 s, then nothing.
        assert_eq!(beacons.len(), 31, "{beacons:?}");
        let (t, p) = beacons[30];
        assert!((t - 30.0).abs() < 1e-9 && (p - Vec2::new(4.0, 0.0)).norm() < 1e-5, "{t} {p:?}");
    }

    #[test]
    fn processing_order_does_not_depend_on_arrival_order() {
        let beacon = |id, seq, x: f64| Incoming::Beacon(Beacon { id, class: BuoyClass::V1, seq, t_ns: 0, position: LocalFrame::new(ORIGIN).to_geodetic(Vec2::new(x, 0.0)), velocity_mps: [0.0; 2] });
        let msgs = vec![beacon(3, 0, 1.0), Incoming::Mission(mission()), beacon(2, 0, -1.0), beacon(3, 1, 2.0)];
        let mut reversed = msgs.clone();
        reversed.reverse();
        let mut a = Buoy::new(params(0));
        let mut b = Buoy::new(params(0));
        let oa = a.cycle(input(0.0, Vec2::new(0.0, 0.5)), msgs);
        let ob = b.cycle(input(0.0, Vec2::new(0.0, 0.5)), reversed);
        assert_eq!(oa, ob);
    }

    #[test]
    fn beacons_follow_the_beacon_period() {
        let mut b = Buoy::new(params(1));
        let mut count = 0;
        for k in 0..100 {
            count += b.cycle(input(k as f64 * 0.1, Vec2::zeros()), vec![]).beacon.is_some() as u32;
        }
        assert_eq!(count, 10);
    }

    fn rejected(b: &Buoy) -> Vec<(&'static str, u64)> {
        b.rejected().by_reason().filter(|(_, n)| *n > 0).map(|(r, n)| (r.name(), n)).collect()
    }

    #[test]
    fn replayed_and_stale_missions_are_dropped_and_counted_and_a_fresh_copy_is_not() {
        let mut b = Buoy::new(params(0));
        let at = |t_s: f64| input(t_s, Vec2::new(40.0, 0.0));
        let first = Mission { issued_ns: 1_000_000_000, ..mission() };
        b.cycle(at(1.0), vec![Incoming::Mission(first.clone())]);
        assert_eq!(b.mission().map(|m| m.seq), Some(1));
        // The same copy again: a replay. A later copy of the same orders: a refresh, not counted.
        b.cycle(at(2.0), vec![Incoming::Mission(first.clone())]);
        assert_eq!(rejected(&b), vec![("replayed", 1)]);
        b.cycle(at(11.0), vec![Incoming::Mission(Mission { issued_ns: 11_000_000_000, ..first.clone() })]);
        assert_eq!(rejected(&b), vec![("replayed", 1)]);
        assert_eq!(b.mission().map(|m| m.issued_ns), Some(11_000_000_000));
        // A newer mission replaces it; the old one, replayed later, is refused even when fresh.
        let second = Mission { seq: 2, issued_ns: 12_000_000_000, target: TargetSpec::Disk(swarm_core::Disk::new(5.0, [20.0, 0.0]).unwrap()), ..first.clone() };
        b.cycle(at(12.0), vec![Incoming::Mission(second)]);
        b.cycle(at(13.0), vec![Incoming::Mission(Mission { issued_ns: 13_000_000_000, ..first.clone() })]);
        assert_eq!(b.mission().map(|m| m.seq), Some(2));
        assert_eq!(rejected(&b), vec![("replayed", 2)]);
        // Issued more than the 60 s limit ago: stale, whatever its seq.
        let mut late = Buoy::new(params(0));
        late.cycle(at(100.0), vec![Incoming::Mission(Mission { seq: 9, issued_ns: 39_000_000_000, ..first.clone() })]);
        assert_eq!(late.mission(), None);
        assert_eq!(rejected(&late), vec![("stale", 1)]);
        late.cycle(at(100.1), vec![Incoming::Mission(Mission { seq: 9, issued_ns: 40_100_000_000, ..first })]);
        assert_eq!(late.mission().map(|m| m.seq), Some(9), "60 s old exactly is still fresh");
    }

    #[test]
    fn replayed_stale_and_own_beacons_are_dropped_and_counted() {
        let mut b = Buoy::new(params(0));
        let beacon = |id, t_s: f64| {
            Incoming::Beacon(Beacon {
                id,
                class: BuoyClass::V1,
                seq: 0,
                t_ns: swarm_core::wire::nanos(t_s),
                position: LocalFrame::new(ORIGIN).to_geodetic(Vec2::new(1.0, 0.0)),
                velocity_mps: [0.0; 2],
            })
        };
        let out = b.cycle(input(5.0, Vec2::zeros()), vec![beacon(7, 5.0)]);
        assert_eq!(out.telemetry.neighbours, 1);
        b.cycle(input(6.0, Vec2::zeros()), vec![beacon(7, 5.0)]);
        assert_eq!(rejected(&b), vec![("replayed", 1)]);
        // Older than the 3 s expiry when it arrives; and one in the buoy's own name.
        b.cycle(input(9.5, Vec2::zeros()), vec![beacon(8, 6.0), beacon(0, 9.4)]);
        assert_eq!(rejected(&b), vec![("replayed", 1), ("stale", 1), ("not_authorised", 1)]);
        assert_eq!(b.heard().iter().copied().collect::<Vec<_>>(), vec![7]);
        let out = b.cycle(input(9.6, Vec2::zeros()), vec![beacon(7, 9.0)]);
        assert_eq!(out.telemetry.rejected, *b.rejected(), "the telemetry reports the counts");
        assert_eq!(out.telemetry.neighbours, 1);
    }

    #[test]
    fn a_recall_brings_it_home_and_a_hold_keeps_it_where_the_order_found_it() {
        let mut b = Buoy::new(params(0));
        let desired = |out: CycleOutput| Vec2::from(out.telemetry.desired_velocity_mps);
        // Powered up at (5, 5): its launch point. Then it covers, and is found at (30, 5).
        b.cycle(input(0.0, Vec2::new(5.0, 5.0)), vec![]);
        b.cycle(input(1.0, Vec2::new(30.0, 5.0)), vec![Incoming::Mission(mission())]);
        let recall = Mission { seq: 2, mode: MissionMode::Recall, issued_ns: swarm_core::wire::nanos(2.0), ..mission() };
        let v = desired(b.cycle(input(2.0, Vec2::new(30.0, 5.0)), vec![Incoming::Mission(recall)]));
        // 25 m out: full speed (0.5 m/s), due west.
        assert!((v - Vec2::new(-0.5, 0.0)).norm() < 1e-6, "{v}");
        // 0.4 m out: 0.25 1/s times 0.4 m.
        let v = desired(b.cycle(input(3.0, Vec2::new(5.4, 5.0)), vec![]));
        assert!((v - Vec2::new(-0.1, 0.0)).norm() < 1e-6, "{v}");
        assert_ne!(b.cycle(input(3.1, Vec2::new(5.4, 5.0)), vec![]).thrusters, [0.0; 3], "it keeps station under thrust");

        // A hold at (20, -3): it stays there, and comes back when pushed off.
        let hold = Mission { seq: 3, mode: MissionMode::Hold, issued_ns: swarm_core::wire::nanos(4.0), ..mission() };
        let v = desired(b.cycle(input(4.0, Vec2::new(20.0, -3.0)), vec![Incoming::Mission(hold)]));
        assert!(v.norm() < 1e-9, "{v}");
        let v = desired(b.cycle(input(5.0, Vec2::new(20.0, 1.0)), vec![]));
        assert!((v - Vec2::new(0.0, -0.5)).norm() < 1e-6, "4 m north of the hold: back south at v0, {v}");
        // A fresh copy of the same hold (same seq, issued later) keeps the point held.
        let copy = Mission { seq: 3, mode: MissionMode::Hold, issued_ns: swarm_core::wire::nanos(5.5), ..mission() };
        let v = desired(b.cycle(input(5.5, Vec2::new(20.0, 1.0)), vec![Incoming::Mission(copy)]));
        assert!((v - Vec2::new(0.0, -0.5)).norm() < 1e-6, "a refreshed hold is the same hold: {v}");
        // A second hold, elsewhere, is held where it finds the buoy.
        let again = Mission { seq: 4, mode: MissionMode::Hold, issued_ns: swarm_core::wire::nanos(6.0), ..mission() };
        let v = desired(b.cycle(input(6.0, Vec2::new(20.0, 1.0)), vec![Incoming::Mission(again)]));
        assert!(v.norm() < 1e-9, "{v}");
        // Stop: no thrust at all.
        let stop = Mission { seq: 5, mode: MissionMode::Stop, issued_ns: swarm_core::wire::nanos(7.0), ..mission() };
        assert_eq!(b.cycle(input(7.0, Vec2::new(25.0, 1.0)), vec![Incoming::Mission(stop)]).thrusters, [0.0; 3]);
    }

    #[test]
    fn beacon_phases_follow_the_golden_ratio() {
        // fract(id * 0.61803398875) of the period.
        assert_eq!(beacon_phase_s(0, 2.0), 0.0);
        assert!((beacon_phase_s(1, 2.0) - 1.236_067_977_5).abs() < 1e-9);
        assert!((beacon_phase_s(2, 2.0) - 0.472_135_955).abs() < 1e-9);
        assert!((beacon_phase_s(3, 1.0) - 0.854_101_966_25).abs() < 1e-9);
    }

    #[test]
    fn beacons_are_numbered_and_counted_and_rejections_reported() {
        let mut b = Buoy::new(params(0));
        let seqs: Vec<u64> = (0..30).filter_map(|k| b.cycle(input(k as f64 * 0.1, Vec2::zeros()), vec![]).beacon).map(|b| b.seq).collect();
        assert_eq!(seqs, vec![0, 1, 2]);
        let beacon = |id| Incoming::Beacon(Beacon { id, class: BuoyClass::V1, seq: 0, t_ns: swarm_core::wire::nanos(3.0), position: ORIGIN, velocity_mps: [0.0; 2] });
        let out = b.cycle(input(3.0, Vec2::zeros()), vec![beacon(4), beacon(5)]);
        assert_eq!(out.telemetry.beacons_received, 2);
        b.reject(Rejection::BadSignature);
        assert_eq!(rejected(&b), vec![("bad_signature", 1)]);
    }

    #[test]
    fn a_mission_or_beacon_as_old_as_its_limit_is_taken_and_older_is_stale() {
        // Missions: 60 s; beacons: 3 s.
        let mut b = Buoy::new(params(0));
        b.cycle(input(60.0, Vec2::zeros()), vec![Incoming::Mission(mission())]);
        assert_eq!(b.mission().map(|m| m.seq), Some(1));
        let mut b = Buoy::new(params(0));
        b.cycle(input(60.1, Vec2::zeros()), vec![Incoming::Mission(mission())]);
        assert_eq!((b.mission(), rejected(&b)), (None, vec![("stale", 1)]));
        let beacon = Beacon { id: 4, class: BuoyClass::V1, seq: 0, t_ns: 0, position: ORIGIN, velocity_mps: [0.0; 2] };
        let mut b = Buoy::new(params(0));
        assert_eq!(b.cycle(input(3.0, Vec2::zeros()), vec![Incoming::Beacon(beacon.clone())]).telemetry.neighbours, 1);
        let mut b = Buoy::new(params(0));
        assert_eq!(b.cycle(input(3.1, Vec2::zeros()), vec![Incoming::Beacon(beacon)]).telemetry.neighbours, 0);
    }

    #[test]
    fn a_changing_area_is_taken_at_mission_time() {
        // A peanut with alpha = 1 - cos(pi t / 100 s): a disk of 10 m at mission time 0, pinched
        // (alpha 2) at 100 s, when it reaches 30 / sqrt(3.375) = 16.3 m along its axis. Started at
        // 50 s and judged then, a buoy at (12, 0) is outside the disk; at 100 s of absolute time it
        // would be inside the peanut.
        let target = TargetSpec::Peanut { r0_m: 10.0, axis_rad: 0.0, center_m: [0.0, 0.0], law: swarm_core::AlphaLaw::Oscillating { omega_rad_per_s: std::f64::consts::PI / 100.0 } };
        let started = Mission { target: target.clone(), start_ns: swarm_core::wire::nanos(50.0), issued_ns: swarm_core::wire::nanos(50.0), ..mission() };
        let mut b = Buoy::new(params(0));
        let own = Vec2::new(12.0, 0.0);
        let v = Vec2::from(b.cycle(input(50.0, own), vec![Incoming::Mission(started)]).telemetry.desired_velocity_mps);
        let params = ControlParams::paper(target.surface_m2(), 4, SpeedRule::Capped);
        let at = |t_s: f64| control(&target.at(t_s), own, std::iter::empty(), 0.5, &params);
        assert!((v - at(0.0)).norm() < 1e-9, "{v} against {}", at(0.0));
        assert!((at(0.0) - at(100.0)).norm() > 1e-3, "the two areas must differ for the test to mean anything");
    }
}
