//! Fitting a whole capture (paper §4.2, §6, §7, §8): laser displacement → per-pass registration,
//! tables, one streaming pass over the frames and calibration → per pixel (`pixel`): the passes'
//! estimates, normals from two passes blended with the laser's, refit with the normals,
//! residual → translucency → maps.
//!
//! Frames are decoded once per pass, plus once more for the first pass when the capture has a
//! laser: the laser crosses a point after its specular and diffuse peaks (§4.2, Fig. 4), so the
//! registration that the windows t_m ± Δ need is only known after the pass; the first look at the
//! frames only reads each pixel's short laser window (and skips frames no window needs). Nor
//! is a frame decoded further down than the last row with a window it falls in (a baseline
//! JPEG's top rows alone, `capture::jpeg_rows`): in a sweep the rows below see the tube later.
//!
//! Memory is bounded by a few hundred bytes per pixel (the accumulators of `accumulate`, the
//! maps) plus one batch of decoded frames; it does not grow with the number of frames. A tile
//! (`FitSettings::tile`) fits only the pixels of a rectangle, with every input that depends on
//! other pixels (the laser's displacement and its normals, the table heights, the calibration
//! strip) computed exactly as for the whole image, so tiles put together equal the whole fit bit
//! for bit.

use super::assemble::{Outputs, Seconds};
use super::bands::Shared;
use super::laser::{heights_from_readings, pass_reading, LaserHeights};
use super::laser_footprint::PassHeights;
use super::laser_normals::flag_laser_edges;
use super::models::{normal_tables, pass_normal_tables};
use super::normal_check::{refill, FILL_SIGMA_PX};
use super::pass::{fit_pass, PassFit};
use super::pixel::PixelMaps;
use super::residual_noise::estimate_pixels;
use super::residual_noise::{bin_noise, sample_rows, Inputs};
use super::stream::StreamTimes;
use super::surface::normals_from_displacement;
use super::trace::trace_time;
use crate::capture::raw::Linearizer;
use crate::capture::{Camera, Capture, PixelRect};
use crate::maps::Maps;
use crate::{LlsError, Result};
use std::time::Instant;

pub use super::settings::FitSettings;

pub use crate::maps::report::FitReport;

/// The maps and the report.
pub struct FitOutput {
    /// The fitted maps.
    pub maps: Maps,
    /// The fit's report (`fit.toml`: settings, stage times, memory, pixel counts).
    pub report: FitReport,
    /// The roughness map before the refit (equal to the maps' when there was none).
    pub alpha_before_refit: Vec<f32>,
}

/// Peak resident set size of this process in MB (Linux `VmHWM`).
pub fn peak_rss_mb() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

/// Fits `capture`. `progress(done, total)` is called as frames are decoded.
///
/// The paper's stages, one function each: the inputs checked ([`pass_ids`], [`tile_of`]),
/// §7.1 the laser's displacement (`laser::laser_heights`), per pass the tables, the streamed
/// accumulation and the calibration (`pass::fit_pass`), §7.2 the perturbed-normal tables
/// ([`normal_tables`]), every pixel's estimates ([`estimate_pixels`]), §8 the translucency
/// ([`translucency_map`]).
pub fn fit_capture(capture: &Capture, s: &FitSettings, progress: &(dyn Fn(u64, u64) + Sync)) -> Result<FitOutput> {
    fit_rect(capture, s, progress, &mut None)
}

/// [`fit_capture`] of `s.tile`, with what an earlier rectangle of the same image found
/// (`shared`: None the first time, then set to what this fit found).
pub fn fit_rect(
    capture: &Capture,
    s: &FitSettings,
    progress: &(dyn Fn(u64, u64) + Sync),
    shared: &mut Option<Shared>,
) -> Result<FitOutput> {
    let mut outputs = fit_rect_models(capture, s, &[], progress, shared)?;
    Ok(outputs.swap_remove(0))
}

