//! The least-squares refinement over a tile's maps (issue 24 §2, `lls fit --refine lsq`): every
//! valid pixel's moment estimate refined against its passes' residual bins
//! ([`super::refine`]), the noise model estimated from a sample of those fits
//! ([`super::noise`]), and each pixel's 1σ uncertainties from the fit's covariance.
//!
//! Per pixel and pass the fit starts from the pixel's combined moment estimate (ρ_d, ρ_s, α;
//! δ = 0); the passes' refined values are combined as the moments' are (`fit::pixel`: ρ_d over
//! every pass, ρ_s and α over the passes with a lobe: here all, since a diffuse-only pixel is
//! refined diffuse-only), their σ as the σ of a mean of independent estimates, √(Σσ²) / n.
//! A pixel whose mask makes it invalid, a censored one (its bins hold the clipped samples) and
//! a pass whose bins do not determine the fit keep the moment estimate and NaN uncertainties.
//!
//! A fit with normals (two passes at distinct β, or the laser) is refined by
//! [`super::refine_normal`] instead: the passes fitted together, with the normal's tilt among
//! the parameters where two passes at distinct β see the pixel (off: `refine_normal::FIT_NORMAL`). (An
//! earlier attempt that fitted each pass alone, D scaled by ∫_near D′ / ∫_near D and a free
//! lobe shift δ, left the scatter of ρ_s and α 3–40× above their σ on the noisy manuscript.)
//! Such a fit writes no σ maps (`refine_normal::WRITE_SIGMA`: not calibrated).
//! Not yet there: the second lobe ([`Refine::TwoLobes`] refines with one), and the further
//! models of a comparison (`fit::models`), which keep their moment estimates.
//!
//! The fit's weights and uncertainties use `capture.toml`'s `[camera] noise` where it gives
//! one. Otherwise the weights come from [`NoiseModel::NOMINAL`], so that a pixel's refined
//! values depend on that pixel alone (a tile's maps are the whole fit's, bit for bit), and the
//! uncertainties use the noise estimated from the refinement's residuals at the noise sample's
//! rows (`residual_noise::rows_of`, fitted beside a tile or band that does not hold them;
//! [`estimate_noise`]), so a tile's or a band's σ are the whole fit's too (the sandwich
//! covariance of [`super::refine::covariance`]).

use super::accumulate::PassAccumulator;
use super::bin_model::BinModel;
use super::noise::{estimate, NoiseModel, NoiseSample};
use super::pass::PassFit;
use super::pixel::PixelMaps;
use super::quantisation::Quantisation;
use super::refine::{covariance, solve, Params, PassProblem, MAX_K};
use super::two_lobe::{self, PassLobes};
use crate::capture::{Capture, Pass, PixelRect};
use crate::maps::{mask, SecondLobe, Uncertainty};
use crate::tables::normal::NormalTables;
use crate::tables::{alpha_at, alpha_index, TableSet};
use crate::Vec3;
use rayon::prelude::*;

/// Whether the moment estimate is refined by least squares (`lls fit --refine`). The default
/// is the moments: the refinement is more accurate (tests/uncertainty.rs) but costs many times
/// the per-pixel stage (`docs/scale.md`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Refine {
    /// The paper's moment estimate alone (no uncertainties).
    #[default]
    None,
    /// Weighted least squares against the residual bins, with uncertainties.
    Lsq,
    /// [`Refine::Lsq`], and two specular lobes where one leaves a residual the noise does not
    /// explain ([`super::two_lobe`], `lls fit --lobes 2`).
    TwoLobes,
}

/// Pixels the noise estimate samples at most.
const NOISE_PIXELS: usize = 4000;

/// One pass of the fit as the refinement reads it: its tables, the accumulators of the
/// rectangle the pixels' indices refer to, the calibration scale.
pub(super) struct PassIn<'a> {
    pub(super) tables: &'a TableSet,
    pub(super) acc: &'a PassAccumulator,
    pub(super) scale: [f64; 3],
    pub(super) pass: &'a Pass,
}

