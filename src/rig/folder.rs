//! The `folder:DIR` camera: any vendor's tethering software saves each photograph into DIR;
//! lls waits for the next new file there (its size steady for a moment, so it is whole) and
//! copies it into the capture under the step's name, keeping its extension.

use super::camera::{Camera, Shot, Taken};
use crate::{LlsError, Result};
use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// How long to wait for each new file.
const WAIT: Duration = Duration::from_secs(300);

/// Waits for new files in a folder.
pub struct FolderCamera {
    dir: PathBuf,
    seen: HashSet<PathBuf>,
}

impl FolderCamera {
    /// Watches `dir`; the files already there are not photographs of this capture.
    pub fn new(dir: &Path) -> Result<Self> {
        Ok(Self {
            dir: dir.to_path_buf(),
            seen: list(dir)?.into_iter().collect(),
        })
    }

    fn next_file(&mut self) -> Result<PathBuf> {
        let deadline = Instant::now() + WAIT;
        loop {
            if crate::interrupted() {
                return Err(LlsError::rig(
                    self.name(),
                    "stopped by Ctrl-C while waiting for a photograph",
                ));
            }
            let mut new: Vec<PathBuf> = list(&self.dir)?
                .into_iter()
                .filter(|p| !self.seen.contains(p))
                .collect();
            new.sort();
            if let Some(p) = new.into_iter().next() {
                if steady(&p) {
                    self.seen.insert(p.clone());
                    return Ok(p);
                }
            }
            if Instant::now() > deadline {
                return Err(LlsError::rig(
                    self.name(),
                    format!(
                        "no new photograph in {} within {} s: is the tethering software saving there?",
                        self.dir.display(),
                        WAIT.as_secs()
                    ),
                ));
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }
}

fn list(dir: &Path) -> Result<Vec<PathBuf>> {
    let rd = std::fs::read_dir(dir).map_err(|e| LlsError::io(dir, e))?;
    Ok(rd
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.is_file() && !p.file_name().is_some_and(|n| n.to_string_lossy().starts_with('.')))
        .collect())
}

/// The file's size is the same twice 200 ms apart (the writer has finished).
fn steady(p: &Path) -> bool {
    let size = || std::fs::metadata(p).map(|m| m.len()).ok();
    let a = size();
    std::thread::sleep(Duration::from_millis(200));
    a.is_some() && a == size()
}

impl Camera for FolderCamera {
    fn name(&self) -> String {
        format!("folder:{}", self.dir.display())
    }

    fn shoot(&mut self, dir: &Path, shot: &Shot) -> Result<Taken> {
        println!(
            "  waiting for the photograph of {} in {} …",
            shot.stem,
            self.dir.display()
        );
        let src = self.next_file()?;
        let ext = src
            .extension()
            .map(|e| e.to_string_lossy().to_lowercase())
            .unwrap_or_else(|| "jpg".into());
        let file = format!("{}.{ext}", shot.stem);
        let bytes = std::fs::read(&src).map_err(|e| LlsError::io(&src, e))?;
        crate::atomic::write_file(&dir.join(&file), &bytes)?;
        let exposure = crate::calibrate::exif::exposure_time_s(&dir.join(&file))
            .map(super::plan::format_time)
            .unwrap_or_else(|_| "unknown".into());
        Ok(Taken { file, exposure })
    }
}
