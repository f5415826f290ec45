//! The operator in the loop: commands during a run, from the scenario's `[[operator]]` entries, a
//! replayed `operator.toml`, or live over the run's control socket (`orchestrator ctl RUN ...`).
//!
//! The ground station takes them at a tick: the [`Console`] turns each into the mission it sends
//! next (`area`, `recall`, `hold`, `resume`, `stop`: a new mission, signed and sent over the
//! emulated radio) or a fault for the world and the radio emulator, and writes it to the run's
//! `operator.toml` with the tick's simulated time, so that the same commands replay at the same
//! ticks. The control socket is `RUN/ctl.sock` (mode 0600): one JSON object a line, one line of
//! answer (`ok: ...` or `error: ...`).

use std::io::{BufRead, BufReader, Read, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::Duration;

use swarm_core::TargetSpec;
use swarm_core::wire::{Fault, Mission, MissionMode, SimNanos};

use swarm_scenario::Loaded;
use swarm_scenario::operator::{CommandKind, OperatorEntry};

/// The control socket's name in the run directory.
pub const SOCKET: &str = "ctl.sock";
/// The longest line the control socket reads.
pub const MAX_LINE: usize = 16 * 1024;
/// How long a connection may take to send its whole line.
const READ_TIMEOUT: Duration = Duration::from_secs(2);
/// Connections served at once; more are refused until one ends.
pub const MAX_CONNECTIONS: usize = 64;
/// How long the socket waits for the ground station to take a command before it answers.
const APPLY_TIMEOUT: Duration = Duration::from_secs(10);

/// A command from the socket, with where to say what became of it.
pub struct Live {
    pub entry: OperatorEntry,
    pub reply: mpsc::Sender<String>,
}

/// What the ground station does at a tick for the operator.
#[derive(Debug, Default)]
pub struct Orders {
    /// A new mission to send now (the rebroadcast aside).
    pub mission: Option<Mission>,
    pub faults: Vec<Fault>,
    /// Each command taken at this tick, and the target area it put in force (for the
    /// recording's metrics).
    pub applied: Vec<(OperatorEntry, Option<(SimNanos, TargetSpec)>)>,
}

/// The ground station's mission state and the operator's schedule.
pub struct Console {
    scenario: Loaded,
    /// The plan's legs, as the ground station would send them without an operator.
    legs: Vec<Mission>,
    leg: Option<usize>,
    current: Mission,
    /// The scheduled entries not yet taken, in order.
    schedule: std::collections::VecDeque<OperatorEntry>,
    live: Option<mpsc::Receiver<Live>>,
    log: Option<std::fs::File>,
    /// What `operator.toml` holds so far: bytes and commands.
    logged: (u64, usize),
    tick_s: f64,
    node_names: Vec<String>,
}

impl Console {
    pub fn new(scenario: &Loaded, legs: Vec<Mission>, tick_s: f64, live: Option<mpsc::Receiver<Live>>, log: Option<&Path>) -> anyhow::Result<Self> {
        let header = swarm_scenario::operator::file_header(&scenario.path);
        let log = match log {
            Some(path) => {
                let mut f = std::fs::File::create(path)?;
                f.write_all(header.as_bytes())?;
                Some(f)
            }
            None => None,
        };
        Ok(Self {
            current: Mission { seq: 0, ..legs[0].clone() },
            schedule: scenario.operator_schedule().into(),
            scenario: scenario.clone(),
            legs,
            leg: None,
            live,
            log,
            logged: (header.len() as u64, 0),
            tick_s,
            node_names: crate::plan::fleet::fleet(scenario, 0).0.into_iter().map(|b| b.node).collect(),
        })
    }

    /// The tick at which an entry scheduled at `at_s` takes effect: the first at or after it.
    fn tick_of(&self, at_s: f64) -> u64 {
        let ticks = at_s / self.tick_s;
        // A time written from a tick (`k * tick_s`) is that tick, whatever its last bits.
        if (ticks - ticks.round()).abs() < 1e-6 { ticks.round() as u64 } else { ticks.ceil() as u64 }
    }

    /// The mission in force, as last sent.
    pub fn current(&self) -> &Mission {
        &self.current
    }

    /// Takes the plan's leg and the operator's commands due at `tick`.
    pub fn tick(&mut self, tick: u64, t_ns: SimNanos) -> anyhow::Result<Orders> {
        let mut orders = Orders::default();
        let mut changed = false;
        let leg = self.legs.iter().rposition(|m| m.start_ns <= t_ns).unwrap_or(0);
        if self.leg != Some(leg) {
            self.leg = Some(leg);
            self.current.target = self.legs[leg].target.clone();
            self.current.start_ns = self.legs[leg].start_ns;
            changed = true;
        }
        let mut due = Vec::new();
        while self.schedule.front().is_some_and(|e| self.tick_of(e.at_s) <= tick) {
            due.push((self.schedule.pop_front().expect("checked"), None));
        }
        if let Some(live) = &self.live {
            while let Ok(l) = live.try_recv() {
                due.push((l.entry, Some(l.reply)));
            }
        }
        // The tick's time to the nanosecond: what is written reads back as that tick (76 x 0.1 is
        // 7.6000000000000005, and was written so).
        let t_s = (tick as f64 * self.tick_s * 1e9).round() / 1e9;
        for (mut entry, reply) in due {
            entry.at_s = t_s;
            let written = format!("\n{}\n", swarm_scenario::operator::to_toml(&entry).trim_end());
            if let Some(reply) = &reply
                && (self.logged.0 + written.len() as u64 > swarm_scenario::operator::MAX_OPERATOR_BYTES || self.logged.1 >= swarm_scenario::MAX_OPERATOR_ENTRIES)
            {
                let _ = reply.send(format!("error: the run has taken {} commands ({} bytes of operator.toml): no more, so that what it wrote replays", self.logged.1, self.logged.0));
                continue;
            }
            let mut area = None;
            match entry.command {
                CommandKind::Area => {
                    let table = entry.area.as_ref().expect("checked: area has its table");
                    let target = self.scenario.target_of(table, "area")?;
                    self.current.target = target.clone();
                    self.current.start_ns = t_ns;
                    self.current.mode = MissionMode::Cover;
                    area = Some((t_ns, target));
                }
                CommandKind::Recall => self.current.mode = MissionMode::Recall,
                CommandKind::Hold => self.current.mode = MissionMode::Hold,
                CommandKind::Resume => self.current.mode = MissionMode::Cover,
                CommandKind::Stop => self.current.mode = MissionMode::Stop,
                CommandKind::Kill => orders.faults.push(Fault::Kill { id: self.buoy_id(&entry)? }),
                CommandKind::Restart => {
                    let boot_s = entry.seconds.unwrap_or(swarm_scenario::operator::RESTART_BOOT_S);
                    orders.faults.push(Fault::Restart { id: self.buoy_id(&entry)?, rejoin_tick: tick + 1 + (boot_s / self.tick_s).ceil() as u64 });
                }
                CommandKind::GpsOutage => orders.faults.push(Fault::GpsOutage { id: self.buoy_id(&entry)?, seconds: entry.seconds.unwrap_or(0.0) }),
                CommandKind::Jam => {
                    orders.faults.push(Fault::Jam { seconds: entry.seconds.unwrap_or(0.0), center_m: entry.center_m.unwrap_or_default(), radius_m: entry.radius_m.unwrap_or(f64::MAX) })
                }
                CommandKind::Partition => orders.faults.push(Fault::Partition { groups: entry.groups.clone().unwrap_or_default(), seconds: entry.seconds.unwrap_or(0.0) }),
            }
            changed |= entry.command.is_mission();
            if let Some(log) = &mut self.log {
                log.write_all(written.as_bytes())?;
                log.flush()?;
            }
            self.logged = (self.logged.0 + written.len() as u64, self.logged.1 + 1);
            if let Some(reply) = reply {
                let _ = reply.send(format!("ok: {} at t = {t_s:.1} s (tick {tick})", entry.describe()));
            }
            orders.applied.push((entry, area));
        }
        if changed {
            self.current.seq += 1;
            self.current.issued_ns = t_ns;
            orders.mission = Some(self.current.clone());
        }
        Ok(orders)
    }

    fn buoy_id(&self, entry: &OperatorEntry) -> anyhow::Result<u32> {
        let name = entry.buoy.as_deref().unwrap_or_default();
        self.node_names.iter().position(|n| n == name).map(|i| i as u32).ok_or_else(|| anyhow::anyhow!("no buoy {name:?}"))
    }
}

/// The control socket: until `stop`, each connection on a thread of its own (at most
/// [`MAX_CONNECTIONS`] at once: one more takes the slot of the connection silent longest, or is
/// told to try again if every one has sent its command), each one line of JSON (an
/// [`OperatorEntry`] without `at_s`), checked as a scenario's entry would be, handed to the
/// ground station, and answered with what it made of it. Garbage, a line too long, or a
/// connection that has not sent its whole line within [`READ_TIMEOUT`] (however it trickles)
/// gets an error, and the run goes on: no connection holds up another.
pub fn serve(listener: UnixListener, scenario: Loaded, to_ground: mpsc::Sender<Live>, stop: &AtomicBool) {
    let _ = listener.set_nonblocking(true);
    // The connections open: each one's start, its stream (to end it) and whether its command
    // has come whole. When all the slots are taken, the one silent longest gives its slot up to
    // the newcomer (a held connection once locked the operator out).
    let slots: std::sync::Mutex<Vec<(u64, UnixStream, Arc<AtomicBool>)>> = std::sync::Mutex::new(Vec::new());
    let mut next_key = 0u64;
    std::thread::scope(|scope| {
        while !stop.load(Ordering::Relaxed) {
            match listener.accept() {
                Ok((mut stream, _)) => {
                    let mut open = slots.lock().unwrap_or_else(|e| e.into_inner());
                    if open.len() >= MAX_CONNECTIONS {
                        match open.iter().enumerate().filter(|(_, (_, _, said))| !said.load(Ordering::Relaxed)).min_by_key(|(_, (at, _, _))| *at).map(|(i, _)| i) {
                            Some(i) => {
                                let (_, silent, _) = open.remove(i);
                                let _ = silent.shutdown(std::net::Shutdown::Both);
                            }
                            None => {
                                let _ = stream.write_all(format!("error: {MAX_CONNECTIONS} commands are being carried out already; try again\n").as_bytes());
                                continue;
                            }
                        }
                    }
                    let said = Arc::new(AtomicBool::new(false));
                    let Ok(handle) = stream.try_clone() else { continue };
                    let key = next_key;
                    next_key += 1;
                    open.push((key, handle, said.clone()));
                    drop(open);
                    let (scenario, to_ground, slots) = (&scenario, to_ground.clone(), &slots);
                    let _ = std::thread::Builder::new().name("ctl-connection".into()).spawn_scoped(scope, move || {
                        let answer = answer(&stream, scenario, &to_ground, &said);
                        let _ = stream.write_all(format!("{answer}\n").as_bytes());
                        slots.lock().unwrap_or_else(|e| e.into_inner()).retain(|(at, _, _)| *at != key);
                    });
                }
                Err(_) => std::thread::sleep(Duration::from_millis(20)),
            }
        }
    });
}

/// One line from `stream`, all of it within `deadline`: however slowly the bytes come, the
/// connection has that long in all.
fn read_line_by(stream: &UnixStream, deadline: std::time::Instant) -> Result<String, String> {
    let _ = stream.set_nonblocking(false);
    let mut line = Vec::new();
    let mut byte = [0u8; 512];
    let mut reader = stream;
    loop {
        let left = deadline.saturating_duration_since(std::time::Instant::now());
        if left.is_zero() {
            return Err(format!("error: no whole command within {} s", READ_TIMEOUT.as_secs()));
        }
        let _ = stream.set_read_timeout(Some(left));
        match reader.read(&mut byte) {
            Ok(0) if line.is_empty() => return Err("error: no command".into()),
            Ok(0) => break,
            Ok(n) => {
                line.extend_from_slice(&byte[..n]);
                if line.len() > MAX_LINE {
                    return Err(format!("error: a command is one line of at most {MAX_LINE} bytes"));
                }
                if let Some(end) = line.iter().position(|b| *b == b'\n') {
                    line.truncate(end);
                    break;
                }
            }
            Err(e) if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) => {
                return Err(format!("error: no whole command within {} s", READ_TIMEOUT.as_secs()));
            }
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(format!("error: reading the command: {e}")),
        }
    }
    String::from_utf8(line).map_err(|_| "error: not a command: not UTF-8".to_owned())
}

