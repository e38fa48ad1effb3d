//! The result of a fit: per-pixel material maps in the capture camera's image (paper §5: the
//! parameter vector (ρ_d, ρ_s, α, ρ_trans, n̂, d) per surface point), with diagnostics.
//!
//! All reflectances are linear, unitless (ρ_d is the Lambertian albedo, f_d = ρ_d/π; ρ_s scales
//! the Ward lobe of eq. 1); α is the Ward roughness (radians-like slope); residuals are in the
//! unit-irradiance reflectance units of the trace (see `fit`). Maps are row-major, index
//! `j * width + i` for pixel (i, j), aligned with the capture's camera.

pub mod io;
pub mod merge;
pub mod mesh;
pub mod rectified;
pub mod report;
pub mod uncertainty;

pub use rectified::Rectified;
pub use uncertainty::{SecondLobe, Uncertainty};

use crate::capture::Camera;
use crate::filled::filled;

/// Mask bits: a pixel is valid when its mask is 0.
pub mod mask {
    /// A sample inside the analysis window reached the clip level.
    pub const CLIPPED: u32 = 1;
    /// The analysis window t_m ± Δ (or t_d) lies partly outside the pass.
    pub const OUTSIDE_PASS: u32 = 2;
    /// No usable signal (trace too dark to fit).
    pub const NO_SIGNAL: u32 = 4;
    /// No specular lobe was found (too little energy, or σ beyond the table's range): the pixel
    /// is reported diffuse-only (ρ_s = 0). Informational: such a pixel is still valid.
    pub const NO_SPECULAR: u32 = 8;
    /// The camera ray misses the surface.
    pub const NO_SURFACE: u32 = 16;
    /// The laser line was never seen clearly at this pixel (§7.1): its displacement was filled
    /// in from its neighbours, so its geometry (and everything fitted with it) is uncertain.
    pub const NO_LASER: u32 = 32;
    /// The pixel's highlight clipped, and its lobe was fitted to the unclipped flanks with the
    /// clipped samples as lower bounds (`fit::censored`, which states the rule). Informational:
    /// such a pixel is still valid (a clipped pixel whose flanks do not determine the lobe keeps
    /// [`CLIPPED`] instead).
    pub const CENSORED: u32 = 64;
    /// The two passes do not determine the normal (§7.2: the solve ill-conditioned, the passes'
    /// lobes disagreeing, or a residual beyond the noise; `fit::normal_check`): the normal was
    /// filled from the displacement's, so it and the reflectance fitted with it are not measured.
    pub const NORMAL_FILLED: u32 = 128;
    /// One specular lobe left a residual the noise does not explain and a second lobe was
    /// fitted (`lls fit --lobes 2`, `fit::two_lobe`, which states the rule): the pixel's second
    /// lobe is in [`crate::maps::Maps::second_lobe`]. Informational: such a pixel is still valid.
    pub const TWO_LOBES: u32 = 256;
    /// The laser's pixel footprint straddles a kink or a brightness step that may move its §7.1
    /// height beyond the displacement's tolerance (`fit::laser_footprint`, which states the
    /// rule): the height is the footprint's. Informational: the reflectance stays valid; the
    /// displacement there is not measured to the tolerance.
    pub const LASER_EDGE: u32 = 512;
    /// The bits that make a pixel's estimate untrustworthy.
    pub const INVALID: u32 = CLIPPED | OUTSIDE_PASS | NO_SIGNAL | NO_SURFACE | NO_LASER | NORMAL_FILLED;

    /// Whether a pixel with mask `m` holds a trustworthy estimate.
    pub fn is_valid(m: u32) -> bool {
        m & INVALID == 0
    }

    /// Pixels with each bit set, by the bit's name.
    pub fn counts(flags: &[u32]) -> std::collections::BTreeMap<String, usize> {
        [
            CLIPPED,
            OUTSIDE_PASS,
            NO_SIGNAL,
            NO_SPECULAR,
            NO_SURFACE,
            NO_LASER,
            CENSORED,
            NORMAL_FILLED,
            TWO_LOBES,
            LASER_EDGE,
        ]
        .iter()
        .map(|&b| {
            (
                describe(b)[0].to_string(),
                flags.iter().filter(|&&m| m & b != 0).count(),
            )
        })
        .collect()
    }

    /// Human-readable names of the bits set in `m`, lowest bit first.
    pub fn describe(m: u32) -> Vec<&'static str> {
        let mut v = Vec::new();
        for (bit, name) in [
            (CLIPPED, "clipped"),
            (OUTSIDE_PASS, "window outside pass"),
            (NO_SIGNAL, "no signal"),
            (NO_SPECULAR, "diffuse only"),
            (NO_SURFACE, "no surface"),
            (NO_LASER, "no laser"),
            (CENSORED, "censored"),
            (NORMAL_FILLED, "normal filled"),
            (TWO_LOBES, "two lobes"),
            (LASER_EDGE, "laser edge"),
        ] {
            if m & bit != 0 {
                v.push(name);
            }
        }
        v
    }
}

