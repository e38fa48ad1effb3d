//! Per-pixel model comparison (issue 24 §1; `lls fit --model ward,ggx`): several reflectance
//! models fitted from **one** streaming pass over the frames.
//!
//! The accumulators (`fit::accumulate`: a pixel's integrals over the near-diffuse and analysis
//! windows and its binned trace) do not depend on the model; the §6.2 calibration does not either
//! (it reads the tables' diffuse lobe, the same for every model). So the frames are decoded once,
//! for the first model, as a single-model fit decodes them (its maps are that fit's bit for bit);
//! then, for each further model, only what depends on the lobe is done again: each pass's tables
//! (§6.1) and the §7.2 normal tables are rendered with that model's lobe and the per-pixel stage
//! (§6.2–6.3, the §7.2 normals, the §7.3 refit, the residual, `--refine`) runs on the same
//! accumulators. Each model's residual is the RMS of the same binned trace less that model's bin
//! means, so the residuals compare the models on one footing; [`choose`] says, per pixel, which
//! model's fit explains the trace better.
//!
//! A comparison the memory budget cuts into bands (`fit::bands::fit_bands_models`) fits every
//! model band by band from each band's accumulators and writes each band's maps as it goes
//! (`fit::models_out::fit_and_write_models`); the maps and the choice are the whole
//! comparison's bit for bit (`tests/models.rs`). The further models' tables depend on the
//! passes and the whole image's table heights only, and are rendered again for each band (their
//! seconds are in each model's `tables_s`). [`fit_models_planned`], which holds every model's
//! maps of the whole rectangle, refuses a plan of more than one band.

use super::pass::PassFit;
use super::pixel::PixelMaps;
use super::residual_noise::estimate_pixels;
use super::run::{fit_rect_models, manifest_path, FitOutput, FitSettings};
use crate::brdf::Model;
use crate::capture::{Capture, PixelRect};
use crate::maps::{mask, Maps};
use crate::tables::normal::NormalTables;
use crate::tables::TableSet;
use crate::{LlsError, Result};
use rayon::prelude::*;
use std::time::Instant;

