//! The capture manifest (`capture.toml`): schema, parsing and validation (paper §4.1 lists what a
//! capture session records). The format is versioned and documented in `docs/capture-format.md`.
//!
//! Raw serde structs mirror the TOML; [`Capture::load`] turns them into validated, typed values
//! and reports the first problem as [`LlsError::Manifest`] naming the file and the field.

use super::{Camera, Intrinsics, LightRig, Pass, RadialDistortion, Response};
use crate::{LlsError, Result, Vec3};
use nalgebra::Matrix3;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// File name of the manifest inside a capture folder.
pub const MANIFEST_NAME: &str = "capture.toml";
/// The manifest format version this build reads and writes.
pub const FORMAT_VERSION: u32 = 1;

/// A rectangle of pixels: x0, y0 (top-left, inclusive), width, height.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct PixelRect {
    pub x0: u32,
    pub y0: u32,
    pub width: u32,
    pub height: u32,
}

impl PixelRect {
    /// The whole `width`×`height` image.
    pub fn full(width: usize, height: usize) -> Self {
        Self {
            x0: 0,
            y0: 0,
            width: width as u32,
            height: height as u32,
        }
    }
    pub fn len(&self) -> usize {
        self.width as usize * self.height as usize
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Image pixel (i, j) of rectangle pixel `p` (row-major within the rectangle).
    pub fn pixel(&self, p: usize) -> (usize, usize) {
        let w = self.width as usize;
        (self.x0 as usize + p % w, self.y0 as usize + p / w)
    }
    /// Whether `other` lies entirely inside this rectangle.
    pub fn contains_rect(&self, other: &PixelRect) -> bool {
        other.x0 >= self.x0
            && other.y0 >= self.y0
            && other.x0 + other.width <= self.x0 + self.width
            && other.y0 + other.height <= self.y0 + self.height
    }
    /// Parses `X0,Y0,W,H`.
    pub fn parse(s: &str) -> Option<Self> {
        let v: Vec<u32> = s.split(',').map(|p| p.trim().parse().ok()).collect::<Option<_>>()?;
        match v[..] {
            [x0, y0, width, height] if width > 0 && height > 0 => Some(Self { x0, y0, width, height }),
            _ => None,
        }
    }
    pub fn contains(&self, i: usize, j: usize) -> bool {
        i >= self.x0 as usize
            && i < (self.x0 + self.width) as usize
            && j >= self.y0 as usize
            && j < (self.y0 + self.height) as usize
    }
}

/// The diffuse calibration strip of §6.2: a region of known diffuse reflectance ρ_standard.
#[derive(Clone, Debug, PartialEq)]
pub struct DiffuseStrip {
    pub region: PixelRect,
    pub rho: [f64; 3],
}

/// A validated capture.
#[derive(Clone, Debug)]
pub struct Capture {
    /// The capture folder (frame paths are resolved against it).
    pub root: PathBuf,
    pub camera: Camera,
    pub response: Response,
    pub rig: LightRig,
    pub passes: Vec<Pass>,
    pub diffuse_strip: DiffuseStrip,
    /// Linear value at or above which a sample counts as clipped (default: 0.995 × the response's
    /// largest value).
    pub clip_linear: f64,
    /// The laser line, when the frames show it (§7.1).
    pub laser: Option<LaserSpec>,
    /// Backlit and light-box frames (§8).
    pub translucency: Option<TranslucencyFrames>,
}

/// The laser line seen in the frames.
#[derive(Clone, Debug, PartialEq)]
pub struct LaserSpec {
    /// 0 red, 1 green, 2 blue.
    pub channel: usize,
    pub max_relief_mm: f64,
}

/// The two photographs of §8.
#[derive(Clone, Debug, PartialEq)]
pub struct TranslucencyFrames {
    pub backlit: PathBuf,
    pub lightbox: PathBuf,
}

// ---------------------------------------------------------------- raw TOML schema

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawManifest {
    pub format: String,
    pub version: u32,
    pub camera: RawCamera,
    pub light: RawLight,
    #[serde(rename = "pass")]
    pub passes: Vec<RawPass>,
    pub calibration: RawCalibration,
    /// The laser line of §3/§7.1, when the frames show it.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub laser: Option<RawLaser>,
    /// The backlit and empty light-box photographs of §8.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub translucency: Option<RawTranslucency>,
    /// The calibration photographs `lls calibrate all` derives `[camera]` and the light
    /// positions from (kept after calibration, as the record of where they came from).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub photographs: Option<RawPhotographs>,
}

/// `[photographs]`: the checkerboard (first flat on the light box, then any tilted views) and an
/// optional exposure bracket, paths relative to the manifest's folder.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawPhotographs {
    pub checkerboard: Vec<String>,
    /// Inner corners along the board's x (columns) and z (rows).
    pub inner_corners: [usize; 2],
    pub square_mm: f64,
    /// Photographs of one static scene at several exposure times (times: `bracket_times`, else
    /// `times.txt` beside the first, else EXIF).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub bracket: Option<Vec<String>>,
    /// Exposure times in the bracket's order, e.g. "1/64,1/32".
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub bracket_times: Option<String>,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawLaser {
    /// Colour channel the laser shows in: "red", "green" or "blue".
    pub channel: String,
    /// Largest height of the object above the light box, mm (bounds the laser search; default 10).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub max_relief_mm: Option<f64>,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawTranslucency {
    /// The object lit from behind by the light box (tube and laser off).
    pub backlit: String,
    /// The light box alone, object removed, same exposure.
    pub lightbox: String,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawCamera {
    pub width: u32,
    pub height: u32,
    pub focal_px: f64,
    pub principal_point_px: [f64; 2],
    pub position_mm: [f64; 3],
    /// Radial distortion coefficients on normalised coordinates (`lls calibrate camera`); 0 when
    /// absent, so manifests written before they existed still parse.
    #[serde(skip_serializing_if = "is_zero", default)]
    pub k1: f64,
    #[serde(skip_serializing_if = "is_zero", default)]
    pub k2: f64,
    /// Rows of the rotation matrix taking camera directions (x right, y down, z forward) to world.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub world_from_camera: Option<[[f64; 3]; 3]>,
    /// Alternative to `world_from_camera`: the point the camera looks at (world up is up).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub look_at_mm: Option<[f64; 3]>,
    pub response: RawResponse,
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawResponse {
    /// "linear", "srgb" or "table".
    pub kind: String,
    /// For "table": a text file of linear values, one per line (or comma separated), for encoded
    /// values evenly spaced over [0, 1].
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub file: Option<String>,
    /// Linear value treated as clipped; default 0.995 of the curve's top.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub clip_linear: Option<f64>,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawLight {
    pub tube_diameter_mm: f64,
    pub tube_length_mm: f64,
    pub height_mm: f64,
    pub laser_offset_mm: f64,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawPass {
    pub name: String,
    pub beta_deg: f64,
    /// Explicit ordered list of frame files, relative to the capture folder …
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub frames: Option<Vec<String>>,
    /// … or a pattern with `{index}` or `{index:04}` and a count.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub frame_pattern: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub frame_count: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub first_index: Option<usize>,
    /// Tube axis centre (x, z) per frame, mm …
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub light_positions_mm: Option<Vec<[f64; 2]>>,
    /// … or the first frame's centre and the step between frames, mm.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub light_start_mm: Option<[f64; 2]>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub light_step_mm: Option<[f64; 2]>,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawCalibration {
    pub diffuse_strip: RawStrip,
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawStrip {
    /// [x0, y0, width, height] in pixels.
    pub region_px: [u32; 4],
    /// ρ_standard per channel (R, G, B), in (0, 1].
    pub rho: [f64; 3],
}

// ---------------------------------------------------------------- validation

impl Capture {
    /// Reads and validates `dir/capture.toml` (or a manifest path directly).
    pub fn load(path: &Path) -> Result<Self> {
        let (root, file) = if path.is_dir() {
            (path.to_path_buf(), path.join(MANIFEST_NAME))
        } else {
            (
                path.parent().unwrap_or(Path::new(".")).to_path_buf(),
                path.to_path_buf(),
            )
        };
        let text = std::fs::read_to_string(&file).map_err(|e| LlsError::io(&file, e))?;
        let raw: RawManifest = toml::from_str(&text).map_err(|e| {
            let table = toml::from_str::<toml::Table>(&text).unwrap_or_default();
            let calibrated = table.get("camera").and_then(|c| c.get("focal_px")).is_some();
            if !calibrated && table.contains_key("photographs") {
                return LlsError::manifest(
                    &file,
                    "camera",
                    format!(
                        "not calibrated yet: the manifest lists calibration [photographs]; run `lls calibrate all {}` first",
                        root.display()
                    ),
                );
            }
            LlsError::ManifestSyntax {
                file: file.clone(),
                message: e.to_string(),
            }
        })?;
        Self::from_raw(raw, &root, &file)
    }

    /// Validates a parsed manifest. `root` resolves relative paths; `file` names errors.
    pub fn from_raw(raw: RawManifest, root: &Path, file: &Path) -> Result<Self> {
        let err = |field: &str, problem: String| LlsError::manifest(file, field, problem);
        if raw.format != "lls-capture" {
            return Err(err(
                "format",
                format!("expected \"lls-capture\", found {:?}", raw.format),
            ));
        }
        if raw.version != FORMAT_VERSION {
            return Err(err(
                "version",
                format!("this build reads version {FORMAT_VERSION}, found {}", raw.version),
            ));
        }
        let camera = validate_camera(&raw.camera, file)?;
        let (response, clip_linear) = validate_response(&raw.camera.response, root, file)?;
        let l = &raw.light;
        positive(file, "light.tube_diameter_mm", l.tube_diameter_mm, 1.0, 100.0)?;
        positive(file, "light.tube_length_mm", l.tube_length_mm, 10.0, 10_000.0)?;
        positive(file, "light.height_mm", l.height_mm, 1.0, 2000.0)?;
        if l.height_mm <= l.tube_diameter_mm / 2.0 {
            return Err(err("light.height_mm", "must exceed the tube radius".into()));
        }
        if !(0.0..=1000.0).contains(&l.laser_offset_mm) {
            return Err(err(
                "light.laser_offset_mm",
                format!("expected 0 to 1000 mm, found {}", l.laser_offset_mm),
            ));
        }
        let rig = LightRig {
            tube_diameter_mm: l.tube_diameter_mm,
            tube_length_mm: l.tube_length_mm,
            height_mm: l.height_mm,
            laser_offset_mm: l.laser_offset_mm,
        };
        if raw.passes.is_empty() {
            return Err(err("pass", "at least one [[pass]] is required".into()));
        }
        let mut passes = Vec::new();
        for (k, p) in raw.passes.iter().enumerate() {
            passes.push(validate_pass(p, k, root, file)?);
        }
        let s = &raw.calibration.diffuse_strip;
        let region = PixelRect {
            x0: s.region_px[0],
            y0: s.region_px[1],
            width: s.region_px[2],
            height: s.region_px[3],
        };
        let (w, h) = (camera.intrinsics.width, camera.intrinsics.height);
        if region.width == 0 || region.height == 0 {
            return Err(err(
                "calibration.diffuse_strip.region_px",
                "width and height must be > 0".into(),
            ));
        }
        if region.x0 + region.width > w || region.y0 + region.height > h {
            return Err(err(
                "calibration.diffuse_strip.region_px",
                format!(
                    "region [{}, {}, {}, {}] lies outside the {w}×{h} image",
                    region.x0, region.y0, region.width, region.height
                ),
            ));
        }
        for (c, &r) in s.rho.iter().enumerate() {
            if !(r > 0.0 && r <= 1.0) {
                return Err(err(
                    "calibration.diffuse_strip.rho",
                    format!("channel {c}: expected a reflectance in (0, 1], found {r}"),
                ));
            }
        }
        let laser = match &raw.laser {
            None => None,
            Some(l) => {
                let channel = match l.channel.as_str() {
                    "red" => 0,
                    "green" => 1,
                    "blue" => 2,
                    other => {
                        return Err(err(
                            "laser.channel",
                            format!("expected \"red\", \"green\" or \"blue\", found {other:?}"),
                        ))
                    }
                };
                let max_relief_mm = l.max_relief_mm.unwrap_or(10.0);
                if !(max_relief_mm.is_finite() && (0.1..=100.0).contains(&max_relief_mm)) {
                    return Err(err(
                        "laser.max_relief_mm",
                        format!("expected 0.1 to 100 mm, found {max_relief_mm}"),
                    ));
                }
                Some(LaserSpec { channel, max_relief_mm })
            }
        };
        let translucency = raw.translucency.as_ref().map(|t| TranslucencyFrames {
            backlit: root.join(&t.backlit),
            lightbox: root.join(&t.lightbox),
        });
        Ok(Capture {
            root: root.to_path_buf(),
            laser,
            translucency,
            camera,
            response,
            rig,
            passes,
            diffuse_strip: DiffuseStrip { region, rho: s.rho },
            clip_linear,
        })
    }
}

fn positive(file: &Path, field: &str, v: f64, lo: f64, hi: f64) -> Result<()> {
    if !(v.is_finite() && v >= lo && v <= hi) {
        return Err(LlsError::manifest(
            file,
            field,
            format!("expected {lo} to {hi} (mm), found {v}"),
        ));
    }
    Ok(())
}

fn validate_camera(c: &RawCamera, file: &Path) -> Result<Camera> {
    let err = |field: &str, problem: String| LlsError::manifest(file, field, problem);
    if c.width == 0 || c.height == 0 || c.width > 100_000 || c.height > 100_000 {
        return Err(err(
            "camera.width",
            format!("image size {}×{} is out of range", c.width, c.height),
        ));
    }
    if !(c.focal_px.is_finite() && c.focal_px > 1.0) {
        return Err(err(
            "camera.focal_px",
            format!("expected a focal length in pixels > 1, found {}", c.focal_px),
        ));
    }
    let intr = Intrinsics {
        width: c.width,
        height: c.height,
        focal_px: c.focal_px,
        principal_point_px: c.principal_point_px,
    };
    for (field, k) in [("camera.k1", c.k1), ("camera.k2", c.k2)] {
        if !(k.is_finite() && k.abs() <= 10.0) {
            return Err(err(
                field,
                format!("expected a radial distortion coefficient within ±10, found {k}"),
            ));
        }
    }
    let distortion = RadialDistortion { k1: c.k1, k2: c.k2 };
    let pos = Vec3::from(c.position_mm);
    if pos.y <= 0.0 {
        return Err(err(
            "camera.position_mm",
            format!("camera must be above the xz plane (y > 0 mm), found y = {}", pos.y),
        ));
    }
    match (c.world_from_camera, c.look_at_mm) {
        (Some(m), None) => {
            let r = Matrix3::from_row_slice(&[
                m[0][0], m[0][1], m[0][2], m[1][0], m[1][1], m[1][2], m[2][0], m[2][1], m[2][2],
            ]);
            let orth = (r.transpose() * r - Matrix3::identity()).norm();
            if orth > 1e-6 || (r.determinant() - 1.0).abs() > 1e-6 {
                return Err(err(
                    "camera.world_from_camera",
                    "expected a rotation matrix (orthonormal, det +1)".into(),
                ));
            }
            Ok(Camera {
                intrinsics: intr,
                distortion,
                position_mm: pos,
                world_from_camera: r,
            })
        }
        (None, Some(t)) => Ok(Camera::look_at(intr, pos, Vec3::from(t), Vec3::y()).with_distortion(distortion)),
        _ => Err(err(
            "camera",
            "give exactly one of `world_from_camera` and `look_at_mm`".into(),
        )),
    }
}

fn validate_response(r: &RawResponse, root: &Path, file: &Path) -> Result<(Response, f64)> {
    let err = |field: &str, problem: String| LlsError::manifest(file, field, problem);
    let resp = match r.kind.as_str() {
        "linear" => Response::Linear,
        "srgb" => Response::Srgb,
        "table" => {
            let f = r
                .file
                .as_ref()
                .ok_or_else(|| err("camera.response.file", "kind = \"table\" needs a curve file".into()))?;
            let path = root.join(f);
            let text = std::fs::read_to_string(&path)
                .map_err(|e| err("camera.response.file", format!("{}: {e}", path.display())))?;
            // `#` starts a comment that runs to the end of its line.
            let vals: std::result::Result<Vec<f64>, _> = text
                .lines()
                .flat_map(|l| {
                    l.split('#')
                        .next()
                        .unwrap_or("")
                        .split(|c: char| c == ',' || c.is_whitespace())
                })
                .filter(|s| !s.is_empty())
                .map(|s| s.parse::<f64>())
                .collect();
            let vals = vals.map_err(|e| {
                err(
                    "camera.response.file",
                    format!("{}: not a list of numbers ({e})", path.display()),
                )
            })?;
            if vals.len() < 2 || vals.windows(2).any(|w| w[1] < w[0]) {
                return Err(err(
                    "camera.response.file",
                    format!("{}: expected ≥ 2 non-decreasing values", path.display()),
                ));
            }
            Response::Table(vals)
        }
        other => {
            return Err(err(
                "camera.response.kind",
                format!("expected \"linear\", \"srgb\" or \"table\", found {other:?}"),
            ))
        }
    };
    let top = resp.to_linear(1.0);
    let clip = r.clip_linear.unwrap_or(0.995 * top);
    if clip.is_nan() || clip <= 0.0 {
        return Err(err(
            "camera.response.clip_linear",
            format!("expected > 0, found {clip}"),
        ));
    }
    Ok((resp, clip))
}

fn validate_pass(p: &RawPass, k: usize, root: &Path, file: &Path) -> Result<Pass> {
    let field = |f: &str| format!("pass[{k}].{f}");
    let err = |f: &str, problem: String| LlsError::manifest(file, field(f), problem);
    if !(p.beta_deg.is_finite() && p.beta_deg.abs() <= 45.0) {
        return Err(err(
            "beta_deg",
            format!("expected an angle in degrees within ±45, found {}", p.beta_deg),
        ));
    }
    let names: Vec<String> = match (&p.frames, &p.frame_pattern) {
        (Some(list), None) => list.clone(),
        (None, Some(pat)) => {
            let n = p
                .frame_count
                .ok_or_else(|| err("frame_count", "required with frame_pattern".into()))?;
            let first = p.first_index.unwrap_or(0);
            (first..first + n)
                .map(|i| expand_pattern(pat, i))
                .collect::<Option<Vec<_>>>()
                .ok_or_else(|| {
                    err(
                        "frame_pattern",
                        format!("expected a pattern containing {{index}} or {{index:0N}}, found {pat:?}"),
                    )
                })?
        }
        _ => return Err(err("frames", "give exactly one of `frames` and `frame_pattern`".into())),
    };
    if names.len() < 3 {
        return Err(err(
            "frames",
            format!("a pass needs at least 3 frames, found {}", names.len()),
        ));
    }
    let n = names.len();
    let light_xz_mm = match (&p.light_positions_mm, p.light_start_mm, p.light_step_mm) {
        (Some(list), None, None) => {
            if list.len() != n {
                return Err(err(
                    "light_positions_mm",
                    format!("expected one position per frame ({n}), found {}", list.len()),
                ));
            }
            list.clone()
        }
        (None, Some(s), Some(d)) => {
            if d[0].abs() + d[1].abs() < 1e-9 || d[0].abs() + d[1].abs() > 100.0 {
                return Err(err(
                    "light_step_mm",
                    format!("expected a step between frames of 0 to 100 mm, found {d:?}"),
                ));
            }
            (0..n)
                .map(|i| [s[0] + d[0] * i as f64, s[1] + d[1] * i as f64])
                .collect()
        }
        _ => {
            return Err(err(
                "light_positions_mm",
                "give `light_positions_mm`, or `light_start_mm` and `light_step_mm`".into(),
            ))
        }
    };
    if light_xz_mm.iter().flatten().any(|v| !v.is_finite()) {
        return Err(err(
            "light_positions_mm",
            "positions must be finite numbers (mm)".into(),
        ));
    }
    Ok(Pass {
        name: p.name.clone(),
        beta_rad: p.beta_deg.to_radians(),
        frames: names.iter().map(|s| root.join(s)).collect(),
        light_xz_mm,
    })
}

/// Expands `{index}` or `{index:0N}` in a frame pattern.
pub fn expand_pattern(pat: &str, i: usize) -> Option<String> {
    let start = pat.find("{index")?;
    let end = start + pat[start..].find('}')?;
    let spec = &pat[start + 6..end];
    let num = if spec.is_empty() {
        i.to_string()
    } else {
        let width: usize = spec.strip_prefix(":0")?.parse().ok()?;
        format!("{i:0width$}")
    };
    Some(format!("{}{}{}", &pat[..start], num, &pat[end + 1..]))
}

/// Builds the raw manifest for a capture (used by the simulator to write `capture.toml`).
pub fn raw_camera(camera: &Camera, response: &Response, response_file: Option<String>) -> RawCamera {
    let m = camera.world_from_camera;
    RawCamera {
        width: camera.intrinsics.width,
        height: camera.intrinsics.height,
        focal_px: camera.intrinsics.focal_px,
        principal_point_px: camera.intrinsics.principal_point_px,
        position_mm: [camera.position_mm.x, camera.position_mm.y, camera.position_mm.z],
        k1: camera.distortion.k1,
        k2: camera.distortion.k2,
        world_from_camera: Some([
            [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
            [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
            [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
        ]),
        look_at_mm: None,
        response: RawResponse {
            kind: response.kind().to_string(),
            file: response_file,
            clip_linear: None,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn patterns() {
        assert_eq!(expand_pattern("f_{index:04}.png", 7).unwrap(), "f_0007.png");
        assert_eq!(expand_pattern("{index}.exr", 12).unwrap(), "12.exr");
        assert!(expand_pattern("nope.png", 1).is_none());
    }
}
