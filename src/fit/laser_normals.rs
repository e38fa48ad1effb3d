//! The laser's normals (paper §7.2, last paragraph: the gradient of the displacement map) where
//! a kink or a step lies beside a pixel (issue 24 §1's near-specular target).
//!
//! `surface::normals_from_displacement` smooths the displacement (σ 1.2 px, to tame the laser's
//! sub-frame noise) and takes central differences. Across a kink — the page's curl meeting the
//! flat strip it rests on, the foot of a raised gold edge — both spread the kink's change of
//! slope over the pixels beside it: a pixel on the page's side then takes a normal between the
//! page's and the strip's. Measured on the manuscript with GGX gold (96×72, β = ±15°, clean;
//! `models::model_choice_and_relit_psnr_on_mixed_manuscript`): at the 495 valid Ward pixels
//! flagged `LASER_EDGE` the smoothed normal was 1.8° off the truth's (median; 3.0° at p90) while
//! the heights were right (|Δd| median 0.4 µm, p90 2.6 µm), and the reflectance fitted under
//! that normal was off with it (ρ_s 5 % median, 85 % at p90); relit under the light near the
//! specular direction they held 94 % of the Ward materials' squared error (37.2 dB).
//!
//! So along each axis where `fit::laser_footprint` finds a kink beyond the tolerance beside the
//! pixel, its tangent is the one-sided difference of the unsmoothed heights on the side away
//! from the kink ([`Slope`], the essentially non-oscillatory choice: the side whose neighbour's
//! second difference is the smaller, of those within the tolerance); along an axis with no kink
//! near, the unsmoothed central difference. Every other pixel keeps the smoothed normal. On that
//! manuscript the flagged pixels' normals are then 0.04° off (median; 0.22° at p90) and the Ward
//! materials relight at 47.7 dB. A pixel between two kinks along an axis ([`Slope::Between`]: a
//! ramp narrower than the pixels' spacing, the gold's 1 mm edges) has no such side; its slope is
//! not determined by the heights, and where the blend takes the laser's normal it is flagged
//! `NORMAL_FILLED` (`normal_check::laser_undetermined`). Deviation: a one-sided difference is
//! first-order (its error is the curvature times half a pixel: on the page's curl ≤ 0.12°)
//! and carries the laser's noise unsmoothed (√2 times the heights' σ over a pixel, against a
//! kink that the flag requires to exceed the tolerance beyond 3 σ).

use super::laser::LaserHeights;
use super::laser_footprint::Slope;
use super::surface::normals_from_displacement;
use crate::capture::Camera;

/// Every pixel's laser normal (world frame, y up) from `laser`'s displacement, smoothed with
/// σ `sigma_px` pixels where no kink lies beside the pixel (module doc).
pub fn laser_normals(camera: &Camera, laser: &LaserHeights, sigma_px: f64) -> Vec<[f32; 3]> {
    let d = &laser.displacement_mm;
    let mut out = normals_from_displacement(camera, d, sigma_px);
    let (w, h) = (camera.width(), camera.height());
    let point = |i: usize, j: usize| camera.point_on_plane(i as f64 + 0.5, j as f64 + 0.5, d[j * w + i] as f64);
    for (k, slopes) in laser.slopes.iter().enumerate() {
        if slopes == &[Slope::Central; 2] {
            continue;
        }
        let (i, j) = (k % w, k / w);
        // The pixels a tangent is taken between, along one axis.
        let ends = |at: usize, len: usize, slope: Slope| match slope {
            Slope::Backward => (at.saturating_sub(1), at),
            Slope::Forward => (at, (at + 1).min(len - 1)),
            Slope::Central | Slope::Between => (at.saturating_sub(1), (at + 1).min(len - 1)),
        };
        let (i0, i1) = ends(i, w, slopes[0]);
        let (j0, j1) = ends(j, h, slopes[1]);
        let (Some(a), Some(b), Some(c), Some(e)) = (point(i0, j), point(i1, j), point(i, j0), point(i, j1)) else {
            continue;
        };
        let mut n = (b - a).cross(&(e - c));
        if n.y < 0.0 {
            n = -n;
        }
        if n.norm() > 0.0 {
            let n = n.normalize();
            out[k] = [n.x as f32, n.y as f32, n.z as f32];
        }
    }
    out
}
