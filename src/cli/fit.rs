//! `lls fit` (a capture into maps, §6–§8) and `lls merge` (tiles back into one maps folder).

use super::values::{count_in, pair, ModelArg};
use super::{progress, Output};
use anyhow::{bail, Context, Result};
use clap::Args;
use indicatif::{MultiProgress, ProgressBar};
use lls::capture::Capture;
use std::path::{Path, PathBuf};

/// Fit a capture folder and write the maps.
#[derive(Args)]
#[command(
    allow_negative_numbers = true,
    after_help = "Examples:\n  lls fit scan/ --out maps/\n  lls fit scan/ --out maps-ggx/ --model ggx        # fit GGX lobes (glTF's) instead of eq. 1\n  lls fit scan/ --out maps/ --model ward,ggx      # both from one pass: maps/ward/, maps/ggx/, maps/choice.png, maps/models.toml\n  lls fit scan/ --out maps/ --rectify 0.1         # also maps/rectified/: the object, top view, 0.1 mm texels\n  lls fit ms/ --out ms-flat/ --refit 0          # without the §7.3 refit\n  lls fit scan/ --out tiles/top --tile 0,0,3072,1024"
)]
pub struct FitArgs {
    /// Capture folder (with capture.toml).
    scan: PathBuf,
    /// Maps folder to write (EXR maps, PNG previews, maps.toml, fit.toml).
    #[arg(long, short = 'o')]
    out: PathBuf,
    /// Fit only this pass (index in the manifest); default: all passes.
    #[arg(long)]
    pass: Option<usize>,
    /// Refit iterations with the recovered normals (§7.3); 0 disables.
    #[arg(long, default_value_t = 1)]
    refit: usize,
    /// Anchor grid of reflectance tables, CxR (`--refine lsq` without normals renders at least 5x5).
    #[arg(long, default_value = "3x3")]
    grid: String,
    /// Fit only the pixels of this rectangle, X0,Y0,W,H (put tiles together with `lls merge`).
    #[arg(long)]
    tile: Option<String>,
    /// Memory budget, e.g. 8G or 512M: the fit splits the image into horizontal bands sized to
    /// stay under it (default: 60 % of this machine's memory; the plan is stated in the output).
    #[arg(long, value_name = "SIZE")]
    max_memory: Option<String>,
    /// Frames accumulated together (memory: a decoded frame each, and two per core that decoding runs ahead into).
    #[arg(long, default_value_t = 16)]
    batch: usize,
    /// Also write the maps rectified onto the object's plane at this texel size (mm) into
    /// <OUT>/rectified/ (as `lls rectify`, default region).
    #[arg(long, value_name = "MM")]
    rectify: Option<f64>,
    /// The reflectance model fitted: the lobe the tables integrate and the maps hold. Several,
    /// comma-separated (`ward,ggx`), are fitted from one pass over the frames and compared per
    /// pixel: <OUT>/<model>/ is each model's maps folder, <OUT>/choice.png (and
    /// choice_preview.png) says which model's residual is lowest at each pixel, <OUT>/models.toml
    /// lists the models, their folders and the pixels each explains best (docs/maps-format.md).
    #[arg(long, value_enum, value_delimiter = ',', default_value = "ward")]
    model: Vec<ModelArg>,
    /// After the moment estimate: `lsq` refines every pixel by weighted least squares against
    /// its binned trace and writes 1σ uncertainty maps (sigma_*.exr); `none` keeps the paper's
    /// moment estimate alone (the default: lsq costs many times the per-pixel stage). Fits
    /// with normals are refined for the map's normal, and write no σ maps (not calibrated yet).
    #[arg(long, value_enum, default_value = "none")]
    refine: RefineArg,
    /// Specular lobes per pixel: `2` fits a second lobe (two α, two ρ_s) where one lobe leaves
    /// a residual the noise does not explain (§9's mixed materials; the rule: `fit::two_lobe`,
    /// false-alarm rate 10⁻³), flags those pixels `two lobes` and writes rho_s2.exr and
    /// alpha2.exr. It works on the least-squares refinement, so `2` implies `--refine lsq` (and,
    /// fits one lobe yet for fits with normals); default 1: a two-lobe fit costs up to
    /// 0.7 CPU ms a pixel, about ten times the refinement's.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u8).range(1..=2))]
    lobes: u8,
    /// No progress bar.
    #[arg(long, short = 'q')]
    quiet: bool,
    /// Replace a maps folder that lls wrote before.
    #[arg(long, short = 'f')]
    force: bool,
}

