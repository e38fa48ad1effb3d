//! End to end from photographs only (issue 4, paper §3–§6): a simulated capture whose manifest
//! holds only the frames, the calibration photographs (checkerboard, exposure bracket) and the
//! rig's physical constants; `calibrate_all` derives the camera, the response curve and the light
//! positions, and the fit then meets the core tolerances against ground truth. Frames are 8-bit
//! through the camera's non-linear (filmic) response, decoded through the recovered curve.

use crate::common;

use common::scores::{assert_scored_within, Tolerances};
use lls::calibrate::session::calibrate_all;
use lls::capture::Capture;
use lls::evaluate::{format_scores, score_materials};
use lls::fit::{fit_capture, FitSettings};
use lls::simulate::photographs::{frame_settings, write_photographs_only, PhotographSettings};
use lls::simulate::{simulate, SimSettings, TestCard};

#[test]
fn photographs_only_capture_calibrates_and_fits() {
    let t0 = std::time::Instant::now();
    let dir = tempfile::tempdir().unwrap();
    let scan = dir.path().join("scan");
    std::fs::create_dir_all(&scan).unwrap();
    let photos = PhotographSettings::default();
    let s = frame_settings(
        &SimSettings {
            laser: true,
            ..SimSettings::default()
        },
        &photos,
    );
    let sim = simulate(&TestCard::default(), &s, &scan, &|_| {}).unwrap();
    write_photographs_only(&scan, &s, &photos).unwrap();
    let text = std::fs::read_to_string(scan.join("capture.toml")).unwrap();
    assert!(!text.contains("focal_px") && !text.contains("light_st") && text.contains("[photographs]"));
    let e = Capture::load(&scan).unwrap_err().to_string();
    assert!(e.contains("lls calibrate all"), "{e}");
    eprintln!("simulated in {:.1} s", t0.elapsed().as_secs_f64());

    let t1 = std::time::Instant::now();
    let report = calibrate_all(&scan, false, &|_| {}).unwrap();
    eprintln!(
        "{}\ncalibrated in {:.1} s",
        report.summary(),
        t1.elapsed().as_secs_f64()
    );
    assert!(report.light.iter().all(|m| m.outliers.is_empty()));
    // Everything derived is replaced only with force.
    let again = match calibrate_all(&scan, false, &|_| {}) {
        Ok(_) => panic!("a second calibration replaced the first without --force"),
        Err(e) => e.to_string(),
    };
    assert!(again.contains("--force"), "{again}");

    let capture = Capture::load(&scan).unwrap();
    // The camera: pixel → light-box mapping against the true camera.
    let (w, h) = (capture.camera.width(), capture.camera.height());
    let mut sq = (0.0, 0);
    for j in (0..h).step_by(4) {
        for i in (0..w).step_by(4) {
            let (u, v) = (i as f64 + 0.5, j as f64 + 0.5);
            let a = capture.camera.point_on_plane(u, v, 0.0).unwrap();
            let b = sim.camera.point_on_plane(u, v, 0.0).unwrap();
            sq = (sq.0 + (a - b).norm_squared(), sq.1 + 1);
        }
    }
    let mapping = (sq.0 / sq.1 as f64).sqrt();
    // The light positions against the simulator's (tube centre z per frame), over the frames that
    // saw the laser (the rest of the sweep is the fitted line extrapolated: there the calibrated
    // frame's small scale error grows with the distance travelled) and over all frames.
    let p = &sim.manifest.passes[0];
    let (a, d) = (p.light_start_mm.unwrap(), p.light_step_mm.unwrap());
    let got = &capture.passes[0].light_xz_mm;
    let err = |k: usize| got[k][1] - a[1] - k as f64 * d[1];
    let rms = |ks: &[usize]| (ks.iter().map(|&k| err(k).powi(2)).sum::<f64>() / ks.len() as f64).sqrt();
    let seen: Vec<usize> = (0..got.len())
        .filter(|&k| report.light[0].frames[k].offset_mm.is_some())
        .collect();
    let (light, light_all) = (rms(&seen), rms(&(0..got.len()).collect::<Vec<_>>()));
    // The response: worst relative error of the recovered curve over the middle codes.
    let truth_curve = photos.curve;
    let r = &report.response.as_ref().unwrap().0;
    let curve = (26..230)
        .map(|z| (r.linear[z] / truth_curve.linear(z as f64 / 255.0) - 1.0).abs())
        .fold(0.0, f64::max);
    eprintln!(
        "camera mapping {mapping:.3} mm RMS, light positions {light:.3} mm RMS over the {} frames with the laser \
         ({light_all:.3} mm over all {}), response worst {curve:.4}",
        seen.len(),
        got.len()
    );
    assert!(mapping < 0.2, "mapping {mapping} mm");
    assert!(light < 0.2, "light {light} mm");
    assert!(curve < 0.02, "response {curve}");

    // The test card is flat: the laser's displacement (§7.1, which masks the decals that show no
    // red) is left out, as in `tests/light_motion.rs`; the calibration is what is under test.
    let capture = Capture { laser: None, ..capture };
    let t2 = std::time::Instant::now();
    let fit = fit_capture(&capture, &FitSettings::default(), &|_, _| {}).unwrap();
    let scores = score_materials(&sim.truth, &fit.maps, &sim.material_id, &sim.material_names);
    eprintln!(
        "{}\nfitted in {:.1} s",
        format_scores(&scores),
        t2.elapsed().as_secs_f64()
    );
    let tol = Tolerances {
        valid_fraction: 0.95,
        rho_d_abs: 0.02,
        rho_s_rel: 0.05,
        alpha_rel: 0.05,
    };
    assert_scored_within(&scores, &sim.materials, &tol);
}
