//! `lls bench`: benchmarks, not tests — the fit against decoding alone (time, stages, memory) and
//! relighting's frame rate (`docs/scale.md`, `docs/figures.md`).

use super::progress;
use super::values::{count_in, size};
use anyhow::{Context, Result};
use clap::{Args, ValueEnum};
use indicatif::MultiProgress;
use lls::bench::BenchSpec;
use lls::capture::Capture;
use lls::fit::trace::ProcessUsage;
use lls::maps::report::FitReport;
use std::path::PathBuf;

/// Which benchmark.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum BenchWhat {
    /// The fit against decoding the frames alone.
    Fit,
    /// Relighting's frame rate.
    Relight,
}

/// Benchmarks (not tests): `lls bench [fit]` (fit vs decoding, memory) and `lls bench relight`.
#[derive(Args)]
#[command(
    after_help = "Examples:\n  lls bench --size 3072x2048 --frames 400 --passes 2 --pairs 3\n  lls bench relight --size 2048"
)]
pub struct BenchArgs {
    /// What to benchmark.
    #[arg(value_enum, default_value = "fit")]
    what: BenchWhat,
    /// fit: frame size WxH (default 3072x2048); relight: map size N or NxN (default 2048).
    #[arg(long)]
    size: Option<String>,
    /// fit: frames per pass (default 400); relight: frames to time (default 40).
    #[arg(long)]
    frames: Option<usize>,
    /// fit: passes (±15°, then 0°).
    #[arg(long, default_value_t = 2)]
    passes: usize,
    /// fit: render and fit the laser line too (the fit's extra look at each pass).
    #[arg(long)]
    laser: bool,
    /// fit: folder of the generated capture (default: the system temp folder); kept and
    /// reused by later runs of the same shape.
    #[arg(long)]
    dir: Option<PathBuf>,
    /// fit: run the fit this many times after the floor, each reported (on a VM whose host
    /// backs memory lazily the first run also pays for fresh pages; see docs/scale.md).
    #[arg(long, default_value_t = 1)]
    runs: usize,
    /// fit: measure the floor and the fit alternately this many times and report each pair's
    /// ratio and their median (for a host whose speed drifts between minutes); instead of
    /// one floor before `--runs` fits.
    #[arg(long)]
    pairs: Option<usize>,
    /// fit: the frames' format: jpeg (baseline, no restart markers), jpeg-restart (a restart
    /// marker every row of blocks), tiff16 or exr (linear float, scanline blocks).
    #[arg(long, default_value = "jpeg")]
    format: String,
    /// fit: the fit's memory budget (`lls fit --max-memory`), e.g. 8G.
    #[arg(long, value_name = "SIZE")]
    max_memory: Option<String>,
    /// fit: frames the fit accumulates together (`lls fit --batch`).
    #[arg(long, value_name = "N")]
    batch: Option<usize>,
}

/// A validated `lls bench`.
pub enum Bench {
    /// The fit benchmark: the capture's shape, its folder, and how to alternate.
    Fit {
        spec: BenchSpec,
        dir: PathBuf,
        schedule: Schedule,
        /// Flags passed on to `lls fit`.
        fit_flags: Vec<String>,
    },
    /// The relighting benchmark: map side and frames timed.
    Relight { size: usize, frames: usize },
}

/// How floors and fits are timed.
#[derive(Clone, Copy)]
pub enum Schedule {
    /// One floor, then this many fits.
    Runs(usize),
    /// This many alternated pairs of floor and fit.
    Pairs(usize),
}

