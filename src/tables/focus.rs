//! The tube quadrature refined where a sharp lobe meets the tube (paper §6.1; issue 20 §2).
//!
//! [`super::cylinder::tube_samples`] samples the tube uniformly: 32 ψ panels of 4 nodes along
//! its axis and 4 φ nodes across its visible arc by default. A ψ panel then spans about
//! 0.085 rad, while eq. 1's lobe of α = 0.01 (the specular strip) is about 2α ≈ 0.02 rad wide in
//! ω_i: a panel's nodes straddle it, the lobe's integral over the tube depends on where they
//! fall, and the tables' S_α(τ) of such a lobe is wrong in shape and size (the unclipped strip's
//! α −9.3 % off, p99 60 %). Uniform panels fine enough for it cost 16 times the samples
//! everywhere, most of them where no sharp lobe lies.
//!
//! So where the mirror direction m = 2(n̂·ω_o)n̂ − ω_o of a sharp lobe comes within reach of the
//! tube, [`tube_samples_focused`] samples that part of the tube in panels a fixed fraction of
//! the lobe's width: the range of ψ within [`HALF_WIDTH_ALPHAS`] · α of the mirror's elevation
//! ψ_m = asin(m·â) from the cross-section plane (widened for the tube's thickness), in ψ panels
//! [`PANEL_ALPHAS`] · α wide, and across the tube the range of the angle γ under which the point
//! sees the cross-section (|γ| ≤ asin(r/ρ)) within the same half width of the mirror's, in γ
//! panels of the same width (one panel each for the rest of the arc). In γ the visible surface
//! is a box: a ray from the point at angle γ meets the circle at distance
//! t = ρ cos γ − √(r² − ρ² sin² γ), and dω = t² dγ ds / |x − p|³ exactly, so the silhouette is a
//! panel edge rather than a kink inside a panel. The rest of the tube keeps the uniform
//! panels' width. With eq. 1's lobe e^(−tan²δ/α²) and δ ≈ ε/2 for a direction ε from m (ε/(2 cos θ)
//! across the plane of incidence, narrower), the lobe is below e^(−9) ≈ 10⁻⁴ of its peak at the
//! range's edge; a 4-node panel 2α wide spans 1.4 of the lobe's standard deviations √2 α in ε.
//! A tube position whose lobe lies more than the half width beyond the tube's silhouette, or
//! whose uniform panels are already as fine, keeps the uniform samples. Sample counts and the
//! accuracy against a 1024 × 32 uniform reference are in this file's tests and
//! `docs/capture-format.md`. Deviation from the paper: it samples the tube uniformly.

use super::cylinder::{arc_samples, gauss_legendre, tube_samples, DirSample, Quadrature, Section, Tube};
use crate::Vec3;

/// The refined panels' width, ψ and γ, in units of the sharpest lobe's α (radians).
pub const PANEL_ALPHAS: f64 = 2.0;
/// The refined range's half width about the mirror direction, in units of α (radians).
pub const HALF_WIDTH_ALPHAS: f64 = 6.0;

/// The mirror direction of view `wo` about normal `n`: where eq. 1's lobe peaks.
pub fn mirror(n: &Vec3, wo: &Vec3) -> Vec3 {
    n * (2.0 * n.dot(wo)) - wo
}

/// [`tube_samples`] with the parts of the tube where the lobes of α ≥ `alpha` about any of the
/// `mirrors` lie sampled in panels [`PANEL_ALPHAS`] · α wide (see the module doc).
pub fn tube_samples_focused(p: &Vec3, tube: &Tube, q: &Quadrature, mirrors: &[Vec3], alpha: f64) -> Vec<DirSample> {
    let Some(sec) = Section::new(p, tube) else {
        return Vec::new();
    };
    let h = PANEL_ALPHAS * alpha;
    let (psi_a, psi_b) = sec.psi;
    let dpsi = (psi_b - psi_a) / q.psi_panels as f64;
    let gamma_max = (tube.radius_mm / sec.rho).asin();
    let coarse_gamma = 2.0 * gamma_max / q.phi_nodes as f64;
    let Some(((lo, hi), (g_lo, g_hi))) = focus_range(&sec, tube, mirrors, alpha, gamma_max) else {
        return tube_samples(p, tube, q);
    };
    if dpsi <= h && coarse_gamma <= h {
        return tube_samples(p, tube, q);
    }
    let panels = |len: f64, width: f64| ((len / width).ceil() as usize).max(1);
    let mut out = Vec::new();
    for (a, b) in [(psi_a, lo), (hi, psi_b)] {
        if b > a {
            let along = sec.along(a, b, panels(b - a, dpsi));
            arc_samples(p, tube, &sec, q.phi_nodes, &along, &mut out);
        }
    }
    let along = sec.along(lo, hi, panels(hi - lo, h.min(dpsi)));
    let mut gammas = Vec::new();
    for (a, b, width) in [
        (-gamma_max, g_lo, 2.0 * gamma_max),
        (g_lo, g_hi, h),
        (g_hi, gamma_max, 2.0 * gamma_max),
    ] {
        if b > a {
            gamma_nodes(a, b, panels(b - a, width), &mut gammas);
        }
    }
    section_samples(p, tube, &sec, &gammas, &along, &mut out);
    out
}

