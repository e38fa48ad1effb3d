//! Rendering a capture: camera, tube motion, exposure, noise, response and quantisation.

use super::footprint::{Footprint, Samples, MAX_PIXEL_SAMPLES};
use super::shading::{PassView, Shading, SurfacePixel, TubeShading};
use super::sweep::{tube_pose, Sweep};
use super::target::Target;
use super::tube::Strata;
use super::view::{backlit_and_lightbox, light_scale, strip_region, view_pixels, Frame};
use crate::capture::frames::{write_encoded, FrameFormat};
use crate::capture::manifest::{
    raw_camera, RawCalibration, RawLaser, RawLight, RawManifest, RawPass, RawStrip, RawTranslucency, FORMAT_VERSION,
};
use crate::capture::{Camera, Intrinsics, LightRig, Response};
use crate::maps::{Maps, MaterialMaps};
use crate::{LlsError, Result, Vec3};
use rayon::prelude::*;
use std::path::Path;

/// Everything the simulated rig does, with the defaults of §3 scaled to a small test size.
#[derive(Clone, Debug)]
pub struct SimSettings {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Horizontal field of view, degrees (a long lens: nearly orthographic).
    pub fov_deg: f64,
    /// Distance from the camera to the world origin (the sample's centre on y = 0), mm.
    pub distance_mm: f64,
    /// Camera angle from the surface normal (§3: about 55°).
    pub tilt_deg: f64,
    /// The tube (diameter, length, height over y = 0) and the laser's offset behind it, mm.
    pub rig: LightRig,
    /// Gantry step between frames, mm.
    pub step_mm: f64,
    /// One pass per mounting angle β, degrees.
    pub betas_deg: Vec<f64>,
    /// Frames per pass; None sweeps just far enough for every pixel's whole window.
    pub frames: Option<usize>,
    /// Linear value of a ρ_d = 1 surface at t_d in the image centre.
    pub exposure: f64,
    /// An exposure bracket (issue 20 §2): 2 or 3 exposure times relative to `exposure`, each
    /// frame position photographed once per time (empty: one exposure).
    pub exposures: Vec<f64>,
    /// Photon-like noise: standard deviation as a fraction of the linear value.
    pub noise_rel: f64,
    /// Read noise: standard deviation in linear units of full scale.
    pub read_noise: f64,
    /// The frames' file format and bit depth.
    pub format: FrameFormat,
    /// The camera's response applied to linear values before quantisation.
    pub response: Response,
    /// Seed of the noise generators (the same seed renders the same frames).
    pub seed: u64,
    /// Stratification of the simulator's integral of eq. 1 over the tube.
    pub strata: Strata,
    /// Render the red laser line (§3, §7.1) into the frames.
    pub laser: bool,
    /// Laser line profile: standard deviation across the line, mm (slightly defocused).
    pub laser_sigma_mm: f64,
    /// Linear red value the laser adds on a ρ_d = 1 surface at the line's centre.
    pub laser_gain: f64,
    /// The laser line's own pixel footprint: n × n sub-pixel rays per pixel (1: the centre's;
    /// up to 8, fewer beyond `simulate::laser::MAX_LASER_SAMPLES` in all), its irradiance with
    /// the incidence on a tilted facet either way (`simulate::laser`).
    pub laser_samples: usize,
    /// Also photograph the object backlit by the light box, and the empty light box (§8).
    pub backlight: bool,
    /// Linear value of the empty light box at the image centre.
    pub lightbox_level: f64,
    /// Per-frame error of the gantry along its motion (+z), mm (a slipping gantry, §4.2): added
    /// to frame k's tube position, and the true per-frame positions go into the manifest.
    pub light_offsets_mm: Option<Vec<f64>>,
    /// Spread `frames` evenly over the sweep the windows need (the step then follows from the
    /// frame count instead of `step_mm`); used by `lls bench --frames N`.
    pub spread_frames: bool,
    /// The pixel footprint: each camera pixel integrates n × n stratified sub-pixel samples
    /// (each its own surface point and material; radiance averaged), 1 to
    /// [`MAX_PIXEL_SAMPLES`]; 1 samples each pixel's centre only. A frame costs n² times as much
    /// (`simulate::footprint`).
    pub pixel_samples: usize,
}

