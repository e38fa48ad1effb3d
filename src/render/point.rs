//! The reference point-light renderer (f64, capture camera only; paper §9: rendering the recovered
//! reflectance under novel illumination), seen from the capture camera.
//!
//! For each pixel the surface point P is the camera ray meeting the displaced surface
//! ([`Maps::surface_point`]), the normal n̂ comes from the normal map (or +y), ω_o points to the
//! camera. Each light adds
//!
//! L_c += f_r,c(ω_i, ω_o) · I_c · max(0, n̂·ω_i) / r²
//!
//! with f_r the BRDF of the maps' model ([`Maps::model`], [`crate::brdf::brdf`], in sr⁻¹: eq. 1
//! for Ward, GGX's or Beckmann's lobe otherwise; plus the second lobe ρ_s2 f_s(α2) where the
//! maps have one, [`Maps::second_lobe`]), I_c the light's radiant
//! intensity (arbitrary units per channel) and r the distance from P to the light: I·cosθ_i/r² is
//! the irradiance. The output is linear HDR radiance in those units, row-major like the maps.
//!
//! Limitations: no shadows or interreflection, translucency is ignored (lights are above the
//! surface), and pixels are sampled once at their centre (no antialiasing).

use crate::maps::Maps;
use crate::{brdf, LlsError, Result, Vec3};
use rayon::prelude::*;

/// An isotropic point light.
#[derive(Clone, Debug, PartialEq)]
pub struct PointLight {
    /// Position in world millimetres.
    pub position_mm: Vec3,
    /// Radiant intensity per channel (arbitrary units); irradiance at distance r is I·cosθ_i/r².
    pub intensity: [f64; 3],
}

/// Renders `maps` from its camera under `lights`: linear RGB radiance per pixel, row-major.
/// Pixels whose ray misses the surface are black.
pub fn render_point_lights(maps: &Maps, lights: &[PointLight]) -> Vec<[f32; 3]> {
    let w = maps.width();
    let mut out = vec![[0.0f32; 3]; w * maps.height()];
    if w == 0 {
        return out;
    }
    out.par_chunks_mut(w).enumerate().for_each(|(j, row)| {
        for (i, px) in row.iter_mut().enumerate() {
            *px = shade_pixel(maps, i, j, lights);
        }
    });
    out
}

/// The radiance of pixel (i, j) under `lights`.
fn shade_pixel(maps: &Maps, i: usize, j: usize, lights: &[PointLight]) -> [f32; 3] {
    let Some(p) = maps.surface_point(i, j) else {
        return [0.0; 3];
    };
    let k = j * maps.width() + i;
    let n = maps.normal_at(k);
    let wo = maps.camera.dir_to_camera(&p);
    let m = &maps.material;
    let (rho_d, rho_s, alpha) = (m.rho_d[k], m.rho_s[k], m.alpha[k] as f64);
    // The second lobe where the maps have one (ρ_s2 = 0: none).
    let second = maps
        .second_lobe
        .as_ref()
        .map(|s| (s.rho_s[k], s.alpha[k] as f64))
        .filter(|(r, _)| r.iter().any(|&v| v > 0.0));
    let model = maps.model;
    let mut l = [0.0f64; 3];
    for light in lights {
        let to_light = light.position_mm - p;
        let r2 = to_light.norm_squared();
        if r2 <= 0.0 {
            continue;
        }
        let wi = to_light / r2.sqrt();
        let cos_i = n.dot(&wi);
        if cos_i <= 0.0 {
            continue;
        }
        let lobe = brdf::specular(model, &n, &wi, &wo, alpha);
        let lobe2 = second.map(|(r, a)| (r, brdf::specular(model, &n, &wi, &wo, a)));
        for c in 0..3 {
            let mut f = rho_d[c] as f64 * std::f64::consts::FRAC_1_PI + rho_s[c] as f64 * lobe;
            if let Some((r, l)) = lobe2 {
                f += r[c] as f64 * l;
            }
            l[c] += f * light.intensity[c] * cos_i / r2;
        }
    }
    l.map(|v| v as f32)
}

