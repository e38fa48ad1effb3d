//! The capture plan (`rig.toml`): what the rig is (camera, stage, light constants, the diffuse
//! strip) and what it is to photograph, in order — the §4.1 checkerboard views, the exposure
//! bracket, each pass's frames one `step_mm` apart over `length_mm`, and the §8 photographs.
//! `lls capture init` writes it once; `lls capture run` reads it and photographs every [`Step`]
//! that `capture.toml` does not yet record.

use crate::{LlsError, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The plan's file name inside the capture folder.
pub const PLAN_NAME: &str = "rig.toml";

/// The rig and what it photographs (the file `rig.toml`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigPlan {
    /// `virtual`, `gphoto2` or `folder:DIR`.
    pub camera: String,
    /// `virtual`, `manual` or `grbl:PORT`.
    pub stage: String,
    /// Travel of one pass, mm from the stage's zero (soft limits: 0 to this).
    pub length_mm: f64,
    /// Gantry step between frames, mm.
    pub step_mm: f64,
    /// Mounting angle β of each pass, degrees.
    pub passes_deg: Vec<f64>,
    /// World z of the tube's centre at stage position 0, mm (the virtual camera renders there;
    /// a real rig's positions come from the laser, `lls calibrate all`).
    pub origin_mm: f64,
    /// Board photographs: the first flat on the light box, the rest propped up.
    pub board_views: usize,
    /// The board's inner corners, columns × rows.
    pub inner_corners: [usize; 2],
    /// The board's square size, mm.
    pub square_mm: f64,
    /// Exposure times of the bracket, seconds (empty: no bracket).
    pub bracket_s: Vec<f64>,
    /// The passes' exposure times, seconds (issue 20 §2): empty, the camera's own exposure; one,
    /// that exposure; two or three, an exposure bracket at every frame position (the pass is
    /// recorded as a bracketed pass, `frames = [[…], …]` with `exposure_times`).
    #[serde(default)]
    pub pass_exposures_s: Vec<f64>,
    /// Take the backlit and empty light-box photographs of §8.
    pub translucency: bool,
    /// Pause after each move before the shot, ms.
    pub settle_ms: u64,
    /// The tube's and laser's dimensions (`[light]` of the manifest).
    pub light: LightConstants,
    /// §6.2's diffuse strip: x0, y0, width, height in pixels, and ρ per channel.
    pub strip_px: [u32; 4],
    /// The strip's diffuse reflectance ρ per channel (R, G, B).
    pub strip_rho: [f64; 3],
    /// The laser line's colour channel (the passes' frames show it).
    pub laser_channel: String,
    /// The object's greatest height above the light box, mm (the laser's search range, §7.1).
    pub max_relief_mm: f64,
    /// How the GRBL controller is driven (a `grbl:` stage).
    pub grbl: GrblPlan,
    /// The virtual camera's image size, width × height in pixels.
    pub virtual_size: [u32; 2],
    /// The virtual camera's noise seed.
    pub virtual_seed: u64,
    /// What the virtual camera photographs: `test-card` or `manuscript` (`lls simulate --target`).
    #[serde(default = "test_card")]
    pub virtual_target: String,
}

fn test_card() -> String {
    "test-card".into()
}

/// The tube and laser (`[light]` of the manifest).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LightConstants {
    /// The tube's diameter, mm.
    pub tube_diameter_mm: f64,
    /// The tube's length, mm.
    pub tube_length_mm: f64,
    /// Height h of the tube's axis above the light box (the xz plane), mm.
    pub height_mm: f64,
    /// The distance d from the tube's axis back to the laser plane, mm (§3).
    pub laser_offset_mm: f64,
}

/// How the GRBL controller is driven.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GrblPlan {
    /// The axis the gantry moves on: `X`, `Y` or `Z`.
    pub axis: String,
    /// Feed rate of the moves, mm/min.
    pub feed_mm_min: f64,
    /// Home (`$H`) before the first move.
    pub homing: bool,
    /// Which output switches the laser and the tube: `spindle` (M3/M5), `coolant` (M8/M9),
    /// `mist` (M7/M9) or `none`.
    pub laser_output: String,
    /// Which output switches the tube (the same choices).
    pub tube_output: String,
    /// How long to wait for a reply (`ok`, a status report) before stopping, ms.
    pub reply_timeout_ms: u64,
}

impl Default for GrblPlan {
    fn default() -> Self {
        Self {
            axis: "Z".into(),
            feed_mm_min: 600.0,
            homing: false,
            laser_output: "spindle".into(),
            tube_output: "coolant".into(),
            reply_timeout_ms: 5000,
        }
    }
}

