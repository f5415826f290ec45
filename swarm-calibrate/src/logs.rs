//! Reading the logs that `calibrate` and `compare` take: field logs and emulated recordings (both
//! MCAP, on the same channels where they mean the same thing) and receivers' NMEA captures (text).
//! Only what a buoy on the water could have recorded is read: its GPS fixes, compass, thruster
//! commands and battery from `/<node>/sensors` and `/<node>/thrusters`, and the radio; a
//! recording's ground truth (`/truth`, `/<node>/disturbance`) is never decoded.
//!
//! Every file is streamed (`swarm_record::stream`, or line by line): memory grows with what the
//! fits keep (a fix, a command, a beacon heard), never with the file; a whole trial's logs read on
//! one machine. Only regular files are read (a pipe would hang, `/dev/zero` never end).
//!
//! A log that cannot be read is an error that names the file and where in it (a line of an NMEA
//! capture, a channel and message of an MCAP, the byte at which it is garbled); a cut MCAP is read
//! up to the cut, and said. The same buoy twice (a log given twice, two recordings of one run) is
//! refused; a restarted buoy's logs, one after the other, are one track.

use std::collections::BTreeMap;
use std::io::{BufReader, Read};
use std::path::Path;
use std::sync::Arc;

use anyhow::{Context, bail};
use serde_json::Value;
use swarm_core::LocalFrame;
use swarm_core::{LatLon, Vec2};

use super::nmea::MAX_GAP_S;

/// One buoy's log, on the local frame of the whole set of logs.
#[derive(Debug, Clone, Default)]
pub struct Track {
    /// The file, and the node within it (a restarted buoy's files, joined by " + ").
    pub source: String,
    pub node: String,
    /// GPS fixes: time s, position m (east, north).
    pub fixes: Vec<(f64, Vec2)>,
    /// Compass: time s, heading rad counter-clockwise from east; only while the motors are off
    /// (what the compass's fit reads) and for [`HEADINGS_AFTER_A_STEP_S`] after they start (the
    /// hull's fit), or all of them in a log without motors.
    pub headings: Vec<(f64, f64)>,
    /// Thruster commands, each in [-1, 1]; none: the log does not have the motors (a receiver's
    /// capture), so it is all one still segment.
    pub thrusts: Option<Vec<(f64, [f64; 3])>>,
    /// Battery fraction, as it changes (a motor controller reports it each second, the frames
    /// repeat it).
    pub battery: Vec<(f64, f64)>,
}

/// Radio traffic on one link: `n` messages sent by `from` from `t_s` on (a window), `k` of them
/// heard by `to`.
#[derive(Debug, Clone, PartialEq)]
pub struct LinkWindow {
    pub from: Arc<str>,
    pub to: Arc<str>,
    pub t_s: f64,
    pub sent: u32,
    pub heard: u32,
}

/// Every log read, on one local frame (its origin the first fix read, unless given).
#[derive(Debug, Default)]
pub struct Logs {
    pub tracks: Vec<Track>,
    pub links: Vec<LinkWindow>,
    /// What a reader should know of how the logs were read (cut files, lines dropped).
    pub notes: Vec<String>,
    /// A beacon's size on the radio, as the logs saw it, bytes.
    pub beacon_bytes: Option<u32>,
    /// The scenario each recording says it was made under (its `scenario` metadata): file, text.
    pub scenarios: Vec<(String, String)>,
}

/// How long after the motors start the compass is kept, s: the hull's fit reads the first
/// powered stretch after a still one.
pub const HEADINGS_AFTER_A_STEP_S: f64 = 60.0;

/// A send this close to the end of a receiver's log is left out of its link's count, s.
pub const LAST_HEARD_S: f64 = 1.0;

/// The window over which a link's deliveries are counted, s.
pub const LINK_WINDOW_S: f64 = 10.0;

