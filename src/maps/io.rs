//! Reading and writing a maps folder: the fitted parameters of paper §5 (the vector
//! (ρ_d, ρ_s, α, ρ_trans, n̂, d) of eq. 1 per pixel) as float OpenEXR files, 8-bit PNG previews
//! and a `maps.toml` manifest.
//!
//! Layout of a maps folder (all files written atomically: temp sibling + rename):
//!
//! | file               | channels      | content                                             |
//! |--------------------|---------------|-----------------------------------------------------|
//! | `maps.toml`        |               | manifest: format, version, size, units, camera, ... |
//! | `rho_d.exr`        | R, G, B (f32) | diffuse albedo ρ_d, linear, unitless (f_d = ρ_d/π)  |
//! | `rho_s.exr`        | R, G, B (f32) | specular coefficient ρ_s of eq. 1, linear           |
//! | `alpha.exr`        | Y (f32)       | Ward roughness α                                    |
//! | `residual.exr`     | Y (f32)       | RMS fit residual, unit-irradiance reflectance       |
//! | `mask.exr`         | Y (f32)       | mask bits ([`super::mask`]) stored as exact floats  |
//! | `displacement.exr` | Y (f32)       | optional: displacement d above the xz plane, mm     |
//! | `normal.exr`       | R, G, B (f32) | optional: unit normal, world x, y, z                |
//! | `translucency.exr` | R, G, B (f32) | optional: ρ_trans, linear                           |
//! | `rho_d.png`        | sRGB 8-bit    | ρ_d × `preview.rho_d_scale` (99th percentile → 1)   |
//! | `rho_s.png`        | sRGB 8-bit    | ρ_s × `preview.rho_s_scale` (99th percentile → 1)   |
//! | `alpha.png`        | gray 8-bit    | α × `preview.alpha_scale` (= 1/0.5), not sRGB coded |
//! | `residual.png`     | gray 8-bit    | residual × `preview.residual_scale` (99th pct → 1)  |
//! | `mask.png`         | RGB 8-bit     | white = valid, else the colour of the first set bit |
//! | `normal.png`       | RGB 8-bit     | optional: tangent-space normal, (n + 1)/2           |
//!
//! `normal.png` uses the OpenGL tangent-space convention (green = image up) with the frame
//! tangent = world +x, bitangent = world −z, normal = world +y: pixel = ((n.x, −n.z, n.y) + 1)/2.
//! For the capture camera (on the +z side, looking towards −z), world +x is image right and
//! world −z is image up, so the map can be applied directly in a renderer.
//!
//! Mask preview colours (first set bit): clipped red, window outside pass orange, no signal blue,
//! no specular fit magenta, no surface black, unknown bits grey.
//!
//! Percentile scales are taken over valid pixels (mask 0), or over all pixels when none is valid.
//! Optional maps are present in a read-back [`Maps`] exactly when the manifest lists their EXR.

use super::{mask, Maps, MaterialMaps};
use crate::capture::camera::{Camera, Intrinsics};
use crate::{LlsError, Result};
use nalgebra::Matrix3;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// The manifest's file name.
pub const MANIFEST: &str = "maps.toml";
/// The manifest's `format` value.
pub const FORMAT: &str = "lls-maps";
/// The manifest's `version` value written by this build (and the only one it reads).
pub const VERSION: u32 = 1;

/// Preview scale of `alpha.png`: α = 0.5 maps to white.
const ALPHA_PREVIEW_SCALE: f32 = 2.0;

/// `maps.toml`.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Manifest {
    format: String,
    version: u32,
    width: usize,
    height: usize,
    /// The capture folder the maps were fitted from, as given.
    source: String,
    /// Every file of the folder except the manifest.
    files: Vec<String>,
    /// Map name → unit / meaning.
    units: BTreeMap<String, String>,
    preview: PreviewScales,
    camera: ManifestCamera,
    /// Present when the maps are one tile of a larger image (`lls fit --tile`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    tile: Option<ManifestTile>,
}

/// A tile's place in the full image; `camera` is the tile's own.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ManifestTile {
    x0: u32,
    y0: u32,
    full_width: u32,
    full_height: u32,
}

