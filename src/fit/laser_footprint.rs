//! The laser's pixel footprint in §7.1's heights (issue 26).
//!
//! A pixel records the laser line over its whole footprint on the surface, so the frame at which
//! its trace peaks is the crossing of the footprint's brightness-weighted centroid, not of its
//! centre's point (what §7.1 intersects with the laser plane). Two consequences, each handled
//! here from the fitter's own data (the peaks, the line's brightness and the traces' noise, never
//! the simulator):
//!
//! - **The footprint's brightness profile** (a material edge, a thin ink stroke, the incidence
//!   changing at a sloped edge) moves the centroid towards the bright part. The line's brightness
//!   along the stripe is the surface's laser albedo (times the incidence), known per pixel as the
//!   footprint's mean. Along each image axis the pixel's footprint is taken as two levels, lo and
//!   hi (the darkest and brightest of the five pixels around it on that axis), its own L_c putting
//!   a fraction g = (L_c − lo) / (hi − lo) of it at hi, on the side of its brighter neighbour (the
//!   bright part of a step, or the vellum beside a stroke that continues into the darker
//!   neighbour). The weighted centroid of a unit box, lo over 1 − g of it and hi over g, lies
//!   (hi − lo) g (1 − g) / (2 L_c) pixels from the centre (the one-step model of a step between
//!   pure neighbours: lo = L_a, hi = L_b). What the data do not fix is bounded: where the pixel
//!   is itself the darkest (brightest) of its five, a stroke narrower than the pixel may be
//!   darker (brighter) than it, so the 5 × 5 window's extreme is a level too; where its two
//!   neighbours agree within the noise the bright part may lie on either side. The centroid taken
//!   is the middle of the range these allow, its uncertainty half the range plus 3 σ of the
//!   brightness's noise. The camera ray through that offset is intersected with the laser plane
//!   instead of the centre's, and the height moved back to the centre along the displacement's
//!   gradient (central differences).
//! - **A kink or a step inside the footprint** (a plate's 16.7° edge meeting the flat; seen
//!   nearly edge-on, a sloped edge is a step in the image): the laser measures the footprint's
//!   mean height. A box filter of unit width over a kink of slope change Δ at e ∈ [0, ½] from
//!   the centre moves the centre's value by Δ (½ − e)² / 2, at most 1/6 of the filtered values'
//!   second difference Δ ((1 − e) − (½ − e)²) there; over a step of height H at e it moves it
//!   by H (½ − |e|) or H (½ + |e|) on the other side, at most the largest of the three second
//!   differences at the pixel and its two neighbours (H (½ − e), 2 H e, H (½ + e)). So the bound
//!   taken is the largest second difference of the heights along u or v at the pixel and its
//!   neighbours along that axis (the step's, which covers the kink's), less 3 σ of its noise
//!   (√6 times the heights' σ, from each trace's own noise through the peak's parabola).
//!
//! - **The passes' readings** ([`combined_heights`]): each pass gives its own height; with β = ±15°
//!   a centroid along u moves the two readings oppositely (the planes' across directions differ
//!   in x), so their mean cancels what its correction left. The mean is of the readings whose
//!   profile is known; readings further apart than twice the tolerance beyond their noise are
//!   flagged (something the footprint model does not describe, or a shadowed line).
//!
//! A pixel is flagged `LASER_EDGE` (informational) where either bound exceeds
//! [`LASER_EDGE_TOLERANCE_MM`]; along an axis where the kink's does, the side its slope is to be
//! taken from is the one away from the kink ([`Slope`], for `fit::laser_normals`). A kink's height is the footprint's, the best the laser gives
//! there; where the brightness profile is what is uncertain (a stroke inside the pixel) the
//! height is the least-squares plane through the 5 × 5 neighbours whose centroid is known (ink
//! and the page's colour carry no relief), the corrected reading where fewer than 6 are.
//!
//! Deviations: two levels and one straight step per axis (a corner of two edges inside a pixel
//! is corrected per axis); a feature with no pure pixel of its level within two pixels is not
//! bounded, nor a pixel beside a darker pixel that is itself partial (a stroke split over the
//! two, the lesser part in this one: that pixel is taken as the dark level); the brightness is
//! the line's trace summed over ±3 frames around its peak.