/// Reads every file; `origin` fixes the local frame (else the first fix read).
pub fn read(files: &[impl AsRef<Path>], origin: Option<LatLon>) -> anyhow::Result<Logs> {
    let mut names = Names::default();
    let mut raw = Vec::new();
    for f in files {
        let f = f.as_ref();
        raw.push(read_file(f, &mut names).with_context(|| format!("{}", f.display()))?.named(&f.display().to_string()));
    }
    let origin = origin.or_else(|| raw.iter().flat_map(|r| &r.buoys).flat_map(|b| b.fixes.first()).map(|f| f.1).next());
    let Some(origin) = origin else {
        let names: Vec<String> = files.iter().map(|f| f.as_ref().display().to_string()).collect();
        bail!("no GPS fix in {}: nothing to calibrate against", names.join(", "));
    };
    let frame = LocalFrame::new(origin);
    let mut logs = Logs::default();
    let mut buoys = Vec::new();
    for r in raw {
        logs.notes.extend(r.notes);
        logs.beacon_bytes = logs.beacon_bytes.max(r.beacon_bytes);
        logs.links.extend(r.links);
        logs.scenarios.extend(r.scenario);
        for b in r.buoys {
            if b.fixes.is_empty() {
                logs.notes.push(format!("{}: no GPS fix, left out", b.source));
                continue;
            }
            buoys.push(b);
        }
    }
    let buoys = join_restarts(buoys)?;
    // Field logs: each buoy's sends against every other logged buoy's hearings, over all files.
    let mut windows = Windows::default();
    for b in buoys {
        let end = b.fixes.last().map(|f| f.0).into_iter().chain(b.sent.last().map(|s| s.0)).chain(b.heard.values().filter_map(|h| h.last().map(|h| ms_to_s(h.0)))).fold(0.0, f64::max);
        let node = names.id(&b.node);
        windows.ends.insert(node, end);
        windows.sent.insert(node, b.sent);
        for (from, times) in b.heard {
            windows.heard.entry((from, node)).or_default().extend(times);
        }
        let fixes = b.fixes.iter().map(|(t, p)| (*t, frame.to_local(*p))).collect();
        logs.tracks.push(Track { source: b.source, node: b.node, fixes, headings: b.headings, thrusts: b.thrusts, battery: b.battery });
    }
    logs.links.extend(windows.count(&names));
    Ok(logs)
}

/// The scenario a calibration or comparison is given, checked against what the logs say of
/// themselves: a recording's own scenario (its fleet's classes in order and its site's origin
/// must be the given one's), and every buoy logged must be one of the fleet's.
pub fn check_scenario(logs: &Logs, scenario: &swarm_scenario::Loaded) -> anyhow::Result<()> {
    let given = &scenario.scenario;
    let fleet = |s: &swarm_scenario::Scenario| s.fleet.iter().map(|e| format!("{} {}", e.count, e.class.name())).collect::<Vec<_>>().join(" + ");
    for (file, text) in &logs.scenarios {
        let own = swarm_scenario::parse(Path::new(file), text.clone()).map_err(|e| anyhow::anyhow!("{file}: its own scenario record does not load: {e}"))?;
        let (a, b) = (own.origin(), scenario.origin());
        let apart_m = (LocalFrame::new(b).to_local(a)).norm();
        if fleet(&own.scenario) != fleet(given) || apart_m > 1.0 {
            bail!(
                "{file} was made under another scenario than {}: its fleet is {} at ({:.5}, {:.5}), the given one's {} at ({:.5}, {:.5}); give the scenario the logs were made under",
                scenario.path.display(),
                fleet(&own.scenario),
                a.lat_deg,
                a.lon_deg,
                fleet(given),
                b.lat_deg,
                b.lon_deg
            );
        }
    }
    let n = scenario.fleet_size();
    for t in &logs.tracks {
        if t.node.is_empty() {
            continue;
        }
        let id = t.node.strip_prefix('b').and_then(|i| i.parse::<usize>().ok());
        if id.is_none_or(|i| i >= n) {
            bail!("{}: buoy {} is not one of {}'s fleet (b0 to b{})", t.source, t.node, scenario.path.display(), n.saturating_sub(1));
        }
    }
    Ok(())
}

/// Node names, each a small number, so that a trial's millions of beacons heard cost a few
/// bytes each.
#[derive(Default)]
struct Names {
    ids: BTreeMap<String, u16>,
    names: Vec<Arc<str>>,
}