/// [`fit_rect`] of `s.model`, then of each of `others` from the same accumulators
/// (`fit::models`): the outputs in that order.
pub(super) fn fit_rect_models(
    capture: &Capture,
    s: &FitSettings,
    others: &[crate::brdf::Model],
    progress: &(dyn Fn(u64, u64) + Sync),
    shared: &mut Option<Shared>,
) -> Result<Vec<FitOutput>> {
    let pass_ids = pass_ids(capture, s)?;
    let float_frames = float_frames_of(capture, &pass_ids, shared)?;
    let (cam, w) = (&capture.camera, capture.camera.width());
    let tile = tile_of(s, w, cam.height())?;
    let tick = ticker(progress, frames_to_decode(capture, &pass_ids));
    let mut run = Run::new(capture, float_frames, &tick);
    // §7.1: every pixel placed by the first pass's laser (or on the plane y = 0), `laser` doc.
    let (first_laser, mut readings) = look_at_laser(capture, &pass_ids[..1], s, shared.is_none(), vec![], &mut run)?;
    let placing = laser_of(shared, first_laser.as_ref());
    let s: &FitSettings = &settings_for(s, capture, &pass_ids, placing.is_some());
    let placement = placing.map(|l| l.placement_mm());
    let height_at = |i: usize, j: usize| placement.map_or(0.0, |d| d[j * w + i] as f64);
    let table_heights = table_heights(cam, placement);
    // Per pass: tables, the frames streamed into the accumulators, the calibration.
    let heights = (&height_at as &(dyn Fn(usize, usize) -> f64 + Sync), &table_heights[..]);
    let mut after_pass = after_each_pass(capture, (&pass_ids, s, &tile), placing, &height_at, &mut readings);
    let rows = sample_rows(capture, &pass_ids, shared.is_none(), s); // the noise sample's, if measured
    let calibration = shared.as_ref().map(|sh| &sh.calibration[..]);
    let known = (calibration, shared.as_ref().map(|sh| &sh.tables[..]), &rows[..]);
    let mut passes = fit_passes(capture, &pass_ids, &tile, heights, s, &mut run, &mut after_pass, known)?;
    drop(after_pass);
    let all_lasers = every_laser(capture, &pass_ids, s, readings, &mut run)?;
    let laser = laser_of(shared, all_lasers.as_ref().or(first_laser.as_ref()));
    let displacement_full = laser.map(|l| &l.displacement_mm[..]);
    let t3 = Instant::now();
    // §7.2 needs two passes at distinct β; §7.1's normals come from the laser's displacement.
    let laser_full = laser.map(|l| super::laser_normals::laser_normals(cam, l, 1.2));
    let laser_normals = laser_full.as_ref().map(|l| crop(l, &tile, w));
    let displacement: Option<Vec<f32>> = displacement_full.map(|d| crop(d, &tile, w));
    let (normal_tables, seconds_normal_tables) =
        pass_normal_tables(capture, &pass_ids, shared, mid_height(&table_heights), s);
    let no_laser = |i: usize, j: usize| laser.is_some_and(|l| !l.found[j * w + i]);
    let normals = (normal_tables.as_deref(), laser_normals.as_deref());
    let inputs = Inputs::new(capture, &pass_ids, tile, &height_at, (&laser_full, &laser_normals));
    let noise = bin_noise(&inputs, &passes, normals.0, s, shared.as_ref().map(|sh| &sh.bin_noise));
    let fill = fill_normals(cam, displacement_full, &tile, w);
    let refine_noise = super::bands::refine_noise_of(shared);
    let g = super::models::Geometry {
        capture,
        pass_ids: &pass_ids,
        tile: &tile,
        height_at: &height_at,
        no_laser: &no_laser,
        laser_normals: normals.1,
        table_heights: &table_heights,
        bin_noise: noise.as_deref(),
        refine_noise: &refine_noise,
    };
    let (out, extras, estimates) = estimate_models(&g, &mut passes, (s, others), normals.0, (laser, fill.as_deref()))?;
    trace_time("per-pixel estimates, normals, refit, residual", &t3);
    let calibration = (passes[0].scale, passes[0].strip_pixels);
    if shared.is_none() {
        let kept = kept_laser(first_laser, all_lasers);
        let noises = (noise, refine_noise);
        *shared = Some(Shared::of(&passes, kept, normal_tables.clone(), float_frames, noises));
    }
    drop(passes);
    let translucency = translucency_of(capture, &tile)?; // §8: backlit and empty light box
    run.count_estimates(&t3, seconds_normal_tables, &estimates);
    trace_time("translucency, end of fit", &t3);
    let mut o = Outputs {
        capture,
        pass_ids: &pass_ids,
        tile,
        calibration,
        laser_normals: normals.1.is_some(),
        maps: (displacement, translucency),
    };
    let rest = o.others(estimates, (&run.seconds, &run.times));
    let first = o.one(s, (out, extras), normals.0.is_some(), (&run.seconds, &run.times), true);
    Ok(std::iter::once(first).chain(rest).collect())
}

