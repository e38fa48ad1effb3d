//! The capture: what a rig (or the virtual apparatus) hands to lls (paper §3, §4.1).
//!
//! A capture folder holds a TOML manifest (`capture.toml`, see `docs/capture-format.md`) and the
//! frame images. [`Capture::load`] parses and validates the manifest into typed values; the frames
//! are decoded lazily by [`frames`] while fitting streams over them.

pub mod bracket;
pub mod camera;
pub mod camera_raw;
pub mod exr_rows;
pub mod frame_check;
pub mod frames;
mod jpeg_headers;
pub mod jpeg_restart;
pub mod jpeg_rows;
pub mod laser_line;
pub mod light;
pub mod limits;
pub mod manifest;
mod manifest_camera;
pub mod paths;
pub mod png_rows;
pub mod raw;
pub mod rect;
pub mod response;
pub mod schema;
pub mod step_log;
pub mod tiff_rows;

pub use bracket::Bracket;
pub use camera::{Camera, Intrinsics, RadialDistortion};
pub use frame_check::check_frames;
pub use light::{LightRig, Pass, Sweep};
pub use manifest::{CameraNoise, Capture, DiffuseStrip, LaserSpec, TranslucencyFrames, MANIFEST_NAME};
pub use rect::PixelRect;
pub use response::Response;

/// A small rig for unit tests: a 64×48 camera (focal length 400 px) 600 mm from the origin at
/// 55°, and a pass at β = 0 whose tube moves along z in 1 mm steps, `n` positions from `z0_mm`.
#[cfg(test)]
pub(crate) fn test_rig(z0_mm: f64, n: usize) -> (Camera, Pass) {
    let k = Intrinsics::centred(64, 48, 400.0);
    let pass = Pass {
        name: "p".into(),
        beta_rad: 0.0,
        frames: vec![],
        light_xz_mm: (0..n).map(|i| [0.0, z0_mm + i as f64]).collect(),
        bracket: None,
    };
    (Camera::tilted(k, crate::Vec3::zeros(), 600.0, 55.0), pass)
}