impl Names {
    fn id(&mut self, name: &str) -> u16 {
        if let Some(id) = self.ids.get(name) {
            return *id;
        }
        let id = self.names.len() as u16;
        self.ids.insert(name.to_owned(), id);
        self.names.push(Arc::from(name));
        id
    }
}

/// Sends and hearings of field logs, counted per link and window at the end.
#[derive(Default)]
struct Windows {
    sent: BTreeMap<u16, Vec<(f64, u32)>>,
    heard: BTreeMap<(u16, u16), Vec<(u32, u32)>>,
    ends: BTreeMap<u16, f64>,
}

/// A hearing's time, ms, as kept.
fn s_to_ms(t: f64) -> u32 {
    (t * 1000.0).round().clamp(0.0, f64::from(u32::MAX)) as u32
}

fn ms_to_s(t: u32) -> f64 {
    f64::from(t) / 1000.0
}

/// How far a receiver's clock may run ahead of its sender's, s: a hearing is of a send with its
/// sequence number at or before this much after it.
const CLOCK_SLACK_S: f64 = 5.0;

impl Windows {
    /// Each buoy's sends against each other buoy's hearings of it (a buoy that heard nothing of a
    /// sender it has a log for heard none of its messages). A send within [`LAST_HEARD_S`] of the
    /// end of a receiver's log is not counted for it: it may not have been heard yet when that
    /// log ends. A hearing is of the send with the sequence number it says (the latest of that
    /// number, a restarted buoy counting from 0 again), however late the receiver read it (a
    /// buoy paused for seconds reads them all at once: attributed to its latest sends instead,
    /// they once made a window that a pause crossed look lossy), and each send is heard once at
    /// most (a replay is not a second delivery). An older log's hearing, without the number, is
    /// of its sender's latest send at or before it.
    fn count(mut self, names: &Names) -> Vec<LinkWindow> {
        let window = |t: f64| (t / LINK_WINDOW_S).floor() as i64;
        let mut count: BTreeMap<(u16, u16, i64), (u32, u32)> = BTreeMap::new();
        for times in self.sent.values_mut() {
            times.sort_by(|a, b| a.0.total_cmp(&b.0));
        }
        for (from, sends) in &self.sent {
            for (to, end) in &self.ends {
                if to == from || !self.sent.contains_key(to) {
                    continue;
                }
                for (t, _) in sends.iter().filter(|(t, _)| *t <= end - LAST_HEARD_S) {
                    count.entry((*from, *to, window(*t))).or_default().0 += 1;
                }
            }
        }
        let mut by_sequence: BTreeMap<u16, std::collections::HashMap<u32, Vec<usize>>> = BTreeMap::new();
        for (from, sends) in &self.sent {
            let of = by_sequence.entry(*from).or_default();
            for (i, (_, seq)) in sends.iter().enumerate().filter(|(_, (_, seq))| *seq != NO_SEQUENCE) {
                of.entry(*seq).or_default().push(i);
            }
        }
        for ((from, to), heard) in &self.heard {
            let Some(sends) = self.sent.get(from) else { continue };
            let mut matched = vec![false; sends.len()];
            for (t, seq) in heard {
                let t = &ms_to_s(*t);
                match by_sequence.get(from).and_then(|m| m.get(seq)).filter(|_| *seq != NO_SEQUENCE) {
                    Some(ix) => {
                        if let Some(i) = ix.iter().rev().find(|i| sends[**i].0 <= t + CLOCK_SLACK_S).or(ix.first()) {
                            matched[*i] = true;
                        }
                    }
                    // An older log's hearing, without the number: counted in its sender's latest
                    // send's window (the window's count held to its sends).
                    None => {
                        if let Some(i) = sends.partition_point(|s| s.0 <= *t).checked_sub(1)
                            && let Some(c) = count.get_mut(&(*from, *to, window(sends[i].0)))
                        {
                            c.1 += 1;
                        }
                    }
                }
            }
            for (i, _) in matched.iter().enumerate().filter(|(_, m)| **m) {
                if let Some(c) = count.get_mut(&(*from, *to, window(sends[i].0))) {
                    c.1 += 1;
                }
            }
        }
        let name = |i: u16| names.names[i as usize].clone();
        count.into_iter().map(|((from, to, w), (n, k))| LinkWindow { from: name(from), to: name(to), t_s: w as f64 * LINK_WINDOW_S, sent: n, heard: k.min(n) }).collect()
    }
}

