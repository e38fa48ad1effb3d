//! PNG encoding for the exporters: 8-bit sRGB / linear and 16-bit linear code values, to bytes.

use crate::{LlsError, Result};
use image::ImageEncoder;
use std::path::Path;

/// Linear [0, 1] → sRGB-encoded [0, 1] (NaN → 0).
pub fn srgb_encode(l: f32) -> f32 {
    let l = if l.is_nan() { 0.0 } else { l.clamp(0.0, 1.0) };
    if l <= 0.003_130_8 {
        12.92 * l
    } else {
        1.055 * l.powf(1.0 / 2.4) - 0.055
    }
}

/// [0, 1] → 0..=255 (NaN → 0).
pub fn to_u8(v: f32) -> u8 {
    if v.is_nan() {
        0
    } else {
        (v.clamp(0.0, 1.0) * 255.0).round() as u8
    }
}

/// [0, 1] → 0..=65535 (NaN → 0).
pub fn to_u16(v: f32) -> u16 {
    if v.is_nan() {
        0
    } else {
        (v.clamp(0.0, 1.0) * 65535.0).round() as u16
    }
}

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
