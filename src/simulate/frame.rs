//! One frame at a time from the virtual apparatus, for a rig's virtual camera (`lls capture`
//! with `--camera virtual`): the same rendering as [`simulate`](super::simulate) — camera, tube,
//! laser, exposure, noise, response — but of a single frame with the tube wherever the (virtual
//! or real) stage reports it, plus the rig's other photographs (the checkerboard of §4.1, the
//! exposure bracket, the backlit and empty light box of §8).
//!
//! A frame rendered here with the tube centre at `z` and frame index `k` of pass `pass` is bit
//! for bit the frame `simulate` writes when its sweep puts frame `k` at the same `z` (same noise
//! seeds, same arithmetic); `tests/capture.rs` holds them to it. Limitation: `light_offsets_mm` (simulated gantry slips) is not supported; the target's relief is found as
//! `simulate` finds it.

use super::bracket::{BracketSettings, FilmicCurve};
use super::calibration::view_pose;
use super::checkerboard::CheckerboardSettings;
use super::target::{height_normal, Material, Target, GEL};
use super::tube::{radiance, TubePose};
use super::SimSettings;
use crate::calibrate::BoardSpec;
use crate::capture::frames::FrameFormat;
use crate::capture::light::{across_dir, axis_dir};
use crate::capture::{Camera, PixelRect};
use crate::{LlsError, Result, Vec3};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use rayon::prelude::*;

struct PixelSetup {
    p: Vec3,
    n: Vec3,
    wo: Vec3,
    mat: Material,
    trans: [f64; 3],
}

/// The virtual apparatus set up once (every pixel's surface point, normal, material), ready to
/// render any frame.
pub struct FrameRenderer {
    s: SimSettings,
    cam: Camera,
    setup: Vec<PixelSetup>,
    material_id: Vec<u16>,
    calibration_material: usize,
    calibration_rho: [f64; 3],
    max_height_mm: f64,
    scale: f64,
}

impl FrameRenderer {
    /// Sets up `target` under `s` (validated; `s.light_offsets_mm` must be off).
    pub fn new(target: &dyn Target, s: &SimSettings) -> Result<Self> {
        s.validate()?;
        if s.light_offsets_mm.is_some() {
            return Err(LlsError::setting(
                "simulate",
                "the frame renderer does not simulate gantry slips (light_offsets_mm)",
            ));
        }
        let cam = s.camera();
        let (w, h) = (cam.width(), cam.height());
        let mut setup = Vec::with_capacity(w * h);
        let mut material_id = Vec::with_capacity(w * h);
        for j in 0..h {
            for i in 0..w {
                let p = surface_point(&cam, target, i as f64 + 0.5, j as f64 + 0.5).ok_or_else(|| {
                    LlsError::setting("tilt", "the camera's view does not meet the light box".to_string())
                })?;
                let id = target.material_id(p.x, p.z);
                material_id.push(id.map_or(u16::MAX, |i| i as u16));
                setup.push(PixelSetup {
                    p,
                    n: height_normal(target, p.x, p.z),
                    wo: cam.dir_to_camera(&p),
                    mat: target.material_at(p.x, p.z).unwrap_or(GEL),
                    trans: target.translucency(p.x, p.z),
                });
            }
        }
        let centre = cam.point_on_plane(0.5 * w as f64, 0.5 * h as f64, 0.0).unwrap();
        let mut r = Self {
            s: s.clone(),
            cam,
            setup,
            material_id,
            calibration_material: target.calibration_material(),
            calibration_rho: target.materials()[target.calibration_material()].material.rho_d,
            max_height_mm: target.max_height_mm(),
            scale: 1.0,
        };
        let (d0, _) = radiance(
            &centre,
            &Vec3::y(),
            &r.cam.dir_to_camera(&centre),
            0.1,
            &r.pose(0.0, centre.z),
            &s.strata,
        );
        r.scale = s.exposure / d0;
        Ok(r)
    }

    /// The camera the frames are taken with.
    pub fn camera(&self) -> &Camera {
        &self.cam
    }

    /// The settings the renderer was made with.
    pub fn settings(&self) -> &SimSettings {
        &self.s
    }

    /// Highest point of the target above the light box, mm.
    pub fn max_height_mm(&self) -> f64 {
        self.max_height_mm
    }

    fn pose(&self, beta_rad: f64, z_centre_mm: f64) -> TubePose {
        TubePose {
            centre_mm: Vec3::new(0.0, self.s.rig.height_mm, z_centre_mm),
            axis: axis_dir(beta_rad),
            radius_mm: self.s.rig.radius_mm(),
            length_mm: self.s.rig.tube_length_mm,
        }
    }

