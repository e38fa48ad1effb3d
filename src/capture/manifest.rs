//! The capture manifest (`capture.toml`): schema, parsing and validation (paper §4.1 lists what a
//! capture session records). The format is versioned and documented in `docs/capture-format.md`.
//!
//! Raw serde structs mirror the TOML; [`Capture::load`] turns them into validated, typed values
//! and reports the first problem as [`LlsError::Manifest`] naming the file and the field.

use super::limits::*;
use super::manifest_camera::{validate_camera, validate_noise, validate_response};
pub use super::paths::inside;
pub use super::rect::PixelRect;
pub use super::schema::*;
use super::{Camera, LightRig, Pass, Response};
use crate::{LlsError, Result};
use std::path::{Path, PathBuf};

/// File name of the manifest inside a capture folder.
pub const MANIFEST_NAME: &str = "capture.toml";
/// The manifest format version this build reads and writes.
pub const FORMAT_VERSION: u32 = 1;

/// The diffuse calibration strip of §6.2: a region of known diffuse reflectance ρ_standard.
#[derive(Clone, Debug, PartialEq)]
pub struct DiffuseStrip {
    /// Where the strip lies in the image (pixels).
    pub region: PixelRect,
    /// Its diffuse reflectance ρ_standard per channel (R, G, B), in (0, 1].
    pub rho: [f64; 3],
}

/// A validated capture.
#[derive(Clone, Debug)]
pub struct Capture {
    /// The capture folder (frame paths are resolved against it).
    pub root: PathBuf,
    /// The calibrated camera (intrinsics, distortion, pose in the world frame, mm).
    pub camera: Camera,
    /// The camera's response: encoded frame values → linear radiance.
    pub response: Response,
    /// The linear light source: the tube's size and height, and the laser's offset (mm).
    pub rig: LightRig,
    /// The passes of the tube over the sample, one per mounting angle β.
    pub passes: Vec<Pass>,
    /// The diffuse calibration strip of §6.2.
    pub diffuse_strip: DiffuseStrip,
    /// `camera.response.clip_linear` as the manifest states it: the linear value at or above
    /// which a sample counts as clipped. [`Capture::clip_level`] gives the level the fit uses.
    pub clip_linear: Option<f64>,
    /// The laser line, when the frames show it (§7.1).
    pub laser: Option<LaserSpec>,
    /// Backlit and light-box frames (§8).
    pub translucency: Option<TranslucencyFrames>,
    /// `[object] region_mm`: the object's rectangle [x0, z0, x1, z1] on the xz plane, world mm,
    /// when the capture declares it.
    pub object_region_mm: Option<[f64; 4]>,
    /// `[camera] noise`: the camera's noise per linear sample, when the manifest gives it
    /// (`fit::noise`; absent, the fit estimates it).
    pub noise: Option<CameraNoise>,
}

/// The camera's noise per linear sample x (full scale 1): variance read² + (photon · x)².
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraNoise {
    /// Read noise: standard deviation, a fraction of full scale.
    pub read: f64,
    /// Photon-like noise: standard deviation, a fraction of the sample's value.
    pub photon: f64,
}

/// The laser line seen in the frames.
#[derive(Clone, Debug, PartialEq)]
pub struct LaserSpec {
    /// 0 red, 1 green, 2 blue.
    pub channel: usize,
    /// The highest the surface may rise above y = 0 (mm, default 10): each frame is searched for
    /// the line only where a point up to that height could show it.
    pub max_relief_mm: f64,
}

