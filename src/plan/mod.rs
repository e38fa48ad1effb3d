//! `lls plan`: a capture, or a folder of captures, cut into tiles and written as a Slurm job
//! (issue 25 §2). Not part of the paper's pipeline: the fit of each tile is `lls fit --tile`
//! (bit for bit the whole fit's pixels, `docs/scale.md` *Tiles*) and its merge `lls merge`; this
//! module only decides the tasks, their resources ([`resources`]) and writes the scripts
//! ([`script`]) and the job's manifest ([`job`]), and reads a job's state back ([`status`]).
//!
//! Layout of a job folder `job/` (every path in it relative to the job folder's parent, where
//! `submit.sh` submits from, or absolute where the user gave it so):
//! - `array.sh`: one `sbatch` job array, task index → (capture, tile);
//! - `merge-K.sh`: capture K's merge, submitted with `--dependency=afterok` on its own tasks;
//! - `submit.sh`: submits both (`sbatch --parsable`) and records the ids in `job/ids`;
//! - `job.toml`: what `lls plan --status` reads; `logs/`: the tasks' and merges' logs.

pub mod job;
pub mod paths;
pub mod resources;
pub mod script;
pub mod status;

use crate::capture::{Capture, PixelRect};
use crate::{LlsError, Result};
use std::path::{Path, PathBuf};

/// The most tasks one plan writes: Slurm's default `MaxArraySize` is 1001 (indices 0–1000).
pub const MAX_TASKS: usize = 1001;

/// What `lls plan` was asked for.
#[derive(Clone, Debug)]
pub struct PlanSettings {
    /// A capture folder (with `capture.toml`) or a folder of capture folders.
    pub scan: PathBuf,
    /// Tiles per capture, columns × rows.
    pub tiles: (usize, usize),
    /// The merged maps folder (one capture) or the folder of merged maps folders (one per capture).
    pub out: PathBuf,
    /// The job folder to write.
    pub job: PathBuf,
    /// The `lls` binary the scripts run (`lls` on the nodes' PATH by default).
    pub lls: String,
    /// `#SBATCH --partition`, when given.
    pub partition: Option<String>,
    /// `#SBATCH --account`, when given.
    pub account: Option<String>,
    /// Cores per task (`--cpus-per-task`; the fit's decoder and rayon threads).
    pub cpus_per_task: usize,
    /// Memory per task (MB) instead of the estimate.
    pub mem_mb: Option<u64>,
    /// Time limit per task (minutes) instead of the estimate.
    pub time_min: Option<u64>,
    /// The merges replace maps folders lls wrote before (`lls merge --force`).
    pub force: bool,
}

/// One capture of a plan.
#[derive(Clone, Debug, PartialEq)]
pub struct PlannedCapture {
    /// Its name: the subfolder's name, or the folder's own for a single capture.
    pub name: String,
    /// Its folder, as the scripts name it.
    pub scan: PathBuf,
    /// The merged maps folder, as the scripts name it.
    pub out: PathBuf,
    /// The folder of its tiles' maps folders, as the scripts name it.
    pub tiles_dir: PathBuf,
    /// Image size, pixels.
    pub size: (u32, u32),
    /// Frames per pass.
    pub frames: Vec<usize>,
    /// Bytes per decoded sample of its frames ([`resources::sample_bytes`] of the first frame).
    pub sample_bytes: u64,
    /// Its tiles, in task order.
    pub tiles: Vec<PixelRect>,
    /// The index of its first task in the array.
    pub first_task: usize,
}

impl PlannedCapture {
    /// A tile's maps folder, as the scripts name it.
    pub fn tile_out(&self, tile: &PixelRect) -> PathBuf {
        self.tiles_dir
            .join(format!("{}_{}_{}_{}", tile.x0, tile.y0, tile.width, tile.height))
    }

    /// The array indices of its tasks.
    pub fn task_range(&self) -> std::ops::Range<usize> {
        self.first_task..self.first_task + self.tiles.len()
    }
}

/// A plan: the captures, their tasks and the resources of a task.
#[derive(Clone, Debug)]
pub struct Plan {
    /// The settings it was made from.
    pub settings: PlanSettings,
    /// The captures, in name order.
    pub captures: Vec<PlannedCapture>,
    /// What each task of the array asks for (the largest tile's need).
    pub task: resources::Resources,
    /// What each merge asks for (the largest capture's need).
    pub merge: resources::Resources,
}

