//! The `lls` command line: a thin layer over the library (see `ARCHITECTURE.md`).

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand};
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use lls::atomic::{check_output_file, OutputDir};
use lls::capture::frames::FrameFormat;
use lls::capture::{Capture, Response};
use std::path::PathBuf;
use std::sync::Mutex;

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
        /// Replace an existing output folder.
        #[arg(long)]
        force: bool,
    },
    /// Render a capture folder with the virtual apparatus.
    Simulate {
        /// Built-in target.
        #[arg(long, default_value = "test-card")]
        target: String,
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
    /// Fit a capture folder and write the maps.
    Fit {
        /// Capture folder (with capture.toml).
        scan: PathBuf,
        #[arg(long)]
        out: PathBuf,
        /// Which pass to fit (index in the manifest).
        #[arg(long, default_value_t = 0)]
        pass: usize,
        /// Anchor grid of reflectance tables, CxR.
        #[arg(long, default_value = "4x4")]
        grid: String,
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
    /// Benchmarks (not tests): `lls bench relight`.
    Bench {
        /// What to benchmark: relight.
        what: String,
        /// Map size (square).
        #[arg(long, default_value_t = 2048)]
        size: usize,
        /// Frames to time.
        #[arg(long, default_value_t = 40)]
        frames: usize,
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

fn run(cli: Cli) -> Result<()> {
    let mp = MultiProgress::new();
    match cli.command {
        Command::Demo { out, force } => {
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
            let (path, reports) = lls::demo::run_demo(&out, force, &log, &progress)?;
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
            if target != "test-card" {
                bail!("--target: unknown target {target:?}; built-in targets: test-card");
            }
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
                ..Default::default()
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
            let sim = lls::simulate::simulate(&lls::simulate::TestCard::default(), &settings, scan_dir.path(), &|d| {
                pb.set_length(pb.length().unwrap_or(0).max(d));
                pb.set_position(d);
            })?;
            pb.finish_and_clear();
            lls::simulate::truth::write_truth(truth_dir.path(), &sim)?;
            let s = scan_dir.commit()?;
            let t = truth_dir.commit()?;
            println!("Wrote capture {} and ground truth {}.", s.display(), t.display());
        }
        Command::Fit {
            scan,
            out,
            pass,
            grid,
            force,
        } => {
            let (gw, gh) = parse_pair(&grid, "grid", 'x')?;
            if !(1..=64).contains(&gw) || !(1..=64).contains(&gh) {
                bail!("--grid: expected 1x1 to 64x64 anchors, found {grid}");
            }
            let capture = Capture::load(&scan)?;
            let dir = OutputDir::create(&out, force)?;
            let mut settings = lls::fit::FitSettings {
                pass,
                ..Default::default()
            };
            settings.tables.grid = (gw, gh);
            let pb = bar(&mp, 0, "fit");
            let fit = lls::fit::fit_capture(&capture, &settings, &|d, n| {
                pb.set_length(n);
                pb.set_position(d);
            })?;
            pb.finish_and_clear();
            lls::maps::io::write_maps(dir.path(), &fit.maps)?;
            lls::demo::write_fit_report(dir.path(), &fit.report)?;
            let path = dir.commit()?;
            let r = &fit.report;
            println!(
                "Fitted pass {} ({} frames): {} of {} pixels valid; calibration scale {:.4}, {:.4}, {:.4} from {} strip pixels.",
                r.pass, r.frames, r.valid_pixels, r.total_pixels, r.scale[0], r.scale[1], r.scale[2], r.strip_pixels
            );
            for (name, n) in &r.mask_counts {
                if *n > 0 {
                    println!("  {n} pixels: {name}");
                }
            }
            println!("Wrote {}.", path.display());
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
        Command::Bench { what, size, frames } => {
            if what != "relight" {
                bail!("bench: unknown benchmark {what:?}; available: relight");
            }
            if !(16..=8192).contains(&size) {
                bail!("--size: expected 16..=8192, found {size}");
            }
            let r = lls::render::bench::relight_fps(size, frames)?;
            println!(
                "relight {0}×{0}, one point light, {1} threads: {2:.1} frames/s ({3:.1} ms/frame; view prepared in {4:.2} s)",
                r.size,
                r.threads,
                r.fps,
                1000.0 / r.fps,
                r.prepare_s
            );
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