/// One file's buoys before they are put on the local frame.
#[derive(Default)]
struct Raw {
    buoys: Vec<RawBuoy>,
    links: Vec<LinkWindow>,
    notes: Vec<String>,
    beacon_bytes: Option<u32>,
    scenario: Option<(String, String)>,
}

#[derive(Default)]
struct RawBuoy {
    source: String,
    node: String,
    fixes: Vec<(f64, LatLon)>,
    headings: Vec<(f64, f64)>,
    thrusts: Option<Vec<(f64, [f64; 3])>>,
    battery: Vec<(f64, f64)>,
    /// Beacons sent: time, sequence number.
    sent: Vec<(f64, u32)>,
    /// Beacons heard, by sender: time (ms, a field log's clock to a trial's length), the sequence
    /// number they say; a trial's millions of hearings at 8 bytes each.
    heard: BTreeMap<u16, Vec<(u32, u32)>>,
    beacon_bytes: Option<u32>,
    /// When the motors last started after being off.
    powered_from: Option<f64>,
    /// The last command's time, kept or not.
    last_command_s: f64,
}

impl RawBuoy {
    fn span(&self) -> (f64, f64) {
        (self.fixes[0].0, self.fixes[self.fixes.len() - 1].0)
    }

    /// The motors are off (or the log has none).
    fn still(&self) -> bool {
        self.thrusts.as_ref().and_then(|t| t.last()).is_none_or(|(_, c)| c.iter().all(|x| x.abs() < 1e-9))
    }

    /// A fit reads the heading at `t`: the motors are off, or started a moment ago.
    fn heading_read(&self, t: f64) -> bool {
        self.still() || self.powered_from.is_some_and(|from| t - from <= HEADINGS_AFTER_A_STEP_S)
    }
}

impl Raw {
    fn named(mut self, file: &str) -> Self {
        for b in &mut self.buoys {
            b.source = if b.node.is_empty() { file.to_owned() } else { format!("{file} {}", b.node) };
        }
        for n in &mut self.notes {
            *n = format!("{file}: {n}");
        }
        if let Some((f, _)) = &mut self.scenario {
            *f = file.to_owned();
        }
        self
    }
}

/// The same buoy in several files: one after the other (a restart's `<node>-2.mcap`) they are
/// one track; over the same time, the same log twice (or two recordings of one run), refused.
/// Two captures of a receiver with the very same fixes are the same file twice.
fn join_restarts(buoys: Vec<RawBuoy>) -> anyhow::Result<Vec<RawBuoy>> {
    let mut by_node: BTreeMap<String, Vec<RawBuoy>> = BTreeMap::new();
    let mut out = Vec::new();
    for b in buoys {
        if b.node.is_empty() {
            let same = |o: &RawBuoy| o.node.is_empty() && o.fixes.len() == b.fixes.len() && o.fixes.first() == b.fixes.first() && o.fixes.last() == b.fixes.last();
            if let Some(o) = out.iter().find(|o| same(o)) {
                bail!("{} and {} hold the same {} fixes: the same capture given twice", o.source, b.source, b.fixes.len());
            }
            out.push(b);
        } else {
            by_node.entry(b.node.clone()).or_default().push(b);
        }
    }
    for (node, mut logs) in by_node {
        logs.sort_by(|a, b| a.span().0.total_cmp(&b.span().0));
        for w in logs.windows(2) {
            let ((a0, a1), (b0, _)) = (w[0].span(), w[1].span());
            if b0 <= a1 {
                bail!(
                    "{node} is in {} and in {} over the same time ({:.1} to {:.1} s): the same log given twice, or two recordings of one run; give each buoy's log once",
                    w[0].source,
                    w[1].source,
                    b0.max(a0),
                    a1
                );
            }
        }
        let mut joined = logs.remove(0);
        for next in logs {
            joined.source = format!("{} + {}", joined.source, next.source);
            joined.fixes.extend(next.fixes);
            joined.headings.extend(next.headings);
            joined.battery.extend(next.battery);
            joined.sent.extend(next.sent);
            for (from, times) in next.heard {
                joined.heard.entry(from).or_default().extend(times);
            }
            joined.beacon_bytes = joined.beacon_bytes.max(next.beacon_bytes);
            joined.thrusts = match (joined.thrusts, next.thrusts) {
                (Some(mut a), Some(b)) => {
                    a.extend(b);
                    Some(a)
                }
                (a, b) => a.or(b),
            };
        }
        out.push(joined);
    }
    Ok(out)
}