impl BenchArgs {
    /// The flags checked and turned into one benchmark.
    pub fn settings(self) -> Result<Bench> {
        match self.what {
            BenchWhat::Fit => {
                let (width, height) = size("size", self.size.as_deref().unwrap_or("3072x2048"), 65_536)?;
                let schedule = match self.pairs {
                    Some(p) => {
                        count_in("pairs", p, 1, 1000, "pairs of floor and fit")?;
                        Schedule::Pairs(p)
                    }
                    None => {
                        count_in("runs", self.runs, 1, 1000, "runs")?;
                        Schedule::Runs(self.runs)
                    }
                };
                let spec = BenchSpec {
                    width,
                    height,
                    frames: self.frames.unwrap_or(400),
                    passes: self.passes,
                    laser: self.laser,
                    generator: lls::bench::GENERATOR,
                    format: self.format,
                };
                spec.validate()?;
                let dir = self.dir.unwrap_or_else(|| spec.default_dir());
                let mut fit_flags = match self.max_memory {
                    Some(m) => {
                        if lls::fit::budget::parse_size(&m).is_none() {
                            anyhow::bail!("--max-memory: expected a size such as 8G or 512M, found {m:?}");
                        }
                        vec!["--max-memory".to_string(), m]
                    }
                    None => Vec::new(),
                };
                if let Some(n) = self.batch {
                    count_in("batch", n, 1, 1024, "frames")?;
                    fit_flags.extend(["--batch".to_string(), n.to_string()]);
                }
                Ok(Bench::Fit {
                    spec,
                    dir,
                    schedule,
                    fit_flags,
                })
            }
            BenchWhat::Relight => {
                let text = self.size.unwrap_or_else(|| "2048".into());
                let side: usize = match text.split_once('x') {
                    Some((a, b)) if a == b => a.parse().ok(),
                    Some(_) => None,
                    None => text.parse().ok(),
                }
                .with_context(|| format!("--size: relight maps are square, N or NxN; found {text:?}"))?;
                count_in("size", side, 16, 8192, "pixels a side")?;
                let frames = self.frames.unwrap_or(40);
                count_in("frames", frames, 1, 100_000, "frames")?;
                Ok(Bench::Relight { size: side, frames })
            }
        }
    }
}

/// Runs the benchmark and prints its figures.
pub fn run(b: Bench, mp: &MultiProgress) -> Result<()> {
    match b {
        Bench::Fit {
            spec,
            dir,
            schedule,
            fit_flags,
        } => fit(mp, &spec, dir, schedule, &fit_flags),
        Bench::Relight { size, frames } => {
            let r = lls::render::bench::relight_fps(size, frames)?;
            println!(
                "relight {0}×{0}, one point light, {1} threads: {2:.1} frames/s ({3:.1} ms/frame; view prepared in {4:.2} s)",
                r.size,
                r.threads,
                r.fps,
                1000.0 / r.fps,
                r.prepare_s
            );
            Ok(())
        }
    }
}

/// A decode-only floor: its seconds, frames and CPU.
struct Floor {
    decode_s: f64,
    frames: usize,
    used: Option<ProcessUsage>,
}

/// Generates (or reuses) the synthetic capture, then times floors and fits by `schedule`.
fn fit(mp: &MultiProgress, spec: &BenchSpec, dir: PathBuf, schedule: Schedule, fit_flags: &[String]) -> Result<()> {
    let pb = progress::bar(mp, 0, "generate capture");
    let made = lls::bench::ensure_capture(spec, &dir, &|d, n| {
        pb.set_length(n);
        pb.set_position(d);
    })?;
    pb.finish_and_clear();
    println!(
        "{} synthetic {} capture {}×{}, {} passes × {} frames{}: {}",
        if made { "Generated" } else { "Reusing" },
        spec.format,
        spec.width,
        spec.height,
        spec.passes,
        spec.frames,
        if spec.laser { ", laser" } else { "" },
        dir.display()
    );
    let capture = Capture::load(&dir)?;
    let out = std::env::temp_dir().join(format!("lls-bench-maps-{}", std::process::id()));
    let exe = std::env::current_exe()?;
    let rows = spec.height as usize;
    let fit_once = |which: &str, floor: &Floor| -> Result<f64> {
        let (fit_s, report) = lls::bench::run_fit(&exe, &dir, &out, fit_flags)?;
        let _ = std::fs::remove_dir_all(&out);
        print_fit_run(which, fit_s, floor, rows, &report);
        Ok(fit_s / floor.decode_s)
    };
    match schedule {
        Schedule::Pairs(pairs) => {
            let mut ratios = Vec::new();
            for pair in 1..=pairs {
                let floor = decode_floor(&capture)?;
                ratios.push(fit_once(&format!(" (pair {pair} of {pairs})"), &floor)?);
            }
            let list: Vec<String> = ratios.iter().map(|r| format!("{r:.2}")).collect();
            let median = lls::metrics::median(&mut ratios);
            let noun = if pairs == 1 { "pair" } else { "pairs" };
            println!(
                "fit / floor over {pairs} {noun}: {} (median {median:.2})",
                list.join(", ")
            );
        }
        Schedule::Runs(runs) => {
            let floor = decode_floor(&capture)?;
            for run in 1..=runs {
                let which = if runs > 1 {
                    format!(" (run {run} of {runs})")
                } else {
                    String::new()
                };
                fit_once(&which, &floor)?;
            }
        }
    }
    Ok(())
}

