//! The simulated camera's view and what it records of it, shared by [`simulate`](super::simulate)
//! and the one-frame [`FrameRenderer`](super::frame::FrameRenderer): every pixel's surface point,
//! the light's scale, a frame's values (lobes, laser, exposure, noise, encoding), the §8 pair of
//! light-box photographs, and the calibration strip's region.

use super::apparatus::SimSettings;
use super::footprint::Samples;
use super::laser::LaserSheet;
use super::shading::{Shading, SurfacePixel};
use super::sweep::tube_pose;
use super::target::{Target, GEL};
use super::tube::{radiance, TubePose};
use crate::capture::frames::FrameFormat;
use crate::capture::light::across_dir;
use crate::capture::{Camera, PixelRect};
use crate::{LlsError, Result, Vec3};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

/// Where the ray through (u, v) meets the target's height field: march down from above the
/// highest point in small height steps, then bisect the crossing.
pub(super) fn surface_point(cam: &Camera, target: &dyn Target, u: f64, v: f64) -> Option<Vec3> {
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
    let step = 0.02;
    let mut y_hi = top + 0.1;
    while y_hi > -1.0 {
        let y_lo = y_hi - step;
        if above(y_lo) <= 0.0 {
            let (mut a, mut b) = (y_lo, y_hi); // above(a) ≤ 0 < above(b)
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

/// What the ray through (u, v) sees: its surface point, normal, view direction and material,
/// and the material's id (None: outside the object).
pub(super) fn surface_pixel(
    cam: &Camera,
    target: &dyn Target,
    u: f64,
    v: f64,
) -> Result<(SurfacePixel, Option<usize>)> {
    let p = surface_point(cam, target, u, v)
        .ok_or_else(|| LlsError::setting("tilt", "the camera's view does not meet the light box".to_string()))?;
    let px = SurfacePixel {
        p,
        n: super::target::height_normal(target, p.x, p.z),
        wo: cam.dir_to_camera(&p),
        mat: target.material_at(p.x, p.z).unwrap_or(GEL),
        trans: target.translucency(p.x, p.z),
    };
    Ok((px, target.material_id(p.x, p.z)))
}

/// Every pixel's surface point, normal, view direction and material, seen through its centre,
/// row-major, and its material id (u16::MAX: outside the object).
pub(super) fn view_pixels(cam: &Camera, target: &dyn Target) -> Result<(Vec<SurfacePixel>, Vec<u16>)> {
    let (w, h) = (cam.width(), cam.height());
    let mut setup = Vec::with_capacity(w * h);
    let mut material_id = Vec::with_capacity(w * h);
    for j in 0..h {
        for i in 0..w {
            let (px, id) = surface_pixel(cam, target, i as f64 + 0.5, j as f64 + 0.5)?;
            material_id.push(id.map_or(u16::MAX, |i| i as u16));
            setup.push(px);
        }
    }
    Ok((setup, material_id))
}

/// Light scale: a ρ_d = 1 point in the image centre reads `exposure` at t_d.
pub(super) fn light_scale(s: &SimSettings, cam: &Camera) -> f64 {
    let (w, h) = (cam.width(), cam.height());
    let centre = cam.point_on_plane(0.5 * w as f64, 0.5 * h as f64, 0.0).unwrap();
    let (d0, _) = radiance(
        &centre,
        &Vec3::y(),
        &cam.dir_to_camera(&centre),
        0.1,
        &tube_pose(&s.rig, 0.0, centre.z),
        &s.strata,
    );
    s.exposure / d0
}

/// One frame of a pass: which, the tube's pose, and the light's scale.
pub(super) struct Frame {
    /// Pass index and frame index (they seed the frame's noise).
    pub(super) pass: usize,
    pub(super) k: usize,
    pub(super) beta_rad: f64,
    pub(super) pose: TubePose,
    /// [`light_scale`].
    pub(super) scale: f64,
}

impl Frame {
    /// The frame's values, RGB interleaved, row-major: `lobes(idx, si, px)` gives the (D, S_α)
    /// of sample `si` (`px`, of pixel `idx`), to which the material and the exposure are
    /// applied, the radiance averaged over the pixel's samples, the laser line (over its own
    /// footprint, `simulate::laser`) added, then the noise
    /// (drawn in pixel order) and the encoding (linear for EXR).
    pub(super) fn values<S: Shading>(
        &self,
        s: &SimSettings,
        shading: &S,
        prepared: &S::Pass,
        samples: Samples,
        lobes: impl Fn(usize, usize, &SurfacePixel) -> (f64, f64),
    ) -> Vec<f32> {
        let mut v = self.bracket_values(s, shading, prepared, samples, &[1.0], lobes);
        v.pop().unwrap_or_default()
    }

    /// [`Frame::values`] at each of the exposure `times` (relative to `s.exposure`): the same
    /// radiance times each, each exposure with noise of its own (exposure 0's that of
    /// [`Frame::values`]), clipped at 1 by the encoding.
    pub(super) fn bracket_values<S: Shading>(
        &self,
        s: &SimSettings,
        shading: &S,
        prepared: &S::Pass,
        samples: Samples,
        times: &[f64],
        lobes: impl Fn(usize, usize, &SurfacePixel) -> (f64, f64),
    ) -> Vec<Vec<f32>> {
        let nrm = across_dir(self.beta_rad);
        let mut noise: Vec<S::Noise> = (0..times.len() as u64)
            .map(|e| shading.noise(s.seed ^ e.wrapping_mul(0xD1B5_4A32_D192_ED03), self.pass, self.k))
            .collect();
        let mut values = vec![vec![0f32; samples.pixels() * 3]; times.len()];
        let sheet = LaserSheet::behind(&self.pose, nrm, s.rig.laser_offset_mm, s.laser_sigma_mm, s.laser_gain);
        for idx in 0..samples.pixels() {
            let mut radiance = samples.mean(idx, |si, px| {
                let (dg, sg) = lobes(idx, si, px);
                let mut rgb = [0.0; 3];
                for (c, r) in rgb.iter_mut().enumerate() {
                    let tex = shading.texture(idx, c);
                    *r = self.scale * (px.mat.rho_d[c] * tex * dg + px.mat.rho_s[c] * sg);
                }
                rgb
            });
            if s.laser {
                // Over the laser's own footprint of the pixel (`simulate::laser`).
                radiance[0] += samples.laser(idx, &sheet);
            }
            for (c, &radiance) in radiance.iter().enumerate() {
                for (e, &t) in times.iter().enumerate() {
                    let mut v = radiance * t;
                    if s.noise_rel > 0.0 || s.read_noise > 0.0 {
                        let sd = ((s.noise_rel * v).powi(2) + s.read_noise.powi(2)).sqrt();
                        v += sd * shading.deviate(&mut noise[e]);
                    }
                    let v = v.max(0.0);
                    values[e][3 * idx + c] = if s.format == FrameFormat::Exr {
                        v as f32
                    } else {
                        shading.encode(prepared, &s.response, v)
                    };
                }
            }
        }
        values
    }
}

/// §8: the light box lit behind the object, then alone, encoded as the frames are (linear for
/// EXR); its brightness falls off a little towards its edges, which the division removes. Both
/// are averaged over each pixel's samples before the noise.
pub(super) fn backlit_and_lightbox(s: &SimSettings, samples: Samples) -> (Vec<f32>, Vec<f32>) {
    let mut rng = rand::rngs::StdRng::seed_from_u64(s.seed ^ 0xB0C5);
    let unit = Normal::new(0.0, 1.0).unwrap();
    let n = samples.pixels() * 3;
    let (mut back, mut empty) = (vec![0f32; n], vec![0f32; n]);
    for idx in 0..samples.pixels() {
        // Per sample: the backlit value of each channel, then the empty box's level.
        let seen = samples.mean(idx, |_, px| {
            let level = s.lightbox_level * (1.0 - 0.15 * ((px.p.x / 120.0).powi(2) + (px.p.z / 100.0).powi(2)));
            [level * px.trans[0], level * px.trans[1], level * px.trans[2], level]
        });
        for c in 0..3 {
            let mut pair = [seen[c], seen[3]];
            for v in pair.iter_mut() {
                if s.noise_rel > 0.0 || s.read_noise > 0.0 {
                    let sd = ((s.noise_rel * *v).powi(2) + s.read_noise.powi(2)).sqrt();
                    *v += sd * unit.sample(&mut rng);
                }
                *v = v.max(0.0);
                if s.format != FrameFormat::Exr {
                    *v = s.response.to_encoded(*v);
                }
            }
            back[3 * idx + c] = pair[0] as f32;
            empty[3 * idx + c] = pair[1] as f32;
        }
    }
    (back, empty)
}

/// The largest rectangle of columns (inset by one pixel) lying wholly on material `id`.
pub(super) fn strip_region(ids: &[u16], w: usize, h: usize, id: u16) -> Option<PixelRect> {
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
    // Keep only columns that are on the material over all rows y0..=y1.
    let cols: Vec<usize> = (x0..=x1).filter(|&i| (y0..=y1).all(|j| on(i, j))).collect();
    let (c0, c1) = (*cols.first()?, *cols.last()?);
    Some(PixelRect {
        x0: c0 as u32,
        y0: y0 as u32,
        width: (c1 - c0 + 1) as u32,
        height: (y1 - y0 + 1) as u32,
    })
}
