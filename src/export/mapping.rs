//! The maps' model → glTF 2.0 metallic-roughness + `KHR_materials_specular`: exact for a `ggx`
//! fit ([`ggx_to_gltf`]), approximate for Ward (eq. 1) and Beckmann ([`ward_to_gltf`]).
//!
//! **GGX** (`brdf::ggx`: ρ_d/π + ρ_s D V, F held at F0 = ρ_s). glTF's dielectric BRDF with
//! specular strength s (`specularFactor` × `specularTexture` A) and specular colour c
//! (`specularColorFactor` × `specularColorTexture`, ior 1.5: F0 = min(0.04 c, 1) · s, F90 = s) is
//! (1 − s · max_c Fr_c) · baseColor/π + s · Fr_c · D V with Fr_c = f_c + (1 − f_c)(1 − ω_o·ĥ)⁵,
//! f_c = min(0.04 c_c, 1). Per pixel:
//!
//! | glTF | from the GGX maps |
//! |---|---|
//! | roughness | √α (α = roughness², the same D and height-correlated V) |
//! | specular strength s | max_c ρ_s,c (`specularFactor` = the map's largest s, the texture's A = s / that) |
//! | specular colour | c = 25 ρ_s,c / s (texture ρ_s,c / s in sRGB, `specularColorFactor` 25): f_c = ρ_s,c / s ≤ 1 |
//! | baseColor | ρ_d / (1 − s) |
//! | metallic | 0 |
//!
//! The channel with the largest ρ_s has f_c = 1, so Fr_c = 1 there at every angle: glTF's
//! Fresnel mix scales the diffuse by exactly 1 − s, and a grey ρ_s reflects s · D V = ρ_s D V in
//! every channel, the maps' model exactly (up to the 8-bit textures and baseColor's clamp to 1).
//! A coloured ρ_s adds (s − ρ_s,c)(1 − ω_o·ĥ)⁵ D V in its other channels (Schlick's growth with
//! F90 = s there). The error, measured (tests below) as the relative RMS radiance of the
//! exported material against `brdf::brdf(Ggx)` under directional lights over the hemisphere, is
//! below 1 % at every view up to 60° (with the 8-bit quantisation of the textures).
//!
//! **Ward, Beckmann** (the paper's eq. 1 and Beckmann's lobe, mapped as Ward's):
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

/// The exact mapping of a GGX pixel (module docs): `f0` holds the specular colour's ratio
/// f_c = ρ_s,c / s, `specular` the strength s = max_c ρ_s,c.
pub fn ggx_to_gltf(rho_d: [f32; 3], rho_s: [f32; 3], alpha: f32) -> GltfMaterial {
    let rho_s = rho_s.map(|v| if v.is_finite() { v.clamp(0.0, 1.0) } else { 0.0 });
    let s = rho_s.iter().copied().fold(0.0, f32::max);
    let keep = (1.0 - s).max(1e-3);
    let base_color = rho_d.map(|v| if v.is_finite() { (v / keep).clamp(0.0, 1.0) } else { 0.0 });
    if s == 0.0 {
        return GltfMaterial {
            base_color,
            roughness: 1.0,
            f0: [0.0; 3],
            specular: 0.0,
        };
    }
    let a = if alpha.is_finite() { alpha.clamp(0.0, 1.0) } else { 1.0 };
    GltfMaterial {
        base_color,
        roughness: a.sqrt(),
        f0: rho_s.map(|v| v / s),
        specular: s,
    }
}

/// The mapping of the module docs for `model`'s maps: [`ggx_to_gltf`] for GGX, else
/// [`ward_to_gltf`].
pub fn to_gltf(model: crate::brdf::Model, rho_d: [f32; 3], rho_s: [f32; 3], alpha: f32) -> GltfMaterial {
    match model {
        crate::brdf::Model::Ggx => ggx_to_gltf(rho_d, rho_s, alpha),
        _ => ward_to_gltf(rho_d, rho_s, alpha),
    }
}

