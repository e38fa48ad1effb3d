//! Recovered-vs-true figures for simulated captures: per material, the median errors of ρ_d, ρ_s
//! and α over the pixels of that material, and relit comparisons (PSNR).
//!
//! Errors: ρ_d — absolute, the mean over channels of |fit − truth| per pixel; ρ_s — relative,
//! |Σ_c fit − Σ_c truth| / Σ_c truth per pixel; α — relative, |fit − truth| / truth. Medians are
//! over the material's pixels that the fit marks valid (mask 0); the valid fraction is reported.
//!
//! `lls evaluate maps/ --truth truth/` ([`evaluate_folders`]) scores a maps folder against the
//! ground-truth folder `lls simulate` writes (the true maps, `material_id.png`, `truth.toml`):
//! the same tables `lls demo` reports ([`Evaluation`], [`format_evaluation`]).

pub mod coverage;
pub mod truth;

use truth::{crop_truth, rectify_truth, truth_err};
pub use truth::{read_truth, render_truth, Truth, LEGEND, MATERIAL_IDS};

use crate::maps::Maps;
use crate::metrics::median;
use crate::render::{render_point_lights, PointLight};
use crate::Result;
use std::path::Path;

/// Figures for one material.
#[derive(Clone, Debug, serde::Serialize)]
pub struct MaterialScore {
    /// The material's name (the truth's legend).
    pub name: String,
    /// Its pixels in the image.
    pub pixels: usize,
    /// The fraction of them the fit marks valid.
    pub valid_fraction: f64,
    /// Median |Δρ_d| (mean over channels) over its valid pixels.
    pub rho_d_abs_err: f64,
    /// Median |Δρ_s| / ρ_s (channel sums) over its valid pixels with a lobe.
    pub rho_s_rel_err: f64,
    /// Median |Δα| / α over its valid pixels with a lobe.
    pub alpha_rel_err: f64,
    /// The true α (of its first pixel).
    pub true_alpha: f64,
    /// The true ρ_s, mean over channels (of its first pixel).
    pub true_rho_s: f64,
}

/// Per-material errors of `fit` against `truth`; `ids[k]` is the material of pixel k.
pub fn score_materials(truth: &Maps, fit: &Maps, ids: &[u16], names: &[String]) -> Vec<MaterialScore> {
    let mut out = Vec::new();
    for (m, name) in names.iter().enumerate() {
        let pix: Vec<usize> = (0..ids.len()).filter(|&k| ids[k] as usize == m).collect();
        if pix.is_empty() {
            continue;
        }
        let valid: Vec<usize> = pix
            .iter()
            .copied()
            .filter(|&k| crate::maps::mask::is_valid(fit.mask[k]))
            .collect();
        let (t, f) = (&truth.material, &fit.material);
        let mut ed: Vec<f64> = valid
            .iter()
            .map(|&k| {
                (0..3)
                    .map(|c| (f.rho_d[k][c] - t.rho_d[k][c]).abs() as f64)
                    .sum::<f64>()
                    / 3.0
            })
            .collect();
        let ts = |k: usize| t.rho_s[k].iter().map(|&v| v as f64).sum::<f64>();
        let fs = |k: usize| f.rho_s[k].iter().map(|&v| v as f64).sum::<f64>();
        let mut es: Vec<f64> = valid
            .iter()
            .filter(|&&k| ts(k) > 0.0)
            .map(|&k| (fs(k) - ts(k)).abs() / ts(k))
            .collect();
        let mut ea: Vec<f64> = valid
            .iter()
            .filter(|&&k| ts(k) > 0.0 && t.alpha[k] > 0.0)
            .map(|&k| ((f.alpha[k] - t.alpha[k]).abs() / t.alpha[k]) as f64)
            .collect();
        out.push(MaterialScore {
            name: name.clone(),
            pixels: pix.len(),
            valid_fraction: valid.len() as f64 / pix.len() as f64,
            rho_d_abs_err: median(&mut ed),
            rho_s_rel_err: median(&mut es),
            alpha_rel_err: median(&mut ea),
            true_alpha: t.alpha[pix[0]] as f64,
            true_rho_s: ts(pix[0]) / 3.0,
        });
    }
    out
}

/// Three point lights not used in any capture: raking from the left, from above-front, and from
/// behind-right, at 150–250 mm.
pub fn novel_lights() -> Vec<PointLight> {
    [[-180.0, 120.0, -60.0], [40.0, 220.0, 120.0], [150.0, 90.0, -160.0]]
        .iter()
        .map(|p| {
            let pos = crate::Vec3::new(p[0], p[1], p[2]);
            PointLight {
                position_mm: pos,
                intensity: [pos.norm_squared(); 3],
            }
        })
        .collect()
}

