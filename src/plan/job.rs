//! `job.toml`, a job folder's manifest: its captures, their tasks, tile folders, merged maps and
//! logs, as the scripts name them (relative to the job folder's parent). Written by `lls plan`,
//! read by `lls plan --status`; this file is the format's one owner.

use super::Plan;
use crate::{LlsError, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The manifest's file name inside a job folder.
pub const FILE: &str = "job.toml";
/// The folder of the tasks' and merges' logs inside a job folder.
pub const LOGS: &str = "logs";
/// The file `submit.sh` records the submitted job ids in (`array ID`, `merge K ID` lines).
pub const IDS: &str = "ids";
/// The line a task or merge script ends its log with, followed by the exit status.
pub const EXIT_LINE: &str = "lls-plan: exit ";

/// A job folder's manifest.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct JobManifest {
    /// The job folder's name (the scripts' paths into it start with it).
    pub job: String,
    /// The captures, in task order.
    pub capture: Vec<JobCapture>,
}

/// One capture of a job.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct JobCapture {
    /// The capture's name.
    pub name: String,
    /// Its folder.
    pub scan: PathBuf,
    /// Its merged maps folder.
    pub out: PathBuf,
    /// The merge's log.
    pub merge_log: PathBuf,
    /// Its tasks.
    pub task: Vec<JobTask>,
}

/// One task of the array.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct JobTask {
    /// Its index in the array (`SLURM_ARRAY_TASK_ID`).
    pub index: usize,
    /// The tile `[x0, y0, width, height]`.
    pub tile: [u32; 4],
    /// The tile's maps folder.
    pub out: PathBuf,
    /// Its log.
    pub log: PathBuf,
}

/// A task's log, as the scripts name it.
pub fn task_log(job: &str, index: usize) -> PathBuf {
    Path::new(job).join(LOGS).join(format!("task-{index}.log"))
}

/// Capture `k`'s merge log, as the scripts name it.
pub fn merge_log(job: &str, k: usize) -> PathBuf {
    Path::new(job).join(LOGS).join(format!("merge-{k}.log"))
}

impl JobManifest {
    /// The manifest of a plan whose job folder is named `job`.
    pub fn from_plan(plan: &Plan, job: &str) -> Self {
        let capture = plan
            .captures
            .iter()
            .enumerate()
            .map(|(k, c)| JobCapture {
                name: c.name.clone(),
                scan: c.scan.clone(),
                out: c.out.clone(),
                merge_log: merge_log(job, k),
                task: c
                    .tiles
                    .iter()
                    .enumerate()
                    .map(|(i, t)| JobTask {
                        index: c.first_task + i,
                        tile: [t.x0, t.y0, t.width, t.height],
                        out: c.tile_out(t),
                        log: task_log(job, c.first_task + i),
                    })
                    .collect(),
            })
            .collect();
        Self {
            job: job.to_string(),
            capture,
        }
    }
}

/// Writes `dir/job.toml` atomically.
pub fn write(dir: &Path, m: &JobManifest) -> Result<()> {
    let text = toml::to_string(m).map_err(|e| LlsError::setting("job", format!("cannot write {FILE}: {e}")))?;
    crate::atomic::write_file(&dir.join(FILE), text.as_bytes())
}

/// Reads `dir/job.toml`.
pub fn read(dir: &Path) -> Result<JobManifest> {
    let path = dir.join(FILE);
    let text = std::fs::read_to_string(&path).map_err(|e| LlsError::io(&path, e))?;
    toml::from_str(&text).map_err(|e| LlsError::ManifestSyntax {
        file: path,
        message: e.to_string(),
    })
}
