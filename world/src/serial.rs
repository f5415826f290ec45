//! The world's side of the field build's serial lines (`docs/field-build.md`): for each buoy, a
//! GPS receiver and compass that talk NMEA 0183 and a motor controller, on pseudo-terminals.
//!
//! The world's tick decides what each device says (from the same sensor models as in lockstep);
//! a writer thread per buoy puts it on the line at the line's baud rate (a line is delivered
//! whole when its last byte would have arrived, and lines queue behind each other), and a reader
//! thread takes the agent's thruster commands as they come. The motor controller holds its last
//! valid command, and zero once none has come for its watchdog's time.
//!
//! The line can be noisy: a fraction of the NMEA sentences are lost, and a fraction garbled (one
//! bit flipped, or cut short so that it runs into the next), drawn from the run's seed.

use std::fs::File;
use std::io::{Read, Write};
use std::os::fd::AsFd;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, mpsc};
use std::time::{Duration, Instant};

use anyhow::Context;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use swarm_core::serial::{LineReader, MotorCommand, MotorStatus, frame, line_time_s};
use swarm_core::wire::{GpsFix, SensorFrame, SimNanos};
use tracing::info;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SerialConfig {
    /// Where the devices' links are made: `<node>.nmea` and `<node>.motor`.
    pub dir: PathBuf,
    pub nmea_baud: u32,
    pub motor_baud: u32,
    /// Fraction of the NMEA sentences garbled on the line, and lost on it.
    pub garbled: f64,
    pub dropped: f64,
    /// The motor controller holds the thrusters at zero when no valid command has come for this
    /// long, s (of the wall clock: it is hardware).
    pub watchdog_s: f64,
    /// How often the motor controller reports the battery, Hz (of simulated time).
    pub status_hz: f64,
    /// How often the GPS receiver gives a fix, Hz: it says so even in an outage, with a void fix.
    pub gps_rate_hz: f64,
    /// Simulated time 0 in UTC, ns since the Unix epoch: the receiver's clock.
    #[serde(default = "default_start_unix_ns")]
    pub start_unix_ns: u64,
}

fn default_start_unix_ns() -> u64 {
    swarm_core::serial::DEFAULT_START_UNIX_NS
}

/// The link names of a buoy's two devices in `dir`.
pub fn device_paths(dir: &Path, node: &str) -> (PathBuf, PathBuf) {
    (dir.join(format!("{node}.nmea")), dir.join(format!("{node}.motor")))
}

/// A latitude as NMEA writes it, `ddmm.mmmmmm,N`, to a millionth of a minute (2 mm).
fn latitude(deg: f64) -> String {
    let (d, m) = degrees_minutes(deg.abs());
    format!("{d:02}{m},{}", if deg < 0.0 { 'S' } else { 'N' })
}

fn longitude(deg: f64) -> String {
    let (d, m) = degrees_minutes(deg.abs());
    format!("{d:03}{m},{}", if deg < 0.0 { 'W' } else { 'E' })
}

fn degrees_minutes(deg: f64) -> (u64, String) {
    let micro_minutes = (deg * 60e6).round() as u64;
    let (d, mm) = (micro_minutes / 60_000_000, micro_minutes % 60_000_000);
    (d, format!("{:02}.{:06}", mm / 1_000_000, mm % 1_000_000))
}

/// `hhmmss.ss` and `ddmmyy` (UTC) of `unix_ns`, ns since the Unix epoch.
fn time_and_date(unix_ns: u64) -> (String, String) {
    const DAY_NS: u64 = 86_400_000_000_000;
    let cs = (unix_ns % DAY_NS) / 10_000_000;
    let time = format!("{:02}{:02}{:02}.{:02}", cs / 360_000, cs / 6_000 % 60, cs / 100 % 60, cs % 100);
    let date = chrono::NaiveDate::default() + chrono::Days::new(unix_ns / DAY_NS);
    use chrono::Datelike;
    (time, format!("{:02}{:02}{:02}", date.day(), date.month(), date.year() % 100))
}

