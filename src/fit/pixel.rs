//! Everything a pixel needs once the frames have gone by (paper §6.2–6.3, §7.2, §7.3): each
//! pass's estimate (a clipped pass's by the censored fit, [`super::censored`]), their combination, the two-pass normal blended with the laser's, the refit
//! with the diffuse lobe of that normal, and the residual of the final estimates.
//!
//! Every step reads only the pixel's own accumulators and the tables, so one function does them
//! all for a few neighbouring pixels (their passes' fits taken together: [`fit_many`]) and the
//! fit writes its maps directly: no per-pass estimate maps, no intermediate material or normal
//! maps are held (issue 6: on the machines measured, fresh memory costs more than the
//! arithmetic; `docs/scale.md`). A pixel's results depend on that pixel alone, whichever
//! neighbours it is taken with: a tile's maps are the full fit's, bit for bit.

use super::accumulate::{PassAccumulator, PixelStatus, PixelSums};
use super::censored::{fit_censored, CensoredInput};
use super::flat::{fit_many, EstimatorSettings, FitInput, Observation, PixelFit, StoredFit, LANES};
use super::normal_check::{self, normal_filled_only_if_measured, BinNoise};
use super::surface::{blend_normal, specular_weight};
use crate::capture::PixelRect;
use crate::filled::filled;
use crate::maps::{mask, MaterialMaps};
use crate::tables::normal::{solve_normal, NormalTables};
use crate::tables::{BinLobes, PixelTable, TableSet};
use crate::Vec3;
use rayon::prelude::*;

/// One pass after its frames: its tables, accumulators, calibration scale and residual model.
pub struct PassData<'a> {
    /// The pass's anchor tables (§6.1).
    pub tables: &'a TableSet,
    /// The pass's accumulated integrals.
    pub acc: &'a PassAccumulator,
    /// Calibration scale k per channel (§6.2): camera linear units per unit of reflectance.
    pub scale: [f64; 3],
    /// The tables' mean lobes over the residual's τ bins.
    pub bin_lobes: &'a BinLobes,
}

/// What the per-pixel work needs besides the pixel.
pub struct PixelContext<'a> {
    /// Every pass of the fit, in the capture's order.
    pub passes: Vec<PassData<'a>>,
    /// The §7.2 tables of passes 0 and 1 (None: no two passes at distinct β).
    pub normal_tables: Option<&'a [NormalTables]>,
    /// Whether those tables read at the same places (`NormalTables::reads_like`).
    pub shared_normal_reads: bool,
    /// Normals from the laser's displacement, per pixel of the tile.
    pub laser_normals: Option<&'a [[f32; 3]]>,
    /// The tables' roughness values α, ascending.
    pub alphas: &'a [f64],
    /// Settings of the per-pixel estimator.
    pub estimator: EstimatorSettings,
    /// Refits with the diffuse lobe of the pixel's normal (§7.3); none when the fit has no normals.
    pub refit_iterations: usize,
    /// Per pass, the noise of its residual bins (`normal_check`'s residual rule; None: no rule).
    pub bin_noise: Option<&'a [BinNoise]>,
}

/// The maps' values at one pixel.
#[derive(Clone, Copy, Debug, Default)]
pub struct PixelResult {
    /// Diffuse albedo ρ_d (linear RGB).
    pub rho_d: [f32; 3],
    /// Specular albedo ρ_s (linear RGB).
    pub rho_s: [f32; 3],
    /// Ward roughness α after the §7.3 refit.
    pub alpha: f32,
    /// Ward roughness α before the refit.
    pub alpha_before_refit: f32,
    /// None when the fit has no normals (one pass and no laser).
    pub normal: Option<[f32; 3]>,
    /// RMS of trace − model over the analysis window, unit-irradiance reflectance units.
    pub residual: f32,
    /// Mask bits (without `NO_LASER`, which the caller knows).
    pub flags: u32,
}

/// A pixel to fit: its index in the tile and its image point (u, v), on a surface at height
/// `y_mm`.
#[derive(Clone, Copy, Debug)]
pub struct PixelAt {
    /// Index of the pixel in the tile (row-major).
    pub p: usize,
    /// Image point u (column), continuous pixel coordinates.
    pub u: f64,
    /// Image point v (row), continuous pixel coordinates.
    pub v: f64,
    /// Height of the surface point above the xz plane, mm.
    pub y_mm: f64,
}