/// PSNR (dB) of the fitted maps relit (with the model they hold) against the truth relit pixel
/// by pixel with its own material's model ([`render_truth`]), per light, over the pixels the fit
/// marks valid.
pub fn relit_psnr_truth(truth: &Truth, fit: &Maps, lights: &[PointLight]) -> Vec<f64> {
    let valid: Vec<bool> = fit.mask.iter().map(|&m| crate::maps::mask::is_valid(m)).collect();
    lights
        .iter()
        .map(|l| {
            let a = render_truth(truth, std::slice::from_ref(l));
            let b = render_point_lights(fit, std::slice::from_ref(l));
            crate::metrics::psnr(&a, &b, Some(&valid))
        })
        .collect()
}

/// PSNR (dB) of the fitted maps relit against the true maps relit, per light, over the pixels
/// the fit marks valid; each with the one model its maps hold (a truth whose materials have
/// models of their own: [`relit_psnr_truth`]).
pub fn relit_psnr(truth: &Maps, fit: &Maps, lights: &[PointLight]) -> Vec<f64> {
    let valid: Vec<bool> = fit.mask.iter().map(|&m| crate::maps::mask::is_valid(m)).collect();
    lights
        .iter()
        .map(|l| {
            let a = render_point_lights(truth, std::slice::from_ref(l));
            let b = render_point_lights(fit, std::slice::from_ref(l));
            crate::metrics::psnr(&a, &b, Some(&valid))
        })
        .collect()
}

/// A plain-text table of the scores (NaN medians as —).
pub fn format_scores(scores: &[MaterialScore]) -> String {
    let mut s = format!(
        "{:<16} {:>6} {:>6} {:>7} {:>10} {:>9} {:>9}\n",
        "material", "pixels", "valid", "true α", "|Δρ_d|", "Δρ_s/ρ_s", "Δα/α"
    );
    for m in scores {
        s += &format!(
            "{:<16} {:>6} {:>5.0}% {:>7.3} {} {} {}\n",
            m.name,
            m.pixels,
            100.0 * m.valid_fraction,
            m.true_alpha,
            number(m.rho_d_abs_err, 10, 4, ""),
            number(100.0 * m.rho_s_rel_err, 8, 1, "%"),
            number(100.0 * m.alpha_rel_err, 8, 1, "%")
        );
    }
    s
}

/// `v` right-aligned in `width` with `digits` decimals and `unit`; NaN (a median over no pixel,
/// a figure the inputs cannot give) as a dash in the same width.
fn number(v: f64, width: usize, digits: usize, unit: &str) -> String {
    match v.is_nan() {
        true => format!("{:>w$}", "—", w = width + unit.chars().count()),
        false => format!("{v:>width$.digits$}{unit}"),
    }
}

/// Geometry and translucency figures for one material (non-flat captures, §7–§8).
#[derive(Clone, Debug, serde::Serialize)]
pub struct GeometryScore {
    /// The material's name.
    pub name: String,
    /// Median |d_fit − d_true|, mm.
    pub displacement_abs_err_mm: f64,
    /// Median angle between fitted and true normals, degrees.
    pub normal_err_deg: f64,
    /// Median over pixels of the largest channel error |ρ_trans,fit − ρ_trans,true|.
    pub translucency_abs_err: f64,
    /// Spread of α inside the material: (84th − 16th percentile) / 2, before the §7.3 refit.
    pub alpha_spread_before: f64,
    /// The same spread after the refit.
    pub alpha_spread_after: f64,
}

/// Per-material geometry errors of `fit` against `truth` over the fit's valid pixels.
pub fn score_geometry(
    truth: &Maps,
    fit: &Maps,
    alpha_before_refit: &[f32],
    ids: &[u16],
    names: &[String],
) -> Vec<GeometryScore> {
    score_geometry_with(truth, fit, Some(alpha_before_refit), ids, names)
}

