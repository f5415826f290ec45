// Reads a recording as Foxglove and Lichtblick do: through @mcap/core's indexed reader (the
// summary, the chunk indexes and each chunk's message indexes), every message decoded with
// protobufjs 7 from the file's own schemas (a FileDescriptorSet each), then a viewer's backfill
// at each seek time: the latest message on every topic at or before it.
//
//     node read-mcap.mjs FILE [SEEK_S...]     # seek times in seconds from the file's start
//     node read-mcap.mjs --stream FILE        # a file cut short: read from its start, as a
//                                             # viewer streams a file without an index
//
// Prints one JSON object: the time range (ns, as strings), channels and messages by topic,
// every decoding failure, per-channel time order, and for each seek the topics it yields with
// the log time (ns from the start) of their latest message. Exits 1 if the file cannot be read
// through its index.

import { open, readFile } from "node:fs/promises";
import { McapIndexedReader, McapStreamReader } from "@mcap/core";
import { loadDecompressHandlers } from "@mcap/support";
import protobuf from "protobufjs";
import descriptor from "protobufjs/ext/descriptor/index.js";

const args = process.argv.slice(2);
const stream = args[0] === "--stream";
const [file, ...seeks] = stream ? args.slice(1) : args;
if (!file) {
  console.error("usage: node read-mcap.mjs [--stream] FILE [SEEK_S...]");
  process.exit(2);
}

/// The protobufjs type of a schema record: its data is a FileDescriptorSet.
function typeOf(schema) {
  if (schema.encoding !== "protobuf") throw new Error(`schema ${schema.name}: encoding ${schema.encoding}, not protobuf`);
  return protobuf.Root.fromDescriptor(descriptor.FileDescriptorSet.decode(schema.data)).lookupType(schema.name);
}

if (stream) {
  const out = { file, errors: [], messages: 0, topics: {} };
  const reader = new McapStreamReader({ decompressHandlers: await loadDecompressHandlers(), validateCrcs: true });
  reader.append(await readFile(file));
  const types = new Map();
  const channels = new Map();
  try {
    for (let record; (record = reader.nextRecord()); ) {
      if (record.type === "Schema") types.set(record.id, typeOf(record));
      else if (record.type === "Channel") channels.set(record.id, record);
      else if (record.type === "Message") {
        const channel = channels.get(record.channelId);
        types.get(channel.schemaId).decode(record.data);
        out.topics[channel.topic] = (out.topics[channel.topic] ?? 0) + 1;
        out.messages += 1;
      }
    }
  } catch (e) {
    out.errors.push(`stream read: ${e.message}`);
  }
  out.complete = reader.done();
  out.bytes_left = reader.bytesRemaining();
  console.log(JSON.stringify(out));
  process.exit(0);
}

const handle = await open(file, "r");
const readable = {
  size: async () => BigInt((await handle.stat()).size),
  read: async (offset, length) => {
    const buffer = new Uint8Array(Number(length));
    const { bytesRead } = await handle.read(buffer, 0, buffer.length, Number(offset));
    if (bytesRead !== buffer.length) throw new Error(`short read at ${offset}: ${bytesRead} of ${length}`);
    return buffer;
  },
};

const out = { file, errors: [] };
try {
  const reader = await McapIndexedReader.Initialize({ readable, decompressHandlers: await loadDecompressHandlers() });
  const start = reader.statistics?.messageStartTime ?? 0n;
  const end = reader.statistics?.messageEndTime ?? 0n;
  out.start_ns = start.toString();
  out.end_ns = end.toString();
  out.chunk_indexes = reader.chunkIndexes.length;
  out.statistics_messages = Number(reader.statistics?.messageCount ?? -1n);

  const types = new Map();
  for (const [id, schema] of reader.schemasById) {
    try {
      types.set(id, typeOf(schema));
    } catch (e) {
      out.errors.push(e.message);
    }
  }
  const topics = {};
  const last = new Map();
  for (const [id, channel] of reader.channelsById) {
    topics[channel.topic] ??= { channels: 0, messages: 0, schema: reader.schemasById.get(channel.schemaId)?.name ?? null };
    topics[channel.topic].channels += 1;
    last.set(id, -1n);
  }
  let messages = 0;
  let disorder = 0;
  for await (const m of reader.readMessages()) {
    const channel = reader.channelsById.get(m.channelId);
    const type = types.get(channel.schemaId);
    try {
      const decoded = type.decode(m.data);
      type.toObject(decoded, { longs: String, defaults: false });
    } catch (e) {
      if (out.errors.length < 20) out.errors.push(`${channel.topic} at ${m.logTime}: ${e.message}`);
    }
    if (m.logTime < last.get(m.channelId)) disorder += 1;
    last.set(m.channelId, m.logTime);
    topics[channel.topic].messages += 1;
    messages += 1;
  }
  out.messages = messages;
  out.out_of_order = disorder;
  out.topics = topics;

  // A viewer's backfill at a seek: the latest message on each topic at or before the time.
  out.seeks = [];
  for (const s of seeks) {
    const at = start + BigInt(Math.round(Number(s) * 1e9));
    const found = {};
    for (const topic of Object.keys(topics)) {
      for await (const m of reader.readMessages({ topics: [topic], endTime: at, reverse: true })) {
        found[topic] = (m.logTime - start).toString();
        break;
      }
    }
    out.seeks.push({ at_s: Number(s), topics: found });
  }
} catch (e) {
  out.errors.push(`indexed read: ${e.message}`);
  console.log(JSON.stringify(out));
  process.exit(1);
} finally {
  await handle.close();
}
console.log(JSON.stringify(out));
