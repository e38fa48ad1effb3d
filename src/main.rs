//! The `lls` command line: a thin layer over the library (see `ARCHITECTURE.md`).

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand};
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use lls::atomic::{check_output_file, OutputDir};
use lls::capture::frames::FrameFormat;
use lls::capture::{Capture, Response};
use std::path::PathBuf;
use std::sync::Mutex;

/// Freed blocks of a megabyte and more are kept for the next big allocations instead of being
/// handed back to the OS (`lls::retain`, cargo feature `retain`: fresh pages are dear on the
/// machines measured; peak RSS 2.16 → 2.24 GB, `docs/scale.md`).
#[cfg(feature = "retain")]
#[global_allocator]
static ALLOCATOR: lls::retain::Retaining = lls::retain::Retaining;

#[derive(Parser)]
#[command(
    name = "lls",
    version,
    about = "Linear Light Source Reflectometry (Gardner et al. 2003)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Simulate the built-in test card (clean and noisy), fit it, write maps, renders and a report.
    Demo {
        #[arg(long, default_value = "out/demo")]
        out: PathBuf,
        /// Run only the cases of one target: test-card or manuscript.
        #[arg(long)]
        only: Option<String>,
        /// Replace an existing output folder.
        #[arg(long)]
        force: bool,
    },
    /// Render a capture folder with the virtual apparatus.
    Simulate {
        /// Built-in target: test-card or manuscript.
        #[arg(long, default_value = "test-card")]
        target: String,
        /// Render the laser line into the frames (default: on for the manuscript).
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
        #[arg(long)]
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
        #[arg(long, allow_negative_numbers = true)]
        beta: Vec<f64>,
        /// Photon-like noise, as a fraction of the signal (0.01 = 1 %).
        #[arg(long, default_value_t = 0.0)]
        noise: f64,
        /// Read noise, as a fraction of full scale.
        #[arg(long, default_value_t = 0.0)]
        read_noise: f64,
        /// Frame format: png8, png16, tiff16, jpeg, exr.
        #[arg(long, default_value = "png16")]
        format: String,
        /// Encoding of integer frames: linear or srgb.
        #[arg(long, default_value = "linear")]
        response: String,
        /// Linear value of a white diffuse surface at t_d.
        #[arg(long, default_value_t = 0.7)]
        exposure: f64,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        #[arg(long)]
        force: bool,
    },
    /// Calibrate from photographs: the camera (checkerboard) or the response curve (bracket).
    Calibrate {
        #[command(subcommand)]
        what: CalibrateCommand,
    },
    /// Render calibration photographs with the virtual apparatus: checkerboard views (the first
    /// flat on the light box, the others propped up) and an exposure bracket, with their truth.
    SimulateCalibration {
        /// Output folder.
        #[arg(long)]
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
        #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
        k1: f64,
        #[arg(long, default_value_t = 1)]
        seed: u64,
        #[arg(long)]
        force: bool,
    },
    /// Fit a capture folder and write the maps.
    Fit {
        /// Capture folder (with capture.toml).
        scan: PathBuf,
        #[arg(long)]
        out: PathBuf,
        /// Fit only this pass (index in the manifest); default: all passes.
        #[arg(long)]
        pass: Option<usize>,
        /// Refit iterations with the recovered normals (§7.3); 0 disables.
        #[arg(long, default_value_t = 1)]
        refit: usize,
        /// Anchor grid of reflectance tables, CxR.
        #[arg(long, default_value = "3x3")]
        grid: String,
        /// Fit only the pixels of this rectangle, X0,Y0,W,H (put tiles together with `lls merge`).
        #[arg(long)]
        tile: Option<String>,
        /// Frames accumulated together (memory: a decoded frame each, and two per core that decoding runs ahead into).
        #[arg(long, default_value_t = 16)]
        batch: usize,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
        #[arg(long)]
        force: bool,
    },
    /// Put maps fitted in tiles (`lls fit --tile`) back together into one maps folder.
    Merge {
        /// The tiles' maps folders; together they must cover the image exactly once.
        tiles: Vec<PathBuf>,
        #[arg(long)]
        out: PathBuf,
        #[arg(long)]
        force: bool,
    },
    /// Render maps under point, directional and environment light (linear HDR; .exr, or .png in sRGB).
    Render {
        maps: PathBuf,
        /// X,Y,Z in mm (optionally ,I or ,R,G,B); repeat for several lights.
        #[arg(long = "point-light", allow_hyphen_values = true)]
        point_light: Vec<String>,
        /// Direction X,Y,Z towards the light (optionally ,E or ,R,G,B irradiance); repeatable.
        #[arg(long = "dir-light", allow_hyphen_values = true)]
        dir_light: Vec<String>,
        /// Environment: an equirectangular .hdr or .exr file, or `sky` / `builtin`.
        #[arg(long)]
        env: Option<String>,
        /// Multiplier of the environment's radiance.
        #[arg(long, default_value_t = 1.0)]
        env_scale: f32,
        /// camera (the capture camera) or top (orthographic, from above).
        #[arg(long, default_value = "camera")]
        view: String,
        /// Width in pixels of the top view (default: the maps' width).
        #[arg(long)]
        width: Option<usize>,
        #[arg(long)]
        out: PathBuf,
        /// Multiplier applied before sRGB encoding (PNG only).
        #[arg(long, default_value_t = 1.0)]
        exposure: f32,
        #[arg(long)]
        force: bool,
    },
    /// Export maps for other tools: glTF binary, 16-bit PNGs, an OpenLIME BRDF package.
    Export {
        maps: PathBuf,
        /// glTF 2.0 binary (.glb) of the surface with PBR textures.
        #[arg(long)]
        gltf: Option<PathBuf>,
        /// Folder of 16-bit PNGs of every map (with maps-png.json).
        #[arg(long)]
        maps_png: Option<PathBuf>,
        /// Folder with an OpenLIME BRDF-layer package (info.json, index.html, images/DeepZoom).
        #[arg(long)]
        openlime: Option<PathBuf>,
        /// OpenLIME gloss range α_min,α_max.
        #[arg(long, default_value = "0.01,0.5")]
        alpha_limits: String,
        /// Tile (DeepZoom) OpenLIME images larger than this many pixels on a side.
        #[arg(long, default_value_t = 2048)]
        tile_threshold: usize,
        #[arg(long)]
        force: bool,
    },
    /// Benchmarks (not tests): `lls bench [fit]` (fit vs decoding, memory) and `lls bench relight`.
    Bench {
        /// What to benchmark: fit (default) or relight.
        #[arg(default_value = "fit")]
        what: String,
        /// fit: frame size WxH (default 3072x2048); relight: map size N or NxN (default 2048).
        #[arg(long)]
        size: Option<String>,
        /// fit: frames per pass (default 400); relight: frames to time (default 40).
        #[arg(long)]
        frames: Option<usize>,
        /// fit: passes (±15°, then 0°).
        #[arg(long, default_value_t = 2)]
        passes: usize,
        /// fit: render and fit the laser line too (the fit's extra look at the first pass).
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
    },
    /// Serve an interactive WebGL2 viewer of a maps folder on 127.0.0.1 (Ctrl-C stops it).
    View {
        maps: PathBuf,
        /// Port on 127.0.0.1 (default: a free port chosen by the OS).
        #[arg(long)]
        port: Option<u16>,
    },
    /// Plot one pixel's reflectance trace with the fitted lobes (SVG).
    Trace {
        scan: PathBuf,
        #[arg(long)]
        maps: PathBuf,
        /// Pixel column,row.
        #[arg(long)]
        pixel: String,
        #[arg(long)]
        out: PathBuf,
        #[arg(long, default_value_t = 0)]
        pass: usize,
        #[arg(long)]
        force: bool,
    },
    /// Draw the reflectance table with μ and σ (PNG).
    Table {
        scan: PathBuf,
        #[arg(long)]
        out: PathBuf,
        /// Pixel column,row whose geometry the table is for (default: image centre).
        #[arg(long)]
        pixel: Option<String>,
        #[arg(long, default_value_t = 0)]
        pass: usize,
        /// Largest α shown.
        #[arg(long, default_value_t = 0.35)]
        alpha_max: f64,
        #[arg(long)]
        force: bool,
    },
}

