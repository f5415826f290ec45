//! A recording or field log read as a stream: record by record from any reader, a chunk at a
//! time, decoding only the channels asked for. Memory is set by a chunk, never by the file, so
//! a day's logs read on a small machine; a file is read once, at the speed of its decompression.
//!
//! What is wrong is said with where: the byte at which the record that failed starts, and what
//! it is. A file that stops inside a record, or without its footer, is *cut* (a killed run, a
//! pulled card): read up to the last whole chunk and said, not an error. A file whose bytes are
//! not MCAP's from some point on (a length no record has, a chunk that fails its check, an opcode
//! MCAP does not have) is *garbled* there: an error, for what follows it cannot be trusted.

use std::collections::BTreeMap;
use std::io::Read;

use anyhow::{Context, bail};
use mcap::records::{Record, op};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use serde_json::Value;

use crate::{CLOCK_METADATA, Decoder};

/// The longest record (a chunk, compressed or not) a recording may have, bytes: the recorder's
/// and the field log's chunks are a few megabytes; a length beyond this is a garbled one, refused
/// before it is allocated.
pub const MAX_RECORD_BYTES: u64 = 256 << 20;

/// Bytes that are not MCAP's from `at` on: what follows cannot be trusted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("garbled at byte {at}: {what}")]
pub struct Garbled {
    pub at: u64,
    pub what: String,
}

/// What a stream of one file gives its visitor, in file order.
pub enum Item<'a> {
    /// A metadata record (the `scenario`, the `clock`, a field log's drop counts).
    Metadata { name: &'a str, metadata: &'a BTreeMap<String, String> },
    /// A channel, when the file first gives it: its record, and its schema's name, encoding and
    /// data (a copy of the file needs them).
    Channel { channel: &'a mcap::records::Channel, schema: Option<(&'a str, &'a str, &'a [u8])> },
    /// A message of a channel asked for.
    Message(Message<'a>),
}

/// A message of a channel asked for: its topic, simulated time (ns since the file's clock start)
/// and its bytes, with the decoder that has its channel's schema: decoded whole ([`Message::json`])
/// or a few fields picked ([`Decoder::picker`]).
pub struct Message<'a> {
    pub topic: &'a str,
    pub t_ns: u64,
    pub data: &'a [u8],
    /// Its schema's name.
    pub schema: &'a str,
    pub decoder: &'a Decoder,
    /// Its number on its channel (1, 2, ...), and its times as the file has them (ns since the
    /// Unix epoch, or simulated time in a file without a clock).
    pub sequence: u32,
    pub log_time_ns: u64,
    pub publish_time_ns: u64,
}

impl Message<'_> {
    /// The whole message as JSON, by its channel's schema.
    pub fn json(&self) -> anyhow::Result<Value> {
        self.decoder.decode(self.schema, self.data).map_err(|e| anyhow::anyhow!("{} message {}: {e}", self.topic, self.sequence))
    }
}

/// How a stream ended.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Ending {
    /// Its footer was read: the file was closed.
    pub closed: bool,
    /// Not closed: where and how it stops.
    pub cut: Option<String>,
    /// Bytes read.
    pub bytes: u64,
    /// Messages in the file (of every channel), and of the channels asked for.
    pub messages: u64,
    pub asked: u64,
    /// The last message's simulated time, ns.
    pub last_t_ns: u64,
}

struct Channel {
    topic: String,
    /// Its schema's name; none: a channel without one, never decoded.
    schema: Option<String>,
    wanted: bool,
    next_sequence: u32,
}

