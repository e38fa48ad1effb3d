//! The sRGB transfer function and quantising to integer code values: the one place each is
//! written. [`srgb_encode`] is the single-precision form the previews and textures use (NaN → 0),
//! [`linear_to_srgb`] / [`srgb_to_linear`] the double-precision pair the camera responses use;
//! they are the same curve, kept in both precisions so that each caller's values are unchanged.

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

/// The sRGB transfer function, encoded → linear.
pub fn srgb_to_linear(e: f64) -> f64 {
    if e <= 0.04045 {
        e / 12.92
    } else {
        ((e + 0.055) / 1.055).powf(2.4)
    }
}

/// The sRGB transfer function, linear → encoded (clamped to [0, 1]).
pub fn linear_to_srgb(l: f64) -> f64 {
    let l = l.clamp(0.0, 1.0);
    if l <= 0.0031308 {
        12.92 * l
    } else {
        1.055 * l.powf(1.0 / 2.4) - 0.055
    }
}
