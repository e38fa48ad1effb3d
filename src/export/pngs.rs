//! `lls export maps/ --maps-png dir/`: every map as a 16-bit PNG for other tools (paper §5's
//! parameter vector (ρ_d, ρ_s, α, ρ_trans, n̂, d) plus the fit's residual and mask).
//!
//! Each file stores code values q ∈ 0..=65535 of a linear quantity v = offset + scale · q/65535;
//! `maps-png.json` lists, per file, the map, its unit, channels, `offset` and `scale`:
//!
//! | file | channels | v |
//! |---|---|---|
//! | `rho_d.png`, `rho_s.png`, `translucency.png` | RGB | linear reflectance; offset 0, scale max(1, largest value) |
//! | `alpha.png` | gray | Ward α; offset 0, scale max(1, largest α) |
//! | `residual.png` | gray | fit residual; offset 0, scale = largest residual (or 1) |
//! | `mask.png` | gray | mask bits, exact (offset 0, scale 65535) |
//! | `displacement.png` | gray | d in mm; offset = min d, scale = max d − min d (or 1) |
//! | `normal.png` | RGB | world normal x, y, z; offset −1, scale 2 (i.e. (n + 1)/2) |

use crate::atomic::OutputDir;
use crate::image_io::png::encode_u16;
use crate::image_io::to_u16;
use crate::maps::Maps;
use crate::{LlsError, Result};

/// The index file's name.
pub const INDEX: &str = "maps-png.json";

#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, PartialEq)]
pub struct Entry {
    pub file: String,
    pub map: String,
    pub unit: String,
    pub channels: usize,
    pub offset: f32,
    pub scale: f32,
}

#[derive(serde::Serialize, serde::Deserialize, Debug, Clone, PartialEq)]
pub struct Index {
    pub format: String,
    pub version: u32,
    pub width: usize,
    pub height: usize,
    pub files: Vec<Entry>,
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
    let dir = out.final_path();
    let (w, h) = (maps.width(), maps.height());
    let mut files = Vec::new();
    // Each map's PNG, under its own name (`name.png`, `map = name`).
    let mut put = |name: &str, unit: &str, channels: usize, offset: f32, scale: f32, values: Vec<f32>| -> Result<()> {
        let q: Vec<u16> = values.iter().map(|&v| to_u16((v - offset) / scale)).collect();
        let file = format!("{name}.png");
        let path = out.path().join(&file);
        let bytes = encode_u16(&dir.join(&file), w, h, channels, &q)?;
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
        put("normal", "unit world normal x, y, z", 3, -1.0, 2.0, flat(n))?;
    }
    let index = Index {
        format: "lls-maps-png".into(),
        version: 1,
        width: w,
        height: h,
        files,
    };
    let json = serde_json::to_string_pretty(&index).map_err(|e| LlsError::setting("maps-png", e.to_string()))?;
    crate::atomic::write_file(&out.path().join(INDEX), json.as_bytes())?;
    Ok(())
}
