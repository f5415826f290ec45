//! The field log: on the buoy, what it saw and did, in an MCAP file that every command of the
//! testbed reads as it reads an emulated run's recording (`swarm-record`'s format).
//!
//! Where a channel means what the recording's means it is the same, with the same schema:
//! `/<node>/sensors` (what the hardware gave the software each cycle), `/<node>/thrusters`,
//! `/<node>/telemetry`. What only the water has is on channels of its own: `/<node>/nmea` (every
//! line from the GPS and compass as it came in, with the time it was read), `/<node>/motor` (the
//! motor controller's status: the battery, its watchdog), `/<node>/radio` (every message sent and
//! heard, and what became of it), `/<node>/mission` (each mission taken). And what a viewer draws,
//! on the recording's topics and schemas, from what the buoy believes (`field_view`): its fixes
//! and its estimate on the map (`/<node>/location`, `/<node>/location_believed`), itself and its
//! neighbours as it heard them (`/scene`), the mission's area (`/scene/area`, `/map/area`), the
//! coverage as far as it can tell (`/metrics`), and its events (`/events`, `/log`): one layout
//! opens a field log as it opens a recording. Log times are UTC on the GPS's clock, as the
//! recording's are (its `clock` metadata says when the swarm's time 0 was, as a count and in UTC).
//!
//! Bounded on disk: past `max_bytes` nothing more is written, and the file ends with a metadata
//! record that says what was dropped, by channel (`field_log`); a queue the disk fell behind on
//! drops too, and says so the same way. Safe on power loss: a chunk closes at least once a second
//! of wall time and goes to the disk with `fsync`, so a cut file reads to its last chunk. The
//! control loop never waits for the disk: it hands each message to a writer thread, or counts
//! it as dropped.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use foxglove::Encode;
use serde::{Deserialize, Serialize};
use swarm_core::wire::SimNanos;

/// `[field_log]` of the agent's configuration.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FieldLogConfig {
    pub path: PathBuf,
    /// The file's bound on disk, bytes (default 1 GiB: about 40 hours at 10 Hz).
    #[serde(default = "default_max_bytes")]
    pub max_bytes: u64,
}

impl FieldLogConfig {
    /// A log at `path` of the default bound.
    pub fn at(path: PathBuf) -> Self {
        Self { path, max_bytes: default_max_bytes() }
    }
}

fn default_max_bytes() -> u64 {
    1 << 30
}

/// The log's channels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Channel {
    Sensors,
    Thrusters,
    Telemetry,
    Nmea,
    Motor,
    Radio,
    Mission,
    Location,
    LocationBelieved,
    Scene,
    SceneArea,
    MapArea,
    Metrics,
    Events,
    Log,
}

/// How many channels a log has.
const CHANNELS: usize = 15;

impl Channel {
    const ALL: [Channel; CHANNELS] = [
        Channel::Sensors,
        Channel::Thrusters,
        Channel::Telemetry,
        Channel::Nmea,
        Channel::Motor,
        Channel::Radio,
        Channel::Mission,
        Channel::Location,
        Channel::LocationBelieved,
        Channel::Scene,
        Channel::SceneArea,
        Channel::MapArea,
        Channel::Metrics,
        Channel::Events,
        Channel::Log,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Channel::Sensors => "sensors",
            Channel::Thrusters => "thrusters",
            Channel::Telemetry => "telemetry",
            Channel::Nmea => "nmea",
            Channel::Motor => "motor",
            Channel::Radio => "radio",
            Channel::Mission => "mission",
            Channel::Location => "location",
            Channel::LocationBelieved => "location_believed",
            Channel::Scene => "scene",
            Channel::SceneArea => "scene/area",
            Channel::MapArea => "map/area",
            Channel::Metrics => "metrics",
            Channel::Events => "events",
            Channel::Log => "log",
        }
    }

    /// Its topic in a log of `node`: the buoy's own (`/b3/sensors`), or, for what the
    /// recording draws of the whole run, the recording's (`/scene`).
    pub fn topic(self, node: &str) -> String {
        match self {
            Channel::Scene | Channel::SceneArea | Channel::MapArea | Channel::Metrics | Channel::Events | Channel::Log => format!("/{}", self.name()),
            _ => format!("/{node}/{}", self.name()),
        }
    }

    fn schema(self) -> (String, String, Vec<u8>) {
        use swarm_record::*;
        match self {
            Channel::Sensors => schema_of::<Sensors>(),
            Channel::Thrusters => schema_of::<Thrusters>(),
            Channel::Telemetry => schema_of::<Telemetry>(),
            Channel::Nmea => schema_of::<NmeaLine>(),
            Channel::Motor => schema_of::<MotorReport>(),
            Channel::Radio => schema_of::<RadioMessage>(),
            Channel::Mission => schema_of::<MissionTaken>(),
            Channel::Location | Channel::LocationBelieved => schema_of::<foxglove::messages::LocationFix>(),
            Channel::Scene | Channel::SceneArea => schema_of::<foxglove::messages::SceneUpdate>(),
            Channel::MapArea => schema_of::<foxglove::messages::GeoJson>(),
            Channel::Metrics => schema_of::<Metrics>(),
            Channel::Events => schema_of::<Event>(),
            Channel::Log => schema_of::<foxglove::messages::Log>(),
        }
    }
}