/// One photograph of the plan.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Step {
    /// Board photograph `view` (0: flat on the light box).
    Checkerboard(usize),
    /// Bracket photograph `k`.
    Bracket(usize),
    /// Frame `frame` of pass `pass`.
    Frame {
        /// The pass, counted from 0.
        pass: usize,
        /// The frame's index in the pass.
        frame: usize,
    },
    /// §8: the object backlit by the light box, tube and laser off.
    Backlit,
    /// §8: the empty light box.
    Lightbox,
}

impl Step {
    /// The step's name in the log.
    pub fn kind(&self) -> &'static str {
        match self {
            Step::Checkerboard(_) => "checkerboard",
            Step::Bracket(_) => "bracket",
            Step::Frame { .. } => "frame",
            Step::Backlit => "backlit",
            Step::Lightbox => "lightbox",
        }
    }
}

impl RigPlan {
    /// Frames per pass: stage positions 0, step, 2·step, … up to `length_mm`.
    pub fn frames_per_pass(&self) -> usize {
        (self.length_mm / self.step_mm + 1e-9).floor() as usize + 1
    }

    /// Commanded stage position of frame `k`, mm.
    pub fn position_mm(&self, k: usize) -> f64 {
        k as f64 * self.step_mm
    }

    /// Where the stage reports itself once at frame `k`'s position, mm: a GRBL controller is
    /// sent the position in µm (`G1 Z12.300`) and reports it so (`MPos:…,12.300`); the other
    /// stages report the commanded position.
    pub fn expected_report_mm(&self, k: usize) -> f64 {
        let mm = self.position_mm(k);
        match self.stage.starts_with("grbl") {
            true => format!("{mm:.3}").parse().unwrap_or(mm),
            false => mm,
        }
    }

    /// Every photograph, in the order they are taken.
    pub fn steps(&self) -> Vec<Step> {
        let mut steps: Vec<Step> = (0..self.board_views).map(Step::Checkerboard).collect();
        steps.extend((0..self.bracket_s.len()).map(Step::Bracket));
        for pass in 0..self.passes_deg.len() {
            steps.extend((0..self.frames_per_pass()).map(|frame| Step::Frame { pass, frame }));
        }
        if self.translucency {
            steps.extend([Step::Backlit, Step::Lightbox]);
        }
        steps
    }

    /// What a person must do before `step`, if it begins a new scene.
    pub fn prompt(&self, step: Step) -> Option<String> {
        match step {
            Step::Checkerboard(0) => Some("Place the checkerboard flat on the light box, centred under the camera.".into()),
            Step::Checkerboard(v) => Some(format!("Prop the checkerboard up for tilted view {v} (keep it wholly in view).")),
            Step::Bracket(0) => Some("Remove the checkerboard and put the object on the light box for the exposure bracket (the camera's exposure changes between shots).".into()),
            Step::Frame { pass, frame: 0 } => Some(format!(
                "Rotate the tube mount to β = {:+} ° for pass {pass}; the object on the light box, nothing moved since the bracket; tube and laser on.",
                self.passes_deg[pass]
            )),
            Step::Backlit => Some("Tube and laser off, light box on: the object lit from behind (same exposure as the passes).".into()),
            Step::Lightbox => Some("Remove the object for the empty light-box photograph (same exposure).".into()),
            _ => None,
        }
    }

    /// Photographs per frame position: one per pass exposure (at least one).
    pub fn exposures_per_frame(&self) -> usize {
        self.pass_exposures_s.len().max(1)
    }

    /// Whether each frame position is an exposure bracket (two or three pass exposures).
    pub fn bracketed(&self) -> bool {
        self.pass_exposures_s.len() > 1
    }

    /// The exposure time a pass frame (exposure `e`) is shot at, seconds; None: the camera's own.
    pub fn pass_exposure_s(&self, e: usize) -> Option<f64> {
        self.pass_exposures_s.get(e).copied()
    }

    /// Pass `pass`'s name in the manifest (as `lls simulate` names them).
    pub fn pass_name(&self, pass: usize) -> String {
        format!("beta{:+.0}", self.passes_deg[pass])
    }

