//! A maps folder written band by band (issue 25 §1: `lls fit --max-memory` fits bands of rows
//! and writes each as it is fitted, so the peak is one band's state, not the whole image's
//! maps): the same files as [`super::write_maps`] writes of the whole maps, pixel for pixel
//! (the mesh byte for byte), listed in the same order in the same `maps.toml`.
//!
//! - The float maps: OpenEXR scanline blocks appended per band ([`super::exr_bands`]).
//! - `alpha.png`, `mask.png`, `normal_tangent.png`: PNG rows streamed per band.
//! - `rho_d.png`, `rho_s.png`, `residual.png` are scaled by the 99th percentile of the whole
//!   map: its first step is counted per band, and at the end each map's EXR is read back row by
//!   row twice, for the second step and for the PNG ([`super::preview_bands`]).
//! - `surface.ply` (with a displacement): vertices and faces per band ([`super::mesh_bands`]).
//!
//! Held for the whole image: the pixels' validity, 1 bit a pixel, and the two 64 K-bucket
//! counts of each of the three scales. Every file is a temporary sibling until
//! [`MapsWriter::finish`]; a writer dropped unfinished removes them.

use super::exr_bands::{read_rows, ExrBands};
use super::mesh_bands::PlyBands;
use super::preview_bands::{PngBands, P99};
use super::previews::{gray, mask_colour, normal_rgb, srgb_rgb};
use super::{maps_err, ALPHA_PREVIEW_SCALE, MESH, NORMAL_PREVIEW};
use crate::maps::{mask, Maps};
use crate::Result;
use rayon::prelude::*;
use std::borrow::Cow;
use std::path::{Path, PathBuf};

/// A float map of the folder.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Map {
    RhoD,
    RhoS,
    Alpha,
    Residual,
    Mask,
    Displacement,
    Normal,
    Translucency,
    SigmaRhoD,
    SigmaRhoS,
    SigmaAlpha,
    SigmaNormal,
    RhoS2,
    Alpha2,
}

impl Map {
    fn file(self) -> &'static str {
        use Map::*;
        match self {
            RhoD => "rho_d.exr",
            RhoS => "rho_s.exr",
            Alpha => "alpha.exr",
            Residual => "residual.exr",
            Mask => "mask.exr",
            Displacement => "displacement.exr",
            Normal => "normal.exr",
            Translucency => "translucency.exr",
            SigmaRhoD => "sigma_rho_d.exr",
            SigmaRhoS => "sigma_rho_s.exr",
            SigmaAlpha => "sigma_alpha.exr",
            SigmaNormal => "sigma_normal_deg.exr",
            RhoS2 => "rho_s2.exr",
            Alpha2 => "alpha2.exr",
        }
    }

    fn channels(self) -> &'static [&'static str] {
        use Map::*;
        match self {
            RhoD | RhoS | Normal | Translucency | SigmaRhoD | SigmaRhoS | RhoS2 => &["R", "G", "B"],
            _ => &["Y"],
        }
    }

    /// The map's samples in `m` (None where `m` has no such map).
    fn samples(self, m: &Maps) -> Option<Cow<'_, [f32]>> {
        use Map::*;
        let u = m.uncertainty.as_ref();
        fn b(v: &[f32]) -> Cow<'_, [f32]> {
            Cow::Borrowed(v)
        }
        Some(match self {
            RhoD => b(m.material.rho_d.as_flattened()),
            RhoS => b(m.material.rho_s.as_flattened()),
            Alpha => b(&m.material.alpha),
            Residual => b(&m.residual),
            Mask => Cow::Owned(m.mask.iter().map(|&v| v as f32).collect()),
            Displacement => b(m.displacement_mm.as_deref()?),
            Normal => b(m.normal.as_deref()?.as_flattened()),
            Translucency => b(m.translucency.as_deref()?.as_flattened()),
            SigmaRhoD => b(u?.rho_d.as_flattened()),
            SigmaRhoS => b(u?.rho_s.as_flattened()),
            SigmaAlpha => b(&u?.alpha),
            SigmaNormal => b(u?.normal_deg.as_deref()?),
            RhoS2 => b(m.second_lobe.as_ref()?.rho_s.as_flattened()),
            Alpha2 => b(&m.second_lobe.as_ref()?.alpha),
        })
    }
}

