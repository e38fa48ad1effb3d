//! A ground-truth folder as `lls simulate` writes it (`simulate::truth`): the true maps, each
//! pixel's material, the materials' names and the reflectance model each material is rendered
//! with (`truth.toml`'s `model`, per material where `lls simulate --ggx-materials` gave it one of
//! its own, else the capture's). [`render_truth`] relights the truth pixel by pixel with its own
//! material's model, so a mixed-model truth (issue 24 §1) is not rendered with one model.

use crate::brdf::Model;
use crate::maps::Maps;
use crate::render::{render_point_lights, PointLight};
use crate::{LlsError, Result};
use std::path::Path;

/// A ground-truth folder as `lls simulate` writes it ([`crate::simulate::truth`]): the true maps,
/// each pixel's material and the materials' names.
pub struct Truth {
    /// The true maps (ρ_d, ρ_s, α and, where simulated, d, n̂, ρ_trans).
    pub maps: Maps,
    /// Material id per pixel (`u16::MAX`: no material).
    pub material_id: Vec<u16>,
    /// The materials' names, indexed by id.
    pub names: Vec<String>,
    /// The model each material's lobe is rendered with, indexed by id (pixels of no material:
    /// `maps.model`, the capture's).
    pub models: Vec<Model>,
}

/// `truth.toml`: the legend of the material ids.
#[derive(serde::Deserialize)]
struct Legend {
    /// The capture's model (absent: the true maps' `maps.toml` model).
    model: Option<String>,
    #[serde(default)]
    material: Vec<LegendEntry>,
}

#[derive(serde::Deserialize)]
struct LegendEntry {
    id: usize,
    name: String,
    /// The material's own model (absent: the capture's).
    model: Option<String>,
}

/// The file names of a truth folder beside its maps.
pub const MATERIAL_IDS: &str = "material_id.png";
/// The legend of the material ids.
pub const LEGEND: &str = "truth.toml";

pub(super) fn truth_err(file: &Path, problem: impl Into<String>) -> LlsError {
    LlsError::Maps {
        file: file.to_path_buf(),
        problem: problem.into(),
    }
}

/// Reads the truth folder `dir`: its maps, `material_id.png` (8-bit gray, 255 = no material,
/// the size of the maps) and `truth.toml`'s names (without it, `material <id>`).
pub fn read_truth(dir: &Path) -> Result<Truth> {
    let maps = crate::maps::io::read_maps(dir)?;
    let (w, h) = (maps.width(), maps.height());
    let ids_path = dir.join(MATERIAL_IDS);
    if !ids_path.is_file() {
        return Err(truth_err(
            &ids_path,
            "not found: the truth has no material ids (a truth folder written by `lls simulate` has them)",
        ));
    }
    let size = image::image_dimensions(&ids_path).map_err(|e| truth_err(&ids_path, e.to_string()))?;
    if size != (w as u32, h as u32) {
        return Err(truth_err(
            &ids_path,
            format!("is {}×{}, but the truth's maps are {w}×{h}", size.0, size.1),
        ));
    }
    let img = image::open(&ids_path).map_err(|e| truth_err(&ids_path, e.to_string()))?;
    let image::DynamicImage::ImageLuma8(gray) = img else {
        return Err(truth_err(&ids_path, "expected an 8-bit gray PNG of material ids"));
    };
    let material_id: Vec<u16> = gray
        .into_raw()
        .into_iter()
        .map(|v| if v == 255 { u16::MAX } else { v as u16 })
        .collect();
    let largest = material_id.iter().copied().filter(|&i| i != u16::MAX).max();
    let Some(largest) = largest else {
        return Err(truth_err(
            &ids_path,
            "no pixel has a material id (all are 255, no material)",
        ));
    };
    let (names, models) = read_legend(&dir.join(LEGEND), largest as usize, maps.model)?;
    Ok(Truth {
        maps,
        material_id,
        names,
        models,
    })
}

/// The names and models of ids 0..=`largest` from the legend `path` (`material <id>` where it
/// has none, or when there is no legend; the legend's `model`, else `capture`, where a material
/// names no model of its own). A model lls does not know is refused, naming the material.
fn read_legend(path: &Path, largest: usize, capture: Model) -> Result<(Vec<String>, Vec<Model>)> {
    let mut names: Vec<String> = (0..=largest).map(|i| format!("material {i}")).collect();
    if !path.is_file() {
        return Ok((names, vec![capture; largest + 1]));
    }
    let text = std::fs::read_to_string(path).map_err(|e| LlsError::io(path, e))?;
    let legend: Legend = toml::from_str(&text).map_err(|e| truth_err(path, format!("cannot parse: {e}")))?;
    let model = |name: &Option<String>, field: &str| match name {
        None => Ok(None),
        Some(n) => Model::from_name(n).map(Some).ok_or_else(|| {
            let known: Vec<&str> = Model::ALL.iter().map(|m| m.name()).collect();
            truth_err(
                path,
                format!(
                    "{field}: model = {n:?} is not a known reflectance model ({})",
                    known.join(", ")
                ),
            )
        }),
    };
    let capture = model(&legend.model, "model")?.unwrap_or(capture);
    let mut models = vec![capture; largest + 1];
    for m in legend.material {
        if m.id >= names.len() {
            names.resize_with(m.id + 1, String::new);
            models.resize(m.id + 1, capture);
        }
        if let Some(own) = model(&m.model, &format!("material {} ({})", m.id, m.name))? {
            models[m.id] = own;
        }
        names[m.id] = m.name;
    }
    for (i, n) in names.iter_mut().enumerate() {
        if n.is_empty() {
            *n = format!("material {i}");
        }
    }
    Ok((names, models))
}