/// Multipliers applied to linear values before 8-bit encoding of the previews.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct PreviewScales {
    rho_d_scale: f32,
    rho_s_scale: f32,
    alpha_scale: f32,
    residual_scale: f32,
    normal_encoding: String,
}

/// The camera the maps are aligned with (same fields as the capture manifest's camera, without
/// the response: maps are linear).
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ManifestCamera {
    width: u32,
    height: u32,
    focal_px: f64,
    principal_point_px: [f64; 2],
    position_mm: [f64; 3],
    /// Rows of the rotation taking camera directions (x right, y down, z forward) to world.
    world_from_camera: [[f64; 3]; 3],
}

impl ManifestCamera {
    fn from_camera(c: &Camera) -> Self {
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

    fn to_camera(&self, file: &Path) -> Result<Camera> {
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

fn maps_err(file: &Path, problem: impl Into<String>) -> LlsError {
    LlsError::Maps {
        file: file.to_path_buf(),
        problem: problem.into(),
    }
}

/// Writes `maps` into the existing folder `dir` (see the module docs for the layout).
pub fn write_maps(dir: &Path, maps: &Maps) -> Result<()> {
    let (w, h) = (maps.width(), maps.height());
    let n = w * h;
    if w == 0 || h == 0 {
        return Err(maps_err(dir, format!("maps have an empty size {w}×{h}")));
    }
    let check = |file: &str, len: usize| -> Result<()> {
        if len != n {
            return Err(maps_err(
                &dir.join(file),
                format!("map has {len} pixels, expected {w}×{h} = {n}"),
            ));
        }
        Ok(())
    };
    let m = &maps.material;
    check("rho_d.exr", m.rho_d.len())?;
    check("rho_s.exr", m.rho_s.len())?;
    check("alpha.exr", m.alpha.len())?;
    check("residual.exr", maps.residual.len())?;
    check("mask.exr", maps.mask.len())?;
    if let Some(d) = &maps.displacement_mm {
        check("displacement.exr", d.len())?;
    }
    if let Some(v) = &maps.normal {
        check("normal.exr", v.len())?;
    }
    if let Some(v) = &maps.translucency {
        check("translucency.exr", v.len())?;
    }

    // Every file is encoded independently: in parallel (a full-resolution fit writes a dozen
    // files of tens of megapixels).
    use rayon::prelude::*;
    type Job<'a> = Box<dyn Fn() -> Result<()> + Send + Sync + 'a>;
    let mut files = Vec::new();
    let path = |name: &str| dir.join(name);
    let mask_f: Vec<f32> = maps.mask.iter().map(|&b| b as f32).collect();
    let valid: Vec<bool> = maps.mask.iter().map(|&b| super::mask::is_valid(b)).collect();
    let gray = |v: &[f32], s: f32| -> Vec<[u8; 3]> { v.iter().map(|&x| [quantize(x * s); 3]).collect() };
    let mut jobs: Vec<Job> = Vec::new();
    files.extend(["rho_d.exr", "rho_s.exr", "alpha.exr", "residual.exr", "mask.exr"].map(String::from));
    jobs.push(Box::new(|| write_rgb_exr(&path("rho_d.exr"), w, h, &m.rho_d)));
    jobs.push(Box::new(|| write_rgb_exr(&path("rho_s.exr"), w, h, &m.rho_s)));
    jobs.push(Box::new(|| write_gray_exr(&path("alpha.exr"), w, h, &m.alpha)));
    jobs.push(Box::new(|| write_gray_exr(&path("residual.exr"), w, h, &maps.residual)));
    jobs.push(Box::new(|| write_gray_exr(&path("mask.exr"), w, h, &mask_f)));
    if let Some(d) = &maps.displacement_mm {
        files.push("displacement.exr".into());
        jobs.push(Box::new(move || write_gray_exr(&path("displacement.exr"), w, h, d)));
    }
    if let Some(v) = &maps.normal {
        files.push("normal.exr".into());
        jobs.push(Box::new(move || write_rgb_exr(&path("normal.exr"), w, h, v)));
    }
    if let Some(v) = &maps.translucency {
        files.push("translucency.exr".into());
        jobs.push(Box::new(move || write_rgb_exr(&path("translucency.exr"), w, h, v)));
    }

    let (rho_d_scale, (rho_s_scale, residual_scale)) = rayon::join(
        || percentile_scale(m.rho_d.as_flattened(), &valid, 3) as f32,
        || {
            rayon::join(
                || percentile_scale(m.rho_s.as_flattened(), &valid, 3) as f32,
                || percentile_scale(&maps.residual, &valid, 1) as f32,
            )
        },
    );
    files.extend(["rho_d.png", "rho_s.png", "alpha.png", "residual.png", "mask.png"].map(String::from));
    jobs.push(Box::new(move || {
        write_png_srgb(&path("rho_d.png"), w, h, &m.rho_d, rho_d_scale)
    }));
    jobs.push(Box::new(move || {
        write_png_srgb(&path("rho_s.png"), w, h, &m.rho_s, rho_s_scale)
    }));
    jobs.push(Box::new(move || {
        write_png_u8(&path("alpha.png"), w, h, &gray(&m.alpha, ALPHA_PREVIEW_SCALE))
    }));
    jobs.push(Box::new(move || {
        write_png_u8(&path("residual.png"), w, h, &gray(&maps.residual, residual_scale))
    }));
    jobs.push(Box::new(move || {
        let mask_rgb: Vec<[u8; 3]> = maps.mask.iter().map(|&b| mask_colour(b)).collect();
        write_png_u8(&path("mask.png"), w, h, &mask_rgb)
    }));
    if let Some(v) = &maps.normal {
        files.push("normal.png".into());
        jobs.push(Box::new(move || {
            let enc = |x: f32| quantize((x + 1.0) * 0.5);
            let rgb: Vec<[u8; 3]> = v.iter().map(|n| [enc(n[0]), enc(-n[2]), enc(n[1])]).collect();
            write_png_u8(&path("normal.png"), w, h, &rgb)
        }));
    }
    jobs.par_iter().try_for_each(|job| job())?;

    let manifest = Manifest {
        format: FORMAT.into(),
        version: VERSION,
        width: w,
        height: h,
        source: maps.source.clone(),
        files,
        units: units(),
        preview: PreviewScales {
            rho_d_scale,
            rho_s_scale,
            alpha_scale: ALPHA_PREVIEW_SCALE,
            residual_scale,
            normal_encoding: "OpenGL tangent space, (n+1)/2; tangent = world +x, \
                              bitangent = world -z, normal = world +y"
                .into(),
        },
        camera: ManifestCamera::from_camera(&maps.camera),
        tile: maps.tile.map(|t| ManifestTile {
            x0: t.rect.x0,
            y0: t.rect.y0,
            full_width: t.full_width,
            full_height: t.full_height,
        }),
    };
    let path = dir.join(MANIFEST);
    let text = toml::to_string(&manifest).map_err(|e| maps_err(&path, format!("cannot serialise manifest: {e}")))?;
    crate::atomic::write_file(&path, text.as_bytes())
}

fn units() -> BTreeMap<String, String> {
    [
        ("rho_d", "linear diffuse albedo, unitless (f_d = rho_d/pi)"),
        ("rho_s", "linear Ward specular coefficient of eq. 1, unitless"),
        ("alpha", "Ward roughness, unitless (slope)"),
        ("residual", "RMS fit residual, unit-irradiance reflectance"),
        (
            "mask",
            "validity bits: 1 clipped, 2 window outside pass, 4 no signal, 8 diffuse only (still valid), 16 no surface",
        ),
        ("displacement", "mm above the xz plane"),
        ("normal", "unit vector, world frame (x, y, z)"),
        ("translucency", "linear translucency rho_trans, unitless"),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v.to_string()))
    .collect()
}

/// 1 / (99th percentile of the finite values of valid pixels, of all pixels when none is valid);
/// 1 when that is not positive (the PNG previews' and the viewer's scale).
/// `per_pixel` values belong to each pixel of `valid`.
pub fn percentile_scale(values: &[f32], valid: &[bool], per_pixel: usize) -> f64 {
    use rayon::prelude::*;
    let is_valid = |k: usize| valid.get(k / per_pixel).copied().unwrap_or(false);
    let any_valid = values.par_iter().enumerate().any(|(k, v)| v.is_finite() && is_valid(k));
    let p99 = crate::metrics::percentile_f32_where(values, |k| !any_valid || is_valid(k), 99.0);
    if p99.is_finite() && p99 > 0.0 {
        1.0 / p99
    } else {
        1.0
    }
}

/// The preview colour of a mask value: white when valid, else the colour of its first set bit.
fn mask_colour(m: u32) -> [u8; 3] {
    if m == 0 {
        return [255, 255, 255];
    }
    if mask::is_valid(m) {
        return [235, 215, 245]; // valid, diffuse only: pale lilac
    }
    let bad = m & mask::INVALID;
    let first = 1u32 << bad.trailing_zeros();
    match first {
        mask::CLIPPED => [230, 30, 30],
        mask::OUTSIDE_PASS => [245, 150, 20],
        mask::NO_SIGNAL => [30, 60, 220],
        mask::NO_SPECULAR => [200, 40, 200],
        mask::NO_SURFACE => [0, 0, 0],
        _ => [128, 128, 128],
    }
}

/// [0, 1] → 0..=255, NaN → 0.
fn quantize(v: f32) -> u8 {
    if v.is_nan() {
        0
    } else {
        (v.clamp(0.0, 1.0) * 255.0).round() as u8
    }
}

/// The sRGB transfer function (linear [0, 1] → encoded [0, 1]).
fn srgb_encode(l: f32) -> f32 {
    let l = if l.is_nan() { 0.0 } else { l.clamp(0.0, 1.0) };
    if l <= 0.003_130_8 {
        12.92 * l
    } else {
        1.055 * l.powf(1.0 / 2.4) - 0.055
    }
}

/// Writes a linear RGB float image as a 32-bit float OpenEXR file (channels R, G, B), atomically.
pub fn write_rgb_exr(path: &Path, width: usize, height: usize, rgb: &[[f32; 3]]) -> Result<()> {
    use exr::prelude::*;
    check_len(path, width, height, rgb.len())?;
    // The encoder reads the pixels through a closure: no per-channel copies of a map.
    let channels = SpecificChannels::rgb(|p: Vec2<usize>| {
        let v = rgb[p.y() * width + p.x()];
        (v[0], v[1], v[2])
    });
    let image = Image::from_encoded_channels((width, height), exr_encoding(), channels);
    crate::atomic::write_with(path, |w| image.write().to_buffered(w).map_err(|e| exr_error(path, e)))
}

/// Writes a single-channel float image (channel Y) as OpenEXR, atomically.
fn write_gray_exr(path: &Path, width: usize, height: usize, values: &[f32]) -> Result<()> {
    use exr::prelude::*;
    check_len(path, width, height, values.len())?;
    let channels = SpecificChannels::build()
        .with_channel("Y")
        .with_pixel_fn(|p: Vec2<usize>| (values[p.y() * width + p.x()],));
    let image = Image::from_encoded_channels((width, height), exr_encoding(), channels);
    crate::atomic::write_with(path, |w| image.write().to_buffered(w).map_err(|e| exr_error(path, e)))
}

/// RLE: the deflate of SMALL_LOSSLESS costs seconds on a full-resolution fit for ~2× on disk.
/// Blocks in increasing order: the blocks are compressed in parallel, and without an order the
/// file's bytes would differ from run to run (the pixels would not).
fn exr_encoding() -> exr::prelude::Encoding {
    exr::prelude::Encoding {
        line_order: exr::prelude::LineOrder::Increasing,
        ..exr::prelude::Encoding::FAST_LOSSLESS
    }
}

fn check_len(path: &Path, width: usize, height: usize, len: usize) -> Result<()> {
    if width == 0 || height == 0 || len != width * height {
        return Err(LlsError::Image {
            file: path.to_path_buf(),
            problem: format!("{len} pixels do not make a {width}×{height} image"),
        });
    }
    Ok(())
}

fn exr_error(path: &Path, e: exr::error::Error) -> LlsError {
    LlsError::Image {
        file: path.to_path_buf(),
        problem: format!("cannot encode OpenEXR: {e}"),
    }
}

/// Writes linear RGB × `scale` as an sRGB-encoded 8-bit PNG, atomically (values clamped to
/// [0, 1] after scaling; NaN → black).
pub fn write_png_srgb(path: &Path, width: usize, height: usize, rgb_linear: &[[f32; 3]], scale: f32) -> Result<()> {
    let enc = |v: f32| quantize(srgb_encode(v * scale));
    let rgb: Vec<[u8; 3]> = rgb_linear.iter().map(|p| [enc(p[0]), enc(p[1]), enc(p[2])]).collect();
    write_png_u8(path, width, height, &rgb)
}

/// Writes 8-bit RGB code values as a PNG, atomically.
fn write_png_u8(path: &Path, width: usize, height: usize, rgb: &[[u8; 3]]) -> Result<()> {
    check_len(path, width, height, rgb.len())?;
    let (w, h) = match (u32::try_from(width), u32::try_from(height)) {
        (Ok(w), Ok(h)) => (w, h),
        _ => {
            return Err(LlsError::Image {
                file: path.to_path_buf(),
                problem: "image too large".into(),
            })
        }
    };
    crate::atomic::write_with(path, |out| {
        crate::export::png::encode_u8_into(out, path, w as usize, h as usize, 3, rgb.as_flattened())
    })
}

/// Reads a maps folder written by [`write_maps`].
pub fn read_maps(dir: &Path) -> Result<Maps> {
    let mpath = dir.join(MANIFEST);
    if !mpath.is_file() {
        return Err(maps_err(&mpath, "not found (is this a maps folder?)"));
    }
    let text = std::fs::read_to_string(&mpath).map_err(|e| LlsError::io(&mpath, e))?;
    let man: Manifest = toml::from_str(&text).map_err(|e| maps_err(&mpath, format!("cannot parse: {e}")))?;
    if man.format != FORMAT {
        return Err(maps_err(
            &mpath,
            format!("format is `{}`, expected `{FORMAT}`", man.format),
        ));
    }
    if man.version != VERSION {
        return Err(maps_err(
            &mpath,
            format!("version {} is not supported (expected {VERSION})", man.version),
        ));
    }
    let (w, h) = (man.width, man.height);
    if w == 0 || h == 0 || w.checked_mul(h).is_none() {
        return Err(maps_err(&mpath, format!("size {w}×{h} is invalid")));
    }
    let camera = man.camera.to_camera(&mpath)?;
    let tile = match &man.tile {
        None => None,
        Some(t) => {
            let rect = crate::capture::PixelRect {
                x0: t.x0,
                y0: t.y0,
                width: w as u32,
                height: h as u32,
            };
            if !crate::capture::PixelRect::full(t.full_width as usize, t.full_height as usize).contains_rect(&rect) {
                return Err(maps_err(
                    &mpath,
                    format!(
                        "tile at ({}, {}) of size {w}×{h} does not lie inside the {}×{} image",
                        t.x0, t.y0, t.full_width, t.full_height
                    ),
                ));
            }
            Some(crate::maps::Tile {
                rect,
                full_width: t.full_width,
                full_height: t.full_height,
            })
        }
    };
    let listed = |name: &str| man.files.iter().any(|f| f == name);
    let read =
        |name: &str, channels: &[&str]| -> Result<Vec<Vec<f32>>> { read_exr_channels(&dir.join(name), w, h, channels) };
    let rgb = |name: &str| -> Result<Vec<[f32; 3]>> {
        let c = read(name, &["R", "G", "B"])?;
        Ok((0..w * h).map(|k| [c[0][k], c[1][k], c[2][k]]).collect())
    };
    let gray = |name: &str| -> Result<Vec<f32>> { Ok(read(name, &["Y"])?.swap_remove(0)) };
    let optional_rgb = |name: &str| listed(name).then(|| rgb(name)).transpose();

    let mask_path = dir.join("mask.exr");
    let mask = gray("mask.exr")?
        .into_iter()
        .map(|v| {
            if v >= 0.0 && v < (1u32 << 24) as f32 && v.fract() == 0.0 {
                Ok(v as u32)
            } else {
                Err(maps_err(&mask_path, format!("mask value {v} is not a bit set")))
            }
        })
        .collect::<Result<Vec<u32>>>()?;
    Ok(Maps {
        material: MaterialMaps {
            width: w,
            height: h,
            rho_d: rgb("rho_d.exr")?,
            rho_s: rgb("rho_s.exr")?,
            alpha: gray("alpha.exr")?,
        },
        residual: gray("residual.exr")?,
        mask,
        displacement_mm: listed("displacement.exr")
            .then(|| gray("displacement.exr"))
            .transpose()?,
        normal: optional_rgb("normal.exr")?,
        translucency: optional_rgb("translucency.exr")?,
        camera,
        source: man.source,
        tile,
    })
}

/// Reads the named channels of an EXR file, checking its size is `width` × `height`.
fn read_exr_channels(path: &Path, width: usize, height: usize, names: &[&str]) -> Result<Vec<Vec<f32>>> {
    if !path.is_file() {
        return Err(maps_err(path, "not found"));
    }
    let image = exr::prelude::read_first_flat_layer_from_file(path)
        .map_err(|e| maps_err(path, format!("cannot read OpenEXR: {e}")))?;
    let layer = &image.layer_data;
    let (fw, fh) = (layer.size.width(), layer.size.height());
    if (fw, fh) != (width, height) {
        return Err(maps_err(
            path,
            format!("image is {fw}×{fh}, the manifest says {width}×{height}"),
        ));
    }
    names
        .iter()
        .map(|name| {
            let ch = layer
                .channel_data
                .list
                .iter()
                .find(|c| c.name.eq(name))
                .ok_or_else(|| {
                    let have: Vec<String> = layer.channel_data.list.iter().map(|c| c.name.to_string()).collect();
                    maps_err(path, format!("no channel `{name}` (found {})", have.join(", ")))
                })?;
            let v: Vec<f32> = ch.sample_data.values_as_f32().collect();
            if v.len() != width * height {
                return Err(maps_err(path, format!("channel `{name}` has {} samples", v.len())));
            }
            Ok(v)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Vec3;

    fn sample_maps(w: usize, h: usize) -> Maps {
        let k = Intrinsics {
            width: w as u32,
            height: h as u32,
            focal_px: 40.0,
            principal_point_px: [w as f64 / 2.0, h as f64 / 2.0],
        };
        let camera = Camera::tilted(k, Vec3::zeros(), 600.0, 55.0);
        let n = w * h;
        let f = |k: usize, c: usize| ((k * 7 + c * 13) % 17) as f32 / 16.0 + 1e-7 * k as f32;
        let rgb = |o: usize| {
            (0..n)
                .map(|k| [f(k + o, 0), f(k + o, 1), f(k + o, 2)])
                .collect::<Vec<_>>()
        };
        let mut material = MaterialMaps::new(w, h);
        material.rho_d = rgb(0);
        material.rho_s = rgb(3);
        material.alpha = (0..n).map(|k| 0.01 + f(k, 1) * 0.4).collect();
        let normal = (0..n)
            .map(|k| {
                let v = Vec3::new(f(k, 0) as f64 - 0.5, 1.0, f(k, 2) as f64 - 0.5).normalize();
                [v.x as f32, v.y as f32, v.z as f32]
            })
            .collect();
        Maps {
            material,
            residual: (0..n).map(|k| f(k, 2) * 0.01).collect(),
            mask: (0..n).map(|k| [0, 1, 2, 4, 8, 16, 3, 24, 0, 0][k % 10]).collect(),
            displacement_mm: Some((0..n).map(|k| f(k, 1) - 0.3).collect()),
            normal: Some(normal),
            translucency: Some(rgb(5)),
            camera,
            source: "captures/test \"quoted\"".into(),
            tile: None,
        }
    }

    fn assert_same(a: &Maps, b: &Maps) {
        assert_eq!(a.material, b.material);
        assert_eq!(a.residual, b.residual);
        assert_eq!(a.mask, b.mask);
        assert_eq!(a.displacement_mm, b.displacement_mm);
        assert_eq!(a.normal, b.normal);
        assert_eq!(a.translucency, b.translucency);
        assert_eq!(a.camera, b.camera);
        assert_eq!(a.source, b.source);
    }

    #[test]
    fn roundtrip_with_all_optional_maps() {
        let dir = tempfile::tempdir().unwrap();
        let maps = sample_maps(7, 5);
        write_maps(dir.path(), &maps).unwrap();
        for f in [
            "maps.toml",
            "rho_d.exr",
            "mask.png",
            "normal.png",
            "translucency.exr",
            "displacement.exr",
        ] {
            assert!(dir.path().join(f).is_file(), "{f} missing");
        }
        let back = read_maps(dir.path()).unwrap();
        assert_same(&maps, &back);
        // No temp files are left behind.
        let stray: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
            .filter(|n| n.starts_with('.'))
            .collect();
        assert!(stray.is_empty(), "{stray:?}");
    }

    #[test]
    fn roundtrip_without_optional_maps() {
        let dir = tempfile::tempdir().unwrap();
        let mut maps = sample_maps(4, 3);
        maps.displacement_mm = None;
        maps.normal = None;
        maps.translucency = None;
        write_maps(dir.path(), &maps).unwrap();
        assert!(!dir.path().join("normal.png").exists());
        let back = read_maps(dir.path()).unwrap();
        assert_same(&maps, &back);
    }

    #[test]
    fn missing_file_and_size_mismatch_name_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let maps = sample_maps(7, 5);
        write_maps(dir.path(), &maps).unwrap();
        std::fs::remove_file(dir.path().join("alpha.exr")).unwrap();
        let e = read_maps(dir.path()).unwrap_err().to_string();
        assert!(e.contains("alpha.exr") && e.contains("not found"), "{e}");

        write_gray_exr(&dir.path().join("alpha.exr"), 3, 2, &[0.0; 6]).unwrap();
        let e = read_maps(dir.path()).unwrap_err().to_string();
        assert!(e.contains("alpha.exr") && e.contains("3×2"), "{e}");

        std::fs::write(dir.path().join("alpha.exr"), b"garbage").unwrap();
        let e = read_maps(dir.path()).unwrap_err().to_string();
        assert!(e.contains("alpha.exr"), "{e}");

        let empty = tempfile::tempdir().unwrap();
        let e = read_maps(empty.path()).unwrap_err().to_string();
        assert!(e.contains("maps.toml"), "{e}");
    }

    #[test]
    fn inconsistent_maps_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let mut maps = sample_maps(7, 5);
        maps.residual.pop();
        let e = write_maps(dir.path(), &maps).unwrap_err().to_string();
        assert!(e.contains("residual.exr"), "{e}");
        assert!(write_rgb_exr(&dir.path().join("x.exr"), 2, 2, &[[0.0; 3]; 3]).is_err());
        assert!(write_png_srgb(&dir.path().join("x.png"), 0, 0, &[], 1.0).is_err());
    }

    #[test]
    fn previews_encode_as_documented() {
        let dir = tempfile::tempdir().unwrap();
        let mut maps = sample_maps(7, 5);
        maps.normal.as_mut().unwrap()[0] = [0.0, 1.0, 0.0];
        maps.mask[1] = mask::NO_SIGNAL | mask::NO_SURFACE;
        write_maps(dir.path(), &maps).unwrap();
        let n = image::open(dir.path().join("normal.png")).unwrap().into_rgb8();
        assert_eq!(n.get_pixel(0, 0).0, [128, 128, 255]);
        let m = image::open(dir.path().join("mask.png")).unwrap().into_rgb8();
        assert_eq!(m.get_pixel(0, 0).0, [255, 255, 255]);
        assert_eq!(m.get_pixel(1, 0).0, mask_colour(mask::NO_SIGNAL));
        let text = std::fs::read_to_string(dir.path().join("maps.toml")).unwrap();
        assert!(
            text.contains("format = \"lls-maps\"") && text.contains("rho_d_scale"),
            "{text}"
        );
        assert_eq!(quantize(srgb_encode(1.0)), 255);
        assert_eq!(quantize(srgb_encode(0.214_041_14)), 128);
    }
}
