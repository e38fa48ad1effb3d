//! Reflectance tables: how diffuse and specular lobes appear under the moving tube (paper §6.1,
//! Fig. 6). The fitter compares each pixel's trace with these (§6.2–6.3).
//!
//! D(t) is the trace of a Lambertian surface with ρ_d = 1 and S_α(t) that of a Ward lobe with
//! ρ_s = 1 (eq. 1), both for tube radiance 1, so a pixel's trace is
//! I(t) = k · (ρ_d D(t) + ρ_s S_α(t)) with k the radiometric scale set by the calibration strip.
//! t is the paper's normalised time (`t_norm`, τ here): τ = 0 light overhead (t_d), τ = 1 light at
//! the mirror angle (t_m); the analysis window t_m ± Δ is τ ∈ [0, 2].
//!
//! Deviation from the paper (see `NOTES.md`): instead of one table for a single θ_r with φ_r = 0,
//! tables are rendered at a grid of anchor pixels, each with its own exact perspective geometry
//! (θ_r, φ_r, the tube's finite length and lateral position), and the statistics are interpolated
//! bilinearly per pixel ([`TableSet`]).

pub mod anchors;
pub mod bin_lobes;
pub mod cache;
pub mod cylinder;
pub mod exp;
pub mod focus;
pub mod normal;
pub mod table;
pub mod tilt;

pub use anchors::{Corners, LobePair, PixelTable, TableSet};
pub use bin_lobes::BinLobes;
pub use table::{alpha_at, alpha_index, DiffuseStats, LobeStats, ReflectanceTable, TableSettings};