/// The ψ range and the γ range where the lobes about `mirrors` meet the tube (widened by the
/// half width), or None where none comes within it.
#[allow(clippy::type_complexity)]
fn focus_range(
    sec: &Section,
    tube: &Tube,
    mirrors: &[Vec3],
    alpha: f64,
    gamma_max: f64,
) -> Option<((f64, f64), (f64, f64))> {
    let w = HALF_WIDTH_ALPHAS * alpha;
    let (mut psi, mut gamma) = ((f64::INFINITY, f64::NEG_INFINITY), (f64::INFINITY, f64::NEG_INFINITY));
    // A point at γ is seen at distance t ∈ [ρ − r, √(ρ² − r²)] in the cross-section, so the
    // direction of elevation ψ_m meets it at tan ψ = tan ψ_m · t / ρ.
    let rr = tube.radius_mm / sec.rho;
    let (t_near, t_far) = (1.0 - rr, (1.0 - rr * rr).sqrt());
    for m in mirrors {
        let psi_m = m.dot(&tube.axis).clamp(-1.0, 1.0).asin();
        let gamma_m = m.dot(&sec.e2).atan2(-m.dot(&sec.e1));
        // Angular distance across the tube from its silhouette, foreshortened by cos ψ_m.
        if psi_m.cos() * (gamma_m.abs() - gamma_max) > w {
            continue;
        }
        for t in [t_near, t_far] {
            let p = (psi_m.tan() * t).atan();
            psi = (psi.0.min(p - w), psi.1.max(p + w));
        }
        let gw = w / psi_m.cos().max(1e-3);
        gamma = (gamma.0.min(gamma_m - gw), gamma.1.max(gamma_m + gw));
    }
    let (psi_a, psi_b) = sec.psi;
    let psi = (psi.0.max(psi_a), psi.1.min(psi_b));
    let gamma = (gamma.0.max(-gamma_max), gamma.1.min(gamma_max));
    (psi.0 < psi.1 && gamma.0 < gamma.1).then_some((psi, gamma))
}

/// The nodes (γ, weight) of `panels` 4-node Gauss–Legendre panels over γ ∈ [a, b], into `out`.
fn gamma_nodes(a: f64, b: f64, panels: usize, out: &mut Vec<(f64, f64)>) {
    let (x, w) = gauss_legendre(4);
    let width = (b - a) / panels as f64;
    for panel in 0..panels {
        let start = a + panel as f64 * width;
        for (&xk, &wk) in x.iter().zip(&w) {
            out.push((start + 0.5 * width * (xk + 1.0), 0.5 * width * wk));
        }
    }
}

/// The samples at every (γ, ψ) node: the visible surface point seen at angle γ in the
/// cross-section (distance t there) and axis coordinate s, dω = t² dγ ds / |x − p|³.
fn section_samples(
    p: &Vec3,
    tube: &Tube,
    sec: &Section,
    gammas: &[(f64, f64)],
    along: &[(f64, f64)],
    out: &mut Vec<DirSample>,
) {
    let (r, rho) = (tube.radius_mm, sec.rho);
    for &(g, wg) in gammas {
        let (sg, cg) = g.sin_cos();
        let t = rho * cg - (r * r - rho * rho * sg * sg).max(0.0).sqrt();
        // The hit point relative to the axis, in the cross-section frame (e1 towards the point).
        let x_perp = sec.e1 * (rho - t * cg) + sec.e2 * (t * sg);
        for &(s, w_s) in along {
            let d = tube.centre_mm + tube.axis * s + x_perp - p;
            let dist2 = d.norm_squared();
            let dist = dist2.sqrt();
            out.push(DirSample {
                wi: d / dist,
                d_omega: t * t / (dist2 * dist) * wg * w_s,
            });
        }
    }
}

#[cfg(test)]
mod tests;
