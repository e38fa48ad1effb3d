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
//! pixel, its tangent is one-sided, on the side away from the kink ([`Slope`], the essentially
//! non-oscillatory choice: the side whose neighbour's second difference is the smaller, of those
//! within the tolerance): the least-squares line through the unsmoothed heights' points of the
//! pixel and its neighbours on that side within the smoothing's reach (⌈2σ⌉ = 3 pixels); along
//! an axis with no kink near, the unsmoothed central difference. Every other pixel keeps the
//! smoothed normal. On that manuscript the flagged pixels' normals are then 0.05° off (median;
//! 0.37° at p90) and the Ward materials relight at 46.8 dB. The line, not the two-point
//! difference (0.22° at p90, 47.7 dB there): on the relief target the laser's footprints leave
//! heights up to the tolerance off at material edges, second differences read as kinks, and the
//! two-point difference gave a worst valid normal of 2.93° (1.58° with the line;
//! docs/figures.md's relief section records 1.03° with the smoothed normals).
//!
//! A pixel between two kinks along an axis ([`Slope::Between`]: a ramp narrower than the pixels'
//! spacing, the gold's 1 mm edges) has no such side; its slope is not determined by the heights,
//! and where the blend takes the laser's normal it is flagged `NORMAL_FILLED`
//! (`normal_check::laser_undetermined`). Deviation: a one-sided line is
//! first-order (its error is the curvature times its mean offset, 1.5 pixels: on the page's curl
//! ≤ 0.4°), it may reach past a second kink within 3 pixels on its side, and it carries the
//! laser's noise less smoothed than the Gaussian's.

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
    let point = |i: isize, j: isize| {
        let inside = i >= 0 && j >= 0 && (i as usize) < w && (j as usize) < h;
        let k = (j as usize) * w + i as usize;
        inside
            .then(|| camera.point_on_plane(i as f64 + 0.5, j as f64 + 0.5, d[k] as f64))
            .flatten()
    };
    // On a kink's clean side, the points within the smoothing's reach (⌈2σ⌉ pixels).
    let reach = (2.0 * sigma_px).ceil().max(1.0) as isize;
    for (k, slopes) in laser.slopes.iter().enumerate() {
        if slopes == &[Slope::Central; 2] {
            continue;
        }
        let (i, j) = ((k % w) as isize, (k / w) as isize);
        // The tangent along one axis: the least-squares line through the pixel's points at the
        // offsets its slope is taken over (a central difference where it is central).
        let tangent = |axis: usize, slope: Slope| -> Option<crate::Vec3> {
            let offsets: Vec<isize> = match slope {
                Slope::Backward => (-reach..=0).collect(),
                Slope::Forward => (0..=reach).collect(),
                Slope::Central | Slope::Between => vec![-1, 1],
            };
            let at = |s: isize| if axis == 0 { point(i + s, j) } else { point(i, j + s) };
            let pts: Vec<(f64, crate::Vec3)> = offsets.iter().filter_map(|&s| Some((s as f64, at(s)?))).collect();
            let n = pts.len() as f64;
            let mean_s = pts.iter().map(|p| p.0).sum::<f64>() / n;
            let mean_p = pts.iter().map(|p| p.1).sum::<crate::Vec3>() / n;
            let var: f64 = pts.iter().map(|p| (p.0 - mean_s).powi(2)).sum();
            (pts.len() >= 2 && var > 0.0).then(|| pts.iter().map(|p| (p.1 - mean_p) * (p.0 - mean_s)).sum())
        };
        let (Some(tu), Some(tv)) = (tangent(0, slopes[0]), tangent(1, slopes[1])) else {
            continue;
        };
        let mut n = tu.cross(&tv);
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

/// Sets `LASER_EDGE` in the `flags` of `tile`'s pixels where the laser's footprint straddles an
/// edge (§7.1, `fit::laser_footprint`; informational), and `NORMAL_FILLED` where the laser
/// leaves a normal the blend takes undetermined (`normal_check::laser_undetermined`, with the
/// pixel's `material`), in an image `width` pixels wide.
pub(super) fn flag_laser_edges(
    (flags, material): (&mut [u32], &crate::maps::MaterialMaps),
    laser: Option<&super::laser::LaserHeights>,
    tile: &crate::capture::PixelRect,
    width: usize,
) {
    if let Some(l) = laser {
        for (p, f) in flags.iter_mut().enumerate() {
            let (i, j) = tile.pixel(p);
            if l.footprint_edge[j * width + i] {
                *f |= crate::maps::mask::LASER_EDGE;
            }
            let slopes = l.slopes[j * width + i];
            if super::normal_check::laser_undetermined(slopes, material.rho_s[p], material.alpha[p]) {
                *f |= crate::maps::mask::NORMAL_FILLED;
            }
        }
    }
}
