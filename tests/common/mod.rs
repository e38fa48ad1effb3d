//! Shared simulated captures for the end-to-end tests (generated once per test binary, small).

#![allow(dead_code)]

pub mod board;
pub mod breakdown;
pub mod cards;
pub mod dng;
pub mod files;
pub mod fixtures;
pub mod gltf_validator;
pub mod run;
pub mod scores;
pub mod viewer;

use lls::capture::Capture;
use lls::fit::{fit_capture, FitOutput, FitSettings};
use lls::simulate::{simulate, SimSettings, Simulated, TestCard};
use std::path::PathBuf;
use std::sync::OnceLock;

pub struct Case {
    pub dir: tempfile::TempDir,
    pub scan: PathBuf,
    pub sim: Simulated,
    pub fit: FitOutput,
}

pub fn run_case(settings: SimSettings) -> Case {
    let dir = tempfile::tempdir().unwrap();
    let scan = dir.path().join("scan");
    std::fs::create_dir_all(&scan).unwrap();
    let sim = simulate(&TestCard::default(), &settings, &scan, &|_| {}).unwrap();
    let capture = Capture::load(&scan).unwrap();
    let fit = fit_capture(&capture, &FitSettings::default(), &|_, _| {}).unwrap();
    Case { dir, scan, sim, fit }
}

/// The demo's noise-free and noisy test-card captures (160×120).
pub fn clean() -> &'static Case {
    static C: OnceLock<Case> = OnceLock::new();
    C.get_or_init(|| run_case(lls::demo::cases()[0].sim.clone()))
}

pub fn noisy() -> &'static Case {
    static C: OnceLock<Case> = OnceLock::new();
    C.get_or_init(|| run_case(lls::demo::cases()[1].sim.clone()))
}

/// The manuscript (two passes at ±15°, laser, backlight), noise-free and with 1 % noise, 8-bit sRGB.
pub fn run_manuscript(noisy: bool) -> Case {
    let dir = tempfile::tempdir().unwrap();
    let scan = dir.path().join("scan");
    std::fs::create_dir_all(&scan).unwrap();
    let sim = simulate(
        &lls::simulate::Manuscript::default(),
        &lls::demo::manuscript_settings(noisy),
        &scan,
        &|_| {},
    )
    .unwrap();
    let capture = Capture::load(&scan).unwrap();
    let fit = fit_capture(&capture, &FitSettings::default(), &|_, _| {}).unwrap();
    Case { dir, scan, sim, fit }
}

pub fn manuscript_clean() -> &'static Case {
    static C: OnceLock<Case> = OnceLock::new();
    C.get_or_init(|| run_manuscript(false))
}

pub fn manuscript_noisy() -> &'static Case {
    static C: OnceLock<Case> = OnceLock::new();
    C.get_or_init(|| run_manuscript(true))
}