/// Reads `file` (an MCAP stream) to its end, handing `visit` its metadata and the messages of the
/// channels `wanted` accepts; every channel's messages must be numbered 1, 2, 3, ... (a gap is a
/// message lost: an error naming it).
pub fn stream(mut file: impl Read, wanted: &dyn Fn(&str) -> bool, visit: &mut dyn FnMut(Item) -> anyhow::Result<()>) -> anyhow::Result<Ending> {
    let options = LinearReaderOptions::default().with_emit_chunks(true).with_record_length_limit(MAX_RECORD_BYTES as usize);
    let mut reader = LinearReader::new_with_options(options);
    let mut state = State { wants: wanted, start_ns: 0, channels: BTreeMap::new(), schemas: BTreeMap::new(), decoder: Decoder::default(), ending: Ending::default() };
    // The offset of the record being read: after the 8 bytes of the magic.
    let mut at: u64 = mcap::MAGIC.len() as u64;
    let mut read: u64 = 0;
    // The stream's last bytes so far: a file whose record runs past its end but which ends in
    // MCAP's magic was not cut, its record's length is garbled.
    let mut tail: Vec<u8> = Vec::with_capacity(16);
    while let Some(event) = reader.next_event() {
        match event {
            Ok(LinearReadEvent::ReadRequest(need)) => {
                let buf = reader.insert(need.max(64 << 10));
                let n = loop {
                    match file.read(buf) {
                        Ok(n) => break n,
                        Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                        Err(e) => return Err(e).with_context(|| format!("cannot read at byte {read}")),
                    }
                };
                read += n as u64;
                tail.extend_from_slice(&buf[n.saturating_sub(8)..n]);
                tail.drain(..tail.len().saturating_sub(8));
                reader.notify_read(n);
            }
            Ok(LinearReadEvent::Record { data, opcode }) => {
                state.record(opcode, data, at, visit)?;
                at += 9 + data.len() as u64;
                if opcode == op::FOOTER {
                    state.ending.closed = true;
                }
            }
            Err(mcap::McapError::UnexpectedEof) => {
                if !state.ending.closed && read > at + 9 + mcap::MAGIC.len() as u64 && tail == mcap::MAGIC {
                    return Err(Garbled { at, what: format!("a record that runs past the end of the file, at byte {read}, which ends whole (in MCAP's end magic)") }.into());
                }
                let what = if read <= at { format!("after its last whole record, at byte {at}") } else { format!("at byte {read}, inside the record that starts at byte {at}") };
                state.ending.cut = Some(if state.ending.closed { format!("ends {what}, in its end magic") } else { format!("not closed (cut short): it ends {what}") });
                break;
            }
            Err(mcap::McapError::BadMagic) if at == mcap::MAGIC.len() as u64 && !state.ending.closed => bail!("not an MCAP file: it does not start with MCAP's magic"),
            Err(e) => return Err(Garbled { at, what: format!("{} ({e})", what_failed(&e)) }.into()),
        }
    }
    if read < mcap::MAGIC.len() as u64 {
        bail!("not an MCAP file: {read} bytes, fewer than MCAP's magic");
    }
    state.ending.bytes = read;
    if !state.ending.closed && state.ending.cut.is_none() {
        state.ending.cut = Some(format!("not closed: it ends at byte {read} with no footer"));
    }
    Ok(state.ending)
}

/// Which part of a record a reading error is about.
fn what_failed(e: &mcap::McapError) -> &'static str {
    match e {
        mcap::McapError::RecordTooLarge { .. } | mcap::McapError::ChunkTooLarge(_) => "a record longer than any a recording has",
        mcap::McapError::BadChunkCrc { .. } => "a chunk that fails its CRC",
        mcap::McapError::BadDataCrc { .. } | mcap::McapError::BadSummaryCrc { .. } => "a section that fails its CRC",
        mcap::McapError::BadChunkLength { .. } | mcap::McapError::UnexpectedEoc => "a chunk whose lengths disagree",
        _ => "not a record MCAP has",
    }
}

/// A message's number and times.
#[derive(Clone, Copy)]
struct Times {
    t_ns: u64,
    sequence: u32,
    log: u64,
    publish: u64,
}

struct State<'w> {
    wants: &'w dyn Fn(&str) -> bool,
    start_ns: u64,
    channels: BTreeMap<u16, Channel>,
    schemas: BTreeMap<u16, (String, String, Vec<u8>)>,
    decoder: Decoder,
    ending: Ending,
}

