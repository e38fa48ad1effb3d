//! The ground-truth folder of a simulated capture (never read by the fitter): the true maps in
//! the maps format, the material of each pixel (`material_id.png`, 8-bit, 255 = no object) and a
//! legend (`truth.toml`, with the frames' `pixel_samples`: the true maps are each pixel's
//! centre whatever the footprint the frames integrate). A material rendered with a model other
//! than the capture's (`Material::model`, `lls simulate --ggx-materials`) carries its own `model`
//! in the legend; the true maps' `model` is the capture's.

use super::Simulated;
use crate::maps::io::write_maps;
use crate::{LlsError, Result};
use std::path::Path;

/// Writes the truth of `sim` into the existing folder `dir`.
pub fn write_truth(dir: &Path, sim: &Simulated) -> Result<()> {
    write_maps(dir, &sim.truth)?;
    let (w, h) = (sim.camera.width(), sim.camera.height());
    let ids: Vec<u8> = sim
        .material_id
        .iter()
        .map(|&i| if i == u16::MAX { 255 } else { i.min(254) as u8 })
        .collect();
    let img = image::GrayImage::from_raw(w as u32, h as u32, ids).expect("size matches");
    let path = dir.join("material_id.png");
    let tmp = crate::atomic::temp_sibling(&path);
    img.save_with_format(&tmp, image::ImageFormat::Png)
        .map_err(|e| LlsError::Image {
            file: path.clone(),
            problem: e.to_string(),
        })?;
    std::fs::rename(&tmp, &path).map_err(|e| LlsError::io(&path, e))?;
    let n = sim.pixel_samples;
    let mut legend = format!(
        "# The true maps hold what each pixel's centre sees; the frames integrate {n}×{n} samples per pixel\npixel_samples = {n}\n# The reflectance model the materials' lobes are rendered with unless a material names its own (brdf::Model)\nmodel = \"{}\"\n\n# Materials of the simulated target: id = index in this list\n",
        sim.truth.model.name()
    );
    for (i, m) in sim.materials.iter().enumerate() {
        let mm = &m.material;
        legend += &format!(
            "[[material]]\nid = {i}\nname = \"{}\"\nrho_d = {:?}\nrho_s = {:?}\nalpha = {}\nscored = {}\n",
            m.name, mm.rho_d, mm.rho_s, mm.alpha, m.scored
        );
        // A material rendered with a model of its own (`Material::model`) says which.
        if let Some(model) = mm.model {
            legend += &format!("model = \"{}\"\n", model.name());
        }
        legend += "\n";
    }
    crate::atomic::write_file(&dir.join("truth.toml"), legend.as_bytes())
}
