//! The run's own participants in the tick, on threads of the orchestrator: the ground station
//! (a radio node on shore that sends the missions and the operator's commands, and answers every
//! tick) and the recorder it hands every frame to, through a bounded queue.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use agent::radio::Radio;
use swarm_core::wire::{self, ActuatorFrame, Mission, READY_TICK, RadioFrame, SensorFrame, Telemetry, WorldFrame};
use swarm_link::{EventId, Ipc, IpcSettings, LinkError, Rx, names};
use swarm_scenario::operator::{CommandKind, OperatorEntry};

use crate::operator::Console;
use crate::plan::fleet::GROUND;
use swarm_recorder::Recorder;

/// Shared between the supervising main thread, the ground station's thread and the recorder's.
pub(super) struct Shared {
    pub(super) stop: AtomicBool,
    pub(super) sim_ns: AtomicU64,
    /// Wall-clock milliseconds from the run's start to the latest tick the ground station answered
    /// (0: none yet): the supervisor's measure of progress.
    pub(super) last_tick_ms: AtomicU64,
    /// World frames the recorder has written.
    pub(super) recorded: AtomicU64,
    /// Ticks the world closed, as the ground station saw them (its report's, kept here too for
    /// a ground station that ends in an error).
    pub(super) ticks_run: AtomicU64,
    /// Buoys the operator killed or restarted, the tick, and whether to start them again: their
    /// processes are killed once the world has closed it.
    pub(super) kills: std::sync::Mutex<Vec<(String, u64, bool)>>,
    /// The tick + 1 whose radio messages the ground station is waiting for (those the emulator
    /// said it delivered to it), 0 when it is not: why it has not answered, if the world asks.
    pub(super) awaiting_radio_tick: AtomicU64,
}

/// Frames on their way from the ground station's thread to the recorder's.
pub(super) enum Frame {
    World(WorldFrame),
    Radio(RadioFrame),
    /// An operator's command the ground station took, and the area it put in force.
    Operator(wire::SimNanos, OperatorEntry, Option<(wire::SimNanos, swarm_core::TargetSpec)>),
}

/// Frames the recorder may fall behind by (world and radio frames, two a tick) before the ground
/// station stops answering ticks, and so holds the barrier, until it catches up.
pub(super) const RECORDER_QUEUE: usize = 64;
/// The recorder thread's nice value: below the tick's processes, so that one woken on its core
/// takes the core at once; its queue takes up the difference.
const RECORDER_NICE: libc::c_int = 10;

/// What the ground station saw of the run.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct GroundReport {
    /// Ticks the world closed: the ground station answers tick `k` only after tick `k - 1` closed.
    pub(super) ticks_run: u64,
    /// Times the recorder's queue was full, so that the barrier waited for the recorder.
    pub(super) backpressure_waits: u64,
    /// The largest number of ticks the recorder was behind the ground station's answer.
    pub(super) max_lag_ticks: u64,
    /// Messages its radio heard that the emulator never delivered (another session with its
    /// log-in), as a buoy counts them: `not_authorised`.
    pub(super) undelivered: u64,
}