    /// The sweep `simulate` would choose for a pass at `beta_deg`: the tube centre's z at the
    /// first frame and the frame count at `s.step_mm` (every pixel's window, the laser, margins).
    pub fn sweep(&self, beta_deg: f64) -> (f64, usize) {
        let s = &self.s;
        let beta = beta_deg.to_radians();
        let nrm = across_dir(beta);
        let z_over = |x: &Vec3| x.z + x.x * beta.tan();
        let (mut start, mut end) = (f64::INFINITY, f64::NEG_INFINITY);
        for px in &self.setup {
            let mut r = px.n * (2.0 * px.n.dot(&px.wo)) - px.wo;
            if r.y < 0.3 {
                r = Vec3::new(-px.wo.x, px.wo.y, -px.wo.z);
            }
            let q = px.p + r * ((s.rig.height_mm - px.p.y) / r.y);
            let (zp, zq) = (z_over(&px.p), z_over(&q));
            let delta = (zp - zq).abs();
            let z_laser = (px.p.dot(&nrm) + s.rig.laser_offset_mm) / beta.cos();
            start = start.min(zq - delta - 3.0 * s.step_mm);
            end = end.max((zp + 0.35 * delta).max(z_laser + 10.0) + 3.0 * s.step_mm);
        }
        let count = match s.frames {
            Some(n) => n,
            None => ((end - start) / s.step_mm).ceil() as usize + 1,
        };
        (start, count)
    }

    /// Frame `k` of pass `pass` (β = `beta_deg`) with the tube's centre at z = `z_centre_mm`:
    /// encoded values, RGB interleaved, row-major (linear for EXR).
    pub fn pass_frame(&self, pass: usize, beta_deg: f64, k: usize, z_centre_mm: f64) -> Vec<f32> {
        let s = &self.s;
        let beta = beta_deg.to_radians();
        let nrm = across_dir(beta);
        let pose = self.pose(beta, z_centre_mm);
        let mut rng = rand::rngs::StdRng::seed_from_u64(
            s.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ ((pass as u64) << 40) ^ k as u64,
        );
        let unit = Normal::new(0.0, 1.0).unwrap();
        let mut values = vec![0f32; self.setup.len() * 3];
        let laser_s = pose.centre_mm.dot(&nrm) - s.rig.laser_offset_mm;
        // The lobes on every core, then noise in pixel order (the noise stream is `simulate`'s).
        let lobes: Vec<(f64, f64)> = self
            .setup
            .par_iter()
            .map(|px| radiance(&px.p, &px.n, &px.wo, px.mat.alpha, &pose, &s.strata))
            .collect();
        for (idx, px) in self.setup.iter().enumerate() {
            let (dg, sg) = lobes[idx];
            let laser = if s.laser {
                let off = (px.p.dot(&nrm) - laser_s) / s.laser_sigma_mm;
                if off.abs() < 8.0 {
                    s.laser_gain * px.mat.rho_d[0] * (-0.5 * off * off).exp()
                } else {
                    0.0
                }
            } else {
                0.0
            };
            for c in 0..3 {
                let mut v = self.scale * (px.mat.rho_d[c] * dg + px.mat.rho_s[c] * sg);
                if c == 0 {
                    v += laser;
                }
                if s.noise_rel > 0.0 || s.read_noise > 0.0 {
                    let sd = ((s.noise_rel * v).powi(2) + s.read_noise.powi(2)).sqrt();
                    v += sd * unit.sample(&mut rng);
                }
                values[3 * idx + c] = self.encode(v.max(0.0));
            }
        }
        values
    }

    fn encode(&self, v: f64) -> f32 {
        match self.s.format {
            FrameFormat::Exr => v as f32,
            _ => self.s.response.to_encoded(v) as f32,
        }
    }

