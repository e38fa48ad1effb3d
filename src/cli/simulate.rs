//! `lls simulate` and `lls simulate-calibration`: captures and calibration photographs from the
//! virtual apparatus.

use super::values::{count_in, in_range, positive, size, FormatArg, ModelArg, ResponseArg, TargetArg};
use super::{progress, Output};
use anyhow::{bail, Result};
use clap::Args;
use indicatif::MultiProgress;
use lls::simulate::{photographs, SimSettings};
use std::path::PathBuf;

/// Render a capture folder with the virtual apparatus.
#[derive(Args)]
#[command(
    allow_negative_numbers = true,
    after_help = "Examples:\n  lls simulate --out scan/                       # the test card; truth in scan-truth/\n  lls simulate --target manuscript --out ms/ --beta 15 --beta -15\n  lls simulate --out noisy/ --noise 0.01 --format png8 --response srgb\n  lls simulate --out area/ --pixel-samples 3        # pixels integrate 3×3 samples (9× the time)\n  lls simulate --out scan-ggx/ --model ggx        # every material a GGX lobe\n  lls simulate --out mixed/ --ggx-materials       # GGX decals beside Ward ones (for --model ward,ggx)"
)]
pub struct SimulateArgs {
    /// Built-in target.
    #[arg(long, value_enum, default_value = "test-card")]
    target: TargetArg,
    /// Render the laser line into the frames (default: on for the manuscript and the relief).
    #[arg(long)]
    laser: Option<bool>,
    /// Also photograph the backlit object and the empty light box (default: on for the manuscript).
    #[arg(long)]
    backlight: Option<bool>,
    /// Write the capture as a rig leaves it: 8-bit frames through a filmic response, a board
    /// photograph and a bracket, no camera numbers or light positions (laser on); then
    /// `lls calibrate all`.
    #[arg(long)]
    photographs_only: bool,
    /// Capture folder to write.
    #[arg(long, short = 'o')]
    out: PathBuf,
    /// Ground-truth folder (default: `<out>-truth`), never read by the fitter.
    #[arg(long)]
    truth: Option<PathBuf>,
    /// Image size, WxH.
    #[arg(long, default_value = "160x120")]
    size: String,
    /// Horizontal field of view, degrees.
    #[arg(long, default_value_t = 10.0)]
    fov: f64,
    /// Camera angle from the surface normal, degrees.
    #[arg(long, default_value_t = 55.0)]
    tilt: f64,
    /// Gantry step between frames, mm.
    #[arg(long, default_value_t = 1.0)]
    step: f64,
    /// Frames per pass (default: just enough for every pixel's window; fewer leaves some
    /// pixels masked as "window outside pass").
    #[arg(long)]
    frames: Option<usize>,
    /// Light mounting angle β in degrees; repeat for several passes.
    #[arg(long)]
    beta: Vec<f64>,
    /// Photon-like noise, as a fraction of the signal (0.01 = 1 %).
    #[arg(long, default_value_t = 0.0)]
    noise: f64,
    /// Read noise, as a fraction of full scale.
    #[arg(long, default_value_t = 0.0)]
    read_noise: f64,
    /// Frame format.
    #[arg(long, value_enum, default_value = "png16")]
    format: FormatArg,
    /// Encoding of integer frames.
    #[arg(long, value_enum, default_value = "linear")]
    response: ResponseArg,
    /// Linear value of a white diffuse surface at t_d.
    #[arg(long, default_value_t = 0.7)]
    exposure: f64,
    /// An exposure bracket: 2 or 3 exposure times relative to --exposure (comma separated,
    /// `1/8` or decimals), each frame written once per time and merged by the fit.
    #[arg(long)]
    exposures: Option<String>,
    /// Seed of the noise.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Pixel footprint: each camera pixel integrates N×N sub-pixel samples (1 to 8), as a real
    /// sensor integrates over its area, so edges reach the frames blended, not stepped; 1 samples
    /// each pixel's centre. A frame takes N² times as long. The truth stays the pixels' centres.
    #[arg(long, default_value_t = 1, value_name = "N")]
    pixel_samples: usize,
    /// The reflectance model every material's lobe is rendered with (the materials' ρ_d, ρ_s, α
    /// as that model's parameters).
    #[arg(long, value_enum, default_value = "ward")]
    model: ModelArg,
    /// Render some of the target's materials with GGX lobes beside the others (`--model`'s):
    /// the test card's red and green decals and thumbprint, the manuscript's gold, at α 0.14 (truth.toml
    /// names each material's model). Something for `lls fit --model ward,ggx` to choose between.
    #[arg(long)]
    ggx_materials: bool,
    /// Replace capture and truth folders that lls wrote before.
    #[arg(long, short = 'f')]
    force: bool,
}

