//! The light's motion l(t) from the laser line seen in every frame (paper §4.2, "Data
//! Registration").
//!
//! The paper marked the laser line by hand in two frames and interpolated. Here it is found in
//! every frame of a pass, and the gantry's motion is fitted robustly:
//!
//! 1. **Detection.** The laser channel minus the mean of the other two (linear values; the tube's
//!    white light and white highlights cancel, a coloured surface leaves a smooth difference),
//!    less its per-pixel median over the 25 surrounding frames (what does not move: a thin
//!    coloured feature, an edge), is searched per image column for the local maximum most
//!    prominent over the higher of the samples two rows either side (a step edge between two
//!    surfaces has no prominence). A peak counts when it clears 6 robust standard deviations of
//!    the column's first differences and an absolute floor; over the mean of those two samples as
//!    baseline, and divided by the laser channel's static level (its temporal median: the laser's
//!    brightness follows the albedo, which would pull a line lying across an albedo edge), it is
//!    located to sub-pixel accuracy by a parabola through the logarithms of the three samples
//!    around it, as in `fit::laser`. Frames are decoded in batches and only the 25-frame window
//!    of laser differences and levels is held: memory does not grow with the number of frames.
//! 2. **Back-projection and coarse offset.** Each image point is projected onto the light box's
//!    plane y = 0, and its offset s = X·n̂ along the gantry's direction n̂ = (sin β, 0, cos β) is
//!    taken. Points on y = 0 (light box, calibration strips, a flat object) all share the laser
//!    plane's offset; a point raised by y projects away from the camera, its offset off by
//!    y·(d·n̂)/d_y along the camera ray d. The coarse offset is the mode: the mean of a 2 mm
//!    window — the camera-side one among those holding a third of the densest window's points.
//! 3. **Points on y = 0.** The 2 mm window still holds the raised points beside the light box (a
//!    page rising from the strips it rests on), which bias it by tenths of a mm. Each frame's
//!    estimate is narrowed by a mean shift whose window halves down to 3 σ of the points' noise;
//!    σ is measured along time (a column's offsets in three consecutive frames lie on a straight
//!    line up to the noise and a smooth change of height: second difference / √6), so it does not
//!    depend on where the estimate lies. A frame counts with 5 points, and a tenth of the image
//!    width, in its final window.
//! 4. **Motion.** s(t) = s₀ + v·t over those frames: the line through two frames with the most
//!    frames within 1.5 mm (RANSAC over pairs), then iteratively reweighted least squares with
//!    Huber weights (scale from the MAD) on the frames within `gross_mm` (10 mm) of it. The frames
//!    that fit (within `slip_mm` and 6 robust σ) are the reference. Every other frame with
//!    points is compared column by column with the nearest reference frames (up to 3 either
//!    side, within 8 frames): the height field is continuous, so a raised point lies as far off
//!    the line as its neighbours along time, while a slip moves every point. The median
//!    difference decides: beyond `slip_mm` (and 6 robust σ of the reference frames' own) a
//!    gantry slip, reported and kept — unless the frame saw fewer than half the usual number of
//!    points, or lay beyond `gross_mm` (misdetections, dropped); within it, the laser seen only
//!    off y = 0 (on the object, or leaving the view): consistent with the line, not used.
//! 5. **The light.** The tube's axis lies d in front of the laser plane: l(t) = l̂(t) + (d sin β,
//!    h, d cos β). The axis centre keeps the manifest's x (0 if it had none) and the gantry moves
//!    it along +z, so z(t) = (s(t) + d − x sin β) / cos β.
//!
//! Deviation from the paper: automatic detection in every frame and a robust line fit instead of
//! two hand-marked frames. Limitations: the gantry must move at constant speed (a straight line
//! in t; a slip is reported and kept per frame, a lasting change of speed is not modelled); β
//! near ±90° (tube along z) is refused; some of the laser must fall on y = 0 (light box, strips)
//! in the frames that place the line; the laser must cross a pixel in well under 12 frames (the
//! temporal median would otherwise take it for background).

