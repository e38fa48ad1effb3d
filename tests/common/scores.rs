//! The end-to-end fits' tolerances against ground truth, per scored material of the target.

use lls::evaluate::MaterialScore;
use lls::simulate::NamedMaterial;

/// What a fit must meet on every scored material.
pub struct Tolerances {
    /// Fraction of the material's pixels that must be valid (more than this).
    pub valid_fraction: f64,
    /// Largest |Δρ_d| (absolute, linear albedo).
    pub rho_d_abs: f64,
    /// Largest Δρ_s/ρ_s (relative).
    pub rho_s_rel: f64,
    /// Largest Δα/α (relative).
    pub alpha_rel: f64,
}

/// Asserts `tol` on each material of `scores` whose entry in `materials` (the same order) is
/// scored; a failure names the material and the value.
pub fn assert_scored_within(scores: &[MaterialScore], materials: &[NamedMaterial], tol: &Tolerances) {
    for (m, named) in scores.iter().zip(materials) {
        if named.scored {
            assert!(
                m.valid_fraction > tol.valid_fraction,
                "{}: {:.0}% valid",
                m.name,
                100.0 * m.valid_fraction
            );
            assert!(
                m.rho_d_abs_err <= tol.rho_d_abs,
                "{}: |Δρ_d| = {}",
                m.name,
                m.rho_d_abs_err
            );
            assert!(
                m.rho_s_rel_err <= tol.rho_s_rel,
                "{}: Δρ_s/ρ_s = {}",
                m.name,
                m.rho_s_rel_err
            );
            assert!(
                m.alpha_rel_err <= tol.alpha_rel,
                "{}: Δα/α = {}",
                m.name,
                m.alpha_rel_err
            );
        }
    }
}
