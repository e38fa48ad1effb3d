//! Fitting a whole capture: registration → tables → one streaming pass over the frames →
//! calibration → per-pixel estimates → maps (paper §4.2, §6).

use super::accumulate::{PassAccumulator, Windows};
use super::flat::{fit_pixel, EstimatorSettings, Observation};
use crate::capture::frames::read_linear;
use crate::capture::{Capture, Pass};
use crate::maps::{mask, Maps, MaterialMaps};
use crate::registration::{register, PixelGeometry};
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
    /// Which pass to fit (index into the manifest's passes).
    pub pass: usize,
}

impl Default for FitSettings {
    fn default() -> Self {
        Self {
            tables: TableSettings::default(),
            estimator: EstimatorSettings::default(),
            bins: 48,
            batch: 8,
            pass: 0,
        }
    }
}

/// What happened during a fit, for the user and `fit.toml`.
#[derive(Clone, Debug, serde::Serialize)]
pub struct FitReport {
    pub pass: String,
    pub frames: usize,
    /// Calibration scale k per channel: camera linear units per unit of the table's D (§6.2).
    pub scale: [f64; 3],
    pub strip_pixels: usize,
    pub valid_pixels: usize,
    pub total_pixels: usize,
    /// Pixels with each mask bit set.
    pub mask_counts: std::collections::BTreeMap<String, usize>,
    pub seconds_tables: f64,
    pub seconds_frames: f64,
    pub seconds_fit: f64,
}

/// The maps, the report and the tables (kept for diagnostics such as `lls trace`).
pub struct FitOutput {
    pub maps: Maps,
    pub report: FitReport,
    pub tables: TableSet,
    pub geometry: Vec<Option<PixelGeometry>>,
}

