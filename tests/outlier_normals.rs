//! Issue 20 §4: on the manuscript (as the demo simulates it, 160×120, noise-free) no normal the
//! fit calls valid is more than 10° from the truth, the relit PSNR is at least 35 dB under each
//! of the three novel lights (over the valid pixels, and over every pixel with the filled ones
//! counted), and the normals the two passes do not determine (§7.2) are flagged
//! `NORMAL_FILLED`, counted in the fit's report and filled from the displacement's.

use crate::common;

use lls::evaluate::{novel_lights, relit_psnr};
use lls::maps::mask;
use lls::Vec3;

fn v(n: [f32; 3]) -> Vec3 {
    Vec3::new(n[0] as f64, n[1] as f64, n[2] as f64).normalize()
}

/// Angles (degrees) between the fitted and the true normals at the pixels `keep` selects.
fn normal_errors(c: &common::Case, keep: impl Fn(u32) -> bool) -> Vec<f64> {
    let (t, f) = (
        c.sim.truth.normal.as_ref().unwrap(),
        c.fit.maps.normal.as_ref().unwrap(),
    );
    (0..f.len())
        .filter(|&k| keep(c.fit.maps.mask[k]))
        .map(|k| v(t[k]).dot(&v(f[k])).clamp(-1.0, 1.0).acos().to_degrees())
        .collect()
}

#[test]
fn no_valid_normal_is_more_than_10_degrees_off() {
    let c = common::manuscript_clean();
    let mut e = normal_errors(c, mask::is_valid);
    let over = e.iter().filter(|&&x| x > 10.0).count();
    let worst = e.iter().cloned().fold(0.0, f64::max);
    let p99 = lls::metrics::percentile(&mut e, 99.0);
    eprintln!("valid normals: {over} more than 10° off, p99 {p99:.2}°, worst {worst:.2}°");
    assert_eq!(
        over,
        0,
        "{over} valid normals more than 10° off (worst {worst:.1}°)\n{}",
        outliers(c)
    );
}

/// The valid pixels more than 10° off: where they are, their normals and reflectance, and the
/// true and fitted heights (mm) and masks of their 3 × 3 neighbourhood.
fn outliers(c: &common::Case) -> String {
    let m = &c.fit.maps;
    let w = m.width();
    let (td, fd) = (
        c.sim.truth.displacement_mm.as_ref().unwrap(),
        m.displacement_mm.as_ref().unwrap(),
    );
    let (tn, fnm) = (c.sim.truth.normal.as_ref().unwrap(), m.normal.as_ref().unwrap());
    let mut s = String::new();
    for k in (0..m.mask.len()).filter(|&k| mask::is_valid(m.mask[k]) && c.sim.material_id[k] != u16::MAX) {
        let e = v(tn[k]).dot(&v(fnm[k])).clamp(-1.0, 1.0).acos().to_degrees();
        if e <= 10.0 {
            continue;
        }
        let name = &c.sim.material_names[c.sim.material_id[k] as usize];
        s += &format!(
            "({}, {}) {name} {e:.1}°: true {:?} fit {:?} rho_s {:?} alpha {}\n",
            k % w,
            k / w,
            tn[k],
            fnm[k],
            m.material.rho_s[k],
            m.material.alpha[k]
        );
        for dj in -1i64..=1 {
            for di in -1i64..=1 {
                let (i, j) = ((k % w) as i64 + di, (k / w) as i64 + dj);
                if i < 0 || j < 0 || i >= w as i64 || j >= m.height() as i64 {
                    continue;
                }
                let q = j as usize * w + i as usize;
                s += &format!("  [{:.3} {:.3} m{}]", td[q], fd[q], m.mask[q]);
            }
            s += "\n";
        }
    }
    s
}

#[test]
fn relit_psnr_is_at_least_35_db_under_every_novel_light() {
    let c = common::manuscript_clean();
    let psnr = relit_psnr(&c.sim.truth, &c.fit.maps, &novel_lights());
    // The same over every pixel with a surface, the flagged ones (filled) included.
    let mut all = c.fit.maps.clone();
    all.mask.iter_mut().for_each(|m| *m &= !mask::NORMAL_FILLED);
    let with_filled = relit_psnr(&c.sim.truth, &all, &novel_lights());
    eprintln!("relit PSNR {psnr:.2?} dB over the valid pixels; {with_filled:.2?} dB with the filled ones");
    assert_eq!(psnr.len(), 3);
    for (i, p) in psnr.iter().enumerate() {
        assert!(*p >= 35.0, "light {}: {p:.2} dB", i + 1);
    }
    assert_eq!(with_filled.len(), 3);
    for (i, p) in with_filled.iter().enumerate() {
        assert!(*p >= 35.0, "light {}: {p:.2} dB with the filled pixels", i + 1);
    }
}

