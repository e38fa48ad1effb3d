//! `lls calibrate camera` on hard board photographs (issue 20 §3): a wide lens with strong
//! barrel distortion (k1 = −0.25, k2 = 0.12 on normalised coordinates, as on real 640 × 480
//! calibration sets), boards seen at up to 60° from the view, defocus, noise, 8-bit sRGB, and a
//! printed board larger than the pattern asked for (11 × 9 inner corners, the 9 × 7 pattern
//! centred on it). The calibration must recover f, the principal point and k1, k2 within 3× the
//! standard errors it reports (σ from (JᵀJ)⁻¹ σ² at the solution), with its corners close to the
//! true ones; with `--tangential` it finds this lens's p1, p2 at 0 within 3σ.

use crate::common;

use common::board::photo;
use lls::calibrate::{calibrate_camera, detect_board, BoardSpec, CalibrationSettings, DetectedBoard};
use lls::capture::{Camera, Intrinsics, RadialDistortion};
use lls::simulate::checkerboard::{BoardPose, CheckerboardSettings};
use lls::Vec3;
use std::path::PathBuf;

fn true_camera() -> Camera {
    let intrinsics = Intrinsics {
        width: 640,
        height: 480,
        focal_px: 657.5,
        principal_point_px: [303.1, 242.6],
    };
    let (d, tilt) = (430.0, 30f64.to_radians());
    let position = Vec3::new(0.0, d * tilt.cos(), d * tilt.sin());
    Camera::look_at(intrinsics, position, Vec3::zeros(), Vec3::y())
        .with_distortion(RadialDistortion { k1: -0.25, k2: 0.12 })
}

/// The board poses: flat on the light box (the world frame), then propped up and turned; view 1
/// is seen at 60° from its normal.
fn poses() -> Vec<BoardPose> {
    let c = |x: f64, y: f64, z: f64| Vec3::new(x, y, z);
    vec![
        BoardPose::flat(),
        BoardPose::tilted(-30.0, 0.0, 4.0, c(0.0, 0.0, 0.0)),
        BoardPose::tilted(25.0, 0.0, -8.0, c(0.0, 20.0, 0.0)),
        BoardPose::tilted(0.0, 38.0, 10.0, c(0.0, 10.0, 0.0)),
        BoardPose::tilted(0.0, -38.0, -12.0, c(0.0, 10.0, 0.0)),
        BoardPose::tilted(-15.0, 25.0, 20.0, c(25.0, 0.0, 10.0)),
        BoardPose::tilted(15.0, -25.0, -20.0, c(-25.0, 0.0, -10.0)),
    ]
}

