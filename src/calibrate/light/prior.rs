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
//! - a frame whose δ_k − m exceeds `slip_mm` and 6 robust σ of the others is off the log. Steps
//!   the stage reports but did not make stay lost until it is homed, so a slip shows in every
//!   frame the laser places from then on: two or more consecutive compared frames off the log
//!   the same way are a gantry slip, reported and placed by their own laser. A single frame off
//!   the log alone (the compared frames before and after it agreeing, or none after it) is the
//!   laser misdetected in that frame: reported as such, and the log's position kept.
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
    /// Frames the laser alone placed off the log, their neighbours agreeing: misdetections
    /// (frame, laser − log − median, mm); the log's position is kept.
    pub misdetections: Vec<(usize, f64)>,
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
    let residual: Vec<f64> = compared.iter().map(|&(_, zl, zg)| zg - zl - median_mm).collect();
    let off = |i: usize, sign: f64| residual.get(i).is_some_and(|&r| r.abs() > limit && r.signum() == sign);
    let (mut outliers, mut misdetections, mut sq, mut kept) = (Vec::new(), Vec::new(), 0.0, 0usize);
    for (i, &(k, zl, _)) in compared.iter().enumerate() {
        let r = residual[i];
        if r.abs() <= limit {
            sq += r * r;
            kept += 1;
        } else if off(i + 1, r.signum()) || (i > 0 && off(i - 1, r.signum())) {
            outliers.push((k, -r));
            z[k] = zl;
        } else {
            misdetections.push((k, -r));
        }
    }
    LightMotion {
        outliers,
        prior: Some(PriorCheck {
            frames: compared.len(),
            median_mm,
            shift_mm,
            rms_mm: if kept > 0 { (sq / kept as f64).sqrt() } else { 0.0 },
            misdetections,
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

#[cfg(test)]
mod tests {
    use super::*;

    /// A pass at β = 0 whose laser placed every frame on the log's positions (z = s + d), but
    /// for `off`: (frame, laser − log, mm).
    fn motion(n: usize, d_mm: f64, off: &[(usize, f64)]) -> (LightMotion, Vec<f64>) {
        let logged: Vec<f64> = (0..n).map(|k| -100.0 + 6.0 * k as f64).collect();
        let mut m = from_positions("p", 0.0, &logged);
        m.frames = (0..n)
            .map(|k| {
                let err = off.iter().find(|o| o.0 == k).map_or(0.0, |o| o.1);
                FrameLaser {
                    offset_mm: Some(logged[k] - d_mm + err + 0.01 * ((k * 7) % 5) as f64),
                    columns: 50,
                    inliers: 50,
                }
            })
            .collect();
        (m, logged)
    }

    #[test]
    fn one_frame_off_the_log_is_a_misdetection_and_keeps_the_logs_position() {
        let s = LightSettings::default();
        let (m, logged) = motion(30, 20.0, &[(12, -9.5), (29, 3.0)]);
        let r = apply_prior(m, &logged, 20.0, &s);
        let p = r.prior.as_ref().unwrap();
        assert!(r.outliers.is_empty(), "{:?}", r.outliers);
        let frames: Vec<usize> = p.misdetections.iter().map(|d| d.0).collect();
        assert_eq!(frames, vec![12, 29]);
        assert!((p.misdetections[0].1 + 9.5).abs() < 0.1, "{:?}", p.misdetections);
        assert!((r.light_xz_mm[12][1] - logged[12]).abs() < 1e-9);
        assert!(r.summary().contains("laser misdetected at frame 12"), "{}", r.summary());
    }

    #[test]
    fn consecutive_frames_off_the_log_the_same_way_are_a_slip_placed_by_the_laser() {
        let s = LightSettings::default();
        let (m, logged) = motion(30, 20.0, &[(12, 2.0), (13, 2.0), (20, 2.0), (21, -2.0)]);
        let laser_z: Vec<f64> = m.frames.iter().map(|f| f.offset_mm.unwrap() + 20.0).collect();
        let r = apply_prior(m, &logged, 20.0, &s);
        let slips: Vec<usize> = r.outliers.iter().map(|o| o.0).collect();
        assert_eq!(slips, vec![12, 13]);
        // 20 and 21 disagree in opposite directions: neither is a lasting slip.
        let mis: Vec<usize> = r.prior.as_ref().unwrap().misdetections.iter().map(|d| d.0).collect();
        assert_eq!(mis, vec![20, 21]);
        assert!((r.light_xz_mm[12][1] - laser_z[12]).abs() < 1e-9);
        assert!((r.light_xz_mm[20][1] - logged[20]).abs() < 1e-9);
    }
}