/// A validated `lls simulate`.
pub struct Simulate {
    target: TargetArg,
    ggx_materials: bool,
    settings: SimSettings,
    photographs_only: bool,
    out: Output,
    truth: Output,
}

impl SimulateArgs {
    /// The flags checked and turned into settings.
    pub fn settings(self) -> Result<Simulate> {
        let (width, height) = size("size", &self.size, 65_536)?;
        in_range("fov", self.fov, 0.1, 120.0, "°")?;
        in_range("tilt", self.tilt, 0.0, 85.0, "°")?;
        positive("step", self.step, 1000.0, " mm")?;
        if let Some(n) = self.frames {
            count_in("frames", n, 1, 100_000, "frames per pass")?;
        }
        in_range("noise", self.noise, 0.0, 1.0, "")?;
        in_range("read-noise", self.read_noise, 0.0, 1.0, "")?;
        positive("exposure", self.exposure, 1e6, "")?;
        count_in("pixel-samples", self.pixel_samples, 1, 8, "samples per pixel side")?;
        let exposures = match &self.exposures {
            None => Vec::new(),
            Some(list) => parse_exposures(list)?,
        };
        let relief = matches!(self.target, TargetArg::Manuscript | TargetArg::Relief);
        let settings = SimSettings {
            width,
            height,
            fov_deg: self.fov,
            tilt_deg: self.tilt,
            step_mm: self.step,
            frames: self.frames,
            betas_deg: if self.beta.is_empty() { vec![0.0] } else { self.beta },
            noise_rel: self.noise,
            read_noise: self.read_noise,
            format: self.format.into(),
            response: self.response.into(),
            exposure: self.exposure,
            exposures,
            seed: self.seed,
            laser: self.laser.unwrap_or(relief || self.photographs_only),
            backlight: self.backlight.unwrap_or(self.target == TargetArg::Manuscript),
            pixel_samples: self.pixel_samples,
            // The relief's laser over each pixel's footprint (issue 26, `simulate::laser`).
            laser_samples: if self.target == TargetArg::Relief { 8 } else { 1 },
            strata: lls::simulate::tube::Strata {
                model: self.model.into(),
                ..Default::default()
            },
            ..Default::default()
        };
        let settings = match self.photographs_only {
            true => photographs::frame_settings(&settings, &photographs::PhotographSettings::default()),
            false => settings,
        };
        settings.validate()?;
        let truth = self.truth.unwrap_or_else(|| {
            // `scan/` and `scan` both give `scan-truth` (not `scan/-truth`, inside the capture).
            let mut s = self.out.components().collect::<PathBuf>().into_os_string();
            s.push("-truth");
            PathBuf::from(s)
        });
        let out = Output::new("out", self.out, self.force);
        let truth = Output::new("truth", truth, self.force);
        super::outputs_apart(&[&out, &truth], &[])?;
        if self.ggx_materials && self.target == TargetArg::Relief {
            bail!("--ggx-materials: the relief target has no GGX materials (only the test card and the manuscript)");
        }
        Ok(Simulate {
            target: self.target,
            ggx_materials: self.ggx_materials,
            settings,
            photographs_only: self.photographs_only,
            out,
            truth,
        })
    }
}

/// `--exposures`: comma-separated times, each `a/b` or a decimal, positive and finite.
fn parse_exposures(list: &str) -> Result<Vec<f64>> {
    let times: Vec<f64> = (list.split(','))
        .map(|t| match lls::calibrate::response::parse_time(t) {
            Some(v) => Ok(v),
            None => bail!(
                "--exposures: expected exposure times like 1,1/8 or 1,0.25, found `{}`",
                t.trim()
            ),
        })
        .collect::<Result<_>>()?;
    if !(2..=3).contains(&times.len()) {
        bail!(
            "--exposures: a bracket holds 2 or 3 exposure times, found {} (`{list}`)",
            times.len()
        );
    }
    Ok(times)
}

