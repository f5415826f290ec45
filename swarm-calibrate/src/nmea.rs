//! A receiver's NMEA 0183 capture, streamed line by line: its fixes from GGA and RMC merged by
//! time (a GGA and an RMC of one epoch are one fix, the GGA's position kept for its precision),
//! timed by the receiver's own clock. Lines that do not parse are counted, not fatal: a capture
//! off a serial line has some.

use std::io::Read;

use anyhow::bail;
use swarm_core::LatLon;

/// A gap in a channel's times beyond this is a clock that jumped, not a pause: s.
pub const MAX_GAP_S: f64 = 3600.0;
/// A receiver's clock may step back this much as it settles (a real Telit HE910 does, by 0.3 s):
/// the fix is left out. Further back is a clock that jumped. s.
pub const MAX_STEP_BACK_S: f64 = 1.0;
/// The longest line of an NMEA capture kept, bytes (a sentence is at most 82, a Trimble's RTK
/// fix 128); a longer one is counted unreadable and skipped, never held.
pub const MAX_NMEA_LINE: usize = 1024;

/// A capture's fixes (time s from its first, position) and what a reader should know of it.
pub struct Capture {
    pub fixes: Vec<(f64, LatLon)>,
    pub note: String,
}

/// One epoch of the receiver: the time it gives (ms), the line it began on, and what its GGA
/// and RMC said (none: not sent; `Some(None)`: sent without a fix).
#[derive(Default)]
struct Epoch {
    t_ms: i64,
    line: usize,
    gga: Option<Option<LatLon>>,
    rmc: Option<Option<LatLon>>,
}

#[derive(Default)]
struct Counts {
    lines: usize,
    bad: usize,
    other: usize,
    sentences: usize,
    gga: usize,
    rmc: usize,
    both: usize,
    gga_alone: usize,
    rmc_alone: usize,
    stepped_back: usize,
}

struct Reader {
    counts: Counts,
    epoch: Option<Epoch>,
    /// The last epoch's time and line, and the days its clock has passed midnight.
    last: Option<(f64, usize)>,
    days: f64,
    t0: Option<f64>,
    fixes: Vec<(f64, LatLon)>,
}

pub fn read(mut bytes: impl Read, size: u64) -> anyhow::Result<Capture> {
    let mut r = Reader { counts: Counts::default(), epoch: None, last: None, days: 0.0, t0: None, fixes: Vec::new() };
    let mut line = Vec::with_capacity(MAX_NMEA_LINE);
    let (mut number, mut overlong) = (0usize, false);
    let mut buf = vec![0u8; 1 << 16];
    loop {
        let n = bytes.read(&mut buf)?;
        if n == 0 {
            break;
        }
        for &b in &buf[..n] {
            if b == b'\n' {
                number += 1;
                if overlong {
                    r.counts.lines += 1;
                    r.counts.bad += 1;
                } else {
                    r.line(&line, number)?;
                }
                line.clear();
                overlong = false;
            } else if line.len() < MAX_NMEA_LINE {
                line.push(b);
            } else {
                overlong = true;
            }
        }
    }
    if !line.is_empty() || overlong {
        r.line(&line, number + 1)?;
    }
    r.flush()?;
    let c = &r.counts;
    if c.sentences == 0 {
        bail!("neither an MCAP file nor an NMEA log: none of its {} lines ({size} bytes) is an NMEA sentence", c.lines);
    }
    if r.fixes.is_empty() {
        bail!("no fix in its {} GGA and {} RMC sentences ({} lines): a fix-less log", c.gga, c.rmc, c.lines);
    }
    let note = format!(
        "an NMEA capture: {} fixes ({} epochs with both a GGA and an RMC, {} with a GGA alone, {} with an RMC alone) in {} lines ({} unreadable, {} sentences of kinds not read, {} not after the one before: the receiver's clock stepping back by under {MAX_STEP_BACK_S} s); no motors, so all one still segment",
        r.fixes.len(),
        c.both,
        c.gga_alone,
        c.rmc_alone,
        c.lines,
        c.bad,
        c.other,
        c.stepped_back
    );
    Ok(Capture { fixes: r.fixes, note })
}

