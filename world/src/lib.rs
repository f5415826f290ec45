//! The world process: ground truth for every buoy, and the clock.
//!
//! The models come from `world-model` (hulls, wind, current, sensors, battery, the two designs,
//! the shore). [`World`] puts them together for one tick; [`run`] (in `tick`) is the
//! lockstep loop of the tick protocol over iceoryx2 (`docs/tick-protocol.md`). Sources:
//! `docs/world-models.md`.

pub mod serial;
mod tick;

pub use tick::{Ending, run};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use swarm_core::wire::{BuoyClass, Disturbance, SensorFrame, SimNanos, nanos};
use swarm_core::{LatLon, LocalFrame, Vec2};
use swarm_link::IpcSettings;
use world_model::battery::Battery;
use world_model::class::ClassParams;
use world_model::current::CurrentConfig;
use world_model::hull::{Environment, Hull};
use world_model::sensors::{Compass, CompassConfig, Gps, GpsConfig};
use world_model::waves::{Sea, WaveConfig};
use world_model::wind::{Wind, WindConfig};
use world_model::{shore, wind};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BuoySetup {
    pub id: u32,
    /// Its name on the hardware link and the radio.
    pub node: String,
    pub class: BuoyClass,
    pub params: ClassParams,
    pub start_m: [f64; 2],
    pub start_heading_rad: f64,
}

/// The world's configuration, written by the orchestrator.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldConfig {
    pub ipc: IpcSettings,
    pub seed: u64,
    pub tick_s: f64,
    /// The run ends after the tick at this time.
    pub duration_s: f64,
    /// Pace simulated time at this multiple of the wall clock; none: as fast as possible.
    pub realtime_factor: Option<f64>,
    /// Wall-clock time a node may take to answer a tick before it is declared failed.
    pub grace_s: f64,
    /// Hull integration steps per tick.
    pub substeps: u32,
    pub origin: LatLon,
    pub buoys: Vec<BuoySetup>,
    /// Radio nodes that take part in the tick without hardware (the ground station).
    pub stations: Vec<String>,
    pub gps: GpsConfig,
    pub compass: CompassConfig,
    pub wind: WindConfig,
    pub current: CurrentConfig,
    /// The sea (default: flat).
    #[serde(default)]
    pub waves: WaveConfig,
    /// Wall-clock time the nodes and the radio emulator have to come up.
    pub startup_s: f64,
    /// The site's water (a site file's); none: open water everywhere.
    #[serde(default)]
    pub water: Option<shore::Water>,
    /// The field build: the buoys' devices on serial lines, not the tick protocol.
    #[serde(default)]
    pub serial: Option<serial::SerialConfig>,
    /// Buoys whose agents run on other hosts: their sensor frames go to that host's bridge, one
    /// message per host per tick (`docs/tick-protocol.md`, "Beyond one host").
    #[serde(default)]
    pub remote_hosts: Vec<RemoteHost>,
}

/// A host of the run other than the world's, and the buoys (node indices) its agents are.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RemoteHost {
    pub name: String,
    pub nodes: Vec<u32>,
}

/// Ground truth and environment models, free of any transport.
pub struct World {
    pub config: WorldConfig,
    frame: LocalFrame,
    hulls: Vec<Hull>,
    gps: Vec<Gps>,
    compasses: Vec<Compass>,
    batteries: Vec<Battery>,
    /// Buoys that have run aground: they stay where they hit the shore.
    grounded: Vec<bool>,
    disturbances: Vec<Disturbance>,
    wind: Wind,
    sea: Sea,
    rng: ChaCha8Rng,
    tick: u64,
}

