//! The recording's messages: protobuf, each channel with its real schema (a `FileDescriptorSet`
//! derived from these types), so that Foxglove lists every field to plot; `/scene` uses
//! Foxglove's own `foxglove.SceneUpdate`. [`Decoder`] turns any message of a recording back into
//! JSON with the schema the file carries, for the tests, `orchestrator dump` and anyone's scripts.

use std::collections::BTreeMap;

mod pick;
mod recover;
pub mod stream;
pub mod view;

use foxglove::Encode;
use foxglove::prost_types::field_descriptor_proto::{Label, Type};
use foxglove::prost_types::{DescriptorProto, FileDescriptorSet};
pub use pick::{Picked, Picker};
use prost::Message;
pub use recover::{Recovered, recover};
use serde_json::{Map, Value, json};

/// `/truth`: every buoy's true state at a tick.
#[derive(Encode)]
pub struct Truth {
    pub tick: u64,
    pub t_s: f64,
    pub buoys: Vec<BuoyTruth>,
}

#[derive(Encode)]
pub struct BuoyTruth {
    pub id: u32,
    pub alive: bool,
    pub x: f64,
    pub y: f64,
    pub vx: f64,
    pub vy: f64,
    pub heading_rad: f64,
    /// The hull's heave, m above the mean surface (a wave follower's: the surface's elevation
    /// under it; 0 on a flat sea).
    pub heave_m: f64,
    /// The surface's slope under the hull along the waves, rise over run: the hull's tilt.
    pub surface_slope: f64,
}

/// `/<buoy>/sensors`: what the world told the buoy this tick.
#[derive(Encode)]
pub struct Sensors {
    pub gps: Option<Gps>,
    pub heading_rad: Option<f64>,
    pub battery: f64,
}

#[derive(Encode)]
pub struct Gps {
    pub lat_deg: f64,
    pub lon_deg: f64,
    /// `no_fix`, `fix_2d` or `fix_3d`.
    pub quality: String,
}

/// `/<buoy>/thrusters`: the commands, each in [-1, 1].
#[derive(Encode)]
pub struct Thrusters {
    pub commands: Vec<f64>,
}

/// `/<buoy>/telemetry`: what the buoy said of itself.
#[derive(Encode)]
pub struct Telemetry {
    /// Its position estimate, m (empty: none yet).
    pub estimate_m: Vec<f64>,
    pub desired_velocity_mps: Vec<f64>,
    pub neighbours: u32,
    pub neighbours_heard: u32,
    pub beacons_received: u64,
    pub mission_seq: Option<u64>,
    /// Radio messages dropped since start, by reason.
    pub rejected: Vec<Count>,
}

#[derive(Encode)]
pub struct Count {
    pub reason: String,
    pub count: u64,
}

impl Gps {
    pub fn of(fix: &swarm_core::wire::GpsFix) -> Self {
        Gps { lat_deg: fix.position.lat_deg, lon_deg: fix.position.lon_deg, quality: fix.quality.name().into() }
    }
}

impl Telemetry {
    /// The recording's form of what a buoy says of itself.
    pub fn of(m: &swarm_core::wire::Telemetry) -> Self {
        Telemetry {
            estimate_m: m.estimate_m.map(Vec::from).unwrap_or_default(),
            desired_velocity_mps: m.desired_velocity_mps.to_vec(),
            neighbours: m.neighbours,
            neighbours_heard: m.neighbours_heard,
            beacons_received: m.beacons_received,
            mission_seq: m.mission_seq,
            rejected: m.rejected.by_reason().filter(|(_, n)| *n > 0).map(|(why, count)| Count { reason: why.name().into(), count }).collect(),
        }
    }
}

/// `/<buoy>/disturbance`: the world's forces and errors on the buoy.
#[derive(Encode)]
pub struct Disturbance {
    pub wind_mps: Vec<f64>,
    pub current_mps: Vec<f64>,
    /// Error of the GPS fix delivered this tick, m (empty: none was).
    pub gps_error_m: Vec<f64>,
    pub gps_outage: bool,
    pub battery_fraction: f64,
    pub battery_empty: bool,
    /// It has run aground on the site's shore.
    pub grounded: bool,
}

