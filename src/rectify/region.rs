//! Which part of the object's plane the rectified maps cover, and at what scale (issue 21 §1).
//!
//! The region, unless given: the capture's `[object] region_mm` where it declares one, kept to
//! the surface the camera sees; otherwise the surface the camera sees (the points of the pixels
//! the fit did not mask "no surface") minus the diffuse calibration strip the capture declares
//! (`[calibration.diffuse_strip] region_px`, cut off the side of the box it spans); without the
//! capture (a maps folder whose `source` is gone), the bounding box of the valid pixels' points.
//! The scale, unless given: the capture's finest ground resolution, the smallest distance on the
//! plane between neighbouring pixel centres (across or down) over the pixels inside the region.

use super::Grid;
use crate::capture::{Capture, PixelRect};
use crate::maps::{mask, Maps, Rectified};
use crate::{LlsError, Result};
use std::path::{Path, PathBuf};

/// What the capture says about where the object is.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ObjectHints {
    /// The capture's `[object] region_mm`, [x0, z0, x1, z1] world mm.
    pub region_mm: Option<[f64; 4]>,
    /// The diffuse calibration strip's rectangle in the full camera image.
    pub strip_px: Option<PixelRect>,
    /// The capture manifest they were read from (None: no capture found; the fallback applies).
    pub manifest: Option<PathBuf>,
}

impl ObjectHints {
    /// The hints a loaded capture gives.
    pub fn from_capture(c: &Capture) -> Self {
        Self {
            region_mm: c.object_region_mm,
            strip_px: Some(c.diffuse_strip.region),
            manifest: Some(c.root.join(crate::capture::MANIFEST_NAME)),
        }
    }

    /// The hints of the capture folder `source` (a maps folder's `source`): read from its
    /// `capture.toml` when there is one, none otherwise. A manifest that is there but does not
    /// load is an error naming it.
    pub fn from_source(source: &Path) -> Result<Self> {
        if !source.join(crate::capture::MANIFEST_NAME).is_file() {
            return Ok(Self::default());
        }
        Ok(Self::from_capture(&Capture::load(source)?))
    }
}

/// A region's problem, named as the `region` setting.
fn region_err(problem: impl Into<String>) -> LlsError {
    LlsError::setting("region", problem)
}

/// Checks a region [x0, z0, x1, z1]: finite, x0 < x1, z0 < z1.
pub fn check_region(r: [f64; 4]) -> Result<[f64; 4]> {
    if !(r.iter().all(|v| v.is_finite()) && r[0] < r[2] && r[1] < r[3]) {
        return Err(region_err(format!(
            "expected X0,Z0,X1,Z1 in mm with X0 < X1 and Z0 < Z1, found {r:?}"
        )));
    }
    Ok(r)
}