use super::laser::point_from_laser;
use crate::capture::{Camera, LightRig, Pass};
use rayon::prelude::*;

/// The accuracy §7.1's heights are held to (issue 26: displacement p99 ≤ 0.03 mm): a pixel whose
/// footprint's kink, or brightness profile, may move its height by more is flagged `LASER_EDGE`.
pub const LASER_EDGE_TOLERANCE_MM: f64 = 0.03;
/// How many noise σ a difference must exceed to be taken as real (levels, sides, kinks).
const NOISE_SIGMAS: f64 = 3.0;

/// One pixel's laser peak: the fractional frame and the line's brightness there, with their
/// standard deviations from the trace's own noise.
#[derive(Clone, Copy, Debug)]
pub struct LaserPeak {
    /// The frame at which the trace peaks (sub-frame).
    pub frame: f64,
    /// The line's brightness: its baseline-free trace summed around the peak.
    pub brightness: f32,
    /// σ of `frame`, frames.
    pub frame_sd: f32,
    /// σ of `brightness`.
    pub brightness_sd: f32,
}

/// One axis's brightness-weighted centroid of a pixel's footprint, pixels from its centre.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Centroid {
    /// The middle of the range of centroids the brightnesses allow.
    offset: f64,
    /// Half that range plus 3 σ of the brightness's noise.
    spread: f64,
}

/// The centroid of the middle pixel of `line` (the brightnesses of the pixels two before to two
/// after it on one axis; None outside the image or without a laser), `wide` the lowest and
/// highest brightness in its 5 × 5 window, `sd` the brightness's noise σ (module doc).
fn axis_centroid(line: [Option<f64>; 5], wide: (f64, f64), sd: f64) -> Centroid {
    let Some(c) = line[2].filter(|&c| c > 0.0) else {
        return Centroid::default();
    };
    let known = line.iter().flatten().copied();
    let (lo, hi) = known.fold((c, c), |(l, h), v| (l.min(v), h.max(v)));
    let real = NOISE_SIGMAS * sd * std::f64::consts::SQRT_2;
    if hi - lo <= real {
        return Centroid::default();
    }
    // The bright part's side: the brighter neighbour's; either where they agree within the noise.
    let sides = match (line[1], line[3]) {
        (Some(a), Some(b)) if (b - a).abs() > real => vec![(b - a).signum()],
        _ => vec![-1.0, 1.0],
    };
    // A pixel at its line's extreme may hold a stroke of a level beyond it: the window's.
    let los = if c - lo <= real { vec![lo, wide.0] } else { vec![lo] };
    let his = if hi - c <= real { vec![hi, wide.1] } else { vec![hi] };
    let (mut min, mut max) = (f64::INFINITY, f64::NEG_INFINITY);
    for (&l, &h) in los.iter().flat_map(|l| his.iter().map(move |h| (l, h))) {
        if h - l <= real {
            continue;
        }
        let g = ((c - l) / (h - l)).clamp(0.0, 1.0);
        let m = (h - l) * g * (1.0 - g) / (2.0 * c);
        for &s in &sides {
            (min, max) = (min.min(s * m), max.max(s * m));
        }
    }
    if min > max {
        return Centroid::default();
    }
    Centroid {
        offset: 0.5 * (min + max),
        spread: 0.5 * (max - min) + NOISE_SIGMAS * sd / (2.0 * c),
    }
}

/// The image's pixel grid: neighbours along an axis and in a window.
#[derive(Clone, Copy)]
struct Grid {
    w: usize,
    h: usize,
}

impl Grid {
    /// The pixel `step` pixels from `k` along `axis` (0: u, 1: v), if inside the image.
    fn along(&self, k: usize, axis: usize, step: isize) -> Option<usize> {
        let (i, j) = ((k % self.w) as isize, (k / self.w) as isize);
        let (i, j) = if axis == 0 { (i + step, j) } else { (i, j + step) };
        (i >= 0 && j >= 0 && i < self.w as isize && j < self.h as isize).then(|| j as usize * self.w + i as usize)
    }