/// Parses a light given as `X,Y,Z` (mm), `X,Y,Z,I` (grey intensity) or `X,Y,Z,R,G,B`.
///
/// Without an intensity, I = |P|² (P the position): the light then gives unit irradiance at
/// normal incidence at the world origin, whatever its distance.
pub fn parse_point_light(s: &str) -> Result<PointLight> {
    let bad = |problem: String| LlsError::setting("light", format!("`{s}`: {problem}"));
    let values = s
        .split(',')
        .map(|t| {
            let t = t.trim();
            match t.parse::<f64>() {
                Ok(v) if v.is_finite() => Ok(v),
                _ => Err(bad(format!("`{t}` is not a finite number"))),
            }
        })
        .collect::<Result<Vec<f64>>>()?;
    let position_mm = match values.len() {
        3 | 4 | 6 => Vec3::new(values[0], values[1], values[2]),
        n => {
            return Err(bad(format!(
                "expected X,Y,Z[,I] or X,Y,Z,R,G,B in mm, found {n} values"
            )))
        }
    };
    let intensity = match values.len() {
        4 => [values[3]; 3],
        6 => [values[3], values[4], values[5]],
        _ => {
            let i = position_mm.norm_squared();
            if i == 0.0 {
                return Err(bad("a light at the origin needs an explicit intensity".into()));
            }
            [i; 3]
        }
    };
    if intensity.iter().any(|&v| v < 0.0) {
        return Err(bad("intensities must be ≥ 0".into()));
    }
    Ok(PointLight { position_mm, intensity })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    const W: usize = 9;
    const H: usize = 7;

    fn uniform_maps(rho_d: f32, rho_s: f32, alpha: f32) -> Maps {
        super::super::tests::uniform_maps_of_size(W, H, rho_d, rho_s, alpha)
    }

    fn rel(a: f64, b: f64) -> f64 {
        (a - b).abs() / b.abs()
    }

    #[test]
    fn diffuse_under_overhead_light() {
        let maps = uniform_maps(0.5, 0.0, 0.1);
        let (i, j) = (2, 5);
        let p = maps.surface_point(i, j).unwrap();
        let r = 300.0;
        let light = PointLight {
            position_mm: p + Vec3::new(0.0, r, 0.0),
            intensity: [1e5, 2e5, 3e5],
        };
        let img = render_point_lights(&maps, &[light]);
        for (c, &got) in img[j * W + i].iter().enumerate() {
            let got = got as f64;
            let expect = 0.5 / PI * 1e5 * (c + 1) as f64 / (r * r);
            assert!(rel(got, expect) < 1e-6, "channel {c}: {got} vs {expect}");
        }
    }

    /// Eq. 1 evaluated from angles, independently of `brdf::ward`.
    fn ward_from_angles(n: Vec3, wi: Vec3, wo: Vec3, rho_d: f64, rho_s: f64, alpha: f64) -> f64 {
        let (ti, tr) = (n.dot(&wi).acos(), n.dot(&wo).acos());
        let h = (wi + wo).normalize();
        let delta = n.dot(&h).clamp(-1.0, 1.0).acos();
        let lobe = (-(delta.tan() / alpha).powi(2)).exp() / (4.0 * PI * alpha * alpha);
        rho_d / PI + rho_s * lobe / (ti.cos() * tr.cos()).sqrt()
    }

    #[test]
    fn ward_patch_matches_eq1() {
        let (rho_d, rho_s, alpha) = (0.2f32, 0.6f32, 0.15f32);
        let maps = uniform_maps(rho_d, rho_s, alpha);
        let (i, j) = (6, 2);
        let p = maps.surface_point(i, j).unwrap();
        // A light near the mirror direction of the camera, so the lobe matters.
        let light_pos = Vec3::new(30.0, 400.0, -250.0);
        let intensity = 5e4;
        let img = render_point_lights(
            &maps,
            &[PointLight {
                position_mm: light_pos,
                intensity: [intensity; 3],
            }],
        );
        let n = Vec3::y();
        let d = light_pos - p;
        let r2 = d.norm_squared();
        let wi = d.normalize();
        let wo = (maps.camera.position_mm - p).normalize();
        let f = ward_from_angles(n, wi, wo, rho_d as f64, rho_s as f64, alpha as f64);
        let expect = f * intensity * n.dot(&wi) / r2;
        let diffuse_only = rho_d as f64 / PI * intensity * n.dot(&wi) / r2;
        assert!(expect > 1.5 * diffuse_only, "test light should see the specular lobe");
        let got = img[j * W + i][1] as f64;
        assert!(rel(got, expect) < 1e-5, "{got} vs {expect}");
    }

    /// Maps holding `ggx` are rendered with GGX's lobe, D·V from the angles (glTF's form).
    #[test]
    fn ggx_patch_matches_its_formula() {
        let (rho_d, rho_s, alpha) = (0.2f64, 0.6f64, 0.15f64);
        let mut maps = uniform_maps(rho_d as f32, rho_s as f32, alpha as f32);
        maps.model = crate::brdf::Model::Ggx;
        let (i, j) = (6, 2);
        let p = maps.surface_point(i, j).unwrap();
        let light_pos = Vec3::new(30.0, 400.0, -250.0);
        let light = PointLight {
            position_mm: light_pos,
            intensity: [5e4; 3],
        };
        let img = render_point_lights(&maps, &[light]);
        let (wi, wo) = ((light_pos - p).normalize(), (maps.camera.position_mm - p).normalize());
        let (nl, nv, nh) = (wi.y, wo.y, (wi + wo).normalize().y);
        let a2 = alpha * alpha;
        let d = a2 / (PI * (nh * nh * (a2 - 1.0) + 1.0).powi(2));
        let v = 0.5 / (nl * (nv * nv * (1.0 - a2) + a2).sqrt() + nv * (nl * nl * (1.0 - a2) + a2).sqrt());
        let expect = (rho_d / PI + rho_s * d * v) * 5e4 * nl / (light_pos - p).norm_squared();
        let got = img[j * W + i][1] as f64;
        assert!(rel(got, expect) < 1e-5, "{got} vs {expect}");
        maps.model = crate::brdf::Model::Ward;
        let ward = render_point_lights(
            &maps,
            &[PointLight {
                position_mm: light_pos,
                intensity: [5e4; 3],
            }],
        );
        assert!(
            rel(ward[j * W + i][1] as f64, expect) > 0.01,
            "the model changes the render"
        );
    }

    #[test]
    fn inverse_square_and_linearity() {
        let maps = uniform_maps(0.5, 0.0, 0.1);
        let k = 3 * W + 4;
        let p = maps.surface_point(4, 3).unwrap();
        let near = PointLight {
            position_mm: p + Vec3::new(0.0, 200.0, 0.0),
            intensity: [1e4; 3],
        };
        let far = PointLight {
            position_mm: p + Vec3::new(0.0, 400.0, 0.0),
            intensity: [1e4; 3],
        };
        let side = PointLight {
            position_mm: Vec3::new(-300.0, 250.0, 100.0),
            intensity: [2e4, 1e4, 5e3],
        };
        let a = render_point_lights(&maps, std::slice::from_ref(&near));
        let b = render_point_lights(&maps, std::slice::from_ref(&far));
        assert!(rel(b[k][0] as f64, a[k][0] as f64 / 4.0) < 1e-6);
        let s = render_point_lights(&maps, std::slice::from_ref(&side));
        let both = render_point_lights(&maps, &[near, side]);
        for (q, ((x, y), z)) in a.iter().zip(&s).zip(&both).enumerate() {
            for c in 0..3 {
                let sum = x[c] as f64 + y[c] as f64;
                assert!(
                    (z[c] as f64 - sum).abs() <= 1e-6 * sum.abs() + 1e-12,
                    "pixel {q} channel {c}"
                );
            }
        }
    }

    #[test]
    fn light_below_surface_is_black() {
        let maps = uniform_maps(0.5, 0.5, 0.1);
        let img = render_point_lights(
            &maps,
            &[PointLight {
                position_mm: Vec3::new(0.0, -100.0, 0.0),
                intensity: [1.0; 3],
            }],
        );
        assert!(img.iter().all(|p| *p == [0.0; 3]));
    }

    #[test]
    fn parse_lights() {
        let l = parse_point_light("0, 300, 400").unwrap();
        assert_eq!(l.position_mm, Vec3::new(0.0, 300.0, 400.0));
        assert_eq!(l.intensity, [250_000.0; 3]);
        assert_eq!(parse_point_light("1,2,3,7").unwrap().intensity, [7.0; 3]);
        assert_eq!(parse_point_light("1,2,3,4,5,6").unwrap().intensity, [4.0, 5.0, 6.0]);
        for bad in ["", "1,2", "1,2,3,4,5", "a,b,c", "1,2,inf", "1,2,3,-1", "0,0,0"] {
            let e = parse_point_light(bad).unwrap_err();
            assert!(matches!(e, LlsError::Setting { .. }), "{bad}: {e}");
            assert!(e.to_string().contains("light"), "{e}");
        }
    }
}