impl World {
    pub fn new(config: WorldConfig) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
        let hulls = config.buoys.iter().map(|b| Hull::new(b.params.hull, Vec2::from(b.start_m), b.start_heading_rad)).collect();
        // Each sensor has its own stream, so that what one does (an outage) changes no other.
        let stream = |buoy: u32, sensor: u64| config.seed ^ (u64::from(buoy) << 32) ^ (sensor << 56);
        let gps = config.buoys.iter().map(|b| Gps::new(config.gps.clone(), stream(b.id, 1))).collect();
        let compasses = config.buoys.iter().map(|b| Compass::new(config.compass, stream(b.id, 2))).collect();
        let batteries = config.buoys.iter().map(|b| Battery::full(b.params.battery)).collect();
        let wind = Wind::new(config.wind, &mut rng);
        // The sea from a stream of its own: waves change no other draw, a flat sea none at all.
        let sea = Sea::new(&config.waves, &mut ChaCha8Rng::seed_from_u64(config.seed ^ 0x5ea5_5ea5));
        // A buoy launched on land is aground from the start.
        let grounded = config.buoys.iter().map(|b| config.water.as_ref().is_some_and(|w| !w.contains(Vec2::from(b.start_m)))).collect();
        let mut world =
            Self { frame: LocalFrame::new(config.origin), disturbances: vec![Disturbance::default(); config.buoys.len()], rng, hulls, gps, compasses, batteries, grounded, wind, sea, tick: 0, config };
        world.update_environment();
        world
    }

    pub fn tick(&self) -> u64 {
        self.tick
    }

    pub fn now(&self) -> SimNanos {
        self.tick * nanos(self.config.tick_s)
    }

    pub fn last_tick(&self) -> u64 {
        (self.config.duration_s / self.config.tick_s).round() as u64
    }

    pub fn hulls(&self) -> &[Hull] {
        &self.hulls
    }

    /// The operator's GPS outage of buoy `i`: no fix from now for `seconds`.
    pub fn gps_outage(&mut self, i: usize, seconds: f64) {
        let now_s = swarm_core::wire::secs(self.now());
        self.gps[i].add_outage(now_s, now_s + seconds);
    }

    /// What the environment does to buoy `i` now.
    pub fn disturbance(&self, i: usize) -> Disturbance {
        self.disturbances[i]
    }

    fn water_at(&self, p: Vec2) -> Vec2 {
        self.config.current.at(p) + self.wind.surface_drift()
    }

    fn update_environment(&mut self) {
        let wind = self.wind.velocity();
        let now_s = swarm_core::wire::secs(self.now());
        for i in 0..self.hulls.len() {
            let water = self.water_at(self.hulls[i].position);
            let (heave_m, surface_slope) = if self.sea.is_flat() {
                (0.0, 0.0)
            } else {
                let p = self.hulls[i].position;
                (self.sea.at(p, now_s).elevation_m, self.sea.felt_by_hull(p, world_model::hull::ORBITAL_DEPTH_M, now_s).1)
            };
            let d = &mut self.disturbances[i];
            d.heave_m = heave_m;
            d.surface_slope = surface_slope;
            d.wind_mps = [wind.x, wind.y];
            d.current_mps = [water.x, water.y];
            d.battery_fraction = self.batteries[i].fraction();
            d.battery_empty = self.batteries[i].empty();
            d.grounded = self.grounded[i];
        }
    }

    /// Sensor readings of buoy `i` at the current tick; `radio_delivered` is filled by the caller.
    pub fn sense(&mut self, i: usize) -> SensorFrame {
        let now = self.now();
        let hull = &self.hulls[i];
        // The hull tilts with the surface and swings its mast along the waves.
        let antenna = if self.sea.is_flat() {
            Vec2::zeros()
        } else {
            let slope = self.sea.felt_by_hull(hull.position, world_model::hull::ORBITAL_DEPTH_M, swarm_core::wire::secs(now)).1;
            self.sea.towards() * (self.config.gps.antenna_height_m * slope / slope.hypot(1.0))
        };
        let measured = self.gps[i].sample(now, hull.position, antenna, hull.velocity, &self.frame);
        let heading = self.compasses[i].read(hull.heading_rad);
        let d = &mut self.disturbances[i];
        d.gps_error_m = measured.map(|m| [m.error_m.x, m.error_m.y]);
        d.gps_outage = self.gps[i].in_outage(now);
        SensorFrame { tick: self.tick, t_ns: now, gps: measured.map(|m| m.fix), heading_rad: Some(heading), battery_fraction: self.batteries[i].fraction(), radio_delivered: Vec::new() }
    }

    /// Advances every hull by one tick under its commands (none: idle). A buoy whose battery is
    /// empty gets no thrust; one whose path leaves the water stops where it meets the shore, and
    /// stays there aground. A state that is no longer finite (a model pushed outside what it
    /// holds for) is an error that names the buoy and the tick: the run must stop there, not go
    /// on with NaN.
    pub fn advance(&mut self, commands: &[Option<[f64; 3]>]) -> Result<(), NonFinite> {
        let dt = self.config.tick_s;
        let now_s = swarm_core::wire::secs(self.now());
        let wind = self.wind.velocity();
        for (i, cmd) in commands.iter().enumerate() {
            let params = self.config.buoys[i].params;
            let commands = if self.batteries[i].empty() { [0.0; 3] } else { cmd.unwrap_or([0.0; 3]) };
            let hull = &self.hulls[i];
            let env = Environment { current_mps: self.water_at(hull.position), force_n: wind::windage_force(wind, hull.velocity, params.windage_area_m2, params.windage_cd) };
            let thrusts = commands.map(|c| params.hull.thrust_n(c));
            self.batteries[i].drain(thrusts, dt);
            if self.grounded[i] {
                continue;
            }
            let before = self.hulls[i].position;
            self.hulls[i].step_in(commands, &env, &self.sea, now_s, dt, self.config.substeps);
            if let Some(water) = &self.config.water
                && !water.contains(self.hulls[i].position)
            {
                let hull = &mut self.hulls[i];
                hull.position = water.shoreline_on(before, hull.position);
                hull.velocity = Vec2::zeros();
                hull.yaw_rate_rad_s = 0.0;
                self.grounded[i] = true;
            }
        }
        self.wind.step(dt, &mut self.rng);
        self.tick += 1;
        self.update_environment();
        self.check_finite()
    }

    /// Makes buoy `i`'s hull NaN: the test suite's fault (`BST_INJECT_NONFINITE`), nothing else's.
    pub fn spoil(&mut self, i: usize) {
        self.hulls[i].velocity = Vec2::new(f64::NAN, 0.0);
    }

    /// Every state the world carries is a number.
    fn check_finite(&self) -> Result<(), NonFinite> {
        let at = |what: String, value: String| NonFinite { tick: self.tick, t_s: swarm_core::wire::secs(self.now()), what, value };
        let wind = self.wind.velocity();
        if !(wind.x.is_finite() && wind.y.is_finite()) {
            return Err(at("the wind".into(), format!("{wind:?}")));
        }
        for (i, hull) in self.hulls.iter().enumerate() {
            let node = &self.config.buoys[i].node;
            let d = &self.disturbances[i];
            let numbers = [hull.position.x, hull.position.y, hull.velocity.x, hull.velocity.y, hull.heading_rad, hull.yaw_rate_rad_s];
            if !numbers.iter().all(|x| x.is_finite()) {
                let value = format!("position {:?} m, velocity {:?} m/s, heading {} rad, yaw rate {} rad/s", hull.position.as_slice(), hull.velocity.as_slice(), hull.heading_rad, hull.yaw_rate_rad_s);
                return Err(at(format!("{node}'s hull"), value));
            }
            let environment = [d.current_mps[0], d.current_mps[1], d.heave_m, d.surface_slope, d.battery_fraction];
            if !environment.iter().all(|x| x.is_finite()) {
                return Err(at(format!("the water or battery at {node}"), format!("{d:?}")));
            }
        }
        Ok(())
    }
}

