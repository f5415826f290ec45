//! The buoy's field hardware: its GPS receiver and compass as NMEA 0183 sentences on one serial
//! line, its motor controller (thrusters and battery gauge) on another (`docs/field-build.md`).
//!
//! This is the code path that goes on the water. In a rehearsal the world serves both lines on
//! pseudo-terminals; the agent cannot tell, and nothing here knows of the testbed.
//!
//! The control cycle follows the GPS: a cycle runs as each new epoch's RMC sentence comes in, and
//! if none comes for one and a half control periods (a lost or garbled sentence, a receiver that
//! stopped) it runs without a fix on the buoy's own clock. The clock is the GPS's: the time of
//! the latest RMC, plus the time since that sentence was read.

use std::fs::File;
use std::io::{Read, Write};
use std::os::fd::AsFd;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, mpsc};
use std::time::{Duration, Instant};

use nix::sys::termios::{self, BaudRate, ControlFlags, FlushArg, SetArg};
use serde::{Deserialize, Serialize};
use swarm_core::LatLon;
use swarm_core::serial::{FrameError, LineReader, MotorCommand, MotorStatus};
use swarm_core::wire::{FixQuality, GpsFix, SimNanos, Telemetry};
use swarm_link::LinkError;
use swarm_link::process::{catch_termination, termination_requested};
use tracing::{info, warn};

use crate::field_log::{Channel, FieldLog, When};
use crate::hal::{Cycle, Hardware};
use swarm_record::{MotorReport, NmeaLine};

/// One serial device.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PortConfig {
    pub path: PathBuf,
    pub baud: u32,
}

/// How long to wait for a device to appear at power-up (a USB adapter enumerating), by default.
pub fn default_open_timeout_s() -> f64 {
    30.0
}

pub fn default_start_unix_ns() -> u64 {
    swarm_core::serial::DEFAULT_START_UNIX_NS
}

/// The termios speed of a baud rate.
pub fn baud_rate(baud: u32) -> Option<BaudRate> {
    Some(match baud {
        4800 => BaudRate::B4800,
        9600 => BaudRate::B9600,
        19200 => BaudRate::B19200,
        38400 => BaudRate::B38400,
        57600 => BaudRate::B57600,
        115200 => BaudRate::B115200,
        230400 => BaudRate::B230400,
        _ => return None,
    })
}

/// What the buoy's two serial lines had to say, and what was wrong with it.
#[derive(Debug, Default)]
pub struct LineCounts {
    /// Well-formed sentences the buoy used.
    pub sentences: AtomicU64,
    pub bad_checksum: AtomicU64,
    /// Not a sentence, or a sentence whose fields do not parse.
    pub malformed: AtomicU64,
    /// Longer than a sentence may be: line ends lost.
    pub overlong: AtomicU64,
    /// Well-formed sentences of a kind the buoy does not use.
    pub ignored: AtomicU64,
}

impl LineCounts {
    fn add(&self, counter: &AtomicU64) {
        counter.fetch_add(1, Ordering::Relaxed);
    }

    fn summary(&self) -> String {
        let get = |c: &AtomicU64| c.load(Ordering::Relaxed);
        format!(
            "{} used, {} bad checksum, {} malformed, {} overlong, {} of kinds not used",
            get(&self.sentences),
            get(&self.bad_checksum),
            get(&self.malformed),
            get(&self.overlong),
            get(&self.ignored)
        )
    }
}

/// What the lines' reader threads hand to the control loop.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// An RMC sentence: the epoch's time (if the receiver has it), and the fix if it is valid.
    Rmc {
        time_ns: Option<SimNanos>,
        fix: Option<(LatLon, [f64; 2])>,
        read_at: Instant,
    },
    /// A true heading (HDT), in the buoy's convention: radians from east, counter-clockwise.
    Heading(f64),
    Status(MotorStatus),
    /// A device went away (its cable, or the world at the end of a rehearsal).
    HungUp(&'static str),
}

