//! The field build's serial lines: NMEA 0183 framing, a line reader that survives a noisy line,
//! and the motor controller's protocol (`docs/field-build.md`).
//!
//! Both ends use this module for the framing and the motor controller's two sentences; the GPS
//! and compass sentences are formatted by the world by hand and parsed by the agent with the
//! `nmea` crate, so that each side checks the other.

/// The longest sentence NMEA 0183 allows, `$` to `\n` included.
pub const MAX_SENTENCE_BYTES: usize = 82;

/// The longest line the reader passes on (a `\r` included). Not the standard's 82: real
/// receivers write longer sentences (a Trimble's RTK fixes, with eight decimals of a minute, run
/// to 92: gpsd's `nmea-rtk.log`, `agent/tests/nmea/`), and the `nmea` crate takes up to 102. A
/// bound on a line whose end was lost, well above both; the parser judges the rest.
pub const MAX_LINE_BYTES: usize = 128;

/// The swarm's clock on the GPS, unless the scenario says otherwise (`run.start_utc`):
/// simulated time 0 is 2026-01-01T00:00:00Z, ns since the Unix epoch. The world's NMEA
/// sentences carry the time, and the agent reads its clock from them as it would on the water.
pub const DEFAULT_START_UNIX_NS: u64 = 1_767_225_600_000_000_000;

/// The longest GPS and compass sentences the world writes (`$` to `\n`): what a line's load is
/// reckoned with.
pub const GGA_MAX_BYTES: usize = 76;
pub const RMC_MAX_BYTES: usize = 78;
pub const HDT_MAX_BYTES: usize = 19;

/// The UART's bits per byte on the line: a start bit, eight data bits, a stop bit (8N1).
pub const BITS_PER_BYTE: f64 = 10.0;

/// The baud rates a port may be set to.
pub const BAUD_RATES: [u32; 7] = [4800, 9600, 19200, 38400, 57600, 115200, 230400];

/// Seconds `bytes` take on a line at `baud`.
pub fn line_time_s(bytes: usize, baud: u32) -> f64 {
    bytes as f64 * BITS_PER_BYTE / f64::from(baud)
}

/// The sentence checksum: the XOR of every byte between `$` and `*`.
pub fn checksum(body: &str) -> u8 {
    body.bytes().fold(0, |c, b| c ^ b)
}

/// A whole sentence from its body (between `$` and `*`), with its checksum and line end.
pub fn frame(body: &str) -> String {
    format!("${body}*{:02X}\r\n", checksum(body))
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    #[error("not a sentence (no `$`)")]
    NoStart,
    #[error("no checksum (no `*hh`)")]
    NoChecksum,
    #[error("checksum does not match")]
    Checksum,
    #[error("not printable ASCII")]
    NotAscii,
    #[error("an unknown or malformed sentence")]
    Malformed,
}

/// The body of one line (no line end) that is a well-formed sentence with a correct checksum.
pub fn unframe(line: &[u8]) -> Result<&str, FrameError> {
    let line = line.strip_prefix(b"$").ok_or(FrameError::NoStart)?;
    if !line.iter().all(|b| (0x20..0x7f).contains(b)) {
        return Err(FrameError::NotAscii);
    }
    let text = std::str::from_utf8(line).map_err(|_| FrameError::NotAscii)?;
    let (body, sum) = text.rsplit_once('*').ok_or(FrameError::NoChecksum)?;
    // Two upper-case hex digits, as the standard writes them.
    let hex = sum.len() == 2 && sum.bytes().all(|b| b.is_ascii_digit() || (b'A'..=b'F').contains(&b));
    let sum = hex.then(|| u8::from_str_radix(sum, 16).ok()).flatten().ok_or(FrameError::NoChecksum)?;
    if checksum(body) != sum {
        return Err(FrameError::Checksum);
    }
    Ok(body)
}

/// Splits a byte stream into lines as they come, whatever the reads' sizes. A line longer than
/// [`MAX_LINE_BYTES`] (lost line ends: sentences run together, or noise) is dropped up to the
/// next line end and counted.
#[derive(Debug, Default)]
pub struct LineReader {
    line: Vec<u8>,
    overlong: bool,
    /// Lines dropped for their length.
    pub overlong_lines: u64,
}

impl LineReader {
    /// Feeds `bytes`; calls `each` with every complete line, without its `\r\n`.
    pub fn feed(&mut self, bytes: &[u8], mut each: impl FnMut(&[u8])) {
        for &b in bytes {
            if b == b'\n' {
                if self.overlong {
                    self.overlong_lines += 1;
                } else {
                    let line = self.line.strip_suffix(b"\r").unwrap_or(&self.line);
                    if !line.is_empty() {
                        each(line);
                    }
                }
                self.line.clear();
                self.overlong = false;
            } else if self.line.len() >= MAX_LINE_BYTES {
                self.overlong = true;
            } else {
                self.line.push(b);
            }
        }
    }
}

