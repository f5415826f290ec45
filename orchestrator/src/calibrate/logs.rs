//! Reading the logs that `calibrate` and `compare` take: field logs and emulated recordings (both
//! MCAP, on the same channels where they mean the same thing) and receivers' NMEA captures (text).
//! Only what a buoy on the water could have recorded is read: its GPS fixes, compass, thruster
//! commands and battery from `/<node>/sensors` and `/<node>/thrusters`, and the radio; a
//! recording's ground truth (`/truth`, `/<node>/disturbance`) is never used.
//!
//! A log that cannot be read is an error that names the file and where in it (a line of an NMEA
//! capture, a channel and message of an MCAP); a cut MCAP is read up to the cut, and said.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{Context, bail};
use serde_json::Value;
use swarm_core::Vec2;
use swarm_core::geodesy::LocalFrame;
use swarm_core::LatLon;

/// A gap in a channel's times beyond this is a clock that jumped, not a pause: s.
pub const MAX_GAP_S: f64 = 3600.0;
/// A receiver's clock may step back this much as it settles (a real Telit HE910 does, by 0.3 s):
/// the fix is left out. Further back is a clock that jumped. s.
pub const MAX_STEP_BACK_S: f64 = 1.0;

/// One buoy's log, on the local frame of the whole set of logs.
#[derive(Debug, Clone, Default)]
pub struct Track {
    /// The file, and the node within it.
    pub source: String,
    pub node: String,
    /// GPS fixes: time s, position m (east, north).
    pub fixes: Vec<(f64, Vec2)>,
    /// Compass: time s, heading rad counter-clockwise from east.
    pub headings: Vec<(f64, f64)>,
    /// Thruster commands, each in [-1, 1]; none: the log does not have the motors (a receiver's
    /// capture), so it is all one still segment.
    pub thrusts: Option<Vec<(f64, [f64; 3])>>,
    /// Battery fraction.
    pub battery: Vec<(f64, f64)>,
}

/// Radio traffic on one link: `n` messages sent by `from` from `t_s` on (a window), `k` of them
/// heard by `to`.
#[derive(Debug, Clone, PartialEq)]
pub struct LinkWindow {
    pub from: String,
    pub to: String,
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
}

/// A send this close to the end of a receiver's log is left out of its link's count, s.
pub const LAST_HEARD_S: f64 = 1.0;

/// The window over which a link's deliveries are counted, s.
pub const LINK_WINDOW_S: f64 = 10.0;

/// Reads every file; `origin` fixes the local frame (else the first fix read).
pub fn read(files: &[impl AsRef<Path>], origin: Option<LatLon>) -> anyhow::Result<Logs> {
    let mut raw = Vec::new();
    for f in files {
        let f = f.as_ref();
        let bytes = std::fs::read(f).with_context(|| format!("cannot read {}", f.display()))?;
        let what = if bytes.starts_with(mcap::MAGIC) { read_mcap(&bytes) } else { read_nmea(&bytes) };
        raw.push(what.with_context(|| format!("{}", f.display()))?.named(&f.display().to_string()));
    }
    let origin = origin.or_else(|| raw.iter().flat_map(|r| &r.buoys).flat_map(|b| b.fixes.first()).map(|f| f.1).next());
    let Some(origin) = origin else {
        let names: Vec<String> = files.iter().map(|f| f.as_ref().display().to_string()).collect();
        bail!("no GPS fix in {}: nothing to calibrate against", names.join(", "));
    };
    let frame = LocalFrame::new(origin);
    let mut logs = Logs::default();
    // Field logs: each buoy's sends against every other logged buoy's hearings, over all files.
    let mut heard: Vec<(String, String, f64)> = Vec::new();
    let mut sent: Vec<(String, f64)> = Vec::new();
    let mut ends: BTreeMap<String, f64> = BTreeMap::new();
    for r in raw {
        logs.notes.extend(r.notes);
        logs.beacon_bytes = logs.beacon_bytes.max(r.beacon_bytes);
        for b in r.buoys {
            if b.fixes.is_empty() {
                logs.notes.push(format!("{}: no GPS fix, left out", b.source));
                continue;
            }
            let end = b.fixes.last().map(|f| f.0).into_iter().chain(b.sent.last().copied()).chain(b.heard.last().map(|h| h.1)).fold(0.0, f64::max);
            ends.insert(b.node.clone(), end);
            sent.extend(b.sent.iter().map(|t| (b.node.clone(), *t)));
            heard.extend(b.heard.iter().map(|(from, t)| (from.clone(), b.node.clone(), *t)));
            let fixes = b.fixes.iter().map(|(t, p)| (*t, frame.to_local(*p))).collect();
            logs.tracks.push(Track { source: b.source, node: b.node, fixes, headings: b.headings, thrusts: b.thrusts, battery: b.battery });
        }
        logs.links.extend(r.links);
    }
    logs.links.extend(windows(&sent, &heard, &ends));
    Ok(logs)
}

