//! A gantry's step log checked against the light's motion found from the laser.

use super::LightMotion;
use crate::metrics::upper_median;
use crate::{LlsError, Result};

/// A gantry step log checked against the laser: per frame, the log's position (along +z, any
/// origin) minus the laser's, after removing the median difference.
#[derive(Clone, Debug)]
pub struct LogCheck {
    /// Median log − laser, mm (the log's origin).
    pub offset_mm: f64,
    /// RMS of the per-frame disagreement after removing `offset_mm`, mm.
    pub rms_mm: f64,
    /// Largest disagreement (frame, mm).
    pub worst: (usize, f64),
    /// Frames compared (those with both a log position and a laser offset).
    pub frames: usize,
}

/// Compares `log` (one z position per frame) with the laser's per-frame positions.
pub fn check_log(motion: &LightMotion, d_mm: f64, log: &[f64]) -> Option<LogCheck> {
    let beta = motion.beta_rad;
    let x = motion.start_mm[0];
    let pairs: Vec<(usize, f64)> = motion
        .frames
        .iter()
        .enumerate()
        .filter_map(|(k, f)| Some((k, log.get(k)? - (f.offset_mm? + d_mm - x * beta.sin()) / beta.cos())))
        .collect();
    if pairs.is_empty() {
        return None;
    }
    let mut diffs: Vec<f64> = pairs.iter().map(|p| p.1).collect();
    let offset_mm = upper_median(&mut diffs)?;
    let rms_mm = (pairs.iter().map(|p| (p.1 - offset_mm).powi(2)).sum::<f64>() / pairs.len() as f64).sqrt();
    let worst = pairs
        .iter()
        .map(|&(k, dk)| (k, dk - offset_mm))
        .max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))?;
    Some(LogCheck {
        offset_mm,
        rms_mm,
        worst,
        frames: pairs.len(),
    })
}

/// Reads a gantry log: one position in mm per line (blank lines and `#` comments skipped).
pub fn read_log(path: &std::path::Path) -> Result<Vec<f64>> {
    let text = std::fs::read_to_string(path).map_err(|e| LlsError::io(path, e))?;
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty() && !l.trim_start().starts_with('#'))
        .map(|(i, l)| {
            l.trim().parse::<f64>().map_err(|_| LlsError::Calibration {
                file: path.to_path_buf(),
                problem: format!("line {}: expected a position in mm, found {:?}", i + 1, l.trim()),
            })
        })
        .collect()
}
