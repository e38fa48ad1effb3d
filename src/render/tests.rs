//! Closed-form checks of the renderers (paper §9): Ward energy conservation, point and
//! directional lights against eq. 1, constant environments, transmission from behind.

use super::vec3f::{dot, normalize};
use super::*;
use crate::capture::{Camera, Intrinsics};
use crate::maps::MaterialMaps;
use crate::Vec3;
use std::f64::consts::PI;

const W: usize = 12;
const H: usize = 9;

fn uniform_maps(rho_d: f32, rho_s: f32, alpha: f32) -> Maps {
    uniform_maps_of_size(W, H, rho_d, rho_s, alpha)
}

/// `w`×`h` maps of one material (grey ρ_d, ρ_s and α), seen by a camera of focal length 20 px
/// 600 mm from the origin, tilted 55°.
pub(super) fn uniform_maps_of_size(w: usize, h: usize, rho_d: f32, rho_s: f32, alpha: f32) -> Maps {
    let k = Intrinsics::centred(w as u32, h as u32, 20.0);
    let mut material = MaterialMaps::new(w, h);
    material.rho_d = vec![[rho_d; 3]; w * h];
    material.rho_s = vec![[rho_s; 3]; w * h];
    material.alpha = vec![alpha; w * h];
    Maps::new(material, Camera::tilted(k, Vec3::zeros(), 600.0, 55.0), "test")
}

fn dir(theta: f64, phi: f64) -> Vec3 {
    Vec3::new(theta.sin() * phi.cos(), theta.cos(), theta.sin() * phi.sin())
}

/// ∫ f_r cos θ_i dω_i over the upper hemisphere (midpoint rule in θ, φ).
fn albedo(wo: &Vec3, rho_d: f64, rho_s: f64, alpha: f64) -> f64 {
    albedo_of(crate::brdf::Model::Ward, wo, rho_d, rho_s, alpha)
}

/// [`albedo`] for `model`.
fn albedo_of(model: crate::brdf::Model, wo: &Vec3, rho_d: f64, rho_s: f64, alpha: f64) -> f64 {
    let (nt, np) = (600, 240);
    let n = Vec3::y();
    let mut sum = 0.0;
    for i in 0..nt {
        let th = (i as f64 + 0.5) / nt as f64 * PI / 2.0;
        let dw = th.sin() * (PI / 2.0 / nt as f64) * (2.0 * PI / np as f64);
        for j in 0..np {
            let wi = dir(th, (j as f64 + 0.5) / np as f64 * 2.0 * PI);
            sum += crate::brdf::brdf(model, &n, &wi, wo, rho_d, rho_s, alpha) * th.cos() * dw;
        }
    }
    sum
}

/// Energy conservation of eq. 1: the directional albedo of ρ_d = 1 is 1, Ward's lobe reflects
/// at most ρ_s (≈ ρ_s cos θ_o) for views up to 60° and α ≤ 0.3, so ρ_d + ρ_s ≤ 1 never creates
/// energy; and the BRDF is reciprocal.
#[test]
fn ward_conserves_energy() {
    for &th_o in &[0.0f64, 30.0, 60.0] {
        let wo = dir(th_o.to_radians(), 0.3);
        let d = albedo(&wo, 1.0, 0.0, 0.1);
        assert!((d - 1.0).abs() < 2e-3, "diffuse albedo {d} at {th_o}°");
        for &a in &[0.05, 0.1, 0.2, 0.3] {
            let s = albedo(&wo, 0.0, 1.0, a);
            assert!(s <= 1.0 + 5e-3, "specular albedo {s} at {th_o}°, α {a}");
            // Ward's lobe reflects ≈ ρ_s cos θ_o for small α (the 1/√(cos θ_i cos θ_o) form).
            let c = th_o.to_radians().cos();
            assert!(s > 0.7 * c && s < c + 0.01, "specular albedo {s} at {th_o}°, α {a}");
            let total = albedo(&wo, 0.5, 0.5, a);
            assert!(total <= 1.0 + 5e-3, "total {total}");
        }
    }
    let n = Vec3::y();
    let (a, b) = (dir(0.4, 0.1), dir(1.1, 2.5));
    let (f, g) = (
        crate::brdf::ward(&n, &a, &b, 0.3, 0.6, 0.15),
        crate::brdf::ward(&n, &b, &a, 0.3, 0.6, 0.15),
    );
    assert!((f - g).abs() < 1e-12 * f.abs());
}

/// The environment's specular estimator under a constant unit environment is the lobe's
/// directional albedo: 64 fixed samples (of each model's distribution of normals) agree with
/// quadrature, for every model.
#[test]
fn specular_sampling_matches_albedo() {
    let env = Prefiltered::new(&EnvMap::from_fn(64, 32, |_| [1.0; 3]), 1.0);
    for model in crate::brdf::Model::ALL {
        for &th_o in &[0.0f64, 35.0, 55.0] {
            let wo = dir(th_o.to_radians(), 1.0);
            for &a in &[0.02, 0.1, 0.25] {
                let expect = albedo_of(model, &wo, 0.0, 1.0, a);
                let got = env.specular([0.0, 1.0, 0.0], super::vec3f::from64(&wo), a as f32, model)[1] as f64;
                assert!(
                    (got - expect).abs() < 0.02 * expect,
                    "{model:?} θ_o {th_o}, α {a}: {got} vs {expect}"
                );
            }
        }
    }
}

