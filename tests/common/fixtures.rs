//! Small in-memory fixtures shared by the end-to-end tests: a camera and maps around it.

use lls::capture::{Camera, Intrinsics};
use lls::maps::{Maps, MaterialMaps};
use lls::Vec3;

/// A `width`×`height` pinhole camera (principal point at the image centre, no distortion)
/// 600 mm from the origin, tilted `tilt_deg` from the normal (`Camera::tilted`).
pub fn camera(width: usize, height: usize, focal_px: f64, tilt_deg: f64) -> Camera {
    Camera::tilted(
        Intrinsics::centred(width as u32, height as u32, focal_px),
        Vec3::zeros(),
        600.0,
        tilt_deg,
    )
}

/// Maps of `material` seen by `camera`: residual 0, every pixel valid, no optional map, not a
/// tile. Set the other fields on the result.
pub fn maps(material: MaterialMaps, camera: Camera, source: &str) -> Maps {
    Maps::new(material, camera, source)
}
