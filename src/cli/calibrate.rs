//! `lls calibrate`: the camera from checkerboards (§4.1), the response from a bracket, the
//! light's motion from the laser (§4.2), or all three from a capture's `[photographs]`.

use super::values::{pair, positive};
use super::Output;
use anyhow::{bail, Context, Result};
use clap::Subcommand;
use std::path::{Path, PathBuf};

/// What to calibrate.
#[derive(Subcommand)]
pub enum CalibrateCommand {
    /// Camera, response and light positions from the manifest's [photographs] and the frames,
    /// in that order, written into the manifest (then `lls fit` works).
    #[command(after_help = "Example:\n  lls calibrate all raw/ && lls fit raw/ --out maps/")]
    All {
        /// Capture folder (or its manifest).
        scan: PathBuf,
        /// Replace an existing calibration, response.txt and light positions.
        #[arg(long, short = 'f')]
        force: bool,
    },
    /// The camera (focal length, principal point, k1, k2, pose) from checkerboard photographs;
    /// the first defines the world frame (board on the light box, centred at the origin).
    #[command(
        allow_negative_numbers = true,
        after_help = "Examples:\n  lls calibrate camera cal/checkerboard.png --inner-corners 9x7 --square-mm 20 --manifest scan/\n  lls calibrate camera flat.png tilted-1.png tilted-2.png      # prints the [camera] table"
    )]
    Camera {
        /// Board photographs: the first flat on the light box, any others tilted.
        #[arg(required = true)]
        photos: Vec<PathBuf>,
        /// Inner corners along the board's x and z sides, COLSxROWS (squares − 1 each way).
        #[arg(long, alias = "squares", default_value = "9x7")]
        inner_corners: String,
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
        /// Also estimate the tangential distortion p1, p2 (reported with their σ; the manifest's
        /// camera model is radial, so they are not written into it).
        #[arg(long)]
        tangential: bool,
        /// Overlay PNG for the first photo (default: <photo>-corners.png beside each photo).
        #[arg(long)]
        overlay: Option<PathBuf>,
        /// Replace existing overlays and an existing calibration in the manifest.
        #[arg(long, short = 'f')]
        force: bool,
    },
    /// The light's motion l(t) from the laser line in every frame of a pass (§4.2), written into
    /// the capture manifest.
    #[command(after_help = "Example:\n  lls calibrate light scan/ --pass 0 --log gantry.txt")]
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
        #[arg(long, short = 'f')]
        force: bool,
    },
    /// The response curve (Debevec & Malik 1997) from an exposure bracket of a static scene.
    #[command(
        after_help = "Example:\n  lls calibrate response cal/bracket/frame_*.png --out scan/response.txt --manifest scan/"
    )]
    Response {
        /// The bracket's 8-bit photographs.
        #[arg(required = true)]
        photos: Vec<PathBuf>,
        /// Exposure times in the photos' order, e.g. 1/30,1/15,1/8 (default: times.txt beside
        /// the first photo, one per line, else each photo's EXIF ExposureTime).
        #[arg(long)]
        times: Option<String>,
        /// Curve file to write (linear values for codes evenly spaced over [0, 1]).
        #[arg(long, short = 'o')]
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
        /// Replace an existing curve file and plot.
        #[arg(long, short = 'f')]
        force: bool,
    },
}

/// Runs one calibration.
pub fn run(what: CalibrateCommand) -> Result<()> {
    match what {
        CalibrateCommand::All { scan, force } => all(&scan, force),
        CalibrateCommand::Camera {
            photos,
            inner_corners,
            square_mm,
            manifest,
            fix_principal_point,
            no_distortion,
            tangential,
            overlay,
            force,
        } => {
            let c = CameraCalibration::new(
                photos,
                &inner_corners,
                square_mm,
                manifest,
                (fix_principal_point, no_distortion, tangential),
                overlay,
                force,
            )?;
            camera(c)
        }
        CalibrateCommand::Light { scan, pass, log, force } => light(&scan, pass, log, force),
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
            let inputs: Vec<&Path> = photos.iter().map(PathBuf::as_path).collect();
            let (curve, plot_png) = (
                Output::new("out", out.clone(), force),
                Output::new("plot", plot.clone(), force),
            );
            super::outputs_apart(&[&curve, &plot_png], &inputs)?;
            curve.check_file()?;
            plot_png.check_file()?;
            positive("lambda", lambda, 1e4, "")?;
            if let Some(m) = &manifest {
                check_manifest_readable(m)?;
            }
            response(
                &photos,
                times.as_deref(),
                (&out, &plot),
                lambda,
                manifest.as_deref(),
                force,
            )
        }
    }
}

fn all(scan: &Path, force: bool) -> Result<()> {
    let report = lls::calibrate::session::calibrate_all(scan, force, &|_| {})?;
    println!(
        "{}\nWrote the camera, response and light positions into {}.",
        report.summary(),
        scan.display()
    );
    Ok(())
}

/// A validated `lls calibrate camera`.
struct CameraCalibration {
    photos: Vec<PathBuf>,
    board: lls::calibrate::BoardSpec,
    settings: lls::calibrate::CalibrationSettings,
    manifest: Option<PathBuf>,
    overlays: Vec<PathBuf>,
    force: bool,
}

