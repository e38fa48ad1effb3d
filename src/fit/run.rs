//! Fitting a whole capture (paper §4.2, §6, §7, §8): laser displacement → per-pass registration,
//! tables, one streaming pass over the frames, calibration and per-pixel estimates → normals from
//! two passes blended with the laser's → refit with the normals → translucency → maps.
//!
//! Frames are decoded once per pass, plus once more for the first pass when the capture has a
//! laser: the laser crosses a point after its specular and diffuse peaks (§4.2, Fig. 4), so the
//! registration that the windows t_m ± Δ need is only known after the pass; the first look at the
//! frames only reads each pixel's short laser window.

use super::accumulate::{PassAccumulator, Windows};
use super::flat::{fit_pixel, fit_pixel_with_diffuse, EstimatorSettings, Observation, PixelFit};
use super::laser::{fill_missing, point_from_laser, LaserScan};
use super::surface::{blend_normals, normals_from_displacement};
use crate::capture::frames::{read_linear, LinearFrame};
use crate::capture::{Capture, Pass};
use crate::maps::{mask, Maps, MaterialMaps};
use crate::registration::{register_point, PixelGeometry};
use crate::tables::normal::{solve_normal, NormalTables};
use crate::tables::{TableSet, TableSettings};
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
    /// Frames decoded in parallel per batch.
    pub batch: usize,
    /// Fit only this pass (index into the manifest's passes); None: all passes.
    pub pass: Option<usize>,
    /// Refit iterations with the recovered normals (§7.3); 0 disables the refit.
    pub refit_iterations: usize,
    /// Normal perturbation δ of the §7.2 tables, degrees.
    pub normal_delta_deg: f64,
}

impl Default for FitSettings {
    fn default() -> Self {
        Self {
            tables: TableSettings::default(),
            estimator: EstimatorSettings::default(),
            bins: 48,
            batch: 8,
            pass: None,
            refit_iterations: 1,
            normal_delta_deg: 5.0,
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
    /// Pixels with each mask bit set.
    pub mask_counts: std::collections::BTreeMap<String, usize>,
    pub laser: bool,
    pub normals: String,
    pub refit_iterations: usize,
    pub seconds_laser: f64,
    pub seconds_tables: f64,
    pub seconds_frames: f64,
    pub seconds_fit: f64,
}

/// The result of fitting one pass.
pub struct PassFit {
    pub geometry: Vec<Option<PixelGeometry>>,
    pub tables: TableSet,
    pub acc: PassAccumulator,
    pub scale: [f64; 3],
    pub strip_pixels: usize,
    pub fits: Vec<PixelFit>,
}

/// The maps, the report and per-pass state (kept for diagnostics such as `lls trace`).
pub struct FitOutput {
    pub maps: Maps,
    pub report: FitReport,
    pub passes: Vec<PassFit>,
    /// Material estimates before the refit (equal to the maps' when there was none).
    pub before_refit: MaterialMaps,
}

/// Fits `capture`. `progress(done, total)` is called as frames are consumed.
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
    for &p in &pass_ids {
        check_frames_exist(&capture.passes[p])?;
    }
    if let Some(t) = &capture.translucency {
        for (field, path) in [
            ("translucency.backlit", &t.backlit),
            ("translucency.lightbox", &t.lightbox),
        ] {
            if !path.is_file() {
                return Err(LlsError::manifest(
                    manifest_path(capture),
                    field,
                    format!("{}: file not found", path.display()),
                ));
            }
        }
    }
    let cam = &capture.camera;
    let (w, h) = (cam.width(), cam.height());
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

    // §7.1: the surface point of every pixel, from the laser or on the plane y = 0.
    let t0 = Instant::now();
    let mut flags = vec![0u32; w * h];
    let points: Vec<Option<Vec3>> = match &capture.laser {
        Some(spec) => {
            let pass = &capture.passes[pass_ids[0]];
            let mut scan = LaserScan::new(cam, &capture.rig, pass, spec);
            let wanted = scan.wanted_frames(pass.frame_count());
            stream_frames(capture, pass, s.batch, &|f| wanted[f], &tick, |f, fr| {
                scan.add_frame(f, fr)
            })?;
            let mut disp = vec![0f32; w * h];
            let mut ok = vec![false; w * h];
            for k in 0..w * h {
                let (u, v) = ((k % w) as f64 + 0.5, (k / w) as f64 + 0.5);
                if let Some(p) = scan
                    .peak(k)
                    .and_then(|t| point_from_laser(cam, &capture.rig, pass, u, v, t))
                {
                    if p.y > -1.0 - 1e-6 && p.y < spec.max_relief_mm + 1e-6 {
                        disp[k] = p.y as f32;
                        ok[k] = true;
                    }
                }
                if !ok[k] {
                    flags[k] |= mask::NO_LASER;
                }
            }
            fill_missing(&mut disp, &ok, w, h, 3);
            (0..w * h)
                .map(|k| cam.point_on_plane((k % w) as f64 + 0.5, (k / w) as f64 + 0.5, disp[k] as f64))
                .collect()
        }
        None => (0..w * h)
            .map(|k| cam.point_on_plane((k % w) as f64 + 0.5, (k / w) as f64 + 0.5, 0.0))
            .collect(),
    };
    let seconds_laser = t0.elapsed().as_secs_f64();
    // Tables at the lowest and highest surface (one level when the object is flat).
    let heights: Vec<f64> = points.iter().flatten().map(|p| p.y).collect();
    let (lo, hi) = heights
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &y| (a.min(y), b.max(y)));
    let table_heights: Vec<f64> = if heights.is_empty() {
        vec![0.0]
    } else if hi - lo < 0.05 {
        vec![lo]
    } else {
        vec![lo, hi]
    };
    let table_height = 0.5 * (table_heights[0] + table_heights[table_heights.len() - 1]);

