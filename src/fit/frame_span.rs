//! How many image rows one frame's windows reach at most (issue 25 §1: what a band's decoders
//! really hold), for the memory plan (`fit::budget`).
//!
//! A frame is decoded from the first row a window of the band (or of the calibration strip or
//! the noise sample's rows streamed with it) reaches in that frame down to the last
//! (`fit::pass`, `PassAccumulator::first_rows_needed`), where the format reads bands. Every
//! rectangle's windows lie near the sweep's line, so a frame's decoded rows are at most the
//! rows the whole image's windows τ ∈ [−a, 2] reach in that frame: found here from the same
//! registration the fit does (§4.2, on the plane y = 0) at every [`ROW_STEP`]th row and
//! [`COLUMNS`] columns, plus a step either side for the rows between. Not in the paper.
//! With a laser the heights are not known when the fit is planned, so the plan takes the
//! frame's whole height.

use super::accumulate::Timing;
use super::run::FitSettings;
use crate::capture::{Capture, Sweep};
use crate::registration::register_point_near;
use crate::Vec3;

/// Rows between the sampled rows.
pub const ROW_STEP: usize = 8;
/// Columns sampled per row (evenly, both edges included).
pub const COLUMNS: usize = 16;

/// What one frame's windows reach over the whole image.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FrameReach {
    /// The most image rows (0: none; no band decodes the frame).
    pub rows: usize,
}

impl FrameReach {
    /// A frame whose reach cannot be bounded: every row of a frame `height` rows high.
    pub fn whole(height: usize) -> Self {
        FrameReach { rows: height }
    }
}

/// The most rows of `reach` (per pass, per frame), or `height` where there is none.
pub fn most_rows(reach: &[Vec<FrameReach>], height: usize) -> usize {
    reach.iter().flatten().map(|r| r.rows).max().unwrap_or(height)
}

/// Per pass fitted (`s.pass`, or all in order), what each of its frames' windows reach over
/// the whole image, with [`ROW_STEP`] rows either side; every frame whole where that cannot be
/// bounded (a laser, no registered pixel). The decoders' ring holds frame f in slot f mod the
/// ring's length, and a slot keeps the largest frame it has decoded (`fit::stream`), so the
/// plan counts each slot at the rows of the frames it will hold (`fit::budget`).
pub fn frame_reach(capture: &Capture, s: &FitSettings) -> Vec<Vec<FrameReach>> {
    let (w, h) = (capture.camera.width(), capture.camera.height());
    // A pass index beyond the capture's is the fit's error to report (`--pass`), not this plan's.
    let passes: Vec<usize> = match s.pass {
        Some(p) => vec![p],
        None => (0..capture.passes.len()).collect(),
    };
    let passes: Vec<usize> = passes.into_iter().filter(|&p| p < capture.passes.len()).collect();
    let whole = |p: usize| vec![FrameReach::whole(h); capture.passes[p].frame_count()];
    if capture.laser.is_some() || h <= 2 * ROW_STEP {
        return passes.into_iter().map(whole).collect();
    }
    let a = s.tables.near_half_width;
    let mut out = Vec::with_capacity(passes.len());
    for &p in &passes {
        let Some(spans) = row_spans(capture, p, a, w, h) else {
            return passes.into_iter().map(whole).collect();
        };
        let hulls = frame_hulls(&spans, capture.passes[p].frame_count());
        out.push(hulls.into_iter().map(|r| with_margin(r, h)).collect());
    }
    out
}

/// A frame's hull of sampled rows (first, last; None: none) as its reach, [`ROW_STEP`] rows
/// either side, in a frame `h` rows high.
fn with_margin(hull: Option<(usize, usize)>, h: usize) -> FrameReach {
    match hull {
        None => FrameReach::default(),
        Some((top, bottom)) => FrameReach {
            rows: (bottom - top + 1 + 2 * ROW_STEP).min(h),
        },
    }
}

/// Per sampled row (every [`ROW_STEP`]th), the frames its windows reach (as the accumulator
/// counts them, a frame more either side), or None where no pixel registers.
fn row_spans(capture: &Capture, p: usize, a: f64, w: usize, h: usize) -> Option<Vec<(usize, i32, i32)>> {
    let (cam, pass) = (&capture.camera, &capture.passes[p]);
    let sweep = Sweep::new(pass);
    let mut hints = [0; 2];
    let mut spans = Vec::new();
    for j in (0..h).step_by(ROW_STEP).chain(std::iter::once(h - 1)) {
        let mut span = (i32::MAX, i32::MIN);
        for c in 0..COLUMNS {
            let i = c * (w - 1) / (COLUMNS - 1);
            let Some(point) = cam.point_on_plane(i as f64 + 0.5, j as f64 + 0.5, 0.0) else {
                continue;
            };
            let Some(g) = register_point_near(cam, &capture.rig, &sweep, point, Vec3::y(), &mut hints) else {
                continue;
            };
            let (lo, hi) = Timing::of(&g).frames_of(-a, 2.0);
            span = (span.0.min(lo.floor() as i32 - 1), span.1.max(hi.ceil() as i32 + 1));
        }
        if span.0 <= span.1 {
            spans.push((j, span.0, span.1));
        }
    }
    (!spans.is_empty()).then_some(spans)
}

/// Per frame of `n`, the first and the last sampled row it falls in (None: none).
fn frame_hulls(spans: &[(usize, i32, i32)], n: usize) -> Vec<Option<(usize, usize)>> {
    let mut hull = vec![(usize::MAX, 0usize); n];
    for &(j, lo, hi) in spans {
        for f in lo.max(0)..=hi.min(n as i32 - 1) {
            let e = &mut hull[f as usize];
            *e = (e.0.min(j), e.1.max(j));
        }
    }
    hull.into_iter().map(|e| (e.0 <= e.1).then_some(e)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_widest_frame_spans_the_rows_it_falls_in() {
        // Row 0 reaches frames 0–4, row 8 frames 3–9, row 16 frames 8–12.
        let spans = [(0, 0, 4), (8, 3, 9), (16, 8, 12)];
        let hulls = frame_hulls(&spans, 13);
        let rows: Vec<usize> = hulls.iter().map(|e| e.map_or(0, |(a, b)| b - a + 1)).collect();
        assert_eq!(rows, [1, 1, 1, 9, 9, 1, 1, 1, 9, 9, 1, 1, 1]);
        // Frames past the pass are not counted; a row reaching none adds nothing.
        assert_eq!(frame_hulls(&[(0, -5, -1), (8, 20, 30)], 13), vec![None; 13]);
        assert_eq!(
            frame_hulls(&[(0, 0, 2), (40, 2, 2)], 13)[..4],
            [Some((0, 0)), Some((0, 0)), Some((0, 40)), None]
        );
        // With the margin of ROW_STEP rows either side, within the frame's 30 rows.
        let reach: Vec<FrameReach> = hulls.into_iter().map(|e| with_margin(e, 30)).collect();
        assert_eq!(reach[4], FrameReach { rows: 25 });
        assert_eq!(reach[8], FrameReach { rows: 25 });
        assert_eq!(reach[12], FrameReach { rows: 17 });
        assert_eq!(with_margin(Some((0, 29)), 30), FrameReach::whole(30));
        assert_eq!(with_margin(None, 30), FrameReach::default());
        assert_eq!(most_rows(&[reach, vec![FrameReach::whole(12)]], 100), 25);
        assert_eq!(most_rows(&[], 100), 100);
    }
}