    /// The pixels of the (2r + 1)² window around `k` inside the image, with their offsets.
    fn window(&self, k: usize, r: isize) -> impl Iterator<Item = (isize, isize, usize)> + '_ {
        (-r..=r).flat_map(move |dj| {
            (-r..=r).filter_map(move |di| Some((di, dj, self.along(self.along(k, 0, di)?, 1, dj)?)))
        })
    }
}

/// Pixel `k`'s brightness-weighted centroid along `axis` (module doc).
fn pixel_centroid(peaks: &[Option<LaserPeak>], grid: &Grid, k: usize, axis: usize) -> Centroid {
    let Some(p) = peaks[k] else {
        return Centroid::default();
    };
    let brightness = |k: usize| peaks[k].map(|p| p.brightness as f64);
    let line = [-2, -1, 0, 1, 2].map(|s| grid.along(k, axis, s).and_then(brightness));
    let wide = (grid.window(k, 2).filter_map(|(_, _, n)| brightness(n)))
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| (l.min(v), h.max(v)));
    axis_centroid(line, wide, p.brightness_sd as f64)
}

/// The height of pixel `k` from the least-squares plane through the heights `y` of its 5 × 5
/// neighbours that are `known` (within their range), or None where fewer than 6 are (or they lie
/// on a line).
fn plane_through_neighbours(grid: &Grid, y: &[Option<f64>], known: &[bool], k: usize) -> Option<f64> {
    let (mut m, mut r, mut n) = (nalgebra::Matrix3::zeros(), nalgebra::Vector3::zeros(), 0);
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for (di, dj, q) in grid.window(k, 2) {
        let Some(yq) = y[q].filter(|_| known[q] && q != k) else {
            continue;
        };
        let x = nalgebra::Vector3::new(1.0, di as f64, dj as f64);
        m += x * x.transpose();
        r += x * yq;
        n += 1;
        (lo, hi) = (lo.min(yq), hi.max(yq));
    }
    // Within the neighbours' heights: an interpolation, never a plane extrapolated off one side.
    (n >= 6).then(|| m.lu().solve(&r).map(|c| c[0].clamp(lo, hi))).flatten()
}

/// One pass's §7.1 heights, per pixel, their footprints' brightness profiles corrected.
pub struct PassHeights {
    /// The height, mm; None where no peak was found or it is out of range.
    y: Vec<Option<f32>>,
    /// Where the profile leaves the height uncertain beyond the tolerance (it is then the plane
    /// through the neighbours', module doc).
    unsure: Vec<bool>,
    /// σ of the height from its trace's noise, mm.
    sd: Vec<f32>,
}