/// One NMEA line, as the buoy reads it: an event, nothing (a sentence it does not use), or why it
/// was dropped. The swarm's clock is the receiver's UTC less `start_unix_ns` (the mission's time
/// 0); a time before it is no time. Arbitrary bytes never panic.
pub fn decode_nmea(line: &[u8], read_at: Instant, start_unix_ns: u64, counts: &LineCounts) -> Option<Event> {
    let parsed = match nmea::parse_bytes(line) {
        Ok(p) => p,
        Err(nmea::Error::ChecksumMismatch { .. }) => {
            counts.add(&counts.bad_checksum);
            return None;
        }
        Err(_) => {
            counts.add(&counts.malformed);
            return None;
        }
    };
    match parsed {
        nmea::ParseResult::RMC(rmc) => {
            counts.add(&counts.sentences);
            let time_ns = match (rmc.fix_date, rmc.fix_time) {
                (Some(date), Some(time)) => since_start(date.and_time(time), start_unix_ns),
                _ => None,
            };
            let valid = !matches!(rmc.status_of_fix, nmea::sentences::rmc::RmcStatusOfFix::Invalid);
            let fix = match (valid, rmc.lat, rmc.lon) {
                (true, Some(lat), Some(lon)) if lat.is_finite() && lon.is_finite() => {
                    let sog_mps = f64::from(rmc.speed_over_ground.unwrap_or(0.0)) * KNOT_MPS;
                    let cog = f64::from(rmc.true_course.unwrap_or(0.0)).to_radians();
                    let velocity = [sog_mps * cog.sin(), sog_mps * cog.cos()];
                    velocity.iter().all(|v| v.is_finite()).then_some((LatLon { lat_deg: lat, lon_deg: lon }, velocity))
                }
                _ => None,
            };
            Some(Event::Rmc { time_ns, fix, read_at })
        }
        nmea::ParseResult::HDT(hdt) => match hdt.heading.map(f64::from).filter(|h| h.is_finite()) {
            Some(deg) => {
                counts.add(&counts.sentences);
                Some(Event::Heading((90.0 - deg).to_radians().rem_euclid(std::f64::consts::TAU)))
            }
            None => {
                counts.add(&counts.malformed);
                None
            }
        },
        _ => {
            counts.add(&counts.ignored);
            None
        }
    }
}

/// Metres per second in a knot.
pub const KNOT_MPS: f64 = 1852.0 / 3600.0;

fn since_start(utc: chrono::NaiveDateTime, start_unix_ns: u64) -> Option<SimNanos> {
    u64::try_from(utc.and_utc().timestamp_nanos_opt()?).ok()?.checked_sub(start_unix_ns)
}

/// Opens a serial device raw at `baud`, non-blocking (a write that would block is a full line,
/// dropped, never a stalled control loop), and throws away whatever it had buffered. Waits up to
/// `timeout` for the device to appear.
pub fn open_port(port: &PortConfig, timeout: Duration) -> Result<File, LinkError> {
    let speed = baud_rate(port.baud).ok_or_else(|| LinkError::Device(format!("{}: {} is not a baud rate this build sets", port.path.display(), port.baud)))?;
    let start = Instant::now();
    let file = loop {
        match open_raw(&port.path) {
            Ok(f) => break f,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound && start.elapsed() < timeout => std::thread::sleep(Duration::from_millis(50)),
            Err(e) => return Err(LinkError::Device(format!("opening {}: {e}", port.path.display()))),
        }
    };
    let configure = || -> nix::Result<()> {
        let mut t = termios::tcgetattr(file.as_fd())?;
        termios::cfmakeraw(&mut t);
        termios::cfsetspeed(&mut t, speed)?;
        t.control_flags |= ControlFlags::CLOCAL | ControlFlags::CREAD;
        termios::tcsetattr(file.as_fd(), SetArg::TCSANOW, &t)?;
        termios::tcflush(file.as_fd(), FlushArg::TCIFLUSH)
    };
    configure().map_err(|e| LinkError::Device(format!("configuring {} at {} baud: {e}", port.path.display(), port.baud)))?;
    Ok(file)
}

fn open_raw(path: &Path) -> std::io::Result<File> {
    use std::os::unix::fs::OpenOptionsExt;
    let flags = nix::fcntl::OFlag::O_NOCTTY | nix::fcntl::OFlag::O_NONBLOCK;
    std::fs::OpenOptions::new().read(true).write(true).custom_flags(flags.bits()).open(path)
}