/// A state of the world that is no longer a number.
#[derive(Debug, Clone, PartialEq)]
pub struct NonFinite {
    pub tick: u64,
    pub t_s: f64,
    pub what: String,
    pub value: String,
}

impl std::fmt::Display for NonFinite {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} is no longer finite at tick {} (t = {:.3} s): {}; the scenario drives a model outside what it holds for", self.what, self.tick, self.t_s, self.value)
    }
}

impl std::error::Error for NonFinite {}

#[cfg(test)]
mod tests {
    use super::*;

    fn config(battery_wh: f64) -> WorldConfig {
        let mut params = ClassParams::of(BuoyClass::V2);
        params.battery.capacity_wh = battery_wh;
        WorldConfig {
            ipc: IpcSettings::unused(2),
            seed: 1,
            tick_s: 0.1,
            duration_s: 100.0,
            realtime_factor: None,
            grace_s: 1.0,
            substeps: 10,
            origin: LatLon { lat_deg: 1.34, lon_deg: 103.93 },
            buoys: vec![BuoySetup { id: 0, node: "b0".into(), class: BuoyClass::V2, params, start_m: [0.0, 0.0], start_heading_rad: 0.0 }],
            stations: vec![],
            gps: GpsConfig::perfect(10.0),
            compass: CompassConfig { bias_rad: 0.0, noise_rad: 0.0 },
            wind: WindConfig::default(),
            current: CurrentConfig::default(),
            waves: WaveConfig::default(),
            startup_s: 1.0,
            water: None,
            serial: None,
            remote_hosts: Vec::new(),
        }
    }

