//! Real receivers' NMEA, through the field build's own reader and decoder: captures from five
//! named devices (gpsd's regression logs, `agent/tests/nmea/README.md`), whole, cut, garbled and
//! fed in every chunk size. The expected figures come from `tools/nmea_counts.py`, which counts
//! the same files without this code (its output is in the README).

use std::sync::atomic::Ordering;
use std::time::Instant;

use swarm_core::serial::{DEFAULT_START_UNIX_NS, LineReader};

use super::*;

/// A log, and what `tools/nmea_counts.py` found in it: lines the reader passes on, lines too
/// long for it, RMC sentences, those with a fix, and the fixes' mean latitude and longitude.
struct Expected {
    file: &'static str,
    lines: u64,
    overlong: u64,
    rmc: u64,
    fixes: u64,
    mean: (f64, f64),
    /// The receiver sat still (all but the Trimble, which moved at up to 3.3 knots).
    still: bool,
}

const LOGS: [Expected; 5] = [
    Expected { file: "ublox-8.log", lines: 1018, overlong: 1, rmc: 71, fixes: 71, mean: (44.0689777, -121.3143260), still: true },
    Expected { file: "ublox-neo-m9n-nmea.log", lines: 1414, overlong: 0, rmc: 61, fixes: 61, mean: (38.1104997, -122.6269149), still: true },
    Expected { file: "telit-he910.log", lines: 1568, overlong: 0, rmc: 224, fixes: 187, mean: (50.8401979, 4.3470782), still: true },
    Expected { file: "sirfstarv-nmea.log", lines: 377, overlong: 0, rmc: 59, fixes: 59, mean: (44.0689250, -121.3142613), still: true },
    Expected { file: "nmea-rtk.log", lines: 253, overlong: 0, rmc: 122, fixes: 122, mean: (41.5749918, -93.7505762), still: false },
];

fn log(file: &str) -> Vec<u8> {
    let path = format!("{}/tests/nmea/{file}", env!("CARGO_MANIFEST_DIR"));
    std::fs::read(&path).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// What the buoy makes of `bytes` fed in chunks of `chunk` bytes: the counts, the overlong
/// lines, and every RMC event.
fn read(bytes: &[u8], chunk: usize) -> (LineCounts, u64, Vec<Event>) {
    let (counts, mut reader, mut events) = (LineCounts::default(), LineReader::default(), Vec::new());
    for part in bytes.chunks(chunk) {
        reader.feed(part, |line| {
            if let Some(e @ Event::Rmc { .. }) = decode_nmea(line, Instant::now(), DEFAULT_START_UNIX_NS, &counts) {
                events.push(e);
            }
        });
    }
    (counts, reader.overlong_lines, events)
}

fn fixes(events: &[Event]) -> Vec<LatLon> {
    events.iter().filter_map(|e| if let Event::Rmc { fix: Some((p, _)), .. } = e { Some(*p) } else { None }).collect()
}

#[test]
fn real_receivers_logs_give_every_fix_they_hold_and_nothing_else() {
    for x in &LOGS {
        let bytes = log(x.file);
        let (counts, overlong, events) = read(&bytes, bytes.len());
        let get = |c: &std::sync::atomic::AtomicU64| c.load(Ordering::Relaxed);
        let seen = get(&counts.sentences) + get(&counts.bad_checksum) + get(&counts.malformed) + get(&counts.ignored);
        assert_eq!((seen, overlong), (x.lines, x.overlong), "{}: every line is counted once", x.file);
        assert_eq!(get(&counts.bad_checksum), 0, "{}: gpsd's captures have no wrong checksum", x.file);
        let found = fixes(&events);
        assert_eq!((events.len() as u64, found.len() as u64), (x.rmc, x.fixes), "{}: RMC sentences and fixes", x.file);
        let n = found.len() as f64;
        let mean = (found.iter().map(|p| p.lat_deg).sum::<f64>() / n, found.iter().map(|p| p.lon_deg).sum::<f64>() / n);
        assert!((mean.0 - x.mean.0).abs() < 1e-7 && (mean.1 - x.mean.1).abs() < 1e-7, "{}: {mean:?} against {:?}", x.file, x.mean);
        // Every fix within 30 m of the mean; from a receiver that sat still, below 1 m/s.
        for e in &events {
            if let Event::Rmc { fix: Some((p, v)), .. } = e {
                let (dn, de) = ((p.lat_deg - mean.0) * 111_320.0, (p.lon_deg - mean.1) * 111_320.0 * mean.0.to_radians().cos());
                assert!(dn.hypot(de) < 30.0 && (!x.still || v[0].hypot(v[1]) < 1.0), "{}: {p:?} {v:?}", x.file);
            }
        }
        // The receivers' UTC (2017 to 2020) is before the swarm's default time 0, 2026: no time.
        assert!(events.iter().all(|e| matches!(e, Event::Rmc { time_ns: None, .. })), "{}", x.file);
    }
}

#[test]
fn a_real_log_read_in_any_chunks_cut_anywhere_or_garbled_gives_no_fix_it_did_not_hold() {
    let bytes = log("ublox-8.log");
    let (_, _, whole) = read(&bytes, bytes.len());
    let whole = fixes(&whole);
    for chunk in [1, 2, 3, 7, 64, 511, 4096] {
        assert_eq!(fixes(&read(&bytes, chunk).2), whole, "chunks of {chunk}");
    }
    // Cut anywhere (power lost, the capture stopped): the fixes up to the cut, in order, and at
    // most one fewer than the whole had there.
    for cut in (0..bytes.len()).step_by(997) {
        let part = fixes(&read(&bytes[..cut], 512).2);
        assert_eq!(part[..], whole[..part.len()], "cut at {cut}");
    }
    // Every 50th byte flipped: each fix still decoded is one of the whole log's, or its line's
    // checksum, which the flip broke, says so.
    let mut garbled = bytes.clone();
    for i in (0..garbled.len()).step_by(50) {
        garbled[i] ^= 0x5a;
    }
    let (counts, _, events) = read(&garbled, 512);
    assert!(counts.bad_checksum.load(Ordering::Relaxed) > 100, "the flips must show");
    for p in fixes(&events) {
        assert!(whole.contains(&p), "a fix the log never held: {p:?}");
    }
}
