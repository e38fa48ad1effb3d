//! `lls demo`: the whole pipeline on the built-in test card, clean and noisy — simulate, fit,
//! write maps and relit renders, and report recovered-vs-true figures (paper §6, §9).

use crate::atomic::OutputDir;
use crate::capture::frames::FrameFormat;
use crate::capture::{Capture, Response};
use crate::evaluate::{format_scores, novel_lights, relit_psnr, score_materials, MaterialScore};
use crate::fit::{fit_capture, FitOutput, FitReport, FitSettings};
use crate::maps::io::{write_maps, write_png_srgb};
use crate::maps::Maps;
use crate::render::point::PointLight;
use crate::render::render_point_lights;
use crate::simulate::truth::write_truth;
use crate::simulate::{simulate_with, SimSettings, Simulated, TestCard, TubeShading};
use crate::Result;
use std::path::{Path, PathBuf};

/// One simulated case of the demo.
#[derive(Clone, Debug)]
pub struct DemoCase {
    /// The case's folder name under the demo's output (`test-card`, `test-card-noisy`, …).
    pub name: &'static str,
    /// Built-in target: "test-card" or "manuscript".
    pub target: &'static str,
    /// One line saying what the case shows (printed and in the report).
    pub description: &'static str,
    /// How the virtual apparatus renders the case's capture.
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
        "relief" => Some(Box::new(crate::simulate::Relief::default())),
        _ => None,
    }
}

/// What one case produced.
#[derive(Clone, Debug, serde::Serialize)]
pub struct CaseReport {
    /// The case's name ([`DemoCase::name`]).
    pub name: String,
    /// What the case shows ([`DemoCase::description`]).
    pub description: String,
    /// Frames simulated, all passes together.
    pub frames: usize,
    /// Recovered-vs-true figures per material.
    pub scores: Vec<MaterialScore>,
    /// PSNR of the fitted maps relit against the truth relit, dB, one per test light.
    pub psnr_db: Vec<f64>,
    /// Displacement, normal, translucency and α-spread figures (non-flat cases).
    pub geometry: Vec<crate::evaluate::GeometryScore>,
    /// ±2σ coverage of the fit's uncertainties per material (empty: no uncertainties).
    pub coverage: Vec<crate::evaluate::coverage::Coverage>,
    /// Whether the capture was simulated without noise (its σ describe no noise: the coverage
    /// is not a calibration there).
    pub noise_free: bool,
    /// The fit's own report (`fit.toml`): timings, mask counts, settings.
    pub fit: FitReport,
    /// Wall time of simulating the capture, seconds.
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
    let selected: Vec<DemoCase> = cases()
        .into_iter()
        .filter(|c| only.is_none_or(|o| c.target == o))
        .collect();
    if selected.is_empty() {
        return Err(crate::LlsError::setting("only", "expected test-card or manuscript"));
    }
    let mut reports = Vec::new();
    for case in selected {
        let folders = CaseFolders::create(&dir.path().join(case.name))?;
        reports.push(run_case(
            &case,
            &folders,
            &out.join(case.name).join("scan"),
            log,
            progress,
        )?);
    }
    write_reports(dir.path(), &reports)?;
    let path = dir.commit()?;
    Ok((path, reports))
}

/// A case's folders inside the demo's output.
struct CaseFolders {
    scan: PathBuf,
    truth: PathBuf,
    maps: PathBuf,
    renders: PathBuf,
}

impl CaseFolders {
    /// `base/{scan,truth,maps,renders}`, made.
    fn create(base: &Path) -> Result<Self> {
        let f = Self {
            scan: base.join("scan"),
            truth: base.join("truth"),
            maps: base.join("maps"),
            renders: base.join("renders"),
        };
        for d in [&f.scan, &f.truth, &f.maps, &f.renders] {
            std::fs::create_dir_all(d).map_err(|e| crate::LlsError::io(d, e))?;
        }
        Ok(f)
    }
}

