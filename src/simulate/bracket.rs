//! The virtual apparatus photographs an exposure bracket (paper §3: "We calibrated the response
//! curve of the D60 camera using a radiometric self-calibration similar to that in [Debevec and
//! Malik 1997]"), for `lls calibrate response` to be tested against the true curve.
//!
//! The scene is a smooth gradient target lit uniformly: linear radiance falls off exponentially
//! across the image (over `decades` decades) and varies gently down it, with a different scale per
//! channel. Each photograph multiplies it by its exposure time, adds photon-like and read noise,
//! clips at 1 and encodes to 8 bits through a **filmic** curve e = ((1 + a) x / (x + a))^γ (a
//! shoulder and a steep toe, unlike sRGB), whose inverse is known in closed form.

use crate::capture::Response;
use crate::{LlsError, Result};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

/// The simulated camera's true response: e = ((1 + a) x / (x + a))^γ, x linear in [0, 1].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FilmicCurve {
    /// The knee a of the rational part (smaller: a stronger shoulder).
    pub a: f64,
    /// The exponent γ.
    pub gamma: f64,
}

impl Default for FilmicCurve {
    fn default() -> Self {
        Self { a: 0.5, gamma: 0.75 }
    }
}

impl FilmicCurve {
    /// Linear → encoded, both in [0, 1].
    pub fn encode(&self, x: f64) -> f64 {
        let x = x.clamp(0.0, 1.0);
        ((1.0 + self.a) * x / (x + self.a)).powf(self.gamma)
    }
    /// Encoded → linear (the exact inverse).
    pub fn linear(&self, e: f64) -> f64 {
        let y = e.clamp(0.0, 1.0).powf(1.0 / self.gamma);
        self.a * y / (1.0 + self.a - y)
    }
    /// The curve as a `Response::Table` of `n` codes evenly spaced over [0, 1].
    pub fn table(&self, n: usize) -> Response {
        Response::Table((0..n).map(|i| self.linear(i as f64 / (n - 1) as f64)).collect())
    }
}

/// An exposure bracket of the gradient target.
#[derive(Clone, Debug)]
pub struct BracketSettings {
    /// Image width, pixels.
    pub width: usize,
    /// Image height, pixels.
    pub height: usize,
    /// Exposure times, seconds.
    pub times_s: Vec<f64>,
    /// Linear value (at 1 s) of the brightest point.
    pub peak: f64,
    /// Decades of linear value the gradient spans below the peak.
    pub decades: f64,
    /// The camera's true response the photographs are encoded through.
    pub curve: FilmicCurve,
    /// Photon-like noise, a fraction of the linear value.
    pub noise_rel: f64,
    /// Read noise, a fraction of full scale.
    pub read_noise: f64,
    /// Seed of the noise.
    pub seed: u64,
}

impl Default for BracketSettings {
    fn default() -> Self {
        Self {
            width: 160,
            height: 120,
            times_s: (-6..=2).map(|k| 2f64.powi(k)).collect(),
            peak: 4.0,
            decades: 4.0,
            curve: FilmicCurve::default(),
            noise_rel: 0.005,
            read_noise: 0.0005,
            seed: 1,
        }
    }
}

/// Per-channel scale of the target's radiance.
const CHANNEL_SCALE: [f64; 3] = [1.0, 0.75, 0.55];

impl BracketSettings {
    /// Linear radiance (per second of exposure) at pixel (i, j), channel c.
    pub fn radiance(&self, i: usize, j: usize, c: usize) -> f64 {
        let u = (i as f64 + 0.5) / self.width as f64;
        let v = (j as f64 + 0.5) / self.height as f64;
        let across = 10f64.powf(-self.decades * u);
        let down = 0.6 + 0.4 * (std::f64::consts::PI * v).cos().powi(2);
        self.peak * across * down * CHANNEL_SCALE[c]
    }

    /// Renders photograph `k`: 8-bit RGB, interleaved.
    pub fn render(&self, k: usize) -> Result<Vec<u8>> {
        let t = *self
            .times_s
            .get(k)
            .ok_or_else(|| LlsError::setting("times", format!("no exposure {k} in the bracket")))?;
        if !(t > 0.0 && t.is_finite()) {
            return Err(LlsError::setting("times", format!("exposure time {t} s is not > 0")));
        }
        let mut rng = rand::rngs::StdRng::seed_from_u64(self.seed.wrapping_mul(0x9E37_79B9) ^ k as u64);
        let unit = Normal::new(0.0, 1.0).unwrap();
        let mut out = Vec::with_capacity(self.width * self.height * 3);
        for j in 0..self.height {
            for i in 0..self.width {
                for c in 0..3 {
                    let x = self.radiance(i, j, c) * t;
                    let sd = ((self.noise_rel * x).powi(2) + self.read_noise.powi(2)).sqrt();
                    let x = (x + sd * unit.sample(&mut rng)).clamp(0.0, 1.0);
                    out.push((self.curve.encode(x) * 255.0).round() as u8);
                }
            }
        }
        Ok(out)
    }
}

/// Writes 8-bit RGB as a PNG (atomically).
pub fn write_rgb8_png(path: &std::path::Path, w: usize, h: usize, rgb: &[u8]) -> Result<()> {
    let png = crate::image_io::png::encode_u8(path, w, h, 3, rgb)?;
    crate::atomic::write_file(path, &png)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn filmic_inverts_and_differs_from_srgb() {
        let f = FilmicCurve::default();
        for i in 0..=100 {
            let x = i as f64 / 100.0;
            assert!((f.linear(f.encode(x)) - x).abs() < 1e-12);
        }
        assert!((f.encode(1.0) - 1.0).abs() < 1e-12);
        let s = crate::capture::response::linear_to_srgb(0.18);
        assert!((f.encode(0.18) - s).abs() > 0.02);
    }
}