/// What the refinement reads besides the pixel.
pub(super) struct Ctx<'a> {
    pub(super) capture: &'a Capture,
    pub(super) passes: Vec<PassIn<'a>>,
    pub(super) alphas: &'a [f64],
    pub(super) a: f64,
    pub(super) k: usize,
    pub(super) tile: PixelRect,
    pub(super) height_at: &'a (dyn Fn(usize, usize) -> f64 + Sync),
    /// Whether a second lobe is tried ([`Refine::TwoLobes`]).
    two_lobes: bool,
    /// The fit has normals: refined by [`super::refine_normal`], with §7.2's perturbed tables
    /// of each pass where there are (two passes at distinct β).
    pub(super) normals: Option<Option<&'a [NormalTables]>>,
}

/// One pixel's refined values and uncertainties.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct Refined {
    pub(super) rho_d: [f32; 3],
    pub(super) rho_s: [f32; 3],
    pub(super) alpha: f32,
    pub(super) residual: f32,
    pub(super) sigma_rho_d: [f32; 3],
    pub(super) sigma_rho_s: [f32; 3],
    pub(super) sigma_alpha: f32,
    /// The second lobe (ρ_s, α) where the rule keeps one.
    pub(super) second: Option<([f32; 3], f32)>,
    /// The refined normal and its angle's σ, degrees, where the fit refines it.
    pub(super) normal: Option<([f32; 3], f32)>,
}

/// What the refinement adds to a tile's maps.
pub(super) type RefinedExtras = (Option<Uncertainty>, Option<SecondLobe>);

/// Refines the tile's maps `out` in place and returns their uncertainties and, with
/// [`Refine::TwoLobes`], the second lobes (None with [`Refine::None`], or for a fit with
/// normals: [`refine_maps_normals`] refines those).
pub(super) fn refine_maps(
    capture: &Capture,
    pass_ids: &[usize],
    passes: &[PassFit],
    s: &super::FitSettings,
    tile: &PixelRect,
    height_at: &(dyn Fn(usize, usize) -> f64 + Sync),
    out: &mut PixelMaps,
) -> RefinedExtras {
    let at = (tile, height_at, &Default::default());
    refine_maps_normals(capture, pass_ids, passes, s, at, None, out)
}

/// The tile, the surface height at an image pixel, and the noise model of the σ (an earlier
/// rectangle's, else set here: [`estimate_noise`]).
pub(super) type At<'a> = (
    &'a PixelRect,
    &'a (dyn Fn(usize, usize) -> f64 + Sync),
    &'a super::bands::RefineNoise,
);

/// [`refine_maps`], and a fit with normals too when `normals` is given (§7.2's perturbed
/// tables of the passes, None where the normals are the laser's alone).
pub(super) fn refine_maps_normals(
    capture: &Capture,
    pass_ids: &[usize],
    passes: &[PassFit],
    s: &super::FitSettings,
    (tile, height_at, noise): At,
    normals: Option<Option<&[NormalTables]>>,
    out: &mut PixelMaps,
) -> RefinedExtras {
    if s.refine == Refine::None || passes.is_empty() || (out.normals.is_some() && normals.is_none()) {
        return (None, None);
    }
    let first = &passes[0];
    let (a, k) = (first.tables.settings.near_half_width, first.acc.bin_count.min(MAX_K));
    let ctx = Ctx {
        capture,
        passes: passes
            .iter()
            .zip(pass_ids)
            .map(|(fit, &id)| PassIn {
                tables: &fit.tables,
                acc: &fit.acc,
                scale: fit.scale,
                pass: &capture.passes[id],
            })
            .collect(),
        alphas: &first.tables.settings.alphas,
        a,
        k,
        tile: *tile,
        height_at,
        two_lobes: s.refine == Refine::TwoLobes,
        normals: normals.filter(|_| out.normals.is_some()),
    };
    let t = std::time::Instant::now();
    // A fit with normals keeps its σ unwritten: not calibrated (`refine_normal::WRITE_SIGMA`).
    let written = ctx.normals.is_none() || super::refine_normal::WRITE_SIGMA;
    // `capture.toml`'s noise model for both, or the nominal weights and the estimated noise
    // (which only the σ read); the σ count the frames' rounding to codes too
    // (`fit::quantisation`), the weights do not.
    let nominal = NoiseModel::NOMINAL;
    let quant = frame_quantisation(capture, pass_ids);
    let (weights, truth) = match (capture.noise, written) {
        (Some(n), _) => (n.into(), NoiseModel::from(n).with_quantisation(quant)),
        (None, false) => (nominal, nominal),
        (None, true) => (
            nominal,
            *noise.get_or_init(|| {
                estimate_noise(&ctx, passes, s, out, quant.as_ref()).unwrap_or(nominal.with_quantisation(quant))
            }),
        ),
    };
    super::trace::trace_time("noise estimate", &t);
    let (u, second) = refine_all(&ctx, out, &weights, &truth);
    super::trace::trace_time("least-squares refinement and uncertainties", &t);
    (written.then_some(u), second)
}