/// Fits `capture`. `progress(done, total)` is called as frames are consumed.
pub fn fit_capture(capture: &Capture, s: &FitSettings, progress: &(dyn Fn(u64, u64) + Sync)) -> Result<FitOutput> {
    let pass = capture.passes.get(s.pass).ok_or_else(|| {
        LlsError::setting(
            "pass",
            format!(
                "the capture has {} pass(es); index {} does not exist",
                capture.passes.len(),
                s.pass
            ),
        )
    })?;
    check_frames_exist(pass)?;
    let cam = &capture.camera;
    let (w, h) = (cam.width(), cam.height());

    let t0 = Instant::now();
    let geometry: Vec<Option<PixelGeometry>> = (0..w * h)
        .into_par_iter()
        .map(|k| {
            register(
                cam,
                &capture.rig,
                pass,
                (k % w) as f64 + 0.5,
                (k / w) as f64 + 0.5,
                0.0,
                Vec3::y(),
            )
        })
        .collect();
    let tables = TableSet::render(cam, &capture.rig, pass, 0.0, &s.tables).ok_or_else(|| {
        LlsError::manifest(
            capture.root.join(crate::capture::MANIFEST_NAME),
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
    let mut done = 0u64;
    for start in (0..n).step_by(s.batch.max(1)) {
        if crate::interrupted() {
            return Err(LlsError::Interrupted);
        }
        let end = (start + s.batch.max(1)).min(n);
        let frames: Vec<_> = (start..end)
            .into_par_iter()
            .map(|f| {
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
                Ok(frame)
            })
            .collect::<Result<Vec<_>>>()?;
        for (o, frame) in frames.iter().enumerate() {
            acc.add_frame(start + o, frame);
            done += 1;
            progress(done, n as u64);
        }
    }
    let seconds_frames = t1.elapsed().as_secs_f64();

    let t2 = Instant::now();
    let strip = &capture.diffuse_strip;
    let mut per_channel: [Vec<f64>; 3] = Default::default();
    for j in 0..h {
        for i in 0..w {
            let k = j * w + i;
            if !strip.region.contains(i, j) || acc.pixels[k].clipped || geometry[k].is_none() {
                continue;
            }
            if outside_pass(&geometry[k].unwrap(), a, n) {
                continue;
            }
            let pt = tables.pixel(i as f64 + 0.5, j as f64 + 0.5);
            for c in 0..3 {
                per_channel[c].push(acc.pixels[k].near[c] / pt.diffuse.near / strip.rho[c]);
            }
        }
    }
    let strip_pixels = per_channel[0].len();
    if strip_pixels == 0 {
        return Err(LlsError::manifest(
            capture.root.join(crate::capture::MANIFEST_NAME),
            "calibration.diffuse_strip.region_px",
            "no pixel of the calibration region is usable (all clipped, or its window lies outside the pass)",
        ));
    }
    let mut scale = [0.0; 3];
    for c in 0..3 {
        scale[c] = crate::metrics::median(&mut per_channel[c]);
        if scale[c].is_nan() || scale[c] <= 0.0 {
            return Err(LlsError::manifest(
                capture.root.join(crate::capture::MANIFEST_NAME),
                "calibration.diffuse_strip.region_px",
                format!("the calibration region is dark in channel {c}; is it on the diffuse strip?"),
            ));
        }
    }

    let alphas = &s.tables.alphas;
    let results: Vec<(PixelFitOut, f32)> = (0..w * h)
        .into_par_iter()
        .map(|k| {
            let Some(g) = geometry[k] else {
                return (PixelFitOut::empty(mask::NO_SURFACE), 0.0);
            };
            let (i, j) = (k % w, k / w);
            let pt = tables.pixel(i as f64 + 0.5, j as f64 + 0.5);
            let px = &acc.pixels[k];
            let obs = Observation {
                near: [0, 1, 2].map(|c| px.near[c] / scale[c]),
                m: [0, 1, 2].map(|m| [0, 1, 2].map(|c| px.m[m][c] / scale[c])),
            };
            let mut fit = fit_pixel(&obs, &pt, alphas, &s.estimator);
            if px.clipped {
                fit.flags |= mask::CLIPPED;
            }
            if outside_pass(&g, a, n) {
                fit.flags |= mask::OUTSIDE_PASS;
            }
            let res = residual(&acc, k, &g, a, n, &tables, &pt.corners, &fit, &scale);
            (
                PixelFitOut {
                    rho_d: fit.rho_d,
                    rho_s: fit.rho_s,
                    alpha: fit.alpha,
                    flags: fit.flags,
                },
                res as f32,
            )
        })
        .collect();
    let mut material = MaterialMaps::new(w, h);
    let mut residual_map = vec![0.0; w * h];
    let mut mask_map = vec![0u32; w * h];
    for (k, (r, res)) in results.into_iter().enumerate() {
        material.rho_d[k] = r.rho_d.map(|v| v as f32);
        material.rho_s[k] = r.rho_s.map(|v| v as f32);
        material.alpha[k] = r.alpha as f32;
        residual_map[k] = res;
        mask_map[k] = r.flags;
    }
    let seconds_fit = t2.elapsed().as_secs_f64();
    let mask_counts = [
        mask::CLIPPED,
        mask::OUTSIDE_PASS,
        mask::NO_SIGNAL,
        mask::NO_SPECULAR,
        mask::NO_SURFACE,
    ]
    .iter()
    .map(|&b| {
        (
            mask::describe(b)[0].to_string(),
            mask_map.iter().filter(|&&m| m & b != 0).count(),
        )
    })
    .collect();
    let report = FitReport {
        pass: pass.name.clone(),
        frames: n,
        scale,
        strip_pixels,
        valid_pixels: mask_map.iter().filter(|&&m| mask::is_valid(m)).count(),
        total_pixels: w * h,
        mask_counts,
        seconds_tables,
        seconds_frames,
        seconds_fit,
    };
    let maps = Maps {
        material,
        residual: residual_map,
        mask: mask_map,
        displacement_mm: None,
        normal: None,
        translucency: None,
        camera: cam.clone(),
        source: capture.root.display().to_string(),
    };
    Ok(FitOutput {
        maps,
        report,
        tables,
        geometry,
    })
}

struct PixelFitOut {
    rho_d: [f64; 3],
    rho_s: [f64; 3],
    alpha: f64,
    flags: u32,
}

impl PixelFitOut {
    fn empty(flags: u32) -> Self {
        Self {
            rho_d: [0.0; 3],
            rho_s: [0.0; 3],
            alpha: 0.0,
            flags,
        }
    }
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
    corners: &[(usize, f64); 4],
    fit: &super::flat::PixelFit,
    scale: &[f64; 3],
) -> f64 {
    let kb = acc.bin_count;
    let win = Windows::from_geometry(g, a);
    let (s0, s1) = win.span();
    let mut model = vec![[0.0f64; 3]; kb];
    let mut cnt = vec![0u32; kb];
    let f0 = s0.ceil().max(0.0) as usize;
    let f1 = (s1.floor() as usize).min(n - 1);
    for f in f0..=f1 {
        let tau = win.tau(f as f64);
        if !(tau >= -a && tau < 2.0) {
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
