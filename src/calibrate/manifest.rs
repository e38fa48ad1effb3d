//! Writing a calibrated camera into a capture manifest's `[camera]` table (`docs/capture-format.md`).
//!
//! The manifest is edited as a TOML table, so it may still lack the camera's numbers (a rig that
//! knows only its photographs and physical constants); everything outside `[camera]` (and
//! `[camera.response]`) is kept, and the comment lines at the top of the file too (comments
//! elsewhere are lost: the `toml` crate does not keep them). The file is replaced atomically; an
//! existing calibration (`camera.focal_px`) is replaced only with `force`.

use crate::capture::Camera;
use crate::{LlsError, Result};
use std::path::Path;
use toml::Value;

/// The `[camera]` fields of a calibrated camera (not the response), as a TOML table.
pub fn camera_table(c: &Camera) -> toml::Table {
    let m = c.world_from_camera;
    let mut t = toml::Table::new();
    let arr = |v: &[f64]| Value::Array(v.iter().map(|&x| Value::Float(round(x))).collect());
    t.insert("width".into(), Value::Integer(c.intrinsics.width as i64));
    t.insert("height".into(), Value::Integer(c.intrinsics.height as i64));
    t.insert("focal_px".into(), Value::Float(round(c.intrinsics.focal_px)));
    t.insert("principal_point_px".into(), arr(&c.intrinsics.principal_point_px));
    t.insert(
        "position_mm".into(),
        arr(&[c.position_mm.x, c.position_mm.y, c.position_mm.z]),
    );
    t.insert("k1".into(), Value::Float(round(c.distortion.k1)));
    t.insert("k2".into(), Value::Float(round(c.distortion.k2)));
    t.insert(
        "world_from_camera".into(),
        Value::Array((0..3).map(|r| arr(&[m[(r, 0)], m[(r, 1)], m[(r, 2)]])).collect()),
    );
    t
}

/// Nine significant digits: enough for µm and µrad, short enough to read.
fn round(x: f64) -> f64 {
    if x == 0.0 || !x.is_finite() {
        return x;
    }
    let d = 9 - x.abs().log10().ceil() as i32;
    let s = 10f64.powi(d);
    (x * s).round() / s
}

/// The `[camera]` table as TOML text (what is printed when no manifest is given).
pub fn camera_toml(c: &Camera) -> String {
    let mut root = toml::Table::new();
    root.insert("camera".into(), Value::Table(camera_table(c)));
    toml::to_string(&root).unwrap_or_default()
}

/// Writes `camera` into the manifest at `path` (a file, or a capture folder holding
/// `capture.toml`). Fails when the manifest already holds a calibration and `force` is false, or
/// when its image size differs from the photographs'.
pub fn write_camera_into_manifest(path: &Path, camera: &Camera, force: bool) -> Result<std::path::PathBuf> {
    edit_manifest(path, |file, root| {
        let cam = root
            .entry("camera")
            .or_insert_with(|| Value::Table(toml::Table::new()))
            .as_table_mut()
            .ok_or_else(|| LlsError::manifest(file, "camera", "expected a table"))?;
        if cam.contains_key("focal_px") && !force {
            return Err(LlsError::manifest(
                file,
                "camera.focal_px",
                "the manifest already holds a camera calibration; use --force to replace it",
            ));
        }
        for (field, want) in [("width", camera.intrinsics.width), ("height", camera.intrinsics.height)] {
            if let Some(v) = cam.get(field).and_then(|v| v.as_integer()) {
                if v != want as i64 {
                    return Err(LlsError::manifest(
                        file,
                        format!("camera.{field}"),
                        format!("the manifest says {v} pixels but the checkerboard photographs are {want}"),
                    ));
                }
            }
        }
        cam.remove("look_at_mm");
        for (k, v) in camera_table(camera) {
            cam.insert(k, v);
        }
        if !cam.contains_key("response") {
            let mut r = toml::Table::new();
            r.insert("kind".into(), Value::String("srgb".into()));
            cam.insert("response".into(), Value::Table(r));
        }
        Ok(())
    })
}

/// Points the manifest's `camera.response` at a recovered curve file (`kind = "table"`), by a
/// path relative to the manifest's folder where the curve lies inside it. An existing table
/// response naming another file is replaced only with `force`.
pub fn write_response_into_manifest(path: &Path, curve: &Path, force: bool) -> Result<std::path::PathBuf> {
    edit_manifest(path, |file, root| {
        let folder = file.parent().unwrap_or(Path::new("."));
        let abs = |p: &Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
        let (curve_abs, folder_abs) = (abs(curve), abs(folder));
        let name = curve_abs
            .strip_prefix(&folder_abs)
            .map(|p| p.to_path_buf())
            .unwrap_or(curve_abs.clone())
            .to_string_lossy()
            .to_string();
        let cam = root
            .entry("camera")
            .or_insert_with(|| Value::Table(toml::Table::new()))
            .as_table_mut()
            .ok_or_else(|| LlsError::manifest(file, "camera", "expected a table"))?;
        let resp = cam
            .entry("response")
            .or_insert_with(|| Value::Table(toml::Table::new()))
            .as_table_mut()
            .ok_or_else(|| LlsError::manifest(file, "camera.response", "expected a table"))?;
        let old = resp.get("file").and_then(|v| v.as_str()).map(str::to_string);
        if old.as_deref().is_some_and(|o| o != name) && !force {
            return Err(LlsError::manifest(
                file,
                "camera.response.file",
                format!("already names {:?}; use --force to replace it", old.unwrap_or_default()),
            ));
        }
        resp.insert("kind".into(), Value::String("table".into()));
        resp.insert("file".into(), Value::String(name));
        Ok(())
    })
}

