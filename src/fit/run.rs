//! Fitting a whole capture (paper §4.2, §6, §7, §8): laser displacement → per-pass registration,
//! tables, one streaming pass over the frames and calibration → per pixel (`pixel`): the passes'
//! estimates, normals from two passes blended with the laser's, refit with the normals,
//! residual → translucency → maps.
//!
//! Frames are decoded once per pass, plus once more for the first pass when the capture has a
//! laser: the laser crosses a point after its specular and diffuse peaks (§4.2, Fig. 4), so the
//! registration that the windows t_m ± Δ need is only known after the pass; the first look at the
//! frames only reads each pixel's short laser window (and skips frames no window needs). Nor
//! is a frame decoded further down than the last row with a window it falls in (a baseline
//! JPEG's top rows alone, `capture::jpeg_rows`): in a sweep the rows below see the tube later.
//!
//! Memory is bounded by a few hundred bytes per pixel (the accumulators of `accumulate`, the
//! maps) plus one batch of decoded frames; it does not grow with the number of frames. A tile
//! (`FitSettings::tile`) fits only the pixels of a rectangle, with every input that depends on
//! other pixels (the laser's displacement and its normals, the table heights, the calibration
//! strip) computed exactly as for the whole image, so tiles put together equal the whole fit bit
//! for bit.

use super::accumulate::{PassAccumulator, Timing};
use super::flat::EstimatorSettings;
use super::laser::{fill_missing, point_from_laser, LaserScan};
use super::pixel::{PassData, PixelAt, PixelContext, Scratch};
use super::stream::{stream_frames, StreamTimes};
use super::surface::normals_from_displacement;
use super::trace::trace_time;
use crate::capture::frames::{read_linear, LinearFrame};
use crate::capture::raw::Linearizer;
use crate::capture::{Capture, Pass, PixelRect, Sweep};
use crate::filled::filled;
use crate::maps::{mask, Maps, MaterialMaps};
use crate::registration::register_point_near;
use crate::tables::normal::NormalTables;
use crate::tables::{BinLobes, TableSet, TableSettings};
use crate::{LlsError, Result, Vec3};
use rayon::prelude::*;
use std::time::Instant;

/// Settings of `lls fit`.
#[derive(Clone, Debug)]
pub struct FitSettings {
    pub tables: TableSettings,
    pub estimator: EstimatorSettings,
    /// Bins of the stored coarse trace (residual).
    pub bins: usize,
    /// Frames accumulated together (a decoded frame held each, and two per core that decoding runs ahead into).
    pub batch: usize,
    /// Fit only this pass (index into the manifest's passes); None: all passes.
    pub pass: Option<usize>,
    /// Refit iterations with the recovered normals (§7.3); 0 disables the refit.
    pub refit_iterations: usize,
    /// Normal perturbation δ of the §7.2 tables, degrees.
    pub normal_delta_deg: f64,
    /// Fit only this rectangle of the image (`lls fit --tile`); None: the whole image.
    pub tile: Option<PixelRect>,
}

impl Default for FitSettings {
    fn default() -> Self {
        Self {
            tables: TableSettings::default(),
            estimator: EstimatorSettings::default(),
            bins: 12,
            batch: 16,
            pass: None,
            refit_iterations: 1,
            normal_delta_deg: 5.0,
            tile: None,
        }
    }
}

