//! Reflectance-table checks against closed forms (paper §6.1).

use crate::common;

use common::fixtures;
use lls::capture::{Camera, LightRig, Pass};
use lls::registration::register;
use lls::tables::{ReflectanceTable, TableSettings};
use lls::Vec3;

fn setup(length_mm: f64) -> (Camera, LightRig, Pass) {
    let cam = fixtures::camera(160, 120, 914.0, 55.0);
    let rig = LightRig {
        tube_length_mm: length_mm,
        ..LightRig::default()
    };
    let pass = Pass {
        name: "p".into(),
        beta_rad: 0.0,
        frames: vec![],
        light_xz_mm: (0..500).map(|i| [0.0, -300.0 + i as f64]).collect(),
        bracket: None,
    };
    (cam, rig, pass)
}

/// D(t) within 0.5 % of the closed-form irradiance of a long Lambertian cylinder (Nishita et al.
/// 1985): for a cylinder of radius r and radiance 1 whose axis is parallel to the surface at
/// distance ρ, E = π r cos θ / ρ (θ: angle between the normal and the direction to the axis),
/// so D = E/π = r cos θ / ρ.
#[test]
fn diffuse_lobe_matches_long_cylinder_closed_form() {
    let (cam, rig, pass) = setup(1.0e6);
    let s = TableSettings::default();
    for &(u, v) in &[(80.0, 60.0), (10.0, 110.0), (150.0, 5.0)] {
        let g = register(&cam, &rig, &pass, u, v, 0.0, Vec3::y()).unwrap();
        let t = ReflectanceTable::render(&g, &rig, &pass, &s);
        let mut worst: f64 = 0.0;
        for i in 0..s.tau_count {
            let c = pass.light_centre_mm(g.frame(s.tau(i)), rig.height_mm);
            let to_axis = Vec3::new(0.0, c.y - g.p_mm.y, c.z - g.p_mm.z);
            let rho = to_axis.norm();
            let exact = rig.radius_mm() * (to_axis.y / rho) / rho;
            worst = worst.max((t.diffuse[i] - exact).abs() / exact);
        }
        assert!(worst < 0.005, "pixel ({u}, {v}): worst relative error {worst}");
    }
}

/// The finite 50 cm tube: D(0) against the thin-source closed form of a finite line source,
/// E = 2 r cos θ / ρ · [ψ/2 + sin 2ψ / 4] between the angles ψ of the tube's ends.
#[test]
fn diffuse_lobe_matches_finite_line_closed_form() {
    let (cam, rig, pass) = setup(500.0);
    let s = TableSettings::default();
    let g = register(&cam, &rig, &pass, 80.0, 60.0, 0.0, Vec3::y()).unwrap();
    let t = ReflectanceTable::render(&g, &rig, &pass, &s);
    let i0 = ((0.0 - s.tau_min) / s.tau_step).round() as usize;
    let c = pass.light_centre_mm(g.t_d, rig.height_mm);
    let rho = c.y - g.p_mm.y;
    let f = |x: f64| {
        let psi = (x / rho).atan();
        psi / 2.0 + (2.0 * psi).sin() / 4.0
    };
    let (a, b) = (-250.0 - g.p_mm.x, 250.0 - g.p_mm.x);
    let exact = 2.0 * rig.radius_mm() / rho * (f(b) - f(a)) / std::f64::consts::PI;
    let got = t.diffuse[i0];
    assert!((got - exact).abs() / exact < 0.005, "D(0) {got} vs {exact}");
}

/// σ(α) rises over the fitted range, so α can be read off the table (§6.3).
#[test]
fn lobe_deviation_is_monotonic_in_alpha() {
    let (cam, rig, pass) = setup(500.0);
    let s = TableSettings::default();
    let g = register(&cam, &rig, &pass, 80.0, 60.0, 0.0, Vec3::y()).unwrap();
    let t = ReflectanceTable::render(&g, &rig, &pass, &s);
    for k in 1..s.alphas.len() {
        if s.alphas[k] <= 0.4 {
            assert!(
                t.stats[k].sigma > t.stats[k - 1].sigma,
                "σ not rising at α = {}",
                s.alphas[k]
            );
        }
    }
    // The mirror-angle lobe of a shiny surface is centred near t = 1.
    let k = s.alphas.iter().position(|&a| (a - 0.05).abs() < 1e-9).unwrap();
    assert!((t.stats[k].mu - 1.0).abs() < 0.05, "μ(0.05) = {}", t.stats[k].mu);
}
