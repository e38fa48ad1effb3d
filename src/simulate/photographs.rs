//! A capture as a rig leaves it (paper §3, §4): the frames, the calibration photographs and the
//! rig's physical constants, and nothing derived from them. [`write_photographs_only`] adds to a
//! simulated capture a photograph of the checkerboard lying flat on the light box (through the
//! scan's own camera: same size, focus blur and noise) and an exposure bracket, both through the
//! camera's non-linear response, and removes from its manifest the `[camera]` table and the
//! light positions, listing the photographs under `[photographs]` instead; `lls calibrate all`
//! derives the rest. The true camera and curve stay in the ground-truth folder.

use super::bracket::{BracketSettings, FilmicCurve};
use super::calibration::write_bracket;
use super::checkerboard::{write_gray_png, BoardPose, CheckerboardSettings};
use super::SimSettings;
use crate::calibrate::BoardSpec;
use crate::capture::manifest::RawPhotographs;
use crate::{LlsError, Result};
use std::path::Path;

/// The calibration photographs of a photographs-only capture.
#[derive(Clone, Debug)]
pub struct PhotographSettings {
    /// The board: small enough to lie wholly in the scan's view (10° at 600 mm sees ≈ 105 mm).
    pub board: BoardSpec,
    /// The camera's response: frames, board and bracket are encoded through it to 8 bits.
    pub curve: FilmicCurve,
    /// Focus blur of the board photograph (σ, pixels).
    pub blur_px: f64,
    /// The board photograph's photon-like noise, a fraction of the linear value.
    pub noise_rel: f64,
}

impl Default for PhotographSettings {
    fn default() -> Self {
        Self {
            board: BoardSpec {
                inner_cols: 7,
                inner_rows: 5,
                square_mm: 10.0,
            },
            curve: FilmicCurve::default(),
            blur_px: 0.6,
            noise_rel: 0.01,
        }
    }
}

/// The scan's frames must go through the same response: `s` with 8-bit frames encoded by the
/// filmic curve.
pub fn frame_settings(s: &SimSettings, p: &PhotographSettings) -> SimSettings {
    SimSettings {
        format: crate::capture::frames::FrameFormat::Png8,
        response: p.curve.table(4096),
        ..s.clone()
    }
}

/// Writes `calibration/checkerboard.png` and `calibration/bracket/` into the simulated capture at
/// `scan_dir` (rendered with `s`, the settings of [`frame_settings`]) and rewrites its manifest
/// as a rig would hand it over.
pub fn write_photographs_only(scan_dir: &Path, s: &SimSettings, p: &PhotographSettings) -> Result<()> {
    let cam = s.camera();
    let board = CheckerboardSettings {
        camera: cam.clone(),
        board: p.board,
        pose: BoardPose::flat(),
        blur_px: p.blur_px,
        noise_rel: p.noise_rel,
        response: p.curve.table(4096),
        seed: s.seed,
        ..Default::default()
    };
    let dir = scan_dir.join("calibration");
    std::fs::create_dir_all(&dir).map_err(|e| LlsError::io(&dir, e))?;
    write_gray_png(
        &dir.join("checkerboard.png"),
        cam.width(),
        cam.height(),
        &board.render()?,
    )?;
    let bracket = BracketSettings {
        curve: p.curve,
        seed: s.seed,
        ..Default::default()
    };
    write_bracket(&dir.join("bracket"), &bracket)?;

    let file = scan_dir.join(crate::capture::MANIFEST_NAME);
    let text = std::fs::read_to_string(&file).map_err(|e| LlsError::io(&file, e))?;
    let mut root: toml::Table = toml::from_str(&text).map_err(|e| LlsError::ManifestSyntax {
        file: file.clone(),
        message: e.to_string(),
    })?;
    root.remove("camera");
    for pass in root
        .get_mut("pass")
        .and_then(|v| v.as_array_mut())
        .into_iter()
        .flatten()
    {
        if let Some(t) = pass.as_table_mut() {
            for f in ["light_positions_mm", "light_start_mm", "light_step_mm"] {
                t.remove(f);
            }
        }
    }
    let photos = RawPhotographs {
        checkerboard: vec!["calibration/checkerboard.png".into()],
        inner_corners: [p.board.inner_cols, p.board.inner_rows],
        square_mm: p.board.square_mm,
        bracket: Some(
            (0..bracket.times_s.len())
                .map(|k| format!("calibration/bracket/frame_{k:02}.png"))
                .collect(),
        ),
        bracket_times: None,
    };
    let value = toml::Value::try_from(photos).map_err(|e| LlsError::setting("manifest", e.to_string()))?;
    root.insert("photographs".into(), value);
    let body = toml::to_string(&root).map_err(|e| LlsError::setting("manifest", e.to_string()))?;
    let header = "# lls capture as the rig leaves it: frames, calibration photographs and physical constants\n\
                  # (run `lls calibrate all` on this folder, then `lls fit`)\n";
    crate::atomic::write_file(&file, (header.to_string() + &body).as_bytes())
}
