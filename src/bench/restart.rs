//! JPEG frames with a restart marker at every row of blocks (issue 25: frames a banded fit reads
//! by band, `capture::jpeg_restart`), written with `jpeg-encoder` (the `image` crate's encoder
//! writes no restart markers): quality 95, 4:2:0 as cameras write them.

use crate::{LlsError, Result};
use std::path::Path;

/// Encodes interleaved 8-bit RGB (`w`×`h`) as a baseline JPEG with a restart interval of one
/// row of blocks (16 rows at 4:2:0).
pub fn encode_with_restarts(rgb: &[u8], w: u16, h: u16) -> std::result::Result<Vec<u8>, String> {
    use jpeg_encoder::{ColorType, Encoder, SamplingFactor};
    let mut out = Vec::new();
    let mut e = Encoder::new(&mut out, 95);
    e.set_sampling_factor(SamplingFactor::F_2_2);
    e.set_restart_interval(w.div_ceil(16));
    e.encode(rgb, w, h, ColorType::Rgb).map_err(|e| e.to_string())?;
    Ok(out)
}

/// Re-encodes every PNG of the capture folder `dir` (and its sub-folders) as such a JPEG in
/// place, removing each PNG once its JPEG is written, and makes the manifest's names `.jpg`.
pub fn convert_in_place(dir: &Path) -> Result<()> {
    for entry in std::fs::read_dir(dir).map_err(|e| LlsError::io(dir, e))? {
        let path = entry.map_err(|e| LlsError::io(dir, e))?.path();
        if path.is_dir() {
            convert_in_place(&path)?;
        } else if path.extension().is_some_and(|e| e == "png") {
            reencode(&path, &path.with_extension("jpg"))?;
            std::fs::remove_file(&path).map_err(|e| LlsError::io(&path, e))?;
        } else if path.file_name().is_some_and(|n| n == crate::capture::MANIFEST_NAME) {
            let text = std::fs::read_to_string(&path).map_err(|e| LlsError::io(&path, e))?;
            crate::atomic::write_file(&path, text.replace(".png\"", ".jpg\"").as_bytes())?;
        }
    }
    Ok(())
}

/// The PNG `src` written to `dst` as a JPEG with restart markers.
fn reencode(src: &Path, dst: &Path) -> Result<()> {
    let bad = |problem: String| LlsError::Image {
        file: src.to_path_buf(),
        problem,
    };
    let img = image::open(src).map_err(|e| bad(e.to_string()))?.into_rgb8();
    let (w, h) = (img.width() as u16, img.height() as u16);
    let bytes = encode_with_restarts(img.as_raw(), w, h).map_err(bad)?;
    crate::atomic::write_file(dst, &bytes)
}

/// Copies the capture folder `from` into `to` with every PNG image (frames and the §8
/// photographs) re-encoded as such a JPEG and the manifest's `.png` names made `.jpg`.
pub fn copy_as_jpeg_with_restarts(from: &Path, to: &Path) -> Result<()> {
    std::fs::create_dir_all(to).map_err(|e| LlsError::io(to, e))?;
    for entry in std::fs::read_dir(from).map_err(|e| LlsError::io(from, e))? {
        let entry = entry.map_err(|e| LlsError::io(from, e))?;
        let (src, name) = (entry.path(), entry.file_name());
        let dst = to.join(&name);
        if src.is_dir() {
            copy_as_jpeg_with_restarts(&src, &dst)?;
        } else if src.extension().is_some_and(|e| e == "png") {
            reencode(&src, &dst.with_extension("jpg"))?;
        } else if name == crate::capture::MANIFEST_NAME {
            let text = std::fs::read_to_string(&src).map_err(|e| LlsError::io(&src, e))?;
            std::fs::write(&dst, text.replace(".png\"", ".jpg\"")).map_err(|e| LlsError::io(&dst, e))?;
        } else {
            std::fs::copy(&src, &dst).map_err(|e| LlsError::io(&src, e))?;
        }
    }
    Ok(())
}
