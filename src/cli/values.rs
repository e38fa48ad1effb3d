//! Flag values: the closed sets as value enums and the parsers and checks of compound values,
//! each error naming the flag and what was expected.

use anyhow::{bail, Context, Result};
use clap::ValueEnum;

/// A built-in target of the virtual apparatus.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum TargetArg {
    /// The flat test card of §6 (materials in strips, calibration strips).
    TestCard,
    /// The curled, embossed, translucent manuscript page of §7–§8.
    Manuscript,
    /// Issue 26's relief: a bump, embossed plates with 16.7° edges, sharp lobes on tilts (§7).
    Relief,
}

impl TargetArg {
    /// The name the library uses.
    pub fn name(self) -> &'static str {
        match self {
            TargetArg::TestCard => "test-card",
            TargetArg::Manuscript => "manuscript",
            TargetArg::Relief => "relief",
        }
    }
}

/// A reflectance model (`lls::brdf::Model`), for `lls fit --model` and `lls simulate --model`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum ModelArg {
    /// The isotropic Ward model of eq. 1 (the paper's).
    Ward,
    /// Isotropic GGX / Trowbridge–Reitz, height-correlated Smith, F = F0 = ρ_s (glTF's lobe).
    Ggx,
    /// Beckmann with Smith masking.
    Beckmann,
}

impl From<ModelArg> for lls::brdf::Model {
    fn from(m: ModelArg) -> Self {
        match m {
            ModelArg::Ward => lls::brdf::Model::Ward,
            ModelArg::Ggx => lls::brdf::Model::Ggx,
            ModelArg::Beckmann => lls::brdf::Model::Beckmann,
        }
    }
}

/// The file format of simulated frames.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum FormatArg {
    /// 8-bit PNG.
    #[value(alias = "png")]
    Png8,
    /// 16-bit PNG.
    Png16,
    /// 16-bit TIFF.
    #[value(alias = "tiff", alias = "tif")]
    Tiff16,
    /// Baseline JPEG.
    #[value(alias = "jpg")]
    Jpeg,
    /// Baseline JPEG with a restart marker at every row of blocks (read by band).
    JpegRestart,
    /// Linear float OpenEXR.
    Exr,
}

impl From<FormatArg> for lls::capture::frames::FrameFormat {
    fn from(f: FormatArg) -> Self {
        use lls::capture::frames::FrameFormat as F;
        match f {
            FormatArg::Png8 => F::Png8,
            FormatArg::Png16 => F::Png16,
            FormatArg::Tiff16 => F::Tiff16,
            FormatArg::Jpeg => F::Jpeg,
            FormatArg::JpegRestart => F::JpegRestart,
            FormatArg::Exr => F::Exr,
        }
    }
}

/// The encoding of integer frames.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum ResponseArg {
    /// Code values proportional to light.
    Linear,
    /// The sRGB transfer curve.
    Srgb,
}

impl From<ResponseArg> for lls::capture::Response {
    fn from(r: ResponseArg) -> Self {
        match r {
            ResponseArg::Linear => lls::capture::Response::Linear,
            ResponseArg::Srgb => lls::capture::Response::Srgb,
        }
    }
}

/// Two positive integers `AxB` (`sep` = 'x') or `A,B` (`sep` = ','), each at most `max`.
pub fn pair(flag: &str, s: &str, sep: char, max: usize) -> Result<(usize, usize)> {
    let parts: Vec<&str> = s.split(sep).collect();
    if parts.len() != 2 {
        bail!("--{flag}: expected two integers separated by '{sep}', found {s:?}");
    }
    let num = |t: &str| -> Result<usize> {
        let v: usize = t
            .trim()
            .parse()
            .with_context(|| format!("--{flag}: expected whole numbers, found {s:?}"))?;
        if v > max {
            bail!("--{flag}: expected at most {max}, found {v} in {s:?}");
        }
        Ok(v)
    };
    Ok((num(parts[0])?, num(parts[1])?))
}

/// An image size `WxH`, each side 1 to `max` pixels.
pub fn size(flag: &str, s: &str, max: usize) -> Result<(u32, u32)> {
    let (w, h) = pair(flag, s, 'x', max)?;
    if w == 0 || h == 0 {
        bail!("--{flag}: expected a size WxH of at least 1x1, found {s:?}");
    }
    Ok((w as u32, h as u32))
}

/// `value` of `--flag` must be a finite number in `lo..=hi` (`unit` for the message).
pub fn in_range(flag: &str, value: f64, lo: f64, hi: f64, unit: &str) -> Result<()> {
    if !(value.is_finite() && value >= lo && value <= hi) {
        bail!("--{flag}: expected a number from {lo} to {hi}{unit}, found {value}");
    }
    Ok(())
}

/// `value` of `--flag` must be a finite number above 0 and at most `hi`.
pub fn positive(flag: &str, value: f64, hi: f64, unit: &str) -> Result<()> {
    if !(value.is_finite() && value > 0.0 && value <= hi) {
        bail!("--{flag}: expected a number above 0 and at most {hi}{unit}, found {value}");
    }
    Ok(())
}

/// `value` of `--flag` must be a whole number in `lo..=hi`.
pub fn count_in(flag: &str, value: usize, lo: usize, hi: usize, what: &str) -> Result<()> {
    if !(lo..=hi).contains(&value) {
        bail!("--{flag}: expected {lo} to {hi} {what}, found {value}");
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pairs_name_the_flag() {
        assert_eq!(pair("pixel", "3,4", ',', 100).unwrap(), (3, 4));
        let e = pair("size", "3x", 'x', 100).unwrap_err().to_string();
        assert!(e.contains("--size"), "{e}");
        assert!(pair("size", "3x-4", 'x', 100).is_err());
        assert!(pair("size", "300x4", 'x', 100).is_err());
        assert!(size("size", "0x4", 100).is_err());
    }

    #[test]
    fn ranges_refuse_nan_and_infinity() {
        assert!(in_range("tilt", f64::NAN, 0.0, 80.0, "°").is_err());
        assert!(positive("exposure", f64::INFINITY, 1e6, "").is_err());
        assert!(positive("exposure", -1.0, 1e6, "").is_err());
        assert!(positive("exposure", 0.5, 1e6, "").is_ok());
    }
}
