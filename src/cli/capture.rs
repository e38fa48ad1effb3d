//! `lls capture init` and `lls capture run`: the rig's own program (paper §3), driving a stage
//! and a camera and leaving a capture folder (docs/capture.md).

use super::values::{positive, size};
use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use indicatif::MultiProgress;
use lls::rig::plan::{GrblPlan, LightConstants, RigPlan};
use std::path::PathBuf;

#[derive(Subcommand)]
pub enum CaptureCommand {
    /// Write a capture folder's plan (`rig.toml`) and empty `capture.toml`.
    Init(Box<InitArgs>),
    /// Take the plan's photographs (or, with --resume, those still missing).
    Run(RunArgs),
}

/// Write a capture plan.
#[derive(Args)]
#[command(
    allow_negative_numbers = true,
    after_help = "Examples:\n  lls capture init scan/ --camera gphoto2 --stage grbl:/dev/ttyUSB0 --length-mm 400 --step-mm 1 --passes 0,+15,-15 --strip 3,1,8,118 --strip-rho 0.8,0.8,0.8\n  lls capture init demo/ --camera virtual --stage virtual     # the virtual apparatus: no hardware\n  lls capture init ms/ --camera virtual --target manuscript --translucency\n  lls capture run scan/"
)]
pub struct InitArgs {
    /// Capture folder to create.
    dir: PathBuf,
    /// Camera: virtual, gphoto2 or folder:DIR.
    #[arg(long, default_value = "virtual")]
    camera: String,
    /// Stage: virtual, manual, grbl:PORT, or grbl-sim[:lost-ok@N|alarm@N|vanish@N] (the simulator).
    #[arg(long, default_value = "virtual")]
    stage: String,
    /// Travel of each pass from the stage's zero, mm (also the soft limits). Default with the
    /// virtual camera: just enough for every pixel's window.
    #[arg(long)]
    length_mm: Option<f64>,
    /// Gantry step between frames, mm.
    #[arg(long, default_value_t = 1.0)]
    step_mm: f64,
    /// Tube mounting angle β of each pass, degrees (comma separated).
    #[arg(long, value_delimiter = ',', default_value = "0")]
    passes: Vec<f64>,
    /// World z of the tube's centre at the stage's zero, mm (virtual camera; default: the sweep's start).
    #[arg(long)]
    origin_mm: Option<f64>,
    /// Checkerboard photographs: the first flat on the light box, the rest propped up.
    #[arg(long, default_value_t = 1)]
    views: usize,
    /// The board's inner corners, COLSxROWS.
    #[arg(long, default_value = "7x5")]
    inner_corners: String,
    /// The board's square size, mm.
    #[arg(long, default_value_t = 10.0)]
    square_mm: f64,
    /// Exposure times of the bracket, seconds (comma separated, `1/64` allowed), or `none`.
    #[arg(long, default_value = "1/64,1/32,1/16,1/8,1/4,1/2,1,2,4")]
    bracket: String,
    /// The passes' exposure times, seconds (comma separated, `1/30` allowed): one sets the
    /// passes' exposure; two or three photograph an exposure bracket at every frame position
    /// (issue 20 §2, e.g. `1/30,1/240`); `none`: the camera's own exposure.
    #[arg(long, default_value = "none")]
    pass_exposures: String,
    /// Also take the backlit and empty light-box photographs of §8.
    #[arg(long)]
    translucency: bool,
    /// Pause after each move before the shot, ms (default 0 for the virtual stage, else 500).
    #[arg(long)]
    settle_ms: Option<u64>,
    /// The diffuse strip in view: X0,Y0,WIDTH,HEIGHT in pixels (required unless the camera is virtual).
    #[arg(long)]
    strip: Option<String>,
    /// The strip's reflectance R,G,B.
    #[arg(long, default_value = "0.8,0.8,0.8")]
    strip_rho: String,
    /// Tube diameter, length, height above the light box, and the laser plane's offset behind it, mm.
    #[arg(long, default_value_t = 10.0)]
    tube_diameter_mm: f64,
    #[arg(long, default_value_t = 500.0)]
    tube_length_mm: f64,
    #[arg(long, default_value_t = 60.0)]
    height_mm: f64,
    #[arg(long, default_value_t = 38.0)]
    laser_offset_mm: f64,
    /// GRBL: the axis the gantry moves on (X, Y or Z).
    #[arg(long, default_value = "Z")]
    axis: String,
    /// GRBL: feed rate, mm/min.
    #[arg(long, default_value_t = 600.0)]
    feed: f64,
    /// GRBL: home ($H) before the first move.
    #[arg(long)]
    homing: bool,
    /// GRBL: the output wired to the laser: spindle (M3/M5), coolant (M8/M9), mist (M7/M9) or none.
    #[arg(long, default_value = "spindle")]
    laser_output: String,
    /// GRBL: the output wired to the tube.
    #[arg(long, default_value = "coolant")]
    tube_output: String,
    /// GRBL: how long to wait for a reply, ms.
    #[arg(long, default_value_t = 5000)]
    reply_timeout_ms: u64,
    /// Virtual camera: image size, WxH, and noise seed.
    #[arg(long, default_value = "160x120")]
    size: String,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Virtual camera: what it photographs.
    #[arg(long, value_enum, default_value = "test-card")]
    target: super::values::TargetArg,
    /// Replace a capture folder that lls wrote before.
    #[arg(long, short = 'f')]
    force: bool,
}

