//! The live view's door: the address viewers connect to, in front of the `foxglove` crate's
//! server, so that both names of Foxglove's WebSocket protocol are served. The crate (0.30)
//! negotiates only `foxglove.sdk.v1` and `foxglove.sdk.v1.1`; Lichtblick up to 1.21, Foxglove
//! Studio 1.x and `@foxglove/ws-protocol`'s own client offer `foxglove.websocket.v1`, the same
//! protocol under its first name (the SDK renamed it), and were refused with HTTP 400.
//!
//! Each connection's upgrade request is read whole (bounded in size and time); if it offers
//! `foxglove.websocket.v1`, `foxglove.sdk.v1` is offered beside it, and if the server then
//! chooses `foxglove.sdk.v1` for a client that did not offer it, the answer names
//! `foxglove.websocket.v1`. After the handshake the door copies bytes both ways and reads none.

use std::io::{Read, Write};
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream};
use std::sync::Arc;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

pub const LEGACY: &str = "foxglove.websocket.v1";
pub const SDK_V1: &str = "foxglove.sdk.v1";

/// The most a handshake's head may be, and how long a client may take to send it.
const MAX_HEAD_BYTES: usize = 16 << 10;
const HEAD_DEADLINE: Duration = Duration::from_secs(5);
/// Connections served at once. Beyond, a new one takes the slot of a viewer that has stopped
/// reading (the door's writes to it blocked for [`STALLED`] or more), or is closed at once.
const MAX_CONNECTIONS: usize = 64;
/// A viewer whose reading has stopped this long may lose its slot to a new one.
const STALLED: Duration = Duration::from_secs(1);
/// A viewer that reads nothing this long is dropped, full or not.
const GONE: Duration = Duration::from_secs(60);

/// A connection's slot: whether the door is stuck writing to its viewer, since when (ms since
/// the door opened), and its stream, to end it.
struct Slot {
    id: u64,
    blocked_since_ms: Arc<AtomicU64>,
    client: TcpStream,
}

/// No write to the viewer is waiting.
const NOT_BLOCKED: u64 = u64::MAX;

pub struct Door {
    pub addr: SocketAddr,
    stop: Arc<AtomicBool>,
    accepting: Option<JoinHandle<()>>,
}

impl Door {
    /// Listens on `host:port` (port 0: any free one) and passes every connection to `inner`.
    pub fn open(host: &str, port: u16, inner: SocketAddr) -> std::io::Result<Self> {
        let listener = TcpListener::bind((host.trim_start_matches('[').trim_end_matches(']'), port))?;
        let addr = listener.local_addr()?;
        let stop = Arc::new(AtomicBool::new(false));
        let slots: Arc<Mutex<Vec<Slot>>> = Arc::new(Mutex::new(Vec::new()));
        let opened = Instant::now();
        let stopping = stop.clone();
        let accepting = std::thread::Builder::new().name("live-door".into()).spawn(move || {
            for (id, client) in (0u64..).zip(listener.incoming()) {
                if stopping.load(Ordering::Relaxed) {
                    return;
                }
                let Ok(client) = client else {
                    // Out of file descriptors, say: not a reason to spin.
                    std::thread::sleep(Duration::from_millis(50));
                    continue;
                };
                let now_ms = opened.elapsed().as_millis() as u64;
                let mut open = slots.lock().unwrap_or_else(|e| e.into_inner());
                if open.len() >= MAX_CONNECTIONS {
                    let stalled = open
                        .iter()
                        .enumerate()
                        .map(|(i, s)| (i, s.blocked_since_ms.load(Ordering::Relaxed)))
                        .filter(|(_, since)| *since != NOT_BLOCKED && now_ms.saturating_sub(*since) >= STALLED.as_millis() as u64)
                        .min_by_key(|(_, since)| *since);
                    match stalled {
                        Some((i, _)) => {
                            let gone = open.remove(i);
                            let _ = gone.client.shutdown(Shutdown::Both);
                        }
                        None => continue,
                    }
                }
                let blocked_since_ms = Arc::new(AtomicU64::new(NOT_BLOCKED));
                let Ok(handle) = client.try_clone() else { continue };
                open.push(Slot { id, blocked_since_ms: blocked_since_ms.clone(), client: handle });
                drop(open);
                let mine = slots.clone();
                let served = std::thread::Builder::new().name("live-door-conn".into()).spawn(move || {
                    let _ = serve(client, inner, &blocked_since_ms, opened);
                    mine.lock().unwrap_or_else(|e| e.into_inner()).retain(|s| s.id != id);
                });
                if served.is_err() {
                    // No thread for it: the connection went with the closure.
                    slots.lock().unwrap_or_else(|e| e.into_inner()).retain(|s| s.id != id);
                }
            }
        })?;
        Ok(Self { addr, stop, accepting: Some(accepting) })
    }
}