/// The noise model of the σ (None: too few samples), from the refinement's residuals at the
/// noise sample's rows (`residual_noise::rows_of`: fixed by the image's height alone, fitted
/// beside the tile where it does not hold them), so that every tile and band of the image
/// finds the whole fit's; where those rows were not accumulated, from the tile's own pixels.
fn estimate_noise(
    ctx: &Ctx,
    passes: &[PassFit],
    s: &super::FitSettings,
    out: &PixelMaps,
    quant: Option<&Quantisation>,
) -> Option<NoiseModel> {
    let w = ctx.capture.camera.width();
    let rows = super::residual_noise::rows_of(ctx.capture.camera.height());
    let held = |r: usize, j: usize| {
        super::residual_noise::row_in(&ctx.tile, w, j)
            || passes.iter().all(|p| p.sample.get(r).is_some_and(|a| a.is_some()))
    };
    if !rows.iter().enumerate().all(|(r, &j)| held(r, j)) {
        let valid: Vec<usize> = (0..out.flags.len()).filter(|&p| refinable(out.flags[p])).collect();
        return estimate(&noise_samples(ctx, out, &valid), quant);
    }
    let stride = (rows.len() * w).div_ceil(NOISE_PIXELS).max(1);
    let lobes = super::residual_noise::lobes(passes, s);
    let picked = |r: usize| (0..w).filter(move |i| (r * w + i).is_multiple_of(stride));
    let samples: Vec<NoiseSample> = (rows.iter().enumerate())
        .flat_map(|(r, &j)| match super::residual_noise::row_in(&ctx.tile, w, j) {
            true => {
                let offset = (j - ctx.tile.y0 as usize) * w;
                let pixels: Vec<usize> = picked(r)
                    .map(|i| offset + i)
                    .filter(|&p| refinable(out.flags[p]))
                    .collect();
                noise_samples(ctx, out, &pixels)
            }
            false => row_noise_samples(ctx, (passes, &lobes), s, (r, j), &picked(r).collect::<Vec<_>>()),
        })
        .collect();
    estimate(&samples, quant)
}

/// The rounding of the frames of `pass_ids` to codes, where it is modelled: 8-bit frames of
/// one exposure (`fit::quantisation`; the first frame's header says its bits).
fn frame_quantisation(capture: &Capture, pass_ids: &[usize]) -> Option<Quantisation> {
    let passes: Vec<&Pass> = pass_ids.iter().map(|&p| &capture.passes[p]).collect();
    if passes.iter().any(|p| p.bracket.is_some()) {
        return None;
    }
    let first = passes.first()?.frames.first()?;
    let header = crate::capture::frame_check::read_header(first).ok()?;
    (!header.float).then(|| Quantisation::of_frames(&capture.response, header.bits))?
}

/// The refinement's noise samples at `pixels` of `out` (indices in `ctx`'s rectangle).
fn noise_samples(ctx: &Ctx, out: &PixelMaps, pixels: &[usize]) -> Vec<NoiseSample> {
    let nominal = NoiseModel::NOMINAL;
    let stride = pixels.len().div_ceil(NOISE_PIXELS).max(1);
    pixels
        .par_iter()
        .step_by(stride)
        .flat_map_iter(|&p| {
            let mut s = Vec::new();
            refine_pixel(ctx, out, p, &nominal, &nominal, Some(&mut s));
            s
        })
        .collect()
}

/// [`noise_samples`] at columns `columns` of sample row `r` (image row `j`), fitted from the
/// row's own accumulators (`PassFit::sample`) and the passes' bin `lobes` as the tile's pixels
/// are: the moments, then the refinement.
fn row_noise_samples(
    ctx: &Ctx,
    (passes, lobes): (&[PassFit], &[crate::tables::BinLobes]),
    s: &super::FitSettings,
    (r, j): (usize, usize),
    columns: &[usize],
) -> Vec<NoiseSample> {
    let w = ctx.capture.camera.width();
    let accs: Vec<&PassAccumulator> = passes.iter().filter_map(|p| p.sample[r].as_ref()).collect();
    let pixel_ctx = super::residual_noise::context(passes, accs.clone(), lobes, (None, None), s, None);
    let rect = super::residual_noise::row_rect(w, j);
    let out = super::pixel::pixel_maps(&pixel_ctx, &rect, ctx.height_at, &|_, _| false);
    let row = Ctx {
        passes: (ctx.passes.iter().zip(&accs))
            .map(|(p, &acc)| PassIn { acc, ..*p })
            .collect(),
        tile: rect,
        ..*ctx
    };
    let pixels: Vec<usize> = columns.iter().copied().filter(|&p| refinable(out.flags[p])).collect();
    noise_samples(&row, &out, &pixels)
}