/// One case: simulate, fit, write maps and renders, score. `final_scan` is where the capture
/// will live once the demo folder is moved into place (the maps record it as their source).
fn run_case(
    case: &DemoCase,
    f: &CaseFolders,
    final_scan: &Path,
    log: &dyn Fn(&str),
    progress: &(dyn Fn(&str, u64, u64) + Sync),
) -> Result<CaseReport> {
    log(&format!("{}: simulating ({})", case.name, case.description));
    let t = std::time::Instant::now();
    let stage = format!("{}: simulate", case.name);
    let tgt = target(case.target).expect("demo targets are built in");
    let sim = simulate_with(tgt.as_ref(), &case.sim, &TubeShading, &f.scan, &|d, n| {
        progress(&stage, d, n)
    })?;
    let simulate_s = t.elapsed().as_secs_f64();
    write_truth(&f.truth, &sim)?;
    log(&format!("{}: fitting", case.name));
    let capture = Capture::load(&f.scan)?;
    let stage = format!("{}: fit", case.name);
    // The least-squares refinement and its uncertainties, whose coverage the report gives.
    let settings = FitSettings {
        refine: crate::fit::refine_pass::Refine::Lsq,
        ..FitSettings::default()
    };
    let mut fit = fit_capture(&capture, &settings, &|d, n| progress(&stage, d, n))?;
    fit.maps.source = final_scan.display().to_string();
    write_fit_maps(&f.maps, &fit)?;
    let lights = novel_lights();
    write_renders(&f.renders, &sim.truth, &fit.maps, &lights)?;
    Ok(CaseReport {
        name: case.name.to_string(),
        description: case.description.to_string(),
        frames: fit.report.frames.iter().sum(),
        scores: score_materials(&sim.truth, &fit.maps, &sim.material_id, &sim.material_names),
        psnr_db: relit_psnr(&sim.truth, &fit.maps, &lights),
        geometry: geometry_scores(&sim, &fit),
        coverage: scored_coverage(&sim, &fit.maps),
        noise_free: case.sim.noise_rel == 0.0 && case.sim.read_noise == 0.0,
        fit: fit.report,
        simulate_s,
    })
}

/// The fit's maps folder: maps (with the mesh where there is relief), `fit.toml`.
fn write_fit_maps(dir: &Path, fit: &FitOutput) -> Result<()> {
    write_maps(dir, &fit.maps)?;
    crate::maps::report::write(dir, &fit.report)
}

/// The true and the fitted maps relit by each of `lights` (§9), as `light{i}_{true,fit}.png` on
/// one exposure per light (the truth's 99th percentile at 0.8).
fn write_renders(dir: &Path, truth: &Maps, fitted: &Maps, lights: &[PointLight]) -> Result<()> {
    let (w, h) = (fitted.width(), fitted.height());
    for (i, l) in lights.iter().enumerate() {
        let a = render_point_lights(truth, std::slice::from_ref(l));
        let b = render_point_lights(fitted, std::slice::from_ref(l));
        let mut lum: Vec<f64> = a.iter().map(|p| p[1] as f64).collect();
        let scale = (0.8 / crate::metrics::percentile(&mut lum, 99.0).max(1e-9)) as f32;
        write_png_srgb(&dir.join(format!("light{}_true.png", i + 1)), w, h, &a, scale)?;
        write_png_srgb(&dir.join(format!("light{}_fit.png", i + 1)), w, h, &b, scale)?;
    }
    Ok(())
}

/// Displacement, normal, translucency and α-spread scores where the truth has relief or
/// translucency (none for a flat, opaque target).
fn geometry_scores(sim: &Simulated, fit: &FitOutput) -> Vec<crate::evaluate::GeometryScore> {
    if sim.truth.displacement_mm.is_none() && sim.truth.translucency.is_none() {
        return Vec::new();
    }
    crate::evaluate::score_geometry(
        &sim.truth,
        &fit.maps,
        &fit.alpha_before_refit,
        &sim.material_id,
        &sim.material_names,
    )
}

/// The ±2σ coverage of the fit's uncertainties for the scored materials (issue 24 §2).
fn scored_coverage(sim: &Simulated, maps: &Maps) -> Vec<crate::evaluate::coverage::Coverage> {
    let all = crate::evaluate::coverage::coverage(&sim.truth, maps, &sim.material_id, &sim.material_names);
    all.into_iter()
        .filter(|c| sim.materials.iter().any(|m| m.scored && m.name == c.name))
        .collect()
}