fn answer(stream: &UnixStream, scenario: &Loaded, to_ground: &mpsc::Sender<Live>, said: &AtomicBool) -> String {
    let line = match read_line_by(stream, std::time::Instant::now() + READ_TIMEOUT) {
        Ok(line) => line,
        Err(e) => return e,
    };
    said.store(true, Ordering::Relaxed);
    let mut entry: OperatorEntry = match serde_json::from_str(line.trim()) {
        Ok(e) => e,
        Err(e) => return format!("error: not a command: {e}"),
    };
    entry.at_s = 0.0;
    // The one check a command gets wherever it comes from: what is taken here replays.
    if let Err(e) = scenario.check_operator_entry(&entry, "operator") {
        return format!("error: {}: {}", e.field.trim_start_matches("operator."), e.message);
    }
    let (reply, answered) = mpsc::channel();
    if to_ground.send(Live { entry, reply }).is_err() {
        return "error: the run is ending".into();
    }
    answered.recv_timeout(APPLY_TIMEOUT).unwrap_or_else(|_| format!("ok: queued; the ground station has not taken it within {} s", APPLY_TIMEOUT.as_secs()))
}

/// Opens the run's control socket, readable and writable by its owner only.
pub fn listen(run_dir: &Path) -> anyhow::Result<(UnixListener, PathBuf)> {
    use std::os::unix::fs::PermissionsExt;
    let path = run_dir.join(SOCKET);
    let _ = std::fs::remove_file(&path);
    let listener = UnixListener::bind(&path).map_err(|e| anyhow::anyhow!("cannot open the control socket {}: {e}", path.display()))?;
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600))?;
    Ok((listener, path))
}

