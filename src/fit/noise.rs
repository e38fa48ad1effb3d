//! The camera's noise model (issue 24 §2): photon-like and read noise of one linear sample,
//! estimated per capture from the fit's own residuals, or given in `capture.toml`
//! (`[camera] noise = { read = …, photon = … }`, `docs/capture-format.md`).
//!
//! A linear sample x (camera linear units, full scale 1) has variance
//! σ²(x) = read² + (photon · x)²: `photon` is the standard deviation as a fraction of the value
//! and `read` a fraction of full scale — the simulator's `noise_rel` and `read_noise`
//! (`simulate::apparatus`). (Shot noise proper grows as √x; over the one exposure of a capture
//! the relative form is what the simulator renders and what the estimate below measures.)
//!
//! The estimate ([`estimate`]): every bin of a sample of pixels' least-squares fits
//! ([`super::refine`]) gives a residual e with E[e²] ≈ var_b (1 − p / N), var_b the bin's variance
//! (its frames' σ² summed with their hat weights, `fit::bin_model`), p the fit's parameters and N
//! its observations. Scaled by σ²(m) / var_b under the weights' model (m the bin's model value)
//! and by N / (N − p), e² estimates σ²(m) whatever the bin's length. The bins are grouped by m
//! in tenths of a decade; each group's median, over the median of χ²₁ (0.4549), is a robust
//! estimate of σ²(m) there (mixed pixels at material edges do not move a median); read² and
//! photon² are the non-negative weighted least-squares fit of those to read² + photon² m².
//!
//! 8-bit frames round each sample to a code ([`super::quantisation`]): the model then carries
//! that rounding too ([`NoiseModel::quant`]), known from the response and not estimated: its
//! variance Δ(m)²/12 at m is taken off each group's estimate before the fit, and
//! [`super::bin_model::BinModel::covariance`] counts its coherent part between a bin's frames.

use super::quantisation::Quantisation;

/// Photon-like and read noise of one linear sample (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NoiseModel {
    /// Read noise: standard deviation, fraction of full scale.
    pub read: f64,
    /// Photon-like noise: standard deviation, fraction of the linear value.
    pub photon: f64,
    /// The frames' rounding to codes, where it is modelled (8-bit frames).
    pub quant: Option<Quantisation>,
}

impl NoiseModel {
    /// The model the fit weighs its bins with when `capture.toml` gives none: 1 % of the value
    /// and 0.1 % of full scale (the weights' shape only; the uncertainties use the estimate).
    pub const NOMINAL: NoiseModel = NoiseModel {
        read: 1e-3,
        photon: 1e-2,
        quant: None,
    };

    /// Variance of one linear sample of value `x` (camera linear units): the sensor's and the
    /// rounding's.
    pub fn variance(&self, x: f64) -> f64 {
        self.sensor_variance(x) + self.quant.as_ref().map_or(0.0, |q| q.variance(x.max(0.0)))
    }

    /// The sensor's part of [`NoiseModel::variance`]: read² + (photon · x)².
    pub fn sensor_variance(&self, x: f64) -> f64 {
        let x = x.max(0.0);
        self.read * self.read + self.photon * self.photon * x * x
    }

    /// This model with the frames' rounding `quant`.
    pub fn with_quantisation(self, quant: Option<Quantisation>) -> Self {
        NoiseModel { quant, ..self }
    }
}

impl From<crate::capture::CameraNoise> for NoiseModel {
    fn from(n: crate::capture::CameraNoise) -> Self {
        NoiseModel {
            read: n.read,
            photon: n.photon,
            quant: None,
        }
    }
}

/// One bin of one pixel's fit, for [`estimate`].
#[derive(Clone, Copy, Debug)]
pub struct NoiseSample {
    /// The model's value in the bin, camera linear units.
    pub model: f64,
    /// e² σ²(m) N / (var_b (N − p)): the squared residual scaled to one sample's variance at m
    /// and corrected for the fit's degrees of freedom (module docs), camera linear units squared.
    pub scaled_square: f64,
}

/// Median of χ² with one degree of freedom.
const CHI2_1_MEDIAN: f64 = 0.454_936_4;
/// Groups per decade of the model's value.
const PER_DECADE: f64 = 10.0;
/// Fewest samples a group needs to count, and the estimate in all.
const MIN_GROUP: usize = 30;
const MIN_SAMPLES: usize = 300;

