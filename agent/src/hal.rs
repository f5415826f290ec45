//! The buoy's hardware, behind one trait: its clock, its GPS receiver and compass, its battery
//! gauge and its three thruster controllers.
//!
//! On the water, [`crate::field::Serial`] reads the receiver's NMEA stream and drives the motor
//! controller over serial lines, and the GPS is the clock; in lockstep emulation, [`Emulated`]
//! talks to the world process over iceoryx2, and the world's tick is the clock. The agent's code
//! above this trait is the same either way.

use std::time::Duration;

use swarm_core::wire::{ActuatorFrame, GpsFix, READY_TICK, SensorFrame, SimNanos, Telemetry};
use swarm_link::{EventId, Ipc, IpcSettings, LinkError, Rx, Tx, Wake, WakeListener, names};

/// One control cycle's worth of sensor readings, and the time.
#[derive(Debug, Clone, PartialEq)]
pub struct Cycle {
    pub tick: u64,
    pub t_ns: SimNanos,
    pub gps: Option<GpsFix>,
    pub heading_rad: Option<f64>,
    pub battery_fraction: f64,
    /// In lockstep emulation, the radio messages delivered to this node for this cycle, by
    /// `wire::digest`; the cycle must not be processed before they are all in. `None` on real
    /// hardware.
    pub radio_delivered: Option<Vec<u64>>,
}

pub trait Hardware {
    /// Blocks until the next cycle; `None` when the buoy is being shut down.
    fn next_cycle(&mut self) -> Result<Option<Cycle>, LinkError>;

    /// Commands the thrusters (each in [-1, 1]) for the cycle just read, with what the buoy
    /// reports about itself. `radio_sent`: the radio messages sent in the cycle, by
    /// `wire::digest` (the lockstep emulation's accounting; real hardware ignores it).
    fn command(&mut self, thrusters: [f64; 3], radio_sent: Vec<u64>, telemetry: &Telemetry) -> Result<(), LinkError>;
}

/// The testbed's world process, over iceoryx2.
pub struct Emulated {
    ipc: Ipc,
    sensors: Rx,
    actuators: Tx,
    wake: WakeListener,
    answer: Wake,
    index: EventId,
    tick: u64,
}

impl Emulated {
    /// `node` names the buoy on the hardware link; `index` is its event id towards the world.
    /// Once connected it tells the world it is ready, so call it when the rest of the buoy (its
    /// radio) is up.
    pub fn open(settings: &IpcSettings, node: &str, index: usize) -> Result<Self, LinkError> {
        let ipc = Ipc::new(settings, &format!("{node}-hw"))?;
        let hw = Self {
            sensors: ipc.subscriber(&names::sensors(node))?,
            actuators: ipc.publisher(&names::actuators(node))?,
            wake: ipc.listener(&names::wake(node))?,
            answer: ipc.notifier(names::WORLD_WAKE)?,
            index: EventId::new(index),
            tick: READY_TICK,
            ipc,
        };
        hw.say_ready()?;
        Ok(hw)
    }

    fn say_ready(&self) -> Result<(), LinkError> {
        let ready = ActuatorFrame { tick: READY_TICK, thrusters: [0.0; 3], radio_sent: Vec::new(), telemetry: Telemetry::default(), faults: Vec::new() };
        self.actuators.send(&ready)?;
        self.answer.notify_id(self.index)
    }
}

impl Hardware for Emulated {
    fn next_cycle(&mut self) -> Result<Option<Cycle>, LinkError> {
        loop {
            if let Some(frame) = self.sensors.try_recv::<SensorFrame>()? {
                self.tick = frame.tick;
                return Ok(Some(Cycle {
                    tick: frame.tick,
                    t_ns: frame.t_ns,
                    gps: frame.gps,
                    heading_rad: frame.heading_rad,
                    battery_fraction: frame.battery_fraction,
                    radio_delivered: Some(frame.radio_delivered),
                }));
            }
            // Until the first tick, keep saying ready, once a second: the world may not have been
            // listening. (A thousand buoys at 10 Hz would be 10,000 wake-ups a second for a world
            // that is still waiting for the last of them.)
            let waiting_to_start = self.tick == READY_TICK;
            let timeout = if waiting_to_start { Duration::from_secs(1) } else { Duration::from_secs(3600) };
            match self.wake.wait(&self.ipc, timeout) {
                Ok(ids) if ids.is_empty() && waiting_to_start => self.say_ready()?,
                Ok(_) => {}
                Err(LinkError::Terminated) => return Ok(None),
                Err(e) => return Err(e),
            }
        }
    }

    fn command(&mut self, thrusters: [f64; 3], radio_sent: Vec<u64>, telemetry: &Telemetry) -> Result<(), LinkError> {
        let frame = ActuatorFrame { tick: self.tick, thrusters, radio_sent, telemetry: telemetry.clone(), faults: Vec::new() };
        self.actuators.send(&frame)?;
        self.answer.notify_id(self.index)
    }
}