/// Working space reused from pixel to pixel (entries per pixel and pass: pixel-major).
#[derive(Default)]
pub struct Scratch<'a> {
    tables: Vec<PixelTable<'a>>,
    observations: Vec<Observation>,
    statuses: Vec<PixelStatus>,
    fits: Vec<StoredFit>,
    results: Vec<Option<PixelFit>>,
    /// Per pixel: the passes combined and the normal.
    combined: Vec<(Combined, Option<[f32; 3]>)>,
    /// A pass's binned trace and the model's bin means (the residual's).
    bins: ResidualBins,
}

/// The residual's working space: one entry per bin.
#[derive(Default)]
struct ResidualBins {
    /// The pass's bin means, r, g, b per bin.
    observed: Vec<f32>,
    /// The model's: the diffuse lobe's and the specular lobe's, per bin.
    diffuse: Vec<f64>,
    specular: Vec<f64>,
    /// The change of the specular bins with the pixel's normal (`NormalTables::bin_shift`).
    shift: Vec<f64>,
    /// With [`Scratch::collecting`]: (pass, model, e² ν′) per bin value, camera linear units.
    samples: Option<Vec<(usize, f64, f64)>>,
}

/// The passes' estimates averaged (ρ_s and α over the passes that found a lobe), with their
/// flags ORed (diffuse-only only if all say so).
#[derive(Clone, Copy)]
struct Combined {
    rho_d: [f32; 3],
    rho_s: [f32; 3],
    alpha: f32,
    flags: u32,
}

/// A pass's table at pixel `a`, its observation (read once: the refit fits the same one) and
/// what the pass saw there.
fn read_pass<'a>(pd: &PassData<'a>, a: &PixelAt) -> (PixelTable<'a>, Observation, PixelStatus) {
    let st = pd.acc.status(a.p);
    let obs = if st.surface {
        observation(&pd.acc.sums(a.p), &pd.scale)
    } else {
        Observation {
            near: [0.0; 3],
            m: [[0.0; 3]; 3],
        }
    };
    (pd.tables.pixel(a.u, a.v, a.y_mm), obs, st)
}

/// A pass's first fit as stored, with the status's mask bits (no fit: no surface).
fn stored_fit(f: &Option<PixelFit>, st: &PixelStatus) -> StoredFit {
    match f {
        Some(f) => {
            let mut f: StoredFit = (*f).into();
            if st.clipped {
                f.flags |= mask::CLIPPED;
            }
            if st.outside_pass {
                f.flags |= mask::OUTSIDE_PASS;
            }
            f
        }
        None => StoredFit {
            flags: mask::NO_SURFACE,
            alpha_index: f32::NAN,
            mu: f32::NAN,
            ..Default::default()
        },
    }
}

/// A refit as stored, keeping the first fit's clipped / outside / no-surface bits.
fn refitted(fit: &StoredFit, new: &PixelFit) -> StoredFit {
    let keep = fit.flags & (mask::CLIPPED | mask::OUTSIDE_PASS | mask::NO_SURFACE);
    let mut new: StoredFit = (*new).into();
    new.flags |= keep;
    new
}

fn combine(fits: &[StoredFit]) -> Combined {
    let (mut f, mut n_spec) = (0u32, 0usize);
    let (mut rho_d, mut rho_s, mut alpha) = ([0.0f64; 3], [0.0f64; 3], 0.0f64);
    for fit in fits {
        f |= fit.flags & !mask::NO_SPECULAR;
        for c in 0..3 {
            rho_d[c] += fit.rho_d[c] as f64;
        }
        if fit.flags & mask::NO_SPECULAR == 0 {
            n_spec += 1;
            for c in 0..3 {
                rho_s[c] += fit.rho_s[c] as f64;
            }
            alpha += fit.alpha as f64;
        }
    }
    if n_spec == 0 {
        f |= mask::NO_SPECULAR;
    }
    // Without a lobe in any pass ρ_s and α stay 0.
    let (n, per) = (fits.len() as f64, n_spec.max(1) as f64);
    Combined {
        rho_d: rho_d.map(|v| (v / n) as f32),
        rho_s: rho_s.map(|v| (v / per) as f32),
        alpha: (alpha / per) as f32,
        flags: f,
    }
}

