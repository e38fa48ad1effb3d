//! Exposure times from a photograph's EXIF (`ExposureTime`, tag 0x829A, in seconds), for the
//! response recovery of Debevec & Malik 1997 (paper §3: the camera's response from an exposure
//! bracket). Read by `kamadak-exif` from JPEG, TIFF, PNG, WebP or HEIF containers.

use crate::{LlsError, Result};
use std::path::Path;

/// The exposure time of the photograph at `path`, seconds. Fails, naming the file, when it has no
/// EXIF or no positive `ExposureTime`.
pub fn exposure_time_s(path: &Path) -> Result<f64> {
    let problem = |p: String| LlsError::Calibration {
        file: path.to_path_buf(),
        problem: p,
    };
    let file = std::fs::File::open(path).map_err(|e| LlsError::io(path, e))?;
    let exif = exif::Reader::new()
        .read_from_container(&mut std::io::BufReader::new(file))
        .map_err(|e| problem(format!("no exposure time: the photograph has no readable EXIF ({e})")))?;
    let field = exif
        .get_field(exif::Tag::ExposureTime, exif::In::PRIMARY)
        .ok_or_else(|| problem("no exposure time: its EXIF has no ExposureTime".into()))?;
    let t = match &field.value {
        exif::Value::Rational(v) => v.first().map(|r| r.to_f64()),
        exif::Value::SRational(v) => v.first().map(|r| r.to_f64()),
        _ => None,
    };
    t.filter(|t| *t > 0.0 && t.is_finite()).ok_or_else(|| {
        problem(format!(
            "EXIF ExposureTime {} is not a positive time",
            field.display_value()
        ))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_png_without_exif_is_named() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("plain.png");
        image::RgbImage::new(4, 4).save(&p).unwrap();
        let e = exposure_time_s(&p).unwrap_err().to_string();
        assert!(e.contains("plain.png") && e.contains("no exposure time"), "{e}");
    }
}