#[derive(Subcommand)]
enum CalibrateCommand {
    /// Camera, response and light positions from the manifest's [photographs] and the frames,
    /// in that order, written into the manifest (then `lls fit` works).
    All {
        scan: PathBuf,
        /// Replace an existing calibration, response.txt and light positions.
        #[arg(long)]
        force: bool,
    },
    /// The camera (focal length, principal point, k1, k2, pose) from checkerboard photographs;
    /// the first defines the world frame (board on the light box, centred at the origin).
    Camera {
        /// Board photographs: the first flat on the light box, any others tilted.
        #[arg(required = true)]
        photos: Vec<PathBuf>,
        /// Inner corners along the board's x and z sides, COLSxROWS (squares − 1 each way).
        #[arg(long, default_value = "9x7")]
        squares: String,
        /// Side of one square, mm.
        #[arg(long, default_value_t = 20.0)]
        square_mm: f64,
        /// Capture manifest (or folder) whose [camera] table to write; without it, print it.
        #[arg(long)]
        manifest: Option<PathBuf>,
        /// Hold the principal point at the image centre (the default with fewer than 3 photos).
        #[arg(long)]
        fix_principal_point: bool,
        /// Do not estimate k1, k2 (estimated by default with 2 or more photos).
        #[arg(long)]
        no_distortion: bool,
        /// Overlay PNG for the first photo (default: <photo>-corners.png beside each photo).
        #[arg(long)]
        overlay: Option<PathBuf>,
        /// Replace existing overlays and an existing calibration in the manifest.
        #[arg(long)]
        force: bool,
    },
    /// The light's motion l(t) from the laser line in every frame of a pass (§4.2), written into
    /// the capture manifest.
    Light {
        /// Capture folder (or its manifest); the camera must be calibrated.
        scan: PathBuf,
        /// Index of the pass to calibrate (0-based; default all passes).
        #[arg(long)]
        pass: Option<usize>,
        /// Gantry step log to check against the laser: one position in mm per line, per frame.
        #[arg(long)]
        log: Option<PathBuf>,
        /// Replace light positions already in the manifest.
        #[arg(long)]
        force: bool,
    },
    /// The response curve (Debevec & Malik 1997) from an exposure bracket of a static scene.
    Response {
        /// The bracket's 8-bit photographs.
        #[arg(required = true)]
        photos: Vec<PathBuf>,
        /// Exposure times in the photos' order, e.g. 1/30,1/15,1/8 (default: times.txt beside
        /// the first photo, one per line, else each photo's EXIF ExposureTime).
        #[arg(long)]
        times: Option<String>,
        /// Curve file to write (linear values for codes evenly spaced over [0, 1]).
        #[arg(long)]
        out: PathBuf,
        /// Plot PNG (default: the curve file with .png).
        #[arg(long)]
        plot: Option<PathBuf>,
        /// Smoothness weight λ.
        #[arg(long, default_value_t = 3.0)]
        lambda: f64,
        /// Capture manifest whose camera.response to point at the curve (kind = "table").
        #[arg(long)]
        manifest: Option<PathBuf>,
        #[arg(long)]
        force: bool,
    },
}