/// One pass's heights of every pixel from its `peaks` (module doc).
pub fn pass_heights(
    camera: &Camera,
    rig: &LightRig,
    pass: &Pass,
    peaks: &[Option<LaserPeak>],
    range_mm: (f64, f64),
) -> PassHeights {
    let grid = Grid {
        w: camera.width(),
        h: camera.height(),
    };
    let n = grid.w * grid.h;
    let in_range = |y: f64| y > range_mm.0 - 1e-6 && y < range_mm.1 + 1e-6;
    // The height where the ray through (du, dv) from k's centre meets the plane at frame + dt.
    let at = |k: usize, du: f64, dv: f64, dt: f64| -> Option<f64> {
        let (u, v) = ((k % grid.w) as f64 + 0.5 + du, (k / grid.w) as f64 + 0.5 + dv);
        point_from_laser(camera, rig, pass, u, v, peaks[k]?.frame + dt).map(|p| p.y)
    };
    // Each pixel's own (pixels in parallel, each as alone).
    let centre: Vec<Option<f64>> = (0..n)
        .into_par_iter()
        .map(|k| at(k, 0.0, 0.0, 0.0).filter(|&y| in_range(y)))
        .collect();
    let gradient = |k: usize, axis: usize| -> f64 {
        let (a, b) = (grid.along(k, axis, -1), grid.along(k, axis, 1));
        a.zip(b)
            .and_then(|(a, b)| Some(0.5 * (centre[b]? - centre[a]?)))
            .unwrap_or(0.0)
    };
    // The corrected height (None out of range) and whether its profile leaves it unsure.
    let correct = |k: usize| -> Option<(Option<f64>, bool)> {
        centre[k]?;
        let [cu, cv] = [0, 1].map(|axis| pixel_centroid(peaks, &grid, k, axis));
        let (gu, gv) = (gradient(k, 0), gradient(k, 1));
        let y = |du: f64, dv: f64| Some(at(k, du, dv, 0.0)? - gu * du - gv * dv);
        let est = y(cu.offset, cv.offset)?;
        // Heights per pixel of centroid offset along u and v, times the offsets' spreads.
        let su = (y(cu.offset + 1.0, cv.offset)? - est).abs();
        let sv = (y(cu.offset, cv.offset + 1.0)? - est).abs();
        // A correction beyond the tolerance is not trusted either: the two-level model's
        // error grows with it (on the manuscript's strokes it tilted two normals 14°, 23°).
        let large = (est - centre[k]?).abs() > LASER_EDGE_TOLERANCE_MM;
        let unsure = large || su * cu.spread + sv * cv.spread > LASER_EDGE_TOLERANCE_MM;
        Some((Some(est).filter(|&y| in_range(y)), unsure))
    };
    let (corrected, unsure): (Vec<Option<f64>>, Vec<bool>) = (0..n)
        .into_par_iter()
        .map(|k| correct(k).unwrap_or((None, false)))
        .unzip();
    let known: Vec<bool> = unsure.iter().map(|u| !u).collect();
    let corrected: Vec<Option<f64>> = (0..n)
        .into_par_iter()
        .map(|k| match unsure[k] && corrected[k].is_some() {
            true => plane_through_neighbours(&grid, &corrected, &known, k).or(corrected[k]),
            false => corrected[k],
        })
        .collect();
    // The heights' σ: the peak's through the plane's motion per frame.
    let sd: Vec<f64> = (0..n)
        .into_par_iter()
        .map(|k| {
            let Some(p) = peaks[k] else { return 0.0 };
            let dy = at(k, 0.0, 0.0, 0.5)
                .zip(at(k, 0.0, 0.0, -0.5))
                .map_or(0.0, |(a, b)| (a - b).abs());
            p.frame_sd as f64 * dy
        })
        .collect();
    PassHeights {
        y: corrected.iter().map(|y| y.map(|y| y as f32)).collect(),
        unsure,
        sd: sd.iter().map(|&s| s as f32).collect(),
    }
}

/// Along one image axis, the heights a pixel's slope is taken from (`fit::laser_normals`):
/// both neighbours' (central differences), or where a kink or a step lies beside the pixel, its
/// own and the neighbour's on the side away from it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Slope {
    /// The neighbours on both sides (no kink beyond the tolerance near the pixel).
    #[default]
    Central,
    /// The pixel and its neighbour before it (the kink lies after).
    Backward,
    /// The pixel and its neighbour after it (the kink lies before).
    Forward,
    /// Neither: a kink on each side (a ramp narrower than the pixels' spacing), so neither
    /// difference is the slope at the pixel's centre; the central one is taken, undetermined.
    Between,
}

/// The combined heights of every pixel: [`combined_heights`]'s answer.
pub struct Combined {
    /// The height, mm; None where no pass has one.
    pub y: Vec<Option<f32>>,
    /// Whether the pixel is flagged `LASER_EDGE`.
    pub flagged: Vec<bool>,
    /// Per pixel, along u and v, where its slope is to be taken from ([`Slope`]).
    pub slopes: Vec<[Slope; 2]>,
}