/// `--refine`'s values.
#[derive(Clone, Copy, Debug, clap::ValueEnum)]
enum RefineArg {
    /// The moment estimate alone.
    None,
    /// Weighted least squares, with uncertainties.
    Lsq,
}

/// A validated `lls fit`.
pub struct Fit {
    scan: PathBuf,
    settings: lls::fit::FitSettings,
    /// Every model fitted (the first is `settings.model`); more than one: a comparison.
    models: Vec<lls::brdf::Model>,
    rectify: Option<lls::rectify::RectifySettings>,
    /// The budget (bytes) and how it was set.
    budget: (u64, String),
    quiet: bool,
    out: Output,
}

impl FitArgs {
    /// The flags checked and turned into settings.
    pub fn settings(self) -> Result<Fit> {
        let (gw, gh) = pair("grid", &self.grid, 'x', 64)?;
        if gw == 0 || gh == 0 {
            bail!("--grid: expected 1x1 to 64x64 anchors, found {}", self.grid);
        }
        let tile = match &self.tile {
            Some(t) => Some(
                lls::capture::PixelRect::parse(t)
                    .with_context(|| format!("--tile: expected X0,Y0,W,H with W, H > 0, found {t:?}"))?,
            ),
            None => None,
        };
        count_in("batch", self.batch, 1, 1024, "frames")?;
        let budget = match &self.max_memory {
            Some(m) => match lls::fit::budget::parse_size(m) {
                Some(b) => (b, format!("--max-memory {m}")),
                None => bail!("--max-memory: expected a size such as 8G, 512M or 2048MB, found {m:?}"),
            },
            None => lls::fit::budget::default_budget(),
        };
        count_in("refit", self.refit, 0, 100, "iterations")?;
        let models: Vec<lls::brdf::Model> = self.model.iter().map(|&m| m.into()).collect();
        lls::fit::models::check_models(&models).map_err(|e| anyhow::anyhow!("--model: {e}"))?;
        if models.len() > 1 && self.rectify.is_some() {
            bail!("--rectify: not with several models; rectify a model's folder with `lls rectify <OUT>/<model> --out ...`");
        }
        let out = Output::new("out", self.out, self.force);
        out.apart_from(&[&self.scan])?;
        let mut settings = lls::fit::FitSettings {
            pass: self.pass,
            refit_iterations: self.refit,
            tile,
            batch: self.batch,
            model: models[0],
            refine: match (self.lobes, self.refine) {
                (2, _) => lls::fit::refine_pass::Refine::TwoLobes,
                (_, RefineArg::None) => lls::fit::refine_pass::Refine::None,
                (_, RefineArg::Lsq) => lls::fit::refine_pass::Refine::Lsq,
            },
            ..Default::default()
        };
        settings.tables.grid = (gw, gh);
        let rectify = match self.rectify {
            Some(v) => Some(lls::rectify::RectifySettings {
                mm_per_px: Some(super::rectify::texel_mm("rectify", v)?),
                region_mm: None,
            }),
            None => None,
        };
        Ok(Fit {
            scan: self.scan,
            settings,
            models,
            rectify,
            budget,
            quiet: self.quiet,
            out,
        })
    }
}

