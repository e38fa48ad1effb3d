//! `lls merge` of rectified maps folders (issue 21 §1: "a rectified maps folder is a maps
//! folder"): the folders' texel grids put together into one mosaic of the object's plane.
//!
//! Rectified folders are merged, not refused: tiles fitted with `lls fit --tile` and rectified
//! one by one (or parts of one fit rectified over adjacent regions) are pieces of one top view,
//! and a user expects `lls merge` to give the whole. The folders must come from one capture (the
//! same source, the same camera once uncropped, the same set of maps) and lie on one grid: the
//! same `mm_per_px` and origins a whole number of texels apart (to 10⁻⁶ texel). The merged grid
//! is their bounding box. Each texel takes the first folder (in the order given) that holds a
//! valid texel there ([`mask::is_valid`]); where none does, the first that covers it; texels no
//! folder covers are [`mask::NO_SURFACE`] with zero values. Overlaps are allowed (each tile's
//! rectification masks the texels at its seam that draw on pixels it does not hold, so the
//! neighbour's valid texel wins there). Rectified and camera-image maps are never mixed.

use super::{bad, check_same_maps, same_camera};
use crate::maps::{mask, Maps, MaterialMaps, Rectified};
use crate::{LlsError, Result};
use std::path::{Path, PathBuf};

/// The grid of the folder `p`, or the error of mixing it with rectified `first_path`.
fn grid_of(p: &Path, m: &Maps, first_path: &Path) -> Result<Rectified> {
    m.rectified.ok_or_else(|| {
        bad(
            p,
            format!(
                "these maps are in the camera's image, {} is rectified: merge rectified folders only with rectified ones (rectify this one with `lls rectify`, or merge the unrectified tiles first)",
                first_path.display()
            ),
        )
    })
}

/// The camera the maps were seen by, uncropped when they are (or came from) a tile.
fn full_camera(m: &Maps) -> crate::capture::Camera {
    match m.tile {
        Some(t) => m.camera.uncropped(&t.rect, t.full_width, t.full_height),
        None => m.camera.clone(),
    }
}

/// The texel offset (columns, rows) of grid `g` from `g0`, checked to be whole texels.
fn offset(p: &Path, g: &Rectified, g0: &Rectified, first_path: &Path) -> Result<(i64, i64)> {
    let s = g0.mm_per_px;
    if (g.mm_per_px - s).abs() > 1e-9 * s {
        return Err(bad(
            p,
            format!(
                "texels of {} mm, {} has {s} mm: rectify every folder with the same --mm-per-px",
                g.mm_per_px,
                first_path.display()
            ),
        ));
    }
    let (du, dv) = ((g.x0_mm - g0.x0_mm) / s, (g.z0_mm - g0.z0_mm) / s);
    let (iu, iv) = (du.round(), dv.round());
    if (du - iu).abs() > 1e-6 || (dv - iv).abs() > 1e-6 || !(iu.abs() < 1e9 && iv.abs() < 1e9) {
        return Err(bad(
            p,
            format!(
                "its texel grid is offset from {}'s by ({du:.4}, {dv:.4}) texels, not a whole number: give both regions on one grid (corners multiples of --mm-per-px)",
                first_path.display()
            ),
        ));
    }
    Ok((iu as i64, iv as i64))
}

/// Checks that `m` comes from the same capture as `first` and holds the same maps.
fn check_same_capture(p: &Path, m: &Maps, first_path: &Path, first: &Maps) -> Result<()> {
    if m.source != first.source || !same_camera(&full_camera(m), &full_camera(first)) {
        return Err(bad(
            p,
            format!(
                "fitted from `{}` (or seen by another camera), {} from `{}`: rectified folders of different captures do not share a grid",
                m.source,
                first_path.display(),
                first.source
            ),
        ));
    }
    check_same_maps(p, m, first_path, first)
}

