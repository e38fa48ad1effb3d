//! The rig's own program (paper §3: "a program … using the Canon camera control API and LEGO
//! Mindstorms API to photograph and translate the gantry in a synchronized manner"): `lls
//! capture init` writes a plan, `lls capture run` takes the §4.1 calibration photographs
//! (checkerboard flat, then propped up), the exposure bracket for the response curve, each
//! pass's frames (move, wait until still, settle, shoot, log) and the §8 backlit and empty
//! light-box photographs, prompting where a person must act, and leaves a capture folder
//! (docs/capture-format.md) that is valid after every photograph; `lls calibrate all` and `lls
//! fit` then work on it as on any other. Guide: docs/capture.md.
//!
//! - [`plan`]: the plan (`rig.toml`) and its [`plan::Step`]s; [`record`]: `capture.toml` as
//!   taken so far (the only record of progress); [`log`]: `capture.log.csv`.
//! - [`stage`]: virtual / manual / [`grbl`] (GRBL over a serial port; [`grbl_codes`] its
//!   error and alarm codes); [`grbl_sim`]: the faithful GRBL simulator the tests use.
//! - [`camera`]: virtual (the virtual apparatus, `simulate::frame`) / [`gphoto2`] / [`folder`].
//! - [`prompt`]: the person's steps; [`session`]: init, the run loop and `--resume`;
//!   [`live_fit`]: `--fit`, the streaming fit of the frames as they are recorded.
//!
//! The log's positions are `lls calibrate light`'s prior (`calibrate::light::prior`).

pub mod camera;
pub mod folder;
pub mod gphoto2;
pub mod grbl;
pub mod grbl_codes;
pub mod grbl_sim;
pub mod live_fit;
pub mod log;
pub mod plan;
pub mod preview;
pub mod prompt;
pub mod record;
pub mod session;
pub mod stage;

pub use plan::{RigPlan, Step};
pub use session::{init_capture, run_capture, RunOptions, RunReport};
