//! A cut recording made whole again, as `mcap recover` does: every whole chunk's messages with
//! their schemas, channels and metadata written into a new file that is closed, with message
//! indexes and a summary, so that the indexed readers (Foxglove's, Lichtblick's, Python's
//! `mcap`) open it; the input is never written.

use std::collections::BTreeMap;
use std::io::{Read, Seek, Write};

use anyhow::Context;

use crate::stream::{self, Item};

/// What a recovery kept.
#[derive(Debug, Clone, PartialEq)]
pub struct Recovered {
    pub messages: u64,
    pub channels: usize,
    pub metadata: usize,
    /// The last message's simulated time, ns.
    pub reached_ns: u64,
    /// How the input ended: cut (where), or closed.
    pub cut: Option<String>,
}

/// Copies `input` (closed or cut) into `output`, in the recordings' own chunks
/// ([`crate::write_options`]).
pub fn recover<W: Write + Seek>(input: impl Read, output: W) -> anyhow::Result<(Recovered, W)> {
    let mut w = crate::write_options(4 << 20).create(output)?;
    let mut ids: BTreeMap<String, u16> = BTreeMap::new();
    let mut schemas: BTreeMap<(String, String, Vec<u8>), u16> = BTreeMap::new();
    let (mut messages, mut metadata) = (0u64, 0usize);
    let ending = stream::stream(input, &|_| true, &mut |item| {
        match item {
            Item::Metadata { name, metadata: m } => {
                w.write_metadata(&mcap::records::Metadata { name: name.to_owned(), metadata: m.clone() })?;
                metadata += 1;
            }
            Item::Channel { channel, schema } => {
                let schema_id = match schema {
                    Some((name, encoding, data)) => {
                        let key = (name.to_owned(), encoding.to_owned(), data.to_vec());
                        match schemas.get(&key) {
                            Some(id) => *id,
                            None => {
                                let id = w.add_schema(name, encoding, data)?;
                                schemas.insert(key, id);
                                id
                            }
                        }
                    }
                    None => 0,
                };
                let id = w.add_channel(schema_id, &channel.topic, &channel.message_encoding, &channel.metadata)?;
                ids.insert(channel.topic.clone(), id);
            }
            Item::Message(m) => {
                let channel_id = *ids.get(m.topic).with_context(|| format!("{}: a message before its channel", m.topic))?;
                let header = mcap::records::MessageHeader { channel_id, sequence: m.sequence, log_time: m.log_time_ns, publish_time: m.publish_time_ns };
                w.write_to_known_channel(&header, m.data)?;
                messages += 1;
            }
        }
        Ok(())
    })?;
    w.finish()?;
    let out = w.into_inner();
    Ok((Recovered { messages, channels: ids.len(), metadata, reached_ns: ending.last_t_ns, cut: ending.cut }, out))
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_cut_file_recovers_to_a_closed_one_with_its_whole_chunks_and_a_closed_one_to_itself() {
        let bytes = crate::stream::tests_support::file(300);
        let all = crate::read_json(&bytes, true).unwrap();
        // Closed: every message again, and the copy reads as closed.
        let (r, out) = super::recover(&bytes[..], std::io::Cursor::new(Vec::new())).unwrap();
        assert_eq!((r.messages, r.channels, r.cut.is_none()), (600, 2, true));
        let copy = out.into_inner();
        assert!(mcap::read::footer(&copy).is_ok() && mcap::Summary::read(&copy).unwrap().is_some_and(|s| !s.chunk_indexes.is_empty()));
        assert_eq!(crate::read_json(&copy, true).unwrap(), all);
        // Cut in the middle: what was whole before the cut, closed and indexed.
        let cut = &bytes[..bytes.len() / 2];
        let (r, out) = super::recover(cut, std::io::Cursor::new(Vec::new())).unwrap();
        let copy = out.into_inner();
        let partial = crate::read_json(cut, false).unwrap();
        assert!(r.cut.is_some() && r.messages > 0 && r.messages < 600, "{r:?}");
        assert_eq!(crate::read_json(&copy, true).unwrap(), partial, "the whole chunks, nothing more");
        assert!(mcap::Summary::read(&copy).unwrap().is_some_and(|s| s.stats.is_some_and(|st| st.message_count == r.messages)));
    }
}