/// The bounding box [x0, z0, x1, z1] of the surface points of the pixels `keep` accepts.
fn bounding_box(maps: &Maps, keep: impl Fn(usize) -> bool) -> Option<[f64; 4]> {
    let w = maps.width();
    let mut b = [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
    for k in (0..maps.mask.len()).filter(|&k| keep(k)) {
        if let Some(p) = maps.surface_point(k % w, k / w) {
            b = [b[0].min(p.x), b[1].min(p.z), b[2].max(p.x), b[3].max(p.z)];
        }
    }
    (b[0] < b[2] && b[1] < b[3]).then_some(b)
}

/// Whether camera pixel `k` of `maps` lies in the strip's rectangle of the full image.
fn in_strip(maps: &Maps, strip: &PixelRect, k: usize) -> bool {
    let (dx, dy) = maps.tile.map_or((0, 0), |t| (t.rect.x0 as usize, t.rect.y0 as usize));
    let (i, j) = (k % maps.width() + dx, k / maps.width() + dy);
    let (x0, y0) = (strip.x0 as usize, strip.y0 as usize);
    (x0..x0 + strip.width as usize).contains(&i) && (y0..y0 + strip.height as usize).contains(&j)
}

/// `b` without the strip's box `s` where `s` spans one of `b`'s sides: cut at the strip's inner
/// edge (a strip inside the box, or one too small to span a side, is left in).
fn without_strip(b: [f64; 4], s: [f64; 4]) -> [f64; 4] {
    let overlap = |a0: f64, a1: f64, c0: f64, c1: f64| (a1.min(c1) - a0.max(c0)).max(0.0) / (a1 - a0);
    let (spans_z, spans_x) = (overlap(b[1], b[3], s[1], s[3]), overlap(b[0], b[2], s[0], s[2]));
    let mut out = b;
    if spans_z >= 0.5 && s[2] - s[0] < s[3] - s[1] {
        if 0.5 * (s[0] + s[2]) < 0.5 * (b[0] + b[2]) {
            out[0] = out[0].max(s[2]);
        } else {
            out[2] = out[2].min(s[0]);
        }
    } else if spans_x >= 0.5 {
        if 0.5 * (s[1] + s[3]) < 0.5 * (b[1] + b[3]) {
            out[1] = out[1].max(s[3]);
        } else {
            out[3] = out[3].min(s[1]);
        }
    }
    out
}

/// The default region of `maps` (see the module docs).
pub fn default_region(maps: &Maps, hints: &ObjectHints) -> Result<[f64; 4]> {
    let no_view = || region_err("the maps show no surface to rectify (every pixel is masked); give --region");
    if hints.manifest.is_none() {
        return bounding_box(maps, |k| mask::is_valid(maps.mask[k])).ok_or_else(no_view);
    }
    let seen = bounding_box(maps, |k| maps.mask[k] & mask::NO_SURFACE == 0).ok_or_else(no_view)?;
    let region = match (hints.region_mm, hints.strip_px) {
        (Some(r), _) => [
            r[0].max(seen[0]),
            r[1].max(seen[1]),
            r[2].min(seen[2]),
            r[3].min(seen[3]),
        ],
        (None, Some(strip)) => match bounding_box(maps, |k| in_strip(maps, &strip, k)) {
            Some(s) => without_strip(seen, s),
            None => seen,
        },
        (None, None) => seen,
    };
    check_region(region).map_err(|_| {
        region_err(format!(
            "the object's region {:?} (from {}) lies outside what the camera sees {seen:?}; give --region",
            hints.region_mm.unwrap_or(region),
            hints.manifest.as_deref().unwrap_or(Path::new("the capture")).display()
        ))
    })
}

/// The finest ground resolution of `maps` inside `region`: the smallest distance (mm) between
/// the points of horizontally or vertically neighbouring pixel centres, both taken on the plane
/// at the pixel's height (so that relief does not shorten it), over pixels in the region
/// (sampled on a grid of at most about 512 × 512 pixels).
pub fn finest_mm_per_px(maps: &Maps, region: [f64; 4]) -> Result<f64> {
    let (w, h) = (maps.width(), maps.height());
    let stride = (w.max(h) / 512).max(1);
    let cam = &maps.camera;
    let mut best = f64::INFINITY;
    for j in (0..h.saturating_sub(1)).step_by(stride) {
        for i in (0..w.saturating_sub(1)).step_by(stride) {
            let d = maps.displacement_mm.as_ref().map_or(0.0, |d| d[j * w + i] as f64);
            let (u, v) = (i as f64 + 0.5, j as f64 + 0.5);
            let (Some(p), Some(px), Some(pz)) = (
                cam.point_on_plane(u, v, d),
                cam.point_on_plane(u + 1.0, v, d),
                cam.point_on_plane(u, v + 1.0, d),
            ) else {
                continue;
            };
            if !(region[0]..=region[2]).contains(&p.x) || !(region[1]..=region[3]).contains(&p.z) {
                continue;
            }
            best = best.min((px - p).norm()).min((pz - p).norm());
        }
    }
    if !(best.is_finite() && best > 0.0) {
        return Err(LlsError::setting(
            "mm-per-px",
            "no camera pixel sees the region, so there is no ground resolution to default to; give --mm-per-px",
        ));
    }
    Ok(best)
}

/// Largest rectified size accepted, texels per side and in all.
pub const MAX_TEXELS_PER_SIDE: usize = 32_768;
/// Largest number of texels accepted.
pub const MAX_TEXELS: usize = 400_000_000;

/// The grid of `mm_per_px` texels from the region's top-left corner (x0, z0): the whole texels
/// inside the region (its right and bottom edges may fall short of x1, z1 by less than a texel,
/// so that nothing beyond the region, such as a calibration strip, is drawn in), at least one.
pub fn grid(region: [f64; 4], mm_per_px: f64) -> Result<Grid> {
    let region = check_region(region)?;
    if !(mm_per_px.is_finite() && mm_per_px > 0.0) {
        return Err(LlsError::setting(
            "mm-per-px",
            format!("expected a texel size above 0 mm, found {mm_per_px}"),
        ));
    }
    let count = |len: f64| (len / mm_per_px + 1e-9).floor().max(1.0);
    let (w, h) = (count(region[2] - region[0]), count(region[3] - region[1]));
    if w > MAX_TEXELS_PER_SIDE as f64 || h > MAX_TEXELS_PER_SIDE as f64 || w * h > MAX_TEXELS as f64 {
        return Err(LlsError::setting(
            "mm-per-px",
            format!(
                "{mm_per_px} mm per texel over the region {region:?} makes {w}×{h} texels; at most {MAX_TEXELS_PER_SIDE} per side and {MAX_TEXELS} in all"
            ),
        ));
    }
    Ok(Grid {
        rectified: Rectified {
            mm_per_px,
            x0_mm: region[0],
            z0_mm: region[1],
        },
        width: w as usize,
        height: h as usize,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_strip_spanning_a_side_is_cut_off() {
        let b = [-50.0, -60.0, 50.0, 60.0];
        assert_eq!(
            without_strip(b, [-50.0, -60.0, -40.0, 60.0]),
            [-40.0, -60.0, 50.0, 60.0]
        );
        assert_eq!(without_strip(b, [42.0, -55.0, 50.0, 58.0]), [-50.0, -60.0, 42.0, 60.0]);
        assert_eq!(without_strip(b, [-50.0, 52.0, 50.0, 60.0]), [-50.0, -60.0, 50.0, 52.0]);
        // A small patch inside: left in.
        assert_eq!(without_strip(b, [-5.0, -5.0, 5.0, 5.0]), b);
    }

    #[test]
    fn grids_cover_the_region_and_refuse_bad_settings() {
        let g = grid([-10.0, -5.0, 10.0, 5.0], 0.25).unwrap();
        assert_eq!((g.width, g.height), (80, 40));
        let g = grid([0.0, 0.0, 1.0, 1.0], 0.3).unwrap();
        assert_eq!((g.width, g.height), (3, 3));
        for bad in [grid([0.0, 0.0, 1.0, 1.0], 0.0), grid([1.0, 0.0, 0.0, 1.0], 0.1)] {
            assert!(bad.is_err());
        }
        let e = grid([0.0, 0.0, 1000.0, 1000.0], 1e-4).unwrap_err().to_string();
        assert!(e.contains("mm-per-px"), "{e}");
    }
}
