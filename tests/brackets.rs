//! Exposure brackets (issue 20 §2): a pass photographed at two exposures per frame position,
//! merged into one HDR frame while the fit streams. Where a single exposure clips (the specular
//! strip; at a raised exposure the diffuse calibration strip too), the bracketed capture meets
//! the clean tolerances of `tests/flat_fit.rs` (|Δρ_d| ≤ 0.01, Δρ_s/ρ_s and Δα/α ≤ 5 %, more
//! than 95 % of each material's pixels valid) on every material, the strips included.

use crate::common;

use common::run::{lls, ok};
use lls::capture::Capture;
use lls::evaluate::{format_scores, score_materials, MaterialScore};
use lls::fit::{fit_capture, FitOutput, FitSettings};
use lls::maps::mask;
use lls::simulate::{simulate, SimSettings, Simulated, TestCard};
use std::path::{Path, PathBuf};

/// The bracket of the tests: the exposure and one an eighth as long (`--exposures 1,1/8`).
const BRACKET: [f64; 2] = [1.0, 0.125];

struct Case {
    _dir: tempfile::TempDir,
    sim: Simulated,
    fit: lls::Result<FitOutput>,
    seconds: f64,
}

/// The test card at 96 × 72 at `exposure`, with `exposures` (empty: one), fitted.
fn case(exposure: f64, exposures: &[f64]) -> Case {
    let dir = tempfile::tempdir().unwrap();
    let scan = dir.path().join("scan");
    std::fs::create_dir_all(&scan).unwrap();
    let s = SimSettings {
        width: 96,
        height: 72,
        exposure,
        exposures: exposures.to_vec(),
        ..SimSettings::default()
    };
    let sim = simulate(&TestCard::default(), &s, &scan, &|_| {}).unwrap();
    let capture = Capture::load(&scan).unwrap();
    let t = std::time::Instant::now();
    let fit = fit_capture(&capture, &FitSettings::default(), &|_, _| {});
    let seconds = t.elapsed().as_secs_f64();
    Case {
        _dir: dir,
        sim,
        fit,
        seconds,
    }
}

fn scores(c: &Case) -> Vec<MaterialScore> {
    let fit = c.fit.as_ref().unwrap();
    score_materials(&c.sim.truth, &fit.maps, &c.sim.material_id, &c.sim.material_names)
}

fn clipped_pixels(c: &Case) -> usize {
    let m = &c.fit.as_ref().unwrap().maps;
    m.mask.iter().filter(|&&b| b & mask::CLIPPED != 0).count()
}

/// The clean tolerances on every material of the card (the strips too; the diffuse strip has
/// no lobe, so only its ρ_d is scored).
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

/// At the highest exposure one frame's range allows (the diffuse strip just below its clip),
/// the single exposure clips the specular strip; the bracket clips nothing and fits it.
#[test]
fn a_bracket_fits_the_highlights_a_single_exposure_clips() {
    let (single, bracket) = std::thread::scope(|s| {
        let a = s.spawn(|| case(1.15, &[]));
        let b = s.spawn(|| case(1.15, &BRACKET));
        (a.join().unwrap(), b.join().unwrap())
    });
    let (s1, s2) = (scores(&single), scores(&bracket));
    eprintln!(
        "single exposure (fit {:.2} s):\n{}\nbracket 1, 1/8 (fit {:.2} s):\n{}",
        single.seconds,
        format_scores(&s1),
        bracket.seconds,
        format_scores(&s2)
    );
    let strip = |s: &[MaterialScore]| s.iter().find(|m| m.name == "specular strip").unwrap().valid_fraction;
    assert!(
        clipped_pixels(&single) > 0 && strip(&s1) < 0.05,
        "single: {} clipped",
        clipped_pixels(&single)
    );
    assert_eq!(clipped_pixels(&bracket), 0);
    assert_clean(&s2);
}