/// The first model's per-pixel maps and refinement, then the further models' (`fit::models`)
/// from the same accumulators, each with the laser's footprint edges flagged and its flagged
/// normals refilled from `fill` (`normal_check::refill`).
fn estimate_models(
    g: &super::models::Geometry,
    passes: &mut [PassFit],
    (s, others): (&FitSettings, &[crate::brdf::Model]),
    normal_tables: Option<&[crate::tables::normal::NormalTables]>,
    (laser, fill): (Option<&super::laser::LaserHeights>, Option<&[[f32; 3]]>),
) -> Result<(
    PixelMaps,
    super::refine_pass::RefinedExtras,
    Vec<super::models::ModelEstimate>,
)> {
    let w = g.capture.camera.width();
    let normals = (normal_tables, g.laser_normals);
    let mut out = estimate_pixels(passes, normals, s, g.tile, g.height_at, g.no_laser, g.bin_noise);
    flag_laser_edges((&mut out.flags, &out.material), laser, g.tile, w);
    let at = (g.tile, g.height_at, g.refine_noise);
    let extras =
        super::refine_pass::refine_maps_normals(g.capture, g.pass_ids, passes, s, at, Some(normal_tables), &mut out);
    refill(&out.flags, out.normals.as_deref_mut(), fill);
    let mut estimates = super::models::estimate_others(g, passes, s, others)?;
    for e in &mut estimates {
        flag_laser_edges((&mut e.out.flags, &e.out.material), laser, g.tile, w);
        refill(&e.out.flags, e.out.normals.as_deref_mut(), fill);
    }
    Ok((out, extras, estimates))
}

/// `tile`'s flagged normals' fill: the displacement's gradient, unsmoothed
/// (`normal_check::FILL_SIGMA_PX`); None without a displacement.
fn fill_normals(
    cam: &crate::capture::Camera,
    disp: Option<&[f32]>,
    tile: &PixelRect,
    w: usize,
) -> Option<Vec<[f32; 3]>> {
    disp.map(|d| crop(&normals_from_displacement(cam, d, FILL_SIGMA_PX), tile, w))
}

/// Each pass's calibration (scale, strip pixels) and tables, where an earlier rectangle found
/// them; the noise sample's rows to accumulate.
type Known<'a> = (
    Option<&'a [([f64; 3], usize)]>,
    Option<&'a [std::sync::Arc<crate::tables::TableSet>]>,
    &'a [usize],
);

/// [`fit_pass`] over the passes `pass_ids` in turn; `heights`: the surface height at an image
/// pixel and the tables' heights; each pass's scale and tables where already known.
#[allow(clippy::too_many_arguments)]
fn fit_passes(
    capture: &Capture,
    pass_ids: &[usize],
    tile: &PixelRect,
    (height_at, table_heights): (&(dyn Fn(usize, usize) -> f64 + Sync), &[f64]),
    s: &FitSettings,
    run: &mut Run,
    after_pass: &mut dyn FnMut(&[PassFit], &mut Run) -> Result<()>,
    (calibration, tables, sample_rows): Known,
) -> Result<Vec<PassFit>> {
    let mut passes = Vec::new();
    // The accumulators' running fields: one buffer, reused by each pass.
    let mut spare = Vec::new();
    for (k, &pi) in pass_ids.iter().enumerate() {
        let pass = &capture.passes[pi];
        let fitted = fit_pass(
            capture,
            pass,
            tile,
            height_at,
            table_heights,
            s,
            &run.lin,
            run.tick,
            &mut run.times,
            &mut spare,
            calibration.map(|c| c[k]),
            tables.map(|t| &t[k]),
            sample_rows,
        )?;
        run.seconds.tables += fitted.1;
        run.seconds.fit += fitted.2;
        passes.push(fitted.0);
        if passes.len() < pass_ids.len() {
            after_pass(&passes, run)?;
        }
    }
    // Freed before the maps are allocated, which then reuse its pages.
    drop(spare);
    Ok(passes)
}

