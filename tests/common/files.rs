//! File helpers shared by the end-to-end tests (no `lls` in here, so that any test binary can
//! take this file alone).

use std::path::Path;

/// Copies the folder `from` to `to` (created), recursively: files and folders, no links.
pub fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let t = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &t);
        } else {
            std::fs::copy(e.path(), t).unwrap();
        }
    }
}
