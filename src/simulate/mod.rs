//! The virtual apparatus: a physically based simulator of the paper's rig (§3) that renders a
//! capture folder — frames, manifest — from known material maps, and writes the ground truth to a
//! folder the fitter never reads. It is the test oracle and the demo.
//!
//! It integrates eq. 1 over the tube with its own code ([`tube`]), independent of the fitter's
//! reflectance tables. Each pixel integrates its footprint
//! n × n sub-pixel samples ([`footprint`], `SimSettings::pixel_samples`; 1, the default, sees
//! the single surface point at its centre). Limitations: shadows and inter-reflections of the
//! relief are ignored.

pub mod apparatus;
pub mod bracket;
pub mod calibration;
pub mod checkerboard;
pub mod footprint;
pub mod frame;
mod laser;
pub mod manuscript;
pub mod photographs;
pub mod rectified_truth;
pub mod relief;
pub mod shading;
mod sweep;
pub mod target;
pub mod truth;
pub mod tube;
#[cfg(test)]
mod tube_area_check;
mod tube_scan;
mod view;
mod ward_line;

pub use apparatus::{check_machine_memory, memory_estimate_bytes, simulate, simulate_with, SimSettings, Simulated};
pub use manuscript::Manuscript;
pub use relief::Relief;
pub use shading::{PassView, Shading, SurfacePixel, TubeShading};
pub use target::{Material, NamedMaterial, Sheet, Target, TestCard};
