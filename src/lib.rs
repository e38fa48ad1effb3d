//! # lls — Linear Light Source Reflectometry
//!
//! A Rust implementation of Gardner, Tchou, Hawkins and Debevec, *Linear Light Source
//! Reflectometry*, SIGGRAPH 2003. Modules follow the paper's pipeline:
//!
//! capture (§3, §4.1) → registration (§4.2) → tables (§6.1) → fit (§6.2–6.3) → maps → render (§9),
//! with the virtual apparatus ([`simulate`]) beside them as the test oracle.
//!
//! Read `ARCHITECTURE.md` at the repository root for the bird's-eye view.
// `unsafe` is denied but in three files, on the items marked `#[allow(unsafe_code)]` (11 in all):
// `fit/accumulate/kernel.rs` and `tables/cylinder.rs` call their loops' AVX-512 / AVX2
// compilations after checking the processor has them; `retain.rs` is the binary's
// `GlobalAlloc`. `tests/architecture.rs` fails on `unsafe` anywhere else.
#![deny(unsafe_code)]
#![warn(missing_docs)]
// Per-channel numeric code indexes several arrays with one channel index; iterator forms read worse.
#![allow(clippy::needless_range_loop)]

pub mod atomic;
pub mod bench;
pub mod brdf;
pub mod calibrate;
pub mod capture;
pub mod demo;
pub mod error;
pub mod evaluate;
pub mod export;
pub mod filled;
pub mod fit;
pub mod image_io;
pub mod inspect;
pub mod machine;
pub mod maps;
pub mod metrics;
pub mod plan;
pub mod plot;
pub mod rectify;
pub mod registration;
pub mod render;
#[cfg(feature = "retain")]
pub mod retain;
pub mod rig;
pub mod simulate;
pub mod tables;
pub mod view;

pub use error::{LlsError, Result};

/// 3-vectors in the world frame (mm) or unit directions; f64 everywhere in geometry.
pub type Vec3 = nalgebra::Vector3<f64>;

static INTERRUPTED: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// True once the user asked to stop (Ctrl-C); long loops check it and return
/// [`LlsError::Interrupted`], so outputs (written to temporary folders) are discarded.
pub fn interrupted() -> bool {
    INTERRUPTED.load(std::sync::atomic::Ordering::Relaxed)
}

/// Marks the work as interrupted (called by the CLI's Ctrl-C handler).
pub fn request_interrupt() {
    INTERRUPTED.store(true, std::sync::atomic::Ordering::Relaxed);
}
