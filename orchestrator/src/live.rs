//! The live view (`orchestrator run FILE --live [ADDR]`): the run served over the Foxglove
//! WebSocket protocol while it goes on, for Foxglove's Map, 3D, Plot and Log panels
//! (`foxglove/rehearsal-layout.json` opens them).
//!
//! Every message the recording gets goes out on the same topic with the same schema, and a map
//! gets what it needs besides: each buoy's `foxglove.LocationFix`, true (`/bN/location`) and as
//! the buoy believes it (`/bN/location_believed`, from its telemetry's estimate), and the site's
//! outlines and the target area as `foxglove.GeoJSON` (`/map/site`, `/map/area`), sent again
//! every two seconds for viewers that join late. Nothing is kept for a viewer that is not
//! subscribed, so a run without viewers pays little more than the server's thread.
//!
//! Viewers connect through [`door`], which serves the protocol under both its names
//! (`foxglove.websocket.v1`, `foxglove.sdk.v1`).

mod door;

use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

use foxglove::messages::{Color, GeoJson, LocationFix, Timestamp};
use foxglove::{Channel, ChannelBuilder, Context, PartialMetadata, RawChannel, Schema, WebSocketServer, WebSocketServerHandle};
use swarm_core::wire::{SimNanos, WorldFrame};
use swarm_core::{LocalFrame, Vec2};

/// How often the map's outlines go out again, wall time.
const MAP_EVERY: Duration = Duration::from_secs(2);

pub struct Live {
    ctx: Arc<Context>,
    server: Option<WebSocketServerHandle>,
    door: Option<door::Door>,
    /// The recording's channels, by the recording's channel id.
    mirrored: BTreeMap<u16, Arc<RawChannel>>,
    truth: Vec<Channel<LocationFix>>,
    believed: Vec<Channel<LocationFix>>,
    classes: Vec<String>,
    site_channel: Channel<GeoJson>,
    site: Option<String>,
    area_channel: Channel<GeoJson>,
    area: Option<String>,
    map_sent: Option<Instant>,
    frame: LocalFrame,
    pub url: String,
}

fn timestamp(t_ns: SimNanos) -> Option<Timestamp> {
    Some(Timestamp::new((t_ns / 1_000_000_000) as u32, (t_ns % 1_000_000_000) as u32))
}

impl Live {
    /// Serves on `addr` (`host:port`; port 0: any free one).
    pub fn start(addr: &str, scenario: &swarm_scenario::Loaded, nodes: &[(String, String)]) -> anyhow::Result<Self> {
        let (host, port) = addr.rsplit_once(':').ok_or_else(|| anyhow::anyhow!("--live {addr:?}: give HOST:PORT, such as 127.0.0.1:8765"))?;
        let port: u16 = port.parse().map_err(|_| anyhow::anyhow!("--live {addr:?}: {port:?} is not a port"))?;
        let ctx = Context::new();
        // The crate's server on a loopback port of its own, behind the door viewers use
        // (`door`: it serves both names of the protocol).
        let server = WebSocketServer::new()
            .name(format!("buoy-swarm testbed: {}", scenario.scenario.scenario.name))
            .bind("127.0.0.1", 0)
            .context(&ctx)
            .start_blocking()
            .map_err(|e| anyhow::anyhow!("--live {addr}: cannot serve: {e}"))?;
        let inner = std::net::SocketAddr::from(([127, 0, 0, 1], server.port()));
        let door = door::Door::open(host, port, inner).map_err(|e| anyhow::anyhow!("--live {addr}: cannot serve: {e}"))?;
        let url = format!("ws://{}:{}", host, door.addr.port());
        let fix = |topic: String| ChannelBuilder::new(topic).context(&ctx).build::<LocationFix>();
        let truth = nodes.iter().map(|(n, _)| fix(format!("/{n}/location"))).collect();
        let believed = nodes.iter().map(|(n, _)| fix(format!("/{n}/location_believed"))).collect();
        let site = match &scenario.site {
            Some(s) => Some(std::fs::read_to_string(&s.file)?),
            None => None,
        };
        Ok(Self {
            site_channel: ChannelBuilder::new("/map/site").context(&ctx).build::<GeoJson>(),
            area_channel: ChannelBuilder::new("/map/area").context(&ctx).build::<GeoJson>(),
            ctx,
            server: Some(server),
            door: Some(door),
            mirrored: BTreeMap::new(),
            truth,
            believed,
            classes: nodes.iter().map(|(_, c)| c.clone()).collect(),
            site,
            area: None,
            map_sent: None,
            frame: LocalFrame::new(scenario.origin()),
            url,
        })
    }