/// Renders the capture and its truth, each folder landing whole or not at all.
pub fn run(s: Simulate, mp: &MultiProgress) -> Result<()> {
    let target: Box<dyn lls::simulate::Target> = match (s.target, s.ggx_materials) {
        (TargetArg::TestCard, true) => Box::new(lls::simulate::TestCard::with_ggx_materials(100.0, 128.0)),
        (TargetArg::TestCard, false) => Box::new(lls::simulate::TestCard::default()),
        (TargetArg::Manuscript, true) => Box::new(lls::simulate::Manuscript::with_ggx_gold()),
        (TargetArg::Manuscript, false) => Box::new(lls::simulate::Manuscript::default()),
        (TargetArg::Relief, _) => Box::new(lls::simulate::Relief::default()),
    };
    let scan_dir = s.out.dir()?;
    let truth_dir = s.truth.dir()?;
    let pb = progress::bar(mp, 0, "simulate");
    let shading = lls::simulate::TubeShading;
    let sim = lls::simulate::simulate_with(target.as_ref(), &s.settings, &shading, scan_dir.path(), &|d, n| {
        progress::update(&pb, d, n)
    })?;
    pb.finish_and_clear();
    if s.photographs_only {
        let photos = photographs::PhotographSettings::default();
        photographs::write_photographs_only(scan_dir.path(), &s.settings, &photos)?;
    }
    lls::simulate::truth::write_truth(truth_dir.path(), &sim)?;
    let scan = scan_dir.commit()?;
    let truth = truth_dir.commit()?;
    println!("Wrote capture {} and ground truth {}.", scan.display(), truth.display());
    Ok(())
}

/// Render calibration photographs with the virtual apparatus: checkerboard views (the first
/// flat on the light box, the others propped up) and an exposure bracket, with their truth.
#[derive(Args)]
#[command(
    allow_negative_numbers = true,
    after_help = "Example:\n  lls simulate-calibration --out cal/ --k1 -0.1\n  lls calibrate camera cal/checkerboard.png cal/checkerboard-tilted-1.png"
)]
pub struct SimulateCalibrationArgs {
    /// Output folder.
    #[arg(long, short = 'o')]
    out: PathBuf,
    /// Image size of the checkerboard photographs, WxH.
    #[arg(long, default_value = "640x480")]
    size: String,
    /// Horizontal field of view, degrees (the 9×7 board of 20 mm squares needs ≥ 19° at 600 mm).
    #[arg(long, default_value_t = 25.0)]
    fov: f64,
    /// Camera distance from the board centre, mm.
    #[arg(long, default_value_t = 600.0)]
    distance: f64,
    /// Camera angle from the board's normal, degrees.
    #[arg(long, default_value_t = 55.0)]
    tilt: f64,
    /// Board photographs: the flat one, then propped-up ones (1 to 4).
    #[arg(long, default_value_t = 2)]
    views: usize,
    /// Defocus blur (Gaussian σ, pixels).
    #[arg(long, default_value_t = 0.8)]
    blur: f64,
    /// Photon-like noise, as a fraction of the signal.
    #[arg(long, default_value_t = 0.01)]
    noise: f64,
    /// Radial distortion of the simulated lens.
    #[arg(long, default_value_t = 0.0)]
    k1: f64,
    /// Seed of the noise.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Replace a folder that lls wrote before.
    #[arg(long, short = 'f')]
    force: bool,
}

/// A validated `lls simulate-calibration`.
pub struct SimulateCalibration {
    settings: lls::simulate::checkerboard::CheckerboardSettings,
    views: usize,
    out: Output,
}

impl SimulateCalibrationArgs {
    /// The flags checked and turned into settings.
    pub fn settings(self) -> Result<SimulateCalibration> {
        let (width, height) = size("size", &self.size, 65_536)?;
        if !(1..=4).contains(&self.views) {
            bail!("--views: expected 1 to 4 board photographs, found {}", self.views);
        }
        in_range("blur", self.blur, 0.0, 20.0, " px")?;
        in_range("noise", self.noise, 0.0, 1.0, "")?;
        in_range("k1", self.k1, -1.0, 1.0, "")?;
        let rig = SimSettings {
            width,
            height,
            fov_deg: self.fov,
            distance_mm: self.distance,
            tilt_deg: self.tilt,
            ..Default::default()
        };
        rig.validate()?;
        let settings = lls::simulate::checkerboard::CheckerboardSettings {
            camera: rig
                .camera()
                .with_distortion(lls::capture::RadialDistortion { k1: self.k1, k2: 0.0 }),
            blur_px: self.blur,
            noise_rel: self.noise,
            seed: self.seed,
            ..Default::default()
        };
        Ok(SimulateCalibration {
            settings,
            views: self.views,
            out: Output::new("out", self.out, self.force),
        })
    }
}

/// Writes the board photographs, the bracket and their truth.
pub fn run_calibration(s: SimulateCalibration) -> Result<()> {
    let dir = s.out.dir()?;
    let written = lls::simulate::calibration::write_calibration_set(dir.path(), &s.settings, s.views)?;
    let path = dir.commit()?;
    println!("Wrote {} ({written}).", path.display());
    Ok(())
}