/// Agent to motor controller: the three thrusters' commands, each in [-1, 1]. `seq` counts
/// commands, so that the controller can tell a repeated line from a new one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotorCommand {
    pub seq: u32,
    pub thrusters: [f64; 3],
}

/// Motor controller to agent, once a second: the battery's state of charge and what the
/// controller did on its own.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotorStatus {
    /// State of charge, 0 (empty) to 1.
    pub battery_fraction: f64,
    /// No valid command came for the watchdog's time: the thrusters are held at zero.
    pub watchdog_tripped: bool,
    pub battery_empty: bool,
}

const COMMAND: &str = "PBSTT";
const STATUS: &str = "PBSTS";

impl MotorCommand {
    pub fn to_line(&self) -> String {
        let [a, b, c] = self.thrusters.map(|t| t.clamp(-1.0, 1.0));
        frame(&format!("{COMMAND},{},{a:.4},{b:.4},{c:.4}", self.seq))
    }

    /// A command from one line; thrusters outside [-1, 1] or not numbers are malformed.
    pub fn from_line(line: &[u8]) -> Result<Self, FrameError> {
        let body = unframe(line)?;
        let mut fields = body.split(',');
        (fields.next() == Some(COMMAND)).then_some(()).ok_or(FrameError::Malformed)?;
        let seq = fields.next().and_then(|f| f.parse().ok()).ok_or(FrameError::Malformed)?;
        let mut thrusters = [0.0; 3];
        for t in &mut thrusters {
            *t = fields.next().and_then(|f| f.parse::<f64>().ok()).filter(|t| (-1.0..=1.0).contains(t)).ok_or(FrameError::Malformed)?;
        }
        fields.next().is_none().then_some(Self { seq, thrusters }).ok_or(FrameError::Malformed)
    }
}

impl MotorStatus {
    pub fn to_line(&self) -> String {
        let flags = format!("{}{}", if self.watchdog_tripped { "W" } else { "" }, if self.battery_empty { "E" } else { "" });
        frame(&format!("{STATUS},{:.4},{flags}", self.battery_fraction.clamp(0.0, 1.0)))
    }