impl Drop for Door {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        // Wakes the accepting thread, which then sees the flag.
        let _ = TcpStream::connect_timeout(&wake_addr(self.addr), Duration::from_secs(1));
        if let Some(t) = self.accepting.take() {
            let _ = t.join();
        }
    }
}

/// Where to connect to reach a listener on `addr` (an unspecified address listens on loopback too).
fn wake_addr(addr: SocketAddr) -> SocketAddr {
    let mut a = addr;
    if a.ip().is_unspecified() {
        a.set_ip(if a.is_ipv4() { std::net::Ipv4Addr::LOCALHOST.into() } else { std::net::Ipv6Addr::LOCALHOST.into() });
    }
    a
}

/// One viewer: the handshake, renamed where need be, then bytes both ways until either side ends
/// (or the viewer reads nothing for [`GONE`]); `blocked_since_ms` says since when a write to it
/// has waited.
fn serve(mut client: TcpStream, inner: SocketAddr, blocked_since_ms: &AtomicU64, opened: Instant) -> std::io::Result<()> {
    let (head, rest) = read_head(&mut client)?;
    let (request, legacy_only) = offer_both(&head);
    let mut server = TcpStream::connect_timeout(&inner, Duration::from_secs(5))?;
    server.write_all(request.as_bytes())?;
    server.write_all(&rest)?;
    let (answer, rest) = read_head(&mut server)?;
    let answer = if legacy_only { name_legacy(&answer) } else { answer };
    client.write_all(answer.as_bytes())?;
    client.write_all(&rest)?;
    client.set_read_timeout(None)?;
    server.set_read_timeout(None)?;
    let (mut up_from, mut up_to) = (client.try_clone()?, server.try_clone()?);
    let up = std::thread::Builder::new().name("live-door-up".into()).spawn(move || {
        let _ = std::io::copy(&mut up_from, &mut up_to);
        let _ = up_to.shutdown(Shutdown::Write);
    })?;
    let _ = copy_to_viewer(&mut server, &mut client, blocked_since_ms, opened);
    let _ = client.shutdown(Shutdown::Both);
    let _ = server.shutdown(Shutdown::Both);
    let _ = up.join();
    Ok(())
}

/// The server's bytes to the viewer, each write waited on in short steps so that a viewer that
/// has stopped reading shows as blocked (and loses its slot when the door is full), and is let go
/// after [`GONE`].
fn copy_to_viewer(server: &mut TcpStream, client: &mut TcpStream, blocked_since_ms: &AtomicU64, opened: Instant) -> std::io::Result<()> {
    client.set_write_timeout(Some(Duration::from_millis(250)))?;
    // A send buffer of its own size, not the kernel's autotuned megabytes: a viewer that stops
    // reading shows so within a quarter of a megabyte, not after many.
    let size: libc::c_int = 256 << 10;
    // SAFETY: the socket is this stream's, the option's value a c_int that outlives the call.
    unsafe {
        use std::os::fd::AsRawFd;
        libc::setsockopt(client.as_raw_fd(), libc::SOL_SOCKET, libc::SO_SNDBUF, (&size as *const libc::c_int).cast(), std::mem::size_of::<libc::c_int>() as libc::socklen_t);
    }
    let mut buf = vec![0u8; 64 << 10];
    loop {
        let n = server.read(&mut buf)?;
        if n == 0 {
            return Ok(());
        }
        let mut done = 0;
        let since = Instant::now();
        while done < n {
            if blocked_since_ms.load(Ordering::Relaxed) == NOT_BLOCKED {
                blocked_since_ms.store(opened.elapsed().as_millis() as u64, Ordering::Relaxed);
            }
            match client.write(&buf[done..n]) {
                Ok(0) => return Ok(()),
                Ok(k) => {
                    done += k;
                    blocked_since_ms.store(NOT_BLOCKED, Ordering::Relaxed);
                }
                Err(e) if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut | std::io::ErrorKind::Interrupted) => {
                    if since.elapsed() >= GONE {
                        return Err(e);
                    }
                }
                Err(e) => return Err(e),
            }
        }
    }
}