impl Plan {
    /// Every task of the array: (index, capture, tile).
    pub fn tasks(&self) -> impl Iterator<Item = (usize, &PlannedCapture, &PixelRect)> {
        self.captures
            .iter()
            .flat_map(|c| c.tiles.iter().enumerate().map(move |(k, t)| (c.first_task + k, c, t)))
    }

    /// The number of tasks in the array.
    pub fn task_count(&self) -> usize {
        self.captures.iter().map(|c| c.tiles.len()).sum()
    }
}

/// The capture folders of `scan`: itself when it holds `capture.toml`, else its subfolders that
/// do (sorted by name), each with its name.
pub fn discover(scan: &Path) -> Result<Vec<(String, PathBuf)>> {
    let own_name = || {
        crate::atomic::resolved(scan)
            .file_name()
            .map(|n| n.to_string_lossy().to_string())
            .unwrap_or_else(|| "capture".into())
    };
    if scan.join("capture.toml").is_file() {
        return Ok(vec![(own_name(), scan.to_path_buf())]);
    }
    let entries = std::fs::read_dir(scan).map_err(|e| LlsError::io(scan, e))?;
    let mut found = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|e| LlsError::io(scan, e))?;
        let path = entry.path();
        if path.join("capture.toml").is_file() {
            found.push((entry.file_name().to_string_lossy().to_string(), path));
        }
    }
    found.sort();
    if found.is_empty() {
        return Err(LlsError::setting(
            "scan",
            format!(
                "{} holds no capture.toml, nor does any folder in it: expected a capture folder or a folder of them",
                scan.display()
            ),
        ));
    }
    Ok(found)
}

/// Loads every capture of the settings' `scan` and cuts each into its tiles.
pub fn make_plan(settings: &PlanSettings) -> Result<Plan> {
    let (cols, rows) = settings.tiles;
    let found = discover(&settings.scan)?;
    let single = settings.scan.join("capture.toml").is_file();
    let base = paths::job_base(&settings.job);
    let tiles_root = paths::tiles_root(&settings.out);
    let mut captures = Vec::new();
    let mut first_task = 0;
    for (name, folder) in found {
        let capture = Capture::load(&folder)?;
        let (w, h) = (capture.camera.intrinsics.width, capture.camera.intrinsics.height);
        if cols as u64 > w as u64 || rows as u64 > h as u64 {
            return Err(LlsError::setting(
                "tiles",
                format!("{cols}x{rows} tiles do not fit {}'s {w}×{h} pixels", folder.display()),
            ));
        }
        let tiles = crate::maps::merge::grid_tiles(w as usize, h as usize, cols, rows);
        let (out, tiles_dir) = match single {
            true => (settings.out.clone(), tiles_root.clone()),
            false => (settings.out.join(&name), tiles_root.join(&name)),
        };
        captures.push(PlannedCapture {
            name,
            scan: paths::as_seen_from(&base, &folder),
            out: paths::as_seen_from(&base, &out),
            tiles_dir: paths::as_seen_from(&base, &tiles_dir),
            size: (w, h),
            frames: capture.passes.iter().map(|p| p.frames.len()).collect(),
            sample_bytes: capture
                .passes
                .first()
                .and_then(|p| p.frames.first())
                .map_or(2, |f| resources::sample_bytes(f)),
            tiles,
            first_task,
        });
        first_task += cols * rows;
    }
    if first_task > MAX_TASKS {
        return Err(LlsError::setting(
            "tiles",
            format!("{first_task} tasks: more than Slurm's default MaxArraySize allows ({MAX_TASKS}); plan fewer tiles or fewer captures at a time"),
        ));
    }
    let task = resources::task_resources(&captures, settings);
    let merge = resources::merge_resources(&captures, settings);
    Ok(Plan {
        settings: settings.clone(),
        captures,
        task,
        merge,
    })
}

/// Writes the plan's job folder (atomically: a temporary folder renamed into place) and returns
/// its final path.
pub fn write_job(plan: &Plan) -> Result<PathBuf> {
    let dir = crate::atomic::OutputDir::create(&plan.settings.job, false)?;
    let job_name = paths::job_name(&plan.settings.job);
    let files = script::job_files(plan, &job_name);
    for (name, text) in &files {
        crate::atomic::write_file(&dir.path().join(name), text.as_bytes())?;
        if name.ends_with(".sh") {
            paths::make_executable(&dir.path().join(name))?;
        }
    }
    let manifest = job::JobManifest::from_plan(plan, &job_name);
    job::write(dir.path(), &manifest)?;
    let logs = dir.path().join(job::LOGS);
    std::fs::create_dir(&logs).map_err(|e| LlsError::io(&logs, e))?;
    dir.commit()
}
