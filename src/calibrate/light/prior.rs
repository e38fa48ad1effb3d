//! The rig's logged positions as the light's prior (issue 23): `lls capture run` logs, for every
//! frame, the tube centre's z at the stage's reported position (`light_z_mm` in
//! `capture.log.csv`: the plan's origin plus the reported mm). Where the log covers every frame
//! of a pass, the light's positions are the log's, verified against the laser found in the same
//! frames (steps 1–4 of [`super`]):
//!
//! - the laser's z in each frame it placed (z = (s + d − x sin β) / cos β, §4.2) is compared with
//!   the log's: δ_k = z_log − z_laser, and m = the median of δ over those frames;
//! - the log's origin stands while |m| ≤ `slip_mm` (the laser does not contradict it: within the
//!   disagreement the laser itself calls no slip); beyond, the log is taken as shifted by m (an
//!   origin the plan did not know: `--origin-mm` missing or wrong) and corrected by it;
//! - a frame whose δ_k − m exceeds `slip_mm` and 6 robust σ of the others is a gantry slip (the
//!   stage reports steps it did not make): reported as today, and placed by its own laser.
//!
//! The stage's own positions are finer than the laser's (a stepper's steps against a line a few
//! pixels wide: at 128 × 96 pixels the laser alone lands 0.06 mm off the virtual rig's origin
//! and 0.0015 mm per frame off its step, the log exactly on both), and known before the frames
//! are, which lets `lls capture run --fit` place the light while it scans.

use super::{FrameLaser, LightMotion, LightSettings};
use crate::capture::{Capture, Pass};
use crate::metrics::upper_median;
use crate::{LlsError, Result};
use std::collections::HashMap;

use crate::capture::step_log::split_csv;
pub use crate::capture::step_log::STEP_LOG;

/// How the log's positions agreed with the laser.
#[derive(Clone, Debug, PartialEq)]
pub struct PriorCheck {
    /// Frames the laser placed and compared with the log.
    pub frames: usize,
    /// Median of log − laser, mm.
    pub median_mm: f64,
    /// What was taken off the log's positions: 0 when its origin stood, else `median_mm`.
    pub shift_mm: f64,
    /// RMS of log − laser − median over the frames that did not slip, mm.
    pub rms_mm: f64,
}

/// The tube centre's z the rig logged for each frame of `pass` (the last line of each frame's
/// file: a retaken shot's), or None when there is no log or it misses a frame.
pub fn logged_z(capture: &Capture, pass: &Pass) -> Result<Option<Vec<f64>>> {
    let path = capture.root.join(STEP_LOG);
    if !path.is_file() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&path).map_err(|e| LlsError::io(&path, e))?;
    let mut lines = text.lines();
    let header = split_csv(lines.next().unwrap_or(""));
    let col = |name: &str| header.iter().position(|h| h == name);
    let (Some(file_col), Some(z_col)) = (col("file"), col("light_z_mm")) else {
        return Ok(None);
    };
    let mut z_of: HashMap<String, f64> = HashMap::new();
    for (n, line) in lines.enumerate() {
        let f = split_csv(line);
        let (Some(file), Some(z)) = (f.get(file_col), f.get(z_col)) else {
            return Err(LlsError::Calibration {
                file: path.clone(),
                problem: format!("line {}: expected {} fields, found {}", n + 2, header.len(), f.len()),
            });
        };
        if z.is_empty() {
            continue;
        }
        let z: f64 = z
            .parse()
            .ok()
            .filter(|z: &f64| z.is_finite())
            .ok_or_else(|| LlsError::Calibration {
                file: path.clone(),
                problem: format!("line {}: light_z_mm: expected a position in mm, found `{z}`", n + 2),
            })?;
        z_of.insert(file.clone(), z);
    }
    Ok(pass
        .frames
        .iter()
        .map(|f| {
            let rel = f.strip_prefix(&capture.root).ok()?;
            z_of.get(&rel.to_string_lossy().replace('\\', "/")).copied()
        })
        .collect())
}