/// A field log's sent and heard messages counted per link and window: each buoy's sends against
/// each other buoy's hearings of it (a buoy that heard nothing of a sender it has a log for heard
/// none of its messages). A send within [`LAST_HEARD_S`] of the end of a receiver's log is not
/// counted for it: it may not have been heard yet when that log ends.
fn windows(sent: &[(String, f64)], heard: &[(String, String, f64)], ends: &BTreeMap<String, f64>) -> Vec<LinkWindow> {
    let nodes: std::collections::BTreeSet<&String> = sent.iter().map(|(n, _)| n).collect();
    let mut count: BTreeMap<(String, String, i64), (u32, u32)> = BTreeMap::new();
    for (from, t) in sent {
        for to in &nodes {
            if *to != from && ends.get(*to).is_some_and(|end| *t <= end - LAST_HEARD_S) {
                count.entry((from.clone(), (*to).clone(), (t / LINK_WINDOW_S).floor() as i64)).or_default().0 += 1;
            }
        }
    }
    // A message heard is its sender's latest send at or before it (it cannot be heard earlier,
    // and the next one is not sent yet): counted in that send's window, wherever its own
    // delivery time fell.
    let mut sends: BTreeMap<&String, Vec<f64>> = BTreeMap::new();
    for (from, t) in sent {
        sends.entry(from).or_default().push(*t);
    }
    for times in sends.values_mut() {
        times.sort_by(f64::total_cmp);
    }
    for (from, to, t) in heard {
        let Some(times) = sends.get(from) else { continue };
        let Some(sent_at) = times.partition_point(|s| s <= t).checked_sub(1).map(|i| times[i]) else { continue };
        if let Some(c) = count.get_mut(&(from.clone(), to.clone(), (sent_at / LINK_WINDOW_S).floor() as i64)) {
            c.1 += 1;
        }
    }
    count.into_iter().map(|((from, to, w), (n, k))| LinkWindow { from, to, t_s: w as f64 * LINK_WINDOW_S, sent: n, heard: k.min(n) }).collect()
}

/// One file's buoys before they are put on the local frame.
#[derive(Default)]
struct Raw {
    buoys: Vec<RawBuoy>,
    links: Vec<LinkWindow>,
    notes: Vec<String>,
    beacon_bytes: Option<u32>,
}

#[derive(Default)]
struct RawBuoy {
    source: String,
    node: String,
    fixes: Vec<(f64, LatLon)>,
    headings: Vec<(f64, f64)>,
    thrusts: Option<Vec<(f64, [f64; 3])>>,
    battery: Vec<(f64, f64)>,
    sent: Vec<f64>,
    heard: Vec<(String, f64)>,
    beacon_bytes: Option<u32>,
}

impl Raw {
    fn named(mut self, file: &str) -> Self {
        for b in &mut self.buoys {
            b.source = if b.node.is_empty() { file.to_owned() } else { format!("{file} {}", b.node) };
        }
        for n in &mut self.notes {
            *n = format!("{file}: {n}");
        }
        self
    }
}

