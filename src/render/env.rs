//! Environment lighting (paper §9: the multipass renderer that lights the maps with a captured
//! omnidirectional environment, translucency included), noise-free.
//!
//! **Environment map**: equirectangular, linear RGB radiance (any units; `--env-scale`
//! multiplies it). Direction ↔ texture: θ = acos(d_y) from the zenith (world +y), row v = θ/π
//! (row 0 at the zenith), φ = atan2(d_x, −d_z), column u = φ/2π + ½ (the centre column looks
//! towards world −z, away from the capture camera). Read from Radiance RGBE `.hdr` or OpenEXR.
//! [`EnvMap::builtin_sky`] is a procedural sky (blue gradient, a sun of 3° at 40° elevation,
//! a dim brown ground) for when no file is given.
//!
//! **Prefiltering** ([`Prefiltered::new`]):
//! - *Irradiance* E(n̂) = ∫ L(ω) max(0, n̂·ω) dω on a 64×32 grid of normals, by brute-force
//!   summation over the environment box-filtered (solid-angle weighted) to at most 128 columns,
//!   each sum normalised by π / Σ max(0, n̂·ω) Ω so a constant environment gives exactly π·L;
//!   looked up bilinearly.
//! - A solid-angle-weighted 2×2 *mip pyramid* for the specular lobe.
//!
//! **Shading** of one surface point with normal n̂ and view ω_o (all linear radiance):
//! - diffuse: ρ_d · E(n̂) / π;
//! - transmitted (paper §8, light from behind diffused through the object):
//!   ρ_trans · E(−n̂) / π, E(−n̂) the irradiance from the lower hemisphere;
//! - specular: ρ_s · (1/N) Σ_k L(ω_i,k) · w_k, *filtered importance sampling* (Křivánek &
//!   Colbert 2008) of the Ward lobe: N = [`SPECULAR_SAMPLES`] = 64 half vectors from the fixed
//!   Hammersley sequence u1 = (k + ½)/N, u2 = radical inverse of k (the same for every pixel,
//!   so there is no noise), tan²δ = −α² ln u1, φ = 2π u2, ω_i the reflection of ω_o about ĥ,
//!   weight w = (ĥ·ω_o) cos³δ √(cos θ_i / cos θ_o) (= f_r cos θ_i / pdf for Ward's lobe), and
//!   each sample reading the mip level whose texel solid angle matches the sample's
//!   1/(N·pdf) (plus one level), trilinearly.
//!
//! Limitations: no shadowing or occlusion of the environment by the object itself, no
//! interreflection; for a viewer behind the surface only transmission is seen.

use super::vec3f::{add, dot, frame, scale, V3};
use super::view::Surface;
use crate::{LlsError, Result};
use std::f32::consts::PI;
use std::path::Path;

/// Half-vector samples per pixel for the specular lobe.
pub const SPECULAR_SAMPLES: usize = 64;
/// Size of the irradiance map (normals on an equirectangular grid).
pub const IRRADIANCE_SIZE: (usize, usize) = (64, 32);
/// Widest environment level the irradiance sums read.
pub const IRRADIANCE_SOURCE_WIDTH: usize = 128;

/// An equirectangular radiance map.
#[derive(Clone, Debug, PartialEq)]
pub struct EnvMap {
    /// Width in texels (longitude).
    pub width: usize,
    /// Height in texels (latitude, zenith to nadir).
    pub height: usize,
    /// Linear RGB radiance, row-major, row 0 at the zenith.
    pub texels: Vec<V3>,
}

/// Unit direction of texture coordinates (u, v) ∈ [0, 1]².
pub fn dir_of(u: f32, v: f32) -> V3 {
    let (theta, phi) = (v * PI, (u - 0.5) * 2.0 * PI);
    [theta.sin() * phi.sin(), theta.cos(), -theta.sin() * phi.cos()]
}

/// Texture coordinates (u, v) of a unit direction.
pub fn uv_of(d: V3) -> (f32, f32) {
    let v = d[1].clamp(-1.0, 1.0).acos() / PI;
    let u = d[0].atan2(-d[2]) / (2.0 * PI) + 0.5;
    (u, v)
}

impl EnvMap {
    /// A map of `width` × `height` texels with radiance `f(direction of the texel centre)`.
    pub fn from_fn(width: usize, height: usize, f: impl Fn(V3) -> V3) -> Self {
        let mut texels = Vec::with_capacity(width * height);
        for j in 0..height {
            for i in 0..width {
                texels.push(f(dir_of(
                    (i as f32 + 0.5) / width as f32,
                    (j as f32 + 0.5) / height as f32,
                )));
            }
        }
        Self { width, height, texels }
    }

