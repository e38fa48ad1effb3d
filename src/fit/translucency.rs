//! §8: the translucency map, ρ_trans per channel, from the backlit and the empty light-box
//! photographs (their ratio where the light box is lit).

use super::run::manifest_path;
use crate::capture::frames::{read_linear, LinearFrame};
use crate::capture::{Capture, PixelRect};
use crate::{LlsError, Result};

/// The translucency of `tile`'s pixels: backlit over light box per channel (0 where the light
/// box is dark).
pub(super) fn translucency_map(
    capture: &Capture,
    backlit: &std::path::Path,
    lightbox: &std::path::Path,
    tile: &PixelRect,
) -> Result<Vec<[f32; 3]>> {
    let (w, h) = (capture.camera.width(), capture.camera.height());
    let read = |p: &std::path::Path, field: &str| -> Result<LinearFrame> {
        let f = read_linear(p, &capture.response)
            .map_err(|e| LlsError::manifest(manifest_path(capture), field, e.to_string()))?;
        if f.width != w || f.height != h {
            return Err(LlsError::manifest(
                manifest_path(capture),
                field,
                format!(
                    "{}: expected {w}×{h} pixels, found {}×{}",
                    p.display(),
                    f.width,
                    f.height
                ),
            ));
        }
        Ok(f)
    };
    super::stream::wait_for_frame(backlit)?;
    super::stream::wait_for_frame(lightbox)?;
    let (b, l) = (
        read(backlit, "translucency.backlit")?,
        read(lightbox, "translucency.lightbox")?,
    );
    Ok((0..tile.len())
        .map(|p| {
            let (i, j) = tile.pixel(p);
            let k = j * w + i;
            [0, 1, 2].map(|c| {
                if l.rgb[3 * k + c] > 1e-4 {
                    b.rgb[3 * k + c] / l.rgb[3 * k + c]
                } else {
                    0.0
                }
            })
        })
        .collect())
}