/// When a message happened: at a time on the swarm's clock, or at an instant of the buoy's
/// monotonic clock that the log puts on the swarm's clock by the GPS's latest time.
#[derive(Debug, Clone, Copy)]
pub enum When {
    At(SimNanos),
    Read(Instant),
}

enum Msg {
    Message(Channel, When, Vec<u8>),
    /// The GPS gave the swarm's time `t` at instant `at`.
    Clock(SimNanos, Instant),
    /// The software is stopping: finish the file (a line's reader may still hold a handle).
    Close,
}

/// A handle to the log: cheap to clone, for the control loop and the lines' reader threads.
#[derive(Clone)]
pub struct FieldLog {
    tx: mpsc::SyncSender<Msg>,
    queue_dropped: Arc<[AtomicU64; CHANNELS]>,
    started: Instant,
}

/// The writer thread: [`Writer::close`] finishes the file.
pub struct Writer {
    thread: Option<std::thread::JoinHandle<anyhow::Result<()>>>,
    tx: mpsc::SyncSender<Msg>,
}

/// Messages the control loop may hand over before the disk must catch up: ten seconds of a buoy
/// at 10 Hz with its GPS at 5 Hz.
const QUEUE: usize = 4096;

impl FieldLog {
    /// Creates the file (and its folder) and starts its writer thread. `start_unix_ns` is the
    /// swarm's time 0 in UTC, as the GPS line's clock has it.
    pub fn open(config: &FieldLogConfig, node: &str, start_unix_ns: u64) -> anyhow::Result<(FieldLog, Writer)> {
        use anyhow::Context;
        if let Some(dir) = config.path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).with_context(|| format!("field log: cannot create {}", dir.display()))?;
        }
        let (path, file) = create_new(&config.path)?;
        if path != config.path {
            tracing::info!(path = %path.display(), "field log: an earlier one is there (a restart, a reboot): this one goes beside it");
        }
        let (tx, rx) = mpsc::sync_channel(QUEUE);
        let queue_dropped: Arc<[AtomicU64; CHANNELS]> = Arc::new(Default::default());
        let disk = DiskWriter::new(file, config, node, start_unix_ns, queue_dropped.clone())?;
        let thread = std::thread::Builder::new()
            .name("field-log".into())
            .spawn(move || {
                let done = disk.run(rx).with_context(|| format!("field log {}", path.display()));
                // Said when it happens (a full disk, a pulled card): the buoy goes on without its
                // log, what it hands over from now is counted as dropped, and its exit says so.
                if let Err(e) = &done {
                    tracing::error!("{e:#}: the field log stops here");
                }
                done
            })
            .context("field log: starting its writer")?;
        Ok((FieldLog { tx: tx.clone(), queue_dropped, started: Instant::now() }, Writer { thread: Some(thread), tx }))
    }

    /// Logs `value` on `channel`; never waits (a full queue drops it, counted).
    pub fn log<T: Encode>(&self, channel: Channel, when: When, value: &T) {
        if let Err(mpsc::TrySendError::Full(_) | mpsc::TrySendError::Disconnected(_)) = self.tx.try_send(Msg::Message(channel, when, swarm_record::encode(value))) {
            self.queue_dropped[channel as usize].fetch_add(1, Ordering::Relaxed);
        }
    }

    /// The GPS gave the swarm's time `t_ns` at `at`: what is logged by instant goes on it.
    pub fn clock(&self, t_ns: SimNanos, at: Instant) {
        let _ = self.tx.try_send(Msg::Clock(t_ns, at));
    }

    /// Seconds since the log was opened, by the monotonic clock.
    pub fn since_start_s(&self, at: Instant) -> f64 {
        at.saturating_duration_since(self.started).as_secs_f64()
    }
}