/// The live fit's preview (`stream::with_fit_preview`; nothing without one): every pixel of
/// `tile` estimated from the passes `done` (the first `done.len()` of `pass_ids`), as [`fit_capture`] fits a
/// capture of only those passes (§7.2's normals where two of them are at distinct β, with the
/// normal check's residual rule; the laser's, the §7.3 refit).
fn preview_passes(
    capture: &Capture,
    pass_ids: &[usize],
    done: &[PassFit],
    (laser, placement): (Option<&LaserHeights>, Option<&[f32]>),
    s: &FitSettings,
    tile: &PixelRect,
    height_at: &(dyn Fn(usize, usize) -> f64 + Sync),
) {
    let Some(preview) = super::stream::fit_preview() else {
        return;
    };
    let t = Instant::now();
    let (cam, w) = (&capture.camera, capture.camera.width());
    let laser_full = laser.map(|l| super::laser_normals::laser_normals(cam, l, 1.2));
    let laser_normals = laser_full.as_ref().map(|l| crop(l, tile, w));
    let ids = &pass_ids[..done.len()];
    let table_height = mid_height(&table_heights(cam, placement));
    let normal_tables = (done.len() >= 2 && distinct_betas(capture, ids))
        .then(|| normal_tables(capture, ids, table_height, s.normal_delta_deg, s.model).0)
        .flatten();
    let no_laser = |i: usize, j: usize| laser.is_some_and(|l| !l.found[j * w + i]);
    let normals = (normal_tables.as_deref(), laser_normals.as_deref());
    // The residual rule as the fit applies it (`residual_noise`), over the passes so far.
    let inputs = Inputs::new(capture, ids, *tile, height_at, (&laser_full, &laser_normals));
    let noise = bin_noise(&inputs, done, normals.0, s, None);
    let mut out = estimate_pixels(done, normals, s, tile, height_at, &no_laser, noise.as_deref());
    flag_laser_edges((&mut out.flags, &out.material), laser, tile, w);
    trace_time("preview: the passes so far estimated", &t);
    preview.passes_fitted(done.len(), pass_ids.len(), &out.material, &out.flags);
    trace_time("preview: written", &t);
}

/// Every frame's header (and every file the fit reads) checked before any work or allocation;
/// whether the frames are float. A live fit's frames do not exist yet
/// (`stream::with_frame_gate`): its decoders check each, and its frames' sample type is the
/// first frame's extension (OpenEXR: float).
fn checked_inputs(capture: &Capture, pass_ids: &[usize]) -> Result<bool> {
    let live = pass_ids
        .iter()
        .any(|&p| capture.passes[p].frames.iter().any(|f| super::stream::gated(f)));
    Ok(if live {
        let first = pass_ids.first().and_then(|&p| capture.passes[p].frames.first());
        first.is_some_and(|f| f.extension().is_some_and(|e| e.eq_ignore_ascii_case("exr")))
    } else {
        let first_frame = crate::capture::check_frames(capture, pass_ids)?;
        check_translucency_files(capture)?;
        first_frame.is_some_and(|h| h.float)
    })
}

/// §7.1: the laser's heights of the whole image from the passes `ids`, each looked at unless
/// `readings` already holds its reading (None without a laser, or when not `needed`: an earlier
/// rectangle found them), and the readings; its seconds added to `run`'s.
fn look_at_laser(
    capture: &Capture,
    ids: &[usize],
    s: &FitSettings,
    needed: bool,
    mut readings: Vec<PassHeights>,
    run: &mut Run,
) -> Result<(Option<LaserHeights>, Vec<PassHeights>)> {
    if capture.laser.is_none() || !needed {
        return Ok((None, readings));
    }
    let t0 = Instant::now();
    read_lasers(capture, ids, s, &mut readings, run)?;
    let cam = &capture.camera;
    let heights = heights_from_readings(cam.width(), cam.height(), &readings);
    run.seconds.laser += t0.elapsed().as_secs_f64();
    Ok((Some(heights), readings))
}

/// §7.1: the readings of the lasers of the passes `ids` that `readings` does not hold yet,
/// appended (`laser::pass_reading`; nothing without a laser).
fn read_lasers(
    capture: &Capture,
    ids: &[usize],
    s: &FitSettings,
    readings: &mut Vec<PassHeights>,
    run: &mut Run,
) -> Result<()> {
    let Some(spec) = capture.laser.as_ref() else {
        return Ok(());
    };
    for &id in &ids[readings.len().min(ids.len())..] {
        let pass = &capture.passes[id];
        readings.push(pass_reading(
            capture,
            pass,
            spec,
            s.batch,
            &run.lin,
            run.tick,
            &mut run.times,
        )?);
    }
    Ok(())
}

