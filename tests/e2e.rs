//! The end-to-end tests: one test binary whose modules are the files beside this one (one
//! file per capability). One binary, not one per file, so that the simulated captures of
//! `common` (the demo's test cards and manuscripts) are made once for every file that uses them,
//! the build links one test executable instead of thirty, and the tests of all files share the
//! cores. `cargo test --test e2e brackets::` runs one file's tests; `tests/bad_inputs/` (the
//! bad-input corpus, with its own time limits) is a binary of its own.

mod common;

mod architecture;
mod bands;
mod brackets;
mod calibrate;
mod calibrate_distortion;
mod capture;
mod capture_brackets;
mod capture_fit;
mod capture_folder;
mod capture_gphoto2;
mod cli;
mod clipped;
mod data_loss;
mod evaluate;
mod flat_fit;
mod hdr;
mod light_motion;
mod models;
mod nonflat;
mod outlier_normals;
mod photographs;
mod raw;
mod rectified_consumers;
mod rectify;
mod relief;
mod relight;
mod slurm;
mod tables;
mod tiles;
mod two_lobe;
mod uncertainty;
mod viewer;
mod viewer_browser;
