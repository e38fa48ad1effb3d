//! The light's motion l(t) from the laser line seen in every frame (paper §4.2, "Data
//! Registration").
//!
//! The paper marked the laser line by hand in two frames and interpolated. Here it is found in
//! every frame of a pass, and the gantry's motion is fitted robustly:
//!
//! 1. **Detection.** The laser channel minus the mean of the other two (linear values; the tube's
//!    white light and white highlights cancel, a coloured surface leaves a smooth difference),
//!    less its per-pixel median over the 25 surrounding frames (what does not move: a thin
//!    coloured feature, an edge), is searched per image column for the local maximum most prominent over the higher of the
//!    samples two rows either side (a step edge between two surfaces has no prominence). A peak
//!    counts when it clears 6 robust standard deviations of the column's first differences and
//!    an absolute floor; over the mean of those two samples as baseline it is located to
//!    sub-pixel accuracy by a parabola through the logarithms of the three samples around it
//!    (exact for the Gaussian, slightly defocused line; a plain parabola when a sample is not
//!    positive), as in `fit::laser`.
//! 2. **Back-projection.** Each image point is projected onto the light box's plane y = 0, and its
//!    offset s = X·n̂ along the gantry's direction n̂ = (sin β, 0, cos β) is taken. Points on y = 0
//!    (light box, calibration strips, a flat object) all share the laser plane's offset; points on
//!    raised parts of an object are biased away from the camera and spread. The frame's offset is
//!    the **mode**: the mean of a 2 mm window of offsets — the camera-side one among those
//!    holding at least a third of the densest window's points — kept when it holds enough
//!    points (5, and a tenth of the image width).
//! 3. **Motion.** s(t) = s₀ + v·t over the frames where the laser was found: the line through
//!    two frames with the most frames within 1.5 mm (RANSAC over pairs), then iteratively
//!    reweighted least squares with Huber weights (scale from the MAD) on the frames within
//!    `gross_mm` (10 mm) of it; frames further off are misdetections and dropped. A frame whose
//!    residual exceeds `slip_mm` (and 6 robust σ) is reported as an outlier — a gantry slip —
//!    unless it saw fewer than half the usual number of points (then it is dropped too).
//! 4. **The light.** The tube's axis lies d in front of the laser plane: l(t) = l̂(t) + (d sin β,
//!    h, d cos β). The axis centre keeps the manifest's x (0 if it had none) and the gantry moves
//!    it along +z, so z(t) = (s(t) + d − x sin β) / cos β.
//!
//! Deviation from the paper: automatic detection in every frame and a robust line fit instead of
//! two hand-marked frames. Limitations: the gantry must move at constant speed (a straight line
//! in t; a slip is reported and kept per frame, a lasting change of speed is not modelled); β
//! near ±90° (tube along z) is refused; the laser must be visible on y = 0 somewhere in each
//! frame where it is used (on the manuscript, an object filling most of the view, positions come
//! out 0.4 mm RMS and the frames where the line leaves the view look like slips); all frames'
//! laser differences are held in memory (4 bytes per pixel per frame); the laser must cross a
//! pixel in well under 12 frames (the temporal median would otherwise take it for background).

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

/// Removes from frame `k`'s laser difference its per-pixel median over frames k ± `half`: what
/// stays put (a thin coloured feature of the object, an edge) goes, the moving laser stays.
pub fn moving_part(diffs: &[Vec<f32>], k: usize, half: usize) -> Vec<f32> {
    let (lo, hi) = (k.saturating_sub(half), (k + half + 1).min(diffs.len()));
    let mut window = Vec::with_capacity(hi - lo);
    (0..diffs[k].len())
        .map(|p| {
            window.clear();
            window.extend(diffs[lo..hi].iter().map(|d| d[p]));
            window.sort_by(|a, b| a.total_cmp(b));
            diffs[k][p] - window[window.len() / 2]
        })
        .collect()
}

/// Laser peaks in a `width` × `height` image of the laser difference: continuous image points
/// (u, v), at most one per column.
pub fn laser_points(diff: &[f32], width: usize, height: usize) -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    let mut col = vec![0f64; height];
    for i in 0..width {
        for (j, c) in col.iter_mut().enumerate() {
            *c = diff[j * width + i] as f64;
        }
        if let Some(v) = column_peak(&col) {
            out.push((i as f64 + 0.5, v + 0.5));
        }
    }
    out
}

