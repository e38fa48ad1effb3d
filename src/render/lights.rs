//! Point and directional lights for the fast renderer (paper §9, eq. 1), f32.
//!
//! Each light gives the surface an irradiance E_c at normal incidence (a point light: I_c / r²,
//! I_c its radiant intensity and r the distance; a directional light: its E_c directly) from the
//! direction ω_i. The outgoing radiance adds
//!
//! - reflection (light and viewer on the same side of the surface):
//!   L_c += f_r,c(ω_i, ω_o) · E_c · (n̂·ω_i), f_r the Ward BRDF of eq. 1 in sr⁻¹;
//! - transmission (light behind the surface, paper §8's diffuse translucency):
//!   L_c += ρ_trans,c / π · E_c · |n̂·ω_i|.
//!
//! Units are whatever the intensities are in; the output is linear radiance in those units.
//! No shadows. The f64 reference for point lights is [`super::point`].

use super::vec3f::{dot, sub, V3};
use super::view::Surface;
use super::PointLight;
use crate::{LlsError, Result, Vec3};

/// A light at infinity.
#[derive(Clone, Debug, PartialEq)]
pub struct DirLight {
    /// Unit direction from the surface towards the light (world frame).
    pub to_light: Vec3,
    /// Irradiance per channel on a surface facing the light (arbitrary units).
    pub irradiance: [f64; 3],
}

/// Any light the fast renderer takes.
#[derive(Clone, Debug, PartialEq)]
pub enum Light {
    /// A point light (inverse-square falloff).
    Point(PointLight),
    /// A light at infinity.
    Directional(DirLight),
}

/// Parses `X,Y,Z` (direction towards the light, any length), `X,Y,Z,E` or `X,Y,Z,R,G,B`
/// (irradiance at normal incidence; default 1).
pub fn parse_dir_light(s: &str) -> Result<DirLight> {
    let bad = |problem: String| LlsError::setting("dir-light", format!("`{s}`: {problem}"));
    let v = s
        .split(',')
        .map(|t| match t.trim().parse::<f64>() {
            Ok(x) if x.is_finite() => Ok(x),
            _ => Err(bad(format!("`{}` is not a finite number", t.trim()))),
        })
        .collect::<Result<Vec<f64>>>()?;
    let irradiance = match v.len() {
        3 => [1.0; 3],
        4 => [v[3]; 3],
        6 => [v[3], v[4], v[5]],
        n => return Err(bad(format!("expected X,Y,Z[,E] or X,Y,Z,R,G,B, found {n} values"))),
    };
    let d = Vec3::new(v[0], v[1], v[2]);
    if d.norm() == 0.0 {
        return Err(bad("the direction is zero".into()));
    }
    if irradiance.iter().any(|&e| e < 0.0) {
        return Err(bad("irradiances must be ≥ 0".into()));
    }
    Ok(DirLight {
        to_light: d.normalize(),
        irradiance,
    })
}

/// A light reduced to what the per-pixel loop needs.
#[derive(Clone, Copy, Debug)]
pub(crate) enum LightF {
    /// Position (mm) and intensity.
    Point([f32; 3], V3),
    /// Unit direction to the light and irradiance.
    Dir(V3, V3),
}

impl From<&Light> for LightF {
    fn from(l: &Light) -> Self {
        let f = |a: [f64; 3]| a.map(|x| x as f32);
        match l {
            Light::Point(p) => LightF::Point(super::vec3f::from64(&p.position_mm), f(p.intensity)),
            Light::Directional(d) => LightF::Dir(super::vec3f::from64(&d.to_light), f(d.irradiance)),
        }
    }
}

/// e^(−x) for 0 ≤ x ≤ 80, as 2^(−x log₂e) with the integer part in the exponent bits and a
/// degree-6 Taylor polynomial for the fraction in [−½, ½] (relative error < 1e-5, from rounding x log₂e), about three
/// times faster than `f32::exp` in the relighting loop.
#[inline]
pub(crate) fn exp_neg(x: f32) -> f32 {
    let y = -x * std::f32::consts::LOG2_E;
    let n = y.round();
    let f = y - n;
    let l = std::f32::consts::LN_2;
    let p = 1.0
        + f * (l + f
            * (l * l / 2.0
                + f * (l * l * l / 6.0
                    + f * (l * l * l * l / 24.0 + f * (l.powi(5) / 120.0 + f * l.powi(6) / 720.0)))));
    f32::from_bits(((n as i32 + 127) as u32) << 23) * p
}

