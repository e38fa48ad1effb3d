//! The viewer's HTTP server (paper §9's real-time renderer, delivered to a browser): loopback
//! only, read-only, a fixed table of routes ([`super::Assets`]).
//!
//! - Binds 127.0.0.1 only (never 0.0.0.0), on the given port or one the OS picks.
//! - Answers `GET`/`HEAD` for the routes of [`super::Assets::route`]; any other path is 404,
//!   any other method 405. No URL is ever turned into a file path.
//! - Refuses (403) a request whose `Host` header is not `127.0.0.1:<port>` or `localhost:<port>`,
//!   so a web page elsewhere cannot reach the maps by DNS rebinding; a request with two `Host`
//!   headers is refused (400).
//! - Reads each request's head itself, at most [`MAX_HEAD_BYTES`] (16 KiB) of it: a longer head
//!   is answered 431 and the connection closed (issue 19: tiny_http, used before, read headers
//!   of any size into memory — 100 MB headers took the viewer from 10 MB to 1.2 GB). At most
//!   [`MAX_CONNECTIONS`] connections at once (more are answered 503); a connection idle for
//!   [`IDLE`] or slower than that to send a head is closed. Request bodies are not read (no
//!   route takes one): a request announcing one is answered and its connection closed.
//! - Sends `X-Content-Type-Options: nosniff`, `Cache-Control: no-store` and a content security
//!   policy that allows only this origin; always a `Content-Length`, never chunked.
//! - One thread per connection (kept alive: the page loads its files one after another over
//!   it); polls for the stop condition ([`crate::interrupted`], Ctrl-C in the CLI) every 100 ms,
//!   so it stops cleanly within that, closing its listener.

use super::Assets;
use crate::maps::Maps;
use crate::{LlsError, Result};
use std::io::{Read, Write};
use std::net::{Ipv4Addr, SocketAddr, TcpListener, TcpStream};
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// How often the serving loop checks whether it should stop.
const POLL: Duration = Duration::from_millis(100);
/// The longest request head (request line and headers) read, bytes.
pub const MAX_HEAD_BYTES: usize = 16 * 1024;
/// The most connections served at once.
pub const MAX_CONNECTIONS: usize = 32;
/// A connection idle this long (or this slow to send a whole head) is closed.
pub const IDLE: Duration = Duration::from_secs(20);

/// A bound, not yet running viewer server.
pub struct ViewServer {
    listener: TcpListener,
    addr: SocketAddr,
    assets: Arc<Assets>,
}

impl ViewServer {
    /// Binds 127.0.0.1:`port` (`None` or 0: a free port chosen by the OS) for `maps`.
    pub fn bind(maps: &Maps, port: Option<u16>) -> Result<Self> {
        Self::bind_assets(Assets::new(maps), port)
    }

    /// [`ViewServer::bind`] for maps read from `folder`, which the page's panel names.
    pub fn bind_folder(maps: &Maps, folder: &Path, port: Option<u16>) -> Result<Self> {
        Self::bind_assets(Assets::for_folder(maps, folder), port)
    }

    fn bind_assets(assets: Assets, port: Option<u16>) -> Result<Self> {
        let want = SocketAddr::from((Ipv4Addr::LOCALHOST, port.unwrap_or(0)));
        let cannot = |e: std::io::Error| LlsError::setting("port", format!("cannot listen on {want}: {e}"));
        let listener = TcpListener::bind(want).map_err(cannot)?;
        listener.set_nonblocking(true).map_err(cannot)?;
        let addr = listener.local_addr().map_err(cannot)?;
        Ok(Self {
            listener,
            addr,
            assets: Arc::new(assets),
        })
    }

    /// The address it listens on (always 127.0.0.1).
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Serves requests until `stop()` returns true (checked at least every 100 ms).
    pub fn run(self, stop: impl Fn() -> bool) -> Result<()> {
        let done = Arc::new(AtomicBool::new(false));
        let open = Arc::new(AtomicUsize::new(0));
        let port = self.addr.port();
        while !stop() {
            let stream = match self.listener.accept() {
                Ok((s, _)) => s,
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                    std::thread::sleep(Duration::from_millis(20));
                    continue;
                }
                // A broken connection concerns that client only.
                Err(_) => continue,
            };
            if open.load(Ordering::Relaxed) >= MAX_CONNECTIONS {
                let mut s = stream;
                let _ = s.set_nonblocking(false);
                let _ = s.write_all(&reply(
                    503,
                    "text/plain; charset=utf-8",
                    b"too many connections\n",
                    false,
                    false,
                ));
                continue;
            }
            open.fetch_add(1, Ordering::Relaxed);
            let (assets, done, open) = (self.assets.clone(), done.clone(), open.clone());
            std::thread::spawn(move || {
                let _ = serve_connection(stream, &assets, port, &done);
                open.fetch_sub(1, Ordering::Relaxed);
            });
        }
        done.store(true, Ordering::Relaxed);
        Ok(())
    }
}

/// A request's head, parsed.
struct Head {
    method: String,
    target: String,
    /// The Host header; Err when there were several.
    host: std::result::Result<Option<String>, ()>,
    keep_alive: bool,
    has_body: bool,
}

