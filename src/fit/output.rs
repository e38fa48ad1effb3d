//! A fit's maps folder: the maps (`maps::io`), the mesh of the displacement (`maps::mesh`) and
//! the report (`maps::report`, `fit.toml`) with the time and memory of the whole fit, writing
//! included.

use super::run::{peak_rss_mb, FitOutput, FitReport};
use crate::Result;
use std::path::Path;

/// Writes `fit` into the folder `dir` and returns its report, completed with the writing's
/// seconds and the process's peak memory and CPU seconds.
pub fn write_fit(dir: &Path, mut fit: FitOutput) -> Result<FitReport> {
    let t_write = std::time::Instant::now();
    // The accumulators' freed blocks go back to the system before the maps take their place.
    #[cfg(feature = "retain")]
    crate::retain::give_back();
    crate::maps::io::write_maps(dir, &fit.maps)?; // the mesh `surface.ply` included
    fit.report.peak_rss_mb = peak_rss_mb();
    if let Some(u) = super::trace::ProcessUsage::now() {
        fit.report.cpu_user_s = Some(u.cpu_user_s);
        fit.report.cpu_system_s = Some(u.cpu_system_s);
        fit.report.minor_page_faults = Some(u.minor_page_faults);
    }
    fit.report.write_s = t_write.elapsed().as_secs_f64();
    super::trace::trace_time("maps written", &t_write);
    crate::maps::report::write(dir, &fit.report)?;
    Ok(fit.report)
}
