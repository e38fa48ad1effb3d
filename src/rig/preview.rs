//! The preview of `lls capture run scan/ --fit maps/` (issue 23): one PNG beside the maps
//! folder, `maps.preview.png`, with ρ_d, ρ_s and α side by side (three panels of the camera's
//! size, left to right), replaced atomically each time it changes.
//!
//! What it shows: after each pass but the last, the fit of the passes recorded so far
//! (`fit::FitPreview`: the per-pixel estimates of §6.2–6.3 and, from two passes at distinct β,
//! the §7.2 normals and the §7.3 refit, run on those passes' accumulators — the fit a capture of
//! only those passes gets; after the first pass, `lls fit scan/ --pass 0`'s maps); once the maps
//! are written, the maps themselves. Each panel is rendered as the maps folder's PNG of that
//! map (`rho_d.png`, `rho_s.png`: sRGB, scaled by the 99th percentile of the valid pixels;
//! `alpha.png`: α × 2, grey), so the last preview is those three PNGs side by side, bit for bit.
//!
//! The file carries a PNG `tEXt` chunk (`Software`: [`SOFTWARE`]); a file of that name without
//! it is not lls's, and `--fit` refuses to start rather than replace it.

use crate::image_io::{srgb_encode, to_u8};
use crate::maps::io::percentile_scale;
use crate::maps::{mask, MaterialMaps};
use crate::{LlsError, Result};
use std::path::{Path, PathBuf};

/// The `Software` text of every preview lls writes (how lls knows the file is its own).
pub const SOFTWARE: &str = "lls capture preview";
/// The maps folder's `alpha.png` scale (α = 0.5 white).
const ALPHA_SCALE: f32 = 2.0;

/// The preview's path for the maps folder `maps`: `NAME.preview.png` beside it.
pub fn preview_path(maps: &Path) -> PathBuf {
    let name = maps
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    maps.with_file_name(format!("{name}.preview.png"))
}

/// Checks, before the rig moves, that the preview may be written at `path`: absent, or a
/// preview lls wrote; never inside the capture folder `scan`.
pub fn check_preview_path(path: &Path, scan: &Path) -> Result<()> {
    crate::atomic::check_apart(&[path], &[scan])?;
    if std::fs::symlink_metadata(path).is_err() || is_lls_preview(path) {
        return Ok(());
    }
    Err(LlsError::setting(
        "fit",
        format!(
            "{} exists and is not a preview lls wrote; move it away, or choose another --fit folder (the preview is written beside it)",
            path.display()
        ),
    ))
}

/// Whether `path` is a PNG lls wrote as a preview (it carries the [`SOFTWARE`] text).
pub fn is_lls_preview(path: &Path) -> bool {
    let Ok(meta) = std::fs::symlink_metadata(path) else {
        return false;
    };
    if !meta.is_file() || meta.len() > 1 << 31 {
        return false;
    }
    let needle = text_chunk_body();
    std::fs::read(path).is_ok_and(|b| b.starts_with(b"\x89PNG") && b.windows(needle.len()).any(|w| w == needle))
}

fn text_chunk_body() -> Vec<u8> {
    [&b"tEXtSoftware\0"[..], SOFTWARE.as_bytes()].concat()
}

/// The preview's 8-bit RGB pixels (3w × h): ρ_d, ρ_s, α rendered as the maps folder renders
/// them, `flags` the maps' mask (the scales' valid pixels).
pub fn render(material: &MaterialMaps, flags: &[u32]) -> Vec<[u8; 3]> {
    let (w, h) = (material.width, material.height);
    let valid: Vec<bool> = flags.iter().map(|&b| mask::is_valid(b)).collect();
    let sd = percentile_scale(material.rho_d.as_flattened(), &valid, 3) as f32;
    let ss = percentile_scale(material.rho_s.as_flattened(), &valid, 3) as f32;
    let srgb = |p: &[f32; 3], s: f32| p.map(|v| to_u8(srgb_encode(v * s)));
    let mut out = Vec::with_capacity(3 * w * h);
    for j in 0..h {
        let row = j * w..(j + 1) * w;
        out.extend(material.rho_d[row.clone()].iter().map(|p| srgb(p, sd)));
        out.extend(material.rho_s[row.clone()].iter().map(|p| srgb(p, ss)));
        out.extend(material.alpha[row].iter().map(|&a| [to_u8(a * ALPHA_SCALE); 3]));
    }
    out
}

/// Writes the preview of `material` (mask `flags`) to `path`, atomically.
pub fn write_preview(path: &Path, material: &MaterialMaps, flags: &[u32]) -> Result<()> {
    let rgb = render(material, flags);
    let png = crate::image_io::png::encode_u8(path, 3 * material.width, material.height, 3, rgb.as_flattened())?;
    crate::atomic::write_file(path, &with_text_chunk(png))
}

/// The PNG `png` with the [`SOFTWARE`] `tEXt` chunk inserted before its `IEND` chunk (the
/// last 12 bytes of a PNG the encoder wrote).
fn with_text_chunk(mut png: Vec<u8>) -> Vec<u8> {
    let body = text_chunk_body();
    let mut chunk = ((body.len() - 4) as u32).to_be_bytes().to_vec();
    chunk.extend_from_slice(&body);
    chunk.extend_from_slice(&crc32(&body).to_be_bytes());
    let at = png.len().saturating_sub(12);
    png.splice(at..at, chunk);
    png
}

/// The CRC-32 of PNG chunks (ISO 3309, reflected polynomial 0xEDB88320), bit by bit.
fn crc32(bytes: &[u8]) -> u32 {
    let mut c = !0u32;
    for &b in bytes {
        c ^= b as u32;
        for _ in 0..8 {
            c = if c & 1 != 0 { 0xEDB8_8320 ^ (c >> 1) } else { c >> 1 };
        }
    }
    !c
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_preview_decodes_carries_its_mark_and_puts_the_panels_side_by_side() {
        assert_eq!(crc32(b"IEND"), 0xAE42_6082);
        let d = tempfile::tempdir().unwrap();
        let mut m = MaterialMaps::new(4, 2);
        m.rho_d.iter_mut().for_each(|p| *p = [0.5, 0.25, 0.125]);
        m.rho_s.iter_mut().for_each(|p| *p = [0.1; 3]);
        m.alpha.iter_mut().for_each(|a| *a = 0.25);
        let path = preview_path(&d.path().join("maps"));
        assert_eq!(path, d.path().join("maps.preview.png"));
        write_preview(&path, &m, &[0; 8]).unwrap();
        assert!(is_lls_preview(&path));
        let img = image::open(&path).unwrap().to_rgb8();
        assert_eq!(img.dimensions(), (12, 2));
        // Every panel scaled by its own 99th percentile (ρ_d's red, ρ_s's 0.1 → 1), α × 2.
        assert_eq!(
            img.get_pixel(0, 1).0,
            [255, to_u8(srgb_encode(0.5)), to_u8(srgb_encode(0.25))]
        );
        assert_eq!(img.get_pixel(5, 0).0, [255; 3]);
        assert_eq!(img.get_pixel(11, 1).0, [to_u8(0.5); 3]);
        // A file of that name lls did not write is refused, and kept.
        std::fs::write(&path, b"my notes").unwrap();
        assert!(!is_lls_preview(&path));
        let e = check_preview_path(&path, &d.path().join("scan"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("maps.preview.png") && e.contains("not a preview lls wrote"),
            "{e}"
        );
        assert_eq!(std::fs::read(&path).unwrap(), b"my notes");
    }
}
