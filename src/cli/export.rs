//! `lls export`: the maps for other tools — glTF binary, 16-bit PNGs or TIFFs, an OpenLIME package
//! (`docs/export.md`). Every target is checked and prepared before any is written, and they land
//! together or not at all.

use super::Output;
use anyhow::{bail, Context, Result};
use clap::Args;
use std::path::PathBuf;

/// Export maps for other tools: glTF binary, 16-bit PNGs or TIFFs, an OpenLIME BRDF package.
#[derive(Args)]
#[command(
    after_help = "Examples:\n  lls export maps/ --gltf surface.glb --maps-png maps-png/ --openlime web/\n  lls export maps/ --maps-tiff maps-tiff/      # the same 16-bit codes as TIFFs (tifffile); Python readers: docs/export.md"
)]
pub struct ExportArgs {
    /// Maps folder (from `lls fit` or `lls merge`).
    maps: PathBuf,
    /// glTF 2.0 binary (.glb) of the surface with PBR textures.
    #[arg(long)]
    gltf: Option<PathBuf>,
    /// Folder of 16-bit PNGs of every map (with maps-png.json).
    #[arg(long)]
    maps_png: Option<PathBuf>,
    /// Folder of uncompressed 16-bit TIFFs of every map, the same codes as --maps-png (with maps-tiff.json).
    #[arg(long)]
    maps_tiff: Option<PathBuf>,
    /// Folder with an OpenLIME BRDF-layer package (info.json, index.html, images/DeepZoom).
    #[arg(long)]
    openlime: Option<PathBuf>,
    /// OpenLIME gloss range α_min,α_max.
    #[arg(long, default_value = "0.01,0.5")]
    alpha_limits: String,
    /// Tile (DeepZoom) OpenLIME images larger than this many pixels on a side (at least 256, one tile).
    #[arg(long, default_value_t = 2048)]
    tile_threshold: usize,
    /// Replace outputs that lls wrote before.
    #[arg(long, short = 'f')]
    force: bool,
}

/// A validated `lls export`.
pub struct Export {
    maps: PathBuf,
    gltf: Option<Output>,
    maps_png: Option<Output>,
    maps_tiff: Option<Output>,
    openlime: Option<(Output, lls::export::openlime::OpenLimeSettings)>,
}

impl ExportArgs {
    /// The flags checked: at least one target, the targets apart from the maps and each other.
    pub fn settings(self) -> Result<Export> {
        if self.gltf.is_none() && self.maps_png.is_none() && self.maps_tiff.is_none() && self.openlime.is_none() {
            bail!("export: give at least one of --gltf FILE.glb, --maps-png DIR, --maps-tiff DIR, --openlime DIR");
        }
        let limits: Vec<f32> = self
            .alpha_limits
            .split(',')
            .map(|t| t.trim().parse::<f32>())
            .collect::<std::result::Result<_, _>>()
            .with_context(|| format!("--alpha-limits: expected α_min,α_max, found {:?}", self.alpha_limits))?;
        let [amin, amax] = limits[..] else {
            bail!(
                "--alpha-limits: expected two numbers α_min,α_max, found {:?}",
                self.alpha_limits
            );
        };
        if !(amin > 0.0 && amax > amin && amax <= 1.0) {
            bail!("--alpha-limits: expected 0 < α_min < α_max ≤ 1, found {amin}, {amax}");
        }
        let min_tile = lls::export::openlime::TILE_SIZE;
        if !(min_tile..=1 << 16).contains(&self.tile_threshold) {
            bail!(
                "--tile-threshold: expected {min_tile} (one tile) to 65536 pixels, found {}",
                self.tile_threshold
            );
        }
        let force = self.force;
        let gltf = self.gltf.map(|p| Output::new("gltf", p, force));
        let maps_png = self.maps_png.map(|p| Output::new("maps-png", p, force));
        let maps_tiff = self.maps_tiff.map(|p| Output::new("maps-tiff", p, force));
        let openlime = self.openlime.map(|p| Output::new("openlime", p, force));
        let outputs: Vec<&Output> = [&gltf, &maps_png, &maps_tiff, &openlime]
            .into_iter()
            .flatten()
            .collect();
        super::outputs_apart(&outputs, &[&self.maps])?;
        let settings = lls::export::openlime::OpenLimeSettings {
            alpha_limits: [amin, amax],
            tile_threshold: self.tile_threshold,
        };
        Ok(Export {
            maps: self.maps,
            gltf,
            maps_png,
            maps_tiff,
            openlime: openlime.map(|o| (o, settings)),
        })
    }
}

/// Prepares every target (so one that cannot be written fails first), writes them all, then
/// moves them into place together.
pub fn run(e: Export) -> Result<()> {
    let glb = e.gltf.as_ref().map(Output::pending_file).transpose()?;
    let pngs = e.maps_png.as_ref().map(Output::dir).transpose()?;
    let tiffs = e.maps_tiff.as_ref().map(Output::dir).transpose()?;
    let lime = e.openlime.as_ref().map(|(o, s)| o.dir().map(|d| (d, s))).transpose()?;
    let maps = lls::maps::io::read_maps(&e.maps)?;
    if let Some(f) = &glb {
        f.write(&lls::export::gltf::glb_bytes(&maps, f.final_path())?)?;
    }
    if let Some(d) = &pngs {
        lls::export::pngs::write_maps_png(&maps, d)?;
    }
    if let Some(d) = &tiffs {
        lls::export::pngs::write_maps_tiff(&maps, d)?;
    }
    if let Some((d, s)) = &lime {
        lls::export::openlime::write_openlime(&maps, d, s)?;
    }
    let mut written = Vec::new();
    if let Some(f) = glb {
        written.push(f.commit()?);
    }
    if let Some(d) = pngs {
        written.push(d.commit()?);
    }
    if let Some(d) = tiffs {
        written.push(d.commit()?);
    }
    if let Some((d, _)) = lime {
        written.push(d.commit()?);
    }
    for p in written {
        println!("Wrote {}.", p.display());
    }
    if let Some(note) = lls::export::second_lobe_note(&maps) {
        println!("Note: {note}.");
    }
    Ok(())
}
