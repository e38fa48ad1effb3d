//! The virtual apparatus photographs a checkerboard (paper §4.1: "we photograph a checkerboard
//! calibration pattern centered at (0,0,0) aligned with the x and z axes on the light box"), for
//! `lls calibrate camera` to be tested against the true camera.
//!
//! The board lies on the light box (y = 0) centred at the origin, its inner-corner grid along x
//! (columns, image right) and z (rows, image down), or — for the extra views that tighten the
//! intrinsics (Zhang 2000) — propped up at a tilt. It is lit uniformly (linear value
//! `exposure × albedo / white`), antialiased by `supersample²` rays per pixel through the camera
//! (distortion included), defocused by a Gaussian of `blur_px`, given photon-like and read noise,
//! and encoded through the response to 8-bit grey. The printed board may be larger than the
//! pattern asked of the calibration (`extra_corners`), and the camera may have strong radial
//! distortion (its `distortion`, applied to every ray).
//!
//! The default calibration rig is the scan camera of [`SimSettings`] with a wider view: a 9×7
//! board of 20 mm squares (200 × 160 mm with its border) does not fit the scan's 10° lens at
//! 600 mm (it sees about 105 mm across), so [`calibration_rig`] uses 25° and 640 × 480 pixels.

use super::SimSettings;
use crate::calibrate::BoardSpec;
use crate::capture::{Camera, Response};
use crate::{LlsError, Result, Vec3};
use nalgebra::{Matrix3, Rotation3};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use rayon::prelude::*;

/// Albedo of the white squares.
pub const WHITE_ALBEDO: f64 = 0.85;
/// Albedo of the black squares.
pub const BLACK_ALBEDO: f64 = 0.04;
/// Albedo of the light box's dark gel around the board.
pub const GEL_ALBEDO: f64 = 0.05;
/// White border around the outer squares, in squares.
pub const BORDER_SQUARES: f64 = 0.75;

/// Where the board lies: board frame (x, z in its plane, y its normal) → world.
#[derive(Clone, Debug, PartialEq)]
pub struct BoardPose {
    /// Rotation taking board directions to world directions.
    pub world_from_board: Matrix3<f64>,
    /// World position of the board's centre, mm.
    pub centre_mm: Vec3,
}

impl BoardPose {
    /// Flat on the light box at the origin: the pose that defines the world frame.
    pub fn flat() -> Self {
        Self {
            world_from_board: Matrix3::identity(),
            centre_mm: Vec3::zeros(),
        }
    }

    /// Propped up: turned `turn_deg` about its normal, tilted `about_x_deg` about the world x axis
    /// (positive lifts the far edge, turning the board towards the camera), then `about_z_deg`
    /// about the world z axis (positive lifts its −x side), centred at `centre_mm`.
    pub fn tilted(about_x_deg: f64, about_z_deg: f64, turn_deg: f64, centre_mm: Vec3) -> Self {
        let rx = Rotation3::from_axis_angle(&Vec3::x_axis(), about_x_deg.to_radians());
        let rz = Rotation3::from_axis_angle(&Vec3::z_axis(), about_z_deg.to_radians());
        let ry = Rotation3::from_axis_angle(&Vec3::y_axis(), turn_deg.to_radians());
        Self {
            world_from_board: (rz * rx * ry).into_inner(),
            centre_mm,
        }
    }
}

/// Everything about one simulated checkerboard photograph.
#[derive(Clone, Debug)]
pub struct CheckerboardSettings {
    /// The camera that takes the photograph (intrinsics, distortion, pose).
    pub camera: Camera,
    /// The pattern: inner corners and square size.
    pub board: BoardSpec,
    /// Where the board lies.
    pub pose: BoardPose,
    /// Rays per pixel per side (antialiasing).
    pub supersample: usize,
    /// Defocus: standard deviation of the Gaussian blur, pixels.
    pub blur_px: f64,
    /// Photon-like noise (fraction of the linear value) and read noise (fraction of full scale).
    pub noise_rel: f64,
    /// Read noise, a fraction of full scale.
    pub read_noise: f64,
    /// Linear value of a white square.
    pub exposure: f64,
    /// The response the photograph is encoded through.
    pub response: Response,
    /// Seed of the noise.
    pub seed: u64,
    /// How many more inner corners the printed board has than `board` along its x and z sides,
    /// half on each side: `board` is then the centred part of a larger board (0, 0: the whole
    /// board).
    pub extra_corners: [usize; 2],
}