/// Parses a request head (without its final blank line); None when malformed.
fn parse_head(head: &[u8]) -> Option<Head> {
    let text = std::str::from_utf8(head).ok()?;
    let mut lines = text.split("\r\n");
    let mut parts = lines.next()?.split(' ');
    let (method, target, version) = (parts.next()?, parts.next()?, parts.next()?);
    if parts.next().is_some() || method.is_empty() || target.is_empty() || !version.starts_with("HTTP/1.") {
        return None;
    }
    let mut host: std::result::Result<Option<String>, ()> = Ok(None);
    let mut keep_alive = version == "HTTP/1.1";
    let mut has_body = false;
    for line in lines {
        let (k, v) = line.split_once(':')?;
        if k.is_empty() || k.contains(' ') {
            return None;
        }
        let v = v.trim();
        if k.eq_ignore_ascii_case("host") {
            host = match host {
                Ok(None) => Ok(Some(v.to_string())),
                _ => Err(()),
            };
        } else if k.eq_ignore_ascii_case("connection") {
            keep_alive = !v.eq_ignore_ascii_case("close") && (keep_alive || v.eq_ignore_ascii_case("keep-alive"));
        } else if (k.eq_ignore_ascii_case("content-length") && v != "0") || k.eq_ignore_ascii_case("transfer-encoding")
        {
            has_body = true;
        }
    }
    Some(Head {
        method: method.to_string(),
        target: target.to_string(),
        host,
        keep_alive,
        has_body,
    })
}

/// Serves one connection's requests until it closes, errs, idles, or the server stops.
fn serve_connection(mut stream: TcpStream, assets: &Assets, port: u16, done: &AtomicBool) -> std::io::Result<()> {
    stream.set_nonblocking(false)?;
    stream.set_read_timeout(Some(POLL))?;
    stream.set_write_timeout(Some(IDLE))?;
    let mut buf: Vec<u8> = Vec::with_capacity(4096);
    let mut chunk = [0u8; 4096];
    let mut since = Instant::now();
    loop {
        // A whole head in the buffer?
        if let Some(end) = buf.windows(4).position(|w| w == b"\r\n\r\n") {
            let head = parse_head(&buf[..end]);
            buf.drain(..end + 4);
            since = Instant::now();
            let plain = "text/plain; charset=utf-8";
            let Some(head) = head else {
                stream.write_all(&reply(400, plain, b"bad request\n", false, false))?;
                return Ok(());
            };
            let keep = head.keep_alive && !head.has_body;
            let (status, content_type, body) = match &head.host {
                Err(()) => (400, plain, Arc::from(&b"bad request: more than one Host header\n"[..])),
                Ok(host) => answer(assets, port, &head.method, &head.target, host.as_deref()),
            };
            let head_only = head.method == "HEAD";
            stream.write_all(&reply(status, content_type, &body, keep, head_only))?;
            if !keep {
                return Ok(());
            }
            continue;
        }
        if buf.len() > MAX_HEAD_BYTES {
            let body = format!("request header fields too large (at most {MAX_HEAD_BYTES} bytes)\n");
            stream.write_all(&reply(431, "text/plain; charset=utf-8", body.as_bytes(), false, false))?;
            drain_and_close(stream);
            return Ok(());
        }
        if done.load(Ordering::Relaxed) || since.elapsed() > IDLE {
            return Ok(());
        }
        match stream.read(&mut chunk) {
            Ok(0) => return Ok(()),
            Ok(n) => buf.extend_from_slice(&chunk[..n]),
            Err(e) if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) => {}
            Err(e) => return Err(e),
        }
    }
}

/// Closes a connection whose client may still be sending: the answer first, then what it sends
/// is read and dropped for a moment (closing with unread data would reset the connection before
/// the client has read the answer).
fn drain_and_close(mut stream: TcpStream) {
    let _ = stream.shutdown(std::net::Shutdown::Write);
    let t = Instant::now();
    let mut sink = [0u8; 8192];
    while t.elapsed() < Duration::from_secs(2) {
        match stream.read(&mut sink) {
            Ok(0) => return,
            Ok(_) => {}
            Err(e) if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) => {}
            Err(_) => return,
        }
    }
}

/// Status, content type and body for a request (pure: no I/O).
fn answer(
    assets: &Assets,
    port: u16,
    method: &str,
    target: &str,
    host: Option<&str>,
) -> (u16, &'static str, Arc<[u8]>) {
    let plain = |status: u16, text: &str| (status, "text/plain; charset=utf-8", text.as_bytes().into());
    let host_ok = host.is_some_and(|h| h == format!("127.0.0.1:{port}") || h == format!("localhost:{port}"));
    if !host_ok {
        return plain(403, "forbidden: use http://127.0.0.1:<port>/\n");
    }
    let Some(asset) = assets.route(target) else {
        return plain(404, "not found\n");
    };
    if !matches!(method, "GET" | "HEAD") {
        return plain(405, "method not allowed\n");
    }
    (200, asset.content_type, asset.body.clone())
}

