//! Light motion from the laser (paper §4.2): `lls calibrate light` on simulated test-card captures
//! recovers the tube's positions, reports a slipping gantry, and the capture then fits.

use crate::common;

use common::scores::{assert_scored_within, Tolerances};
use lls::calibrate::light::{calibrate_light, LightMotion, LightSettings};
use lls::calibrate::manifest::{load_capture_for_light, write_light_into_manifest};
use lls::capture::Capture;
use lls::evaluate::{format_scores, score_materials};
use lls::fit::{fit_capture, FitSettings};
use lls::simulate::{simulate, SimSettings, Simulated, TestCard};
use std::path::Path;

fn settings(offsets: Option<Vec<f64>>) -> SimSettings {
    SimSettings {
        width: 80,
        height: 60,
        laser: true,
        light_offsets_mm: offsets,
        ..SimSettings::default()
    }
}

/// The true tube centres of pass 0 from the simulator's manifest.
fn truth(sim: &Simulated) -> Vec<[f64; 2]> {
    let p = &sim.manifest.passes[0];
    match (&p.light_positions_mm, p.light_start_mm, p.light_step_mm) {
        (Some(l), _, _) => l.clone(),
        (None, Some(a), Some(d)) => (0..p.frame_count.unwrap())
            .map(|k| [a[0] + k as f64 * d[0], a[1] + k as f64 * d[1]])
            .collect(),
        _ => unreachable!(),
    }
}

/// Replaces the pass's light positions by a wrong start and step.
fn spoil(scan: &Path) {
    let file = scan.join("capture.toml");
    let text = std::fs::read_to_string(&file).unwrap();
    let mut root: toml::Table = toml::from_str(&text).unwrap();
    let p = root["pass"].as_array_mut().unwrap()[0].as_table_mut().unwrap();
    for f in ["light_positions_mm", "light_start_mm", "light_step_mm"] {
        p.remove(f);
    }
    p.insert("light_start_mm".into(), toml::Value::try_from([0.0, -90.0]).unwrap());
    p.insert("light_step_mm".into(), toml::Value::try_from([0.0, 1.3]).unwrap());
    std::fs::write(&file, toml::to_string(&root).unwrap()).unwrap();
}

fn calibrate(scan: &Path) -> LightMotion {
    let capture = load_capture_for_light(scan).unwrap();
    let m = calibrate_light(&capture, &LightSettings::default(), &|_| {}).unwrap();
    eprintln!("{}", m.summary());
    if std::env::var("LLS_DEBUG").is_ok() {
        for (k, f) in m.frames.iter().enumerate() {
            eprintln!("{k} {:?} {} {}", f.offset_mm, f.columns, f.inliers);
        }
    }
    write_light_into_manifest(scan, 0, &m, true).unwrap();
    m
}

fn rms_z(a: &[[f64; 2]], b: &[[f64; 2]]) -> f64 {
    (a.iter().zip(b).map(|(p, q)| (p[1] - q[1]).powi(2)).sum::<f64>() / a.len() as f64).sqrt()
}

#[test]
fn light_positions_within_0_2_mm_and_capture_fits() {
    let dir = tempfile::tempdir().unwrap();
    let scan = dir.path().join("scan");
    std::fs::create_dir_all(&scan).unwrap();
    let sim = simulate(&TestCard::default(), &settings(None), &scan, &|_| {}).unwrap();
    let true_xz = truth(&sim);
    spoil(&scan);
    let m = calibrate(&scan);
    assert!(m.outliers.is_empty(), "{:?}", m.outliers);
    let capture = Capture::load(&scan).unwrap();
    let got = &capture.passes[0].light_xz_mm;
    let rms = rms_z(got, &true_xz);
    eprintln!(
        "light positions: RMS {rms:.4} mm against the truth; fit RMS {:.4} mm",
        m.rms_mm
    );
    assert!(rms < 0.2, "RMS {rms} mm");
    assert!(got.iter().all(|c| c[0] == 0.0));

    // The flat fit (§6): the test card is flat, so the laser's displacement (§7.1, which masks the
    // decals that show no red) is left out; the light positions are what is under test.
    let flat = Capture {
        laser: None,
        ..capture.clone()
    };
    let fit = fit_capture(&flat, &FitSettings::default(), &|_, _| {}).unwrap();
    let scores = score_materials(&sim.truth, &fit.maps, &sim.material_id, &sim.material_names);
    eprintln!("{}", format_scores(&scores));
    let tol = Tolerances {
        valid_fraction: 0.0,
        rho_d_abs: 0.01,
        rho_s_rel: 0.05,
        alpha_rel: 0.05,
    };
    assert_scored_within(&scores, &sim.materials, &tol);
}