/// Reads lines from `file` until `stop` or a hang-up, handing each to `each` with the time it was
/// read. Returns on a hang-up (`Err`) or once stopped.
fn read_lines(file: &File, stop: &AtomicBool, counts: &LineCounts, mut each: impl FnMut(&[u8], Instant)) -> std::io::Result<()> {
    use nix::poll::{PollFd, PollFlags, PollTimeout, poll};
    let mut reader = LineReader::default();
    let mut buf = [0u8; 512];
    while !stop.load(Ordering::Relaxed) && !termination_requested() {
        let mut fds = [PollFd::new(file.as_fd(), PollFlags::POLLIN)];
        match poll(&mut fds, PollTimeout::from(100u16)) {
            Ok(0) | Err(nix::errno::Errno::EINTR) => continue,
            Ok(_) => {}
            Err(e) => return Err(e.into()),
        }
        let revents = fds[0].revents().unwrap_or(PollFlags::empty());
        if !revents.contains(PollFlags::POLLIN) && revents.intersects(PollFlags::POLLHUP | PollFlags::POLLERR) {
            return Err(std::io::ErrorKind::BrokenPipe.into());
        }
        match (&*file).read(&mut buf) {
            Ok(0) => return Err(std::io::ErrorKind::UnexpectedEof.into()),
            Ok(n) => {
                let read_at = Instant::now();
                let before = reader.overlong_lines;
                reader.feed(&buf[..n], |line| each(line, read_at));
                counts.overlong.fetch_add(reader.overlong_lines - before, Ordering::Relaxed);
            }
            Err(e) if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::Interrupted) => {}
            Err(e) => return Err(e),
        }
    }
    Ok(())
}

/// The buoy's GPS, compass and motor controller over two serial lines.
pub struct Serial {
    events: mpsc::Receiver<Event>,
    motor: Arc<File>,
    stop: Arc<AtomicBool>,
    nmea_counts: Arc<LineCounts>,
    motor_counts: Arc<LineCounts>,
    period: Duration,
    /// The GPS time of the latest RMC, and when it was read.
    clock: Option<(SimNanos, Instant)>,
    last_epoch_ns: Option<SimNanos>,
    last_t_ns: SimNanos,
    last_cycle: Instant,
    last_heartbeat: Instant,
    heading_rad: Option<f64>,
    battery_fraction: f64,
    cycles: u64,
    cycles_without_fix: u64,
    seq: u32,
    commands_dropped: u64,
    log: Option<FieldLog>,
    /// The lines' reader threads: joined at the end (within a poll's 100 ms), so that the counts
    /// said and the field log hold every line read.
    readers: Vec<std::thread::JoinHandle<()>>,
}