/// The ground station: a radio node that sends the mission and a participant of every tick. It
/// hands every world and radio frame to the recorder's queue before it answers the next tick, so
/// that iceoryx2's buffers never hold more than a tick's frames and a slow recorder holds up the
/// barrier rather than losing frames. Runs until told to stop, then forwards what is left.
pub(super) fn ground_station(plan: &PlanForGround, mut console: Console, queue: std::sync::mpsc::SyncSender<Frame>, shared: &Shared) -> anyhow::Result<GroundReport> {
    let ipc = Ipc::new(&plan.ipc, "ground")?;
    let world_frames = ipc.subscriber(names::WORLD_FRAMES)?;
    let radio_frames = ipc.subscriber(names::RADIO_FRAMES)?;
    let mut radio = Radio::open_with(&swarm_link::zenoh_config::emulated_node(&plan.endpoint, GROUND, &plan.password, plan.connect_s, plan.grace_s), "ground station", &["swarm/**"])?;
    let sensors = ipc.subscriber(&names::sensors(GROUND))?;
    let actuators = ipc.publisher(&names::actuators(GROUND))?;
    let wake = ipc.listener(&names::wake(GROUND))?;
    let world = ipc.notifier(names::WORLD_WAKE)?;
    let index = EventId::new(plan.index);
    let say_ready = || -> anyhow::Result<()> {
        actuators.send(&ActuatorFrame { tick: READY_TICK, thrusters: [0.0; 3], radio_sent: Vec::new(), telemetry: Telemetry::default(), faults: Vec::new() })?;
        Ok(world.notify_id(index)?)
    };
    say_ready()?;
    let mut report = GroundReport::default();
    let mut started = false;
    let mut next_mission_ns = 0;
    let forward = |report: &mut GroundReport| to_recorder(&world_frames, &radio_frames, &queue, report);
    let run_start = Instant::now();
    // For the test suite: the ground station fails at this tick (a test hook, like
    // BST_INJECT_AGENT_FAULT; see docs/tick-protocol.md).
    let fail_at_tick: Option<u64> = std::env::var("BST_INJECT_GROUND_FAULT_AT_TICK").ok().and_then(|t| t.parse().ok());
    while !shared.stop.load(Ordering::Relaxed) {
        match wake.wait(&ipc, Duration::from_millis(100)) {
            // Until the first tick, keep saying ready: the world may not have been listening.
            Ok(ids) if ids.is_empty() && !started => say_ready()?,
            Ok(_) => {}
            // The main thread decides when to stop: keep recording until it says so.
            Err(LinkError::Terminated) => std::thread::sleep(Duration::from_millis(10)),
            Err(e) => return Err(e.into()),
        }
        loop {
            // The frames of tick k - 1 were published before tick k's sensor frame: hand them on
            // first, so that no frame waits in iceoryx2's buffer while the world moves on.
            forward(&mut report)?;
            let Some(frame) = sensors.try_recv::<SensorFrame>()? else { break };
            started = true;
            if fail_at_tick == Some(frame.tick) {
                anyhow::bail!("fault injected: the ground station fails at tick {}", frame.tick);
            }
            if !frame.radio_delivered.is_empty() {
                shared.awaiting_radio_tick.store(frame.tick + 1, Ordering::Relaxed);
            }
            let heard = radio.take_unless(Some(&frame.radio_delivered), DELIVERY_WAIT, || shared.stop.load(Ordering::Relaxed));
            shared.awaiting_radio_tick.store(0, Ordering::Relaxed);
            let Some(heard) = heard? else { break };
            report.undelivered += heard.undelivered;
            if heard.undelivered > 0 {
                eprintln!("warning: the ground station heard {} message(s) at tick {} that the radio never delivered", heard.undelivered, frame.tick);
            }
            // The leg of the plan now in force, and the operator's commands due: a new mission
            // goes out at once, the same one again every rebroadcast period.
            let orders = console.tick(frame.tick, frame.t_ns)?;
            applied(orders.applied, &frame, shared, &queue)?;
            let due = orders.mission.or_else(|| (frame.t_ns >= next_mission_ns).then(|| Mission { issued_ns: frame.t_ns, ..console.current().clone() }));
            if let Some(mission) = due {
                // Each copy signed as it goes out, with the time it was issued.
                radio.send("swarm/mission", swarm_core::auth::seal_mission(&mission, &plan.signer))?;
                next_mission_ns = frame.t_ns + wire::nanos(plan.rebroadcast_s);
            }
            actuators.send(&ActuatorFrame { tick: frame.tick, thrusters: [0.0; 3], radio_sent: radio.take_sent(), telemetry: Telemetry::default(), faults: orders.faults })?;
            world.notify_id(index)?;
            report.ticks_run = report.ticks_run.max(frame.tick);
            shared.ticks_run.fetch_max(frame.tick, Ordering::Relaxed);
            report.max_lag_ticks = report.max_lag_ticks.max(frame.tick.saturating_sub(shared.recorded.load(Ordering::Relaxed)));
            shared.sim_ns.store(frame.t_ns, Ordering::Relaxed);
            shared.last_tick_ms.store(run_start.elapsed().as_millis() as u64 + 1, Ordering::Relaxed);
        }
    }
    forward(&mut report)?;
    Ok(report)
}