    /// The built-in procedural sky (see the module docs); its irradiance on an upward surface is
    /// about 3 (sky ≈ 1, sun ≈ 2).
    pub fn builtin_sky() -> Self {
        let sun = super::vec3f::normalize([0.45, 0.64, -0.62]);
        let sigma = 3f32.to_radians();
        let sun_e = [2.6, 2.4, 2.1];
        Self::from_fn(512, 256, |d| {
            if d[1] < 0.0 {
                return [0.09, 0.07, 0.05];
            }
            let t = d[1].powf(0.5);
            let sky = [0.75 - 0.5 * t, 0.85 - 0.35 * t, 1.0 - 0.1 * t];
            let ang = dot(d, sun).clamp(-1.0, 1.0).acos();
            let g = (-(ang * ang) / (2.0 * sigma * sigma)).exp() / (2.0 * PI * sigma * sigma);
            [
                sky[0] * 0.32 + sun_e[0] * g,
                sky[1] * 0.32 + sun_e[1] * g,
                sky[2] * 0.32 + sun_e[2] * g,
            ]
        })
    }

    /// Reads an equirectangular `.hdr` (Radiance RGBE) or `.exr` file. Negative values are set
    /// to 0; a non-finite value is an error naming the texel.
    pub fn load(path: &Path) -> Result<Self> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .unwrap_or("")
            .to_ascii_lowercase();
        if ext != "hdr" && ext != "exr" {
            return Err(LlsError::setting(
                "env",
                format!("{}: expected a .hdr or .exr file, `sky` or `builtin`", path.display()),
            ));
        }
        let err = |problem: String| LlsError::Image {
            file: path.to_path_buf(),
            problem,
        };
        let reader = image::ImageReader::open(path).map_err(|e| LlsError::io(path, e))?;
        let img = reader
            .with_guessed_format()
            .map_err(|e| LlsError::io(path, e))?
            .decode()
            .map_err(|e| err(format!("cannot decode environment map: {e}")))?
            .into_rgb32f();
        let (width, height) = (img.width() as usize, img.height() as usize);
        if width < 4 || height < 2 {
            return Err(err(format!("environment map is {width}×{height}; need at least 4×2")));
        }
        let mut texels = Vec::with_capacity(width * height);
        for (k, p) in img.pixels().enumerate() {
            if p.0.iter().any(|v| !v.is_finite()) {
                return Err(err(format!("texel ({}, {}) is not finite", k % width, k / width)));
            }
            texels.push(p.0.map(|v| v.max(0.0)));
        }
        Ok(Self { width, height, texels })
    }

    /// Solid angle of a texel in row `j`, sr.
    fn texel_solid_angle(&self, j: usize) -> f32 {
        let (h, w) = (self.height as f32, self.width as f32);
        let (t0, t1) = (j as f32 / h * PI, (j + 1) as f32 / h * PI);
        2.0 * PI / w * (t0.cos() - t1.cos())
    }

    /// Half the resolution, each texel the solid-angle-weighted mean of its (up to) 2×2 sources.
    fn downsample(&self) -> Self {
        let (w, h) = ((self.width / 2).max(1), (self.height / 2).max(1));
        let mut texels = vec![[0.0; 3]; w * h];
        for j in 0..h {
            for i in 0..w {
                let mut sum = [0.0f32; 3];
                let mut wsum = 0.0;
                for sj in [2 * j, 2 * j + 1] {
                    let sj = sj.min(self.height - 1);
                    let om = self.texel_solid_angle(sj);
                    for si in [2 * i, 2 * i + 1] {
                        let si = si.min(self.width - 1);
                        sum = add(sum, scale(self.texels[sj * self.width + si], om));
                        wsum += om;
                    }
                }
                texels[j * w + i] = scale(sum, 1.0 / wsum.max(1e-30));
            }
        }
        Self {
            width: w,
            height: h,
            texels,
        }
    }

    /// Bilinear radiance at direction `d` (wrapping in u, clamped in v).
    pub fn lookup(&self, d: V3) -> V3 {
        let (u, v) = uv_of(d);
        let x = u * self.width as f32 - 0.5;
        let y = (v * self.height as f32 - 0.5).clamp(0.0, (self.height - 1) as f32);
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let w = self.width as i64;
        let xi0 = (x0 as i64).rem_euclid(w) as usize;
        let xi1 = (x0 as i64 + 1).rem_euclid(w) as usize;
        let yi0 = y0 as usize;
        let yi1 = (yi0 + 1).min(self.height - 1);
        let t = |i: usize, j: usize| self.texels[j * self.width + i];
        let top = add(scale(t(xi0, yi0), 1.0 - fx), scale(t(xi1, yi0), fx));
        let bottom = add(scale(t(xi0, yi1), 1.0 - fx), scale(t(xi1, yi1), fx));
        add(scale(top, 1.0 - fy), scale(bottom, fy))
    }
}