/// What happened during a fit, for the user and `fit.toml`.
#[derive(Clone, Debug, serde::Serialize)]
pub struct FitReport {
    /// Names of the passes fitted.
    pub passes: Vec<String>,
    /// Frames per pass.
    pub frames: Vec<usize>,
    /// Calibration scale k per channel of the first pass: camera linear units per unit of the
    /// table's D (§6.2).
    pub scale: [f64; 3],
    pub strip_pixels: usize,
    pub valid_pixels: usize,
    pub total_pixels: usize,
    /// The rectangle fitted `[x0, y0, width, height]` when a tile.
    pub tile: Option<[u32; 4]>,
    /// Pixels with each mask bit set.
    pub mask_counts: std::collections::BTreeMap<String, usize>,
    pub laser: bool,
    pub normals: String,
    pub refit_iterations: usize,
    /// Wall-clock seconds per stage: the laser's look at the first pass, tables, decoding the
    /// frames, accumulating them, per-pixel estimates (normals, refit, residual included).
    pub seconds_laser: f64,
    pub seconds_tables: f64,
    /// Registration of every pixel and the accumulators' set-up.
    pub seconds_setup: f64,
    /// Waiting for decoded frames (the decoders run ahead, also while frames are accumulated).
    pub seconds_decode: f64,
    /// Accumulating the frames (with the decoders working alongside).
    pub seconds_accumulate: f64,
    pub seconds_fit: f64,
    /// Writing the maps folder (set by the command line after the fit).
    pub seconds_write: f64,
    /// Frames decoded in all (each pass once, plus the laser's look).
    pub frames_decoded: usize,
    /// Rows of those frames decoded (a frame is decoded only as far down as a window needs it,
    /// where its format allows).
    pub frame_rows_decoded: usize,
    /// Peak resident memory of the process, MB (None where the OS does not say).
    pub peak_rss_mb: Option<f64>,
    /// CPU seconds of the whole process (user, system) and its minor page faults, maps written
    /// included (set by the command line; None where the OS does not say). On a virtual machine
    /// whose host backs memory lazily, the system seconds are mostly first touches of fresh
    /// memory (`docs/scale.md`).
    pub cpu_seconds_user: Option<f64>,
    pub cpu_seconds_system: Option<f64>,
    pub minor_page_faults: Option<u64>,
}

/// The maps and the report.
pub struct FitOutput {
    pub maps: Maps,
    pub report: FitReport,
    /// The roughness map before the refit (equal to the maps' when there was none).
    pub alpha_before_refit: Vec<f32>,
}

/// One pass after its frames: accumulators, tables and calibration.
struct PassFit {
    tables: TableSet,
    acc: PassAccumulator,
    scale: [f64; 3],
    strip_pixels: usize,
}

/// Peak resident set size of this process in MB (Linux `VmHWM`).
pub fn peak_rss_mb() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

