//! What reading a trial's logs costs: `orchestrator calibrate` over field logs of a whole trial,
//! its wall time and peak memory against the logs' size, beside the time it takes only to
//! decompress them (the floor a streaming reader is held to).
//!
//! The logs are made here, on the field log's own channels and schemas at a field build's rates
//! (`agent::field_log`), as a rehearsal's field logs hold them (`--hardware serial`): every NMEA
//! line the receiver and compass send (GGA, RMC and HDT at 10 Hz), a sensor frame, a thruster
//! command and the buoy's telemetry each control cycle (10 Hz), the motor controller's report
//! each second, a beacon sent each second and every other buoy's heard. Each buoy lies still for its
//! first ten minutes, then drives: what `calibrate` fits from a trial.

use std::collections::BTreeMap;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

use rand::{Rng, SeedableRng};
use swarm_record as record;

/// The field build's rates: control cycles, GPS epochs, beacons, a second.
const CONTROL_HZ: u64 = 10;
const GPS_HZ: u64 = 10;

/// One size measured.
pub struct Row {
    pub buoys: usize,
    pub hours: f64,
    pub bytes: u64,
    /// Streaming every chunk through its decompression, and nothing else, s.
    pub decompress_s: f64,
    /// `calibrate` over them, as a process: wall time, s, and peak resident memory, bytes.
    pub calibrate_s: f64,
    pub peak_rss_bytes: u64,
}

/// Writes `buoys` field logs of `hours` each into `dir` (`b0.mcap`, ...), made from `seed`.
pub fn write_trial(dir: &Path, buoys: usize, hours: f64, seed: u64) -> anyhow::Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir)?;
    let paths: Vec<PathBuf> = (0..buoys).map(|i| dir.join(format!("b{i}.mcap"))).collect();
    let jobs: Vec<(usize, &PathBuf)> = paths.iter().enumerate().collect();
    let results: Vec<anyhow::Result<()>> =
        rayon::iter::ParallelIterator::collect(rayon::iter::ParallelIterator::map(rayon::iter::IntoParallelIterator::into_par_iter(jobs), |(i, p)| write_buoy(p, i, buoys, hours, seed)));
    results.into_iter().collect::<anyhow::Result<Vec<()>>>()?;
    Ok(paths)
}

/// A field log being written: its channels by name and each one's sequence.
struct LogWriter {
    w: mcap::Writer<BufWriter<std::fs::File>>,
    node: String,
    start_ns: u64,
    ids: BTreeMap<&'static str, u16>,
    sequences: BTreeMap<u16, u32>,
}

impl LogWriter {
    fn create(path: &Path, node: String, start_ns: u64) -> anyhow::Result<Self> {
        let mut w = record::write_options(1 << 20).create(BufWriter::with_capacity(1 << 20, std::fs::File::create(path)?))?;
        w.write_metadata(&mcap::records::Metadata { name: record::CLOCK_METADATA.into(), metadata: BTreeMap::from([("start_unix_ns".to_owned(), start_ns.to_string())]) })?;
        Ok(Self { w, node, start_ns, ids: BTreeMap::new(), sequences: BTreeMap::new() })
    }

    fn channel(&mut self, name: &'static str, schema: (String, String, Vec<u8>)) -> anyhow::Result<()> {
        let s = self.w.add_schema(&schema.0, &schema.1, &schema.2)?;
        let id = self.w.add_channel(s, &format!("/{}/{name}", self.node), "protobuf", &BTreeMap::new())?;
        self.ids.insert(name, id);
        Ok(())
    }

    fn put(&mut self, name: &str, t_ns: u64, data: &[u8]) -> anyhow::Result<()> {
        let id = self.ids[name];
        let seq = self.sequences.entry(id).or_insert(0);
        *seq += 1;
        let t = self.start_ns + t_ns;
        self.w.write_to_known_channel(&mcap::records::MessageHeader { channel_id: id, sequence: *seq, log_time: t, publish_time: t }, data)?;
        Ok(())
    }

    fn finish(mut self) -> anyhow::Result<()> {
        self.w.finish()?;
        self.w.into_inner().flush()?;
        Ok(())
    }
}