/// A log, streamed: an MCAP by its magic, else an NMEA capture.
fn read_file(path: &Path, names: &mut Names) -> anyhow::Result<Raw> {
    // Before opening: opening a named pipe blocks until something writes to it.
    let meta = std::fs::metadata(path).context("cannot read it")?;
    if !meta.is_file() {
        bail!("not a regular file ({}): give the log itself", swarm_scenario::file_kind(&meta));
    }
    let mut file = BufReader::with_capacity(1 << 20, std::fs::File::open(path).context("cannot read it")?);
    let mut magic = Vec::with_capacity(8);
    (&mut file).take(8).read_to_end(&mut magic)?;
    let rest = std::io::Cursor::new(magic.clone()).chain(file);
    if magic == mcap::MAGIC { read_mcap(rest, names) } else { read_nmea(rest, meta.len()) }
}

/// The fields read of each channel, picked out of its messages by the file's own schema.
const SENSORS: [&str; 5] = ["gps", "gps.lat_deg", "gps.lon_deg", "heading_rad", "battery"];
const THRUSTERS: [&str; 1] = ["commands"];
const RADIO: [&str; 5] = ["key", "sender", "direction", "bytes", "sequence?"];
/// A beacon without its sequence number (a log from before they were kept).
const NO_SEQUENCE: u32 = u32::MAX;

/// What the MCAP reader keeps of each channel it reads, as it streams.
#[derive(Default)]
struct McapState {
    /// Pickers by schema name.
    pickers: BTreeMap<String, swarm_record::Picker>,
    buoys: BTreeMap<String, RawBuoy>,
    /// Each read channel's last time: they never go back.
    last: BTreeMap<String, (u64, u64)>,
    transmissions: BTreeMap<(u16, u16, i64), (u32, u32)>,
    beacon_bytes: Option<u32>,
    sensor_messages: u64,
    scenario: Option<String>,
}

fn read_mcap(bytes: impl Read, names: &mut Names) -> anyhow::Result<Raw> {
    let mut state = McapState::default();
    let wanted = |topic: &str| topic == "/radio/transmissions" || topic.strip_prefix('/').and_then(|t| t.split_once('/')).is_some_and(|(_, c)| matches!(c, "sensors" | "thrusters" | "radio"));
    let ending = swarm_record::stream::stream(bytes, &wanted, &mut |item| match item {
        swarm_record::stream::Item::Metadata { name, metadata } => {
            if name == "scenario" {
                state.scenario = metadata.get("scenario.toml").cloned();
            }
            Ok(())
        }
        swarm_record::stream::Item::Message(m) => state.message(&m, names),
        swarm_record::stream::Item::Channel { .. } => Ok(()),
    })?;
    let mut raw = Raw::default();
    if let Some(cut) = ending.cut {
        raw.notes.push(format!("{cut}; read up to its last whole chunk, t = {:.1} s", ending.last_t_ns as f64 / 1e9));
    }
    raw.links = state
        .transmissions
        .into_iter()
        .map(|((from, to, w), (n, k))| LinkWindow { from: names.names[from as usize].clone(), to: names.names[to as usize].clone(), t_s: w as f64 * LINK_WINDOW_S, sent: n, heard: k })
        .collect();
    raw.links.shrink_to_fit();
    raw.beacon_bytes = state.beacon_bytes.max(state.buoys.values().map(|b| b.beacon_bytes).max().flatten());
    for b in state.buoys.values_mut() {
        // The last command held to the log's last one (a still segment runs to it).
        if let Some(thrusts) = &mut b.thrusts
            && let Some(&(t, c)) = thrusts.last()
            && t < b.last_command_s
        {
            thrusts.push((b.last_command_s, c));
        }
        b.fixes.shrink_to_fit();
        b.headings.shrink_to_fit();
        b.battery.shrink_to_fit();
        b.sent.shrink_to_fit();
        b.heard.values_mut().for_each(Vec::shrink_to_fit);
        if let Some(t) = &mut b.thrusts {
            t.shrink_to_fit();
        }
    }
    raw.buoys = state.buoys.into_values().collect();
    raw.scenario = state.scenario.map(|s| (String::new(), s));
    if raw.buoys.iter().all(|b| b.fixes.is_empty()) {
        match raw.notes.first() {
            Some(cut) => bail!("{cut}, and holds no GPS fix before that ({} messages read, {} of them sensor messages)", ending.messages, state.sensor_messages),
            None => bail!("no GPS fix in its {} sensor messages (channels /<node>/sensors) of {} messages in all: a fix-less log", state.sensor_messages, ending.messages),
        }
    }
    Ok(raw)
}