/// An environment prepared for noise-free shading (see the module docs).
#[derive(Clone, Debug)]
pub struct Prefiltered {
    /// Level 0 is the environment (× scale), each next level half the size.
    pub mips: Vec<EnvMap>,
    /// E(n̂) on an equirectangular grid of normals.
    pub irradiance: EnvMap,
    /// (√(−ln u1), cos φ, sin φ, u1) per specular sample.
    samples: Vec<[f32; 4]>,
}

fn radical_inverse_2(mut k: u32) -> f32 {
    k = k.reverse_bits();
    (k as f64 / 4_294_967_296.0) as f32
}

impl Prefiltered {
    /// Prefilters `env` × `scale`.
    pub fn new(env: &EnvMap, scale_by: f32) -> Self {
        let base = EnvMap {
            width: env.width,
            height: env.height,
            texels: env.texels.iter().map(|&t| scale(t, scale_by)).collect(),
        };
        let mut mips = vec![base];
        while mips.last().is_some_and(|m| m.width > 4 && m.height > 2) {
            let next = mips[mips.len() - 1].downsample();
            mips.push(next);
        }
        let src = mips
            .iter()
            .find(|m| m.width <= IRRADIANCE_SOURCE_WIDTH)
            .unwrap_or(&mips[mips.len() - 1]);
        let dirs: Vec<(V3, f32, V3)> = (0..src.width * src.height)
            .map(|k| {
                let (i, j) = (k % src.width, k / src.width);
                let d = dir_of(
                    (i as f32 + 0.5) / src.width as f32,
                    (j as f32 + 0.5) / src.height as f32,
                );
                (d, src.texel_solid_angle(j), src.texels[k])
            })
            .collect();
        let (iw, ih) = IRRADIANCE_SIZE;
        let irradiance = EnvMap::from_fn(iw, ih, |n| {
            let (mut e, mut wsum) = ([0.0f64; 3], 0.0f64);
            for &(d, om, l) in &dirs {
                let c = dot(n, d);
                if c > 0.0 {
                    let w = (c * om) as f64;
                    wsum += w;
                    for ch in 0..3 {
                        e[ch] += w * l[ch] as f64;
                    }
                }
            }
            let norm = if wsum > 0.0 { std::f64::consts::PI / wsum } else { 0.0 };
            e.map(|x| (x * norm) as f32)
        });
        let n = SPECULAR_SAMPLES;
        let samples = (0..n)
            .map(|k| {
                let u1 = (k as f32 + 0.5) / n as f32;
                let phi = 2.0 * PI * radical_inverse_2(k as u32);
                [(-u1.ln()).sqrt(), phi.cos(), phi.sin(), u1]
            })
            .collect();
        Self {
            mips,
            irradiance,
            samples,
        }
    }

    /// Irradiance E(n̂) on a surface with unit normal `n`.
    pub fn irradiance_at(&self, n: V3) -> V3 {
        self.irradiance.lookup(n)
    }

    /// Radiance towards `d`, prefiltered at fractional mip level `lod`.
    fn radiance(&self, d: V3, lod: f32) -> V3 {
        let last = (self.mips.len() - 1) as f32;
        let lod = lod.clamp(0.0, last);
        let l0 = lod.floor();
        let f = lod - l0;
        let a = self.mips[l0 as usize].lookup(d);
        if f <= 0.0 {
            return a;
        }
        let b = self.mips[(l0 as usize + 1).min(self.mips.len() - 1)].lookup(d);
        add(scale(a, 1.0 - f), scale(b, f))
    }

