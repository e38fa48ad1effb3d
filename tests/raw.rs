//! Camera raw frames (issue 20 §5): a DNG the test writes itself (`common::dng`, an RGGB
//! mosaic with a black and a white level) reads as the linear RGB it was made from, and a
//! capture of DNG frames fits within the clean tolerances (`docs/capture-format.md`, *Camera
//! raw frames*).

#![cfg(feature = "raw")]

use crate::common;

use common::cards::{material, StripedCard};
use common::dng::{write_bayer_dng, BLACK, WHITE};
use common::scores::{assert_scored_within, Tolerances};
use lls::capture::frame_check::read_header;
use lls::capture::frames::{read_linear, FrameFormat};
use lls::capture::{Capture, Response};
use lls::evaluate::{format_scores, score_materials};
use lls::fit::{fit_capture, FitSettings};
use lls::simulate::{simulate, SimSettings};

/// A smooth colour field: every channel linear in x and y (a demosaic reproduces it inside).
fn gradient(w: usize, h: usize) -> Vec<f32> {
    let mut v = Vec::with_capacity(w * h * 3);
    for j in 0..h {
        for i in 0..w {
            let (x, y) = (i as f32 / w as f32, j as f32 / h as f32);
            v.extend([0.1 + 0.6 * x, 0.2 + 0.3 * y + 0.2 * x, 0.7 - 0.4 * y]);
        }
    }
    v
}

#[test]
fn a_dng_reads_as_the_linear_rgb_it_was_made_from() {
    let dir = tempfile::tempdir().unwrap();
    let (w, h) = (40, 30);
    let mut truth = gradient(w, h);
    truth[3 * (4 * w + 6)] = 1.6; // a red photosite past the white level
    let p = dir.path().join("frame_0000.DNG");
    write_bayer_dng(&p, w, h, &truth);

    let hd = read_header(&p).unwrap();
    assert_eq!(
        (hd.width, hd.height, hd.bits, hd.camera_raw),
        (w as u32, h as u32, 16, true)
    );
    let frame = read_linear(&p, &Response::Linear).unwrap();
    assert_eq!((frame.width, frame.height), (w, h));
    // A demosaic interpolates: each decoded sample lies within the range of the true samples of
    // its 3×3 neighbourhood (up to a count), and the black level is gone (no offset).
    let count = 1.0 / (WHITE - BLACK) as f32;
    let (mut outside, mut sum_err) = (0f32, 0f64);
    for j in 3..h - 3 {
        for i in 3..w - 3 {
            if (i as i64 - 6).abs() <= 3 && (j as i64 - 4).abs() <= 3 {
                continue;
            }
            for c in 0..3 {
                let near = (j - 1..=j + 1).flat_map(|y| (i - 1..=i + 1).map(move |x| (x, y)));
                let vals: Vec<f32> = near.map(|(x, y)| truth[3 * (y * w + x) + c]).collect();
                let (lo, hi) = vals.iter().fold((f32::MAX, f32::MIN), |a, &v| (a.0.min(v), a.1.max(v)));
                let got = frame.pixel(i, j)[c];
                outside = outside.max(lo - got).max(got - hi);
                sum_err += (got - truth[3 * (j * w + i) + c]) as f64;
            }
        }
    }
    let mean_err = sum_err / (3 * (w - 6) * (h - 6)) as f64;
    eprintln!("farthest outside the 3×3 range: {outside:.5}; mean error {mean_err:+.5}");
    assert!(
        outside <= count,
        "a decoded sample {outside} outside its neighbourhood's range"
    );
    assert!(mean_err.abs() < 0.002, "mean error {mean_err}");
    // The sample past the white level reads as 1: clipped, like any integer frame's top code.
    assert_eq!(frame.pixel(6, 4)[0], 1.0);
}

#[test]
fn raw_frames_need_a_linear_response_and_damaged_ones_are_errors_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("broken.nef");
    std::fs::write(&p, b"II*\0\x08\0\0\0 not a raw file").unwrap();
    let e = read_linear(&p, &Response::Linear).unwrap_err().to_string();
    assert!(e.contains("broken.nef"), "{e}");
}

/// A card whose materials stay under the white level at the exposure used: a grey strip and
/// two glossy materials.
fn raw_card() -> StripedCard {
    StripedCard::new(
        "raw-card",
        [
            material("grey strip", [0.5; 3], [0.0; 3], 0.3, false),
            material("satin", [0.35, 0.25, 0.15], [0.12, 0.12, 0.1], 0.12, true),
            material("paper", [0.7, 0.65, 0.55], [0.04; 3], 0.2, true),
        ],
    )
}

