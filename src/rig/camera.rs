//! The rig's camera (paper §3: the program photographs "in a synchronized manner" with the
//! gantry): a closed set — `virtual` (renders the frame with the virtual apparatus at the stage's
//! reported position, so the whole loop runs without hardware), `gphoto2` (the `gphoto2`
//! command-line tool, [`super::gphoto2`]) and `folder:DIR` (waits for each new file that another
//! program's tethering writes into DIR, [`super::folder`]).
//!
//! The virtual camera is metered at [`VIRTUAL_METERED_S`]: a pass frame shot at t seconds (the
//! plan's pass exposures) is rendered at t / `VIRTUAL_METERED_S` times the apparatus's
//! exposure, with its own noise, and clipped at full scale before the response encodes it, as a
//! sensor clips. `virtual:fail@N` is the virtual camera failing its N-th photograph of the run
//! (counted from 1, as a camera that stays busy), for tests of `--resume`.

use super::plan::{RigPlan, Step};
use crate::calibrate::BoardSpec;
use crate::capture::frames::{write_encoded, FrameFormat};
use crate::simulate::bracket::{write_rgb8_png, FilmicCurve};
use crate::simulate::checkerboard::write_gray_png;
use crate::simulate::frame::FrameRenderer;
use crate::simulate::photographs::{frame_settings, PhotographSettings};
use crate::simulate::{Manuscript, SimSettings, Target, TestCard};
use crate::Result;
use std::path::Path;

/// One photograph to take.
#[derive(Clone, Debug)]
pub struct Shot {
    /// Which photograph of the plan this is.
    pub step: Step,
    /// Path relative to the capture folder, without the extension (the camera adds its own).
    pub stem: String,
    /// World z of the tube's centre at the stage's reported position (pass frames), mm.
    pub light_z_mm: Option<f64>,
    /// The bracket's exposure time for this shot, seconds.
    pub exposure_s: Option<f64>,
}

/// What a camera took.
#[derive(Clone, Debug)]
pub struct Taken {
    /// The file recorded in the manifest, relative to the capture folder.
    pub file: String,
    /// The exposure as the camera reports it (shutter, aperture, ISO), compared across frames.
    pub exposure: String,
}

/// The exposure time the virtual camera renders the apparatus's own exposure at, seconds.
pub const VIRTUAL_METERED_S: f64 = 1.0 / 30.0;

/// What a camera can do.
pub trait Camera {
    /// The camera as the user named it.
    fn name(&self) -> String;
    /// Takes `shot` into `dir` (the capture folder; the stem's folders exist).
    fn shoot(&mut self, dir: &Path, shot: &Shot) -> Result<Taken>;
}

/// Opens the camera the plan names.
pub fn open_camera(plan: &RigPlan) -> Result<Box<dyn Camera>> {
    match plan.camera.as_str() {
        "virtual" => Ok(Box::new(VirtualCamera::new(plan)?)),
        "gphoto2" => Ok(Box::new(super::gphoto2::Gphoto2Camera::new(plan))),
        c => match (c.strip_prefix("folder:"), c.strip_prefix("virtual:fail@")) {
            (Some(d), _) => Ok(Box::new(super::folder::FolderCamera::new(Path::new(d))?)),
            (_, Some(n)) => match n.parse::<usize>() {
                Ok(n) if n > 0 => Ok(Box::new(VirtualCamera {
                    fail_at: Some(n),
                    ..VirtualCamera::new(plan)?
                })),
                _ => Err(crate::LlsError::setting(
                    "camera",
                    format!("virtual:fail@N: expected a photograph number from 1, found `{n}`"),
                )),
            },
            _ => Err(crate::LlsError::setting(
                "camera",
                format!("expected virtual, gphoto2 or folder:DIR, found `{c}`"),
            )),
        },
    }
}

/// The target the virtual camera photographs (the plan's `virtual_target`).
pub fn virtual_target(plan: &RigPlan) -> Box<dyn Target> {
    match plan.virtual_target.as_str() {
        "manuscript" => Box::new(Manuscript::default()),
        _ => Box::new(TestCard::default()),
    }
}

/// The virtual apparatus's settings for a plan: 8-bit frames through the filmic
/// response, the laser on (as `lls simulate --photographs-only` renders them).
pub fn virtual_settings(plan: &RigPlan) -> SimSettings {
    let l = plan.light;
    let s = SimSettings {
        width: plan.virtual_size[0],
        height: plan.virtual_size[1],
        step_mm: plan.step_mm,
        betas_deg: plan.passes_deg.clone(),
        seed: plan.virtual_seed,
        laser: true,
        rig: crate::capture::LightRig {
            tube_diameter_mm: l.tube_diameter_mm,
            tube_length_mm: l.tube_length_mm,
            height_mm: l.height_mm,
            laser_offset_mm: l.laser_offset_mm,
        },
        ..Default::default()
    };
    frame_settings(&s, &PhotographSettings::default())
}

