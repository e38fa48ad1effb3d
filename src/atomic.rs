//! Atomic outputs: everything lls writes goes to a temporary sibling first and is renamed into
//! place, so an interrupted run never leaves a half-written file or folder, and an existing result
//! is only replaced with `--force`.

use crate::{LlsError, Result};
use std::path::{Path, PathBuf};

/// Writes `bytes` to `path` atomically (temp file in the same folder, then rename).
pub fn write_file(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = temp_sibling(path);
    std::fs::write(&tmp, bytes).map_err(|e| LlsError::io(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| LlsError::io(path, e))
}

/// Writes `path` atomically through `write`, which streams into a buffered temporary sibling
/// (for large outputs: no in-memory copy of the whole file). The temporary file is removed when
/// `write` fails.
pub fn write_with(path: &Path, write: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> Result<()>) -> Result<()> {
    use std::io::Write;
    let tmp = temp_sibling(path);
    let file = std::fs::File::create(&tmp).map_err(|e| LlsError::io(&tmp, e))?;
    let mut w = std::io::BufWriter::with_capacity(1 << 20, file);
    let done = write(&mut w).and_then(|()| w.flush().map_err(|e| LlsError::io(&tmp, e)));
    drop(w);
    if let Err(e) = done {
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    std::fs::rename(&tmp, path).map_err(|e| LlsError::io(path, e))
}

/// A temporary path beside `path` (same folder, so the rename is atomic).
pub fn temp_sibling(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default();
    let parent = path.parent().unwrap_or(Path::new("."));
    parent.join(format!(".{name}.{}.tmp", std::process::id()))
}

/// An output folder built under a temporary name and moved into place by [`OutputDir::commit`].
/// Dropping it uncommitted removes the temporary folder.
pub struct OutputDir {
    final_path: PathBuf,
    tmp_path: PathBuf,
    force: bool,
    committed: bool,
}

impl OutputDir {
    /// Starts an output folder. Fails with [`LlsError::OutputExists`] when `path` exists and
    /// `force` is false — before any work is done.
    pub fn create(path: &Path, force: bool) -> Result<Self> {
        if path.exists() && !force {
            return Err(LlsError::OutputExists {
                path: path.to_path_buf(),
            });
        }
        let parent = match path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        std::fs::create_dir_all(&parent).map_err(|e| LlsError::io(&parent, e))?;
        let tmp_path = temp_sibling(path);
        if tmp_path.exists() {
            let _ = std::fs::remove_dir_all(&tmp_path);
        }
        std::fs::create_dir_all(&tmp_path).map_err(|e| LlsError::io(&tmp_path, e))?;
        Ok(Self {
            final_path: path.to_path_buf(),
            tmp_path,
            force,
            committed: false,
        })
    }

    /// Where to write files now (the temporary folder).
    pub fn path(&self) -> &Path {
        &self.tmp_path
    }

    /// The folder's final path.
    pub fn final_path(&self) -> &Path {
        &self.final_path
    }

    /// Moves the finished folder into place (replacing an old one only with `force`).
    pub fn commit(mut self) -> Result<PathBuf> {
        if self.final_path.exists() {
            if !self.force {
                return Err(LlsError::OutputExists {
                    path: self.final_path.clone(),
                });
            }
            let old = temp_sibling(&self.final_path).with_extension("old");
            std::fs::rename(&self.final_path, &old).map_err(|e| LlsError::io(&self.final_path, e))?;
            std::fs::rename(&self.tmp_path, &self.final_path).map_err(|e| LlsError::io(&self.final_path, e))?;
            let _ = if old.is_dir() {
                std::fs::remove_dir_all(&old)
            } else {
                std::fs::remove_file(&old)
            };
        } else {
            std::fs::rename(&self.tmp_path, &self.final_path).map_err(|e| LlsError::io(&self.final_path, e))?;
        }
        self.committed = true;
        Ok(self.final_path.clone())
    }
}

impl Drop for OutputDir {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_dir_all(&self.tmp_path);
        }
    }
}

/// Checks that a single output file may be written (absent, or `force`).
pub fn check_output_file(path: &Path, force: bool) -> Result<()> {
    if path.exists() && !force {
        return Err(LlsError::OutputExists {
            path: path.to_path_buf(),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uncommitted_dir_leaves_nothing() {
        let base = tempfile::tempdir().unwrap();
        let out = base.path().join("maps");
        {
            let d = OutputDir::create(&out, false).unwrap();
            std::fs::write(d.path().join("a.txt"), b"x").unwrap();
        }
        assert!(!out.exists());
        assert_eq!(std::fs::read_dir(base.path()).unwrap().count(), 0);
    }

    #[test]
    fn streamed_file_appears_whole_or_not_at_all() {
        use std::io::Write;
        let base = tempfile::tempdir().unwrap();
        let path = base.path().join("a.bin");
        write_with(&path, |w| {
            w.write_all(&[7u8; 3_000_000]).map_err(|e| LlsError::io(&path, e))
        })
        .unwrap();
        assert_eq!(std::fs::read(&path).unwrap().len(), 3_000_000);
        // A writer that fails half-way leaves the old file and no temporary one.
        let failed = write_with(&path, |w| {
            w.write_all(&[1u8; 2_000_000]).unwrap();
            Err(LlsError::setting("test", "stopped"))
        });
        assert!(failed.is_err());
        assert_eq!(std::fs::read(&path).unwrap(), vec![7u8; 3_000_000]);
        assert_eq!(std::fs::read_dir(base.path()).unwrap().count(), 1);
    }

    #[test]
    fn refuses_existing_without_force() {
        let base = tempfile::tempdir().unwrap();
        let out = base.path().join("maps");
        std::fs::create_dir(&out).unwrap();
        assert!(matches!(
            OutputDir::create(&out, false),
            Err(LlsError::OutputExists { .. })
        ));
        let d = OutputDir::create(&out, true).unwrap();
        std::fs::write(d.path().join("b.txt"), b"y").unwrap();
        d.commit().unwrap();
        assert!(out.join("b.txt").exists());
    }
}