/// `/events`: something happened (`event` says what); the other fields as it applies.
#[derive(Encode, Default)]
pub struct Event {
    pub event: String,
    /// When it happened: s of simulated time, and in UTC (`2026-01-01T00:00:07.500Z`). Its own,
    /// for a viewer stamps a live message with the server's latest time, and one that joins late
    /// gets the events so far all at once.
    pub t_s: f64,
    pub utc: String,
    pub node: Option<String>,
    pub reason: Option<String>,
    pub count: Option<u64>,
    pub key: Option<String>,
    pub bytes: Option<u32>,
    pub from_tick: Option<u64>,
    pub to_tick: Option<u64>,
}

/// A time in UTC to the millisecond, `2026-01-01T00:00:07.500Z`, from ns since the Unix epoch.
pub fn utc_text(unix_ns: u64) -> String {
    let secs = unix_ns / 1_000_000_000;
    let millis = (unix_ns % 1_000_000_000) / 1_000_000;
    // The civil date of a day count (H. Hinnant, "chrono-Compatible Low-Level Date Algorithms").
    let z = (secs / 86_400) as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    let s = secs % 86_400;
    format!("{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}.{millis:03}Z", s / 3600, s / 60 % 60, s % 60)
}

/// `/metrics`: the paper's two performance measures over the live buoys.
#[derive(Encode)]
pub struct Metrics {
    pub p_t: f64,
    pub p_c: f64,
    pub alive: u32,
    /// Delivered over attempted receptions by live nodes since the previous sample (none: no
    /// traffic).
    pub delivery_ratio: Option<f64>,
    /// Whether the summary's means count this sample (from `run.metrics_from_s` on): a plot of
    /// it marks the window. None where no means are taken (a field log).
    pub counted: Option<bool>,
}

/// `/radio/transmissions`: every transmission of a tick and its fate at each receiver in reach.
#[derive(Encode)]
pub struct Transmissions {
    pub tick: u64,
    pub transmissions: Vec<Transmission>,
}

#[derive(Encode)]
pub struct Transmission {
    pub from: String,
    pub key: String,
    pub bytes: u32,
    pub relay_of: Option<String>,
    pub hops: u32,
    pub start_s: f64,
    pub end_s: f64,
    pub receptions: Vec<Reception>,
    /// Live nodes beyond the model's reach.
    pub out_of_range: u32,
}

/// One receiver's fate. Delivered at the message's own time plus `latency_s` (the tick's time is
/// when the sender handed it to its radio). The distance to 1/1024 m and the latency to 2^-30 s
/// (0.93 ns), each a binary fraction, so that the double's low bits are zeros that zstd removes:
/// the exact values' bits (and `at_s`, gone) were 15% of `paper-field-22.toml`'s recording.
#[derive(Encode)]
pub struct Reception {
    pub to: String,
    pub distance_m: f64,
    /// `delivered`, `duplicate` or `dropped`.
    pub fate: String,
    pub reason: Option<String>,
    pub latency_s: Option<f64>,
}

/// `x` to the nearest multiple of 2^-`bits`: exact in binary (a power of two scales a double
/// exactly), so the mantissa's bits below it are zero.
pub fn binary_rounded(x: f64, bits: i32) -> f64 {
    let scale = f64::from(bits).exp2();
    (x * scale).round() / scale
}

/// `/radio/links`: per link, over the last window.
#[derive(Encode)]
pub struct Links {
    pub window_s: f64,
    pub links: Vec<Link>,
}

#[derive(Encode)]
pub struct Link {
    pub from: String,
    pub to: String,
    pub delivery_ratio: f64,
    pub packets: u64,
    pub mean_latency_s: f64,
}

/// Turns a recording's protobuf messages into JSON, by the schemas the recording carries.
#[derive(Default)]
pub struct Decoder {
    /// Message types by full name (`package.Name`).
    pub(crate) messages: BTreeMap<String, DescriptorProto>,
    /// Enum values by enum type's full name.
    enums: BTreeMap<String, BTreeMap<i32, String>>,
}

#[derive(Debug, thiserror::Error)]
pub enum DecodeError {
    #[error("schema {0}: not a protobuf FileDescriptorSet")]
    Schema(String),
    #[error("no message type {0} in the schema")]
    Unknown(String),
    #[error("message {0}: cut short or not this type")]
    Truncated(String),
}

impl Decoder {
    /// Learns the types of a schema record's data (a `FileDescriptorSet`).
    pub fn add_schema(&mut self, name: &str, data: &[u8]) -> Result<(), DecodeError> {
        let set = FileDescriptorSet::decode(data).map_err(|_| DecodeError::Schema(name.to_owned()))?;
        for file in set.file {
            let package = file.package.clone().unwrap_or_default();
            let prefix = if package.is_empty() { String::new() } else { format!("{package}.") };
            for m in file.message_type {
                self.add_message(&prefix, m);
            }
            for e in file.enum_type {
                self.add_enum(&prefix, &e);
            }
        }
        Ok(())
    }

