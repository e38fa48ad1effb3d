//! `lls demo`: the whole pipeline on the built-in test card, clean and noisy — simulate, fit,
//! write maps and relit renders, and report recovered-vs-true figures (paper §6, §9).

use crate::atomic::OutputDir;
use crate::capture::frames::FrameFormat;
use crate::capture::{Capture, Response};
use crate::evaluate::{format_scores, novel_lights, relit_psnr, score_materials, MaterialScore};
use crate::fit::{fit_capture, FitReport, FitSettings};
use crate::maps::io::{write_maps, write_png_srgb};
use crate::render::render_point_lights;
use crate::simulate::truth::write_truth;
use crate::simulate::{simulate_with, SimSettings, TestCard, TubeShading};
use crate::Result;
use std::path::{Path, PathBuf};

/// One simulated case of the demo.
#[derive(Clone, Debug)]
pub struct DemoCase {
    pub name: &'static str,
    /// Built-in target: "test-card" or "manuscript".
    pub target: &'static str,
    pub description: &'static str,
    pub sim: SimSettings,
}

/// The demo's cases: the test card noise-free (16-bit linear) and with 1 % noise and 8-bit sRGB
/// quantisation (§6), and the manuscript with two passes at ±15°, the laser and the backlight
/// (§7–§8).
pub fn cases() -> Vec<DemoCase> {
    let clean = SimSettings::default();
    let noisy = SimSettings {
        noise_rel: 0.01,
        format: FrameFormat::Png8,
        response: Response::Srgb,
        seed: 7,
        ..SimSettings::default()
    };
    vec![
        DemoCase {
            name: "test-card",
            target: "test-card",
            description: "noise-free, 16-bit linear PNG",
            sim: clean,
        },
        DemoCase {
            name: "test-card-noisy",
            target: "test-card",
            description: "1 % noise, 8-bit sRGB PNG",
            sim: noisy,
        },
        DemoCase {
            name: "manuscript",
            target: "manuscript",
            description: "two passes at ±15°, laser, backlight; noise-free",
            sim: manuscript_settings(false),
        },
    ]
}

/// The manuscript's capture: two passes at β = ±15°, laser and backlight (§7.2, §8).
pub fn manuscript_settings(noisy: bool) -> SimSettings {
    let base = SimSettings {
        betas_deg: vec![15.0, -15.0],
        laser: true,
        backlight: true,
        ..SimSettings::default()
    };
    if noisy {
        SimSettings {
            noise_rel: 0.01,
            format: FrameFormat::Png8,
            response: Response::Srgb,
            seed: 9,
            ..base
        }
    } else {
        base
    }
}

/// The built-in target of a case.
pub fn target(name: &str) -> Option<Box<dyn crate::simulate::Target>> {
    match name {
        "test-card" => Some(Box::new(TestCard::default())),
        "manuscript" => Some(Box::new(crate::simulate::Manuscript::default())),
        _ => None,
    }
}

/// What one case produced.
#[derive(Clone, Debug, serde::Serialize)]
pub struct CaseReport {
    pub name: String,
    pub description: String,
    pub frames: usize,
    pub scores: Vec<MaterialScore>,
    pub psnr_db: Vec<f64>,
    /// Displacement, normal, translucency and α-spread figures (non-flat cases).
    pub geometry: Vec<crate::evaluate::GeometryScore>,
    pub fit: FitReport,
    pub simulate_s: f64,
}

