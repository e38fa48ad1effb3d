//! `lls export maps/ --maps-png dir/` and `--maps-tiff dir/`: every map as a 16-bit PNG or an
//! uncompressed 16-bit TIFF for other tools (paper §5's parameter vector (ρ_d, ρ_s, α, ρ_trans,
//! n̂, d) plus the fit's residual and mask). The two folders hold the same code values; TIFF is
//! for readers that reduce 16-bit RGB PNGs to 8 bits (`docs/export.md`).
//!
//! Each file stores code values q ∈ 0..=65535 of a linear quantity v = offset + scale · q/65535;
//! the index (`maps-png.json` or `maps-tiff.json`) lists, per file, the map, its unit, channels,
//! `offset` and `scale`:
//!
//! | file (`.png` / `.tif`) | channels | v |
//! |---|---|---|
//! | `rho_d`, `rho_s`, `translucency` | RGB | linear reflectance; offset 0, scale max(1, largest value) |
//! | `alpha` | gray | Ward α; offset 0, scale max(1, largest α) |
//! | `residual` | gray | fit residual; offset 0, scale = largest residual (or 1) |
//! | `mask` | gray | mask bits, exact (offset 0, scale 65535) |
//! | `displacement` | gray | d in mm; offset = min d, scale = max d − min d (or 1) |
//! | `normal_world` | RGB | unit normal in the world frame, x, y, z; offset −1, scale 2 (i.e. (n + 1)/2) |
//! | `normal_tangent` | RGB | the same normal in OpenGL tangent space (n_x, −n_z, n_y): tangent = world +x, bitangent = world −z (image up), normal = world +y; offset −1, scale 2 |
//!
//! For rectified maps ([`Maps::rectified`]) that frame is the texture's own tangent frame (image
//! right = world +x, image up = world −z, out of the image = +y), so `normal_tangent` is the
//! normal map a renderer applies to the texture as it is; the index then also holds the grid
//! (`rectified`: `mm_per_px`, `region_mm` [x0, z0, x1, z1]).

use crate::atomic::OutputDir;
use crate::image_io::png::encode_u16;
use crate::image_io::to_u16;
use crate::maps::Maps;
use crate::{LlsError, Result};
use std::path::Path;

/// The PNG folder's index file.
pub const INDEX: &str = "maps-png.json";
/// The TIFF folder's index file.
pub const TIFF_INDEX: &str = "maps-tiff.json";

/// The file format of a folder of 16-bit maps.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// 16-bit PNG (`.png`, index `maps-png.json`).
    Png,
    /// Uncompressed 16-bit TIFF (`.tif`, index `maps-tiff.json`).
    Tiff,
}

impl Format {
    fn extension(self) -> &'static str {
        match self {
            Format::Png => "png",
            Format::Tiff => "tif",
        }
    }

    /// The index file's name.
    pub fn index(self) -> &'static str {
        match self {
            Format::Png => INDEX,
            Format::Tiff => TIFF_INDEX,
        }
    }

    /// The encoded file of `channels` (1 or 3) interleaved 16-bit codes; `what` names it in errors.
    fn encode(self, what: &Path, width: usize, height: usize, channels: usize, q: &[u16]) -> Result<Vec<u8>> {
        match self {
            Format::Png => encode_u16(what, width, height, channels, q),
            Format::Tiff => encode_tiff_u16(what, width, height, channels, q),
        }
    }
}

/// An uncompressed 16-bit TIFF (gray or RGB) of the codes `q`.
fn encode_tiff_u16(what: &Path, width: usize, height: usize, channels: usize, q: &[u16]) -> Result<Vec<u8>> {
    use image::ImageEncoder;
    let err = |problem: String| LlsError::Image {
        file: what.to_path_buf(),
        problem,
    };
    let (w, h) = match (u32::try_from(width), u32::try_from(height)) {
        (Ok(w), Ok(h)) if q.len() == width * height * channels => (w, h),
        _ => {
            return Err(err(format!(
                "{width}×{height}×{channels} does not match {} samples",
                q.len()
            )))
        }
    };
    let ty = if channels == 1 {
        image::ExtendedColorType::L16
    } else {
        image::ExtendedColorType::Rgb16
    };
    let raw: Vec<u8> = q.iter().flat_map(|v| v.to_ne_bytes()).collect();
    let mut out = std::io::Cursor::new(Vec::new());
    image::codecs::tiff::TiffEncoder::new(&mut out)
        .write_image(&raw, w, h, ty)
        .map_err(|e| err(format!("cannot encode TIFF: {e}")))?;
    Ok(out.into_inner())
}