    fn add_message(&mut self, prefix: &str, m: DescriptorProto) {
        let full = format!("{prefix}{}", m.name());
        for nested in &m.nested_type {
            self.add_message(&format!("{full}."), nested.clone());
        }
        for e in &m.enum_type {
            self.add_enum(&format!("{full}."), e);
        }
        self.messages.insert(full, m);
    }

    fn add_enum(&mut self, prefix: &str, e: &foxglove::prost_types::EnumDescriptorProto) {
        let values = e.value.iter().map(|v| (v.number(), v.name().to_owned())).collect();
        self.enums.insert(format!("{prefix}{}", e.name()), values);
    }

    /// A message of type `name` as a JSON object: every field of the type, absent scalars at
    /// their default, absent optional fields and sub-messages `null`, enums by name.
    pub fn decode(&self, name: &str, bytes: &[u8]) -> Result<Value, DecodeError> {
        let name = name.trim_start_matches('.');
        let m = self.messages.get(name).ok_or_else(|| DecodeError::Unknown(name.to_owned()))?;
        let cut = || DecodeError::Truncated(name.to_owned());
        let mut fields: BTreeMap<i32, Vec<Value>> = BTreeMap::new();
        let mut at = 0;
        while at < bytes.len() {
            let tag = varint(bytes, &mut at).ok_or_else(cut)?;
            let (number, wire) = ((tag >> 3) as i32, tag & 7);
            let field = m.field.iter().find(|f| f.number() == number);
            let raw: Raw = match wire {
                0 => Raw::Varint(varint(bytes, &mut at).ok_or_else(cut)?),
                1 => Raw::Fixed64(u64::from_le_bytes(take(bytes, &mut at, 8).ok_or_else(cut)?.try_into().expect("8 bytes"))),
                2 => {
                    let len = varint(bytes, &mut at).ok_or_else(cut)? as usize;
                    Raw::Bytes(take(bytes, &mut at, len).ok_or_else(cut)?)
                }
                5 => Raw::Fixed32(u32::from_le_bytes(take(bytes, &mut at, 4).ok_or_else(cut)?.try_into().expect("4 bytes"))),
                _ => return Err(cut()),
            };
            let Some(field) = field else { continue };
            let values = self.values(name, field, raw).ok_or_else(cut)?;
            fields.entry(number).or_default().extend(values);
        }
        let mut out = Map::new();
        for f in &m.field {
            let got = fields.remove(&f.number());
            let value = if f.label() == Label::Repeated {
                Value::Array(got.unwrap_or_default())
            } else if let Some(mut v) = got {
                v.pop().expect("at least one")
            } else if f.proto3_optional() || f.r#type() == Type::Message {
                Value::Null
            } else {
                default_of(f.r#type())
            };
            out.insert(f.name().to_owned(), value);
        }
        Ok(Value::Object(out))
    }

    /// The value(s) of one occurrence of a field (several: a packed repeated scalar).
    /// The full name that `type_name`, as written in message `scope`, refers to: protobuf's
    /// scoping, innermost first.
    pub(crate) fn resolve(&self, scope: &str, type_name: &str, known: impl Fn(&str) -> bool) -> Option<String> {
        if let Some(full) = type_name.strip_prefix('.') {
            return Some(full.to_owned());
        }
        let mut scope = scope;
        loop {
            let candidate = if scope.is_empty() { type_name.to_owned() } else { format!("{scope}.{type_name}") };
            if known(&candidate) {
                return Some(candidate);
            }
            if scope.is_empty() {
                return None;
            }
            scope = scope.rsplit_once('.').map_or("", |(outer, _)| outer);
        }
    }

