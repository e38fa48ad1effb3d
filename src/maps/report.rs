//! The fit's report that travels with its maps: `fit.toml` (what was fitted, the calibration
//! scale of §6.2, pixel counts, stage times, memory). Written by `lls fit` and `lls merge`, read
//! by `lls trace` (the scale) and `lls bench` (the times); this file is the format's one owner.

use crate::{LlsError, Result};
use std::collections::BTreeMap;
use std::path::Path;

/// The report's file name inside a maps folder.
pub const FILE: &str = "fit.toml";

/// What happened during a fit, for the user and `fit.toml`.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FitReport {
    /// Names of the passes fitted.
    pub passes: Vec<String>,
    /// Frames per pass.
    pub frames: Vec<usize>,
    /// Calibration scale k per channel of the first pass: camera linear units per unit of the
    /// table's D (§6.2).
    pub scale: [f64; 3],
    /// Pixels of the diffuse calibration strip the scale is the median of.
    pub strip_pixels: usize,
    /// Pixels with a valid fit.
    pub valid_pixels: usize,
    /// Pixels fitted (the tile's, or the image's).
    pub total_pixels: usize,
    /// The rectangle fitted `[x0, y0, width, height]` when a tile.
    pub tile: Option<[u32; 4]>,
    /// Pixels with each mask bit set.
    pub mask_counts: BTreeMap<String, usize>,
    /// Whether the laser's displacement was fitted (§7.1).
    pub laser: bool,
    /// Where the normals came from (§7.2).
    pub normals: String,
    /// Refit iterations with the recovered normals (§7.3).
    pub refit_iterations: usize,
    /// Wall-clock seconds per stage: the laser's look at the first pass, tables, decoding the
    /// frames, accumulating them, per-pixel estimates (normals, refit, residual included).
    #[serde(rename = "seconds_laser")]
    pub laser_s: f64,
    /// Seconds rendering the reflectance tables.
    #[serde(rename = "seconds_tables")]
    pub tables_s: f64,
    /// Registration of every pixel and the accumulators' set-up.
    #[serde(rename = "seconds_setup")]
    pub setup_s: f64,
    /// Waiting for decoded frames (the decoders run ahead, also while frames are accumulated).
    #[serde(rename = "seconds_decode")]
    pub decode_s: f64,
    /// Accumulating the frames (with the decoders working alongside).
    #[serde(rename = "seconds_accumulate")]
    pub accumulate_s: f64,
    /// The per-pixel estimates.
    #[serde(rename = "seconds_fit")]
    pub fit_s: f64,
    /// Writing the maps folder.
    #[serde(rename = "seconds_write")]
    pub write_s: f64,
    /// Frames decoded in all (each pass once, plus the laser's look).
    pub frames_decoded: usize,
    /// Rows of those frames decoded (a frame is decoded only as far down as a window needs it,
    /// where its format allows).
    pub frame_rows_decoded: usize,
    /// Peak resident memory of the process, MB (None where the OS does not say).
    pub peak_rss_mb: Option<f64>,
    /// CPU seconds of the whole process (user, system) and its minor page faults, maps written
    /// included (None where the OS does not say). On a virtual machine whose host backs memory
    /// lazily, the system seconds are mostly first touches of fresh memory (`docs/scale.md`).
    #[serde(rename = "cpu_seconds_user")]
    pub cpu_user_s: Option<f64>,
    /// See [`FitReport::cpu_user_s`].
    #[serde(rename = "cpu_seconds_system")]
    pub cpu_system_s: Option<f64>,
    /// See [`FitReport::cpu_user_s`].
    pub minor_page_faults: Option<u64>,
    /// The memory plan and the rows decoded against a whole decode (`lls fit`; None in
    /// reports written before it, and merged ones).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub memory: Option<MemoryReport>,
}

