//! Rectified maps of the object (issue 21 §1): every map of a camera-frame maps folder resampled
//! onto a top view of the object's plane at a known scale ([`crate::maps::Rectified`]: texel
//! (i, j) → world (x, z), +x right, −z up), cropped to the object. The paper's maps live in the
//! camera's image (§5); RTI viewers and PBR pipelines expect this frame instead.
//!
//! - [`region`]: which rectangle of the plane (the capture's `[object] region_mm`, else the
//!   surface seen minus the calibration strip and the pixels masked "no surface") and the default
//!   scale (the capture's finest ground resolution).
//! - [`lookup`]: texel → camera pixel through the displaced surface: the point (x, d(x, z), z)
//!   projected into the camera, d read there and re-projected until it settles (§7.1's d).
//! - [`filter`]: each texel's footprint sampled n × n through the camera (samples at most half a
//!   camera pixel apart) and reduced per map.
//!
//! The filtering rules, over the camera pixels a texel's samples fall in (a pixel counted once
//! per sample, so in proportion to the area of the footprint it covers):
//! - **mask**: conservative, the OR of the bits of every pixel drawn from, plus "no surface"
//!   when any sample sees no pixel; "diffuse only" (informational) only when no valid sample has
//!   a lobe. A texel is valid only if every pixel it draws from is.
//! - **ρ_d, ρ_s, residual, ρ_trans**: area-averaged, the mean over the valid samples (over all
//!   samples when none is valid; the texel is then masked anyway). ρ_s averages in the zeros of
//!   "diffuse only" samples: the lobe's energy per area.
//! - **α**: over the valid samples with a lobe, their mean when they agree (spread ≤
//!   [`filter::ALPHA_AGREE_REL`] of the largest), else the value of the sample nearest the
//!   texel's centre: a smooth region stays smooth and an edge between two roughnesses takes one
//!   of them, never a blend no surface has; 0 with "diffuse only" where no sample has a lobe.
//! - **normals**: the normalised mean when every valid sample lies within
//!   [`filter::NORMAL_AGREE_DEG`] of it, else the centre sample's (the same rule as α). Normals
//!   stay in the world frame in memory; a top view's tangent frame is world-aligned (tangent +x,
//!   bitangent −z, normal +y: `crate::maps::rectified`), so no rotation is needed.
//! - **displacement**: the height of the surface point above the texel's centre, as the lookup
//!   found it (bilinear between pixel centres): the output height field on the texel grid.
//!
//! Deviation: the simulator and the fit sample each camera pixel at its centre, so an edge is
//! already quantised to camera pixels before it is rectified; texels smaller than a camera pixel
//! repeat its value.

pub mod filter;
pub mod lookup;
pub mod region;

pub use filter::{nearest_ids, resample};
pub use region::ObjectHints;

use crate::maps::{Maps, Rectified};
use crate::Result;

/// A rectified grid: where its texels lie, and how many.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Grid {
    /// Texel size and the grid's top-left corner on the plane.
    pub rectified: Rectified,
    /// Texels across (+x).
    pub width: usize,
    /// Texels down (+z).
    pub height: usize,
}

impl Grid {
    /// The grid of rectified `maps` (None: camera-frame maps).
    pub fn of(maps: &Maps) -> Option<Self> {
        maps.rectified.map(|rectified| Self {
            rectified,
            width: maps.width(),
            height: maps.height(),
        })
    }
}

/// What `lls rectify` was asked for.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RectifySettings {
    /// Texel size, mm (None: the capture's finest ground resolution).
    pub mm_per_px: Option<f64>,
    /// [x0, z0, x1, z1], world mm (None: the object, [`region::default_region`]).
    pub region_mm: Option<[f64; 4]>,
}

/// The grid `settings` ask for over `maps` (the defaults from `hints` and the maps).
pub fn choose_grid(maps: &Maps, settings: &RectifySettings, hints: &ObjectHints) -> Result<Grid> {
    let region = match settings.region_mm {
        Some(r) => region::check_region(r)?,
        None => region::default_region(maps, hints)?,
    };
    let mm_per_px = match settings.mm_per_px {
        Some(s) => s,
        None => region::finest_mm_per_px(maps, region)?,
    };
    region::grid(region, mm_per_px)
}

/// The camera-frame `maps` rectified as `settings` ask, calling `progress(rows_done, rows)`.
pub fn rectify(
    maps: &Maps,
    settings: &RectifySettings,
    hints: &ObjectHints,
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Result<Maps> {
    if maps.rectified.is_some() {
        return Err(crate::LlsError::setting("maps", "these maps are rectified already"));
    }
    let grid = choose_grid(maps, settings, hints)?;
    resample(maps, &grid, progress)
}