/// The noise model of the residuals `samples` (see the module docs), the frames' rounding
/// `quant` known; None with too few samples or no positive variance.
pub fn estimate(samples: &[NoiseSample], quant: Option<&Quantisation>) -> Option<NoiseModel> {
    if samples.len() < MIN_SAMPLES {
        return None;
    }
    let mut groups: std::collections::BTreeMap<i64, Vec<(f64, f64)>> = Default::default();
    for s in samples {
        if s.model > 1e-6 && s.scaled_square.is_finite() {
            let key = (s.model.log10() * PER_DECADE).floor() as i64;
            groups.entry(key).or_default().push((s.model, s.scaled_square));
        }
    }
    // (m², σ², weight) per group.
    let mut points = Vec::new();
    for g in groups.values_mut().filter(|g| g.len() >= MIN_GROUP) {
        let mut m: Vec<f64> = g.iter().map(|p| p.0).collect();
        let mut e: Vec<f64> = g.iter().map(|p| p.1).collect();
        let m = crate::metrics::median(&mut m);
        let v = crate::metrics::median(&mut e) / CHI2_1_MEDIAN - quant.map_or(0.0, |q| q.variance(m));
        if v > 0.0 {
            points.push((m * m, v, g.len() as f64 / (v * v)));
        }
    }
    let (r2, p2) = fit_read_photon(&points)?;
    Some(NoiseModel {
        read: r2.sqrt(),
        photon: p2.sqrt(),
        quant: quant.copied(),
    })
}

/// Non-negative weighted least squares of v = r2 + p2 · x over `points` (x, v, weight).
fn fit_read_photon(points: &[(f64, f64, f64)]) -> Option<(f64, f64)> {
    let sum = |f: &dyn Fn(&(f64, f64, f64)) -> f64| points.iter().map(|p| p.2 * f(p)).sum::<f64>();
    let (s1, sx, sxx, sv, sxv) = (
        sum(&|_| 1.0),
        sum(&|p| p.0),
        sum(&|p| p.0 * p.0),
        sum(&|p| p.1),
        sum(&|p| p.0 * p.1),
    );
    if s1 <= 0.0 {
        return None;
    }
    let det = s1 * sxx - sx * sx;
    let (mut r2, mut p2) = if det > 0.0 {
        ((sv * sxx - sx * sxv) / det, (s1 * sxv - sx * sv) / det)
    } else {
        (sv / s1, 0.0)
    };
    if p2 < 0.0 {
        (r2, p2) = (sv / s1, 0.0);
    }
    if r2 < 0.0 {
        (r2, p2) = (0.0, if sxx > 0.0 { sxv / sxx } else { 0.0 });
    }
    (r2 + p2 > 0.0 && r2.is_finite() && p2.is_finite()).then_some((r2, p2.max(0.0)))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Residuals drawn from a known model come back as that model (within the scatter of
    /// medians of a few thousand draws).
    #[test]
    fn estimate_recovers_a_known_model() {
        let truth = NoiseModel {
            read: 2e-3,
            photon: 0.01,
            quant: None,
        };
        // A deterministic normal deviate stream (Box–Muller over a simple LCG).
        let mut state = 12345u64;
        let mut uniform = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        let mut samples = Vec::new();
        for k in 0..40_000 {
            let m = 10f64.powf(-2.5 + 2.4 * (k as f64 / 40_000.0));
            let (u1, u2) = (uniform(), uniform());
            let z = (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
            let e = z * truth.variance(m).sqrt();
            samples.push(NoiseSample {
                model: m,
                scaled_square: e * e,
            });
        }
        let got = estimate(&samples, None).unwrap();
        assert!((got.read / truth.read - 1.0).abs() < 0.1, "{got:?}");
        assert!((got.photon / truth.photon - 1.0).abs() < 0.1, "{got:?}");
    }

    #[test]
    fn too_few_samples_give_no_estimate() {
        let s = [NoiseSample {
            model: 0.1,
            scaled_square: 1e-6,
        }; 10];
        assert!(estimate(&s, None).is_none());
    }
}
