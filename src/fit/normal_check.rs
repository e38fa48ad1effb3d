//! Which normals the two passes do not determine (paper §7.2), flagged `NORMAL_FILLED` and
//! filled from the displacement-derived normal (§7.2, last paragraph: the gradient of the laser's
//! displacement map, `surface::normals_from_displacement`).
//!
//! §7.2 reads a pixel's normal from the shift of its specular lobe's mean μ between the two
//! passes, through the perturbed-normal tables linearised about the untilted surface (δ = 5°).
//! That reading holds only where both passes saw the same lobe in their windows and the lobe
//! model explains the trace. A pixel is flagged when any of these fails:
//!
//! * **the solve**: the 2×2 system is ill-conditioned (|det| below [`MIN_RELATIVE_DET`] of the
//!   product of its rows' absolute sums: the rows within a few degrees of parallel, the μ's
//!   errors amplified some twentyfold), or it has no solution (a pass without a lobe mean, a
//!   singular system, or a tilt beyond 45°: outside the linear model) while the pixel's lobe
//!   would carry the blend (ρ_s/α > 0.2, §7.2's own rule);
//! * **the passes disagree** (where a pass's lobe is high enough to weigh in §7.2's blend,
//!   ρ_s/α > [`MIN_LOBE_HEIGHT`]): one pass found a lobe and the other did not (a lobe whose mean one
//!   pass cannot place: the surface tilts it out of that pass's window), a pass's α lies on the
//!   bound of the tables' α range (the fit railed, its lobe mean means nothing), or the passes'
//!   ρ_s/α differ by more than a factor [`MAX_PASS_RATIO`] (one surface point has one lobe);
//! * **the residual is beyond the noise** in a pass (below);
//! * **the laser does not give the slope** where the blend takes the laser's normal (a specular
//!   weight below 1): along an image axis the pixel lies between two kinks of the displacement
//!   (`fit::laser_footprint::Slope::Between`: the second differences at both its neighbours
//!   beyond the tolerance, a ramp narrower than the pixels' spacing such as the gold's 1 mm
//!   edges), so neither one-sided difference nor the central one is the slope at its centre
//!   (`fit::laser_normals`; set with the laser's edge flags, `fit::run`).
//!
//! The residual rule. A pass's K residual bins each average the L frames of their τ interval
//! (`fit::accumulate`), so under the noise model of one linear sample σ²(x) = read² +
//! (photon · x)² (`fit::noise`) a bin of value x carries the variance σ²(x) / L. The model has
//! a floor of its own, relative to the pass's trace scale S = ρ̄_d + ρ̄_s/α rather than to each
//! bin (the tables' lobes are interpolated in α and over the anchors, so their error sits at the
//! lobe's peak): [`FLOOR_RELATIVE`] = 2⁻⁹ of S, four half-steps of the f16 bins and the fixed
//! 0.2 % rule this replaces. The pass's statistic is T = Σ e² / (σ²_bin(m) + (2⁻⁹ S)²) over its
//! covered bins and channels (e the bin's trace − model, m the model's value, both in camera
//! linear units: unit-irradiance values times the calibration scale k). For a model that
//! explains the trace, T is χ² with ν = 3K′ − p degrees
//! of freedom (K′ covered bins, p = 7 fitted values with a lobe, 3 without), and the pass is
//! flagged when T exceeds χ²_ν's upper [`FALSE_ALARM`] quantile (Wilson–Hilferty). The bin noise
//! σ²_bin is, per pass, `capture.toml`'s `[camera] noise` divided by the pass's median bin
//! length in frames, or else estimated from the residual bins of a fixed sample of the image's
//! rows (`fit::residual_noise`), which measures the bins' variance directly (frame noise,
//! encoding, and the moment estimate's own scatter about the least-squares fit alike).
//!
//! That rule is not tuned: 10⁻³ is a stated false-alarm rate per pass (about 2 × 10⁻³ per
//! pixel, two passes), the floor is the fixed rule's bound (noise-free, the rule flags a pass
//! whose RMS residual exceeds about 1.27 × 2⁻⁹ S), and the noise is the capture's, given or
//! measured; no number comes from the flagged pixels. A normal beyond the tilted-lobe model's
//! range (`tables::tilt`, a tilt of 2δ = 10° in magnitude) is flagged too ([`beyond_tilt_model`]): its lobe is not modelled. Deviations: the bins of one pass are
//! taken to share one length (the pass's median), where a pixel's window length varies over the
//! image by the sweep's geometry; neighbouring bins share the frame that straddles their edge
//! (a slight correlation, ignored); and where no noise is given, the estimate's sample is a set
//! of whole rows fixed by the image's height, so a tile or a band of the image flags exactly as
//! the whole fit does. The fixed rule it replaces (0.2 % of the trace's scale ρ̄_d + ρ̄_s/α)
//! flagged 327 of the 19 200 normals of a flat 160×120 test card with 1 % noise in JPEG frames.
//!
//! The other thresholds are not tuned to the tests either. A factor 2 between the passes' ρ_s/α
//! and a twentyfold amplification are round bounds, well outside what a lobe both passes see
//! shows; [`MIN_LOBE_HEIGHT`] is §7.2's own 0.2 (below it the blend ignores the specular normal,
//! and the fit's spurious lobes on a diffuse surface, ρ_s/α ≈ 0.005–0.1, must not count).
//!
//! The bit is **invalid** (in `mask::INVALID`), by this rule: a flagged pixel's normal is not
//! measured. The fill is the displacement's gradient **unsmoothed** ([`FILL_SIGMA_PX`] = 0: the
//! central differences of `surface::normals_from_displacement` alone), not the σ 1.2 px that §7.2's
//! blend takes to tame the laser's sub-frame noise. The flagged pixels are where the relief is
//! steepest and narrowest: on the manuscript all of them lie on the gold's 1 mm sloped edges
//! (tilted 20–28°), and at the demo's 160×120 (10° field at 600 mm, 55° tilt) a pixel is
//! 0.66 mm across and 1.15 mm along the page, so the edge spans 1–1.5 px and the central
//! differences (±1 px) already average over it; a σ 1.2 px Gaussian (0.8–1.4 mm) flattens it
//! further. Measured on that manuscript (noise-free, `tests/outlier_normals.rs`, 442 flagged):
//! the filled normals' 90th-percentile error is 18.0° at σ 1.2 px and 12.5° unsmoothed, and the
//! relit PSNR over every pixel with the flagged ones counted rises from 35.9 / 43.3 / 34.2 dB
//! to 38.7 / 45.2 / 36.5 dB under the three novel lights (`evaluate::novel_lights`); with the
//! true normals at the flagged pixels it would be 42.9 / 49.4 / 41.8 dB, with the true
//! reflectance (normals left) 36.1 / 41.9 / 34.5 dB: the normal, not the reflectance fitted
//! under the untilted registration, carries the error. Deviation: in a noisy capture the
//! unsmoothed fill carries the laser's noise at those pixels (they are invalid either way). The
//! fill keeps the normal map free of hot pixels in renders and the viewer: a flagged pixel
//! follows the displacement instead of a specular solve that is unreliable there.
//! Deviation from the paper: it blends every pixel's normals by ρ_s/α alone and flags nothing.