/// `orchestrator ctl`: sends one command to a running run, and returns its answer.
pub fn send(run_dir: &Path, entry: &OperatorEntry) -> anyhow::Result<String> {
    let path = run_dir.join(SOCKET);
    let mut stream =
        UnixStream::connect(&path).map_err(|e| anyhow::anyhow!("no run is listening at {}: {e} (is the run still going, and is {} its output directory?)", path.display(), run_dir.display()))?;
    stream.set_read_timeout(Some(APPLY_TIMEOUT + Duration::from_secs(5)))?;
    let mut json = serde_json::to_value(entry)?;
    if let Some(o) = json.as_object_mut() {
        o.remove("at_s");
    }
    stream.write_all(format!("{json}\n").as_bytes())?;
    let mut answer = String::new();
    if let Err(e) = BufReader::new(stream).read_line(&mut answer) {
        anyhow::bail!("no answer from the run ({e}): the command may still be carried out; {} says what was", run_dir.join("operator.toml").display());
    }
    let answer = answer.trim().to_owned();
    anyhow::ensure!(!answer.is_empty(), "the run closed the connection without an answer");
    if let Some(why) = answer.strip_prefix("error: ") {
        anyhow::bail!("{why}");
    }
    Ok(answer)
}

#[cfg(test)]
mod tests {
    use super::*;