/// The heights (mm, None where no pass has one) of an image `width` × `height` from every
/// pass's `readings`, and whether each is flagged `LASER_EDGE`. Per pixel: the mean of the
/// readings whose profile is known (of all where none is: flagged), which cancels what is left
/// of a centroid across the passes' planes (opposite for β = ±15°); flagged where they disagree
/// beyond the tolerance and the noise (each more than 0.03 mm from their mean beyond 3 σ), or
/// where a kink's bound from the combined heights exceeds the tolerance.
pub fn combined_heights(width: usize, height: usize, readings: &[PassHeights]) -> Combined {
    let n = width * height;
    let mut flagged = vec![false; n];
    let mut sd = vec![0.0; n];
    let y: Vec<Option<f64>> = (0..n)
        .map(|k| {
            let all = || {
                readings
                    .iter()
                    .filter_map(|r| Some((r.y[k]? as f64, r.sd[k] as f64, r.unsure[k])))
            };
            let sure = all().filter(|r| !r.2).count() > 0;
            let used: Vec<(f64, f64)> = all().filter(|r| !sure || !r.2).map(|r| (r.0, r.1)).collect();
            if used.is_empty() {
                return None;
            }
            let m = used.len() as f64;
            let mean = used.iter().map(|r| r.0).sum::<f64>() / m;
            sd[k] = used.iter().map(|r| r.1 * r.1).sum::<f64>().sqrt() / m;
            let apart = used.iter().any(|a| {
                let others = used.iter().map(|b| (a.0 - b.0).abs() - NOISE_SIGMAS * a.1.hypot(b.1));
                0.5 * others.fold(0.0, f64::max) > LASER_EDGE_TOLERANCE_MM
            });
            flagged[k] = !sure || apart;
            Some(mean)
        })
        .collect();
    let (kinks, slopes) = kink_bounds(&Grid { w: width, h: height }, &y, &sd);
    for (k, f) in flagged.iter_mut().enumerate() {
        *f = y[k].is_some() && (*f || kinks[k] > LASER_EDGE_TOLERANCE_MM);
    }
    Combined {
        y: y.iter().map(|y| y.map(|y| y as f32)).collect(),
        flagged,
        slopes,
    }
}