use super::flat::StoredFit;
use super::laser_footprint::Slope;
use super::noise::NoiseModel;
use super::surface::specular_weight;
use crate::maps::mask;

/// Least |det| of the §7.2 system relative to the product of its rows' absolute sums.
pub const MIN_RELATIVE_DET: f64 = 0.05;
/// ρ_s/α below which §7.2 takes the displacement's normal alone: lobes lower than this in both
/// passes are not compared.
pub const MIN_LOBE_HEIGHT: f64 = 0.2;
/// Largest factor between the two passes' ρ_s/α for a lobe both passes see.
pub const MAX_PASS_RATIO: f64 = 2.0;
/// The residual rule's false-alarm rate per pass: the upper tail of χ²_ν it flags.
pub const FALSE_ALARM: f64 = 1e-3;
/// Φ⁻¹(1 − [`FALSE_ALARM`]): the standard normal's upper 10⁻³ quantile.
const Z_FALSE_ALARM: f64 = 3.090_232_306_167_813;
/// The model's floor per bin value, relative to the pass's trace scale ρ̄_d + ρ̄_s/α: 2⁻⁹, four
/// half-steps of the f16 bins (module docs).
pub const FLOOR_RELATIVE: f64 = 1.0 / 512.0;

/// Whether the §7.2 system of two passes' models (μ₀, ∂μ/∂n_x, ∂μ/∂n_z) is well-conditioned.
pub fn well_conditioned(models: &[[f64; 3]; 2]) -> bool {
    let (a, b, c, d) = (models[0][1], models[0][2], models[1][1], models[1][2]);
    let scale = (a.abs() + b.abs()) * (c.abs() + d.abs());
    scale > 0.0 && (a * d - b * c).abs() >= MIN_RELATIVE_DET * scale
}