/// The two photographs of §8.
#[derive(Clone, Debug, PartialEq)]
pub struct TranslucencyFrames {
    /// The object lit from behind by the light box.
    pub backlit: PathBuf,
    /// The light box alone, the object removed (the division's denominator).
    pub lightbox: PathBuf,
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
        let len = super::frame_check::regular_file(&file).map_err(|p| LlsError::Image {
            file: file.clone(),
            problem: p,
        })?;
        if len > MAX_MANIFEST_BYTES {
            return Err(LlsError::ManifestSyntax {
                file,
                message: format!("{len} bytes; a manifest is at most {MAX_MANIFEST_BYTES}"),
            });
        }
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
        let noise = raw.camera.noise.map(|n| validate_noise(&n, file)).transpose()?;
        let (response, clip_linear) = validate_response(&raw.camera.response, root, file)?;
        let rig = validate_light(&raw.light, file)?;
        let mut passes = validate_passes(&raw.passes, root, file)?;
        super::bracket::set_clip_levels(&mut passes, integer_clip_level(&response, clip_linear));
        let pixels = camera.intrinsics.width as u64 * camera.intrinsics.height as u64;
        let frames: u64 = passes.iter().map(|p| p.files()).sum();
        if pixels.saturating_mul(frames) > MAX_PIXEL_FRAMES {
            return Err(err(
                "pass",
                format!(
                    "{pixels} pixels × {frames} frames is more than the {MAX_PIXEL_FRAMES} pixel-frames a capture may hold"
                ),
            ));
        }
        let diffuse_strip = validate_strip(&raw.calibration.diffuse_strip, &camera, file)?;
        let laser = raw.laser.as_ref().map(|l| validate_laser(l, file)).transpose()?;
        let translucency = match raw.translucency.as_ref() {
            None => None,
            Some(t) => Some(TranslucencyFrames {
                backlit: inside(root, file, "translucency.backlit", &t.backlit)?,
                lightbox: inside(root, file, "translucency.lightbox", &t.lightbox)?,
            }),
        };
        if let Some(ph) = &raw.photographs {
            ph.check_paths(file)?;
        }
        let object_region_mm = raw.object.as_ref().map(|o| validate_object(o, file)).transpose()?;
        Ok(Capture {
            object_region_mm,
            root: root.to_path_buf(),
            laser,
            translucency,
            camera,
            response,
            rig,
            passes,
            diffuse_strip,
            clip_linear,
            noise,
        })
    }

    /// The linear level at or above which a sample counts as clipped, for frames whose samples
    /// are floats (`float_frames`: OpenEXR, float TIFF) or integers (8/16-bit PNG, TIFF, JPEG).
    /// `camera.response.clip_linear` where the manifest states it; otherwise 0.995 × the
    /// response's largest value for integer frames and for float frames through a curve
    /// (`srgb`, `table`: encoded values in [0, 1]), and no level at all (+∞) for float frames
    /// with a `linear` response: an HDR frame is in its renderer's or merger's own units, and
    /// values above 1 are data (`docs/capture-format.md`).
    ///
    /// A bracketed capture's frames are merged (`capture::bracket`) into frames in the units of
    /// exposure time 1, whose level is the integer frames' level / the shortest exposure time:
    /// a merged sample reaches it only where every exposure of it is clipped.
    pub fn clip_level(&self, float_frames: bool) -> f64 {
        if let Some(b) = self.passes.iter().find_map(|p| p.bracket.as_ref()) {
            return b.merged_clip_linear;
        }
        match self.clip_linear {
            Some(c) => c,
            None if float_frames && self.response == Response::Linear => f64::INFINITY,
            None => integer_clip_level(&self.response, None),
        }
    }
}

/// The clip level of integer frames: `clip_linear` where the manifest states it, else 0.995 ×
/// the response's largest value.
fn integer_clip_level(response: &Response, clip_linear: Option<f64>) -> f64 {
    clip_linear.unwrap_or_else(|| 0.995 * response.to_linear(1.0))
}

/// The `[object]` table: a finite rectangle with x0 < x1 and z0 < z1 (mm).
fn validate_object(o: &RawObject, file: &Path) -> Result<[f64; 4]> {
    let [x0, z0, x1, z1] = o.region_mm;
    finite(file, "object.region_mm", o.region_mm)?;
    if !(x0 < x1 && z0 < z1) {
        return Err(LlsError::manifest(
            file,
            "object.region_mm",
            format!(
                "expected [x0, z0, x1, z1] with x0 < x1 and z0 < z1 (mm), found {:?}",
                o.region_mm
            ),
        ));
    }
    Ok(o.region_mm)
}

/// The `[light]` table: the tube's diameter and length, its height over the sample and the
/// laser's offset from it (all mm).
fn validate_light(l: &RawLight, file: &Path) -> Result<LightRig> {
    let err = |field: &str, problem: String| LlsError::manifest(file, field, problem);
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
    Ok(LightRig {
        tube_diameter_mm: l.tube_diameter_mm,
        tube_length_mm: l.tube_length_mm,
        height_mm: l.height_mm,
        laser_offset_mm: l.laser_offset_mm,
    })
}