impl Serial {
    /// Opens both lines (waiting up to `open_timeout` for each device) and arms the motor
    /// controller with a neutral command, which is how it knows the buoy's software is up.
    /// With `log`, every line read goes into the field log as it comes in.
    pub fn open(nmea: &PortConfig, motor: &PortConfig, control_hz: f64, open_timeout: Duration, start_unix_ns: u64, log: Option<FieldLog>) -> Result<Self, LinkError> {
        catch_termination().map_err(|e| LinkError::Device(format!("installing the termination handler: {e}")))?;
        let nmea_file = open_port(nmea, open_timeout)?;
        let motor_file = Arc::new(open_port(motor, open_timeout)?);
        let (tx, events) = mpsc::channel();
        let stop = Arc::new(AtomicBool::new(false));
        let nmea_counts = Arc::new(LineCounts::default());
        let motor_counts = Arc::new(LineCounts::default());
        let mut readers = Vec::with_capacity(2);
        {
            let (tx, stop, counts, log) = (tx.clone(), stop.clone(), nmea_counts.clone(), log.clone());
            let reader = std::thread::Builder::new()
                .name("nmea".into())
                .spawn(move || {
                    let result = read_lines(&nmea_file, &stop, &counts, |line, at| {
                        if let Some(log) = &log {
                            let read = NmeaLine { line: String::from_utf8_lossy(line).into_owned(), read_at_s: log.since_start_s(at) };
                            log.log(Channel::Nmea, When::Read(at), &read);
                        }
                        if let Some(e) = decode_nmea(line, at, start_unix_ns, &counts) {
                            let _ = tx.send(e);
                        }
                    });
                    if result.is_err() {
                        let _ = tx.send(Event::HungUp("the GPS line"));
                    }
                })
                .map_err(|e| LinkError::Device(format!("starting the NMEA reader: {e}")))?;
            readers.push(reader);
        }
        {
            let (file, stop, counts, log) = (motor_file.clone(), stop.clone(), motor_counts.clone(), log.clone());
            let reader = std::thread::Builder::new()
                .name("motor".into())
                .spawn(move || {
                    let result = read_lines(&file, &stop, &counts, |line, at| match MotorStatus::from_line(line) {
                        Ok(s) => {
                            counts.add(&counts.sentences);
                            if let Some(log) = &log {
                                let report = MotorReport { battery_fraction: s.battery_fraction, watchdog_tripped: s.watchdog_tripped, read_at_s: log.since_start_s(at) };
                                log.log(Channel::Motor, When::Read(at), &report);
                            }
                            let _ = tx.send(Event::Status(s));
                        }
                        Err(FrameError::Checksum) => counts.add(&counts.bad_checksum),
                        Err(_) => counts.add(&counts.malformed),
                    });
                    if result.is_err() {
                        let _ = tx.send(Event::HungUp("the motor controller's line"));
                    }
                })
                .map_err(|e| LinkError::Device(format!("starting the motor line's reader: {e}")))?;
            readers.push(reader);
        }
        let now = Instant::now();
        let mut serial = Self {
            events,
            motor: motor_file,
            stop,
            nmea_counts,
            motor_counts,
            period: Duration::from_secs_f64(1.0 / control_hz),
            clock: None,
            last_epoch_ns: None,
            last_t_ns: 0,
            last_cycle: now,
            last_heartbeat: now,
            heading_rad: None,
            battery_fraction: 1.0,
            cycles: 0,
            cycles_without_fix: 0,
            seq: 0,
            commands_dropped: 0,
            log,
            readers,
        };
        serial.send_command([0.0; 3]);
        info!(nmea = %nmea.path.display(), motor = %motor.path.display(), "serial lines open, motor controller armed");
        Ok(serial)
    }

    fn send_command(&mut self, thrusters: [f64; 3]) {
        self.seq = self.seq.wrapping_add(1);
        let line = MotorCommand { seq: self.seq, thrusters }.to_line();
        // One write of a whole line; a full line (the controller not reading) drops it.
        if (&*self.motor).write(line.as_bytes()).map_or(true, |n| n != line.len()) {
            self.commands_dropped += 1;
        }
    }

    fn cycle(&mut self, gps: Option<GpsFix>) -> Cycle {
        let now = Instant::now();
        let t_ns = self.clock.map_or(0, |(t, at)| t + now.duration_since(at).as_nanos() as u64).max(self.last_t_ns + 1);
        self.last_t_ns = t_ns;
        self.last_cycle = now;
        self.cycles += 1;
        if gps.is_none() {
            self.cycles_without_fix += 1;
        }
        Cycle { tick: self.cycles, t_ns, gps, heading_rad: self.heading_rad.take(), battery_fraction: self.battery_fraction, radio_delivered: None }
    }
}

impl Hardware for Serial {
    fn next_cycle(&mut self) -> Result<Option<Cycle>, LinkError> {
        let slice = Duration::from_millis(100);
        loop {
            if termination_requested() {
                return Ok(None);
            }
            let now = Instant::now();
            // Until the GPS has given the time there is no cycle to run: keep the controller armed.
            let due = if self.clock.is_some() { self.last_cycle + self.period.mul_f64(1.5) } else { now + slice };
            if self.clock.is_some() && now >= due {
                return Ok(Some(self.cycle(None)));
            }
            if self.clock.is_none() && now.duration_since(self.last_heartbeat) >= Duration::from_millis(500) {
                self.last_heartbeat = now;
                self.send_command([0.0; 3]);
            }
            match self.events.recv_timeout(due.saturating_duration_since(now).min(slice)) {
                Ok(Event::Rmc { time_ns, fix, read_at }) => {
                    let Some(t) = time_ns else { continue };
                    if self.clock.is_none() {
                        info!(mission_ms = t / 1_000_000, "the GPS gave the time");
                    }
                    self.clock = Some((t, read_at));
                    if let Some(log) = &self.log {
                        log.clock(t, read_at);
                    }
                    if self.last_epoch_ns.is_some_and(|last| t <= last) {
                        continue;
                    }
                    self.last_epoch_ns = Some(t);
                    let gps = fix.map(|(position, velocity_mps)| GpsFix { position, quality: FixQuality::Fix3D, t_ns: t, velocity_mps });
                    return Ok(Some(self.cycle(gps)));
                }
                Ok(Event::Heading(h)) => self.heading_rad = Some(h),
                Ok(Event::Status(s)) => self.battery_fraction = s.battery_fraction,
                Ok(Event::HungUp(line)) => {
                    warn!("{line} hung up: stopping");
                    return Ok(None);
                }
                Err(mpsc::RecvTimeoutError::Timeout) => {}
                Err(mpsc::RecvTimeoutError::Disconnected) => return Ok(None),
            }
        }
    }