/// One line: the lowest ±2σ coverage of ρ_d, ρ_s and α over the materials, and where.
fn coverage_line(c: &[crate::evaluate::coverage::Coverage], noise_free: bool) -> String {
    if c.is_empty() {
        return "Uncertainties: none (`--refine none`, or a fit with normals: not refined yet).".into();
    }
    let worst = |f: &dyn Fn(&crate::evaluate::coverage::Coverage) -> Option<f64>| {
        c.iter()
            .filter_map(|m| f(m).map(|v| (v, m.name.as_str())))
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .map_or("–".to_string(), |(v, n)| format!("{:.0} % ({n})", 100.0 * v))
    };
    let note = match noise_free {
        true => " (noise-free: what errs is the model, not the noise the σ describe; not a calibration)",
        false => "",
    };
    format!(
        "Uncertainties, true value within ±2σ, lowest over the materials: ρ_d {}, ρ_s {}, α {}{note}.",
        worst(&|m| m.rho_d),
        worst(&|m| m.rho_s),
        worst(&|m| m.alpha)
    )
}

/// `report.md` and `report.json` into `dir`.
fn write_reports(dir: &Path, reports: &[CaseReport]) -> Result<()> {
    crate::atomic::write_file(&dir.join("report.md"), format_report(reports).as_bytes())?;
    let json = serde_json::to_string_pretty(reports).map_err(|e| crate::LlsError::setting("report", e.to_string()))?;
    crate::atomic::write_file(&dir.join("report.json"), json.as_bytes())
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
        s += &format!("{}\n\n", coverage_line(&r.coverage, r.noise_free));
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
        if let Some(n) = r.fit.mask_counts.get("normal filled").filter(|&&n| n > 0) {
            s += &format!("Normals the two passes do not determine (§7.2), flagged `normal filled` and filled from the displacement: {n}.\n\n");
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Mutex;

    /// The (done, total) of every progress call, in order.
    type Calls = Mutex<Vec<(u64, u64)>>;

    /// Checks that `calls` count 1, 2, … up to a total fixed from the first call.
    fn assert_counts_up(calls: &[(u64, u64)], what: &str) -> u64 {
        let total = calls.first().map_or(0, |c| c.1);
        assert!(total > 0, "{what}: no total");
        for (k, &(d, n)) in calls.iter().enumerate() {
            assert_eq!((d, n), (k as u64 + 1, total), "{what}: call {k}");
        }
        assert_eq!(calls.len() as u64, total, "{what}: ends at its total");
        total
    }

    /// Simulating and fitting a small two-pass capture report counts that rise by one a call to
    /// a total fixed before the first frame (frames of both passes; the fit's laser pass too).
    #[test]
    fn progress_counts_rise_to_fixed_totals() {
        let dir = tempfile::tempdir().unwrap();
        let s = SimSettings {
            width: 64,
            height: 48,
            betas_deg: vec![15.0, -15.0],
            step_mm: 4.0,
            laser: true,
            ..SimSettings::default()
        };
        let calls = Calls::default();
        let card = TestCard::default();
        let sim = simulate_with(&card, &s, &TubeShading, dir.path(), &|d, n| {
            calls.lock().unwrap().push((d, n))
        })
        .unwrap();
        let counts: Vec<u64> = sim
            .manifest
            .passes
            .iter()
            .map(|p| p.frame_count.unwrap() as u64)
            .collect();
        assert_eq!(
            assert_counts_up(&calls.lock().unwrap(), "simulate"),
            counts[0] + counts[1]
        );
        let capture = Capture::load(dir.path()).unwrap();
        let calls = Calls::default();
        fit_capture(&capture, &FitSettings::default(), &|d, n| {
            calls.lock().unwrap().push((d, n))
        })
        .unwrap();
        // Both passes, and each again for the laser (§7.1, both passes' lines combined).
        assert_eq!(
            assert_counts_up(&calls.lock().unwrap(), "fit"),
            2 * (counts[0] + counts[1])
        );
    }
}