/// The float maps of a folder of `m`'s kind, in `write_maps`' order.
fn maps_of(m: &Maps) -> Vec<Map> {
    use Map::*;
    let all = [
        RhoD,
        RhoS,
        Alpha,
        Residual,
        Mask,
        Displacement,
        Normal,
        Translucency,
        SigmaRhoD,
        SigmaRhoS,
        SigmaAlpha,
        SigmaNormal,
        RhoS2,
        Alpha2,
    ];
    all.into_iter().filter(|k| k.samples(m).is_some()).collect()
}

/// A PNG preview streamed with the bands (its scale needs no statistics).
#[derive(Clone, Copy)]
enum Streamed {
    Alpha,
    Mask,
    Normal,
}

impl Streamed {
    fn rows(self, m: &Maps) -> Vec<[u8; 3]> {
        match self {
            Streamed::Alpha => gray(&m.material.alpha, ALPHA_PREVIEW_SCALE),
            Streamed::Mask => m.mask.iter().map(|&b| mask_colour(b)).collect(),
            Streamed::Normal => normal_rgb(m.normal.as_deref().unwrap_or(&[])),
        }
    }
}

/// One file written with the bands.
enum Sink {
    Exr(Map, Box<ExrBands>),
    Png(Streamed, Box<PngBands>),
}

impl Sink {
    fn write(&mut self, band: &Maps) -> Result<()> {
        match self {
            Sink::Exr(k, w) => w.write_rows(&k.samples(band).expect("checked by write_band")),
            Sink::Png(k, w) => w.write_rows(&k.rows(band)),
        }
    }

    fn finish(self) -> Result<()> {
        match self {
            Sink::Exr(_, w) => w.finish(),
            Sink::Png(_, w) => w.finish(),
        }
    }
}

/// A maps folder being written a band of rows at a time, top to bottom.
pub struct MapsWriter {
    dir: PathBuf,
    /// The whole image's size and metadata (its pixel vectors are empty; its optional maps are
    /// `Some` where the folder has them).
    meta: Maps,
    kinds: Vec<Map>,
    sinks: Vec<Sink>,
    mesh: Option<PlyBands>,
    /// ρ_d, ρ_s, residual: the first step of their previews' scales.
    stats: [P99; 3],
    valid: Vec<u64>,
    rows: usize,
}

impl MapsWriter {
    /// Starts the folder `dir` (existing) for maps like `meta`: its size, camera, tile, model
    /// and which optional maps it has (their pixel vectors may be empty).
    pub fn create(dir: &Path, meta: Maps) -> Result<Self> {
        let (w, h) = (meta.width(), meta.height());
        if w == 0 || h == 0 {
            return Err(maps_err(dir, format!("maps have an empty size {w}×{h}")));
        }
        let kinds = maps_of(&meta);
        let mut sinks = Vec::new();
        for &k in &kinds {
            sinks.push(Sink::Exr(
                k,
                Box::new(ExrBands::create(&dir.join(k.file()), w, h, k.channels())?),
            ));
        }
        let mut streamed = vec![(Streamed::Alpha, "alpha.png"), (Streamed::Mask, "mask.png")];
        if meta.normal.is_some() {
            streamed.push((Streamed::Normal, NORMAL_PREVIEW));
        }
        for (k, name) in streamed {
            sinks.push(Sink::Png(k, Box::new(PngBands::create(&dir.join(name), w, h)?)));
        }
        let mesh = match meta.displacement_mm.is_some() {
            true => Some(PlyBands::create(&dir.join(MESH), w)?),
            false => None,
        };
        Ok(MapsWriter {
            dir: dir.to_path_buf(),
            kinds,
            sinks,
            mesh,
            stats: [P99::new(3), P99::new(3), P99::new(1)],
            valid: vec![0; (w * h).div_ceil(64)],
            rows: 0,
            meta,
        })
    }