/// Merges rectified maps folders (module docs).
pub fn merge_rectified(folders: &[(PathBuf, Maps)]) -> Result<Maps> {
    // The first rectified folder sets the grid (so that a camera-image folder is the one named).
    let Some((first_path, first)) = folders.iter().find(|(_, m)| m.rectified.is_some()) else {
        return Err(LlsError::setting("tiles", "no rectified maps folder given".to_string()));
    };
    let g0 = grid_of(first_path, first, first_path)?;
    let (mut lo, mut hi) = ((i64::MAX, i64::MAX), (i64::MIN, i64::MIN));
    let mut offsets = Vec::with_capacity(folders.len());
    for (p, m) in folders {
        let g = grid_of(p, m, first_path)?;
        check_same_capture(p, m, first_path, first)?;
        let (du, dv) = offset(p, &g, &g0, first_path)?;
        lo = (lo.0.min(du), lo.1.min(dv));
        hi = (hi.0.max(du + m.width() as i64), hi.1.max(dv + m.height() as i64));
        offsets.push((du, dv));
    }
    let (w, h) = ((hi.0 - lo.0) as u64, (hi.1 - lo.1) as u64);
    let limit = crate::capture::limits::MAX_CAMERA_PIXELS;
    if w == 0 || h == 0 || w.saturating_mul(h) > limit {
        return Err(LlsError::setting(
            "tiles",
            format!("the rectified folders span {w}×{h} texels: expected 1 to {limit}"),
        ));
    }
    let grid = Rectified {
        x0_mm: g0.x0_mm + lo.0 as f64 * g0.mm_per_px,
        z0_mm: g0.z0_mm + lo.1 as f64 * g0.mm_per_px,
        ..g0
    };
    let mut out = empty(first, full_camera(first), grid, w as usize, h as usize);
    // 0: no folder covers the texel yet; 1: an invalid texel taken; 2: a valid one.
    let mut taken = vec![0u8; out.mask.len()];
    for ((_, m), (du, dv)) in folders.iter().zip(offsets) {
        for q in 0..m.mask.len() {
            let (i, j) = (
                (du - lo.0) as usize + q % m.width(),
                (dv - lo.1) as usize + q / m.width(),
            );
            let k = j * out.width() + i;
            let rank = if mask::is_valid(m.mask[q]) { 2 } else { 1 };
            if rank > taken[k] {
                taken[k] = rank;
                copy_texel(&mut out, k, m, q);
            }
        }
    }
    Ok(out)
}

/// `w`×`h` maps on `grid` holding the same maps as `first`, every texel uncovered (no surface).
fn empty(first: &Maps, camera: crate::capture::Camera, grid: Rectified, w: usize, h: usize) -> Maps {
    let n = w * h;
    Maps {
        material: MaterialMaps::new(w, h),
        residual: vec![0.0; n],
        mask: vec![mask::NO_SURFACE; n],
        displacement_mm: first.displacement_mm.as_ref().map(|_| vec![0.0; n]),
        normal: first.normal.as_ref().map(|_| vec![[0.0, 1.0, 0.0]; n]),
        translucency: first.translucency.as_ref().map(|_| vec![[0.0; 3]; n]),
        camera,
        source: first.source.clone(),
        tile: None,
        rectified: Some(grid),
        model: first.model,
        uncertainty: None,
        second_lobe: None,
    }
}