impl State<'_> {
    /// One top-level record, at byte `at`.
    fn record(&mut self, opcode: u8, data: &[u8], at: u64, visit: &mut dyn FnMut(Item) -> anyhow::Result<()>) -> anyhow::Result<()> {
        // Opcodes beyond the specification's (0x01 to 0x0F; 0x80 and up are private) are bytes
        // that are not MCAP's.
        if opcode == 0 || (0x10..0x80).contains(&opcode) {
            return Err(Garbled { at, what: format!("opcode {opcode:#04x} is no MCAP record's") }.into());
        }
        let record = mcap::parse_record(opcode, data).map_err(|e| Garbled { at, what: format!("a record (opcode {opcode:#04x}) that does not parse: {e}") })?;
        match record {
            Record::Chunk { header, data } => {
                if header.uncompressed_size > MAX_RECORD_BYTES {
                    return Err(Garbled { at, what: format!("a chunk that would hold {} bytes, more than any a recording has", header.uncompressed_size) }.into());
                }
                if header.compressed_size != data.len() as u64 || (header.compression.is_empty() && header.uncompressed_size != header.compressed_size) {
                    return Err(Garbled {
                        at,
                        what: format!("a chunk whose lengths disagree ({} bytes said, {} there, {} uncompressed)", header.compressed_size, data.len(), header.uncompressed_size),
                    }
                    .into());
                }
                // The whole chunk is decompressed, and its check passed, before any of it is used;
                // each record inside it must fit inside it.
                let raw: std::borrow::Cow<[u8]> = match header.compression.as_str() {
                    "" => data,
                    "zstd" => zstd::bulk::decompress(&data, header.uncompressed_size as usize).map_err(|e| Garbled { at, what: format!("a chunk that does not decompress ({e})") })?.into(),
                    other => bail!("the chunk at byte {at} is compressed with {other:?}, which this reader does not read (zstd only)"),
                };
                if raw.len() as u64 != header.uncompressed_size {
                    return Err(Garbled { at, what: format!("a chunk of {} bytes that says {}", raw.len(), header.uncompressed_size) }.into());
                }
                if header.uncompressed_crc != 0 && crc32fast::hash(&raw) != header.uncompressed_crc {
                    return Err(Garbled { at, what: "a chunk that fails its CRC".into() }.into());
                }
                let mut messages: Vec<(u16, Times, &[u8])> = Vec::new();
                let mut pos = 0usize;
                while pos < raw.len() {
                    let head = raw.get(pos..pos + 9).ok_or_else(|| Garbled { at, what: format!("a chunk whose last record is cut, {} bytes into it", pos) })?;
                    let (inner_op, len) = (head[0], u64::from_le_bytes(head[1..].try_into().expect("8 bytes")));
                    let body = usize::try_from(len)
                        .ok()
                        .and_then(|len| raw.get(pos + 9..(pos + 9).checked_add(len)?))
                        .ok_or_else(|| Garbled { at, what: format!("a chunk with a record {len} bytes long, {pos} bytes into it, longer than what is left of it") })?;
                    let r = mcap::parse_record(inner_op, body)
                        .map_err(|e| Garbled { at, what: format!("a chunk with a record (opcode {inner_op:#04x}, {pos} bytes into it) that does not parse: {e}") })?;
                    if let Some(m) = self.inner(r, at, visit)? {
                        messages.push(m);
                    }
                    pos += 9 + body.len();
                }
                for (id, times, data) in messages {
                    self.visit(id, times, data, visit)?;
                }
            }
            other => {
                if let Some((id, times, data)) = self.inner(other, at, visit)? {
                    self.visit(id, times, data, visit)?;
                }
            }
        }
        Ok(())
    }

    fn visit(&self, id: u16, times: Times, data: &[u8], visit: &mut dyn FnMut(Item) -> anyhow::Result<()>) -> anyhow::Result<()> {
        let c = &self.channels[&id];
        let schema = c.schema.as_deref().expect("a wanted channel has a schema");
        visit(Item::Message(Message { topic: &c.topic, t_ns: times.t_ns, data, schema, decoder: &self.decoder, sequence: times.sequence, log_time_ns: times.log, publish_time_ns: times.publish }))
    }

    /// A record outside a chunk or in one: the messages of wanted channels come back, by channel.
    fn inner<'r>(&mut self, record: Record<'r>, at: u64, visit: &mut dyn FnMut(Item) -> anyhow::Result<()>) -> anyhow::Result<Option<(u16, Times, &'r [u8])>> {
        match record {
            Record::Schema { header, data } => {
                self.schemas.insert(header.id, (header.name, header.encoding, data.into_owned()));
            }
            Record::Channel(c) => {
                let schema = match c.schema_id {
                    0 => None,
                    id => Some(self.schemas.get(&id).ok_or_else(|| Garbled { at, what: format!("channel {} names schema {id}, which the file has not given", c.topic) })?),
                };
                if let Some((name, encoding, _)) = schema
                    && encoding != "protobuf"
                {
                    bail!("channel {}: schema {name} is {encoding:?}, not protobuf", c.topic);
                }
                // A channel given again (a writer may repeat it) keeps its count; another topic
                // under the same id is not a file a writer made.
                if let Some(old) = self.channels.get(&c.id) {
                    if old.topic != c.topic {
                        return Err(Garbled { at, what: format!("channel {} given again as {}", old.topic, c.topic) }.into());
                    }
                    return Ok(None);
                }
                let wanted = schema.is_some() && (self.wants)(&c.topic);
                if wanted && let Some((name, _, data)) = schema {
                    self.decoder.add_schema(name, data).with_context(|| format!("channel {}", c.topic))?;
                }
                visit(Item::Channel { channel: &c, schema: schema.map(|(n, e, d)| (n.as_str(), e.as_str(), d.as_slice())) })?;
                let schema = schema.map(|(name, _, _)| name.clone());
                self.channels.insert(c.id, Channel { topic: c.topic, schema, wanted, next_sequence: 1 });
            }
            Record::Metadata(m) => {
                if m.name == CLOCK_METADATA {
                    let text = m.metadata.get("start_unix_ns").context("the clock metadata has no start_unix_ns")?;
                    self.start_ns = text.parse().map_err(|_| anyhow::anyhow!("the clock metadata: start_unix_ns {text:?} is not a count of nanoseconds"))?;
                }
                visit(Item::Metadata { name: &m.name, metadata: &m.metadata })?;
            }
            Record::Message { header, data } => {
                let c = self.channels.get_mut(&header.channel_id).ok_or_else(|| Garbled { at, what: format!("a message on channel {}, which the file has not given", header.channel_id) })?;
                anyhow::ensure!(
                    header.sequence == c.next_sequence,
                    "{}: message {} is missing (the one at {} ns, in the record at byte {at}, is number {})",
                    c.topic,
                    c.next_sequence,
                    header.log_time,
                    header.sequence
                );
                c.next_sequence += 1;
                self.ending.messages += 1;
                let t_ns = header
                    .log_time
                    .checked_sub(self.start_ns)
                    .with_context(|| format!("{}: message {} at {} ns, before the recording's start ({} ns)", c.topic, header.sequence, header.log_time, self.start_ns))?;
                self.ending.last_t_ns = self.ending.last_t_ns.max(t_ns);
                if c.wanted {
                    self.ending.asked += 1;
                    let std::borrow::Cow::Borrowed(data) = data else {
                        return Err(Garbled { at, what: format!("{} message {}: not read in place", c.topic, header.sequence) }.into());
                    };
                    return Ok(Some((header.channel_id, Times { t_ns, sequence: header.sequence, log: header.log_time, publish: header.publish_time }, data)));
                }
            }
            _ => {}
        }
        Ok(None)
    }
}

