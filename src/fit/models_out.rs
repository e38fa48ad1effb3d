//! The folder of a model comparison (`lls fit --model ward,ggx`, `fit::models`): one complete
//! maps folder per model (`<out>/<model>/`, as `lls fit --model <model>` writes it, fit.toml
//! included), the choice map (`choice.png`, 8-bit grey: k ≥ 1 where the k-th model listed has the
//! lowest residual among the models valid at the pixel, 0 where none is; `choice_preview.png` in
//! colour) and the manifest `models.toml` (the models and their folders, the pixels each explains
//! best, the median residuals where every model is valid, and each model's seconds). The layout
//! is in `docs/maps-format.md`.
//!
//! A comparison that the memory plan cuts into bands (`fit::bands`) is written band by band
//! ([`fit_and_write_models`]): each model's maps as `fit::output::fit_and_write` writes one
//! model's, the choice map's PNG rows as each band is fitted, the manifest's counts summed
//! band by band. So that no map of the whole image is held, the manifest's median residuals are
//! those of the residuals rounded to half precision (3 significant digits), counted in a
//! histogram of their 2¹⁶ values; the whole comparison's are the same figures, bit for bit.

use super::budget::MemoryPlan;
use super::models::choose;
use super::run::{FitOutput, FitReport, FitSettings};
use crate::brdf::Model;
use crate::capture::{Capture, PixelRect};
use crate::maps::io::{MapsWriter, PngBands};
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
    let first = &fits[0].maps;
    let mut choice = ChoiceWriter::create(dir, models.len(), first.width(), first.height())?;
    choice.write_band(&fits.iter().map(|f| &f.maps).collect::<Vec<_>>())?;
    let summary = choice.finish()?;
    let mut reports = Vec::new();
    for (m, fit) in models.iter().zip(fits) {
        let sub = dir.join(m.name());
        std::fs::create_dir(&sub).map_err(|e| LlsError::io(&sub, e))?;
        reports.push(super::output::write_fit(&sub, fit)?);
    }
    crate::atomic::write_file(&dir.join(MANIFEST), manifest(models, &summary, &reports).as_bytes())?;
    Ok(reports)
}