/// Texel `q` of `m` into texel `k` of `out`.
fn copy_texel(out: &mut Maps, k: usize, m: &Maps, q: usize) {
    out.material.rho_d[k] = m.material.rho_d[q];
    out.material.rho_s[k] = m.material.rho_s[q];
    out.material.alpha[k] = m.material.alpha[q];
    out.residual[k] = m.residual[q];
    out.mask[k] = m.mask[q];
    if let (Some(o), Some(s)) = (out.displacement_mm.as_mut(), m.displacement_mm.as_ref()) {
        o[k] = s[q];
    }
    if let (Some(o), Some(s)) = (out.normal.as_mut(), m.normal.as_ref()) {
        o[k] = s[q];
    }
    if let (Some(o), Some(s)) = (out.translucency.as_mut(), m.translucency.as_ref()) {
        o[k] = s[q];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::capture::{Camera, Intrinsics};

    /// `w`×`h` rectified texels of 0.5 mm from (x0, z0), texel k holding ρ_d = base + k.
    fn folder(w: usize, h: usize, x0_mm: f64, z0_mm: f64, base: f32) -> Maps {
        let cam = Camera::tilted(Intrinsics::centred(30, 20, 300.0), crate::Vec3::zeros(), 600.0, 55.0);
        let mut material = MaterialMaps::new(w, h);
        for (k, v) in material.rho_d.iter_mut().enumerate() {
            *v = [base + k as f32; 3];
        }
        Maps {
            rectified: Some(Rectified {
                mm_per_px: 0.5,
                x0_mm,
                z0_mm,
            }),
            ..Maps::new(material, cam, "scan")
        }
    }

    #[test]
    fn adjacent_rectified_folders_merge_into_their_bounding_grid() {
        // Left 3×2 at x0 = −1; right 2×2 one texel over the seam (x0 = 0), its first column invalid.
        let mut left = folder(3, 2, -1.0, 1.0, 0.0);
        left.mask[2] = mask::NO_SIGNAL;
        let right = folder(2, 2, 0.0, 1.0, 100.0);
        let m = merge_rectified(&[("l".into(), left), ("r".into(), right)]).unwrap();
        assert_eq!((m.width(), m.height()), (4, 2));
        assert_eq!(
            m.rectified.unwrap(),
            Rectified {
                mm_per_px: 0.5,
                x0_mm: -1.0,
                z0_mm: 1.0
            }
        );
        let rho: Vec<f32> = m.material.rho_d.iter().map(|v| v[0]).collect();
        // Column 2 is held by both: in row 0 only the right's texel is valid (it wins), in row 1
        // both are (the first given wins); column 3 is the right's only.
        assert_eq!(rho, vec![0.0, 1.0, 100.0, 101.0, 3.0, 4.0, 5.0, 103.0]);
        assert!(m.mask.iter().all(|&b| mask::is_valid(b)));
        // A gap: a folder two texels below leaves the texels between uncovered.
        let below = folder(1, 1, -1.0, 3.0, 200.0);
        let m = merge_rectified(&[("l".into(), folder(3, 2, -1.0, 1.0, 0.0)), ("b".into(), below)]).unwrap();
        assert_eq!((m.width(), m.height()), (3, 5));
        assert_eq!(m.mask[2 * 3], mask::NO_SURFACE);
        assert_eq!(m.material.rho_d[4 * 3][0], 200.0);
    }

    #[test]
    fn folders_off_the_grid_or_of_other_kinds_are_refused_by_name() {
        let e = |b: Maps| {
            merge_rectified(&[("a".into(), folder(2, 2, 0.0, 0.0, 0.0)), ("scans/b".into(), b)])
                .unwrap_err()
                .to_string()
        };
        let t = e(folder(2, 2, 0.25, 0.0, 0.0));
        assert!(t.contains("scans/b") && t.contains("whole number"), "{t}");
        let mut coarse = folder(2, 2, 1.0, 0.0, 0.0);
        coarse.rectified.as_mut().unwrap().mm_per_px = 1.0;
        let t = e(coarse);
        assert!(t.contains("scans/b") && t.contains("--mm-per-px"), "{t}");
        let t = e(Maps {
            rectified: None,
            ..folder(2, 2, 1.0, 0.0, 0.0)
        });
        assert!(t.contains("scans/b") && t.contains("camera's image"), "{t}");
        let t = e(Maps {
            source: "other".into(),
            ..folder(2, 2, 1.0, 0.0, 0.0)
        });
        assert!(t.contains("scans/b") && t.contains("other"), "{t}");
        // A camera-image folder given first is the one named.
        let camera = Maps {
            rectified: None,
            ..folder(2, 2, 1.0, 0.0, 0.0)
        };
        let t =
            crate::maps::merge::merge_tiles(&[("scans/c".into(), camera), ("a".into(), folder(2, 2, 0.0, 0.0, 0.0))])
                .unwrap_err()
                .to_string();
        assert!(t.contains("scans/c") && t.contains("camera's image"), "{t}");
    }
}