fn read_mcap(bytes: &[u8]) -> anyhow::Result<Raw> {
    let closed = mcap::read::footer(bytes).is_ok();
    let topics = swarm_record::read_json(bytes, closed)?;
    let mut raw = Raw::default();
    if !closed {
        let last = topics.values().filter_map(|v| v.last()).map(|(t, _)| *t).max().unwrap_or(0);
        raw.notes.push(format!("not closed (cut short): read up to its last whole chunk, t = {:.1} s", last as f64 / 1e9));
    }
    let mut buoys: BTreeMap<String, RawBuoy> = BTreeMap::new();
    for (topic, messages) in &topics {
        let Some((node, channel)) = topic.strip_prefix('/').and_then(|t| t.split_once('/')) else { continue };
        // Only the channels read are held to a steady clock: a sparse one (`/events` over a
        // six-hour soak) may be quiet for hours.
        if matches!(channel, "sensors" | "thrusters" | "radio") || topic == "/radio/transmissions" {
            check_clock(topic, messages)?;
        }
        let buoy = || RawBuoy { node: node.to_owned(), ..RawBuoy::default() };
        let at = |i: usize| format!("{topic} message {}", i + 1);
        match channel {
            "sensors" => {
                let b = buoys.entry(node.to_owned()).or_insert_with(buoy);
                for (i, (t, m)) in messages.iter().enumerate() {
                    sensors(b, secs(*t), m).with_context(|| at(i))?;
                }
            }
            "thrusters" => {
                let b = buoys.entry(node.to_owned()).or_insert_with(buoy);
                let thrusts = b.thrusts.get_or_insert_with(Vec::new);
                for (i, (t, m)) in messages.iter().enumerate() {
                    let c = numbers(m, "commands").with_context(|| at(i))?;
                    let c: [f64; 3] = c.try_into().map_err(|c: Vec<f64>| anyhow::anyhow!("{}: {} thruster commands, not 3", at(i), c.len()))?;
                    thrusts.push((secs(*t), c));
                }
            }
            "radio" => {
                let b = buoys.entry(node.to_owned()).or_insert_with(buoy);
                for (i, (t, m)) in messages.iter().enumerate() {
                    radio(b, secs(*t), m).with_context(|| at(i))?;
                }
            }
            _ if topic == "/radio/transmissions" => {}
            _ => {}
        }
    }
    if let Some(tx) = topics.get("/radio/transmissions") {
        (raw.links, raw.beacon_bytes) = transmissions(tx)?;
    }
    raw.beacon_bytes = raw.beacon_bytes.max(buoys.values().map(|b| b.beacon_bytes).max().flatten());
    raw.buoys = buoys.into_values().collect();
    if raw.buoys.iter().all(|b| b.fixes.is_empty()) {
        let n: usize = topics.iter().filter(|(t, _)| t.ends_with("/sensors")).map(|(_, m)| m.len()).sum();
        bail!("no GPS fix in its {n} sensor messages (channels /<node>/sensors): a fix-less log");
    }
    Ok(raw)
}

/// Log times never go back, nor leap an hour forward: either is a clock that jumped.
fn check_clock(topic: &str, messages: &[(u64, Value)]) -> anyhow::Result<()> {
    for (i, w) in messages.windows(2).enumerate() {
        let (a, b) = (secs(w[0].0), secs(w[1].0));
        if b < a {
            bail!("{topic} message {} at t = {b:.3} s goes back {:.3} s from message {}'s: the clock jumped", i + 2, a - b, i + 1);
        }
        if b - a > MAX_GAP_S {
            bail!("{topic} message {} at t = {b:.1} s is {:.0} s after message {}'s: the clock jumped", i + 2, b - a, i + 1);
        }
    }
    Ok(())
}

fn sensors(b: &mut RawBuoy, t: f64, m: &Value) -> anyhow::Result<()> {
    if let Some(gps) = m.get("gps").filter(|g| !g.is_null()) {
        let lat = number(gps, "lat_deg")?;
        let lon = number(gps, "lon_deg")?;
        if !(-90.0..=90.0).contains(&lat) || !(-180.0..=180.0).contains(&lon) {
            bail!("GPS fix at ({lat}, {lon}) is not on the Earth");
        }
        // The same fix stands in every frame until the next: one sample per fix.
        if b.fixes.last().is_none_or(|(_, p)| p.lat_deg != lat || p.lon_deg != lon) {
            b.fixes.push((t, LatLon { lat_deg: lat, lon_deg: lon }));
        }
    }
    if let Some(h) = m.get("heading_rad").and_then(Value::as_f64) {
        b.headings.push((t, h));
    }
    if let Some(f) = m.get("battery").and_then(Value::as_f64) {
        b.battery.push((t, f));
    }
    Ok(())
}

fn radio(b: &mut RawBuoy, t: f64, m: &Value) -> anyhow::Result<()> {
    let key = m.get("key").and_then(Value::as_str).context("no key")?;
    // Beacons only (a mission is the ground station's), by their sender.
    let Some(sender) = m.get("sender").and_then(Value::as_str).filter(|_| key.ends_with("beacon")) else { return Ok(()) };
    match m.get("direction").and_then(Value::as_str) {
        Some("sent") => {
            b.sent.push(t);
            b.beacon_bytes = b.beacon_bytes.max(m.get("bytes").and_then(Value::as_u64).map(|n| n as u32));
        }
        Some("heard") => b.heard.push((sender.to_owned(), t)),
        other => bail!("direction {other:?}, not \"sent\" or \"heard\""),
    }
    Ok(())
}

