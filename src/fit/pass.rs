//! One pass of a fit (§6.1–6.2): its reflectance tables, its frames streamed into per-pixel
//! accumulators (the tile's, and the calibration strip's when the tile does not hold it), and
//! the calibration scale k from the strip.

use super::accumulate::{PassAccumulator, Timing};
use super::run::{manifest_path, FitSettings};
use super::stream::{stream_frame_rows, FrameRows, StreamTimes};
use super::trace::trace_time;
use crate::capture::raw::Linearizer;
use crate::capture::{Capture, Pass, PixelRect, Sweep};
use crate::registration::register_point_near;
use crate::tables::TableSet;
use crate::{LlsError, Result, Vec3};
use std::time::Instant;

/// One pass after its frames: accumulators, tables and calibration.
pub(super) struct PassFit {
    pub tables: std::sync::Arc<TableSet>,
    pub acc: PassAccumulator,
    /// The calibration scale k per channel (§6.2).
    pub scale: [f64; 3],
    /// Calibration-strip pixels the scale is the median of.
    pub strip_pixels: usize,
    /// The noise sample's rows (`residual_noise::sample_rows`) that the tile does not hold
    /// whole, accumulated beside it (None: a row the tile holds; empty: no sample).
    pub sample: Vec<Option<PassAccumulator>>,
}

/// Registration, tables, accumulation, calibration and the per-pixel estimate of one pass over
/// the pixels of `tile`. Returns the pass and the seconds spent on tables and estimates.
#[allow(clippy::too_many_arguments)]
pub(super) fn fit_pass(
    capture: &Capture,
    pass: &Pass,
    tile: &PixelRect,
    height_at: &(dyn Fn(usize, usize) -> f64 + Sync),
    table_heights: &[f64],
    s: &FitSettings,
    lin: &Linearizer,
    tick: &(dyn Fn() + Sync),
    times: &mut StreamTimes,
    spare: &mut Vec<f32>,
    calibration: Option<([f64; 3], usize)>,
    known_tables: Option<&std::sync::Arc<TableSet>>,
    sample_rows: &[usize],
) -> Result<(PassFit, f64, f64)> {
    let cam = &capture.camera;
    let t0 = Instant::now();
    let tables = match known_tables {
        // The same tables for every rectangle of the image (they depend on the pass and the
        // table heights only).
        Some(t) => t.clone(),
        None => crate::tables::cache::table_set(cam, &capture.rig, pass, table_heights, &s.table_settings())
            .ok_or_else(|| {
                LlsError::manifest(
                    manifest_path(capture),
                    "camera",
                    "the view's corners do not see the light's mirror reflection; check the camera pose",
                )
            })?,
    };
    let seconds_tables = t0.elapsed().as_secs_f64();
    trace_time("tables", &t0);

    let t1 = Instant::now();
    let strip = calibration.is_none();
    let extra = (strip, sample_rows);
    let (acc, strip_acc, sample) = accumulate_pass(capture, pass, tile, height_at, s, lin, tick, times, spare, extra)?;
    trace_time("streamed", &t1);

    let t2 = Instant::now();
    let strip_rect = capture.diffuse_strip.region;
    let (sacc, srect) = match &strip_acc {
        Some(sa) => (sa, strip_rect),
        None => (&acc, *tile),
    };
    let (scale, strip_pixels) = match calibration {
        Some(known) => known,
        None => strip_scale(capture, pass, &tables, sacc, &srect, height_at)?,
    };
    drop(strip_acc);
    let seconds_fit = t2.elapsed().as_secs_f64();
    trace_time("calibration", &t2);
    Ok((
        PassFit {
            tables,
            acc,
            scale,
            strip_pixels,
            sample,
        },
        seconds_tables,
        seconds_fit,
    ))
}