/// The sub-pixel row of the clear peak of one column's laser difference, if any.
fn column_peak(col: &[f64]) -> Option<f64> {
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
    let vmax = col[jmax] - base(jmax);
    let b0 = base(jmax);
    let (a, b, c) = (col[jmax - 1] - b0, vmax, col[jmax + 1] - b0);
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

/// The laser plane's offset along n̂ in one frame, from its image points.
pub fn frame_laser(camera: &Camera, beta_rad: f64, points: &[(f64, f64)], s: &LightSettings) -> FrameLaser {
    let min_points = s.min_points.max(camera.width() / 10);
    let n = crate::capture::light::across_dir(beta_rad);
    let offsets: Vec<f64> = points
        .iter()
        .filter_map(|&(u, v)| camera.point_on_plane(u, v, 0.0))
        .map(|p| p.dot(&n))
        .collect();
    let toward = offsets
        .iter()
        .sum::<f64>()
        .mul_add(-1.0 / offsets.len().max(1) as f64, camera.position_mm.dot(&n))
        .signum();
    let mode = offset_mode(&offsets, s.mode_half_width_mm, toward);
    let (offset_mm, inliers) = match mode {
        Some((m, k)) if k >= min_points => (Some(m), k),
        Some((_, k)) => (None, k),
        None => (None, 0),
    };
    FrameLaser {
        offset_mm,
        columns: points.len(),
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

/// Finds the laser in every frame of the pass and fits the light's motion.
pub fn calibrate_light(capture: &Capture, s: &LightSettings, progress: &(dyn Fn(u64) + Sync)) -> Result<LightMotion> {
    use rayon::prelude::*;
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
    let channel = capture.laser.as_ref().map_or(0, |l| l.channel);
    let (w, h) = (capture.camera.width(), capture.camera.height());
    let done = std::sync::atomic::AtomicU64::new(0);
    let diffs = pass
        .frames
        .par_iter()
        .enumerate()
        .map(|(k, path)| -> Result<Vec<f32>> {
            if crate::interrupted() {
                return Err(LlsError::Interrupted);
            }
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
            progress(done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1);
            Ok(laser_difference(&frame, channel))
        })
        .collect::<Result<Vec<_>>>()?;
    let frames: Vec<FrameLaser> = (0..diffs.len())
        .into_par_iter()
        .map(|k| {
            let pts = laser_points(&moving_part(&diffs, k, s.background_half_frames), w, h);
            frame_laser(&capture.camera, beta, &pts, s)
        })
        .collect();
    let (t, y): (Vec<f64>, Vec<f64>) = frames
        .iter()
        .enumerate()
        .filter_map(|(k, f)| f.offset_mm.map(|o| (k as f64, o)))
        .unzip();
    if t.len() < s.min_frames.max(3) {
        let first = pass.frames.first().cloned().unwrap_or_default();
        return Err(LlsError::Frame {
            file: first,
            pass: pass.name.clone(),
            frame: 0,
            problem: format!(
                "the laser was found in only {} of {} frames (at least {} needed): is the laser on, in view \
                 and in the manifest's laser channel?",
                t.len(),
                frames.len(),
                s.min_frames.max(3)
            ),
        });
    }
    let (s0, v, sigma, used) = robust_line(&t, &y, 1.5, s.gross_mm);
    let rejected: Vec<usize> = t.iter().zip(&used).filter(|p| !p.1).map(|p| *p.0 as usize).collect();
    let mut frames = frames;
    for &k in &rejected {
        frames[k].offset_mm = None;
    }
    let limit = s.slip_mm.max(6.0 * sigma);
    let mut outliers = Vec::new();
    let mut sq = (0.0, 0usize);
    for ((&tk, &yk), _) in t.iter().zip(&y).zip(&used).filter(|p| *p.1) {
        let r = yk - s0 - v * tk;
        if r.abs() > limit {
            outliers.push((tk as usize, r));
        } else {
            sq = (sq.0 + r * r, sq.1 + 1);
        }
    }
    // An off-line frame that saw the laser in fewer than half the usual columns (the line leaving
    // the view, or only on the object) is a doubtful detection, not a slip.
    let mut counts: Vec<usize> = frames
        .iter()
        .filter(|f| f.offset_mm.is_some())
        .map(|f| f.inliers)
        .collect();
    counts.sort_unstable();
    let usual = counts.get(counts.len() / 2).copied().unwrap_or(0);
    let mut rejected = rejected;
    outliers.retain(|&(k, _)| {
        let weak = 2 * frames[k].inliers < usual;
        if weak {
            rejected.push(k);
            frames[k].offset_mm = None;
        }
        !weak
    });
    rejected.sort_unstable();
    let rms_mm = (sq.0 / sq.1.max(1) as f64).sqrt();
    let x = pass.light_xz_mm.first().map_or(0.0, |c| c[0]);
    let d = capture.rig.laser_offset_mm;
    let z_of = |s_laser: f64| (s_laser + d - x * beta.sin()) / beta.cos();
    let light_xz_mm = frames
        .iter()
        .enumerate()
        .map(|(k, f)| {
            let line = s0 + v * k as f64;
            let own = outliers.iter().any(|o| o.0 == k);
            [x, z_of(if own { f.offset_mm.unwrap_or(line) } else { line })]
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
        let v = column_peak(&col).unwrap();
        assert!((v - centre).abs() < 0.03, "{v}");
        let flat: Vec<f64> = (0..60).map(|j| 0.1 + 0.001 * j as f64).collect();
        assert!(column_peak(&flat).is_none());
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