/// The emulator's own account of each transmission, in windows like a field log's.
fn transmissions(messages: &[(u64, Value)]) -> anyhow::Result<(Vec<LinkWindow>, Option<u32>)> {
    let mut count: BTreeMap<(String, String, i64), (u32, u32)> = BTreeMap::new();
    let mut bytes = None;
    for (i, (_, m)) in messages.iter().enumerate() {
        let at = || format!("/radio/transmissions message {}", i + 1);
        for tx in m.get("transmissions").and_then(Value::as_array).into_iter().flatten() {
            let from = tx.get("from").and_then(Value::as_str).with_context(at)?;
            let key = tx.get("key").and_then(Value::as_str).unwrap_or_default();
            let relayed = tx.get("relay_of").is_some_and(|r| !r.is_null());
            if !key.ends_with("beacon") || relayed || !from.starts_with('b') {
                continue;
            }
            let start = tx.get("start_s").and_then(Value::as_f64).with_context(at)?;
            bytes = bytes.max(tx.get("bytes").and_then(Value::as_u64).map(|n| n as u32));
            for r in tx.get("receptions").and_then(Value::as_array).into_iter().flatten() {
                let to = r.get("to").and_then(Value::as_str).with_context(at)?;
                if !to.starts_with('b') {
                    continue;
                }
                let c = count.entry((from.to_owned(), to.to_owned(), (start / LINK_WINDOW_S).floor() as i64)).or_default();
                c.0 += 1;
                c.1 += u32::from(r.get("fate").and_then(Value::as_str) == Some("delivered"));
            }
        }
    }
    Ok((count.into_iter().map(|((from, to, w), (n, k))| LinkWindow { from, to, t_s: w as f64 * LINK_WINDOW_S, sent: n, heard: k }).collect(), bytes))
}

fn number(m: &Value, field: &str) -> anyhow::Result<f64> {
    let x = m.get(field).and_then(Value::as_f64).with_context(|| format!("no number {field}"))?;
    anyhow::ensure!(x.is_finite(), "{field} is {x}");
    Ok(x)
}

fn numbers(m: &Value, field: &str) -> anyhow::Result<Vec<f64>> {
    let a = m.get(field).and_then(Value::as_array).with_context(|| format!("no list {field}"))?;
    a.iter().map(|x| x.as_f64().filter(|x| x.is_finite()).with_context(|| format!("{field}: {x} is not a finite number"))).collect()
}

fn secs(t_ns: u64) -> f64 {
    t_ns as f64 / 1e9
}