    fn values(&self, scope: &str, f: &foxglove::prost_types::FieldDescriptorProto, raw: Raw) -> Option<Vec<Value>> {
        use Type::*;
        let t = f.r#type();
        if let Raw::Bytes(b) = raw {
            match t {
                String => return Some(vec![Value::String(std::string::String::from_utf8_lossy(b).into_owned())]),
                Bytes => return Some(vec![json!(b)]),
                Message => {
                    let full = self.resolve(scope, f.type_name(), |n| self.messages.contains_key(n))?;
                    return self.decode(&full, b).ok().map(|v| vec![v]);
                }
                _ => {
                    // Packed scalars.
                    let width = match t {
                        Double | Fixed64 | Sfixed64 => Some(8),
                        Float | Fixed32 | Sfixed32 => Some(4),
                        _ => None,
                    };
                    let mut out = Vec::new();
                    let mut at = 0;
                    while at < b.len() {
                        let raw = match width {
                            Some(8) => Raw::Fixed64(u64::from_le_bytes(take(b, &mut at, 8)?.try_into().ok()?)),
                            Some(_) => Raw::Fixed32(u32::from_le_bytes(take(b, &mut at, 4)?.try_into().ok()?)),
                            None => Raw::Varint(varint(b, &mut at)?),
                        };
                        out.push(self.scalar(scope, f, raw)?);
                    }
                    return Some(out);
                }
            }
        }
        Some(vec![self.scalar(scope, f, raw)?])
    }

    fn scalar(&self, scope: &str, f: &foxglove::prost_types::FieldDescriptorProto, raw: Raw) -> Option<Value> {
        use Type::*;
        Some(match (f.r#type(), raw) {
            (Double, Raw::Fixed64(v)) => json!(f64::from_bits(v)),
            (Float, Raw::Fixed32(v)) => json!(f32::from_bits(v)),
            (Fixed64, Raw::Fixed64(v)) => json!(v),
            (Sfixed64, Raw::Fixed64(v)) => json!(v as i64),
            (Fixed32, Raw::Fixed32(v)) => json!(v),
            (Sfixed32, Raw::Fixed32(v)) => json!(v as i32),
            (Bool, Raw::Varint(v)) => json!(v != 0),
            (Uint64 | Uint32, Raw::Varint(v)) => json!(v),
            (Int64, Raw::Varint(v)) => json!(v as i64),
            (Int32, Raw::Varint(v)) => json!(v as i64 as i32),
            (Sint32 | Sint64, Raw::Varint(v)) => json!(((v >> 1) as i64) ^ -((v & 1) as i64)),
            (Enum, Raw::Varint(v)) => match self.resolve(scope, f.type_name(), |n| self.enums.contains_key(n)).and_then(|n| self.enums.get(&n)?.get(&(v as i32))) {
                Some(name) => json!(name),
                None => json!(v as i32),
            },
            _ => return None,
        })
    }
}

enum Raw<'a> {
    Varint(u64),
    Fixed64(u64),
    Fixed32(u32),
    Bytes(&'a [u8]),
}

fn default_of(t: Type) -> Value {
    match t {
        Type::Double | Type::Float => json!(0.0),
        Type::Bool => json!(false),
        Type::String => json!(""),
        Type::Bytes => json!([]),
        _ => json!(0),
    }
}

pub(crate) fn varint(b: &[u8], at: &mut usize) -> Option<u64> {
    let mut v = 0u64;
    for shift in (0..64).step_by(7) {
        let byte = *b.get(*at)?;
        *at += 1;
        v |= ((byte & 0x7f) as u64) << shift;
        if byte & 0x80 == 0 {
            return Some(v);
        }
    }
    None
}

pub(crate) fn take<'a>(b: &'a [u8], at: &mut usize, n: usize) -> Option<&'a [u8]> {
    let out = b.get(*at..at.checked_add(n)?)?;
    *at += n;
    Some(out)
}

/// The metadata record that says when simulated time 0 was, in UTC (`start_unix_ns`,
/// `start_utc`): written before any message, so a reader finds it in the first records.
pub const CLOCK_METADATA: &str = "clock";

/// Simulated time 0 of a recording, ns since the Unix epoch, from its `clock` metadata; 0 for a
/// file that has none (its log times are simulated time), or one cut before it.
pub fn start_unix_ns(bytes: &[u8]) -> anyhow::Result<u64> {
    let Ok(reader) = mcap::read::LinearReader::new_with_options(bytes, mcap::read::Options::IgnoreEndMagic.into()) else { return Ok(0) };
    for record in reader {
        match record {
            Ok(mcap::records::Record::Metadata(m)) if m.name == CLOCK_METADATA => {
                let text = m.metadata.get("start_unix_ns").ok_or_else(|| anyhow::anyhow!("the recording's clock metadata has no start_unix_ns"))?;
                return text.parse().map_err(|_| anyhow::anyhow!("the recording's clock metadata: start_unix_ns {text:?} is not a count of nanoseconds"));
            }
            Ok(mcap::records::Record::Chunk { .. } | mcap::records::Record::Message { .. } | mcap::records::Record::DataEnd(_)) | Err(_) => break,
            Ok(_) => {}
        }
    }
    Ok(0)
}

