//! `lls view`: the server (routes, content types, no path traversal, loopback only, clean stop)
//! over real sockets, and the page in headless Chromium against the CPU renderer (paper §9: the
//! real-time shader must show what `render_point_lights` computes).

mod common;

use common::fixtures;
use lls::maps::{Maps, MaterialMaps};
use lls::render::{parse_point_light, render_point_lights};
use lls::view::ViewServer;
use lls::Vec3;
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

const W: usize = 120;
const H: usize = 80;

/// A W×H map with four materials in quadrants, smooth bumps in the normals, a gentle displacement
/// and translucency, seen by a tilted camera (as `src/render.rs` tests build them).
fn test_maps() -> Maps {
    let camera = fixtures::camera(W, H, 360.0, 55.0);
    let n = W * H;
    let mut material = MaterialMaps::new(W, H);
    let mut normal = Vec::with_capacity(n);
    let mut disp = Vec::with_capacity(n);
    for j in 0..H {
        for i in 0..W {
            let q = (i * 2 / W) + 2 * (j * 2 / H);
            let (rd, rs, a) = [
                ([0.6, 0.15, 0.1], [0.05, 0.05, 0.05], 0.3),
                ([0.1, 0.4, 0.15], [0.3, 0.3, 0.3], 0.12),
                ([0.15, 0.2, 0.6], [0.6, 0.55, 0.5], 0.06),
                ([0.05, 0.05, 0.05], [0.9, 0.7, 0.3], 0.2),
            ][q];
            let k = j * W + i;
            let t = (i as f32 / W as f32, j as f32 / H as f32);
            material.rho_d[k] = rd.map(|v: f32| v * (0.8 + 0.4 * t.0));
            material.rho_s[k] = rs;
            material.alpha[k] = a * (0.8 + 0.4 * t.1);
            let (x, z) = ((i as f64 * 0.31).sin() * 0.25, (j as f64 * 0.23).cos() * 0.25);
            let v = Vec3::new(x, 1.0, z).normalize();
            normal.push([v.x as f32, v.y as f32, v.z as f32]);
            disp.push(0.5 * ((i as f32 * 0.1).sin() + (j as f32 * 0.07).cos()));
        }
    }
    let mut maps = fixtures::maps(material, camera, "viewer test");
    maps.residual = (0..n).map(|k| (k % 13) as f32 * 1e-3).collect();
    maps.mask = (0..n).map(|k| [0, 0, 0, 8, 0, 1, 0, 4][k % 8]).collect();
    maps.displacement_mm = Some(disp);
    maps.normal = Some(normal);
    maps.translucency = Some(vec![[0.17, 0.14, 0.09]; n]);
    maps
}

/// A server for `maps` on a free port in a thread; dropping the guard stops it.
struct Running {
    addr: SocketAddr,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<lls::Result<()>>>,
}
impl Drop for Running {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
fn start(maps: &Maps) -> Running {
    let server = ViewServer::bind(maps, None).unwrap();
    let addr = server.addr();
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    let thread = std::thread::spawn(move || server.run(move || flag.load(Ordering::Relaxed)));
    Running {
        addr,
        stop,
        thread: Some(thread),
    }
}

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
    assert_eq!(meta["maps"].as_array().unwrap().len(), 8);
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
    // A folder that is not a maps folder is an error naming maps.toml.
    let empty = tempfile::tempdir().unwrap();
    let e = lls::view::serve(empty.path(), None, |_| panic!("must not start")).unwrap_err();
    assert!(e.to_string().contains("maps.toml"), "{e}");
}

// ---- the page in a headless browser ----

fn chromium() -> Option<PathBuf> {
    // `LLS_CHROMIUM` names the browser to use (a path that is not a file: no browser).
    if let Some(p) = std::env::var_os("LLS_CHROMIUM") {
        return Some(PathBuf::from(p)).filter(|p| p.is_file());
    }
    [
        "/usr/bin/chromium",
        "/usr/bin/chromium-browser",
        "/usr/bin/google-chrome",
    ]
    .iter()
    .map(PathBuf::from)
    .find(|p| p.is_file())
}