/// A whole response: status line, the fixed headers, and the body (none for HEAD).
fn reply(status: u16, content_type: &str, body: &[u8], keep_alive: bool, head_only: bool) -> Vec<u8> {
    let reason = match status {
        200 => "OK",
        400 => "Bad Request",
        403 => "Forbidden",
        404 => "Not Found",
        405 => "Method Not Allowed",
        431 => "Request Header Fields Too Large",
        503 => "Service Unavailable",
        _ => "",
    };
    let mut out = format!(
        "HTTP/1.1 {status} {reason}\r\nContent-Type: {content_type}\r\nContent-Length: {}\r\n\
         X-Content-Type-Options: nosniff\r\nCache-Control: no-store\r\nReferrer-Policy: no-referrer\r\n\
         Content-Security-Policy: default-src 'self'; script-src 'self'; style-src 'self' 'unsafe-inline'; img-src 'self' data:\r\n\
         Connection: {}\r\n\r\n",
        body.len(),
        if keep_alive { "keep-alive" } else { "close" }
    )
    .into_bytes();
    if !head_only {
        out.extend_from_slice(body);
    }
    out
}

/// `lls view`: reads the maps folder, binds 127.0.0.1 (`port`, or a free one), calls
/// `on_ready` with the address, and serves until Ctrl-C ([`crate::interrupted`]).
pub fn serve(maps_dir: &Path, port: Option<u16>, on_ready: impl FnOnce(SocketAddr)) -> Result<()> {
    let maps = crate::maps::io::read_maps(maps_dir)?;
    let server = ViewServer::bind_folder(&maps, maps_dir, port)?;
    drop(maps);
    on_ready(server.addr());
    server.run(crate::interrupted)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::capture::{Camera, Intrinsics};
    use crate::maps::MaterialMaps;

    fn tiny_maps() -> Maps {
        let k = Intrinsics::centred(2, 2, 10.0);
        Maps::new(
            MaterialMaps::new(2, 2),
            Camera::tilted(k, crate::Vec3::zeros(), 600.0, 55.0),
            "t",
        )
    }

    #[test]
    fn host_method_and_path_are_checked() {
        let maps = tiny_maps();
        let s = ViewServer::bind(&maps, None).unwrap();
        assert!(s.addr().ip().is_loopback());
        let port = s.addr().port();
        let host = format!("127.0.0.1:{port}");
        let local = format!("localhost:{port}");
        let a = &s.assets;
        assert_eq!(answer(a, port, "GET", "/", Some(&host)).0, 200);
        assert_eq!(answer(a, port, "HEAD", "/viewer.js", Some(&local)).0, 200);
        assert_eq!(answer(a, port, "GET", "/", Some("evil.example:80")).0, 403);
        assert_eq!(answer(a, port, "GET", "/", None).0, 403);
        assert_eq!(answer(a, port, "POST", "/", Some(&host)).0, 405);
        assert_eq!(answer(a, port, "GET", "/../Cargo.toml", Some(&host)).0, 404);
    }

    fn exchange(addr: SocketAddr, request: &[u8]) -> String {
        let mut s = TcpStream::connect(addr).unwrap();
        s.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
        // The server may close before it has read everything sent (a head too large).
        let _ = s.write_all(request);
        let mut out = Vec::new();
        let _ = s.read_to_end(&mut out);
        String::from_utf8_lossy(&out).to_string()
    }

    /// Issue 19: headers of any size were read into memory; two Host headers were accepted.
    #[test]
    fn huge_heads_and_two_hosts_are_refused() {
        let s = ViewServer::bind(&tiny_maps(), None).unwrap();
        let addr = s.addr();
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let t = std::thread::spawn(move || s.run(move || flag.load(Ordering::Relaxed)));
        let host = format!("Host: {addr}\r\n");
        let ok = exchange(
            addr,
            format!("GET / HTTP/1.1\r\n{host}Connection: close\r\n\r\n").as_bytes(),
        );
        assert!(ok.starts_with("HTTP/1.1 200"), "{ok}");
        let big = format!("GET / HTTP/1.1\r\n{host}X-Big: {}\r\n\r\n", "a".repeat(1 << 20));
        let r = exchange(addr, big.as_bytes());
        assert!(r.starts_with("HTTP/1.1 431"), "{}", &r[..r.len().min(200)]);
        let two = exchange(
            addr,
            format!("GET / HTTP/1.1\r\n{host}{host}Connection: close\r\n\r\n").as_bytes(),
        );
        assert!(two.starts_with("HTTP/1.1 400"), "{two}");
        let junk = exchange(addr, b"\x00\x01garbage\r\n\r\n");
        assert!(junk.starts_with("HTTP/1.1 400"), "{junk}");
        // Two requests over one kept-alive connection.
        let two_gets =
            format!("GET /viewer.js HTTP/1.1\r\n{host}\r\nHEAD / HTTP/1.1\r\n{host}Connection: close\r\n\r\n");
        let r = exchange(addr, two_gets.as_bytes());
        assert_eq!(r.matches("HTTP/1.1 200").count(), 2, "{}", &r[..r.len().min(300)]);
        stop.store(true, Ordering::Relaxed);
        t.join().unwrap().unwrap();
    }
}