    #[test]
    fn an_empty_battery_stops_the_thrusters_and_says_so() {
        // 0.01 Wh is 36 J: about a second and a half of full thrust.
        let mut world = World::new(config(0.01));
        // Full thrust along body x without torque: the others at half thrust (command 0.5^(1/2)).
        let full = Some([1.0, -std::f64::consts::FRAC_1_SQRT_2, -std::f64::consts::FRAC_1_SQRT_2]);
        for _ in 0..20 {
            world.advance(&[full]).unwrap();
        }
        let d = world.disturbance(0);
        assert!(d.battery_empty && d.battery_fraction == 0.0, "{d:?}");
        assert_eq!(world.sense(0).battery_fraction, 0.0);
        let moving = world.hulls()[0].velocity.norm();
        assert!(moving > 0.1, "it had been thrusting: {moving}");
        for _ in 0..300 {
            world.advance(&[full]).unwrap();
        }
        let coasting = world.hulls()[0].velocity.norm();
        assert!(coasting < 0.02, "commands must do nothing once empty: {coasting} m/s");
        // With charge left the same commands keep it going.
        let mut charged = World::new(config(100.0));
        for _ in 0..320 {
            charged.advance(&[full]).unwrap();
        }
        assert!(charged.hulls()[0].velocity.norm() > 1.0 && !charged.disturbance(0).battery_empty);
    }

    #[test]
    fn in_a_sea_an_idle_buoy_drifts_with_the_waves_and_its_fix_swings_with_the_mast() {
        let mut rough = config(100.0);
        rough.waves = WaveConfig { hs_m: 0.3, tp_s: 2.0, towards_deg: 90.0, ..WaveConfig::default() };
        let mut world = World::new(rough);
        let (mut sway_sq, mut fixes) = (0.0, 0);
        for _ in 0..600 {
            world.advance(&[None]).unwrap();
            let hull = world.hulls()[0];
            let d = world.disturbance(0);
            world.sense(0);
            let error = world.disturbance(0).gps_error_m.expect("a perfect receiver fixes every tick");
            assert!(d.current_mps == [0.0, 0.0], "the waves are not a current");
            // Along the waves only, and never more than the mast's height.
            assert!(error[0].abs() < 1e-12 && error[1].abs() <= 0.3, "{error:?}");
            let slope = world.sea.felt_by_hull(hull.position, world_model::hull::ORBITAL_DEPTH_M, swarm_core::wire::secs(world.now())).1;
            assert!((error[1] - 0.3 * (slope.atan()).sin()).abs() < 1e-12);
            sway_sq += error[1] * error[1];
            fixes += 1;
        }
        assert!((sway_sq / fixes as f64).sqrt() > 0.01, "the mast swings");
        let p = world.hulls()[0].position;
        assert!(p.y > 0.3 && p.x.abs() < 1e-9, "60 s of Stokes drift to the north: {p}");
        // A flat sea is the calm world's to the last bit.
        let mut flat = config(100.0);
        flat.waves = WaveConfig { hs_m: 0.0, tp_s: 5.0, towards_deg: 30.0, ..WaveConfig::default() };
        let (mut flat, mut calm) = (World::new(flat), World::new(config(100.0)));
        for _ in 0..100 {
            flat.advance(&[Some([0.3, 0.2, 0.1])]).unwrap();
            calm.advance(&[Some([0.3, 0.2, 0.1])]).unwrap();
        }
        assert_eq!(flat.hulls()[0], calm.hulls()[0]);
    }

    /// Four idle buoys in the sea (a JONSWAP sea of 0.3 m at 2 s, no wind, no current),
    /// as the world steps them: once, 0.3% of ticks were above 3 m/s, up to 31.9 m/s. Now none
    /// is faster than every component's orbital speed and drift together, and the median is
    /// linear theory's: the velocity along the waves is normal with variance
    /// `int S w² e^(-2 k d) dw` = 0.0713 m²/s² (integrated in world-model's tests), so the median
    /// speed is 0.6745 x 0.267 = 0.180 m/s, and a little more for the drift and the sway.
    #[test]
    fn in_an_irregular_sea_no_hull_is_thrown() {
        let mut rough = config(100.0);
        rough.waves = WaveConfig { hs_m: 0.3, tp_s: 2.0, ..WaveConfig::default() };
        rough.buoys = (0..4)
            .map(|i| BuoySetup {
                id: i,
                node: format!("b{i}"),
                class: BuoyClass::V1,
                params: ClassParams::of(BuoyClass::V1),
                start_m: [7.0 * f64::from(i), -3.0 * f64::from(i)],
                start_heading_rad: 0.0,
            })
            .collect();
        rough.duration_s = 600.0;
        let mut world = World::new(rough);
        let mut speeds = Vec::new();
        for _ in 0..6000 {
            world.advance(&[None; 4]).unwrap();
            speeds.extend(world.hulls().iter().map(|h| h.velocity.norm()));
        }
        speeds.sort_by(f64::total_cmp);
        let (median, fastest) = (speeds[speeds.len() / 2], speeds[speeds.len() - 1]);
        assert!((0.17..0.23).contains(&median), "median speed {median:.3} m/s");
        assert!(fastest < 7.0 * 0.267, "a tick at {fastest:.3} m/s");
        let heave = world.disturbance(2).heave_m;
        assert!(heave != 0.0 && heave.abs() < 0.5 && world.disturbance(2).surface_slope != 0.0);
    }

