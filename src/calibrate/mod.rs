//! Calibration from photographs: the camera from checkerboard photos and the response curve from
//! an exposure bracket (paper §3 and §4.1), so that a capture needs only its photographs and the
//! rig's physical constants.
//!
//! - [`corners`]: the board's inner corners (ChESS corners and grid labelling by `calib-targets`,
//!   verified by a robust homography fit that rejects outliers).
//! - [`homography`]: the plane-to-image homography (normalised DLT, Hartley 1997), the focal
//!   length from it with the principal point known (Zhang 2000, §3.1's two constraints per view),
//!   and the pose from it.
//! - [`camera_fit`]: Levenberg–Marquardt on all parameters (focal length, principal point, k1, k2,
//!   one pose per view), the reprojection RMS and parameter uncertainties from (JᵀJ)⁻¹ σ².
//! - [`overlay`]: the detected corners and reprojected grid drawn on the photograph.
//! - [`photos`]: the board photographs read as grey, checked to share one size.
//! - [`manifest`]: writes the result into a capture manifest's `[camera]` table.
//! - [`response`]: Debevec & Malik 1997 response recovery with the smoothness term; [`exif`]: the
//!   bracket's exposure times from the photographs' EXIF.
//! - [`light`]: the light's motion l(t) from the laser line found in every frame (§4.2).
//! - [`session`]: all three from the manifest's `[photographs]` in one step (`lls calibrate all`).
//!
//! The world frame is the one of §4.1: the first photograph's board, lying on the light box,
//! centred at the origin, inner-corner columns along +x (image right), rows along +z (image
//! down), y up towards the camera. Further photographs (the board propped up at other tilts) only
//! tighten the intrinsics. The paper used photogrammetric modelling (Debevec et al. 1996); this
//! follows Zhang 2000 instead (the standard planar-target method).

pub mod camera_fit;
pub mod corners;
pub mod exif;
pub mod homography;
pub mod light;
pub mod manifest;
pub mod overlay;
pub mod photos;
pub mod refine;
pub mod response;
pub mod session;
pub mod subgrid;

pub use camera_fit::{calibrate_camera, CalibrationSettings, CameraCalibration};
pub use corners::{detect_board, DetectedBoard};

/// A checkerboard: its inner-corner grid and square size.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoardSpec {
    /// Inner corners along the board's x axis (columns) and z axis (rows).
    pub inner_cols: usize,
    /// Inner corners along the board's z axis (rows).
    pub inner_rows: usize,
    /// Side of one square, mm.
    pub square_mm: f64,
}

impl Default for BoardSpec {
    fn default() -> Self {
        Self {
            inner_cols: 9,
            inner_rows: 7,
            square_mm: 20.0,
        }
    }
}

impl BoardSpec {
    /// Number of inner corners.
    pub fn corner_count(&self) -> usize {
        self.inner_cols * self.inner_rows
    }
    /// Position (x, z) in mm, on the board's plane, of inner corner (i, j) — column i, row j —
    /// with the board centred at the origin.
    pub fn corner_mm(&self, i: usize, j: usize) -> [f64; 2] {
        [
            (i as f64 - 0.5 * (self.inner_cols - 1) as f64) * self.square_mm,
            (j as f64 - 0.5 * (self.inner_rows - 1) as f64) * self.square_mm,
        ]
    }
    /// All corners' board positions, row-major (index j · cols + i).
    pub fn corners_mm(&self) -> Vec<[f64; 2]> {
        (0..self.inner_rows)
            .flat_map(|j| (0..self.inner_cols).map(move |i| (i, j)))
            .map(|(i, j)| self.corner_mm(i, j))
            .collect()
    }
}
