//! The isotropic Ward reflectance model (paper §5, eq. 1; Ward 1992, "Measuring and modeling
//! anisotropic reflection", SIGGRAPH).
//!
//! f_r(ω_i, ω_o) = ρ_d/π + ρ_s · 1/√(cos θ_i cos θ_r) · exp(−tan²δ/α²) / (4π α²)
//!
//! δ is the angle between the surface normal n̂ and the half vector ĥ of ω_i and ω_o. Values are
//! per colour channel; α is shared by the channels. The returned BRDF is in sr⁻¹ and is *not*
//! multiplied by cos θ_i: callers multiply by the incident cosine and the radiance/irradiance.

use super::ALPHA_MIN;
use crate::Vec3;

/// The specular lobe of eq. 1 for ρ_s = 1: `exp(-tan²δ/α²) / (4π α² √(cos θ_i cos θ_r))`.
///
/// `n`, `wi`, `wo` are unit vectors (wi towards the light, wo towards the camera). Returns 0 when
/// either direction is below the surface.
#[inline]
pub fn ward_specular(n: &Vec3, wi: &Vec3, wo: &Vec3, alpha: f64) -> f64 {
    let cos_i = n.dot(wi);
    let cos_o = n.dot(wo);
    if cos_i <= 0.0 || cos_o <= 0.0 {
        return 0.0;
    }
    let h = wi + wo;
    let hn = h.dot(n);
    if hn <= 0.0 {
        return 0.0;
    }
    let h2 = h.norm_squared();
    // tan²δ = sin²δ / cos²δ = (|h|² − (h·n)²) / (h·n)²
    let tan2 = ((h2 - hn * hn) / (hn * hn)).max(0.0);
    let a = alpha.max(ALPHA_MIN);
    let a2 = a * a;
    let e = tan2 / a2;
    if e > 700.0 {
        return 0.0;
    }
    (-e).exp() / (4.0 * std::f64::consts::PI * a2 * (cos_i * cos_o).sqrt())
}

/// The full BRDF of eq. 1 for one channel, in sr⁻¹.
#[inline]
pub fn ward(n: &Vec3, wi: &Vec3, wo: &Vec3, rho_d: f64, rho_s: f64, alpha: f64) -> f64 {
    if n.dot(wi) <= 0.0 || n.dot(wo) <= 0.0 {
        return 0.0;
    }
    rho_d * std::f64::consts::FRAC_1_PI + rho_s * ward_specular(n, wi, wo, alpha)
}

#[cfg(test)]
mod tests {
    use super::super::test_support::dir;
    use super::*;

    /// The specular lobe at the mirror direction equals 1/(4πα² cos θ).
    #[test]
    fn mirror_peak_closed_form() {
        let n = Vec3::y();
        let th = 0.7_f64;
        let wi = dir(th, 0.0);
        let wo = dir(th, std::f64::consts::PI);
        let a = 0.1;
        let f = ward_specular(&n, &wi, &wo, a);
        let expect = 1.0 / (4.0 * std::f64::consts::PI * a * a * th.cos());
        assert!((f - expect).abs() / expect < 1e-12, "{f} vs {expect}");
    }

    /// Directional albedo of the specular lobe at normal view is ≈ 1 for small α (Ward's model is
    /// normalised in that limit) and never exceeds 1 by much; the diffuse part integrates to ρ_d.
    #[test]
    fn albedo_is_bounded() {
        let n = Vec3::y();
        let wo = dir(0.0, 0.0);
        for &a in &[0.05, 0.1, 0.2] {
            let (nt, np) = (800, 200);
            let mut sum_s = 0.0;
            let mut sum_d = 0.0;
            for i in 0..nt {
                let th = (i as f64 + 0.5) / nt as f64 * std::f64::consts::FRAC_PI_2;
                for j in 0..np {
                    let ph = (j as f64 + 0.5) / np as f64 * 2.0 * std::f64::consts::PI;
                    let wi = dir(th, ph);
                    let dw =
                        th.sin() * (std::f64::consts::FRAC_PI_2 / nt as f64) * (2.0 * std::f64::consts::PI / np as f64);
                    sum_s += ward_specular(&n, &wi, &wo, a) * th.cos() * dw;
                    sum_d += ward(&n, &wi, &wo, 1.0, 0.0, a) * th.cos() * dw;
                }
            }
            assert!((sum_d - 1.0).abs() < 1e-3, "diffuse albedo {sum_d}");
            // Ward's lobe is normalised in the small-α limit and loses energy as α grows.
            let lo = if a <= 0.05 { 0.97 } else { 0.85 };
            assert!(sum_s > lo && sum_s < 1.01, "alpha {a}: specular albedo {sum_s}");
        }
    }

    #[test]
    fn below_horizon_is_zero() {
        let n = Vec3::y();
        let wi = dir(1.7, 0.0);
        let wo = dir(0.3, 1.0);
        assert_eq!(ward(&n, &wi, &wo, 0.5, 0.5, 0.1), 0.0);
    }
}
