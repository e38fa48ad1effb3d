//! The reflectance models a fit can use: one-parameter families of specular lobes
//! f_s(ω_i, ω_o; α) × ρ_s beside the Lambertian ρ_d/π, one model per file (as Mitsuba keeps one
//! BSDF per file):
//!
//! - [`ward`] — the isotropic Ward model of the paper (§5, eq. 1);
//! - [`ggx`] — isotropic GGX / Trowbridge–Reitz with the height-correlated Smith masking (Walter
//!   et al. 2007; Heitz 2014), glTF 2.0's specular lobe with α = roughness²;
//! - [`beckmann`] — Beckmann's distribution with its Smith masking (Walter et al. 2007).
//!
//! **How ρ_s enters.** For every model f_r = ρ_d/π + ρ_s · f_s(ω_i, ω_o; α), per colour channel,
//! α shared by the channels: linear in (ρ_d, ρ_s), so the fit's closed-form linear part per α
//! (§6.2–6.3) holds unchanged. For GGX ρ_s is the Fresnel reflectance F0 at normal incidence
//! (the glTF convention F0 = ρ_s), and the Fresnel factor is held at F0 over the lobe: Schlick's
//! (1994) angular term F0 + (F90 − F0)(1 − ω_o·ĥ)⁵ is taken with F90 = F0. Deviation from the
//! issue's "Schlick Fresnel": with glTF's F90 = 1 the lobe is affine, not linear, in ρ_s
//! (F0 + (1 − F0)(1 − ω_o·ĥ)⁵) and the per-α closed form would no longer exist; over a trace the
//! lobe is seen near ω_o·ĥ = cos θ_r, where (1 − cos θ_r)⁵ is 4.5·10⁻⁵ at θ_r = 30° and 0.03 at
//! 60°. The glTF export reproduces F90 = F0 exactly for a grey ρ_s (`export::mapping`).
//! Beckmann carries no Fresnel factor (ρ_s scales the lobe, as in eq. 1).
//!
//! Every function returns a BRDF in sr⁻¹, *not* multiplied by cos θ_i, and 0 when ω_i or ω_o is
//! below the surface. `n`, `wi`, `wo` are unit vectors (wi towards the light, wo towards the
//! camera).

pub mod beckmann;
pub mod ggx;
pub mod ward;

pub use ward::{ward, ward_specular};

use crate::Vec3;

/// Smallest roughness a model is evaluated at; below it the lobe is a numerical delta.
pub const ALPHA_MIN: f64 = 1e-3;

/// The reflectance model a fit's maps hold (`maps.toml`'s `model`): the family of specular lobes
/// f_s(ω_i, ω_o; α) × ρ_s the tables integrate and every consumer evaluates.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Model {
    /// The isotropic Ward model of eq. 1 (the paper's).
    #[default]
    Ward,
    /// Isotropic GGX with the height-correlated Smith masking, F = F0 = ρ_s ([`ggx`]).
    Ggx,
    /// Beckmann with the Smith masking ([`beckmann`]).
    Beckmann,
}

impl Model {
    /// Every model, in the order `--model` lists them.
    pub const ALL: [Model; 3] = [Model::Ward, Model::Ggx, Model::Beckmann];

    /// The name written in `maps.toml` and taken by `--model`.
    pub fn name(self) -> &'static str {
        match self {
            Model::Ward => "ward",
            Model::Ggx => "ggx",
            Model::Beckmann => "beckmann",
        }
    }

    /// The model called `name` (as [`Model::name`] writes it), or None.
    pub fn from_name(name: &str) -> Option<Model> {
        Model::ALL.into_iter().find(|m| m.name() == name)
    }
}

/// The model's specular lobe f_s(ω_i, ω_o; α) for ρ_s = 1, sr⁻¹.
#[inline]
pub fn specular(model: Model, n: &Vec3, wi: &Vec3, wo: &Vec3, alpha: f64) -> f64 {
    match model {
        Model::Ward => ward::ward_specular(n, wi, wo, alpha),
        Model::Ggx => ggx::ggx_specular(n, wi, wo, alpha),
        Model::Beckmann => beckmann::beckmann_specular(n, wi, wo, alpha),
    }
}