/// The default calibration rig: the scan rig of [`SimSettings`] (600 mm, 55°) with a lens wide
/// enough (25°) to see the whole 9×7 board, at 640 × 480.
pub fn calibration_rig() -> SimSettings {
    SimSettings {
        width: 640,
        height: 480,
        fov_deg: 25.0,
        ..Default::default()
    }
}

impl Default for CheckerboardSettings {
    fn default() -> Self {
        Self {
            camera: calibration_rig().camera(),
            board: BoardSpec::default(),
            pose: BoardPose::flat(),
            supersample: 4,
            blur_px: 0.8,
            noise_rel: 0.01,
            read_noise: 0.002,
            exposure: 0.8,
            response: Response::Srgb,
            seed: 1,
            extra_corners: [0, 0],
        }
    }
}

impl CheckerboardSettings {
    /// Albedo at a point of the board's plane (board coordinates, mm).
    fn albedo(&self, x_mm: f64, z_mm: f64) -> f64 {
        let b = &self.board;
        let s = b.square_mm;
        let (cols, rows) = (
            b.inner_cols + self.extra_corners[0],
            b.inner_rows + self.extra_corners[1],
        );
        let (half_w, half_d) = (0.5 * (cols + 1) as f64 * s, 0.5 * (rows + 1) as f64 * s);
        let (bx, bz) = (half_w + BORDER_SQUARES * s, half_d + BORDER_SQUARES * s);
        if x_mm.abs() > bx || z_mm.abs() > bz {
            return GEL_ALBEDO;
        }
        if x_mm.abs() > half_w || z_mm.abs() > half_d {
            return WHITE_ALBEDO;
        }
        let a = ((x_mm + half_w) / s).floor() as i64;
        let c = ((z_mm + half_d) / s).floor() as i64;
        if (a + c) % 2 == 0 {
            BLACK_ALBEDO
        } else {
            WHITE_ALBEDO
        }
    }

    /// The true image position of inner corner (i, j) (continuous pixel coordinates).
    pub fn true_corner_px(&self, i: usize, j: usize) -> Option<(f64, f64)> {
        let p = self.board.corner_mm(i, j);
        let w = self.pose.world_from_board * Vec3::new(p[0], 0.0, p[1]) + self.pose.centre_mm;
        self.camera.project(&w)
    }

