//! The maps' float OpenEXR files: written (RLE, blocks in order, atomically) and read back.

use super::maps_err;
use crate::{LlsError, Result};
use std::path::Path;

/// Writes a linear RGB float image as a 32-bit float OpenEXR file (channels R, G, B), atomically.
pub fn write_rgb_exr(path: &Path, width: usize, height: usize, rgb: &[[f32; 3]]) -> Result<()> {
    use exr::prelude::*;
    check_len(path, width, height, rgb.len())?;
    // The encoder reads the pixels through a closure: no per-channel copies of a map.
    let channels = SpecificChannels::rgb(|p: Vec2<usize>| {
        let v = rgb[p.y() * width + p.x()];
        (v[0], v[1], v[2])
    });
    let image = Image::from_encoded_channels((width, height), exr_encoding(), channels);
    crate::atomic::write_with(path, |w| image.write().to_buffered(w).map_err(|e| exr_error(path, e)))
}

/// Writes a single-channel float image (channel Y) as OpenEXR, atomically.
pub(super) fn write_gray_exr(path: &Path, width: usize, height: usize, values: &[f32]) -> Result<()> {
    use exr::prelude::*;
    check_len(path, width, height, values.len())?;
    let channels = SpecificChannels::build()
        .with_channel("Y")
        .with_pixel_fn(|p: Vec2<usize>| (values[p.y() * width + p.x()],));
    let image = Image::from_encoded_channels((width, height), exr_encoding(), channels);
    crate::atomic::write_with(path, |w| image.write().to_buffered(w).map_err(|e| exr_error(path, e)))
}

/// RLE: the deflate of SMALL_LOSSLESS costs seconds on a full-resolution fit for ~2× on disk.
/// Blocks in increasing order: the blocks are compressed in parallel, and without an order the
/// file's bytes would differ from run to run (the pixels would not).
fn exr_encoding() -> exr::prelude::Encoding {
    exr::prelude::Encoding {
        line_order: exr::prelude::LineOrder::Increasing,
        ..exr::prelude::Encoding::FAST_LOSSLESS
    }
}

/// Fails unless `len` pixels make a `width`×`height` image.
pub(super) fn check_len(path: &Path, width: usize, height: usize, len: usize) -> Result<()> {
    if width == 0 || height == 0 || len != width * height {
        return Err(LlsError::Image {
            file: path.to_path_buf(),
            problem: format!("{len} pixels do not make a {width}×{height} image"),
        });
    }
    Ok(())
}

fn exr_error(path: &Path, e: exr::error::Error) -> LlsError {
    LlsError::Image {
        file: path.to_path_buf(),
        problem: format!("cannot encode OpenEXR: {e}"),
    }
}

/// Reads the named channels of an EXR file, checking its size is `width` × `height`.
pub(super) fn read_exr_channels(path: &Path, width: usize, height: usize, names: &[&str]) -> Result<Vec<Vec<f32>>> {
    if !path.is_file() {
        return Err(maps_err(path, "not found"));
    }
    let image = exr::prelude::read_first_flat_layer_from_file(path)
        .map_err(|e| maps_err(path, format!("cannot read OpenEXR: {e}")))?;
    let layer = &image.layer_data;
    let (fw, fh) = (layer.size.width(), layer.size.height());
    if (fw, fh) != (width, height) {
        return Err(maps_err(
            path,
            format!("image is {fw}×{fh}, the manifest says {width}×{height}"),
        ));
    }
    names
        .iter()
        .map(|name| {
            let ch = layer
                .channel_data
                .list
                .iter()
                .find(|c| c.name.eq(name))
                .ok_or_else(|| {
                    let have: Vec<String> = layer.channel_data.list.iter().map(|c| c.name.to_string()).collect();
                    maps_err(path, format!("no channel `{name}` (found {})", have.join(", ")))
                })?;
            let v: Vec<f32> = ch.sample_data.values_as_f32().collect();
            if v.len() != width * height {
                return Err(maps_err(path, format!("channel `{name}` has {} samples", v.len())));
            }
            Ok(v)
        })
        .collect()
}