/// Fits `capture`. `progress(done, total)` is called as frames are decoded.
pub fn fit_capture(capture: &Capture, s: &FitSettings, progress: &(dyn Fn(u64, u64) + Sync)) -> Result<FitOutput> {
    let pass_ids: Vec<usize> = match s.pass {
        Some(p) if p < capture.passes.len() => vec![p],
        Some(p) => {
            return Err(LlsError::setting(
                "pass",
                format!(
                    "the capture has {} pass(es); index {p} does not exist",
                    capture.passes.len()
                ),
            ))
        }
        None => (0..capture.passes.len()).collect(),
    };
    // Every frame's header (and every file the fit reads) before any work or allocation.
    crate::capture::check_frames(capture, &pass_ids)?;
    if let Some(t) = &capture.translucency {
        for (field, path) in [
            ("translucency.backlit", &t.backlit),
            ("translucency.lightbox", &t.lightbox),
        ] {
            crate::capture::frame_check::check_input_file(&manifest_path(capture), field, path)?;
        }
    }
    let cam = &capture.camera;
    let (w, h) = (cam.width(), cam.height());
    let full = PixelRect::full(w, h);
    let tile = s.tile.unwrap_or(full);
    if !full.contains_rect(&tile) || tile.is_empty() {
        return Err(LlsError::setting(
            "tile",
            format!(
                "{},{},{},{} does not lie inside the {w}×{h} image",
                tile.x0, tile.y0, tile.width, tile.height
            ),
        ));
    }
    let n_tile = tile.len();
    let total_frames: u64 = pass_ids
        .iter()
        .map(|&p| capture.passes[p].frame_count() as u64)
        .sum::<u64>()
        + if capture.laser.is_some() {
            capture.passes[pass_ids[0]].frame_count() as u64
        } else {
            0
        };
    let done = std::sync::atomic::AtomicU64::new(0);
    let tick = || {
        progress(
            done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1,
            total_frames,
        )
    };
    let lin = Linearizer::new(&capture.response);
    let mut times = StreamTimes::default();

    // §7.1: the surface height of every pixel of the image, from the laser (or the plane y = 0).
    let t0 = Instant::now();
    let mut laser_ok: Option<Vec<bool>> = None;
    let displacement_full: Option<Vec<f32>> = match &capture.laser {
        Some(spec) => {
            let pass = &capture.passes[pass_ids[0]];
            let mut scan = LaserScan::new(cam, &capture.rig, pass, spec);
            let rows = scan.rows_needed(pass.frame_count());
            stream_frames(
                pass,
                (w, h),
                &capture.response,
                s.batch,
                &|f| rows[f],
                &tick,
                &mut times,
                |frames| {
                    for &(f, fr) in frames {
                        scan.add_frame(f, fr, &lin)
                    }
                },
            )?;
            let results: Vec<Option<f32>> = (0..w * h)
                .into_par_iter()
                .map(|k| {
                    let (u, v) = ((k % w) as f64 + 0.5, (k / w) as f64 + 0.5);
                    let p = scan
                        .peak(k)
                        .and_then(|t| point_from_laser(cam, &capture.rig, pass, u, v, t))?;
                    (p.y > -1.0 - 1e-6 && p.y < spec.max_relief_mm + 1e-6).then_some(p.y as f32)
                })
                .collect();
            drop(scan);
            let ok: Vec<bool> = results.iter().map(|r| r.is_some()).collect();
            let mut disp: Vec<f32> = results.iter().map(|r| r.unwrap_or(0.0)).collect();
            fill_missing(&mut disp, &ok, w, h, 3);
            laser_ok = Some(ok);
            Some(disp)
        }
        None => None,
    };
    let seconds_laser = t0.elapsed().as_secs_f64();
    let height_at = |i: usize, j: usize| displacement_full.as_ref().map_or(0.0, |d| d[j * w + i] as f64);
    // Tables at the lowest and highest surface of the whole image (one level when flat).
    let table_heights: Vec<f64> = match &displacement_full {
        None => vec![0.0],
        Some(d) => {
            let (lo, hi) = d
                .iter()
                .enumerate()
                .filter(|&(k, _)| {
                    cam.point_on_plane((k % w) as f64 + 0.5, (k / w) as f64 + 0.5, d[k] as f64)
                        .is_some()
                })
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), (_, &y)| {
                    (a.min(y as f64), b.max(y as f64))
                });
            if !lo.is_finite() {
                vec![0.0]
            } else if hi - lo < 0.05 {
                vec![lo]
            } else {
                vec![lo, hi]
            }
        }
    };
    let table_height = 0.5 * (table_heights[0] + table_heights[table_heights.len() - 1]);

    let mut seconds_tables = 0.0;
    let mut seconds_fit = 0.0;
    let mut passes = Vec::new();
    // The accumulators' running fields: one buffer, reused by each pass.
    let mut spare = Vec::new();
    for &pi in &pass_ids {
        let (pf, tt, te) = fit_pass(
            capture,
            &capture.passes[pi],
            &tile,
            &height_at,
            &table_heights,
            s,
            &lin,
            &tick,
            &mut times,
            &mut spare,
        )?;
        seconds_tables += tt;
        seconds_fit += te;
        passes.push(pf);
    }
    // Freed before the maps are allocated, which then reuse its pages.
    drop(spare);

    let t3 = Instant::now();
    // §7.2 needs two passes at distinct β; §7.1's normals come from the laser's displacement.
    let laser_normals = displacement_full
        .as_ref()
        .map(|d| crop(&normals_from_displacement(cam, d, 1.2), &tile, w));
    let displacement: Option<Vec<f32>> = displacement_full.as_ref().map(|d| crop(d, &tile, w));
    let mut seconds_normal_tables = 0.0;
    let normal_tables: Option<Vec<NormalTables>> = if passes.len() >= 2 && distinct_betas(capture, &pass_ids) {
        let t = Instant::now();
        let nt: Option<Vec<_>> = pass_ids
            .par_iter()
            .map(|&pi| NormalTables::render(cam, &capture.rig, &capture.passes[pi], table_height, s.normal_delta_deg))
            .collect();
        seconds_normal_tables = t.elapsed().as_secs_f64();
        trace_time("normal tables", &t);
        nt
    } else {
        None
    };
    let a = s.tables.near_half_width;
    let bin_lobes: Vec<BinLobes> = passes.iter().map(|pf| pf.tables.bin_lobes(a, s.bins)).collect();
    let ctx = PixelContext {
        passes: passes
            .iter()
            .zip(&bin_lobes)
            .map(|(pf, bl)| PassData {
                tables: &pf.tables,
                acc: &pf.acc,
                scale: pf.scale,
                bin_lobes: bl,
            })
            .collect(),
        normal_tables: normal_tables.as_deref(),
        shared_normal_reads: normal_tables.as_ref().is_some_and(|nt| nt[0].reads_like(&nt[1])),
        laser_normals: laser_normals.as_deref(),
        alphas: &s.tables.alphas,
        estimator: s.estimator,
        refit_iterations: s.refit_iterations,
    };

    // Every pixel's estimates, normal, refit and residual (`PixelContext::pixels`, a few
    // neighbours at a time), written straight into the maps, a row at a time.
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
                    let no_laser = laser_ok.as_ref().is_some_and(|ok| !ok[j * w + i]);
                    flag[c] = out.flags | if no_laser { mask::NO_LASER } else { 0 };
                    if let (Some(row), Some(n)) = (nrow.as_mut(), out.normal) {
                        row[c] = n;
                    }
                }
            }
        });
    drop(normal_rows);
    trace_time("per-pixel estimates, normals, refit, residual", &t3);
    drop(ctx);
    let (scale, strip_pixels) = (passes[0].scale, passes[0].strip_pixels);
    drop(passes);

    // §8: translucency from the backlit and empty light-box photographs.
    let translucency = match &capture.translucency {
        Some(t) => Some(translucency_map(capture, &t.backlit, &t.lightbox, &tile)?),
        None => None,
    };
    // The normal tables count as tables, not estimates.
    seconds_tables += seconds_normal_tables;
    seconds_fit += t3.elapsed().as_secs_f64() - seconds_normal_tables;
    trace_time("translucency, end of fit", &t3);

    let normals_kind = match (&normal_tables, &laser_normals) {
        (Some(_), Some(_)) => "two-pass specular blended with laser",
        (Some(_), None) => "two-pass specular",
        (None, Some(_)) => "laser displacement",
        (None, None) => "none (flat)",
    };
    let report = FitReport {
        passes: pass_ids.iter().map(|&p| capture.passes[p].name.clone()).collect(),
        frames: pass_ids.iter().map(|&p| capture.passes[p].frame_count()).collect(),
        scale,
        strip_pixels,
        valid_pixels: flags.iter().filter(|&&m| mask::is_valid(m)).count(),
        total_pixels: n_tile,
        tile: s.tile.map(|t| [t.x0, t.y0, t.width, t.height]),
        mask_counts: mask::counts(&flags),
        laser: capture.laser.is_some(),
        normals: normals_kind.to_string(),
        refit_iterations: if normals.is_some() { s.refit_iterations } else { 0 },
        seconds_laser,
        seconds_tables,
        seconds_setup: times.setup,
        seconds_decode: times.decode,
        seconds_accumulate: times.consume,
        seconds_fit,
        seconds_write: 0.0,
        frames_decoded: times.frames,
        frame_rows_decoded: times.rows,
        peak_rss_mb: peak_rss_mb(),
        cpu_seconds_user: None,
        cpu_seconds_system: None,
        minor_page_faults: None,
    };
    let maps = Maps {
        material,
        residual,
        mask: flags,
        displacement_mm: displacement,
        normal: normals,
        translucency,
        camera: if s.tile.is_some() {
            cam.cropped(&tile)
        } else {
            cam.clone()
        },
        source: capture.root.display().to_string(),
        tile: s.tile.map(|t| crate::maps::Tile {
            rect: t,
            full_width: w as u32,
            full_height: h as u32,
        }),
    };
    Ok(FitOutput {
        maps,
        report,
        alpha_before_refit,
    })
}