const LIGHT_FIELDS: [&str; 3] = ["light_positions_mm", "light_start_mm", "light_step_mm"];

/// The manifest at `path` (a file, or a capture folder holding `capture.toml`).
fn manifest_file(path: &Path) -> std::path::PathBuf {
    if path.is_dir() {
        path.join(crate::capture::MANIFEST_NAME)
    } else {
        path.to_path_buf()
    }
}

/// Reads the manifest at `path`, lets `edit` change its TOML (given the file, for errors), and
/// writes it back atomically, its leading comment lines kept. Returns the file.
fn edit_manifest(path: &Path, edit: impl FnOnce(&Path, &mut toml::Table) -> Result<()>) -> Result<std::path::PathBuf> {
    let file = manifest_file(path);
    let text = std::fs::read_to_string(&file).map_err(|e| LlsError::io(&file, e))?;
    let mut root: toml::Table = toml::from_str(&text).map_err(|e| LlsError::ManifestSyntax {
        file: file.clone(),
        message: e.to_string(),
    })?;
    edit(&file, &mut root)?;
    let header: String = text
        .lines()
        .take_while(|l| l.trim_start().starts_with('#'))
        .map(|l| format!("{l}\n"))
        .collect();
    let body = toml::to_string(&root).map_err(|e| LlsError::setting("manifest", e.to_string()))?;
    crate::atomic::write_file(&file, (header + &body).as_bytes())?;
    Ok(file)
}

/// Loads a capture for `lls calibrate light`: passes that have no light positions yet (they are
/// what is being calibrated) get placeholder ones, so the rest of the manifest is validated as
/// usual.
pub fn load_capture_for_light(path: &Path) -> Result<crate::capture::Capture> {
    let file = manifest_file(path);
    let text = std::fs::read_to_string(&file).map_err(|e| LlsError::io(&file, e))?;
    let syntax = |e: &dyn std::fmt::Display| LlsError::ManifestSyntax {
        file: file.clone(),
        message: e.to_string(),
    };
    let mut root: toml::Table = toml::from_str(&text).map_err(|e| syntax(&e))?;
    if let Some(passes) = root.get_mut("pass").and_then(|p| p.as_array_mut()) {
        for p in passes.iter_mut().filter_map(|p| p.as_table_mut()) {
            if LIGHT_FIELDS.iter().all(|f| !p.contains_key(*f)) {
                let pair = |a: f64, b: f64| Value::Array(vec![Value::Float(a), Value::Float(b)]);
                p.insert("light_start_mm".into(), pair(0.0, 0.0));
                p.insert("light_step_mm".into(), pair(0.0, 1.0));
            }
        }
    }
    let raw: crate::capture::manifest::RawManifest = root.try_into().map_err(|e| syntax(&e))?;
    let dir = file.parent().unwrap_or(Path::new(".")).to_path_buf();
    crate::capture::Capture::from_raw(raw, &dir, &file)
}

/// Writes a pass's light motion into the manifest: `light_start_mm` and `light_step_mm` (the
/// fitted line) when no frame is an outlier, else `light_positions_mm` per frame (the line, and
/// at a gantry slip the frame's own laser position). Existing positions are replaced only with
/// `force`.
pub fn write_light_into_manifest(
    path: &Path,
    pass: usize,
    motion: &crate::calibrate::light::LightMotion,
    force: bool,
) -> Result<std::path::PathBuf> {
    edit_manifest(path, |file, root| {
        let field = format!("pass[{pass}]");
        let p = root
            .get_mut("pass")
            .and_then(|p| p.as_array_mut())
            .and_then(|a| a.get_mut(pass))
            .and_then(|p| p.as_table_mut())
            .ok_or_else(|| LlsError::manifest(file, &field, "no such pass"))?;
        if LIGHT_FIELDS.iter().any(|f| p.contains_key(*f)) && !force {
            return Err(LlsError::manifest(
                file,
                format!("{field}.light_start_mm"),
                "the pass already has light positions; use --force to replace them",
            ));
        }
        for f in LIGHT_FIELDS {
            p.remove(f);
        }
        let pair = |v: [f64; 2]| Value::Array(v.iter().map(|&x| Value::Float(round(x))).collect());
        if motion.outliers.is_empty() && crate::calibrate::light::prior::is_uniform(motion) {
            p.insert("light_start_mm".into(), pair(motion.start_mm));
            p.insert("light_step_mm".into(), pair(motion.step_mm));
        } else {
            p.insert(
                "light_positions_mm".into(),
                Value::Array(motion.light_xz_mm.iter().map(|&c| pair(c)).collect()),
            );
        }
        Ok(())
    })
}
