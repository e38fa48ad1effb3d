//! A fit in horizontal bands under a memory budget (issue 25 §1; `lls fit --max-memory`).
//!
//! The per-pixel state is a few hundred bytes a pixel (`fit::budget`), 44 GB at 150 megapixels.
//! Every pixel's fit depends on its own trace and on inputs computed for the whole image (the
//! §7.1 laser heights, the table heights, the §6.2 calibration scale), so the image can be
//! fitted in bands of rows, each as a tile (`FitSettings::tile`), and the bands' maps put
//! together equal the whole fit's bit for bit (`tests/bands.rs`). The band holding the
//! calibration strip's first row goes first; what it finds for the whole image (the laser
//! heights, each pass's scale, the tables: `run::Shared`) is handed to the others, which then
//! neither look at the laser again, nor stream the strip, nor render tables. Each band reads only the frames its windows reach,
//! and of them only its rows where the format allows (`capture::raw::read_raw_rows`); the
//! report says what was decoded against one whole decode of the capture.

use super::budget::{FitShape, MemoryPlan, RowAccess};
use super::run::{fit_rect, FitOutput, FitReport, FitSettings};
use crate::capture::{Capture, PixelRect};
use crate::maps::report::MemoryReport;
use crate::maps::{Maps, MaterialMaps};
use crate::Result;

/// What one rectangle's fit found that every other rectangle of the image shares, bit for bit:
/// the §7.1 laser heights of the whole image, each pass's §6.2 calibration (scale, strip
/// pixels) and the tables. A banded fit (`fit::bands`) finds them with its first band and hands them to the
/// others, which then neither look at the laser again nor stream the calibration strip.
pub struct Shared {
    pub(super) laser: Option<super::laser::LaserHeights>,
    pub(super) calibration: Vec<([f64; 3], usize)>,
    /// Each pass's tables and the §7.2 normal tables (they depend on the passes and the table
    /// heights only).
    pub(super) tables: Vec<std::sync::Arc<crate::tables::TableSet>>,
    pub(super) normal_tables: Option<Vec<crate::tables::normal::NormalTables>>,
    pub(super) float_frames: bool,
    /// Each pass's residual-bin noise (`fit::residual_noise`; None: no residual rule).
    pub(super) bin_noise: Option<Vec<super::normal_check::BinNoise>>,
    /// The noise model of the refinement's σ (`fit::refine_pass`), once the first rectangle
    /// has estimated it from the noise sample's rows.
    pub(super) refine_noise: std::sync::OnceLock<super::noise::NoiseModel>,
}

impl Shared {
    /// What the first rectangle's `passes` (and its laser heights and normal tables) found.
    pub(super) fn of(
        passes: &[super::pass::PassFit],
        laser: Option<super::laser::LaserHeights>,
        normal_tables: Option<Vec<crate::tables::normal::NormalTables>>,
        float_frames: bool,
        (bin_noise, refine_noise): (Option<Vec<super::normal_check::BinNoise>>, RefineNoise),
    ) -> Self {
        Shared {
            laser,
            calibration: passes.iter().map(|p| (p.scale, p.strip_pixels)).collect(),
            tables: passes.iter().map(|p| p.tables.clone()).collect(),
            normal_tables,
            float_frames,
            bin_noise,
            refine_noise,
        }
    }
}

/// The refinement's noise model, set by the first rectangle that estimates it.
pub(super) type RefineNoise = std::sync::OnceLock<super::noise::NoiseModel>;

/// The refinement's noise an earlier rectangle found (`shared`), else one to set.
pub(super) fn refine_noise_of(shared: &Option<Shared>) -> RefineNoise {
    shared
        .as_ref()
        .map_or_else(Default::default, |sh| sh.refine_noise.clone())
}

/// The rectangles of the bands of `region` under `plan`, top to bottom.
pub fn band_rects(region: &PixelRect, plan: &MemoryPlan) -> Vec<PixelRect> {
    let rows = plan.band_rows.max(1) as u32;
    (0..region.height.div_ceil(rows))
        .map(|b| PixelRect {
            x0: region.x0,
            y0: region.y0 + b * rows,
            width: region.width,
            height: rows.min(region.height - b * rows),
        })
        .collect()
}