    /// (1/N) Σ L(ω_i) w for `model`'s lobe (ρ_s = 1) at normal `n`, view `wo`: ĥ importance
    /// sampled from the model's distribution of normals (Ward's and Beckmann's:
    /// tan δ = α √(−ln u); GGX's: tan δ = α √(u / (1 − u))), w = f_s cos θ_i / pdf(ω_i).
    pub fn specular(&self, n: V3, wo: V3, alpha: f32, model: crate::brdf::Model) -> V3 {
        let cos_o = dot(n, wo);
        if cos_o <= 0.0 {
            return [0.0; 3];
        }
        let a = alpha.max(crate::brdf::ALPHA_MIN as f32);
        let (t, b) = frame(n);
        let base = &self.mips[0];
        let texel_om = 2.0 * PI * PI / (base.width * base.height) as f32;
        let n_samples = self.samples.len() as f32;
        let mut acc = [0.0f32; 3];
        for s in &self.samples {
            let tan_d = match model {
                crate::brdf::Model::Ggx => a * (s[3] / (1.0 - s[3])).sqrt(),
                _ => a * s[0],
            };
            let cos_d = 1.0 / (1.0 + tan_d * tan_d).sqrt();
            let sin_d = tan_d * cos_d;
            let h = add(add(scale(t, sin_d * s[1]), scale(b, sin_d * s[2])), scale(n, cos_d));
            let hw = dot(h, wo);
            if hw <= 0.0 {
                continue;
            }
            let wi = [
                2.0 * hw * h[0] - wo[0],
                2.0 * hw * h[1] - wo[1],
                2.0 * hw * h[2] - wo[2],
            ];
            let cos_i = dot(n, wi);
            if cos_i <= 0.0 {
                continue;
            }
            let (w, pdf) = weight(model, s[3], a, cos_d, cos_i, cos_o, hw);
            let sin_t = (1.0 - wi[1] * wi[1]).max(0.0).sqrt().max(1.0 / base.height as f32);
            let lod = 0.5 * (1.0 / (n_samples * pdf) / (texel_om * sin_t)).log2() + 1.0;
            acc = add(acc, scale(self.radiance(wi, lod), w));
        }
        scale(acc, 1.0 / n_samples)
    }
}

/// The sample's weight f_s cos θ_i / pdf(ω_i) and pdf(ω_i) = D(ĥ) cos δ / (4 ĥ·ω_o) for
/// `model` (u: the sample's uniform variate, cos δ = n̂·ĥ).
#[inline]
fn weight(model: crate::brdf::Model, u: f32, a: f32, cos_d: f32, cos_i: f32, cos_o: f32, hw: f32) -> (f32, f32) {
    use crate::brdf::{beckmann::beckmann_g1, ggx::ggx_distribution, ggx::ggx_visibility, Model};
    let cos3 = cos_d * cos_d * cos_d;
    match model {
        // Ward: pdf = u / (π α² cos³δ · 4 ĥ·ω_o) (the exponential is u exactly).
        Model::Ward => (hw * cos3 * (cos_i / cos_o).sqrt(), u / (PI * a * a * cos3 * 4.0 * hw)),
        // Beckmann: the same pdf; f_s cos θ_i / pdf = G₁ G₁ ĥ·ω_o / (cos θ_o cos δ).
        Model::Beckmann => {
            let g = beckmann_g1(cos_i as f64, a as f64) * beckmann_g1(cos_o as f64, a as f64);
            (g as f32 * hw / (cos_o * cos_d), u / (PI * a * a * cos3 * 4.0 * hw))
        }
        // GGX: f_s cos θ_i / pdf = 4 V cos θ_i ĥ·ω_o / cos δ.
        Model::Ggx => {
            let v = ggx_visibility(cos_i as f64, cos_o as f64, a as f64) as f32;
            let d = ggx_distribution(cos_d as f64, a as f64) as f32;
            (4.0 * v * cos_i * hw / cos_d, d * cos_d / (4.0 * hw))
        }
    }
}

/// Radiance at output pixel `o` of `s` under the environment.
pub(crate) fn shade_env(env: &Prefiltered, s: &Surface, o: usize) -> V3 {
    let (n, wo) = (s.normal(o), s.to_viewer(o));
    let inv_pi = 1.0 / PI;
    let mut l = [0.0f32; 3];
    let front = dot(n, wo) > 0.0;
    if front {
        let e = env.irradiance_at(n);
        let rd = s.rho_d[o];
        for c in 0..3 {
            l[c] += rd[c] * e[c] * inv_pi;
        }
        let rs = s.rho_s[o];
        if rs.iter().any(|&v| v > 0.0) {
            let spec = env.specular(n, wo, s.alpha[o], s.model);
            for c in 0..3 {
                l[c] += rs[c] * spec[c];
            }
        }
        if let Some((rs2, a2)) = s
            .second
            .as_ref()
            .map(|v| v[o])
            .filter(|(r, _)| r.iter().any(|&x| x > 0.0))
        {
            let spec = env.specular(n, wo, a2, s.model);
            for c in 0..3 {
                l[c] += rs2[c] * spec[c];
            }
        }
    }
    if let Some(t) = &s.rho_trans {
        let back = if front { scale(n, -1.0) } else { n };
        let e = env.irradiance_at(back);
        for c in 0..3 {
            l[c] += t[o][c] * e[c] * inv_pi;
        }
    }
    l
}
