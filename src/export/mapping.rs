//! Ward (paper §5, eq. 1) → glTF 2.0 metallic-roughness + `KHR_materials_specular`.
//!
//! Ward's lobe exp(−tan²δ/α²)/(4πα²√(cos θ_i cos θ_o)) has the Beckmann distribution's shape
//! with slope m = α, and a Beckmann lobe is matched near its peak by GGX with the same width, so
//! per pixel (values linear):
//!
//! | glTF | from Ward |
//! |---|---|
//! | α_GGX = roughness² | k·α with k = [`ROUGHNESS_SCALE`] = 1, so roughness = √α (clamped to [0, 1]) |
//! | dielectric F0 (`KHR_materials_specular` colour × 0.04 for ior 1.5) | ρ_s per channel, clamped to [0, 1]; written as specularColorTexture = ρ_s (sRGB) with specularColorFactor = 25 = 1/0.04 and specularFactor = 1 |
//! | baseColor | ρ_d / (1 − max_c F0_c), clamped to [0, 1] (glTF's Fresnel mix scales the diffuse by 1 − max F) |
//! | metallic | 0 |
//! | specular strength (`KHR_materials_specular`'s specularTexture A × specularFactor) | 1; 0 where the pixel has no lobe |
//!
//! **No lobe.** A pixel whose ρ_s is 0 in every channel (the fit's "diffuse only", mask bit 8,
//! reports ρ_s = 0; its α is meaningless, usually 0) becomes roughness 1, F0 = 0 and specular
//! strength 0. The strength scales both F0 and F90 of glTF's Fresnel term, so with the extension
//! the pixel is exactly Lambertian, as Ward with ρ_s = 0 (α = 0 would instead read as a mirror
//! whose Schlick term still reflects at grazing angles). Roughness 1 rather than the neighbours' α:
//! the fit found no lobe there, and a neighbour's α would invent one, sharp at grazing angles, in
//! every renderer that ignores the extension (its F0 = 0.04, F90 = 1); roughness 1 spreads that
//! default reflection flat over the hemisphere, so it shows no highlight.
//!
//! The mapping is approximate: glTF's Schlick Fresnel grows towards grazing angles and its
//! Smith-GGX lobe reflects ≈ F0 at every view, while Ward's reflects ≈ ρ_s cos θ_o. Its error,
//! measured by rendering both models under the same directional lights (tests below), is given in
//! `docs/export.md` and `docs/figures.md`.

/// α_GGX = ROUGHNESS_SCALE · α_Ward.
pub const ROUGHNESS_SCALE: f32 = 1.0;

/// One pixel's glTF material parameters (linear values).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GltfMaterial {
    /// Base colour (linear), glTF's diffuse albedo.
    pub base_color: [f32; 3],
    /// Perceptual roughness (α_GGX = roughness²).
    pub roughness: f32,
    /// Dielectric F0 per channel.
    pub f0: [f32; 3],
    /// `KHR_materials_specular`'s specular strength: 1, or 0 for a pixel without a lobe.
    pub specular: f32,
}

