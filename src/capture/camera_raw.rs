//! Camera raw frames (DNG, CR2, CR3, NEF, ARW, RAF, ORF, RW2, PEF, …) decoded as linear RGB.
//!
//! Paper §3 calibrates the D60's response curve because its photographs are JPEGs; a raw file is
//! the sensor's own linear counts, so no response curve is needed (a raw capture's
//! `camera.response.kind` must be `"linear"`). Decoding is `rawler`'s (LGPL-2.1, behind the
//! default cargo feature `raw`): the file's black and white levels rescale the counts to
//! [0, 1] (1 = the white level), the colour filter array is demosaiced (PPG for Bayer sensors,
//! bilinear for X-Trans), and the frame is the sensor's active area. No white balance and no
//! colour matrix are applied: the samples stay in the camera's own linear RGB, whose per-channel
//! scale the diffuse calibration strip takes out like any camera's (§4.1). The result is
//! stored as 16-bit linear samples (1/65535 is finer than any sensor's 12–14-bit counts), so a
//! raw frame clips where its white level is, like any integer frame
//! ([`super::Capture::clip_level`]).
//!
//! `rawler` can panic on files it does not expect; every call into it is caught and reported as
//! an error naming the file. A frame's header check ([`raw_header`]) reads the metadata only.

use std::path::Path;

/// File extensions (lower case) read as camera raw.
pub const RAW_EXTENSIONS: [&str; 20] = [
    "dng", "cr2", "cr3", "crw", "nef", "nrw", "arw", "srf", "sr2", "raf", "orf", "rw2", "pef", "srw", "3fr", "iiq",
    "erf", "mrw", "kdc", "mef",
];

/// Whether `path`'s extension names a camera raw format.
pub fn is_raw_path(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| RAW_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()))
}

/// A decoded raw frame: interleaved RGB, 16-bit linear (65535 = the white level).
#[derive(Clone, Debug, PartialEq)]
pub struct RawRgb16 {
    /// Width of the active area, pixels.
    pub width: usize,
    /// Height of the active area, pixels.
    pub height: usize,
    /// Interleaved linear RGB samples, row-major.
    pub rgb: Vec<u16>,
}

/// Linear samples in [0, 1] (more where a channel exceeds its white level) → 16-bit codes.
#[cfg_attr(not(feature = "raw"), allow(dead_code))]
fn to_u16(v: f32) -> u16 {
    (v.clamp(0.0, 1.0) * 65535.0).round() as u16
}

/// Runs `f`, turning a panic inside `rawler` into the problem in words.
#[cfg_attr(not(feature = "raw"), allow(dead_code))]
fn guarded<T>(f: impl FnOnce() -> Result<T, String>) -> Result<T, String> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(f))
        .unwrap_or_else(|_| Err("the raw decoder failed on this file (an unsupported or damaged raw file)".into()))
}

#[cfg(feature = "raw")]
mod decode {
    use super::{guarded, to_u16, RawRgb16};
    use rawler::decoders::RawDecodeParams;
    use rawler::imgop::develop::{Intermediate, ProcessingStep, RawDevelop};
    use rawler::rawsource::RawSource;
    use std::path::Path;

    /// The file's raw image (`dummy`: its metadata only, no pixel decoded).
    fn raw_image(path: &Path, dummy: bool) -> Result<rawler::RawImage, String> {
        let src = RawSource::new(path).map_err(|e| format!("cannot read: {e}"))?;
        let decoder = rawler::get_decoder(&src).map_err(|e| format!("not a raw file lls can read: {e}"))?;
        decoder
            .raw_image(&src, &RawDecodeParams::default(), dummy)
            .map_err(|e| format!("cannot decode the raw image: {e}"))
    }

    /// Width and height of the frame [`read`] returns: the sensor's active area.
    pub fn header(path: &Path) -> Result<(u32, u32), String> {
        guarded(|| {
            let raw = raw_image(path, true)?;
            let (w, h) = raw.active_area.map_or((raw.width, raw.height), |r| (r.d.w, r.d.h));
            Ok((w as u32, h as u32))
        })
    }

    /// The whole frame, linear RGB.
    pub fn read(path: &Path) -> Result<RawRgb16, String> {
        guarded(|| {
            let raw = raw_image(path, false)?;
            let develop = RawDevelop::new_with(&[
                ProcessingStep::Rescale,
                ProcessingStep::Demosaic,
                ProcessingStep::CropActiveArea,
            ]);
            let img = develop
                .develop_intermediate(&raw)
                .map_err(|e| format!("cannot develop the raw image: {e}"))?;
            let (width, height) = (img.dim().w, img.dim().h);
            let rgb: Vec<u16> = match img {
                Intermediate::ThreeColor(p) => p.data.iter().flat_map(|px| px.map(to_u16)).collect(),
                Intermediate::Monochrome(p) => p.data.iter().flat_map(|&v| [to_u16(v); 3]).collect(),
                Intermediate::FourColor(_) => {
                    return Err("a four-colour (CYGM / RGBE) sensor: lls reads RGB and monochrome raw files".into())
                }
            };
            Ok(RawRgb16 { width, height, rgb })
        })
    }
}

#[cfg(not(feature = "raw"))]
mod decode {
    use super::RawRgb16;
    use std::path::Path;

    const MISSING: &str = "a camera raw file, but this lls was built without the `raw` feature";

    pub fn header(_path: &Path) -> Result<(u32, u32), String> {
        Err(MISSING.into())
    }

    pub fn read(_path: &Path) -> Result<RawRgb16, String> {
        Err(MISSING.into())
    }
}

/// Width and height of the raw frame at `path` (the sensor's active area), from its metadata.
pub fn raw_header(path: &Path) -> Result<(u32, u32), String> {
    decode::header(path)
}

/// Decodes the raw frame at `path` into linear RGB (see the module docs).
pub fn read_raw_rgb16(path: &Path) -> Result<RawRgb16, String> {
    decode::read(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn raw_extensions_are_recognised_in_any_case() {
        assert!(is_raw_path(Path::new("a/b/f0001.DNG")));
        assert!(is_raw_path(Path::new("x.cr3")));
        assert!(!is_raw_path(Path::new("x.tif")));
        assert!(!is_raw_path(Path::new("dng")));
    }

    #[test]
    fn samples_map_to_16_bit_codes_with_clamping() {
        assert_eq!(to_u16(0.0), 0);
        assert_eq!(to_u16(-0.01), 0);
        assert_eq!(to_u16(1.0), 65535);
        assert_eq!(to_u16(1.7), 65535);
        assert_eq!(to_u16(0.5), 32768);
    }

    #[test]
    fn a_panic_in_the_decoder_is_an_error() {
        let e = guarded::<()>(|| panic!("boom")).unwrap_err();
        assert!(e.contains("raw decoder failed"), "{e}");
    }

    #[test]
    fn garbage_named_dng_is_an_error_not_a_panic() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("bad.dng");
        std::fs::write(&p, b"II*\0garbage that is no raw file at all").unwrap();
        assert!(raw_header(&p).is_err());
        assert!(read_raw_rgb16(&p).is_err());
    }
}