/// A fit's memory plan (`fit::budget`) and what it decoded, in `fit.toml`.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MemoryReport {
    /// The budget, MB.
    pub budget_mb: f64,
    /// How the budget was set (`--max-memory`, or the share of the machine's memory).
    pub budget_source: String,
    /// The planned peak, MB.
    pub planned_peak_mb: f64,
    /// Horizontal bands fitted in turn (1: the whole rectangle at once).
    pub bands: usize,
    /// Rows per band.
    pub band_rows: usize,
    /// The frames' file format (their extension).
    pub frame_format: String,
    /// How their rows were read: `band` (only a band's rows: TIFF strips, JPEG restart
    /// intervals), `from the top` (down to a band's last row), `whole`.
    pub row_access: String,
    /// Rows of one whole decode of the capture (every frame read, whole, once), against which
    /// `frame_rows_decoded` is the decode work done.
    pub rows_whole_decode: usize,
}

/// Writes `report` as `fit.toml` into the maps folder `dir`.
pub fn write(dir: &Path, report: &FitReport) -> Result<()> {
    let text = toml::to_string(report).map_err(|e| LlsError::setting("report", e.to_string()))?;
    crate::atomic::write_file(&dir.join(FILE), text.as_bytes())
}

/// Reads the `fit.toml` of the maps folder `dir`.
pub fn read(dir: &Path) -> Result<FitReport> {
    let path = dir.join(FILE);
    let text = std::fs::read_to_string(&path).map_err(|e| LlsError::io(&path, e))?;
    toml::from_str(&text).map_err(|e| LlsError::Maps {
        file: path.clone(),
        problem: format!("not a fit report lls wrote: {}", e.message()),
    })
}

impl FitReport {
    /// Adds `other`'s stage times (laser, tables, set-up, decoding, accumulating, the per-pixel
    /// fit) and its frames and rows decoded to these: the report of two parts of one fit.
    pub fn add_stage_times(&mut self, other: &FitReport) {
        self.laser_s += other.laser_s;
        self.tables_s += other.tables_s;
        self.setup_s += other.setup_s;
        self.decode_s += other.decode_s;
        self.accumulate_s += other.accumulate_s;
        self.fit_s += other.fit_s;
        self.frames_decoded += other.frames_decoded;
        self.frame_rows_decoded += other.frame_rows_decoded;
    }

    /// The report of maps merged from tiles (`lls merge`): counts and times summed over the
    /// tiles, the peak memory their largest; the tiles must come from one fit of one capture
    /// (the same passes, frames and calibration scale); the error names the tile that is not.
    pub fn merged(tiles: &[(std::path::PathBuf, FitReport)]) -> Result<FitReport> {
        let Some((_, first)) = tiles.first() else {
            return Err(LlsError::setting("tiles", "no tile to merge"));
        };
        // Sums start at zero (an unknown figure of any tile leaves the sum unknown).
        let mut m = FitReport {
            tile: None,
            valid_pixels: 0,
            total_pixels: 0,
            mask_counts: BTreeMap::new(),
            laser_s: 0.0,
            tables_s: 0.0,
            setup_s: 0.0,
            decode_s: 0.0,
            accumulate_s: 0.0,
            fit_s: 0.0,
            write_s: 0.0,
            frames_decoded: 0,
            frame_rows_decoded: 0,
            peak_rss_mb: Some(0.0),
            cpu_user_s: Some(0.0),
            cpu_system_s: Some(0.0),
            minor_page_faults: Some(0),
            memory: None,
            ..first.clone()
        };
        for (path, t) in tiles {
            if t.passes != first.passes || t.frames != first.frames || t.scale != first.scale {
                return Err(LlsError::Maps {
                    file: path.join(FILE),
                    problem: format!(
                        "fitted from other passes or with another calibration scale than {} (passes {:?}, scale {:?} against {:?}, {:?}): tiles must come from one capture and one fit",
                        tiles[0].0.join(FILE).display(),
                        t.passes,
                        t.scale,
                        first.passes,
                        first.scale
                    ),
                });
            }
            m.valid_pixels += t.valid_pixels;
            m.total_pixels += t.total_pixels;
            for (k, n) in &t.mask_counts {
                *m.mask_counts.entry(k.clone()).or_default() += n;
            }
            m.add_stage_times(t);
            m.write_s += t.write_s;
            m.peak_rss_mb = max_option(m.peak_rss_mb, t.peak_rss_mb);
            m.cpu_user_s = sum_option(m.cpu_user_s, t.cpu_user_s);
            m.cpu_system_s = sum_option(m.cpu_system_s, t.cpu_system_s);
            m.minor_page_faults = m.minor_page_faults.zip(t.minor_page_faults).map(|(a, b)| a + b);
        }
        Ok(m)
    }
}