/// The Ward mapping of the module docs.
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

    /// A material as the textures hold it: base colour and specular colour 8-bit sRGB,
    /// roughness 8-bit linear, strength 8-bit linear as a fraction of `factor`.
    fn quantised(m: &GltfMaterial, factor: f32) -> GltfMaterial {
        use crate::image_io::{srgb_encode, to_u8};
        let srgb = |v: f32| crate::image_io::srgb_to_linear(to_u8(srgb_encode(v)) as f64 / 255.0) as f32;
        let lin = |v: f32| to_u8(v) as f32 / 255.0;
        GltfMaterial {
            base_color: m.base_color.map(srgb),
            roughness: lin(m.roughness),
            f0: m.f0.map(srgb),
            specular: lin(m.specular / factor) * factor,
        }
    }

    /// Relative RMS difference, channel `c`, of the GGX maps' BRDF (`brdf::brdf(Ggx)`) and of
    /// the exported material (quantised as the textures, strength factor `factor`) under unit
    /// directional lights on a 24 × 48 grid over the hemisphere, seen from `theta_o_deg`.
    fn ggx_export_error(rho_d: [f32; 3], rho_s: [f32; 3], alpha: f32, theta_o_deg: f64, factor: f32, c: usize) -> f64 {
        let m = quantised(&ggx_to_gltf(rho_d, rho_s, alpha), factor);
        let n = Vec3::y();
        let wo = dir(theta_o_deg.to_radians(), 0.0);
        let (mut num, mut den) = (0.0, 0.0);
        for i in 0..24 {
            let cos_t = (i as f64 + 0.5) / 24.0;
            for j in 0..48 {
                let wi = dir(cos_t.acos(), (j as f64 + 0.5) / 48.0 * 2.0 * PI);
                let (d, s, a) = (rho_d[c] as f64, rho_s[c] as f64, alpha as f64);
                let want = crate::brdf::brdf(crate::brdf::Model::Ggx, &n, &wi, &wo, d, s, a) * cos_t;
                let got = gltf_brdf(&m, &n, &wi, &wo, c) * cos_t;
                num += (want - got).powi(2);
                den += want * want;
            }
        }
        (num / den).sqrt()
    }

    /// A GGX fit exports exactly: ≤ 1 % relative RMS at every view up to 60° for the test card's
    /// materials (grey ρ_s) and the thumbprint's coloured ρ_s, every channel, with the 8-bit
    /// textures (strength factor: the materials' largest ρ_s, as the exporter sets it).
    #[test]
    fn ggx_export_is_exact() {
        let mut mats: Vec<([f32; 3], [f32; 3], f32)> =
            MATERIALS.iter().map(|&(_, d, s, a)| ([d; 3], [s; 3], a)).collect();
        mats.push(([0.03, 0.03, 0.035], [0.075, 0.07, 0.065], 0.27));
        let factor = mats.iter().flat_map(|m| m.1).fold(0.0, f32::max);
        let mut worst: f64 = 0.0;
        for (d, s, a) in mats {
            for view in [0.0, 15.0, 30.0, 45.0, 60.0] {
                for c in 0..3 {
                    worst = worst.max(ggx_export_error(d, s, a, view, factor, c));
                }
            }
        }
        eprintln!("GGX export: worst relative RMS {:.3} % up to 60°", 100.0 * worst);
        assert!(worst <= 0.01, "worst relative RMS {worst}");
        // Unquantised and grey: the same function.
        let m = ggx_to_gltf([0.4; 3], [0.08; 3], 0.05);
        let (n, wi, wo) = (Vec3::y(), dir(0.5, PI), dir(0.45, 0.1));
        let want = crate::brdf::brdf(crate::brdf::Model::Ggx, &n, &wi, &wo, 0.4, 0.08, 0.05);
        let got = gltf_brdf(&m, &n, &wi, &wo, 1);
        assert!((got - want).abs() < 1e-5 * want, "{got} vs {want}");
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
