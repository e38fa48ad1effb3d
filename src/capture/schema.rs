//! The serde schema of `capture.toml`: raw structs that mirror the TOML exactly (format
//! `lls-capture`, version 1, `docs/capture-format.md`). Nothing here is validated; that is
//! [`super::manifest`]'s work (`Capture::from_raw`). Fixed-length arrays are read through
//! [`exact`] so that `[0.0, 1.0, 2.0]` where two numbers belong is an error, not a silently
//! dropped third number.

use super::{Camera, Response};
use serde::{Deserialize, Deserializer, Serialize};

/// The whole `capture.toml`, as written.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawManifest {
    /// The format's name; must be `"lls-capture"`.
    pub format: String,
    /// The format's version (this build reads [`super::manifest::FORMAT_VERSION`]).
    pub version: u32,
    /// `[camera]`: the calibrated camera and its response.
    pub camera: RawCamera,
    /// `[light]`: the linear light source's geometry.
    pub light: RawLight,
    /// `[[pass]]`: the sweeps of the tube over the sample, one per mounting angle β.
    #[serde(rename = "pass")]
    pub passes: Vec<RawPass>,
    /// `[calibration]`: the reference the frames' scale is calibrated on (§6.2).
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
    /// `[object]`: where the object lies on the light box (what `lls rectify` keeps by default).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub object: Option<RawObject>,
}

/// `[object]`: the object's area on the light box, without the calibration strips.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawObject {
    /// [x0, z0, x1, z1]: the object's rectangle on the xz plane, world mm (x0 < x1, z0 < z1).
    #[serde(deserialize_with = "exact")]
    pub region_mm: [f64; 4],
}

/// `[photographs]`: the checkerboard (first flat on the light box, then any tilted views) and an
/// optional exposure bracket, paths relative to the manifest's folder.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawPhotographs {
    /// The checkerboard photographs: first the board flat on the light box (it defines the world
    /// frame's y = 0 plane), then any tilted views.
    pub checkerboard: Vec<String>,
    /// Inner corners along the board's x (columns) and z (rows).
    #[serde(deserialize_with = "exact")]
    pub inner_corners: [usize; 2],
    /// Side of one checkerboard square, mm.
    pub square_mm: f64,
    /// Photographs of one static scene at several exposure times (times: `bracket_times`, else
    /// `times.txt` beside the first, else EXIF).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub bracket: Option<Vec<String>>,
    /// Exposure times in the bracket's order, e.g. "1/64,1/32".
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub bracket_times: Option<String>,
}

/// `[laser]`: the laser line the frames show (§3, §7.1).
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawLaser {
    /// Colour channel the laser shows in: "red", "green" or "blue".
    pub channel: String,
    /// Largest height of the object above the light box, mm (bounds the laser search; default 10).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub max_relief_mm: Option<f64>,
}

/// `[translucency]`: the two photographs of §8, paths relative to the manifest's folder.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawTranslucency {
    /// The object lit from behind by the light box (tube and laser off).
    pub backlit: String,
    /// The light box alone, object removed, same exposure.
    pub lightbox: String,
}

/// `[camera]`: intrinsics, distortion, pose in the world frame (mm) and response.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawCamera {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Focal length, pixels.
    pub focal_px: f64,
    /// Principal point (x right, y down from the top-left corner), pixels.
    #[serde(deserialize_with = "exact")]
    pub principal_point_px: [f64; 2],
    /// The camera's centre of projection, world frame, mm (y > 0: above the sample).
    #[serde(deserialize_with = "exact")]
    pub position_mm: [f64; 3],
    /// Radial distortion coefficients on normalised coordinates (`lls calibrate camera`); 0 when
    /// absent, so manifests written before they existed still parse.
    #[serde(skip_serializing_if = "is_zero", default)]
    pub k1: f64,
    /// The second radial distortion coefficient (of r⁴; `k1` is of r²), on normalised
    /// coordinates; 0 when absent.
    #[serde(skip_serializing_if = "is_zero", default)]
    pub k2: f64,
    /// Rows of the rotation matrix taking camera directions (x right, y down, z forward) to world.
    #[serde(skip_serializing_if = "Option::is_none", default, deserialize_with = "exact_matrix")]
    pub world_from_camera: Option<[[f64; 3]; 3]>,
    /// Alternative to `world_from_camera`: the point the camera looks at (world up is up).
    #[serde(skip_serializing_if = "Option::is_none", default, deserialize_with = "exact_opt")]
    pub look_at_mm: Option<[f64; 3]>,
    /// `noise = { read = …, photon = … }`: the camera's noise per linear sample, when known
    /// (`fit::noise`); absent, the fit estimates it.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub noise: Option<RawNoise>,
    /// `[camera.response]`: the camera's response curve.
    pub response: RawResponse,
}

