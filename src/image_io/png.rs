//! PNG encoding: 8- and 16-bit code values, to bytes (fast deflate).

use crate::{LlsError, Result};
use image::ImageEncoder;
use std::path::Path;

fn encode(what: &Path, width: usize, height: usize, raw: &[u8], ty: image::ExtendedColorType) -> Result<Vec<u8>> {
    let mut bytes = Vec::new();
    encode_into(&mut bytes, what, width, height, raw, ty)?;
    Ok(bytes)
}

fn encode_into(
    out: &mut impl std::io::Write,
    what: &Path,
    width: usize,
    height: usize,
    raw: &[u8],
    ty: image::ExtendedColorType,
) -> Result<()> {
    let err = |problem: String| LlsError::Image {
        file: what.to_path_buf(),
        problem,
    };
    let (w, h) = match (u32::try_from(width), u32::try_from(height)) {
        (Ok(w), Ok(h)) => (w, h),
        _ => return Err(err("image too large".into())),
    };
    // Fast deflate: maps previews of a full-resolution fit are tens of megapixels, and the
    // default level costs seconds each for a few percent of size.
    use image::codecs::png::{CompressionType, FilterType, PngEncoder};
    PngEncoder::new_with_quality(out, CompressionType::Fast, FilterType::Adaptive)
        .write_image(raw, w, h, ty)
        .map_err(|e| err(format!("cannot encode PNG: {e}")))
}

/// 8-bit PNG with `channels` (1, 3 or 4) interleaved code values. `what` names it in errors.
pub fn encode_u8(what: &Path, width: usize, height: usize, channels: usize, data: &[u8]) -> Result<Vec<u8>> {
    let mut bytes = Vec::new();
    encode_u8_into(&mut bytes, what, width, height, channels, data)?;
    Ok(bytes)
}

/// [`encode_u8`] streamed into `out`.
pub fn encode_u8_into(
    out: &mut impl std::io::Write,
    what: &Path,
    width: usize,
    height: usize,
    channels: usize,
    data: &[u8],
) -> Result<()> {
    let ty = match channels {
        1 => image::ExtendedColorType::L8,
        3 => image::ExtendedColorType::Rgb8,
        _ => image::ExtendedColorType::Rgba8,
    };
    encode_into(out, what, width, height, data, ty)
}

/// 16-bit PNG with `channels` (1 or 3) interleaved code values.
pub fn encode_u16(what: &Path, width: usize, height: usize, channels: usize, data: &[u16]) -> Result<Vec<u8>> {
    let ty = if channels == 1 {
        image::ExtendedColorType::L16
    } else {
        image::ExtendedColorType::Rgb16
    };
    // The encoder takes native-endian u16 samples as bytes.
    let raw: Vec<u8> = data.iter().flat_map(|v| v.to_ne_bytes()).collect();
    encode(what, width, height, &raw, ty)
}