/// A receiver's NMEA capture: its fixes (RMC, or GGA where it gives no RMC) and headings (HDT),
/// timed by the receiver's own clock. Lines that do not parse are counted, not fatal: a capture
/// off a serial line has some.
fn read_nmea(bytes: &[u8]) -> anyhow::Result<Raw> {
    let mut rmc: Vec<(usize, f64, Option<LatLon>)> = Vec::new();
    let mut gga: Vec<(usize, f64, Option<LatLon>)> = Vec::new();
    let (mut lines, mut bad, mut other, mut sentences) = (0usize, 0usize, 0usize, 0usize);
    let mut last_rmc_day: Option<f64> = None;
    for (i, line) in bytes.split(|b| *b == b'\n').enumerate() {
        let line = line.strip_suffix(b"\r").unwrap_or(line);
        if line.is_empty() {
            continue;
        }
        lines += 1;
        if !line.starts_with(b"$") {
            bad += 1;
            continue;
        }
        let parsed = match nmea::parse_bytes(line) {
            Ok(p) => p,
            Err(nmea::Error::Unsupported(_) | nmea::Error::Unknown(_) | nmea::Error::DisabledSentence) => {
                other += 1;
                continue;
            }
            Err(_) => {
                bad += 1;
                continue;
            }
        };
        sentences += 1;
        match parsed {
            nmea::ParseResult::RMC(r) => {
                let Some(time) = r.fix_time else { continue };
                let day = r.fix_date.map(|d| d.and_hms_opt(0, 0, 0).expect("midnight").and_utc().timestamp() as f64);
                last_rmc_day = day.or(last_rmc_day);
                let t = day.or(last_rmc_day).unwrap_or(0.0) + seconds_of_day(time);
                let valid = !matches!(r.status_of_fix, nmea::sentences::rmc::RmcStatusOfFix::Invalid);
                rmc.push((i + 1, t, fix(valid, r.lat, r.lon)));
            }
            nmea::ParseResult::GGA(g) => {
                let Some(time) = g.fix_time else { continue };
                let valid = g.fix_type.is_some_and(|f| f.is_valid());
                gga.push((i + 1, seconds_of_day(time), fix(valid, g.latitude, g.longitude)));
            }
            _ => {}
        }
    }
    if sentences == 0 {
        bail!("neither an MCAP file nor an NMEA log: none of its {lines} lines is an NMEA sentence");
    }
    let use_rmc = rmc.iter().any(|(_, _, f)| f.is_some()) || !gga.iter().any(|(_, _, f)| f.is_some());
    let (chosen, name) = if use_rmc { (rmc, "RMC") } else { (unwrap_midnight(gga), "GGA") };
    let mut b = RawBuoy { node: String::new(), ..RawBuoy::default() };
    let mut t0 = None;
    let mut stepped_back = 0usize;
    let mut last: Option<(usize, f64)> = None;
    for (line, t, f) in &chosen {
        if let Some((l0, a)) = last {
            if *t < a - MAX_STEP_BACK_S {
                bail!("line {line}: the {name} time goes back {:.1} s from line {l0}'s: the clock jumped", a - t);
            }
            if t - a > MAX_GAP_S {
                bail!("line {line}: the {name} time is {:.0} s after line {l0}'s: the clock jumped", t - a);
            }
            if *t <= a {
                stepped_back += 1;
                continue;
            }
        }
        last = Some((*line, *t));
        let Some(f) = f else { continue };
        let t0 = *t0.get_or_insert(*t);
        b.fixes.push((t - t0, *f));
    }
    if b.fixes.is_empty() {
        bail!("no fix in its {} {name} sentences ({lines} lines): a fix-less log", chosen.len());
    }
    let mut raw = Raw { buoys: vec![b], ..Raw::default() };
    raw.notes.push(format!(
        "an NMEA capture: {} fixes from {name} in {lines} lines ({bad} unreadable, {other} sentences of kinds not read, {stepped_back} not after the one before: the receiver's clock stepping back by under {MAX_STEP_BACK_S} s); no motors, so all one still segment",
        raw.buoys[0].fixes.len()
    ));
    Ok(raw)
}

fn fix(valid: bool, lat: Option<f64>, lon: Option<f64>) -> Option<LatLon> {
    match (valid, lat, lon) {
        (true, Some(lat), Some(lon)) if (-90.0..=90.0).contains(&lat) && (-180.0..=180.0).contains(&lon) => Some(LatLon { lat_deg: lat, lon_deg: lon }),
        _ => None,
    }
}

fn seconds_of_day(t: chrono::NaiveTime) -> f64 {
    use chrono::Timelike;
    f64::from(t.num_seconds_from_midnight()) + f64::from(t.nanosecond()) / 1e9
}

/// GGA gives the time of day only: a time more than 12 hours before the last is the next day.
fn unwrap_midnight(mut fixes: Vec<(usize, f64, Option<LatLon>)>) -> Vec<(usize, f64, Option<LatLon>)> {
    let mut days = 0.0;
    let mut last = f64::NEG_INFINITY;
    for (_, t, _) in &mut fixes {
        if *t + days * 86_400.0 < last - 43_200.0 {
            days += 1.0;
        }
        *t += days * 86_400.0;
        last = *t;
    }
    fixes
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;

    proptest! {
        /// Arbitrary bytes, as an MCAP (its magic in front) or as an NMEA capture, are an error
        /// or a log, never a panic.
        #[test]
        fn arbitrary_bytes_never_panic(tail in proptest::collection::vec(any::<u8>(), 0..4096), nmea_lines in proptest::collection::vec("[$A-Z0-9,.*\r\n]{0,90}", 0..40)) {
            let mut bytes = mcap::MAGIC.to_vec();
            bytes.extend_from_slice(&tail);
            let _ = super::read_mcap(&bytes);
            let _ = super::read_nmea(&tail);
            let _ = super::read_nmea(nmea_lines.concat().as_bytes());
        }
    }
}