use crate::capture::frames::{read_linear, LinearFrame};
use crate::capture::{Camera, Capture};
use crate::{LlsError, Result};

/// Settings of `lls calibrate light`.
#[derive(Clone, Debug)]
pub struct LightSettings {
    /// Index of the pass in the manifest.
    pub pass: usize,
    /// Fewest image columns in a frame's mode window for the frame to count (at least a tenth
    /// of the image width is also required).
    pub min_points: usize,
    /// Fewest frames with the laser for a fit.
    pub min_frames: usize,
    /// Smallest residual reported as a gantry slip, mm.
    pub slip_mm: f64,
    /// Residuals beyond this are misdetections rather than slips, mm.
    pub gross_mm: f64,
    /// Half-width of the window whose population defines the per-frame mode, mm.
    pub mode_half_width_mm: f64,
    /// Half-length, in frames, of the per-pixel temporal median removed as the static background.
    pub background_half_frames: usize,
    /// Samples within this many robust σ of the line count as lying on y = 0 (step 3).
    pub band_sigmas: f64,
}

impl Default for LightSettings {
    fn default() -> Self {
        Self {
            pass: 0,
            min_points: 5,
            min_frames: 5,
            slip_mm: 0.5,
            gross_mm: 10.0,
            mode_half_width_mm: 1.0,
            background_half_frames: 12,
            band_sigmas: 3.0,
        }
    }
}

/// The laser in one frame.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameLaser {
    /// Offset s = X·n̂ of the laser plane, mm (None: not found).
    pub offset_mm: Option<f64>,
    /// Image columns with a clear peak, and how many of them agreed with the mode.
    pub columns: usize,
    pub inliers: usize,
}

/// The fitted light motion of one pass.
#[derive(Clone, Debug)]
pub struct LightMotion {
    pub pass_name: String,
    pub beta_rad: f64,
    pub frames: Vec<FrameLaser>,
    /// Laser-plane offset s(t) = s₀ + v t, mm and mm per frame.
    pub s0_mm: f64,
    pub v_mm: f64,
    /// RMS residual of the inlier frames, mm.
    pub rms_mm: f64,
    /// Frames whose laser offset departs from the line (frame, residual mm).
    pub outliers: Vec<(usize, f64)>,
    /// Frames whose detection lay more than `gross_mm` off the line, or off it with fewer than
    /// half the usual number of points: taken as misdetections (their offset is cleared), not
    /// as slips.
    pub rejected: Vec<usize>,
    /// Frames whose laser samples agreed with the line but too few of them lay on y = 0 to place
    /// it (the line on the raised object only, or leaving the view): not used, not slips.
    pub off_plane: Vec<usize>,
    /// Tube axis centre (x, z) per frame: the line, or the frame's own laser at outliers.
    pub light_xz_mm: Vec<[f64; 2]>,
    /// The fitted line's first centre and step (x, z).
    pub start_mm: [f64; 2],
    pub step_mm: [f64; 2],
}

impl LightMotion {
    pub fn found_frames(&self) -> usize {
        self.frames.iter().filter(|f| f.offset_mm.is_some()).count()
    }

    /// A short human summary.
    pub fn summary(&self) -> String {
        let mut s = format!(
            "Pass `{}` (β = {:.1}°): laser found in {} of {} frames.\n\
             Laser plane s(t) = {:.3} mm + {:.4} mm × t; fit RMS {:.3} mm.\n\
             Tube centre: start ({:.3}, {:.3}) mm, step ({:.4}, {:.4}) mm per frame.",
            self.pass_name,
            self.beta_rad.to_degrees(),
            self.found_frames(),
            self.frames.len(),
            self.s0_mm,
            self.v_mm,
            self.rms_mm,
            self.start_mm[0],
            self.start_mm[1],
            self.step_mm[0],
            self.step_mm[1],
        );
        if !self.rejected.is_empty() {
            s += &format!(
                "\n{} frames' detections lay off the line with too few points, or far off it, and were ignored (first: frame {}).",
                self.rejected.len(),
                self.rejected[0]
            );
        }
        if !self.off_plane.is_empty() {
            s += &format!(
                "\n{} frames saw the laser only off the light box (on the object, or leaving the view): consistent \
                 with the line, not used (first: frame {}).",
                self.off_plane.len(),
                self.off_plane[0]
            );
        }
        for &(k, r) in &self.outliers {
            s += &format!("\ngantry slip at frame {k}: {r:+.1} mm");
        }
        s
    }
}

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
fn column_peak(col: &[f64], level: &dyn Fn(usize) -> f64) -> Option<f64> {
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
    Some(jmax as f64 + crate::fit::laser::peak_offset(a, b, c))
}

