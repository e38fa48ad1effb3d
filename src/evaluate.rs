//! Recovered-vs-true figures for simulated captures: per material, the median errors of ρ_d, ρ_s
//! and α over the pixels of that material, and relit comparisons (PSNR).
//!
//! Errors: ρ_d — absolute, the mean over channels of |fit − truth| per pixel; ρ_s — relative,
//! |Σ_c fit − Σ_c truth| / Σ_c truth per pixel; α — relative, |fit − truth| / truth. Medians are
//! over the material's pixels that the fit marks valid (mask 0); the valid fraction is reported.

use crate::maps::Maps;
use crate::metrics::median;
use crate::render::{render_point_lights, PointLight};

/// Figures for one material.
#[derive(Clone, Debug, serde::Serialize)]
pub struct MaterialScore {
    pub name: String,
    pub pixels: usize,
    pub valid_fraction: f64,
    pub rho_d_abs_err: f64,
    pub rho_s_rel_err: f64,
    pub alpha_rel_err: f64,
    pub true_alpha: f64,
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

/// PSNR (dB) of the fitted maps relit against the true maps relit, per light, over the pixels
/// the fit marks valid.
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

/// A plain-text table of the scores.
pub fn format_scores(scores: &[MaterialScore]) -> String {
    let mut s = format!(
        "{:<16} {:>6} {:>6} {:>7} {:>10} {:>9} {:>9}\n",
        "material", "pixels", "valid", "true α", "|Δρ_d|", "Δρ_s/ρ_s", "Δα/α"
    );
    for m in scores {
        s += &format!(
            "{:<16} {:>6} {:>5.0}% {:>7.3} {:>10.4} {:>8.1}% {:>8.1}%\n",
            m.name,
            m.pixels,
            100.0 * m.valid_fraction,
            m.true_alpha,
            m.rho_d_abs_err,
            100.0 * m.rho_s_rel_err,
            100.0 * m.alpha_rel_err
        );
    }
    s
}

/// Geometry and translucency figures for one material (non-flat captures, §7–§8).
#[derive(Clone, Debug, serde::Serialize)]
pub struct GeometryScore {
    pub name: String,
    /// Median |d_fit − d_true|, mm.
    pub displacement_abs_err_mm: f64,
    /// Median angle between fitted and true normals, degrees.
    pub normal_err_deg: f64,
    /// Median over pixels of the largest channel error |ρ_trans,fit − ρ_trans,true|.
    pub translucency_abs_err: f64,
    /// Spread of α inside the material: (84th − 16th percentile) / 2, before and after the refit.
    pub alpha_spread_before: f64,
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
            alpha_spread_before: spread(alpha_before_refit),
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
            "{:<16} {:>10.4} {:>10.2} {:>10.4} {:>7.4} → {:>6.4}\n",
            g.name,
            g.displacement_abs_err_mm,
            g.normal_err_deg,
            g.translucency_abs_err,
            g.alpha_spread_before,
            g.alpha_spread_after
        );
    }
    s
}
