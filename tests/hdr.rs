//! HDR frames (issue 20 §1): float frames with a linear response are not clipped unless the
//! manifest states `camera.response.clip_linear`; integer frames keep the 0.995 × top rule.
//! A capture rendered to OpenEXR with its glossy peaks at ≥ 10× the calibration strip's level
//! meets the clean tolerances with those pixels valid (`docs/capture-format.md`, *HDR frames*).

use crate::common;

use common::cards::{material, StripedCard};
use common::scores::{assert_scored_within, Tolerances};
use lls::capture::frames::read_linear;
use lls::capture::frames::FrameFormat;
use lls::capture::{Capture, Response};
use lls::evaluate::{format_scores, score_materials};
use lls::fit::{fit_capture, FitSettings};
use lls::maps::mask;
use lls::simulate::{simulate, SimSettings};
use std::time::Instant;

/// A card with a mid-grey calibration strip (ρ = 0.5, like a 50 % reflectance standard) and two
/// glossy materials: gilt (a sharp, strong lobe) and varnish (a broader one).
fn hdr_card() -> StripedCard {
    StripedCard::new(
        "hdr-card",
        [
            material("grey strip", [0.5; 3], [0.0; 3], 0.3, false),
            material("gilt", [0.08, 0.06, 0.02], [0.9, 0.75, 0.4], 0.03, true),
            material("varnish", [0.3, 0.2, 0.1], [0.5; 3], 0.06, true),
        ],
    )
}

/// The brightest linear sample every pixel reaches over the first pass's frames.
fn pixel_peaks(capture: &Capture) -> Vec<f32> {
    let cam = &capture.camera.intrinsics;
    let mut peak = vec![0f32; cam.width as usize * cam.height as usize];
    for f in &capture.passes[0].frames {
        let frame = read_linear(f, &capture.response).unwrap();
        for (k, p) in peak.iter_mut().enumerate() {
            *p = p.max(frame.rgb[3 * k..3 * k + 3].iter().fold(0f32, |a, &b| a.max(b)));
        }
    }
    peak
}

#[test]
fn float_frames_with_peaks_at_ten_times_the_strip_fit_with_those_pixels_valid() {
    let dir = tempfile::tempdir().unwrap();
    let scan = dir.path().join("scan");
    std::fs::create_dir_all(&scan).unwrap();
    // The simulator's default exposure puts a ρ_d = 1 surface at 0.7 at t_d; EXR frames are
    // linear and unbounded.
    let settings = SimSettings {
        width: 48,
        height: 36,
        format: FrameFormat::Exr,
        response: Response::Linear,
        ..SimSettings::default()
    };
    let t0 = Instant::now();
    let sim = simulate(&hdr_card(), &settings, &scan, &|_| {}).unwrap();
    eprintln!("simulated in {:.1} s", t0.elapsed().as_secs_f64());
    let capture = Capture::load(&scan).unwrap();
    assert_eq!(capture.clip_linear, None);

    let peak = pixel_peaks(&capture);
    let ids = &sim.material_id;
    let strip = 0;
    let strip_level = (0..ids.len())
        .filter(|&k| ids[k] == strip)
        .map(|k| peak[k])
        .fold(0f32, f32::max);
    // The scored materials' pixels whose peak the 0.995 rule of integer frames would clip.
    let scored = |k: usize| sim.materials.get(ids[k] as usize).is_some_and(|m| m.scored);
    for (id, m) in sim.materials.iter().enumerate() {
        let top = (0..ids.len())
            .filter(|&k| ids[k] as usize == id)
            .map(|k| peak[k])
            .fold(0f32, f32::max);
        eprintln!(
            "{} (scored {}): peak {top:.3} = {:.1}× the strip",
            m.name,
            m.scored,
            top / strip_level
        );
    }
    let bright: Vec<usize> = (0..ids.len()).filter(|&k| scored(k) && peak[k] >= 1.0).collect();
    let brightest = bright.iter().map(|&k| peak[k]).fold(0f32, f32::max);
    eprintln!(
        "strip peak {strip_level:.3}; {} scored pixels reach ≥ 1, the brightest {brightest:.2} ({:.1}× the strip)",
        bright.len(),
        brightest / strip_level
    );
    assert!(strip_level > 0.1 && strip_level < 1.0, "strip peak {strip_level}");
    assert!(brightest >= 10.0 * strip_level, "brightest peak {brightest}");
    assert!(bright.len() >= 200, "{} bright pixels", bright.len());

    let t0 = Instant::now();
    let fit = fit_capture(&capture, &FitSettings::default(), &|_, _| {}).unwrap();
    eprintln!("fitted in {:.1} s", t0.elapsed().as_secs_f64());
    let m = &fit.maps;
    let clipped = bright.iter().filter(|&&k| m.mask[k] & mask::CLIPPED != 0).count();
    assert_eq!(
        clipped,
        0,
        "{clipped} of the {} bright pixels masked clipped",
        bright.len()
    );
    let valid = bright.iter().filter(|&&k| m.mask[k] == 0).count();
    assert!(
        valid as f64 >= 0.95 * bright.len() as f64,
        "{valid} of {} bright pixels valid",
        bright.len()
    );
    let scores = score_materials(&sim.truth, m, ids, &sim.material_names);
    eprintln!("{}", format_scores(&scores));
    let tol = Tolerances {
        valid_fraction: 0.95,
        rho_d_abs: 0.01,
        rho_s_rel: 0.05,
        alpha_rel: 0.05,
    };
    assert_scored_within(&scores, &sim.materials, &tol);

    // A level the manifest states holds for float frames too: at 1.0 the bright pixels clip
    // (and are fitted by the censored fit, `fit::censored`, or masked clipped).
    let manifest = scan.join("capture.toml");
    let text = std::fs::read_to_string(&manifest).unwrap();
    let stated = text.replace("[camera.response]", "[camera.response]\nclip_linear = 1.0");
    assert_ne!(stated, text);
    std::fs::write(&manifest, stated).unwrap();
    let capture = Capture::load(&scan).unwrap();
    assert_eq!(capture.clip_level(true), 1.0);
    let fit = fit_capture(&capture, &FitSettings::default(), &|_, _| {}).unwrap();
    let clipped = bright
        .iter()
        .filter(|&&k| fit.maps.mask[k] & (mask::CLIPPED | mask::CENSORED) != 0)
        .count();
    assert!(
        clipped as f64 >= 0.95 * bright.len() as f64,
        "with clip_linear = 1: {clipped} of {} clipped or censored",
        bright.len()
    );
    clip_level_follows_the_sample_type_and_the_manifest(capture);
}

/// The clip level by sample type and response: integer frames and float frames through a curve
/// clip at 0.995 × the curve's top; float frames with a linear response do not clip; a stated
/// level holds for all.
fn clip_level_follows_the_sample_type_and_the_manifest(mut capture: Capture) {
    capture.clip_linear = None;
    capture.response = Response::Linear;
    assert_eq!(capture.clip_level(false), 0.995);
    assert_eq!(capture.clip_level(true), f64::INFINITY);
    capture.response = Response::Srgb;
    assert!((capture.clip_level(true) - 0.995).abs() < 1e-12);
    capture.response = Response::Table(vec![0.0, 0.5, 4.0]);
    assert!((capture.clip_level(false) - 0.995 * 4.0).abs() < 1e-12);
    capture.clip_linear = Some(250.0);
    assert_eq!(capture.clip_level(true), 250.0);
    assert_eq!(capture.clip_level(false), 250.0);
}
