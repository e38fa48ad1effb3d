//! The maps folder's 8-bit PNG previews: their scales (99th percentiles), the mask's colours,
//! sRGB and grey encoding.

use super::exr::check_len;
use crate::image_io::{srgb_encode, to_u8};
use crate::maps::mask;
use crate::{LlsError, Result};
use std::path::Path;

/// 1 / (99th percentile of the finite values of valid pixels, of all pixels when none is valid);
/// 1 when that is not positive (the PNG previews' and the viewer's scale).
/// `per_pixel` values belong to each pixel of `valid`.
pub fn percentile_scale(values: &[f32], valid: &[bool], per_pixel: usize) -> f64 {
    use rayon::prelude::*;
    let is_valid = |k: usize| valid.get(k / per_pixel).copied().unwrap_or(false);
    let any_valid = values.par_iter().enumerate().any(|(k, v)| v.is_finite() && is_valid(k));
    let p99 = crate::metrics::percentile_f32_where(values, |k| !any_valid || is_valid(k), 99.0);
    if p99.is_finite() && p99 > 0.0 {
        1.0 / p99
    } else {
        1.0
    }
}

/// The preview colour of a mask value: white when valid, else the colour of its first set bit.
pub(super) fn mask_colour(m: u32) -> [u8; 3] {
    if m == 0 {
        return [255, 255, 255];
    }
    if mask::is_valid(m) {
        return [235, 215, 245]; // valid, diffuse only: pale lilac
    }
    let bad = m & mask::INVALID;
    let first = 1u32 << bad.trailing_zeros();
    match first {
        mask::CLIPPED => [230, 30, 30],
        mask::OUTSIDE_PASS => [245, 150, 20],
        mask::NO_SIGNAL => [30, 60, 220],
        mask::NO_SPECULAR => [200, 40, 200],
        mask::NO_SURFACE => [0, 0, 0],
        mask::NO_LASER => [0, 150, 150],
        mask::NORMAL_FILLED => [120, 200, 60],
        _ => [128, 128, 128],
    }
}

/// Writes linear RGB × `scale` as an sRGB-encoded 8-bit PNG, atomically (values clamped to
/// [0, 1] after scaling; NaN → black).
pub fn write_png_srgb(path: &Path, width: usize, height: usize, rgb_linear: &[[f32; 3]], scale: f32) -> Result<()> {
    write_png_u8(path, width, height, &srgb_rgb(rgb_linear, scale))
}

/// sRGB code values of linear RGB × `scale` (clamped to [0, 1]; NaN → black).
pub(super) fn srgb_rgb(rgb_linear: &[[f32; 3]], scale: f32) -> Vec<[u8; 3]> {
    let enc = |v: f32| to_u8(srgb_encode(v * scale));
    rgb_linear.iter().map(|p| [enc(p[0]), enc(p[1]), enc(p[2])]).collect()
}

/// Writes 8-bit RGB code values as a PNG, atomically.
pub(super) fn write_png_u8(path: &Path, width: usize, height: usize, rgb: &[[u8; 3]]) -> Result<()> {
    check_len(path, width, height, rgb.len())?;
    let (w, h) = match (u32::try_from(width), u32::try_from(height)) {
        (Ok(w), Ok(h)) => (w, h),
        _ => {
            return Err(LlsError::Image {
                file: path.to_path_buf(),
                problem: "image too large".into(),
            })
        }
    };
    crate::atomic::write_with(path, |out| {
        crate::image_io::png::encode_u8_into(out, path, w as usize, h as usize, 3, rgb.as_flattened())
    })
}

/// Grey code values of `v` × `s` (clamped to [0, 1]; not sRGB coded).
pub(super) fn gray(v: &[f32], s: f32) -> Vec<[u8; 3]> {
    v.iter().map(|&x| [to_u8(x * s); 3]).collect()
}

/// The tangent-space code values of unit normals (see the module doc of [`super`]).
pub(super) fn normal_rgb(v: &[[f32; 3]]) -> Vec<[u8; 3]> {
    let enc = |x: f32| to_u8((x + 1.0) * 0.5);
    v.iter().map(|n| [enc(n[0]), enc(-n[2]), enc(n[1])]).collect()
}
