//! JPEG frames with a restart marker at every row of blocks (issue 25: frames a banded fit reads
//! by band, `capture::jpeg_restart`) from PNG ones: quality 95, 4:2:0 as cameras write them
//! (`capture::frames::encode_jpeg_with_restarts`).

use crate::{LlsError, Result};
use std::path::Path;

/// The PNG `src` written to `dst` as a JPEG with restart markers.
fn reencode(src: &Path, dst: &Path) -> Result<()> {
    let bad = |problem: String| LlsError::Image {
        file: src.to_path_buf(),
        problem,
    };
    let img = image::open(src).map_err(|e| bad(e.to_string()))?.into_rgb8();
    let (w, h) = (img.width() as usize, img.height() as usize);
    let bytes = crate::capture::frames::encode_jpeg_with_restarts(img.as_raw(), w, h).map_err(bad)?;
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
