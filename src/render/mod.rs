//! CPU relighting of fitted maps (paper §9): point, directional and environment light, from the
//! capture camera or an orthographic top view, with light transmitted from behind through
//! ρ_trans (§8).
//!
//! Every renderer outputs linear HDR radiance per pixel, row-major, in the units of the light
//! (intensity for point lights, irradiance for directional lights, radiance for environments):
//! the Ward BRDF of eq. 1 ([`crate::brdf`], sr⁻¹) multiplied by the incident cosine and the
//! irradiance, plus ρ_trans/π × the irradiance arriving from behind the surface.
//!
//! - [`point`]: the f64 reference for point lights from the capture camera
//!   ([`render_point_lights`]); the evaluation's PSNR figures use it.
//! - [`view`]: what each output pixel sees ([`View`], precomputed as a [`view::Surface`]).
//! - [`lights`]: point and directional lights in f32 ([`Light`]).
//! - [`env`]: equirectangular environments, prefiltered (irradiance map + filtered importance
//!   sampling of the Ward lobe with 64 fixed samples), noise-free.
//! - [`bench`]: the relighting benchmark (`lls bench relight`).
//!
//! [`render`] is the general entry point: it prepares the view once and shades each row in
//! parallel (rayon). [`relight`] re-shades a prepared surface (what the benchmark times).

pub mod bench;
pub mod env;
pub mod lights;
pub mod point;
mod vec3f;
pub mod view;

pub use env::{EnvMap, Prefiltered};
pub use lights::{parse_dir_light, DirLight, Light};
pub use point::{parse_point_light, render_point_lights, PointLight};
pub use view::{Surface, View};

use crate::maps::Maps;
use crate::{LlsError, Result};
use rayon::prelude::*;
use std::path::Path;

/// What lights the maps.
#[derive(Clone, Debug, Default)]
pub struct Scene {
    /// Point and directional lights, each adding its reflection and transmission.
    pub lights: Vec<Light>,
    /// A prefiltered environment (None: black surroundings).
    pub env: Option<Prefiltered>,
}

impl Scene {
    /// The scene the CLI flags describe: `--point-light`s, `--dir-light`s and `--env` (scaled by
    /// `env_scale`). At least one of them is required.
    pub fn from_flags(
        point_lights: &[String],
        dir_lights: &[String],
        env: Option<&str>,
        env_scale: f32,
    ) -> Result<Self> {
        let mut lights = Vec::new();
        for s in point_lights {
            lights.push(Light::Point(parse_point_light(s)?));
        }
        for s in dir_lights {
            lights.push(Light::Directional(parse_dir_light(s)?));
        }
        if !(env_scale.is_finite() && env_scale >= 0.0) {
            return Err(LlsError::setting(
                "env-scale",
                format!("must be a finite number ≥ 0, found {env_scale}"),
            ));
        }
        let env = env
            .map(|e| load_env(e).map(|m| Prefiltered::new(&m, env_scale)))
            .transpose()?;
        if lights.is_empty() && env.is_none() {
            return Err(LlsError::setting(
                "light",
                "give at least one --point-light, --dir-light or --env (sky, or a .hdr/.exr file)",
            ));
        }
        Ok(Self { lights, env })
    }
}

/// A rendered image: linear RGB radiance, row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Linear RGB radiance per pixel, index `j * width + i`.
    pub pixels: Vec<[f32; 3]>,
}

/// Renders `maps` seen by `view` under `scene`.
pub fn render(maps: &Maps, scene: &Scene, view: &View) -> Result<Image> {
    let surface = Surface::new(maps, view)?;
    let mut pixels = vec![[0.0f32; 3]; surface.width * surface.height];
    relight(&surface, scene, &mut pixels);
    Ok(Image {
        width: surface.width,
        height: surface.height,
        pixels,
    })
}

/// Shades the prepared `surface` under `scene` into `out` (length width × height; pixels that
/// see no surface are set to black).
pub fn relight(surface: &Surface, scene: &Scene, out: &mut [[f32; 3]]) {
    let w = surface.width;
    if w == 0 || out.len() != w * surface.height {
        return;
    }
    let lights: Vec<lights::LightF> = scene.lights.iter().map(lights::LightF::from).collect();
    out.par_chunks_mut(w).enumerate().for_each(|(j, row)| {
        for (i, px) in row.iter_mut().enumerate() {
            let o = j * w + i;
            if !surface.hit[o] {
                *px = [0.0; 3];
                continue;
            }
            let mut l = lights::shade_direct(surface, o, &lights);
            if let Some(env) = &scene.env {
                let e = env::shade_env(env, surface, o);
                for c in 0..3 {
                    l[c] += e[c];
                }
            }
            *px = l;
        }
    });
}

/// Writes `img` to `path`: `.exr` (linear f32) or `.png` (sRGB 8-bit of radiance × `exposure`),
/// atomically.
pub fn save_image(path: &Path, img: &Image, exposure: f32) -> Result<()> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    match ext.as_str() {
        "exr" => crate::maps::io::write_rgb_exr(path, img.width, img.height, &img.pixels),
        "png" => crate::maps::io::write_png_srgb(path, img.width, img.height, &img.pixels, exposure),
        _ => Err(LlsError::setting(
            "out",
            format!("{}: expected a .exr or .png file", path.display()),
        )),
    }
}

/// Loads the environment named by `--env`: `sky` or `builtin` for the procedural sky, else a
/// `.hdr`/`.exr` file.
pub fn load_env(spec: &str) -> Result<EnvMap> {
    match spec {
        "sky" | "builtin" => Ok(EnvMap::builtin_sky()),
        path => EnvMap::load(Path::new(path)),
    }
}

#[cfg(test)]
mod tests;