/// Fits `capture` with each of `models` (at least one, none twice) from one streaming pass:
/// one output per model, in that order. The first is the fit of `s` with `s.model =
/// models[0]` bit for bit; each report's `tables_s` and `fit_s` are that model's own (the first's
/// include the tables rendered before the frames), its streaming times the shared ones.
pub fn fit_models(
    capture: &Capture,
    s: &FitSettings,
    models: &[Model],
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Result<Vec<FitOutput>> {
    check_models(models)?;
    let first = FitSettings {
        model: models[0],
        ..s.clone()
    };
    fit_rect_models(capture, &first, &models[1..], progress, &mut None)
}

/// [`fit_models`] under the memory plan `plan` (`fit::budget`), its numbers in every report
/// (`fit.toml [memory]`, as `fit::bands::fit_in_bands` gives them); refused where the plan needs
/// more than one band (a comparison fits the rectangle at once).
pub fn fit_models_planned(
    capture: &Capture,
    s: &FitSettings,
    models: &[Model],
    plan: &super::budget::MemoryPlan,
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Result<Vec<FitOutput>> {
    if plan.bands > 1 {
        return Err(LlsError::setting(
            "max-memory",
            format!(
                "comparing models ({}) in memory holds the whole image's maps, but the memory plan needs {} bands under the budget of {} ({}); write the comparison band by band (fit::models_out::fit_and_write_models, `lls fit --model`), raise it or fit a --tile",
                models.iter().map(|m| m.name()).collect::<Vec<_>>().join(","),
                plan.bands,
                super::budget::mb(plan.budget_bytes),
                plan.budget_source
            ),
        ));
    }
    let mut fits = fit_models(capture, s, models, progress)?;
    for f in &mut fits {
        f.report.memory = Some(super::bands::memory_report(capture, s, plan, 1));
    }
    Ok(fits)
}

/// Refuses an empty list of models or one naming a model twice.
pub fn check_models(models: &[Model]) -> Result<()> {
    if models.is_empty() {
        return Err(LlsError::setting("model", "no model given"));
    }
    if let Some(m) = models
        .iter()
        .enumerate()
        .find_map(|(k, m)| models[..k].contains(m).then_some(m))
    {
        return Err(LlsError::setting("model", format!("{} is listed twice", m.name())));
    }
    Ok(())
}

/// What every model's per-pixel stage shares: the capture, its passes, the rectangle, the
/// surface heights and the laser's normals.
pub(super) struct Geometry<'a> {
    pub capture: &'a Capture,
    pub pass_ids: &'a [usize],
    pub tile: &'a PixelRect,
    pub height_at: &'a (dyn Fn(usize, usize) -> f64 + Sync),
    pub no_laser: &'a (dyn Fn(usize, usize) -> bool + Sync),
    pub laser_normals: Option<&'a [[f32; 3]]>,
    /// The tables' heights (the §7.2 tables are at their middle).
    pub table_heights: &'a [f64],
    /// The residual rule's noise per pass (`residual_noise`), shared by every model.
    pub bin_noise: Option<&'a [super::normal_check::BinNoise]>,
    /// The first model's refinement noise (`refine_pass`), shared by the rectangles.
    pub refine_noise: &'a super::bands::RefineNoise,
}

/// One further model's per-pixel maps, with its settings, uncertainties and second lobe, the seconds of its
/// tables and of its per-pixel stage, and whether it had §7.2 normal tables.
pub(super) struct ModelEstimate {
    pub settings: FitSettings,
    pub out: PixelMaps,
    pub extras: super::refine_pass::RefinedExtras,
    pub tables_s: f64,
    pub fit_s: f64,
    pub two_pass_normals: bool,
}

/// Each of `models` estimated from the accumulators of `passes` (whose tables are replaced in
/// turn by that model's, and then given back): the tables, the §7.2 normal tables and the
/// per-pixel stage of `s` with the model.
pub(super) fn estimate_others(
    g: &Geometry,
    passes: &mut [PassFit],
    s: &FitSettings,
    models: &[Model],
) -> Result<Vec<ModelEstimate>> {
    let capture = g.capture;
    let mut out = Vec::new();
    // The first model's tables, put back after the others'.
    let first: Vec<std::sync::Arc<TableSet>> = match models.is_empty() {
        true => Vec::new(),
        false => passes.iter().map(|p| p.tables.clone()).collect(),
    };
    for &model in models {
        let sm = FitSettings { model, ..s.clone() };
        let t = Instant::now();
        for (pf, &pi) in passes.iter_mut().zip(g.pass_ids) {
            let pass = &capture.passes[pi];
            pf.tables = crate::tables::cache::table_set(
                &capture.camera,
                &capture.rig,
                pass,
                g.table_heights,
                &sm.table_settings(),
            )
            .ok_or_else(|| {
                LlsError::manifest(
                    manifest_path(capture),
                    "camera",
                    "the view's corners do not see the light's mirror reflection; check the camera pose",
                )
            })?;
        }
        let table_height = 0.5 * (g.table_heights[0] + g.table_heights[g.table_heights.len() - 1]);
        let (nt, _) = pass_normal_tables(capture, g.pass_ids, &None, table_height, &sm);
        let tables_s = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let normals = (nt.as_deref(), g.laser_normals);
        let mut maps = estimate_pixels(passes, normals, &sm, g.tile, g.height_at, g.no_laser, g.bin_noise);
        let extras = super::refine_pass::refine_maps(capture, g.pass_ids, passes, &sm, g.tile, g.height_at, &mut maps);
        super::trace::trace_time(&format!("model {}: tables and per-pixel stage", model.name()), &t);
        out.push(ModelEstimate {
            settings: sm,
            out: maps,
            extras,
            tables_s,
            fit_s: t.elapsed().as_secs_f64(),
            two_pass_normals: nt.is_some(),
        });
    }
    for (pf, t) in passes.iter_mut().zip(first) {
        pf.tables = t;
    }
    Ok(out)
}

/// §7.2's tables of the passes `pass_ids` (None unless two at distinct β) and the seconds they
/// took: those an earlier rectangle rendered (`shared`), else rendered at `table_height`.
pub(super) fn pass_normal_tables(
    capture: &Capture,
    pass_ids: &[usize],
    shared: &Option<super::bands::Shared>,
    table_height: f64,
    s: &FitSettings,
) -> (Option<Vec<NormalTables>>, f64) {
    match shared {
        Some(sh) => (sh.normal_tables.clone(), 0.0),
        None if pass_ids.len() >= 2 && super::run::distinct_betas(capture, pass_ids) => {
            normal_tables(capture, pass_ids, table_height, s.normal_delta_deg, s.model)
        }
        None => (None, 0.0),
    }
}

/// §7.2: the perturbed-normal tables of each pass at `table_height` (None where one cannot be
/// rendered), and the seconds they took.
pub(super) fn normal_tables(
    capture: &Capture,
    pass_ids: &[usize],
    table_height: f64,
    delta_deg: f64,
    model: crate::brdf::Model,
) -> (Option<Vec<NormalTables>>, f64) {
    let t = Instant::now();
    let nt = pass_ids
        .par_iter()
        .map(|&pi| {
            crate::tables::cache::normal_tables(
                &capture.camera,
                &capture.rig,
                &capture.passes[pi],
                table_height,
                delta_deg,
                model,
            )
        })
        .collect();
    let seconds = t.elapsed().as_secs_f64();
    super::trace::trace_time("normal tables", &t);
    (nt, seconds)
}

/// The choice map of a comparison: per pixel, `k` ≥ 1 where `fits[k − 1]` has the lowest
/// residual among the fits valid there (`mask::is_valid`; a tie goes to the first listed, so a
/// pixel every model fits alike, e.g. diffuse only, takes the first), 0 where none is valid.
/// The fits must be of one rectangle.
pub fn choose(fits: &[&Maps]) -> Vec<u8> {
    let n = fits.first().map_or(0, |m| m.mask.len());
    (0..n)
        .map(|p| {
            let mut best: Option<(usize, f32)> = None;
            for (k, m) in fits.iter().enumerate() {
                let r = m.residual[p];
                if mask::is_valid(m.mask[p]) && best.is_none_or(|(_, b)| r < b) {
                    best = Some((k, r));
                }
            }
            best.map_or(0, |(k, _)| (k + 1).min(255) as u8)
        })
        .collect()
}
