//! Why no pixel of the calibration strip could be used, when the reason is the pass itself
//! (issue 19): a sweep too short, a step too small or of the wrong sign leaves the strip's
//! windows (§6.2) outside the frames, and the message must say so and name the pass's fields,
//! not blame the region.

use super::accumulate::PassAccumulator;
use crate::capture::{Capture, Pass, PixelRect};
use crate::LlsError;

/// The error for a strip none of whose pixels is usable because the pass does not cover it
/// (each pixel either unregistered or with its window outside the pass); None when some pixel
/// failed for another reason (clipped). `acc` holds the pixels of `acc_rect`, which contains
/// `strip`.
pub fn strip_outside_pass(
    capture: &Capture,
    pass: &Pass,
    acc: &PassAccumulator,
    strip: &PixelRect,
    acc_rect: &PixelRect,
) -> Option<LlsError> {
    let uncovered = (0..strip.len()).all(|q| {
        let (i, j) = strip.pixel(q);
        let p = (j - acc_rect.y0 as usize) * acc_rect.width as usize + (i - acc_rect.x0 as usize);
        let st = acc.status(p);
        !st.surface || st.outside_pass
    });
    if !uncovered {
        return None;
    }
    let k = capture.passes.iter().position(|p| std::ptr::eq(p, pass)).unwrap_or(0);
    let (a, b) = (pass.light_xz_mm[0], pass.light_xz_mm[pass.frame_count() - 1]);
    Some(LlsError::manifest(
        capture.root.join(crate::capture::MANIFEST_NAME),
        format!("pass[{k}]"),
        format!(
            "pass `{}` does not cover the calibration region: its {} frames move the tube from \
             (x, z) = ({:.3}, {:.3}) to ({:.3}, {:.3}) mm, and the region's analysis windows lie outside that \
             sweep (check the pass's frames and light_start_mm/light_step_mm or light_positions_mm)",
            pass.name,
            pass.frame_count(),
            a[0],
            a[1],
            b[0],
            b[1]
        ),
    ))
}
