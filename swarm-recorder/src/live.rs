//! The live view (`orchestrator run FILE --live [ADDR]`): the run served over the Foxglove
//! WebSocket protocol while it goes on, for Foxglove's Map, 3D, Plot and Log panels
//! (`foxglove/rehearsal-layout.json` opens them).
//!
//! The live view is the recording, mirrored: every message the recording gets goes out on the
//! same topic with the same schema and log time, the map's among them (`recorder::view`), so
//! what a viewer sees live is what it sees playing the file back. A viewer that joins late gets,
//! as it subscribes, what a seek in the file would give it: the latest message of the topics
//! drawn once or seldom (the shore, the site, the area) and the events so far (the latest
//! [`EVENTS_KEPT`]). Nothing else is kept for a viewer, so a run without viewers pays little more
//! than the server's thread.
//!
//! Viewers connect through [`door`], which serves the protocol under both its names
//! (`foxglove.websocket.v1`, `foxglove.sdk.v1`).
//!
//! The server keeps the time (the protocol's `time` capability): each tick's simulated UTC goes
//! out before the tick's messages. Foxglove and Lichtblick stamp a live message with the
//! server's latest time when it has one, and with their own clock otherwise: without it the
//! live view's timeline was the wall clock's, not the scenario's (a lockstep run's forty
//! simulated seconds fell into one second of it).

mod door;

use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use foxglove::websocket::{Capability, ChannelView, Client, ServerListener};
use foxglove::{ChannelBuilder, Context, PartialMetadata, RawChannel, Schema, WebSocketServer, WebSocketServerHandle};

/// The topics whose latest message a late viewer gets as it subscribes.
const LATCHED: [&str; 5] = ["/scene/shore", "/scene/site", "/scene/area", "/map/site", "/map/area"];

/// The events a late viewer gets as it subscribes to `/events`: the latest this many. The
/// server queues 1,024 messages a viewer and drops the oldest when the queue is full, so more
/// would push out the first of them.
pub const EVENTS_KEPT: usize = 500;

pub struct Live {
    ctx: Arc<Context>,
    server: Option<WebSocketServerHandle>,
    door: Option<door::Door>,
    /// The recording's channels, by the recording's channel id.
    mirrored: BTreeMap<u16, Arc<RawChannel>>,
    kept: Arc<Mutex<BTreeMap<String, Kept>>>,
    /// The recording's ids of the channels in `kept`.
    kept_ids: BTreeSet<u16>,
    pub url: String,
}

/// What a topic keeps for the viewers that join late: its channel, and its messages as
/// `(log time, bytes)`, the latest `keep` of them.
struct Kept {
    channel: Arc<RawChannel>,
    keep: usize,
    messages: VecDeque<(u64, Vec<u8>)>,
}

/// Gives a viewer, as it subscribes, what the topic has kept.
struct Replay(Arc<Mutex<BTreeMap<String, Kept>>>);

impl ServerListener for Replay {
    fn on_subscribe(&self, client: Client, channel: ChannelView) {
        // The lock is the one `Live::log` holds while it keeps and sends a message: no message
        // reaches the viewer neither live nor here. One logged between the subscription and this
        // call reaches it both ways (the same shore twice; an event shown twice).
        let kept = self.0.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(k) = kept.get(channel.topic()) {
            for (t, bytes) in &k.messages {
                k.channel.log_with_meta_to_sink(bytes, PartialMetadata { log_time: Some(*t) }, client.sink_id());
            }
        }
    }
}

impl Live {
    /// Serves on `addr` (`host:port`; port 0: any free one), as the scenario `name`.
    pub fn start(addr: &str, name: &str) -> anyhow::Result<Self> {
        let (host, port) = addr.rsplit_once(':').ok_or_else(|| anyhow::anyhow!("--live {addr:?}: give HOST:PORT, such as 127.0.0.1:8765"))?;
        let port: u16 = port.parse().map_err(|_| anyhow::anyhow!("--live {addr:?}: {port:?} is not a port"))?;
        let ctx = Context::new();
        let kept = Arc::new(Mutex::new(BTreeMap::new()));
        // The crate's server on a loopback port of its own, behind the door viewers use
        // (`door`: it serves both names of the protocol).
        let server = WebSocketServer::new()
            .name(format!("buoy-swarm testbed: {name}"))
            .bind("127.0.0.1", 0)
            .capabilities([Capability::Time])
            .context(&ctx)
            .listener(Arc::new(Replay(kept.clone())))
            .start_blocking()
            .map_err(|e| anyhow::anyhow!("--live {addr}: cannot serve: {e}"))?;
        let inner = std::net::SocketAddr::from(([127, 0, 0, 1], server.port()));
        let door = door::Door::open(host, port, inner).map_err(|e| anyhow::anyhow!("--live {addr}: cannot serve: {e}"))?;
        let url = format!("ws://{}:{}", host, door.addr.port());
        Ok(Self { ctx, server: Some(server), door: Some(door), mirrored: BTreeMap::new(), kept, kept_ids: BTreeSet::new(), url })
    }