fn write_buoy(path: &Path, i: usize, buoys: usize, hours: f64, seed: u64) -> anyhow::Result<()> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ (i as u64) << 20);
    let mut w = LogWriter::create(path, format!("b{i}"), 1_767_225_600_000_000_000u64)?;
    w.channel("nmea", record::schema_of::<record::NmeaLine>())?;
    w.channel("sensors", record::schema_of::<record::Sensors>())?;
    w.channel("thrusters", record::schema_of::<record::Thrusters>())?;
    w.channel("telemetry", record::schema_of::<record::Telemetry>())?;
    w.channel("motor", record::schema_of::<record::MotorReport>())?;
    w.channel("radio", record::schema_of::<record::RadioMessage>())?;
    let (lat0, lon0) = (1.3404 + 1e-4 * i as f64, 103.9306);
    let (mut x, mut y, mut heading) = (0.0f64, 0.0f64, 0.0f64);
    let (mut lat, mut lon) = (lat0, lon0);
    let cycles = (hours * 3600.0 * CONTROL_HZ as f64) as u64;
    let mut battery = 1.0f64;
    for k in 0..cycles {
        let t_ns = k * 1_000_000_000 / CONTROL_HZ;
        let t_s = k as f64 / CONTROL_HZ as f64;
        let moving = t_s >= 600.0;
        let commands = if moving { vec![0.6 + 0.1 * (t_s / 30.0).sin(), -0.3, -0.3] } else { vec![0.0; 3] };
        if moving {
            heading += 0.01;
            x += 0.05 * heading.cos();
            y += 0.05 * heading.sin();
            // The motor controller's report, each second: the frames repeat it between.
            if k % CONTROL_HZ == 0 {
                battery -= 2e-5;
            }
        }
        if k % (CONTROL_HZ / GPS_HZ).max(1) == 0 {
            let (e, n) = (x + rng.random_range(-1.0..1.0), y + rng.random_range(-1.0..1.0));
            lat = lat0 + n / 111_320.0;
            lon = lon0 + e / (111_320.0 * lat0.to_radians().cos());
            let hms = format!("{:02}{:02}{:05.2}", (t_s / 3600.0) as u64 % 24, (t_s / 60.0) as u64 % 60, t_s % 60.0);
            for line in [
                format!("$GPGGA,{hms},{:.6},N,{:.6},E,1,12,0.9,{:.1},M,7.0,M,,*{:02X}", lat * 100.0, lon * 100.0, rng.random_range(3.0..5.0), rng.random::<u8>()),
                format!("$GPRMC,{hms},A,{:.6},N,{:.6},E,{:.3},{:.1},010126,,,A*{:02X}", lat * 100.0, lon * 100.0, rng.random_range(0.0..2.0), heading.to_degrees() % 360.0, rng.random::<u8>()),
                format!("$HCHDT,{:.1},T*{:02X}", (heading.to_degrees() + rng.random_range(-2.0..2.0)).rem_euclid(360.0), rng.random::<u8>()),
            ] {
                w.put("nmea", t_ns, &record::encode(&record::NmeaLine { line, read_at_s: t_s + 0.01 }))?;
            }
        }
        let heading_rad = heading + rng.random_range(-0.03..0.03);
        let gps = record::Gps { lat_deg: lat, lon_deg: lon, quality: "fix_3d".into() };
        w.put("sensors", t_ns, &record::encode(&record::Sensors { gps: Some(gps), heading_rad: Some(heading_rad), battery }))?;
        w.put("thrusters", t_ns, &record::encode(&record::Thrusters { commands }))?;
        let telemetry = record::Telemetry {
            estimate_m: vec![x + rng.random_range(-0.5..0.5), y + rng.random_range(-0.5..0.5)],
            desired_velocity_mps: vec![0.5 * heading.cos(), 0.5 * heading.sin()],
            neighbours: buoys as u32 - 1,
            neighbours_heard: buoys as u32 - 1,
            beacons_received: k / CONTROL_HZ * (buoys as u64 - 1),
            mission_seq: Some(1),
            rejected: Vec::new(),
        };
        w.put("telemetry", t_ns, &record::encode(&telemetry))?;
        if k % CONTROL_HZ == 0 {
            w.put("motor", t_ns, &record::encode(&record::MotorReport { battery_fraction: battery, watchdog_tripped: false, read_at_s: t_s }))?;
            beacons(&mut w, &mut rng, (i, buoys), k / CONTROL_HZ, t_ns)?;
        }
    }
    w.finish()
}

