//! The laser's pixel footprint in §7.1's heights (issue 26).
//!
//! A pixel records the laser line over its whole footprint on the surface, so the frame at which
//! its trace peaks is the crossing of the footprint's brightness-weighted centroid, not of its
//! centre's point (what §7.1 intersects with the laser plane). Two consequences, each handled
//! here from the fitter's own data (the peaks and the line's brightness, never the simulator):
//!
//! - **A brightness step inside the footprint** (a material edge, or the incidence changing at a
//!   sloped edge) moves the centroid towards the bright side. Along each image axis the pixel's
//!   footprint is taken as a step between its two neighbours' brightnesses L_a and L_b: the
//!   pixel's own L_c puts the step at fraction f = (L_c − L_a) / (L_b − L_a) of the pixel, and
//!   the weighted centroid then lies f (1 − f) (L_b − L_a) / (2 L_c) pixels from the centre
//!   (a box of unit width, L_a over 1 − f of it, L_b over the rest). The camera ray through that
//!   offset is intersected with the laser plane instead of the centre's, and the height moved
//!   back to the centre along the displacement's gradient (central differences).
//! - **A kink or a step inside the footprint** (a plate's 16.7° edge meeting the flat; seen
//!   nearly edge-on, a sloped edge is a step in the image): the laser measures the footprint's
//!   mean height. A box filter of unit width over a kink of slope change Δ at e ∈ [0, ½] from
//!   the centre moves the centre's value by Δ (½ − e)² / 2, at most 1/6 of the filtered values'
//!   second difference Δ ((1 − e) − (½ − e)²) there; over a step of height H at e it moves it
//!   by H (½ − |e|) or H (½ + |e|) on the other side, at most the largest of the three second
//!   differences at the pixel and its two neighbours (H (½ − e), 2 H e, H (½ + e)). So the bound
//!   taken is the largest second difference of the heights along u or v at the pixel and its
//!   neighbours along that axis (the step's, which covers the kink's). Where that bound, or the
//!   step correction itself, exceeds [`LASER_EDGE_TOLERANCE_MM`], the pixel is flagged
//!   `LASER_EDGE`. Its height is the footprint's, the best the laser gives there, except where
//!   the correction itself is beyond the tolerance: then the one-step model would carry the
//!   height (a thin stroke or a corner, which it does not describe, gives such corrections: on
//!   the manuscript they tilted two valid normals 14° and 23°), and the centre's reading is kept.
//!
//! Known limit: the bound is not noise-aware (heights' noise of 0.01 mm gives second
//! differences near the tolerance, so a noisy capture flags many pixels; informational only).
//!
//! Deviations: one straight step per axis (a corner of two edges inside a pixel is corrected
//! per axis); the brightness is the line's trace summed over ±3 frames around its peak.

use super::laser::point_from_laser;
use crate::capture::{Camera, LightRig, Pass};

/// The accuracy §7.1's heights are held to (issue 26: displacement p99 ≤ 0.03 mm): a pixel whose
/// footprint's kink, or brightness step, may move its height by more is flagged `LASER_EDGE`.
pub const LASER_EDGE_TOLERANCE_MM: f64 = 0.03;

/// One pixel's laser peak: the fractional frame and the line's brightness there.
#[derive(Clone, Copy, Debug)]
pub struct LaserPeak {
    /// The frame at which the trace peaks (sub-frame).
    pub frame: f64,
    /// The line's brightness: its baseline-free trace summed around the peak.
    pub brightness: f32,
}

/// The heights (mm, None where no peak or out of range) of every pixel from its `peaks`, with the
/// footprint's brightness step corrected, and whether each is flagged `LASER_EDGE`.
pub fn footprint_heights(
    camera: &Camera,
    rig: &LightRig,
    pass: &Pass,
    peaks: &[Option<LaserPeak>],
    range_mm: (f64, f64),
) -> (Vec<Option<f32>>, Vec<bool>) {
    let (w, h) = (camera.width(), camera.height());
    let in_range = |y: f64| y > range_mm.0 - 1e-6 && y < range_mm.1 + 1e-6;
    let at = |k: usize, du: f64, dv: f64| -> Option<f64> {
        let p = peaks[k]?;
        let (u, v) = ((k % w) as f64 + 0.5 + du, (k / w) as f64 + 0.5 + dv);
        point_from_laser(camera, rig, pass, u, v, p.frame).map(|p| p.y)
    };
    let centre: Vec<Option<f64>> = (0..w * h).map(|k| at(k, 0.0, 0.0).filter(|&y| in_range(y))).collect();
    // Along one axis: (the neighbours before and after k, when both are in the image).
    let pair = |k: usize, axis: usize| -> Option<(usize, usize)> {
        let (i, j) = (k % w, k / w);
        match axis {
            0 => (i > 0 && i + 1 < w).then(|| (k - 1, k + 1)),
            _ => (j > 0 && j + 1 < h).then(|| (k - w, k + w)),
        }
    };
    let brightness = |k: usize| peaks[k].map(|p| p.brightness as f64);
    let offset = |k: usize, axis: usize| -> f64 {
        let (Some((a, b)), Some(lc)) = (pair(k, axis), brightness(k)) else {
            return 0.0;
        };
        let (Some(la), Some(lb)) = (brightness(a), brightness(b)) else {
            return 0.0;
        };
        if !(lc > 0.0 && la > 0.0 && lb > 0.0) || la == lb {
            return 0.0;
        }
        let f = ((lc - la) / (lb - la)).clamp(0.0, 1.0);
        f * (1.0 - f) * (lb - la) / (2.0 * lc)
    };
    let gradient = |k: usize, axis: usize| -> f64 {
        pair(k, axis)
            .and_then(|(a, b)| Some(0.5 * (centre[b]? - centre[a]?)))
            .unwrap_or(0.0)
    };
    let mut flagged = vec![false; w * h];
    let corrected: Vec<Option<f64>> = (0..w * h)
        .map(|k| {
            let y0 = centre[k]?;
            let (du, dv) = (offset(k, 0), offset(k, 1));
            if du == 0.0 && dv == 0.0 {
                return Some(y0);
            }
            let y = at(k, du, dv)? - gradient(k, 0) * du - gradient(k, 1) * dv;
            // A correction beyond the tolerance means the one-step model carries the height
            // (a thin stroke or a corner breaks it): not trusted, the centre's reading is kept.
            if (y - y0).abs() > LASER_EDGE_TOLERANCE_MM {
                flagged[k] = true;
                return Some(y0);
            }
            Some(y).filter(|&y| in_range(y))
        })
        .collect();
    let second = |k: usize, axis: usize| -> f64 {
        pair(k, axis)
            .and_then(|(a, b)| Some((corrected[a]? - 2.0 * corrected[k]? + corrected[b]?).abs()))
            .unwrap_or(0.0)
    };
    for (k, flag) in flagged.iter_mut().enumerate() {
        // The largest second difference along either axis at k and its two neighbours there.
        let bound = (0..2)
            .map(|axis| {
                let near = pair(k, axis).map_or(0.0, |(a, b)| second(a, axis).max(second(b, axis)));
                near.max(second(k, axis))
            })
            .fold(0.0, f64::max);
        if corrected[k].is_some() && bound > LASER_EDGE_TOLERANCE_MM {
            *flag = true;
        }
    }
    (corrected.iter().map(|y| y.map(|y| y as f32)).collect(), flagged)
}
