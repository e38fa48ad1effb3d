//! The `gphoto2` camera: the command-line tool of libgphoto2 (~2,500 cameras; Debian package
//! `gphoto2`), called as a process so the build needs no C library. Per photograph:
//! `gphoto2 --capture-image-and-download --force-overwrite --filename STEM.%C` in the capture
//! folder (the camera's own format kept: JPEG, or RAW+JPEG — the JPEG is recorded, the RAW kept
//! beside it), parsing its `Saving file as …` lines; then the exposure read back with
//! `--get-config shutterspeed`, `aperture`/`f-number`, `iso` (each `Current: …` line), which
//! the session holds identical across the passes' frames. The bracket sets `shutterspeed` per
//! shot and restores it afterwards. A busy camera (`-110 I/O in progress`, `Device Busy`,
//! `Could not claim the USB device`) is retried.

use super::camera::{Camera, Shot, Taken};
use super::plan::{format_time, RigPlan};
use crate::{LlsError, Result};
use std::path::Path;
use std::process::Command;
use std::time::Duration;

/// Tries of one command on a busy camera, and the pause between them.
const TRIES: usize = 4;
const RETRY_PAUSE: Duration = Duration::from_millis(500);

/// A camera driven through the `gphoto2` tool on PATH.
pub struct Gphoto2Camera {
    /// The shutter speed before the bracket changed it.
    restore_shutter: Option<String>,
}

impl Gphoto2Camera {
    /// The tool is looked for on PATH at the first shot.
    pub fn new(_plan: &RigPlan) -> Self {
        Self { restore_shutter: None }
    }

    fn err(problem: impl Into<String>) -> LlsError {
        LlsError::rig("gphoto2", problem)
    }

    /// Runs `gphoto2 args` in `dir`, retrying while the camera is busy; returns its stdout.
    fn run(dir: &Path, args: &[&str]) -> Result<String> {
        let mut last = String::new();
        for attempt in 0..TRIES {
            let out = Command::new("gphoto2")
                .args(args)
                .current_dir(dir)
                .output()
                .map_err(|e| {
                    Self::err(format!(
                        "cannot run `gphoto2` ({e}): install it (Debian: apt install gphoto2)"
                    ))
                })?;
            let text = format!(
                "{}{}",
                String::from_utf8_lossy(&out.stdout),
                String::from_utf8_lossy(&out.stderr)
            );
            if out.status.success() && !text.contains("*** Error") {
                return Ok(String::from_utf8_lossy(&out.stdout).into_owned());
            }
            last = text
                .lines()
                .filter(|l| !l.trim().is_empty())
                .collect::<Vec<_>>()
                .join(" / ");
            if !is_busy(&text) {
                break;
            }
            eprintln!("  camera busy ({last}); retrying ({}/{})", attempt + 1, TRIES - 1);
            std::thread::sleep(RETRY_PAUSE * (attempt as u32 + 1));
        }
        Err(Self::err(format!("`gphoto2 {}` failed: {last}", args.join(" "))))
    }

    fn get_config(dir: &Path, key: &str) -> Option<String> {
        let out = Self::run(dir, &["--get-config", key]).ok()?;
        out.lines()
            .find_map(|l| l.strip_prefix("Current:"))
            .map(|v| v.trim().to_string())
    }

    /// Shutter, aperture and ISO as the camera reports them.
    fn exposure(dir: &Path) -> Result<String> {
        let shutter = Self::get_config(dir, "shutterspeed")
            .ok_or_else(|| Self::err("cannot read the exposure back (`--get-config shutterspeed`)"))?;
        let aperture = Self::get_config(dir, "aperture").or_else(|| Self::get_config(dir, "f-number"));
        let iso = Self::get_config(dir, "iso");
        let mut e = format!("{shutter} s");
        if let Some(a) = aperture {
            e += &format!(" f/{}", a.trim_start_matches("f/"));
        }
        if let Some(i) = iso {
            e += &format!(" ISO {i}");
        }
        Ok(e)
    }
}

/// gphoto2's messages for a camera that is still busy with the previous shot.
fn is_busy(text: &str) -> bool {
    [
        "-110",
        "I/O in progress",
        "Device Busy",
        "Could not claim the USB device",
        "-53",
    ]
    .iter()
    .any(|m| text.contains(m))
}

/// The files a capture saved (`Saving file as …`), the JPEG (or other frame lls reads) first.
fn saved_files(out: &str) -> Vec<String> {
    let mut files: Vec<String> = out
        .lines()
        .filter_map(|l| l.trim().strip_prefix("Saving file as "))
        .map(|f| f.trim().to_string())
        .collect();
    let readable = |f: &String| {
        let l = f.to_lowercase();
        [".jpg", ".jpeg", ".png", ".tif", ".tiff"]
            .iter()
            .any(|e| l.ends_with(e))
    };
    files.sort_by_key(|f| !readable(f));
    files
}

impl Camera for Gphoto2Camera {
    fn name(&self) -> String {
        "gphoto2".into()
    }

    fn shoot(&mut self, dir: &Path, shot: &Shot) -> Result<Taken> {
        match shot.exposure_s {
            Some(t) => {
                if self.restore_shutter.is_none() {
                    self.restore_shutter = Self::get_config(dir, "shutterspeed");
                }
                Self::run(dir, &["--set-config", &format!("shutterspeed={}", format_time(t))])?;
            }
            None => {
                if let Some(s) = self.restore_shutter.take() {
                    Self::run(dir, &["--set-config", &format!("shutterspeed={s}")])?;
                }
            }
        }
        let name = format!("{}.%C", shot.stem);
        let out = Self::run(
            dir,
            &["--capture-image-and-download", "--force-overwrite", "--filename", &name],
        )?;
        let file = saved_files(&out)
            .into_iter()
            .next()
            .ok_or_else(|| Self::err(format!("no `Saving file as` in its output: {}", out.trim())))?;
        if !dir.join(&file).is_file() {
            return Err(Self::err(format!("said it saved {file}, which is not there")));
        }
        Ok(Taken {
            file,
            exposure: Self::exposure(dir)?,
        })
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn saved_files_put_the_jpeg_first() {
        let out = "New file is in location /capt0000.cr2 on the camera\nSaving file as pass0/frame_0000.cr2\n\
                   New file is in location /capt0000.jpg on the camera\nSaving file as pass0/frame_0000.jpg\n";
        assert_eq!(
            super::saved_files(out),
            ["pass0/frame_0000.jpg", "pass0/frame_0000.cr2"]
        );
        assert!(super::is_busy("*** Error (-110: 'I/O in progress') ***"));
    }
}
