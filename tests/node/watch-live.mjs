// Connects to a live view with @foxglove/ws-protocol's own client, as Lichtblick (to 1.21),
// Foxglove Studio 1.x and the client's users do, subscribes to every channel it advertises, and
// decodes every message with protobufjs from the schema the channel advertised.
//
//     node watch-live.mjs URL SECONDS [SUBPROTOCOL]
//
// SUBPROTOCOL defaults to the client's own (FoxgloveClient.SUPPORTED_SUBPROTOCOL,
// "foxglove.websocket.v1"). Prints one JSON object: the subprotocol the server chose, the
// server's name and capabilities, its time messages, messages by topic, and every error; exits 1
// if it could not connect.

import wsProtocol from "@foxglove/ws-protocol";
import protobuf from "protobufjs";
import descriptor from "protobufjs/ext/descriptor/index.js";
import WebSocket from "ws";

const { FoxgloveClient } = wsProtocol;

const [url, seconds, subprotocol = FoxgloveClient.SUPPORTED_SUBPROTOCOL] = process.argv.slice(2);
if (!url || !seconds) {
  console.error("usage: node watch-live.mjs URL SECONDS [SUBPROTOCOL]");
  process.exit(2);
}

const out = { url, offered: subprotocol, errors: [], topics: {} };
const ws = new WebSocket(url, [subprotocol]);
ws.on("unexpected-response", (_request, response) => {
  out.errors.push(`handshake refused: HTTP ${response.statusCode}`);
  console.log(JSON.stringify(out));
  process.exit(1);
});
const client = new FoxgloveClient({ ws });
const subscriptions = new Map();
client.on("open", () => {
  out.subprotocol = ws.protocol;
});
client.on("serverInfo", (info) => {
  out.server = info.name;
  out.capabilities = info.capabilities;
});
// The server's clock (the `time` capability), in nanoseconds since 1970: the first and the last.
client.on("time", ({ timestamp }) => {
  out.times ??= 0;
  out.times += 1;
  out.first_time_ns ??= String(timestamp);
  out.last_time_ns = String(timestamp);
});
client.on("error", (e) => out.errors.length < 20 && out.errors.push(`client: ${e.message ?? e}`));
client.on("advertise", (channels) => {
  for (const channel of channels) {
    try {
      if (channel.encoding !== "protobuf" || channel.schemaEncoding !== "protobuf") throw new Error(`encodings ${channel.encoding}/${channel.schemaEncoding}`);
      const set = descriptor.FileDescriptorSet.decode(Buffer.from(channel.schema, "base64"));
      const type = protobuf.Root.fromDescriptor(set).lookupType(channel.schemaName);
      const id = client.subscribe(channel.id);
      subscriptions.set(id, { topic: channel.topic, type });
      out.topics[channel.topic] ??= 0;
    } catch (e) {
      out.errors.push(`${channel.topic}: ${e.message}`);
    }
  }
});
client.on("message", ({ subscriptionId, timestamp, data }) => {
  const s = subscriptions.get(subscriptionId);
  try {
    const m = s.type.decode(new Uint8Array(data.buffer, data.byteOffset, data.byteLength));
    out.topics[s.topic] += 1;
    // The events as the viewer gets them: each one's own time, and the time it came with.
    if (s.topic === "/events") {
      out.events ??= [];
      out.events.push({ event: m.event, t_s: m.tS ?? m.t_s, utc: m.utc, timestamp_ns: String(timestamp) });
    }
  } catch (e) {
    if (out.errors.length < 20) out.errors.push(`${s?.topic}: ${e.message}`);
  }
});
client.on("close", () => {
  out.closed = true;
});

setTimeout(() => {
  client.close();
  console.log(JSON.stringify(out));
  process.exit(0);
}, Number(seconds) * 1000);
