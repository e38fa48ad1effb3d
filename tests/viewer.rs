//! `lls view`: the server (routes, content types, no path traversal, loopback only, clean stop)
//! over real sockets, and the command. The page in headless Chromium: `tests/viewer_browser.rs`.

use crate::common;

use common::viewer::{start, test_maps, H, W};
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::process::Command;
use std::time::Duration;

struct Reply {
    status: u16,
    headers: Vec<(String, String)>,
    body: Vec<u8>,
}
impl Reply {
    fn header(&self, name: &str) -> Option<&str> {
        self.headers
            .iter()
            .find(|(k, _)| k.eq_ignore_ascii_case(name))
            .map(|(_, v)| v.as_str())
    }
}

/// A raw HTTP/1.1 request: `target` is sent exactly as given (no normalisation).
fn request(addr: SocketAddr, method: &str, target: &str, host: &str) -> Reply {
    let mut s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
    write!(
        s,
        "{method} {target} HTTP/1.1\r\nHost: {host}\r\nConnection: close\r\n\r\n"
    )
    .unwrap();
    let mut raw = Vec::new();
    s.read_to_end(&mut raw).unwrap();
    let split = raw.windows(4).position(|w| w == b"\r\n\r\n").expect("no header end");
    let head = String::from_utf8_lossy(&raw[..split]).to_string();
    let mut lines = head.split("\r\n");
    let status = lines.next().unwrap().split(' ').nth(1).unwrap().parse().unwrap();
    let headers = lines
        .filter_map(|l| l.split_once(':'))
        .map(|(k, v)| (k.trim().to_string(), v.trim().to_string()))
        .collect();
    Reply {
        status,
        headers,
        body: raw[split + 4..].to_vec(),
    }
}
fn get(addr: SocketAddr, target: &str) -> Reply {
    request(addr, "GET", target, &addr.to_string())
}

fn floats(b: &[u8]) -> Vec<f32> {
    b.chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect()
}

#[test]
fn serves_page_script_shader_and_maps() {
    let maps = test_maps();
    let srv = start(&maps);
    let a = srv.addr;
    for (target, ctype, needle) in [
        ("/", "text/html", "viewer.js"),
        ("/index.html", "text/html", "<canvas"),
        ("/?light=1,2,3&bare=1", "text/html", "<canvas"),
        ("/viewer.js", "text/javascript", "webgl2"),
        ("/ward.frag", "text/plain", "wardSpecular"),
        ("/maps.json", "application/json", "world_from_camera"),
    ] {
        let r = get(a, target);
        assert_eq!(r.status, 200, "{target}");
        assert!(r.header("Content-Type").unwrap().starts_with(ctype), "{target}");
        assert_eq!(r.header("X-Content-Type-Options"), Some("nosniff"));
        assert!(String::from_utf8_lossy(&r.body).contains(needle), "{target}");
    }
    let meta: serde_json::Value = serde_json::from_slice(&get(a, "/maps.json").body).unwrap();
    assert_eq!(
        (meta["width"].as_u64(), meta["height"].as_u64()),
        (Some(W as u64), Some(H as u64))
    );
    assert_eq!(meta["maps"].as_array().unwrap().len(), 10);
    let focal = meta["camera"]["focal_px"].as_f64().unwrap();
    assert_eq!(focal, 360.0);

    let k = 17 * W + 33;
    let r = get(a, "/maps/rho_d.f32");
    assert_eq!(r.header("Content-Type"), Some("application/octet-stream"));
    let v = floats(&r.body);
    assert_eq!(v.len(), W * H * 3);
    assert_eq!(&v[3 * k..3 * k + 3], &maps.material.rho_d[k]);
    let n = floats(&get(a, "/maps/normal.f32").body);
    assert_eq!(&n[3 * k..3 * k + 3], &maps.normal.as_ref().unwrap()[k]);
    for (name, values) in [
        ("alpha", maps.material.alpha.clone()),
        ("displacement", maps.displacement_mm.clone().unwrap()),
        ("residual", maps.residual.clone()),
        ("mask", maps.mask.iter().map(|&m| m as f32).collect()),
        ("alpha2", maps.second_lobe.as_ref().unwrap().alpha.clone()),
    ] {
        assert_eq!(floats(&get(a, &format!("/maps/{name}.f32")).body), values, "{name}");
    }
    // HEAD answers like GET without a body.
    let h = request(a, "HEAD", "/maps/alpha.f32", &a.to_string());
    assert_eq!(h.status, 200);
    assert!(h.body.is_empty());
}

#[test]
fn only_fixed_routes_no_traversal() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("secret.txt"), "[package] secret").unwrap();
    let mut maps = test_maps();
    maps.normal = None; // an absent map has no route
    let srv = start(&maps);
    let a = srv.addr;
    let secret = dir.path().join("secret.txt");
    let secret = secret.to_str().unwrap();
    for target in [
        "/../Cargo.toml",
        "/%2e%2e/Cargo.toml",
        "/%2E%2E/%2E%2E/etc/passwd",
        "/..%2fCargo.toml",
        "/maps/../Cargo.toml",
        "/maps/..%2f..%2fCargo.toml",
        "/maps/rho_d.exr",
        "/maps/normal.f32",
        "/maps.toml",
        "/Cargo.toml",
        "/src/view/web/viewer.js",
        "//etc/passwd",
        "/etc/passwd",
        secret,
        "/viewer.js/",
        "/./viewer.js",
        "/VIEWER.JS",
        "/index.html%00.txt",
        "/\\..\\Cargo.toml",
    ] {
        let r = get(a, target);
        assert_eq!(r.status, 404, "{target}");
        let text = String::from_utf8_lossy(&r.body);
        assert!(
            !text.contains("[package]") && !text.contains("root:"),
            "{target}: {text}"
        );
    }
    // Absolute-form and odd request targets never reach a file either.
    for target in ["http://127.0.0.1/../Cargo.toml", "*", "../Cargo.toml"] {
        let r = get(a, target);
        assert!(r.status == 404 || r.status == 400, "{target}: {}", r.status);
    }
    // Another Host (DNS rebinding) is refused; other methods are not allowed.
    assert_eq!(request(a, "GET", "/", "evil.example").status, 403);
    assert_eq!(request(a, "POST", "/maps.json", &a.to_string()).status, 405);
    assert_eq!(request(a, "PUT", "/x", &a.to_string()).status, 404);
}