/// A second's beacons: its own sent and the others' heard, 97% of them.
fn beacons(w: &mut LogWriter, rng: &mut impl Rng, (i, buoys): (usize, usize), seq: u64, t_ns: u64) -> anyhow::Result<()> {
    let beacon = |direction: &str, sender: String| record::RadioMessage {
        direction: direction.into(),
        key: "swarm/beacon".into(),
        bytes: 96,
        outcome: (direction == "heard").then(|| "taken".into()),
        rssi_dbm: None,
        sender: Some(sender),
        sequence: Some(seq),
    };
    w.put("radio", t_ns, &record::encode(&beacon("sent", format!("b{i}"))))?;
    for j in (0..buoys).filter(|j| *j != i) {
        if rng.random::<f64>() < 0.97 {
            w.put("radio", t_ns + 5_000_000 + j as u64 * 1000, &record::encode(&beacon("heard", format!("b{j}"))))?;
        }
    }
    Ok(())
}

/// Decompresses every chunk of `files` and reads nothing of it, s.
fn decompress_only(files: &[PathBuf]) -> anyhow::Result<f64> {
    let t = Instant::now();
    for f in files {
        record::stream::stream(std::io::BufReader::with_capacity(1 << 20, std::fs::File::open(f)?), &|_| false, &mut |_| Ok(()))?;
    }
    Ok(t.elapsed().as_secs_f64())
}

/// `orchestrator calibrate` over `files` as a child: its wall time, s, and peak RSS, bytes.
fn calibrate(files: &[PathBuf], scenario: &Path, out: &Path) -> anyhow::Result<(f64, u64)> {
    let exe = orchestrator::runtime::launch::binary("orchestrator")?;
    let t = Instant::now();
    let child = std::process::Command::new(exe)
        .arg("calibrate")
        .args(files)
        .arg("--scenario")
        .arg(scenario)
        .arg("--out")
        .arg(out)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()?;
    let pid = child.id() as libc::pid_t;
    let (mut status, mut usage) = (0, unsafe { std::mem::zeroed::<libc::rusage>() });
    // SAFETY: waits for our own child, with valid pointers for its status and usage.
    let waited = unsafe { libc::wait4(pid, &mut status, 0, &mut usage) };
    anyhow::ensure!(waited == pid, "waiting for calibrate: {}", std::io::Error::last_os_error());
    let wall = t.elapsed().as_secs_f64();
    anyhow::ensure!(libc::WIFEXITED(status) && libc::WEXITSTATUS(status) == 0, "calibrate failed over {} logs (status {status})", files.len());
    Ok((wall, usage.ru_maxrss as u64 * 1024))
}

/// Each of `hours` for a trial of `buoys`, in `dir`; with `keep`, each size's logs stay there and
/// are read again by the next measurement of that size instead of being made anew.
pub fn logs(dir: &Path, buoys: usize, hours: &[f64], keep: bool) -> anyhow::Result<Vec<Row>> {
    let scenario = dir.join("trial.toml");
    std::fs::create_dir_all(dir)?;
    let fleet = format!("[[fleet]]\nclass = \"v1\"\ncount = {buoys}\nlaunch_m = [0.0, 0.0]\n");
    std::fs::write(&scenario, format!("[site]\norigin_lat_deg = 1.3404\norigin_lon_deg = 103.9306\n\n[area]\nshape = \"disk\"\nradius_m = 30.0\n\n[run]\nduration_s = 60.0\n\n{fleet}"))?;
    let mut rows = Vec::new();
    for h in hours {
        let logs_dir = dir.join(format!("logs-{buoys}x{h}h"));
        let done = logs_dir.join("done");
        let files = if keep && done.exists() {
            (0..buoys).map(|i| logs_dir.join(format!("b{i}.mcap"))).collect()
        } else {
            let files = write_trial(&logs_dir, buoys, *h, 7)?;
            std::fs::write(&done, "")?;
            files
        };
        let bytes = files.iter().map(|f| std::fs::metadata(f).map(|m| m.len()).unwrap_or(0)).sum();
        let decompress_s = decompress_only(&files)?;
        let (calibrate_s, peak_rss_bytes) = calibrate(&files, &scenario, &dir.join("calibration"))?;
        rows.push(Row { buoys, hours: *h, bytes, decompress_s, calibrate_s, peak_rss_bytes });
        if !keep {
            std::fs::remove_dir_all(&logs_dir).ok();
        }
    }
    Ok(rows)
}