/// Radiance at output pixel `o` of `s` from `lights`. Ward's lobe is evaluated as
/// exp(−tan²δ/α²) · [1/(4π α² √cos θ_o)] / √cos θ_i with the bracket precomputed per pixel
/// ([`Surface::spec_norm`]); exponents beyond 30 (a factor 1e-13) are skipped. GGX's and
/// Beckmann's lobes ([`Surface::model`]), and a second lobe ([`Surface::second`]), are
/// evaluated by `brdf::specular` in f64.
#[inline]
pub(crate) fn shade_direct(s: &Surface, o: usize, lights: &[LightF]) -> V3 {
    let (p, n, wo) = (s.position_mm[o], s.normal(o), s.to_viewer(o));
    let (rd, rs) = (s.rho_d[o], s.rho_s[o]);
    let (spec_norm, inv_a2) = (s.spec_norm[o], s.inv_alpha2[o]);
    let front = spec_norm > 0.0;
    let mut l = [0.0f32; 3];
    for light in lights {
        let (wi, e) = match *light {
            LightF::Point(pos, i) => {
                let d = sub(pos, p);
                let r2 = dot(d, d);
                if r2 <= 0.0 {
                    continue;
                }
                let inv_r = 1.0 / r2.sqrt();
                let inv_r2 = inv_r * inv_r;
                (
                    [d[0] * inv_r, d[1] * inv_r, d[2] * inv_r],
                    [i[0] * inv_r2, i[1] * inv_r2, i[2] * inv_r2],
                )
            }
            LightF::Dir(wi, e) => (wi, e),
        };
        let cos_i = dot(n, wi);
        if cos_i > 0.0 && front {
            let h = [wi[0] + wo[0], wi[1] + wo[1], wi[2] + wo[2]];
            let hn = dot(h, n);
            let mut lobe = 0.0;
            if s.model != crate::brdf::Model::Ward {
                let v = |a: V3| crate::Vec3::new(a[0] as f64, a[1] as f64, a[2] as f64);
                lobe = crate::brdf::specular(s.model, &v(n), &v(wi), &v(wo), s.alpha[o] as f64) as f32;
            } else if hn > 0.0 {
                let hn2 = hn * hn;
                let x = (dot(h, h) - hn2).max(0.0) * inv_a2;
                if x < 30.0 * hn2 {
                    lobe = exp_neg(x / hn2) * spec_norm / cos_i.sqrt();
                }
            }
            for c in 0..3 {
                l[c] += (rd[c] * std::f32::consts::FRAC_1_PI + rs[c] * lobe) * e[c] * cos_i;
            }
            if let Some((rs2, a2)) = s
                .second
                .as_ref()
                .map(|v| v[o])
                .filter(|(r, _)| r.iter().any(|&x| x > 0.0))
            {
                let v = |a: V3| crate::Vec3::new(a[0] as f64, a[1] as f64, a[2] as f64);
                let lobe2 = crate::brdf::specular(s.model, &v(n), &v(wi), &v(wo), a2 as f64) as f32;
                for c in 0..3 {
                    l[c] += rs2[c] * lobe2 * e[c] * cos_i;
                }
            }
        } else if cos_i != 0.0 && (cos_i > 0.0) != (dot(n, wo) > 0.0) {
            if let Some(t) = &s.rho_trans {
                for c in 0..3 {
                    l[c] += t[o][c] * std::f32::consts::FRAC_1_PI * e[c] * cos_i.abs();
                }
            }
        }
    }
    l
}

#[cfg(test)]
mod tests {
    #[test]
    fn exp_neg_is_accurate() {
        for k in 0..=8000 {
            let x = k as f32 * 0.01;
            let (a, b) = (super::exp_neg(x), (-x).exp());
            assert!((a - b).abs() <= 1e-5 * b, "{x}: {a} vs {b}");
        }
    }
}
