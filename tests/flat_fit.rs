//! End-to-end: the test card through the virtual apparatus and the flat fit (paper §6), checked
//! against ground truth with the tolerances of the core issue.

use crate::common;

use lls::evaluate::{format_scores, novel_lights, relit_psnr, score_materials, MaterialScore};
use lls::maps::mask;

fn scores(c: &common::Case) -> Vec<MaterialScore> {
    score_materials(&c.sim.truth, &c.fit.maps, &c.sim.material_id, &c.sim.material_names)
}

fn check(c: &common::Case, tol_rho_d: f64, tol_rho_s: f64, tol_alpha: f64) {
    let s = scores(c);
    eprintln!("{}", format_scores(&s));
    for (m, named) in s.iter().zip(&c.sim.materials) {
        if !named.scored {
            continue;
        }
        assert!(
            m.valid_fraction > 0.95,
            "{}: only {:.0}% valid",
            m.name,
            100.0 * m.valid_fraction
        );
        assert!(m.rho_d_abs_err <= tol_rho_d, "{}: |Δρ_d| = {}", m.name, m.rho_d_abs_err);
        assert!(
            m.rho_s_rel_err <= tol_rho_s,
            "{}: Δρ_s/ρ_s = {}",
            m.name,
            m.rho_s_rel_err
        );
        assert!(m.alpha_rel_err <= tol_alpha, "{}: Δα/α = {}", m.name, m.alpha_rel_err);
    }
}

#[test]
fn noise_free_test_card_meets_tolerances() {
    check(common::clean(), 0.01, 0.05, 0.05);
}

#[test]
fn noisy_8bit_srgb_test_card_meets_tolerances() {
    check(common::noisy(), 0.02, 0.10, 0.10);
}

/// Relit fitted maps vs relit true maps under three lights not used in the capture.
#[test]
fn relit_maps_match_truth() {
    let clean = relit_psnr(&common::clean().sim.truth, &common::clean().fit.maps, &novel_lights());
    let noisy = relit_psnr(&common::noisy().sim.truth, &common::noisy().fit.maps, &novel_lights());
    eprintln!("relit PSNR clean {clean:?} dB, noisy {noisy:?} dB");
    assert!(clean.iter().all(|&p| p >= 35.0), "clean PSNR {clean:?}");
    assert!(noisy.iter().all(|&p| p >= 30.0), "noisy PSNR {noisy:?}");
}

/// The diffuse calibration strip comes out at its ρ_standard with no specular lobe, and the
/// saturated sharp-specular strip is masked as clipped rather than fitted silently.
#[test]
fn calibration_strips_are_handled() {
    let c = common::clean();
    let ids = &c.sim.material_id;
    let m = &c.fit.maps;
    let strip: Vec<usize> = (0..ids.len()).filter(|&k| ids[k] == 0).collect();
    let diffuse_only = strip.iter().filter(|&&k| m.mask[k] & mask::NO_SPECULAR != 0).count();
    assert!(
        diffuse_only as f64 > 0.95 * strip.len() as f64,
        "{diffuse_only} of {}",
        strip.len()
    );
    let spec: Vec<usize> = (0..ids.len()).filter(|&k| ids[k] == 1).collect();
    let clipped = spec.iter().filter(|&&k| m.mask[k] & mask::CLIPPED != 0).count();
    assert!(clipped as f64 > 0.95 * spec.len() as f64, "{clipped} of {}", spec.len());
}

/// On noise-free data the model explains the trace: the residual is small against the signal.
#[test]
fn residual_is_small_on_clean_data() {
    let c = common::clean();
    let m = &c.fit.maps;
    let mut r: Vec<f64> = (0..m.mask.len())
        .filter(|&k| m.mask[k] == 0)
        .map(|k| m.residual[k] as f64)
        .collect();
    let med = lls::metrics::median(&mut r);
    // Diffuse peaks are ρ_d·D(0) ≈ 0.03–0.6 × D(0) ≈ 0.08; a good fit leaves well under 1e-3.
    assert!(med < 1e-3, "median residual {med}");
}
