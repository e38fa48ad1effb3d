//! Step 1 of [`super`]: the laser line found in each frame (the laser channel's difference, its
//! moving part, the sub-pixel peak per column), streamed over the pass.

use super::offsets::{plane_samples, Sample};
use super::LightSettings;
use crate::capture::bracket::read_merged;
use crate::capture::frames::LinearFrame;
use crate::capture::laser_line::peak_offset;
use crate::capture::{Capture, Pass};
use crate::metrics::upper_median;
use crate::{LlsError, Result};

/// The laser channel minus the mean of the other two, per pixel (row-major).
pub fn laser_difference(frame: &LinearFrame, channel: usize) -> Vec<f32> {
    (0..frame.height)
        .flat_map(|j| (0..frame.width).map(move |i| (i, j)))
        .map(|(i, j)| {
            let px = frame.pixel(i, j);
            let others: f32 = (0..3).filter(|&c| c != channel).map(|c| px[c]).sum::<f32>() * 0.5;
            px[channel] - others
        })
        .collect()
}

/// Removes from the middle frame `k` of `window` its per-pixel median over the whole window: what
/// stays put (a thin coloured feature of the object, an edge) goes, the moving laser stays.
pub fn moving_part(window: &[Vec<f32>], k: usize) -> Vec<f32> {
    let mut values = Vec::with_capacity(window.len());
    (0..window[k].len())
        .map(|p| {
            values.clear();
            values.extend(window.iter().map(|d| d[p]));
            values.sort_by(|a, b| a.total_cmp(b));
            window[k][p] - values[values.len() / 2]
        })
        .collect()
}

/// Laser peaks in a `width` × `height` image of the laser difference: continuous image points
/// (u, v), at most one per column. `level(i, j)` is the static level of the laser channel at
/// pixel (i, j) (its temporal median), by which the three samples around a peak are divided
/// before the sub-pixel fit: the laser's brightness follows the surface's albedo, so a line
/// across an albedo edge would otherwise be pulled towards the brighter side.
pub fn laser_points(diff: &[f32], width: usize, height: usize, level: &dyn Fn(usize, usize) -> f64) -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    let mut col = vec![0f64; height];
    for i in 0..width {
        for (j, c) in col.iter_mut().enumerate() {
            *c = diff[j * width + i] as f64;
        }
        if let Some(v) = column_peak(&col, &|j| level(i, j)) {
            out.push((i as f64 + 0.5, v + 0.5));
        }
    }
    out
}

/// The sub-pixel row of the clear peak of one column's laser difference, if any.
pub(super) fn column_peak(col: &[f64], level: &dyn Fn(usize) -> f64) -> Option<f64> {
    const SIDE: usize = 2;
    let h = col.len();
    if h < 2 * SIDE + 1 {
        return None;
    }
    let mut diffs: Vec<f64> = col.windows(2).map(|p| (p[1] - p[0]).abs()).collect();
    diffs.sort_by(|a, b| a.total_cmp(b));
    let sd = 1.4826 * diffs[diffs.len() / 2] / std::f64::consts::SQRT_2;
    // Prominence over the higher of the samples two rows away: a step edge between two surfaces
    // has none, a line narrower than two rows stands out.
    // Rows near the image's edge are skipped: a line leaving the view leaves a tail there.
    let (jmax, vmax) = (SIDE + 2..h - SIDE - 2)
        .filter(|&j| col[j] >= col[j - 1] && col[j] >= col[j + 1])
        .map(|j| (j, col[j] - col[j - SIDE].max(col[j + SIDE])))
        .max_by(|a, b| a.1.total_cmp(&b.1))?;
    if !(vmax > 6.0 * sd && vmax > 0.004) {
        return None;
    }
    let base = |j: usize| 0.5 * (col[j - SIDE] + col[j + SIDE]);
    let b0 = base(jmax);
    let levels = [level(jmax - 1), level(jmax), level(jmax + 1)];
    let scale = if levels.iter().all(|&l| l > 1e-4) {
        levels
    } else {
        [1.0; 3]
    };
    let (a, b, c) = (
        (col[jmax - 1] - b0) / scale[0],
        (col[jmax] - b0) / scale[1],
        (col[jmax + 1] - b0) / scale[2],
    );
    Some(jmax as f64 + peak_offset(a, b, c))
}

/// Decodes the pass's frames in batches and keeps only each frame's laser samples: the laser
/// differences of at most the background window (2 × `background_half_frames` + 1 frames) and one
/// batch are held at a time, whatever the number of frames.
pub(super) fn stream_samples(
    capture: &Capture,
    pass: &Pass,
    s: &LightSettings,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<Vec<Vec<Sample>>> {
    use rayon::prelude::*;
    let channel = capture.laser.as_ref().map_or(0, |l| l.channel);
    let (w, h) = (capture.camera.width(), capture.camera.height());
    let (n, half) = (pass.frames.len(), s.background_half_frames);
    let batch = (2 * rayon::current_num_threads()).max(4);
    let decode = |k: usize| -> Result<(Vec<f32>, Vec<f32>)> {
        if crate::interrupted() {
            return Err(LlsError::Interrupted);
        }
        let path = &pass.frames[k];
        let frame_err = |problem: String| LlsError::Frame {
            file: path.clone(),
            pass: pass.name.clone(),
            frame: k,
            problem,
        };
        let frame = read_merged(pass, k, &capture.response).map_err(|e| frame_err(e.to_string()))?;
        if frame.width != w || frame.height != h {
            return Err(frame_err(format!(
                "{}×{} pixels, the camera has {w}×{h}",
                frame.width, frame.height
            )));
        }
        let level: Vec<f32> = frame.rgb.chunks_exact(3).map(|p| p[channel]).collect();
        Ok((laser_difference(&frame, channel), level))
    };
    let mut window: std::collections::VecDeque<Vec<f32>> = std::collections::VecDeque::new();
    let mut levels: std::collections::VecDeque<Vec<f32>> = std::collections::VecDeque::new();
    let (mut base, mut decoded) = (0, 0); // frame index of window[0]; frames decoded so far
    let mut samples: Vec<Vec<Sample>> = Vec::with_capacity(n);
    while samples.len() < n {
        if decoded < n {
            let hi = (decoded + batch).min(n);
            let new = (decoded..hi).into_par_iter().map(decode).collect::<Result<Vec<_>>>()?;
            for (d, l) in new {
                window.push_back(d);
                levels.push_back(l);
            }
            decoded = hi;
            progress(decoded as u64);
        }
        // Frame k is ready once frames up to k + half are decoded (or all are).
        let ready = if decoded == n { n } else { decoded.saturating_sub(half) };
        let (win, lev) = (&*window.make_contiguous(), &*levels.make_contiguous());
        let new: Vec<Vec<Sample>> = (samples.len()..ready)
            .into_par_iter()
            .map(|k| {
                let (lo, hi) = (k.saturating_sub(half) - base, (k + half + 1).min(n) - base);
                let diff = moving_part(&win[lo..hi], k - base - lo);
                let level = |i: usize, j: usize| {
                    let mut v: Vec<f64> = lev[lo..hi].iter().map(|l| l[j * w + i] as f64).collect();
                    upper_median(&mut v).unwrap_or(1.0)
                };
                plane_samples(&capture.camera, pass.beta_rad, &laser_points(&diff, w, h, &level))
            })
            .collect();
        samples.extend(new);
        while base + half < samples.len() {
            window.pop_front();
            levels.pop_front();
            base += 1;
        }
    }
    Ok(samples)
}