/// Chromium flags for WebGL2 on the CPU (SwiftShader through ANGLE) with nothing else going on.
/// (`--use-gl=swiftshader` gives no WebGL2 in this Chromium; the page is driven over the DevTools
/// pipe to wait for its "ready" title, as `--screenshot` captures at the load event.)
const CHROMIUM_FLAGS: [&str; 14] = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-extensions",
    "--hide-scrollbars",
    "--force-device-scale-factor=1",
    "--force-color-profile=srgb",
];

/// A headless Chromium driven over `--remote-debugging-pipe` (fd 3 in, fd 4 out; messages are
/// JSON terminated by NUL), set up through two FIFOs so no unsafe fd juggling is needed.
struct Browser {
    child: std::process::Child,
    to_browser: std::fs::File,
    from_browser: std::sync::mpsc::Receiver<serde_json::Value>,
    next_id: u64,
    session: Option<String>,
    log: PathBuf,
}

impl Browser {
    fn launch(exe: &Path, dir: &Path, w: usize, h: usize) -> Browser {
        let (fifo_in, fifo_out) = (dir.join("cdp-in"), dir.join("cdp-out"));
        for f in [&fifo_in, &fifo_out] {
            assert!(Command::new("mkfifo").arg(f).status().unwrap().success());
        }
        let mut cmd = Command::new("sh");
        cmd.arg("-c")
            .arg(r#"exec "$0" "$@" 3<"$CDP_IN" 4>"$CDP_OUT""#)
            .arg(exe)
            .args(CHROMIUM_FLAGS)
            .arg("--remote-debugging-pipe")
            .arg(format!("--user-data-dir={}", dir.join("profile").display()))
            .arg(format!("--window-size={w},{h}"))
            .arg("about:blank")
            .env("CDP_IN", &fifo_in)
            .env("CDP_OUT", &fifo_out)
            .stdin(std::process::Stdio::null())
            .stdout(std::process::Stdio::null())
            .stderr(std::fs::File::create(dir.join("chromium.log")).unwrap());
        let child = cmd.spawn().unwrap();
        // The shell opens fd 3 (our write end) first, then fd 4 (our read end).
        let to_browser = std::fs::OpenOptions::new().write(true).open(&fifo_in).unwrap();
        let mut reader = std::fs::File::open(&fifo_out).unwrap();
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let mut buf = Vec::new();
            let mut chunk = [0u8; 65536];
            while let Ok(n) = reader.read(&mut chunk) {
                if n == 0 {
                    break;
                }
                buf.extend_from_slice(&chunk[..n]);
                while let Some(end) = buf.iter().position(|&b| b == 0) {
                    let msg: Vec<u8> = buf.drain(..=end).collect();
                    if let Ok(v) = serde_json::from_slice(&msg[..end]) {
                        if tx.send(v).is_err() {
                            return;
                        }
                    }
                }
            }
        });
        Browser {
            child,
            to_browser,
            from_browser: rx,
            next_id: 1,
            session: None,
            log: dir.join("chromium.log"),
        }
    }

    /// Sends one command (to the attached page once there is one) and waits for its result.
    fn call(&mut self, method: &str, params: serde_json::Value) -> serde_json::Value {
        let id = self.next_id;
        self.next_id += 1;
        let mut msg = serde_json::json!({ "id": id, "method": method, "params": params });
        if let Some(s) = &self.session {
            msg["sessionId"] = s.clone().into();
        }
        let mut bytes = serde_json::to_vec(&msg).unwrap();
        bytes.push(0);
        self.to_browser.write_all(&bytes).unwrap();
        let deadline = std::time::Instant::now() + Duration::from_secs(60);
        loop {
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            let v = self.from_browser.recv_timeout(left).unwrap_or_else(|_| {
                let log = std::fs::read_to_string(&self.log).unwrap_or_default();
                panic!("no answer to {method}; chromium log:\n{log}")
            });
            if v["id"] == id {
                assert!(v.get("error").is_none(), "{method}: {}", v["error"]);
                return v["result"].clone();
            }
        }
    }

    /// Attaches to the browser's first page, sizes it w×h and loads `url`.
    fn open(&mut self, url: &str, w: usize, h: usize) {
        let deadline = std::time::Instant::now() + Duration::from_secs(30);
        let target = loop {
            let t = self.call("Target.getTargets", serde_json::json!({}));
            let page = t["targetInfos"]
                .as_array()
                .and_then(|a| a.iter().find(|i| i["type"] == "page"))
                .map(|i| i["targetId"].as_str().unwrap().to_string());
            match page {
                Some(p) => break p,
                None if std::time::Instant::now() < deadline => std::thread::sleep(Duration::from_millis(100)),
                None => panic!("no page target"),
            }
        };
        let a = self.call(
            "Target.attachToTarget",
            serde_json::json!({ "targetId": target, "flatten": true }),
        );
        self.session = Some(a["sessionId"].as_str().unwrap().to_string());
        self.call(
            "Emulation.setDeviceMetricsOverride",
            serde_json::json!({ "width": w, "height": h, "deviceScaleFactor": 1, "mobile": false }),
        );
        self.call("Page.navigate", serde_json::json!({ "url": url }));
    }

    fn eval(&mut self, expression: &str) -> serde_json::Value {
        let r = self.call(
            "Runtime.evaluate",
            serde_json::json!({ "expression": expression, "returnByValue": true }),
        );
        r["result"]["value"].clone()
    }

    /// PNG bytes of the page's top-left w×h.
    fn screenshot(&mut self, w: usize, h: usize) -> Vec<u8> {
        let r = self.call(
            "Page.captureScreenshot",
            serde_json::json!({
                "format": "png",
                "clip": { "x": 0, "y": 0, "width": w, "height": h, "scale": 1 },
            }),
        );
        base64_decode(r["data"].as_str().unwrap())
    }
}