    /// Renders the photograph: encoded grey values in [0, 1], row-major.
    pub fn render(&self) -> Result<Vec<f32>> {
        if !(1..=16).contains(&self.supersample) {
            return Err(LlsError::setting(
                "supersample",
                format!("expected 1 to 16, found {}", self.supersample),
            ));
        }
        if !(0.0..=20.0).contains(&self.blur_px) {
            return Err(LlsError::setting(
                "blur",
                format!("expected 0 to 20 px, found {}", self.blur_px),
            ));
        }
        let cam = &self.camera;
        let (w, h) = (cam.width(), cam.height());
        let n = self.supersample;
        let normal = self.pose.world_from_board * Vec3::y();
        let board_from_world = self.pose.world_from_board.transpose();
        let mut linear: Vec<f64> = (0..w * h)
            .into_par_iter()
            .map(|k| {
                let (i, j) = (k % w, k / w);
                let mut sum = 0.0;
                for a in 0..n {
                    for b in 0..n {
                        let u = i as f64 + (a as f64 + 0.5) / n as f64;
                        let v = j as f64 + (b as f64 + 0.5) / n as f64;
                        let d = cam.ray_dir(u, v);
                        let denom = d.dot(&normal);
                        let albedo = if denom.abs() < 1e-12 {
                            GEL_ALBEDO
                        } else {
                            let s = (self.pose.centre_mm - cam.position_mm).dot(&normal) / denom;
                            if s <= 0.0 {
                                GEL_ALBEDO
                            } else {
                                let q = board_from_world * (cam.position_mm + d * s - self.pose.centre_mm);
                                self.albedo(q.x, q.z)
                            }
                        };
                        sum += albedo;
                    }
                }
                self.exposure * sum / (n * n) as f64 / WHITE_ALBEDO
            })
            .collect();
        if self.blur_px > 0.0 {
            linear = gaussian_blur(&linear, w, h, self.blur_px);
        }
        let mut rng = rand::rngs::StdRng::seed_from_u64(self.seed ^ 0xC4EC_4B0A_4D00_0001);
        let unit = Normal::new(0.0, 1.0).unwrap();
        Ok(linear
            .into_iter()
            .map(|v| {
                let sd = ((self.noise_rel * v).powi(2) + self.read_noise.powi(2)).sqrt();
                let v = (v + sd * unit.sample(&mut rng)).max(0.0);
                self.response.to_encoded(v) as f32
            })
            .collect())
    }
}

/// Separable Gaussian blur of a single-channel image (edges clamped).
pub fn gaussian_blur(img: &[f64], w: usize, h: usize, sigma_px: f64) -> Vec<f64> {
    let r = (3.0 * sigma_px).ceil() as isize;
    let kernel: Vec<f64> = (-r..=r).map(|x| (-0.5 * (x as f64 / sigma_px).powi(2)).exp()).collect();
    let sum: f64 = kernel.iter().sum();
    let kernel: Vec<f64> = kernel.iter().map(|k| k / sum).collect();
    let pass = |src: &[f64], horizontal: bool| -> Vec<f64> {
        (0..w * h)
            .into_par_iter()
            .map(|k| {
                let (i, j) = ((k % w) as isize, (k / w) as isize);
                kernel
                    .iter()
                    .enumerate()
                    .map(|(t, kv)| {
                        let o = t as isize - r;
                        let (ii, jj) = if horizontal {
                            ((i + o).clamp(0, w as isize - 1), j)
                        } else {
                            (i, (j + o).clamp(0, h as isize - 1))
                        };
                        kv * src[jj as usize * w + ii as usize]
                    })
                    .sum()
            })
            .collect()
    };
    let tmp = pass(img, true);
    pass(&tmp, false)
}

/// Writes encoded grey values in [0, 1] as an 8-bit grey PNG (atomically).
pub fn write_gray_png(path: &std::path::Path, w: usize, h: usize, encoded: &[f32]) -> Result<()> {
    let bytes: Vec<u8> = encoded.iter().map(|&v| crate::image_io::to_u8(v)).collect();
    let png = crate::image_io::png::encode_u8(path, w, h, 1, &bytes)?;
    crate::atomic::write_file(path, &png)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn calib_sim_board_fits_the_view_and_has_contrast() {
        let s = CheckerboardSettings {
            camera: SimSettings {
                width: 320,
                height: 240,
                fov_deg: 25.0,
                ..Default::default()
            }
            .camera(),
            noise_rel: 0.0,
            read_noise: 0.0,
            ..Default::default()
        };
        for (i, j) in [(0, 0), (8, 0), (0, 6), (8, 6)] {
            let (u, v) = s.true_corner_px(i, j).unwrap();
            assert!(
                u > 5.0 && u < 315.0 && v > 5.0 && v < 235.0,
                "corner {i},{j} at {u},{v}"
            );
        }
        let img = s.render().unwrap();
        let (lo, hi) = img.iter().fold((1f32, 0f32), |(a, b), &v| (a.min(v), b.max(v)));
        assert!(lo < 0.3 && hi > 0.85, "{lo} {hi}");
    }
}