    /// A channel of the recording, mirrored.
    pub fn add_channel(&mut self, id: u16, topic: &str, schema_name: &str, schema_encoding: &str, schema: &[u8]) -> anyhow::Result<()> {
        let channel = ChannelBuilder::new(topic).message_encoding("protobuf").schema(Schema::new(schema_name, schema_encoding, schema.to_vec())).context(&self.ctx).build_raw()?;
        let keep = if topic == "/events" || topic == "/log" {
            EVENTS_KEPT
        } else if LATCHED.contains(&topic) {
            1
        } else {
            0
        };
        if keep > 0 {
            let kept = Kept { channel: channel.clone(), keep, messages: VecDeque::new() };
            self.kept.lock().unwrap_or_else(|e| e.into_inner()).insert(topic.to_owned(), kept);
            self.kept_ids.insert(id);
        }
        self.mirrored.insert(id, channel);
        Ok(())
    }

    /// The time now, in the recording's log time: to every viewer, before the tick's messages.
    pub fn time(&self, t_ns: u64) {
        if let Some(server) = &self.server {
            server.broadcast_time(t_ns);
        }
    }

    /// A message of the recording, at log time `t_ns`.
    pub fn log(&self, id: u16, t_ns: u64, bytes: &[u8]) {
        let Some(c) = self.mirrored.get(&id) else { return };
        let meta = PartialMetadata { log_time: Some(t_ns) };
        if !self.kept_ids.contains(&id) {
            if c.has_sinks() {
                c.log_with_meta(bytes, meta);
            }
            return;
        }
        let mut kept = self.kept.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(k) = kept.get_mut(c.topic()) {
            if k.messages.len() == k.keep {
                k.messages.pop_front();
            }
            k.messages.push_back((t_ns, bytes.to_vec()));
        }
        if c.has_sinks() {
            c.log_with_meta(bytes, meta);
        }
    }
}

impl Drop for Live {
    fn drop(&mut self) {
        // The door first: no new viewer comes in while the server stops.
        drop(self.door.take());
        if let Some(server) = self.server.take() {
            let _ = server.stop();
        }
    }
}

/// A viewer, for the benchmark: connects to `url` as Foxglove does (`foxglove.sdk.v1`),
/// subscribes to every channel advertised, and counts what it gets until the server goes away
/// or `stop` is set. Returns (messages, bytes).
pub fn watch(url: &str, stop: &std::sync::atomic::AtomicBool) -> anyhow::Result<(u64, u64)> {
    use tungstenite::Message;
    use tungstenite::client::IntoClientRequest;
    let mut request = url.into_client_request()?;
    request.headers_mut().insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse()?);
    let stream = std::net::TcpStream::connect(url.trim_start_matches("ws://"))?;
    stream.set_read_timeout(Some(Duration::from_millis(200)))?;
    let (mut ws, _) = tungstenite::client(request, stream).map_err(|e| anyhow::anyhow!("{e}"))?;
    let (mut messages, mut bytes, mut next_id) = (0u64, 0u64, 0u64);
    while !stop.load(std::sync::atomic::Ordering::Relaxed) {
        match ws.read() {
            Ok(Message::Text(text)) => {
                let msg: serde_json::Value = serde_json::from_str(&text)?;
                let subscriptions: Vec<serde_json::Value> = msg["channels"]
                    .as_array()
                    .into_iter()
                    .flatten()
                    .map(|c| {
                        next_id += 1;
                        serde_json::json!({"id": next_id, "channelId": c["id"]})
                    })
                    .collect();
                if !subscriptions.is_empty() {
                    ws.send(Message::text(serde_json::json!({"op": "subscribe", "subscriptions": subscriptions}).to_string()))?;
                }
            }
            Ok(Message::Binary(b)) => {
                messages += 1;
                bytes += b.len() as u64;
            }
            Ok(_) => {}
            Err(tungstenite::Error::Io(e)) if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) => {}
            Err(_) => break,
        }
    }
    Ok((messages, bytes))
}

/// Whether the live view's `host:port` is this machine's alone (a loopback address, or
/// `localhost`).
pub fn is_loopback(addr: &str) -> bool {
    let host = addr.rsplit_once(':').map_or(addr, |(host, _)| host).trim_start_matches('[').trim_end_matches(']');
    host == "localhost" || host.parse::<std::net::IpAddr>().is_ok_and(|ip| ip.is_loopback())
}