/// The receiver's sentences for one epoch: GGA then RMC; void ones without a fix. Simulated
/// time 0 is `start_unix_ns` in UTC.
pub fn gps_sentences(start_unix_ns: u64, t: SimNanos, fix: Option<&GpsFix>) -> [String; 2] {
    match fix {
        Some(f) => {
            let (time, date) = time_and_date(start_unix_ns + f.t_ns);
            let (lat, lon) = (latitude(f.position.lat_deg), longitude(f.position.lon_deg));
            let [east, north] = f.velocity_mps;
            let sog_kn = east.hypot(north) * 3600.0 / 1852.0;
            let cog_deg = east.atan2(north).to_degrees().rem_euclid(360.0);
            [frame(&format!("GPGGA,{time},{lat},{lon},1,12,0.8,0.0,M,0.0,M,,")), frame(&format!("GPRMC,{time},A,{lat},{lon},{sog_kn:.3},{cog_deg:.1},{date},,,A"))]
        }
        None => {
            let (time, date) = time_and_date(start_unix_ns + t);
            [frame(&format!("GPGGA,{time},,,,,0,00,99.9,,,,,,")), frame(&format!("GPRMC,{time},V,,,,,,,{date},,,N"))]
        }
    }
}

/// The compass's sentence: true heading, degrees clockwise from north, from the world's heading
/// (radians counter-clockwise from east).
pub fn heading_sentence(heading_rad: f64) -> String {
    let deg = (90.0 - heading_rad.to_degrees()).rem_euclid(360.0);
    frame(&format!("HCHDT,{deg:.2},T"))
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Port {
    Nmea,
    Motor,
}

/// What the world has the devices say, and what came of it.
#[derive(Debug, Default)]
pub struct Counts {
    pub nmea_sentences: AtomicU64,
    pub garbled: AtomicU64,
    pub dropped: AtomicU64,
    /// Lines that found the line backed up by more than a second (a rate the baud cannot carry).
    pub overrun: AtomicU64,
    /// Lines the pseudo-terminal would not take: nobody reading.
    pub unread: AtomicU64,
    pub commands: AtomicU64,
    pub bad_commands: AtomicU64,
}

struct Device {
    lines: mpsc::Sender<(Port, Vec<u8>)>,
    /// The latest valid command, and when it came.
    latest: Arc<Mutex<Option<(MotorCommand, Instant)>>>,
    counts: Arc<Counts>,
    next_status_ns: SimNanos,
    next_gps_ns: SimNanos,
    links: [PathBuf; 2],
    /// The line's noise, a stream per buoy.
    rng: ChaCha8Rng,
}

/// Every buoy's devices.
pub struct Lines {
    config: SerialConfig,
    devices: Vec<Device>,
    stop: Arc<AtomicBool>,
    nodes: Vec<String>,
}

/// A pseudo-terminal: its master (the world's end) and its slave's path (the agent's device). The
/// world keeps the slave open too, so that the master never sees a hang-up while an agent
/// restarts.
fn pty() -> anyhow::Result<(File, File, PathBuf)> {
    use nix::sys::termios;
    let pair = nix::pty::openpty(None, None).context("opening a pseudo-terminal")?;
    // The buoy's own devices: nobody else's to write to (a pty's slave is group-writable).
    nix::sys::stat::fchmod(std::os::fd::AsRawFd::as_raw_fd(&pair.slave), nix::sys::stat::Mode::from_bits_truncate(0o600))?;
    let mut t = termios::tcgetattr(pair.slave.as_fd())?;
    termios::cfmakeraw(&mut t);
    termios::tcsetattr(pair.slave.as_fd(), termios::SetArg::TCSANOW, &t)?;
    let path = nix::unistd::ttyname(pair.slave.as_fd()).context("naming a pseudo-terminal")?;
    use std::os::fd::AsRawFd;
    let master = pair.master.as_raw_fd();
    let flags = nix::fcntl::OFlag::from_bits_truncate(nix::fcntl::fcntl(master, nix::fcntl::FcntlArg::F_GETFL)?);
    nix::fcntl::fcntl(master, nix::fcntl::FcntlArg::F_SETFL(flags | nix::fcntl::OFlag::O_NONBLOCK))?;
    Ok((File::from(pair.master), File::from(pair.slave), path))
}

impl Lines {
    /// Opens two pseudo-terminals per node, links them as `<node>.nmea` and `<node>.motor` in the
    /// configured directory, and starts their threads.
    pub fn open(config: &SerialConfig, nodes: &[String], seed: u64) -> anyhow::Result<Self> {
        std::fs::create_dir_all(&config.dir).with_context(|| format!("creating {}", config.dir.display()))?;
        let stop = Arc::new(AtomicBool::new(false));
        let mut devices = Vec::with_capacity(nodes.len());
        for node in nodes {
            let (nmea_master, nmea_slave, nmea_path) = pty()?;
            let (motor_master, motor_slave, motor_path) = pty()?;
            let (nmea_link, motor_link) = device_paths(&config.dir, node);
            for (target, link) in [(&nmea_path, &nmea_link), (&motor_path, &motor_link)] {
                let _ = std::fs::remove_file(link);
                std::os::unix::fs::symlink(target, link).with_context(|| format!("linking {} to {}", link.display(), target.display()))?;
            }
            let motor_master = Arc::new(motor_master);
            let counts = Arc::new(Counts::default());
            let latest = Arc::new(Mutex::new(None));
            let (tx, rx) = mpsc::channel();
            {
                let (motor, counts, bauds) = (motor_master.clone(), counts.clone(), (config.nmea_baud, config.motor_baud));
                std::thread::Builder::new().name(format!("{node}-tx")).spawn(move || {
                    let _keep = (nmea_slave, motor_slave);
                    write_lines(rx, &nmea_master, &motor, bauds, &counts)
                })?;
            }
            {
                let (motor, counts, latest, stop) = (motor_master.clone(), counts.clone(), latest.clone(), stop.clone());
                std::thread::Builder::new().name(format!("{node}-rx")).spawn(move || read_commands(&motor, &latest, &counts, &stop))?;
            }
            let rng = ChaCha8Rng::seed_from_u64(seed ^ 0x7365_7269_616c ^ ((devices.len() as u64) << 32));
            devices.push(Device { lines: tx, latest, counts, next_status_ns: 0, next_gps_ns: 0, links: [nmea_link, motor_link], rng });
        }
        info!(buoys = nodes.len(), dir = %config.dir.display(), nmea_baud = config.nmea_baud, motor_baud = config.motor_baud, "serial devices up");
        Ok(Self { config: config.clone(), devices, stop, nodes: nodes.to_vec() })
    }

    /// What buoy `i`'s devices say at this tick: the compass's heading, the receiver's epoch if
    /// one is due (a void one in an outage), the motor controller's status if due.
    pub fn tick(&mut self, i: usize, now: SimNanos, sensed: &SensorFrame, battery_empty: bool) {
        let mut nmea = Vec::with_capacity(3);
        if let Some(h) = sensed.heading_rad {
            nmea.push(heading_sentence(h));
        }
        let device = &mut self.devices[i];
        if sensed.gps.is_some() || now >= device.next_gps_ns {
            nmea.extend(gps_sentences(self.config.start_unix_ns, now, sensed.gps.as_ref()));
            device.next_gps_ns = now + swarm_core::wire::nanos(1.0 / self.config.gps_rate_hz) - 1;
        }
        for s in nmea {
            device.counts.nmea_sentences.fetch_add(1, Ordering::Relaxed);
            // Two draws a sentence, whatever it holds: which sentences the line loses or garbles,
            // and where, is the same in every run of a seed.
            let (u, x): (f64, u64) = (device.rng.random(), device.rng.random());
            let mut bytes = s.into_bytes();
            if u < self.config.dropped {
                device.counts.dropped.fetch_add(1, Ordering::Relaxed);
                continue;
            }
            if u < self.config.dropped + self.config.garbled {
                device.counts.garbled.fetch_add(1, Ordering::Relaxed);
                // Between `$` and the line end: a flipped bit, or the rest of the line lost.
                let at = 1 + (x % (bytes.len() as u64 - 3)) as usize;
                if (x >> 40) & 1 == 0 {
                    bytes[at] ^= 1 << ((x >> 32) % 7);
                } else {
                    bytes.truncate(at);
                }
            }
            let _ = device.lines.send((Port::Nmea, bytes));
        }
        if now >= device.next_status_ns {
            let watchdog_tripped = self.command(i).is_none();
            let device = &mut self.devices[i];
            device.next_status_ns = now + swarm_core::wire::nanos(1.0 / self.config.status_hz);
            let status = MotorStatus { battery_fraction: sensed.battery_fraction, watchdog_tripped, battery_empty };
            let _ = device.lines.send((Port::Motor, status.to_line().into_bytes()));
        }
    }

    /// What the motor controller of buoy `i` drives its thrusters with: the latest valid
    /// command, unless its watchdog has tripped.
    pub fn command(&self, i: usize) -> Option<[f64; 3]> {
        let latest = *self.devices[i].latest.lock().expect("latest command");
        latest.filter(|(_, at)| at.elapsed().as_secs_f64() <= self.config.watchdog_s).map(|(c, _)| c.thrusters)
    }

    /// How long since buoy `i`'s last valid command; `None`: none since it was started (or
    /// [`Lines::forget`] was called).
    pub fn silent_for(&self, i: usize) -> Option<Duration> {
        self.devices[i].latest.lock().expect("latest command").map(|(_, at)| at.elapsed())
    }

    /// Buoys on the lines.
    pub fn len(&self) -> usize {
        self.devices.len()
    }

    pub fn is_empty(&self) -> bool {
        self.devices.is_empty()
    }

    /// Forgets buoy `i`'s commands: its software has been restarted, and its new process must arm
    /// the controller again.
    pub fn forget(&self, i: usize) {
        *self.devices[i].latest.lock().expect("latest command") = None;
    }
}

impl Drop for Lines {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for (node, d) in self.nodes.iter().zip(&self.devices) {
            let c = &d.counts;
            let get = |a: &AtomicU64| a.load(Ordering::Relaxed);
            info!(
                node,
                nmea_sentences = get(&c.nmea_sentences),
                garbled = get(&c.garbled),
                dropped = get(&c.dropped),
                overrun = get(&c.overrun),
                unread = get(&c.unread),
                commands = get(&c.commands),
                bad_commands = get(&c.bad_commands),
                "serial lines closed"
            );
            for link in &d.links {
                let _ = std::fs::remove_file(link);
            }
        }
    }
}

