//! One pass of the simulated gantry: where the tube is at each frame (§3), and the pass as the
//! manifest and the fitter's types hold it.

use super::apparatus::SimSettings;
use super::shading::SurfacePixel;
use super::tube::TubePose;
use crate::capture::light::across_dir;
use crate::capture::manifest::RawPass;
use crate::capture::{LightRig, Pass};
use crate::Vec3;

/// The tube's pose with its centre at z = `z_centre` (mm): the gantry moves the tube's centre
/// along +z whatever its mounting angle β (§3).
pub(super) fn tube_pose(rig: &LightRig, beta_rad: f64, z_centre: f64) -> TubePose {
    TubePose {
        centre_mm: Vec3::new(0.0, rig.height_mm, z_centre),
        axis: crate::capture::light::axis_dir(beta_rad),
        radius_mm: rig.radius_mm(),
        length_mm: rig.tube_length_mm,
    }
}

/// One pass's sweep: where the tube's centre is at each frame.
pub(super) struct Sweep<'a> {
    pub(super) index: usize,
    pub(super) beta_deg: f64,
    pub(super) beta_rad: f64,
    /// z of the tube's centre at frame 0 (before the gantry's error), mm.
    pub(super) start_mm: f64,
    pub(super) step_mm: f64,
    pub(super) count: usize,
    pub(super) offsets_mm: Option<&'a [f64]>,
}

impl<'a> Sweep<'a> {
    /// The sweep covers every pixel's window t_m ± Δ, the near-diffuse window and the laser.
    pub(super) fn of(s: &'a SimSettings, setup: &[SurfacePixel], index: usize, beta_deg: f64) -> Self {
        let beta = beta_deg.to_radians();
        let nrm = across_dir(beta);
        // z of the tube's centre when its axis passes over a point X: X.z + X.x tan β; the laser
        // plane (d behind the axis) crosses X when the centre is at (X·n̂ + d) / cos β.
        let z_over = |x: &Vec3| x.z + x.x * beta.tan();
        let (mut start, mut end) = (f64::INFINITY, f64::NEG_INFINITY);
        for px in setup {
            let mut r = px.n * (2.0 * px.n.dot(&px.wo)) - px.wo;
            if r.y < 0.3 {
                r = Vec3::new(-px.wo.x, px.wo.y, -px.wo.z); // a steep facet: bound by the flat mirror
            }
            let q = px.p + r * ((s.rig.height_mm - px.p.y) / r.y);
            let (zp, zq) = (z_over(&px.p), z_over(&q));
            let delta = (zp - zq).abs();
            let z_laser = (px.p.dot(&nrm) + s.rig.laser_offset_mm) / beta.cos();
            start = start.min(zq - delta - 3.0 * s.step_mm);
            end = end.max((zp + 0.35 * delta).max(z_laser + 10.0) + 3.0 * s.step_mm);
        }
        let (count, step_mm) = match s.frames {
            Some(n) if s.spread_frames => (n, (end - start) / (n - 1) as f64),
            Some(n) => (n, s.step_mm),
            None => (((end - start) / s.step_mm).ceil() as usize + 1, s.step_mm),
        };
        Self {
            index,
            beta_deg,
            beta_rad: beta,
            start_mm: start,
            step_mm,
            count,
            offsets_mm: s.light_offsets_mm.as_deref(),
        }
    }

    /// z of the tube's centre at frame `k`, the gantry's error included, mm.
    pub(super) fn z_at(&self, k: usize) -> f64 {
        let offset = self.offsets_mm.and_then(|o| o.get(k).copied()).unwrap_or(0.0);
        self.start_mm + k as f64 * self.step_mm + offset
    }

    pub(super) fn dir_name(&self) -> String {
        format!("pass{}", self.index)
    }

    /// The pass as the fitter's types hold it (no frames: they are not written yet).
    pub(super) fn pass(&self) -> Pass {
        Pass {
            name: String::new(),
            beta_rad: self.beta_rad,
            frames: Vec::new(),
            light_xz_mm: (0..self.count).map(|k| [0.0, self.z_at(k)]).collect(),
            bracket: None,
        }
    }

    /// The frame file of exposure `e` at frame `k`, relative to the capture folder (a bracket's
    /// exposures as `frame_0007_e1.png`).
    pub(super) fn frame_name(&self, s: &SimSettings, k: usize, e: usize) -> String {
        let ext = s.format.extension();
        match s.exposures.len() {
            0 | 1 => format!("{}/frame_{k:04}.{ext}", self.dir_name()),
            _ => format!("{}/frame_{k:04}_e{e}.{ext}", self.dir_name()),
        }
    }

    /// The manifest's entry for the pass (a bracket's: one pattern per exposure and the times).
    pub(super) fn raw_pass(&self, s: &SimSettings) -> RawPass {
        let exact = self.offsets_mm.is_some();
        let ext = s.format.extension();
        let bracketed = s.exposures.len() > 1;
        let pattern = |e: usize| match bracketed {
            false => format!("{}/frame_{{index:04}}.{ext}", self.dir_name()),
            true => format!("{}/frame_{{index:04}}_e{e}.{ext}", self.dir_name()),
        };
        RawPass {
            name: format!("beta{:+.0}", self.beta_deg),
            beta_deg: self.beta_deg,
            frames: None,
            frame_pattern: (!bracketed).then(|| pattern(0)),
            bracket_frames: None,
            bracket_patterns: bracketed.then(|| (0..s.exposures.len()).map(pattern).collect()),
            exposure_times: bracketed.then(|| s.exposures.clone()),
            frame_count: Some(self.count),
            first_index: None,
            light_positions_mm: exact.then(|| (0..self.count).map(|k| [0.0, self.z_at(k)]).collect()),
            light_start_mm: (!exact).then_some([0.0, self.start_mm]),
            light_step_mm: (!exact).then_some([0.0, self.step_mm]),
        }
    }
}