/// The values of `tile`'s pixels from a full-image map of width `w`.
fn crop<T: Copy>(full: &[T], tile: &PixelRect, w: usize) -> Vec<T> {
    (0..tile.len())
        .map(|p| {
            let (i, j) = tile.pixel(p);
            full[j * w + i]
        })
        .collect()
}

fn manifest_path(capture: &Capture) -> std::path::PathBuf {
    capture.root.join(crate::capture::MANIFEST_NAME)
}

fn distinct_betas(capture: &Capture, ids: &[usize]) -> bool {
    (capture.passes[ids[0]].beta_rad - capture.passes[ids[1]].beta_rad).abs() > 1f64.to_radians()
}

/// Registration, tables, accumulation, calibration and the per-pixel estimate of one pass over
/// the pixels of `tile`. Returns the pass and the seconds spent on tables and estimates.
#[allow(clippy::too_many_arguments)]
fn fit_pass(
    capture: &Capture,
    pass: &Pass,
    tile: &PixelRect,
    height_at: &(dyn Fn(usize, usize) -> f64 + Sync),
    table_heights: &[f64],
    s: &FitSettings,
    lin: &Linearizer,
    tick: &(dyn Fn() + Sync),
    times: &mut StreamTimes,
    spare: &mut Vec<f32>,
) -> Result<(PassFit, f64, f64)> {
    let cam = &capture.camera;
    let t0 = Instant::now();
    let tables = TableSet::render(cam, &capture.rig, pass, table_heights, &s.tables).ok_or_else(|| {
        LlsError::manifest(
            manifest_path(capture),
            "camera",
            "the view's corners do not see the light's mirror reflection; check the camera pose",
        )
    })?;
    let seconds_tables = t0.elapsed().as_secs_f64();
    trace_time("tables", &t0);

    let a = s.tables.near_half_width;
    // Neighbouring pixels cross the light at neighbouring frames: each thread's searches start
    // from its last pixel's.
    thread_local! {
        static HINTS: std::cell::Cell<[usize; 2]> = const { std::cell::Cell::new([0; 2]) };
    }
    let sweep = Sweep::new(pass);
    let timing = |(i, j): (usize, usize)| -> Option<Timing> {
        let point = cam.point_on_plane(i as f64 + 0.5, j as f64 + 0.5, height_at(i, j))?;
        HINTS.with(|h| {
            let mut hints = h.get();
            let g = register_point_near(cam, &capture.rig, &sweep, point, Vec3::y(), &mut hints);
            h.set(hints);
            g.map(|g| Timing::of(&g))
        })
    };
    let clip = capture.clip_linear as f32;
    let n = pass.frame_count();
    let t1 = Instant::now();
    let mut acc = PassAccumulator::new(
        *tile,
        &|p| timing(tile.pixel(p)),
        a,
        s.bins,
        clip,
        n,
        std::mem::take(spare),
    );
    // The calibration strip is accumulated as well when the tile does not hold it (§6.2).
    let strip_rect = capture.diffuse_strip.region;
    let mut strip_acc = (!tile.contains_rect(&strip_rect))
        .then(|| PassAccumulator::new(strip_rect, &|p| timing(strip_rect.pixel(p)), a, 1, clip, n, Vec::new()));
    // Frames no window of the tile or the strip reaches add nothing: they are not decoded; nor
    // are a frame's rows below the last one a window of the tile or the strip reaches.
    let mut rows = acc.rows_needed();
    if let Some(sa) = &strip_acc {
        rows.iter_mut()
            .zip(sa.rows_needed())
            .for_each(|(a, b)| *a = (*a).max(b));
    }
    times.setup += t1.elapsed().as_secs_f64();
    let size = (cam.width(), cam.height());
    stream_frames(
        pass,
        size,
        &capture.response,
        s.batch,
        &|f| rows[f],
        tick,
        times,
        |frames| {
            acc.add_frames(frames, lin);
            if let Some(sa) = strip_acc.as_mut() {
                sa.add_frames(frames, lin);
            }
        },
    )?;
    *spare = acc.finish();
    trace_time("streamed", &t1);
    if let Some(sa) = strip_acc.as_mut() {
        sa.finish();
    }

    let t2 = Instant::now();
    let strip = &capture.diffuse_strip;
    let (sacc, srect) = match &strip_acc {
        Some(sa) => (sa, strip_rect),
        None => (&acc, *tile),
    };
    let mut per_channel: [Vec<f64>; 3] = Default::default();
    for q in 0..strip_rect.len() {
        let (i, j) = strip_rect.pixel(q);
        let p = (j - srect.y0 as usize) * srect.width as usize + (i - srect.x0 as usize);
        let st = sacc.status(p);
        if !st.surface || st.clipped || st.outside_pass {
            continue;
        }
        let sums = sacc.sums(p);
        let pt = tables.pixel(i as f64 + 0.5, j as f64 + 0.5, height_at(i, j));
        for c in 0..3 {
            per_channel[c].push(sums.near[c] / pt.diffuse.near / strip.rho[c]);
        }
    }
    let not_covered = per_channel[0]
        .is_empty()
        .then(|| super::coverage::strip_outside_pass(capture, pass, sacc, &strip_rect, &srect))
        .flatten();
    drop(strip_acc);
    let strip_pixels = per_channel[0].len();
    if strip_pixels == 0 {
        if let Some(e) = not_covered {
            return Err(e);
        }
        return Err(LlsError::manifest(
            manifest_path(capture),
            "calibration.diffuse_strip.region_px",
            format!(
                "pass `{}`: no pixel of the calibration region is usable (all clipped, or its window lies outside the pass)",
                pass.name
            ),
        ));
    }
    let mut scale = [0.0; 3];
    for c in 0..3 {
        scale[c] = crate::metrics::median(&mut per_channel[c]);
        if scale[c].is_nan() || scale[c] <= 0.0 {
            return Err(LlsError::manifest(
                manifest_path(capture),
                "calibration.diffuse_strip.region_px",
                format!("the calibration region is dark in channel {c}; is it on the diffuse strip?"),
            ));
        }
    }
    let seconds_fit = t2.elapsed().as_secs_f64();
    trace_time("calibration", &t2);
    Ok((
        PassFit {
            tables,
            acc,
            scale,
            strip_pixels,
        },
        seconds_tables,
        seconds_fit,
    ))
}