/// The `[[pass]]` list: 1 to [`MAX_PASSES`] passes, each valid, no two with the same frames or
/// the same name.
fn validate_passes(raw: &[RawPass], root: &Path, file: &Path) -> Result<Vec<Pass>> {
    let err = |field: &str, problem: String| LlsError::manifest(file, field, problem);
    if raw.is_empty() {
        return Err(err("pass", "at least one [[pass]] is required".into()));
    }
    if raw.len() > MAX_PASSES {
        return Err(err("pass", format!("at most {MAX_PASSES} passes, found {}", raw.len())));
    }
    let mut passes: Vec<Pass> = Vec::new();
    for (k, p) in raw.iter().enumerate() {
        let pass = validate_pass(p, k, root, file)?;
        if let Some(q) = passes
            .iter()
            .position(|q| q.bracket.is_some() != pass.bracket.is_some())
        {
            return Err(err(
                &format!("pass[{k}].exposure_times"),
                format!(
                    "pass[{q}] is {}bracketed and this pass is {}: every pass or none holds an exposure bracket",
                    if passes[q].bracket.is_some() { "" } else { "not " },
                    if pass.bracket.is_some() { "" } else { "not" }
                ),
            ));
        }
        if let Some(q) = passes.iter().position(|q| q.frames == pass.frames) {
            return Err(err(
                &format!("pass[{k}]"),
                format!(
                    "the same frames as pass[{q}] (`{}`): a pass listed twice?",
                    passes[q].name
                ),
            ));
        }
        if let Some(q) = passes.iter().position(|q| q.name == pass.name) {
            return Err(err(
                &format!("pass[{k}].name"),
                format!("`{}` is also pass[{q}]'s name", pass.name),
            ));
        }
        passes.push(pass);
    }
    Ok(passes)
}