/// Loads the capture, fits it and writes the maps folder, then says what it wrote.
pub fn run(f: Fit, mp: &MultiProgress) -> Result<()> {
    let capture = Capture::load(&f.scan)?;
    let dir = f.out.dir()?;
    let pb = match f.quiet {
        true => ProgressBar::hidden(),
        false => progress::bar(mp, 0, "fit"),
    };
    let shape = lls::fit::bands::fit_shape(&capture, &f.settings);
    let plan = lls::fit::budget::plan(&shape, f.budget.0, &f.budget.1)?;
    if !f.quiet {
        println!("{}", plan_line(&plan, &shape));
    }
    if f.models.len() > 1 {
        return run_models(f, &capture, &plan, &pb);
    }
    let progress = |d, n| {
        pb.set_length(n);
        pb.set_position(d);
    };
    let hints = lls::rectify::ObjectHints::from_capture(&capture);
    let mut rectify_s = 0.0;
    let (report, rectified) = match f.rectify {
        // Bands written as they are fitted: no map of the whole image held.
        None => {
            let r = lls::fit::output::fit_and_write(dir.path(), &capture, &f.settings, &plan, &progress)?;
            pb.finish_and_clear();
            (r, None)
        }
        // The rectification resamples the whole maps: they are put together in memory.
        Some(s) => {
            let fit = lls::fit::bands::fit_in_bands(&capture, &f.settings, &plan, &progress)?;
            pb.finish_and_clear();
            let (t0, late) = (
                std::time::Instant::now(),
                super::rectify::late_bar(mp, "rectify", f.quiet),
            );
            let r = lls::rectify::rectify(&fit.maps, &s, &hints, &late)?;
            rectify_s = t0.elapsed().as_secs_f64();
            (lls::fit::output::write_fit(dir.path(), fit)?, Some(r))
        }
    };
    if let Some(r) = &rectified {
        let sub = dir.path().join(RECTIFIED);
        std::fs::create_dir(&sub).with_context(|| format!("cannot create {}", sub.display()))?;
        lls::maps::io::write_maps(&sub, r)?;
    }
    let path = dir.commit()?;
    print_written(&path)?;
    if let Some(r) = &rectified {
        super::rectify::print_rectified(&path.join(RECTIFIED), r, &hints, rectify_s);
    }
    print_summary(&report);
    Ok(())
}

/// `--model` with several models: one streaming pass, each model's maps folder, the choice map
/// and `models.toml` (`fit::models_out`), then what each model explains.
fn run_models(f: Fit, capture: &Capture, plan: &lls::fit::budget::MemoryPlan, pb: &ProgressBar) -> Result<()> {
    let dir = f.out.dir()?;
    let t0 = std::time::Instant::now();
    let progress = |d, n| {
        pb.set_length(n);
        pb.set_position(d);
    };
    let reports =
        lls::fit::models_out::fit_and_write_models(dir.path(), capture, &f.settings, &f.models, plan, &progress)?;
    pb.finish_and_clear();
    let fit_s = t0.elapsed().as_secs_f64();
    let path = dir.commit()?;
    println!(
        "Wrote {}: {} (the choice of model per pixel), {}, and a maps folder per model:",
        path.display(),
        lls::fit::models_out::CHOICE,
        lls::fit::models_out::MANIFEST
    );
    for (m, r) in f.models.iter().zip(&reports) {
        println!(
            "  {}/  {} of {} pixels valid; its tables {:.2} s, its per-pixel stage {:.2} s",
            m.name(),
            r.valid_pixels,
            r.total_pixels,
            r.tables_s,
            r.fit_s
        );
    }
    let r = &reports[0];
    println!(
        "Frames decoded once for all {} models ({} frames, streaming {:.2} s); fit of all models {fit_s:.2} s.",
        f.models.len(),
        r.frames_decoded,
        r.setup_s + r.decode_s + r.accumulate_s
    );
    print_summary(r);
    Ok(())
}

/// The folder inside a fit's maps folder that `--rectify` writes the rectified maps into.
pub const RECTIFIED: &str = "rectified";

/// What the maps folder `dir` holds, by kind, as its `maps.toml` lists it (and `fit.toml`).
fn print_written(dir: &Path) -> Result<()> {
    let files = lls::maps::io::listed_files(dir)?;
    println!("Wrote {}:", dir.display());
    let kinds = [("exr", "float maps"), ("png", "previews"), ("ply", "mesh")];
    for (ext, kind) in kinds {
        let of_kind: Vec<&str> = files
            .iter()
            .map(String::as_str)
            .filter(|f| f.ends_with(&format!(".{ext}")))
            .collect();
        if !of_kind.is_empty() {
            println!("  {kind:<11} {}", of_kind.join(" "));
        }
    }
    println!(
        "  {:<11} {} (what each file holds), {} (the fit's report)",
        "manifests",
        lls::maps::io::MANIFEST,
        lls::maps::report::FILE
    );
    Ok(())
}

