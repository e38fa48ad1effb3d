//! `maps.toml`, the maps folder's manifest: its serde schema and the camera's conversion.

use super::maps_err;
use crate::capture::camera::{Camera, Intrinsics};
use crate::Result;
use nalgebra::Matrix3;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// `maps.toml`.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct Manifest {
    pub format: String,
    pub version: u32,
    pub width: usize,
    pub height: usize,
    /// The capture folder the maps were fitted from, as given.
    pub source: String,
    /// Every file of the folder except the manifest.
    pub files: Vec<String>,
    /// Map name → unit / meaning.
    pub units: BTreeMap<String, String>,
    pub preview: PreviewScales,
    pub camera: ManifestCamera,
    /// Present when the maps are one tile of a larger image (`lls fit --tile`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tile: Option<ManifestTile>,
    /// Present when the maps are rectified (`lls rectify`): a top-view texel grid.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rectified: Option<ManifestRectified>,
    /// The reflectance model the material maps are parameters of (absent: `ward`, eq. 1).
    #[serde(default = "ward_name")]
    pub model: String,
}

fn ward_name() -> String {
    crate::brdf::Model::Ward.name().to_string()
}

impl Manifest {
    /// The model named by `model`, or an error naming the field and the models known.
    pub(super) fn model(&self, file: &Path) -> Result<crate::brdf::Model> {
        crate::brdf::Model::from_name(&self.model).ok_or_else(|| {
            maps_err(
                file,
                format!("model = {:?} is not a known reflectance model (ward)", self.model),
            )
        })
    }
}

/// A rectified folder's texel grid (see [`crate::maps::Rectified`]).
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct ManifestRectified {
    /// Texel size, mm.
    pub mm_per_px: f64,
    /// [x0, z0, x1, z1] world mm covered by the grid (+x right, −z up).
    pub region_mm: [f64; 4],
    /// Rows of the affine map from texel coordinates (u, v, 1) to world (x, z, 1), mm; texel
    /// (i, j) spans [i, i+1]×[j, j+1].
    pub world_from_texel_mm: [[f64; 3]; 3],
    /// The normal maps' tangent frame.
    pub tangent_frame: String,
}

impl ManifestRectified {
    pub(super) fn from_rectified(r: &crate::maps::Rectified, w: usize, h: usize) -> Self {
        Self {
            mm_per_px: r.mm_per_px,
            region_mm: r.region_mm(w, h),
            world_from_texel_mm: r.world_from_texel(),
            tangent_frame: "tangent +x (right), bitangent -z (up, OpenGL), normal +y".into(),
        }
    }

    pub(super) fn to_rectified(&self, file: &Path) -> Result<crate::maps::Rectified> {
        let [x0, z0, ..] = self.region_mm;
        let ok = self.mm_per_px.is_finite() && self.mm_per_px > 0.0 && x0.is_finite() && z0.is_finite();
        if !ok {
            return Err(maps_err(file, "rectified.mm_per_px must be > 0 and region_mm finite"));
        }
        Ok(crate::maps::Rectified {
            mm_per_px: self.mm_per_px,
            x0_mm: x0,
            z0_mm: z0,
        })
    }
}

/// A tile's place in the full image; `camera` is the tile's own.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct ManifestTile {
    pub x0: u32,
    pub y0: u32,
    pub full_width: u32,
    pub full_height: u32,
}

impl ManifestTile {
    /// The tile of a `w`×`h` maps folder whose manifest is `file`, checked to lie inside its
    /// image.
    pub(super) fn to_tile(&self, w: usize, h: usize, file: &Path) -> Result<crate::maps::Tile> {
        let t = self;
        let rect = crate::capture::PixelRect {
            x0: t.x0,
            y0: t.y0,
            width: w as u32,
            height: h as u32,
        };
        if !crate::capture::PixelRect::full(t.full_width as usize, t.full_height as usize).contains_rect(&rect) {
            return Err(maps_err(
                file,
                format!(
                    "tile at ({}, {}) of size {w}×{h} does not lie inside the {}×{} image",
                    t.x0, t.y0, t.full_width, t.full_height
                ),
            ));
        }
        Ok(crate::maps::Tile {
            rect,
            full_width: t.full_width,
            full_height: t.full_height,
        })
    }
}