    /// What `calibrate` simulates of the waves (`ClassParams::still_antenna_m`) is what the world does
    /// to a still buoy's antenna, tick by tick.
    #[test]
    fn the_still_antenna_track_calibrate_simulates_is_the_worlds() {
        let mut rough = config(100.0);
        rough.waves = WaveConfig { hs_m: 0.3, tp_s: 2.0, towards_deg: 60.0, ..WaveConfig::default() };
        rough.buoys[0].class = BuoyClass::V1;
        rough.buoys[0].params = ClassParams::of(BuoyClass::V1);
        let sea = Sea::new(&rough.waves, &mut ChaCha8Rng::seed_from_u64(rough.seed ^ 0x5ea5_5ea5));
        let track = rough.buoys[0].params.still_antenna_m(&sea, rough.gps.antenna_height_m, rough.tick_s, 300);
        let mut world = World::new(rough);
        for (k, expected) in track.iter().enumerate() {
            world.sense(0);
            let at = world.hulls()[0].position + Vec2::from(world.disturbance(0).gps_error_m.expect("a fix every tick"));
            assert!((at - expected).norm() < 1e-12, "tick {k}: the world's antenna at {at}, calibrate's at {expected}");
            world.advance(&[None]).unwrap();
        }
    }

    /// A model pushed outside what it holds for (here a sea no check would pass) stops the world
    /// at the first tick it is no longer finite, naming the buoy.
    #[test]
    fn a_state_that_is_no_longer_finite_names_the_buoy_and_the_tick() {
        let mut wild = config(100.0);
        wild.waves = WaveConfig { hs_m: 1e200, tp_s: 2.0, ..WaveConfig::default() };
        let mut world = World::new(wild);
        let e = world.advance(&[None]).unwrap_err();
        assert_eq!(e.tick, 1, "{e}");
        let said = e.to_string();
        assert!(said.contains("b0's hull is no longer finite at tick 1 (t = 0.100 s)"), "{said}");
        let mut calm = World::new(config(100.0));
        assert!(calm.advance(&[Some([0.3, 0.2, 0.1])]).is_ok());
    }

    #[test]
    fn a_buoy_driven_onto_the_shore_stays_at_the_shoreline() {
        // The shore 5 m east of the buoy, which heads east at full thrust.
        let mut with_shore = config(100.0);
        with_shore.water = Some(shore::Water::new(vec![shore::WaterBody { outline_m: vec![[-50.0, -50.0], [5.0, -50.0], [5.0, 50.0], [-50.0, 50.0], [-50.0, -50.0]], islands_m: vec![] }]));
        let mut world = World::new(with_shore);
        let full = Some([1.0, -std::f64::consts::FRAC_1_SQRT_2, -std::f64::consts::FRAC_1_SQRT_2]);
        let mut aground_at = None;
        for k in 0..200 {
            world.advance(&[full]).unwrap();
            if aground_at.is_none() && world.disturbance(0).grounded {
                aground_at = Some((k, world.hulls()[0].position));
            }
        }
        let (k, p) = aground_at.expect("it must run aground");
        assert!(k > 5, "v2 needs more than half a second to cover 5 m: tick {k}");
        assert!(p.x < 5.0 && p.x > 4.98 && p.y.abs() < 0.5, "at the shoreline: {p}");
        assert_eq!(world.hulls()[0].position, p, "it must not move once aground");
        assert_eq!(world.hulls()[0].velocity.norm(), 0.0);
        // Without the shore it goes on.
        let mut open = World::new(config(100.0));
        for _ in 0..200 {
            open.advance(&[full]).unwrap();
        }
        assert!(open.hulls()[0].position.x > 10.0 && !open.disturbance(0).grounded);
    }
}