/// What follows each pass but the last (`fit_passes`): where the fit reads the laser
/// (`readings` holds the first pass's), the laser of the passes so far, once they have
/// streamed; the live preview of them (`preview_passes`), with their lasers' displacement where
/// there is a preview (else `placing`'s), as a fit of only those passes has.
fn after_each_pass<'a>(
    capture: &'a Capture,
    (pass_ids, s, tile): (&'a [usize], &'a FitSettings, &'a PixelRect),
    placing: Option<&'a LaserHeights>,
    height_at: &'a (dyn Fn(usize, usize) -> f64 + Sync),
    readings: &'a mut Vec<PassHeights>,
) -> impl FnMut(&[PassFit], &mut Run) -> Result<()> + 'a {
    move |done: &[PassFit], run: &mut Run| {
        let mut so_far = None;
        if !readings.is_empty() {
            let t0 = Instant::now();
            read_lasers(capture, &pass_ids[..done.len()], s, readings, run)?;
            let cam = &capture.camera;
            so_far = (super::stream::fit_preview().is_some() && readings.len() > 1)
                .then(|| heights_from_readings(cam.width(), cam.height(), readings));
            run.seconds.laser += t0.elapsed().as_secs_f64();
        }
        let lasers = (so_far.as_ref().or(placing), placing.map(|l| l.placement_mm()));
        preview_passes(capture, pass_ids, done, lasers, s, tile, height_at);
        Ok(())
    }
}

/// §7.1: the displacement from the lasers of every one of `ids`, `readings` holding the first's
/// (None with one pass, or none read: the first pass's heights are the displacement).
fn every_laser(
    capture: &Capture,
    ids: &[usize],
    s: &FitSettings,
    readings: Vec<PassHeights>,
    run: &mut Run,
) -> Result<Option<LaserHeights>> {
    if ids.len() < 2 || readings.is_empty() {
        return Ok(None);
    }
    Ok(look_at_laser(capture, ids, s, true, readings, run)?.0)
}

/// Whether the frames of `pass_ids` are float: an earlier rectangle's finding, else checked.
fn float_frames_of(capture: &Capture, pass_ids: &[usize], shared: &Option<Shared>) -> Result<bool> {
    match shared {
        Some(sh) => Ok(sh.float_frames),
        None => checked_inputs(capture, pass_ids),
    }
}

/// `s` for a fit of `pass_ids`: a refined fit without normals (neither the laser's, `laser`, nor
/// §7.2's from two passes at distinct β) renders finer tables ([`FitSettings::for_normals`]).
fn settings_for<'s>(
    s: &'s FitSettings,
    capture: &Capture,
    pass_ids: &[usize],
    laser: bool,
) -> std::borrow::Cow<'s, FitSettings> {
    s.for_normals(laser || (pass_ids.len() >= 2 && distinct_betas(capture, pass_ids)))
}

/// The laser heights of the fit: an earlier rectangle's (`shared`), else `own`.
fn laser_of<'a>(shared: &'a Option<Shared>, own: Option<&'a LaserHeights>) -> Option<&'a LaserHeights> {
    shared.as_ref().map_or(own, |sh| sh.laser.as_ref())
}

/// The laser heights a later rectangle reuses: `all`'s (every pass's) placed by `first`'s,
/// or `first`'s alone.
fn kept_laser(first: Option<LaserHeights>, all: Option<LaserHeights>) -> Option<LaserHeights> {
    match (first, all) {
        (Some(first), Some(mut all)) => {
            all.placement_mm = Some(first.displacement_mm);
            Some(all)
        }
        (first, None) => first,
        (None, all) => all,
    }
}

/// §8: the translucency of `tile` from the backlit and empty light-box photographs, if any.
fn translucency_of(capture: &Capture, tile: &PixelRect) -> Result<Option<Vec<[f32; 3]>>> {
    (capture.translucency.as_ref())
        .map(|t| super::translucency::translucency_map(capture, &t.backlit, &t.lightbox, tile))
        .transpose()
}

/// The running state of a fit: the frames' linearisation, the progress tick, the stages' times.
struct Run<'a> {
    lin: Linearizer,
    tick: &'a (dyn Fn() + Sync),
    times: StreamTimes,
    seconds: Seconds,
}

impl<'a> Run<'a> {
    /// The running state of a fit of `capture` (its frames float or not) ticking `tick`.
    fn new(capture: &Capture, float_frames: bool, tick: &'a (dyn Fn() + Sync)) -> Self {
        Run {
            lin: Linearizer::new(&capture.response).clipping_at(capture.clip_level(float_frames)),
            tick,
            times: Default::default(),
            seconds: Default::default(),
        }
    }