impl Writer {
    /// Finishes the file with what was handed over before, and waits for it.
    pub fn close(mut self) -> anyhow::Result<()> {
        self.finish()
    }

    fn finish(&mut self) -> anyhow::Result<()> {
        let _ = self.tx.send(Msg::Close);
        self.thread.take().map_or(Ok(()), |t| t.join().map_err(|_| anyhow::anyhow!("field log: its writer panicked"))?)
    }
}

/// On a way out that never closed it (an error), the file is finished all the same: what the
/// process does next may be to exit, which would cut it.
impl Drop for Writer {
    fn drop(&mut self) {
        if let Err(e) = self.finish() {
            tracing::warn!("{e:#}");
        }
    }
}

/// Creates `path`, or, where a log is there already (the software restarted, the buoy
/// rebooted), `<stem>-2.<ext>`, `-3`, ...: never over an earlier log.
fn create_new(path: &std::path::Path) -> anyhow::Result<(PathBuf, File)> {
    let (stem, ext) = (path.file_stem().unwrap_or_default().to_string_lossy(), path.extension().map(|e| format!(".{}", e.to_string_lossy())).unwrap_or_default());
    for n in 1..10_000 {
        let candidate = if n == 1 { path.to_owned() } else { path.with_file_name(format!("{stem}-{n}{ext}")) };
        match std::fs::OpenOptions::new().write(true).create_new(true).open(&candidate) {
            Ok(file) => return Ok((candidate, file)),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(anyhow::anyhow!("field log: cannot create {}: {e}", candidate.display())),
        }
    }
    anyhow::bail!("field log: 10,000 logs beside {} already", path.display())
}

/// A file that counts what it is given and whose flush reaches the disk.
struct Durable {
    file: File,
    written: Arc<AtomicU64>,
}

impl Write for Durable {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.file.write(buf)?;
        self.written.fetch_add(n as u64, Ordering::Relaxed);
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.file.sync_data()
    }
}

/// The writer asks where it is (it never seeks back: each chunk is written whole).
impl std::io::Seek for Durable {
    fn seek(&mut self, to: std::io::SeekFrom) -> std::io::Result<u64> {
        self.file.seek(to)
    }
}

/// Room kept below the bound for what closes the file: its summary (schemas, channels, a
/// chunk index entry for every chunk) and the drop counts.
fn reserve_bytes(chunks: u64) -> u64 {
    (16 << 10) + chunks * 200
}

/// What the file's buffer may hold that is not yet in the file.
const BUFFERED: u64 = 8 << 10;

struct DiskWriter {
    writer: mcap::Writer<BufWriter<Durable>>,
    /// Bytes in the file.
    written: Arc<AtomicU64>,
    channels: BTreeMap<Channel, u16>,
    sequences: BTreeMap<Channel, u32>,
    last_log: BTreeMap<Channel, u64>,
    node: String,
    start_unix_ns: u64,
    max_bytes: u64,
    clock: Option<(SimNanos, Instant)>,
    /// Message bytes handed to the chunk since it was last flushed (before compression).
    pending: u64,
    chunks: u64,
    last_flush: Instant,
    full_dropped: [u64; CHANNELS],
    queue_dropped: Arc<[AtomicU64; CHANNELS]>,
}

impl DiskWriter {
    fn new(file: File, config: &FieldLogConfig, node: &str, start_unix_ns: u64, queue_dropped: Arc<[AtomicU64; CHANNELS]>) -> anyhow::Result<Self> {
        let written = Arc::new(AtomicU64::new(0));
        let mut writer = swarm_record::write_options(1 << 20).create(BufWriter::with_capacity(BUFFERED as usize, Durable { file, written: written.clone() }))?;
        writer.write_metadata(&mcap::records::Metadata {
            name: swarm_record::CLOCK_METADATA.into(),
            metadata: BTreeMap::from([("start_unix_ns".to_owned(), start_unix_ns.to_string()), ("start_utc".to_owned(), swarm_record::utc_text(start_unix_ns))]),
        })?;
        writer.flush()?;
        Ok(Self {
            writer,
            written,
            channels: BTreeMap::new(),
            sequences: BTreeMap::new(),
            last_log: BTreeMap::new(),
            node: node.to_owned(),
            start_unix_ns,
            max_bytes: config.max_bytes,
            clock: None,
            pending: 0,
            chunks: 0,
            last_flush: Instant::now(),
            full_dropped: [0; CHANNELS],
            queue_dropped,
        })
    }