impl McapState {
    /// The fields `fields` of message `m`, by a picker made once for its schema.
    fn pick<'m>(&mut self, m: &swarm_record::stream::Message<'m>, fields: &[&str]) -> anyhow::Result<Vec<swarm_record::Picked<'m>>> {
        if !self.pickers.contains_key(m.schema) {
            let picker = m.decoder.picker(m.schema, fields).with_context(|| format!("{}: schema {}", m.topic, m.schema))?;
            self.pickers.insert(m.schema.to_owned(), picker);
        }
        self.pickers[m.schema].pick(m.data).map_err(|e| anyhow::anyhow!("{e}"))
    }

    fn message(&mut self, m: &swarm_record::stream::Message, names: &mut Names) -> anyhow::Result<()> {
        let (topic, t_ns) = (m.topic, m.t_ns);
        // Only the channels read are held to a steady clock: a sparse one (`/events` over a
        // six-hour soak) may be quiet for hours.
        if !self.last.contains_key(topic) {
            self.last.insert(topic.to_owned(), (0, t_ns));
        }
        let (count, last) = self.last.get_mut(topic).expect("inserted");
        *count += 1;
        let count = *count;
        let at = || format!("{topic} message {count}");
        let (a, b) = (secs(*last), secs(t_ns));
        if b < a {
            bail!("{} at t = {b:.3} s goes back {:.3} s from the one before: the clock jumped", at(), a - b);
        }
        if b - a > MAX_GAP_S {
            bail!("{} at t = {b:.1} s is {:.0} s after the one before: the clock jumped", at(), b - a);
        }
        *last = t_ns;
        let t = secs(t_ns);
        if topic == "/radio/transmissions" {
            return self.transmissions(&m.json()?, names).with_context(at);
        }
        let Some((node, channel)) = topic.strip_prefix('/').and_then(|t| t.split_once('/')) else { return Ok(()) };
        let fields: &[&str] = match channel {
            "sensors" => &SENSORS,
            "thrusters" => &THRUSTERS,
            "radio" => &RADIO,
            _ => return Ok(()),
        };
        let picked = self.pick(m, fields).with_context(at)?;
        if !self.buoys.contains_key(node) {
            self.buoys.insert(node.to_owned(), RawBuoy { node: node.to_owned(), ..RawBuoy::default() });
        }
        let b = self.buoys.get_mut(node).expect("inserted");
        match channel {
            "sensors" => {
                self.sensor_messages += 1;
                sensors(b, t, &picked).with_context(at)
            }
            "thrusters" => {
                let swarm_record::Picked::Numbers(c) = &picked[0] else { bail!("{}: no list commands", at()) };
                anyhow::ensure!(c.iter().all(|x| x.is_finite()), "{}: commands {c:?} are not all finite numbers", at());
                let c: [f64; 3] = c.as_slice().try_into().map_err(|_| anyhow::anyhow!("{}: {} thruster commands, not 3", at(), c.len()))?;
                if b.still() && c.iter().any(|x| x.abs() >= 1e-9) {
                    b.powered_from = Some(t);
                }
                // A command that repeats the one before holds on: only its first time is kept
                // (the segments and the energy drawn are the same), but for the stretch after a
                // step, which the hull's fit reads command by command with the compass.
                let thrusts = b.thrusts.get_or_insert_with(Vec::new);
                let repeats = thrusts.last().is_some_and(|(_, last)| *last == c);
                if !repeats || b.powered_from.is_some_and(|from| t - from <= HEADINGS_AFTER_A_STEP_S) {
                    thrusts.push((t, c));
                }
                b.last_command_s = t;
                Ok(())
            }
            _ => radio(b, t, &picked, names).with_context(at),
        }
    }

    /// The emulator's own account of each transmission, in windows like a field log's.
    fn transmissions(&mut self, m: &Value, names: &mut Names) -> anyhow::Result<()> {
        for tx in m.get("transmissions").and_then(Value::as_array).into_iter().flatten() {
            let from = tx.get("from").and_then(Value::as_str).context("a transmission without its sender")?;
            let key = tx.get("key").and_then(Value::as_str).unwrap_or_default();
            let relayed = tx.get("relay_of").is_some_and(|r| !r.is_null());
            if !key.ends_with("beacon") || relayed || !from.starts_with('b') {
                continue;
            }
            let start = tx.get("start_s").and_then(Value::as_f64).context("a transmission without its start")?;
            self.beacon_bytes = self.beacon_bytes.max(tx.get("bytes").and_then(Value::as_u64).map(|n| n as u32));
            let from = names.id(from);
            for r in tx.get("receptions").and_then(Value::as_array).into_iter().flatten() {
                let to = r.get("to").and_then(Value::as_str).context("a reception without its receiver")?;
                if !to.starts_with('b') {
                    continue;
                }
                let c = self.transmissions.entry((from, names.id(to), (start / LINK_WINDOW_S).floor() as i64)).or_default();
                c.0 += 1;
                c.1 += u32::from(r.get("fate").and_then(Value::as_str) == Some("delivered"));
            }
        }
        Ok(())
    }
}