/// Fits `capture` (the rectangle `s.tile`, or the whole image) in the bands of `plan`, and
/// reports the plan and the rows decoded in `fit.toml` (`FitReport::memory`). One band is the
/// plain fit. The whole image's maps are put together in memory: to write them band by band
/// instead, [`fit_bands`] (`fit::output::fit_and_write`).
pub fn fit_in_bands(
    capture: &Capture,
    s: &FitSettings,
    plan: &MemoryPlan,
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Result<FitOutput> {
    let cam = &capture.camera;
    let region = s.tile.unwrap_or(PixelRect::full(cam.width(), cam.height()));
    if band_rects(&region, plan).len() <= 1 {
        let mut out = fit_rect(capture, s, progress, &mut None)?;
        out.report.memory = Some(memory_report(capture, s, plan, 1));
        return Ok(out);
    }
    let mut whole: Option<FitOutput> = None;
    let report = fit_bands(capture, s, plan, progress, &mut |band, part| {
        let offset = (band.y0 - region.y0) as usize * region.width as usize;
        match &mut whole {
            None => {
                let mut w = FitOutput {
                    maps: region_maps(capture, &part.maps, &region, s, true),
                    report: part.report.clone(),
                    alpha_before_refit: vec![0.0; region.len()],
                };
                place(&mut w, part, offset);
                whole = Some(w);
            }
            Some(w) => place(w, part, offset),
        }
        Ok(())
    })?;
    let mut out = whole.expect("at least one band");
    out.report = report;
    Ok(out)
}

/// Fits the bands of `plan` and hands each band's rectangle and output to `take`, top to
/// bottom (the calibration strip's band is fitted first, and held until its turn); returns the
/// report of the whole: counts and times summed, the plan's memory report.
pub fn fit_bands(
    capture: &Capture,
    s: &FitSettings,
    plan: &MemoryPlan,
    progress: &(dyn Fn(u64, u64) + Sync),
    take: &mut dyn FnMut(PixelRect, FitOutput) -> Result<()>,
) -> Result<FitReport> {
    let mut take_one = |band: PixelRect, mut parts: Vec<FitOutput>| take(band, parts.swap_remove(0));
    let mut reports = fit_bands_models(capture, s, &[], plan, progress, &mut take_one)?;
    Ok(reports.swap_remove(0))
}

/// [`fit_bands`] of `s.model` and of each of `others` from the same accumulators (a model
/// comparison, `fit::models`): each band's outputs in that order, one whole report per model.
pub fn fit_bands_models(
    capture: &Capture,
    s: &FitSettings,
    others: &[crate::brdf::Model],
    plan: &MemoryPlan,
    progress: &(dyn Fn(u64, u64) + Sync),
    take: &mut dyn FnMut(PixelRect, Vec<FitOutput>) -> Result<()>,
) -> Result<Vec<FitReport>> {
    let cam = &capture.camera;
    let region = s.tile.unwrap_or(PixelRect::full(cam.width(), cam.height()));
    let bands = band_rects(&region, plan);
    let mut shared: Option<Shared> = None;
    // The strip's band first: it streams the calibration strip with its own rows.
    let strip_row = capture.diffuse_strip.region.y0;
    let first = bands
        .iter()
        .position(|b| (b.y0..b.y0 + b.height).contains(&strip_row))
        .unwrap_or(0);
    let order = std::iter::once(first).chain((0..bands.len()).filter(|&b| b != first));
    let (mut next, mut held) = (0, None);
    let mut reports: Vec<FitReport> = Vec::new();
    for b in order {
        let sb = FitSettings {
            tile: Some(bands[b]),
            ..s.clone()
        };
        let parts = super::run::fit_rect_models(capture, &sb, others, progress, &mut shared)?;
        if reports.is_empty() {
            reports = parts.iter().map(|p| zeroed(&p.report)).collect();
        }
        for (r, part) in reports.iter_mut().zip(&parts) {
            add_band(r, &part.report);
        }
        if b != next {
            held = Some(parts);
            continue;
        }
        take(bands[b], parts)?;
        next += 1;
        if next == first {
            take(bands[first], held.take().expect("the strip's band, fitted first"))?;
            next += 1;
        }
    }
    for r in &mut reports {
        r.tile = s.tile.map(|t| [t.x0, t.y0, t.width, t.height]);
        r.memory = Some(memory_report(capture, s, plan, bands.len()));
    }
    Ok(reports)
}

/// Adds a band's times and counts to the whole's report `r`.
fn add_band(r: &mut FitReport, part: &FitReport) {
    r.add_stage_times(part);
    r.valid_pixels += part.valid_pixels;
    r.total_pixels += part.total_pixels;
    for (k, n) in &part.mask_counts {
        *r.mask_counts.entry(k.clone()).or_default() += n;
    }
}

/// A band's report with its times and counts zeroed, to sum the bands' into.
fn zeroed(part: &FitReport) -> FitReport {
    let mut r = part.clone();
    (r.laser_s, r.tables_s, r.setup_s, r.decode_s, r.accumulate_s, r.fit_s) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    (r.frames_decoded, r.frame_rows_decoded) = (0, 0);
    (r.valid_pixels, r.total_pixels) = (0, 0);
    r.mask_counts.clear();
    r
}

/// The maps of the whole `region` as a fit of it would have them (`run::tile_maps`: the
/// region's camera and tile), with the optional maps the band `pm` has: of the region's size
/// where `alloc`, else with empty pixel vectors (the metadata a `MapsWriter` starts from).
pub fn region_maps(capture: &Capture, pm: &Maps, region: &PixelRect, s: &FitSettings, alloc: bool) -> Maps {
    let n = if alloc { region.len() } else { 0 };
    let (w, h) = (region.width as usize, region.height as usize);
    let camera = match s.tile {
        Some(r) => capture.camera.cropped(&r),
        None => capture.camera.clone(),
    };
    let tile = match (pm.tile, s.tile) {
        (Some(t), Some(r)) => Some(crate::maps::Tile { rect: r, ..t }),
        _ => None,
    };
    let material = match alloc {
        true => MaterialMaps::new(w, h),
        false => MaterialMaps {
            width: w,
            height: h,
            rho_d: Vec::new(),
            rho_s: Vec::new(),
            alpha: Vec::new(),
        },
    };
    Maps {
        material,
        residual: vec![0.0; n],
        mask: vec![0; n],
        displacement_mm: pm.displacement_mm.as_ref().map(|_| vec![0.0; n]),
        normal: pm.normal.as_ref().map(|_| vec![[0.0; 3]; n]),
        translucency: pm.translucency.as_ref().map(|_| vec![[0.0; 3]; n]),
        camera,
        source: pm.source.clone(),
        tile,
        rectified: None,
        model: pm.model,
        // Written band by band (`MapsWriter`); put together in memory, not kept (as before).
        uncertainty: match alloc {
            true => None,
            false => pm.uncertainty.as_ref().map(|u| crate::maps::Uncertainty {
                rho_d: Vec::new(),
                rho_s: Vec::new(),
                alpha: Vec::new(),
                normal_deg: u.normal_deg.as_ref().map(|_| Vec::new()),
            }),
        },
        second_lobe: match alloc {
            true => None,
            false => pm.second_lobe.as_ref().map(|_| crate::maps::SecondLobe {
                rho_s: Vec::new(),
                alpha: Vec::new(),
            }),
        },
    }
}

/// Copies the band `part`'s maps into `whole` at pixel `offset`.
fn place(whole: &mut FitOutput, part: FitOutput, offset: usize) {
    fn copy<T: Copy>(to: &mut [T], from: &[T], at: usize) {
        to[at..at + from.len()].copy_from_slice(from);
    }
    let (to, from) = (&mut whole.maps, &part.maps);
    copy(&mut to.material.rho_d, &from.material.rho_d, offset);
    copy(&mut to.material.rho_s, &from.material.rho_s, offset);
    copy(&mut to.material.alpha, &from.material.alpha, offset);
    copy(&mut to.residual, &from.residual, offset);
    copy(&mut to.mask, &from.mask, offset);
    copy(&mut whole.alpha_before_refit, &part.alpha_before_refit, offset);
    if let (Some(t), Some(f)) = (&mut to.displacement_mm, &from.displacement_mm) {
        copy(t, f, offset);
    }
    if let (Some(t), Some(f)) = (&mut to.normal, &from.normal) {
        copy(t, f, offset);
    }
    if let (Some(t), Some(f)) = (&mut to.translucency, &from.translucency) {
        copy(t, f, offset);
    }
}

/// The plan and the rows of one whole decode of the capture (every frame of the passes fitted,
/// and of the laser's look, whole), for `fit.toml`.
pub(super) fn memory_report(capture: &Capture, s: &FitSettings, plan: &MemoryPlan, bands: usize) -> MemoryReport {
    let passes: Vec<usize> = match s.pass {
        Some(p) => vec![p],
        None => (0..capture.passes.len()).collect(),
    };
    let mut frames: usize = passes.iter().map(|&p| capture.passes[p].frame_count()).sum();
    if capture.laser.is_some() {
        frames += capture.passes[passes[0]].frame_count();
    }
    let format = (capture.passes.first().and_then(|p| p.frames.first()))
        .and_then(|f| f.extension())
        .map_or(String::new(), |e| e.to_string_lossy().to_ascii_lowercase());
    MemoryReport {
        budget_mb: (plan.budget_bytes >> 20) as f64,
        budget_source: plan.budget_source.clone(),
        planned_peak_mb: (plan.peak_bytes >> 20) as f64,
        bands,
        band_rows: plan.band_rows,
        frame_format: format,
        row_access: plan.access.name().to_string(),
        rows_whole_decode: frames * capture.camera.height(),
    }
}

/// The shape of the fit `s` of `capture` for its memory plan: sizes, passes, the decoders'
/// ring, and how its frames' rows can be read (from its first frame's file).
pub fn fit_shape(capture: &Capture, s: &FitSettings) -> FitShape {
    let cam = &capture.camera;
    let region = s.tile.unwrap_or(PixelRect::full(cam.width(), cam.height()));
    let pass_ids: Vec<usize> = s.pass.map_or((0..capture.passes.len()).collect(), |p| vec![p]);
    let passes = pass_ids.len();
    let first = capture.passes.first().and_then(|p| p.frames.first());
    let ext = first
        .and_then(|f| f.extension())
        .map_or(String::new(), |e| e.to_string_lossy().to_ascii_lowercase());
    let file_bytes = first.and_then(|f| std::fs::metadata(f).ok()).map_or(0, |m| m.len());
    let head = first.and_then(|f| read_head(f).ok()).unwrap_or_default();
    let (access, sample_bytes) = match ext.as_str() {
        "jpg" | "jpeg" if crate::capture::jpeg_restart::has_row_restarts(&head) => (RowAccess::Band, 1),
        "jpg" | "jpeg" => (RowAccess::FromTop, 1),
        "tif" | "tiff" => (RowAccess::Band, 2),
        "png" => (RowAccess::FromTop, 2),
        "exr" if crate::capture::exr_rows::reads_bands(&head) => (RowAccess::Band, 4),
        _ => (RowAccess::Whole, 4),
    };
    let decoders = rayon::current_num_threads().max(1);
    let bracket = capture.passes.first().and_then(|p| p.bracket.as_ref());
    let strip = capture.diffuse_strip.region;
    let most_frames = capture.passes.iter().map(|p| p.frame_count()).max().unwrap_or(1);
    let frame_reach = super::frame_span::frame_reach(capture, s);
    FitShape {
        width: region.width as usize,
        height: region.height as usize,
        frame_height: cam.height(),
        passes,
        bins: s.bins,
        // The ring (`fit::stream`): the batch and two per decoder, at most a pass's frames.
        frames_in_flight: (s.batch.max(1) + 2 * decoders).min(most_frames.max(1)),
        decoders,
        // A bracket's exposures merge into float frames, read from the top.
        sample_bytes: if bracket.is_some() { 4 } else { sample_bytes },
        file_bytes: match ext.as_str() {
            "jpg" | "jpeg" => file_bytes,
            _ => 0,
        },
        access: if bracket.is_some() { RowAccess::FromTop } else { access },
        normals: passes >= 2,
        laser: capture.laser.is_some(),
        translucency: capture.translucency.is_some(),
        strip_top: strip.y0 as isize - region.y0 as isize,
        strip_rows: strip.height as usize,
        noise_sample: !super::residual_noise::sample_rows(capture, &pass_ids, true, s).is_empty(),
        window_rows: super::frame_span::most_rows(&frame_reach, cam.height()),
        frame_reach,
    }
}

/// The first 64 KB of a file (where a JPEG's headers are).
fn read_head(path: &std::path::Path) -> std::io::Result<Vec<u8>> {
    use std::io::Read;
    let mut head = Vec::new();
    std::fs::File::open(path)?.take(1 << 16).read_to_end(&mut head)?;
    Ok(head)
}