/// The calibrated observation of a pixel (unit-irradiance units).
pub fn observation(sums: &PixelSums, scale: &[f64; 3]) -> Observation {
    Observation {
        near: [0, 1, 2].map(|c| sums.near[c] / scale[c]),
        m: [0, 1, 2].map(|m| [0, 1, 2].map(|c| sums.m[m][c] / scale[c])),
    }
}

impl<'a> PixelContext<'a> {
    /// Whether the fit has normals (and so a refit).
    pub fn has_normals(&self) -> bool {
        self.normal_tables.is_some() || self.laser_normals.is_some()
    }

    /// How many pixels [`PixelContext::pixels`] takes at once: as many as fill the lanes of
    /// [`fit_many`] with their passes' fits.
    pub fn chunk_len(&self) -> usize {
        (LANES / self.passes.len().max(1)).max(1)
    }

    /// The maps' values at pixels `at` into `out`, one per pixel. Any number of pixels; their
    /// fits are fastest when `at` holds [`PixelContext::chunk_len`] neighbours (one group of
    /// [`fit_many`]'s lanes).
    pub fn pixels(&self, at: &[PixelAt], scratch: &mut Scratch<'a>, out: &mut Vec<PixelResult>) {
        let Scratch {
            tables,
            observations,
            statuses,
            fits,
            results,
            combined,
            bins,
        } = scratch;
        let np = self.passes.len();
        tables.clear();
        observations.clear();
        fits.clear();
        statuses.clear();
        combined.clear();
        out.clear();
        // §6.2–6.3: each pass on its own.
        for a in at {
            for pd in &self.passes {
                let (table, obs, st) = read_pass(pd, a);
                tables.push(table);
                observations.push(obs);
                statuses.push(st);
            }
        }
        // Every pass of every pixel, taken together (`fit_many`).
        let input = |k: usize| {
            statuses[k].surface.then(|| FitInput {
                obs: &observations[k],
                table: &tables[k],
                diffuse: tables[k].diffuse,
                start_alpha_index: None,
            })
        };
        fit_many(tables.len(), input, self.alphas, &self.estimator, results);
        self.censor(at, tables, observations, statuses, results);
        fits.extend(results.iter().zip(statuses.iter()).map(|(f, st)| stored_fit(f, st)));
        for (q, a) in at.iter().enumerate() {
            let pf = &fits[q * np..(q + 1) * np];
            let m = combine(pf);
            out.push(PixelResult {
                alpha_before_refit: m.alpha,
                ..Default::default()
            });
            let (normal, filled) = self.normal(a.p, a.u, a.v, pf, &m).unzip();
            let m = Combined {
                flags: m.flags | filled.unwrap_or(0),
                ..m
            };
            combined.push((m, normal));
        }
        // §7.3: refit with the diffuse lobe of the pixel's normal, starting from the first fit.
        let refits = if self.has_normals() { self.refit_iterations } else { 0 };
        for _ in 0..refits {
            self.refit(at, tables, observations, fits, combined, results);
        }
        for ((q, a), o) in at.iter().enumerate().zip(out.iter_mut()) {
            let range = q * np..(q + 1) * np;
            let (m, normal) = &combined[q];
            let (sum, count, beyond) = self.residual_sum(a, *normal, &fits[range.clone()], &tables[range], bins);
            let residual = if count == 0 { 0.0 } else { (sum / count as f64) as f32 };
            // §7.2: a pass's residual beyond the noise leaves the two passes' normal undetermined.
            let beyond = beyond && self.normal_tables.is_some();
            *o = PixelResult {
                rho_d: m.rho_d,
                rho_s: m.rho_s,
                alpha: m.alpha,
                alpha_before_refit: o.alpha_before_refit,
                normal: match beyond {
                    true => normal.map(|_| normal_check::fill(self.laser_normals.map(|l| l[a.p]))),
                    false => *normal,
                },
                residual,
                flags: normal_filled_only_if_measured(m.flags | if beyond { mask::NORMAL_FILLED } else { 0 }),
            };
        }
    }