/// [`score_geometry`] where α before the refit may be unknown (a maps folder keeps only the
/// final α): its spread is then NaN.
pub fn score_geometry_with(
    truth: &Maps,
    fit: &Maps,
    alpha_before_refit: Option<&[f32]>,
    ids: &[u16],
    names: &[String],
) -> Vec<GeometryScore> {
    let mut out = Vec::new();
    for (m, name) in names.iter().enumerate() {
        let pix: Vec<usize> = (0..ids.len())
            .filter(|&k| ids[k] as usize == m && crate::maps::mask::is_valid(fit.mask[k]))
            .collect();
        if pix.is_empty() {
            continue;
        }
        let mut dd: Vec<f64> = match (&truth.displacement_mm, &fit.displacement_mm) {
            (Some(t), Some(f)) => pix.iter().map(|&k| (f[k] - t[k]).abs() as f64).collect(),
            _ => vec![],
        };
        let mut nd: Vec<f64> = match (&truth.normal, &fit.normal) {
            (Some(t), Some(f)) => pix
                .iter()
                .map(|&k| {
                    let a = crate::Vec3::new(t[k][0] as f64, t[k][1] as f64, t[k][2] as f64);
                    let b = crate::Vec3::new(f[k][0] as f64, f[k][1] as f64, f[k][2] as f64);
                    a.normalize().dot(&b.normalize()).clamp(-1.0, 1.0).acos().to_degrees()
                })
                .collect(),
            _ => vec![],
        };
        let mut td: Vec<f64> = match (&truth.translucency, &fit.translucency) {
            (Some(t), Some(f)) => pix
                .iter()
                .map(|&k| (0..3).map(|c| (f[k][c] - t[k][c]).abs() as f64).fold(0.0, f64::max))
                .collect(),
            _ => vec![],
        };
        let spread = |a: &[f32]| {
            let mut v: Vec<f64> = pix.iter().map(|&k| a[k] as f64).filter(|&x| x > 0.0).collect();
            if v.is_empty() {
                return f64::NAN;
            }
            let hi = crate::metrics::percentile(&mut v, 84.0);
            let lo = crate::metrics::percentile(&mut v, 16.0);
            0.5 * (hi - lo)
        };
        out.push(GeometryScore {
            name: name.clone(),
            displacement_abs_err_mm: median(&mut dd),
            normal_err_deg: median(&mut nd),
            translucency_abs_err: median(&mut td),
            alpha_spread_before: alpha_before_refit.map_or(f64::NAN, spread),
            alpha_spread_after: spread(&fit.material.alpha),
        });
    }
    out
}

/// A plain-text table of geometry scores.
pub fn format_geometry(scores: &[GeometryScore]) -> String {
    let mut s = format!(
        "{:<16} {:>10} {:>10} {:>10} {:>16}\n",
        "material", "|Δd| mm", "normal °", "|Δρ_trans|", "α spread b→a"
    );
    for g in scores {
        s += &format!(
            "{:<16} {} {} {} {} → {}\n",
            g.name,
            number(g.displacement_abs_err_mm, 10, 4, ""),
            number(g.normal_err_deg, 10, 2, ""),
            number(g.translucency_abs_err, 10, 4, ""),
            number(g.alpha_spread_before, 7, 4, ""),
            number(g.alpha_spread_after, 6, 4, "")
        );
    }
    s
}

/// Everything `lls evaluate` reports: the per-material table, geometry and translucency figures
/// (when the truth has a displacement or translucency), relit PSNR under [`novel_lights`].
#[derive(Clone, Debug, serde::Serialize)]
pub struct Evaluation {
    /// The maps folder scored, as given.
    pub maps: String,
    /// The truth folder, as given.
    pub truth: String,
    /// The maps' size, pixels.
    pub width: usize,
    /// The maps' size, pixels.
    pub height: usize,
    /// Pixels the fit marks valid.
    pub valid_pixels: usize,
    /// Per material (the table `lls demo` prints).
    pub materials: Vec<MaterialScore>,
    /// Per material, for non-flat truths (α before the refit is not in a maps folder: NaN).
    pub geometry: Vec<GeometryScore>,
    /// Relit PSNR (dB) over the valid pixels, one per novel light: the fit relit with its maps' model,
    /// the truth with each pixel's own material's ([`render_truth`]).
    pub psnr_db: Vec<f64>,
    /// Per material, the ±2σ coverage of the maps' uncertainties (empty: the maps have none).
    pub coverage: Vec<coverage::Coverage>,
}

/// Scores `fit` against `truth` (the same size; see [`evaluate_folders`] for the folders).
/// `alpha_before_refit`: the fit's α before the §7.3 refit, where known.
pub fn evaluate(truth: &Truth, fit: &Maps, alpha_before_refit: Option<&[f32]>) -> Evaluation {
    let t = &truth.maps;
    let geometry = if t.displacement_mm.is_some() || t.translucency.is_some() {
        score_geometry_with(t, fit, alpha_before_refit, &truth.material_id, &truth.names)
    } else {
        Vec::new()
    };
    Evaluation {
        maps: String::new(),
        truth: String::new(),
        width: fit.width(),
        height: fit.height(),
        valid_pixels: fit.mask.iter().filter(|&&m| crate::maps::mask::is_valid(m)).count(),
        materials: score_materials(t, fit, &truth.material_id, &truth.names),
        geometry,
        psnr_db: relit_psnr_truth(truth, fit, &novel_lights()),
        coverage: coverage::coverage(t, fit, &truth.material_id, &truth.names),
    }
}

