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

/// Asserts `tol` on every scored material of `materials`, found in `scores` by name (a
/// material no pixel shows has no score: that fails too); a failure names the material and the
/// value.
pub fn assert_scored_within(scores: &[MaterialScore], materials: &[NamedMaterial], tol: &Tolerances) {
    for named in materials.iter().filter(|n| n.scored) {
        let m = scores
            .iter()
            .find(|s| s.name == named.name)
            .unwrap_or_else(|| panic!("{}: no pixel shows it", named.name));
        let (name, valid) = (&m.name, m.valid_fraction);
        assert!(valid > tol.valid_fraction, "{name}: {:.0}% valid", 100.0 * valid);
        assert!(m.rho_d_abs_err <= tol.rho_d_abs, "{name}: |Δρ_d| = {}", m.rho_d_abs_err);
        assert!(
            m.rho_s_rel_err <= tol.rho_s_rel,
            "{name}: Δρ_s/ρ_s = {}",
            m.rho_s_rel_err
        );
        assert!(m.alpha_rel_err <= tol.alpha_rel, "{name}: Δα/α = {}", m.alpha_rel_err);
    }
}
