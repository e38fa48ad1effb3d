//! Putting maps fitted in tiles back together (`lls merge`, issue 6).
//!
//! Each tile's maps carry their rectangle in the full image and the tile's own camera (the full
//! camera with the principal point moved). A merge checks that the tiles come from one image
//! (same full size, same camera once uncropped, same source and the same set of maps) and cover
//! it exactly once, then copies every pixel — the σ maps and second lobes of a refined fit
//! included: the result equals the untiled fit bit for bit (see `fit::run` for why each tile's
//! pixels are, and `fit::refine_pass` for why their σ are).
//!
//! Rectified maps folders (`lls rectify`) are merged by [`mosaic`]: their texel grids put
//! together on the object's plane.

pub mod mosaic;

use super::{Maps, MaterialMaps, SecondLobe, Tile, Uncertainty};
use crate::capture::PixelRect;
use crate::{LlsError, Result};

/// Merges `tiles` (with the folders they came from, for messages); rectified folders (any of
/// them rectified) go to [`mosaic::merge_rectified`].
pub fn merge_tiles(tiles: &[(std::path::PathBuf, Maps)]) -> Result<Maps> {
    if tiles.iter().any(|(_, m)| m.rectified.is_some()) {
        return mosaic::merge_rectified(tiles);
    }
    let Some((first_path, first)) = tiles.first() else {
        return Err(LlsError::setting("tiles", "no tile folders given".to_string()));
    };
    let t0 = tile_of(first_path, first)?;
    let (fw, fh) = (t0.full_width as usize, t0.full_height as usize);
    let camera = first.camera.uncropped(&t0.rect, t0.full_width, t0.full_height);
    let limits = crate::capture::limits::MAX_CAMERA_PIXELS;
    if t0.full_width == 0 || t0.full_height == 0 || (fw as u64).saturating_mul(fh as u64) > limits {
        return Err(bad(
            first_path,
            format!("a tile of a {fw}×{fh} image: expected 1 to {limits} pixels"),
        ));
    }
    let mut covered = vec![0u8; fw * fh];
    for (p, m) in tiles {
        check_tile(p, m, (first_path, first), &camera, t0)?;
        let t = tile_of(p, m)?;
        for q in 0..t.rect.len() {
            let (i, j) = t.rect.pixel(q);
            covered[j * fw + i] += 1;
            if covered[j * fw + i] > 1 {
                return Err(bad(p, format!("overlaps another tile at pixel ({i}, {j})")));
            }
        }
    }
    if let Some(k) = covered.iter().position(|&c| c == 0) {
        return Err(LlsError::setting(
            "tiles",
            format!(
                "the tiles leave pixel ({}, {}) of the {fw}×{fh} image uncovered",
                k % fw,
                k / fw
            ),
        ));
    }
    Ok(copy_tiles(tiles, first, camera, fw, fh))
}

/// A problem with the tile or rectified folder `path`, named against its `maps.toml`.
fn bad(path: &std::path::Path, problem: String) -> LlsError {
    LlsError::Maps {
        file: path.join("maps.toml"),
        problem,
    }
}

/// Fails unless the maps in `p` hold the same optional maps (displacement, normals,
/// translucency) as `first`'s, in `first_path`.
fn check_same_maps(p: &std::path::Path, m: &Maps, first_path: &std::path::Path, first: &Maps) -> Result<()> {
    let kinds = |m: &Maps| {
        (
            m.displacement_mm.is_some(),
            m.normal.is_some(),
            m.translucency.is_some(),
            m.uncertainty.as_ref().map(|u| u.normal_deg.is_some()),
            m.second_lobe.is_some(),
        )
    };
    if kinds(m) != kinds(first) {
        return Err(bad(
            p,
            format!("holds a different set of maps than {}", first_path.display()),
        ));
    }
    Ok(())
}

/// The tile the maps in `p` were fitted on, or an error if they were fitted whole.
fn tile_of(p: &std::path::Path, m: &Maps) -> Result<Tile> {
    m.tile
        .ok_or_else(|| bad(p, "these maps are not a tile (fitted without --tile)".into()))
}

