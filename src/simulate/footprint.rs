//! The simulated camera's pixel footprint: a real sensor integrates the radiance over each
//! pixel's area, so a material edge or a height step crossing a pixel reaches it as a blend (the
//! paper's camera, §3, is such a sensor; eq. 1 is the radiance of one surface point).
//! [`SimSettings::pixel_samples`](super::SimSettings::pixel_samples) = n sees each pixel through
//! n × n stratified positions ([`sub_pixel_offsets`]: one in each cell of an n × n grid), each with its
//! own surface point, normal, view direction, material and translucency, found as the pixel
//! centre's are ([`surface_pixel`](super::view::surface_pixel)); the frames average their
//! radiance — lobes and backlight alike — before the noise and the encoding. The laser line has
//! a footprint of its own, whatever n ([`super::laser`], `SimSettings::laser_samples`).
//!
//! n = 1 is the pixel's centre alone (but for the laser), bit for bit the frames of a simulator
//! without a footprint.
//! The cost of a frame grows as n². Deviations: a box filter over the pixel (no lens blur, no
//! fill factor); the truth maps stay each pixel's centre ([`super::Simulated::truth`]).

use super::laser::{LaserFootprint, LaserSheet};
use super::shading::SurfacePixel;
use super::target::Target;
use super::view::surface_pixel;
use crate::capture::Camera;
use crate::Result;
use rayon::prelude::*;

/// The largest n of n × n samples per pixel.
pub const MAX_PIXEL_SAMPLES: usize = 8;

/// The sub-pixel positions of n × n samples, as offsets from the pixel's corner in pixels:
/// sample (a, b), a, b in 0..n, lies in cell (a, b) of an n × n grid, at
/// ((a + (b + ½) / n) / n, (b + (a + ½) / n) / n) — the multi-jittered pattern of Chiu, Shirley
/// and Wang (1994) without the jitter: one sample per cell and also one per each of the n²
/// sub-columns and sub-rows, so an edge along a pixel row or column is resolved to 1/n² of the
/// pixel, not 1/n (n = 1: the centre, (½, ½)).
pub fn sub_pixel_offsets(n: usize) -> Vec<(f64, f64)> {
    let n = n.max(1);
    let nf = n as f64;
    let at = |a: usize, b: usize| (a as f64 + (b as f64 + 0.5) / nf) / nf;
    (0..n * n)
        .map(|k| {
            let (a, b) = (k % n, k / n);
            (at(a, b), at(b, a))
        })
        .collect()
}

/// Every pixel's samples: none of its own for n = 1 (the pixel centres are the samples), else
/// n² per pixel, pixel-major (pixel `idx`'s are `idx·n² .. (idx+1)·n²`); and, with the laser,
/// the laser's own footprint ([`super::laser`]).
pub(super) struct Footprint {
    samples: Option<Vec<SurfacePixel>>,
    per_pixel: usize,
    laser: Option<LaserFootprint>,
}

impl Footprint {
    /// The footprints of every pixel of `cam` on `target`, `n` × `n` samples each, and the
    /// laser's, `laser` × `laser` samples each, where the frames show the line (Some).
    pub(super) fn of(cam: &Camera, target: &dyn Target, n: usize, laser: Option<usize>) -> Result<Self> {
        let laser = laser.map(|m| LaserFootprint::of(cam, target, m)).transpose()?;
        if n <= 1 {
            return Ok(Self {
                samples: None,
                per_pixel: 1,
                laser,
            });
        }
        let offsets = sub_pixel_offsets(n);
        let w = cam.width();
        let samples = (0..cam.width() * cam.height() * offsets.len())
            .into_par_iter()
            .map(|k| {
                let (idx, (du, dv)) = (k / offsets.len(), offsets[k % offsets.len()]);
                let (i, j) = ((idx % w) as f64, (idx / w) as f64);
                surface_pixel(cam, target, i + du, j + dv).map(|(px, _)| px)
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Self {
            samples: Some(samples),
            per_pixel: n * n,
            laser,
        })
    }

    /// Every pixel's samples: `centres` (the pixels' own, row-major) for n = 1.
    pub(super) fn samples<'a>(&'a self, centres: &'a [SurfacePixel]) -> Samples<'a> {
        Samples {
            all: self.samples.as_deref().unwrap_or(centres),
            per_pixel: self.per_pixel,
            laser: self.laser.as_ref(),
        }
    }
}

/// Every pixel's samples, pixel-major, `per_pixel` each.
#[derive(Clone, Copy)]
pub(super) struct Samples<'a> {
    /// Every sample; pixel `idx`'s are `idx·per_pixel .. (idx+1)·per_pixel`.
    pub(super) all: &'a [SurfacePixel],
    /// Samples per pixel (n²).
    pub(super) per_pixel: usize,
    /// The laser's footprint (None: no laser in the frames).
    laser: Option<&'a LaserFootprint>,
}

impl<'a> Samples<'a> {
    /// Pixel `idx`'s red laser radiance under `sheet`, integrated over its laser footprint (0
    /// without a laser).
    pub(super) fn laser(&self, idx: usize, sheet: &LaserSheet) -> f64 {
        self.laser.map_or(0.0, |l| l.radiance(idx, sheet))
    }

    /// The number of pixels.
    pub(super) fn pixels(&self) -> usize {
        self.all.len() / self.per_pixel
    }

    /// Pixel `idx`'s samples, with the index in [`Samples::all`] of the first.
    pub(super) fn of(&self, idx: usize) -> (usize, &'a [SurfacePixel]) {
        let first = idx * self.per_pixel;
        (first, &self.all[first..first + self.per_pixel])
    }

