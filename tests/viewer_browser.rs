//! `lls view`'s page in headless Chromium against the CPU renderer (paper §9: the real-time
//! shader must show what `render_point_lights` computes). Skips, printing `SKIPPED`, without
//! Chromium.

use crate::common;

use common::viewer::{start, test_maps, H, W};
use lls::render::{parse_point_light, render_point_lights};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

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