    pub fn from_line(line: &[u8]) -> Result<Self, FrameError> {
        let body = unframe(line)?;
        let mut fields = body.split(',');
        (fields.next() == Some(STATUS)).then_some(()).ok_or(FrameError::Malformed)?;
        let battery_fraction = fields.next().and_then(|f| f.parse::<f64>().ok()).filter(|f| (0.0..=1.0).contains(f)).ok_or(FrameError::Malformed)?;
        let flags = fields.next().ok_or(FrameError::Malformed)?;
        if fields.next().is_some() || !flags.chars().all(|c| c == 'W' || c == 'E') {
            return Err(FrameError::Malformed);
        }
        Ok(Self { battery_fraction, watchdog_tripped: flags.contains('W'), battery_empty: flags.contains('E') })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn a_sentence_is_framed_as_nmea_0183_says() {
        // The checksum of a well-known sentence (from a u-blox receiver's manual).
        assert_eq!(frame("GPGLL,4717.11364,N,00833.91565,E,092321.00,A,A"), "$GPGLL,4717.11364,N,00833.91565,E,092321.00,A,A*60\r\n");
        let line = frame("PBSTT,7,0.5000,-1.0000,0.0000");
        assert_eq!(unframe(line.trim_end().as_bytes()), Ok("PBSTT,7,0.5000,-1.0000,0.0000"));
        assert!(line.len() <= MAX_SENTENCE_BYTES);
    }

    #[test]
    fn every_single_byte_change_is_caught() {
        let line = MotorCommand { seq: 41, thrusters: [0.25, -0.5, 1.0] }.to_line();
        let line = line.trim_end().as_bytes().to_vec();
        assert!(MotorCommand::from_line(&line).is_ok());
        for at in 0..line.len() {
            for bit in 0..8 {
                let mut bad = line.clone();
                bad[at] ^= 1 << bit;
                assert!(MotorCommand::from_line(&bad).is_err(), "flipping bit {bit} of byte {at}: {:?}", String::from_utf8_lossy(&bad));
            }
        }
    }

    #[test]
    fn the_motor_protocol_round_trips_and_refuses_what_is_out_of_range() {
        let cmd = MotorCommand { seq: u32::MAX, thrusters: [1.0, -1.0, 0.1234] };
        assert_eq!(MotorCommand::from_line(cmd.to_line().trim_end().as_bytes()), Ok(cmd));
        // Out of range on the way out is clamped; on the way in it is refused.
        let clamped = MotorCommand { seq: 1, thrusters: [3.0, f64::NEG_INFINITY, 0.0] }.to_line();
        assert_eq!(MotorCommand::from_line(clamped.trim_end().as_bytes()).unwrap().thrusters, [1.0, -1.0, 0.0]);
        for body in ["PBSTT,1,1.5,0,0", "PBSTT,1,NaN,0,0", "PBSTT,1,0,0", "PBSTT,1,0,0,0,0", "PBSTT,-1,0,0,0", "PBSTS,0.5,", "GPHDT,1.0,T"] {
            assert!(MotorCommand::from_line(frame(body).trim_end().as_bytes()).is_err(), "{body}");
        }
        for status in [MotorStatus { battery_fraction: 0.5, watchdog_tripped: false, battery_empty: false }, MotorStatus { battery_fraction: 0.0, watchdog_tripped: true, battery_empty: true }] {
            assert_eq!(MotorStatus::from_line(status.to_line().trim_end().as_bytes()), Ok(status));
        }
        for body in ["PBSTS,1.5,", "PBSTS,0.5,X", "PBSTS,0.5", "PBSTS,0.5,W,1"] {
            assert!(MotorStatus::from_line(frame(body).trim_end().as_bytes()).is_err(), "{body}");
        }
    }

    #[test]
    fn lines_come_whole_whatever_the_reads_and_a_lost_line_end_costs_both_lines() {
        let a = frame("GPHDT,12.5,T");
        let b = frame("GPHDT,13.5,T");
        let stream = format!("{a}{b}");
        for split in 0..stream.len() {
            let mut reader = LineReader::default();
            let mut lines = Vec::new();
            reader.feed(&stream.as_bytes()[..split], |l| lines.push(l.to_vec()));
            reader.feed(&stream.as_bytes()[split..], |l| lines.push(l.to_vec()));
            assert_eq!(lines, vec![a.trim_end().as_bytes().to_vec(), b.trim_end().as_bytes().to_vec()], "split at {split}");
        }
        // A line end lost between two short sentences: one line, which fails its checksum.
        let mut reader = LineReader::default();
        let mut lines = 0;
        reader.feed(format!("{}{b}", a.trim_end()).as_bytes(), |l| {
            lines += 1;
            assert_eq!(unframe(l), Err(FrameError::Checksum));
        });
        assert_eq!(lines, 1);
        // Lost between many: one overlong line, dropped and counted.
        let run_together = format!("{}\n", a.trim_end().repeat(MAX_LINE_BYTES / 10));
        reader.feed(run_together.as_bytes(), |_| lines += 1);
        assert_eq!((lines, reader.overlong_lines), (1, 1));
        reader.feed(a.as_bytes(), |_| lines += 1);
        assert_eq!(lines, 2, "the next line is read again");
    }

    #[test]
    fn a_checksum_is_two_upper_case_hex_digits_and_nothing_else() {
        // Bodies whose checksums are 0x0A and 0x5D, written every wrong way.
        let (low, lettered) = ("PBSTS,0.5000,W", "PBSTS,0.5000,");
        assert_eq!((checksum(low), checksum(lettered)), (0x0A, 0x5D), "the test's premise");
        assert_eq!(unframe(format!("${low}*0A").as_bytes()), Ok(low));
        assert_eq!(unframe(format!("${lettered}*5D").as_bytes()), Ok(lettered));
        for bad in [format!("${low}*A"), format!("${low}*00A"), format!("${low}*0a"), format!("${lettered}*5d"), format!("${low}*+A"), low.to_owned()] {
            assert!(unframe(bad.as_bytes()).is_err(), "{bad} was accepted");
        }
    }

    #[test]
    fn a_line_takes_ten_bits_a_byte() {
        // 96 bytes at 9600 baud: a tenth of a second; a longest sentence at 38400: 21 ms.
        assert!((line_time_s(96, 9600) - 0.1).abs() < 1e-12);
        assert!((line_time_s(MAX_SENTENCE_BYTES, 38_400) - 0.021_354_166_666).abs() < 1e-9);
        assert_eq!(line_time_s(0, 115_200), 0.0);
    }

    proptest! {
        /// Whatever comes down the line, the reader and both decoders return, and no line is
        /// longer than the reader's bound.
        #[test]
        fn arbitrary_bytes_never_panic(chunks in proptest::collection::vec(proptest::collection::vec(any::<u8>(), 0..200), 0..8)) {
            let mut reader = LineReader::default();
            for chunk in &chunks {
                reader.feed(chunk, |line| {
                    assert!(line.len() <= MAX_LINE_BYTES);
                    let _ = MotorCommand::from_line(line);
                    let _ = MotorStatus::from_line(line);
                });
            }
        }

        #[test]
        fn commands_round_trip_to_a_ten_thousandth(seq: u32, t in proptest::array::uniform3(-1.0f64..=1.0)) {
            let back = MotorCommand::from_line(MotorCommand { seq, thrusters: t }.to_line().trim_end().as_bytes()).unwrap();
            prop_assert_eq!(back.seq, seq);
            for (got, sent) in back.thrusters.iter().zip(t) {
                prop_assert!((got - sent).abs() <= 0.5e-4 + 1e-12);
            }
        }
    }
}