/// The `[calibration.diffuse_strip]` table: a non-empty region (pixels) inside the image, and
/// its reflectance ρ_standard per channel in (0, 1].
fn validate_strip(s: &RawStrip, camera: &Camera, file: &Path) -> Result<DiffuseStrip> {
    let err = |field: &str, problem: String| LlsError::manifest(file, field, problem);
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
    if !PixelRect::full(w as usize, h as usize).contains_rect(&region) {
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
    Ok(DiffuseStrip { region, rho: s.rho })
}

/// The `[laser]` table: the colour channel the line shows in, and the largest relief (mm) it
/// measures (default 10 mm).
fn validate_laser(l: &RawLaser, file: &Path) -> Result<LaserSpec> {
    let err = |field: &str, problem: String| LlsError::manifest(file, field, problem);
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
    Ok(LaserSpec { channel, max_relief_mm })
}

pub(super) fn finite<const N: usize>(file: &Path, field: &str, v: [f64; N]) -> Result<()> {
    if v.iter().any(|x| !x.is_finite()) {
        return Err(LlsError::manifest(
            file,
            field,
            format!("expected finite numbers, found {v:?}"),
        ));
    }
    Ok(())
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

/// One `[[pass]]` (the `k`-th): the tilt β (degrees, within ±45), the frames, and one light
/// position (x, z; mm, world frame) per frame.
fn validate_pass(p: &RawPass, k: usize, root: &Path, file: &Path) -> Result<Pass> {
    let field = |f: &str| format!("pass[{k}].{f}");
    let err = |f: &str, problem: String| LlsError::manifest(file, field(f), problem);
    if !(p.beta_deg.is_finite() && p.beta_deg.abs() <= 45.0) {
        return Err(err(
            "beta_deg",
            format!("expected an angle in degrees within ±45, found {}", p.beta_deg),
        ));
    }
    let exposures = super::bracket::exposure_names(p, k, file)?;
    let names = &exposures[0];
    if names.len() < MIN_FRAMES_PER_PASS {
        return Err(err(
            "frames",
            format!(
                "a pass needs at least {MIN_FRAMES_PER_PASS} frames, found {}",
                names.len()
            ),
        ));
    }
    let field_of_frames = |e: usize| {
        let f = if p.frames.is_some() || p.bracket_frames.is_some() {
            "frames"
        } else {
            "frame_pattern"
        };
        match exposures.len() {
            1 => field(f),
            _ => field(&format!("{f}[{e}]")),
        }
    };
    let exposure_frames = (exposures.iter().enumerate())
        .map(|(e, list)| {
            list.iter()
                .map(|s| inside(root, file, &field_of_frames(e), s))
                .collect()
        })
        .collect::<Result<Vec<Vec<_>>>>()?;
    let light_xz_mm = pass_light_positions(p, k, names.len(), file)?;
    if light_xz_mm.iter().flatten().any(|v| !v.is_finite()) {
        return Err(err(
            "light_positions_mm",
            "positions must be finite numbers (mm)".into(),
        ));
    }
    let bracket = super::bracket::validate_times(p, k, exposure_frames.len(), file)?.map(|times| super::Bracket {
        times,
        frames: exposure_frames.clone(),
        clip_linear: f64::INFINITY,
        merged_clip_linear: f64::INFINITY,
    });
    Ok(Pass {
        name: p.name.clone(),
        beta_rad: p.beta_deg.to_radians(),
        frames: exposure_frames.into_iter().next().unwrap_or_default(),
        light_xz_mm,
        bracket,
    })
}

/// The pass's frame names (relative to the capture folder): its `frames` list, or its
/// `frame_pattern` expanded over `frame_count` indices from `first_index`.
pub(super) fn pass_frame_names(p: &RawPass, k: usize, file: &Path) -> Result<Vec<String>> {
    let err = |f: &str, problem: String| LlsError::manifest(file, format!("pass[{k}].{f}"), problem);
    Ok(match (&p.frames, &p.frame_pattern) {
        (Some(list), None) => {
            if list.len() > MAX_FRAMES_PER_PASS {
                return Err(err(
                    "frames",
                    format!("at most {MAX_FRAMES_PER_PASS} frames per pass, found {}", list.len()),
                ));
            }
            list.clone()
        }
        (None, Some(pat)) => {
            let n = p
                .frame_count
                .ok_or_else(|| err("frame_count", "required with frame_pattern".into()))?;
            if !(MIN_FRAMES_PER_PASS..=MAX_FRAMES_PER_PASS).contains(&n) {
                return Err(err(
                    "frame_count",
                    format!("expected {MIN_FRAMES_PER_PASS} to {MAX_FRAMES_PER_PASS} frames per pass, found {n}"),
                ));
            }
            let first = p.first_index.unwrap_or(0);
            if first > usize::MAX / 2 {
                return Err(err("first_index", format!("{first} is too large")));
            }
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
    })
}

/// The light's position (x, z; mm, world frame) at each of the pass's `n` frames: the
/// `light_positions_mm` list, or `light_start_mm` plus `i` × `light_step_mm` at frame `i`.
fn pass_light_positions(p: &RawPass, k: usize, n: usize, file: &Path) -> Result<Vec<[f64; 2]>> {
    let field = |f: &str| format!("pass[{k}].{f}");
    let err = |f: &str, problem: String| LlsError::manifest(file, field(f), problem);
    match (&p.light_positions_mm, p.light_start_mm, p.light_step_mm) {
        (Some(list), None, None) => {
            if list.len() != n {
                return Err(err(
                    "light_positions_mm",
                    format!("expected one position per frame ({n}), found {}", list.len()),
                ));
            }
            Ok(list.clone())
        }
        (None, Some(s), Some(d)) => {
            finite(file, &field("light_start_mm"), s)?;
            finite(file, &field("light_step_mm"), d)?;
            if s.iter().any(|v| v.abs() > 1e6) {
                return Err(err(
                    "light_start_mm",
                    format!("expected a position within ±1000000 mm, found {s:?}"),
                ));
            }
            if d[0].abs() + d[1].abs() < 1e-9 || d[0].abs() + d[1].abs() > 100.0 {
                return Err(err(
                    "light_step_mm",
                    format!("expected a step between frames of 0 to 100 mm, found {d:?}"),
                ));
            }
            Ok((0..n)
                .map(|i| [s[0] + d[0] * i as f64, s[1] + d[1] * i as f64])
                .collect())
        }
        _ => Err(err(
            "light_positions_mm",
            "give `light_positions_mm`, or `light_start_mm` and `light_step_mm`".into(),
        )),
    }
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn patterns() {
        assert_eq!(expand_pattern("f_{index:04}.png", 7).unwrap(), "f_0007.png");
        assert_eq!(expand_pattern("{index}.exr", 12).unwrap(), "12.exr");
        assert!(expand_pattern("nope.png", 1).is_none());
    }

    #[test]
    fn object_regions_are_checked() {
        let f = Path::new("capture.toml");
        let ok = RawObject {
            region_mm: [-40.0, -64.0, 40.0, 64.0],
        };
        assert_eq!(validate_object(&ok, f).unwrap(), ok.region_mm);
        for bad in [[1.0, 0.0, 0.0, 1.0], [0.0, 0.0, 1.0, f64::NAN], [0.0, 2.0, 1.0, 2.0]] {
            let e = validate_object(&RawObject { region_mm: bad }, f)
                .unwrap_err()
                .to_string();
            assert!(e.contains("object.region_mm"), "{e}");
        }
    }
}