fn refinable(flags: u32) -> bool {
    mask::is_valid(flags) && flags & mask::CENSORED == 0
}

/// Rows refined before their results are written into the maps (the results' memory).
const ROWS_AT_ONCE: usize = 64;

/// Every pixel refined, written into `out`; the uncertainties and the second lobes.
fn refine_all(
    ctx: &Ctx,
    out: &mut PixelMaps,
    weights: &NoiseModel,
    truth: &NoiseModel,
) -> (Uncertainty, Option<SecondLobe>) {
    let n = out.flags.len();
    let tw = (ctx.tile.width as usize).max(1);
    let nan3 = [f32::NAN; 3];
    let mut u = Uncertainty {
        rho_d: vec![nan3; n],
        rho_s: vec![nan3; n],
        alpha: vec![f32::NAN; n],
        normal_deg: (super::refine_normal::FIT_NORMAL && ctx.normals.is_some()).then(|| vec![f32::NAN; n]),
    };
    let mut second = ctx.two_lobes.then(|| SecondLobe {
        rho_s: vec![[0.0; 3]; n],
        alpha: vec![0.0; n],
    });
    for p0 in (0..n).step_by(tw * ROWS_AT_ONCE) {
        let p1 = (p0 + tw * ROWS_AT_ONCE).min(n);
        let results: Vec<Option<Refined>> = (p0..p1)
            .into_par_iter()
            .with_min_len(tw)
            .map(|p| {
                refinable(out.flags[p])
                    .then(|| refine_pixel(ctx, out, p, weights, truth, None))
                    .flatten()
            })
            .collect();
        for (p, r) in (p0..).zip(results) {
            if let Some(r) = r {
                out.material.rho_d[p] = r.rho_d;
                out.material.rho_s[p] = r.rho_s;
                out.material.alpha[p] = r.alpha;
                out.residual[p] = r.residual;
                (u.rho_d[p], u.rho_s[p], u.alpha[p]) = (r.sigma_rho_d, r.sigma_rho_s, r.sigma_alpha);
                if let (Some(ns), Some(sd), Some((nv, sigma))) = (out.normals.as_mut(), u.normal_deg.as_mut(), r.normal)
                {
                    (ns[p], sd[p]) = (nv, sigma);
                }
                if let (Some(sl), Some((rho_s, alpha))) = (second.as_mut(), r.second) {
                    (sl.rho_s[p], sl.alpha[p]) = (rho_s, alpha);
                    out.flags[p] |= mask::TWO_LOBES;
                }
            }
        }
    }
    (u, second)
}

/// One pass's refined parameters, their σ and the pass's residual.
struct PassResult {
    theta: Params,
    sigma: Params,
    rms: f64,
    /// The pass's two-lobe fit where its one-lobe residual passed the rule's gate.
    two: Option<PassLobes>,
}

/// Pixel `p` refined over its passes (None: no pass's bins determine it). With `samples`, the
/// bins' residuals go there for the noise estimate.
fn refine_pixel(
    ctx: &Ctx,
    out: &PixelMaps,
    p: usize,
    weights: &NoiseModel,
    truth: &NoiseModel,
    mut samples: Option<&mut Vec<NoiseSample>>,
) -> Option<Refined> {
    if let Some(nt) = ctx.normals {
        return super::refine_normal::refine_pixel(ctx, nt, out, p, (weights, truth), samples);
    }
    let m = &out.material;
    let specular = out.flags[p] & mask::NO_SPECULAR == 0;
    let mut start: Params = [0.0; 8];
    start[..3].copy_from_slice(&m.rho_d[p].map(f64::from));
    if specular {
        start[3..6].copy_from_slice(&m.rho_s[p].map(f64::from));
        start[6] = alpha_index(ctx.alphas, m.alpha[p] as f64);
    }
    let normal = out
        .normals
        .as_ref()
        .map(|n| Vec3::new(n[p][0] as f64, n[p][1] as f64, n[p][2] as f64));
    let results: Vec<PassResult> = ctx
        .passes
        .iter()
        .filter_map(|pi| {
            refine_pass(
                ctx,
                pi,
                p,
                normal,
                specular,
                &start,
                weights,
                truth,
                samples.as_deref_mut(),
            )
        })
        .collect();
    let two: Option<Vec<PassLobes>> = results.iter().map(|r| r.two).collect();
    match two {
        Some(fits) if two_lobe::keeps_second_lobe(&fits) => combine_two(ctx, &fits),
        _ => combine(ctx, &results, specular),
    }
}

