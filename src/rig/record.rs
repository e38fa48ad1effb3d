//! What has been photographed: the capture's own `capture.toml`, as the rig writes it — the
//! light constants, the diffuse strip, `[photographs]` (§4.1's checkerboard views, the bracket),
//! each pass's `frames` list as far as it goes, `[laser]`, and `[translucency]` (§8) once both
//! its photographs exist. It is rewritten atomically after every photograph, so the folder is a
//! valid capture (docs/capture-format.md, "Calibration photographs") at every moment; `lls
//! calibrate all` then adds `[camera]` and the light positions. It is also the only record of
//! progress: `--resume` continues at the first [`Step`] it does not list.
//!
//! A plan with two or three pass exposures (issue 20 §2) records each pass as a bracketed pass:
//! `frames = [[…], …]`, one list per exposure, and `exposure_times` relative to the first (so the
//! merged frames are in the first exposure's units, as `lls simulate --exposures` writes them).
//! A frame position enters the record only once its whole bracket is taken, so every exposure's
//! list has one file per recorded position, as the manifest requires.

use super::plan::{format_time, RigPlan, Step};
use crate::capture::manifest::{
    RawCalibration, RawLaser, RawLight, RawPass, RawPhotographs, RawStrip, RawTranslucency, FORMAT_VERSION,
};
use crate::capture::MANIFEST_NAME;
use crate::{LlsError, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// `capture.toml` before calibration (no `[camera]`; kept if `lls calibrate all` added it).
#[derive(Debug, Serialize, Deserialize)]
pub struct Record {
    /// The manifest's `format` (`lls-capture`).
    pub format: String,
    /// The manifest's format version.
    pub version: u32,
    /// `[camera]`, as `lls calibrate all` wrote it (kept as it is).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub camera: Option<toml::Value>,
    /// `[light]`: the tube and laser.
    pub light: RawLight,
    /// The passes recorded so far, with their frame lists.
    #[serde(rename = "pass", default)]
    pub passes: Vec<RawPass>,
    /// `[calibration]`: the diffuse strip of §6.2.
    pub calibration: RawCalibration,
    /// `[laser]` (§7.1), when the plan has a laser.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub laser: Option<RawLaser>,
    /// `[translucency]`: the §8 photographs, once taken.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub translucency: Option<RawTranslucency>,
    /// `[photographs]`: the board views and the bracket taken so far.
    pub photographs: RawPhotographs,
}

impl Record {
    /// The empty record of a new capture.
    pub fn new(plan: &RigPlan) -> Self {
        let l = plan.light;
        Self {
            format: "lls-capture".into(),
            version: FORMAT_VERSION,
            camera: None,
            light: RawLight {
                tube_diameter_mm: l.tube_diameter_mm,
                tube_length_mm: l.tube_length_mm,
                height_mm: l.height_mm,
                laser_offset_mm: l.laser_offset_mm,
            },
            passes: Vec::new(),
            calibration: RawCalibration {
                diffuse_strip: RawStrip {
                    region_px: plan.strip_px,
                    rho: plan.strip_rho,
                },
            },
            laser: Some(RawLaser {
                channel: plan.laser_channel.clone(),
                max_relief_mm: Some(plan.max_relief_mm),
            }),
            translucency: None,
            photographs: RawPhotographs {
                checkerboard: Vec::new(),
                inner_corners: plan.inner_corners,
                square_mm: plan.square_mm,
                bracket: None,
                bracket_times: None,
            },
        }
    }

    /// Reads `dir/capture.toml`.
    pub fn load(dir: &Path) -> Result<Self> {
        Self::load_from(&dir.join(MANIFEST_NAME))
    }

    /// Reads the record from the manifest file `file`.
    pub fn load_from(file: &Path) -> Result<Self> {
        let file = file.to_path_buf();
        let text = std::fs::read_to_string(&file).map_err(|e| LlsError::io(&file, e))?;
        toml::from_str(&text).map_err(|e| LlsError::ManifestSyntax {
            file,
            message: e.to_string(),
        })
    }

    /// Writes `dir/capture.toml` atomically.
    pub fn save(&self, dir: &Path) -> Result<()> {
        self.save_as(&dir.join(MANIFEST_NAME))
    }

    /// Writes the record to the manifest file `file` atomically.
    pub fn save_as(&self, file: &Path) -> Result<()> {
        let text = toml::to_string(self).map_err(|e| LlsError::setting("manifest", e.to_string()))?;
        let header = "# lls capture written by `lls capture run` after every photograph\n\
                      # (run `lls calibrate all` on this folder, then `lls fit`)\n";
        crate::atomic::write_file(file, (header.to_string() + &text).as_bytes())
    }

    /// Whether `step` is recorded as taken.
    pub fn has(&self, plan: &RigPlan, step: Step) -> bool {
        match step {
            Step::Checkerboard(v) => v < self.photographs.checkerboard.len(),
            Step::Bracket(k) => self.photographs.bracket.as_ref().is_some_and(|b| k < b.len()),
            Step::Frame { pass, frame } => self
                .passes
                .iter()
                .find(|p| p.name == plan.pass_name(pass))
                .and_then(|p| pass_files(p).into_iter().next())
                .is_some_and(|f| frame < f.len()),
            Step::Backlit | Step::Lightbox => self.translucency.is_some(),
        }
    }

    /// Records `file` (relative to the folder) as `step`'s photograph. The backlit photograph is
    /// held in `pending_backlit` until the empty light box completes the §8 pair.
    pub fn add(&mut self, plan: &RigPlan, step: Step, file: String, pending_backlit: &mut Option<String>) {
        match step {
            Step::Checkerboard(_) => self.photographs.checkerboard.push(file),
            Step::Bracket(_) => {
                self.photographs.bracket.get_or_insert_with(Vec::new).push(file);
                let n = self.photographs.bracket.as_ref().map_or(0, Vec::len);
                let times: Vec<String> = plan.bracket_s[..n].iter().map(|&t| format_time(t)).collect();
                self.photographs.bracket_times = Some(times.join(","));
            }
            Step::Frame { pass, .. } => self.add_frame(plan, pass, vec![file]),
            Step::Backlit => *pending_backlit = Some(file),
            Step::Lightbox => {
                if let Some(backlit) = pending_backlit.take() {
                    self.translucency = Some(RawTranslucency {
                        backlit,
                        lightbox: file,
                    });
                }
            }
        }
    }

    /// Records one frame position of pass `pass`: `files[e]` is exposure `e`'s photograph (one
    /// file unless the plan brackets the passes).
    pub fn add_frame(&mut self, plan: &RigPlan, pass: usize, files: Vec<String>) {
        let name = plan.pass_name(pass);
        let at = match self.passes.iter().position(|p| p.name == name) {
            Some(i) => i,
            None => {
                self.passes.push(planned_pass(plan, pass));
                self.passes.len() - 1
            }
        };
        let p = &mut self.passes[at];
        match &mut p.bracket_frames {
            Some(lists) => lists.iter_mut().zip(files).for_each(|(l, f)| l.push(f)),
            None => p.frames.get_or_insert_with(Vec::new).extend(files),
        }
    }

    /// The files recorded, of every kind (relative to the folder).
    pub fn files(&self) -> Vec<String> {
        let mut out = self.photographs.checkerboard.clone();
        out.extend(self.photographs.bracket.clone().unwrap_or_default());
        for p in &self.passes {
            out.extend(pass_files(p).into_iter().flatten());
        }
        if let Some(t) = &self.translucency {
            out.extend([t.backlit.clone(), t.lightbox.clone()]);
        }
        out
    }

    /// Photographs recorded, of every kind.
    pub fn count(&self) -> usize {
        self.photographs.checkerboard.len()
            + self.photographs.bracket.as_ref().map_or(0, Vec::len)
            + self
                .passes
                .iter()
                .map(|p| pass_files(p).iter().map(Vec::len).sum::<usize>())
                .sum::<usize>()
            + 2 * self.translucency.is_some() as usize
    }
}

/// A pass's recorded frames per exposure (one list unless it is bracketed).
pub fn pass_files(p: &RawPass) -> Vec<Vec<String>> {
    match (&p.bracket_frames, &p.frames) {
        (Some(lists), _) => lists.clone(),
        (None, Some(f)) => vec![f.clone()],
        (None, None) => Vec::new(),
    }
}

/// Pass `pass` of the plan with no frames yet: bracketed (one empty list per exposure and the
/// times relative to the first) where the plan brackets the passes.
pub fn planned_pass(plan: &RigPlan, pass: usize) -> RawPass {
    let mut p = empty_pass(plan.pass_name(pass), plan.passes_deg[pass]);
    if plan.bracketed() {
        let t = &plan.pass_exposures_s;
        p.frames = None;
        p.bracket_frames = Some(vec![Vec::new(); t.len()]);
        p.exposure_times = Some(t.iter().map(|&x| (x / t[0] * 1e9).round() / 1e9).collect());
    }
    p
}

/// A pass with no frames yet.
pub fn empty_pass(name: String, beta_deg: f64) -> RawPass {
    RawPass {
        name,
        beta_deg,
        frames: Some(Vec::new()),
        frame_pattern: None,
        bracket_frames: None,
        bracket_patterns: None,
        exposure_times: None,
        frame_count: None,
        first_index: None,
        light_positions_mm: None,
        light_start_mm: None,
        light_step_mm: None,
    }
}