    const SCENARIO: &str = "[area]\nshape = \"disk\"\nradius_m = 10.0\n\n[run]\nduration_s = 100.0\ntick_hz = 10.0\n\n\
        [[fleet]]\nclass = \"v1\"\ncount = 3\nlaunch_m = [0.0, 0.0]\n\n\
        [[mission.plan]]\nat_s = 50.0\narea = { shape = \"disk\", radius_m = 20.0 }\n\n\
        [[operator]]\nat_s = 12.3\ncommand = \"hold\"\n\n\
        [[operator]]\nat_s = 12.35\ncommand = \"jam\"\nseconds = 2.0\n\n\
        [[operator]]\nat_s = 60.0\ncommand = \"resume\"\n";

    fn console() -> (Console, mpsc::Sender<Live>) {
        let loaded = swarm_scenario::parse(Path::new("s.toml"), SCENARIO.into()).unwrap();
        let legs = crate::plan::fleet::missions(&loaded).unwrap();
        let (tx, rx) = mpsc::channel();
        (Console::new(&loaded, legs, 0.1, Some(rx), None).unwrap(), tx)
    }

    #[test]
    fn commands_take_effect_at_their_ticks_and_a_leg_keeps_the_operators_mode() {
        let (mut c, live) = console();
        let ns = |t: f64| swarm_core::wire::nanos(t);
        // Tick 0 sends the first leg: sequence 1, covering.
        let o = c.tick(0, 0).unwrap();
        assert_eq!(o.mission.as_ref().map(|m| (m.seq, m.mode)), Some((1, MissionMode::Cover)));
        assert!(c.tick(1, ns(0.1)).unwrap().mission.is_none(), "nothing new, nothing sent (the rebroadcast is the ground station's)");
        // 12.3 s is tick 123 exactly, whatever its last bits; 12.35 s is due at the next tick after.
        assert!(c.tick(122, ns(12.2)).unwrap().applied.is_empty());
        let o = c.tick(123, ns(12.3)).unwrap();
        assert_eq!(o.mission.as_ref().map(|m| (m.seq, m.mode)), Some((2, MissionMode::Hold)));
        assert!(o.faults.is_empty());
        let o = c.tick(124, ns(12.4)).unwrap();
        assert_eq!(o.faults, [Fault::Jam { seconds: 2.0, center_m: [0.0, 0.0], radius_m: f64::MAX }]);
        assert!(o.mission.is_none(), "a fault is not a mission");
        assert_eq!(o.applied[0].0.at_s, 12.4, "the entry is stamped with the tick that took it");
        // The plan's second leg at 50 s: the new area goes out, still holding.
        let o = c.tick(500, ns(50.0)).unwrap();
        let m = o.mission.unwrap();
        assert_eq!((m.seq, m.mode, m.start_ns), (3, MissionMode::Hold, ns(50.0)));
        assert!(matches!(m.target, TargetSpec::Disk(d) if d.radius_m == 20.0));
        // A live command, taken at the next tick and answered.
        let (reply, answer) = mpsc::channel();
        live.send(Live { entry: OperatorEntry::new(CommandKind::Recall), reply }).unwrap();
        let o = c.tick(501, ns(50.1)).unwrap();
        assert_eq!(o.mission.map(|m| (m.seq, m.mode)), Some((4, MissionMode::Recall)));
        assert_eq!(answer.recv().unwrap(), "ok: recall at t = 50.1 s (tick 501)");
        assert_eq!(c.tick(600, ns(60.0)).unwrap().mission.map(|m| (m.seq, m.mode)), Some((5, MissionMode::Cover)));
    }
}