/// Renders each photograph with the virtual apparatus (the plan's target: the test card or the
/// manuscript).
pub struct VirtualCamera {
    renderer: FrameRenderer,
    board: BoardSpec,
    curve: FilmicCurve,
    bracket_s: Vec<f64>,
    passes_deg: Vec<f64>,
    /// `virtual:fail@N`: the photograph of this run that fails.
    fail_at: Option<usize>,
    /// Photographs asked of this camera so far.
    shots: usize,
}

impl VirtualCamera {
    /// Sets up the virtual apparatus for `plan`.
    pub fn new(plan: &RigPlan) -> Result<Self> {
        Ok(Self {
            renderer: FrameRenderer::new(virtual_target(plan).as_ref(), &virtual_settings(plan))?,
            board: BoardSpec {
                inner_cols: plan.inner_corners[0],
                inner_rows: plan.inner_corners[1],
                square_mm: plan.square_mm,
            },
            curve: PhotographSettings::default().curve,
            bracket_s: plan.bracket_s.clone(),
            passes_deg: plan.passes_deg.clone(),
            fail_at: None,
            shots: 0,
        })
    }
}

impl Camera for VirtualCamera {
    fn name(&self) -> String {
        "virtual".into()
    }

    fn shoot(&mut self, dir: &Path, shot: &Shot) -> Result<Taken> {
        self.shots += 1;
        if self.fail_at == Some(self.shots) {
            return Err(crate::LlsError::rig(
                "virtual:fail",
                format!("photograph {} of this run failed (as asked)", self.shots),
            ));
        }
        let cam = self.renderer.camera();
        let (w, h) = (cam.width(), cam.height());
        let file = format!("{}.png", shot.stem);
        let path = dir.join(&file);
        let png8 = FrameFormat::Png8;
        match shot.step {
            Step::Checkerboard(v) => {
                write_gray_png(&path, w, h, &self.renderer.checkerboard(self.board, v, self.curve)?)?
            }
            Step::Bracket(k) => {
                write_rgb8_png(&path, 160, 120, &self.renderer.bracket(&self.bracket_s, k, self.curve)?)?
            }
            Step::Frame { pass, frame } => {
                let z = shot.light_z_mm.unwrap_or(0.0);
                let relative = shot.exposure_s.map_or(1.0, |t| t / VIRTUAL_METERED_S);
                let values = self
                    .renderer
                    .pass_frame_at(pass, self.passes_deg[pass], frame, z, relative);
                write_encoded(&path, w, h, &values, png8)?
            }
            Step::Backlit => write_encoded(&path, w, h, &self.renderer.backlit_and_lightbox().0, png8)?,
            Step::Lightbox => write_encoded(&path, w, h, &self.renderer.backlit_and_lightbox().1, png8)?,
        }
        let exposure = match shot.exposure_s {
            Some(t) => format!("virtual {}", super::plan::format_time(t)),
            None => "virtual".into(),
        };
        Ok(Taken { file, exposure })
    }
}

/// For a virtual camera, what a person would measure on the rig: the travel that covers every
/// pass's sweep (as `lls simulate` chooses it) and where it starts, and the diffuse strip in
/// view. Fills `plan.origin_mm`, `plan.length_mm` (unless given) and the strip.
pub fn fill_virtual(plan: &mut RigPlan, length_mm: Option<f64>, origin_mm: Option<f64>) -> Result<()> {
    let r = FrameRenderer::new(virtual_target(plan).as_ref(), &virtual_settings(plan))?;
    let (mut start, mut end) = (f64::INFINITY, f64::NEG_INFINITY);
    for &b in &plan.passes_deg {
        let (s, n) = r.sweep(b);
        start = start.min(s);
        end = end.max(s + (n - 1) as f64 * plan.step_mm);
    }
    plan.origin_mm = origin_mm.unwrap_or(start);
    plan.length_mm = length_mm.unwrap_or(end - plan.origin_mm);
    let (region, rho) = r.diffuse_strip()?;
    plan.strip_px = [region.x0, region.y0, region.width, region.height];
    plan.strip_rho = rho;
    plan.max_relief_mm = (r.max_height_mm() + 2.0).max(5.0);
    Ok(())
}
