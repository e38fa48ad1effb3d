//! Small in-memory fixtures shared by the end-to-end tests: a camera and maps around it.

use lls::capture::{Camera, Intrinsics};
use lls::maps::{Maps, MaterialMaps};
use lls::Vec3;

/// A `width`×`height` pinhole camera (principal point at the image centre, no distortion)
/// 600 mm from the origin, tilted `tilt_deg` from the normal (`Camera::tilted`).
pub fn camera(width: usize, height: usize, focal_px: f64, tilt_deg: f64) -> Camera {
    let k = Intrinsics {
        width: width as u32,
        height: height as u32,
        focal_px,
        principal_point_px: [width as f64 / 2.0, height as f64 / 2.0],
    };
    Camera::tilted(k, Vec3::zeros(), 600.0, tilt_deg)
}

/// Maps of `material` seen by `camera`: residual 0, every pixel valid, no optional map, not a
/// tile. Set the other fields on the result.
pub fn maps(material: MaterialMaps, camera: Camera, source: &str) -> Maps {
    let n = material.width * material.height;
    Maps {
        material,
        residual: vec![0.0; n],
        mask: vec![0; n],
        displacement_mm: None,
        normal: None,
        translucency: None,
        camera,
        source: source.into(),
        tile: None,
    }
}