/// Registers the pixels of `tile` (and of the calibration strip when the tile does not hold
/// it and `strip`: the scale is not known yet; and of the noise sample's rows `sample_rows` the
/// tile does not hold whole) and streams the pass's frames into their accumulators, each frame
/// from the first row a window of the rectangles reaches in it (`stream_frame_rows`). Returns
/// them, finished; the tile's running fields come from and go back to `spare`.
#[allow(clippy::too_many_arguments)]
fn accumulate_pass(
    capture: &Capture,
    pass: &Pass,
    tile: &PixelRect,
    height_at: &(dyn Fn(usize, usize) -> f64 + Sync),
    s: &FitSettings,
    lin: &Linearizer,
    tick: &(dyn Fn() + Sync),
    times: &mut StreamTimes,
    spare: &mut Vec<f32>,
    (strip, sample_rows): (bool, &[usize]),
) -> Result<Accumulated> {
    let cam = &capture.camera;
    let a = s.tables.near_half_width;
    // Neighbouring pixels cross the light at neighbouring frames: each thread's searches start
    // from its last pixel's.
    thread_local! {
        static HINTS: std::cell::Cell<[usize; 2]> = const { std::cell::Cell::new([0; 2]) };
    }
    let sweep = Sweep::new(pass);
    let timing = |(i, j): (usize, usize)| -> Option<Timing> {
        let point = cam.point_on_plane(i as f64 + 0.5, j as f64 + 0.5, height_at(i, j))?;
        HINTS.with(|h| {
            let mut hints = h.get();
            let g = register_point_near(cam, &capture.rig, &sweep, point, Vec3::y(), &mut hints);
            h.set(hints);
            g.map(|g| Timing::of(&g))
        })
    };
    let clip = lin.clip_linear;
    let n = pass.frame_count();
    let t1 = Instant::now();
    let mut acc = PassAccumulator::new(
        *tile,
        &|p| timing(tile.pixel(p)),
        a,
        s.bins,
        clip,
        n,
        std::mem::take(spare),
    );
    // The calibration strip is accumulated as well when the tile does not hold it (§6.2).
    let strip_rect = capture.diffuse_strip.region;
    let mut strip_acc = (strip && !tile.contains_rect(&strip_rect))
        .then(|| PassAccumulator::new(strip_rect, &|p| timing(strip_rect.pixel(p)), a, 1, clip, n, Vec::new()));
    let mut sample = sample_accumulators(sample_rows, tile, cam.width(), &|r: PixelRect| {
        PassAccumulator::new(r, &|p| timing(r.pixel(p)), a, s.bins, clip, n, Vec::new())
    });
    // Frames no window of the tile or the strip reaches add nothing: they are not decoded; nor
    // are a frame's rows below the last one a window of the tile or the strip reaches.
    // Nor the rows above the first one a window of theirs reaches in that frame (a band that
    // streams the strip and the noise sample's rows decodes the rows near the sweep, not the
    // span from the highest rectangle to the lowest).
    let (rows, first) = rows_to_decode(&acc, strip_acc.iter().chain(sample.iter().flatten()));
    times.setup += t1.elapsed().as_secs_f64();
    let size = (cam.width(), cam.height());
    let bounds = FrameRows {
        first: &|f| first[f].min(rows[f]),
        end: &|f| rows[f],
    };
    stream_frame_rows(pass, size, &capture.response, s.batch, bounds, tick, times, |frames| {
        acc.add_frames(frames, lin);
        for sa in strip_acc.iter_mut().chain(sample.iter_mut().flatten()) {
            sa.add_frames(frames, lin);
        }
    })?;
    *spare = acc.finish();
    for sa in strip_acc.iter_mut().chain(sample.iter_mut().flatten()) {
        sa.finish();
    }
    Ok((acc, strip_acc, sample))
}

/// Per frame, the end and the first of the rows a window of `acc` or of `others` reaches.
fn rows_to_decode<'a>(
    acc: &PassAccumulator,
    others: impl Iterator<Item = &'a PassAccumulator>,
) -> (Vec<usize>, Vec<usize>) {
    let (mut rows, mut first) = (acc.rows_needed(), acc.first_rows_needed());
    for sa in others {
        rows.iter_mut()
            .zip(sa.rows_needed())
            .for_each(|(a, b)| *a = (*a).max(b));
        first
            .iter_mut()
            .zip(sa.first_rows_needed())
            .for_each(|(a, b)| *a = (*a).min(b));
    }
    (rows, first)
}

/// The noise sample's accumulators (`new` of a row's rectangle), one per row of `rows` that
/// `tile` does not hold whole (None for a row it holds).
fn sample_accumulators(
    rows: &[usize],
    tile: &PixelRect,
    w: usize,
    new: &dyn Fn(PixelRect) -> PassAccumulator,
) -> Vec<Option<PassAccumulator>> {
    use super::residual_noise::{row_in, row_rect};
    rows.iter()
        .map(|&j| (!row_in(tile, w, j)).then(|| new(row_rect(w, j))))
        .collect()
}

/// A pass's accumulators: the tile's, the calibration strip's, the noise sample's rows'.
type Accumulated = (PassAccumulator, Option<PassAccumulator>, Vec<Option<PassAccumulator>>);

/// §6.2: the calibration scale k per channel, the median over the strip's usable pixels of
/// their near-diffuse integral over the table's D and the strip's ρ; and how many pixels
/// were usable. `sacc` holds the strip's pixels, over the rectangle `srect`.
fn strip_scale(
    capture: &Capture,
    pass: &Pass,
    tables: &TableSet,
    sacc: &PassAccumulator,
    srect: &PixelRect,
    height_at: &(dyn Fn(usize, usize) -> f64 + Sync),
) -> Result<([f64; 3], usize)> {
    let strip = &capture.diffuse_strip;
    let strip_rect = strip.region;
    let mut per_channel: [Vec<f64>; 3] = Default::default();
    for q in 0..strip_rect.len() {
        let (i, j) = strip_rect.pixel(q);
        let p = (j - srect.y0 as usize) * srect.width as usize + (i - srect.x0 as usize);
        let st = sacc.status(p);
        if !st.surface || st.clipped || st.outside_pass {
            continue;
        }
        let sums = sacc.sums(p);
        let pt = tables.pixel(i as f64 + 0.5, j as f64 + 0.5, height_at(i, j));
        for c in 0..3 {
            per_channel[c].push(sums.near[c] / pt.diffuse.near / strip.rho[c]);
        }
    }
    let strip_pixels = per_channel[0].len();
    if strip_pixels == 0 {
        if let Some(e) = super::coverage::strip_outside_pass(capture, pass, sacc, &strip_rect, srect) {
            return Err(e);
        }
        return Err(LlsError::manifest(
            manifest_path(capture),
            "calibration.diffuse_strip.region_px",
            format!(
                "pass `{}`: no pixel of the calibration region is usable (all clipped, or its window lies outside the pass)",
                pass.name
            ),
        ));
    }
    let mut scale = [0.0; 3];
    for c in 0..3 {
        scale[c] = crate::metrics::median(&mut per_channel[c]);
        if scale[c].is_nan() || scale[c] <= 0.0 {
            return Err(LlsError::manifest(
                manifest_path(capture),
                "calibration.diffuse_strip.region_px",
                format!("the calibration region is dark in channel {c}; is it on the diffuse strip?"),
            ));
        }
    }
    Ok((scale, strip_pixels))
}