/// The light's motion from the logged z of every frame, verified against the laser's `frames`
/// (the module doc); `laser` is the motion found from the laser alone, whose fields the result
/// keeps where the log has nothing to say (the laser line s(t), the detections).
pub fn apply_prior(laser: LightMotion, logged: &[f64], d_mm: f64, s: &LightSettings) -> LightMotion {
    if logged.is_empty() || logged.len() != laser.frames.len() {
        return laser;
    }
    let (beta, x) = (laser.beta_rad, laser.start_mm[0]);
    let z_laser = |f: &FrameLaser| f.offset_mm.map(|o| (o + d_mm - x * beta.sin()) / beta.cos());
    let compared: Vec<(usize, f64, f64)> = (laser.frames.iter().enumerate())
        .filter(|(k, _)| !laser.off_plane.contains(k))
        .filter_map(|(k, f)| Some((k, z_laser(f)?, *logged.get(k)?)))
        .collect();
    let mut deltas: Vec<f64> = compared.iter().map(|&(_, zl, zg)| zg - zl).collect();
    let Some(median_mm) = upper_median(&mut deltas) else {
        return laser;
    };
    let shift_mm = if median_mm.abs() <= s.slip_mm { 0.0 } else { median_mm };
    let mut spread: Vec<f64> = compared
        .iter()
        .map(|&(_, zl, zg)| (zg - zl - median_mm).abs())
        .collect();
    let sigma = 1.4826 * upper_median(&mut spread).unwrap_or(0.0);
    let limit = s.slip_mm.max(6.0 * sigma);
    let mut z: Vec<f64> = logged.iter().map(|&zg| zg - shift_mm).collect();
    let (mut outliers, mut sq, mut kept) = (Vec::new(), 0.0, 0usize);
    for &(k, zl, zg) in &compared {
        let r = zg - zl - median_mm;
        if r.abs() > limit {
            outliers.push((k, -r));
            z[k] = zl;
        } else {
            sq += r * r;
            kept += 1;
        }
    }
    LightMotion {
        outliers,
        prior: Some(PriorCheck {
            frames: compared.len(),
            median_mm,
            shift_mm,
            rms_mm: if kept > 0 { (sq / kept as f64).sqrt() } else { 0.0 },
        }),
        ..with_positions(laser, x, &z)
    }
}

/// `motion` with the tube's centre at (x, z[k]) in frame k (start and step from the first and
/// last frames).
fn with_positions(motion: LightMotion, x: f64, z: &[f64]) -> LightMotion {
    let n = z.len();
    let step = if n > 1 { (z[n - 1] - z[0]) / (n - 1) as f64 } else { 0.0 };
    LightMotion {
        light_xz_mm: z.iter().map(|&z| [x, z]).collect(),
        start_mm: [x, z.first().copied().unwrap_or(0.0)],
        step_mm: [0.0, step],
        ..motion
    }
}

/// The light's motion of a pass placed by the rig's positions alone (`z[k]`, x at 0), before
/// the laser can check them: what `lls capture run --fit` fits the frames with while they
/// arrive. Written into a manifest it reads as [`apply_prior`]'s result where the log holds
/// these positions and the laser confirms them.
pub fn from_positions(pass_name: &str, beta_rad: f64, z: &[f64]) -> LightMotion {
    let none = LightMotion {
        pass_name: pass_name.to_string(),
        beta_rad,
        frames: Vec::new(),
        s0_mm: 0.0,
        v_mm: 0.0,
        rms_mm: 0.0,
        outliers: Vec::new(),
        rejected: Vec::new(),
        off_plane: Vec::new(),
        light_xz_mm: Vec::new(),
        start_mm: [0.0; 2],
        step_mm: [0.0; 2],
        prior: None,
    };
    with_positions(none, 0.0, z)
}

/// Whether `motion`'s positions lie on its start and step (within a micrometre): written as
/// `light_start_mm` + `light_step_mm`, else as the list of every frame's.
pub fn is_uniform(motion: &LightMotion) -> bool {
    motion
        .light_xz_mm
        .iter()
        .enumerate()
        .all(|(k, c)| (0..2).all(|i| (c[i] - (motion.start_mm[i] + k as f64 * motion.step_mm[i])).abs() <= 1e-6))
}