    let (mut seconds_tables, mut seconds_frames, mut seconds_fit) = (0.0, 0.0, 0.0);
    let mut passes = Vec::new();
    for &pi in &pass_ids {
        let (pf, tt, tf, te) = fit_pass(capture, &capture.passes[pi], &points, &table_heights, s, &tick)?;
        seconds_tables += tt;
        seconds_frames += tf;
        seconds_fit += te;
        passes.push(pf);
    }

    let t3 = Instant::now();
    let alphas = &s.tables.alphas;
    let mut material = combine(&passes, w, h, &mut flags);
    let before_refit = material.clone();

    // §7.2: normals from the two passes' lobe means, blended with the laser's (§7.1).
    let displacement: Option<Vec<f32>> = capture
        .laser
        .as_ref()
        .map(|_| points.iter().map(|p| p.map_or(0.0, |p| p.y as f32)).collect());
    let laser_normals = displacement.as_ref().map(|d| normals_from_displacement(cam, d, 1.2));
    let normal_tables: Option<Vec<NormalTables>> = if passes.len() >= 2 && distinct_betas(capture, &pass_ids) {
        let nt: Option<Vec<_>> = pass_ids
            .iter()
            .map(|&pi| NormalTables::render(cam, &capture.rig, &capture.passes[pi], table_height, s.normal_delta_deg))
            .collect();
        nt
    } else {
        None
    };
    let estimate_normals = |material: &MaterialMaps, passes: &[PassFit]| -> Option<Vec<[f32; 3]>> {
        if normal_tables.is_none() && laser_normals.is_none() {
            return None;
        }
        let spec: Option<Vec<Option<Vec3>>> = normal_tables.as_ref().map(|nt| {
            (0..w * h)
                .into_par_iter()
                .map(|k| {
                    let (u, v) = ((k % w) as f64 + 0.5, (k / w) as f64 + 0.5);
                    let (a, b) = (&passes[0].fits[k], &passes[1].fits[k]);
                    if !(a.mu.is_finite() && b.mu.is_finite()) || material.alpha[k] <= 0.0 {
                        return None;
                    }
                    let alpha = material.alpha[k] as f64;
                    solve_normal([a.mu, b.mu], [nt[0].model(u, v, alpha), nt[1].model(u, v, alpha)])
                })
                .collect()
        });
        Some(blend_normals(material, spec.as_deref(), laser_normals.as_deref()))
    };
    let mut normals = estimate_normals(&material, &passes);

    // §7.3: refit ρ_d, ρ_s, α with the diffuse lobe of each pixel's normal.
    if normals.is_some() {
        for _ in 0..s.refit_iterations {
            let n_now = normals.clone().unwrap_or_default();
            for pf in passes.iter_mut() {
                refit_pass(pf, &n_now, w, alphas, &s.estimator);
            }
            let mut f2 = flags.clone();
            material = combine(&passes, w, h, &mut f2);
            flags = f2;
            normals = estimate_normals(&material, &passes);
        }
    }