/// One pass of pixel `p` (None: not seen, clipped, outside the pass, or undetermined).
#[allow(clippy::too_many_arguments)]
fn refine_pass(
    ctx: &Ctx,
    pi: &PassIn,
    p: usize,
    normal: Option<Vec3>,
    specular: bool,
    start: &Params,
    weights: &NoiseModel,
    truth: &NoiseModel,
    mut samples: Option<&mut Vec<NoiseSample>>,
) -> Option<PassResult> {
    let PixelBins {
        y,
        covered,
        uv: (u, v),
        y_mm,
        g,
    } = pixel_bins(ctx, pi, p)?;
    let (k, scale) = (ctx.k, pi.scale);
    let tables = pi.tables;
    let corners = tables.corners(u, v, y_mm);
    let mut diffuse_scale = 1.0;
    if let Some(n) = normal {
        let t = tables.pixel(u, v, y_mm);
        let ratio = t.diffuse_for_normal(&n).near / t.diffuse.near;
        if ratio.is_finite() && ratio > 0.0 {
            diffuse_scale = ratio;
        }
    }
    let model = BinModel::new(tables, corners, g.t_d, g.delta(), ctx.a, k, diffuse_scale)?;
    let pb = PassProblem {
        k,
        y: &y[..3 * k],
        covered,
        scale,
        model: &model,
        specular,
        // A flat fit's lobe lies where the tables put it (module docs).
        shift: false,
    };
    let last = (ctx.alphas.len() - 1) as f64;
    let sol = solve(&pb, start, weights, last)?;
    let cov = covariance(&pb, &sol.theta, start, weights, truth)?;
    let mut sigma = [0.0; 8];
    for q in 0..sol.p {
        sigma[q] = cov[q][q].max(0.0).sqrt();
    }
    let dof = sol.n as f64 / (sol.n - sol.p) as f64;
    let mut push = |model: f64, scaled: f64| {
        if let Some(s) = samples.as_deref_mut() {
            s.push(NoiseSample {
                model,
                scaled_square: scaled * dof,
            });
        }
    };
    let (sum, count) = pb.residuals(&sol.theta, weights, &mut push);
    let tried = ctx.two_lobes && specular && samples.is_none();
    let two = (tried && two_lobe::gate(&pb, &sol.theta, truth))
        .then(|| two_lobe::fit_pass(&pb, &sol.theta, truth, ctx.alphas.len()))
        .flatten();
    Some(PassResult {
        theta: sol.theta,
        sigma,
        rms: if count == 0 { 0.0 } else { (sum / count as f64).sqrt() },
        two,
    })
}

/// The passes' refined values combined (see the module docs); None without any.
fn combine(ctx: &Ctx, r: &[PassResult], specular: bool) -> Option<Refined> {
    if r.is_empty() {
        return None;
    }
    let n = r.len() as f64;
    let mean = |q: usize| r.iter().map(|x| x.theta[q]).sum::<f64>() / n;
    let sd = |q: usize| (r.iter().map(|x| x.sigma[q] * x.sigma[q]).sum::<f64>()).sqrt() / n;
    let ok = r.iter().all(|x| x.theta.iter().chain(&x.sigma).all(|v| v.is_finite()));
    if !ok {
        return None;
    }
    let mut out = Refined {
        rho_d: [0, 1, 2].map(|c| mean(c) as f32),
        sigma_rho_d: [0, 1, 2].map(|c| sd(c) as f32),
        residual: (r.iter().map(|x| x.rms).sum::<f64>() / n) as f32,
        ..Default::default()
    };
    if specular {
        out.rho_s = [3, 4, 5].map(|c| mean(c).max(0.0) as f32);
        out.sigma_rho_s = [3, 4, 5].map(|c| sd(c) as f32);
        let idx = mean(6);
        out.alpha = alpha_at(ctx.alphas, idx) as f32;
        // dα/d(index) of the interval the index lies in.
        let kk = (idx as usize).min(ctx.alphas.len() - 2);
        out.sigma_alpha = (sd(6) * (ctx.alphas[kk + 1] - ctx.alphas[kk])) as f32;
    } else {
        out.sigma_alpha = f32::NAN;
        out.sigma_rho_s = [f32::NAN; 3];
    }
    Some(out)
}