/// The writer thread: each line goes out once the line is free, and is delivered when its last
/// byte would have arrived at the line's baud rate. Ends when the world drops its sender.
fn write_lines(rx: mpsc::Receiver<(Port, Vec<u8>)>, nmea: &File, motor: &File, (nmea_baud, motor_baud): (u32, u32), counts: &Counts) {
    let mut free_at = [Instant::now(); 2];
    while let Ok((port, bytes)) = rx.recv() {
        let (k, file, baud) = match port {
            Port::Nmea => (0, nmea, nmea_baud),
            Port::Motor => (1, motor, motor_baud),
        };
        let now = Instant::now();
        let start = free_at[k].max(now);
        if start.duration_since(now) > Duration::from_secs(1) {
            counts.overrun.fetch_add(1, Ordering::Relaxed);
            continue;
        }
        let done = start + Duration::from_secs_f64(line_time_s(bytes.len(), baud));
        free_at[k] = done;
        std::thread::sleep(done.saturating_duration_since(Instant::now()));
        match { file }.write(&bytes) {
            Ok(n) if n == bytes.len() => {}
            _ => {
                counts.unread.fetch_add(1, Ordering::Relaxed);
            }
        }
    }
}

/// The reader thread: the agent's thruster commands, as they come.
fn read_commands(motor: &File, latest: &Mutex<Option<(MotorCommand, Instant)>>, counts: &Counts, stop: &AtomicBool) {
    use nix::poll::{PollFd, PollFlags, PollTimeout, poll};
    let mut reader = LineReader::default();
    let mut buf = [0u8; 512];
    while !stop.load(Ordering::Relaxed) {
        let mut fds = [PollFd::new(motor.as_fd(), PollFlags::POLLIN)];
        match poll(&mut fds, PollTimeout::from(100u16)) {
            Ok(n) if n > 0 => {}
            Ok(_) | Err(nix::errno::Errno::EINTR) => continue,
            Err(_) => return,
        }
        match { motor }.read(&mut buf) {
            Ok(n) if n > 0 => {
                let at = Instant::now();
                reader.feed(&buf[..n], |line| match MotorCommand::from_line(line) {
                    Ok(c) => {
                        counts.commands.fetch_add(1, Ordering::Relaxed);
                        *latest.lock().expect("latest command") = Some((c, at));
                    }
                    Err(_) => {
                        counts.bad_commands.fetch_add(1, Ordering::Relaxed);
                    }
                });
            }
            // Nobody has the device open (an agent between two lives): wait for one.
            _ => std::thread::sleep(Duration::from_millis(50)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use swarm_core::LatLon;
    use swarm_core::serial::{DEFAULT_START_UNIX_NS, GGA_MAX_BYTES, HDT_MAX_BYTES, RMC_MAX_BYTES};
    use swarm_core::wire::FixQuality;

    #[test]
    fn sentences_fit_the_standard_and_their_budget() {
        let fix = GpsFix { position: LatLon { lat_deg: -89.999_999_9, lon_deg: -179.999_999_9 }, quality: FixQuality::Fix3D, t_ns: 86_399_990_000_000, velocity_mps: [-99.0, -99.0] };
        let [gga, rmc] = gps_sentences(DEFAULT_START_UNIX_NS, fix.t_ns, Some(&fix));
        assert!(gga.len() <= GGA_MAX_BYTES && rmc.len() <= RMC_MAX_BYTES, "{gga}{rmc}");
        assert!(heading_sentence(-0.001).len() <= HDT_MAX_BYTES);
        assert!(rmc.starts_with("$GPRMC,235959.99,A,8959.999994,S,17959.999994,W,"), "{rmc}");
        let [vgga, vrmc] = gps_sentences(DEFAULT_START_UNIX_NS, 0, None);
        assert!(vgga.len() <= GGA_MAX_BYTES && vrmc.len() <= RMC_MAX_BYTES);
        assert_eq!(vrmc, frame("GPRMC,000000.00,V,,,,,,,010126,,,N"));
        // Minutes that round up to 60 carry into the degrees.
        assert_eq!(latitude(1.999_999_999_9), "0200.000000,N");
    }

    #[test]
    fn the_date_rolls_over_at_midnight() {
        let (time, date) = time_and_date(DEFAULT_START_UNIX_NS + 31 * 86_400_000_000_000 + 3_723_450_000_000);
        assert_eq!((time.as_str(), date.as_str()), ("010203.45", "010226"));
        // 2024 is a leap year: 28 February 23:59:59.99, then 29 February; and the Unix epoch.
        let feb = 1_709_164_799_990_000_000;
        assert_eq!(time_and_date(feb), ("235959.99".to_owned(), "280224".to_owned()));
        assert_eq!(time_and_date(feb + 10_000_000), ("000000.00".to_owned(), "290224".to_owned()));
        assert_eq!(time_and_date(0), ("000000.00".to_owned(), "010170".to_owned()));
    }
}