/// Per pixel, the largest second difference of the heights `y` along either axis at it and its
/// two neighbours there, less 3 σ of its noise (`sd`: the heights' σ); and along each axis where
/// that exceeds the tolerance, the side its slope is taken from: of the sides whose neighbour's
/// second difference is within the tolerance, the one where it is the smaller (the essentially
/// non-oscillatory choice of Harten et al. 1987: the one-sided difference that does not reach
/// across the kink); central where they are equal, [`Slope::Between`] where neither is.
fn kink_bounds(grid: &Grid, y: &[Option<f64>], sd: &[f64]) -> (Vec<f64>, Vec<[Slope; 2]>) {
    let second = |k: usize, axis: usize| -> Option<f64> {
        let (a, b) = (grid.along(k, axis, -1)?, grid.along(k, axis, 1)?);
        let d = (y[a]? - 2.0 * y[k]? + y[b]?).abs();
        let noise = (sd[a].powi(2) + 4.0 * sd[k].powi(2) + sd[b].powi(2)).sqrt();
        Some(d - NOISE_SIGMAS * noise)
    };
    let axis = |k: usize, axis: usize| -> (f64, Slope) {
        let side = |s: isize| grid.along(k, axis, s).filter(|&q| y[q].is_some());
        let beside = [-1, 1].map(|s| side(s).map(|q| second(q, axis)));
        let bound = beside
            .iter()
            .map(|b| b.flatten().unwrap_or(0.0))
            .fold(second(k, axis).unwrap_or(0.0), f64::max);
        if bound <= LASER_EDGE_TOLERANCE_MM || y[k].is_none() {
            return (bound, Slope::Central);
        }
        // A side is clean where its neighbour's second difference is within the tolerance (a
        // border neighbour's, unknown, is not); with no clean side the pixel lies between two
        // kinks (a ramp narrower than a pixel) and neither difference gives its slope.
        let clean = beside.map(|b| b.flatten().filter(|&s| s <= LASER_EDGE_TOLERANCE_MM));
        let both = beside.iter().all(|b| b.is_some());
        let slope = match clean {
            [None, None] if both => Slope::Between,
            [None, None] => Slope::Central,
            [Some(_), None] => Slope::Backward,
            [None, Some(_)] => Slope::Forward,
            [Some(b), Some(f)] if b < f => Slope::Backward,
            [Some(b), Some(f)] if f < b => Slope::Forward,
            _ => Slope::Central,
        };
        (bound, slope)
    };
    (0..y.len())
        .map(|k| {
            let (u, v) = (axis(k, 0), axis(k, 1));
            (u.0.max(v.0), [u.1, v.1])
        })
        .unzip()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The exact centroid of a unit box over a profile `rho` sampled at 1000 points.
    fn exact(rho: impl Fn(f64) -> f64) -> (f64, f64) {
        let xs: Vec<f64> = (0..1000).map(|i| (i as f64 + 0.5) / 1000.0 - 0.5).collect();
        let sum: f64 = xs.iter().map(|&x| rho(x)).sum();
        (xs.iter().map(|&x| x * rho(x)).sum::<f64>() / sum, sum / 1000.0)
    }

    /// Pixel averages of a profile over cells −2..=2 (cell k spans k − ½ .. k + ½).
    fn cells(rho: impl Fn(f64) -> f64 + Copy) -> [Option<f64>; 5] {
        [-2.0, -1.0, 0.0, 1.0, 2.0].map(|k: f64| Some(exact(move |x| rho(x + k)).1))
    }

    /// Along a row, a kink between two pixels (the flat meeting a slope of 0.2): the pixels on
    /// each side take their slope from their own side (with no kink in reach, central). A ramp
    /// one pixel wide: the pixel on it has no clean side (between two kinks), those at its feet
    /// (a kink at the pixel) two equally clean ones (central), their outer neighbours their own
    /// side's. A kink within the heights' noise is none.
    #[test]
    fn slopes_are_taken_on_the_kinks_clean_side() {
        let grid = Grid { w: 10, h: 1 };
        let slopes = |y: &[f64], sd: f64| {
            let y: Vec<Option<f64>> = y.iter().map(|&v| Some(v)).collect();
            kink_bounds(&grid, &y, &vec![sd; y.len()])
                .1
                .iter()
                .map(|s| s[0])
                .collect::<Vec<_>>()
        };
        let kink: Vec<f64> = (0..10).map(|i| (0.2 * (i as f64 - 3.4)).max(0.0)).collect();
        let (c, b, f, x) = (Slope::Central, Slope::Backward, Slope::Forward, Slope::Between);
        assert_eq!(slopes(&kink, 0.0), [c, c, b, b, f, f, c, c, c, c]);
        let ramp = [0.0, 0.0, 0.0, 0.0, 0.15, 0.3, 0.3, 0.3, 0.3, 0.3];
        assert_eq!(slopes(&ramp, 0.0), [c, c, b, c, x, c, f, c, c, c]);
        assert_eq!(slopes(&kink, 0.1), [c; 10]);
    }

    /// The laser's normals beside a kink (the flat meeting a slope of 0.2 at x = 0, between the
    /// camera's two middle columns; point heights): each of the two pixels either side takes its
    /// own side's plane's normal, where the smoothed central differences are degrees off.
    #[test]
    fn normals_beside_a_kink_are_their_own_sides() {
        use crate::capture::Intrinsics;
        use crate::Vec3;
        let (w, h) = (32usize, 24usize);
        let cam = Camera::tilted(
            Intrinsics::centred(w as u32, h as u32, 200.0),
            Vec3::zeros(),
            600.0,
            30.0,
        );
        let at = |k: usize, d: f64| {
            cam.point_on_plane((k % w) as f64 + 0.5, (k / w) as f64 + 0.5, d)
                .unwrap()
        };
        // Where each pixel's ray meets the surface (a fixed point: the slope is small).
        let y: Vec<f64> = (0..w * h)
            .map(|k| (0..50).fold(0.0, |d, _| (0.2 * at(k, d).x).max(0.0)))
            .collect();
        let known: Vec<Option<f64>> = y.iter().map(|&v| Some(v)).collect();
        let (kinks, slopes) = kink_bounds(&Grid { w, h }, &known, &vec![0.0; w * h]);
        let laser = crate::fit::laser::LaserHeights {
            displacement_mm: y.iter().map(|&v| v as f32).collect(),
            found: vec![true; w * h],
            footprint_edge: kinks.iter().map(|&b| b > LASER_EDGE_TOLERANCE_MM).collect(),
            slopes,
            placement_mm: None,
        };
        let ours = crate::fit::laser_normals::laser_normals(&cam, &laser, 1.2);
        let smoothed = crate::fit::surface::normals_from_displacement(&cam, &laser.displacement_mm, 1.2);
        let off = |n: [f32; 3], k: usize| {
            let truth = if at(k, y[k]).x < 0.0 {
                Vec3::y()
            } else {
                Vec3::new(-0.2, 1.0, 0.0).normalize()
            };
            let n = Vec3::new(n[0] as f64, n[1] as f64, n[2] as f64).normalize();
            n.dot(&truth).clamp(-1.0, 1.0).acos().to_degrees()
        };
        for j in 2..h - 2 {
            for i in w / 2 - 2..w / 2 + 2 {
                let k = j * w + i;
                assert!(off(ours[k], k) < 0.01, "({i}, {j}): {:.3}°", off(ours[k], k));
                if i == w / 2 - 1 || i == w / 2 {
                    assert!(
                        off(smoothed[k], k) > 1.0,
                        "({i}, {j}) smoothed: {:.3}°",
                        off(smoothed[k], k)
                    );
                }
            }
        }
    }

    /// A step between pure neighbours is located exactly (the one-step model); a dark stroke
    /// that continues into the next pixel is too, with the darkest level seen in the window;
    /// a stroke inside the pixel between two bright neighbours is centred with an uncertainty
    /// that covers where it may lie.
    #[test]
    fn steps_and_strokes_give_their_centroid_or_bound_it() {
        let (dark, bright) = (0.06, 0.78);
        // The profile `rho`'s centroid located exactly, with no spread.
        let located = |rho: &dyn Fn(f64) -> f64, what: &str| {
            let c = axis_centroid(cells(rho), (dark, bright), 0.0);
            let (want, _) = exact(rho);
            assert!(
                (c.offset - want).abs() < 1e-3 && c.spread < 1e-9,
                "{what}: {c:?} vs {want}"
            );
        };
        for edge in [-0.3, 0.0, 0.2] {
            located(
                &|x: f64| if x < edge { dark } else { bright },
                &format!("step at {edge}"),
            );
        }
        // A stroke 1.6 px wide from 0.1, over the next pixel: located.
        located(&|x: f64| if (0.1..1.7).contains(&x) { dark } else { bright }, "stroke");
        // 0.7 px wide from 0.0: no pixel of it pure; the pixel holding most of it is the darkest
        // of its line, so it is bounded by the window's darkest level.
        let rho = |x: f64| if (0.0..0.7).contains(&x) { dark } else { bright };
        let c = axis_centroid(cells(rho), (dark, bright), 0.0);
        let (want, _) = exact(rho);
        assert!(
            (want - c.offset).abs() <= c.spread + 1e-3,
            "thin stroke: {c:?} vs {want}"
        );
        // A stroke 0.4 px wide inside the pixel, off its centre: bounded, not located.
        for at in [-0.2, 0.0, 0.25] {
            let rho = move |x: f64| if (x - at).abs() < 0.2 { dark } else { bright };
            let c = axis_centroid(cells(rho), (dark, bright), 0.0);
            let (want, _) = exact(rho);
            assert!(
                c.offset.abs() < 1e-9 && (want - c.offset).abs() <= c.spread,
                "{at}: {c:?} vs {want}"
            );
        }
        // Uniform within the noise: no offset.
        let flat = [Some(0.5), Some(0.501), Some(0.5), Some(0.499), Some(0.5)];
        assert_eq!(axis_centroid(flat, (0.499, 0.501), 0.001), Centroid::default());
    }
}