/// Checks one tile against the first: a tile of an image of the same size, the same camera once
/// uncropped (`camera`), the same source and set of maps, and a rectangle inside the image of
/// its maps' size.
fn check_tile(
    p: &std::path::Path,
    m: &Maps,
    (first_path, first): (&std::path::Path, &Maps),
    camera: &crate::capture::Camera,
    t0: Tile,
) -> Result<()> {
    let (fw, fh) = (t0.full_width as usize, t0.full_height as usize);
    let t = tile_of(p, m)?;
    if (t.full_width, t.full_height) != (t0.full_width, t0.full_height) {
        return Err(bad(
            p,
            format!(
                "tile of a {}×{} image; {} is of a {fw}×{fh} image",
                t.full_width,
                t.full_height,
                first_path.display()
            ),
        ));
    }
    if !same_camera(&m.camera.uncropped(&t.rect, t.full_width, t.full_height), camera) {
        return Err(bad(
            p,
            format!(
                "camera differs from {}'s: tiles of different captures?",
                first_path.display()
            ),
        ));
    }
    if m.source != first.source {
        return Err(bad(
            p,
            format!(
                "fitted from `{}`, {} from `{}`",
                m.source,
                first_path.display(),
                first.source
            ),
        ));
    }
    check_same_maps(p, m, first_path, first)?;
    if !PixelRect::full(fw, fh).contains_rect(&t.rect)
        || (t.rect.width as usize, t.rect.height as usize) != (m.width(), m.height())
    {
        return Err(bad(
            p,
            format!(
                "tile {},{},{},{} does not lie inside the {fw}×{fh} image, or its maps are not of its size",
                t.rect.x0, t.rect.y0, t.rect.width, t.rect.height
            ),
        ));
    }
    Ok(())
}

/// Copies every pixel of every (checked) tile into `fw`×`fh` maps with the full `camera`.
fn copy_tiles(
    tiles: &[(std::path::PathBuf, Maps)],
    first: &Maps,
    camera: crate::capture::Camera,
    fw: usize,
    fh: usize,
) -> Maps {
    let n = fw * fh;
    let mut out = Maps {
        material: MaterialMaps::new(fw, fh),
        residual: vec![0.0; n],
        mask: vec![0; n],
        displacement_mm: first.displacement_mm.as_ref().map(|_| vec![0.0; n]),
        normal: first.normal.as_ref().map(|_| vec![[0.0; 3]; n]),
        translucency: first.translucency.as_ref().map(|_| vec![[0.0; 3]; n]),
        camera,
        source: first.source.clone(),
        tile: None,
        rectified: None,
        model: first.model,
        uncertainty: first.uncertainty.as_ref().map(|u| Uncertainty {
            rho_d: vec![[0.0; 3]; n],
            rho_s: vec![[0.0; 3]; n],
            alpha: vec![0.0; n],
            normal_deg: u.normal_deg.as_ref().map(|_| vec![0.0; n]),
        }),
        second_lobe: first.second_lobe.as_ref().map(|_| SecondLobe {
            rho_s: vec![[0.0; 3]; n],
            alpha: vec![0.0; n],
        }),
    };
    for (_, m) in tiles {
        let r = m.tile.expect("checked above").rect;
        for q in 0..r.len() {
            let (i, j) = r.pixel(q);
            let k = j * fw + i;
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
            copy_extras(&mut out, m, k, q);
        }
    }
    out
}

/// Pixel `q` of tile `m`'s σ maps and second lobe into pixel `k` of `out` (where both hold them:
/// every tile does where the first does, `check_same_maps`).
fn copy_extras(out: &mut Maps, m: &Maps, k: usize, q: usize) {
    if let (Some(o), Some(s)) = (out.uncertainty.as_mut(), m.uncertainty.as_ref()) {
        o.rho_d[k] = s.rho_d[q];
        o.rho_s[k] = s.rho_s[q];
        o.alpha[k] = s.alpha[q];
        if let (Some(o), Some(s)) = (o.normal_deg.as_mut(), s.normal_deg.as_ref()) {
            o[k] = s[q];
        }
    }
    if let (Some(o), Some(s)) = (out.second_lobe.as_mut(), m.second_lobe.as_ref()) {
        o.rho_s[k] = s.rho_s[q];
        o.alpha[k] = s.alpha[q];
    }
}

fn same_camera(a: &crate::capture::Camera, b: &crate::capture::Camera) -> bool {
    let close = |x: f64, y: f64| (x - y).abs() <= 1e-9 * x.abs().max(1.0);
    a.intrinsics.width == b.intrinsics.width
        && a.intrinsics.height == b.intrinsics.height
        && close(a.intrinsics.focal_px, b.intrinsics.focal_px)
        && (0..2).all(|c| close(a.intrinsics.principal_point_px[c], b.intrinsics.principal_point_px[c]))
        && (0..3).all(|c| close(a.position_mm[c], b.position_mm[c]))
        && (0..9).all(|c| close(a.world_from_camera[c], b.world_from_camera[c]))
        && a.distortion == b.distortion
}

/// Splits a `width`×`height` image into a grid of `cols`×`rows` tiles (the last ones take the
/// remainder).
pub fn grid_tiles(width: usize, height: usize, cols: usize, rows: usize) -> Vec<PixelRect> {
    let cuts = |n: usize, k: usize| (0..=k).map(|i| i * n / k).collect::<Vec<_>>();
    let (xs, ys) = (cuts(width, cols), cuts(height, rows));
    let mut out = Vec::new();
    for r in 0..rows {
        for c in 0..cols {
            out.push(PixelRect {
                x0: xs[c] as u32,
                y0: ys[r] as u32,
                width: (xs[c + 1] - xs[c]) as u32,
                height: (ys[r + 1] - ys[r]) as u32,
            });
        }
    }
    out
}
