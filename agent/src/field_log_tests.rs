use std::time::{Duration, Instant};

use super::*;

/// A fresh directory of this test's own, removed when it ends.
struct Dir(PathBuf);

impl Dir {
    fn new(name: &str) -> Self {
        let dir = std::env::temp_dir().join(format!("bst-field-log-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        Dir(dir)
    }
}

impl Drop for Dir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn line(k: u64) -> swarm_record::NmeaLine {
    // Sixty bytes that do not compress to nothing: each line its own.
    let mut x = k.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
    let noise: String = (0..48)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            char::from(b'0' + (x % 43) as u8)
        })
        .collect();
    swarm_record::NmeaLine { line: format!("$GPXXX,{k},{noise}"), read_at_s: k as f64 }
}

#[test]
fn a_field_log_reads_back_with_the_recordings_schemas_on_the_gps_clock() {
    let dir = Dir::new("times");
    let config = FieldLogConfig { path: dir.0.join("field/b7.mcap"), max_bytes: 1 << 30 };
    let start_unix_ns = 1_767_225_600_000_000_000;
    let (log, writer) = FieldLog::open(&config, "b7", start_unix_ns).unwrap();
    let before_any_time = Instant::now();
    log.log(Channel::Nmea, When::Read(before_any_time), &line(1));
    // The GPS says 10 s at `anchor`; a line read 250 ms later is at 10.25 s.
    let anchor = before_any_time + Duration::from_millis(500);
    log.clock(10_000_000_000, anchor);
    log.log(Channel::Nmea, When::Read(anchor + Duration::from_millis(250)), &line(2));
    log.log(Channel::Thrusters, When::At(10_100_000_000), &swarm_record::Thrusters { commands: vec![0.5, -0.25, 0.0] });
    let sensors = swarm_record::Sensors { gps: None, heading_rad: Some(1.5), battery: 0.75 };
    log.log(Channel::Sensors, When::At(10_100_000_000), &sensors);
    drop(log);
    writer.close().unwrap();
    let bytes = std::fs::read(&config.path).unwrap();
    assert_eq!(swarm_record::start_unix_ns(&bytes).unwrap(), start_unix_ns);
    let topics = swarm_record::read_json(&bytes, true).unwrap();
    let nmea = &topics["/b7/nmea"];
    assert_eq!(nmea.iter().map(|(t, _)| *t).collect::<Vec<_>>(), [0, 10_250_000_000], "before the GPS's time: its start");
    assert_eq!(nmea[1].1["line"], line(2).line);
    assert_eq!(topics["/b7/thrusters"], [(10_100_000_000, serde_json::json!({"commands": [0.5, -0.25, 0.0]}))]);
    assert_eq!(topics["/b7/sensors"][0].1["battery"], 0.75);
    let said = swarm_record::metadata(&bytes, swarm_record::FIELD_LOG_METADATA).expect("the drop counts");
    assert_eq!(said, BTreeMap::from([("max_bytes".to_owned(), (1u64 << 30).to_string())]), "nothing dropped");
}

#[test]
fn a_full_field_log_stops_below_its_bound_and_counts_every_message_it_did_not_keep() {
    let dir = Dir::new("full");
    let config = FieldLogConfig { path: dir.0.join("b1.mcap"), max_bytes: 256 << 10 };
    let (log, writer) = FieldLog::open(&config, "b1", 0).unwrap();
    let sent = 20_000u64;
    for k in 0..sent {
        log.log(Channel::Nmea, When::At(k * 1_000_000), &line(k));
    }
    drop(log);
    writer.close().unwrap();
    let bytes = std::fs::read(&config.path).unwrap();
    assert!(bytes.len() as u64 <= config.max_bytes, "{} bytes against a bound of {}", bytes.len(), config.max_bytes);
    let kept = swarm_record::read_json(&bytes, true).unwrap()["/b1/nmea"].len() as u64;
    let said = swarm_record::metadata(&bytes, swarm_record::FIELD_LOG_METADATA).unwrap();
    let count = |key: &str| said.get(key).map_or(0, |n| n.parse::<u64>().unwrap());
    let (full, queue) = (count("/b1/nmea full"), count("/b1/nmea queue"));
    assert!(full > 0 && kept > 1000, "kept {kept}, dropped {full} past the bound: {said:?}");
    assert_eq!(kept + full + queue, sent, "every message is kept or counted: {said:?}");
}

#[test]
fn a_field_log_cut_by_a_power_loss_reads_to_its_last_chunk() {
    let dir = Dir::new("cut");
    let config = FieldLogConfig { path: dir.0.join("b2.mcap"), max_bytes: 1 << 30 };
    let (log, writer) = FieldLog::open(&config, "b2", 0).unwrap();
    for k in 0..500 {
        log.log(Channel::Nmea, When::At(k * 1_000_000), &line(k));
    }
    // The first chunk reaches the disk within a second or so of wall time; however slow this
    // machine is, wait for it (the outcome asserted does not depend on when).
    let header = std::fs::metadata(&config.path).unwrap().len();
    let deadline = Instant::now() + Duration::from_secs(120);
    while std::fs::metadata(&config.path).unwrap().len() < header + 10_000 && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(20));
    }
    let cut = std::fs::read(&config.path).unwrap();
    for k in 500..1000 {
        log.log(Channel::Nmea, When::At(k * 1_000_000), &line(k));
    }
    drop(log);
    writer.close().unwrap();
    let whole = swarm_record::read_json(&std::fs::read(&config.path).unwrap(), true).unwrap()["/b2/nmea"].clone();
    assert_eq!(whole.len(), 1000);
    assert!(swarm_record::read_json(&cut, true).is_err(), "a cut file is not a whole one");
    let part = swarm_record::read_json(&cut, false).unwrap()["/b2/nmea"].clone();
    assert!(part.len() >= 500, "the first chunk holds the first 500: {}", part.len());
    assert_eq!(part[..], whole[..part.len()], "the cut file is the whole one's beginning");
}

#[test]
fn a_restarted_buoys_log_goes_beside_the_earlier_one_never_over_it() {
    let dir = Dir::new("restart");
    let config = FieldLogConfig { path: dir.0.join("b3.mcap"), max_bytes: 1 << 30 };
    for k in 0..3u64 {
        let (log, writer) = FieldLog::open(&config, "b3", 0).unwrap();
        log.log(Channel::Nmea, When::At(k), &line(k));
        drop(log);
        writer.close().unwrap();
    }
    for (k, name) in ["b3.mcap", "b3-2.mcap", "b3-3.mcap"].iter().enumerate() {
        let topics = swarm_record::read_json(&std::fs::read(dir.0.join(name)).unwrap(), true).unwrap();
        assert_eq!(topics["/b3/nmea"][0].1["line"], line(k as u64).line, "{name}");
    }
}

#[test]
fn a_log_whose_writer_is_dropped_unclosed_is_finished_all_the_same() {
    let dir = Dir::new("dropped");
    let config = FieldLogConfig { path: dir.0.join("b4.mcap"), max_bytes: 1 << 30 };
    let (log, writer) = FieldLog::open(&config, "b4", 0).unwrap();
    log.log(Channel::Nmea, When::At(7), &line(7));
    // The way out of an error: the writer goes first, a handle is still held.
    drop(writer);
    let topics = swarm_record::read_json(&std::fs::read(&config.path).unwrap(), true).expect("a whole file");
    assert_eq!(topics["/b4/nmea"].len(), 1);
    drop(log);
}