fn numbers(flag: &str, s: &str, n: usize) -> Result<Vec<f64>> {
    let v: Vec<f64> = s
        .split(',')
        .map(|p| p.trim().parse::<f64>())
        .collect::<std::result::Result<_, _>>()
        .with_context(|| format!("--{flag}: expected {n} comma-separated numbers, found `{s}`"))?;
    if v.len() != n {
        bail!("--{flag}: expected {n} comma-separated numbers, found `{s}`");
    }
    Ok(v)
}

fn times(s: &str) -> Result<Vec<f64>> {
    if s == "none" {
        return Ok(Vec::new());
    }
    s.split(',')
        .map(|t| {
            let t = t.trim();
            let v = match t.split_once('/') {
                Some((a, b)) => a.parse::<f64>().ok().zip(b.parse::<f64>().ok()).map(|(a, b)| a / b),
                None => t.parse().ok(),
            };
            v.filter(|v| *v > 0.0 && v.is_finite())
                .with_context(|| format!("--bracket: expected exposure times like 1/64,1/32 or `none`, found `{t}`"))
        })
        .collect()
}

/// `--pass-exposures`: `none`, or up to three comma-separated times (`1/30`, `0.5`), each > 0 s,
/// finite and distinct (checked by `RigPlan::validate`, which names the flag too).
fn pass_exposures(s: &str) -> Result<Vec<f64>> {
    if s.trim() == "none" {
        return Ok(Vec::new());
    }
    let times: Vec<f64> = (s.split(','))
        .map(|t| {
            lls::calibrate::response::parse_time(t).with_context(|| {
                format!(
                    "--pass-exposures: expected exposure times > 0 s like 1/30,1/240 or `none`, found `{}`",
                    t.trim()
                )
            })
        })
        .collect::<Result<_>>()?;
    lls::rig::plan::validate_pass_exposures(&times)?;
    Ok(times)
}

impl InitArgs {
    /// The flags checked and turned into a plan.
    pub fn settings(self) -> Result<(PathBuf, RigPlan, bool)> {
        let (vw, vh) = size("size", &self.size, 65_536)?;
        let (cols, rows) = size("inner-corners", &self.inner_corners, 100)?;
        positive("square-mm", self.square_mm, 1000.0, " mm")?;
        positive("feed", self.feed, 100_000.0, " mm/min")?;
        let virtual_camera = self.camera == "virtual";
        let strip = match (&self.strip, virtual_camera) {
            (Some(s), _) => numbers("strip", s, 4)?.iter().map(|&v| v as u32).collect::<Vec<_>>(),
            (None, true) => vec![0; 4],
            (None, false) => {
                bail!("--strip: the diffuse strip's pixels X0,Y0,WIDTH,HEIGHT are needed with a real camera (§6.2)")
            }
        };
        if !virtual_camera && self.length_mm.is_none() {
            bail!("--length-mm: the travel of a pass is needed with a real stage (e.g. 400)");
        }
        let rho = numbers("strip-rho", &self.strip_rho, 3)?;
        let mut plan = RigPlan {
            camera: self.camera,
            settle_ms: self.settle_ms.unwrap_or(if self.stage == "virtual" { 0 } else { 500 }),
            stage: self.stage,
            length_mm: self.length_mm.unwrap_or(0.0),
            step_mm: self.step_mm,
            passes_deg: self.passes,
            origin_mm: self.origin_mm.unwrap_or(0.0),
            board_views: self.views,
            inner_corners: [cols as usize, rows as usize],
            square_mm: self.square_mm,
            bracket_s: times(&self.bracket)?,
            pass_exposures_s: pass_exposures(&self.pass_exposures)?,
            translucency: self.translucency,
            light: LightConstants {
                tube_diameter_mm: self.tube_diameter_mm,
                tube_length_mm: self.tube_length_mm,
                height_mm: self.height_mm,
                laser_offset_mm: self.laser_offset_mm,
            },
            strip_px: [strip[0], strip[1], strip[2], strip[3]],
            strip_rho: [rho[0], rho[1], rho[2]],
            laser_channel: "red".into(),
            max_relief_mm: 5.0,
            grbl: GrblPlan {
                axis: self.axis.to_uppercase(),
                feed_mm_min: self.feed,
                homing: self.homing,
                laser_output: self.laser_output,
                tube_output: self.tube_output,
                reply_timeout_ms: self.reply_timeout_ms,
            },
            virtual_size: [vw, vh],
            virtual_seed: self.seed,
            virtual_target: self.target.name().into(),
        };
        if !virtual_camera && self.target != super::values::TargetArg::TestCard {
            bail!(
                "--target: only the virtual camera renders a target (the camera here is `{}`)",
                plan.camera
            );
        }
        if virtual_camera {
            lls::rig::camera::fill_virtual(&mut plan, self.length_mm, self.origin_mm)?;
        }
        plan.validate()?;
        Ok((self.dir, plan, self.force))
    }
}