#[test]
fn a_capture_of_dng_frames_fits_within_the_clean_tolerances() {
    let dir = tempfile::tempdir().unwrap();
    let scan = dir.path().join("scan");
    std::fs::create_dir_all(&scan).unwrap();
    let settings = SimSettings {
        width: 64,
        height: 48,
        format: FrameFormat::Exr,
        response: Response::Linear,
        ..SimSettings::default()
    };
    let sim = simulate(&raw_card(), &settings, &scan, &|_| {}).unwrap();
    let exr = Capture::load(&scan).unwrap();
    // One exposure for the whole capture, its brightest sample at 0.9 of the white level.
    let frames: Vec<_> = exr.passes.iter().flat_map(|p| p.frames.iter()).collect();
    let linear: Vec<_> = frames
        .iter()
        .map(|f| read_linear(f, &Response::Linear).unwrap())
        .collect();
    let peak = linear.iter().flat_map(|f| f.rgb.iter()).fold(0f32, |a, &b| a.max(b));
    let gain = 0.9 / peak;
    for (f, lin) in frames.iter().zip(&linear) {
        let scaled: Vec<f32> = lin.rgb.iter().map(|v| v * gain).collect();
        write_bayer_dng(&f.with_extension("dng"), lin.width, lin.height, &scaled);
        std::fs::remove_file(f).unwrap();
    }
    let manifest = scan.join("capture.toml");
    let text = std::fs::read_to_string(&manifest).unwrap();
    let raw_text = text.replace(".exr\"", ".dng\"");
    assert_ne!(raw_text, text);
    std::fs::write(&manifest, &raw_text).unwrap();

    let capture = Capture::load(&scan).unwrap();
    let fit = fit_capture(&capture, &FitSettings::default(), &|_, _| {}).unwrap();
    let scores = score_materials(&sim.truth, &fit.maps, &sim.material_id, &sim.material_names);
    eprintln!(
        "DNG frames (peak {peak:.3} → 0.9 of white):\n{}",
        format_scores(&scores)
    );
    let tol = Tolerances {
        valid_fraction: 0.95,
        rho_d_abs: 0.01,
        rho_s_rel: 0.05,
        alpha_rel: 0.05,
    };
    assert_scored_within(&scores, &sim.materials, &tol);

    // A raw capture whose manifest gives a response curve is refused, naming the field.
    std::fs::write(&manifest, raw_text.replace("kind = \"linear\"", "kind = \"srgb\"")).unwrap();
    let capture = Capture::load(&scan).unwrap();
    let Err(e) = fit_capture(&capture, &FitSettings::default(), &|_, _| {}) else {
        panic!("a raw capture with an sRGB response was fitted");
    };
    let e = e.to_string();
    assert!(e.contains("camera.response.kind") && e.contains(".dng"), "{e}");
}

/// A checkerboard photographed raw: read as the grey photograph a camera's JPEG would hold
/// (its luminance, sRGB-encoded), its corners found where the 8-bit photograph's are.
#[test]
fn a_raw_board_photograph_gives_the_corners_of_its_jpeg() {
    use lls::calibrate::{corners::read_gray, detect_board};
    use lls::simulate::checkerboard::CheckerboardSettings;
    let s = CheckerboardSettings::default();
    let enc = s.render().unwrap();
    let (w, h) = (s.camera.width(), s.camera.height());
    let linear: Vec<f32> = enc
        .iter()
        .flat_map(|&e| [lls::image_io::srgb::srgb_to_linear(e.clamp(0.0, 1.0) as f64) as f32; 3])
        .collect();
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("board.dng");
    write_bayer_dng(&p, w, h, &linear);
    let grey = read_gray(&p).unwrap();
    let jpeg_like = common::board::photo(&s);
    // The demosaic shifts single samples at the squares' edges; on average the levels agree.
    let diffs: Vec<i32> = grey
        .pixels()
        .zip(jpeg_like.pixels())
        .map(|(a, b)| (a.0[0] as i32 - b.0[0] as i32).abs())
        .collect();
    let mean = diffs.iter().sum::<i32>() as f64 / diffs.len() as f64;
    assert!(mean <= 1.0, "grey levels differ by {mean} on average");
    let from_raw = detect_board(&grey, &s.board, &p).unwrap();
    let from_png = detect_board(&jpeg_like, &s.board, &p).unwrap();
    let mut far = 0f64;
    for (a, b) in from_raw.corners_px.iter().zip(&from_png.corners_px) {
        let (a, b) = (
            a.expect("a corner of the raw photo"),
            b.expect("a corner of the 8-bit photo"),
        );
        far = far.max((a[0] - b[0]).hypot(a[1] - b[1]));
    }
    eprintln!("grey levels within {mean:.2} on average; corners within {far:.4} px");
    assert!(far < 0.05, "corners {far} px apart");
}