/// Every message of a recording, per topic: `(simulated time, message as JSON)`, each decoded by its
/// channel's own schema. With `whole`, the file must be complete (its footer there, every record
/// readable); without, it is read as far as it is intact (a recording still being written, or a
/// killed run's). Either way each channel's messages must be numbered 1, 2, 3, ... (the recorder
/// numbers them per channel): a gap is an error that names the channel and the missing number.
/// Simulated time is the log time less the file's start ([`start_unix_ns`]); a message logged
/// before the start is an error.
pub fn read_json(bytes: &[u8], whole: bool) -> anyhow::Result<BTreeMap<String, Vec<(u64, Value)>>> {
    let mut out: BTreeMap<String, Vec<(u64, Value)>> = BTreeMap::new();
    let read = stream::stream(bytes, &|_| true, &mut |item| {
        if let stream::Item::Message(m) = item {
            out.entry(m.topic.to_owned()).or_default().push((m.t_ns, m.json()?));
        }
        Ok(())
    });
    match read {
        Ok(ending) if whole && !ending.closed => anyhow::bail!("the recording has no footer: it was not closed ({})", ending.cut.unwrap_or_default()),
        Ok(_) => Ok(out),
        // Not whole: read as far as it is intact.
        Err(e) if !whole && e.downcast_ref::<stream::Garbled>().is_some() => Ok(out),
        Err(e) => Err(e),
    }
}

/// The field log's own channels, for what only a buoy on the water has (its other channels,
/// `/<node>/sensors`, `/<node>/thrusters`, `/<node>/telemetry`, are the recording's).
///
/// `/<node>/nmea`: a line from the GPS and compass, as it came in.
#[derive(Encode)]
pub struct NmeaLine {
    /// The line without its line end, as read (a garbled one too).
    pub line: String,
    /// When it was read, s since the buoy's software started (its monotonic clock).
    pub read_at_s: f64,
}

/// `/<node>/motor`: the motor controller's status line.
#[derive(Encode)]
pub struct MotorReport {
    pub battery_fraction: f64,
    pub watchdog_tripped: bool,
    pub read_at_s: f64,
}

/// `/<node>/radio`: a message the buoy sent or heard.
#[derive(Encode)]
pub struct RadioMessage {
    /// `sent` or `heard`.
    pub direction: String,
    pub key: String,
    pub bytes: u32,
    /// Of a message heard: `taken`, or why it was dropped (a rejection's name).
    pub outcome: Option<String>,
    /// The radio's received signal strength, where its hardware gives it (none: it does not).
    pub rssi_dbm: Option<f64>,
    /// Its sender's node (`b3`): the buoy itself for what it sent; for a beacon heard, its
    /// authenticated id, or the id a rejected one claims; none for a mission.
    pub sender: Option<String>,
    /// A beacon's sequence number, as its sender numbered it (a heard one's as it says): which
    /// send a hearing is of, however late the buoy read it.
    pub sequence: Option<u64>,
}

/// `/<node>/mission`: a new mission taken.
#[derive(Encode)]
pub struct MissionTaken {
    pub seq: u64,
    pub swarm_size: u32,
    /// Mission time zero, s on the swarm's clock.
    pub start_s: f64,
    /// `cover`, `hold`, `recall` or `stop`.
    pub mode: String,
    pub target: TargetArea,
}

/// A mission's target area as numbers, local metres.
#[derive(Encode)]
pub struct TargetArea {
    /// `peanut`, `disk` or `polygon`.
    pub shape: String,
    pub center_m: Vec<f64>,
    /// A peanut's equal-area radius `R0`, a disk's radius; a polygon's equal-area radius.
    pub size_m: f64,
    /// A peanut's axis, degrees counter-clockwise from east.
    pub axis_deg: f64,
    /// A peanut's fixed `alpha`, or none: it follows `1 - cos(omega t)`.
    pub alpha: Option<f64>,
    pub omega_rad_per_s: Option<f64>,
    /// A polygon's vertices, east and north in turn.
    pub vertices_m: Vec<f64>,
}