/// Multipliers applied to linear values before 8-bit encoding of the previews.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct PreviewScales {
    pub rho_d_scale: f32,
    pub rho_s_scale: f32,
    pub alpha_scale: f32,
    pub residual_scale: f32,
    pub normal_encoding: String,
}

/// The camera the maps are aligned with (same fields as the capture manifest's camera, without
/// the response: maps are linear).
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct ManifestCamera {
    pub width: u32,
    pub height: u32,
    pub focal_px: f64,
    pub principal_point_px: [f64; 2],
    pub position_mm: [f64; 3],
    /// Rows of the rotation taking camera directions (x right, y down, z forward) to world.
    pub world_from_camera: [[f64; 3]; 3],
}

impl ManifestCamera {
    pub(super) fn from_camera(c: &Camera) -> Self {
        let m = c.world_from_camera;
        Self {
            width: c.intrinsics.width,
            height: c.intrinsics.height,
            focal_px: c.intrinsics.focal_px,
            principal_point_px: c.intrinsics.principal_point_px,
            position_mm: [c.position_mm.x, c.position_mm.y, c.position_mm.z],
            world_from_camera: [0, 1, 2].map(|r| [m[(r, 0)], m[(r, 1)], m[(r, 2)]]),
        }
    }

    pub(super) fn to_camera(&self, file: &Path) -> Result<Camera> {
        let m = self.world_from_camera;
        let r = Matrix3::from_row_slice(&[
            m[0][0], m[0][1], m[0][2], m[1][0], m[1][1], m[1][2], m[2][0], m[2][1], m[2][2],
        ]);
        let orth = (r.transpose() * r - Matrix3::identity()).norm();
        if !(orth < 1e-6 && (r.determinant() - 1.0).abs() < 1e-6) {
            return Err(maps_err(file, "camera.world_from_camera is not a rotation matrix"));
        }
        let finite = self.focal_px.is_finite()
            && self.focal_px > 0.0
            && self
                .principal_point_px
                .iter()
                .chain(&self.position_mm)
                .all(|v| v.is_finite());
        if !finite {
            return Err(maps_err(file, "camera intrinsics or position are not finite"));
        }
        Ok(Camera {
            intrinsics: Intrinsics {
                width: self.width,
                height: self.height,
                focal_px: self.focal_px,
                principal_point_px: self.principal_point_px,
            },
            distortion: Default::default(),
            position_mm: crate::Vec3::from(self.position_mm),
            world_from_camera: r,
        })
    }
}

/// Map name → unit / meaning, as `maps.toml` lists them.
pub(super) fn units() -> BTreeMap<String, String> {
    [
        ("rho_d", "linear diffuse albedo, unitless (f_d = rho_d/pi)"),
        ("rho_s", "linear Ward specular coefficient of eq. 1, unitless"),
        ("alpha", "Ward roughness, unitless (slope)"),
        ("residual", "RMS fit residual, unit-irradiance reflectance"),
        ("displacement", "mm above the xz plane"),
        ("normal", "unit vector, world frame (x, y, z)"),
        ("translucency", "linear translucency rho_trans, unitless"),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v.to_string()))
    .chain([("mask".to_string(), mask_description())])
    .collect()
}

/// The meaning of the mask bits, each named by [`crate::maps::mask::describe`] (the bits' one
/// definition), e.g. `"validity bits: 1 clipped, …, 8 diffuse only (still valid), …"`.
pub(super) fn mask_description() -> String {
    use crate::maps::mask;
    let bits: Vec<String> = (0..32)
        .map(|k| 1u32 << k)
        .filter_map(|b| {
            let name = *mask::describe(b).first()?;
            let note = if mask::is_valid(b) { " (still valid)" } else { "" };
            Some(format!("{b} {name}{note}"))
        })
        .collect();
    format!(
        "validity bits: {}; a pixel is valid when no bit but a still-valid one is set",
        bits.join(", ")
    )
}
