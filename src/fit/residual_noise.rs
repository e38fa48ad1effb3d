//! The noise of each pass's residual bins, for `normal_check`'s residual rule (issue 20 §4),
//! found before the per-pixel stage that applies it; and the per-pixel context both read.
//!
//! Where `capture.toml` gives `[camera] noise` (one linear sample's read and photon-like
//! noise), a bin of L frames carries that variance over L: L is the pass's median bin length
//! in frames, (2 + a) |Δ| / K over a sample of pixels (registered on the plane at their
//! heights). Otherwise the bins' noise is measured: a fixed sample of whole image rows
//! ([`sample_rows`]: 16 rows evenly spread, fixed by the image's height alone) is fitted as the
//! tile is, and the squared residuals of its bins, scaled by n / (n − p) (n bin values, p fitted
//! values), go to [`super::noise::estimate`] per pass, camera linear units. Those squares are
//! the bins' own variance (the frames' noise over the bin's length, the encoding, the moment
//! estimate's scatter), so no bin length enters; the median per tenth of a decade keeps the
//! pixels a model does not explain (material edges, tilted lobes) from moving it. Only pixels
//! measured otherwise (no invalid bit but `NORMAL_FILLED`) count.
//!
//! Because the rows do not depend on the rectangle fitted, a tile or a band of the image finds
//! the same noise as the whole fit (the rows outside the tile are accumulated beside it, as the
//! calibration strip is: `fit::pass`), and its flags are the whole fit's, bit for bit. Without
//! enough samples (fewer than `noise::estimate` needs) the bins' noise is
//! [`NoiseModel::NOMINAL`] over the median bin length.

use super::accumulate::PassAccumulator;
use super::noise::{estimate, NoiseModel, NoiseSample};
use super::normal_check::BinNoise;
use super::pass::PassFit;
use super::pixel::{pixel_maps, PassData, PixelAt, PixelContext, PixelMaps, PixelResult, Scratch};
use super::run::FitSettings;
use crate::capture::{CameraNoise, Capture, PixelRect};
use crate::maps::mask;
use crate::tables::normal::NormalTables;
use crate::tables::BinLobes;
use crate::Vec3;
use rayon::prelude::*;

/// Rows the noise sample takes (fewer in an image of fewer rows).
pub const SAMPLE_ROWS: usize = 16;
/// Pixels of the sample fitted at most.
const SAMPLE_PIXELS: usize = 4000;

/// The image rows of the noise sample: [`SAMPLE_ROWS`] rows evenly spread over `height`.
pub fn rows_of(height: usize) -> Vec<usize> {
    let n = SAMPLE_ROWS.min(height);
    (0..n).map(|k| ((2 * k + 1) * height) / (2 * n)).collect()
}

/// The rows a fit of the passes `pass_ids` accumulates for the noise sample: [`rows_of`] where
/// the residual rule applies (two passes at distinct β) or the fit is refined (`s.refine`: the
/// σ's noise, `fit::refine_pass`), the noise is to be measured (no `[camera] noise`) and this
/// is the first rectangle of the image (`first`); else none.
pub(super) fn sample_rows(capture: &Capture, pass_ids: &[usize], first: bool, s: &FitSettings) -> Vec<usize> {
    let two_betas = pass_ids.len() >= 2 && super::run::distinct_betas(capture, pass_ids);
    let refined = s.refine != super::refine_pass::Refine::None;
    match first && capture.noise.is_none() && (two_betas || refined) {
        true => rows_of(capture.camera.height()),
        false => Vec::new(),
    }
}

/// Whether image row `j` of an image `width` wide lies whole inside `tile`.
pub(super) fn row_in(tile: &PixelRect, width: usize, j: usize) -> bool {
    tile.x0 == 0 && tile.width as usize == width && (tile.y0 as usize..(tile.y0 + tile.height) as usize).contains(&j)
}

/// The one-row rectangle of image row `j`.
pub(super) fn row_rect(width: usize, j: usize) -> PixelRect {
    PixelRect {
        x0: 0,
        y0: j as u32,
        width: width as u32,
        height: 1,
    }
}