    /// The §8 pair: the object backlit by the light box (tube and laser off), then the empty
    /// light box; encoded as the frames are, with `simulate`'s noise.
    pub fn backlit_and_lightbox(&self) -> (Vec<f32>, Vec<f32>) {
        let s = &self.s;
        let mut rng = rand::rngs::StdRng::seed_from_u64(s.seed ^ 0xB0C5);
        let unit = Normal::new(0.0, 1.0).unwrap();
        let n = self.setup.len() * 3;
        let (mut back, mut empty) = (vec![0f32; n], vec![0f32; n]);
        for (idx, px) in self.setup.iter().enumerate() {
            let level = s.lightbox_level * (1.0 - 0.15 * ((px.p.x / 120.0).powi(2) + (px.p.z / 100.0).powi(2)));
            for c in 0..3 {
                let mut pair = [level * px.trans[c], level];
                for v in pair.iter_mut() {
                    if s.noise_rel > 0.0 || s.read_noise > 0.0 {
                        let sd = ((s.noise_rel * *v).powi(2) + s.read_noise.powi(2)).sqrt();
                        *v += sd * unit.sample(&mut rng);
                    }
                    *v = v.max(0.0);
                }
                back[3 * idx + c] = self.encode(pair[0]);
                empty[3 * idx + c] = self.encode(pair[1]);
            }
        }
        (back, empty)
    }

    /// Board photograph `view` (0: flat on the light box, then the propped-up poses of
    /// [`view_pose`]) through the scan's camera: encoded grey values, row-major.
    pub fn checkerboard(&self, board: BoardSpec, view: usize, curve: FilmicCurve) -> Result<Vec<f32>> {
        CheckerboardSettings {
            camera: self.cam.clone(),
            board,
            pose: view_pose(view),
            blur_px: 0.6,
            noise_rel: 0.01,
            response: curve.table(4096),
            seed: self.s.seed + view as u64,
            ..Default::default()
        }
        .render()
    }

    /// Bracket photograph `k` (8-bit RGB) of the gradient target at `times_s[k]`.
    pub fn bracket(&self, times_s: &[f64], k: usize, curve: FilmicCurve) -> Result<Vec<u8>> {
        BracketSettings {
            curve,
            seed: self.s.seed,
            times_s: times_s.to_vec(),
            ..Default::default()
        }
        .render(k)
    }

    /// The diffuse strip of §6.2 in view: its region and reflectance, as `simulate` finds them.
    pub fn diffuse_strip(&self) -> Result<(PixelRect, [f64; 3])> {
        let (w, h) = (self.cam.width(), self.cam.height());
        let region = strip_region(&self.material_id, w, h, self.calibration_material as u16)
            .ok_or_else(|| LlsError::setting("target", "the calibration strip is not visible in the simulated view"))?;
        Ok((region, self.calibration_rho))
    }
}

/// Where the ray through (u, v) meets the target's height field (as `simulate` finds it).
fn surface_point(cam: &Camera, target: &dyn Target, u: f64, v: f64) -> Option<Vec3> {
    let top = target.max_height_mm();
    if top <= 0.0 {
        return cam.point_on_plane(u, v, 0.0);
    }
    let d = cam.ray_dir(u, v);
    let o = cam.position_mm;
    let at = |y: f64| o + d * ((y - o.y) / d.y);
    let above = |y: f64| {
        let p = at(y);
        p.y - target.height_mm(p.x, p.z)
    };
    let mut y_hi = top + 0.1;
    while y_hi > -1.0 {
        let y_lo = y_hi - 0.02;
        if above(y_lo) <= 0.0 {
            let (mut a, mut b) = (y_lo, y_hi);
            for _ in 0..40 {
                let m = 0.5 * (a + b);
                if above(m) <= 0.0 {
                    a = m;
                } else {
                    b = m;
                }
            }
            let p = at(0.5 * (a + b));
            return Some(Vec3::new(p.x, target.height_mm(p.x, p.z), p.z));
        }
        y_hi = y_lo;
    }
    None
}

/// The largest rectangle of columns (inset by one pixel) lying wholly on material `id`.
fn strip_region(ids: &[u16], w: usize, h: usize, id: u16) -> Option<PixelRect> {
    let on = |i: usize, j: usize| ids[j * w + i] == id;
    let (mut x0, mut x1, mut y0, mut y1) = (usize::MAX, 0, usize::MAX, 0);
    for j in 0..h {
        for i in 0..w {
            if on(i, j) {
                x0 = x0.min(i);
                x1 = x1.max(i);
                y0 = y0.min(j);
                y1 = y1.max(j);
            }
        }
    }
    if x0 > x1 {
        return None;
    }
    let (x0, x1, y0, y1) = (x0 + 1, x1.saturating_sub(1), y0 + 1, y1.saturating_sub(1));
    let cols: Vec<usize> = (x0..=x1).filter(|&i| (y0..=y1).all(|j| on(i, j))).collect();
    let (c0, c1) = (*cols.first()?, *cols.last()?);
    Some(PixelRect {
        x0: c0 as u32,
        y0: y0 as u32,
        width: (c1 - c0 + 1) as u32,
        height: (y1 - y0 + 1) as u32,
    })
}