impl TargetArea {
    pub fn of(t: &swarm_core::TargetSpec) -> Self {
        use swarm_core::AlphaLaw;
        use swarm_core::TargetSpec as T;
        let none = |shape: &str| TargetArea { shape: shape.into(), center_m: Vec::new(), size_m: 0.0, axis_deg: 0.0, alpha: None, omega_rad_per_s: None, vertices_m: Vec::new() };
        match t {
            T::Peanut { r0_m, axis_rad, center_m, law } => {
                let (alpha, omega_rad_per_s) = match law {
                    AlphaLaw::Fixed { alpha } => (Some(*alpha), None),
                    AlphaLaw::Oscillating { omega_rad_per_s } => (None, Some(*omega_rad_per_s)),
                };
                TargetArea { center_m: center_m.to_vec(), size_m: *r0_m, axis_deg: axis_rad.to_degrees(), alpha, omega_rad_per_s, ..none("peanut") }
            }
            T::Disk(d) => TargetArea { center_m: d.center_m.to_vec(), size_m: d.radius_m, ..none("disk") },
            T::Polygon(p) => {
                let vertices: Vec<f64> = p.vertices().iter().flat_map(|v| [v.x, v.y]).collect();
                let n = (vertices.len() / 2).max(1) as f64;
                let centre = [vertices.iter().step_by(2).sum::<f64>() / n, vertices.iter().skip(1).step_by(2).sum::<f64>() / n];
                TargetArea { center_m: centre.to_vec(), size_m: (t.surface_m2() / std::f64::consts::PI).sqrt(), vertices_m: vertices, ..none("polygon") }
            }
        }
    }
}

/// The metadata record a field log ends with: what it dropped, by channel and reason
/// (`<topic> full` past its bound on disk, `<topic> queue` when the disk fell behind), and its
/// bound (`max_bytes`).
pub const FIELD_LOG_METADATA: &str = "field_log";

/// The metadata record named `name` of a file, if it has one (the first; a cut file is read as
/// far as it goes).
pub fn metadata(bytes: &[u8], name: &str) -> Option<BTreeMap<String, String>> {
    let reader = mcap::read::LinearReader::new_with_options(bytes, mcap::read::Options::IgnoreEndMagic.into()).ok()?;
    for record in reader {
        match record {
            Ok(mcap::records::Record::Metadata(m)) if m.name == name => return Some(m.metadata),
            Err(_) => return None,
            Ok(_) => {}
        }
    }
    None
}

/// How every recording is written: zstd chunks of up to `chunk_bytes`, compressed on the writing
/// thread, each followed by its message indexes (optional in MCAP, but the indexed readers the
/// viewers use, `@mcap/core`'s, Foxglove's and Lichtblick's, read no message through a chunk
/// index without them), and each built in memory and written whole: seeking, the crate wrote a
/// chunk's header first with a placeholder length (2^64 - 1) to patch when the chunk closed, and
/// a file cut there ended in it, which `@mcap/core`'s stream reader refuses ("Record content
/// length ... is too large") instead of stopping at the last whole record.
pub fn write_options(chunk_bytes: u64) -> mcap::WriteOptions {
    mcap::WriteOptions::new().compression(Some(mcap::Compression::Zstd)).compression_threads(0).chunk_size(Some(chunk_bytes)).emit_message_indexes(true).disable_seeking(true).profile("")
}

/// The schema record of `T`: name, encoding and data.
pub fn schema_of<T: Encode>() -> (String, String, Vec<u8>) {
    let s = T::get_schema().expect("every recorded type has a schema");
    (s.name, s.encoding, s.data.into_owned())
}

/// `T` encoded.
pub fn encode<T: Encode>(value: &T) -> Vec<u8> {
    let mut buf = Vec::with_capacity(value.encoded_len().unwrap_or(64));
    value.encode(&mut buf).expect("a Vec grows");
    buf
}

#[cfg(test)]
mod tests {
    use super::*;

    fn round_trip<T: Encode>(value: &T) -> Value {
        let (name, encoding, data) = schema_of::<T>();
        assert_eq!(encoding, "protobuf");
        let mut d = Decoder::default();
        d.add_schema(&name, &data).unwrap();
        d.decode(&name, &encode(value)).unwrap()
    }

