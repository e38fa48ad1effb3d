//! A rectangle's outputs put together (`fit::run`): each model's maps of the tile
//! (`tile_maps`), its report (`fit_report`, `fit.toml`) and the α before the refit, from the
//! per-pixel maps and what every model shares ([`Outputs`]).

use super::pixel::PixelMaps;
use super::run::{peak_rss_mb, FitOutput, FitReport, FitSettings};
use super::stream::StreamTimes;
use crate::capture::{Capture, PixelRect};
use crate::maps::{mask, Maps};

/// What every model's output of one rectangle shares: the capture, the passes, the rectangle,
/// the calibration, whether the laser gave normals, and the displacement and translucency maps.
pub(super) struct Outputs<'a> {
    pub capture: &'a Capture,
    pub pass_ids: &'a [usize],
    pub tile: PixelRect,
    pub calibration: ([f64; 3], usize),
    pub laser_normals: bool,
    pub maps: (Option<Vec<f32>>, Option<Vec<[f32; 3]>>),
}

impl Outputs<'_> {
    /// The outputs of the further models of a comparison (`fit::models`), in order: each with
    /// its own tables' and per-pixel stage's seconds, the rest of `(seconds, times)`.
    pub(super) fn others(
        &mut self,
        estimates: Vec<super::models::ModelEstimate>,
        (seconds, times): (&Seconds, &StreamTimes),
    ) -> Vec<FitOutput> {
        (estimates.into_iter())
            .map(|e| {
                let own = Seconds {
                    tables: e.tables_s,
                    fit: e.fit_s,
                    ..*seconds
                };
                let pixel = (e.out, e.extras);
                self.one(&e.settings, pixel, e.two_pass_normals, (&own, times), false)
            })
            .collect()
    }

    /// One model's output (fitted with `s`): its maps, report and α before the refit. The last
    /// takes the displacement and translucency maps, the others copy them.
    pub(super) fn one(
        &mut self,
        s: &FitSettings,
        (mut out, extras): (PixelMaps, super::refine_pass::RefinedExtras),
        two_pass_normals: bool,
        seconds: (&Seconds, &StreamTimes),
        last: bool,
    ) -> FitOutput {
        let kind = normals_kind(two_pass_normals, self.laser_normals);
        let report = fit_report(self.capture, s, self.pass_ids, self.calibration, &out, kind, seconds);
        let alpha_before_refit = std::mem::take(&mut out.alpha_before_refit);
        let (displacement, translucency) = match last {
            true => (self.maps.0.take(), self.maps.1.take()),
            false => self.maps.clone(),
        };
        FitOutput {
            maps: tile_maps(self.capture, s, &self.tile, out, displacement, translucency, extras),
            report,
            alpha_before_refit,
        }
    }
}

/// The maps of `tile` from its per-pixel maps and the optional ones (the uncertainties too).
fn tile_maps(
    capture: &Capture,
    s: &FitSettings,
    tile: &PixelRect,
    out: PixelMaps,
    displacement_mm: Option<Vec<f32>>,
    translucency: Option<Vec<[f32; 3]>>,
    (uncertainty, second_lobe): super::refine_pass::RefinedExtras,
) -> Maps {
    let cam = &capture.camera;
    Maps {
        material: out.material,
        residual: out.residual,
        mask: out.flags,
        displacement_mm,
        normal: out.normals,
        translucency,
        camera: if s.tile.is_some() {
            cam.cropped(tile)
        } else {
            cam.clone()
        },
        source: capture.root.display().to_string(),
        tile: s.tile.map(|t| crate::maps::Tile {
            rect: t,
            full_width: cam.width() as u32,
            full_height: cam.height() as u32,
        }),
        model: s.model,
        uncertainty,
        second_lobe,
        rectified: None,
    }
}

/// Wall-clock seconds of the fit's stages that are not the streaming's ([`StreamTimes`]).
#[derive(Clone, Copy, Default)]
pub(super) struct Seconds {
    pub laser: f64,
    pub tables: f64,
    pub fit: f64,
}

/// How the fit's normals were found: from §7.2's two passes, from the laser, both, or none.
pub(super) fn normals_kind(two_pass: bool, laser: bool) -> &'static str {
    match (two_pass, laser) {
        (true, true) => "two-pass specular blended with laser",
        (true, false) => "two-pass specular",
        (false, true) => "laser displacement",
        (false, false) => "none (flat)",
    }
}

/// The report of a fit: `calibration` the first pass's (scale, strip pixels).
fn fit_report(
    capture: &Capture,
    s: &FitSettings,
    pass_ids: &[usize],
    (scale, strip_pixels): ([f64; 3], usize),
    out: &PixelMaps,
    normals_kind: &str,
    (seconds, times): (&Seconds, &StreamTimes),
) -> FitReport {
    FitReport {
        passes: pass_ids.iter().map(|&p| capture.passes[p].name.clone()).collect(),
        frames: pass_ids.iter().map(|&p| capture.passes[p].frame_count()).collect(),
        scale,
        strip_pixels,
        valid_pixels: out.flags.iter().filter(|&&m| mask::is_valid(m)).count(),
        total_pixels: out.flags.len(),
        tile: s.tile.map(|t| [t.x0, t.y0, t.width, t.height]),
        mask_counts: mask::counts(&out.flags),
        laser: capture.laser.is_some(),
        normals: normals_kind.to_string(),
        refit_iterations: if out.normals.is_some() { s.refit_iterations } else { 0 },
        laser_s: seconds.laser,
        tables_s: seconds.tables,
        setup_s: times.setup,
        decode_s: times.decode,
        accumulate_s: times.consume,
        fit_s: seconds.fit,
        write_s: 0.0,
        frames_decoded: times.frames,
        frame_rows_decoded: times.rows,
        peak_rss_mb: peak_rss_mb(),
        cpu_user_s: None,
        cpu_system_s: None,
        minor_page_faults: None,
        memory: None,
    }
}