    /// A channel of the recording, mirrored.
    pub fn add_channel(&mut self, id: u16, topic: &str, schema_name: &str, schema_encoding: &str, schema: &[u8]) -> anyhow::Result<()> {
        let channel = ChannelBuilder::new(topic)
            .message_encoding("protobuf")
            .schema(Schema::new(schema_name, schema_encoding, schema.to_vec()))
            .context(&self.ctx)
            .build_raw()?;
        self.mirrored.insert(id, channel);
        Ok(())
    }

    /// A message of the recording.
    pub fn log(&self, id: u16, t_ns: SimNanos, bytes: &[u8]) {
        if let Some(c) = self.mirrored.get(&id)
            && c.has_sinks()
        {
            c.log_with_meta(bytes, PartialMetadata { log_time: Some(t_ns) });
        }
    }

    /// The target area's boundary, when the recording redraws it.
    pub fn area(&mut self, ring: &[Vec2]) {
        let coordinates: Vec<[f64; 2]> = ring
            .iter()
            .chain(ring.first())
            .map(|p| {
                let g = self.frame.to_geodetic(*p);
                [g.lon_deg, g.lat_deg]
            })
            .collect();
        let feature = serde_json::json!({
            "type": "FeatureCollection",
            "features": [{"type": "Feature", "properties": {"role": "area"}, "geometry": {"type": "Polygon", "coordinates": [coordinates]}}]
        });
        self.area = Some(feature.to_string());
        self.map_sent = None;
    }

    /// Each buoy's location fixes, and the map's outlines when due.
    pub fn world(&mut self, frame: &WorldFrame) {
        let t = frame.t_ns;
        let colour = |r, g, b| Some(Color { r, g, b, a: 1.0 });
        for b in &frame.buoys {
            let i = b.id as usize;
            let (Some(truth), Some(believed)) = (self.truth.get(i), self.believed.get(i)) else { continue };
            if truth.has_sinks() {
                let g = self.frame.to_geodetic(Vec2::from(b.truth.position_m));
                let class_colour = if !b.alive { colour(0.5, 0.5, 0.5) } else if self.classes[i] == "v2" { colour(0.85, 0.15, 0.15) } else { colour(0.1, 0.1, 0.1) };
                truth.log_with_meta(
                    &LocationFix {
                        timestamp: timestamp(t),
                        frame_id: "map".into(),
                        latitude: g.lat_deg,
                        longitude: g.lon_deg,
                        heading: Some(b.truth.heading_rad),
                        color: class_colour,
                        ..Default::default()
                    },
                    PartialMetadata { log_time: Some(t) },
                );
            }
            if believed.has_sinks()
                && let Some(estimate) = b.actuators.as_ref().and_then(|a| a.telemetry.estimate_m)
            {
                let g = self.frame.to_geodetic(Vec2::from(estimate));
                believed.log_with_meta(
                    &LocationFix { timestamp: timestamp(t), frame_id: "map".into(), latitude: g.lat_deg, longitude: g.lon_deg, color: colour(0.1, 0.5, 0.95), ..Default::default() },
                    PartialMetadata { log_time: Some(t) },
                );
            }
        }
        if self.map_sent.is_none_or(|at| at.elapsed() >= MAP_EVERY) {
            for (channel, text) in [(&self.site_channel, &self.site), (&self.area_channel, &self.area)] {
                if let Some(text) = text {
                    channel.log_with_meta(&GeoJson { geojson: text.clone() }, PartialMetadata { log_time: Some(t) });
                }
            }
            self.map_sent = Some(Instant::now());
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
