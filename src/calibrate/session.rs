//! From photographs to a capture in one step (paper §3, §4): `lls calibrate all scan/` reads the
//! manifest's `[photographs]` and derives, in order, the camera from the checkerboard (§4.1,
//! [`calibrate_camera`](super::calibrate_camera)), the response curve from the exposure bracket
//! (Debevec & Malik 1997, [`response`](super::response)), and every pass's light positions from
//! the laser (§4.2, [`light`](super::light)), which needs the first two. The results go into the
//! manifest, which then holds everything `lls fit` needs.
//!
//! The steps work on a copy of the manifest beside it that replaces it only when all succeeded,
//! so a failure leaves the capture as it was. Existing results (a `[camera]` calibration, light
//! positions, the curve file `response.txt`) are replaced only with `force`.

use super::light::{calibrate_light, LightMotion, LightSettings};
use super::response::{bracket_times, read_bracket, recover_response, ResponseSettings};
use super::{calibrate_camera, detect_board, BoardSpec, CalibrationSettings, CameraCalibration};
use crate::capture::manifest::RawPhotographs;
use crate::{LlsError, Result};
use std::path::{Path, PathBuf};

/// Name of the recovered curve file, in the capture's folder.
pub const RESPONSE_FILE: &str = "response.txt";

/// What `calibrate all` found.
pub struct SessionReport {
    /// The camera from the checkerboard photographs (§4.1).
    pub camera: CameraCalibration,
    /// The recovered curve and its file, when the manifest lists a bracket.
    pub response: Option<(super::response::RecoveredResponse, PathBuf)>,
    /// Every pass's light motion from its laser (§4.2), in the manifest's order.
    pub light: Vec<LightMotion>,
}

impl SessionReport {
    /// A human summary: the camera's, the response's and every pass's, one after the other.
    pub fn summary(&self) -> String {
        let mut s = self.camera.summary();
        if let Some((r, file)) = &self.response {
            s += &format!(
                "\nResponse curve from the bracket ({} sample pixels, weighted RMS {:.4} in ln units): {}.",
                r.sample_pixels,
                r.rms_ln,
                file.display()
            );
        }
        for m in &self.light {
            s += "\n";
            s += &m.summary();
        }
        s
    }
}

/// The board photographs' camera: corners detected in each, then the joint fit.
pub fn calibrate_photos(photos: &[PathBuf], board: &BoardSpec) -> Result<CameraCalibration> {
    let grays = super::photos::read_board_photos(photos, "photographs.checkerboard")?;
    let mut views = Vec::new();
    for (p, g) in photos.iter().zip(&grays) {
        views.push((p.clone(), detect_board(g, board, p)?));
    }
    let (w, h) = grays[0].dimensions();
    let settings = CalibrationSettings {
        board: *board,
        fix_principal_point: None,
        estimate_distortion: None,
        tangential: false,
    };
    calibrate_camera(&views, w, h, &settings)
}

fn read_photographs(file: &Path) -> Result<RawPhotographs> {
    let text = std::fs::read_to_string(file).map_err(|e| LlsError::io(file, e))?;
    let root: toml::Table = toml::from_str(&text).map_err(|e| LlsError::ManifestSyntax {
        file: file.to_path_buf(),
        message: e.to_string(),
    })?;
    let table = root.get("photographs").cloned().ok_or_else(|| {
        LlsError::manifest(
            file,
            "photographs",
            "missing: list the checkerboard photographs (and a bracket) to calibrate from",
        )
    })?;
    let p: RawPhotographs = table
        .try_into()
        .map_err(|e| LlsError::manifest(file, "photographs", e.to_string()))?;
    let [cols, rows] = p.inner_corners;
    if !(2..=100).contains(&cols) || !(2..=100).contains(&rows) {
        return Err(LlsError::manifest(
            file,
            "photographs.inner_corners",
            format!("expected 2 to 100 inner corners per side, found {cols}×{rows}"),
        ));
    }
    if !(p.square_mm > 0.1 && p.square_mm < 1000.0) {
        return Err(LlsError::manifest(
            file,
            "photographs.square_mm",
            format!("expected 0.1 to 1000 mm, found {}", p.square_mm),
        ));
    }
    if p.checkerboard.is_empty() {
        return Err(LlsError::manifest(
            file,
            "photographs.checkerboard",
            "no photographs listed",
        ));
    }
    p.check_paths(file)?;
    Ok(p)
}

/// Runs camera → response → light on the capture at `scan` (a folder or its manifest file).
pub fn calibrate_all(scan: &Path, force: bool, progress: &(dyn Fn(u64) + Sync)) -> Result<SessionReport> {
    let file = if scan.is_dir() {
        scan.join(crate::capture::MANIFEST_NAME)
    } else {
        scan.to_path_buf()
    };
    let dir = file.parent().unwrap_or(Path::new(".")).to_path_buf();
    let photos = read_photographs(&file)?;
    let curve = dir.join(RESPONSE_FILE);
    if photos.bracket.is_some() && curve.exists() && !force {
        return Err(LlsError::Calibration {
            file: curve,
            problem: "already exists; use --force to replace it".into(),
        });
    }
    let curve_existed = curve.exists();
    let work = dir.join(format!(".{}.calibrating", crate::capture::MANIFEST_NAME));
    std::fs::copy(&file, &work).map_err(|e| LlsError::io(&work, e))?;
    let result = run_steps(&work, &dir, &photos, &curve, force, progress);
    match result {
        Ok(report) => {
            std::fs::rename(&work, &file).map_err(|e| LlsError::io(&file, e))?;
            Ok(report)
        }
        Err(e) => {
            let _ = std::fs::remove_file(&work);
            if !curve_existed {
                let _ = std::fs::remove_file(&curve);
            }
            Err(e)
        }
    }
}

fn run_steps(
    work: &Path,
    dir: &Path,
    photos: &RawPhotographs,
    curve: &Path,
    force: bool,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<SessionReport> {
    let board = BoardSpec {
        inner_cols: photos.inner_corners[0],
        inner_rows: photos.inner_corners[1],
        square_mm: photos.square_mm,
    };
    let paths = |list: &[String]| -> Vec<PathBuf> { list.iter().map(|p| dir.join(p)).collect() };
    let camera = calibrate_photos(&paths(&photos.checkerboard), &board)?;
    super::manifest::write_camera_into_manifest(work, &camera.camera, force)?;
    let response = match &photos.bracket {
        Some(list) => {
            let bracket = paths(list);
            let (times, source) = bracket_times(&bracket, photos.bracket_times.as_deref())?;
            let r = recover_response(&read_bracket(&bracket, &times)?, &ResponseSettings::default())?;
            let note = format!(
                "from {} photographs (times: {source}), {} sample pixels",
                bracket.len(),
                r.sample_pixels
            );
            crate::atomic::write_file(curve, r.curve_file_text(&note).as_bytes())?;
            super::manifest::write_response_into_manifest(work, curve, true)?;
            Some((r, curve.to_path_buf()))
        }
        None => None,
    };
    let capture = super::manifest::load_capture_for_light(work)?;
    let mut light = Vec::new();
    for pass in 0..capture.passes.len() {
        let settings = LightSettings {
            pass,
            ..Default::default()
        };
        let m = calibrate_light(&capture, &settings, progress)?;
        super::manifest::write_light_into_manifest(work, pass, &m, force)?;
        light.push(m);
    }
    Ok(SessionReport {
        camera,
        response,
        light,
    })
}
