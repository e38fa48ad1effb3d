//! End-to-end tests of `lls calibrate` on the virtual apparatus's checkerboard photographs and
//! exposure brackets (issue 4). Every figure asserted here is measured in `docs/figures.md`.

use crate::common;

use common::board::photo;
use lls::calibrate::response::{recover_response, BracketImage, ResponseSettings};
use lls::calibrate::{calibrate_camera, detect_board, BoardSpec, CalibrationSettings, CameraCalibration};
use lls::capture::Camera;
use lls::simulate::bracket::BracketSettings;
use lls::simulate::checkerboard::{BoardPose, CheckerboardSettings};
use lls::{LlsError, Vec3};
use std::path::PathBuf;

fn calibrate(shots: &[CheckerboardSettings]) -> CameraCalibration {
    let views: Vec<(PathBuf, lls::calibrate::DetectedBoard)> = shots
        .iter()
        .enumerate()
        .map(|(k, s)| {
            let name = PathBuf::from(format!("board{k}.png"));
            let d = detect_board(&photo(s), &s.board, &name).unwrap();
            (name, d)
        })
        .collect();
    let c = &shots[0].camera;
    calibrate_camera(
        &views,
        c.intrinsics.width,
        c.intrinsics.height,
        &CalibrationSettings::default(),
    )
    .unwrap()
}

/// Pixel → board-plane mapping error (RMS mm) and viewing-direction error (max degrees) over the
/// pixels that see the board.
fn mapping_errors(est: &Camera, truth: &Camera, board: &BoardSpec) -> (f64, f64) {
    let (hw, hd) = (
        0.5 * (board.inner_cols + 1) as f64 * board.square_mm,
        0.5 * (board.inner_rows + 1) as f64 * board.square_mm,
    );
    let (mut s2, mut n, mut worst) = (0.0, 0usize, 0f64);
    for j in (0..truth.height()).step_by(4) {
        for i in (0..truth.width()).step_by(4) {
            let (u, v) = (i as f64 + 0.5, j as f64 + 0.5);
            let p = truth.point_on_plane(u, v, 0.0).unwrap();
            if p.x.abs() > hw || p.z.abs() > hd {
                continue;
            }
            let q = est.point_on_plane(u, v, 0.0).unwrap();
            s2 += (p - q).norm_squared();
            n += 1;
            let a = truth.ray_dir(u, v).angle(&est.ray_dir(u, v)).to_degrees();
            worst = worst.max(a);
        }
    }
    ((s2 / n as f64).sqrt(), worst)
}

fn rel(a: f64, b: f64) -> f64 {
    (a / b - 1.0).abs()
}

fn small_board() -> CheckerboardSettings {
    CheckerboardSettings::default()
}

fn tilted(s: &CheckerboardSettings) -> CheckerboardSettings {
    CheckerboardSettings {
        pose: BoardPose::tilted(20.0, 30.0, 10.0, Vec3::new(0.0, 40.0, 0.0)),
        seed: s.seed + 1,
        ..s.clone()
    }
}

#[test]
fn calib_board_at_55_deg_one_view_meets_tolerances() {
    let s = small_board();
    let truth = s.camera.clone();
    let cal = calibrate(std::slice::from_ref(&s));
    println!("{}", cal.summary());
    let (mm, deg) = mapping_errors(&cal.camera, &truth, &s.board);
    let df = rel(cal.camera.intrinsics.focal_px, truth.intrinsics.focal_px);
    let dd = rel(cal.distance_mm, truth.position_mm.norm());
    println!(
        "one view: RMS {:.3} px, mapping {mm:.4} mm RMS, view dir {deg:.4}° max, focal {:.3} % (σ {:.2} %), distance {:.3} % (σ {:.2} %)",
        cal.rms_px,
        100.0 * df,
        100.0 * cal.sigma_focal_px / cal.camera.intrinsics.focal_px,
        100.0 * dd,
        100.0 * cal.sigma_distance_mm / cal.distance_mm
    );
    assert_eq!(cal.views[0].detected.found(), 63);
    assert!(cal.rms_px < 0.3, "reprojection RMS {}", cal.rms_px);
    assert!(mm < 0.1, "pixel → world {mm} mm RMS");
    assert!(deg < 0.1, "viewing direction {deg}°");
    assert!(df < 0.02 && dd < 0.02, "focal {df}, distance {dd}");
}