impl Truth {
    /// The truth of a simulated capture held in memory (`lls demo`, tests): each material's
    /// model its own or the capture's.
    pub fn of_simulated(sim: &crate::simulate::Simulated) -> Truth {
        Truth {
            maps: sim.truth.clone(),
            material_id: sim.material_id.clone(),
            names: sim.material_names.clone(),
            models: (sim.materials.iter())
                .map(|m| m.material.model_or(sim.truth.model))
                .collect(),
        }
    }

    /// The model pixel `k` is rendered with: its material's (the capture's where it has none).
    pub fn model_at(&self, k: usize) -> Model {
        let id = self.material_id[k] as usize;
        self.models.get(id).copied().unwrap_or(self.maps.model)
    }
}

/// The true maps relit under `lights`, each pixel with its own material's model
/// ([`Truth::model_at`]): one render per model the truth holds, each pixel taken from its own.
pub fn render_truth(truth: &Truth, lights: &[PointLight]) -> Vec<[f32; 3]> {
    let mut used: Vec<Model> = (0..truth.material_id.len()).map(|k| truth.model_at(k)).collect();
    let per_pixel = used.clone();
    used.sort_by_key(|m| m.name());
    used.dedup();
    if let [only] = used[..] {
        let mut maps = truth.maps.clone();
        maps.model = only;
        return render_point_lights(&maps, lights);
    }
    let renders: Vec<(Model, Vec<[f32; 3]>)> = (used.into_iter())
        .map(|m| {
            let mut maps = truth.maps.clone();
            maps.model = m;
            (m, render_point_lights(&maps, lights))
        })
        .collect();
    (per_pixel.iter().enumerate())
        .map(|(k, m)| renders.iter().find(|(r, _)| r == m).expect("rendered").1[k])
        .collect()
}

/// A camera-frame `truth` carried onto the rectified `grid` of the maps it scores: its maps by
/// the rectifier's own filters (`crate::rectify`, so an edge texel's truth is the same blend as
/// the fit's), its material ids by the pixel that sees each texel's centre (ids are not averaged).
pub(super) fn rectify_truth(truth: &Truth, grid: &crate::rectify::Grid) -> Result<Truth> {
    Ok(Truth {
        maps: crate::rectify::resample(&truth.maps, grid, &|_, _| {})?,
        material_id: crate::rectify::nearest_ids(&truth.maps, &truth.material_id, grid),
        names: truth.names.clone(),
        models: truth.models.clone(),
    })
}

/// The rectangle `rect` (inside the truth's image) of `truth`, seen by the tile's `camera`.
pub(super) fn crop_truth(truth: &Truth, rect: crate::capture::PixelRect, camera: &crate::capture::Camera) -> Truth {
    let w = truth.maps.width();
    let (x0, y0, rw, rh) = (
        rect.x0 as usize,
        rect.y0 as usize,
        rect.width as usize,
        rect.height as usize,
    );
    fn crop<T: Copy>(v: &[T], w: usize, (x0, y0, rw, rh): (usize, usize, usize, usize)) -> Vec<T> {
        (y0..y0 + rh)
            .flat_map(|j| v[j * w + x0..j * w + x0 + rw].iter().copied())
            .collect()
    }
    let r = (x0, y0, rw, rh);
    let (t, m) = (&truth.maps, &truth.maps.material);
    let maps = Maps {
        material: crate::maps::MaterialMaps {
            width: rw,
            height: rh,
            rho_d: crop(&m.rho_d, w, r),
            rho_s: crop(&m.rho_s, w, r),
            alpha: crop(&m.alpha, w, r),
        },
        residual: crop(&t.residual, w, r),
        mask: crop(&t.mask, w, r),
        displacement_mm: t.displacement_mm.as_deref().map(|v| crop(v, w, r)),
        normal: t.normal.as_deref().map(|v| crop(v, w, r)),
        translucency: t.translucency.as_deref().map(|v| crop(v, w, r)),
        camera: camera.clone(),
        source: t.source.clone(),
        tile: None,
        rectified: None,
        model: t.model,
        uncertainty: None,
        second_lobe: None,
    };
    Truth {
        maps,
        material_id: crop(&truth.material_id, w, r),
        names: truth.names.clone(),
        models: truth.models.clone(),
    }
}
