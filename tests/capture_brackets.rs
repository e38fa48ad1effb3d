//! `lls capture run` photographing an exposure bracket at every frame position (issue 20 §2,
//! `--pass-exposures`): the virtual rig at an exposure where one photograph clips the test
//! card's specular strip, shot long + short, calibrated by `lls calibrate all` and fitted,
//! meets the clean tolerances of `tests/brackets.rs` (|Δρ_d| ≤ 0.01, Δρ_s/ρ_s and Δα/α ≤ 5 %,
//! more than 95 % of each material's pixels valid) where the same rig with the long exposure
//! alone clips the strip; a run stopped mid-bracket and resumed gives the uninterrupted
//! capture, manifest and files alike; the flag's errors; `--fit` refused.

use crate::common;

use common::run::{lls, ok};
use lls::evaluate::{format_scores, score_materials, MaterialScore};
use lls::maps::{mask, Maps};
use lls::rig::record::Record;
use lls::rig::RigPlan;
use std::path::Path;

/// The long exposure: the virtual camera (metered at 1/30 s, the apparatus's exposure 0.7)
/// renders it at 0.7 · 30/19 ≈ 1.105, where one photograph clips the specular strip but not
/// the diffuse calibration strip (`tests/brackets.rs` clips the strip at 1.15).
const LONG: &str = "1/19";
/// The bracket: the long exposure and one an eighth as long.
const BRACKET: &str = "1/19,1/152";

/// `capture init` + `capture run` + `calibrate all` with the virtual camera and stage, the
/// passes shot at `exposures`; then the fit (the laser left out, as in `tests/capture.rs`:
/// the flat card's decals show no red) and the scores against the simulator's truth.
fn capture_and_fit(root: &Path, name: &str, exposures: &str) -> (Maps, Vec<MaterialScore>) {
    let scan = root.join(name);
    let s = scan.to_str().unwrap();
    ok(&[
        "capture",
        "init",
        s,
        "--camera",
        "virtual",
        "--stage",
        "virtual",
        "--size",
        "128x96",
        "--step-mm",
        "2",
        "--pass-exposures",
        exposures,
    ]);
    ok(&["capture", "run", s, "--yes"]);
    ok(&["calibrate", "all", s]);
    let plan = RigPlan::load(&scan).unwrap();
    let truth_dir = root.join(format!("{name}-truth"));
    std::fs::create_dir_all(&truth_dir).unwrap();
    let settings = lls::simulate::SimSettings {
        frames: Some(3),
        ..lls::rig::camera::virtual_settings(&plan)
    };
    let sim = lls::simulate::simulate(&lls::simulate::TestCard::default(), &settings, &truth_dir, &|_| {}).unwrap();
    let capture = lls::capture::Capture::load(&scan).unwrap();
    let capture = lls::capture::Capture { laser: None, ..capture };
    let maps = lls::fit::fit_capture(&capture, &lls::fit::FitSettings::default(), &|_, _| {})
        .unwrap()
        .maps;
    let scores = score_materials(&sim.truth, &maps, &sim.material_id, &sim.material_names);
    (maps, scores)
}

/// The clean tolerances on every material of the card (the diffuse strip has no lobe: only its
/// ρ_d is scored), as `tests/brackets.rs` asserts them.
fn assert_clean(scores: &[MaterialScore]) {
    for m in scores {
        let name = &m.name;
        assert!(
            m.valid_fraction > 0.95,
            "{name}: {:.0}% valid",
            100.0 * m.valid_fraction
        );
        assert!(m.rho_d_abs_err <= 0.01, "{name}: |Δρ_d| = {}", m.rho_d_abs_err);
        if m.true_rho_s > 0.0 {
            assert!(m.rho_s_rel_err <= 0.05, "{name}: Δρ_s/ρ_s = {}", m.rho_s_rel_err);
            assert!(m.alpha_rel_err <= 0.05, "{name}: Δα/α = {}", m.alpha_rel_err);
        }
    }
}

fn clipped(maps: &Maps) -> usize {
    maps.mask.iter().filter(|&&b| b & mask::CLIPPED != 0).count()
}