impl Default for SimSettings {
    fn default() -> Self {
        Self {
            width: 160,
            height: 120,
            fov_deg: 10.0,
            distance_mm: 600.0,
            tilt_deg: 55.0,
            rig: LightRig::default(),
            step_mm: 1.0,
            betas_deg: vec![0.0],
            frames: None,
            exposure: 0.7,
            exposures: Vec::new(),
            noise_rel: 0.0,
            read_noise: 0.0,
            format: FrameFormat::Png16,
            response: Response::Linear,
            seed: 1,
            strata: Strata::default(),
            laser: false,
            laser_sigma_mm: 0.6,
            laser_gain: 0.6,
            laser_samples: 1,
            backlight: false,
            lightbox_level: 0.8,
            light_offsets_mm: None,
            spread_frames: false,
            pixel_samples: 1,
        }
    }
}

impl SimSettings {
    /// Checks ranges before any work is done.
    pub fn validate(&self) -> Result<()> {
        let bad = |s: &str, p: String| Err(LlsError::setting(s, p));
        if self.width < 8 || self.height < 8 || self.width > 20_000 || self.height > 20_000 {
            return bad(
                "size",
                format!(
                    "expected 8 to 20000 pixels per side, found {}×{}",
                    self.width, self.height
                ),
            );
        }
        if !(0.5..=60.0).contains(&self.fov_deg) {
            return bad("fov", format!("expected 0.5° to 60°, found {}", self.fov_deg));
        }
        if !(0.0..80.0).contains(&self.tilt_deg) {
            return bad("tilt", format!("expected 0° to 80°, found {}", self.tilt_deg));
        }
        if !(0.05..=20.0).contains(&self.step_mm) {
            return bad("step", format!("expected 0.05 to 20 mm, found {}", self.step_mm));
        }
        if !(self.noise_rel >= 0.0 && self.noise_rel < 1.0 && self.read_noise >= 0.0 && self.read_noise < 1.0) {
            return bad("noise", "noise levels must lie in [0, 1)".into());
        }
        use crate::capture::limits::{
            MAX_FRAMES_PER_PASS, MAX_PASSES, MAX_SIMULATED_PIXEL_FRAMES, MIN_FRAMES_PER_PASS,
        };
        if let Some(n) = self.frames {
            if !(MIN_FRAMES_PER_PASS..=MAX_FRAMES_PER_PASS).contains(&n) {
                return bad(
                    "frames",
                    format!("expected {MIN_FRAMES_PER_PASS} to {MAX_FRAMES_PER_PASS} frames, found {n}"),
                );
            }
            let (p, passes) = (self.pixel_samples.max(1), self.betas_deg.len());
            let work = self.width as u64 * self.height as u64 * n as u64 * passes as u64 * (p * p) as u64;
            if work > MAX_SIMULATED_PIXEL_FRAMES {
                let samples = if p > 1 {
                    format!(" × {p}×{p} samples")
                } else {
                    String::new()
                };
                return bad(
                    "frames",
                    format!(
                        "{}×{} pixels × {n} frames × {passes} passes{samples} is more than the {MAX_SIMULATED_PIXEL_FRAMES} pixel-frames a simulation may render",
                        self.width, self.height,
                    ),
                );
            }
        }
        if self.betas_deg.is_empty() || self.betas_deg.len() > MAX_PASSES {
            return bad(
                "beta",
                format!("expected 1 to {MAX_PASSES} passes, found {}", self.betas_deg.len()),
            );
        }
        for (k, &b) in self.betas_deg.iter().enumerate() {
            // The manifest's own range (`pass[k].beta_deg`): the tube's sweep grows as 1 / cos β.
            if !(b.is_finite() && b.abs() <= 45.0) {
                return bad("beta", format!("expected an angle in degrees within ±45, found {b}"));
            }
            // Passes are named by β to the degree (`beta+10`).
            if let Some(a) = self.betas_deg[..k]
                .iter()
                .find(|&&a| format!("{a:+.0}") == format!("{b:+.0}"))
            {
                return bad(
                    "beta",
                    format!("{a}° and {b}° make two passes named beta{b:+.0} (one pass per mounting angle, whole degrees apart)"),
                );
            }
        }
        if !(self.exposure > 0.0 && self.exposure <= 10.0) {
            return bad("exposure", format!("expected (0, 10], found {}", self.exposure));
        }
        self.validate_exposures()?;
        self.validate_pixel_samples()
    }

