//! `lls render`: the maps relit under point, directional and environment light (§9).

use super::values::{in_range, positive};
use super::Output;
use anyhow::{bail, Result};
use clap::{Args, ValueEnum};
use std::path::{Path, PathBuf};

/// Where the rendering is seen from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum ViewArg {
    /// The capture camera the maps are aligned with (rectified maps: as that camera saw them).
    Camera,
    /// Orthographic, from above (rectified maps: one pixel per texel).
    Top,
}

/// Render maps under point, directional and environment light (linear HDR; .exr, or .png in sRGB).
#[derive(Args)]
#[command(
    allow_negative_numbers = true,
    after_help = "Examples:\n  lls render maps/ --point-light -100,150,50 --out img.png --exposure 0.5\n  lls render maps/ --dir-light 0.3,1,0.2 --point-light 0,200,0 --out img.exr\n  lls render maps/ --env sky --view top --width 1024 --out top.png"
)]
pub struct RenderArgs {
    /// Maps folder (from `lls fit` or `lls merge`).
    maps: PathBuf,
    /// X,Y,Z in mm (optionally ,I or ,R,G,B); repeat for several lights.
    #[arg(long = "point-light", allow_hyphen_values = true)]
    point_light: Vec<String>,
    /// Direction X,Y,Z towards the light (optionally ,E or ,R,G,B irradiance); repeatable.
    #[arg(long = "dir-light", allow_hyphen_values = true)]
    dir_light: Vec<String>,
    /// Environment: an equirectangular .hdr or .exr file, or `sky` / `builtin`.
    #[arg(long)]
    env: Option<String>,
    /// Multiplier of the environment's radiance.
    #[arg(long, default_value_t = 1.0)]
    env_scale: f32,
    /// The view.
    #[arg(long, value_enum, default_value = "camera")]
    view: ViewArg,
    /// Width in pixels of the top view (default: the maps' width).
    #[arg(long)]
    width: Option<usize>,
    /// Image to write: .exr (linear) or .png (sRGB).
    #[arg(long, short = 'o')]
    out: PathBuf,
    /// Multiplier applied before sRGB encoding (PNG only).
    #[arg(long, default_value_t = 1.0)]
    exposure: f32,
    /// Replace an existing image file.
    #[arg(long, short = 'f')]
    force: bool,
}

/// A validated `lls render`.
pub struct Render {
    maps: PathBuf,
    scene: lls::render::Scene,
    view: lls::render::View,
    exposure: f32,
    out: Output,
}

impl RenderArgs {
    /// The flags checked and turned into a scene and a view (the environment file is read here).
    pub fn settings(self) -> Result<Render> {
        let env_file = self.env.as_deref().map(Path::new).filter(|p| p.exists());
        let inputs: Vec<&Path> = [Some(self.maps.as_path()), env_file].into_iter().flatten().collect();
        let out = Output::new("out", self.out, self.force);
        out.apart_from(&inputs)?;
        positive("exposure", self.exposure as f64, 1e6, "")?;
        in_range("env-scale", self.env_scale as f64, 0.0, 1e6, "")?;
        let view = match (self.view, self.width) {
            (ViewArg::Camera, Some(_)) => bail!("--width: only for --view top"),
            (ViewArg::Camera, None) => lls::render::View::Camera,
            (ViewArg::Top, Some(w)) if !(1..=lls::render::view::MAX_TOP_WIDTH).contains(&w) => {
                bail!(
                    "--width: expected 1 to {} pixels, found {w}",
                    lls::render::view::MAX_TOP_WIDTH
                )
            }
            (ViewArg::Top, w) => lls::render::View::Top { width: w.unwrap_or(0) },
        };
        let ext = out.path.extension().and_then(|e| e.to_str()).unwrap_or("");
        if !ext.eq_ignore_ascii_case("png") && !ext.eq_ignore_ascii_case("exr") {
            bail!("--out {}: expected a .exr or .png file", out.path.display());
        }
        out.check_file()?;
        let scene =
            lls::render::Scene::from_flags(&self.point_light, &self.dir_light, self.env.as_deref(), self.env_scale)?;
        Ok(Render {
            maps: self.maps,
            scene,
            view,
            exposure: self.exposure,
            out,
        })
    }
}

/// Reads the maps, renders and writes the image.
pub fn run(r: Render) -> Result<()> {
    let maps = lls::maps::io::read_maps(&r.maps)?;
    let img = lls::render::render(&maps, &r.scene, &r.view)?;
    lls::render::save_image(&r.out.path, &img, r.exposure)?;
    println!("Wrote {} ({}×{}).", r.out.path.display(), img.width, img.height);
    Ok(())
}