/// Take a capture's photographs.
#[derive(Args)]
#[command(
    after_help = "Examples:\n  lls capture run scan/            # checkerboard, bracket, then each pass: move, settle, shoot, log\n  lls capture run scan/ --resume   # after a fault, a power cut or Ctrl-C: continues at the first missing photograph\n  lls capture run scan/ --yes      # answer every prompt by its default (also when stdin is not a terminal)\n  lls capture run scan/ --fit maps/  # fit while scanning: the maps seconds after the last photograph"
)]
pub struct RunArgs {
    /// Capture folder (made by `lls capture init`).
    dir: PathBuf,
    /// Continue a capture that already has photographs.
    #[arg(long)]
    resume: bool,
    /// Answer every prompt by its default.
    #[arg(long, short = 'y')]
    yes: bool,
    /// Use this stage from now on (e.g. the controller's port after it was plugged in again).
    #[arg(long)]
    stage: Option<String>,
    /// Use this camera from now on (`virtual`, `gphoto2`, `folder:DIR`; `virtual:fail@N` fails
    /// the run's N-th photograph, for trying `--resume`).
    #[arg(long)]
    camera: Option<String>,
    /// Fit while scanning: write the maps folder here seconds after the last photograph (then
    /// the folder is also calibrated, as by `lls calibrate all`).
    #[arg(long, value_name = "DIR")]
    fit: Option<PathBuf>,
    /// With --fit: replace a maps folder that lls wrote before.
    #[arg(long, short = 'f')]
    force: bool,
}

/// Writes the plan and the empty capture.
pub fn run_init((dir, plan, force): (PathBuf, RigPlan, bool)) -> Result<()> {
    let path = lls::rig::init_capture(&dir, &plan, force)?;
    println!(
        "Wrote {} ({} photographs: {} checkerboard, {} bracket, {} pass(es) of {} frames{} over {} mm{}); next: lls capture run {}",
        path.display(),
        plan.steps().len() + (plan.exposures_per_frame() - 1) * plan.passes_deg.len() * plan.frames_per_pass(),
        plan.board_views,
        plan.bracket_s.len(),
        plan.passes_deg.len(),
        plan.frames_per_pass(),
        match plan.bracketed() {
            true => format!(" × {} exposures", plan.exposures_per_frame()),
            false => String::new(),
        },
        plan.length_mm,
        if plan.translucency { ", backlit and light box" } else { "" },
        path.display()
    );
    Ok(())
}

/// Runs the capture.
pub fn run_run(a: RunArgs, mp: &MultiProgress) -> Result<()> {
    if a.stage.is_some() || a.camera.is_some() {
        let mut plan = RigPlan::load(&a.dir)?;
        plan.stage = a.stage.clone().unwrap_or(plan.stage);
        plan.camera = a.camera.clone().unwrap_or(plan.camera);
        plan.save(&a.dir)?;
    }
    let pb = super::progress::bar(mp, 0, "capture");
    let opts = lls::rig::RunOptions {
        resume: a.resume,
        assume_yes: a.yes,
    };
    let t0 = std::time::Instant::now();
    let progress = |d: usize, n: usize| {
        pb.set_length(n as u64);
        pb.set_position(d as u64);
    };
    if let Some(maps) = &a.fit {
        let out = super::Output::new("fit", maps.clone(), a.force);
        out.apart_from(&[&a.dir])?;
        let dir = out.dir()?;
        let settings = lls::fit::FitSettings::default();
        let live = lls::rig::live_fit::run_capture_with_fit(&a.dir, opts, dir, &settings, &progress);
        pb.finish_and_clear();
        let live = live?;
        println!("{}", live.calibration);
        if let Some(why) = &live.refit {
            println!("Fitted again after the capture: {why}.");
        }
        println!(
            "Took {} photographs in {:.1} s ({} were already there); wrote {} {:.1} s after the last photograph (the streamed fit done {:.1} s after it).",
            live.run.taken,
            t0.elapsed().as_secs_f64() - live.after_last_frame_s,
            live.run.already,
            live.maps.display(),
            live.after_last_frame_s,
            live.streamed_fit_s
        );
        match &live.preview_error {
            None => println!(
                "Preview: {} ({} written while scanning, {:.2} s in all).",
                live.preview.display(),
                live.previews_while_scanning,
                live.preview_s
            ),
            Some(e) => println!("No preview ({e}); the maps are unaffected."),
        }
        return Ok(());
    }
    let report = lls::rig::run_capture(&a.dir, opts, &progress);
    pb.finish_and_clear();
    let report = report?;
    println!(
        "Took {} photographs in {:.1} s ({} were already there; {} in all). Next: lls calibrate all {} && lls fit {} --out maps/",
        report.taken,
        t0.elapsed().as_secs_f64(),
        report.already,
        report.total,
        a.dir.display(),
        a.dir.display()
    );
    Ok(())
}
