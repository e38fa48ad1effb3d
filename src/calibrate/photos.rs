//! The board photographs of one camera calibration (§4.1), read as grey images and checked to
//! share one size: the intrinsics are fitted jointly over the views, so every photograph must
//! come from the same camera at the same resolution. The size is checked before any board is
//! searched for, and a mismatch names the photograph, its size, the first photograph and its
//! size.

use super::corners::read_gray;
use crate::{LlsError, Result};
use std::path::PathBuf;

/// Reads every board photograph (in order) as grey, and fails on the first whose size differs
/// from the first photograph's ([`LlsError::Calibration`] naming both files and sizes) or when
/// `photos` is empty ([`LlsError::Setting`] on `setting`, the flag or field that listed them).
pub fn read_board_photos(photos: &[PathBuf], setting: &str) -> Result<Vec<image::GrayImage>> {
    let Some(first) = photos.first() else {
        return Err(LlsError::setting(setting, "no photographs listed"));
    };
    let mut grays: Vec<image::GrayImage> = Vec::with_capacity(photos.len());
    for p in photos {
        let g = read_gray(p)?;
        if let Some(f) = grays.first() {
            if f.dimensions() != g.dimensions() {
                return Err(LlsError::Calibration {
                    file: p.clone(),
                    problem: format!(
                        "{}×{} differs from {} ({}×{}): all board photographs must come from the same camera",
                        g.width(),
                        g.height(),
                        first.display(),
                        f.width(),
                        f.height()
                    ),
                });
            }
        }
        grays.push(g);
    }
    Ok(grays)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write_png(path: &std::path::Path, w: u32, h: u32) {
        image::GrayImage::from_fn(w, h, |i, j| image::Luma([((i * 7 + j * 3) % 256) as u8]))
            .save(path)
            .unwrap();
    }

    #[test]
    fn photographs_of_one_size_are_read_in_order() {
        let dir = tempfile::tempdir().unwrap();
        let (a, b) = (dir.path().join("a.png"), dir.path().join("b.png"));
        write_png(&a, 64, 48);
        write_png(&b, 64, 48);
        let grays = read_board_photos(&[a, b.clone()], "photos").unwrap();
        assert_eq!(grays.len(), 2);
        assert!(grays.iter().all(|g| g.dimensions() == (64, 48)));
        assert_eq!(grays[1], read_gray(&b).unwrap());
    }

    #[test]
    fn a_photograph_of_another_size_is_named_with_both_sizes() {
        let dir = tempfile::tempdir().unwrap();
        let (a, b, c) = (
            dir.path().join("flat.png"),
            dir.path().join("tilted.png"),
            dir.path().join("other.png"),
        );
        write_png(&a, 64, 48);
        write_png(&b, 64, 48);
        write_png(&c, 48, 64);
        let err = read_board_photos(&[a.clone(), b, c.clone()], "photos").unwrap_err();
        let LlsError::Calibration { file, .. } = &err else {
            panic!("expected a calibration error, found {err:?}");
        };
        assert_eq!(file, &c);
        assert_eq!(
            err.to_string(),
            format!(
                "{}: 48×64 differs from {} (64×48): all board photographs must come from the same camera",
                c.display(),
                a.display()
            )
        );
    }

    #[test]
    fn no_photograph_is_a_setting_error() {
        let err = read_board_photos(&[], "photographs.checkerboard").unwrap_err();
        assert!(
            matches!(&err, LlsError::Setting { setting, .. } if setting == "photographs.checkerboard"),
            "{err:?}"
        );
    }
}