/// `[camera] noise`: standard deviations of one linear sample (full scale 1).
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawNoise {
    /// Read noise, a fraction of full scale.
    pub read: f64,
    /// Photon-like noise, a fraction of the sample's value.
    pub photon: f64,
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

/// `[camera.response]`: how encoded frame values map to linear radiance.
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

/// `[light]`: the tube and the laser mounted beside it (§3), mm.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawLight {
    /// The tube's diameter, mm (1 to 100).
    pub tube_diameter_mm: f64,
    /// The tube's length, mm (10 to 10 000).
    pub tube_length_mm: f64,
    /// Height h of the tube's axis above the light box (the xz plane), mm (above the tube's radius).
    pub height_mm: f64,
    /// The distance d from the tube's axis back to the laser plane, mm (0 to 1000; §3: 38).
    pub laser_offset_mm: f64,
}

/// One `[[pass]]`: a sweep of the tube at one mounting angle β. (Read and written through
/// [`PassToml`], where `frames` and `frame_pattern` each take one exposure's form or a
/// bracket's.)
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(from = "PassToml", into = "PassToml")]
pub struct RawPass {
    /// The pass's name (unique in the manifest; names its outputs and messages).
    pub name: String,
    /// The tube's mounting angle β about the y axis, degrees (within ±45; 0: axis along x).
    pub beta_deg: f64,
    /// Explicit ordered list of frame files, relative to the capture folder …
    pub frames: Option<Vec<String>>,
    /// … or a pattern with `{index}` or `{index:04}` and a count.
    pub frame_pattern: Option<String>,
    /// A bracket's frames (`frames = [[…], …]`): one list per exposure, in `exposure_times`'
    /// order (issue 20 §2) …
    pub bracket_frames: Option<Vec<Vec<String>>>,
    /// … or one pattern per exposure (`frame_pattern = ["…", …]`) with `frame_count`.
    pub bracket_patterns: Option<Vec<String>>,
    /// A bracket's exposure times, one per exposure (any unit; the merged frames are in the
    /// units of time 1).
    pub exposure_times: Option<Vec<f64>>,
    /// With `frame_pattern`: the number of frames.
    pub frame_count: Option<usize>,
    /// With `frame_pattern`: the first frame's index (default 0).
    pub first_index: Option<usize>,
    /// Tube axis centre (x, z) per frame, mm …
    pub light_positions_mm: Option<Vec<[f64; 2]>>,
    /// … or the first frame's centre and the step between frames, mm.
    pub light_start_mm: Option<[f64; 2]>,
    /// With `light_start_mm`: the (x, z) step of the tube's centre from one frame to the next, mm.
    pub light_step_mm: Option<[f64; 2]>,
}

/// `frames` as written: one exposure's list, or one list per exposure of a bracket.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(untagged)]
pub enum FramesToml {
    /// `frames = ["a.png", …]`.
    One(Vec<String>),
    /// `frames = [["a_e0.png", …], ["a_e1.png", …]]`.
    Bracket(Vec<Vec<String>>),
}

/// `frame_pattern` as written: one pattern, or one per exposure of a bracket.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(untagged)]
pub enum PatternToml {
    /// `frame_pattern = "f_{index:04}.png"`.
    One(String),
    /// `frame_pattern = ["f_{index:04}_e0.png", "f_{index:04}_e1.png"]`.
    Bracket(Vec<String>),
}

/// A `[[pass]]` table exactly as written (see [`RawPass`] for the fields).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PassToml {
    name: String,
    beta_deg: f64,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    frames: Option<FramesToml>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    frame_pattern: Option<PatternToml>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    exposure_times: Option<Vec<f64>>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    frame_count: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    first_index: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none", default, deserialize_with = "exact_list")]
    light_positions_mm: Option<Vec<[f64; 2]>>,
    #[serde(skip_serializing_if = "Option::is_none", default, deserialize_with = "exact_opt")]
    light_start_mm: Option<[f64; 2]>,
    #[serde(skip_serializing_if = "Option::is_none", default, deserialize_with = "exact_opt")]
    light_step_mm: Option<[f64; 2]>,
}

