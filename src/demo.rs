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
use crate::simulate::{simulate, SimSettings, TestCard};
use crate::Result;
use std::path::{Path, PathBuf};

/// One simulated case of the demo.
#[derive(Clone, Debug)]
pub struct DemoCase {
    pub name: &'static str,
    pub description: &'static str,
    pub sim: SimSettings,
}

/// The demo's cases: noise-free 16-bit linear, and 1 % noise with 8-bit sRGB quantisation.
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
            description: "noise-free, 16-bit linear PNG",
            sim: clean,
        },
        DemoCase {
            name: "test-card-noisy",
            description: "1 % noise, 8-bit sRGB PNG",
            sim: noisy,
        },
    ]
}

/// What one case produced.
#[derive(Clone, Debug, serde::Serialize)]
pub struct CaseReport {
    pub name: String,
    pub description: String,
    pub frames: usize,
    pub scores: Vec<MaterialScore>,
    pub psnr_db: Vec<f64>,
    pub fit: FitReport,
    pub seconds_simulate: f64,
}

/// Runs every case into `out` (atomically; refuses to overwrite without `force`).
/// `log` receives progress lines, `progress(stage, done, total)` frame counts.
pub fn run_demo(
    out: &Path,
    force: bool,
    log: &dyn Fn(&str),
    progress: &(dyn Fn(&str, u64, u64) + Sync),
) -> Result<(PathBuf, Vec<CaseReport>)> {
    let dir = OutputDir::create(out, force)?;
    let mut reports = Vec::new();
    for case in cases() {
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
        let sim = simulate(&TestCard::default(), &case.sim, &scan, &|d| progress(&stage, d, 0))?;
        let seconds_simulate = t.elapsed().as_secs_f64();
        write_truth(&truth_dir, &sim)?;
        log(&format!("{}: fitting", case.name));
        let capture = Capture::load(&scan)?;
        let stage = format!("{}: fit", case.name);
        let mut fit = fit_capture(&capture, &FitSettings::default(), &|d, n| progress(&stage, d, n))?;
        // Record where the capture will live once the demo folder is moved into place.
        fit.maps.source = out.join(case.name).join("scan").display().to_string();
        write_maps(&maps_dir, &fit.maps)?;
        write_fit_report(&maps_dir, &fit.report)?;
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
        reports.push(CaseReport {
            name: case.name.to_string(),
            description: case.description.to_string(),
            frames: fit.report.frames.iter().sum(),
            scores,
            psnr_db,
            fit: fit.report,
            seconds_simulate,
        });
    }
    let text = format_report(&reports);
    crate::atomic::write_file(&dir.path().join("report.md"), text.as_bytes())?;
    let json = serde_json::to_string_pretty(&reports).map_err(|e| crate::LlsError::setting("report", e.to_string()))?;
    crate::atomic::write_file(&dir.path().join("report.json"), json.as_bytes())?;
    let path = dir.commit()?;
    Ok((path, reports))
}

/// Writes a fit's report as `fit.toml` into a maps folder (read back by `lls trace`).
pub fn write_fit_report(maps_dir: &Path, report: &FitReport) -> Result<()> {
    let text = toml::to_string(report).map_err(|e| crate::LlsError::setting("report", e.to_string()))?;
    crate::atomic::write_file(&maps_dir.join("fit.toml"), text.as_bytes())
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
        let p: Vec<String> = r.psnr_db.iter().map(|v| format!("{v:.1} dB")).collect();
        s += &format!("Relit PSNR: {}\n\n", p.join(", "));
        s += &format!(
            "Valid pixels {} of {}; simulate {:.1} s, tables {:.1} s, frames {:.1} s, estimate {:.1} s.\n\n",
            r.fit.valid_pixels,
            r.fit.total_pixels,
            r.seconds_simulate,
            r.fit.seconds_tables,
            r.fit.seconds_frames,
            r.fit.seconds_fit
        );
    }
    s
}
