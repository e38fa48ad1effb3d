//! Paths in a manifest (issue 19): a capture folder is self-contained, so every file it names —
//! frames, the response curve, the §8 photographs, the calibration photographs — is relative to
//! it and stays inside it. Absolute paths and `..` that climbs out are refused, naming the field;
//! so are names no file system holds (over `MAX_PATH_BYTES`, a component over 255 bytes, NUL).

use super::limits::MAX_PATH_BYTES;
use super::schema::RawPhotographs;
use crate::{LlsError, Result};
use std::path::{Component, Path, PathBuf};

/// `name`, a path relative to the capture folder `root` that stays inside it, joined to it
/// (a capture folder is self-contained: no absolute paths, no `..` out of it).
pub fn inside(root: &Path, file: &Path, field: &str, name: &str) -> Result<PathBuf> {
    let err = |problem: String| LlsError::manifest(file, field, problem);
    if name.is_empty() {
        return Err(err("an empty file name".into()));
    }
    if name.len() > MAX_PATH_BYTES {
        return Err(err(format!(
            "a file name of {} bytes (at most {MAX_PATH_BYTES})",
            name.len()
        )));
    }
    if name.contains('\0') {
        return Err(err(format!("{name:?} contains a NUL character")));
    }
    let mut depth = 0i64;
    for c in Path::new(name).components() {
        match c {
            Component::Normal(n) if n.len() > 255 => {
                return Err(err(format!("a file name component of {} bytes (at most 255)", n.len())))
            }
            Component::Normal(_) => depth += 1,
            Component::CurDir => {}
            Component::ParentDir => depth -= 1,
            Component::RootDir | Component::Prefix(_) => {
                return Err(err(format!(
                    "{name:?} is an absolute path; paths are relative to the capture folder, which is self-contained"
                )))
            }
        }
        if depth < 0 {
            return Err(err(format!(
                "{name:?} climbs out of the capture folder; paths stay inside it"
            )));
        }
    }
    Ok(root.join(name))
}

impl RawPhotographs {
    /// Checks that every photograph's path stays inside the capture folder (see [`inside`]).
    pub fn check_paths(&self, file: &Path) -> Result<()> {
        let root = Path::new("");
        for (k, p) in self.checkerboard.iter().enumerate() {
            inside(root, file, &format!("photographs.checkerboard[{k}]"), p)?;
        }
        for (k, p) in self.bracket.iter().flatten().enumerate() {
            inside(root, file, &format!("photographs.bracket[{k}]"), p)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_stay_inside_the_capture_folder() {
        let (root, file) = (Path::new("/scan"), Path::new("/scan/capture.toml"));
        assert_eq!(inside(root, file, "f", "a/b.png").unwrap(), Path::new("/scan/a/b.png"));
        assert!(inside(root, file, "f", "a/../b.png").is_ok());
        for (bad, why) in [
            ("/etc/passwd", "absolute"),
            ("../x.png", "climbs out"),
            ("a/../../x.png", "climbs out"),
            ("", "empty"),
            ("a\0b", "NUL"),
        ] {
            let e = inside(root, file, "pass[0].frames", bad).unwrap_err().to_string();
            assert!(e.contains("pass[0].frames") && e.contains(why), "{bad:?}: {e}");
        }
        let long = "x".repeat(300);
        assert!(inside(root, file, "f", &long).unwrap_err().to_string().contains("255"));
    }
}