    /// n × n samples per pixel: n in 1..=[`MAX_PIXEL_SAMPLES`], every sample held in memory.
    fn validate_pixel_samples(&self) -> Result<()> {
        let n = self.pixel_samples;
        if !(1..=MAX_PIXEL_SAMPLES).contains(&n) {
            return Err(LlsError::setting(
                "pixel-samples",
                format!("expected 1 to {MAX_PIXEL_SAMPLES} (n × n samples per pixel), found {n}"),
            ));
        }
        let samples = self.width as u64 * self.height as u64 * (n * n) as u64;
        if n > 1 && samples > MAX_FOOTPRINT_SAMPLES {
            return Err(LlsError::setting(
                "pixel-samples",
                format!(
                    "{}×{} pixels × {n}×{n} samples is more than the {MAX_FOOTPRINT_SAMPLES} sub-pixel samples a simulation holds (~150 bytes each)",
                    self.width, self.height
                ),
            ));
        }
        Ok(())
    }

    /// The bracket's times: none, or 2 or 3 in (0, 1000], of an integer frame format.
    fn validate_exposures(&self) -> Result<()> {
        let bad = |p: String| Err(LlsError::setting("exposures", p));
        let n = self.exposures.len();
        if n == 0 {
            return Ok(());
        }
        if !crate::capture::bracket::EXPOSURES.contains(&n) {
            return bad(format!("a bracket holds 2 or 3 exposure times, found {n}"));
        }
        if let Some(t) = self
            .exposures
            .iter()
            .find(|&&t| !(t.is_finite() && t > 0.0 && t <= 1000.0))
        {
            return bad(format!("expected exposure times in (0, 1000], found {t}"));
        }
        if self.format == FrameFormat::Exr {
            return bad("a bracket is of 8- or 16-bit frames (an EXR frame is HDR already)".into());
        }
        Ok(())
    }

    /// The camera of the simulated rig, looking at the origin.
    pub fn camera(&self) -> Camera {
        let w = self.width as f64;
        let f = 0.5 * w / (0.5 * self.fov_deg.to_radians()).tan();
        let k = Intrinsics {
            width: self.width,
            height: self.height,
            focal_px: f,
            principal_point_px: [0.5 * w, 0.5 * self.height as f64],
        };
        Camera::tilted(k, Vec3::zeros(), self.distance_mm, self.tilt_deg)
    }
}

/// The most sub-pixel samples (pixels × n²) a simulation with a footprint holds in memory.
pub const MAX_FOOTPRINT_SAMPLES: u64 = 1 << 25;

/// A simulated capture before it is written: what the fitter gets and what it must not see.
pub struct Simulated {
    /// The manifest written as `capture.toml`.
    pub manifest: RawManifest,
    /// The camera the frames were rendered with.
    pub camera: Camera,
    /// The true maps of the view (ρ_d, ρ_s, α and, where simulated, heights, normals and
    /// translucency): the fitter must not see them.
    pub truth: Maps,
    /// Material id per pixel (u16::MAX: outside the object).
    pub material_id: Vec<u16>,
    /// The materials' names, indexed by material id.
    pub material_names: Vec<String>,
    /// The materials themselves (name, true BRDF parameters, whether scored), indexed by id.
    pub materials: Vec<super::NamedMaterial>,
    /// [`SimSettings::pixel_samples`] the frames were rendered with (the truth maps are the
    /// pixels' centres whatever it is).
    pub pixel_samples: usize,
}