/// The mode of offsets: the mean of the most populated window of width 2 `half_width`, with its
/// population. With `toward` = ±1, the window furthest in that direction among those holding at
/// least a third of the best population is taken instead (points raised above y = 0 project
/// away from the camera, so the light box's points are the camera-side cluster).
pub fn offset_mode(offsets: &[f64], half_width: f64, toward: f64) -> Option<(f64, usize)> {
    let mut s: Vec<f64> = offsets.iter().copied().filter(|v| v.is_finite()).collect();
    if s.is_empty() {
        return None;
    }
    s.sort_by(|a, b| a.total_cmp(b));
    let mut lo = 0;
    let windows: Vec<(usize, usize)> = (0..s.len())
        .map(|hi| {
            while s[hi] - s[lo] > 2.0 * half_width {
                lo += 1;
            }
            (lo, hi + 1)
        })
        .collect();
    let best = windows.iter().map(|w| w.1 - w.0).max()?;
    let enough = |w: &&(usize, usize)| 3 * (w.1 - w.0) >= best;
    let pick = if toward > 0.0 {
        windows.iter().rev().find(enough)
    } else if toward < 0.0 {
        windows.iter().find(enough)
    } else {
        windows.iter().find(|w| w.1 - w.0 == best)
    }?;
    let win = &s[pick.0..pick.1];
    // Re-centre once on the window's median, so the mean is not pulled by its edge.
    let med = win[win.len() / 2];
    let near: Vec<f64> = s.iter().copied().filter(|v| (v - med).abs() <= half_width).collect();
    Some((near.iter().sum::<f64>() / near.len() as f64, near.len()))
}

/// One laser sample of a frame: its image column, the offset s = X·n̂ of its back-projection X
/// onto y = 0, and the sign (±1) of the camera's side along n̂ (a raised point's offset lies on the
/// other side of the laser plane's).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
    pub column: usize,
    pub offset_mm: f64,
    pub camera_side: f64,
}

/// Back-projects a frame's laser points onto y = 0 (step 2).
pub fn plane_samples(camera: &Camera, beta_rad: f64, points: &[(f64, f64)]) -> Vec<Sample> {
    let n = crate::capture::light::across_dir(beta_rad);
    let cam_s = camera.position_mm.dot(&n);
    points
        .iter()
        .filter_map(|&(u, v)| {
            let s = camera.point_on_plane(u, v, 0.0)?.dot(&n);
            Some(Sample {
                column: u as usize,
                offset_mm: s,
                camera_side: if cam_s >= s { 1.0 } else { -1.0 },
            })
        })
        .collect()
}

/// The laser plane's offset along n̂ in one frame, from its samples: the camera-side mode of the
/// offsets (the coarse estimate of step 2).
pub fn frame_laser(samples: &[Sample], min_points: usize, s: &LightSettings) -> FrameLaser {
    let offsets: Vec<f64> = samples.iter().map(|p| p.offset_mm).collect();
    let toward = samples.iter().map(|p| p.camera_side).sum::<f64>().signum();
    let mode = offset_mode(&offsets, s.mode_half_width_mm, toward);
    let (offset_mm, inliers) = match mode {
        Some((m, k)) if k >= min_points => (Some(m), k),
        Some((_, k)) => (None, k),
        None => (None, 0),
    };
    FrameLaser {
        offset_mm,
        columns: samples.len(),
        inliers,
    }
}

