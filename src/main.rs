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
    /// Render maps under point lights (linear HDR; .exr, or .png in sRGB).
    Render {
        maps: PathBuf,
        /// X,Y,Z in mm (optionally ,I or ,R,G,B); repeat for several lights.
        #[arg(long = "point-light", required = true, allow_hyphen_values = true)]
        point_light: Vec<String>,
        #[arg(long)]
        out: PathBuf,
        /// Multiplier applied before sRGB encoding (PNG only).
        #[arg(long, default_value_t = 1.0)]
        exposure: f32,
        #[arg(long)]
        force: bool,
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
            out,
            exposure,
            force,
        } => {
            check_output_file(&out, force)?;
            let lights = point_light
                .iter()
                .map(|s| lls::render::parse_point_light(s))
                .collect::<lls::Result<Vec<_>>>()?;
            let m = lls::maps::io::read_maps(&maps)?;
            let img = lls::render::render_point_lights(&m, &lights);
            let ext = out
                .extension()
                .and_then(|e| e.to_str())
                .unwrap_or("")
                .to_ascii_lowercase();
            match ext.as_str() {
                "exr" => lls::maps::io::write_rgb_exr(&out, m.width(), m.height(), &img)?,
                "png" => lls::maps::io::write_png_srgb(&out, m.width(), m.height(), &img, exposure)?,
                _ => bail!("--out: expected a .exr or .png file, found {}", out.display()),
            }
            println!("Wrote {}.", out.display());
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