/// Raised further, one exposure clips the diffuse calibration strip itself and cannot be fitted;
/// the bracket still meets the clean tolerances.
#[test]
fn a_bracket_fits_a_capture_whose_calibration_strip_clips_in_one_exposure() {
    let (single, bracket) = std::thread::scope(|s| {
        let a = s.spawn(|| case(1.3, &[]));
        let b = s.spawn(|| case(1.3, &BRACKET));
        (a.join().unwrap(), b.join().unwrap())
    });
    let e = single
        .fit
        .as_ref()
        .err()
        .expect("the single exposure fitted")
        .to_string();
    assert!(e.contains("calibration region") && e.contains("clipped"), "{e}");
    let s2 = scores(&bracket);
    eprintln!(
        "bracket 1, 1/8 at exposure 1.3 (fit {:.2} s):\n{}",
        bracket.seconds,
        format_scores(&s2)
    );
    assert_eq!(clipped_pixels(&bracket), 0);
    assert_clean(&s2);
}

/// `lls simulate --exposures 1,1/8` at 40×30, written once.
fn small() -> &'static Path {
    static B: std::sync::OnceLock<(tempfile::TempDir, PathBuf)> = std::sync::OnceLock::new();
    &B.get_or_init(|| {
        let d = tempfile::tempdir().unwrap();
        let scan = d.path().join("scan");
        let s = scan.to_str().unwrap();
        ok(&[
            "simulate",
            "--out",
            s,
            "--size",
            "40x30",
            "--exposure",
            "1.15",
            "--exposures",
            "1,1/8",
        ]);
        (d, scan)
    })
    .1
}

/// A copy of the small capture whose manifest is edited by `edit` (text in, text out).
fn edited(edit: impl Fn(String) -> String) -> (tempfile::TempDir, PathBuf) {
    let d = tempfile::tempdir().unwrap();
    let scan = d.path().join("scan");
    common::files::copy_dir(small(), &scan);
    let m = scan.join("capture.toml");
    std::fs::write(&m, edit(std::fs::read_to_string(&m).unwrap())).unwrap();
    (d, scan)
}