/// A gantry that slips by 2 mm for four frames (while the laser is in view) is reported, and
/// those frames keep their own positions in the manifest.
#[test]
fn gantry_slip_is_reported_as_outlier() {
    let dir = tempfile::tempdir().unwrap();
    let scan = dir.path().join("scan");
    std::fs::create_dir_all(&scan).unwrap();
    let slipped = 280..284;
    let offsets: Vec<f64> = (0..1000)
        .map(|k| if slipped.contains(&k) { 2.0 } else { 0.0 })
        .collect();
    let s = SimSettings {
        laser_sigma_mm: 1.5,
        ..settings(Some(offsets))
    };
    let sim = simulate(&TestCard::default(), &s, &scan, &|_| {}).unwrap();
    let true_xz = truth(&sim);
    spoil(&scan);
    let m = calibrate(&scan);
    let frames: Vec<usize> = m.outliers.iter().map(|o| o.0).collect();
    assert_eq!(frames, slipped.clone().collect::<Vec<_>>(), "{:?}", m.outliers);
    assert!(m.outliers.iter().all(|o| (o.1 - 2.0).abs() < 0.3), "{:?}", m.outliers);
    // The gantry's own log (it believes it moved evenly, from another origin) disagrees by the slip.
    let p = &sim.manifest.passes[0];
    let log: Vec<f64> = (0..p.frame_count.unwrap())
        .map(|k| 500.0 + true_xz[0][1] + k as f64 * 1.0)
        .collect();
    let c = lls::calibrate::light::check_log(&m, s.rig.laser_offset_mm, &log).unwrap();
    eprintln!("gantry log: {c:?}");
    assert!((c.offset_mm - 500.0).abs() < 0.3, "{c:?}");
    assert!(slipped.contains(&c.worst.0) && (c.worst.1 + 2.0).abs() < 0.4, "{c:?}");
    let text = std::fs::read_to_string(scan.join("capture.toml")).unwrap();
    assert!(text.contains("light_positions_mm") && !text.contains("light_step_mm"));
    let got = Capture::load(&scan).unwrap().passes[0].light_xz_mm.clone();
    let rms = rms_z(&got, &true_xz);
    eprintln!(
        "slipping gantry: RMS {rms:.4} mm against the truth, fit RMS {:.4} mm",
        m.rms_mm
    );
    assert!(rms < 0.2, "RMS {rms} mm");
}

/// Frames without the laser are refused with the pass and the frame file named.
#[test]
fn no_laser_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let scan = dir.path().join("scan");
    std::fs::create_dir_all(&scan).unwrap();
    let s = SimSettings {
        laser: false,
        frames: Some(20),
        ..settings(None)
    };
    simulate(&TestCard::default(), &s, &scan, &|_| {}).unwrap();
    let capture = load_capture_for_light(&scan).unwrap();
    let e = calibrate_light(&capture, &LightSettings::default(), &|_| {})
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("frame_0000") && e.contains("laser was found in only 0 of 20"),
        "{e}"
    );
}

/// The manuscript (an object filling most of the view, raised up to 2.9 mm, 1 % noise, 8-bit
/// sRGB): the laser on the raised page must not bias the positions, and the frames where the line
/// leaves the strips must not look like slips.
#[test]
fn manuscript_light_positions_within_0_2_mm_no_false_slips() {
    let dir = tempfile::tempdir().unwrap();
    let scan = dir.path().join("scan");
    std::fs::create_dir_all(&scan).unwrap();
    let s = SimSettings {
        width: 160,
        height: 120,
        laser: true,
        noise_rel: 0.01,
        format: lls::capture::frames::FrameFormat::Png8,
        response: lls::capture::Response::Srgb,
        ..SimSettings::default()
    };
    let sim = simulate(&lls::simulate::Manuscript::default(), &s, &scan, &|_| {}).unwrap();
    let true_xz = truth(&sim);
    spoil(&scan);
    let m = calibrate(&scan);
    let got = Capture::load(&scan).unwrap().passes[0].light_xz_mm.clone();
    let rms = rms_z(&got, &true_xz);
    eprintln!(
        "manuscript: RMS {rms:.4} mm against the truth, fit RMS {:.4} mm",
        m.rms_mm
    );
    assert!(m.outliers.is_empty(), "false slips: {:?}", m.outliers);
    assert!(rms <= 0.2, "RMS {rms} mm");
}