#[test]
fn binds_loopback_only_and_stops() {
    let maps = test_maps();
    let srv = start(&maps);
    assert_eq!(srv.addr.ip(), std::net::Ipv4Addr::LOCALHOST);
    assert_ne!(srv.addr.port(), 0);
    let s = TcpStream::connect(srv.addr).unwrap();
    assert!(s.peer_addr().unwrap().ip().is_loopback());
    drop(s);
    // A non-loopback address of this machine (when it has one) must not reach the server.
    let probe = std::net::UdpSocket::bind("0.0.0.0:0").and_then(|u| {
        u.connect("192.0.2.1:9")?;
        u.local_addr()
    });
    if let Ok(local) = probe {
        if !local.ip().is_loopback() && !local.ip().is_unspecified() {
            let outside = SocketAddr::new(local.ip(), srv.addr.port());
            let r = TcpStream::connect_timeout(&outside, Duration::from_secs(2));
            assert!(r.is_err(), "server reachable on {outside}");
        }
    }
    // Stops within the poll interval when asked, and the port is then closed.
    let addr = srv.addr;
    let t = std::time::Instant::now();
    drop(srv);
    assert!(t.elapsed() < Duration::from_secs(2), "took {:?} to stop", t.elapsed());
    // tiny_http closes its listener from its accept thread, shortly after the server is dropped.
    let closed = (0..40).any(|_| {
        std::thread::sleep(Duration::from_millis(50));
        TcpStream::connect_timeout(&addr, Duration::from_millis(200)).is_err()
    });
    assert!(closed, "{addr} still accepts connections after the server stopped");
}

#[test]
fn serve_reads_a_maps_folder_and_reports_the_address() {
    let dir = tempfile::tempdir().unwrap();
    let maps = test_maps();
    lls::maps::io::write_maps(dir.path(), &maps).unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    let path = dir.path().to_path_buf();
    // `serve` runs until Ctrl-C (never set in tests); the thread ends with the test process.
    std::thread::spawn(move || lls::view::serve(&path, None, move |a| tx.send(a).unwrap()));
    let addr = rx.recv_timeout(Duration::from_secs(30)).unwrap();
    assert!(addr.ip().is_loopback());
    let r = get(addr, "/maps/alpha.f32");
    assert_eq!(floats(&r.body), maps.material.alpha);
    // The page's panel names the maps folder, not the capture the maps were fitted from.
    let meta: serde_json::Value = serde_json::from_slice(&get(addr, "/maps.json").body).unwrap();
    assert_eq!(meta["folder"].as_str(), Some(dir.path().to_str().unwrap()));
    assert_eq!(meta["source"].as_str(), Some(maps.source.as_str()));
    let js = String::from_utf8(get(addr, "/viewer.js").body).unwrap();
    assert!(js.contains("meta.folder"), "the panel shows meta.folder");
    // A folder that is not a maps folder is an error naming maps.toml.
    let empty = tempfile::tempdir().unwrap();
    let e = lls::view::serve(empty.path(), None, |_| panic!("must not start")).unwrap_err();
    assert!(e.to_string().contains("maps.toml"), "{e}");
}

#[test]
fn cli_view_prints_address_and_stops_on_ctrl_c() {
    let dir = tempfile::tempdir().unwrap();
    lls::maps::io::write_maps(dir.path(), &test_maps()).unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_lls"))
        .arg("view")
        .arg(dir.path())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut out = std::io::BufReader::new(child.stdout.take().unwrap());
    let mut line = String::new();
    std::io::BufRead::read_line(&mut out, &mut line).unwrap();
    let url = line
        .split_whitespace()
        .find(|w| w.starts_with("http://127.0.0.1:"))
        .unwrap_or_else(|| panic!("no address in {line:?}"));
    let addr: SocketAddr = url["http://".len()..].trim_end_matches('/').parse().unwrap();
    assert_eq!(get(addr, "/maps.json").status, 200);
    // Ctrl-C: the server stops, the command says so and exits 0.
    assert!(Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap()
        .success());
    let t = std::time::Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        assert!(t.elapsed() < Duration::from_secs(10), "lls view did not stop on SIGINT");
        std::thread::sleep(Duration::from_millis(20));
    };
    let mut rest = String::new();
    out.read_to_string(&mut rest).unwrap();
    assert!(status.success(), "{status:?}");
    assert!(rest.contains("Stopped."), "{rest:?}");

    // Not a maps folder: an error naming maps.toml, exit code 1.
    let empty = tempfile::tempdir().unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_lls"))
        .arg("view")
        .arg(empty.path())
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("maps.toml"));
}
