//! The paths a job's scripts name: relative to the job folder's parent (where `submit.sh`
//! submits from, so the tasks' working directory), or absolute where the user gave them so.
//! Nothing of the machine that planned the job (its working directory, home, binary) goes in.

use crate::{LlsError, Result};
use std::path::{Component, Path, PathBuf};

/// The folder the scripts' relative paths start from: the job folder's parent, absolute.
pub fn job_base(job: &Path) -> PathBuf {
    let job = crate::atomic::resolved(job);
    job.parent().map(Path::to_path_buf).unwrap_or(job)
}

/// The job folder's own name (the scripts name their folder by it).
pub fn job_name(job: &Path) -> String {
    crate::atomic::resolved(job)
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_else(|| "job".into())
}

/// The folder of a plan's tile maps: `OUT.tiles` beside `OUT`.
pub fn tiles_root(out: &Path) -> PathBuf {
    let name = out
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_else(|| "maps".into());
    out.with_file_name(format!("{name}.tiles"))
}

/// `path` as the scripts name it: kept when absolute, else relative to `base` (absolute).
pub fn as_seen_from(base: &Path, path: &Path) -> PathBuf {
    if path.is_absolute() {
        return path.to_path_buf();
    }
    relative(base, &crate::atomic::resolved(path))
}

/// The relative path from the absolute folder `base` to the absolute `target` (`.` for itself).
pub fn relative(base: &Path, target: &Path) -> PathBuf {
    let b: Vec<Component> = base.components().collect();
    let t: Vec<Component> = target.components().collect();
    let common = b.iter().zip(&t).take_while(|(x, y)| x == y).count();
    let mut out = PathBuf::new();
    for _ in common..b.len() {
        out.push("..");
    }
    for c in &t[common..] {
        out.push(c.as_os_str());
    }
    if out.as_os_str().is_empty() {
        out.push(".");
    }
    out
}

/// Marks a script executable (mode 755 on Unix; nothing elsewhere).
pub fn make_executable(path: &Path) -> Result<()> {
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o755)).map_err(|e| LlsError::io(path, e))?;
    }
    let _ = path;
    Ok(())
}

/// `s` quoted for a POSIX shell: in single quotes, a single quote written `'\''`.
pub fn shell_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn relative_paths_climb_and_descend() {
        let r = |a: &str, b: &str| relative(Path::new(a), Path::new(b));
        assert_eq!(r("/w/x", "/w/x/scan"), PathBuf::from("scan"));
        assert_eq!(r("/w/x", "/w/y/scan"), PathBuf::from("../y/scan"));
        assert_eq!(r("/w/x", "/w/x"), PathBuf::from("."));
        assert_eq!(r("/", "/a/b"), PathBuf::from("a/b"));
    }

    #[test]
    fn tiles_sit_beside_the_maps_and_quotes_survive() {
        assert_eq!(tiles_root(Path::new("out/maps")), PathBuf::from("out/maps.tiles"));
        assert_eq!(shell_quote("it's"), r"'it'\''s'");
    }
}
