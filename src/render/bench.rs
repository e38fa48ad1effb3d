//! The relighting benchmark (paper §9 relights the maps interactively): a synthetic
//! `size` × `size` map seen from a capture-like camera (55° tilt, 10° field of view), its view
//! geometry prepared once ([`super::Surface`]), then re-shaded under one point light moving on
//! a circle, frame after frame, on all cores (rayon rows, f32). Not a test: `lls bench relight`.

use super::{relight, PointLight, Scene, Surface, View};
use crate::capture::{Camera, Intrinsics};
use crate::maps::{Maps, MaterialMaps};
use crate::{Result, Vec3};
use std::time::Instant;

/// What the benchmark measured.
#[derive(Clone, Debug)]
pub struct BenchReport {
    /// Side of the square synthetic map, pixels.
    pub size: usize,
    /// Frames relit.
    pub frames: usize,
    /// Threads of rayon's pool the frames were relit on.
    pub threads: usize,
    /// Time to prepare the view (per-pixel geometry and materials), s.
    pub prepare_s: f64,
    /// Frames per second of relighting.
    pub fps: f64,
}

/// A `size` × `size` map with varying ρ_d, ρ_s and α (stripes and a checker).
pub fn synthetic_maps(size: usize) -> Maps {
    let k = Intrinsics::centred(size as u32, size as u32, size as f64 / (2.0 * 5f64.to_radians().tan()));
    let camera = Camera::tilted(k, Vec3::zeros(), 600.0, 55.0);
    let n = size * size;
    let mut m = MaterialMaps::new(size, size);
    for k in 0..n {
        let (i, j) = (k % size, k / size);
        let band = (i * 6 / size.max(1)) as f32;
        let check = ((i / 64 + j / 64) % 2) as f32;
        m.rho_d[k] = [0.1 + 0.1 * band, 0.5 - 0.05 * band, 0.2 + 0.3 * check];
        m.rho_s[k] = [0.05 + 0.1 * check; 3];
        m.alpha[k] = 0.05 + 0.05 * band;
    }
    Maps::new(m, camera, "synthetic")
}

/// Runs the benchmark: `frames` relit frames of a `size`² map.
pub fn relight_fps(size: usize, frames: usize) -> Result<BenchReport> {
    let maps = synthetic_maps(size);
    let t = Instant::now();
    let surface = Surface::new(&maps, &View::Camera)?;
    let prepare_s = t.elapsed().as_secs_f64();
    let mut out = vec![[0.0f32; 3]; size * size];
    let light = |f: usize| {
        let a = f as f64 * 0.1;
        let p = Vec3::new(150.0 * a.cos(), 200.0, 150.0 * a.sin());
        Scene {
            lights: vec![super::Light::Point(PointLight {
                position_mm: p,
                intensity: [p.norm_squared(); 3],
            })],
            env: None,
        }
    };
    relight(&surface, &light(0), &mut out); // warm-up
    let frames = frames.max(1);
    let t = Instant::now();
    for f in 0..frames {
        if crate::interrupted() {
            return Err(crate::LlsError::Interrupted);
        }
        relight(&surface, &light(f + 1), &mut out);
    }
    let dt = t.elapsed().as_secs_f64();
    Ok(BenchReport {
        size,
        frames,
        threads: rayon::current_num_threads(),
        prepare_s,
        fps: frames as f64 / dt,
    })
}