/// One file of the folder, as its index lists it.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, PartialEq)]
pub struct Entry {
    /// File name inside the folder.
    pub file: String,
    /// The map it holds (`rho_d`, …, `normal_world`, `normal_tangent`).
    pub map: String,
    /// What the decoded value v means, with its unit.
    pub unit: String,
    /// 1 (gray) or 3 (RGB).
    pub channels: usize,
    /// v = offset + scale · q/65535.
    pub offset: f32,
    /// v = offset + scale · q/65535.
    pub scale: f32,
}

/// The index file (`maps-png.json` / `maps-tiff.json`).
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, PartialEq)]
pub struct Index {
    /// `lls-maps-png` or `lls-maps-tiff`.
    pub format: String,
    /// 1.
    pub version: u32,
    /// The maps' width, pixels.
    pub width: usize,
    /// The maps' height, pixels.
    pub height: usize,
    /// Every file, in writing order.
    pub files: Vec<Entry>,
    /// The texel grid of rectified maps (absent for maps in the camera's image).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rectified: Option<Grid>,
}

/// A rectified folder's texel grid, as the index records it.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, PartialEq)]
pub struct Grid {
    /// Texel size, mm.
    pub mm_per_px: f64,
    /// The region the texels cover, [x0, z0, x1, z1] in world mm (image right = +x, up = −z).
    pub region_mm: [f64; 4],
}

fn max_of(v: impl Iterator<Item = f32>) -> f32 {
    v.filter(|x| x.is_finite()).fold(0.0, f32::max)
}

/// The displacement's offset and scale onto [0, 1]: its finite minimum and range (1 when flat,
/// (0, 1) when no value is finite).
fn offset_and_span(d: &[f32]) -> (f32, f32) {
    let lo = d
        .iter()
        .copied()
        .filter(|x| x.is_finite())
        .fold(f32::INFINITY, f32::min);
    let hi = d
        .iter()
        .copied()
        .filter(|x| x.is_finite())
        .fold(f32::NEG_INFINITY, f32::max);
    if hi > lo {
        (lo, hi - lo)
    } else if lo.is_finite() {
        (lo, 1.0)
    } else {
        (0.0, 1.0)
    }
}

/// Writes the 16-bit PNGs and `maps-png.json` into the output folder `out` (which the caller
/// commits, so that it lands together with a command's other outputs).
pub fn write_maps_png(maps: &Maps, out: &OutputDir) -> Result<()> {
    write_maps_16(maps, out, Format::Png)
}

/// Writes the 16-bit TIFFs and `maps-tiff.json` into the output folder `out` (as
/// [`write_maps_png`]).
pub fn write_maps_tiff(maps: &Maps, out: &OutputDir) -> Result<()> {
    write_maps_16(maps, out, Format::Tiff)
}