impl CameraCalibration {
    fn new(
        photos: Vec<PathBuf>,
        inner_corners: &str,
        square_mm: f64,
        manifest: Option<PathBuf>,
        (fix_principal_point, no_distortion, tangential): (bool, bool, bool),
        overlay: Option<PathBuf>,
        force: bool,
    ) -> Result<Self> {
        let (cols, rows) = pair("inner-corners", inner_corners, 'x', 100)?;
        if cols < 2 || rows < 2 {
            bail!("--inner-corners: expected inner corners COLSxROWS, 2 to 100 each, found {inner_corners}");
        }
        if !(square_mm > 0.1 && square_mm < 1000.0) {
            bail!("--square-mm: expected 0.1 to 1000 mm, found {square_mm}");
        }
        let overlays: Vec<PathBuf> = photos
            .iter()
            .enumerate()
            .map(|(k, p)| match (&overlay, k) {
                (Some(o), 0) => o.clone(),
                _ => default_overlay(p),
            })
            .collect();
        let inputs: Vec<&Path> = photos.iter().map(PathBuf::as_path).collect();
        let outputs: Vec<Output> = overlays
            .iter()
            .map(|o| Output::new("overlay", o.clone(), force))
            .collect();
        super::outputs_apart(&outputs.iter().collect::<Vec<_>>(), &inputs)?;
        for o in &outputs {
            o.check_file()?;
        }
        if let Some(m) = &manifest {
            check_manifest_readable(m)?;
        }
        let board = lls::calibrate::BoardSpec {
            inner_cols: cols,
            inner_rows: rows,
            square_mm,
        };
        let settings = lls::calibrate::CalibrationSettings {
            board,
            fix_principal_point: fix_principal_point.then_some(true),
            estimate_distortion: no_distortion.then_some(false),
            tangential,
        };
        Ok(Self {
            photos,
            board,
            settings,
            manifest,
            overlays,
            force,
        })
    }
}

/// `<photo>-corners.png` beside the photograph.
fn default_overlay(photo: &Path) -> PathBuf {
    let stem = photo
        .file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_default();
    photo.with_file_name(format!("{stem}-corners.png"))
}

/// A manifest to be written into must exist and parse before any work (so a broken one writes
/// nothing).
fn check_manifest_readable(path: &Path) -> Result<()> {
    let file = if path.is_dir() {
        path.join(lls::capture::MANIFEST_NAME)
    } else {
        path.to_path_buf()
    };
    let text = std::fs::read_to_string(&file).with_context(|| format!("--manifest {}", file.display()))?;
    toml::from_str::<toml::Table>(&text)
        .map_err(|e| anyhow::anyhow!("--manifest {}: cannot parse manifest: {e}", file.display()))?;
    Ok(())
}

fn camera(c: CameraCalibration) -> Result<()> {
    let grays = lls::calibrate::photos::read_board_photos(&c.photos, "photos")?;
    let mut views = Vec::new();
    for (p, g) in c.photos.iter().zip(&grays) {
        views.push((p.clone(), lls::calibrate::detect_board(g, &c.board, p)?));
    }
    let cal = lls::calibrate::calibrate_camera(&views, grays[0].width(), grays[0].height(), &c.settings)?;
    println!("{}", cal.summary());
    for ((v, g), o) in cal.views.iter().zip(&grays).zip(&c.overlays) {
        lls::calibrate::overlay::write_overlay(o, g, v, &c.board)?;
        println!(
            "Wrote {} (green: detected corners, red: reprojected grid).",
            o.display()
        );
    }
    match &c.manifest {
        Some(m) => {
            let file = lls::calibrate::manifest::write_camera_into_manifest(m, &cal.camera, c.force)?;
            println!("Wrote the [camera] table into {}.", file.display());
        }
        None => println!("\n{}", lls::calibrate::manifest::camera_toml(&cal.camera)),
    }
    Ok(())
}

fn light(scan: &Path, pass: Option<usize>, log: Option<PathBuf>, force: bool) -> Result<()> {
    let capture = lls::calibrate::manifest::load_capture_for_light(scan)?;
    let passes: Vec<usize> = match pass {
        Some(p) if p >= capture.passes.len() => bail!(
            "--pass: expected 0 to {}, the capture has {} pass(es); found {p}",
            capture.passes.len().saturating_sub(1),
            capture.passes.len()
        ),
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
            print_log_check(&motion, capture.rig.laser_offset_mm, file, positions);
        }
        let file = lls::calibrate::manifest::write_light_into_manifest(scan, p, &motion, force)?;
        println!("Wrote the light positions of pass {p} into {}.", file.display());
    }
    Ok(())
}

/// How the gantry's own log agrees with the laser's positions.
fn print_log_check(motion: &lls::calibrate::light::LightMotion, laser_offset_mm: f64, file: &Path, positions: &[f64]) {
    match lls::calibrate::light::check_log(motion, laser_offset_mm, positions) {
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

fn response(
    photos: &[PathBuf],
    times: Option<&str>,
    (out, plot): (&Path, &Path),
    lambda: f64,
    manifest: Option<&Path>,
    force: bool,
) -> Result<()> {
    let (times_s, _) = lls::calibrate::response::bracket_times(photos, times)?;
    let images = lls::calibrate::response::read_bracket(photos, &times_s)?;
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
    lls::atomic::write_file(out, r.curve_file_text(&note).as_bytes())?;
    lls::plot::response::write_response_png(plot, &r, None)?;
    println!(
        "Recovered the response from {} photographs ({} sample pixels, weighted RMS {:.4} in ln units).",
        photos.len(),
        r.sample_pixels,
        r.rms_ln
    );
    println!("Wrote {} and {}.", out.display(), plot.display());
    if let Some(m) = manifest {
        let file = lls::calibrate::manifest::write_response_into_manifest(m, out, force)?;
        println!("Set camera.response to kind = \"table\" in {}.", file.display());
    }
    Ok(())
}
