//! A fit's maps folder: the maps (`maps::io`), the mesh of the displacement (`maps::mesh`) and
//! the report (`maps::report`, `fit.toml`) with the time and memory of the whole fit, writing
//! included.

use super::budget::MemoryPlan;
use super::run::{peak_rss_mb, FitOutput, FitReport, FitSettings};
use crate::capture::{Capture, PixelRect};
use crate::Result;
use std::path::Path;

/// Fits `capture` under `plan` and writes the maps folder `dir` (`lls fit`): in bands, each
/// band's maps written as it is fitted (`maps::io::MapsWriter`), so that no map of the whole
/// image is held; one band, as [`write_fit`]. Returns the report written.
pub fn fit_and_write(
    dir: &Path,
    capture: &Capture,
    s: &FitSettings,
    plan: &MemoryPlan,
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Result<FitReport> {
    if plan.bands <= 1 {
        return write_fit(dir, super::bands::fit_in_bands(capture, s, plan, progress)?);
    }
    let cam = &capture.camera;
    let region = s.tile.unwrap_or(PixelRect::full(cam.width(), cam.height()));
    let mut writer: Option<crate::maps::io::MapsWriter> = None;
    let mut write_s = 0.0;
    let mut report = super::bands::fit_bands(capture, s, plan, progress, &mut |_, part| {
        let t = std::time::Instant::now();
        // The band's state, freed and kept for reuse, is not resident while its maps are
        // written (the writer's rows are small blocks, from fresh pages), as in `write_fit`.
        #[cfg(feature = "retain")]
        crate::retain::give_back();
        let w = match &mut writer {
            Some(w) => w,
            None => writer.insert(crate::maps::io::MapsWriter::create(
                dir,
                super::bands::region_maps(capture, &part.maps, &region, s, false),
            )?),
        };
        w.write_band(&part.maps)?;
        write_s += t.elapsed().as_secs_f64();
        Ok(())
    })?;
    let t = std::time::Instant::now();
    writer.expect("at least one band").finish()?;
    finish_report(&mut report, write_s + t.elapsed().as_secs_f64());
    super::trace::trace_time("maps written", &t);
    crate::maps::report::write(dir, &report)?;
    Ok(report)
}

/// Writes `fit` into the folder `dir` and returns its report, completed with the writing's
/// seconds and the process's peak memory and CPU seconds.
pub fn write_fit(dir: &Path, mut fit: FitOutput) -> Result<FitReport> {
    let t_write = std::time::Instant::now();
    // The accumulators' freed blocks go back to the system before the maps take their place.
    #[cfg(feature = "retain")]
    crate::retain::give_back();
    crate::maps::io::write_maps(dir, &fit.maps)?; // the mesh `surface.ply` included
    finish_report(&mut fit.report, t_write.elapsed().as_secs_f64());
    super::trace::trace_time("maps written", &t_write);
    crate::maps::report::write(dir, &fit.report)?;
    Ok(fit.report)
}

/// Completes `r` with the writing's seconds and the process's peak memory and CPU seconds.
pub(super) fn finish_report(r: &mut FitReport, write_s: f64) {
    r.peak_rss_mb = peak_rss_mb();
    if let Some(u) = super::trace::ProcessUsage::now() {
        r.cpu_user_s = Some(u.cpu_user_s);
        r.cpu_system_s = Some(u.cpu_system_s);
        r.minor_page_faults = Some(u.minor_page_faults);
    }
    r.write_s = write_s;
}
