//! The viewer's HTTP server (paper §9's real-time renderer, delivered to a browser): loopback
//! only, read-only, a fixed table of routes ([`super::Assets`]).
//!
//! - Binds 127.0.0.1 only (never 0.0.0.0), on the given port or one the OS picks.
//! - Answers `GET`/`HEAD` for the routes of [`super::Assets::route`]; any other path is 404,
//!   any other method 405. No URL is ever turned into a file path.
//! - Refuses (403) a request whose `Host` header is not `127.0.0.1:<port>` or `localhost:<port>`,
//!   so a web page elsewhere cannot reach the maps by DNS rebinding.
//! - Sends `X-Content-Type-Options: nosniff`, `Cache-Control: no-store` and a content security
//!   policy that allows only this origin.
//! - tiny_http 0.12 hands each connection to a pool thread that stays with it while it is kept
//!   alive, and a burst of new connections can leave one queued behind them until they close; the
//!   page therefore loads its files one after another (over one kept-alive connection).
//! - Serves one request at a time; polls for the stop condition ([`crate::interrupted`], Ctrl-C in
//!   the CLI) every 100 ms, so it stops cleanly within that.

use super::Assets;
use crate::maps::Maps;
use crate::{LlsError, Result};
use std::io::Cursor;
use std::net::{Ipv4Addr, SocketAddr};
use std::path::Path;
use std::time::Duration;
use tiny_http::{Header, Method, Response, StatusCode};

/// How often the serving loop checks whether it should stop.
const POLL: Duration = Duration::from_millis(100);

/// A bound, not yet running viewer server.
pub struct ViewServer {
    server: tiny_http::Server,
    addr: SocketAddr,
    assets: Assets,
}

impl ViewServer {
    /// Binds 127.0.0.1:`port` (`None` or 0: a free port chosen by the OS) for `maps`.
    pub fn bind(maps: &Maps, port: Option<u16>) -> Result<Self> {
        let want = SocketAddr::from((Ipv4Addr::LOCALHOST, port.unwrap_or(0)));
        let server = tiny_http::Server::http(want)
            .map_err(|e| LlsError::setting("port", format!("cannot listen on {want}: {e}")))?;
        let addr = server
            .server_addr()
            .to_ip()
            .ok_or_else(|| LlsError::setting("port", "the server has no IP address"))?;
        Ok(Self {
            server,
            addr,
            assets: Assets::new(maps),
        })
    }

    /// The address it listens on (always 127.0.0.1).
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Serves requests until `stop()` returns true (checked at least every 100 ms).
    pub fn run(self, stop: impl Fn() -> bool) -> Result<()> {
        while !stop() {
            let request = match self.server.recv_timeout(POLL) {
                Ok(Some(r)) => r,
                Ok(None) => continue,
                // A broken connection concerns that client only.
                Err(_) => continue,
            };
            let host = request
                .headers()
                .iter()
                .find(|h| h.field.equiv("Host"))
                .map(|h| h.value.as_str().to_string());
            let (status, content_type, body) = self.answer(request.method(), request.url(), host.as_deref());
            let len = body.len();
            let response = Response::new(
                StatusCode(status),
                headers(content_type),
                Cursor::new(body),
                Some(len),
                None,
            )
            // Always a Content-Length, never chunked: the bodies are complete in memory.
            .with_chunked_threshold(usize::MAX);
            // The client may have gone away; that ends only its request.
            let _ = request.respond(response);
        }
        Ok(())
    }

    /// Status, content type and body for a request (pure: no I/O).
    fn answer(&self, method: &Method, target: &str, host: Option<&str>) -> (u16, &'static str, std::sync::Arc<[u8]>) {
        let plain = |status: u16, text: &str| (status, "text/plain; charset=utf-8", text.as_bytes().into());
        let port = self.addr.port();
        let host_ok = host.is_some_and(|h| h == format!("127.0.0.1:{port}") || h == format!("localhost:{port}"));
        if !host_ok {
            return plain(403, "forbidden: use http://127.0.0.1:<port>/\n");
        }
        let Some(asset) = self.assets.route(target) else {
            return plain(404, "not found\n");
        };
        if !matches!(method, Method::Get | Method::Head) {
            return plain(405, "method not allowed\n");
        }
        (200, asset.content_type, asset.body.clone())
    }
}

fn headers(content_type: &str) -> Vec<Header> {
    [
        ("Content-Type", content_type),
        ("X-Content-Type-Options", "nosniff"),
        ("Cache-Control", "no-store"),
        ("Referrer-Policy", "no-referrer"),
        (
            "Content-Security-Policy",
            "default-src 'self'; script-src 'self'; style-src 'self' 'unsafe-inline'; img-src 'self' data:",
        ),
    ]
    .into_iter()
    .filter_map(|(k, v)| Header::from_bytes(k.as_bytes(), v.as_bytes()).ok())
    .collect()
}

/// `lls view`: reads the maps folder, binds 127.0.0.1 (`port`, or a free one), calls
/// `on_ready` with the address, and serves until Ctrl-C ([`crate::interrupted`]).
pub fn serve(maps_dir: &Path, port: Option<u16>, on_ready: impl FnOnce(SocketAddr)) -> Result<()> {
    let maps = crate::maps::io::read_maps(maps_dir)?;
    let server = ViewServer::bind(&maps, port)?;
    drop(maps);
    on_ready(server.addr());
    server.run(crate::interrupted)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::capture::{Camera, Intrinsics};
    use crate::maps::MaterialMaps;

    #[test]
    fn host_method_and_path_are_checked() {
        let k = Intrinsics {
            width: 2,
            height: 2,
            focal_px: 10.0,
            principal_point_px: [1.0, 1.0],
        };
        let maps = Maps {
            material: MaterialMaps::new(2, 2),
            residual: vec![0.0; 4],
            mask: vec![0; 4],
            displacement_mm: None,
            normal: None,
            translucency: None,
            camera: Camera::tilted(k, crate::Vec3::zeros(), 600.0, 55.0),
            source: "t".into(),
            tile: None,
        };
        let s = ViewServer::bind(&maps, None).unwrap();
        assert!(s.addr().ip().is_loopback());
        let host = format!("127.0.0.1:{}", s.addr().port());
        let local = format!("localhost:{}", s.addr().port());
        assert_eq!(s.answer(&Method::Get, "/", Some(&host)).0, 200);
        assert_eq!(s.answer(&Method::Head, "/viewer.js", Some(&local)).0, 200);
        assert_eq!(s.answer(&Method::Get, "/", Some("evil.example:80")).0, 403);
        assert_eq!(s.answer(&Method::Get, "/", None).0, 403);
        assert_eq!(s.answer(&Method::Post, "/", Some(&host)).0, 405);
        assert_eq!(s.answer(&Method::Get, "/../Cargo.toml", Some(&host)).0, 404);
    }
}
