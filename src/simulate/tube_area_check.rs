//! Tests: the simulator's tilted-surface path ([`super::tube::radiance`]) against a brute-force
//! integration of eq. 1 over the tube's **area** (issue 26), sharing none of its code: points on
//! the lit side of the tube's cylinder on a fine grid (axis × angle), each a patch of solid angle
//! dω = (m̂·(P − Q)) dA / |P − Q|³, and a Ward lobe written out here again from eq. 1. The
//! surface points are the relief's (`simulate::relief`): the bump's flank, a plate's 16.7° edge,
//! under the rig's tube at β = ±15°, the camera where `SimSettings::default` puts it.

use super::relief::Relief;
use super::target::{height_normal, Target};
use super::tube::{radiance, Strata, TubePose};
use crate::Vec3;
use std::f64::consts::PI;

/// Eq. 1's isotropic Ward lobe for ρ_s = 1, written from the paper (not `brdf`).
fn ward(n: &Vec3, wi: &Vec3, wo: &Vec3, alpha: f64) -> f64 {
    let (ci, co) = (n.dot(wi), n.dot(wo));
    if ci <= 0.0 || co <= 0.0 {
        return 0.0;
    }
    let h = (wi + wo).normalize();
    let c = h.dot(n);
    let tan2 = (1.0 - c * c) / (c * c);
    (-tan2 / (alpha * alpha)).exp() / (4.0 * PI * alpha * alpha * (ci * co).sqrt())
}

/// (∫ (n̂·ω)⁺ dω / π, ∫ f_s (n̂·ω)⁺ dω) over the tube's lateral surface: `n_axis` × `n_arc`
/// midpoints over its length and the arc P sees (|φ − φ_P| < acos(r/ρ)).
fn area_integral(p: &Vec3, n: &Vec3, wo: &Vec3, alpha: f64, t: &TubePose, n_axis: usize, n_arc: usize) -> (f64, f64) {
    let a = t.axis;
    let w = p - t.centre_mm;
    let d = w - a * w.dot(&a); // from the axis towards P, perpendicular to it
    let rho = d.norm();
    let (e1, r) = (d / rho, t.radius_mm);
    let e2 = a.cross(&e1);
    let half_arc = (r / rho).acos();
    let (ds, dphi) = (t.length_mm / n_axis as f64, 2.0 * half_arc / n_arc as f64);
    let (mut diffuse, mut specular) = (0.0, 0.0);
    for i in 0..n_axis {
        let s = -0.5 * t.length_mm + (i as f64 + 0.5) * ds;
        for j in 0..n_arc {
            let phi = -half_arc + (j as f64 + 0.5) * dphi;
            let m = e1 * phi.cos() + e2 * phi.sin();
            let q = t.centre_mm + a * s + m * r;
            let to_p = p - q;
            let dist = to_p.norm();
            let d_omega = m.dot(&to_p) / (dist * dist * dist) * r * dphi * ds;
            let wi = -to_p / dist;
            let cos_i = n.dot(&wi).max(0.0);
            diffuse += cos_i * d_omega / PI;
            specular += ward(n, &wi, wo, alpha) * cos_i * d_omega;
        }
    }
    (diffuse, specular)
}

/// The simulator's radiance and the area integral agree on tilted relief points, at tube
/// positions over each highlight (peak and flanks) and on the diffuse: the specular within
/// 3e−3 of the peak (the accuracy `tube`'s own brute-force test holds it to), the diffuse
/// within 1e−4 of its peak. (Measured: 2e−3 and 2e−5; 48 points across the arc instead of 192
/// leave the reference itself 1.5e−4 off.)
#[test]
fn tilted_relief_points_match_an_area_integral_over_the_tube() {
    let relief = Relief::default();
    let camera = Vec3::new(0.0, 344.0, -491.0); // 600 mm at 55° (SimSettings::default)
                                                // The black patch on the bump's flank (6°), the grey plate's edges (16.7° + the bump), the dark plate's edge.
    let points = [
        (-18.0, 8.0, 0.05),
        (-27.5, -30.0, 0.05),
        (-18.0, -45.5, 0.05),
        (27.5, -30.0, 0.1),
    ];
    let rig = crate::capture::LightRig::default();
    let mut checked = 0;
    for &(x, z, alpha) in &points {
        let p = Vec3::new(x, relief.height_mm(x, z), z);
        let n = height_normal(&relief, x, z);
        assert!(n.y < 5f64.to_radians().cos(), "({x}, {z}) is not tilted: {n:?}");
        let wo = (camera - p).normalize();
        for beta in [15f64.to_radians(), -15f64.to_radians()] {
            let pose = |zc: f64| TubePose {
                centre_mm: Vec3::new(0.0, rig.height_mm, zc),
                axis: crate::capture::light::axis_dir(beta),
                radius_mm: rig.radius_mm(),
                length_mm: rig.tube_length_mm,
            };
            let st = Strata::default();
            // The highlight's peak by a scan of the simulator, then its flanks.
            let z_peak = (0..3200)
                .map(|k| -400.0 + 0.25 * k as f64)
                .max_by(|a, b| {
                    let s = |z: f64| radiance(&p, &n, &wo, alpha, &pose(z), &st).1;
                    s(*a).total_cmp(&s(*b))
                })
                .unwrap();
            let (_, peak) = radiance(&p, &n, &wo, alpha, &pose(z_peak), &st);
            assert!(peak > 0.1, "({x}, {z}) β {beta}: no highlight ({peak})");
            let mut diffuse_peak: f64 = 0.0;
            let mut worst = (0.0f64, 0.0f64);
            for dz in [-8.0, -4.0, -2.0, -1.0, 0.0, 1.0, 2.0, 4.0, 8.0, 60.0] {
                let t = pose(z_peak + dz);
                let (d_sim, s_sim) = radiance(&p, &n, &wo, alpha, &t, &st);
                let (d_ref, s_ref) = area_integral(&p, &n, &wo, alpha, &t, 10_000, 192);
                diffuse_peak = diffuse_peak.max(d_ref);
                worst = (worst.0.max((d_sim - d_ref).abs()), worst.1.max((s_sim - s_ref).abs()));
                checked += 1;
            }
            assert!(
                worst.1 < 3e-3 * peak,
                "({x}, {z}) β {beta}: specular off by {:e} of {peak:e}",
                worst.1
            );
            assert!(
                worst.0 < 1e-4 * diffuse_peak,
                "({x}, {z}) β {beta}: diffuse off by {:e} of {diffuse_peak:e}",
                worst.0
            );
        }
    }
    assert_eq!(checked, 4 * 2 * 10);
}