/// Fits `capture` with each of `models` under `plan` and writes the comparison folder `dir`
/// (existing; `lls fit --model ward,ggx`): in bands, every model's maps and the choice map
/// written as each band is fitted, so that no map of the whole image is held (the folder is
/// [`write_models`]'s, maps and choice bit for bit); one band, [`write_models`] of
/// `fit::models::fit_models_planned`. Returns each model's report.
pub fn fit_and_write_models(
    dir: &Path,
    capture: &Capture,
    s: &FitSettings,
    models: &[Model],
    plan: &MemoryPlan,
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Result<Vec<FitReport>> {
    if plan.bands <= 1 {
        let fits = super::models::fit_models_planned(capture, s, models, plan, progress)?;
        return write_models(dir, models, fits);
    }
    super::models::check_models(models)?;
    let first = FitSettings {
        model: models[0],
        ..s.clone()
    };
    let cam = &capture.camera;
    let region = s.tile.unwrap_or(PixelRect::full(cam.width(), cam.height()));
    let mut out: Option<(Vec<MapsWriter>, ChoiceWriter)> = None;
    let mut write_s = vec![0.0; models.len()];
    let mut reports =
        super::bands::fit_bands_models(capture, &first, &models[1..], plan, progress, &mut |_, parts| {
            #[cfg(feature = "retain")]
            crate::retain::give_back();
            let (writers, choice) = match &mut out {
                Some(o) => o,
                None => out.insert(start_banded(dir, capture, &first, models, &region, &parts)?),
            };
            choice.write_band(&parts.iter().map(|f| &f.maps).collect::<Vec<_>>())?;
            for ((w, part), t) in writers.iter_mut().zip(&parts).zip(&mut write_s) {
                let started = std::time::Instant::now();
                w.write_band(&part.maps)?;
                *t += started.elapsed().as_secs_f64();
            }
            Ok(())
        })?;
    let (writers, choice) = out.expect("at least one band");
    let summary = choice.finish()?;
    for (((w, m), r), t) in writers.into_iter().zip(models).zip(&mut reports).zip(write_s) {
        let started = std::time::Instant::now();
        w.finish()?;
        super::output::finish_report(r, t + started.elapsed().as_secs_f64());
        crate::maps::report::write(&dir.join(m.name()), r)?;
    }
    crate::atomic::write_file(&dir.join(MANIFEST), manifest(models, &summary, &reports).as_bytes())?;
    Ok(reports)
}

/// The writers of a banded comparison, from its first band's outputs `parts`: a maps folder per
/// model (created in `dir`) and the choice map.
fn start_banded(
    dir: &Path,
    capture: &Capture,
    s: &FitSettings,
    models: &[Model],
    region: &PixelRect,
    parts: &[FitOutput],
) -> Result<(Vec<MapsWriter>, ChoiceWriter)> {
    let mut writers = Vec::new();
    for (m, part) in models.iter().zip(parts) {
        let sub = dir.join(m.name());
        std::fs::create_dir(&sub).map_err(|e| LlsError::io(&sub, e))?;
        let meta = super::bands::region_maps(capture, &part.maps, region, s, false);
        writers.push(MapsWriter::create(&sub, meta)?);
    }
    let (w, h) = (region.width as usize, region.height as usize);
    Ok((writers, ChoiceWriter::create(dir, models.len(), w, h)?))
}

/// The choice map and its preview, written a band of rows at a time, and the manifest's figures
/// counted as they go.
struct ChoiceWriter {
    grey: PngBands,
    colour: PngBands,
    tally: Tally,
}

impl ChoiceWriter {
    fn create(dir: &Path, models: usize, w: usize, h: usize) -> Result<Self> {
        Ok(ChoiceWriter {
            grey: PngBands::create_channels(&dir.join(CHOICE), w, h, 1)?,
            colour: PngBands::create(&dir.join(CHOICE_PREVIEW), w, h)?,
            tally: Tally::new(models),
        })
    }

    /// The choice of the band whose fits (one per model) are `fits`, written and counted.
    fn write_band(&mut self, fits: &[&Maps]) -> Result<()> {
        let choice = choose(fits);
        self.tally.add(fits, &choice);
        self.grey.write_bytes(&choice)?;
        let preview: Vec<[u8; 3]> = (choice.iter())
            .map(|&k| match k {
                0 => [0; 3],
                k => COLOURS[(k as usize - 1) % COLOURS.len()],
            })
            .collect();
        self.colour.write_rows(&preview)
    }

    /// Both PNGs ended; the figures counted.
    fn finish(self) -> Result<Summary> {
        self.grey.finish()?;
        self.colour.finish()?;
        Ok(self.tally.summary())
    }
}

/// What the manifest says of each model: pixels chosen, valid pixels, median residual over the
/// pixels every model fits validly; and the pixels no model fits.
struct Summary {
    chosen: Vec<usize>,
    valid: Vec<usize>,
    median_residual: Vec<f64>,
    none: usize,
}

/// [`Summary`]'s counts, summed band by band; the residuals where every model is valid, rounded
/// to half precision, in a histogram per model (their bit patterns order them: residuals are ≥ 0).
struct Tally {
    chosen: Vec<usize>,
    valid: Vec<usize>,
    none: usize,
    residuals: Vec<Vec<u64>>,
}

impl Tally {
    fn new(models: usize) -> Self {
        Tally {
            chosen: vec![0; models],
            valid: vec![0; models],
            none: 0,
            residuals: vec![vec![0; 1 << 16]; models],
        }
    }

    fn add(&mut self, fits: &[&Maps], choice: &[u8]) {
        for (p, &c) in choice.iter().enumerate() {
            match c {
                0 => self.none += 1,
                c => self.chosen[c as usize - 1] += 1,
            }
            if fits.iter().all(|f| mask::is_valid(f.mask[p])) {
                for (h, f) in self.residuals.iter_mut().zip(fits) {
                    let r = half::f16::from_f32(f.residual[p]);
                    if r.is_finite() && r >= half::f16::ZERO {
                        h[r.to_bits() as usize] += 1;
                    }
                }
            }
        }
        for (v, f) in self.valid.iter_mut().zip(fits) {
            *v += f.mask.iter().filter(|&&m| mask::is_valid(m)).count();
        }
    }

    fn summary(self) -> Summary {
        Summary {
            chosen: self.chosen,
            valid: self.valid,
            median_residual: self.residuals.iter().map(|h| histogram_median(h)).collect(),
            none: self.none,
        }
    }
}

/// The median (the mean of the two middle values for an even count, as `metrics::median`) of the
/// half-precision values counted by bit pattern in `counts`; NaN where none is.
fn histogram_median(counts: &[u64]) -> f64 {
    let n: u64 = counts.iter().sum();
    if n == 0 {
        return f64::NAN;
    }
    let at = |rank: u64| {
        let mut seen = 0;
        for (bits, &c) in counts.iter().enumerate() {
            seen += c;
            if rank < seen {
                return half::f16::from_bits(bits as u16).to_f64();
            }
        }
        unreachable!("rank below the count")
    };
    0.5 * (at((n - 1) / 2) + at(n / 2))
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
