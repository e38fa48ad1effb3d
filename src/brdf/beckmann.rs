//! Beckmann microfacet lobe with the Smith masking (Beckmann & Spizzichino 1963; Walter,
//! Marschner, Li & Torrance 2007, "Microfacet models for refraction through rough surfaces",
//! EGSR, eqs. 25–27):
//!
//! f_s(ω_i, ω_o; α) = D(θ_h) G₁(ω_i) G₁(ω_o) / (4 cos θ_i cos θ_o),
//! D = exp(−tan²θ_h / α²) / (π α² cos⁴θ_h),
//! G₁(ω) = (3.535 a + 2.181 a²) / (1 + 2.276 a + 2.577 a²) for a = 1/(α tan θ) < 1.6, else 1
//! (Walter et al.'s rational fit to Smith's G₁ = 2 / (1 + erf a + e^(−a²)/(a√π)), separable).
//!
//! The full BRDF is ρ_d/π + ρ_s f_s, with no Fresnel factor (ρ_s scales the lobe as in eq. 1).
//! D has eq. 1's Gaussian in tan θ_h; the lobes differ by 1/cos⁴θ_h, the masking and
//! √(cos θ_i cos θ_o) against cos θ_i cos θ_o.

use super::{half_angle, ALPHA_MIN};
use crate::Vec3;
use std::f64::consts::PI;

/// Beckmann's distribution of normals D(θ_h) for tan²θ_h and cos θ_h.
#[inline]
pub fn beckmann_distribution(tan2_h: f64, cos_h: f64, alpha: f64) -> f64 {
    let a2 = alpha.max(ALPHA_MIN).powi(2);
    let e = tan2_h / a2;
    if e > 700.0 {
        return 0.0;
    }
    let c2 = cos_h * cos_h;
    (-e).exp() / (PI * a2 * c2 * c2)
}

/// Smith's masking G₁ of a direction at cos θ = `cos_t` (Walter et al. 2007, eq. 27).
#[inline]
pub fn beckmann_g1(cos_t: f64, alpha: f64) -> f64 {
    if cos_t >= 1.0 {
        return 1.0;
    }
    let tan = (1.0 - cos_t * cos_t).max(0.0).sqrt() / cos_t;
    let a = 1.0 / (alpha.max(ALPHA_MIN) * tan);
    if a >= 1.6 {
        1.0
    } else {
        (3.535 * a + 2.181 * a * a) / (1.0 + 2.276 * a + 2.577 * a * a)
    }
}

/// D G₁ G₁ / (4 cos θ_i cos θ_o) from tan²θ_h, cos θ_h and the two directions' cosines (both
/// above the surface): the lobe's value for callers that have them already (the tables).
#[inline]
pub fn beckmann_lobe(tan2_h: f64, cos_h: f64, cos_i: f64, cos_o: f64, alpha: f64) -> f64 {
    beckmann_distribution(tan2_h, cos_h, alpha) * beckmann_g1(cos_i, alpha) * beckmann_g1(cos_o, alpha)
        / (4.0 * cos_i * cos_o)
}

/// The Beckmann lobe f_s for ρ_s = 1, sr⁻¹.
#[inline]
pub fn beckmann_specular(n: &Vec3, wi: &Vec3, wo: &Vec3, alpha: f64) -> f64 {
    let (cos_i, cos_o) = (n.dot(wi), n.dot(wo));
    if cos_i <= 0.0 || cos_o <= 0.0 {
        return 0.0;
    }
    let Some((tan2, cos_h)) = half_angle(n, wi, wo) else {
        return 0.0;
    };
    beckmann_lobe(tan2, cos_h, cos_i, cos_o, alpha)
}

#[cfg(test)]
mod tests {
    use super::super::test_support::{albedo, dir};
    use super::*;

    /// At the mirror direction the lobe is G₁(θ)²/(4πα² cos²θ) exactly.
    #[test]
    fn mirror_peak_closed_form() {
        let n = Vec3::y();
        let (th, a) = (0.7_f64, 0.1);
        let f = beckmann_specular(&n, &dir(th, 0.0), &dir(th, PI), a);
        let g = beckmann_g1(th.cos(), a);
        let expect = g * g / (4.0 * PI * a * a * th.cos().powi(2));
        assert!((f - expect).abs() / expect < 1e-12, "{f} vs {expect}");
        assert_eq!(g, 1.0, "a = 1/(α tan θ) = 11.8 ≥ 1.6: no masking");
    }

    /// D is normalised: ∫ D(θ_h) cos θ_h dω_h = 1.
    #[test]
    fn distribution_is_normalised() {
        for a in [0.05, 0.2, 0.5] {
            let s = albedo(&|h: &Vec3| {
                let c = h.y;
                beckmann_distribution((1.0 - c * c) / (c * c), c, a)
            });
            assert!((s - 1.0).abs() < 2e-3, "α {a}: ∫D cos = {s}");
        }
    }

    /// Directional albedo ≤ 1 at every view and close to 1 for a smooth surface near the normal;
    /// G₁ is within 1 % of Smith's exact 2/(1 + erf a + e^(−a²)/(a√π)) at a = 1 (erf 1 = 0.8427).
    #[test]
    fn albedo_is_bounded_and_g1_is_smiths() {
        let n = Vec3::y();
        // Upper bound everywhere; a smooth lobe seen along the normal keeps nearly all (→ 1 as
        // α → 0: G₂ → 1, D → δ).
        for (a, theta_o) in [(0.05, 0.0), (0.2, 0.0), (0.3, 1.0), (0.5, 1.3)] {
            let wo = dir(theta_o, 0.0);
            let s = albedo(&|wi: &Vec3| beckmann_specular(&n, wi, &wo, a));
            assert!(s <= 1.0 + 2e-3, "α {a} θ_o {theta_o}: albedo {s}");
            assert!(a > 0.05 || s > 0.97, "α {a} θ_o {theta_o}: albedo {s}");
        }
        let exact = 2.0 / (1.0 + 0.842_700_79 + (-1.0f64).exp() / PI.sqrt());
        let cos_t = 1.0 / 17f64.sqrt(); // α = 0.25, tan θ = 4: a = 1
        let g = beckmann_g1(cos_t, 0.25);
        assert!((g - exact).abs() < 0.01 * exact, "{g} vs {exact}");
    }
}