/// Reads the maps folder `maps_dir` and the truth folder `truth_dir` and scores the one against
/// the other. Maps of one tile (`lls fit --tile`) of the truth's image are scored against that
/// rectangle of the truth; rectified maps (`lls rectify`) against a camera-frame truth carried onto
/// their grid; maps of another size (another capture) are refused by name.
pub fn evaluate_folders(maps_dir: &Path, truth_dir: &Path) -> Result<Evaluation> {
    let mut truth = read_truth(truth_dir)?;
    let fit = crate::maps::io::read_maps(maps_dir)?;
    let (tw, th) = (truth.maps.width(), truth.maps.height());
    if let Some(t) = fit
        .tile
        .filter(|t| (t.full_width as usize, t.full_height as usize) == (tw, th))
    {
        truth = crop_truth(&truth, t.rect, &fit.camera);
    }
    if let (Some(grid), None) = (crate::rectify::Grid::of(&fit), truth.maps.rectified) {
        truth = rectify_truth(&truth, &grid)?;
    }
    if truth.maps.rectified.is_some() && truth.maps.rectified != fit.rectified {
        return Err(truth_err(
            &truth_dir.join(crate::maps::io::MANIFEST),
            format!(
                "the truth is rectified on another grid than the maps {} (score against a camera-frame truth)",
                maps_dir.display()
            ),
        ));
    }
    if (fit.width(), fit.height()) != (truth.maps.width(), truth.maps.height()) {
        let hint = match fit.tile {
            Some(t) => format!(
                " (these maps are one tile of a {}×{} image)",
                t.full_width, t.full_height
            ),
            None => " (score maps against the truth of the capture they were fitted from)".into(),
        };
        return Err(truth_err(
            &maps_dir.join(crate::maps::io::MANIFEST),
            format!(
                "maps are {}×{}, but the truth {} is {tw}×{th}{hint}",
                fit.width(),
                fit.height(),
                truth_dir.display()
            ),
        ));
    }
    let mut e = evaluate(&truth, &fit, None);
    e.maps = maps_dir.display().to_string();
    e.truth = truth_dir.display().to_string();
    Ok(e)
}
/// The evaluation as text: the per-material table, the geometry table when there is one, relit
/// PSNR and the valid pixels.
pub fn format_evaluation(e: &Evaluation) -> String {
    let mut s = format!("{} against {}\n\n", e.maps, e.truth);
    s += "Median errors per material over its valid pixels (ρ_d absolute, mean over channels; ρ_s and α relative):\n";
    s += &format_scores(&e.materials);
    if !e.geometry.is_empty() {
        s += "\nGeometry and translucency (median |Δd|, normal angle, max-channel |Δρ_trans|; α spread = half the 16–84 % range, before → after the §7.3 refit):\n";
        s += &format_geometry(&e.geometry);
    }
    let p: Vec<String> = e.psnr_db.iter().map(|v| format!("{v:.1} dB")).collect();
    s += &format!("\nRelit PSNR under three novel point lights: {}\n", p.join(", "));
    if !e.coverage.is_empty() {
        s += "Uncertainties, the true value within ±2σ of the fit (a Gaussian error: 95 %):\n";
        s += &coverage::format_coverage(&e.coverage);
        s += "\n";
    }
    s += &format!("Valid pixels {} of {}.\n", e.valid_pixels, e.width * e.height);
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A median over no pixel prints as a dash, and every row keeps the header's columns.
    #[test]
    fn tables_show_missing_figures_as_dashes() {
        let m = |name: &str, e: f64| MaterialScore {
            name: name.into(),
            pixels: 10,
            valid_fraction: 0.5,
            rho_d_abs_err: e,
            rho_s_rel_err: e,
            alpha_rel_err: f64::NAN,
            true_alpha: 0.1,
            true_rho_s: 0.2,
        };
        let t = format_scores(&[m("ink", 0.01), m("strip", f64::NAN)]);
        let lines: Vec<&str> = t.lines().collect();
        assert!(
            lines[1].contains("0.0100") && lines[1].contains("1.0%") && !lines[1].contains("NaN"),
            "{t}"
        );
        assert!(lines[2].matches('—').count() == 3 && !t.contains("NaN"), "{t}");
        let width = |l: &str| l.chars().count();
        assert!(lines.iter().all(|l| width(l) == width(lines[0])), "{t}");
    }
}
