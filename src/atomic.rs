//! Atomic outputs that never touch a user's data.
//!
//! Everything lls writes goes to a temporary sibling first and is renamed into place, so an
//! interrupted run never leaves a half-written file or folder. Three rules keep inputs safe
//! (`docs/reliability.md`):
//! - [`check_apart`]: an output may never be, contain or lie inside one of the command's inputs,
//!   and no two outputs of one command overlap;
//! - `--force` replaces a folder only if lls wrote it: every [`OutputDir`] carries the
//!   [`MARKER`] file, and a folder without it is refused even with `--force`;
//! - temporary siblings of processes that died (a kill, a power cut) are removed by the next run
//!   that writes the same output ([`sweep_stale`], Linux: a dead process has no `/proc/PID`).

use crate::{LlsError, Result};
use std::path::{Component, Path, PathBuf};

/// The file every output folder of lls carries; `--force` replaces only folders that hold it.
pub const MARKER: &str = ".lls-output";

/// Writes `bytes` to `path` atomically (temp file in the same folder, then rename).
pub fn write_file(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = temp_sibling(path);
    if let Err(e) = std::fs::write(&tmp, bytes) {
        let _ = std::fs::remove_file(&tmp);
        return Err(LlsError::io(path, e));
    }
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        LlsError::io(path, e)
    })
}

