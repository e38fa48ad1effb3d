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
//! | `surface.ply`      |               | with the displacement: its mesh ([`super::mesh`])   |
//! | `normal.exr`       | R, G, B (f32) | optional: unit normal, world x, y, z                |
//! | `translucency.exr` | R, G, B (f32) | optional: ρ_trans, linear                           |
//! | `sigma_*.exr`      | f32           | optional: 1σ uncertainties ([`uncertainty`])        |
//! | `rho_s2.exr`, `alpha2.exr` | f32   | optional: a second specular lobe ([`second_lobe`])  |
//! | `rho_d.png`        | sRGB 8-bit    | ρ_d × `preview.rho_d_scale` (99th percentile → 1)   |
//! | `rho_s.png`        | sRGB 8-bit    | ρ_s × `preview.rho_s_scale` (99th percentile → 1)   |
//! | `alpha.png`        | gray 8-bit    | α × `preview.alpha_scale` (= 1/0.5), not sRGB coded |
//! | `residual.png`     | gray 8-bit    | residual × `preview.residual_scale` (99th pct → 1)  |
//! | `mask.png`         | RGB 8-bit     | white = valid, else the colour of the first set bit |
//! | `normal_tangent.png` | RGB 8-bit   | optional: tangent-space normal, (n + 1)/2           |
//!
//! `normal_tangent.png` uses the OpenGL tangent-space convention (green = image up) with the frame
//! tangent = world +x, bitangent = world −z, normal = world +y: pixel = ((n.x, −n.z, n.y) + 1)/2.
//! For the capture camera (on the +z side, looking towards −z), world +x is image right and
//! world −z is image up, so the map can be applied directly in a renderer.
//!
//! Mask preview colours (first set bit): clipped red, window outside pass orange, no signal blue,
//! no surface black, no laser teal, normal filled green, unknown bits grey; valid but diffuse only pale lilac.
//! `maps.toml`'s `units.mask` names every bit from [`super::mask::describe`], the bits' one
//! definition.
//!
//! Percentile scales are taken over valid pixels (mask 0), or over all pixels when none is valid.
//! Optional maps are present in a read-back [`Maps`] exactly when the manifest lists their EXR.
//!
//! Files: [`manifest`] (`maps.toml`'s schema), [`exr`] (the float maps), [`previews`] (the PNGs);
//! the folder is written and read here.

mod exr;
mod exr_bands;
mod manifest;
mod mesh_bands;
mod preview_bands;
mod previews;
mod second_lobe;
mod stream;
#[cfg(test)]
mod tests;
mod uncertainty;

pub use exr::write_rgb_exr;
pub use preview_bands::PngBands;
pub use previews::{percentile_scale, write_png_srgb};
pub use stream::MapsWriter;

use super::{Maps, MaterialMaps};
use crate::{LlsError, Result};
use exr::{read_exr_channels, write_gray_exr};
use manifest::{units, Manifest, ManifestCamera, ManifestRectified, ManifestTile, PreviewScales};
use previews::{gray, mask_colour, normal_rgb, write_png_u8};
use rayon::prelude::*;
use std::path::Path;

/// The manifest's file name.
pub const MANIFEST: &str = "maps.toml";
/// The mesh of the displaced surface, written (and listed in `files`) with a displacement map.
pub const MESH: &str = "surface.ply";
/// The 8-bit tangent-space normal preview (the world-frame normals are `normal.exr`).
pub const NORMAL_PREVIEW: &str = "normal_tangent.png";
/// The manifest's `format` value.
pub const FORMAT: &str = "lls-maps";
/// The manifest's `version` value written by this build (and the only one it reads).
pub const VERSION: u32 = 1;

/// Preview scale of `alpha.png`: α = 0.5 maps to white.
const ALPHA_PREVIEW_SCALE: f32 = 2.0;

