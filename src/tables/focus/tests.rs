use super::*;
use crate::capture::LightRig;
use crate::registration::register;
use crate::tables::table::{LobeStats, ReflectanceTable, TableSettings};

/// The refined samples cover the visible tube exactly once: a long tube's solid angle, with a
/// mirror direction pointing at it so that the refined block is used.
#[test]
fn focused_samples_keep_the_tubes_solid_angle() {
    let tube = Tube {
        centre_mm: Vec3::new(0.0, 60.0, 0.0),
        axis: Vec3::x(),
        radius_mm: 5.0,
        length_mm: 1e4,
    };
    let q = Quadrature {
        psi_panels: 200,
        phi_nodes: 8,
    };
    let m = Vec3::new(0.3, 1.0, 0.02).normalize();
    let s = tube_samples_focused(&Vec3::zeros(), &tube, &q, &[m], 0.01);
    let uniform = tube_samples(&Vec3::zeros(), &tube, &q);
    assert!(
        s.len() > uniform.len(),
        "the refined block is used: {} samples",
        s.len()
    );
    let omega: f64 = s.iter().map(|s| s.d_omega).sum();
    let half = 5e3 / 60.0f64;
    // ∫∫ cos ψ dψ dγ over |γ| < asin(r/ρ), |ψ| < atan(L/2ρ).
    let exact = 2.0 * (5.0f64 / 60.0).asin() * 2.0 * half.atan().sin();
    assert!((omega - exact).abs() / exact < 1e-4, "{omega} vs {exact}");
}

/// The lobes' statistics and curves of the default tables (focused) and of the uniform
/// default quadrature against a fine uniform reference (512 ψ panels × 32 φ nodes), per α:
/// (sum, μ, σ relative errors; the curve's largest error relative to its peak).
fn errors_against_reference() -> Vec<(f64, [f64; 4], [f64; 4])> {
    let (cam, pass) = crate::capture::test_rig(-300.0, 600);
    let rig = LightRig::default();
    let g = register(&cam, &rig, &pass, 32.5, 24.5, 0.0, Vec3::y()).unwrap();
    let base = TableSettings {
        alphas: vec![0.004, 0.01, 0.02, 0.05, 0.3],
        tau_step: 0.01,
        tau_count: 271,
        ..TableSettings::default()
    };
    let reference = TableSettings {
        quadrature: Quadrature {
            psi_panels: 512,
            phi_nodes: 32,
        },
        focus_sharp_lobes: false,
        ..base.clone()
    };
    let uniform = TableSettings {
        focus_sharp_lobes: false,
        ..base.clone()
    };
    let [r, f, u] = [&reference, &base, &uniform].map(|s| ReflectanceTable::render(&g, &rig, &pass, s));
    let rel = |a: &LobeStats, b: &LobeStats| {
        [
            (a.sum / b.sum - 1.0).abs(),
            (a.mu / b.mu - 1.0).abs(),
            (a.sigma / b.sigma - 1.0).abs(),
        ]
    };
    let curve = |t: &ReflectanceTable, k: usize| {
        let peak = r.specular[k].iter().copied().fold(0.0, f64::max);
        (t.specular[k].iter().zip(&r.specular[k]))
            .map(|(a, b)| (a - b).abs() / peak)
            .fold(0.0, f64::max)
    };
    (0..base.alphas.len())
        .map(|k| {
            let (ef, eu) = (rel(&f.stats[k], &r.stats[k]), rel(&u.stats[k], &r.stats[k]));
            (
                base.alphas[k],
                [ef[0], ef[1], ef[2], curve(&f, k)],
                [eu[0], eu[1], eu[2], curve(&u, k)],
            )
        })
        .collect()
}

/// The focused default tables resolve lobes down to α = 0.004 (statistics within 0.5 %; from
/// α = 0.01, whose curve the reference resolves across the tube, the curve within 2 % of its
/// peak), where the uniform default quadrature does not; the rough lobes are no worse than the
/// uniform quadrature's (within 0.1 %).
#[test]
fn focused_default_tables_resolve_sharp_lobes() {
    for (alpha, focused, uniform) in errors_against_reference() {
        eprintln!("α {alpha}: focused (sum, μ, σ, curve) {focused:.4?}; uniform {uniform:.4?}");
        let at = format!("α {alpha}: focused {focused:.4?}, uniform {uniform:.4?}");
        assert!(focused[..3].iter().all(|&e| e < 5e-3), "{at}");
        assert!(alpha < 0.01 || focused[3] < 0.02, "{at}");
        if alpha >= 0.05 {
            assert!((0..4).all(|q| focused[q] <= uniform[q] + 1e-3), "{at}");
        } else if alpha <= 0.01 {
            assert!(uniform[3] > 0.02, "the uniform quadrature resolves α {alpha}: {at}");
        }
    }
}