    fn run(mut self, rx: mpsc::Receiver<Msg>) -> anyhow::Result<()> {
        loop {
            match rx.recv_timeout(Duration::from_millis(250)) {
                Ok(Msg::Message(channel, when, bytes)) => self.message(channel, when, &bytes)?,
                Ok(Msg::Clock(t, at)) => self.clock = Some((t, at)),
                Ok(Msg::Close) | Err(mpsc::RecvTimeoutError::Disconnected) => break,
                Err(mpsc::RecvTimeoutError::Timeout) => {}
            }
            if self.pending > 0 && self.last_flush.elapsed() >= Duration::from_secs(1) {
                self.flush()?;
            }
        }
        self.finish()
    }

    fn flush(&mut self) -> anyhow::Result<()> {
        self.writer.flush()?;
        self.chunks += 1;
        self.pending = 0;
        self.last_flush = Instant::now();
        Ok(())
    }

    /// The swarm's time of `when`, never before the channel's last.
    fn time_of(&mut self, channel: Channel, when: When) -> u64 {
        let t = match (when, self.clock) {
            (When::At(t), _) => t,
            (When::Read(at), Some((t, anchor))) if at >= anchor => t + at.duration_since(anchor).as_nanos() as u64,
            (When::Read(at), Some((t, anchor))) => t.saturating_sub(anchor.duration_since(at).as_nanos() as u64),
            (When::Read(_), None) => 0,
        };
        let last = self.last_log.entry(channel).or_insert(0);
        *last = (*last).max(t);
        *last
    }

    fn message(&mut self, channel: Channel, when: When, bytes: &[u8]) -> anyhow::Result<()> {
        // In the file, in its buffer, and in the chunk in memory (counted before compression).
        let written = self.written.load(Ordering::Relaxed) + BUFFERED;
        let cost = bytes.len() as u64 + 64;
        if written + self.pending + cost + reserve_bytes(self.chunks + 1) > self.max_bytes {
            if self.full_dropped.iter().all(|n| *n == 0) {
                tracing::warn!(max_bytes = self.max_bytes, "field log full: nothing more is written; what is dropped is counted at its end");
            }
            self.full_dropped[channel as usize] += 1;
            return Ok(());
        }
        let id = match self.channels.get(&channel) {
            Some(id) => *id,
            None => {
                let (name, encoding, data) = channel.schema();
                let schema = self.writer.add_schema(&name, &encoding, &data)?;
                let id = self.writer.add_channel(schema, &channel.topic(&self.node), "protobuf", &BTreeMap::new())?;
                self.channels.insert(channel, id);
                id
            }
        };
        let t = self.time_of(channel, when);
        let sequence = self.sequences.entry(channel).or_insert(0);
        *sequence += 1;
        let at = self.start_unix_ns + t;
        let header = mcap::records::MessageHeader { channel_id: id, sequence: *sequence, log_time: at, publish_time: at };
        self.writer.write_to_known_channel(&header, bytes)?;
        self.pending += cost;
        Ok(())
    }

    /// What closes the file: the drop counts, then the summary.
    fn finish(mut self) -> anyhow::Result<()> {
        let mut dropped = BTreeMap::from([("max_bytes".to_owned(), self.max_bytes.to_string())]);
        for channel in Channel::ALL {
            let topic = channel.topic(&self.node);
            for (why, n) in [("full", self.full_dropped[channel as usize]), ("queue", self.queue_dropped[channel as usize].load(Ordering::Relaxed))] {
                if n > 0 {
                    dropped.insert(format!("{topic} {why}"), n.to_string());
                }
            }
        }
        self.writer.write_metadata(&mcap::records::Metadata { name: swarm_record::FIELD_LOG_METADATA.into(), metadata: dropped })?;
        self.writer.finish()?;
        // To the disk (the buffer's flush is the file's `fsync`).
        self.writer.into_inner().flush()?;
        Ok(())
    }
}

#[cfg(test)]
#[path = "field_log_tests.rs"]
mod tests;