impl Reader {
    fn line(&mut self, line: &[u8], number: usize) -> anyhow::Result<()> {
        let line = line.strip_suffix(b"\r").unwrap_or(line);
        if line.is_empty() {
            return Ok(());
        }
        self.counts.lines += 1;
        if !line.starts_with(b"$") {
            self.counts.bad += 1;
            return Ok(());
        }
        let parsed = match nmea::parse_bytes(line) {
            Ok(p) => p,
            Err(nmea::Error::Unsupported(_) | nmea::Error::Unknown(_) | nmea::Error::DisabledSentence) => {
                self.counts.other += 1;
                return Ok(());
            }
            Err(_) => {
                self.counts.bad += 1;
                return Ok(());
            }
        };
        self.counts.sentences += 1;
        let (time, fix, is_gga) = match parsed {
            nmea::ParseResult::RMC(r) => {
                self.counts.rmc += 1;
                let valid = !matches!(r.status_of_fix, nmea::sentences::rmc::RmcStatusOfFix::Invalid);
                (r.fix_time, fix(valid, r.lat, r.lon), false)
            }
            nmea::ParseResult::GGA(g) => {
                self.counts.gga += 1;
                (g.fix_time, fix(g.fix_type.is_some_and(|f| f.is_valid()), g.latitude, g.longitude), true)
            }
            _ => return Ok(()),
        };
        let Some(time) = time else { return Ok(()) };
        let t_ms = (seconds_of_day(time) * 1000.0).round() as i64;
        if self.epoch.as_ref().is_some_and(|e| e.t_ms != t_ms) {
            self.flush()?;
        }
        let e = self.epoch.get_or_insert_with(|| Epoch { t_ms, line: number, ..Epoch::default() });
        if is_gga {
            e.gga = Some(fix)
        } else {
            e.rmc = Some(fix)
        }
        Ok(())
    }

    /// The epoch ends: its fix, once, on the capture's clock.
    fn flush(&mut self) -> anyhow::Result<()> {
        let Some(e) = self.epoch.take() else { return Ok(()) };
        // The time of day, past midnight as often as it has wrapped: a time more than 12 hours
        // before the last is the next day.
        let mut t = e.t_ms as f64 / 1000.0 + self.days * 86_400.0;
        if let Some((a, _)) = self.last
            && t < a - 43_200.0
        {
            self.days += 1.0;
            t += 86_400.0;
        }
        if let Some((a, l0)) = self.last {
            if t < a - MAX_STEP_BACK_S {
                bail!("line {}: the time goes back {:.1} s from line {l0}'s: the clock jumped", e.line, a - t);
            }
            if t - a > MAX_GAP_S {
                bail!("line {}: the time is {:.0} s after line {l0}'s: the clock jumped", e.line, t - a);
            }
            if t <= a {
                self.counts.stepped_back += 1;
                return Ok(());
            }
        }
        self.last = Some((t, e.line));
        let c = &mut self.counts;
        let position = match (e.gga.flatten(), e.rmc.flatten()) {
            (Some(g), Some(_)) => {
                c.both += 1;
                g
            }
            (Some(g), None) => {
                c.gga_alone += 1;
                g
            }
            (None, Some(r)) => {
                c.rmc_alone += 1;
                r
            }
            (None, None) => return Ok(()),
        };
        let t0 = *self.t0.get_or_insert(t);
        self.fixes.push((t - t0, position));
        Ok(())
    }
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

#[cfg(test)]
mod tests {
    use swarm_core::serial::frame;

    fn gga(t: &str, quality: u8, lat: &str) -> String {
        frame(&format!("GPGGA,{t},{lat},N,00420.8266,E,{quality},08,1.0,10.0,M,47.0,M,,"))
    }

    fn rmc(t: &str, status: &str, lat: &str) -> String {
        frame(&format!("GPRMC,{t},{status},{lat},N,00420.8266,E,0.1,0.0,120319,,,A"))
    }

    #[test]
    fn a_gga_and_an_rmc_of_one_epoch_are_one_fix_and_each_alone_is_one_too() {
        // Epoch 1: both, with fixes (the GGA's position kept); 2: a GGA alone; 3: an RMC alone;
        // 4: a GGA without a fix and an RMC with one; 5: neither has a fix.
        let text = [
            gga("100000.00", 1, "5050.0000"),
            rmc("100000.00", "A", "5050.0001"),
            gga("100001.00", 1, "5050.0002"),
            rmc("100002.00", "A", "5050.0003"),
            gga("100003.00", 0, "5050.0004"),
            rmc("100003.00", "A", "5050.0005"),
            rmc("100004.00", "V", "5050.0006"),
            gga("100004.00", 0, "5050.0006"),
        ]
        .concat();
        let c = super::read(text.as_bytes(), text.len() as u64).unwrap();
        let times: Vec<f64> = c.fixes.iter().map(|f| f.0).collect();
        assert_eq!(times, [0.0, 1.0, 2.0, 3.0]);
        let minutes = |f: &(f64, swarm_core::LatLon)| ((f.1.lat_deg - 50.0) * 60.0 * 1e4).round() as i64;
        assert_eq!(c.fixes.iter().map(minutes).collect::<Vec<_>>(), [500_000, 500_002, 500_003, 500_005]);
        assert!(c.note.contains("4 fixes (1 epochs with both a GGA and an RMC, 1 with a GGA alone, 2 with an RMC alone)"), "{}", c.note);
    }

    #[test]
    fn gga_times_pass_midnight() {
        let text = [gga("235959.00", 1, "5050.0000"), gga("000000.00", 1, "5050.0000"), gga("000001.00", 1, "5050.0000")].concat();
        let c = super::read(text.as_bytes(), text.len() as u64).unwrap();
        assert_eq!(c.fixes.iter().map(|f| f.0).collect::<Vec<_>>(), [0.0, 1.0, 2.0]);
    }
}
