//! One pixel of a fit with normals through [`super::solve`]: its passes' bins read and modelled
//! (the flat path's reading, `fit::refine_pass`, with D unscaled: the normal's diffuse lobe is
//! n·V), the start the moment estimate and the map's normal, and the refined values with their σ.

use super::super::bin_model::BinModel;
use super::super::noise::{NoiseModel, NoiseSample};
use super::super::pixel::PixelMaps;
use super::super::refine_pass::{pixel_bins, Ctx, PassIn, PixelBins, Refined};
use super::{angle_sigma_deg, covariance, solve, NParams, NormalPass, NormalProblem, Tilt, IDX, NP, NX, NZ};
use crate::maps::mask;
use crate::tables::normal::NormalTables;
use crate::tables::{alpha_at, alpha_index};

/// Pass `pi` (index `i`) of pixel `p`: its bins and their model (None: not seen, clipped,
/// outside the pass, no bins or a window too long).
fn read_pass<'a>(
    ctx: &Ctx<'a>,
    pi: &PassIn<'a>,
    tables: Option<&'a NormalTables>,
    p: usize,
    alpha: f64,
) -> Option<NormalPass<'a>> {
    let PixelBins {
        y,
        covered,
        uv: (u, v),
        y_mm,
        g,
    } = pixel_bins(ctx, pi, p)?;
    let (k, scale) = (ctx.k, pi.scale);
    let set = pi.tables;
    let model = BinModel::new(set, set.corners(u, v, y_mm), g.t_d, g.delta(), ctx.a, k, 1.0)?;
    let tilt = tables.map(|nt| {
        let m = nt.model(u, v, alpha);
        Tilt {
            nt,
            uv: (u, v),
            grad: [m[1], m[2]],
        }
    });
    Some(NormalPass {
        y,
        covered,
        scale,
        dvec: model.diffuse_vec_bins(),
        model,
        tilt,
    })
}

/// Pixel `p` of a fit with normals refined (None: no pass's bins determine it); `tables`: the
/// passes' perturbed tables (None: the laser's normals alone). With `samples`, its bins'
/// residuals go there for the noise estimate.
pub(in crate::fit) fn refine_pixel(
    ctx: &Ctx,
    tables: Option<&[NormalTables]>,
    out: &PixelMaps,
    p: usize,
    (weights, truth): (&NoiseModel, &NoiseModel),
    samples: Option<&mut Vec<NoiseSample>>,
) -> Option<Refined> {
    let m = &out.material;
    let specular = out.flags[p] & mask::NO_SPECULAR == 0;
    let n0 = out.normals.as_ref()?[p];
    let mut start: NParams = [0.0; NP];
    start[..3].copy_from_slice(&m.rho_d[p].map(f64::from));
    if specular {
        start[3..6].copy_from_slice(&m.rho_s[p].map(f64::from));
        start[IDX] = alpha_index(ctx.alphas, m.alpha[p] as f64);
    }
    (start[NX], start[NZ]) = (n0[0] as f64, n0[2] as f64);
    let alpha = m.alpha[p] as f64;
    let passes: Vec<NormalPass> = (ctx.passes.iter().enumerate())
        .filter_map(|(i, pi)| read_pass(ctx, pi, tables.map(|t| &t[i]), p, alpha))
        .collect();
    let fit_normal = super::FIT_NORMAL && tables.is_some() && passes.len() >= 2;
    // Tilts up to twice the perturbed tables' δ: where their model reads (`tables::tilt`).
    let limit = tables.map_or(0.0, |t| 2.0 * t[0].delta_rad.sin());
    let pb = NormalProblem {
        k: ctx.k,
        passes,
        specular,
        fit_normal,
        alphas: ctx.alphas,
    };
    let sol = solve(&pb, &start, weights, limit)?;
    let cov = covariance(&pb, &sol.theta, &start, weights, truth)?;
    let dof = sol.n as f64 / (sol.n - sol.p) as f64;
    let rms = match samples {
        Some(s) => pb.residuals(&sol.theta, weights, dof, &mut |x| s.push(x)),
        None => pb.residuals(&sol.theta, weights, dof, &mut |_| {}),
    };
    refined(ctx, &sol.theta, &cov, (specular, fit_normal), &rms)
}

/// The map values of the solution `t` with covariance `cov`; None when not finite.
fn refined(
    ctx: &Ctx,
    t: &NParams,
    cov: &[[f64; NP]; NP],
    (specular, fit_normal): (bool, bool),
    rms: &[f64],
) -> Option<Refined> {
    let sd = |q: usize| cov[q][q].max(0.0).sqrt();
    let ok = t.iter().all(|v| v.is_finite()) && (0..NP).all(|q| cov[q][q].is_finite());
    if !ok || rms.is_empty() {
        return None;
    }
    let mut out = Refined {
        rho_d: [0, 1, 2].map(|c| t[c] as f32),
        sigma_rho_d: [0, 1, 2].map(|c| sd(c) as f32),
        residual: (rms.iter().sum::<f64>() / rms.len() as f64) as f32,
        sigma_rho_s: [f32::NAN; 3],
        sigma_alpha: f32::NAN,
        ..Default::default()
    };
    if specular {
        out.rho_s = [3, 4, 5].map(|c| t[c].max(0.0) as f32);
        out.sigma_rho_s = [3, 4, 5].map(|c| sd(c) as f32);
        out.alpha = alpha_at(ctx.alphas, t[IDX]) as f32;
        // dα/d(index) of the interval the index lies in.
        let k = (t[IDX] as usize).min(ctx.alphas.len() - 2);
        out.sigma_alpha = (sd(IDX) * (ctx.alphas[k + 1] - ctx.alphas[k])) as f32;
    }
    if fit_normal {
        let n = super::normal_of(t);
        let sigma = angle_sigma_deg(cov[NX][NX], cov[NX][NZ], cov[NZ][NZ]);
        out.normal = Some(([n.x as f32, n.y as f32, n.z as f32], sigma as f32));
    }
    Some(out)
}