/// Runs every case into `out` (atomically; refuses to overwrite without `force`).
/// `log` receives progress lines, `progress(stage, done, total)` frame counts.
pub fn run_demo(
    out: &Path,
    force: bool,
    only: Option<&str>,
    log: &dyn Fn(&str),
    progress: &(dyn Fn(&str, u64, u64) + Sync),
) -> Result<(PathBuf, Vec<CaseReport>)> {
    let dir = OutputDir::create(out, force)?;
    let mut reports = Vec::new();
    let selected: Vec<DemoCase> = cases()
        .into_iter()
        .filter(|c| only.is_none_or(|o| c.target == o))
        .collect();
    if selected.is_empty() {
        return Err(crate::LlsError::setting("only", "expected test-card or manuscript"));
    }
    for case in selected {
        let base = dir.path().join(case.name);
        let (scan, truth_dir, maps_dir, renders) = (
            base.join("scan"),
            base.join("truth"),
            base.join("maps"),
            base.join("renders"),
        );
        for d in [&scan, &truth_dir, &maps_dir, &renders] {
            std::fs::create_dir_all(d).map_err(|e| crate::LlsError::io(d, e))?;
        }
        log(&format!("{}: simulating ({})", case.name, case.description));
        let t = std::time::Instant::now();
        let stage = format!("{}: simulate", case.name);
        let tgt = target(case.target).expect("demo targets are built in");
        let sim = simulate_with(tgt.as_ref(), &case.sim, &TubeShading, &scan, &|d, n| {
            progress(&stage, d, n)
        })?;
        let simulate_s = t.elapsed().as_secs_f64();
        write_truth(&truth_dir, &sim)?;
        log(&format!("{}: fitting", case.name));
        let capture = Capture::load(&scan)?;
        let stage = format!("{}: fit", case.name);
        let mut fit = fit_capture(&capture, &FitSettings::default(), &|d, n| progress(&stage, d, n))?;
        // Record where the capture will live once the demo folder is moved into place.
        fit.maps.source = out.join(case.name).join("scan").display().to_string();
        write_maps(&maps_dir, &fit.maps)?;
        if fit.maps.displacement_mm.is_some() {
            crate::maps::mesh::write_ply(&maps_dir.join("surface.ply"), &fit.maps)?;
        }
        crate::maps::report::write(&maps_dir, &fit.report)?;
        let lights = novel_lights();
        for (i, l) in lights.iter().enumerate() {
            let a = render_point_lights(&sim.truth, std::slice::from_ref(l));
            let b = render_point_lights(&fit.maps, std::slice::from_ref(l));
            let mut lum: Vec<f64> = a.iter().map(|p| p[1] as f64).collect();
            let scale = (0.8 / crate::metrics::percentile(&mut lum, 99.0).max(1e-9)) as f32;
            let (w, h) = (fit.maps.width(), fit.maps.height());
            write_png_srgb(&renders.join(format!("light{}_true.png", i + 1)), w, h, &a, scale)?;
            write_png_srgb(&renders.join(format!("light{}_fit.png", i + 1)), w, h, &b, scale)?;
        }
        let scores = score_materials(&sim.truth, &fit.maps, &sim.material_id, &sim.material_names);
        let psnr_db = relit_psnr(&sim.truth, &fit.maps, &lights);
        let geometry = if sim.truth.displacement_mm.is_some() || sim.truth.translucency.is_some() {
            crate::evaluate::score_geometry(
                &sim.truth,
                &fit.maps,
                &fit.alpha_before_refit,
                &sim.material_id,
                &sim.material_names,
            )
        } else {
            Vec::new()
        };
        reports.push(CaseReport {
            name: case.name.to_string(),
            description: case.description.to_string(),
            frames: fit.report.frames.iter().sum(),
            scores,
            psnr_db,
            geometry,
            fit: fit.report,
            simulate_s,
        });
    }
    let text = format_report(&reports);
    crate::atomic::write_file(&dir.path().join("report.md"), text.as_bytes())?;
    let json = serde_json::to_string_pretty(&reports).map_err(|e| crate::LlsError::setting("report", e.to_string()))?;
    crate::atomic::write_file(&dir.path().join("report.json"), json.as_bytes())?;
    let path = dir.commit()?;
    Ok((path, reports))
}

/// The recovered-vs-true report as Markdown.
pub fn format_report(reports: &[CaseReport]) -> String {
    let mut s = String::from("# lls demo: recovered vs true\n\n");
    s += "Median errors per material over its valid pixels (ρ_d absolute, mean over channels; ρ_s and α relative).\n";
    s += "Relit PSNR: fitted maps vs true maps under three point lights not used in the capture.\n\n";
    for r in reports {
        s += &format!("## {} ({}, {} frames)\n\n```\n", r.name, r.description, r.frames);
        s += &format_scores(&r.scores);
        s += "```\n\n";
        if !r.geometry.is_empty() {
            s += "Geometry and translucency (median |Δd|, normal angle, max-channel |Δρ_trans|; α spread = half the 16–84 % range, before → after the §7.3 refit):\n\n```\n";
            s += &crate::evaluate::format_geometry(&r.geometry);
            s += "```\n\n";
        }
        let p: Vec<String> = r.psnr_db.iter().map(|v| format!("{v:.1} dB")).collect();
        s += &format!("Relit PSNR: {}\n\n", p.join(", "));
        s += &format!(
            "Valid pixels {} of {}; simulate {:.1} s, laser {:.1} s, tables {:.1} s, decode {:.1} s, accumulate {:.1} s, estimate {:.1} s.\n\n",
            r.fit.valid_pixels,
            r.fit.total_pixels,
            r.simulate_s,
            r.fit.laser_s,
            r.fit.tables_s,
            r.fit.decode_s,
            r.fit.accumulate_s,
            r.fit.fit_s
        );
    }
    s
}
