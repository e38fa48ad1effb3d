//! Step 4 of [`super`]: the gantry's motion s(t) = s₀ + v·t fitted robustly, and every other
//! frame judged against it (slip, misdetection, laser off y = 0).

use super::offsets::Sample;
use super::{FrameLaser, LightSettings};
use crate::metrics::upper_median;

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

/// Step 4: how far frame `k`'s samples lie off the line, compared column by column with the
/// nearest reference frames' samples (up to 3 either side, within 8 frames): a raised point
/// is as far off the line in the neighbouring frames (the height field is continuous), a slip
/// moves every sample. Returns the median difference and the number of samples compared.
pub(super) fn frame_shift(
    samples: &[Sample],
    by_column: &[Vec<(usize, f64)>],
    k: usize,
    line: f64,
) -> Option<(f64, usize)> {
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
            Some(p.offset_mm - line - upper_median(&mut r)?)
        })
        .collect();
    let count = shifts.len();
    Some((upper_median(&mut shifts)?, count))
}

/// Step 4's verdicts on the frames that are not the reference.
pub(super) struct Verdicts {
    /// Gantry slips: (frame, its offset from the line, mm).
    pub outliers: Vec<(usize, f64)>,
    /// Misdetections (far off the line, or off it with too few points).
    pub rejected: Vec<usize>,
    /// The laser seen off y = 0 only: consistent with the line, not used.
    pub off_plane: Vec<usize>,
    /// RMS residual of the reference frames, mm.
    pub rms_mm: f64,
}

/// Step 4: every frame that is not the reference compared with its neighbours — a slip (its
/// offset kept in `frames`), a misdetection, or the laser seen off y = 0 only (consistent with
/// the line, nothing to place it by); their offsets are cleared in `frames` but for the slips.
pub(super) fn classify_frames(
    samples: &[Vec<Sample>],
    frames: &mut [FrameLaser],
    reference: &[bool],
    line: &dyn Fn(usize) -> f64,
    width: usize,
    min_points: usize,
    s: &LightSettings,
) -> Verdicts {
    let n = samples.len();
    let mut by_column: Vec<Vec<(usize, f64)>> = vec![Vec::new(); width];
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
    let slip_limit = s
        .slip_mm
        .max(6.0 * 1.4826 * upper_median(&mut of_reference).unwrap_or(0.0));
    let mut counts: Vec<f64> = (0..n)
        .filter(|&k| reference[k])
        .filter_map(|k| shifts[k].map(|d| d.1 as f64))
        .collect();
    let usual = upper_median(&mut counts).unwrap_or(0.0);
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
    Verdicts {
        outliers,
        rejected,
        off_plane,
        rms_mm: (sq.0 / sq.1.max(1) as f64).sqrt(),
    }
}
