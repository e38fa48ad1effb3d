//! Issue 24 §1, a model per fit: for GGX and Beckmann, the test card rendered by the simulator's
//! own integration of that model (`lls simulate --model`), clean and with 1 % noise, fitted with
//! the matching `--model`: ρ_d within 0.01, ρ_s and α within 5 % clean / 10 % noisy, relit PSNR
//! under three unseen point lights (one near the specular direction) ≥ 40 dB clean; and a Ward
//! fit of the GGX capture is worse under the light near the specular direction.

mod common;

use common::scores::{assert_scored_within, Tolerances};
use lls::brdf::Model;
use lls::capture::Capture;
use lls::evaluate::{format_scores, novel_lights, relit_psnr, score_materials};
use lls::fit::{fit_capture, FitOutput, FitSettings};
use lls::render::PointLight;
use lls::simulate::{simulate, SimSettings, Simulated, TestCard};
use lls::Vec3;
use std::sync::OnceLock;

struct Case {
    _dir: tempfile::TempDir,
    capture: Capture,
    sim: Simulated,
    fit: FitOutput,
}

/// The test card, 96 × 72, rendered with `model`'s lobes (1 % noise when `noisy`, 16-bit
/// linear), fitted with the same model.
fn run(model: Model, noisy: bool) -> Case {
    let dir = tempfile::tempdir().unwrap();
    let scan = dir.path().join("scan");
    std::fs::create_dir_all(&scan).unwrap();
    let mut s = SimSettings {
        width: 96,
        height: 72,
        noise_rel: if noisy { 0.01 } else { 0.0 },
        seed: 11,
        ..SimSettings::default()
    };
    s.strata.model = model;
    let sim = simulate(&TestCard::default(), &s, &scan, &|_| {}).unwrap();
    assert_eq!(sim.truth.model, model);
    let capture = Capture::load(&scan).unwrap();
    let fit = fit_capture(
        &capture,
        &FitSettings {
            model,
            ..Default::default()
        },
        &|_, _| {},
    )
    .unwrap();
    assert_eq!(fit.maps.model, model, "the maps record the fitted model");
    Case {
        _dir: dir,
        capture,
        sim,
        fit,
    }
}

fn case(model: Model, noisy: bool) -> &'static Case {
    static C: [OnceLock<Case>; 4] = [OnceLock::new(), OnceLock::new(), OnceLock::new(), OnceLock::new()];
    let i = 2 * (model == Model::Beckmann) as usize + noisy as usize;
    C[i].get_or_init(|| run(model, noisy))
}

fn check(model: Model, noisy: bool) {
    let c = case(model, noisy);
    let s = score_materials(&c.sim.truth, &c.fit.maps, &c.sim.material_id, &c.sim.material_names);
    eprintln!("{model:?} noisy {noisy}:\n{}", format_scores(&s));
    let rel = if noisy { 0.10 } else { 0.05 };
    let tol = Tolerances {
        valid_fraction: 0.95,
        rho_d_abs: 0.01,
        rho_s_rel: rel,
        alpha_rel: rel,
    };
    assert_scored_within(&s, &c.sim.materials, &tol);
}

/// Two of the unseen lights of `lls evaluate` and one near the specular direction: the camera's
/// position mirrored in the card's plane (y = 0) about its centre, at unit irradiance there.
fn lights(c: &Case) -> Vec<PointLight> {
    let cam = c.sim.camera.position_mm;
    let mirror = Vec3::new(-cam.x, cam.y, -cam.z);
    let mut out = novel_lights()[..2].to_vec();
    out.push(PointLight {
        position_mm: mirror,
        intensity: [mirror.norm_squared(); 3],
    });
    out
}

#[test]
fn ggx_clean_meets_tolerances() {
    check(Model::Ggx, false);
}

#[test]
fn ggx_noisy_meets_tolerances() {
    check(Model::Ggx, true);
}

#[test]
fn beckmann_clean_meets_tolerances() {
    check(Model::Beckmann, false);
}

#[test]
fn beckmann_noisy_meets_tolerances() {
    check(Model::Beckmann, true);
}

/// Relit PSNR of each model's clean fit ≥ 40 dB under the three unseen lights; the Ward fit of
/// the GGX capture falls short under the light near the specular direction, and below GGX's.
#[test]
fn relit_psnr_and_ward_fit_of_ggx_is_worse() {
    for model in [Model::Ggx, Model::Beckmann] {
        let c = case(model, false);
        let p = relit_psnr(&c.sim.truth, &c.fit.maps, &lights(c));
        eprintln!("{model:?} fit of {model:?} capture: relit PSNR {p:.1?} dB");
        assert!(p.iter().all(|&v| v >= 40.0), "{model:?}: {p:?}");
    }
    let c = case(Model::Ggx, false);
    let ward = fit_capture(&c.capture, &FitSettings::default(), &|_, _| {}).unwrap();
    assert_eq!(ward.maps.model, Model::Ward);
    let (pw, pg) = (
        relit_psnr(&c.sim.truth, &ward.maps, &lights(c)),
        relit_psnr(&c.sim.truth, &c.fit.maps, &lights(c)),
    );
    eprintln!("Ward fit of the GGX capture: relit PSNR {pw:.1?} dB (GGX fit {pg:.1?} dB)");
    assert!(
        pw[2] < 40.0 && pw[2] < pg[2],
        "near specular: Ward {} vs GGX {} dB",
        pw[2],
        pg[2]
    );
}