#[test]
fn calib_second_tilted_view_tightens_focal_and_distance() {
    let s = small_board();
    let truth = s.camera.clone();
    let one = calibrate(std::slice::from_ref(&s));
    let two = calibrate(&[s.clone(), tilted(&s)]);
    println!("{}", two.summary());
    let (mm, deg) = mapping_errors(&two.camera, &truth, &s.board);
    println!(
        "two views: RMS {:.3} px, mapping {mm:.4} mm, view dir {deg:.4}°, focal {:.3} % (σ {:.2} → {:.2} px), distance {:.3} % (σ {:.2} → {:.2} mm)",
        two.rms_px,
        100.0 * rel(two.camera.intrinsics.focal_px, truth.intrinsics.focal_px),
        one.sigma_focal_px,
        two.sigma_focal_px,
        100.0 * rel(two.distance_mm, truth.position_mm.norm()),
        one.sigma_distance_mm,
        two.sigma_distance_mm
    );
    assert!(two.sigma_focal_px < 0.9 * one.sigma_focal_px);
    assert!(two.sigma_distance_mm < 0.9 * one.sigma_distance_mm);
    assert!(rel(two.camera.intrinsics.focal_px, truth.intrinsics.focal_px) < 0.02);
    assert!(mm < 0.1 && deg < 0.1 && two.rms_px < 0.3);
}

#[test]
fn calib_no_board_and_wrong_size_are_clear_errors() {
    let s = small_board();
    let blank = image::GrayImage::from_pixel(320, 240, image::Luma([128]));
    let e = detect_board(&blank, &s.board, std::path::Path::new("blank.png")).unwrap_err();
    let msg = e.to_string();
    assert!(
        matches!(e, LlsError::Calibration { .. }) && msg.contains("blank.png") && msg.contains("contrast"),
        "{msg}"
    );
    let img = photo(&s);
    let wrong = BoardSpec {
        inner_cols: 8,
        inner_rows: 6,
        square_mm: 20.0,
    };
    let msg = detect_board(&img, &wrong, std::path::Path::new("b.png"))
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("wrong board size") && msg.contains("9×7") && msg.contains("8×6"),
        "{msg}"
    );
    let blurred = CheckerboardSettings {
        blur_px: 10.0,
        ..s.clone()
    };
    let msg = detect_board(&photo(&blurred), &s.board, std::path::Path::new("c.png"))
        .map(|d| format!("found {}", d.found()))
        .unwrap_or_else(|e| e.to_string());
    println!("{msg}");
    assert!(msg.contains("blurred"), "{msg}");
}

#[test]
fn calib_response_curve_within_2_percent() {
    let b = BracketSettings::default();
    let images: Vec<BracketImage> = (0..b.times_s.len())
        .map(|k| BracketImage {
            file: PathBuf::from(format!("b{k}.png")),
            time_s: b.times_s[k],
            width: b.width,
            height: b.height,
            rgb: b.render(k).unwrap(),
        })
        .collect();
    let r = recover_response(&images, &ResponseSettings::default()).unwrap();
    let (lo, hi) = ((0.05f64 * 255.0).ceil() as usize, (0.95f64 * 255.0).floor() as usize);
    let worst = (lo..=hi)
        .map(|z| rel(r.linear[z], b.curve.linear(z as f64 / 255.0)))
        .fold(0f64, f64::max);
    let rms = ((lo..=hi)
        .map(|z| rel(r.linear[z], b.curve.linear(z as f64 / 255.0)).powi(2))
        .sum::<f64>()
        / (hi - lo + 1) as f64)
        .sqrt();
    println!(
        "response: {} samples, worst {:.3} %, RMS {:.3} % over codes {lo}..{hi}",
        r.sample_pixels,
        100.0 * worst,
        100.0 * rms
    );
    assert!(worst < 0.02, "worst relative error {worst}");
}