/// The passes' two-lobe fits combined as [`combine`] combines one lobe's (the sharper lobes
/// together, the broader together); the material maps get the lobe of the larger mean ρ_s
/// ([`super::two_lobe`]); no uncertainties.
fn combine_two(ctx: &Ctx, fits: &[PassLobes]) -> Option<Refined> {
    let n = fits.len() as f64;
    let mean = |f: &dyn Fn(&PassLobes) -> f64| fits.iter().map(f).sum::<f64>() / n;
    let lobe = |l: usize| {
        let rho_s = [0, 1, 2].map(|c| mean(&|f| f.lobes[l].0[c]).max(0.0) as f32);
        (rho_s, alpha_at(ctx.alphas, mean(&|f| f.lobes[l].1)) as f32)
    };
    let (a, b) = (lobe(0), lobe(1));
    let sum = |l: &([f32; 3], f32)| l.0.iter().sum::<f32>();
    let (main, other) = if sum(&a) >= sum(&b) { (a, b) } else { (b, a) };
    let out = Refined {
        rho_d: [0, 1, 2].map(|c| mean(&|f| f.rho_d[c]) as f32),
        rho_s: main.0,
        alpha: main.1,
        residual: mean(&|f| f.rms) as f32,
        sigma_rho_d: [f32::NAN; 3],
        sigma_rho_s: [f32::NAN; 3],
        sigma_alpha: f32::NAN,
        second: Some(other),
        normal: None,
    };
    let finite = out
        .rho_d
        .iter()
        .chain(&out.rho_s)
        .chain(&other.0)
        .all(|v| v.is_finite());
    (finite && out.alpha.is_finite() && other.1.is_finite()).then_some(out)
}

/// One pass's observation of pixel `p` (tile index) as both refinements read it: its bin means
/// over the scale (None where the pass does not measure the pixel or covers no bin), and where it
/// lies (image point, surface height, registration).
pub(super) struct PixelBins {
    /// The bin means, channel-interleaved, over the pass's calibration scale (first 3 k).
    pub(super) y: [f64; 3 * MAX_K],
    /// Which bins hold samples (one bit a bin, `PassAccumulator::bin_means_into`).
    pub(super) covered: u64,
    /// The pixel's centre in the image.
    pub(super) uv: (f64, f64),
    /// The surface height there (mm).
    pub(super) y_mm: f64,
    /// Its registration in the pass (§5).
    pub(super) g: crate::registration::PixelGeometry,
}

/// [`PixelBins`] of pixel `p` in pass `pi`.
pub(super) fn pixel_bins(ctx: &Ctx, pi: &PassIn, p: usize) -> Option<PixelBins> {
    let acc = pi.acc;
    let st = acc.status(p);
    if !st.surface || st.clipped || st.outside_pass {
        return None;
    }
    let k = ctx.k;
    let mut obs = [0f32; 3 * MAX_K];
    let covered = acc.bin_means_into(p, &mut obs[..3 * k]);
    if covered == 0 {
        return None;
    }
    let scale = pi.scale;
    let mut y = [0.0; 3 * MAX_K];
    for (q, v) in y[..3 * k].iter_mut().enumerate() {
        *v = obs[q] as f64 / scale[q % 3];
    }
    let (i, j) = ctx.tile.pixel(p);
    let (u, v, y_mm) = (i as f64 + 0.5, j as f64 + 0.5, (ctx.height_at)(i, j));
    let cam = &ctx.capture.camera;
    let g = crate::registration::register(cam, &ctx.capture.rig, pi.pass, u, v, y_mm, Vec3::y())?;
    Some(PixelBins {
        y,
        covered,
        uv: (u, v),
        y_mm,
        g,
    })
}
