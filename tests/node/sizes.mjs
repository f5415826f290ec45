// Where a recording's bytes go, per topic: messages, payload bytes (before compression), and
// what its message indexes cost (16 bytes a message, uncompressed), with the file's totals.
//
//     node sizes.mjs FILE
import { open } from "node:fs/promises";
import { McapIndexedReader } from "@mcap/core";
import { loadDecompressHandlers } from "@mcap/support";

const file = process.argv[2];
const handle = await open(file, "r");
const size = BigInt((await handle.stat()).size);
const readable = {
  size: async () => size,
  read: async (offset, length) => {
    const buffer = new Uint8Array(Number(length));
    await handle.read(buffer, 0, buffer.length, Number(offset));
    return buffer;
  },
};
const reader = await McapIndexedReader.Initialize({ readable, decompressHandlers: await loadDecompressHandlers() });
const byGroup = {};
for await (const m of reader.readMessages()) {
  const topic = reader.channelsById.get(m.channelId).topic.replace(/^\/b\d+\//, "/bN/");
  const g = (byGroup[topic] ??= { messages: 0, payload_bytes: 0 });
  g.messages += 1;
  g.payload_bytes += m.data.length;
}
const compressed = reader.chunkIndexes.reduce((s, c) => s + Number(c.compressedSize), 0);
const uncompressed = reader.chunkIndexes.reduce((s, c) => s + Number(c.uncompressedSize), 0);
const indexes = reader.chunkIndexes.reduce((s, c) => s + Number(c.messageIndexLength), 0);
console.log(JSON.stringify({ file_bytes: Number(size), chunks: reader.chunkIndexes.length, chunk_bytes_compressed: compressed, chunk_bytes_uncompressed: uncompressed, message_index_bytes: indexes, topics: byGroup }, null, 1));
await handle.close();
