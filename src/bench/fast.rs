//! The benchmark's shading of the virtual apparatus (issue 6: a full-resolution capture generated
//! in minutes): the lobes come from the fitter's own reflectance tables (§6.1) at the pixel's
//! nearest anchor instead of from the tube integrator, the noise is uniform rather than Gaussian
//! (of the same deviation), the encoding goes through a table, and the albedo carries a fixed
//! texture so that the JPEGs have a real camera's entropy (≈ 3 MB a frame at 3072×2048, q95) and
//! decode as slowly. The frames are then not an independent test of the fit — `lls bench`
//! measures speed and memory, not accuracy — so nothing that checks estimates against truth uses
//! this path; it lives here, not in `simulate`, so that the simulator never calls `tables`.

use crate::capture::{Camera, LightRig, Pass, Response};
use crate::fit::accumulate::Timing;
use crate::registration::register_point;
use crate::simulate::shading::{PassView, Shading, SurfacePixel};
use crate::simulate::tube::{Strata, TubePose};
use crate::tables::{TableSet, TableSettings};
use crate::{LlsError, Result, Vec3};
use rayon::prelude::*;

/// Per-pixel table lookups for one pass.
pub struct FastLobes {
    tables: TableSet,
    /// Per pixel: timing, nearest anchor, α row and weight.
    pixels: Vec<(Timing, u16, u16, f32)>,
}

impl FastLobes {
    /// `points` gives each pixel's surface point and roughness, row-major.
    pub fn new(
        camera: &Camera,
        rig: &LightRig,
        pass: &Pass,
        points: impl Iterator<Item = (Vec3, f64)>,
    ) -> Result<Self> {
        let settings = TableSettings::default();
        let tables = TableSet::render(camera, rig, pass, &[0.0], &settings)
            .ok_or_else(|| LlsError::setting("camera", "the view does not see the light's reflection".to_string()))?;
        let w = camera.width();
        let pts: Vec<(Vec3, f64)> = points.collect();
        let pixels = pts
            .par_iter()
            .enumerate()
            .map(|(k, &(p, alpha))| {
                let (u, v) = ((k % w) as f64 + 0.5, (k / w) as f64 + 0.5);
                let timing = register_point(camera, rig, pass, p, Vec3::y()).map_or(
                    Timing {
                        t_d: f32::NAN,
                        delta: 1.0,
                    },
                    |g| Timing::of(&g),
                );
                let corners = tables.corners(u, v, 0.0);
                let nearest = corners.iter().max_by(|a, b| a.1.total_cmp(&b.1)).map_or(0, |c| c.0);
                let ai = crate::tables::table::alpha_index(&settings.alphas, alpha);
                let k0 = (ai as usize).min(settings.alphas.len() - 2);
                (timing, nearest as u16, k0 as u16, (ai - k0 as f64) as f32)
            })
            .collect();
        Ok(Self { tables, pixels })
    }

    /// (D, S_α) of pixel `idx` at frame `f`, for ρ = 1 (0 outside the tables' τ range).
    #[inline]
    pub fn lobes(&self, idx: usize, f: usize) -> (f64, f64) {
        let (t, a, k, fa) = self.pixels[idx];
        if !t.t_d.is_finite() {
            return (0.0, 0.0);
        }
        let tau = t.tau(f) as f64;
        let an = &self.tables.anchors[a as usize];
        let s = &self.tables.settings;
        let fa = fa as f64;
        let sp = (1.0 - fa) * an.specular_at(s, k as usize, tau) + fa * an.specular_at(s, k as usize + 1, tau);
        (an.diffuse_at(s, tau), sp)
    }
}

/// Linear value → encoded value through a table (16384 entries over [0, 1]; the finest 8-bit
/// code step of sRGB is 13× coarser).
pub struct EncodeTable {
    table: Vec<f32>,
}

impl EncodeTable {
    const N: usize = 16384;
    /// The table of `response`.
    pub fn new(response: &Response) -> Self {
        Self {
            table: (0..Self::N)
                .map(|i| response.to_encoded(i as f64 / (Self::N - 1) as f64) as f32)
                .collect(),
        }
    }
    /// Linear `v` → encoded (clamped to [0, 1], rounded down to the table's step).
    #[inline]
    pub fn encode(&self, v: f64) -> f32 {
        let x = (v.clamp(0.0, 1.0) * (Self::N - 1) as f64) as usize;
        self.table[x.min(Self::N - 1)]
    }
}

/// A fixed texture value in [−1, 1] for pixel `idx`, channel `c` (a hash: the same every frame).
#[inline]
pub fn texture(idx: usize, c: usize) -> f64 {
    let mut r = XorShift::new((idx as u64) << 2 | c as u64);
    r.unit() / 3f64.sqrt()
}

/// A xorshift64* generator for the benchmark's noise (hand-written: three lines, and the noise
/// only has to cost little, not to be of simulation quality).
pub struct XorShift(u64);

impl XorShift {
    /// A generator seeded by `seed` (any value).
    pub fn new(seed: u64) -> Self {
        Self(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }
    /// Uniform on [−√3, √3]: zero mean, unit variance.
    #[inline]
    pub fn unit(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let u = (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64;
        (2.0 * u - 1.0) * 3f64.sqrt()
    }
}

/// [`Shading`] for `lls bench`: [`FastLobes`], [`XorShift`] noise, an [`EncodeTable`] and a
/// [`texture`] of relative amplitude `texture` on the diffuse albedo.
pub struct FastShading {
    /// Relative amplitude of the fixed per-pixel albedo texture (uniform, white).
    pub texture: f64,
}

impl Shading for FastShading {
    type Pass = (FastLobes, EncodeTable);
    type Noise = XorShift;

    fn prepare(&self, v: &PassView) -> Result<Self::Pass> {
        let lobes = FastLobes::new(v.camera, v.rig, v.pass, v.pixels.iter().map(|px| (px.p, px.mat.alpha)))?;
        Ok((lobes, EncodeTable::new(v.response)))
    }

    fn noise(&self, seed: u64, pass_index: usize, frame: usize) -> XorShift {
        XorShift::new(seed ^ ((pass_index as u64) << 40) ^ frame as u64)
    }

    #[inline]
    fn lobes(
        &self,
        pass: &Self::Pass,
        _: &SurfacePixel,
        idx: usize,
        frame: usize,
        _: &TubePose,
        _: &Strata,
    ) -> (f64, f64) {
        pass.0.lobes(idx, frame)
    }

    #[inline]
    fn texture(&self, idx: usize, c: usize) -> f64 {
        1.0 + self.texture * texture(idx, c)
    }

    #[inline]
    fn deviate(&self, noise: &mut XorShift) -> f64 {
        noise.unit()
    }

    #[inline]
    fn encode(&self, pass: &Self::Pass, _: &Response, v: f64) -> f32 {
        pass.1.encode(v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cheap_noise_has_unit_variance() {
        let mut r = XorShift::new(7);
        let v: Vec<f64> = (0..100_000).map(|_| r.unit()).collect();
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / v.len() as f64;
        assert!(mean.abs() < 0.01 && (var - 1.0).abs() < 0.01, "{mean} {var}");
    }

    #[test]
    fn encode_table_follows_the_response() {
        let t = EncodeTable::new(&Response::Srgb);
        for v in [0.0, 0.001, 0.01, 0.2, 0.5, 0.99, 1.0] {
            let want = Response::Srgb.to_encoded(v) as f32;
            assert!(
                (t.encode(v) - want).abs() < 0.5 / 255.0,
                "{v}: {} vs {want}",
                t.encode(v)
            );
        }
    }
}