/// The mean of a colour's channels.
fn mean3(v: [f32; 3]) -> f64 {
    v.iter().map(|&x| x as f64).sum::<f64>() / 3.0
}

/// Whether the two passes' lobes disagree (`fits`: the pixel's first two passes; `alphas`: the
/// tables' α values, ascending): one pass with a lobe and one without, a pass's α on the
/// tables' bound, or ρ_s/α differing by more than [`MAX_PASS_RATIO`].
pub fn passes_disagree(fits: &[StoredFit], alphas: &[f64]) -> bool {
    let lobe = |f: &StoredFit| f.flags & mask::NO_SPECULAR == 0 && f.alpha > 0.0;
    let (a, b) = (&fits[0], &fits[1]);
    let height = |f: &StoredFit| if lobe(f) { mean3(f.rho_s) / f.alpha as f64 } else { 0.0 };
    // Lobes lower than §7.2's own bound do not weigh in the blend, whatever the passes say.
    if height(a).max(height(b)) <= MIN_LOBE_HEIGHT {
        return false;
    }
    if lobe(a) != lobe(b) {
        return true;
    }
    let (lo, hi) = (alphas[0], alphas[alphas.len() - 1]);
    let railed = |f: &StoredFit| {
        let al = f.alpha as f64;
        al <= lo * (1.0 + 1e-6) || al >= hi * (1.0 - 1e-6)
    };
    if railed(a) || railed(b) {
        return true;
    }
    let (ra, rb) = (height(a), height(b));
    !(ra > 0.0 && rb > 0.0) || (ra / rb).ln().abs() > MAX_PASS_RATIO.ln()
}

/// Whether the laser leaves the normal undetermined where the blend takes it (module doc):
/// along an axis the pixel lies between two kinks of the displacement (`slopes`,
/// `fit::laser_footprint::Slope::Between`), and §7.2's blend gives the laser's normal a part
/// (the specular weight of `rho_s`, `alpha` below 1).
pub fn laser_undetermined(slopes: [Slope; 2], rho_s: [f32; 3], alpha: f32) -> bool {
    slopes.contains(&Slope::Between) && specular_weight(mean3(rho_s), alpha as f64) < 1.0
}

/// Whether the §7.2 solve leaves the normal undetermined: `solved` whether it gave a
/// (well-conditioned) normal, `spec_weight` the blend's weight of that normal (§7.2, ρ_s/α).
pub fn unsolved(solved: bool, spec_weight: f64) -> bool {
    !solved && spec_weight > 0.0
}

/// The noise of one pass's residual bins: the variance of one bin's mean of value x, camera
/// linear units, is `bin.variance(x)` plus the model's floor ([`BinNoise::variance`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BinNoise {
    /// The noise of one bin's mean (one sample's noise over the bin's length in frames).
    pub bin: NoiseModel,
}

impl BinNoise {
    /// Variance of a bin whose model value is `x` in a trace of scale `trace_scale`
    /// ([`trace_scale`] times the channel's calibration; camera linear units): noise and floor.
    pub fn variance(&self, x: f64, trace_scale: f64) -> f64 {
        let floor = FLOOR_RELATIVE * trace_scale;
        self.bin.variance(x) + floor * floor
    }
}

/// A pass's trace scale ρ̄_d + ρ̄_s/α (unit-irradiance units): the diffuse level plus the height
/// of the lobe a line source draws, which grows as ρ_s/α.
pub fn trace_scale(fit: &StoredFit) -> f64 {
    let lobe = if fit.alpha > 0.0 && fit.flags & mask::NO_SPECULAR == 0 {
        mean3(fit.rho_s) / fit.alpha as f64
    } else {
        0.0
    };
    mean3(fit.rho_d) + lobe
}