/// Every world and radio frame published so far, handed to the recorder's queue: a full queue
/// waits for the recorder (counted), a closed one fails the run.
fn to_recorder(world_frames: &Rx, radio_frames: &Rx, queue: &std::sync::mpsc::SyncSender<Frame>, report: &mut GroundReport) -> anyhow::Result<()> {
    let mut hand = |frame: Frame| -> anyhow::Result<()> {
        match queue.try_send(frame) {
            Ok(()) => Ok(()),
            Err(std::sync::mpsc::TrySendError::Full(frame)) => {
                report.backpressure_waits += 1;
                queue.send(frame).map_err(|_| anyhow::anyhow!("the recorder stopped"))
            }
            Err(std::sync::mpsc::TrySendError::Disconnected(_)) => anyhow::bail!("the recorder stopped"),
        }
    };
    while let Some(f) = world_frames.try_recv::<WorldFrame>()? {
        hand(Frame::World(f))?;
    }
    while let Some(f) = radio_frames.try_recv::<RadioFrame>()? {
        if f.tick != READY_TICK {
            hand(Frame::Radio(f))?;
        }
    }
    Ok(())
}

/// The operator's commands applied at this tick: kills and restarts for the main thread, each
/// told and recorded.
fn applied(applied: Vec<(OperatorEntry, Option<(wire::SimNanos, swarm_core::TargetSpec)>)>, frame: &SensorFrame, shared: &Shared, queue: &std::sync::mpsc::SyncSender<Frame>) -> anyhow::Result<()> {
    for (entry, area) in applied {
        let restart = entry.command == CommandKind::Restart;
        if (entry.command == CommandKind::Kill || restart)
            && let Some(b) = &entry.buoy
        {
            shared.kills.lock().expect("kills lock").push((b.clone(), frame.tick, restart));
        }
        eprintln!("operator: {} at t = {:.1} s", entry.describe(), entry.at_s);
        queue.send(Frame::Operator(frame.t_ns, entry, area)).map_err(|_| anyhow::anyhow!("the recorder stopped"))?;
    }
    Ok(())
}

/// How long the ground station waits for the messages the emulator says it delivered: far beyond
/// any pause the run rides out; the world gives up on the station first, and the run ends.
const DELIVERY_WAIT: Duration = Duration::from_secs(60);

pub(super) struct PlanForGround {
    pub(super) ipc: IpcSettings,
    pub(super) endpoint: String,
    pub(super) password: String,
    pub(super) signer: swarm_core::auth::MissionSigner,
    pub(super) rebroadcast_s: f64,
    pub(super) index: usize,
    /// How long its radio keeps trying to connect to the emulator, s.
    pub(super) connect_s: f64,
    /// The run's grace period, s: how long its radio session outlasts a silent router.
    pub(super) grace_s: f64,
}

/// How the recorder's thread ended: the recorder (its figures, for the summary, whatever became
/// of the file), and the error that stopped it early, naming the file and the tick.
pub(super) struct RecordingEnd {
    pub(super) recorder: Recorder,
    pub(super) error: Option<anyhow::Error>,
}

/// The recorder's thread: writes every frame the ground station hands it, in order. `delay` slows
/// it on purpose (`BST_RECORDER_DELAY_MS`), to test that a slow recorder loses nothing. A write
/// that fails (a full disk) ends it: the ground station then stops, and with it the run, which
/// says why.
pub(super) fn record(frames: std::sync::mpsc::Receiver<Frame>, mut recorder: Recorder, tick_s: f64, shared: &Shared, delay: Duration) -> RecordingEnd {
    // Linux keeps a nice value for each thread: this lowers the recorder's (and that of any
    // thread it starts), not the ground station's. A failure leaves it at the default.
    // SAFETY: plain system calls on this thread's own id.
    unsafe { libc::setpriority(libc::PRIO_PROCESS, libc::gettid() as libc::id_t, RECORDER_NICE) };
    for frame in frames {
        if !delay.is_zero() {
            std::thread::sleep(delay);
        }
        let (written, tick) = match frame {
            Frame::World(f) => {
                let written = recorder.world(&f);
                shared.recorded.store(recorder.ticks, Ordering::Relaxed);
                (written, f.tick)
            }
            Frame::Radio(f) => (recorder.radio(&f, tick_s), f.tick),
            Frame::Operator(t_ns, entry, area) => (recorder.operator(t_ns, &entry, area), recorder.ticks),
        };
        if let Err(e) = written {
            let error = e.context(format!("cannot write {} at tick {tick}", recorder.path().display()));
            return RecordingEnd { recorder, error: Some(error) };
        }
    }
    RecordingEnd { recorder, error: None }
}