/// A robust straight line y = a + b t: the line through two samples with the most samples within
/// `band` (RANSAC over pairs), then IRLS with Huber weights (k = 1.345 robust σ) on the samples
/// within `gross` of it. Returns (a, b, robust σ, which samples were used).
pub fn robust_line(t: &[f64], y: &[f64], band: f64, gross: f64) -> (f64, f64, f64, Vec<bool>) {
    let n = t.len();
    let stride = n.div_ceil(200).max(1);
    let (mut a, mut b) = (0.0, 0.0);
    let mut best = (0usize, f64::INFINITY);
    for i in (0..n).step_by(stride) {
        for j in (i + 1..n).step_by(stride) {
            if (t[j] - t[i]).abs() < 1e-9 {
                continue;
            }
            let bb = (y[j] - y[i]) / (t[j] - t[i]);
            let aa = y[i] - bb * t[i];
            let (mut count, mut sq) = (0, 0.0);
            for (&tk, &yk) in t.iter().zip(y) {
                let r = yk - aa - bb * tk;
                if r.abs() <= band {
                    count += 1;
                    sq += r * r;
                }
            }
            if count > best.0 || (count == best.0 && sq < best.1) {
                best = (count, sq);
                (a, b) = (aa, bb);
            }
        }
    }
    let used: Vec<bool> = t
        .iter()
        .zip(y)
        .map(|(&tk, &yk)| (yk - a - b * tk).abs() <= gross)
        .collect();
    let mut w: Vec<f64> = used.iter().map(|&u| if u { 1.0 } else { 0.0 }).collect();
    let mut sigma = 0.0;
    for _ in 0..30 {
        let (sw, st, sy, stt, sty) = t
            .iter()
            .zip(y)
            .zip(&w)
            .fold((0.0, 0.0, 0.0, 0.0, 0.0), |acc, ((&t, &y), &w)| {
                (
                    acc.0 + w,
                    acc.1 + w * t,
                    acc.2 + w * y,
                    acc.3 + w * t * t,
                    acc.4 + w * t * y,
                )
            });
        let den = sw * stt - st * st;
        if den.abs() < 1e-12 {
            break;
        }
        b = (sw * sty - st * sy) / den;
        a = (sy - b * st) / sw;
        let r: Vec<f64> = t.iter().zip(y).map(|(&t, &y)| (y - a - b * t).abs()).collect();
        let mut sorted: Vec<f64> = r.iter().zip(&used).filter(|p| *p.1).map(|p| *p.0).collect();
        sorted.sort_by(|p, q| p.total_cmp(q));
        sigma = (1.4826 * sorted[sorted.len() / 2]).max(1e-6);
        let k = 1.345 * sigma;
        for ((wi, ri), &u) in w.iter_mut().zip(&r).zip(&used) {
            *wi = if !u {
                0.0
            } else if *ri <= k {
                1.0
            } else {
                k / *ri
            };
        }
    }
    (a, b, sigma, used)
}

