//! `lls bench` (issue 6): the fit of a full-resolution capture against the floor of decoding its
//! frames once.
//!
//! A synthetic JPEG capture of the requested size is generated once (the virtual apparatus with
//! the benchmark's own fast shading, [`fast`]) into a folder outside the repository and reused by later
//! runs with the same shape. Then, on the same machine and thread pool: the decode-only time of
//! every frame of every pass (the same decoder and buffer reuse the fit uses, every thread taking
//! the next frame as soon as it is free: the floor), and the
//! fit itself as a child process (`lls fit`), whose report gives the time per stage and the
//! process's own peak resident memory.

pub mod fast;
pub mod restart;

pub use restart::copy_as_jpeg_with_restarts;

use crate::capture::raw::{read_raw, RawFrame};
use crate::capture::Capture;
use crate::simulate::{simulate_with, SimSettings, TestCard};
use crate::{LlsError, Result};
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The capture a benchmark runs on.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BenchSpec {
    /// Image width of the generated capture, pixels.
    pub width: u32,
    /// Image height of the generated capture, pixels.
    pub height: u32,
    /// Frames per pass.
    pub frames: usize,
    /// Passes, one per mounting angle of [`BenchSpec::betas`] (1 to 5).
    pub passes: usize,
    /// Render the laser line (the fit then takes its first look at the first pass).
    pub laser: bool,
    /// Version of the generator that wrote a capture (a capture from another is regenerated).
    #[serde(default)]
    pub generator: u32,
    /// The frames' format: `jpeg` (baseline, no restart markers, as the `image` crate writes),
    /// `jpeg-restart` (a restart marker every row of blocks: read by band), `tiff16` or `exr`
    /// (linear f32 in scanline blocks of one row: read by band).
    #[serde(default = "default_format")]
    pub format: String,
}

fn default_format() -> String {
    "jpeg".into()
}

/// The formats `lls bench --format` generates.
pub const FORMATS: [&str; 4] = ["jpeg", "jpeg-restart", "tiff16", "exr"];

/// The current generator's version.
pub const GENERATOR: u32 = 2;

impl BenchSpec {
    /// Mounting angles of the passes: ±15°, then 0°.
    pub fn betas(&self) -> Vec<f64> {
        [15.0, -15.0, 0.0, 30.0, -30.0][..self.passes.min(5)].to_vec()
    }
    /// Default folder for this shape (under the system's temporary directory).
    pub fn default_dir(&self) -> PathBuf {
        std::env::temp_dir().join(format!(
            "lls-bench-{}x{}-{}f-{}p{}{}",
            self.width,
            self.height,
            self.frames,
            self.passes,
            if self.laser { "-laser" } else { "" },
            match self.format.as_str() {
                "jpeg" => String::new(),
                f => format!("-{f}"),
            }
        ))
    }
    /// Checks the shape: 1 to 5 passes and 8 to 100 000 frames per pass (errors name the field).
    pub fn validate(&self) -> Result<()> {
        if !FORMATS.contains(&self.format.as_str()) {
            return Err(LlsError::setting(
                "format",
                format!("expected one of {}, found {:?}", FORMATS.join(", "), self.format),
            ));
        }
        if !(1..=5).contains(&self.passes) {
            return Err(LlsError::setting(
                "passes",
                format!("expected 1 to 5, found {}", self.passes),
            ));
        }
        if !(8..=100_000).contains(&self.frames) {
            return Err(LlsError::setting(
                "frames",
                format!("expected 8 to 100000, found {}", self.frames),
            ));
        }
        Ok(())
    }
}

const SPEC_FILE: &str = "bench-spec.toml";
/// Photon-like and read noise and albedo texture of the synthetic frames, chosen so that a
/// 3072×2048 frame encodes to ≈ 3 MB at q95 like a real camera's JPEG (see `docs/scale.md`).
const BENCH_NOISE: f64 = 0.02;
const BENCH_READ_NOISE: f64 = 0.002;
const BENCH_TEXTURE: f64 = 0.1;