    /// Checks the plan's ranges (naming the flag that sets each).
    pub fn validate(&self) -> Result<()> {
        let bad = |s: &str, p: String| Err(LlsError::setting(s, p));
        if !matches!(self.virtual_target.as_str(), "test-card" | "manuscript") {
            return bad(
                "target",
                format!("expected test-card or manuscript, found `{}`", self.virtual_target),
            );
        }
        if !(self.step_mm > 0.001 && self.step_mm <= 100.0) {
            return bad("step-mm", format!("expected 0.001 to 100 mm, found {}", self.step_mm));
        }
        if !(self.length_mm >= self.step_mm && self.length_mm <= 10_000.0) {
            return bad(
                "length-mm",
                format!("expected step-mm to 10000 mm, found {}", self.length_mm),
            );
        }
        if self.frames_per_pass() < 2 {
            return bad("length-mm", "a pass needs at least 2 frames".into());
        }
        if self.passes_deg.is_empty() || self.passes_deg.iter().any(|b| b.is_nan() || b.abs() > 60.0) {
            return bad(
                "passes",
                format!("expected 1 or more angles within ±60°, found {:?}", self.passes_deg),
            );
        }
        if self.board_views == 0 {
            return bad(
                "views",
                "at least the flat checkerboard photograph is needed (§4.1)".into(),
            );
        }
        if self.bracket_s.iter().any(|t| !(*t > 0.0 && t.is_finite())) {
            return bad(
                "bracket",
                format!("exposure times must be > 0 s, found {:?}", self.bracket_s),
            );
        }
        validate_pass_exposures(&self.pass_exposures_s)?;
        if !["X", "Y", "Z"].contains(&self.grbl.axis.as_str()) {
            return bad("axis", format!("expected X, Y or Z, found {}", self.grbl.axis));
        }
        Ok(())
    }

    /// Reads `dir/rig.toml`.
    pub fn load(dir: &Path) -> Result<Self> {
        let file = dir.join(PLAN_NAME);
        let text = std::fs::read_to_string(&file).map_err(|e| LlsError::io(&file, e))?;
        let plan: RigPlan = toml::from_str(&text).map_err(|e| LlsError::ManifestSyntax {
            file: file.clone(),
            message: e.to_string(),
        })?;
        plan.validate()?;
        Ok(plan)
    }

    /// Writes `dir/rig.toml` (atomically).
    pub fn save(&self, dir: &Path) -> Result<()> {
        let text = toml::to_string(self).map_err(|e| LlsError::setting("plan", e.to_string()))?;
        let header = "# lls capture plan: the rig and what `lls capture run` photographs (lls capture init wrote it)\n";
        crate::atomic::write_file(&dir.join(PLAN_NAME), (header.to_string() + &text).as_bytes())
    }
}

/// The most exposures a frame position may be photographed at (`capture::bracket::EXPOSURES`).
pub const MAX_PASS_EXPOSURES: usize = 3;

/// `pass_exposures_s` (`--pass-exposures`): at most three times, each > 0 s and finite, no two
/// the same.
pub fn validate_pass_exposures(times_s: &[f64]) -> Result<()> {
    let bad = |p: String| {
        Err(LlsError::setting(
            "pass-exposures",
            format!("{p} (`pass_exposures_s` in rig.toml)"),
        ))
    };
    if times_s.len() > MAX_PASS_EXPOSURES {
        return bad(format!(
            "at most {MAX_PASS_EXPOSURES} exposure times per frame position, found {} ({times_s:?})",
            times_s.len()
        ));
    }
    if let Some(t) = times_s.iter().find(|t| !(**t > 0.0 && t.is_finite())) {
        return bad(format!("exposure times must be > 0 s and finite, found {t}"));
    }
    for (i, a) in times_s.iter().enumerate() {
        if times_s[..i].contains(a) {
            return bad(format!(
                "exposure time {} s is given twice ({times_s:?})",
                format_time(*a)
            ));
        }
    }
    Ok(())
}

/// An exposure time as photographers write it (`1/64`, `2`).
pub fn format_time(t_s: f64) -> String {
    if t_s < 1.0 {
        format!("1/{}", (1.0 / t_s).round())
    } else {
        format!("{t_s}")
    }
}

#[cfg(test)]
mod tests {
    use super::validate_pass_exposures;

    #[test]
    fn pass_exposures_are_at_most_three_positive_distinct_times() {
        assert!(validate_pass_exposures(&[]).is_ok());
        assert!(validate_pass_exposures(&[1.0 / 30.0, 1.0 / 240.0]).is_ok());
        for (bad, why) in [
            (vec![0.1, 0.05, 0.025, 0.0125], "at most 3"),
            (vec![0.1, 0.0], "> 0 s and finite"),
            (vec![0.1, f64::INFINITY], "> 0 s and finite"),
            (vec![0.1, f64::NAN], "> 0 s and finite"),
            (vec![0.1, 0.1], "1/10 s is given twice"),
        ] {
            let e = validate_pass_exposures(&bad).unwrap_err().to_string();
            assert!(
                e.contains("pass-exposures") && e.contains("pass_exposures_s") && e.contains(why),
                "{e}"
            );
        }
    }
}