#[test]
fn strong_distortion_steep_views_and_a_larger_board_recover_the_camera_within_its_sigma() {
    let truth = true_camera();
    let board = BoardSpec {
        inner_cols: 9,
        inner_rows: 7,
        square_mm: 25.0,
    };
    let shots: Vec<CheckerboardSettings> = poses()
        .into_iter()
        .enumerate()
        .map(|(k, pose)| CheckerboardSettings {
            camera: truth.clone(),
            board,
            pose,
            supersample: 3,
            blur_px: 1.2,
            noise_rel: 0.01,
            read_noise: 0.003,
            seed: 40 + k as u64,
            extra_corners: [2, 2],
            ..Default::default()
        })
        .collect();
    let view_angle = |s: &CheckerboardSettings| {
        let n = s.pose.world_from_board * Vec3::y();
        (truth.position_mm - s.pose.centre_mm)
            .normalize()
            .dot(&n)
            .acos()
            .to_degrees()
    };
    assert!(view_angle(&shots[1]) > 59.0, "view 1 at {:.1}°", view_angle(&shots[1]));

    let (mut e2, mut n) = (0.0, 0usize);
    let views: Vec<(PathBuf, DetectedBoard)> = shots
        .iter()
        .enumerate()
        .map(|(k, s)| {
            let name = PathBuf::from(format!("board{k}.png"));
            let d = detect_board(&photo(s), &s.board, &name).unwrap_or_else(|e| panic!("{e}"));
            for j in 0..board.inner_rows {
                for i in 0..board.inner_cols {
                    if let (Some(p), Some(t)) = (d.corners_px[j * board.inner_cols + i], s.true_corner_px(i, j)) {
                        e2 += (p[0] - t.0).powi(2) + (p[1] - t.1).powi(2);
                        n += 1;
                    }
                }
            }
            eprintln!(
                "view {k} at {:.0}°: {} corners, dropped {:?}",
                view_angle(s),
                d.found(),
                d.dropped_lines
            );
            (name, d)
        })
        .collect();
    let corner_rms = (e2 / n as f64).sqrt();
    let cal = calibrate_camera(
        &views,
        640,
        480,
        &CalibrationSettings {
            board,
            ..Default::default()
        },
    )
    .unwrap();
    eprintln!("{}", cal.summary());
    eprintln!("corners against the truth: RMS {corner_rms:.4} px over {n}");
    assert!(n >= 7 * 60, "{n} corners");
    assert!(corner_rms < 0.1, "corner RMS {corner_rms} px");
    assert!(cal.rms_px < 0.1, "reprojection RMS {} px", cal.rms_px);
    for v in &cal.views {
        assert!(v.rms_px < 0.15, "{}: RMS {} px", v.file.display(), v.rms_px);
    }

    let got = &cal.camera;
    let pp = cal.sigma_principal_point_px.expect("principal point estimated");
    let sk = cal.sigma_k.expect("k1, k2 estimated");
    let checks = [
        (
            "f",
            got.intrinsics.focal_px,
            truth.intrinsics.focal_px,
            cal.sigma_focal_px,
        ),
        (
            "cx",
            got.intrinsics.principal_point_px[0],
            truth.intrinsics.principal_point_px[0],
            pp[0],
        ),
        (
            "cy",
            got.intrinsics.principal_point_px[1],
            truth.intrinsics.principal_point_px[1],
            pp[1],
        ),
        ("k1", got.distortion.k1, truth.distortion.k1, sk[0]),
        ("k2", got.distortion.k2, truth.distortion.k2, sk[1]),
    ];
    for (name, est, want, sigma) in checks {
        let z = (est - want) / sigma;
        eprintln!("{name}: {est:.5} against {want:.5}, σ {sigma:.5}: {z:+.2} σ");
        assert!(sigma.is_finite() && sigma > 0.0, "{name}: σ {sigma}");
        assert!(z.abs() <= 3.0, "{name}: {est} against {want} is {z:.2} σ (σ = {sigma})");
    }
    // The σ are those of a well-determined camera.
    assert!(cal.sigma_focal_px < 0.005 * truth.intrinsics.focal_px);
    assert!(
        pp[0] < 1.0 && pp[1] < 1.0 && sk[0] < 0.01 && sk[1] < 0.02,
        "{pp:?} {sk:?}"
    );
    assert!(cal.tangential.is_none());

    // With p1, p2 estimated too (`--tangential`): this lens has none, and the fit says so.
    let settings = CalibrationSettings {
        board,
        tangential: true,
        ..Default::default()
    };
    let tan = calibrate_camera(&views, 640, 480, &settings).unwrap();
    eprintln!("{}", tan.summary());
    let (p, sp) = tan.tangential.expect("p1, p2 estimated");
    for c in 0..2 {
        assert!(sp[c] > 0.0 && sp[c] < 1e-3, "σ p{}: {}", c + 1, sp[c]);
        assert!(p[c].abs() <= 3.0 * sp[c], "p{} = {} ± {}", c + 1, p[c], sp[c]);
    }
    let f = &tan.camera.intrinsics;
    assert!((f.focal_px - truth.intrinsics.focal_px).abs() <= 3.0 * tan.sigma_focal_px);
    assert!(tan.summary().contains("tangential"));
}