/// The reflectance parameters per pixel.
#[derive(Clone, Debug, PartialEq)]
pub struct MaterialMaps {
    /// Width in pixels (the camera's, or the tile's).
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Diffuse colour ρ_d (linear RGB).
    pub rho_d: Vec<[f32; 3]>,
    /// Specular colour ρ_s (linear RGB).
    pub rho_s: Vec<[f32; 3]>,
    /// Ward roughness α, shared by the channels.
    pub alpha: Vec<f32>,
}

impl MaterialMaps {
    /// Maps of the given size, every value 0.
    pub fn new(width: usize, height: usize) -> Self {
        let n = width * height;
        Self {
            width,
            height,
            rho_d: filled(n, [0.0; 3]),
            rho_s: filled(n, [0.0; 3]),
            alpha: filled(n, 0.0),
        }
    }
    /// Number of pixels, width × height.
    pub fn len(&self) -> usize {
        self.width * self.height
    }
    /// Whether the maps hold no pixel.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Everything a fit produces, plus what renderers need to place the maps in the world.
#[derive(Clone, Debug)]
pub struct Maps {
    /// ρ_d, ρ_s and α per pixel.
    pub material: MaterialMaps,
    /// RMS of trace − model over the analysis window, unit-irradiance reflectance units.
    pub residual: Vec<f32>,
    /// Validity bits (see [`mask`]); valid when `mask::is_valid`.
    pub mask: Vec<u32>,
    /// Displacement d above the xz plane, mm (None: flat, d = 0).
    pub displacement_mm: Option<Vec<f32>>,
    /// Unit surface normals in the world frame (None: all +y).
    pub normal: Option<Vec<[f32; 3]>>,
    /// Translucency ρ_trans per channel (None: opaque).
    pub translucency: Option<Vec<[f32; 3]>>,
    /// The camera whose pixels the maps are aligned with.
    pub camera: Camera,
    /// Where the maps came from (capture folder, as given), for the report.
    pub source: String,
    /// Set when these maps are one tile of a larger image (`lls fit --tile`, put together by
    /// `lls merge`); `camera` is then the tile's own (cropped) camera.
    pub tile: Option<Tile>,
    /// Set when the maps are rectified (`lls rectify`): pixel (i, j) is then the texel of this
    /// top-view grid, not a camera pixel, and `camera` is the capture camera they were seen by.
    pub rectified: Option<Rectified>,
    /// The reflectance model the material maps are parameters of (`maps.toml`'s `model`).
    pub model: crate::brdf::Model,
    /// Per-pixel 1σ uncertainties of the estimates (None: not estimated).
    pub uncertainty: Option<Uncertainty>,
    /// A second specular lobe where one lobe does not explain the trace (None: one lobe).
    pub second_lobe: Option<SecondLobe>,
}

/// Where a tile's maps lie in the full image.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Tile {
    /// The tile's rectangle in the full image.
    pub rect: crate::capture::PixelRect,
    /// Width of the full image, pixels.
    pub full_width: u32,
    /// Height of the full image, pixels.
    pub full_height: u32,
}

impl Maps {
    /// Width of the maps, pixels.
    pub fn width(&self) -> usize {
        self.material.width
    }
    /// Height of the maps, pixels.
    pub fn height(&self) -> usize {
        self.material.height
    }

    /// Maps of `material` aligned with `camera`'s pixels: residual 0, every pixel valid, no
    /// displacement, normal or translucency map, not a tile; `source` says where they came from.
    pub fn new(material: MaterialMaps, camera: Camera, source: impl Into<String>) -> Self {
        let n = material.len();
        Self {
            material,
            residual: vec![0.0; n],
            mask: vec![0; n],
            displacement_mm: None,
            normal: None,
            translucency: None,
            camera,
            source: source.into(),
            tile: None,
            rectified: None,
            model: crate::brdf::Model::Ward,
            uncertainty: None,
            second_lobe: None,
        }
    }

    /// The world point seen by pixel (i, j): the camera ray through its centre meeting the
    /// surface y = d (flat: y = 0); for rectified maps, the texel's centre at height d.
    pub fn surface_point(&self, i: usize, j: usize) -> Option<crate::Vec3> {
        let d = self
            .displacement_mm
            .as_ref()
            .map_or(0.0, |d| d[j * self.width() + i] as f64);
        match &self.rectified {
            Some(r) => Some(r.texel_point(i, j, d)),
            None => self.camera.point_on_plane(i as f64 + 0.5, j as f64 + 0.5, d),
        }
    }

    /// The surface normal at pixel index `k` (world frame).
    pub fn normal_at(&self, k: usize) -> crate::Vec3 {
        match &self.normal {
            Some(n) => crate::Vec3::new(n[k][0] as f64, n[k][1] as f64, n[k][2] as f64),
            None => crate::Vec3::y(),
        }
    }
}