impl Drop for Browser {
    fn drop(&mut self) {
        self.session = None;
        let mut bytes = br#"{"id":999999,"method":"Browser.close"}"#.to_vec();
        bytes.push(0);
        let _ = self.to_browser.write_all(&bytes);
        for _ in 0..50 {
            if matches!(self.child.try_wait(), Ok(Some(_))) {
                return;
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn base64_decode(s: &str) -> Vec<u8> {
    let val = |c: u8| match c {
        b'A'..=b'Z' => c - b'A',
        b'a'..=b'z' => c - b'a' + 26,
        b'0'..=b'9' => c - b'0' + 52,
        b'+' => 62,
        b'/' => 63,
        _ => panic!("bad base64 {c}"),
    } as u32;
    let bytes: Vec<u8> = s.bytes().filter(|&c| c != b'=' && !c.is_ascii_whitespace()).collect();
    let mut out = Vec::with_capacity(bytes.len() * 3 / 4);
    for chunk in bytes.chunks(4) {
        let n = chunk.iter().fold(0u32, |acc, &c| (acc << 6) | val(c)) << (6 * (4 - chunk.len()));
        let b = n.to_be_bytes();
        out.extend_from_slice(&b[1..chunk.len()]);
    }
    out
}

fn srgb_u8(l: f32) -> u8 {
    let l = if l.is_nan() { 0.0 } else { l.clamp(0.0, 1.0) };
    let e = if l <= 0.003_130_8 {
        12.92 * l
    } else {
        1.055 * l.powf(1.0 / 2.4) - 0.055
    };
    (e * 255.0).round() as u8
}

#[test]
fn browser_render_matches_cpu_render() {
    let Some(exe) = chromium() else {
        println!("SKIPPED browser_render_matches_cpu_render: no Chromium found (install Debian's `chromium`)");
        return;
    };
    let maps = test_maps();
    let srv = start(&maps);
    let tmp = tempfile::tempdir().unwrap();
    let (light, exposure) = ("-40,260,-300", 2.0f32);
    let url = format!("http://{}/?light={light}&mode=lit&exposure={exposure}&bare=1", srv.addr);

    // Headless Chromium never produces a frame for a window below its minimum size (captures
    // then hang), so the window is larger and the screenshot is clipped to the bare canvas.
    let (win_w, win_h) = (W.max(800), H.max(600));
    let mut browser = Browser::launch(&exe, tmp.path(), win_w, win_h);
    browser.open(&url, win_w, win_h);
    // The page sets the title to "ready" after its first complete frame ("error: ..." on failure).
    let deadline = std::time::Instant::now() + Duration::from_secs(90);
    let title = loop {
        let t = browser.eval("document.title");
        let t = t.as_str().unwrap_or("").to_string();
        if t == "ready" || t.starts_with("error") || std::time::Instant::now() > deadline {
            break t;
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    if title != "ready" {
        let loads =
            browser.eval("JSON.stringify(performance.getEntriesByType('resource').map(e => [e.name, e.responseEnd]))");
        let log = std::fs::read_to_string(tmp.path().join("chromium.log")).unwrap_or_default();
        panic!("page title {title:?}, not \"ready\"; loaded: {loads}; chromium log:\n{log}");
    }
    let png = browser.screenshot(W, H);
    // Every other mode, and the interactive page, load and draw without an error.
    let modes = [
        "diffuse",
        "specular",
        "raking",
        "normals",
        "env",
        "rho_d",
        "rho_s",
        "alpha",
        "displacement",
        "translucency",
        "residual",
        "mask",
    ];
    let base = format!("http://{}/", srv.addr);
    let pages: Vec<String> = modes
        .iter()
        .map(|m| format!("{base}?mode={m}&bare=1"))
        .chain([base.clone()])
        .collect();
    for page in &pages {
        browser.call("Page.navigate", serde_json::json!({ "url": page }));
        let t0 = std::time::Instant::now();
        let title = loop {
            // Only the new document's title counts (`location.href` tells it from the last one).
            let probe = format!("location.href === {page:?} ? document.title : 'navigating'");
            let t = browser.eval(&probe).as_str().unwrap_or("").to_string();
            if t == "ready" || t.starts_with("error") || t0.elapsed() > Duration::from_secs(60) {
                break t;
            }
            std::thread::sleep(Duration::from_millis(50));
        };
        assert_eq!(title, "ready", "{page}");
    }
    let renderer = browser.eval(
        "(() => { const g = document.createElement('canvas').getContext('webgl2'); \
         const e = g.getExtension('WEBGL_debug_renderer_info'); \
         return e ? g.getParameter(e.UNMASKED_RENDERER_WEBGL) : g.getParameter(g.RENDERER); })()",
    );
    drop(browser);

    let img = image::load_from_memory(&png).unwrap().into_rgb8();
    assert_eq!((img.width() as usize, img.height() as usize), (W, H));
    let gpu: Vec<[f32; 3]> = (0..W * H)
        .map(|k| {
            img.get_pixel((k % W) as u32, (k / W) as u32)
                .0
                .map(|c| c as f32 / 255.0)
        })
        .collect();
    let cpu_linear = render_point_lights(&maps, &[parse_point_light(light).unwrap()]);
    let cpu: Vec<[f32; 3]> = cpu_linear
        .iter()
        .map(|p| p.map(|c| srgb_u8(c * exposure) as f32 / 255.0))
        .collect();
    let psnr = lls::metrics::psnr(&cpu, &gpu, None);
    let max_diff = cpu
        .iter()
        .zip(&gpu)
        .flat_map(|(a, b)| (0..3).map(move |c| (a[c] - b[c]).abs()))
        .fold(0.0f32, f32::max);
    println!(
        "browser ({renderer}) vs CPU: PSNR {psnr:.2} dB, largest difference {:.0}/255",
        max_diff * 255.0
    );
    if psnr.is_nan() || psnr < 30.0 {
        let keep = std::env::temp_dir().join("lls-viewer-test");
        let _ = std::fs::create_dir_all(&keep);
        let _ = std::fs::write(keep.join("browser.png"), &png);
        let _ = lls::maps::io::write_png_srgb(&keep.join("cpu.png"), W, H, &cpu_linear, exposure);
        panic!("PSNR {psnr:.2} dB < 30 dB; images in {}", keep.display());
    }
    // The view is not trivially dark: the test light shows both lobes.
    let mean: f32 = cpu.iter().flatten().sum::<f32>() / (3 * W * H) as f32;
    assert!(mean > 0.1, "test view too dark ({mean})");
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