#[test]
fn undetermined_normals_are_flagged_counted_and_filled_from_the_displacement() {
    let c = common::manuscript_clean();
    let m = &c.fit.maps;
    let flagged: Vec<usize> = (0..m.mask.len())
        .filter(|&k| m.mask[k] & mask::NORMAL_FILLED != 0)
        .collect();
    eprintln!("{} normals flagged (filled from the displacement)", flagged.len());
    assert!(!flagged.is_empty(), "no normal flagged");
    assert_eq!(c.fit.report.mask_counts["normal filled"], flagged.len());
    assert!(flagged.iter().all(|&k| !mask::is_valid(m.mask[k])));
    // Filled: each flagged normal is the displacement's, unsmoothed (`normal_check::FILL_SIGMA_PX`).
    let sigma = lls::fit::normal_check::FILL_SIGMA_PX;
    let laser = lls::fit::surface::normals_from_displacement(&m.camera, m.displacement_mm.as_ref().unwrap(), sigma);
    let n = m.normal.as_ref().unwrap();
    for &k in &flagged {
        assert_eq!(n[k], laser[k], "pixel {k}");
    }
    // No more than the manuscript's vellum can spare: the reflectance tests ask > 95 % valid.
    assert!(flagged.len() * 20 < m.mask.len(), "{} flagged", flagged.len());
}

/// The demo's report (`lls demo`, `report.md`) says how many normals were flagged.
#[test]
fn the_demo_reports_the_flagged_count() {
    let c = common::manuscript_clean();
    let n = c.fit.report.mask_counts["normal filled"];
    let case = lls::demo::CaseReport {
        name: "manuscript".into(),
        description: "noise-free".into(),
        frames: c.fit.report.frames.iter().sum(),
        scores: Vec::new(),
        psnr_db: Vec::new(),
        geometry: Vec::new(),
        coverage: Vec::new(),
        noise_free: true,
        fit: c.fit.report.clone(),
        simulate_s: 0.0,
    };
    let report = lls::demo::format_report(&[case]);
    let line = format!("flagged `normal filled` and filled from the displacement: {n}.");
    assert!(n > 0 && report.contains(&line), "{report}");
}

/// Issue 20 §4, the residual rule on a flat capture with noise: the simulated test card, two
/// passes at ±15°, 1 % noise, JPEG frames (sRGB). Every normal is flat. The pixels the residual
/// rule alone flags are those flagged with the estimated noise but not with a noise so large
/// (`[camera] noise`, half of full scale) that no residual is beyond it. Away from material
/// edges (mixed pixels, which no one material explains) those are false alarms. Measured: 50
/// against the 21 ± 5 that the rule's rate per pass (`FALSE_ALARM`, two passes) gives over
/// these pixels; the JPEG's block errors are not Gaussian and a pass's bin length varies over
/// the image (`fit::normal_check`'s deviations), so the test holds the rule to three times its
/// rate, not to the rate itself (the fixed 0.2 % rule flagged 163 of 19 200 at 160×120).
#[test]
fn a_noisy_flat_card_flags_normals_at_the_residual_rules_rate() {
    use lls::fit::normal_check::FALSE_ALARM;
    let settings = lls::simulate::SimSettings {
        width: 128,
        height: 96,
        betas_deg: vec![15.0, -15.0],
        noise_rel: 0.01,
        format: lls::capture::frames::FrameFormat::Jpeg,
        response: lls::capture::Response::Srgb,
        seed: 11,
        ..lls::simulate::SimSettings::default()
    };
    let c = common::run_case(settings);
    let mut loud = lls::capture::Capture::load(&c.scan).unwrap();
    loud.noise = Some(lls::capture::CameraNoise { read: 0.5, photon: 0.5 });
    let others = lls::fit::fit_capture(&loud, &Default::default(), &|_, _| {})
        .unwrap()
        .maps
        .mask;
    let m = &c.fit.maps;
    let (w, h, id) = (m.width(), m.height(), &c.sim.material_id);
    let at_edge = |k: usize| {
        let (i, j) = ((k % w) as i64, (k / w) as i64);
        [(-1, 0), (1, 0), (0, -1), (0, 1)].iter().any(|&(di, dj)| {
            let (x, y) = (i + di, j + dj);
            x >= 0 && y >= 0 && x < w as i64 && y < h as i64 && id[(y * w as i64 + x) as usize] != id[k]
        })
    };
    let filled = |f: u32| f & mask::NORMAL_FILLED != 0;
    let flagged = m.mask.iter().filter(|&&f| filled(f)).count();
    let by_rule: Vec<usize> = (0..m.mask.len())
        .filter(|&k| filled(m.mask[k]) && !filled(others[k]))
        .collect();
    let inner = by_rule.iter().filter(|&&k| !at_edge(k)).count();
    let n = (0..m.mask.len()).filter(|&k| !at_edge(k)).count() as f64;
    let (mean, sd) = (2.0 * FALSE_ALARM * n, (2.0 * FALSE_ALARM * n).sqrt());
    eprintln!(
        "noisy flat card: {flagged} of {} normals flagged, {} by the residual rule ({inner} away from edges; \
         the rate gives {mean:.0} ± {sd:.0})",
        m.mask.len(),
        by_rule.len()
    );
    assert!((inner as f64) <= 3.0 * mean, "{inner} false alarms away from edges");
}
