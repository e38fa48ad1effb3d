//! The camera's response: how encoded pixel values map to linear radiance (§4.2: "Since our
//! camera is radiometrically calibrated, we assume the I_{u,v}(t) to be proportional to scene
//! radiance").
//!
//! `linear` (raw/EXR/linear TIFF), `srgb` (the IEC 61966-2-1 curve), or a tabulated curve: a list
//! of linear values for encoded values evenly spaced over [0, 1], interpolated linearly (what
//! `lls calibrate response` will write). Encoded values are normalised to [0, 1] (8-bit / 255,
//! 16-bit / 65535); linear values are relative (1 = the linear value of the largest code).

/// A camera response curve.
#[derive(Clone, Debug, PartialEq)]
pub enum Response {
    /// Encoded values are linear already (raw, EXR, linear TIFF).
    Linear,
    /// The sRGB curve of IEC 61966-2-1.
    Srgb,
    /// Linear value at encoded value i/(n−1), i = 0..n; increasing.
    Table(Vec<f64>),
}

impl Response {
    /// Encoded value in [0, 1] → linear value.
    pub fn to_linear(&self, e: f64) -> f64 {
        match self {
            Response::Linear => e,
            Response::Srgb => srgb_to_linear(e),
            Response::Table(t) => {
                let n = t.len();
                let x = e.clamp(0.0, 1.0) * (n - 1) as f64;
                let i = (x as usize).min(n - 2);
                let f = x - i as f64;
                t[i] + f * (t[i + 1] - t[i])
            }
        }
    }

    /// Linear value → encoded value in [0, 1] (inverse of [`Response::to_linear`]).
    pub fn to_encoded(&self, l: f64) -> f64 {
        match self {
            Response::Linear => l,
            Response::Srgb => linear_to_srgb(l),
            Response::Table(t) => {
                let n = t.len();
                if l <= t[0] {
                    return 0.0;
                }
                if l >= t[n - 1] {
                    return 1.0;
                }
                let i = t.partition_point(|&v| v <= l).clamp(1, n - 1) - 1;
                let f = if t[i + 1] > t[i] {
                    (l - t[i]) / (t[i + 1] - t[i])
                } else {
                    0.0
                };
                (i as f64 + f) / (n - 1) as f64
            }
        }
    }

    /// A lookup table from every code of a `bits`-bit image to its linear value.
    pub fn lut(&self, bits: u32) -> Vec<f32> {
        let max = ((1u32 << bits) - 1) as f64;
        (0..=(max as u32))
            .map(|c| self.to_linear(c as f64 / max) as f32)
            .collect()
    }

    /// Short name as written in manifests.
    pub fn kind(&self) -> &'static str {
        match self {
            Response::Linear => "linear",
            Response::Srgb => "srgb",
            Response::Table(_) => "table",
        }
    }
}

pub use crate::image_io::srgb::{linear_to_srgb, srgb_to_linear};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn srgb_roundtrip() {
        for i in 0..=100 {
            let l = i as f64 / 100.0;
            assert!((srgb_to_linear(linear_to_srgb(l)) - l).abs() < 1e-12);
        }
    }

    #[test]
    fn table_roundtrip_and_lut() {
        let t: Vec<f64> = (0..=32).map(|i| (i as f64 / 32.0).powf(2.2)).collect();
        let r = Response::Table(t);
        for i in 1..100 {
            let e = i as f64 / 100.0;
            assert!((r.to_encoded(r.to_linear(e)) - e).abs() < 1e-9);
        }
        let lut = Response::Srgb.lut(8);
        assert_eq!(lut.len(), 256);
        assert!((lut[255] - 1.0).abs() < 1e-6);
    }
}