/// The model's full BRDF for one channel, ρ_d/π + ρ_s f_s, sr⁻¹.
#[inline]
pub fn brdf(model: Model, n: &Vec3, wi: &Vec3, wo: &Vec3, rho_d: f64, rho_s: f64, alpha: f64) -> f64 {
    if n.dot(wi) <= 0.0 || n.dot(wo) <= 0.0 {
        return 0.0;
    }
    rho_d * std::f64::consts::FRAC_1_PI + rho_s * specular(model, n, wi, wo, alpha)
}

/// tan²θ_h and cos θ_h of the half vector ĥ of `wi` and `wo` about `n` (None when ĥ is below the
/// surface): the quantity every lobe here depends on.
#[inline]
pub fn half_angle(n: &Vec3, wi: &Vec3, wo: &Vec3) -> Option<(f64, f64)> {
    let h = wi + wo;
    let hn = h.dot(n);
    if hn <= 0.0 {
        return None;
    }
    let h2 = h.norm_squared();
    let tan2 = ((h2 - hn * hn) / (hn * hn)).max(0.0);
    Some((tan2, hn / h2.sqrt()))
}

#[cfg(test)]
pub(crate) mod test_support {
    use crate::Vec3;
    use std::f64::consts::{FRAC_PI_2, PI};

    /// The unit direction at polar angle `theta` from +y and azimuth `phi`.
    pub fn dir(theta: f64, phi: f64) -> Vec3 {
        Vec3::new(theta.sin() * phi.cos(), theta.cos(), theta.sin() * phi.sin())
    }

    /// ∫ f(ω_i) cos θ_i dω_i over the upper hemisphere (n = +y) by midpoints, 1600 × 400.
    pub fn albedo(f: &dyn Fn(&Vec3) -> f64) -> f64 {
        let (nt, np) = (1600, 400);
        let mut sum = 0.0;
        for i in 0..nt {
            let th = (i as f64 + 0.5) / nt as f64 * FRAC_PI_2;
            let dw = th.sin() * (FRAC_PI_2 / nt as f64) * (2.0 * PI / np as f64);
            for j in 0..np {
                let wi = dir(th, (j as f64 + 0.5) / np as f64 * 2.0 * PI);
                sum += f(&wi) * th.cos() * dw;
            }
        }
        sum
    }
}

#[cfg(test)]
mod tests {
    use super::test_support::dir;
    use super::*;

    #[test]
    fn names_round_trip() {
        for m in Model::ALL {
            assert_eq!(Model::from_name(m.name()), Some(m));
        }
        assert_eq!(Model::from_name("phong"), None);
    }

    /// Every model is reciprocal, f(ω_i, ω_o) = f(ω_o, ω_i), and zero below the horizon.
    #[test]
    fn reciprocal_and_zero_below() {
        let n = Vec3::y();
        let (a, b) = (dir(0.4, 0.3), dir(1.1, 2.5));
        for m in Model::ALL {
            let (f, g) = (brdf(m, &n, &a, &b, 0.3, 0.6, 0.15), brdf(m, &n, &b, &a, 0.3, 0.6, 0.15));
            assert!((f - g).abs() < 1e-12 * f, "{m:?}: {f} vs {g}");
            assert_eq!(brdf(m, &n, &dir(1.7, 0.0), &b, 0.5, 0.5, 0.1), 0.0);
        }
    }

    /// All three lobes have the same peak 1/(4πα²) at normal incidence and view.
    #[test]
    fn normal_peak_is_common() {
        let n = Vec3::y();
        for m in Model::ALL {
            for a in [0.05, 0.2] {
                let f = specular(m, &n, &n, &n, a);
                let want = 1.0 / (4.0 * std::f64::consts::PI * a * a);
                assert!((f - want).abs() < 1e-9 * want, "{m:?} α {a}: {f} vs {want}");
            }
        }
    }
}