/// A sensor frame: [`SENSORS`] picked.
fn sensors(b: &mut RawBuoy, t: f64, m: &[swarm_record::Picked]) -> anyhow::Result<()> {
    if m[0] == swarm_record::Picked::Present {
        let finite = |i: usize, field: &str| -> anyhow::Result<f64> {
            let x = m[i].number().with_context(|| format!("no number gps.{field}"))?;
            anyhow::ensure!(x.is_finite(), "gps.{field} is {x}");
            Ok(x)
        };
        let (lat, lon) = (finite(1, "lat_deg")?, finite(2, "lon_deg")?);
        if !(-90.0..=90.0).contains(&lat) || !(-180.0..=180.0).contains(&lon) {
            bail!("GPS fix at ({lat}, {lon}) is not on the Earth");
        }
        // The same fix stands in every frame until the next: one sample per fix.
        if b.fixes.last().is_none_or(|(_, p)| p.lat_deg != lat || p.lon_deg != lon) {
            b.fixes.push((t, LatLon { lat_deg: lat, lon_deg: lon }));
        }
    }
    if let Some(h) = m[3].number()
        && b.heading_read(t)
    {
        b.headings.push((t, h));
    }
    if let Some(f) = m[4].number()
        && b.battery.last().is_none_or(|(_, last)| *last != f)
    {
        b.battery.push((t, f));
    }
    Ok(())
}

