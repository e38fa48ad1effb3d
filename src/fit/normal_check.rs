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
//! * **the residual is beyond the noise** in a pass: the RMS of that pass's trace − its model
//!   over the residual's bins is more than [`MAX_RELATIVE_RESIDUAL`] of the trace's scale
//!   ρ̄_d + ρ̄_s/α of that pass's fit (the diffuse level plus the height of the lobe a line source
//!   draws, which grows as ρ_s/α). Each pass must explain its own trace: a lobe that one pass
//!   sees and the other misses leaves the other's residual high.
//!
//! The thresholds are not tuned to the tests. [`MAX_RELATIVE_RESIDUAL`] (0.2 %) is four times the
//! model's own floor, not a point of the flagged pixels' distribution: the median relative
//! residual of the fit is 0.04–0.05 % on each of the manuscript's materials with a lobe (vellum,
//! ink, gold; the bins are stored as f16, 2⁻¹¹ ≈ 0.05 % relative, and the tables are
//! interpolated), and a per-frame noise of 1 % with 8-bit frames moves those medians by under
//! 0.01 % once the bins have averaged their frames. A factor 2 between the passes' ρ_s/α and a
//! twentyfold amplification are round bounds, well outside what a lobe both passes see shows;
//! [`MIN_LOBE_HEIGHT`] is §7.2's own 0.2 (below it the blend ignores the specular normal, and
//! the fit's spurious lobes on a diffuse surface, ρ_s/α ≈ 0.005–0.1, must not count).
//!
//! The bit is **invalid** (in `mask::INVALID`), by this rule: a flagged pixel's normal is not
//! measured. The fill is the displacement's gradient, smoothed over a few pixels (σ 1.2 px) and
//! so too flat at features narrower than that (the gold's 1 mm sloped edges), and the pixel's
//! reflectance was fitted under the registration of the untilted surface that the flags say it
//! is not. The fill keeps the normal map free of hot pixels in renders and the viewer: a flagged
//! pixel follows the displacement instead of a specular solve that is unreliable there.
//! Deviation from the paper: it blends every pixel's normals by ρ_s/α alone and flags nothing.

use super::flat::StoredFit;
use crate::maps::mask;

/// Least |det| of the §7.2 system relative to the product of its rows' absolute sums.
pub const MIN_RELATIVE_DET: f64 = 0.05;
/// ρ_s/α below which §7.2 takes the displacement's normal alone: lobes lower than this in both
/// passes are not compared.
pub const MIN_LOBE_HEIGHT: f64 = 0.2;
/// Largest factor between the two passes' ρ_s/α for a lobe both passes see.
pub const MAX_PASS_RATIO: f64 = 2.0;
/// Largest residual, relative to the trace's scale ρ̄_d + ρ̄_s/α, within the noise.
pub const MAX_RELATIVE_RESIDUAL: f64 = 0.002;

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

/// Whether the §7.2 solve leaves the normal undetermined: `solved` whether it gave a
/// (well-conditioned) normal, `spec_weight` the blend's weight of that normal (§7.2, ρ_s/α).
pub fn unsolved(solved: bool, spec_weight: f64) -> bool {
    !solved && spec_weight > 0.0
}

/// Whether `residual` (RMS of trace − model, unit-irradiance units) is beyond the noise for a
/// pixel of ρ_d `rho_d`, ρ_s `rho_s` and roughness `alpha`.
pub fn residual_beyond_noise(residual: f32, rho_d: [f32; 3], rho_s: [f32; 3], alpha: f32) -> bool {
    let lobe = if alpha > 0.0 { mean3(rho_s) / alpha as f64 } else { 0.0 };
    let scale = mean3(rho_d) + lobe;
    scale > 0.0 && residual as f64 > MAX_RELATIVE_RESIDUAL * scale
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
        // Scale 0.5 + 0.1/0.2 = 1: the bound is 0.002.
        assert!(!residual_beyond_noise(0.0019, [0.5; 3], [0.1; 3], 0.2));
        assert!(residual_beyond_noise(0.0021, [0.5; 3], [0.1; 3], 0.2));
        assert!(!residual_beyond_noise(1.0, [0.0; 3], [0.0; 3], 0.0));
        assert!(unsolved(false, 0.3) && !unsolved(false, 0.0) && !unsolved(true, 1.0));
        assert_eq!(fill(None), [0.0, 1.0, 0.0]);
    }
}
