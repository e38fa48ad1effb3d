//! Fitting the reflectance model to the traces (paper §6: flat surfaces).
//!
//! [`stream`] decodes each frame once, ahead of its use; [`accumulate`] takes them into per-pixel
//! accumulators (the trace's integrals over the near-diffuse window and over the analysis window
//! t_m ± Δ, plus a coarse binned trace for the residual); [`flat`] turns those, the calibration
//! strip and the reflectance tables into ρ_d, ρ_s, α per pixel; [`run`] drives both for a capture.

pub mod accumulate;
mod assemble;
pub mod bands;
pub mod bin_model;
pub mod budget;
pub mod censored;
pub mod coverage;
pub mod flat;
pub mod frame_span;
pub mod laser;
pub mod laser_footprint;
pub mod laser_normals;
pub mod models;
pub mod models_out;
pub mod noise;
pub mod normal_check;
pub mod output;
mod pass;
pub mod pixel;
pub mod quantisation;
pub mod refine;
mod refine_normal;
pub mod refine_pass;
pub mod residual_noise;
pub mod run;
pub mod settings;
pub mod stream;
pub mod surface;
pub mod trace;
mod translucency;
pub mod two_lobe;

pub use run::{fit_capture, FitOutput, FitReport, FitSettings};