    // Residuals per pass with the final estimates, averaged.
    let a = s.tables.near_half_width;
    let residual: Vec<f32> = (0..w * h)
        .into_par_iter()
        .map(|k| {
            let (mut sum, mut n) = (0.0, 0);
            for (pf, &pi) in passes.iter().zip(&pass_ids) {
                if let Some(g) = pf.geometry[k] {
                    let pt = pf.tables.corners((k % w) as f64 + 0.5, (k / w) as f64 + 0.5, g.p_mm.y);
                    sum += residual(
                        &pf.acc,
                        k,
                        &g,
                        a,
                        capture.passes[pi].frame_count(),
                        &pf.tables,
                        &pt,
                        &pf.fits[k],
                        &pf.scale,
                    );
                    n += 1;
                }
            }
            if n == 0 {
                0.0
            } else {
                (sum / n as f64) as f32
            }
        })
        .collect();

    // §8: translucency from the backlit and empty light-box photographs.
    let translucency = match &capture.translucency {
        Some(t) => Some(translucency_map(capture, &t.backlit, &t.lightbox)?),
        None => None,
    };
    seconds_fit += t3.elapsed().as_secs_f64();

    let normals_kind = match (&normal_tables, &laser_normals) {
        (Some(_), Some(_)) => "two-pass specular blended with laser",
        (Some(_), None) => "two-pass specular",
        (None, Some(_)) => "laser displacement",
        (None, None) => "none (flat)",
    };
    let mask_counts = [
        mask::CLIPPED,
        mask::OUTSIDE_PASS,
        mask::NO_SIGNAL,
        mask::NO_SPECULAR,
        mask::NO_SURFACE,
        mask::NO_LASER,
    ]
    .iter()
    .map(|&b| {
        (
            mask::describe(b)[0].to_string(),
            flags.iter().filter(|&&m| m & b != 0).count(),
        )
    })
    .collect();
    let report = FitReport {
        passes: pass_ids.iter().map(|&p| capture.passes[p].name.clone()).collect(),
        frames: pass_ids.iter().map(|&p| capture.passes[p].frame_count()).collect(),
        scale: passes[0].scale,
        strip_pixels: passes[0].strip_pixels,
        valid_pixels: flags.iter().filter(|&&m| mask::is_valid(m)).count(),
        total_pixels: w * h,
        mask_counts,
        laser: capture.laser.is_some(),
        normals: normals_kind.to_string(),
        refit_iterations: if normals.is_some() { s.refit_iterations } else { 0 },
        seconds_laser,
        seconds_tables,
        seconds_frames,
        seconds_fit,
    };
    let maps = Maps {
        material,
        residual,
        mask: flags,
        displacement_mm: displacement,
        normal: normals,
        translucency,
        camera: cam.clone(),
        source: capture.root.display().to_string(),
    };
    Ok(FitOutput {
        maps,
        report,
        passes,
        before_refit,
    })
}

fn manifest_path(capture: &Capture) -> std::path::PathBuf {
    capture.root.join(crate::capture::MANIFEST_NAME)
}

fn distinct_betas(capture: &Capture, ids: &[usize]) -> bool {
    (capture.passes[ids[0]].beta_rad - capture.passes[ids[1]].beta_rad).abs() > 1f64.to_radians()
}

/// Decodes the frames of `pass` for which `wanted(f)` holds, in parallel batches, in order.
fn stream_frames(
    capture: &Capture,
    pass: &Pass,
    batch: usize,
    wanted: &(dyn Fn(usize) -> bool + Sync),
    tick: &(dyn Fn() + Sync),
    mut consume: impl FnMut(usize, &LinearFrame),
) -> Result<()> {
    let (w, h) = (capture.camera.width(), capture.camera.height());
    let n = pass.frame_count();
    for start in (0..n).step_by(batch.max(1)) {
        if crate::interrupted() {
            return Err(LlsError::Interrupted);
        }
        let end = (start + batch.max(1)).min(n);
        let frames: Vec<Option<LinearFrame>> = (start..end)
            .into_par_iter()
            .map(|f| {
                if !wanted(f) {
                    tick();
                    return Ok(None);
                }
                let path = &pass.frames[f];
                let frame = read_linear(path, &capture.response).map_err(|e| frame_error(pass, f, e))?;
                if frame.width != w || frame.height != h {
                    return Err(LlsError::Frame {
                        file: path.clone(),
                        pass: pass.name.clone(),
                        frame: f,
                        problem: format!(
                            "expected {w}×{h} pixels (the manifest's camera), found {}×{}",
                            frame.width, frame.height
                        ),
                    });
                }
                tick();
                Ok(Some(frame))
            })
            .collect::<Result<Vec<_>>>()?;
        for (o, frame) in frames.iter().enumerate() {
            if let Some(fr) = frame {
                consume(start + o, fr);
            }
        }
    }
    Ok(())
}