/// The mapping of the module docs.
pub fn ward_to_gltf(rho_d: [f32; 3], rho_s: [f32; 3], alpha: f32) -> GltfMaterial {
    let f0 = rho_s.map(|v| if v.is_finite() { v.clamp(0.0, 1.0) } else { 0.0 });
    if f0.iter().all(|&v| v == 0.0) {
        return GltfMaterial {
            base_color: rho_d.map(|v| if v.is_finite() { v.clamp(0.0, 1.0) } else { 0.0 }),
            roughness: 1.0,
            f0,
            specular: 0.0,
        };
    }
    let keep = (1.0 - f0.iter().copied().fold(0.0, f32::max)).max(1e-3);
    let base_color = rho_d.map(|v| if v.is_finite() { (v / keep).clamp(0.0, 1.0) } else { 0.0 });
    let a = if alpha.is_finite() {
        (ROUGHNESS_SCALE * alpha).clamp(0.0, 1.0)
    } else {
        1.0
    };
    GltfMaterial {
        base_color,
        roughness: a.sqrt(),
        f0,
        specular: 1.0,
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::Vec3;
    use std::f64::consts::PI;

    /// glTF 2.0's BRDF for metallic = 0 with `KHR_materials_specular` (specular strength s):
    /// (1 − max F)·baseColor/π + F·D·V, Schlick F with F0·s and F90 = s, GGX D and
    /// height-correlated Smith V, α = roughness². Per channel `c`.
    pub(crate) fn gltf_brdf(m: &GltfMaterial, n: &Vec3, wi: &Vec3, wo: &Vec3, c: usize) -> f64 {
        let (nl, nv) = (n.dot(wi), n.dot(wo));
        if nl <= 0.0 || nv <= 0.0 {
            return 0.0;
        }
        let h = (wi + wo).normalize();
        let (nh, vh) = (n.dot(&h), wo.dot(&h).abs());
        let a = (m.roughness as f64).powi(2).max(1e-4);
        let a2 = a * a;
        let d = a2 / (PI * (nh * nh * (a2 - 1.0) + 1.0).powi(2));
        let v = 0.5 / (nl * (nv * nv * (1.0 - a2) + a2).sqrt() + nv * (nl * nl * (1.0 - a2) + a2).sqrt());
        let s = m.specular as f64;
        let schlick = |f0: f64| s * (f0 + (1.0 - f0) * (1.0 - vh).powi(5));
        let f = m.f0.map(|x| schlick(x as f64));
        let fmax = f.iter().copied().fold(0.0, f64::max);
        (1.0 - fmax) * m.base_color[c] as f64 / PI + f[c] * d * v
    }

    fn dir(theta: f64, phi: f64) -> Vec3 {
        Vec3::new(theta.sin() * phi.cos(), theta.cos(), theta.sin() * phi.sin())
    }

    /// Relative RMS difference of the radiance of Ward and of its glTF mapping (green channel)
    /// under unit directional lights on a 24 × 48 grid over the upper hemisphere (uniform in
    /// cos θ_i), seen from `theta_o_deg`.
    pub(crate) fn mapping_error(rho_d: f32, rho_s: f32, alpha: f32, theta_o_deg: f64) -> f64 {
        let m = ward_to_gltf([rho_d; 3], [rho_s; 3], alpha);
        let n = Vec3::y();
        let wo = dir(theta_o_deg.to_radians(), 0.0);
        let (mut num, mut den) = (0.0, 0.0);
        for i in 0..24 {
            let cos_t = (i as f64 + 0.5) / 24.0;
            for j in 0..48 {
                let wi = dir(cos_t.acos(), (j as f64 + 0.5) / 48.0 * 2.0 * PI);
                let w = crate::brdf::ward(&n, &wi, &wo, rho_d as f64, rho_s as f64, alpha as f64) * cos_t;
                let g = gltf_brdf(&m, &n, &wi, &wo, 1) * cos_t;
                num += (w - g).powi(2);
                den += w * w;
            }
        }
        (num / den).sqrt()
    }

    /// The materials of the test card (paper Fig. 11): (name, ρ_d, ρ_s, α).
    pub(crate) const MATERIALS: [(&str, f32, f32, f32); 4] = [
        ("black toner", 0.03, 0.05, 0.18),
        ("glossy decal", 0.4, 0.08, 0.05),
        ("satin", 0.5, 0.15, 0.2),
        ("rough", 0.3, 0.2, 0.3),
    ];

    #[test]
    fn mapping_error_figure() {
        let mut worst: f64 = 0.0;
        for (name, d, s, a) in MATERIALS {
            let e: Vec<f64> = [0.0, 30.0, 55.0].iter().map(|&t| mapping_error(d, s, a, t)).collect();
            eprintln!(
                "mapping error {name}: {:.1} % at 0°, {:.1} % at 30°, {:.1} % at 55°",
                100.0 * e[0],
                100.0 * e[1],
                100.0 * e[2]
            );
            worst = worst.max(e[0]).max(e[1]);
        }
        assert!(worst < 0.25, "worst relative RMS error up to 30° view: {worst}");
    }

    #[test]
    fn mapping_clamps_and_is_finite() {
        let m = ward_to_gltf([2.0, f32::NAN, 0.5], [0.2, 1.5, -1.0], 4.0);
        assert_eq!(m.f0, [0.2, 1.0, 0.0]);
        assert!(m.base_color.iter().all(|v| (0.0..=1.0).contains(v)));
        assert_eq!(m.roughness, 1.0);
        assert_eq!(m.specular, 1.0);
    }

    /// A pixel without a lobe (ρ_s = 0, whatever its α) is exported as roughness 1, F0 = 0,
    /// specular strength 0, and glTF's BRDF is then Ward's (Lambertian) at every view, grazing
    /// ones included; with α = 0 and strength 1 (what was exported before) it is not.
    #[test]
    fn no_lobe_is_lambertian() {
        for alpha in [0.0, 0.05, f32::NAN] {
            let m = ward_to_gltf([0.4, 0.3, 0.2], [0.0; 3], alpha);
            assert_eq!((m.roughness, m.f0, m.specular), (1.0, [0.0; 3], 0.0));
            assert_eq!(m.base_color, [0.4, 0.3, 0.2]);
        }
        for view in [0.0, 55.0, 80.0] {
            let e = mapping_error(0.4, 0.0, 0.0, view);
            assert!(e < 1e-6, "view {view}°: relative RMS {e}");
        }
        let mirror = GltfMaterial {
            base_color: [0.4; 3],
            roughness: 0.0,
            f0: [0.0; 3],
            specular: 1.0,
        };
        let (n, wo) = (Vec3::y(), dir(80f64.to_radians(), 0.0));
        let wi = dir(80f64.to_radians(), PI);
        let lambert = 0.4 / PI;
        assert!(
            gltf_brdf(&mirror, &n, &wi, &wo, 1) > 10.0 * lambert,
            "the mirror reflects at grazing angles"
        );
    }
}