/// χ²_ν's upper [`FALSE_ALARM`] quantile (Wilson–Hilferty: ν (1 − 2/9ν + z √(2/9ν))³, within
/// 2 % of the exact quantile for ν ≥ 3 and 0.5 % for ν ≥ 20, on the high side).
pub fn chi2_bound(dof: usize) -> f64 {
    let n = dof as f64;
    let c = 2.0 / (9.0 * n);
    n * (1.0 - c + Z_FALSE_ALARM * c.sqrt()).powi(3)
}

/// Fitted values of a pass's model: ρ_d (3), and with a lobe ρ_s (3) and α.
pub fn fitted_values(lobe: bool) -> usize {
    if lobe {
        7
    } else {
        3
    }
}

/// Whether a pass's statistic `chi2` = Σ e² / σ²_bin over `n` bin values of its fit `fit` is
/// beyond the noise (module docs); never with no degree of freedom left.
pub fn residual_beyond_noise(chi2: f64, n: usize, fit: &StoredFit) -> bool {
    let p = fitted_values(fit.flags & mask::NO_SPECULAR == 0);
    n > p && chi2 > chi2_bound(n - p)
}

/// Whether the lobe model of `fit` for the unit normal `n` lies outside the tilted-lobe model's
/// range (`tables::tilt`, `delta_rad` the §7.2 tables' δ), for a lobe high enough to weigh in
/// §7.2's blend ([`MIN_LOBE_HEIGHT`]).
///
/// The range is a tilt of at most 2δ, and the check is on the tilt's **magnitude**
/// √(n_x² + n_z²) > 2 sin δ, not on each component. The perturbed tables sample tilts of δ
/// about x and about z separately, and `tables::tilt`'s quadratic through those five normals has
/// no cross term: it is fitted on the two axes and extrapolated along each to 2δ, never off
/// them. A diagonal tilt whose components are each within 2 sin δ can be up to 2√2 δ (14° at
/// δ = 5°), where the omitted n_x·n_z term is as large as the modelled quadratic ones at the
/// range's end; its lobe is not modelled, whatever its components (issue 26: a manuscript pixel
/// tilted 19°, fitted 0.164 / −0.162, each within 0.174 but 13.3° in all).
pub fn beyond_tilt_model(delta_rad: f64, n: &crate::Vec3, fit: &StoredFit) -> bool {
    let lim = 2.0 * delta_rad.sin();
    let high = fit.alpha > 0.0 && mean3(fit.rho_s) / fit.alpha as f64 > MIN_LOBE_HEIGHT;
    high && fit.flags & mask::NO_SPECULAR == 0 && n.x.hypot(n.z) > lim
}

/// `flags` without [`mask::NORMAL_FILLED`] where another bit already makes the pixel invalid
/// (clipped, outside the pass, …): the bit counts the normals the two passes leave undetermined
/// among pixels that are otherwise measured.
pub fn normal_filled_only_if_measured(flags: u32) -> u32 {
    if flags & mask::INVALID & !mask::NORMAL_FILLED != 0 {
        flags & !mask::NORMAL_FILLED
    } else {
        flags
    }
}

/// Gaussian σ (pixels) of the displacement smoothing behind a flagged pixel's fill: none (module
/// docs: the narrowest relief, the gold's 1 mm sloped edges, spans about two pixels).
pub const FILL_SIGMA_PX: f64 = 0.0;

/// Replaces the normal of each pixel that `flags` marks [`mask::NORMAL_FILLED`] by `fill`'s (the
/// displacement's gradient at [`FILL_SIGMA_PX`]); nothing without normals or a fill.
pub fn refill(flags: &[u32], normals: Option<&mut [[f32; 3]]>, fill: Option<&[[f32; 3]]>) {
    let (Some(normals), Some(fill)) = (normals, fill) else {
        return;
    };
    for ((n, f), &m) in normals.iter_mut().zip(fill).zip(flags) {
        if m & mask::NORMAL_FILLED != 0 {
            *n = *f;
        }
    }
}