/// Registration, tables, accumulation, calibration and the per-pixel estimate of one pass.
fn fit_pass(
    capture: &Capture,
    pass: &Pass,
    points: &[Option<Vec3>],
    table_heights: &[f64],
    s: &FitSettings,
    tick: &(dyn Fn() + Sync),
) -> Result<(PassFit, f64, f64, f64)> {
    let cam = &capture.camera;
    let (w, h) = (cam.width(), cam.height());
    let t0 = Instant::now();
    let geometry: Vec<Option<PixelGeometry>> = points
        .par_iter()
        .map(|p| p.and_then(|p| register_point(cam, &capture.rig, pass, p, Vec3::y())))
        .collect();
    let tables = TableSet::render(cam, &capture.rig, pass, table_heights, &s.tables).ok_or_else(|| {
        LlsError::manifest(
            manifest_path(capture),
            "camera",
            "the view's corners do not see the light's mirror reflection; check the camera pose",
        )
    })?;
    let seconds_tables = t0.elapsed().as_secs_f64();

    let t1 = Instant::now();
    let a = s.tables.near_half_width;
    let windows = geometry
        .iter()
        .map(|g| g.map(|g| Windows::from_geometry(&g, a)))
        .collect();
    let mut acc = PassAccumulator::new(w, windows, s.bins, capture.clip_linear as f32);
    let n = pass.frame_count();
    stream_frames(capture, pass, s.batch, &|_| true, tick, |f, fr| acc.add_frame(f, fr))?;
    let seconds_frames = t1.elapsed().as_secs_f64();

    let t2 = Instant::now();
    let strip = &capture.diffuse_strip;
    let mut per_channel: [Vec<f64>; 3] = Default::default();
    for j in 0..h {
        for i in 0..w {
            let k = j * w + i;
            let Some(g) = geometry[k] else { continue };
            if !strip.region.contains(i, j) || acc.pixels[k].clipped || outside_pass(&g, a, n) {
                continue;
            }
            let pt = tables.pixel(i as f64 + 0.5, j as f64 + 0.5, g.p_mm.y);
            for c in 0..3 {
                per_channel[c].push(acc.pixels[k].near[c] / pt.diffuse.near / strip.rho[c]);
            }
        }
    }
    let strip_pixels = per_channel[0].len();
    if strip_pixels == 0 {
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
    let alphas = &s.tables.alphas;
    let fits: Vec<PixelFit> = (0..w * h)
        .into_par_iter()
        .map(|k| {
            let Some(g) = geometry[k] else {
                return PixelFit {
                    flags: mask::NO_SURFACE,
                    alpha_index: f64::NAN,
                    mu: f64::NAN,
                    ..Default::default()
                };
            };
            let pt = tables.pixel((k % w) as f64 + 0.5, (k / w) as f64 + 0.5, g.p_mm.y);
            let mut fit = fit_pixel(&observation(&acc, k, &scale), &pt, alphas, &s.estimator);
            if acc.pixels[k].clipped {
                fit.flags |= mask::CLIPPED;
            }
            if outside_pass(&g, a, n) {
                fit.flags |= mask::OUTSIDE_PASS;
            }
            fit
        })
        .collect();
    let seconds_fit = t2.elapsed().as_secs_f64();
    Ok((
        PassFit {
            geometry,
            tables,
            acc,
            scale,
            strip_pixels,
            fits,
        },
        seconds_tables,
        seconds_frames,
        seconds_fit,
    ))
}

fn observation(acc: &PassAccumulator, k: usize, scale: &[f64; 3]) -> Observation {
    let px = &acc.pixels[k];
    Observation {
        near: [0, 1, 2].map(|c| px.near[c] / scale[c]),
        m: [0, 1, 2].map(|m| [0, 1, 2].map(|c| px.m[m][c] / scale[c])),
    }
}

/// Refits one pass with the diffuse lobes of the pixels' normals (§7.3).
fn refit_pass(pf: &mut PassFit, normals: &[[f32; 3]], w: usize, alphas: &[f64], est: &EstimatorSettings) {
    let (acc, tables, geometry, scale) = (&pf.acc, &pf.tables, &pf.geometry, pf.scale);
    pf.fits.par_iter_mut().enumerate().for_each(|(k, fit)| {
        let Some(g) = geometry[k] else { return };
        let pt = tables.pixel((k % w) as f64 + 0.5, (k / w) as f64 + 0.5, g.p_mm.y);
        let n = Vec3::new(normals[k][0] as f64, normals[k][1] as f64, normals[k][2] as f64);
        let d = pt.diffuse_for_normal(&n);
        let keep = fit.flags & (mask::CLIPPED | mask::OUTSIDE_PASS | mask::NO_SURFACE);
        *fit = fit_pixel_with_diffuse(&observation(acc, k, &scale), &pt, &d, alphas, est);
        fit.flags |= keep;
    });
}

/// Averages the passes' estimates; ORs their flags into `flags` (diffuse-only only if all say so).
fn combine(passes: &[PassFit], w: usize, h: usize, flags: &mut [u32]) -> MaterialMaps {
    let mut m = MaterialMaps::new(w, h);
    for k in 0..w * h {
        let fits: Vec<&PixelFit> = passes.iter().map(|p| &p.fits[k]).collect();
        let mut f = 0u32;
        for p in &fits {
            f |= p.flags & !mask::NO_SPECULAR;
        }
        let spec: Vec<&&PixelFit> = fits.iter().filter(|p| p.flags & mask::NO_SPECULAR == 0).collect();
        if spec.is_empty() {
            f |= mask::NO_SPECULAR;
        }
        flags[k] = (flags[k] & mask::NO_LASER) | f;
        let n = fits.len() as f64;
        for c in 0..3 {
            m.rho_d[k][c] = (fits.iter().map(|p| p.rho_d[c]).sum::<f64>() / n) as f32;
            if !spec.is_empty() {
                m.rho_s[k][c] = (spec.iter().map(|p| p.rho_s[c]).sum::<f64>() / spec.len() as f64) as f32;
            }
        }
        if !spec.is_empty() {
            m.alpha[k] = (spec.iter().map(|p| p.alpha).sum::<f64>() / spec.len() as f64) as f32;
        }
    }
    m
}

fn translucency_map(capture: &Capture, backlit: &std::path::Path, lightbox: &std::path::Path) -> Result<Vec<[f32; 3]>> {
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
    Ok((0..w * h)
        .map(|k| {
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

fn frame_error(pass: &Pass, f: usize, e: LlsError) -> LlsError {
    let problem = match e {
        LlsError::Image { problem, .. } => problem,
        other => other.to_string(),
    };
    LlsError::Frame {
        file: pass.frames[f].clone(),
        pass: pass.name.clone(),
        frame: f,
        problem,
    }
}

/// Fails before any work if a frame file is missing.
pub fn check_frames_exist(pass: &Pass) -> Result<()> {
    for (f, path) in pass.frames.iter().enumerate() {
        if !path.is_file() {
            return Err(LlsError::Frame {
                file: path.clone(),
                pass: pass.name.clone(),
                frame: f,
                problem: "file not found".into(),
            });
        }
    }
    Ok(())
}

fn outside_pass(g: &PixelGeometry, a: f64, n: usize) -> bool {
    let w = Windows::from_geometry(g, a);
    let (lo, hi) = w.frames_of(-a, 2.0);
    lo < 0.0 || hi > (n - 1) as f64
}

/// RMS over the stored bins of (binned trace − binned model), unit-irradiance units. The model is
/// averaged over exactly the frames that fell in each bin.
#[allow(clippy::too_many_arguments)]
fn residual(
    acc: &PassAccumulator,
    k: usize,
    g: &PixelGeometry,
    a: f64,
    n: usize,
    tables: &TableSet,
    corners: &crate::tables::table::Corners,
    fit: &PixelFit,
    scale: &[f64; 3],
) -> f64 {
    let kb = acc.bin_count;
    let win = Windows::from_geometry(g, a);
    let (s0, s1) = win.span();
    let mut model = vec![[0.0f64; 3]; kb];
    let mut cnt = vec![0u32; kb];
    let f0 = s0.ceil().max(0.0) as usize;
    let f1 = (s1.floor().max(0.0) as usize).min(n - 1);
    for f in f0..=f1 {
        let tau = win.tau(f as f64);
        if !(-a..2.0).contains(&tau) {
            continue;
        }
        let b = ((((tau + a) / (2.0 + a)) * kb as f64).floor() as usize).min(kb - 1);
        let (d, sp) = if fit.alpha_index.is_finite() {
            tables.lobes_at(corners, fit.alpha_index, tau)
        } else {
            (tables.lobes_at(corners, 0.0, tau).0, 0.0)
        };
        for c in 0..3 {
            model[b][c] += fit.rho_d[c] * d + fit.rho_s[c] * sp;
        }
        cnt[b] += 1;
    }
    let obs = acc.binned(k);
    let (mut sum, mut m) = (0.0, 0usize);
    for b in 0..kb {
        if let (Some(o), true) = (obs[b], cnt[b] > 0) {
            for c in 0..3 {
                let e = o[c] / scale[c] - model[b][c] / cnt[b] as f64;
                sum += e * e;
                m += 1;
            }
        }
    }
    if m == 0 {
        0.0
    } else {
        (sum / m as f64).sqrt()
    }
}