/// Writes `path` atomically through `write`, which streams into a buffered temporary sibling
/// (for large outputs: no in-memory copy of the whole file). The temporary file is removed when
/// `write` fails.
pub fn write_with(path: &Path, write: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> Result<()>) -> Result<()> {
    use std::io::Write;
    let tmp = temp_sibling(path);
    let file = std::fs::File::create(&tmp).map_err(|e| LlsError::io(path, e))?;
    let mut w = std::io::BufWriter::with_capacity(1 << 20, file);
    let done = write(&mut w).and_then(|()| w.flush().map_err(|e| LlsError::io(path, e)));
    drop(w);
    if let Err(e) = done {
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    std::fs::rename(&tmp, path).map_err(|e| LlsError::io(path, e))
}

/// A temporary path beside `path` (same folder, so the rename is atomic):
/// `.NAME.PID.tmp`, which [`sweep_stale`] recognises once process PID is gone.
pub fn temp_sibling(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default();
    let parent = path.parent().unwrap_or(Path::new("."));
    parent.join(format!(".{name}.{}.tmp", std::process::id()))
}

/// Removes the temporary siblings of `path` (`.NAME.PID.tmp`, `.NAME.PID.old`) left by processes
/// that no longer run, and returns what it removed. A folder is removed only if it carries the
/// [`MARKER`] (lls made it). Only where a process's liveness can be read (`/proc`); elsewhere
/// nothing is removed.
pub fn sweep_stale(path: &Path) -> Vec<PathBuf> {
    let (Some(name), parent) = (path.file_name(), parent_of(path)) else {
        return Vec::new();
    };
    let prefix = format!(".{}.", name.to_string_lossy());
    let Ok(entries) = std::fs::read_dir(&parent) else {
        return Vec::new();
    };
    let mut removed = Vec::new();
    for entry in entries.flatten() {
        let file_name = entry.file_name().to_string_lossy().to_string();
        let Some(pid) = stale_pid(&file_name, &prefix) else {
            continue;
        };
        if pid == std::process::id() || process_alive(pid) != Some(false) {
            continue;
        }
        let p = entry.path();
        let gone = match std::fs::symlink_metadata(&p) {
            Ok(m) if m.is_dir() && p.join(MARKER).is_file() => std::fs::remove_dir_all(&p).is_ok(),
            Ok(m) if m.is_file() => std::fs::remove_file(&p).is_ok(),
            _ => false,
        };
        if gone {
            removed.push(p);
        }
    }
    removed
}

/// The PID in `.NAME.PID.tmp` / `.NAME.PID.old` (`prefix` = `.NAME.`).
fn stale_pid(file_name: &str, prefix: &str) -> Option<u32> {
    let rest = file_name.strip_prefix(prefix)?;
    let pid = rest.strip_suffix(".tmp").or_else(|| rest.strip_suffix(".old"))?;
    pid.parse().ok()
}

/// Whether process `pid` runs: `Some` only where it can be told (Linux `/proc`).
fn process_alive(pid: u32) -> Option<bool> {
    let proc_root = Path::new("/proc");
    if !proc_root.join("self").exists() {
        return None;
    }
    Some(proc_root.join(pid.to_string()).exists())
}

/// The folder `path` is in (`.` for a bare name).
fn parent_of(path: &Path) -> PathBuf {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// `path` made absolute with symbolic links resolved as far as it exists, and `.`/`..` removed
/// from the rest, so two spellings of one place compare equal.
pub fn resolved(path: &Path) -> PathBuf {
    let absolute = match std::env::current_dir() {
        Ok(cwd) => cwd.join(path),
        Err(_) => path.to_path_buf(),
    };
    // Component by component: symbolic links resolved while the path exists, `..` taken
    // after them (so `link/..` is the link target's parent, as the OS reads it).
    let mut out = PathBuf::new();
    let mut exists = true;
    for c in absolute.components() {
        match c {
            Component::ParentDir => {
                out.pop();
            }
            Component::CurDir => {}
            other => {
                out.push(other.as_os_str());
                if exists {
                    match out.canonicalize() {
                        Ok(r) => out = r,
                        Err(_) => exists = false,
                    }
                }
            }
        }
    }
    out
}

/// Refuses outputs that are, contain or lie inside one of `inputs`, and outputs that overlap
/// each other (`docs/reliability.md`). Call it before any work.
pub fn check_apart(outputs: &[&Path], inputs: &[&Path]) -> Result<()> {
    let overlap = |output: &Path, input: &Path| -> Result<()> {
        let (o, i) = (resolved(output), resolved(input));
        let relation = if o == i {
            "be"
        } else if i.starts_with(&o) {
            "contain"
        } else if o.starts_with(&i) {
            "lie inside"
        } else {
            return Ok(());
        };
        Err(LlsError::OutputOverlapsInput {
            output: output.to_path_buf(),
            input: input.to_path_buf(),
            relation,
        })
    };
    for (k, output) in outputs.iter().enumerate() {
        for input in inputs {
            overlap(output, input)?;
        }
        for other in &outputs[k + 1..] {
            let (a, b) = (resolved(output), resolved(other));
            if a.starts_with(&b) || b.starts_with(&a) {
                return Err(LlsError::setting(
                    "output",
                    format!(
                        "{} and {} overlap: give two separate outputs",
                        output.display(),
                        other.display()
                    ),
                ));
            }
        }
    }
    Ok(())
}

/// Refuses an output whose folder cannot be made because part of it is a file
/// (`--out f/maps` where `f` is a file).
fn check_parents(path: &Path) -> Result<()> {
    for ancestor in path.ancestors().skip(1) {
        if ancestor.as_os_str().is_empty() {
            break;
        }
        if let Ok(m) = std::fs::metadata(ancestor) {
            if m.is_dir() {
                return Ok(());
            }
            return Err(LlsError::setting(
                "output",
                format!(
                    "{}: {} is a file, not a folder, so nothing can be written under it",
                    path.display(),
                    ancestor.display()
                ),
            ));
        }
    }
    Ok(())
}

/// What a folder lls did not write holds, for the refusal (a few names and a count).
fn describe_contents(path: &Path) -> String {
    let Ok(meta) = std::fs::symlink_metadata(path) else {
        return "nothing readable".into();
    };
    if !meta.is_dir() {
        return if meta.file_type().is_symlink() {
            "a symbolic link".into()
        } else {
            "a file, not a folder".into()
        };
    }
    let mut names: Vec<String> = std::fs::read_dir(path)
        .map(|r| {
            r.flatten()
                .map(|e| e.file_name().to_string_lossy().to_string())
                .collect()
        })
        .unwrap_or_default();
    names.sort();
    match names.len() {
        0 => "nothing: an empty folder".into(),
        n if n <= 4 => names.join(", "),
        n => format!("{} and {} more", names[..4].join(", "), n - 4),
    }
}

/// Whether lls wrote the folder at `path` (it carries the [`MARKER`]).
pub fn written_by_lls(path: &Path) -> bool {
    std::fs::symlink_metadata(path).is_ok_and(|m| m.is_dir()) && path.join(MARKER).is_file()
}

/// Checks that `path` may become a folder lls writes: absent, or (with `force`) a folder lls
/// wrote before.
fn check_replaceable_dir(path: &Path, force: bool) -> Result<()> {
    if std::fs::symlink_metadata(path).is_err() {
        return Ok(());
    }
    if !force {
        return Err(LlsError::OutputExists {
            path: path.to_path_buf(),
        });
    }
    if written_by_lls(path) {
        return Ok(());
    }
    Err(LlsError::NotOurs {
        path: path.to_path_buf(),
        marker: MARKER,
        holds: describe_contents(path),
    })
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
    /// Starts an output folder, before any work is done. Fails with [`LlsError::OutputExists`]
    /// when `path` exists and `force` is false, and with [`LlsError::NotOurs`] when it exists
    /// and lls did not write it (whatever `force` says).
    pub fn create(path: &Path, force: bool) -> Result<Self> {
        check_parents(path)?;
        sweep_stale(path);
        check_replaceable_dir(path, force)?;
        let parent = parent_of(path);
        std::fs::create_dir_all(&parent).map_err(|e| LlsError::io(&parent, e))?;
        let tmp_path = temp_sibling(path);
        if tmp_path.exists() {
            let _ = std::fs::remove_dir_all(&tmp_path);
        }
        std::fs::create_dir_all(&tmp_path).map_err(|e| LlsError::io(path, e))?;
        let dir = Self {
            final_path: path.to_path_buf(),
            tmp_path,
            force,
            committed: false,
        };
        let marker = format!(
            "Written by lls {}. `--force` may replace this folder; lls replaces no folder without this file.\n",
            env!("CARGO_PKG_VERSION")
        );
        std::fs::write(dir.tmp_path.join(MARKER), marker).map_err(|e| LlsError::io(path, e))?;
        Ok(dir)
    }

    /// Where to write files now (the temporary folder).
    pub fn path(&self) -> &Path {
        &self.tmp_path
    }

    /// The folder's final path.
    pub fn final_path(&self) -> &Path {
        &self.final_path
    }

    /// Moves the finished folder into place (replacing an old one only with `force`, and only
    /// one lls wrote).
    pub fn commit(mut self) -> Result<PathBuf> {
        check_replaceable_dir(&self.final_path, self.force)?;
        if std::fs::symlink_metadata(&self.final_path).is_ok() {
            let old = temp_sibling(&self.final_path).with_extension("old");
            std::fs::rename(&self.final_path, &old).map_err(|e| LlsError::io(&self.final_path, e))?;
            std::fs::rename(&self.tmp_path, &self.final_path).map_err(|e| LlsError::io(&self.final_path, e))?;
            let _ = std::fs::remove_dir_all(&old);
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

/// An output file written under a temporary name now and renamed into place by
/// [`PendingFile::commit`], so that it lands together with a command's other outputs. Dropping
/// it uncommitted removes the temporary file.
pub struct PendingFile {
    final_path: PathBuf,
    tmp_path: PathBuf,
    committed: bool,
}

impl PendingFile {
    /// Checks that `path` may be written ([`check_output_file`]) and creates its temporary
    /// sibling, so that a place that cannot be written fails before any work.
    pub fn create(path: &Path, force: bool) -> Result<Self> {
        check_output_file(path, force)?;
        let tmp_path = temp_sibling(path);
        std::fs::write(&tmp_path, b"").map_err(|e| LlsError::io(path, e))?;
        Ok(Self {
            final_path: path.to_path_buf(),
            tmp_path,
            committed: false,
        })
    }

    /// Writes the file's bytes (to the temporary file).
    pub fn write(&self, bytes: &[u8]) -> Result<()> {
        std::fs::write(&self.tmp_path, bytes).map_err(|e| LlsError::io(&self.final_path, e))
    }

    /// The file's final path.
    pub fn final_path(&self) -> &Path {
        &self.final_path
    }

    /// Moves the written file into place.
    pub fn commit(mut self) -> Result<PathBuf> {
        std::fs::rename(&self.tmp_path, &self.final_path).map_err(|e| LlsError::io(&self.final_path, e))?;
        self.committed = true;
        Ok(self.final_path.clone())
    }
}

impl Drop for PendingFile {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_file(&self.tmp_path);
        }
    }
}

/// Checks that a single output file may be written: absent, or (with `force`) a file — never a
/// folder or anything else — and that the folder it goes in can exist.
pub fn check_output_file(path: &Path, force: bool) -> Result<()> {
    check_parents(path)?;
    sweep_stale(path);
    let Ok(meta) = std::fs::symlink_metadata(path) else {
        return Ok(());
    };
    if !force {
        return Err(LlsError::OutputExists {
            path: path.to_path_buf(),
        });
    }
    if !meta.is_file() {
        return Err(LlsError::NotOurs {
            path: path.to_path_buf(),
            marker: MARKER,
            holds: describe_contents(path),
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
        OutputDir::create(&out, false).unwrap().commit().unwrap();
        assert!(matches!(
            OutputDir::create(&out, false),
            Err(LlsError::OutputExists { .. })
        ));
        let d = OutputDir::create(&out, true).unwrap();
        std::fs::write(d.path().join("b.txt"), b"y").unwrap();
        d.commit().unwrap();
        assert!(out.join("b.txt").exists());
    }

    #[test]
    fn force_replaces_only_folders_lls_wrote() {
        let base = tempfile::tempdir().unwrap();
        let user = base.path().join("scan");
        std::fs::create_dir(&user).unwrap();
        std::fs::write(user.join("capture.toml"), b"format = 1").unwrap();
        let refused = OutputDir::create(&user, true);
        assert!(
            matches!(refused, Err(LlsError::NotOurs { .. })),
            "a user's folder was accepted"
        );
        assert!(format!("{}", refused.err().unwrap()).contains("capture.toml"));
        assert_eq!(std::fs::read(user.join("capture.toml")).unwrap(), b"format = 1");
        // A file where a folder goes is not replaced either.
        let file = base.path().join("notes.txt");
        std::fs::write(&file, b"x").unwrap();
        assert!(matches!(OutputDir::create(&file, true), Err(LlsError::NotOurs { .. })));
        // What lls wrote carries the marker and may be replaced.
        let ours = base.path().join("maps");
        OutputDir::create(&ours, false).unwrap().commit().unwrap();
        assert!(written_by_lls(&ours));
        OutputDir::create(&ours, true).unwrap().commit().unwrap();
    }

    #[test]
    fn outputs_may_not_be_contain_or_lie_inside_inputs() {
        let base = tempfile::tempdir().unwrap();
        let scan = base.path().join("proj").join("scan");
        std::fs::create_dir_all(&scan).unwrap();
        let relation = |out: &Path| match check_apart(&[out], &[&scan]) {
            Err(LlsError::OutputOverlapsInput { relation, .. }) => relation,
            other => panic!("{out:?}: {other:?}"),
        };
        assert_eq!(relation(&scan), "be");
        assert_eq!(relation(&scan.join(".")), "be");
        assert_eq!(relation(&scan.join("x").join("..")), "be");
        assert_eq!(relation(&base.path().join("proj")), "contain");
        assert_eq!(relation(&scan.join("maps")), "lie inside");
        check_apart(&[&base.path().join("proj").join("maps")], &[&scan]).unwrap();
        check_apart(&[&base.path().join("proj").join("scan-maps")], &[&scan]).unwrap();
        // Two outputs of one command must not overlap either.
        let a = base.path().join("a");
        assert!(check_apart(&[&a, &a.join("b")], &[]).is_err());
    }

    #[test]
    fn stale_temporaries_of_dead_processes_are_swept() {
        if process_alive(1).is_none() {
            eprintln!("skipped: no /proc here to tell a dead process");
            return;
        }
        let base = tempfile::tempdir().unwrap();
        let out = base.path().join("maps");
        // PIDs near u32::MAX are never alive (Linux caps them at 2^22).
        let stale_pid_dir = base.path().join(format!(".maps.{}.tmp", u32::MAX - 1));
        std::fs::create_dir(&stale_pid_dir).unwrap();
        std::fs::write(stale_pid_dir.join(MARKER), b"").unwrap();
        let unmarked = base.path().join(format!(".maps.{}.old", u32::MAX - 2));
        std::fs::create_dir(&unmarked).unwrap();
        std::fs::write(base.path().join(".maps.notapid.tmp"), b"").unwrap();
        OutputDir::create(&out, false).unwrap().commit().unwrap();
        assert!(!stale_pid_dir.exists(), "a dead process's temporary folder was left");
        assert!(unmarked.exists(), "a folder without the marker was removed");
        assert!(base.path().join(".maps.notapid.tmp").exists());
    }

    #[test]
    fn a_file_in_the_way_is_named() {
        let base = tempfile::tempdir().unwrap();
        let f = base.path().join("f");
        std::fs::write(&f, b"x").unwrap();
        let e = OutputDir::create(&f.join("maps"), false).err().unwrap();
        assert!(format!("{e}").contains("is a file, not a folder"), "{e}");
        assert!(check_output_file(&f.join("img.png"), false).is_err());
        assert_eq!(std::fs::read(&f).unwrap(), b"x");
    }
}