#[test]
fn simulate_writes_each_exposure_and_the_manifest_names_them() {
    let scan = small();
    let text = std::fs::read_to_string(scan.join("capture.toml")).unwrap();
    assert!(
        text.contains(r#"frame_pattern = ["pass0/frame_{index:04}_e0.png", "pass0/frame_{index:04}_e1.png"]"#)
            && text.contains("exposure_times = [1.0, 0.125]"),
        "{text}"
    );
    let capture = Capture::load(scan).unwrap();
    let b = capture.passes[0].bracket.as_ref().unwrap();
    assert_eq!(b.times, BRACKET);
    assert!(b.frames.iter().flatten().all(|f| f.is_file()));
    assert_eq!(b.frames[0], capture.passes[0].frames);
    // The long exposure clips where the short one does not: they are two photographs.
    let (a, e) = (&b.frames[0][b.frames[0].len() / 2], &b.frames[1][b.frames[0].len() / 2]);
    assert_ne!(std::fs::read(a).unwrap(), std::fs::read(e).unwrap());
    for (bad, why) in [
        ("1", "2 or 3 exposure times"),
        ("1,1/2,1/4,1/8", "2 or 3 exposure times"),
        ("1,0", "expected exposure times"),
        ("1,x", "expected exposure times"),
    ] {
        let out = scan.with_file_name(format!("bad{}", bad.len()));
        let (success, text) = lls(&["simulate", "--out", out.to_str().unwrap(), "--exposures", bad]);
        assert!(
            !success && text.contains("--exposures") && text.contains(why),
            "{bad}: {text}"
        );
    }
    let (success, text) = lls(&[
        "simulate",
        "--out",
        "/nonexistent/x",
        "--exposures",
        "1,1/8",
        "--format",
        "exr",
    ]);
    assert!(!success && text.contains("exposures") && text.contains("EXR"), "{text}");
}

#[test]
fn bracketed_manifest_errors_name_the_pass_exposure_and_field() {
    let two = r#"exposure_times = [1.0, 0.125]"#;
    let patterns = r#"frame_pattern = ["pass0/frame_{index:04}_e0.png", "pass0/frame_{index:04}_e1.png"]"#;
    let cases: Vec<(String, &str, &str)> = vec![
        (
            two.replace("0.125]", "0.125, 0.5]"),
            "pass[0].exposure_times",
            "one time per exposure (2)",
        ),
        (
            two.replace("0.125", "-0.5"),
            "pass[0].exposure_times[1]",
            "positive finite",
        ),
        (String::new(), "pass[0].exposure_times", "required with a bracket"),
        (
            two.replace("1.0", "inf"),
            "pass[0].exposure_times[0]",
            "positive finite",
        ),
    ];
    for (times, field, why) in &cases {
        let (_d, scan) = edited(|t| t.replace(two, times));
        let e = Capture::load(&scan).unwrap_err().to_string();
        assert!(e.contains(field) && e.contains(why), "{times}: {e}");
    }
    let pattern_cases = [
        (
            r#"frame_pattern = ["pass0/frame_{index:04}_e0.png", "pass0/frame_{index:04}_e1.png", "a{index}", "b{index}"]"#,
            "pass[0].frame_pattern",
            "2 to 3 exposures",
        ),
        (
            r#"frame_pattern = ["pass0/frame_{index:04}_e0.png", "nope.png"]"#,
            "pass[0].frame_pattern[1]",
            "{index}",
        ),
        (
            r#"frame_pattern = ["pass0/frame_{index:04}_e0.png", "pass0/frame_{index:04}_e0.png"]"#,
            "pass[0].frame_pattern[1]",
            "listed twice",
        ),
        (
            r#"frame_pattern = "pass0/frame_{index:04}_e0.png""#,
            "pass[0].exposure_times",
            "without a bracket",
        ),
    ];
    for (pat, field, why) in pattern_cases {
        let (_d, scan) = edited(|t| t.replace(patterns, pat));
        let e = Capture::load(&scan).unwrap_err().to_string();
        assert!(e.contains(field) && e.contains(why), "{pat}: {e}");
    }
    // `frames = [[…], …]`: one list per exposure, each as long as the first.
    let (_d, scan) = edited(|t| {
        let list = |e: usize, n: usize| -> String {
            let names: Vec<String> = (0..n).map(|k| format!("\"pass0/frame_{k:04}_e{e}.png\"")).collect();
            format!("[{}]", names.join(", "))
        };
        t.replace(patterns, &format!("frames = [{}, {}]", list(0, 20), list(1, 19)))
            .replace("frame_count", "# frame_count")
    });
    let e = Capture::load(&scan).unwrap_err().to_string();
    assert!(
        e.contains("pass[0].frames[1]") && e.contains("exposure 1 has 19 frames"),
        "{e}"
    );
}

/// A file of the second exposure missing, or of the wrong size: the fit's check names the pass,
/// the frame, the exposure and the file before any work.
#[test]
fn a_bad_file_of_one_exposure_is_named() {
    for broken in ["missing", "small"] {
        let (_d, scan) = edited(|t| t);
        let bad = scan.join("pass0/frame_0003_e1.png");
        match broken {
            "missing" => std::fs::remove_file(&bad).unwrap(),
            _ => image::RgbImage::new(8, 6).save(&bad).unwrap(),
        }
        let capture = Capture::load(&scan).unwrap();
        let e = match fit_capture(&capture, &FitSettings::default(), &|_, _| {}) {
            Ok(_) => panic!("{broken}: fitted"),
            Err(e) => e.to_string(),
        };
        let why = if broken == "missing" {
            "not found"
        } else {
            "expected 40×30"
        };
        assert!(
            e.contains("frame_0003_e1.png") && e.contains("exposure 1") && e.contains("frame 3") && e.contains(why),
            "{broken}: {e}"
        );
    }
}

/// `lls fit` and `lls trace` read a bracketed capture: the trace's observed values are the
/// merged frames' (the specular strip's peak above one exposure's clip level, unclipped).
#[test]
fn fit_and_trace_read_a_bracketed_capture() {
    let d = tempfile::tempdir().unwrap();
    let maps = d.path().join("maps");
    let scan = small().to_str().unwrap();
    let text = ok(&["fit", scan, "-o", maps.to_str().unwrap()]);
    assert!(text.contains("pixels valid") && !text.contains("clipped"), "{text}");
    let capture = Capture::load(small()).unwrap();
    let fit = fit_capture(&capture, &FitSettings::default(), &|_, _| {}).unwrap();
    // The glossiest pixel: the specular strip (ρ_s 0.6).
    let m = &fit.maps.material;
    let k = (0..m.rho_s.len())
        .max_by(|&a, &b| m.rho_s[a][1].total_cmp(&m.rho_s[b][1]))
        .unwrap();
    let pixel = (k % 40, k / 40);
    let t = lls::inspect::trace_data(&capture, &fit.maps, fit.report.scale, 0, pixel).unwrap();
    let peak = t.observed.iter().map(|o| o[1]).fold(0.0f32, f32::max);
    let single_clip = 0.995;
    assert!(
        peak > 2.0 * single_clip && (peak as f64) < capture.clip_level(false),
        "peak {peak}"
    );
    let out = d.path().join("trace.png");
    let p = format!("{},{}", pixel.0, pixel.1);
    ok(&[
        "trace",
        scan,
        "--maps",
        maps.to_str().unwrap(),
        "--pixel",
        &p,
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(out.is_file());
}

/// A bracketed capture as a rig leaves it (8-bit frames through the filmic curve, the board and
/// the response bracket, no camera numbers or light positions): `lls calibrate all` finds the
/// camera, the response and the light motion (the laser in the merged frames), and the fit meets
/// the tolerances of `tests/photographs.rs` with the specular strip unclipped.
#[test]
fn calibrate_all_reads_a_bracketed_capture() {
    use lls::simulate::photographs::{frame_settings, write_photographs_only, PhotographSettings};
    let dir = tempfile::tempdir().unwrap();
    let scan = dir.path().join("scan");
    std::fs::create_dir_all(&scan).unwrap();
    let photos = PhotographSettings::default();
    let base = SimSettings {
        laser: true,
        exposures: BRACKET.to_vec(),
        ..SimSettings::default()
    };
    let s = frame_settings(&base, &photos);
    let sim = simulate(&TestCard::default(), &s, &scan, &|_| {}).unwrap();
    write_photographs_only(&scan, &s, &photos).unwrap();
    let report = lls::calibrate::session::calibrate_all(&scan, false, &|_| {}).unwrap();
    eprintln!("{}", report.summary());
    let capture = Capture::load(&scan).unwrap();
    assert!(capture.passes[0].bracket.is_some());
    // The test card is flat: the laser's displacement is left out, as in `tests/photographs.rs`.
    let capture = Capture { laser: None, ..capture };
    let fit = fit_capture(&capture, &FitSettings::default(), &|_, _| {}).unwrap();
    let scores = score_materials(&sim.truth, &fit.maps, &sim.material_id, &sim.material_names);
    eprintln!("{}", format_scores(&scores));
    let tol = common::scores::Tolerances {
        valid_fraction: 0.95,
        rho_d_abs: 0.02,
        rho_s_rel: 0.05,
        alpha_rel: 0.05,
    };
    common::scores::assert_scored_within(&scores, &sim.materials, &tol);
    let strip = scores.iter().find(|m| m.name == "specular strip").unwrap();
    assert!(
        strip.valid_fraction > 0.95,
        "specular strip {:.0}% valid",
        100.0 * strip.valid_fraction
    );
}
