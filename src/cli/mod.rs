//! The `lls` command line, a thin layer over the library (ripgrep's model): clap turns the
//! arguments into one `…Args` value per command, its `settings()` checks every flag (naming it
//! and what was expected) and turns it into one validated settings value, and a small `run`
//! hands that to the library. One file per command family; nothing here computes a result.

mod bench;
mod calibrate;
mod capture;
mod demo;
mod evaluate;
mod export;
mod fit;
mod inspect;
mod plan;
mod progress;
mod rectify;
mod render;
mod simulate;
mod values;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use indicatif::MultiProgress;
use lls::atomic::{check_apart, check_output_file, OutputDir, PendingFile};
use std::path::{Path, PathBuf};

#[derive(Parser)]
#[command(
    name = "lls",
    version,
    about = "Linear Light Source Reflectometry (Gardner et al. 2003)",
    after_help = "Start with `lls demo`; a capture goes `lls simulate` (or a rig) → `lls calibrate all` → `lls fit` → `lls render` / `lls export` / `lls view`.\nEach command's --help has examples."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Simulate the built-in targets, fit them, write maps, renders and a report.
    Demo(demo::DemoArgs),
    /// Render a capture folder with the virtual apparatus.
    Simulate(simulate::SimulateArgs),
    /// Calibrate from photographs: the camera (checkerboard), the response curve (bracket), the
    /// light's motion (laser), or all of them.
    Calibrate {
        #[command(subcommand)]
        what: calibrate::CalibrateCommand,
    },
    /// Drive a rig: `init` writes a capture plan, `run` photographs it (stage + camera), `run
    /// --resume` continues after a fault (docs/capture.md).
    Capture {
        #[command(subcommand)]
        what: capture::CaptureCommand,
    },
    /// Render calibration photographs with the virtual apparatus: checkerboard views (the first
    /// flat on the light box, the others propped up) and an exposure bracket, with their truth.
    SimulateCalibration(simulate::SimulateCalibrationArgs),
    /// Fit a capture folder and write the maps.
    Fit(fit::FitArgs),
    /// Resample maps onto the object's plane: a top view at a known scale, cropped to the object.
    Rectify(rectify::RectifyArgs),
    /// Put maps fitted in tiles (`lls fit --tile`) back together into one maps folder.
    Merge(fit::MergeArgs),
    /// Plan a capture, or a folder of captures, as a Slurm job: a job array of tiles and a merge
    /// per capture (`--slurm job/`); `--status job/` reports it.
    Plan(plan::PlanArgs),
    /// Render maps under point, directional and environment light (linear HDR; .exr, or .png in sRGB).
    Render(render::RenderArgs),
    /// Export maps for other tools: glTF binary, 16-bit PNGs or TIFFs, an OpenLIME BRDF package.
    Export(export::ExportArgs),
    /// Score maps against a simulated truth: the per-material table `lls demo` prints, relit PSNR.
    Evaluate(evaluate::EvaluateArgs),
    /// Benchmarks (not tests): `lls bench [fit]` (fit vs decoding, memory) and `lls bench relight`.
    Bench(bench::BenchArgs),
    /// Serve an interactive WebGL2 viewer of a maps folder on 127.0.0.1 (Ctrl-C stops it).
    View(inspect::ViewArgs),
    /// Plot one pixel's reflectance trace with the fitted lobes (SVG).
    Trace(inspect::TraceArgs),
    /// Draw the reflectance table with μ and σ (PNG).
    Table(inspect::TableArgs),
}

/// An output of a command: its flag (for messages), its path, and whether `--force` may replace
/// what lls wrote there before.
struct Output {
    flag: &'static str,
    path: PathBuf,
    force: bool,
}

impl Output {
    fn new(flag: &'static str, path: PathBuf, force: bool) -> Self {
        Self { flag, path, force }
    }

    /// The error's context: the flag that named this output.
    fn context(&self) -> String {
        format!("--{}", self.flag)
    }

    /// Refuses this output where it is, contains or lies inside one of `inputs`.
    fn apart_from(&self, inputs: &[&Path]) -> Result<()> {
        check_apart(&[&self.path], inputs).with_context(|| self.context())
    }

    /// Checks that the output file may be written (before any work).
    fn check_file(&self) -> Result<()> {
        check_output_file(&self.path, self.force).with_context(|| self.context())
    }

    /// Starts the output folder (before any work).
    fn dir(&self) -> Result<OutputDir> {
        OutputDir::create(&self.path, self.force).with_context(|| self.context())
    }

    /// Starts the output file, to be moved into place with the command's other outputs.
    fn pending_file(&self) -> Result<PendingFile> {
        PendingFile::create(&self.path, self.force).with_context(|| self.context())
    }
}

/// Refuses outputs that overlap one of `inputs` or each other, naming their flags.
fn outputs_apart(outputs: &[&Output], inputs: &[&Path]) -> Result<()> {
    for (k, a) in outputs.iter().enumerate() {
        a.apart_from(inputs)?;
        for b in &outputs[k + 1..] {
            check_apart(&[&a.path, &b.path], &[]).with_context(|| format!("--{} and --{}", a.flag, b.flag))?;
        }
    }
    Ok(())
}

/// Parses the arguments and runs the command; returns the process's exit code: 0 on success
/// (and for `--help`, `--version`), 1 for any error, flags included.
pub fn main() -> i32 {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() { 1 } else { 0 };
        }
    };
    match run(cli.command) {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("error: {e:#}");
            1
        }
    }
}

fn run(command: Command) -> Result<()> {
    let mp = MultiProgress::new();
    match command {
        Command::Demo(a) => demo::run(a, &mp),
        Command::Simulate(a) => simulate::run(a.settings()?, &mp),
        Command::Calibrate { what } => calibrate::run(what),
        Command::Capture { what } => match what {
            capture::CaptureCommand::Init(a) => capture::run_init((*a).settings()?),
            capture::CaptureCommand::Run(a) => capture::run_run(a, &mp),
        },
        Command::SimulateCalibration(a) => simulate::run_calibration(a.settings()?),
        Command::Fit(a) => fit::run(a.settings()?, &mp),
        Command::Rectify(a) => rectify::run(a.settings()?, &mp),
        Command::Merge(a) => fit::run_merge(a.settings()?),
        Command::Plan(a) => plan::run(a),
        Command::Render(a) => render::run(a.settings()?),
        Command::Export(a) => export::run(a.settings()?),
        Command::Evaluate(a) => evaluate::run(a.settings()?),
        Command::Bench(a) => bench::run(a.settings()?, &mp),
        Command::View(a) => inspect::run_view(a),
        Command::Trace(a) => inspect::run_trace(a.settings()?),
        Command::Table(a) => inspect::run_table(a.settings()?),
    }
}