/// The memory plan, as the fit states it before it starts.
fn plan_line(plan: &lls::fit::budget::MemoryPlan, shape: &lls::fit::budget::FitShape) -> String {
    use lls::fit::budget::mb;
    let bands = match plan.bands {
        1 => "the whole image at once".to_string(),
        n => format!("{n} bands of {} rows", plan.band_rows),
    };
    format!(
        "Memory: budget {} ({}); planned peak {}: {bands}; frames read {}.",
        mb(plan.budget_bytes),
        plan.budget_source,
        mb(plan.peak_bytes),
        match shape.access {
            lls::fit::budget::RowAccess::Band => format!(
                "by band (only the rows each frame's windows reach: at most {} of its {})",
                shape.window_rows.min(shape.frame_height),
                shape.frame_height
            ),
            lls::fit::budget::RowAccess::FromTop =>
                "from the top down to each band's rows (PNG, or JPEG without restart markers)".into(),
            lls::fit::budget::RowAccess::Whole => "whole".into(),
        }
    )
}

/// The fit's one-line summary, its mask counts included.
fn print_summary(r: &lls::fit::FitReport) {
    let counts: Vec<String> = r
        .mask_counts
        .iter()
        .filter(|(_, n)| **n > 0)
        .map(|(name, n)| format!("{n} {name}"))
        .collect();
    let counts = match counts.is_empty() {
        true => String::new(),
        false => format!(" (pixels flagged: {})", counts.join(", ")),
    };
    if let Some(m) = &r.memory {
        println!(
            "Decoded {} frames, {} rows: {:.1} % of one whole decode of the capture ({} rows of {} frames, {}); {} band(s).",
            r.frames_decoded,
            r.frame_rows_decoded,
            100.0 * r.frame_rows_decoded as f64 / m.rows_whole_decode.max(1) as f64,
            m.rows_whole_decode,
            m.frame_format,
            m.row_access,
            m.bands
        );
    }
    println!(
        "Fitted pass(es) {} ({:?} frames): {} of {} pixels valid{counts}; calibration scale {:.4}, {:.4}, {:.4} from {} strip pixels; normals: {}.",
        r.passes.join(", "), r.frames, r.valid_pixels, r.total_pixels, r.scale[0], r.scale[1], r.scale[2], r.strip_pixels, r.normals
    );
}

/// Put maps fitted in tiles (`lls fit --tile`) back together into one maps folder.
#[derive(Args)]
#[command(after_help = "Example:\n  lls merge tiles/top tiles/bottom --out maps/")]
pub struct MergeArgs {
    /// The tiles' maps folders; together they must cover the image exactly once.
    #[arg(required = true)]
    tiles: Vec<PathBuf>,
    /// Maps folder to write.
    #[arg(long, short = 'o')]
    out: PathBuf,
    /// Replace a maps folder that lls wrote before.
    #[arg(long, short = 'f')]
    force: bool,
}

/// A validated `lls merge`.
pub struct Merge {
    tiles: Vec<PathBuf>,
    out: Output,
}

impl MergeArgs {
    /// The flags checked.
    pub fn settings(self) -> Result<Merge> {
        let inputs: Vec<&Path> = self.tiles.iter().map(PathBuf::as_path).collect();
        let out = Output::new("out", self.out, self.force);
        out.apart_from(&inputs)?;
        Ok(Merge { tiles: self.tiles, out })
    }
}

/// Reads the tiles, merges them and writes the maps folder.
pub fn run_merge(m: Merge) -> Result<()> {
    let dir = m.out.dir()?;
    let loaded: Vec<(PathBuf, lls::maps::Maps)> = m
        .tiles
        .iter()
        .map(|t| lls::maps::io::read_maps(t).map(|maps| (t.clone(), maps)))
        .collect::<std::result::Result<_, _>>()?;
    let merged = lls::maps::merge::merge_tiles(&loaded)?;
    // The tiles' reports merged, where every tile has one (maps written by `lls fit --tile`).
    let with_report = m.tiles.iter().all(|t| t.join(lls::maps::report::FILE).is_file());
    let reports = match with_report {
        true => m
            .tiles
            .iter()
            .map(|t| lls::maps::report::read(t).map(|r| (t.clone(), r)))
            .collect::<std::result::Result<Vec<_>, _>>()?,
        false => Vec::new(),
    };
    lls::maps::io::write_maps(dir.path(), &merged)?;
    if with_report {
        lls::maps::report::write(dir.path(), &lls::maps::report::FitReport::merged(&reports)?)?;
    } else {
        println!("No fit.toml written: not every tile has one (maps not written by `lls fit --tile`).");
    }
    let path = dir.commit()?;
    println!(
        "Merged {} tiles into {}×{} maps: {}.",
        loaded.len(),
        merged.width(),
        merged.height(),
        path.display()
    );
    Ok(())
}