fn max_option(a: Option<f64>, b: Option<f64>) -> Option<f64> {
    a.zip(b).map(|(a, b)| a.max(b))
}

fn sum_option(a: Option<f64>, b: Option<f64>) -> Option<f64> {
    a.zip(b).map(|(a, b)| a + b)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tile_report(valid: usize, total: usize, clipped: usize, cpu_s: Option<f64>) -> FitReport {
        FitReport {
            passes: vec!["beta+15".into(), "beta-15".into()],
            frames: vec![40, 40],
            scale: [8.25, 8.5, 8.0],
            strip_pixels: 620,
            valid_pixels: valid,
            total_pixels: total,
            tile: Some([0, 0, 4, 4]),
            mask_counts: BTreeMap::from([("clipped".to_string(), clipped)]),
            laser: false,
            normals: "two-pass specular".into(),
            refit_iterations: 1,
            laser_s: 0.0,
            tables_s: 1.0,
            setup_s: 0.5,
            decode_s: 0.25,
            accumulate_s: 2.0,
            fit_s: 3.0,
            write_s: 0.5,
            frames_decoded: 80,
            frame_rows_decoded: 800,
            peak_rss_mb: Some(100.0),
            cpu_user_s: cpu_s,
            cpu_system_s: Some(1.0),
            minor_page_faults: Some(10),
            memory: None,
        }
    }

    #[test]
    fn reports_round_trip_and_merge_by_summing() {
        let dir = tempfile::tempdir().unwrap();
        let a = tile_report(10, 16, 2, Some(4.0));
        write(dir.path(), &a).unwrap();
        assert_eq!(read(dir.path()).unwrap(), a);
        let b = FitReport {
            peak_rss_mb: Some(150.0),
            ..tile_report(5, 8, 1, Some(2.0))
        };
        let m = FitReport::merged(&[("a".into(), a.clone()), ("b".into(), b)]).unwrap();
        assert_eq!((m.valid_pixels, m.total_pixels, m.tile), (15, 24, None));
        assert_eq!(m.mask_counts["clipped"], 3);
        assert_eq!((m.fit_s, m.frames_decoded, m.peak_rss_mb), (6.0, 160, Some(150.0)));
        assert_eq!((m.cpu_user_s, m.minor_page_faults), (Some(6.0), Some(20)));
        // An unknown figure in one tile leaves the sum unknown.
        let c = tile_report(5, 8, 1, None);
        let m = FitReport::merged(&[("a".into(), a.clone()), ("c".into(), c)]).unwrap();
        assert_eq!(m.cpu_user_s, None);
        // Tiles of another fit are refused, naming the tile.
        let other = FitReport {
            scale: [1.0, 1.0, 1.0],
            ..a.clone()
        };
        let e = FitReport::merged(&[("a".into(), a), ("other".into(), other)]).unwrap_err();
        assert!(e.to_string().contains("other"), "{e}");
    }

    #[test]
    fn a_file_that_is_not_a_report_is_named() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join(FILE), "scale = 3").unwrap();
        let e = read(dir.path()).unwrap_err().to_string();
        assert!(e.contains("fit.toml") && e.contains("not a fit report"), "{e}");
        let e = read(&dir.path().join("none")).unwrap_err().to_string();
        assert!(e.contains("fit.toml"), "{e}");
    }
}