impl From<PassToml> for RawPass {
    fn from(t: PassToml) -> Self {
        let (frames, bracket_frames) = match t.frames {
            None => (None, None),
            Some(FramesToml::One(v)) => (Some(v), None),
            Some(FramesToml::Bracket(v)) => (None, Some(v)),
        };
        let (frame_pattern, bracket_patterns) = match t.frame_pattern {
            None => (None, None),
            Some(PatternToml::One(v)) => (Some(v), None),
            Some(PatternToml::Bracket(v)) => (None, Some(v)),
        };
        RawPass {
            name: t.name,
            beta_deg: t.beta_deg,
            frames,
            frame_pattern,
            bracket_frames,
            bracket_patterns,
            exposure_times: t.exposure_times,
            frame_count: t.frame_count,
            first_index: t.first_index,
            light_positions_mm: t.light_positions_mm,
            light_start_mm: t.light_start_mm,
            light_step_mm: t.light_step_mm,
        }
    }
}

impl From<RawPass> for PassToml {
    fn from(p: RawPass) -> Self {
        PassToml {
            name: p.name,
            beta_deg: p.beta_deg,
            frames: (p.frames.map(FramesToml::One)).or(p.bracket_frames.map(FramesToml::Bracket)),
            frame_pattern: (p.frame_pattern.map(PatternToml::One)).or(p.bracket_patterns.map(PatternToml::Bracket)),
            exposure_times: p.exposure_times,
            frame_count: p.frame_count,
            first_index: p.first_index,
            light_positions_mm: p.light_positions_mm,
            light_start_mm: p.light_start_mm,
            light_step_mm: p.light_step_mm,
        }
    }
}

/// `[calibration]`: the reference of known reflectance.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawCalibration {
    /// `[calibration.diffuse_strip]`: the diffuse strip of §6.2.
    pub diffuse_strip: RawStrip,
}

/// The diffuse calibration strip: where it is in the image, and its reflectance.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawStrip {
    /// [x0, y0, width, height] in pixels.
    #[serde(deserialize_with = "exact")]
    pub region_px: [u32; 4],
    /// ρ_standard per channel (R, G, B), in (0, 1].
    #[serde(deserialize_with = "exact")]
    pub rho: [f64; 3],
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
        noise: None,
        response: RawResponse {
            kind: response.kind().to_string(),
            file: response_file,
            clip_linear: None,
        },
    }
}

/// An array of exactly `N` values (serde's own reading of `[T; N]` from TOML stops after `N`
/// and ignores the rest).
fn to_array<E: serde::de::Error, T, const N: usize>(v: Vec<T>) -> Result<[T; N], E> {
    let n = v.len();
    v.try_into()
        .map_err(|_| E::custom(format!("expected an array of {N} numbers, found {n}")))
}

fn exact<'de, D: Deserializer<'de>, T: Deserialize<'de>, const N: usize>(d: D) -> Result<[T; N], D::Error> {
    to_array(Vec::<T>::deserialize(d)?)
}

fn exact_opt<'de, D: Deserializer<'de>, T: Deserialize<'de>, const N: usize>(d: D) -> Result<Option<[T; N]>, D::Error> {
    Ok(Some(to_array(Vec::<T>::deserialize(d)?)?))
}

fn exact_list<'de, D: Deserializer<'de>>(d: D) -> Result<Option<Vec<[f64; 2]>>, D::Error> {
    let rows = Vec::<Vec<f64>>::deserialize(d)?;
    Ok(Some(rows.into_iter().map(to_array).collect::<Result<_, _>>()?))
}

fn exact_matrix<'de, D: Deserializer<'de>>(d: D) -> Result<Option<[[f64; 3]; 3]>, D::Error> {
    let rows = Vec::<Vec<f64>>::deserialize(d)?;
    let rows: Vec<[f64; 3]> = rows.into_iter().map(to_array).collect::<Result<_, _>>()?;
    Ok(Some(to_array(rows)?))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Issue 19: `light_step_mm = [0.0, 1.0, 2.0]` had its third number silently dropped.
    #[test]
    fn arrays_of_the_wrong_length_are_refused() {
        #[derive(Deserialize)]
        struct T {
            #[serde(default, deserialize_with = "exact_opt")]
            a: Option<[f64; 2]>,
            #[serde(default, deserialize_with = "exact_matrix")]
            m: Option<[[f64; 3]; 3]>,
        }
        assert_eq!(toml::from_str::<T>("a = [0.0, 1.0]").unwrap().a, Some([0.0, 1.0]));
        let m = toml::from_str::<T>("m = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]")
            .unwrap()
            .m;
        assert_eq!(m.unwrap()[2], [0.0, 0.0, 1.0]);
        assert!(toml::from_str::<T>("").unwrap().a.is_none());
        for bad in ["a = [0.0, 1.0, 2.0]", "a = [1.0]", "m = [[1.0, 0.0, 0.0], [0.0, 1.0]]"] {
            let e = toml::from_str::<T>(bad).err().expect(bad).to_string();
            assert!(e.contains("expected an array of"), "{bad}: {e}");
        }
    }
}
