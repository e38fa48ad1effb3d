//! The frames' 8-bit quantisation as noise of the linear samples (issue 24 §2): what the σ of a
//! fit of 8-bit frames (PNG, TIFF, JPEG) must add to the sensor's photon and read noise
//! ([`super::noise`]) to hold the truth within ±2σ as often as a Gaussian error would.
//!
//! A frame stores the code nearest its encoded value; read back through the response
//! ([`crate::capture::Response`]), a sample of linear value x lies on the grid of the codes'
//! linear values, whose step Δ(x) grows with x under a gamma curve (sRGB: 6 · 10⁻⁴ of full
//! scale at x = 0.01, 1.5 · 10⁻³ at 0.1). The rounding error r(c) = round(c) − c at code
//! position c is a sawtooth of one code's period, variance Δ²/12, whose Fourier series is
//! Σₖ (−1)ᵏ (Δ / πk) sin 2πkc. Where the sample's other noise (standard deviation σ) is well
//! above a code it dithers the rounding and the errors of two frames are independent. Where it
//! is not — a dark pixel of an 8-bit frame under 1 % photon noise, σ ≈ Δ/6 — the rounding is
//! close to a function of the true value, and frames whose values lie near the same phase of
//! the code grid err alike, so averaging a bin's frames does not reduce it. Averaged over the
//! noise, harmonic k keeps the amplitude Aₖ = (Δ / πk) exp(−2π²k²σ²/Δ²) (the characteristic
//! function of the Gaussian at 2πk/Δ); that part of frames f and g covaries as
//! Aₖ(f) Aₖ(g) cos 2πk(c_f − c_g) / 2 (their phases known from the model, the grid's offset
//! not), and the rest, Δ²/12 − Σₖ Aₖ²/2, is independent per frame.
//! [`super::bin_model::BinModel::covariance`] sums both into its bins.
//!
//! Deviations: the first [`HARMONICS`] harmonics are kept (their share of Δ²/12 with no dither:
//! 6/π² Σₖ 1/k² = 86 %; the rest is counted as independent); the bins' covariance stays
//! tridiagonal, so the rounding's covariance between bins two or more apart is dropped; JPEG's
//! own quantisation of its DCT coefficients is not modelled (only the rounding of its decoded
//! codes); frames of more than 8 bits are not modelled (16-bit codes are 256 times finer), nor
//! exposure brackets (a merged sample is not on one code grid).

use crate::capture::Response;

/// Harmonics of the rounding error whose coherent part is modelled (module docs).
pub const HARMONICS: usize = 4;
/// Codes of an 8-bit frame.
const CODES: usize = 256;

/// The linear values of the codes of 8-bit frames under one response.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Quantisation {
    /// Linear value of code i, i = 0..256 (increasing).
    linear: [f32; CODES],
}

/// Where a linear value lies on the code grid.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CodePosition {
    /// Position in codes (code i at i; fractional between codes).
    pub code: f64,
    /// The step between the two codes around it, linear units.
    pub step: f64,
}

impl Quantisation {
    /// The quantisation of frames of `bits` per sample under `response`: None where it is not
    /// modelled (more or fewer than 8 bits; module docs).
    pub fn of_frames(response: &Response, bits: u8) -> Option<Self> {
        if bits != 8 {
            return None;
        }
        let mut linear = [0f32; CODES];
        for (i, l) in linear.iter_mut().enumerate() {
            *l = response.to_linear(i as f64 / (CODES - 1) as f64) as f32;
        }
        linear
            .windows(2)
            .all(|w| w[1] > w[0])
            .then_some(Quantisation { linear })
    }

    /// The code grid around linear value `x` (clamped to the codes' range).
    pub fn position(&self, x: f64) -> CodePosition {
        let l = &self.linear;
        let x = x.clamp(l[0] as f64, l[CODES - 1] as f64);
        let i = l.partition_point(|&v| (v as f64) <= x).clamp(1, CODES - 1) - 1;
        let (lo, hi) = (l[i] as f64, l[i + 1] as f64);
        let step = hi - lo;
        CodePosition {
            code: i as f64 + (x - lo) / step,
            step,
        }
    }

    /// Variance of the rounding error at linear value `x`: Δ²/12.
    pub fn variance(&self, x: f64) -> f64 {
        let s = self.position(x).step;
        s * s / 12.0
    }
}

/// The coherent amplitudes Aₖ = (Δ / πk) exp(−2π²k²σ²/Δ²), k = 1..=[`HARMONICS`], of a sample
/// whose other noise has variance `other_variance` on a code grid of step `step`.
pub fn coherent_amplitudes(step: f64, other_variance: f64) -> [f64; HARMONICS] {
    let pi = std::f64::consts::PI;
    std::array::from_fn(|j| {
        let k = (j + 1) as f64;
        step / (pi * k) * (-2.0 * pi * pi * k * k * other_variance / (step * step)).exp()
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The sRGB grid's step is the curve's slope over 255 codes, and a value on code i sits at
    /// position i.
    #[test]
    fn srgb_codes_sit_on_the_curve() {
        let q = Quantisation::of_frames(&Response::Srgb, 8).unwrap();
        let x = 0.01;
        let p = q.position(x);
        // dL/dV = 2.4/1.055 ((V + 0.055)/1.055)^1.4 at V = encoded(x).
        let v = Response::Srgb.to_encoded(x);
        let slope = 2.4 / 1.055 * ((v + 0.055) / 1.055f64).powf(1.4);
        assert!((p.step / (slope / 255.0) - 1.0).abs() < 0.01, "{p:?}");
        let on = Response::Srgb.to_linear(40.0 / 255.0);
        assert!((q.position(on).code - 40.0).abs() < 1e-3);
        assert!((q.variance(x) - p.step * p.step / 12.0).abs() < 1e-18);
        assert!(Quantisation::of_frames(&Response::Srgb, 16).is_none());
    }

    /// Linear 8-bit frames step 1/255 everywhere; the coherent part vanishes under dither of
    /// a code and, with none, the harmonics carry 6/π² Σ 1/k² of Δ²/12.
    #[test]
    fn coherent_part_fades_with_dither() {
        let q = Quantisation::of_frames(&Response::Linear, 8).unwrap();
        let step = q.position(0.5).step;
        assert!((step * 255.0 - 1.0).abs() < 1e-5);
        let share = |other: f64| {
            let a = coherent_amplitudes(step, other);
            a.iter().map(|a| a * a / 2.0).sum::<f64>() / (step * step / 12.0)
        };
        let pi2 = std::f64::consts::PI.powi(2);
        let expected = 6.0 / pi2 * (1.0 + 1.0 / 4.0 + 1.0 / 9.0 + 1.0 / 16.0);
        assert!((share(0.0) - expected).abs() < 1e-12, "{}", share(0.0));
        assert!(share(step * step) < 1e-8, "{}", share(step * step));
    }
}