/// The normal a flagged pixel is filled with: the displacement-derived normal, or +y without a
/// laser.
pub fn fill(laser: Option<[f32; 3]>) -> [f32; 3] {
    laser.unwrap_or([0.0, 1.0, 0.0])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fit(rho_s: f32, alpha: f32, flags: u32) -> StoredFit {
        StoredFit {
            rho_d: [0.5; 3],
            rho_s: [rho_s; 3],
            alpha,
            alpha_index: 0.0,
            mu: 1.0,
            flags,
        }
    }

    #[test]
    fn passes_that_see_one_lobe_agree() {
        let alphas = [0.01, 0.1, 0.5];
        assert!(!passes_disagree(&[fit(0.1, 0.2, 0), fit(0.12, 0.22, 0)], &alphas));
        // Both diffuse only: nothing to compare.
        assert!(!passes_disagree(
            &[fit(0.0, 0.0, mask::NO_SPECULAR), fit(0.0, 0.0, mask::NO_SPECULAR)],
            &alphas
        ));
        // A lobe in one pass only; a railed α; ρ_s/α a factor 3 apart.
        assert!(passes_disagree(
            &[fit(0.1, 0.2, 0), fit(0.0, 0.0, mask::NO_SPECULAR)],
            &alphas
        ));
        assert!(passes_disagree(&[fit(0.1, 0.01, 0), fit(0.1, 0.2, 0)], &alphas));
        assert!(passes_disagree(&[fit(0.3, 0.2, 0), fit(0.1, 0.2, 0)], &alphas));
        // Lobes too low to weigh in the blend (ρ_s/α ≤ 0.2 in both passes) are not compared.
        assert!(!passes_disagree(
            &[fit(0.01, 0.1, 0), fit(0.0, 0.0, mask::NO_SPECULAR)],
            &alphas
        ));
    }

    #[test]
    fn conditioning_and_residual_bounds() {
        assert!(well_conditioned(&[[1.0, -0.8, 0.5], [1.1, 0.8, 0.5]]));
        assert!(!well_conditioned(&[[1.0, 0.8, 0.5], [1.1, 0.8, 0.5]]));
        assert!(!well_conditioned(&[[1.0, 0.0, 0.0], [1.1, 0.0, 0.0]]));
        // χ²'s upper 10⁻³ quantiles (tables): 16.266 at ν = 3, 29.588 at 10, 58.301 at 29.
        assert!((chi2_bound(3) / 16.266 - 1.0).abs() < 0.02, "{}", chi2_bound(3));
        assert!((chi2_bound(10) / 29.588 - 1.0).abs() < 0.01, "{}", chi2_bound(10));
        assert!((chi2_bound(29) / 58.301 - 1.0).abs() < 0.005, "{}", chi2_bound(29));
        // 12 bins × 3 channels, a lobe: ν = 29.
        let lobe = fit(0.1, 0.2, 0);
        assert!(!residual_beyond_noise(58.0, 36, &lobe) && residual_beyond_noise(59.0, 36, &lobe));
        assert!(!residual_beyond_noise(1e9, 7, &lobe));
        // Diffuse only: 3 fitted values, ν = 33 (χ²'s quantile 63.870).
        let diffuse = fit(0.0, 0.0, mask::NO_SPECULAR);
        assert!(!residual_beyond_noise(63.5, 36, &diffuse) && residual_beyond_noise(64.5, 36, &diffuse));
        let n = BinNoise {
            bin: NoiseModel {
                read: 0.0,
                photon: 0.0,
                quant: None,
            },
        };
        assert_eq!(n.variance(1e3, 512.0), 1.0);
        // Scale 0.5 + 0.1/0.2 = 1.
        assert_eq!(trace_scale(&fit(0.1, 0.2, 0)), 1.0);
        assert_eq!(trace_scale(&fit(0.1, 0.2, mask::NO_SPECULAR)), 0.5);
        assert!(unsolved(false, 0.3) && !unsolved(false, 0.0) && !unsolved(true, 1.0));
        assert_eq!(fill(None), [0.0, 1.0, 0.0]);
    }

    #[test]
    fn the_tilt_models_range_is_on_the_tilts_magnitude() {
        let d = 5f64.to_radians();
        let lobe = fit(0.1, 0.05, 0);
        let n = |x: f64, z: f64| crate::Vec3::new(x, (1.0 - x * x - z * z).sqrt(), z);
        // Each component within 2 sin δ = 0.174, the tilt 13.3°: beyond.
        assert!(beyond_tilt_model(d, &n(0.164, -0.162), &lobe));
        assert!(!beyond_tilt_model(d, &n(0.12, 0.12), &lobe));
        assert!(beyond_tilt_model(d, &n(0.18, 0.0), &lobe));
        // A lobe too low to weigh in the blend is not checked.
        assert!(!beyond_tilt_model(d, &n(0.3, 0.0), &fit(0.005, 0.05, 0)));
    }
}
