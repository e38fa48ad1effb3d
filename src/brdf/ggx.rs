//! Isotropic GGX / Trowbridge–Reitz microfacet lobe with the height-correlated Smith masking
//! (Walter, Marschner, Li & Torrance 2007, "Microfacet models for refraction through rough
//! surfaces", EGSR, eq. 33; Heitz 2014, "Understanding the masking-shadowing function in
//! microfacet-based BRDFs", JCGT 3(2), eq. 99), glTF 2.0's specular lobe:
//!
//! f_s(ω_i, ω_o; α) = D(θ_h) · V(θ_i, θ_o),
//! D = α² / (π ((n̂·ĥ)² (α² − 1) + 1)²),
//! V = G₂ / (4 cos θ_i cos θ_o) = 1/2 / (cos θ_i √(cos²θ_o (1 − α²) + α²) + cos θ_o √(cos²θ_i (1 − α²) + α²)),
//!
//! α = roughness² in glTF's terms. The full BRDF is ρ_d/π + ρ_s f_s: ρ_s is the Fresnel
//! reflectance F0 at normal incidence (glTF's F0 = ρ_s), held over the lobe (Schlick 1994,
//! "An inexpensive BRDF model for physically-based rendering", with F90 = F0; why, in
//! [`super`]). D is normalised (∫ D cos θ_h dω_h = 1) and G₂ ≤ 1, so the lobe's directional
//! albedo never exceeds 1. Its tails fall as tan⁻⁴θ_h, far slower than eq. 1's Gaussian.

use super::{half_angle, ALPHA_MIN};
use crate::Vec3;
use std::f64::consts::PI;

/// The GGX distribution of normals D(θ_h) for `cos_h` = n̂·ĥ.
#[inline]
pub fn ggx_distribution(cos_h: f64, alpha: f64) -> f64 {
    let a2 = alpha.max(ALPHA_MIN).powi(2);
    let t = cos_h * cos_h * (a2 - 1.0) + 1.0;
    a2 / (PI * t * t)
}

/// The height-correlated Smith visibility V = G₂ / (4 cos θ_i cos θ_o) (Heitz 2014).
#[inline]
pub fn ggx_visibility(cos_i: f64, cos_o: f64, alpha: f64) -> f64 {
    let a2 = alpha.max(ALPHA_MIN).powi(2);
    let li = cos_o * (cos_i * cos_i * (1.0 - a2) + a2).sqrt();
    let lo = cos_i * (cos_o * cos_o * (1.0 - a2) + a2).sqrt();
    0.5 / (li + lo)
}

/// D·V from the half vector's and the two directions' cosines (both directions above the
/// surface): the lobe's value for callers that have the cosines already (the tables).
#[inline]
pub fn ggx_lobe(cos_h: f64, cos_i: f64, cos_o: f64, alpha: f64) -> f64 {
    ggx_distribution(cos_h, alpha) * ggx_visibility(cos_i, cos_o, alpha)
}

/// The GGX lobe f_s for ρ_s = 1 (F = 1), sr⁻¹.
#[inline]
pub fn ggx_specular(n: &Vec3, wi: &Vec3, wo: &Vec3, alpha: f64) -> f64 {
    let (cos_i, cos_o) = (n.dot(wi), n.dot(wo));
    if cos_i <= 0.0 || cos_o <= 0.0 {
        return 0.0;
    }
    let Some((_, cos_h)) = half_angle(n, wi, wo) else {
        return 0.0;
    };
    ggx_lobe(cos_h, cos_i, cos_o, alpha)
}

#[cfg(test)]
mod tests {
    use super::super::test_support::{albedo, dir};
    use super::*;

    /// At the mirror direction (n̂·ĥ = 1) the lobe is V(θ, θ)/(πα²) exactly.
    #[test]
    fn mirror_peak_closed_form() {
        let n = Vec3::y();
        let (th, a) = (0.7_f64, 0.1);
        let f = ggx_specular(&n, &dir(th, 0.0), &dir(th, PI), a);
        let c = th.cos();
        let expect = 1.0 / (PI * a * a) * 0.5 / (2.0 * c * (c * c * (1.0 - a * a) + a * a).sqrt());
        assert!((f - expect).abs() / expect < 1e-12, "{f} vs {expect}");
    }

    /// D is normalised: ∫ D(θ_h) cos θ_h dω_h = 1 over the hemisphere of ĥ.
    #[test]
    fn distribution_is_normalised() {
        for a in [0.05, 0.2, 0.5] {
            let s = albedo(&|h: &Vec3| ggx_distribution(h.y, a));
            assert!((s - 1.0).abs() < 2e-3, "α {a}: ∫D cos = {s}");
        }
    }

    /// The lobe's directional albedo is ≤ 1 at every view (G₂ ≤ 1) and close to 1 for a smooth
    /// surface seen near the normal (height-correlated Smith loses little energy there).
    #[test]
    fn albedo_is_bounded() {
        let n = Vec3::y();
        // Upper bound everywhere; a smooth lobe seen along the normal keeps nearly all (→ 1 as
        // α → 0: G₂ → 1, D → δ).
        for (a, theta_o) in [(0.05, 0.0), (0.2, 0.0), (0.3, 1.0), (0.5, 1.3)] {
            let wo = dir(theta_o, 0.0);
            let s = albedo(&|wi: &Vec3| ggx_specular(&n, wi, &wo, a));
            assert!(s <= 1.0 + 2e-3, "α {a} θ_o {theta_o}: albedo {s}");
            assert!(a > 0.05 || s > 0.97, "α {a} θ_o {theta_o}: albedo {s}");
        }
    }

    /// The tails: at tan θ_h = 10α the GGX lobe is ~ 1/10⁴ of its peak, eq. 1's is e⁻¹⁰⁰.
    #[test]
    fn tails_are_long() {
        let a: f64 = 0.1;
        let c = 1.0 / (1.0 + (10.0 * a).powi(2)).sqrt();
        let r = ggx_distribution(c, a) / ggx_distribution(1.0, a);
        assert!(r > 1e-4 && r < 2e-3, "{r}");
    }
}