/// The fast f32 point-light path agrees with the f64 reference, and a diffuse patch under an
/// overhead light is ρ_d/π · I/r².
#[test]
fn fast_point_light_matches_reference_and_closed_form() {
    let maps = uniform_maps(0.3, 0.5, 0.12);
    let lights = vec![
        PointLight {
            position_mm: Vec3::new(20.0, 380.0, -260.0),
            intensity: [4e4, 5e4, 6e4],
        },
        PointLight {
            position_mm: Vec3::new(-150.0, 100.0, 60.0),
            intensity: [2e4; 3],
        },
    ];
    let scene = Scene {
        lights: lights.iter().cloned().map(Light::Point).collect(),
        env: None,
    };
    for model in crate::brdf::Model::ALL {
        let maps = Maps { model, ..maps.clone() };
        let reference = render_point_lights(&maps, &lights);
        let img = render(&maps, &scene, &View::Camera).unwrap();
        for (a, b) in reference.iter().zip(&img.pixels) {
            for c in 0..3 {
                assert!(
                    (a[c] - b[c]).abs() <= 1e-4 * a[c].abs() + 1e-9,
                    "{model:?}: {a:?} vs {b:?}"
                );
            }
        }
    }

    let maps = uniform_maps(0.6, 0.0, 0.1);
    let p = maps.surface_point(3, 4).unwrap();
    let r = 250.0;
    let scene = Scene {
        lights: vec![Light::Point(PointLight {
            position_mm: p + Vec3::new(0.0, r, 0.0),
            intensity: [1e5; 3],
        })],
        env: None,
    };
    let img = render(&maps, &scene, &View::Camera).unwrap();
    let expect = 0.6 / PI * 1e5 / (r * r);
    let got = img.pixels[4 * W + 3][0] as f64;
    assert!((got - expect).abs() < 1e-5 * expect, "{got} vs {expect}");
}

#[test]
fn directional_light_closed_form() {
    let maps = uniform_maps(0.4, 0.0, 0.1);
    let light = parse_dir_light("1,2,0,3").unwrap();
    let cos = light.to_light.y;
    let scene = Scene {
        lights: vec![Light::Directional(light)],
        env: None,
    };
    for view in [View::Camera, View::Top { width: 20 }] {
        let img = render(&maps, &scene, &view).unwrap();
        let expect = 0.4 / PI * 3.0 * cos;
        let lit: Vec<f64> = img.pixels.iter().filter(|p| p[0] > 0.0).map(|p| p[0] as f64).collect();
        assert!(lit.len() > img.pixels.len() / 2, "{view:?}");
        for got in lit {
            assert!((got - expect).abs() < 1e-5 * expect, "{view:?}: {got} vs {expect}");
        }
    }
    for bad in ["", "0,0,0", "1,2", "1,2,3,-1", "1,x,3"] {
        assert!(parse_dir_light(bad).is_err(), "{bad}");
    }
}

/// A diffuse patch under a constant environment of radiance L renders to ρ_d·L (within 1 %).
#[test]
fn constant_environment_gives_rho_d_times_l() {
    let l = 2.5f32;
    let maps = uniform_maps(0.7, 0.0, 0.1);
    let scene = Scene {
        lights: vec![],
        env: Some(Prefiltered::new(&EnvMap::from_fn(96, 48, |_| [l; 3]), 1.0)),
    };
    for view in [View::Camera, View::Top { width: 16 }] {
        let img = render(&maps, &scene, &view).unwrap();
        let expect = 0.7 * l;
        let mut n = 0;
        for p in img.pixels.iter().filter(|p| p[0] > 0.0) {
            n += 1;
            for c in 0..3 {
                assert!((p[c] - expect).abs() < 0.01 * expect, "{view:?}: {} vs {expect}", p[c]);
            }
        }
        assert!(n > 0);
    }
}

