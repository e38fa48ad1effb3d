//! The manifest's `[camera]` table validated (part of [`super::manifest`]'s validation): the
//! intrinsics, distortion, position and orientation, and the response curve.

use super::limits::*;
use super::manifest::{finite, inside};
use super::schema::{RawCamera, RawNoise, RawResponse};
use super::{Camera, Intrinsics, RadialDistortion, Response};
use crate::{LlsError, Result, Vec3};
use nalgebra::Matrix3;
use std::path::Path;

/// The `[camera]` table: intrinsics, position (mm, world frame; above the xz plane), distortion
/// and orientation, checked in that order.
pub(super) fn validate_camera(c: &RawCamera, file: &Path) -> Result<Camera> {
    let intr = validate_intrinsics(c, file)?;
    finite(file, "camera.position_mm", c.position_mm)?;
    let distortion = validate_distortion(c, file)?;
    let pos = Vec3::from(c.position_mm);
    if pos.y <= 0.0 {
        return Err(LlsError::manifest(
            file,
            "camera.position_mm",
            format!("camera must be above the xz plane (y > 0 mm), found y = {}", pos.y),
        ));
    }
    validate_orientation(c, file, intr, distortion, pos)
}

/// `[camera] noise`: both standard deviations finite, ≥ 0 and below 1 (full scale, or the
/// sample's value).
pub(super) fn validate_noise(n: &RawNoise, file: &Path) -> Result<super::manifest::CameraNoise> {
    for (field, v) in [("camera.noise.read", n.read), ("camera.noise.photon", n.photon)] {
        if !(v.is_finite() && (0.0..1.0).contains(&v)) {
            return Err(LlsError::manifest(
                file,
                field,
                format!("expected a standard deviation in [0, 1) (a fraction of full scale for read, of the value for photon), found {v}"),
            ));
        }
    }
    Ok(super::manifest::CameraNoise {
        read: n.read,
        photon: n.photon,
    })
}

/// The image size (pixels), focal length (pixels) and principal point (pixels, image frame).
fn validate_intrinsics(c: &RawCamera, file: &Path) -> Result<Intrinsics> {
    let err = |field: &str, problem: String| LlsError::manifest(file, field, problem);
    for (field, v) in [("camera.width", c.width), ("camera.height", c.height)] {
        if v == 0 || v > MAX_CAMERA_SIDE_PX {
            return Err(err(
                field,
                format!("expected 1 to {MAX_CAMERA_SIDE_PX} pixels, found {v}"),
            ));
        }
    }
    if c.width as u64 * c.height as u64 > MAX_CAMERA_PIXELS {
        return Err(err(
            "camera.width",
            format!(
                "image size {}×{} is more than {MAX_CAMERA_PIXELS} pixels",
                c.width, c.height
            ),
        ));
    }
    if !(c.focal_px.is_finite() && c.focal_px > 1.0) {
        return Err(err(
            "camera.focal_px",
            format!("expected a focal length in pixels > 1, found {}", c.focal_px),
        ));
    }
    finite(file, "camera.principal_point_px", c.principal_point_px)?;
    let (w, h) = (c.width as f64, c.height as f64);
    let [cx, cy] = c.principal_point_px;
    if !((-w..=2.0 * w).contains(&cx) && (-h..=2.0 * h).contains(&cy)) {
        return Err(err(
            "camera.principal_point_px",
            format!(
                "[{cx}, {cy}] lies more than an image's size outside the {}×{} image",
                c.width, c.height
            ),
        ));
    }
    Ok(Intrinsics {
        width: c.width,
        height: c.height,
        focal_px: c.focal_px,
        principal_point_px: c.principal_point_px,
    })
}

/// The radial distortion coefficients k1, k2 (unitless, of the normalised image radius).
fn validate_distortion(c: &RawCamera, file: &Path) -> Result<RadialDistortion> {
    for (field, k) in [("camera.k1", c.k1), ("camera.k2", c.k2)] {
        if !(k.is_finite() && k.abs() <= 10.0) {
            return Err(LlsError::manifest(
                file,
                field,
                format!("expected a radial distortion coefficient within ±10, found {k}"),
            ));
        }
    }
    Ok(RadialDistortion { k1: c.k1, k2: c.k2 })
}

/// The camera's orientation: exactly one of a world-from-camera rotation matrix and a point
/// (mm, world frame) to look at.
fn validate_orientation(
    c: &RawCamera,
    file: &Path,
    intr: Intrinsics,
    distortion: RadialDistortion,
    pos: Vec3,
) -> Result<Camera> {
    let err = |field: &str, problem: String| LlsError::manifest(file, field, problem);
    match (c.world_from_camera, c.look_at_mm) {
        (Some(m), None) => {
            finite(
                file,
                "camera.world_from_camera",
                [m[0], m[1], m[2]].concat().try_into().unwrap_or([f64::NAN; 9]),
            )?;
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
        (None, Some(t)) if !t.iter().all(|v| v.is_finite()) || Vec3::from(t) == pos => Err(err(
            "camera.look_at_mm",
            format!("expected a finite point other than the camera's position, found {t:?}"),
        )),
        (None, Some(t)) => Ok(Camera::look_at(intr, pos, Vec3::from(t), Vec3::y()).with_distortion(distortion)),
        _ => Err(err(
            "camera",
            "give exactly one of `world_from_camera` and `look_at_mm`".into(),
        )),
    }
}

/// The `[camera.response]` table: the response curve, and the linear value at or above which a
/// sample counts as clipped where the manifest states one (`clip_linear`; the default depends on
/// the frames' sample type: [`super::Capture::clip_level`]).
pub(super) fn validate_response(r: &RawResponse, root: &Path, file: &Path) -> Result<(Response, Option<f64>)> {
    let err = |field: &str, problem: String| LlsError::manifest(file, field, problem);
    let resp = match r.kind.as_str() {
        "linear" => Response::Linear,
        "srgb" => Response::Srgb,
        "table" => {
            let f = r
                .file
                .as_ref()
                .ok_or_else(|| err("camera.response.file", "kind = \"table\" needs a curve file".into()))?;
            let path = inside(root, file, "camera.response.file", f)?;
            let len = super::frame_check::check_input_file(file, "camera.response.file", &path)?;
            if len > MAX_RESPONSE_FILE_BYTES {
                return Err(err(
                    "camera.response.file",
                    format!(
                        "{}: {len} bytes; a curve file is at most {MAX_RESPONSE_FILE_BYTES}",
                        path.display()
                    ),
                ));
            }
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
            if let Some(k) = vals.iter().position(|v| !v.is_finite()) {
                return Err(err(
                    "camera.response.file",
                    format!(
                        "{}: value {} is {}; expected finite linear values",
                        path.display(),
                        k + 1,
                        vals[k]
                    ),
                ));
            }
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
    if let Some(clip) = r.clip_linear {
        if !clip.is_finite() || clip <= 0.0 {
            return Err(err(
                "camera.response.clip_linear",
                format!("expected a finite value > 0, found {clip}"),
            ));
        }
    }
    Ok((resp, r.clip_linear))
}