/// A radio message: [`RADIO`] picked.
fn radio(b: &mut RawBuoy, t: f64, m: &[swarm_record::Picked], names: &mut Names) -> anyhow::Result<()> {
    let key = m[0].text().context("no key")?;
    // Beacons only (a mission is the ground station's), by their sender.
    let Some(sender) = m[1].text().filter(|_| key.ends_with("beacon")) else { return Ok(()) };
    let sequence = m[4].number().map_or(NO_SEQUENCE, |s| s.min(f64::from(NO_SEQUENCE - 1)) as u32);
    match m[2].text() {
        Some("sent") => {
            b.sent.push((t, sequence));
            b.beacon_bytes = b.beacon_bytes.max(m[3].number().map(|n| n as u32));
        }
        Some("heard") => b.heard.entry(names.id(sender)).or_default().push((s_to_ms(t), sequence)),
        other => bail!("direction {other:?}, not \"sent\" or \"heard\""),
    }
    Ok(())
}

fn secs(t_ns: u64) -> f64 {
    t_ns as f64 / 1e9
}

/// A receiver's capture: one buoy, all one still segment.
fn read_nmea(bytes: impl Read, size: u64) -> anyhow::Result<Raw> {
    let capture = super::nmea::read(bytes, size)?;
    Ok(Raw { buoys: vec![RawBuoy { fixes: capture.fixes, ..RawBuoy::default() }], notes: vec![capture.note], ..Raw::default() })
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;

    use super::{NO_SEQUENCE, Names, Windows};

    /// Two buoys beaconing at 1 Hz (b0 at k + 0.2 s, b1 at k + 0.7 s) for 40 s, b1 paused from
    /// 17.5 to 21.5 s: what b0 sent meanwhile reaches b1's radio and is read at 21.5 s, all at
    /// once. Every beacon was delivered: no window may look lossy, though the pause crosses 20 s.
    #[test]
    fn a_paused_receiver_reads_late_and_loses_nothing() {
        let mut names = Names::default();
        let (b0, b1) = (names.id("b0"), names.id("b1"));
        let windows = |numbered: bool| {
            let seq = |k: u32| if numbered { k } else { NO_SEQUENCE };
            let mut w = Windows::default();
            w.sent.insert(b0, (0..40).map(|k| (f64::from(k) + 0.2, seq(k))).collect());
            w.sent.insert(b1, (0..40).filter(|k| !(17..22).contains(k)).map(|k| (f64::from(k) + 0.7, seq(k))).collect());
            let read_at = |sent: f64| if (17.5..21.5).contains(&sent) { 21.5 } else { sent + 0.1 };
            w.heard.insert((b0, b1), (0..40).map(|k| (super::s_to_ms(read_at(f64::from(k) + 0.2)), seq(k))).collect());
            w.heard.insert((b1, b0), (0..40).filter(|k| !(17..22).contains(k)).map(|k| (super::s_to_ms(f64::from(k) + 0.8), seq(k))).collect());
            w.ends.insert(b0, 40.0);
            w.ends.insert(b1, 40.0);
            w.count(&names)
        };
        let lost = |links: &[super::LinkWindow]| links.iter().map(|l| l.sent - l.heard).sum::<u32>();
        let numbered = windows(true);
        assert_eq!(lost(&numbered), 0, "{numbered:?}");
        assert_eq!(numbered.iter().filter(|l| &*l.from == "b0").map(|l| l.sent).sum::<u32>(), 39, "b0's sends, the last within a second of b1's end left out");
        // Without the numbers (an older log) the hearings read at 21.5 s are of b0's 21.2 s send:
        // its sends at 18.2 and 19.2 s look lost, and 20.2 s's window holds the others. What made
        // the field-build test fail now and then.
        assert_eq!(lost(&windows(false)), 2);
    }

    proptest! {
        /// Arbitrary bytes, as an MCAP (its magic in front) or as an NMEA capture, are an error
        /// or a log, never a panic.
        #[test]
        fn arbitrary_bytes_never_panic(tail in proptest::collection::vec(any::<u8>(), 0..4096), nmea_lines in proptest::collection::vec("[$A-Z0-9,.*\r\n]{0,90}", 0..40)) {
            let mut bytes = mcap::MAGIC.to_vec();
            bytes.extend_from_slice(&tail);
            let _ = super::read_mcap(&bytes[..], &mut super::Names::default());
            let _ = super::read_nmea(&tail[..], tail.len() as u64);
            let lines = nmea_lines.concat();
            let _ = super::read_nmea(lines.as_bytes(), lines.len() as u64);
        }
    }
}