/// The commands end to end: simulate the calibration photographs, calibrate the camera into a
/// manifest that lacks a camera, recover the response into it, and load the capture.
#[test]
fn calib_cli_writes_camera_and_response_into_a_manifest() {
    let lls = env!("CARGO_BIN_EXE_lls");
    let tmp = tempfile::tempdir().unwrap();
    let sim = tmp.path().join("cal");
    let run = |args: &[&str]| {
        let o = std::process::Command::new(lls).args(args).output().unwrap();
        (
            o.status.success(),
            String::from_utf8_lossy(&o.stdout).to_string() + &String::from_utf8_lossy(&o.stderr),
        )
    };
    let (ok, out) = run(&["simulate-calibration", "--out", sim.to_str().unwrap(), "--views", "1"]);
    assert!(ok, "{out}");
    let scan = tmp.path().join("scan");
    std::fs::create_dir(&scan).unwrap();
    let manifest = scan.join("capture.toml");
    std::fs::write(
        &manifest,
        "# rig constants only\nformat = \"lls-capture\"\nversion = 1\n\n[light]\ntube_diameter_mm = 10.0\ntube_length_mm = 500.0\nheight_mm = 60.0\nlaser_offset_mm = 38.0\n\n[[pass]]\nname = \"a\"\nbeta_deg = 0.0\nframe_pattern = \"f_{index:04}.png\"\nframe_count = 5\nlight_start_mm = [0.0, -100.0]\nlight_step_mm = [0.0, 1.0]\n\n[calibration.diffuse_strip]\nregion_px = [1, 1, 4, 100]\nrho = [0.8, 0.8, 0.8]\n",
    )
    .unwrap();
    let board = sim.join("checkerboard.png");
    let m = manifest.to_str().unwrap();
    let (ok, out) = run(&[
        "calibrate",
        "camera",
        board.to_str().unwrap(),
        "--squares",
        "9x7",
        "--square-mm",
        "20",
        "--manifest",
        m,
    ]);
    assert!(ok, "{out}");
    assert!(
        out.contains("reprojection RMS") && sim.join("checkerboard-corners.png").exists(),
        "{out}"
    );
    // A second run must not silently replace the calibration or the overlay.
    let (ok, out) = run(&["calibrate", "camera", board.to_str().unwrap(), "--manifest", m]);
    assert!(!ok && out.contains("--force"), "{out}");
    let curve = scan.join("response.txt");
    let mut args = vec!["calibrate", "response"];
    let frames: Vec<String> = (0..9)
        .map(|k| sim.join(format!("bracket/frame_{k:02}.png")).display().to_string())
        .collect();
    args.extend(frames.iter().map(|s| s.as_str()));
    args.extend(["--out", curve.to_str().unwrap(), "--manifest", m]);
    let (ok, out) = run(&args);
    assert!(ok, "{out}");
    let cap = lls::capture::Capture::load(&scan).unwrap();
    let text = std::fs::read_to_string(&manifest).unwrap();
    assert!(
        text.starts_with("# rig constants only") && text.contains("file = \"response.txt\""),
        "{text}"
    );
    let f = cap.camera.intrinsics.focal_px;
    assert!(
        (f / CheckerboardSettings::default().camera.intrinsics.focal_px - 1.0).abs() < 0.02,
        "{f}"
    );
    match &cap.response {
        lls::capture::Response::Table(t) => assert_eq!(t.len(), 256),
        other => panic!("{other:?}"),
    }
    // Wrong size and a missing file fail with clear messages.
    let (ok, out) = run(&[
        "calibrate",
        "camera",
        board.to_str().unwrap(),
        "--squares",
        "8x6",
        "--overlay",
        tmp.path().join("o.png").to_str().unwrap(),
    ]);
    assert!(!ok && out.contains("wrong board size"), "{out}");
    let (ok, out) = run(&["calibrate", "camera", "nope.png"]);
    assert!(!ok && out.contains("nope.png") && out.contains("not found"), "{out}");
}

/// A JPEG with its exposure time in EXIF (as a camera writes it).
fn jpeg_with_exposure(path: &std::path::Path, time: Option<(u32, u32)>) {
    use image::ImageEncoder;
    let mut out = Vec::new();
    let mut enc = image::codecs::jpeg::JpegEncoder::new(&mut out);
    if let Some((num, denom)) = time {
        let field = exif::Field {
            tag: exif::Tag::ExposureTime,
            ifd_num: exif::In::PRIMARY,
            value: exif::Value::Rational(vec![exif::Rational { num, denom }]),
        };
        let mut w = exif::experimental::Writer::new();
        w.push_field(&field);
        let mut tiff = std::io::Cursor::new(Vec::new());
        w.write(&mut tiff, false).unwrap();
        enc.set_exif_metadata(tiff.into_inner()).unwrap();
    }
    let img = image::RgbImage::from_pixel(16, 16, image::Rgb([90, 120, 150]));
    enc.write_image(img.as_raw(), 16, 16, image::ExtendedColorType::Rgb8)
        .unwrap();
    std::fs::write(path, out).unwrap();
}

#[test]
fn calib_exposure_times_from_exif() {
    use lls::calibrate::response::bracket_times;
    let dir = tempfile::tempdir().unwrap();
    let (a, b, c) = (
        dir.path().join("a.jpg"),
        dir.path().join("b.jpg"),
        dir.path().join("c.jpg"),
    );
    jpeg_with_exposure(&a, Some((1, 30)));
    jpeg_with_exposure(&b, Some((1, 8)));
    jpeg_with_exposure(&c, None);
    let (t, source) = bracket_times(&[a.clone(), b.clone()], None).unwrap();
    assert_eq!(source, "EXIF");
    assert!(
        (t[0] - 1.0 / 30.0).abs() < 1e-12 && (t[1] - 0.125).abs() < 1e-12,
        "{t:?}"
    );
    // --times wins over EXIF; a photo without an exposure time is named.
    assert_eq!(
        bracket_times(&[a.clone(), b.clone()], Some("1,2")).unwrap().0,
        vec![1.0, 2.0]
    );
    let e = bracket_times(&[a.clone(), c], None).unwrap_err().to_string();
    assert!(e.contains("c.jpg") && e.contains("no exposure time"), "{e}");
    // times.txt beside the first photo wins over EXIF too.
    std::fs::write(dir.path().join("times.txt"), "0.5\n0.25 # second\n").unwrap();
    let (t, source) = bracket_times(&[a, b], None).unwrap();
    assert!(t == vec![0.5, 0.25] && source.ends_with("times.txt"), "{t:?} {source}");
}