    #[test]
    fn every_field_comes_back_under_its_own_name() {
        let truth = Truth { tick: 7, t_s: 0.7, buoys: vec![BuoyTruth { id: 3, alive: true, x: -1.5, y: 2.25, vx: 0.0, vy: 0.1, heading_rad: 3.0, heave_m: -0.125, surface_slope: 0.5 }] };
        assert_eq!(
            round_trip(&truth),
            json!({"tick": 7, "t_s": 0.7, "buoys": [{"id": 3, "alive": true, "x": -1.5, "y": 2.25, "vx": 0.0, "vy": 0.1, "heading_rad": 3.0, "heave_m": -0.125, "surface_slope": 0.5}]})
        );
        let e = Event { event: "failed".into(), node: Some("b3".into()), reason: Some("exited".into()), ..Default::default() };
        let v = round_trip(&e);
        assert_eq!((&v["event"], &v["node"], &v["reason"], &v["count"]), (&json!("failed"), &json!("b3"), &json!("exited"), &Value::Null));
        let s = Sensors { gps: None, heading_rad: Some(1.0), battery: 0.5 };
        assert_eq!(round_trip(&s), json!({"gps": null, "heading_rad": 1.0, "battery": 0.5}));
        let t = Telemetry {
            estimate_m: vec![1.0, 2.0],
            desired_velocity_mps: vec![0.0, 0.0],
            neighbours: 0,
            neighbours_heard: 4,
            beacons_received: 9,
            mission_seq: Some(0),
            rejected: vec![Count { reason: "replayed".into(), count: 2 }],
        };
        let v = round_trip(&t);
        assert_eq!(v["estimate_m"], json!([1.0, 2.0]));
        assert_eq!((&v["neighbours"], &v["mission_seq"]), (&json!(0), &json!(0)), "a zero is a zero, an optional zero is present");
        assert_eq!(v["rejected"], json!([{"reason": "replayed", "count": 2}]));
    }

    #[test]
    fn foxglove_scene_updates_decode_by_their_own_schema() {
        use foxglove::messages::{SceneEntity, SceneUpdate};
        let scene = SceneUpdate { deletions: vec![], entities: vec![SceneEntity { id: "swarm".into(), frame_id: "map".into(), ..Default::default() }] };
        let v = round_trip(&scene);
        assert_eq!(v["entities"][0]["id"], "swarm");
        assert_eq!(v["entities"][0]["frame_id"], "map");
    }

    #[test]
    fn garbage_is_an_error_not_a_panic() {
        let (name, _, data) = schema_of::<Truth>();
        let mut d = Decoder::default();
        assert!(d.add_schema("x", b"\xff\xff\xff").is_err());
        d.add_schema(&name, &data).unwrap();
        for bytes in [&b"\x0a\xff\xff\xff\xff\x0f"[..], b"\x09\x01", b"\x80", b"\x0f"] {
            assert!(d.decode(&name, bytes).is_err(), "{bytes:?}");
        }
        assert!(d.decode("no.Such", b"").is_err());
    }

    /// A recording of `/truth` whose messages are numbered `numbers`, closed.
    fn numbered(numbers: &[u32]) -> Vec<u8> {
        let mut w = mcap::WriteOptions::new().create(std::io::Cursor::new(Vec::new())).unwrap();
        let (name, encoding, data) = schema_of::<Truth>();
        let schema = w.add_schema(&name, &encoding, &data).unwrap();
        let channel = w.add_channel(schema, "/truth", "protobuf", &BTreeMap::new()).unwrap();
        for (tick, n) in numbers.iter().enumerate() {
            let header = mcap::records::MessageHeader { channel_id: channel, sequence: *n, log_time: tick as u64, publish_time: tick as u64 };
            w.write_to_known_channel(&header, &encode(&Truth { tick: tick as u64, t_s: 0.0, buoys: vec![] })).unwrap();
        }
        w.finish().unwrap();
        w.into_inner().into_inner()
    }

    #[test]
    fn a_cut_recording_reads_as_far_as_it_is_whole_and_a_corrupt_one_is_an_error() {
        let bytes = numbered(&[1, 2, 3]);
        let chunk_at = bytes.windows(4).position(|w| w == b"zstd").expect("a zstd chunk") + 20;
        // Cut inside its only chunk: no footer, nothing readable, and that is not an error
        // unless the file must be whole.
        let cut = &bytes[..chunk_at];
        assert!(read_json(cut, false).unwrap().is_empty());
        assert!(read_json(cut, true).is_err());
        // A byte changed inside the chunk (its footer intact): the chunk's check fails.
        let mut corrupt = bytes.clone();
        corrupt[chunk_at] ^= 0xff;
        assert!(read_json(&corrupt, true).is_err(), "a whole recording with a corrupt chunk");
    }