    fn command(&mut self, thrusters: [f64; 3], _radio_sent: Vec<u64>, _telemetry: &Telemetry) -> Result<(), LinkError> {
        self.send_command(thrusters);
        Ok(())
    }
}

impl Drop for Serial {
    fn drop(&mut self) {
        // Thrusters off before the software goes.
        self.send_command([0.0; 3]);
        self.stop.store(true, Ordering::Relaxed);
        for reader in self.readers.drain(..) {
            let _ = reader.join();
        }
        info!(
            cycles = self.cycles,
            cycles_without_fix = self.cycles_without_fix,
            commands_dropped = self.commands_dropped,
            "serial lines closed; NMEA: {}; motor controller: {}",
            self.nmea_counts.summary(),
            self.motor_counts.summary()
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use swarm_core::serial::{DEFAULT_START_UNIX_NS, frame};

    fn decode(body: &str) -> (Option<Event>, LineCounts) {
        let counts = LineCounts::default();
        let line = frame(body);
        let e = decode_nmea(line.trim_end().as_bytes(), Instant::now(), DEFAULT_START_UNIX_NS, &counts);
        (e, counts)
    }

    #[test]
    fn rmc_gives_the_fix_its_velocity_and_the_swarm_clock() {
        // 1 day, 00:00:12.30 after the epoch; 2 knots due east.
        let (e, counts) = decode("GPRMC,000012.30,A,0120.400000,N,10355.800000,E,2.000,90.0,020126,,,A");
        let Some(Event::Rmc { time_ns, fix, .. }) = e else { panic!("{e:?}") };
        assert_eq!(time_ns, Some(86_400_000_000_000 + 12_300_000_000));
        let (p, v) = fix.expect("a valid fix");
        assert!((p.lat_deg - (1.0 + 20.4 / 60.0)).abs() < 1e-9 && (p.lon_deg - (103.0 + 55.8 / 60.0)).abs() < 1e-9, "{p:?}");
        assert!((v[0] - 2.0 * KNOT_MPS).abs() < 1e-6 && v[1].abs() < 1e-6, "{v:?}");
        assert_eq!(counts.sentences.load(Ordering::Relaxed), 1);
        // A void RMC still tells the time, but has no fix.
        let (e, _) = decode("GPRMC,000013.30,V,,,,,,,020126,,,N");
        assert!(matches!(e, Some(Event::Rmc { time_ns: Some(_), fix: None, .. })), "{e:?}");
        // A mission that starts at 2018-06-20T09:30:00Z (1,529,487,000 s after the Unix epoch):
        // ten seconds into it, and a time before it, which is no time.
        let line = frame("GPRMC,093010.00,A,0120.400000,N,10355.800000,E,0.000,0.0,200618,,,A");
        let e = decode_nmea(line.trim_end().as_bytes(), Instant::now(), 1_529_487_000_000_000_000, &LineCounts::default());
        assert!(matches!(e, Some(Event::Rmc { time_ns: Some(10_000_000_000), .. })), "{e:?}");
        let e = decode_nmea(line.trim_end().as_bytes(), Instant::now(), 1_529_487_011_000_000_000, &LineCounts::default());
        assert!(matches!(e, Some(Event::Rmc { time_ns: None, .. })), "{e:?}");
    }

    #[test]
    fn speed_and_course_become_east_and_north() {
        // 4 knots towards the south-west: both components negative, of equal size.
        let (e, _) = decode("GPRMC,000000.00,A,0120.400000,N,10355.800000,E,4.000,225.0,010126,,,A");
        let Some(Event::Rmc { fix: Some((_, v)), .. }) = e else { panic!("{e:?}") };
        let each = 4.0 * KNOT_MPS / std::f64::consts::SQRT_2;
        assert!((v[0] + each).abs() < 1e-6 && (v[1] + each).abs() < 1e-6, "{v:?}");
        // Due north at 1 knot.
        let (e, _) = decode("GPRMC,000000.00,A,0120.400000,N,10355.800000,E,1.000,0.0,010126,,,A");
        let Some(Event::Rmc { fix: Some((_, v)), .. }) = e else { panic!("{e:?}") };
        assert!(v[0].abs() < 1e-9 && (v[1] - KNOT_MPS).abs() < 1e-9, "{v:?}");
    }

    #[test]
    fn every_baud_rate_the_scenario_allows_is_set_and_no_other() {
        let expected = [BaudRate::B4800, BaudRate::B9600, BaudRate::B19200, BaudRate::B38400, BaudRate::B57600, BaudRate::B115200, BaudRate::B230400];
        for (baud, rate) in swarm_core::serial::BAUD_RATES.iter().zip(expected) {
            assert_eq!(baud_rate(*baud), Some(rate), "{baud}");
        }
        for odd in [0, 300, 12345, 460800] {
            assert_eq!(baud_rate(odd), None, "{odd}");
        }
        assert!(default_open_timeout_s() >= 10.0, "a USB adapter may take seconds to enumerate");
    }

    #[test]
    fn hdt_is_turned_into_the_buoys_heading_convention() {
        for (true_deg, rad) in [(0.0, std::f64::consts::FRAC_PI_2), (90.0, 0.0), (180.0, 1.5 * std::f64::consts::PI)] {
            let (e, _) = decode(&format!("HCHDT,{true_deg:.1},T"));
            let Some(Event::Heading(h)) = e else { panic!("{e:?}") };
            assert!((h - rad).abs() < 1e-6, "{true_deg} deg true: {h}");
        }
    }

    #[test]
    fn garbled_lines_are_counted_and_dropped() {
        let counts = LineCounts::default();
        let mut line = frame("HCHDT,12.5,T").trim_end().as_bytes().to_vec();
        line[8] ^= 0x04;
        assert_eq!(decode_nmea(&line, Instant::now(), DEFAULT_START_UNIX_NS, &counts), None);
        assert_eq!(decode_nmea(b"$GPRMC,garbage", Instant::now(), DEFAULT_START_UNIX_NS, &counts), None);
        assert_eq!(decode_nmea(b"\xff\xfe", Instant::now(), DEFAULT_START_UNIX_NS, &counts), None);
        assert_eq!(counts.bad_checksum.load(Ordering::Relaxed), 1);
        assert_eq!(counts.malformed.load(Ordering::Relaxed), 2);
        assert_eq!(counts.sentences.load(Ordering::Relaxed), 0);
    }

    proptest::proptest! {
        /// Whatever the GPS line carries, decoding returns.
        #[test]
        fn arbitrary_bytes_on_the_gps_line_never_panic(bytes in proptest::collection::vec(proptest::prelude::any::<u8>(), 0..120)) {
            let _ = decode_nmea(&bytes, Instant::now(), DEFAULT_START_UNIX_NS, &LineCounts::default());
            let mut with_start = b"$GP".to_vec();
            with_start.extend_from_slice(&bytes);
            let _ = decode_nmea(&with_start, Instant::now(), DEFAULT_START_UNIX_NS, &LineCounts::default());
        }

        /// A sentence with a correct checksum and arbitrary fields, as a faulty receiver would
        /// send it, never panics either.
        #[test]
        fn checksummed_nonsense_never_panics(kind in proptest::sample::select(vec!["GPRMC", "GPGGA", "HCHDT"]), fields in "[0-9A-Z.,-]{0,60}") {
            let line = frame(&format!("{kind},{fields}"));
            let _ = decode_nmea(line.trim_end().as_bytes(), Instant::now(), DEFAULT_START_UNIX_NS, &LineCounts::default());
        }
    }
}

#[cfg(test)]
#[path = "field_real_receivers.rs"]
mod real_receivers;