/// Writes every map in `format` and its index into `out` (module docs).
pub fn write_maps_16(maps: &Maps, out: &OutputDir, format: Format) -> Result<()> {
    let dir = out.final_path();
    let (w, h) = (maps.width(), maps.height());
    let mut files = Vec::new();
    // Each map's file, under its own name (`name.png` / `name.tif`, `map = name`).
    let mut put = |name: &str, unit: &str, channels: usize, offset: f32, scale: f32, values: Vec<f32>| -> Result<()> {
        let q: Vec<u16> = values.iter().map(|&v| to_u16((v - offset) / scale)).collect();
        let file = format!("{name}.{}", format.extension());
        let path = out.path().join(&file);
        let bytes = format.encode(&dir.join(&file), w, h, channels, &q)?;
        crate::atomic::write_file(&path, &bytes)?;
        files.push(Entry {
            file,
            map: name.into(),
            unit: unit.into(),
            channels,
            offset,
            scale,
        });
        Ok(())
    };
    let flat = |v: &[[f32; 3]]| v.iter().flatten().copied().collect::<Vec<f32>>();
    let m = &maps.material;
    let s = max_of(m.rho_d.iter().flatten().copied()).max(1.0);
    put("rho_d", "linear diffuse albedo", 3, 0.0, s, flat(&m.rho_d))?;
    let s = max_of(m.rho_s.iter().flatten().copied()).max(1.0);
    put("rho_s", "linear Ward specular coefficient", 3, 0.0, s, flat(&m.rho_s))?;
    let s = max_of(m.alpha.iter().copied()).max(1.0);
    put("alpha", "Ward roughness", 1, 0.0, s, m.alpha.clone())?;
    let s = Some(max_of(maps.residual.iter().copied())).filter(|&s| s > 0.0);
    let unit = "RMS fit residual, unit-irradiance reflectance";
    put("residual", unit, 1, 0.0, s.unwrap_or(1.0), maps.residual.clone())?;
    let bits: Vec<f32> = maps.mask.iter().map(|&b| b.min(65535) as f32).collect();
    put("mask", "mask bits (exact integers)", 1, 0.0, 65535.0, bits)?;
    if let Some(t) = &maps.translucency {
        let s = max_of(t.iter().flatten().copied()).max(1.0);
        put("translucency", "linear rho_trans", 3, 0.0, s, flat(t))?;
    }
    if let Some(d) = &maps.displacement_mm {
        let (lo, span) = offset_and_span(d);
        put("displacement", "mm above the xz plane", 1, lo, span, d.clone())?;
    }
    if let Some(n) = &maps.normal {
        put(
            "normal_world",
            "unit normal, world frame x, y, z",
            3,
            -1.0,
            2.0,
            flat(n),
        )?;
        let tangent: Vec<f32> = n.iter().flat_map(|v| [v[0], -v[2], v[1]]).collect();
        let unit = match maps.rectified {
            None => "unit normal, OpenGL tangent space: x = world +x, y = world -z (image up), z = world +y",
            Some(_) => "unit normal, the texture's tangent frame (OpenGL, green up): x = image right = world +x, y = image up = world -z, z = world +y",
        };
        put("normal_tangent", unit, 3, -1.0, 2.0, tangent)?;
    }
    let index = Index {
        format: format!("lls-maps-{}", if format == Format::Png { "png" } else { "tiff" }),
        version: 1,
        width: w,
        height: h,
        files,
        rectified: maps.rectified.map(|r| Grid {
            mm_per_px: r.mm_per_px,
            region_mm: r.region_mm(w, h),
        }),
    };
    let json = serde_json::to_string_pretty(&index).map_err(|e| LlsError::setting("maps-png", e.to_string()))?;
    crate::atomic::write_file(&out.path().join(format.index()), json.as_bytes())?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::capture::{Camera, Intrinsics};
    use crate::maps::{MaterialMaps, Rectified};

    #[test]
    fn rectified_maps_index_their_grid_and_the_texture_tangent_frame() {
        let cam = Camera::tilted(Intrinsics::centred(30, 20, 300.0), crate::Vec3::zeros(), 600.0, 55.0);
        let (s, c) = (0.6f32, 0.8f32);
        let mut maps = Maps {
            normal: Some(vec![[s, c, 0.0], [0.0, c, -s]]),
            rectified: Some(Rectified {
                mm_per_px: 0.25,
                x0_mm: 1.0,
                z0_mm: -2.0,
            }),
            ..Maps::new(MaterialMaps::new(2, 1), cam, "t")
        };
        let tmp = tempfile::tempdir().unwrap();
        let out = OutputDir::create(&tmp.path().join("png"), false).unwrap();
        write_maps_png(&maps, &out).unwrap();
        let dir = out.commit().unwrap();
        let index: Index = serde_json::from_slice(&std::fs::read(dir.join(INDEX)).unwrap()).unwrap();
        assert_eq!(index.rectified.as_ref().unwrap().region_mm, [1.0, -2.0, 1.5, -1.75]);
        let e = index.files.iter().find(|e| e.map == "normal_tangent").unwrap();
        assert!(e.unit.contains("texture's tangent frame"), "{}", e.unit);
        // A normal tilted to +x reads right (red high); one tilted to −z (image up) reads up.
        let im = image::open(dir.join("normal_tangent.png")).unwrap().into_rgb16();
        let dec = |i: u32| im.get_pixel(i, 0).0.map(|q| -1.0 + 2.0 * q as f32 / 65535.0);
        let (a, b) = (dec(0), dec(1));
        assert!(
            (a[0] - s).abs() < 1e-4 && a[1].abs() < 1e-4 && (a[2] - c).abs() < 1e-4,
            "{a:?}"
        );
        assert!(
            b[0].abs() < 1e-4 && (b[1] - s).abs() < 1e-4 && (b[2] - c).abs() < 1e-4,
            "{b:?}"
        );
        maps.rectified = None;
        let out = OutputDir::create(&tmp.path().join("png2"), false).unwrap();
        write_maps_png(&maps, &out).unwrap();
        let text = std::fs::read_to_string(out.commit().unwrap().join(INDEX)).unwrap();
        assert!(!text.contains("rectified"), "{text}");
    }
}