/// The per-pixel context over the accumulators `accs` (one per pass of `passes`, over the
/// rectangle the pixels' indices refer to): the normals' tables and the laser's normals of that
/// rectangle, and the bins' noise of the residual rule.
pub(super) fn context<'a>(
    passes: &'a [PassFit],
    accs: Vec<&'a PassAccumulator>,
    bin_lobes: &'a [BinLobes],
    (normal_tables, laser_normals): (Option<&'a [NormalTables]>, Option<&'a [[f32; 3]]>),
    s: &'a FitSettings,
    bin_noise: Option<&'a [BinNoise]>,
) -> PixelContext<'a> {
    PixelContext {
        passes: passes
            .iter()
            .zip(accs)
            .zip(bin_lobes)
            .map(|((pf, acc), bl)| PassData {
                tables: &pf.tables,
                acc,
                scale: pf.scale,
                bin_lobes: bl,
            })
            .collect(),
        normal_tables,
        shared_normal_reads: normal_tables.is_some_and(|nt| nt[0].reads_like(&nt[1])),
        laser_normals,
        alphas: &s.tables.alphas,
        estimator: s.estimator,
        refit_iterations: s.refit_iterations,
        bin_noise,
    }
}

/// Every pixel of `tile` from the passes' accumulators, tables and calibration: the bins'
/// model means, then [`pixel_maps`]. `normals`: the §7.2 tables and the laser's normals.
pub(super) fn estimate_pixels(
    passes: &[PassFit],
    normals: (Option<&[NormalTables]>, Option<&[[f32; 3]]>),
    s: &FitSettings,
    tile: &PixelRect,
    height_at: &(dyn Fn(usize, usize) -> f64 + Sync),
    no_laser: &(dyn Fn(usize, usize) -> bool + Sync),
    bin_noise: Option<&[BinNoise]>,
) -> PixelMaps {
    let bin_lobes = lobes(passes, s);
    let accs = passes.iter().map(|p| &p.acc).collect();
    let ctx = context(passes, accs, &bin_lobes, normals, s, bin_noise);
    pixel_maps(&ctx, tile, height_at, no_laser)
}

/// Each pass's lobes averaged over the residual bins (`TableSet::bin_lobes`).
pub(super) fn lobes(passes: &[PassFit], s: &FitSettings) -> Vec<BinLobes> {
    let a = s.tables.near_half_width;
    passes.iter().map(|pf| pf.tables.bin_lobes(a, s.bins)).collect()
}

/// Unit normals per pixel of a rectangle.
type Normals<'a> = &'a [[f32; 3]];
/// A map of unit normals, one per pixel.
type NormalMap = Vec<[f32; 3]>;

/// What [`bin_noise`] reads besides the passes: the capture, the fitted rectangle, the surface
/// height of an image pixel, and the laser's normals over the whole image and over the tile.
pub(super) struct Inputs<'a> {
    pub capture: &'a Capture,
    pub pass_ids: &'a [usize],
    pub tile: PixelRect,
    pub height_at: &'a (dyn Fn(usize, usize) -> f64 + Sync),
    pub laser_normals: Option<(Normals<'a>, Normals<'a>)>,
}

impl<'a> Inputs<'a> {
    /// The inputs of a fit of `tile` (see [`Inputs`]).
    pub fn new(
        capture: &'a Capture,
        pass_ids: &'a [usize],
        tile: PixelRect,
        height_at: &'a (dyn Fn(usize, usize) -> f64 + Sync),
        (full, in_tile): (&'a Option<NormalMap>, &'a Option<NormalMap>),
    ) -> Self {
        Inputs {
            capture,
            pass_ids,
            tile,
            height_at,
            laser_normals: full.as_deref().zip(in_tile.as_deref()),
        }
    }
}

/// Per pass, the noise of its residual bins (module docs): `known` where an earlier rectangle
/// of the image found it; None where the residual rule does not apply (no §7.2 tables).
pub(super) fn bin_noise(
    inp: &Inputs,
    passes: &[PassFit],
    normal_tables: Option<&[NormalTables]>,
    s: &FitSettings,
    known: Option<&Option<Vec<BinNoise>>>,
) -> Option<Vec<BinNoise>> {
    if let Some(known) = known {
        return known.clone();
    }
    let normal_tables = normal_tables?;
    let w = inp.capture.camera.width();
    let rows = rows_of(inp.capture.camera.height());
    let scaled = |n: CameraNoise, k: usize| {
        let l = median_bin_frames(inp, k, &rows, s).max(1.0);
        BinNoise {
            bin: NoiseModel {
                read: n.read / l.sqrt(),
                photon: n.photon / l.sqrt(),
                quant: None,
            },
        }
    };
    let nominal = CameraNoise {
        read: NoiseModel::NOMINAL.read,
        photon: NoiseModel::NOMINAL.photon,
    };
    if let Some(n) = inp.capture.noise {
        return Some((0..passes.len()).map(|k| scaled(n, k)).collect());
    }
    let samples = sample_residuals(inp, passes, normal_tables, s, &rows, w);
    Some(
        samples
            .iter()
            .enumerate()
            .map(|(k, v)| match estimate(v, None) {
                Some(bin) => BinNoise { bin },
                None => scaled(nominal, k),
            })
            .collect(),
    )
}