/// A `Maps` error about `file`.
fn maps_err(file: &Path, problem: impl Into<String>) -> LlsError {
    LlsError::Maps {
        file: file.to_path_buf(),
        problem: problem.into(),
    }
}

/// Writes `maps` into the existing folder `dir` (see the module docs for the layout), the mesh
/// `surface.ply` included when the maps have a displacement.
pub fn write_maps(dir: &Path, maps: &Maps) -> Result<()> {
    check_sizes(dir, maps)?;
    // Every file is encoded independently: in parallel (a full-resolution fit writes a dozen
    // files of tens of megapixels).
    let mask_f: Vec<f32> = maps.mask.iter().map(|&b| b as f32).collect();
    let mut files = Vec::new();
    let mut jobs: Vec<Job> = Vec::new();
    exr_jobs(dir, maps, &mask_f, &mut files, &mut jobs);
    uncertainty::jobs(dir, maps, &mut files, &mut jobs);
    second_lobe::jobs(dir, maps, &mut files, &mut jobs);
    if maps.displacement_mm.is_some() {
        files.push(MESH.into());
        jobs.push(Box::new(move || super::mesh::write_ply(&dir.join(MESH), maps)));
    }
    let valid: Vec<bool> = maps.mask.iter().map(|&b| super::mask::is_valid(b)).collect();
    let preview = preview_scales(maps, &valid);
    preview_jobs(dir, maps, &preview, &mut files, &mut jobs);
    jobs.par_iter().try_for_each(|job| job())?;

    write_manifest(dir, maps, files, preview)
}

/// Writes `maps.toml` into `dir` for `maps` (only its size and metadata are read: camera,
/// tile, model, which optional maps it has), listing `files`.
fn write_manifest(dir: &Path, maps: &Maps, files: Vec<String>, preview: PreviewScales) -> Result<()> {
    let manifest = Manifest {
        format: FORMAT.into(),
        version: VERSION,
        width: maps.width(),
        height: maps.height(),
        source: maps.source.clone(),
        files,
        units: second_lobe::units(uncertainty::units(units(), maps), maps),
        preview,
        camera: ManifestCamera::from_camera(&maps.camera),
        tile: maps.tile.map(|t| ManifestTile {
            x0: t.rect.x0,
            y0: t.rect.y0,
            full_width: t.full_width,
            full_height: t.full_height,
        }),
        rectified: maps
            .rectified
            .map(|r| ManifestRectified::from_rectified(&r, maps.width(), maps.height())),
        model: maps.model.name().to_string(),
    };
    let path = dir.join(MANIFEST);
    let text = toml::to_string(&manifest).map_err(|e| maps_err(&path, format!("cannot serialise manifest: {e}")))?;
    crate::atomic::write_file(&path, text.as_bytes())
}

/// One file of the folder, encoded and written.
pub(super) type Job<'a> = Box<dyn Fn() -> Result<()> + Send + Sync + 'a>;

/// Fails unless every map has a pixel per pixel of the (non-empty) maps.
fn check_sizes(dir: &Path, maps: &Maps) -> Result<()> {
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
    if let Some(u) = &maps.uncertainty {
        check("sigma_rho_d.exr", u.rho_d.len())?;
        check("sigma_rho_s.exr", u.rho_s.len())?;
        check("sigma_alpha.exr", u.alpha.len())?;
        if let Some(n) = &u.normal_deg {
            check("sigma_normal_deg.exr", n.len())?;
        }
    }
    second_lobe::check(maps, &check)?;
    Ok(())
}