#[cfg(test)]
pub(crate) mod tests_support {
    /// A closed file of `n` ticks on two channels, in chunks of about a kilobyte.
    pub(crate) fn file(n: u32) -> Vec<u8> {
        super::tests::file(n).0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{BuoyTruth, Sensors, Truth, encode, schema_of};

    /// A closed file of `n` ticks on two channels, in chunks of about a kilobyte; the offsets of
    /// its chunks.
    pub(super) fn file(n: u32) -> (Vec<u8>, Vec<u64>) {
        let mut w = mcap::WriteOptions::new().compression(Some(mcap::Compression::Zstd)).chunk_size(Some(1024)).create(std::io::Cursor::new(Vec::new())).unwrap();
        w.write_metadata(&mcap::records::Metadata { name: CLOCK_METADATA.into(), metadata: BTreeMap::from([("start_unix_ns".to_owned(), "1000".to_owned())]) }).unwrap();
        let (name, encoding, data) = schema_of::<Truth>();
        let schema = w.add_schema(&name, &encoding, &data).unwrap();
        let truth = w.add_channel(schema, "/truth", "protobuf", &BTreeMap::new()).unwrap();
        let (name, encoding, data) = schema_of::<Sensors>();
        let schema = w.add_schema(&name, &encoding, &data).unwrap();
        let sensors = w.add_channel(schema, "/b0/sensors", "protobuf", &BTreeMap::new()).unwrap();
        for k in 1..=n {
            let t = 1000 + u64::from(k) * 100_000_000;
            let buoy = BuoyTruth { id: 0, alive: true, x: f64::from(k), y: 0.0, vx: 0.0, vy: 0.0, heading_rad: 0.0, heave_m: 0.0, surface_slope: 0.0 };
            let header = |channel_id| mcap::records::MessageHeader { channel_id, sequence: k, log_time: t, publish_time: t };
            w.write_to_known_channel(&header(truth), &encode(&Truth { tick: u64::from(k), t_s: 0.1 * f64::from(k), buoys: vec![buoy] })).unwrap();
            w.write_to_known_channel(&header(sensors), &encode(&Sensors { gps: None, heading_rad: Some(f64::from(k)), battery: 0.5 })).unwrap();
        }
        w.finish().unwrap();
        let bytes = w.into_inner().into_inner();
        let mut chunks = Vec::new();
        let mut at = 8u64;
        for r in mcap::read::LinearReader::new(&bytes).unwrap() {
            let (op, len) = (bytes[at as usize], u64::from_le_bytes(bytes[at as usize + 1..at as usize + 9].try_into().unwrap()));
            if op == op::CHUNK {
                chunks.push(at);
            }
            at += 9 + len;
            if matches!(r.unwrap(), Record::Footer(_)) {
                break;
            }
        }
        (bytes, chunks)
    }

    fn read(bytes: &[u8], wanted: &dyn Fn(&str) -> bool) -> anyhow::Result<(Ending, Vec<(String, u64, Value)>)> {
        let mut got = Vec::new();
        let ending = stream(bytes, wanted, &mut |item| {
            if let Item::Message(m) = item {
                got.push((m.topic.to_owned(), m.t_ns, m.json()?));
            }
            Ok(())
        })?;
        Ok((ending, got))
    }

    #[test]
    fn a_closed_file_gives_every_message_asked_for_on_simulated_time_and_decodes_no_other() {
        let (bytes, chunks) = file(300);
        assert!(chunks.len() > 5, "{} chunks", chunks.len());
        let (ending, got) = read(&bytes, &|t| t.ends_with("/sensors")).unwrap();
        assert!(ending.closed && ending.cut.is_none() && ending.bytes == bytes.len() as u64, "{ending:?}");
        assert_eq!((ending.messages, ending.asked, got.len()), (600, 300, 300));
        assert_eq!((got[0].1, got[299].1), (100_000_000, 30_000_000_000));
        assert_eq!(got[41].2["heading_rad"], 42.0);
    }

    #[test]
    fn a_file_cut_anywhere_reads_to_its_last_whole_chunk_and_says_where() {
        let (bytes, chunks) = file(200);
        let (_, all) = read(&bytes, &|_| true).unwrap();
        for len in (8..bytes.len()).step_by(7) {
            let (ending, got) = read(&bytes[..len], &|_| true).unwrap_or_else(|e| panic!("cut at {len}: {e:#}"));
            let whole_chunks = chunks.iter().filter(|c| **c < len as u64).count();
            assert!(!ending.closed || len > bytes.len() - 40, "cut at {len}: {ending:?}");
            let cut = ending.cut.unwrap_or_else(|| panic!("cut at {len}: not said"));
            assert!(cut.contains(&format!("byte {len}")) || cut.contains("after its last whole record"), "{cut}");
            // Nothing but whole chunks, in order: a prefix of the whole file's messages.
            assert!(got.len() <= all.len() && got[..] == all[..got.len()], "cut at {len}");
            assert!(whole_chunks == 0 || got.len() >= (whole_chunks - 1) * 2, "cut at {len}: {} messages from {whole_chunks} chunks begun", got.len());
        }
        let short = read(&bytes[..5], &|_| true).unwrap_err().to_string();
        assert!(short.contains("not an MCAP file"), "{short}");
    }

    #[test]
    fn garbled_bytes_are_an_error_that_names_the_record_and_its_byte() {
        let (bytes, chunks) = file(200);
        // Random bytes after the magic: the first record's opcode or length is no MCAP's.
        let mut x = 0x9e37_79b9_7f4a_7c15u64;
        let mut random = mcap::MAGIC.to_vec();
        random.extend((0..20_000).map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 32) as u8
        }));
        let e = read(&random, &|_| true).unwrap_err();
        let g = e.downcast_ref::<Garbled>().unwrap_or_else(|| panic!("{e:#}"));
        assert_eq!(g.at, 8, "{g}");
        // 20 KB garbled from the middle of the third chunk on.
        let mut mid = bytes.clone();
        let from = chunks[2] as usize + 40;
        for (i, b) in mid[from..(from + 20_000).min(bytes.len() - 8)].iter_mut().enumerate() {
            *b ^= (i as u8).wrapping_mul(97) | 1;
        }
        let e = read(&mid, &|_| true).unwrap_err();
        let g = e.downcast_ref::<Garbled>().unwrap_or_else(|| panic!("{e:#}"));
        assert_eq!(g.at, chunks[2], "{g}");
        // One byte of a chunk's compressed data changed: its CRC fails, and nothing of it is used.
        let mut one = bytes.clone();
        one[chunks[1] as usize + 80] ^= 0x20;
        let mut seen = 0;
        let e = stream(&one[..], &|_| true, &mut |i| {
            seen += matches!(i, Item::Message(_)) as usize;
            Ok(())
        })
        .unwrap_err();
        assert_eq!(e.downcast_ref::<Garbled>().map(|g| g.at), Some(chunks[1]), "{e:#}");
        let (_, first) = read(&bytes[..chunks[1] as usize], &|_| true).unwrap();
        assert_eq!(seen, first.len(), "only the chunks before the garbled one");
        // A length no recording has.
        let mut long = bytes.clone();
        long[chunks[0] as usize + 1..chunks[0] as usize + 9].copy_from_slice(&(1u64 << 40).to_le_bytes());
        let e = read(&long, &|_| true).unwrap_err().to_string();
        assert!(e.contains(&format!("garbled at byte {}", chunks[0])) && e.contains("longer than any"), "{e}");
        // A length within any limit, but past the end of a file that ends whole: garbled, not cut.
        let mut past = bytes.clone();
        let beyond = (bytes.len() as u64 - chunks[1]) + 1000;
        past[chunks[1] as usize + 1..chunks[1] as usize + 9].copy_from_slice(&beyond.to_le_bytes());
        let e = read(&past, &|_| true).unwrap_err().to_string();
        assert!(e.contains(&format!("garbled at byte {}", chunks[1])) && e.contains("runs past the end"), "{e}");
    }

    proptest::proptest! {
        /// Arbitrary bytes behind the magic, or a real file with bytes changed: an error or a
        /// stream, never a panic.
        #[test]
        fn arbitrary_bytes_never_panic(tail in proptest::collection::vec(proptest::prelude::any::<u8>(), 0..4096), at in 0usize..6000, byte in proptest::prelude::any::<u8>()) {
            let mut bytes = mcap::MAGIC.to_vec();
            bytes.extend_from_slice(&tail);
            let _ = read(&bytes, &|_| true);
            let (mut real, _) = file(60);
            let i = at % real.len();
            real[i] = byte;
            let _ = read(&real, &|_| true);
        }
    }
}
