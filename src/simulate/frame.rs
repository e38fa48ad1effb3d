//! One frame at a time from the virtual apparatus, for a rig's virtual camera (`lls capture`
//! with `--camera virtual`): the same rendering as [`simulate`](super::simulate) — camera, tube,
//! laser, exposure, noise, response — but of a single frame with the tube wherever the (virtual
//! or real) stage reports it, plus the rig's other photographs (the checkerboard of §4.1, the
//! exposure bracket, the backlit and empty light box of §8).
//!
//! A frame rendered here with the tube centre at `z` and frame index `k` of pass `pass` is bit
//! for bit the frame `simulate` writes when its sweep puts frame `k` at the same `z` (same noise
//! seeds, same arithmetic); `tests/capture.rs` holds them to it. Limitation: `light_offsets_mm` (simulated gantry slips) is not supported; the target's relief is found as
//! `simulate` finds it.

use super::bracket::{BracketSettings, FilmicCurve};
use super::calibration::view_pose;
use super::checkerboard::CheckerboardSettings;
use super::footprint::Footprint;
use super::shading::{SurfacePixel, TubeShading};
use super::sweep::{tube_pose, Sweep};
use super::target::Target;
use super::tube::radiance;
use super::view::{backlit_and_lightbox, light_scale, strip_region, view_pixels, Frame};
use super::SimSettings;
use crate::calibrate::BoardSpec;
use crate::capture::{Camera, PixelRect};
use crate::{LlsError, Result};
use rayon::prelude::*;

/// The virtual apparatus set up once (every pixel's surface point, normal, material), ready to
/// render any frame.
pub struct FrameRenderer {
    s: SimSettings,
    cam: Camera,
    setup: Vec<SurfacePixel>,
    footprint: Footprint,
    material_id: Vec<u16>,
    calibration_material: usize,
    calibration_rho: [f64; 3],
    max_height_mm: f64,
    scale: f64,
}

impl FrameRenderer {
    /// Sets up `target` under `s` (validated; `s.light_offsets_mm` must be off).
    pub fn new(target: &dyn Target, s: &SimSettings) -> Result<Self> {
        s.validate()?;
        if s.light_offsets_mm.is_some() {
            return Err(LlsError::setting(
                "simulate",
                "the frame renderer does not simulate gantry slips (light_offsets_mm)",
            ));
        }
        let cam = s.camera();
        let (setup, material_id) = view_pixels(&cam, target)?;
        let footprint = Footprint::of(&cam, target, s.pixel_samples, s.laser.then_some(s.laser_samples))?;
        Ok(Self {
            s: s.clone(),
            scale: light_scale(s, &cam),
            cam,
            setup,
            footprint,
            material_id,
            calibration_material: target.calibration_material(),
            calibration_rho: target.materials()[target.calibration_material()].material.rho_d,
            max_height_mm: target.max_height_mm(),
        })
    }

    /// The camera the frames are taken with.
    pub fn camera(&self) -> &Camera {
        &self.cam
    }

    /// The settings the renderer was made with.
    pub fn settings(&self) -> &SimSettings {
        &self.s
    }

    /// Highest point of the target above the light box, mm.
    pub fn max_height_mm(&self) -> f64 {
        self.max_height_mm
    }

    /// The sweep `simulate` would choose for a pass at `beta_deg`: the tube centre's z at the
    /// first frame and the frame count at `s.step_mm` (every pixel's window, the laser, margins).
    pub fn sweep(&self, beta_deg: f64) -> (f64, usize) {
        let sweep = Sweep::of(&self.s, self.footprint.samples(&self.setup).all, 0, beta_deg);
        (sweep.start_mm, sweep.count)
    }

    /// Frame `k` of pass `pass` (β = `beta_deg`) with the tube's centre at z = `z_centre_mm`:
    /// encoded values, RGB interleaved, row-major (linear for EXR).
    pub fn pass_frame(&self, pass: usize, beta_deg: f64, k: usize, z_centre_mm: f64) -> Vec<f32> {
        self.pass_frame_at(pass, beta_deg, k, z_centre_mm, 1.0)
    }

    /// [`Self::pass_frame`] at `relative` times the settings' exposure (a bracket's exposure;
    /// 1: the frame itself): clipped at full scale by the encoding, noise of its own per time.
    pub fn pass_frame_at(&self, pass: usize, beta_deg: f64, k: usize, z_centre_mm: f64, relative: f64) -> Vec<f32> {
        let s = &self.s;
        let beta_rad = beta_deg.to_radians();
        let pose = tube_pose(&s.rig, beta_rad, z_centre_mm);
        // The lobes of every sample on every core, then noise in pixel order (the noise stream
        // is `simulate`'s).
        let samples = self.footprint.samples(&self.setup);
        let lobes: Vec<(f64, f64)> = (samples.all.par_iter())
            .map(|px| radiance(&px.p, &px.n, &px.wo, px.mat.alpha, &pose, &px.mat.strata(&s.strata)))
            .collect();
        let frame = Frame {
            pass,
            k,
            beta_rad,
            pose,
            scale: self.scale,
        };
        if relative == 1.0 {
            return frame.values(s, &TubeShading, &(), samples, |_, si, _| lobes[si]);
        }
        // Another exposure's noise is its own (the seed mixed with the time).
        let s = &SimSettings {
            seed: s.seed ^ relative.to_bits().wrapping_mul(0x9E37_79B9_7F4A_7C15),
            ..s.clone()
        };
        let mut v = frame.bracket_values(s, &TubeShading, &(), samples, &[relative], |_, si, _| lobes[si]);
        v.pop().unwrap_or_default()
    }

    /// The §8 pair: the object backlit by the light box (tube and laser off), then the empty
    /// light box; encoded as the frames are, with `simulate`'s noise.
    pub fn backlit_and_lightbox(&self) -> (Vec<f32>, Vec<f32>) {
        backlit_and_lightbox(&self.s, self.footprint.samples(&self.setup))
    }

    /// Board photograph `view` (0: flat on the light box, then the propped-up poses of
    /// [`view_pose`]) through the scan's camera: encoded grey values, row-major.
    pub fn checkerboard(&self, board: BoardSpec, view: usize, curve: FilmicCurve) -> Result<Vec<f32>> {
        CheckerboardSettings {
            camera: self.cam.clone(),
            board,
            pose: view_pose(view),
            blur_px: 0.6,
            noise_rel: 0.01,
            response: curve.table(4096),
            seed: self.s.seed + view as u64,
            ..Default::default()
        }
        .render()
    }

    /// Bracket photograph `k` (8-bit RGB) of the gradient target at `times_s[k]`.
    pub fn bracket(&self, times_s: &[f64], k: usize, curve: FilmicCurve) -> Result<Vec<u8>> {
        BracketSettings {
            curve,
            seed: self.s.seed,
            times_s: times_s.to_vec(),
            ..Default::default()
        }
        .render(k)
    }

    /// The diffuse strip of §6.2 in view: its region and reflectance, as `simulate` finds them.
    pub fn diffuse_strip(&self) -> Result<(PixelRect, [f64; 3])> {
        let (w, h) = (self.cam.width(), self.cam.height());
        let region = strip_region(&self.material_id, w, h, self.calibration_material as u16)
            .ok_or_else(|| LlsError::setting("target", "the calibration strip is not visible in the simulated view"))?;
        Ok((region, self.calibration_rho))
    }
}