/// The EXR files' jobs (and names, in the manifest's order); `mask_f`: the mask as floats.
fn exr_jobs<'a>(dir: &'a Path, maps: &'a Maps, mask_f: &'a [f32], files: &mut Vec<String>, jobs: &mut Vec<Job<'a>>) {
    let (w, h) = (maps.width(), maps.height());
    let m = &maps.material;
    let path = move |name: &str| dir.join(name);
    files.extend(["rho_d.exr", "rho_s.exr", "alpha.exr", "residual.exr", "mask.exr"].map(String::from));
    jobs.push(Box::new(move || write_rgb_exr(&path("rho_d.exr"), w, h, &m.rho_d)));
    jobs.push(Box::new(move || write_rgb_exr(&path("rho_s.exr"), w, h, &m.rho_s)));
    jobs.push(Box::new(move || write_gray_exr(&path("alpha.exr"), w, h, &m.alpha)));
    jobs.push(Box::new(move || {
        write_gray_exr(&path("residual.exr"), w, h, &maps.residual)
    }));
    jobs.push(Box::new(move || write_gray_exr(&path("mask.exr"), w, h, mask_f)));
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
}

/// The previews' scales: 99th percentiles over the `valid` pixels.
fn preview_scales(maps: &Maps, valid: &[bool]) -> PreviewScales {
    let m = &maps.material;
    let (rho_d, (rho_s, residual)) = rayon::join(
        || percentile_scale(m.rho_d.as_flattened(), valid, 3) as f32,
        || {
            rayon::join(
                || percentile_scale(m.rho_s.as_flattened(), valid, 3) as f32,
                || percentile_scale(&maps.residual, valid, 1) as f32,
            )
        },
    );
    preview_scales_of(rho_d, rho_s, residual)
}

/// The previews' scales, given those of ρ_d, ρ_s and the residual.
fn preview_scales_of(rho_d_scale: f32, rho_s_scale: f32, residual_scale: f32) -> PreviewScales {
    PreviewScales {
        rho_d_scale,
        rho_s_scale,
        alpha_scale: ALPHA_PREVIEW_SCALE,
        residual_scale,
        normal_encoding: "OpenGL tangent space, (n+1)/2; tangent = world +x, \
                          bitangent = world -z, normal = world +y"
            .into(),
    }
}

/// The PNG previews' jobs (and names, in the manifest's order).
fn preview_jobs<'a>(
    dir: &'a Path,
    maps: &'a Maps,
    p: &PreviewScales,
    files: &mut Vec<String>,
    jobs: &mut Vec<Job<'a>>,
) {
    let (w, h) = (maps.width(), maps.height());
    let m = &maps.material;
    let path = move |name: &str| dir.join(name);
    let (rho_d_scale, rho_s_scale, residual_scale) = (p.rho_d_scale, p.rho_s_scale, p.residual_scale);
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
        files.push(NORMAL_PREVIEW.into());
        jobs.push(Box::new(move || {
            write_png_u8(&path(NORMAL_PREVIEW), w, h, &normal_rgb(v))
        }));
    }
}

/// Reads a maps folder written by [`write_maps`].
pub fn read_maps(dir: &Path) -> Result<Maps> {
    let (mpath, man) = read_manifest(dir)?;
    let (w, h) = (man.width, man.height);
    if w == 0 || h == 0 || w.checked_mul(h).is_none() {
        return Err(maps_err(&mpath, format!("size {w}×{h} is invalid")));
    }
    let camera = man.camera.to_camera(&mpath)?;
    let tile = man.tile.as_ref().map(|t| t.to_tile(w, h, &mpath)).transpose()?;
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
    let model = man.model(&mpath)?;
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
        rectified: man.rectified.as_ref().map(|r| r.to_rectified(&mpath)).transpose()?,
        model,
        uncertainty: uncertainty::read(dir, w, h, &listed)?,
        second_lobe: second_lobe::read(dir, w, h, &listed)?,
    })
}

/// The files `dir`'s `maps.toml` lists (every file `write_maps` wrote but the manifest), in
/// writing order.
pub fn listed_files(dir: &Path) -> Result<Vec<String>> {
    Ok(read_manifest(dir)?.1.files)
}

/// `maps.toml` of the folder `dir` (its path and contents), its format and version checked.
fn read_manifest(dir: &Path) -> Result<(std::path::PathBuf, Manifest)> {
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
    Ok((mpath, man))
}