/// An HTTP head up to its blank line, whole within [`HEAD_DEADLINE`] and [`MAX_HEAD_BYTES`],
/// and whatever bytes came after it.
fn read_head(stream: &mut TcpStream) -> std::io::Result<(String, Vec<u8>)> {
    let deadline = Instant::now() + HEAD_DEADLINE;
    let mut buf = Vec::with_capacity(1024);
    let mut chunk = [0u8; 2048];
    loop {
        if let Some(end) = buf.windows(4).position(|w| w == b"\r\n\r\n") {
            let rest = buf.split_off(end + 4);
            let head = String::from_utf8(buf).map_err(|_| std::io::Error::new(std::io::ErrorKind::InvalidData, "a handshake that is not text"))?;
            return Ok((head, rest));
        }
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() || buf.len() > MAX_HEAD_BYTES {
            return Err(std::io::Error::new(std::io::ErrorKind::TimedOut, "no whole handshake in time"));
        }
        stream.set_read_timeout(Some(left))?;
        let n = stream.read(&mut chunk)?;
        if n == 0 {
            return Err(std::io::ErrorKind::UnexpectedEof.into());
        }
        buf.extend_from_slice(&chunk[..n]);
    }
}

/// Each `Sec-WebSocket-Protocol` header's names, trimmed.
fn offered(head: &str) -> Vec<String> {
    head.lines()
        .filter_map(|l| l.split_once(':'))
        .filter(|(name, _)| name.trim().eq_ignore_ascii_case("sec-websocket-protocol"))
        .flat_map(|(_, value)| value.split(',').map(|s| s.trim().to_owned()).collect::<Vec<_>>())
        .collect()
}

/// The request with `foxglove.sdk.v1` offered beside `foxglove.websocket.v1`, and whether the
/// client offered only the legacy name of the two (so that the answer must be renamed back).
pub fn offer_both(head: &str) -> (String, bool) {
    let names = offered(head);
    if !names.iter().any(|n| n == LEGACY) || names.iter().any(|n| n.starts_with("foxglove.sdk.")) {
        return (head.to_owned(), false);
    }
    let body = head.trim_end_matches("\r\n");
    (format!("{body}\r\nSec-WebSocket-Protocol: {SDK_V1}\r\n\r\n"), true)
}

/// The server's answer with its chosen `foxglove.sdk.v1` named `foxglove.websocket.v1`.
pub fn name_legacy(answer: &str) -> String {
    answer
        .split("\r\n")
        .map(|line| match line.split_once(':') {
            Some((name, value)) if name.trim().eq_ignore_ascii_case("sec-websocket-protocol") && value.trim() == SDK_V1 => format!("{name}: {LEGACY}"),
            _ => line.to_owned(),
        })
        .collect::<Vec<_>>()
        .join("\r\n")
}

#[cfg(test)]
mod tests {
    use super::*;

    const LEGACY_REQUEST: &str = "GET / HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nSec-WebSocket-Protocol: foxglove.websocket.v1\r\n\r\n";

    #[test]
    fn the_legacy_name_is_offered_under_both_and_answered_under_its_own() {
        let (request, legacy) = offer_both(LEGACY_REQUEST);
        assert!(legacy);
        assert_eq!(offered(&request), vec![LEGACY, SDK_V1]);
        assert!(request.ends_with("\r\n\r\n") && !request.ends_with("\r\n\r\n\r\n"), "{request:?}");
        let answer = "HTTP/1.1 101 Switching Protocols\r\nUpgrade: websocket\r\nsec-websocket-protocol: foxglove.sdk.v1\r\n\r\n";
        assert_eq!(name_legacy(answer), "HTTP/1.1 101 Switching Protocols\r\nUpgrade: websocket\r\nsec-websocket-protocol: foxglove.websocket.v1\r\n\r\n");
    }

    #[test]
    fn a_client_that_knows_the_sdk_names_is_left_alone() {
        for head in [
            "GET / HTTP/1.1\r\nSec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n",
            "GET / HTTP/1.1\r\nSec-WebSocket-Protocol: foxglove.websocket.v1, foxglove.sdk.v1.1\r\n\r\n",
            "GET / HTTP/1.1\r\nSec-WebSocket-Protocol: something.else\r\n\r\n",
            "GET / HTTP/1.1\r\n\r\n",
        ] {
            assert_eq!(offer_both(head), (head.to_owned(), false), "{head}");
        }
        // An answer of another protocol is not renamed.
        let answer = "HTTP/1.1 101 Switching Protocols\r\nSec-WebSocket-Protocol: foxglove.sdk.v1.1\r\n\r\n";
        assert_eq!(name_legacy(answer), answer);
    }
}
