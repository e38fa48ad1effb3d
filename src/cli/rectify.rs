//! `lls rectify`: a camera-frame maps folder resampled onto the object's plane, top view at a
//! known scale (issue 21 §1; the library's `lls::rectify`).

use super::values::positive;
use super::{progress, Output};
use anyhow::{bail, Result};
use clap::Args;
use indicatif::{MultiProgress, ProgressBar};
use lls::rectify::{ObjectHints, RectifySettings};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

/// Resample maps onto the object's plane: a top view, +x right, −z up, at a known scale.
#[derive(Args)]
#[command(
    allow_negative_numbers = true,
    after_help = "The default region is the object: the capture's [object] region_mm (lls simulate writes it), else the surface the camera sees minus the diffuse calibration strip and what the fit masked \"no surface\"; the capture is the maps' `source` folder, and without it the valid pixels' bounding box. Filtering per map: docs/maps-format.md.\n\nExamples:\n  lls rectify maps/ --out obj/                          # the object at the capture's finest ground resolution\n  lls rectify maps/ -o obj/ --mm-per-px 0.1\n  lls rectify maps/ -o obj/ --region -40,-64,40,64 --mm-per-px 0.25\n  lls fit scan/ -o maps/ --rectify 0.1                  # fit and rectify: maps/rectified/"
)]
pub struct RectifyArgs {
    /// Camera-frame maps folder (from `lls fit` or `lls merge`) to rectify.
    maps: PathBuf,
    /// Rectified maps folder to write (a maps folder whose maps.toml has a [rectified] table).
    #[arg(long, short = 'o')]
    out: PathBuf,
    /// Texel size, mm (default: the capture's finest ground resolution over the region).
    #[arg(long, value_name = "MM")]
    mm_per_px: Option<f64>,
    /// The rectangle X0,Z0,X1,Z1 of the object's plane to keep, world mm (default: the object).
    #[arg(long, value_name = "X0,Z0,X1,Z1", allow_hyphen_values = true)]
    region: Option<String>,
    /// No progress bar.
    #[arg(long, short = 'q')]
    quiet: bool,
    /// Replace a folder that lls wrote before.
    #[arg(long, short = 'f')]
    force: bool,
}

/// A validated `lls rectify`.
pub struct Rectify {
    maps: PathBuf,
    settings: RectifySettings,
    quiet: bool,
    out: Output,
}

/// `--mm-per-px`'s largest value, mm.
pub const MAX_MM_PER_PX: f64 = 1000.0;

/// `--rectify` / `--mm-per-px`: a texel size above 0 and at most [`MAX_MM_PER_PX`] mm.
pub fn texel_mm(flag: &str, v: f64) -> Result<f64> {
    positive(flag, v, MAX_MM_PER_PX, " mm")?;
    Ok(v)
}

/// `--region X0,Z0,X1,Z1`: four finite numbers (mm) with X0 < X1 and Z0 < Z1.
fn region(s: &str) -> Result<[f64; 4]> {
    let v: Vec<f64> = s
        .split(',')
        .map(|t| t.trim().parse::<f64>())
        .collect::<std::result::Result<_, _>>()
        .unwrap_or_default();
    match <[f64; 4]>::try_from(v) {
        Ok(r) if r.iter().all(|x| x.is_finite()) && r[0] < r[2] && r[1] < r[3] => Ok(r),
        _ => bail!("--region: expected X0,Z0,X1,Z1 in mm with X0 < X1 and Z0 < Z1, found {s:?}"),
    }
}

impl RectifyArgs {
    /// The flags checked: the texel size, the region, the output apart from the input.
    pub fn settings(self) -> Result<Rectify> {
        let settings = RectifySettings {
            mm_per_px: self.mm_per_px.map(|v| texel_mm("mm-per-px", v)).transpose()?,
            region_mm: self.region.as_deref().map(region).transpose()?,
        };
        let out = Output::new("out", self.out, self.force);
        out.apart_from(&[&self.maps])?;
        Ok(Rectify {
            maps: self.maps,
            settings,
            quiet: self.quiet,
            out,
        })
    }
}

/// A progress callback that shows a bar (`label`, rows) once the work has taken a second.
pub fn late_bar<'a>(mp: &'a MultiProgress, label: &'a str, quiet: bool) -> impl Fn(u64, u64) + Sync + 'a {
    let start = Instant::now();
    let bar: Mutex<Option<ProgressBar>> = Mutex::new(None);
    move |done, total| {
        if quiet || start.elapsed().as_secs_f64() < 1.0 {
            return;
        }
        let mut b = bar.lock().unwrap_or_else(|e| e.into_inner());
        let pb = b.get_or_insert_with(|| progress::bar(mp, total, label));
        progress::update(pb, done, total);
        if done >= total {
            pb.finish_and_clear();
        }
    }
}

/// Reads the maps, rectifies them and writes the folder, then says what it wrote.
pub fn run(r: Rectify, mp: &MultiProgress) -> Result<()> {
    let maps = lls::maps::io::read_maps(&r.maps)?;
    if maps.rectified.is_some() {
        bail!("{}: these maps are rectified already", r.maps.display());
    }
    let source = PathBuf::from(&maps.source);
    let hints = ObjectHints::from_source(&source)?;
    if source.join(lls::capture::MANIFEST_NAME).is_file() {
        // The capture the region comes from is an input too.
        r.out.apart_from(&[source.as_path()])?;
    }
    let dir = r.out.dir()?;
    let t0 = Instant::now();
    let rect = lls::rectify::rectify(&maps, &r.settings, &hints, &late_bar(mp, "rectify", r.quiet))?;
    lls::maps::io::write_maps(dir.path(), &rect)?;
    let path = dir.commit()?;
    print_rectified(&path, &rect, &hints, t0.elapsed().as_secs_f64());
    Ok(())
}

/// One line: where, how many texels of what size over which region, from what, in how long.
pub fn print_rectified(path: &Path, m: &lls::maps::Maps, hints: &ObjectHints, seconds: f64) {
    let Some(g) = lls::rectify::Grid::of(m) else { return };
    let [x0, z0, x1, z1] = g.rectified.region_mm(g.width, g.height);
    let valid = m.mask.iter().filter(|&&b| lls::maps::mask::is_valid(b)).count();
    let from = match &hints.manifest {
        Some(p) => format!("object from {}", p.display()),
        None => "no capture found: the valid pixels' bounding box".into(),
    };
    println!(
        "Wrote {}: {}×{} texels of {:.4} mm over x {x0:.2}..{x1:.2}, z {z0:.2}..{z1:.2} mm ({from}); {valid} texels valid; {seconds:.2} s.",
        path.display(),
        g.width,
        g.height,
        g.rectified.mm_per_px
    );
}