    /// Counts the seconds since `t0` of the estimates: the normal tables' `normal_tables_s` as
    /// tables, the further models' `others` as theirs, the rest as the fit's.
    fn count_estimates(&mut self, t0: &Instant, normal_tables_s: f64, others: &[super::models::ModelEstimate]) {
        let others_s: f64 = others.iter().map(|e| e.tables_s + e.fit_s).sum();
        self.seconds.tables += normal_tables_s;
        self.seconds.fit += t0.elapsed().as_secs_f64() - normal_tables_s - others_s;
    }
}

/// `tick()` counts a frame decoded and calls `progress(done, total)`; the count and the call are
/// made under one lock, so the counts reported rise by one a call whichever thread decoded.
fn ticker(progress: &(dyn Fn(u64, u64) + Sync), total: u64) -> impl Fn() + Sync + '_ {
    let done = std::sync::Mutex::new(0u64);
    move || {
        let mut done = done.lock().unwrap_or_else(|e| e.into_inner());
        *done += 1;
        progress(*done, total);
    }
}

/// Frames decoded in all: each pass once, plus the laser's look at each.
fn frames_to_decode(capture: &Capture, pass_ids: &[usize]) -> u64 {
    let frames = pass_ids.iter().map(|&p| capture.passes[p].frame_count() as u64);
    frames.sum::<u64>() * (1 + capture.laser.is_some() as u64)
}

/// The passes to fit: `FitSettings::pass`, or all.
fn pass_ids(capture: &Capture, s: &FitSettings) -> Result<Vec<usize>> {
    match s.pass {
        Some(p) if p < capture.passes.len() => Ok(vec![p]),
        Some(p) => Err(LlsError::setting(
            "pass",
            format!(
                "the capture has {} pass(es); index {p} does not exist",
                capture.passes.len()
            ),
        )),
        None => Ok((0..capture.passes.len()).collect()),
    }
}

/// Fails before any work if a §8 photograph is missing.
fn check_translucency_files(capture: &Capture) -> Result<()> {
    if let Some(t) = &capture.translucency {
        for (field, path) in [
            ("translucency.backlit", &t.backlit),
            ("translucency.lightbox", &t.lightbox),
        ] {
            crate::capture::frame_check::check_input_file(&manifest_path(capture), field, path)?;
        }
    }
    Ok(())
}

/// The rectangle to fit (`FitSettings::tile`, or the whole `w`×`h` image), checked.
fn tile_of(s: &FitSettings, w: usize, h: usize) -> Result<PixelRect> {
    let full = PixelRect::full(w, h);
    let tile = s.tile.unwrap_or(full);
    if !full.contains_rect(&tile) || tile.is_empty() {
        return Err(LlsError::setting(
            "tile",
            format!(
                "{},{},{},{} does not lie inside the {w}×{h} image",
                tile.x0, tile.y0, tile.width, tile.height
            ),
        ));
    }
    Ok(tile)
}

/// The middle of the table heights `h` (the §7.2 normal tables' height), mm.
fn mid_height(h: &[f64]) -> f64 {
    0.5 * (h[0] + h[h.len() - 1])
}

/// Tables at the lowest and highest surface of the whole image (one level when flat).
fn table_heights(cam: &Camera, displacement: Option<&[f32]>) -> Vec<f64> {
    let w = cam.width();
    match displacement {
        None => vec![0.0],
        Some(d) => {
            let (lo, hi) = d
                .iter()
                .enumerate()
                .filter(|&(k, _)| {
                    cam.point_on_plane((k % w) as f64 + 0.5, (k / w) as f64 + 0.5, d[k] as f64)
                        .is_some()
                })
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), (_, &y)| {
                    (a.min(y as f64), b.max(y as f64))
                });
            if !lo.is_finite() {
                vec![0.0]
            } else if hi - lo < 0.05 {
                vec![lo]
            } else {
                vec![lo, hi]
            }
        }
    }
}

/// The values of `tile`'s pixels from a full-image map of width `w`.
fn crop<T: Copy>(full: &[T], tile: &PixelRect, w: usize) -> Vec<T> {
    (0..tile.len())
        .map(|p| {
            let (i, j) = tile.pixel(p);
            full[j * w + i]
        })
        .collect()
}

pub(super) fn manifest_path(capture: &Capture) -> std::path::PathBuf {
    capture.root.join(crate::capture::MANIFEST_NAME)
}

pub(super) fn distinct_betas(capture: &Capture, ids: &[usize]) -> bool {
    (capture.passes[ids[0]].beta_rad - capture.passes[ids[1]].beta_rad).abs() > 1f64.to_radians()
}
