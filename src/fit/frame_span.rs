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

/// The most rows one frame of the passes fitted needs over the whole image, or the frame's
/// height where that cannot be bounded (a laser, no registered pixel).
pub fn window_rows(capture: &Capture, s: &FitSettings) -> usize {
    let (w, h) = (capture.camera.width(), capture.camera.height());
    if capture.laser.is_some() || h <= 2 * ROW_STEP {
        return h;
    }
    let passes: Vec<usize> = match s.pass {
        Some(p) => vec![p],
        None => (0..capture.passes.len()).collect(),
    };
    let a = s.tables.near_half_width;
    let mut most = 0;
    for p in passes {
        let Some(spans) = row_spans(capture, p, a, w, h) else {
            return h;
        };
        most = most.max(widest_frame(&spans, capture.passes[p].frame_count()));
    }
    (most + 2 * ROW_STEP).min(h)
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

/// The most rows between the first and the last sampled row that one of `n` frames falls in.
fn widest_frame(spans: &[(usize, i32, i32)], n: usize) -> usize {
    let mut hull = vec![(usize::MAX, 0usize); n];
    for &(j, lo, hi) in spans {
        for f in lo.max(0)..=hi.min(n as i32 - 1) {
            let e = &mut hull[f as usize];
            *e = (e.0.min(j), e.1.max(j));
        }
    }
    hull.iter()
        .filter(|e| e.0 <= e.1)
        .map(|e| e.1 - e.0 + 1)
        .max()
        .unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_widest_frame_spans_the_rows_it_falls_in() {
        // Row 0 reaches frames 0–4, row 8 frames 3–9, row 16 frames 8–12.
        let spans = [(0, 0, 4), (8, 3, 9), (16, 8, 12)];
        assert_eq!(widest_frame(&spans, 13), 9);
        // Frames past the pass are not counted; a row reaching none adds nothing.
        assert_eq!(widest_frame(&[(0, -5, -1), (8, 20, 30)], 13), 0);
        assert_eq!(widest_frame(&[(0, 0, 2), (40, 2, 2)], 13), 41);
    }
}