/// Renders the capture of `target` into `scan_dir` (frames + `capture.toml`), which must exist,
/// calling `progress(frames_done)` as frames finish. Returns the truth (for the caller to store
/// elsewhere). The lobes come from the simulator's own integration of eq. 1 over the tube
/// ([`TubeShading`]); [`simulate_with`] takes another [`Shading`] and reports the total too.
pub fn simulate(
    target: &dyn Target,
    s: &SimSettings,
    scan_dir: &Path,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<Simulated> {
    simulate_with(target, s, &TubeShading, scan_dir, &|done, _| progress(done))
}

/// [`simulate`] with the frames' values made by `shading`, calling `progress(done, total)`: the
/// total is every pass's frames (fixed before the first frame), the count rises by one a frame.
pub fn simulate_with<S: Shading>(
    target: &dyn Target,
    s: &SimSettings,
    shading: &S,
    scan_dir: &Path,
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Result<Simulated> {
    s.validate()?;
    check_machine_memory(s)?;
    let cam = s.camera();
    let (setup, material_id) = view_pixels(&cam, target)?;
    let footprint = Footprint::of(&cam, target, s.pixel_samples, s.laser.then_some(s.laser_samples))?;
    let samples = footprint.samples(&setup);
    let scale = light_scale(s, &cam);
    let sweeps: Vec<Sweep> = (s.betas_deg.iter().enumerate())
        .map(|(pi, &beta_deg)| Sweep::of(s, samples.all, pi, beta_deg))
        .collect();
    let total = sweeps.iter().map(|sw| sw.count as u64).sum();
    let counter = Counter::new(progress, total);
    let mut passes = Vec::new();
    for sweep in &sweeps {
        render_pass(s, shading, &cam, (&setup, samples), sweep, scale, scan_dir, &counter)?;
        passes.push(sweep.raw_pass(s));
    }
    let translucency = if s.backlight {
        Some(render_backlight(s, &cam, samples, scan_dir)?)
    } else {
        None
    };
    let manifest = write_manifest(target, s, &cam, &material_id, passes, translucency, scan_dir)?;
    let mats = target.materials();
    Ok(Simulated {
        manifest,
        truth: truth_maps(target, s, &cam, &setup),
        camera: cam,
        material_id,
        material_names: mats.iter().map(|m| m.name.to_string()).collect(),
        materials: mats.to_vec(),
        pixel_samples: s.pixel_samples,
    })
}

/// Bytes a pixel the simulator holds beside its pixels' set-up ([`SurfacePixel`]) at its peak:
/// the truth maps, the material ids and the frames in flight. Measured: the benchmark's
/// generator (`lls bench --frames 8`, two threads) peaked at 339 MB at 1536×1024 and 1307 MB at
/// 3072×2048, 205 bytes a pixel, with a 160-byte `SurfacePixel`.
const OTHER_BYTES_PER_PIXEL: u64 = 45;

/// The least memory simulating `s` takes: every pixel's set-up, its footprint's samples
/// (`pixel_samples` > 1) and [`OTHER_BYTES_PER_PIXEL`] (the laser's footprint not counted).
pub fn memory_estimate_bytes(s: &SimSettings) -> u64 {
    let pixels = (s.width * s.height) as u64;
    let n = s.pixel_samples as u64;
    let samples = if n > 1 { n * n } else { 0 };
    pixels * ((1 + samples) * std::mem::size_of::<SurfacePixel>() as u64 + OTHER_BYTES_PER_PIXEL)
}

/// Refuses a capture whose simulation needs more than this machine's memory
/// ([`crate::machine::memory_bytes`]), before anything is allocated.
pub fn check_machine_memory(s: &SimSettings) -> Result<()> {
    check_memory(s, crate::machine::memory_bytes())
}

/// Refuses a capture whose simulation needs more than the machine's `memory` (bytes; None:
/// unknown, not checked), before anything is allocated.
fn check_memory(s: &SimSettings, memory: Option<u64>) -> Result<()> {
    let need = memory_estimate_bytes(s);
    match memory {
        Some(m) if need > m => Err(LlsError::setting(
            "size",
            format!(
                "{}×{} needs at least {} MB to simulate ({} bytes a pixel{}), more than this machine's {} MB: simulate a smaller size",
                s.width,
                s.height,
                need >> 20,
                need / (s.width * s.height) as u64,
                if s.pixel_samples > 1 { " with its pixel samples" } else { "" },
                m >> 20
            ),
        )),
        _ => Ok(()),
    }
}

/// Counts frames done and reports `(done, total)` in order: the count and the call are made under
/// one lock, so the reported counts rise by one each call whatever thread finishes a frame.
pub(super) struct Counter<'a> {
    done: std::sync::Mutex<u64>,
    total: u64,
    progress: &'a (dyn Fn(u64, u64) + Sync),
}

impl<'a> Counter<'a> {
    /// Nothing done of `total`.
    pub(super) fn new(progress: &'a (dyn Fn(u64, u64) + Sync), total: u64) -> Self {
        Self {
            done: std::sync::Mutex::new(0),
            total,
            progress,
        }
    }

    /// One more done.
    pub(super) fn tick(&self) {
        let mut done = self.done.lock().unwrap_or_else(|e| e.into_inner());
        *done += 1;
        (self.progress)(*done, self.total);
    }
}

/// Renders and writes every frame of one pass (frames in parallel): the pixels' centres (what
/// a [`Shading`] prepares) and their samples (what the frames integrate).
#[allow(clippy::too_many_arguments)]
fn render_pass<S: Shading>(
    s: &SimSettings,
    shading: &S,
    cam: &Camera,
    (setup, samples): (&[SurfacePixel], Samples),
    sweep: &Sweep,
    scale: f64,
    scan_dir: &Path,
    counter: &Counter,
) -> Result<()> {
    let (w, h) = (cam.width(), cam.height());
    let folder = scan_dir.join(sweep.dir_name());
    std::fs::create_dir_all(&folder).map_err(|e| LlsError::io(&folder, e))?;
    let prepared = shading.prepare(&PassView {
        camera: cam,
        rig: &s.rig,
        pass: &sweep.pass(),
        pixels: setup,
        response: &s.response,
    })?;
    (0..sweep.count).into_par_iter().try_for_each(|k| -> Result<()> {
        if crate::interrupted() {
            return Err(LlsError::Interrupted);
        }
        let pose = tube_pose(&s.rig, sweep.beta_rad, sweep.z_at(k));
        let frame = Frame {
            pass: sweep.index,
            k,
            beta_rad: sweep.beta_rad,
            pose,
            scale,
        };
        let times: &[f64] = if s.exposures.is_empty() { &[1.0] } else { &s.exposures };
        let values = frame.bracket_values(s, shading, &prepared, samples, times, |idx, _, px| {
            shading.lobes(&prepared, px, idx, k, &pose, &s.strata)
        });
        for (e, values) in values.iter().enumerate() {
            write_encoded(&scan_dir.join(sweep.frame_name(s, k, e)), w, h, values, s.format)?;
        }
        counter.tick();
        Ok(())
    })
}

/// §8: the light box lit behind the object, then alone; its brightness falls off a little
/// towards its edges, which the division removes. Writes both photographs.
fn render_backlight(s: &SimSettings, cam: &Camera, samples: Samples, scan_dir: &Path) -> Result<RawTranslucency> {
    let (w, h) = (cam.width(), cam.height());
    let (back, empty) = backlit_and_lightbox(s, samples);
    let (b, e) = (
        format!("backlit.{}", s.format.extension()),
        format!("lightbox.{}", s.format.extension()),
    );
    write_encoded(&scan_dir.join(&b), w, h, &back, s.format)?;
    write_encoded(&scan_dir.join(&e), w, h, &empty, s.format)?;
    Ok(RawTranslucency {
        backlit: b,
        lightbox: e,
    })
}

/// Writes `capture.toml` into `scan_dir` and returns it.
fn write_manifest(
    target: &dyn Target,
    s: &SimSettings,
    cam: &Camera,
    material_id: &[u16],
    passes: Vec<RawPass>,
    translucency: Option<RawTranslucency>,
    scan_dir: &Path,
) -> Result<RawManifest> {
    let mats = target.materials();
    let cal = target.calibration_material();
    let region = strip_region(material_id, cam.width(), cam.height(), cal as u16).ok_or_else(|| {
        LlsError::setting(
            "target",
            "the calibration strip is not visible in the simulated view".to_string(),
        )
    })?;
    let manifest = RawManifest {
        format: "lls-capture".into(),
        version: FORMAT_VERSION,
        camera: raw_camera(cam, &s.response, None),
        light: RawLight {
            tube_diameter_mm: s.rig.tube_diameter_mm,
            tube_length_mm: s.rig.tube_length_mm,
            height_mm: s.rig.height_mm,
            laser_offset_mm: s.rig.laser_offset_mm,
        },
        passes,
        calibration: RawCalibration {
            diffuse_strip: RawStrip {
                region_px: [region.x0, region.y0, region.width, region.height],
                rho: mats[cal].material.rho_d,
            },
        },
        laser: s.laser.then(|| RawLaser {
            channel: "red".into(),
            max_relief_mm: Some((target.max_height_mm() + 2.0).max(5.0)),
        }),
        translucency,
        photographs: None,
        object: Some(crate::capture::manifest::RawObject {
            region_mm: target.sheet().object_region_mm(),
        }),
    };
    let text = toml::to_string(&manifest).map_err(|e| LlsError::setting("manifest", e.to_string()))?;
    let footprint = match s.pixel_samples {
        0 | 1 => String::new(),
        n => format!(", each pixel the mean of {n}×{n} samples over its area"),
    };
    let header = format!(
        "# lls capture, simulated from the built-in target `{}`{footprint}\n",
        target.name()
    );
    crate::atomic::write_file(
        &scan_dir.join(crate::capture::MANIFEST_NAME),
        (header + &text).as_bytes(),
    )?;
    Ok(manifest)
}

/// The true maps of the simulated view.
fn truth_maps(target: &dyn Target, s: &SimSettings, cam: &Camera, setup: &[SurfacePixel]) -> Maps {
    let (w, h) = (cam.width(), cam.height());
    let mut material = MaterialMaps::new(w, h);
    for (k, px) in setup.iter().enumerate() {
        material.rho_d[k] = px.mat.rho_d.map(|v| v as f32);
        material.rho_s[k] = px.mat.rho_s.map(|v| v as f32);
        material.alpha[k] = px.mat.alpha as f32;
    }
    let relief = target.max_height_mm() > 0.0;
    Maps {
        material,
        residual: vec![0.0; w * h],
        mask: vec![0; w * h],
        displacement_mm: relief.then(|| setup.iter().map(|px| px.p.y as f32).collect()),
        normal: relief.then(|| {
            setup
                .iter()
                .map(|px| [px.n.x as f32, px.n.y as f32, px.n.z as f32])
                .collect()
        }),
        translucency: s
            .backlight
            .then(|| setup.iter().map(|px| px.trans.map(|v| v as f32)).collect()),
        camera: cam.clone(),
        source: format!("ground truth of simulated `{}`", target.name()),
        tile: None,
        rectified: None,
        model: s.strata.model,
        uncertainty: None,
        second_lobe: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 150-megapixel simulation is refused on a 24 GB machine by name of the size, before
    /// anything is allocated; the test card's default size is not.
    #[test]
    fn a_simulation_larger_than_the_machine_is_refused() {
        let big = SimSettings {
            width: 14204,
            height: 10652,
            ..SimSettings::default()
        };
        let machine = Some(24u64 << 30);
        let e = check_memory(&big, machine).unwrap_err().to_string();
        assert!(
            e.contains("size") && e.contains("14204×10652") && e.contains("smaller"),
            "{e}"
        );
        assert!(check_memory(&SimSettings::default(), machine).is_ok());
        assert!(check_memory(&big, None).is_ok());
        // 3×3 samples a pixel hold nine more set-ups.
        let sampled = SimSettings {
            pixel_samples: 3,
            ..SimSettings::default()
        };
        assert!(memory_estimate_bytes(&sampled) > 9 * memory_estimate_bytes(&SimSettings::default()) / 2);
    }
}
