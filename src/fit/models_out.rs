//! The folder of a model comparison (`lls fit --model ward,ggx`, `fit::models`): one complete
//! maps folder per model (`<out>/<model>/`, as `lls fit --model <model>` writes it, fit.toml
//! included), the choice map (`choice.png`, 8-bit grey: k ≥ 1 where the k-th model listed has the
//! lowest residual among the models valid at the pixel, 0 where none is; `choice_preview.png` in
//! colour) and the manifest `models.toml` (the models and their folders, the pixels each explains
//! best, the median residuals where every model is valid, and each model's seconds). The layout
//! is in `docs/maps-format.md`.

use super::models::choose;
use super::run::{FitOutput, FitReport};
use crate::brdf::Model;
use crate::maps::{mask, Maps};
use crate::{LlsError, Result};
use std::path::Path;

/// The comparison's manifest, beside the models' folders.
pub const MANIFEST: &str = "models.toml";
/// The choice map (model index + 1 per pixel, 0: no model valid).
pub const CHOICE: &str = "choice.png";
/// The choice map in colour: black none, then [`COLOURS`] in the models' order.
pub const CHOICE_PREVIEW: &str = "choice_preview.png";
/// The preview's colour of the first, second, third model (sRGB).
pub const COLOURS: [[u8; 3]; 3] = [[230, 159, 0], [86, 180, 233], [0, 158, 115]];

/// Writes `fits` (one per model of `models`, in order) into the existing folder `dir`; returns
/// each model's report.
pub fn write_models(dir: &Path, models: &[Model], fits: Vec<FitOutput>) -> Result<Vec<FitReport>> {
    let choice = {
        let maps: Vec<&Maps> = fits.iter().map(|f| &f.maps).collect();
        choose(&maps)
    };
    let first = &fits[0].maps;
    let (w, h) = (first.width(), first.height());
    let summary = summary(models, &fits, &choice);
    write_png(&dir.join(CHOICE), w, h, 1, &choice)?;
    let preview: Vec<u8> = choice
        .iter()
        .flat_map(|&k| match k {
            0 => [0; 3],
            k => COLOURS[(k as usize - 1) % COLOURS.len()],
        })
        .collect();
    write_png(&dir.join(CHOICE_PREVIEW), w, h, 3, &preview)?;
    let mut reports = Vec::new();
    for (m, fit) in models.iter().zip(fits) {
        let sub = dir.join(m.name());
        std::fs::create_dir(&sub).map_err(|e| LlsError::io(&sub, e))?;
        reports.push(super::output::write_fit(&sub, fit)?);
    }
    crate::atomic::write_file(&dir.join(MANIFEST), manifest(models, &summary, &reports).as_bytes())?;
    Ok(reports)
}

/// What the manifest says of each model: pixels chosen, valid pixels, median residual over the
/// pixels every model fits validly; and the pixels no model fits.
struct Summary {
    chosen: Vec<usize>,
    valid: Vec<usize>,
    median_residual: Vec<f64>,
    none: usize,
}

fn summary(models: &[Model], fits: &[FitOutput], choice: &[u8]) -> Summary {
    let n = choice.len();
    let all_valid: Vec<usize> = (0..n)
        .filter(|&p| fits.iter().all(|f| mask::is_valid(f.maps.mask[p])))
        .collect();
    Summary {
        chosen: (1..=models.len())
            .map(|k| choice.iter().filter(|&&c| c as usize == k).count())
            .collect(),
        valid: fits
            .iter()
            .map(|f| f.maps.mask.iter().filter(|&&m| mask::is_valid(m)).count())
            .collect(),
        median_residual: fits
            .iter()
            .map(|f| {
                let mut r: Vec<f64> = all_valid.iter().map(|&p| f.maps.residual[p] as f64).collect();
                crate::metrics::median(&mut r)
            })
            .collect(),
        none: choice.iter().filter(|&&c| c == 0).count(),
    }
}

/// `models.toml`.
fn manifest(models: &[Model], s: &Summary, reports: &[FitReport]) -> String {
    let names: Vec<String> = models.iter().map(|m| format!("\"{}\"", m.name())).collect();
    let r0 = &reports[0];
    let mut out = format!(
        "# lls fit --model {}: each model fitted from one streaming pass over the frames\n\
         format = \"lls-model-comparison\"\nversion = 1\n\
         # One complete maps folder per model, named after it, in this order\nmodels = [{}]\n\
         # 8-bit grey: k >= 1 where models[k - 1] has the lowest residual among the models whose fit is valid there; 0 where none is\n\
         choice = \"{CHOICE}\"\nchoice_preview = \"{CHOICE_PREVIEW}\"\n\
         pixels_no_model_valid = {}\n\
         # The frames' streaming, shared by every model (seconds: setup, decode wait, accumulation)\n\
         stream_s = {:.3}\n\n",
        models.iter().map(|m| m.name()).collect::<Vec<_>>().join(","),
        names.join(", "),
        s.none,
        r0.setup_s + r0.decode_s + r0.accumulate_s,
    );
    for (k, m) in models.iter().enumerate() {
        out += &format!(
            "[[model]]\nname = \"{}\"\nfolder = \"{}\"\n# Pixels whose trace this model explains best (choice = {})\npixels_chosen = {}\nvalid_pixels = {}\n\
             # Median residual over the pixels every model fits validly (maps' residual units)\nmedian_residual = {}\n\
             # This model's own seconds: its tables, its per-pixel stage\ntables_s = {:.3}\nfit_s = {:.3}\n\n",
            m.name(),
            m.name(),
            k + 1,
            s.chosen[k],
            s.valid[k],
            toml_float(s.median_residual[k]),
            reports[k].tables_s,
            reports[k].fit_s,
        );
    }
    out
}

/// A float as TOML writes it (`nan` where there is none).
fn toml_float(v: f64) -> String {
    match v.is_finite() {
        true => format!("{v:e}"),
        false => "nan".into(),
    }
}

fn write_png(path: &Path, w: usize, h: usize, channels: usize, data: &[u8]) -> Result<()> {
    let bytes = crate::image_io::png::encode_u8(path, w, h, channels, data)?;
    crate::atomic::write_file(path, &bytes)
}