fn translucency_map(
    capture: &Capture,
    backlit: &std::path::Path,
    lightbox: &std::path::Path,
    tile: &PixelRect,
) -> Result<Vec<[f32; 3]>> {
    let (w, h) = (capture.camera.width(), capture.camera.height());
    let read = |p: &std::path::Path, field: &str| -> Result<LinearFrame> {
        let f = read_linear(p, &capture.response)
            .map_err(|e| LlsError::manifest(manifest_path(capture), field, e.to_string()))?;
        if f.width != w || f.height != h {
            return Err(LlsError::manifest(
                manifest_path(capture),
                field,
                format!(
                    "{}: expected {w}×{h} pixels, found {}×{}",
                    p.display(),
                    f.width,
                    f.height
                ),
            ));
        }
        Ok(f)
    };
    let (b, l) = (
        read(backlit, "translucency.backlit")?,
        read(lightbox, "translucency.lightbox")?,
    );
    Ok((0..tile.len())
        .map(|p| {
            let (i, j) = tile.pixel(p);
            let k = j * w + i;
            [0, 1, 2].map(|c| {
                if l.rgb[3 * k + c] > 1e-4 {
                    b.rgb[3 * k + c] / l.rgb[3 * k + c]
                } else {
                    0.0
                }
            })
        })
        .collect())
}