/// Times decoding every frame alone and prints it.
fn decode_floor(capture: &Capture) -> Result<Floor> {
    let threads = rayon::current_num_threads();
    let before = ProcessUsage::now();
    let (decode_s, frames, mp_total) = lls::bench::decode_floor(capture)?;
    let used = ProcessUsage::now().zip(before).map(|(a, b)| a.since(&b));
    println!(
        "decode only: {frames} frames in {decode_s:.2} s ({:.1} frames/s, {:.0} MP/s, {threads} threads)",
        frames as f64 / decode_s,
        mp_total / decode_s
    );
    if let Some(u) = &used {
        println!(
            "CPU of the floor: {:.1} s user + {:.1} s system; {} minor page faults",
            u.cpu_user_s, u.cpu_system_s, u.minor_page_faults
        );
    }
    Ok(Floor { decode_s, frames, used })
}

/// One fit's line and stages (the capture's frames each `rows` rows; the floor's CPU to compare).
fn print_fit_run(which: &str, fit_s: f64, floor: &Floor, rows: usize, r: &FitReport) {
    println!(
        "fit{which}: {fit_s:.2} s wall = {:.2} × decode-only",
        fit_s / floor.decode_s
    );
    for (v, label) in [
        (r.laser_s, "laser looks (each pass)"),
        (r.tables_s, "tables"),
        (r.setup_s, "registration, accumulator set-up"),
        (r.decode_s, "waiting for decoded frames"),
        (r.accumulate_s, "accumulate (decoding alongside)"),
        (r.fit_s, "estimates, normals, refit, residual"),
        (r.write_s, "writing the maps"),
    ] {
        println!("  {label:38} {v:8.2} s");
    }
    // The fraction of the decoded frames' rows: a frame is decoded only as far down as the fit
    // needs it (baseline JPEG).
    let share = match r.frames_decoded {
        0 => String::new(),
        n => format!(
            ", {:.1} % of their rows",
            100.0 * r.frame_rows_decoded as f64 / (n as f64 * rows as f64)
        ),
    };
    println!(
        "  frames decoded by the fit: {} (capture has {}){share}",
        r.frames_decoded, floor.frames
    );
    if let Some(m) = &r.memory {
        println!(
            "  rows decoded: {} = {:.1} % of one whole decode of the capture ({} rows; {}, read {}); {} band(s) of {} rows",
            r.frame_rows_decoded,
            100.0 * r.frame_rows_decoded as f64 / m.rows_whole_decode.max(1) as f64,
            m.rows_whole_decode,
            m.frame_format,
            m.row_access,
            m.bands,
            m.band_rows
        );
        println!(
            "  memory budget {:.0} MB ({}), planned peak {:.0} MB",
            m.budget_mb, m.budget_source, m.planned_peak_mb
        );
    }
    match r.peak_rss_mb {
        Some(v) => println!("peak RSS of the fit: {:.0} MB ({:.2} GB)", v, v / 1024.0),
        None => println!("peak RSS of the fit: not reported by this OS"),
    }
    print_fit_cpu(r, floor);
}

/// The fit's CPU against the floor's (both keep every core busy, so their CPU seconds compare as
/// their wall times would without the system's share).
fn print_fit_cpu(r: &FitReport, floor: &Floor) {
    let (Some(u), Some(s), Some(f)) = (r.cpu_user_s, r.cpu_system_s, r.minor_page_faults) else {
        return;
    };
    println!("CPU of the fit: {u:.1} s user + {s:.1} s system; {f} minor page faults");
    // Most of the fit's system time is its first touches of ≈ 2 GB: on a VM whose host backs
    // memory lazily a fault costs 1–50 µs from minute to minute (docs/scale.md).
    if f > 0 {
        println!("  system time per page fault: {:.1} µs", s / f as f64 * 1e6);
    }
    if let Some(fl) = floor.used.as_ref().filter(|fl| fl.cpu_user_s > 0.0) {
        println!(
            "  fit / floor in CPU seconds: user {:.2}, user + system {:.2}",
            u / fl.cpu_user_s,
            (u + s) / (fl.cpu_user_s + fl.cpu_system_s)
        );
    }
}