fn main() {
    let _ = ctrlc::set_handler(lls::request_interrupt);
    if let Err(e) = run(Cli::parse()) {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

fn bar(mp: &MultiProgress, len: u64, msg: &str) -> ProgressBar {
    let pb = mp.add(ProgressBar::new(len));
    let style = ProgressStyle::with_template("{msg:24} [{bar:30}] {pos}/{len} frames {per_sec} eta {eta}")
        .unwrap()
        .progress_chars("=> ");
    pb.set_style(style);
    pb.set_message(msg.to_string());
    pb
}

fn parse_pair(s: &str, what: &str, sep: char) -> Result<(usize, usize)> {
    let parts: Vec<&str> = s.split(sep).collect();
    if parts.len() != 2 {
        bail!("--{what}: expected two integers separated by '{sep}', found {s:?}");
    }
    let a = parts[0].trim().parse().with_context(|| format!("--{what}: {s:?}"))?;
    let b = parts[1].trim().parse().with_context(|| format!("--{what}: {s:?}"))?;
    Ok((a, b))
}

/// `lls bench fit`: generate (or reuse) the synthetic capture, time decoding alone, then the fit
/// (`runs` times after one floor, or `pairs` times alternating with the floor).
fn bench_fit(
    mp: &MultiProgress,
    spec: &lls::bench::BenchSpec,
    dir: Option<PathBuf>,
    runs: usize,
    pairs: Option<usize>,
) -> Result<()> {
    let dir = dir.unwrap_or_else(|| spec.default_dir());
    let pb = bar(mp, 0, "generate capture");
    let made = lls::bench::ensure_capture(spec, &dir, &|d, n| {
        pb.set_length(n);
        pb.set_position(d);
    })?;
    pb.finish_and_clear();
    println!(
        "{} synthetic JPEG capture {}×{}, {} passes × {} frames{}: {}",
        if made { "Generated" } else { "Reusing" },
        spec.width,
        spec.height,
        spec.passes,
        spec.frames,
        if spec.laser { ", laser" } else { "" },
        dir.display()
    );
    let capture = Capture::load(&dir)?;
    let threads = rayon::current_num_threads();
    let floor = || -> Result<(f64, usize, Option<lls::fit::trace::ProcessUsage>)> {
        let before = lls::fit::trace::ProcessUsage::now();
        let (decode_s, frames, mp_total) = lls::bench::decode_floor(&capture)?;
        let used = lls::fit::trace::ProcessUsage::now()
            .zip(before)
            .map(|(a, b)| a.since(&b));
        println!(
            "decode only: {frames} frames in {decode_s:.2} s ({:.1} frames/s, {:.0} MP/s, {threads} threads)",
            frames as f64 / decode_s,
            mp_total / decode_s
        );
        if let Some(u) = used {
            println!(
                "CPU of the floor: {:.1} s user + {:.1} s system; {} minor page faults",
                u.cpu_user_s, u.cpu_system_s, u.minor_page_faults
            );
        }
        Ok((decode_s, frames, used))
    };
    let out = std::env::temp_dir().join(format!("lls-bench-maps-{}", std::process::id()));
    let exe = std::env::current_exe()?;
    // Rows per frame, for the share of rows the fit decoded.
    let rows = spec.height as usize;
    if let Some(pairs) = pairs {
        let mut ratios = Vec::new();
        for pair in 1..=pairs {
            let (decode_s, frames, used) = floor()?;
            let (fit_s, report) = lls::bench::run_fit(&exe, &dir, &out)?;
            let _ = std::fs::remove_dir_all(&out);
            let which = format!(" (pair {pair} of {pairs})");
            print_fit_run(&which, fit_s, decode_s, (frames, rows), used.as_ref(), &report);
            ratios.push(fit_s / decode_s);
        }
        let list: Vec<String> = ratios.iter().map(|r| format!("{r:.2}")).collect();
        let median = lls::metrics::median(&mut ratios);
        let noun = if pairs == 1 { "pair" } else { "pairs" };
        println!(
            "fit / floor over {pairs} {noun}: {} (median {median:.2})",
            list.join(", ")
        );
        return Ok(());
    }
    let (decode_s, frames, used) = floor()?;
    for run in 1..=runs.max(1) {
        let (fit_s, report) = lls::bench::run_fit(&exe, &dir, &out)?;
        let _ = std::fs::remove_dir_all(&out);
        let which = if runs > 1 {
            format!(" (run {run} of {runs})")
        } else {
            String::new()
        };
        print_fit_run(&which, fit_s, decode_s, (frames, rows), used.as_ref(), &report);
    }
    Ok(())
}

/// One fit's line and stages for `lls bench fit` (`frames` of the capture, each `height` rows;
/// `floor`: the CPU the floor used, to compare).
fn print_fit_run(
    which: &str,
    fit_s: f64,
    decode_s: f64,
    (frames, height): (usize, usize),
    floor: Option<&lls::fit::trace::ProcessUsage>,
    report: &toml::Table,
) {
    let num = |k: &str| {
        report
            .get(k)
            .and_then(|v| v.as_float().or_else(|| v.as_integer().map(|i| i as f64)))
    };
    println!("fit{which}: {fit_s:.2} s wall = {:.2} × decode-only", fit_s / decode_s);
    for (k, label) in [
        ("seconds_laser", "laser look at pass 1"),
        ("seconds_tables", "tables"),
        ("seconds_setup", "registration, accumulator set-up"),
        ("seconds_decode", "waiting for decoded frames"),
        ("seconds_accumulate", "accumulate (decoding alongside)"),
        ("seconds_fit", "estimates, normals, refit, residual"),
        ("seconds_write", "writing the maps"),
    ] {
        if let Some(v) = num(k) {
            println!("  {label:38} {v:8.2} s");
        }
    }
    if let Some(v) = num("frames_decoded") {
        // The fraction of the decoded frames' rows: a frame is decoded only as far down as the
        // fit needs it (baseline JPEG).
        let rows = num("frame_rows_decoded")
            .filter(|_| v > 0.0)
            .map(|r| format!(", {:.1} % of their rows", 100.0 * r / (v * height as f64)))
            .unwrap_or_default();
        println!("  frames decoded by the fit: {v} (capture has {frames}){rows}");
    }
    match num("peak_rss_mb") {
        Some(v) => println!("peak RSS of the fit: {:.0} MB ({:.2} GB)", v, v / 1024.0),
        None => println!("peak RSS of the fit: not reported by this OS"),
    }
    if let (Some(u), Some(s), Some(f)) = (
        num("cpu_seconds_user"),
        num("cpu_seconds_system"),
        num("minor_page_faults"),
    ) {
        println!("CPU of the fit: {u:.1} s user + {s:.1} s system; {f:.0} minor page faults");
        // Most of the fit's system time is its first touches of ≈ 2 GB: on a VM whose host
        // backs memory lazily a fault costs 1–50 µs from minute to minute (docs/scale.md).
        if f > 0.0 {
            println!("  system time per page fault: {:.1} µs", s / f * 1e6);
        }
        // Both keep every core busy, so their CPU seconds compare as their wall times would
        // without the system's share (on a VM that backs memory lazily, mostly first touches).
        if let Some(fl) = floor.filter(|fl| fl.cpu_user_s > 0.0) {
            println!(
                "  fit / floor in CPU seconds: user {:.2}, user + system {:.2}",
                u / fl.cpu_user_s,
                (u + s) / (fl.cpu_user_s + fl.cpu_system_s)
            );
        }
    }
}

fn run(cli: Cli) -> Result<()> {
    let mp = MultiProgress::new();
    match cli.command {
        Command::Demo { out, only, force } => {
            let bars: Mutex<Vec<(String, ProgressBar)>> = Mutex::new(Vec::new());
            let progress = |stage: &str, done: u64, total: u64| {
                let mut b = bars.lock().unwrap();
                if !b.iter().any(|(s, _)| s == stage) {
                    let pb = bar(&mp, total, stage);
                    b.push((stage.to_string(), pb));
                }
                let pb = &b.iter().find(|(s, _)| s == stage).unwrap().1;
                if total > 0 {
                    pb.set_length(total);
                } else {
                    pb.set_length(pb.length().unwrap_or(0).max(done));
                }
                pb.set_position(done);
            };
            let log = |s: &str| {
                let _ = mp.println(s);
            };
            let t = std::time::Instant::now();
            let (path, reports) = lls::demo::run_demo(&out, force, only.as_deref(), &log, &progress)?;
            for (_, pb) in bars.lock().unwrap().iter() {
                pb.finish_and_clear();
            }
            println!("{}", lls::demo::format_report(&reports));
            println!(
                "Wrote {} in {:.1} s (maps, renders, report.md).",
                path.display(),
                t.elapsed().as_secs_f64()
            );
        }
        Command::Simulate {
            target,
            laser,
            backlight,
            photographs_only,
            out,
            truth,
            size,
            fov,
            tilt,
            step,
            frames,
            beta,
            noise,
            read_noise,
            format,
            response,
            exposure,
            seed,
            force,
        } => {
            let (tgt, relief): (Box<dyn lls::simulate::Target>, bool) = match target.as_str() {
                "test-card" => (Box::new(lls::simulate::TestCard::default()), false),
                "manuscript" => (Box::new(lls::simulate::Manuscript::default()), true),
                other => bail!("--target: unknown target {other:?}; built-in targets: test-card, manuscript"),
            };
            let (w, h) = parse_pair(&size, "size", 'x')?;
            let format = FrameFormat::parse(&format)
                .with_context(|| format!("--format: expected png8, png16, tiff16, jpeg or exr, found {format:?}"))?;
            let response = match response.as_str() {
                "linear" => Response::Linear,
                "srgb" => Response::Srgb,
                other => bail!("--response: expected linear or srgb, found {other:?}"),
            };
            let settings = lls::simulate::SimSettings {
                width: w as u32,
                height: h as u32,
                fov_deg: fov,
                tilt_deg: tilt,
                step_mm: step,
                frames,
                betas_deg: if beta.is_empty() { vec![0.0] } else { beta },
                noise_rel: noise,
                read_noise,
                format,
                response,
                exposure,
                seed,
                laser: laser.unwrap_or(relief || photographs_only),
                backlight: backlight.unwrap_or(relief),
                ..Default::default()
            };
            let photos = lls::simulate::photographs::PhotographSettings::default();
            let settings = match photographs_only {
                true => lls::simulate::photographs::frame_settings(&settings, &photos),
                false => settings,
            };
            settings.validate()?;
            let truth = truth.unwrap_or_else(|| {
                let mut s = out.as_os_str().to_owned();
                s.push("-truth");
                PathBuf::from(s)
            });
            let scan_dir = OutputDir::create(&out, force)?;
            let truth_dir = OutputDir::create(&truth, force)?;
            let pb = bar(&mp, 0, "simulate");
            let sim = lls::simulate::simulate(tgt.as_ref(), &settings, scan_dir.path(), &|d| {
                pb.set_length(pb.length().unwrap_or(0).max(d));
                pb.set_position(d);
            })?;
            pb.finish_and_clear();
            if photographs_only {
                lls::simulate::photographs::write_photographs_only(scan_dir.path(), &settings, &photos)?;
            }
            lls::simulate::truth::write_truth(truth_dir.path(), &sim)?;
            let s = scan_dir.commit()?;
            let t = truth_dir.commit()?;
            println!("Wrote capture {} and ground truth {}.", s.display(), t.display());
        }
        Command::Calibrate { what } => calibrate(what)?,
        Command::SimulateCalibration {
            out,
            size,
            fov,
            distance,
            tilt,
            views,
            blur,
            noise,
            k1,
            seed,
            force,
        } => {
            let (w, h) = parse_pair(&size, "size", 'x')?;
            if !(1..=4).contains(&views) {
                bail!("--views: expected 1 to 4 board photographs, found {views}");
            }
            let rig = lls::simulate::SimSettings {
                width: w as u32,
                height: h as u32,
                fov_deg: fov,
                distance_mm: distance,
                tilt_deg: tilt,
                ..Default::default()
            };
            rig.validate()?;
            let settings = lls::simulate::checkerboard::CheckerboardSettings {
                camera: rig
                    .camera()
                    .with_distortion(lls::capture::RadialDistortion { k1, k2: 0.0 }),
                blur_px: blur,
                noise_rel: noise,
                seed,
                ..Default::default()
            };
            let dir = OutputDir::create(&out, force)?;
            let written = lls::simulate::calibration::write_calibration_set(dir.path(), &settings, views)?;
            let path = dir.commit()?;
            println!("Wrote {} ({written}).", path.display());
        }
        Command::Fit {
            scan,
            out,
            pass,
            refit,
            grid,
            tile,
            batch,
            quiet,
            force,
        } => {
            let (gw, gh) = parse_pair(&grid, "grid", 'x')?;
            if !(1..=64).contains(&gw) || !(1..=64).contains(&gh) {
                bail!("--grid: expected 1x1 to 64x64 anchors, found {grid}");
            }
            let tile = match &tile {
                Some(t) => Some(
                    lls::capture::PixelRect::parse(t)
                        .with_context(|| format!("--tile: expected X0,Y0,W,H with W, H > 0, found {t:?}"))?,
                ),
                None => None,
            };
            if !(1..=1024).contains(&batch) {
                bail!("--batch: expected 1 to 1024 frames, found {batch}");
            }
            let capture = Capture::load(&scan)?;
            let dir = OutputDir::create(&out, force)?;
            let mut settings = lls::fit::FitSettings {
                pass,
                refit_iterations: refit,
                tile,
                batch,
                ..Default::default()
            };
            settings.tables.grid = (gw, gh);
            let pb = if quiet {
                ProgressBar::hidden()
            } else {
                bar(&mp, 0, "fit")
            };
            let fit = lls::fit::fit_capture(&capture, &settings, &|d, n| {
                pb.set_length(n);
                pb.set_position(d);
            })?;
            pb.finish_and_clear();
            let t_write = std::time::Instant::now();
            #[cfg(feature = "retain")]
            lls::retain::give_back();
            lls::maps::io::write_maps(dir.path(), &fit.maps)?;
            if fit.maps.displacement_mm.is_some() {
                lls::maps::mesh::write_ply(&dir.path().join("surface.ply"), &fit.maps)?;
            }
            let mut fit = fit;
            // Writing the maps is part of the fit's memory and time.
            fit.report.peak_rss_mb = lls::fit::run::peak_rss_mb();
            if let Some(u) = lls::fit::trace::ProcessUsage::now() {
                fit.report.cpu_user_s = Some(u.cpu_user_s);
                fit.report.cpu_system_s = Some(u.cpu_system_s);
                fit.report.minor_page_faults = Some(u.minor_page_faults);
            }
            fit.report.write_s = t_write.elapsed().as_secs_f64();
            lls::fit::trace::trace_time("maps written", &t_write);
            lls::demo::write_fit_report(dir.path(), &fit.report)?;
            let path = dir.commit()?;
            let r = &fit.report;
            println!(
                "Fitted pass(es) {} ({:?} frames): {} of {} pixels valid; calibration scale {:.4}, {:.4}, {:.4} from {} strip pixels; normals: {}.",
                r.passes.join(", "), r.frames, r.valid_pixels, r.total_pixels, r.scale[0], r.scale[1], r.scale[2], r.strip_pixels, r.normals
            );
            for (name, n) in &r.mask_counts {
                if *n > 0 {
                    println!("  {n} pixels: {name}");
                }
            }
            println!("Wrote {}.", path.display());
        }
        Command::Merge { tiles, out, force } => {
            if tiles.is_empty() {
                bail!("merge: give the tiles' maps folders");
            }
            let dir = OutputDir::create(&out, force)?;
            let loaded: Vec<(PathBuf, lls::maps::Maps)> = tiles
                .iter()
                .map(|t| lls::maps::io::read_maps(t).map(|m| (t.clone(), m)))
                .collect::<std::result::Result<_, _>>()?;
            let merged = lls::maps::merge::merge_tiles(&loaded)?;
            lls::maps::io::write_maps(dir.path(), &merged)?;
            if merged.displacement_mm.is_some() {
                lls::maps::mesh::write_ply(&dir.path().join("surface.ply"), &merged)?;
            }
            let path = dir.commit()?;
            println!(
                "Merged {} tiles into {}×{} maps: {}.",
                loaded.len(),
                merged.width(),
                merged.height(),
                path.display()
            );
        }
        Command::Render {
            maps,
            point_light,
            dir_light,
            env,
            env_scale,
            view,
            width,
            out,
            exposure,
            force,
        } => {
            check_output_file(&out, force)?;
            let view = lls::render::View::parse(&view, width)?;
            let scene = lls::render::Scene::from_flags(&point_light, &dir_light, env.as_deref(), env_scale)?;
            let m = lls::maps::io::read_maps(&maps)?;
            let img = lls::render::render(&m, &scene, &view)?;
            lls::render::save_image(&out, &img, exposure)?;
            println!("Wrote {} ({}×{}).", out.display(), img.width, img.height);
        }
        Command::Export {
            maps,
            gltf,
            maps_png,
            openlime,
            alpha_limits,
            tile_threshold,
            force,
        } => {
            if gltf.is_none() && maps_png.is_none() && openlime.is_none() {
                bail!("export: give at least one of --gltf FILE.glb, --maps-png DIR, --openlime DIR");
            }
            let limits: Vec<f32> = alpha_limits
                .split(',')
                .map(|t| t.trim().parse::<f32>())
                .collect::<std::result::Result<_, _>>()
                .with_context(|| format!("--alpha-limits: expected α_min,α_max, found {alpha_limits:?}"))?;
            let [amin, amax] = limits[..] else {
                bail!("--alpha-limits: expected two numbers α_min,α_max, found {alpha_limits:?}");
            };
            if let Some(g) = &gltf {
                check_output_file(g, force)?;
            }
            for d in [&maps_png, &openlime].into_iter().flatten() {
                check_output_file(d, force)?;
            }
            let m = lls::maps::io::read_maps(&maps)?;
            if let Some(g) = &gltf {
                lls::export::gltf::write_glb(&m, g)?;
                println!("Wrote {}.", g.display());
            }
            if let Some(d) = &maps_png {
                lls::export::pngs::write_maps_png(&m, d, force)?;
                println!("Wrote {}.", d.display());
            }
            if let Some(d) = &openlime {
                let settings = lls::export::openlime::OpenLimeSettings {
                    alpha_limits: [amin, amax],
                    tile_threshold,
                };
                lls::export::openlime::write_openlime(&m, d, &settings, force)?;
                println!("Wrote {}.", d.display());
            }
        }
        Command::Bench {
            what,
            size,
            frames,
            passes,
            laser,
            dir,
            runs,
            pairs,
        } => {
            if pairs == Some(0) {
                bail!("--pairs: expected at least 1 pair of floor and fit, found 0");
            }
            if what == "fit" {
                let (w, h) = parse_pair(size.as_deref().unwrap_or("3072x2048"), "size", 'x')?;
                let spec = lls::bench::BenchSpec {
                    width: w as u32,
                    height: h as u32,
                    frames: frames.unwrap_or(400),
                    passes,
                    laser,
                    generator: lls::bench::GENERATOR,
                };
                return bench_fit(&mp, &spec, dir, runs, pairs);
            }
            if what != "relight" {
                bail!("bench: unknown benchmark {what:?}; available: fit, relight");
            }
            let size_s = size.unwrap_or_else(|| "2048".into());
            let size: usize = match size_s.split_once('x') {
                Some((a, b)) if a == b => a.parse().ok(),
                Some(_) => None,
                None => size_s.parse().ok(),
            }
            .with_context(|| format!("--size: relight maps are square, N or NxN; found {size_s:?}"))?;
            if !(16..=8192).contains(&size) {
                bail!("--size: expected 16..=8192, found {size}");
            }
            let r = lls::render::bench::relight_fps(size, frames.unwrap_or(40))?;
            println!(
                "relight {0}×{0}, one point light, {1} threads: {2:.1} frames/s ({3:.1} ms/frame; view prepared in {4:.2} s)",
                r.size,
                r.threads,
                r.fps,
                1000.0 / r.fps,
                r.prepare_s
            );
        }
        Command::View { maps, port } => {
            lls::view::serve(&maps, port, |addr| {
                println!("Viewing {} at http://{addr}/ (Ctrl-C to stop).", maps.display());
            })?;
            println!("Stopped.");
        }
        Command::Trace {
            scan,
            maps,
            pixel,
            out,
            pass,
            force,
        } => {
            check_output_file(&out, force)?;
            let pixel = parse_pair(&pixel, "pixel", ',')?;
            let capture = Capture::load(&scan)?;
            let m = lls::maps::io::read_maps(&maps)?;
            let report_path = maps.join("fit.toml");
            let text = std::fs::read_to_string(&report_path).with_context(|| format!("{}", report_path.display()))?;
            let v: toml::Value = toml::from_str(&text).with_context(|| format!("{}", report_path.display()))?;
            let scale: Vec<f64> = v
                .get("scale")
                .and_then(|s| s.as_array())
                .map(|a| a.iter().filter_map(|x| x.as_float()).collect())
                .unwrap_or_default();
            if scale.len() != 3 {
                bail!("{}: field `scale`: expected three numbers", report_path.display());
            }
            let data = lls::inspect::trace_data(&capture, &m, [scale[0], scale[1], scale[2]], pass, pixel)?;
            lls::plot::trace::write_trace_svg(&out, &data)?;
            println!("Wrote {}.", out.display());
        }
        Command::Table {
            scan,
            out,
            pixel,
            pass,
            alpha_max,
            force,
        } => {
            check_output_file(&out, force)?;
            let pixel = pixel.map(|p| parse_pair(&p, "pixel", ',')).transpose()?;
            let capture = Capture::load(&scan)?;
            let data = lls::inspect::table_data(&capture, pass, pixel, alpha_max)?;
            lls::plot::table::write_table_png(&out, &data)?;
            println!("Wrote {}.", out.display());
        }
    }
    Ok(())
}

fn calibrate(what: CalibrateCommand) -> Result<()> {
    match what {
        CalibrateCommand::All { scan, force } => {
            let report = lls::calibrate::session::calibrate_all(&scan, force, &|_| {})?;
            println!(
                "{}\nWrote the camera, response and light positions into {}.",
                report.summary(),
                scan.display()
            );
        }
        CalibrateCommand::Camera {
            photos,
            squares,
            square_mm,
            manifest,
            fix_principal_point,
            no_distortion,
            overlay,
            force,
        } => {
            let (cols, rows) = parse_pair(&squares, "squares", 'x')?;
            if cols < 2 || rows < 2 || cols > 100 || rows > 100 {
                bail!("--squares: expected inner corners COLSxROWS, 2 to 100 each, found {squares}");
            }
            if !(square_mm > 0.1 && square_mm < 1000.0) {
                bail!("--square-mm: expected 0.1 to 1000 mm, found {square_mm}");
            }
            let board = lls::calibrate::BoardSpec {
                inner_cols: cols,
                inner_rows: rows,
                square_mm,
            };
            let overlays: Vec<PathBuf> = photos
                .iter()
                .enumerate()
                .map(|(k, p)| match (&overlay, k) {
                    (Some(o), 0) => o.clone(),
                    _ => {
                        let stem = p
                            .file_stem()
                            .map(|s| s.to_string_lossy().to_string())
                            .unwrap_or_default();
                        p.with_file_name(format!("{stem}-corners.png"))
                    }
                })
                .collect();
            for o in &overlays {
                check_output_file(o, force)?;
            }
            let mut views = Vec::new();
            let mut grays = Vec::new();
            for p in &photos {
                let g = lls::calibrate::corners::read_gray(p)?;
                if let Some(first) = grays.first() {
                    let first: &image::GrayImage = first;
                    if first.dimensions() != g.dimensions() {
                        bail!(
                            "{}: {}×{} differs from {} ({}×{}): all board photographs must come from the same camera",
                            p.display(),
                            g.width(),
                            g.height(),
                            photos[0].display(),
                            first.width(),
                            first.height()
                        );
                    }
                }
                let d = lls::calibrate::detect_board(&g, &board, p)?;
                views.push((p.clone(), d));
                grays.push(g);
            }
            let settings = lls::calibrate::CalibrationSettings {
                board,
                fix_principal_point: fix_principal_point.then_some(true),
                estimate_distortion: no_distortion.then_some(false),
            };
            let cal = lls::calibrate::calibrate_camera(&views, grays[0].width(), grays[0].height(), &settings)?;
            println!("{}", cal.summary());
            for ((v, g), o) in cal.views.iter().zip(&grays).zip(&overlays) {
                lls::calibrate::overlay::write_overlay(o, g, v, &board)?;
                println!(
                    "Wrote {} (green: detected corners, red: reprojected grid).",
                    o.display()
                );
            }
            match manifest {
                Some(m) => {
                    let file = lls::calibrate::manifest::write_camera_into_manifest(&m, &cal.camera, force)?;
                    println!("Wrote the [camera] table into {}.", file.display());
                }
                None => println!("\n{}", lls::calibrate::manifest::camera_toml(&cal.camera)),
            }
        }
        CalibrateCommand::Light { scan, pass, log, force } => {
            let capture = lls::calibrate::manifest::load_capture_for_light(&scan)?;
            let passes: Vec<usize> = match pass {
                Some(p) => vec![p],
                None => (0..capture.passes.len()).collect(),
            };
            let log = log
                .map(|l| lls::calibrate::light::read_log(&l).map(|v| (l, v)))
                .transpose()?;
            for p in passes {
                let settings = lls::calibrate::light::LightSettings {
                    pass: p,
                    ..Default::default()
                };
                let motion = lls::calibrate::light::calibrate_light(&capture, &settings, &|_| {})?;
                println!("{}", motion.summary());
                if let Some((file, positions)) = &log {
                    match lls::calibrate::light::check_log(&motion, capture.rig.laser_offset_mm, positions) {
                        Some(c) => println!(
                            "Gantry log {}: {} frames, origin {:+.3} mm, disagreement RMS {:.3} mm, worst {:+.3} mm at frame {}.",
                            file.display(),
                            c.frames,
                            c.offset_mm,
                            c.rms_mm,
                            c.worst.1,
                            c.worst.0
                        ),
                        None => println!("Gantry log {}: no frame in common with the laser.", file.display()),
                    }
                }
                let file = lls::calibrate::manifest::write_light_into_manifest(&scan, p, &motion, force)?;
                println!("Wrote the light positions of pass {p} into {}.", file.display());
            }
        }
        CalibrateCommand::Response {
            photos,
            times,
            out,
            plot,
            lambda,
            manifest,
            force,
        } => {
            let plot = plot.unwrap_or_else(|| out.with_extension("png"));
            check_output_file(&out, force)?;
            check_output_file(&plot, force)?;
            let (times_s, _) = lls::calibrate::response::bracket_times(&photos, times.as_deref())?;
            if !(lambda > 0.0 && lambda < 1e4) {
                bail!("--lambda: expected a weight in (0, 10000), found {lambda}");
            }
            let images = lls::calibrate::response::read_bracket(&photos, &times_s)?;
            let settings = lls::calibrate::response::ResponseSettings {
                lambda,
                ..Default::default()
            };
            let r = lls::calibrate::response::recover_response(&images, &settings)?;
            let note = format!(
                "from {} photographs, {} sample pixels, λ = {lambda}",
                photos.len(),
                r.sample_pixels
            );
            lls::atomic::write_file(&out, r.curve_file_text(&note).as_bytes())?;
            lls::plot::response::write_response_png(&plot, &r, None)?;
            println!(
                "Recovered the response from {} photographs ({} sample pixels, weighted RMS {:.4} in ln units).",
                photos.len(),
                r.sample_pixels,
                r.rms_ln
            );
            println!("Wrote {} and {}.", out.display(), plot.display());
            if let Some(m) = manifest {
                let file = lls::calibrate::manifest::write_response_into_manifest(&m, &out, force)?;
                println!("Set camera.response to kind = \"table\" in {}.", file.display());
            }
        }
    }
    Ok(())
}
