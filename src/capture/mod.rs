//! The capture: what a rig (or the virtual apparatus) hands to lls (paper §3, §4.1).
//!
//! A capture folder holds a TOML manifest (`capture.toml`, see `docs/capture-format.md`) and the
//! frame images. [`Capture::load`] parses and validates the manifest into typed values; the frames
//! are decoded lazily by [`frames`] while fitting streams over them.

pub mod camera;
pub mod frames;
pub mod light;
pub mod manifest;
pub mod raw;
pub mod response;

pub use camera::{Camera, Intrinsics, RadialDistortion};
pub use light::{LightRig, Pass};
pub use manifest::{Capture, DiffuseStrip, LaserSpec, PixelRect, TranslucencyFrames, MANIFEST_NAME};
pub use response::Response;
