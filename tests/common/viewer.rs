//! `lls view`'s test maps and a server running them, shared by `tests/viewer.rs` (the server)
//! and `tests/viewer_browser.rs` (the page in headless Chromium).

use super::fixtures;
use lls::maps::{Maps, MaterialMaps};
use lls::view::ViewServer;
use lls::Vec3;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

pub const W: usize = 120;
pub const H: usize = 80;

/// A W×H map with four materials in quadrants, smooth bumps in the normals, a gentle displacement
/// and translucency, seen by a tilted camera (as `src/render.rs` tests build them); the sharp
/// quadrant has a broad second lobe (`Maps::second_lobe`, ρ_s2 = 0 elsewhere).
pub fn test_maps() -> Maps {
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
    let sharp = |k: usize| (k % W) * 2 / W + 2 * ((k / W) * 2 / H) == 2;
    maps.second_lobe = Some(lls::maps::SecondLobe {
        rho_s: (0..n)
            .map(|k| if sharp(k) { [0.2, 0.18, 0.15] } else { [0.0; 3] })
            .collect(),
        alpha: (0..n).map(|k| if sharp(k) { 0.35 } else { 0.0 }).collect(),
    });
    maps
}

/// A server for `maps` on a free port in a thread; dropping the guard stops it.
pub struct Running {
    /// The server's address.
    pub addr: SocketAddr,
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

/// Serves `maps` on a free port of 127.0.0.1 until the guard is dropped.
pub fn start(maps: &Maps) -> Running {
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