/// Decodes the pass's frames in batches and keeps only each frame's laser samples: the laser
/// differences of at most the background window (2 × `background_half_frames` + 1 frames) and one
/// batch are held at a time, whatever the number of frames.
fn stream_samples(
    capture: &Capture,
    pass: &crate::capture::Pass,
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
        let frame = read_linear(path, &capture.response).map_err(|e| frame_err(e.to_string()))?;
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
                    median(&mut v).unwrap_or(1.0)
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

/// Frames where the laser was placed, as (t, s) pairs.
fn placed(frames: &[FrameLaser]) -> (Vec<f64>, Vec<f64>) {
    frames
        .iter()
        .enumerate()
        .filter_map(|(k, f)| f.offset_mm.map(|o| (k as f64, o)))
        .unzip()
}

fn median(v: &mut [f64]) -> Option<f64> {
    v.sort_by(|a, b| a.total_cmp(b));
    v.get(v.len() / 2).copied()
}

/// Step 3: the frame's offset from the samples within `band` of `centre`, re-centred on their
/// mean a few times (a mean shift), kept while at least `min_points` of them are.
fn settle(samples: &[Sample], centre: f64, band: f64, min_points: usize) -> FrameLaser {
    let mut f = FrameLaser {
        offset_mm: Some(centre),
        columns: samples.len(),
        inliers: 0,
    };
    for _ in 0..4 {
        let Some(c) = f.offset_mm else { break };
        let near: Vec<f64> = samples
            .iter()
            .map(|p| p.offset_mm)
            .filter(|o| (o - c).abs() <= band)
            .collect();
        f.inliers = near.len();
        f.offset_mm = (near.len() >= min_points).then(|| near.iter().sum::<f64>() / near.len() as f64);
    }
    f
}

/// Step 4: how far frame `k`'s samples lie off the line, compared column by column with the
/// nearest reference frames' samples (up to 3 either side, within 8 frames): a raised point
/// is as far off the line in the neighbouring frames (the height field is continuous), a slip
/// moves every sample. Returns the median difference and the number of samples compared.
fn frame_shift(samples: &[Sample], by_column: &[Vec<(usize, f64)>], k: usize, line: f64) -> Option<(f64, usize)> {
    const SIDE: usize = 3;
    const REACH: usize = 8;
    let mut shifts: Vec<f64> = samples
        .iter()
        .filter_map(|p| {
            let col = by_column.get(p.column)?;
            let at = col.partition_point(|e| e.0 < k);
            let before = col[..at].iter().rev().filter(|e| k - e.0 <= REACH).take(SIDE);
            let after = col[at..].iter().filter(|e| e.0 > k && e.0 - k <= REACH).take(SIDE);
            let mut r: Vec<f64> = before.chain(after).map(|e| e.1).collect();
            Some(p.offset_mm - line - median(&mut r)?)
        })
        .collect();
    let count = shifts.len();
    Some((median(&mut shifts)?, count))
}

/// Finds the laser in every frame of the pass and fits the light's motion.
pub fn calibrate_light(capture: &Capture, s: &LightSettings, progress: &(dyn Fn(u64) + Sync)) -> Result<LightMotion> {
    let file = capture.root.join(crate::capture::MANIFEST_NAME);
    let pass = capture.passes.get(s.pass).ok_or_else(|| {
        LlsError::setting(
            "pass",
            format!(
                "the manifest has {} passes, asked for pass {}",
                capture.passes.len(),
                s.pass
            ),
        )
    })?;
    let beta = pass.beta_rad;
    if beta.cos().abs() < 0.2 {
        return Err(LlsError::manifest(
            &file,
            format!("pass[{}].beta_deg", s.pass),
            "the gantry moves along z: a tube mounted within 11.5° of z cannot be located from the laser",
        ));
    }
    let samples = stream_samples(capture, pass, s, progress)?;
    let n = samples.len();
    let min_points = s.min_points.max(capture.camera.width() / 10);
    let min_frames = s.min_frames.max(3);
    let coarse: Vec<FrameLaser> = samples.iter().map(|p| frame_laser(p, min_points, s)).collect();
    let (t, y) = placed(&coarse);
    if t.len() < min_frames {
        let first = pass.frames.first().cloned().unwrap_or_default();
        return Err(LlsError::Frame {
            file: first,
            pass: pass.name.clone(),
            frame: 0,
            problem: format!(
                "the laser was found in only {} of {} frames (at least {min_frames} needed): is the laser on, in \
                 view and in the manifest's laser channel?",
                t.len(),
                n,
            ),
        });
    }
    let (mut s0, mut v, _, used) = robust_line(&t, &y, 1.5, s.gross_mm);
    let mut reference = vec![false; n];
    for (&tk, &u) in t.iter().zip(&used) {
        reference[tk as usize] = u;
    }
    // Step 3: each frame's estimate narrowed onto its samples on y = 0 by a mean shift whose window
    // halves down to `band_sigmas` × their noise, so the raised points beside the light box no
    // longer pull it. The noise is measured along time, which does not depend on where the
    // estimate lies: a column's offset in three consecutive frames moves along a straight line (up
    // to a smooth change of height), so its second difference is √6 × the noise.
    let offset_at = |k: usize, column: usize| {
        let p = &samples[k];
        let i = p.partition_point(|q| q.column < column);
        p.get(i).filter(|q| q.column == column).map(|q| q.offset_mm)
    };
    let mut second: Vec<f64> = (1..n.saturating_sub(1))
        .filter(|&k| (k - 1..=k + 1).all(|j| coarse[j].offset_mm.is_some()))
        .flat_map(|k| samples[k].iter().map(move |q| (k, q)))
        .filter_map(|(k, q)| {
            Some((offset_at(k - 1, q.column)? - 2.0 * q.offset_mm + offset_at(k + 1, q.column)?).abs())
        })
        .collect();
    let sigma_p = 1.4826 * median(&mut second).unwrap_or(0.0) / 6f64.sqrt();
    let floor = (s.band_sigmas * sigma_p).max(0.01);
    let mut frames = coarse;
    let mut band = s.mode_half_width_mm.max(floor);
    loop {
        for (f, p) in frames.iter_mut().zip(&samples) {
            if let Some(e) = f.offset_mm {
                *f = settle(p, e, band, min_points);
            }
        }
        if band <= floor {
            break;
        }
        band = (0.5 * band).max(floor);
    }
    let (t, y) = placed(&frames);
    if t.len() >= min_frames {
        let fit = robust_line(&t, &y, 1.5, s.gross_mm);
        (s0, v) = (fit.0, fit.1);
        let limit = s.slip_mm.max(6.0 * fit.2);
        reference = vec![false; n];
        for (&tk, (&yk, &u)) in t.iter().zip(y.iter().zip(&fit.3)) {
            reference[tk as usize] = u && (yk - s0 - v * tk).abs() <= limit;
        }
    }
    let line = |k: usize| s0 + v * k as f64;

    // Step 4: every other frame compared with its neighbours: a slip, a misdetection, or the laser
    // seen off y = 0 only (consistent with the line, nothing to place it by).
    let mut by_column: Vec<Vec<(usize, f64)>> = vec![Vec::new(); capture.camera.width()];
    for k in (0..n).filter(|&k| reference[k]) {
        for p in &samples[k] {
            if let Some(c) = by_column.get_mut(p.column) {
                c.push((k, p.offset_mm - line(k)));
            }
        }
    }
    let shifts: Vec<Option<(f64, usize)>> = (0..n)
        .map(|k| frame_shift(&samples[k], &by_column, k, line(k)))
        .collect();
    let mut of_reference: Vec<f64> = (0..n)
        .filter(|&k| reference[k])
        .filter_map(|k| shifts[k].map(|d| d.0.abs()))
        .collect();
    let slip_limit = s.slip_mm.max(6.0 * 1.4826 * median(&mut of_reference).unwrap_or(0.0));
    let mut counts: Vec<f64> = (0..n)
        .filter(|&k| reference[k])
        .filter_map(|k| shifts[k].map(|d| d.1 as f64))
        .collect();
    let usual = median(&mut counts).unwrap_or(0.0);
    let (mut outliers, mut rejected, mut off_plane) = (Vec::new(), Vec::new(), Vec::new());
    let mut sq = (0.0, 0usize);
    for k in 0..n {
        if reference[k] {
            let r = frames[k].offset_mm.unwrap_or(line(k)) - line(k);
            sq = (sq.0 + r * r, sq.1 + 1);
            continue;
        }
        frames[k].offset_mm = None;
        let Some((d, count)) = shifts[k].filter(|d| d.1 >= min_points) else {
            continue;
        };
        if d.abs() > s.gross_mm || (d.abs() > slip_limit && (count as f64) < 0.5 * usual) {
            rejected.push(k);
        } else if d.abs() > slip_limit {
            outliers.push((k, d));
            frames[k].offset_mm = Some(line(k) + d);
            frames[k].inliers = count;
        } else {
            off_plane.push(k);
        }
    }
    let rms_mm = (sq.0 / sq.1.max(1) as f64).sqrt();
    let x = pass.light_xz_mm.first().map_or(0.0, |c| c[0]);
    let d = capture.rig.laser_offset_mm;
    let z_of = |s_laser: f64| (s_laser + d - x * beta.sin()) / beta.cos();
    let light_xz_mm = frames
        .iter()
        .enumerate()
        .map(|(k, f)| {
            let own = outliers.iter().any(|o| o.0 == k);
            [x, z_of(if own { f.offset_mm.unwrap_or(line(k)) } else { line(k) })]
        })
        .collect();
    Ok(LightMotion {
        pass_name: pass.name.clone(),
        beta_rad: beta,
        frames,
        s0_mm: s0,
        v_mm: v,
        rms_mm,
        outliers,
        rejected,
        off_plane,
        light_xz_mm,
        start_mm: [x, z_of(s0)],
        step_mm: [0.0, v / beta.cos()],
    })
}

/// A gantry step log checked against the laser: per frame, the log's position (along +z, any
/// origin) minus the laser's, after removing the median difference.
#[derive(Clone, Debug)]
pub struct LogCheck {
    /// Median log − laser, mm (the log's origin).
    pub offset_mm: f64,
    pub rms_mm: f64,
    /// Largest disagreement (frame, mm).
    pub worst: (usize, f64),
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
    diffs.sort_by(|a, b| a.total_cmp(b));
    let offset_mm = diffs[diffs.len() / 2];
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaussian_column_peak_is_sub_pixel() {
        let centre = 21.3;
        let col: Vec<f64> = (0..60)
            .map(|j| 0.1 + 0.001 * j as f64 + 0.4 * (-0.5 * ((j as f64 - centre) / 0.6f64).powi(2)).exp())
            .collect();
        let v = column_peak(&col, &|_| 1.0).unwrap();
        assert!((v - centre).abs() < 0.03, "{v}");
        let flat: Vec<f64> = (0..60).map(|j| 0.1 + 0.001 * j as f64).collect();
        assert!(column_peak(&flat, &|_| 1.0).is_none());
        // A line across an albedo edge (half as bright above row 21): the static level corrects it.
        let albedo = |j: usize| if j < 21 { 0.5 } else { 1.0 };
        let col: Vec<f64> = (0..60)
            .map(|j| albedo(j) * 0.4 * (-0.5 * ((j as f64 - centre) / 0.7f64).powi(2)).exp())
            .collect();
        let raw = column_peak(&col, &|_| 1.0).unwrap();
        let v = column_peak(&col, &albedo).unwrap();
        assert!((v - centre).abs() < 0.03 && (raw - centre).abs() > 0.05, "{v} {raw}");
    }

    #[test]
    fn mode_ignores_raised_points() {
        let mut o: Vec<f64> = (0..20).map(|k| 5.0 + 0.01 * k as f64).collect();
        o.extend((0..15).map(|k| 8.0 + 0.7 * k as f64));
        let (m, n) = offset_mode(&o, 1.0, 0.0).unwrap();
        assert_eq!(offset_mode(&o, 1.0, -1.0).unwrap(), (m, n));
        assert!((m - 5.095).abs() < 1e-9 && n == 20, "{m} {n}");
    }

    #[test]
    fn huber_line_survives_a_slip() {
        let t: Vec<f64> = (0..50).map(|k| k as f64).collect();
        let mut y: Vec<f64> = t.iter().map(|t| -30.0 + 0.98 * t).collect();
        y[20] += 2.0;
        y[21] += 2.0;
        y[40] -= 30.0;
        let (a, b, _, used) = robust_line(&t, &y, 1.5, 10.0);
        assert!(!used[40] && used[20]);
        assert!((a + 30.0).abs() < 1e-3 && (b - 0.98).abs() < 1e-4, "{a} {b}");
    }
}