/// The median over the sample rows' pixels of pass `k`'s bin length in frames.
fn median_bin_frames(inp: &Inputs, k: usize, rows: &[usize], s: &FitSettings) -> f64 {
    let (cam, capture) = (&inp.capture.camera, inp.capture);
    let pass = &capture.passes[inp.pass_ids[k]];
    let w = cam.width();
    let stride = (rows.len() * w).div_ceil(SAMPLE_PIXELS).max(1);
    let per_bin = (2.0 + s.tables.near_half_width) / s.bins as f64;
    let mut l: Vec<f64> = (0..rows.len() * w)
        .step_by(stride)
        .filter_map(|q| {
            let (i, j) = (q % w, rows[q / w]);
            let (u, v) = (i as f64 + 0.5, j as f64 + 0.5);
            let g = crate::registration::register(cam, &capture.rig, pass, u, v, (inp.height_at)(i, j), Vec3::y())?;
            Some(per_bin * g.delta().abs())
        })
        .collect();
    crate::metrics::median(&mut l)
}

/// Per pass, the residual samples of the sample rows' pixels (a pixel counts where it is
/// measured otherwise: no invalid bit but `NORMAL_FILLED`).
fn sample_residuals(
    inp: &Inputs,
    passes: &[PassFit],
    normal_tables: &[NormalTables],
    s: &FitSettings,
    rows: &[usize],
    w: usize,
) -> Vec<Vec<NoiseSample>> {
    let bin_lobes = lobes(passes, s);
    // The sample's bins are kept whatever their noise: any placeholder serves.
    let placeholder = vec![
        BinNoise {
            bin: NoiseModel::NOMINAL
        };
        passes.len()
    ];
    let stride = (rows.len() * w).div_ceil(SAMPLE_PIXELS).max(1);
    let tile = inp.tile;
    let per_row: Vec<Vec<(usize, f64, f64)>> = rows
        .par_iter()
        .enumerate()
        .map(|(r, &j)| {
            // The row's accumulators and laser normals: the tile's where the tile holds the
            // row, else its own (none: not accumulated, no sample).
            let inside = row_in(&tile, w, j);
            let accs: Option<Vec<&PassAccumulator>> = match inside {
                true => Some(passes.iter().map(|p| &p.acc).collect()),
                false => passes.iter().map(|p| p.sample.get(r)?.as_ref()).collect(),
            };
            let Some(accs) = accs else {
                return Vec::new();
            };
            let offset = if inside { (j - tile.y0 as usize) * w } else { 0 };
            let laser: Option<&[[f32; 3]]> = inp.laser_normals.map(|(full, in_tile)| match inside {
                true => in_tile,
                false => &full[j * w..(j + 1) * w],
            });
            let normals = (Some(normal_tables), laser);
            let ctx = context(passes, accs, &bin_lobes, normals, s, Some(&placeholder));
            let (mut scratch, mut out, mut kept) = (Scratch::collecting(), Vec::<PixelResult>::new(), Vec::new());
            for i in (0..w).filter(|q| (r * w + q).is_multiple_of(stride)) {
                let at = PixelAt {
                    p: offset + i,
                    u: i as f64 + 0.5,
                    v: j as f64 + 0.5,
                    y_mm: (inp.height_at)(i, j),
                };
                ctx.pixels(&[at], &mut scratch, &mut out);
                let bins = scratch.take_samples();
                if out[0].flags & mask::INVALID & !mask::NORMAL_FILLED == 0 {
                    kept.extend(bins);
                }
            }
            kept
        })
        .collect();
    let mut samples = vec![Vec::new(); passes.len()];
    for (k, model, sq) in per_row.into_iter().flatten() {
        samples[k].push(NoiseSample {
            model,
            scaled_square: sq,
        });
    }
    samples
}