#[test]
fn a_bracketed_rig_capture_fits_the_highlight_one_exposure_clips() {
    let dir = tempfile::tempdir().unwrap();
    let t0 = std::time::Instant::now();
    let (single, bracket) = std::thread::scope(|s| {
        let a = s.spawn(|| capture_and_fit(dir.path(), "single", LONG));
        let b = s.spawn(|| capture_and_fit(dir.path(), "bracket", BRACKET));
        (a.join().unwrap(), b.join().unwrap())
    });
    eprintln!(
        "captured, calibrated and fitted both in {:.1} s\nlong exposure {LONG} alone:\n{}\nbracket {BRACKET}:\n{}",
        t0.elapsed().as_secs_f64(),
        format_scores(&single.1),
        format_scores(&bracket.1)
    );
    let text = std::fs::read_to_string(dir.path().join("bracket/capture.toml")).unwrap();
    assert!(
        text.contains(r#"frames = [["pass0/frame_0000_e0.png""#) && text.contains("exposure_times = [1.0, 0.125]"),
        "{text}"
    );
    let strip = |s: &[MaterialScore]| s.iter().find(|m| m.name == "specular strip").unwrap().valid_fraction;
    assert!(
        clipped(&single.0) > 0 && strip(&single.1) < 0.05,
        "the long exposure alone: {} clipped, specular strip {:.0}% valid",
        clipped(&single.0),
        100.0 * strip(&single.1)
    );
    assert_eq!(clipped(&bracket.0), 0);
    assert_clean(&bracket.1);
}

const SMALL: &[&str] = &[
    "--camera",
    "virtual",
    "--stage",
    "virtual",
    "--settle-ms",
    "0",
    "--size",
    "32x24",
    "--length-mm",
    "12",
    "--bracket",
    "1/8,1/2,2",
    "--pass-exposures",
    BRACKET,
];

/// Every recorded file of the capture, as bytes, and `capture.toml`'s text.
fn contents(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out: Vec<(String, Vec<u8>)> = (Record::load(dir).unwrap().files().iter())
        .map(|f| (f.clone(), std::fs::read(dir.join(f)).unwrap()))
        .collect();
    let manifest = std::fs::read_to_string(dir.join("capture.toml")).unwrap();
    out.push(("capture.toml".into(), manifest.into_bytes()));
    out
}

#[test]
fn a_run_stopped_mid_bracket_resumes_into_the_uninterrupted_capture() {
    let dir = tempfile::tempdir().unwrap();
    let init = |name: &str| {
        let scan = dir.path().join(name);
        let mut args = vec!["capture", "init", scan.to_str().unwrap()];
        args.extend(SMALL);
        ok(&args);
        scan
    };
    let whole = init("whole");
    ok(&["capture", "run", whole.to_str().unwrap()]);
    let whole = contents(&whole);
    let frames = whole.iter().filter(|(f, _)| f.starts_with("pass0/")).count();
    assert!(frames >= 6 && frames % 2 == 0, "{frames}");
    assert!(whole.iter().any(|(f, _)| f == "pass0/frame_0003_e1.png"));

    // Photographs 1 + 3 (the board, the calibration bracket), then two per position: the 12th
    // is position 3's short exposure, after its long one was written.
    let scan = init("stopped");
    let s = scan.to_str().unwrap();
    let (success, e) = lls(&["capture", "run", s, "--camera", "virtual:fail@12"]);
    assert!(!success && e.contains("photograph 12") && e.contains("--resume"), "{e}");
    assert!(scan.join("pass0/frame_0003_e0.png").is_file());
    let partial = Record::load(&scan).unwrap();
    let lists = partial.passes[0].bracket_frames.clone().unwrap();
    assert_eq!(lists.iter().map(Vec::len).collect::<Vec<_>>(), [3, 3], "{lists:?}");
    // The partial folder is a valid (uncalibrated) capture: its manifest lists whole brackets.
    let fit = lls(&["fit", s, "--out", dir.path().join("m").to_str().unwrap()]).1;
    assert!(fit.contains("calibrate all"), "{fit}");
    ok(&["capture", "run", s, "--resume", "--camera", "virtual"]);
    let got = contents(&scan);
    assert_eq!(got.len(), whole.len());
    for (a, b) in got.iter().zip(&whole) {
        assert!(a == b, "{} differs from the uninterrupted capture's", a.0);
    }
}

#[test]
fn pass_exposure_errors_name_the_flag_and_the_live_fit_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    for (bad, why) in [
        ("1/30,1/30", "given twice"),
        ("1/30,1/60,1/120,1/240", "at most 3"),
        ("1/30,0", "expected exposure times > 0 s"),
        ("1/30,x", "expected exposure times > 0 s"),
    ] {
        let scan = dir.path().join(format!("bad{}", bad.len()));
        let (success, text) = lls(&[
            "capture",
            "init",
            scan.to_str().unwrap(),
            "--size",
            "32x24",
            "--pass-exposures",
            bad,
        ]);
        assert!(
            !success && text.contains("pass-exposures") && text.contains(why),
            "{bad}: {text}"
        );
        assert!(!scan.exists(), "{bad}");
    }
    let scan = dir.path().join("scan");
    let mut args = vec!["capture", "init", scan.to_str().unwrap()];
    args.extend(SMALL);
    ok(&args);
    let maps = dir.path().join("maps");
    let (success, e) = lls(&[
        "capture",
        "run",
        scan.to_str().unwrap(),
        "--fit",
        maps.to_str().unwrap(),
    ]);
    assert!(!success && e.contains("--fit") && e.contains("pass_exposures_s"), "{e}");
    assert!(Record::load(&scan).unwrap().count() == 0 && !maps.exists());
}