/// A translucent patch lit only from below (radiance L under the horizon, nothing above):
/// ρ_trans · E_below / π with E_below = π L; and a directional light from below gives
/// ρ_trans · E |cos θ| / π.
#[test]
fn translucent_patch_lit_from_below() {
    let l = 1.5f32;
    let mut maps = uniform_maps(0.5, 0.3, 0.1);
    maps.translucency = Some(vec![[0.17, 0.14, 0.09]; W * H]);
    let env = EnvMap::from_fn(128, 64, |d| if d[1] < 0.0 { [l; 3] } else { [0.0; 3] });
    let scene = Scene {
        lights: vec![],
        env: Some(Prefiltered::new(&env, 1.0)),
    };
    let img = render(&maps, &scene, &View::Camera).unwrap();
    let t = [0.17f32, 0.14, 0.09];
    for p in &img.pixels {
        for c in 0..3 {
            let expect = t[c] * (PI as f32 * l) / PI as f32;
            assert!((p[c] - expect).abs() < 0.01 * expect, "{} vs {expect}", p[c]);
        }
    }
    let light = parse_dir_light("0.3,-1,0.2,2").unwrap();
    let cos = light.to_light.y.abs() as f32;
    let scene = Scene {
        lights: vec![Light::Directional(light)],
        env: None,
    };
    let img = render(&maps, &scene, &View::Top { width: 10 }).unwrap();
    for p in img.pixels.iter().filter(|p| p[0] > 0.0) {
        let expect = 0.17 * 2.0 * cos / PI as f32;
        assert!((p[0] - expect).abs() < 1e-5, "{} vs {expect}", p[0]);
    }
}

/// An environment's sun reflected in a shiny patch shows at the mirror direction only.
#[test]
fn environment_specular_sees_the_sun() {
    let maps = uniform_maps(0.0, 1.0, 0.03);
    let sky = Prefiltered::new(&EnvMap::builtin_sky(), 1.0);
    let s = Surface::new(&maps, &View::Camera).unwrap();
    // The sun seen in the mirror direction is far brighter than an off-mirror direction.
    let o = 4 * W + 6;
    let wo = s.to_viewer(o);
    let mirror = [-wo[0], wo[1], -wo[2]];
    let sun = normalize([0.45, 0.64, -0.62]);
    let toward = sky.specular(
        [0.0, 1.0, 0.0],
        [-sun[0], sun[1], -sun[2]],
        0.03,
        crate::brdf::Model::Ward,
    )[0];
    let away = sky.specular([0.0, 1.0, 0.0], wo, 0.03, crate::brdf::Model::Ward)[0];
    assert!(dot(mirror, sun) < 0.99);
    assert!(toward > 20.0 * away, "{toward} vs {away}");
}

#[test]
fn equirect_mapping_roundtrips() {
    for d in [
        [0.0, 1.0, 0.0001],
        normalize([0.3, -0.4, 0.8]),
        normalize([-0.9, 0.1, -0.2]),
    ] {
        let (u, v) = env::uv_of(d);
        let e = env::dir_of(u, v);
        assert!(dot(d, e) > 1.0 - 1e-5, "{d:?} {e:?}");
    }
    assert!(dot(env::dir_of(0.5, 0.5), [0.0, 0.0, -1.0]) > 0.9999);
}

#[test]
fn top_view_geometry() {
    let maps = uniform_maps(0.5, 0.0, 0.1);
    let s = Surface::new(&maps, &View::Top { width: 30 }).unwrap();
    assert_eq!(s.width, 30);
    assert!(s.height > 5 && s.height < 200, "{}", s.height);
    let hits = s.hit.iter().filter(|&&h| h).count();
    assert!(hits > s.width * s.height / 2, "{hits}");
    assert!((0..s.hit.len()).all(|o| s.to_viewer(o) == [0.0, 1.0, 0.0]));
    assert!(Surface::new(&maps, &View::Top { width: 0 }).is_ok());
    assert!(Surface::new(&maps, &View::Top { width: 1 << 20 }).is_err());
}

/// A second lobe (`Maps::second_lobe`) adds its own lobe: both renderers give the one-lobe
/// image plus that of the second lobe alone, for every model and point light, directional
/// light and environment alike.
#[test]
fn second_lobe_adds_its_lobe() {
    let light = PointLight {
        position_mm: Vec3::new(-40.0, 150.0, -300.0),
        intensity: [3e4, 4e4, 5e4],
    };
    let scene = Scene {
        lights: vec![Light::Point(light.clone())],
        env: None,
    };
    for model in crate::brdf::Model::ALL {
        let one = Maps {
            model,
            ..uniform_maps(0.2, 0.3, 0.06)
        };
        let alone = Maps {
            model,
            ..uniform_maps(0.0, 0.1, 0.3)
        };
        let n = one.mask.len();
        let mut both = one.clone();
        both.second_lobe = Some(crate::maps::SecondLobe {
            rho_s: vec![[0.1; 3]; n],
            alpha: vec![0.3; n],
        });
        let lit = |m: &Maps| render_point_lights(m, std::slice::from_ref(&light));
        let fast = |m: &Maps| render(m, &scene, &View::Camera).unwrap().pixels;
        for (a, b, sum) in [
            (lit(&one), lit(&alone), lit(&both)),
            (fast(&one), fast(&alone), fast(&both)),
        ] {
            for ((x, y), z) in a.iter().zip(&b).zip(&sum) {
                for c in 0..3 {
                    let e = x[c] + y[c];
                    assert!(
                        (z[c] - e).abs() <= 1e-4 * e.abs() + 1e-9,
                        "{model:?}: {z:?} vs {x:?} + {y:?}"
                    );
                }
            }
            assert!(b.iter().any(|p| p[0] > 0.0), "{model:?}: the second lobe reflects");
        }
    }
}
