//! Issue 24 §2: the least-squares refinement is at least as accurate as the moment estimate,
//! and its 1σ uncertainties are calibrated: on noisy simulated captures the true value lies
//! within ±2σ for 93–97 % of the valid pixels of every material, for ρ_d, ρ_s and α.

mod common;

use lls::capture::Capture;
use lls::evaluate::coverage::{coverage, format_coverage, Coverage};
use lls::evaluate::{format_scores, score_materials, MaterialScore};
use lls::fit::refine_pass::Refine;
use lls::fit::{fit_capture, FitOutput, FitSettings};
use lls::simulate::{simulate, Manuscript, SimSettings, Simulated, Target, TestCard};
use std::sync::OnceLock;

struct Case {
    _dir: tempfile::TempDir,
    sim: Simulated,
    lsq: FitOutput,
    moments: FitOutput,
}

fn run(target: &dyn Target, settings: SimSettings) -> Case {
    let dir = tempfile::tempdir().unwrap();
    let scan = dir.path().join("scan");
    std::fs::create_dir_all(&scan).unwrap();
    let sim = simulate(target, &settings, &scan, &|_| {}).unwrap();
    let capture = Capture::load(&scan).unwrap();
    let fit = |refine| fit_capture(&capture, &FitSettings { refine, ..Default::default() }, &|_, _| {}).unwrap();
    Case {
        lsq: fit(Refine::Lsq),
        moments: fit(Refine::None),
        sim,
        _dir: dir,
    }
}

/// The test card with 1 % photon-like and 0.1 % read noise, 16-bit linear frames.
fn card() -> &'static Case {
    static C: OnceLock<Case> = OnceLock::new();
    C.get_or_init(|| {
        let s = SimSettings {
            noise_rel: 0.01,
            read_noise: 0.001,
            seed: 24,
            ..SimSettings::default()
        };
        run(&TestCard::default(), s)
    })
}

/// The manuscript (two passes, laser, backlight) with 1 % noise, 16-bit linear frames.
fn manuscript() -> &'static Case {
    static C: OnceLock<Case> = OnceLock::new();
    C.get_or_init(|| {
        let s = SimSettings {
            noise_rel: 0.01,
            read_noise: 0.001,
            seed: 25,
            ..lls::demo::manuscript_settings(false)
        };
        run(&Manuscript::default(), s)
    })
}

fn scores(c: &Case, fit: &FitOutput) -> Vec<MaterialScore> {
    score_materials(&c.sim.truth, &fit.maps, &c.sim.material_id, &c.sim.material_names)
}

fn covered(c: &Case) -> Vec<Coverage> {
    let cov = coverage(&c.sim.truth, &c.lsq.maps, &c.sim.material_id, &c.sim.material_names);
    eprintln!("{}", format_coverage(&cov));
    cov
}

fn check_coverage(c: &Case) {
    let cov = covered(c);
    for (m, named) in cov.iter().zip(&c.sim.materials) {
        if !named.scored {
            continue;
        }
        assert!(m.pixels as f64 >= 0.9 * m.valid as f64, "{}: {} of {} with σ", m.name, m.pixels, m.valid);
        for (what, v) in [("ρ_d", m.rho_d), ("ρ_s", m.rho_s), ("α", m.alpha)] {
            let v = v.unwrap_or_else(|| panic!("{}: no {what} coverage", m.name));
            assert!((0.93..=0.97).contains(&v), "{}: {what} ±2σ coverage {:.3}", m.name, v);
        }
    }
}

#[test]
fn uncertainties_are_calibrated_on_the_noisy_test_card() {
    check_coverage(card());
}

#[test]
fn uncertainties_are_calibrated_on_the_noisy_manuscript() {
    check_coverage(manuscript());
}

/// The refined maps are at least as accurate as the moment estimate, material by material.
fn check_accuracy(c: &Case) {
    let (lsq, mom) = (scores(c, &c.lsq), scores(c, &c.moments));
    eprintln!("least squares:\n{}\nmoments:\n{}", format_scores(&lsq), format_scores(&mom));
    for ((l, m), named) in lsq.iter().zip(&mom).zip(&c.sim.materials) {
        if !named.scored {
            continue;
        }
        assert!(l.rho_d_abs_err <= m.rho_d_abs_err, "{}: ρ_d {} > {}", l.name, l.rho_d_abs_err, m.rho_d_abs_err);
        assert!(l.rho_s_rel_err <= m.rho_s_rel_err, "{}: ρ_s {} > {}", l.name, l.rho_s_rel_err, m.rho_s_rel_err);
        assert!(l.alpha_rel_err <= m.alpha_rel_err, "{}: α {} > {}", l.name, l.alpha_rel_err, m.alpha_rel_err);
    }
}

#[test]
fn refinement_is_at_least_as_accurate_on_the_noisy_test_card() {
    check_accuracy(card());
}

#[test]
fn refinement_is_at_least_as_accurate_on_the_noisy_manuscript() {
    check_accuracy(manuscript());
}