    /// §7.3, one iteration: every fit again with the diffuse lobe of its pixel's normal,
    /// starting from its last α; then each pixel's combination and normal again.
    fn refit(
        &self,
        at: &[PixelAt],
        tables: &[PixelTable<'a>],
        observations: &[Observation],
        fits: &mut [StoredFit],
        combined: &mut [(Combined, Option<[f32; 3]>)],
        results: &mut Vec<Option<PixelFit>>,
    ) {
        let np = self.passes.len();
        let normal_at = |q: usize| combined[q].1.map(|n| Vec3::new(n[0] as f64, n[1] as f64, n[2] as f64));
        // Censored fits are not refitted (their moments are the flanks'); tilted lobes: `tables::tilt`.
        let refitted_pass = |k: usize| fits[k].flags & (mask::NO_SURFACE | mask::CENSORED) == 0;
        let tilted: Vec<Option<PixelTable<'a>>> = (0..tables.len())
            .map(|k| {
                let (n, nt) = (normal_at(k / np)?, self.normal_tables?.get(k % np)?);
                refitted_pass(k).then(|| tables[k].tilted(nt.tilt_shape(at[k / np].u, at[k / np].v, &n)))
            })
            .collect();
        let input = |k: usize| {
            let nv = normal_at(k / np)?;
            refitted_pass(k).then(|| FitInput {
                obs: &observations[k],
                table: tilted[k].as_ref().unwrap_or(&tables[k]),
                diffuse: tables[k].diffuse_for_normal(&nv),
                start_alpha_index: Some(fits[k].alpha_index as f64),
            })
        };
        fit_many(tables.len(), input, self.alphas, &self.estimator, results);
        for (fit, new) in fits.iter_mut().zip(results.iter()) {
            if let Some(new) = new {
                *fit = refitted(fit, new);
            }
        }
        for (q, a) in at.iter().enumerate() {
            let (m, normal) = &mut combined[q];
            if let Some(n) = normal {
                let pf = &fits[q * np..(q + 1) * np];
                *m = combine(pf);
                if let Some((new, filled)) = self.normal(a.p, a.u, a.v, pf, m) {
                    (*n, m.flags) = (new, m.flags | filled);
                }
            }
        }
    }

    /// The clipped passes of the pixels `at` fitted again by the censored fit
    /// ([`super::censored`]); where the flanks determine the lobe, its fit replaces the moments'
    /// and the pass no longer counts as clipped.
    fn censor(
        &self,
        at: &[PixelAt],
        tables: &[PixelTable<'a>],
        observations: &[Observation],
        statuses: &mut [PixelStatus],
        results: &mut [Option<PixelFit>],
    ) {
        let np = self.passes.len();
        for (k, st) in statuses.iter_mut().enumerate() {
            if !(st.surface && st.clipped) || st.outside_pass {
                continue;
            }
            let pd = &self.passes[k % np];
            let Some(run) = pd.acc.clip_run(at[k / np].p) else {
                continue;
            };
            let input = CensoredInput {
                obs: &observations[k],
                table: &tables[k],
                set: pd.tables,
                run,
                frame_count: pd.acc.frame_count(),
                scale: pd.scale,
                clip: pd.acc.clip as f64,
                near_half_width: pd.acc.near_half_width as f64,
            };
            if let Ok(fit) = censored_trace::counted(fit_censored(&input, self.alphas, &self.estimator)) {
                results[k] = Some(fit);
                st.clipped = false;
            }
        }
    }

    /// The residual of a pixel's final estimates summed over the passes that see the surface
    /// (`fits`, `tables`: the pixel's, one per pass; the model's lobe that of `normal`), how
    /// many those are, and whether one's residual is beyond the noise
    /// (`normal_check::residual_beyond_noise`).
    fn residual_sum(
        &self,
        a: &PixelAt,
        normal: Option<[f32; 3]>,
        fits: &[StoredFit],
        tables: &[PixelTable],
        bins: &mut ResidualBins,
    ) -> (f64, usize, bool) {
        let (mut sum, mut count, mut beyond) = (0.0, 0, false);
        let n = normal.map(|n| Vec3::new(n[0] as f64, n[1] as f64, n[2] as f64));
        for (i, ((fit, table), pd)) in fits.iter().zip(tables).zip(&self.passes).enumerate() {
            if fit.flags & mask::NO_SURFACE == 0 {
                // The model's lobe for the pixel's normal, as the refit fitted it (`tables::tilt`).
                let tilt = (self.normal_tables.and_then(|nt| nt.get(i)).zip(n)).filter(|_| fit.alpha_index.is_finite());
                if let Some((nt, n)) = tilt {
                    bins.shift.resize(pd.acc.bin_count, 0.0);
                    let a_near = pd.acc.near_half_width as f64;
                    nt.bin_shift(a.u, a.v, &n, fit.alpha as f64, a_near, &mut bins.shift);
                }
                let noise = self.bin_noise.map(|b| (i, b[i]));
                beyond |= tilt.is_some_and(|(nt, n)| normal_check::beyond_tilt_model(nt.delta_rad, &n, fit));
                let (r, chi2, nv) = residual(pd, a.p, &table.corners, fit, tilt.is_some(), noise, bins);
                beyond |= noise.is_some() && normal_check::residual_beyond_noise(chi2, nv, fit);
                sum += r;
                count += 1;
            }
        }
        (sum, count, beyond)
    }

    /// §7.2: the normal from the two passes' lobe means (when both have one), blended with the
    /// laser's (§7.1), and `mask::NORMAL_FILLED` where the passes do not determine it (filled
    /// from the laser's: `normal_check`); None when the fit has no normals.
    fn normal(&self, p: usize, u: f64, v: f64, fits: &[StoredFit], m: &Combined) -> Option<([f32; 3], u32)> {
        if !self.has_normals() {
            return None;
        }
        let laser = self.laser_normals.map(|l| l[p]);
        let spec = self.spec_normal(u, v, fits, m);
        let weight = specular_weight(m.rho_s.iter().map(|&v| v as f64).sum::<f64>() / 3.0, m.alpha as f64);
        let undetermined = self.normal_tables.is_some()
            && (normal_check::unsolved(spec.is_some(), weight) || normal_check::passes_disagree(fits, self.alphas));
        Some(match undetermined {
            true => (normal_check::fill(laser), mask::NORMAL_FILLED),
            false => (blend_normal(m.rho_s, m.alpha, spec, laser), 0),
        })
    }

    /// §7.2's two-pass specular normal, None where the tables or a pass's lobe mean are missing
    /// or the system is ill-conditioned or unsolvable.
    fn spec_normal(&self, u: f64, v: f64, fits: &[StoredFit], m: &Combined) -> Option<[f32; 3]> {
        self.normal_tables.and_then(|nt| {
            let (a, b) = (&fits[0], &fits[1]);
            if !(a.mu.is_finite() && b.mu.is_finite()) || m.alpha <= 0.0 {
                return None;
            }
            let alpha = m.alpha as f64;
            // Both passes' tables share their grid and α entries: where to read is found once.
            let wts = nt[0].weights(u, v, alpha);
            let second = if self.shared_normal_reads {
                nt[1].model_with(&wts)
            } else {
                nt[1].model(u, v, alpha)
            };
            let models = [nt[0].model_with(&wts), second];
            if !normal_check::well_conditioned(&models) {
                return None;
            }
            solve_normal([a.mu as f64, b.mu as f64], models).map(|n| [n.x as f32, n.y as f32, n.z as f32])
        })
    }
}

/// RMS over the stored bins of (binned trace − binned model), unit-irradiance units. The bins
/// are exact means over fixed intervals of τ (`accumulate`), the model's means over the same
/// intervals from the tables ([`BinLobes`]; `shifted`: plus `bins.shift`, the tilted lobe's).
/// Also Σ e² / σ²_bin, camera linear units, with `noise` (pass, its bins'), and the bin values.
fn residual(
    pd: &PassData,
    p: usize,
    corners: &crate::tables::Corners,
    fit: &StoredFit,
    shifted: bool,
    noise: Option<(usize, BinNoise)>,
    bins: &mut ResidualBins,
) -> (f64, f64, usize) {
    let k = pd.acc.bin_count;
    // Sized once (filled entirely below): no arrays of the largest bin count to clear per pixel.
    bins.observed.resize(3 * k, 0.0);
    bins.diffuse.resize(k, 0.0);
    bins.specular.resize(k, 0.0);
    let covered = pd.acc.bin_means_into(p, &mut bins.observed);
    pd.bin_lobes
        .means_into(corners, fit.alpha_index as f64, &mut bins.diffuse, &mut bins.specular);
    if shifted {
        for (o, d) in bins.specular.iter_mut().zip(&bins.shift) {
            *o += d;
        }
    }
    let (mut sum, mut m, mut chi2) = (0.0, 0usize, 0.0);
    let first_sample = bins.samples.as_ref().map_or(0, |v| v.len());
    let model_means = bins.diffuse.iter().zip(&bins.specular);
    let trace = samples::trace_scales(fit, &pd.scale);
    for (q, (o, (&d, &sp))) in bins.observed.chunks_exact(3).zip(model_means).enumerate() {
        if (covered >> q) & 1 == 0 {
            continue;
        }
        for c in 0..3 {
            let model = fit.rho_d[c] as f64 * d + fit.rho_s[c] as f64 * sp;
            let e = o[c] as f64 / pd.scale[c] - model;
            sum += e * e;
            m += 1;
            chi2 += samples::weighed_square(noise, trace[c], model, e, pd.scale[c], &mut bins.samples);
        }
    }
    samples::scale_samples(bins, first_sample, m, fit);
    (if m == 0 { 0.0 } else { (sum / m as f64).sqrt() }, chi2, m)
}

/// The per-pixel maps of a tile, as [`pixel_maps`] fills them.
pub struct PixelMaps {
    /// ρ_d, ρ_s, α.
    pub material: MaterialMaps,
    /// α before the §7.3 refit.
    pub alpha_before_refit: Vec<f32>,
    /// The residual of the fit.
    pub residual: Vec<f32>,
    /// Mask bits (`maps::mask`).
    pub flags: Vec<u32>,
    /// Unit normals, where the capture gives them.
    pub normals: Option<Vec<[f32; 3]>>,
}

/// Every pixel's estimates, normal, refit and residual (`PixelContext::pixels`, a few
/// neighbours at a time), written straight into the maps, a row at a time. `no_laser(i, j)`:
/// the laser was not found at image pixel (i, j).
pub fn pixel_maps(
    ctx: &PixelContext,
    tile: &PixelRect,
    height_at: &(dyn Fn(usize, usize) -> f64 + Sync),
    no_laser: &(dyn Fn(usize, usize) -> bool + Sync),
) -> PixelMaps {
    let n_tile = tile.len();
    let (tw, th) = (tile.width as usize, tile.height as usize);
    let mut material = MaterialMaps::new(tw, th);
    let mut alpha_before_refit = filled(n_tile, 0f32);
    let mut residual = filled(n_tile, 0f32);
    let mut flags = filled(n_tile, 0u32);
    let mut normals: Option<Vec<[f32; 3]>> = ctx.has_normals().then(|| filled(n_tile, [0.0; 3]));
    let mut normal_rows: Vec<Option<&mut [[f32; 3]]>> = match normals.as_mut() {
        Some(n) => n.chunks_mut(tw).map(Some).collect(),
        None => (0..th).map(|_| None).collect(),
    };
    material
        .rho_d
        .par_chunks_mut(tw)
        .zip(material.rho_s.par_chunks_mut(tw))
        .zip(material.alpha.par_chunks_mut(tw))
        .zip(alpha_before_refit.par_chunks_mut(tw))
        .zip(residual.par_chunks_mut(tw))
        .zip(flags.par_chunks_mut(tw))
        .zip(normal_rows.par_iter_mut())
        .enumerate()
        .for_each(|(r, ((((((rho_d, rho_s), alpha), alpha0), res), flag), nrow))| {
            let mut scratch = Scratch::default();
            let (mut at, mut out) = (Vec::new(), Vec::new());
            for c0 in (0..tw).step_by(ctx.chunk_len()) {
                at.clear();
                for c in c0..(c0 + ctx.chunk_len()).min(tw) {
                    let p = r * tw + c;
                    let (i, j) = tile.pixel(p);
                    at.push(PixelAt {
                        p,
                        u: i as f64 + 0.5,
                        v: j as f64 + 0.5,
                        y_mm: height_at(i, j),
                    });
                }
                ctx.pixels(&at, &mut scratch, &mut out);
                for (c, (a, out)) in (c0..).zip(at.iter().zip(&out)) {
                    let (i, j) = tile.pixel(a.p);
                    rho_d[c] = out.rho_d;
                    rho_s[c] = out.rho_s;
                    alpha[c] = out.alpha;
                    alpha0[c] = out.alpha_before_refit;
                    res[c] = out.residual;
                    flag[c] = out.flags | if no_laser(i, j) { mask::NO_LASER } else { 0 };
                    if let (Some(row), Some(n)) = (nrow.as_mut(), out.normal) {
                        row[c] = n;
                    }
                }
            }
        });
    drop(normal_rows);
    censored_trace::print();
    PixelMaps {
        material,
        alpha_before_refit,
        residual,
        flags,
        normals,
    }
}

mod censored_trace;
mod samples;
#[cfg(test)]
mod tests;