    /// The mean over pixel `idx`'s samples of `f(sample)` (for one sample, `f` of it exactly).
    pub(super) fn mean<const N: usize>(
        &self,
        idx: usize,
        mut f: impl FnMut(usize, &SurfacePixel) -> [f64; N],
    ) -> [f64; N] {
        let (first, own) = self.of(idx);
        let mut sum = f(first, &own[0]);
        for (j, px) in own.iter().enumerate().skip(1) {
            let v = f(first + j, px);
            for (a, b) in sum.iter_mut().zip(v) {
                *a += b;
            }
        }
        // x / 1 is x exactly: one sample per pixel gives the centre's values bit for bit.
        sum.map(|a| a / own.len() as f64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::capture::light::across_dir;
    use crate::simulate::frame::FrameRenderer;
    use crate::simulate::shading::{Shading, TubeShading};
    use crate::simulate::sweep::tube_pose;
    use crate::simulate::tube::radiance;
    use crate::simulate::view::{light_scale, view_pixels};
    use crate::simulate::{SimSettings, TestCard};

    /// Frame `k`'s values as the simulator made them before it had a footprint: each pixel's
    /// centre alone (lobes, material, noise in pixel order, 16-bit linear encoding), the laser
    /// over its own footprint (`simulate::laser`, whatever the lobes' footprint).
    fn centre_only(s: &SimSettings, beta_deg: f64, k: usize, z_mm: f64) -> Vec<f32> {
        let cam = s.camera();
        let (setup, _) = view_pixels(&cam, &TestCard::default()).unwrap();
        let laser_footprint = LaserFootprint::of(&cam, &TestCard::default(), s.laser_samples).unwrap();
        let (beta, scale) = (beta_deg.to_radians(), light_scale(s, &cam));
        let pose = tube_pose(&s.rig, beta, z_mm);
        let sheet = LaserSheet::behind(
            &pose,
            across_dir(beta),
            s.rig.laser_offset_mm,
            s.laser_sigma_mm,
            s.laser_gain,
        );
        let mut noise = TubeShading.noise(s.seed, 0, k);
        let mut out = Vec::new();
        for (idx, px) in setup.iter().enumerate() {
            let (dg, sg) = radiance(&px.p, &px.n, &px.wo, px.mat.alpha, &pose, &px.mat.strata(&s.strata));
            let laser = laser_footprint.radiance(idx, &sheet);
            for c in 0..3 {
                let mut v = scale * (px.mat.rho_d[c] * dg + px.mat.rho_s[c] * sg);
                if c == 0 {
                    v += laser;
                }
                let sd = ((s.noise_rel * v).powi(2) + s.read_noise.powi(2)).sqrt();
                v = (v + sd * TubeShading.deviate(&mut noise)).max(0.0);
                out.push(TubeShading.encode(&(), &s.response, v));
            }
        }
        out
    }

    #[test]
    fn one_sample_is_the_centre_bit_for_bit() {
        let s = SimSettings {
            width: 40,
            height: 30,
            laser: true,
            noise_rel: 0.01,
            read_noise: 0.001,
            ..SimSettings::default()
        };
        assert_eq!(s.pixel_samples, 1, "the default footprint is the centre");
        let r = FrameRenderer::new(&TestCard::default(), &s).unwrap();
        let (start, count) = r.sweep(0.0);
        for k in [count / 3, count / 2] {
            let z = start + k as f64 * s.step_mm;
            let (got, want) = (r.pass_frame(0, 0.0, k, z), centre_only(&s, 0.0, k, z));
            assert!(
                got.iter().zip(&want).all(|(a, b)| a.to_bits() == b.to_bits()),
                "frame {k}"
            );
        }
        // More samples blend the edges: the same frame differs, within the values' range.
        let s3 = SimSettings { pixel_samples: 3, ..s };
        let r3 = FrameRenderer::new(&TestCard::default(), &s3).unwrap();
        let (start, count) = r3.sweep(0.0);
        let z = start + (count / 2) as f64 * s3.step_mm;
        let (one, three) = (r.pass_frame(0, 0.0, count / 2, z), r3.pass_frame(0, 0.0, count / 2, z));
        assert!(one.iter().zip(&three).any(|(a, b)| a != b));
        for bad in [0, MAX_PIXEL_SAMPLES + 1] {
            let e = SimSettings {
                pixel_samples: bad,
                ..s3.clone()
            }
            .validate()
            .unwrap_err();
            assert!(e.to_string().contains("pixel-samples"), "{e}");
        }
    }

    #[test]
    fn offsets_are_stratified_over_the_pixel() {
        assert_eq!(sub_pixel_offsets(1), vec![(0.5, 0.5)]);
        for n in 2..=MAX_PIXEL_SAMPLES {
            let o = sub_pixel_offsets(n);
            assert_eq!(o.len(), n * n);
            // One sample in each of the n × n cells, and their mean is the centre.
            for (k, &(du, dv)) in o.iter().enumerate() {
                assert_eq!(((du * n as f64) as usize, (dv * n as f64) as usize), (k % n, k / n));
            }
            // One in each of the n² sub-columns and sub-rows too.
            let mut cols: Vec<usize> = o.iter().map(|q| (q.0 * (n * n) as f64) as usize).collect();
            let mut rows: Vec<usize> = o.iter().map(|q| (q.1 * (n * n) as f64) as usize).collect();
            cols.sort_unstable();
            rows.sort_unstable();
            assert_eq!(cols, (0..n * n).collect::<Vec<_>>());
            assert_eq!(rows, (0..n * n).collect::<Vec<_>>());
            let mean = o.iter().fold((0.0, 0.0), |m, q| (m.0 + q.0, m.1 + q.1));
            assert!((mean.0 / (n * n) as f64 - 0.5).abs() < 1e-12 && (mean.1 / (n * n) as f64 - 0.5).abs() < 1e-12);
        }
    }
}
