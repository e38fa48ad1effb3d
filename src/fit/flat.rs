//! Per-pixel estimation of ρ_d, ρ_s and α for a flat surface (paper §6.2–6.3, eq. 2–4).
//!
//! The trace, divided by the calibration scale k (§6.2: k = l_standard / ρ_standard per unit of
//! the table's D), is modelled as J(τ) = ρ_d D(τ) + ρ_s S_α(τ). The paper's steps, done exactly:
//!
//! 1. ρ_d from the diffuse peak: the trace's integral over the near window τ ∈ [−a, a] divided by
//!    D's (a few frames around t_d instead of one sample, for noise);
//! 2. subtract ρ_d D and take the moments of what is left over τ ∈ [0, 2] (t_m ± Δ): sum, mean,
//!    deviation (eq. 2–4); the channels' moments are added before σ is taken, which is the
//!    energy-weighted mean the paper asks for (α shared by the channels, §5);
//! 3. α from the table's σ(α) (interpolated), ρ_s per channel from the sum over the table's sum.
//!
//! Deviation from the paper (`NOTES.md`: rough lobes reach t_d): the specular lobe's own share of
//! the near window, ρ_s ∫S_α, is subtracted before ρ_d is taken, and steps 1–3 are iterated until
//! ρ_d, ρ_s and α settle (a fixed-point solve of the joint model).

use crate::maps::mask;
use crate::tables::{table::alpha_at, PixelTable};

/// The calibrated observation of one pixel (unit-irradiance units, τ integrals).
#[derive(Clone, Copy, Debug)]
pub struct Observation {
    pub near: [f64; 3],
    pub m: [[f64; 3]; 3],
}

/// The fitted parameters of one pixel.
#[derive(Clone, Copy, Debug, Default)]
pub struct PixelFit {
    pub rho_d: [f64; 3],
    pub rho_s: [f64; 3],
    pub alpha: f64,
    /// Fractional index of α in the table (for evaluating the model); NaN without a lobe.
    pub alpha_index: f64,
    /// Mean τ of the diffuse-subtracted specular lobe, channels added (eq. 2; §7.2 uses it).
    pub mu: f64,
    pub flags: u32,
}

/// A [`PixelFit`] as kept between the passes and the refit (single precision, 40 bytes).
#[derive(Clone, Copy, Debug, Default)]
pub struct StoredFit {
    pub rho_d: [f32; 3],
    pub rho_s: [f32; 3],
    pub alpha: f32,
    pub alpha_index: f32,
    pub mu: f32,
    pub flags: u32,
}

impl From<PixelFit> for StoredFit {
    fn from(f: PixelFit) -> Self {
        Self {
            rho_d: f.rho_d.map(|v| v as f32),
            rho_s: f.rho_s.map(|v| v as f32),
            alpha: f.alpha as f32,
            alpha_index: f.alpha_index as f32,
            mu: f.mu as f32,
            flags: f.flags,
        }
    }
}

/// Settings of the estimator.
#[derive(Clone, Copy, Debug)]
pub struct EstimatorSettings {
    pub iterations: usize,
    /// Specular energy below which no lobe is fitted (Σ_c ρ_s,c).
    pub min_rho_s: f64,
}

impl Default for EstimatorSettings {
    fn default() -> Self {
        Self {
            iterations: 8,
            min_rho_s: 0.002,
        }
    }
}

/// Fits one pixel.
pub fn fit_pixel(obs: &Observation, table: &PixelTable, alphas: &[f64], s: &EstimatorSettings) -> PixelFit {
    fit_pixel_from(obs, table, &table.diffuse, alphas, s, None)
}

/// Fits one pixel with the given diffuse lobe (the refit of §7.3 passes D′ for the pixel's
/// normal), starting the fixed-point iteration from an earlier estimate's specular lobe when
/// given (the refit starts from the first fit: same answer, fewer iterations).
pub fn fit_pixel_from(
    obs: &Observation,
    table: &PixelTable,
    diffuse: &crate::tables::table::DiffuseStats,
    alphas: &[f64],
    s: &EstimatorSettings,
    start: Option<([f64; 3], f64)>,
) -> PixelFit {
    let d = diffuse;
    let mut fit = PixelFit {
        alpha_index: f64::NAN,
        ..Default::default()
    };
    let mut spec_near = [0.0; 3]; // ρ_s,c ∫_near S_α
    if let Some((rho_s, idx)) = start {
        if idx.is_finite() {
            let near = table.stats_at(idx).near;
            for c in 0..3 {
                spec_near[c] = rho_s[c] * near;
            }
            fit.alpha_index = idx;
        }
    }
    for it in 0..s.iterations.max(1) {
        let before = (fit.rho_d, fit.rho_s, fit.alpha_index);
        for c in 0..3 {
            fit.rho_d[c] = (obs.near[c] - spec_near[c]) / d.near;
        }
        // Moments of the diffuse-subtracted trace, channels added.
        let mut m = [0.0; 3];
        let mut m0c = [0.0; 3];
        for c in 0..3 {
            for k in 0..3 {
                let v = obs.m[k][c] - fit.rho_d[c] * d.m[k];
                m[k] += v;
                if k == 0 {
                    m0c[c] = v;
                }
            }
        }
        let total = m[0];
        fit.mu = if total > 0.0 { m[1] / total } else { f64::NAN };
        let sigma = if total > 0.0 {
            let mu = m[1] / total;
            (m[2] / total - mu * mu).max(0.0).sqrt()
        } else {
            f64::NAN
        };
        let idx = if total > 0.0 {
            table.alpha_index_near(sigma, fit.alpha_index)
        } else {
            None
        };
        match idx {
            Some(idx) => {
                let st = table.stats_at(idx);
                fit.alpha_index = idx;
                fit.alpha = alpha_at(alphas, idx);
                for c in 0..3 {
                    fit.rho_s[c] = (m0c[c] / st.sum).max(0.0);
                    spec_near[c] = fit.rho_s[c] * st.near;
                }
                fit.flags &= !mask::NO_SPECULAR;
            }
            None => {
                fit.rho_s = [0.0; 3];
                spec_near = [0.0; 3];
                fit.alpha = 0.0;
                fit.alpha_index = f64::NAN;
                fit.flags |= mask::NO_SPECULAR;
            }
        }
        // Settled: another step would change nothing that the maps can show.
        let same = |a: f64, b: f64| (a - b).abs() <= 1e-9 * a.abs().max(1.0) || (a.is_nan() && b.is_nan());
        if it > 0
            && (0..3).all(|c| same(before.0[c], fit.rho_d[c]) && same(before.1[c], fit.rho_s[c]))
            && same(before.2, fit.alpha_index)
        {
            break;
        }
    }
    if fit.rho_s.iter().sum::<f64>() < s.min_rho_s {
        // Too little specular energy to trust σ: report a diffuse-only pixel.
        for c in 0..3 {
            fit.rho_d[c] = obs.near[c] / d.near;
        }
        fit.rho_s = [0.0; 3];
        fit.alpha = 0.0;
        fit.alpha_index = f64::NAN;
        fit.flags |= mask::NO_SPECULAR;
    }
    if fit.rho_d.iter().all(|&v| v < 1e-3) && fit.flags & mask::NO_SPECULAR != 0 {
        fit.flags |= mask::NO_SIGNAL;
    }
    fit
}