    #[test]
    fn simulated_time_is_the_log_time_less_the_files_start() {
        let start = 1_767_225_600_000_000_000u64;
        let mut w = mcap::WriteOptions::new().create(std::io::Cursor::new(Vec::new())).unwrap();
        let clock = BTreeMap::from([("start_unix_ns".to_owned(), start.to_string())]);
        w.write_metadata(&mcap::records::Metadata { name: CLOCK_METADATA.into(), metadata: clock }).unwrap();
        let (name, encoding, data) = schema_of::<Truth>();
        let schema = w.add_schema(&name, &encoding, &data).unwrap();
        let channel = w.add_channel(schema, "/truth", "protobuf", &BTreeMap::new()).unwrap();
        for (n, t) in [(1, start), (2, start + 100_000_000), (3, start - 1)] {
            let header = mcap::records::MessageHeader { channel_id: channel, sequence: n, log_time: t, publish_time: t };
            w.write_to_known_channel(&header, &encode(&Truth { tick: 0, t_s: 0.0, buoys: vec![] })).unwrap();
        }
        w.finish().unwrap();
        let bytes = w.into_inner().into_inner();
        assert_eq!(start_unix_ns(&bytes).unwrap(), start);
        let e = read_json(&bytes, true).unwrap_err().to_string();
        assert!(e.contains("/truth: message 3") && e.contains("before the recording's start"), "{e}");
        // Without the clock (an older file): the log time is simulated time.
        assert_eq!(start_unix_ns(&numbered(&[1])).unwrap(), 0);
        assert_eq!(read_json(&numbered(&[1, 2]), true).unwrap()["/truth"][1].0, 1);
        assert_eq!(start_unix_ns(b"garbage").unwrap(), 0);
    }

    #[test]
    fn utc_text_is_the_calendars() {
        // 2026-01-01 is day 20,454 (worked by hand from 1970: 56 years, 14 of them leap).
        assert_eq!(utc_text(20_454 * 86_400 * 1_000_000_000 + 7_500_000_000), "2026-01-01T00:00:07.500Z");
        // 2026-02-28T23:59:56Z and four seconds on: 1 March (2026 is not a leap year).
        let feb28 = (20_512 * 86_400 + 86_396) * 1_000_000_000u64;
        assert_eq!(utc_text(feb28), "2026-02-28T23:59:56.000Z");
        assert_eq!(utc_text(feb28 + 4_000_000_000), "2026-03-01T00:00:00.000Z");
        assert_eq!(utc_text(0), "1970-01-01T00:00:00.000Z");
        assert_eq!(utc_text(951_782_400 * 1_000_000_000), "2000-02-29T00:00:00.000Z");
    }

    #[test]
    fn binary_rounding_keeps_the_nearest_multiple_and_zeroes_the_bits_below_it() {
        // By hand: 0.1 m is 102.4 / 1024, so 102 / 1024 = 0.099609375; 1.5 / 1024 rounds away
        // from zero, to 2 / 1024; a multiple of 2^-10 stays as it is.
        assert_eq!(binary_rounded(0.1, 10), 0.099609375);
        assert_eq!(binary_rounded(1.5 / 1024.0, 10), 2.0 / 1024.0);
        assert_eq!(binary_rounded(-1.5 / 1024.0, 10), -2.0 / 1024.0);
        assert_eq!(binary_rounded(37.25, 10), 37.25);
        // 1234.5678 m: 2^10 < x < 2^11, so its ulp is 2^-42 and the 32 bits below 2^-10 are zero.
        let bits = binary_rounded(1234.5678, 10).to_bits();
        assert_eq!(bits & ((1 << 32) - 1), 0, "{bits:#x}");
        assert!((binary_rounded(1234.5678, 10) - 1234.5678).abs() <= 0.5 / 1024.0);
    }

    #[test]
    fn a_message_missing_from_a_channel_is_an_error_that_names_it() {
        assert_eq!(read_json(&numbered(&[1, 2, 3]), true).unwrap()["/truth"].len(), 3);
        let e = read_json(&numbered(&[1, 2, 4]), true).unwrap_err().to_string();
        assert!(e.contains("/truth: message 3 is missing"), "{e}");
        assert!(read_json(&numbered(&[2, 3]), false).is_err(), "the first one lost");
        assert!(read_json(&numbered(&[1, 1]), true).is_err(), "a number twice");
    }
}