/// Generates the capture into `dir` unless it already holds one of this shape. Returns whether
/// it was generated. `progress(done, total)` counts frames.
pub fn ensure_capture(spec: &BenchSpec, dir: &Path, progress: &(dyn Fn(u64, u64) + Sync)) -> Result<bool> {
    spec.validate()?;
    let marker = dir.join(SPEC_FILE);
    if let Ok(text) = std::fs::read_to_string(&marker) {
        if toml::from_str::<BenchSpec>(&text).ok().as_ref() == Some(spec)
            && dir.join(crate::capture::MANIFEST_NAME).is_file()
        {
            return Ok(false);
        }
    }
    let settings = SimSettings {
        width: spec.width,
        height: spec.height,
        frames: Some(spec.frames),
        spread_frames: true,
        betas_deg: spec.betas(),
        noise_rel: BENCH_NOISE,
        read_noise: BENCH_READ_NOISE,
        format: match spec.format.as_str() {
            "tiff16" => crate::capture::frames::FrameFormat::Tiff16,
            "exr" => crate::capture::frames::FrameFormat::Exr,
            "jpeg-restart" => crate::capture::frames::FrameFormat::JpegRestart,
            _ => crate::capture::frames::FrameFormat::Jpeg,
        },
        // EXR frames hold linear values.
        response: match spec.format.as_str() {
            "exr" => crate::capture::Response::Linear,
            _ => crate::capture::Response::Srgb,
        },
        laser: spec.laser,
        ..Default::default()
    };
    // Refused before the folder is touched.
    crate::simulate::check_machine_memory(&settings)?;
    // Only a benchmark capture of an older spec is replaced (never a folder lls did not make).
    if std::fs::symlink_metadata(dir).is_ok() {
        if !marker.is_file() && !crate::atomic::written_by_lls(dir) {
            return Err(LlsError::NotOurs {
                path: dir.to_path_buf(),
                marker: crate::atomic::MARKER,
                holds: format!("no {SPEC_FILE} of a benchmark capture"),
            });
        }
        std::fs::remove_dir_all(dir).map_err(|e| LlsError::io(dir, e))?;
    }
    std::fs::create_dir_all(dir).map_err(|e| LlsError::io(dir, e))?;
    let shading = fast::FastShading { texture: BENCH_TEXTURE };
    simulate_with(&TestCard::default(), &settings, &shading, dir, progress)?;
    // The generator's pages (205 bytes a pixel) go back to the machine before the floor and
    // the fit, which run beside this process.
    crate::retain::give_back();
    let text = toml::to_string(spec).map_err(|e| LlsError::setting("bench", e.to_string()))?;
    crate::atomic::write_file(&marker, text.as_bytes())?;
    Ok(true)
}

/// Decode-only time of every frame of every pass with no barrier between batches: each thread
/// takes the next frame as soon as it is done with one, into its own reused buffer (the
/// fastest this decoder reads the capture on these threads). Returns (seconds, frames, megapixels).
pub fn decode_floor(capture: &Capture) -> Result<(f64, usize, f64)> {
    let t = Instant::now();
    let mut frames = 0;
    let mut mp = 0.0;
    for pass in &capture.passes {
        let px: Vec<usize> = pass
            .frames
            .par_iter()
            .with_max_len(1)
            .map_init(RawFrame::default, |buf, path| -> Result<usize> {
                if crate::interrupted() {
                    return Err(LlsError::Interrupted);
                }
                *buf = read_raw(path, &capture.response, std::mem::take(buf), usize::MAX)?;
                Ok(buf.width * buf.height)
            })
            .collect::<Result<_>>()?;
        frames += px.len();
        mp += px.iter().sum::<usize>() as f64 / 1e6;
    }
    Ok((t.elapsed().as_secs_f64(), frames, mp))
}

/// Runs `lls fit` (the executable `exe`) on `scan` into `out` as a child process; returns its
/// wall-clock seconds and its report (`fit.toml`).
pub fn run_fit(exe: &Path, scan: &Path, out: &Path, extra: &[String]) -> Result<(f64, crate::maps::report::FitReport)> {
    let t = Instant::now();
    let status = std::process::Command::new(exe)
        .arg("fit")
        .arg(scan)
        .arg("--out")
        .arg(out)
        .arg("--force")
        .arg("--quiet")
        .args(extra)
        .status()
        .map_err(|e| LlsError::io(exe, e))?;
    let wall = t.elapsed().as_secs_f64();
    if !status.success() {
        return Err(LlsError::setting("bench", format!("`lls fit` failed ({status})")));
    }
    Ok((wall, crate::maps::report::read(out)?))
}