    /// Writes the next rows: `band`, as wide as the maps, with every map the folder has.
    pub fn write_band(&mut self, band: &Maps) -> Result<()> {
        let (w, h) = (self.meta.width(), self.meta.height());
        if band.width() != w || self.rows + band.height() > h {
            return Err(maps_err(
                &self.dir,
                format!(
                    "a band of {}×{} does not continue {w}×{h} maps at row {}",
                    band.width(),
                    band.height(),
                    self.rows
                ),
            ));
        }
        let n = band.width() * band.height();
        for k in &self.kinds {
            match k.samples(band) {
                Some(s) if s.len() == n * k.channels().len() => {}
                _ => return Err(maps_err(&self.dir.join(k.file()), "the band lacks this map")),
            }
        }
        let valid: Vec<bool> = band.mask.iter().map(|&b| mask::is_valid(b)).collect();
        let at = self.rows * w;
        for (k, _) in valid.iter().enumerate().filter(|(_, &v)| v) {
            self.valid[(at + k) / 64] |= 1 << ((at + k) % 64);
        }
        let m = &band.material;
        let ([d, s, r], sinks) = (&mut self.stats, &mut self.sinks);
        let (meta, y0) = (&self.meta, self.rows);
        let mesh = &mut self.mesh;
        let (done, ()) = rayon::join(
            || sinks.par_iter_mut().try_for_each(|k| k.write(band)),
            || {
                d.add(m.rho_d.as_flattened(), &valid);
                s.add(m.rho_s.as_flattened(), &valid);
                r.add(&band.residual, &valid);
            },
        );
        done?;
        if let Some(p) = mesh {
            let points = surface_points(meta, band, y0);
            p.write_rows(w, &points, &m.rho_d)?;
        }
        self.rows += band.height();
        Ok(())
    }

    /// Ends every file, writes the three scaled previews and `maps.toml`; fails unless every
    /// row was written.
    pub fn finish(self) -> Result<()> {
        let (w, h) = (self.meta.width(), self.meta.height());
        if self.rows != h {
            return Err(maps_err(&self.dir, format!("{} of {h} rows written", self.rows)));
        }
        let mut files: Vec<String> = self.kinds.iter().map(|k| k.file().to_string()).collect();
        for s in self.sinks {
            s.finish()?;
        }
        if let Some(p) = self.mesh {
            p.finish()?;
            files.push(MESH.into());
        }
        let dir = &self.dir;
        let valid = |y: usize| -> Vec<bool> {
            (y * w..(y + 1) * w)
                .map(|k| self.valid[k / 64] >> (k % 64) & 1 == 1)
                .collect()
        };
        let previews = [
            (Map::RhoD, "rho_d.png"),
            (Map::RhoS, "rho_s.png"),
            (Map::Residual, "residual.png"),
        ];
        let scales = previews
            .par_iter()
            .zip(self.stats.par_iter())
            .map(|(&(k, png), stat)| scaled_preview(dir, k, png, stat, w, h, &valid))
            .collect::<Result<Vec<f32>>>()?;
        files.extend(["rho_d.png", "rho_s.png", "alpha.png", "residual.png", "mask.png"].map(String::from));
        if self.meta.normal.is_some() {
            files.push(NORMAL_PREVIEW.into());
        }
        let preview = super::preview_scales_of(scales[0], scales[1], scales[2]);
        super::write_manifest(dir, &self.meta, files, preview)
    }
}

/// Writes the preview `png` of the map `k` (its EXR written) at the 99th percentile's scale
/// (`stat`: its first step; `valid(y)`: row y's validity) and returns the scale.
fn scaled_preview(
    dir: &Path,
    k: Map,
    png: &str,
    stat: &P99,
    w: usize,
    h: usize,
    valid: &(dyn Fn(usize) -> Vec<bool> + Sync),
) -> Result<f32> {
    let exr = dir.join(k.file());
    let scale = match stat.select() {
        Ok(mut sel) => {
            read_rows(&exr, k.channels(), |y, row| {
                sel.add(row, &valid(y));
                Ok(())
            })?;
            sel.scale()
        }
        Err(s) => s,
    };
    let mut out = PngBands::create(&dir.join(png), w, h)?;
    read_rows(&exr, k.channels(), |_, row| match k {
        Map::Residual => out.write_rows(&gray(row, scale)),
        _ => out.write_rows(&srgb_rgb(&rgb_pixels(row), scale)),
    })?;
    out.finish()?;
    Ok(scale)
}

/// Interleaved RGB samples as pixels.
fn rgb_pixels(v: &[f32]) -> Vec<[f32; 3]> {
    v.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
}

/// The surface points of `band`'s pixels (rows from `y0` of the maps `meta`), as
/// [`Maps::surface_point`] gives them for the whole maps.
fn surface_points(meta: &Maps, band: &Maps, y0: usize) -> Vec<Option<crate::Vec3>> {
    let w = band.width();
    let d = band.displacement_mm.as_deref();
    (0..w * band.height())
        .into_par_iter()
        .map(|k| {
            let (i, j) = (k % w, y0 + k / w);
            let dm = d.map_or(0.0, |d| d[k] as f64);
            match &meta.rectified {
                Some(r) => Some(r.texel_point(i, j, dm)),
                None => meta.camera.point_on_plane(i as f64 + 0.5, j as f64 + 0.5, dm),
            }
        })
        .collect()
}
