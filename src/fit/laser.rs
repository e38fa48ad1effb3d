//! Displacement from the laser line (paper §7.1, Fig. 8).
//!
//! The laser projects a vertical plane of light a fixed distance d behind the tube's axis. For
//! each pixel we look for the frame at which the laser crosses its surface point: the trace's
//! laser channel minus the mean of the other two (the tube's white light gives a smooth
//! difference, the laser a sharp peak), less a baseline: a least-squares parabola over the
//! search window, fitted again without the five samples around the line (on a surface that
//! reflects little of the laser's colour the tube's light is a ramp as large as the line, which
//! a constant baseline, the window's median, left in the noise estimate; a window too short for
//! the parabola, from a shallow `max_relief_mm`, keeps the median). The peak is located
//! with sub-frame accuracy by a parabola through the logarithms of the three samples around the
//! maximum (exact for the slightly defocused, Gaussian line; plain parabola when a sample is not
//! positive). The camera ray meets the laser plane at that time in P, whose height is the
//! displacement. The search window per pixel spans the crossing times of heights from −1 mm to
//! `max_relief_mm`, so each frame is only looked at where it can matter.
//!
//! Every pass of the fit is read (the passes at β = ±15° give two readings per pixel, averaged
//! where their footprints' profiles are known: a deviation from the paper, which reads one).
//! The combined heights are the displacement map and its normals; the pixels are placed for
//! the registration, the tables and the estimates by the first pass's reading alone
//! (`LaserHeights::placement_mm`), which is in before the first pass is streamed, so a fit
//! while scanning streams each pass as its frames arrive (`rig::live_fit`).
//! The peak is the crossing of the pixel's whole footprint, not of its centre's point: a
//! footprint's brightness profile is corrected and the pixels where it, a kink or a step may
//! still move the height beyond the tolerance, the noise allowed for, are flagged
//! (`fit::laser_footprint`).
//!
//! A pixel where no clear peak is found (peak below 6 robust standard deviations of the
//! window's residuals or below an absolute floor) is masked `NO_LASER` and given the median
//! displacement of its valid neighbours (0 if none), so normals from the displacement stay
//! defined.

use super::laser_footprint::{combined_heights, pass_heights, LaserPeak, PassHeights, Slope};
use super::stream::{stream_frames, StreamTimes};
use crate::capture::laser_line::peak_offset;
use crate::capture::raw::{Linearizer, RawFrame};
use crate::capture::Capture;
use crate::capture::{Camera, LaserSpec, LightRig, Pass};
use crate::{Result, Vec3};
use rayon::prelude::*;

/// Per-pixel laser search state.
#[derive(Clone, Debug)]
pub struct LaserScan {
    width: usize,
    /// First frame of each pixel's window (None: the ray misses the plane) and window length.
    starts: Vec<Option<usize>>,
    len: usize,
    /// `values[p * len + k]`: laser-minus-others at frame start + k.
    values: Vec<f32>,
    channel: usize,
}

/// The laser crossing frame of a point `p`: the tube's axis offset along n̂ equals p·n̂ + d.
pub fn laser_frame(pass: &Pass, rig: &LightRig, p: &Vec3) -> Option<f64> {
    let shifted = p + pass.across_dir() * rig.laser_offset_mm;
    pass.frame_at_offset(&shifted, true)
}

impl LaserScan {
    /// Search state for one pass: per pixel, the window of frames in which its laser crossing can
    /// lie for heights between −1 mm and `spec.max_relief_mm` (±3 frames; at most 256 frames).
    pub fn new(camera: &Camera, rig: &LightRig, pass: &Pass, spec: &LaserSpec) -> Self {
        let (w, h) = (camera.width(), camera.height());
        let mut ranges = Vec::with_capacity(w * h);
        let mut len = 0usize;
        for j in 0..h {
            for i in 0..w {
                let (u, v) = (i as f64 + 0.5, j as f64 + 0.5);
                let r = camera
                    .point_on_plane(u, v, -1.0)
                    .zip(camera.point_on_plane(u, v, spec.max_relief_mm));
                let range = r.and_then(|(lo, hi)| {
                    let (a, b) = (laser_frame(pass, rig, &lo)?, laser_frame(pass, rig, &hi)?);
                    Some((a.min(b) - 3.0, a.max(b) + 3.0))
                });
                if let Some((a, b)) = range {
                    len = len.max((b.ceil() - a.floor()) as usize + 1);
                }
                ranges.push(range);
            }
        }
        let len = len.clamp(1, 256);
        let n = pass.frame_count() as f64;
        let starts = ranges
            .iter()
            .map(|r| r.and_then(|(a, _)| (a < n).then(|| a.floor().max(0.0) as usize)))
            .collect();
        Self {
            width: w,
            starts,
            len,
            values: vec![f32::NAN; w * h * len],
            channel: spec.channel,
        }
    }

    /// Adds frame `f`, in parallel over rows.
    pub fn add_frame(&mut self, f: usize, frame: &RawFrame, lin: &Linearizer) {
        let (w, len, ch) = (self.width, self.len, self.channel);
        let starts = &self.starts;
        self.values.par_chunks_mut(w * len).enumerate().for_each(|(j, row)| {
            for i in 0..w {
                let Some(s) = starts[j * w + i] else { continue };
                if f < s || f >= s + len {
                    continue;
                }
                let px = frame.linear_pixel(lin, i, j);
                let others: f32 = (0..3).filter(|&c| c != ch).map(|c| px[c]).sum::<f32>() * 0.5;
                row[i * len + f - s] = px[ch] - others;
            }
        });
    }

    /// How many rows, from the top, each of the pass's `n` frames must hold for the laser
    /// windows: 0 where no pixel's window holds the frame (it need not be decoded), else at least
    /// one past the last row with a window that holds it (one past the last row whose windows'
    /// hull holds it: the rows below see the laser later, or not at all).
    pub fn rows_needed(&self, n: usize) -> Vec<usize> {
        let mut diff = vec![0i64; n + 1];
        let mut rows = vec![0; n];
        for (j, row) in self.starts.chunks(self.width).enumerate() {
            let (mut lo, mut hi) = (usize::MAX, 0);
            for &s in row.iter().flatten().filter(|&&s| s < n) {
                diff[s] += 1;
                diff[(s + self.len).min(n)] -= 1;
                (lo, hi) = (lo.min(s), hi.max((s + self.len).min(n)));
            }
            // Rows in order, so each frame is left with its last row.
            rows[lo.min(hi)..hi].fill(j + 1);
        }
        let mut run = 0;
        for (f, r) in rows.iter_mut().enumerate() {
            run += diff[f];
            if run == 0 {
                *r = 0;
            }
        }
        rows
    }

    /// The fractional laser frame of pixel `k`, or None when no clear peak was seen.
    pub fn peak(&self, k: usize) -> Option<f64> {
        self.peak_and_brightness(k).map(|p| p.frame)
    }

    /// [`Self::peak`] with the line's brightness there: the baseline-free trace summed over ±3
    /// frames around the peak (∝ the footprint's mean laser reflectance, whatever its shape).
    pub fn peak_and_brightness(&self, k: usize) -> Option<LaserPeak> {
        let s = self.starts[k]?;
        let vals = &self.values[k * self.len..(k + 1) * self.len];
        let d = detrended(vals).or_else(|| less_median(vals))?;
        let mut dev: Vec<f32> = d.iter().filter(|v| v.is_finite()).map(|v| v.abs()).collect();
        dev.sort_by(|a, b| a.total_cmp(b));
        let robust_sd = 1.4826 * dev[dev.len() / 2];
        let (imax, vmax) = largest_finite(&d)?;
        if vmax < 6.0 * robust_sd || vmax < 0.004 || imax == 0 || imax + 1 >= vals.len() {
            return None;
        }
        let (a, b, c) = (d[imax - 1], vmax, d[imax + 1]);
        if !(a.is_finite() && c.is_finite()) {
            return None;
        }
        let (a, b, c, sd) = (a as f64, b as f64, c as f64, robust_sd as f64);
        let off = peak_offset(a, b, c);
        // σ of the offset: each sample's noise through the parabola (finite differences).
        let moved = [(a + sd, b, c), (a, b + sd, c), (a, b, c + sd)];
        let frame_sd = moved
            .iter()
            .map(|&(a, b, c)| (peak_offset(a, b, c) - off).powi(2))
            .sum::<f64>();
        let near = &d[imax.saturating_sub(3)..(imax + 4).min(d.len())];
        let near = near.iter().filter(|v| v.is_finite());
        Some(LaserPeak {
            frame: s as f64 + imax as f64 + off,
            brightness: near.clone().sum(),
            frame_sd: frame_sd.sqrt() as f32,
            brightness_sd: robust_sd * (near.count() as f32).sqrt(),
        })
    }
}

/// A window too short for [`detrended`]'s parabola (a shallow `max_relief_mm`) less its median,
/// or None where fewer than 5 samples are finite.
fn less_median(vals: &[f32]) -> Option<Vec<f32>> {
    let mut sorted: Vec<f32> = vals.iter().copied().filter(|v| v.is_finite()).collect();
    if sorted.len() < 5 {
        return None;
    }
    sorted.sort_by(|a, b| a.total_cmp(b));
    let med = sorted[sorted.len() / 2];
    Some(vals.iter().map(|v| v - med).collect())
}

/// A laser window's samples less their baseline: the tube's light, seen through the laser
/// channel minus the others, is smooth over the window but not flat — on a surface that
/// reflects little of the laser's colour it is a ramp as large as the laser's own peak, which a
/// constant baseline (the window's median) leaves in the noise estimate. So the baseline is a
/// least-squares parabola over the window, fitted again without the five samples around the
/// largest residual (where the laser line is). None where fewer than 8 finite samples are left
/// for that fit.
fn detrended(vals: &[f32]) -> Option<Vec<f32>> {
    // x centred on the window.
    let x0 = 0.5 * (vals.len() as f64 - 1.0);
    let fit = |skip: Option<usize>| -> Option<[f64; 3]> {
        // Normal equations of y ≈ c0 + c1 x + c2 x².
        let (mut sx, mut sy) = ([0.0f64; 5], [0.0f64; 3]);
        let mut n = 0;
        for (i, &v) in vals.iter().enumerate() {
            if !v.is_finite() || skip.is_some_and(|m| i.abs_diff(m) <= 2) {
                continue;
            }
            let x = i as f64 - x0;
            let mut p = 1.0;
            for (k, sxk) in sx.iter_mut().enumerate() {
                *sxk += p;
                if k < 3 {
                    sy[k] += p * v as f64;
                }
                p *= x;
            }
            n += 1;
        }
        if n < 8 {
            return None;
        }
        let m = nalgebra::Matrix3::new(sx[0], sx[1], sx[2], sx[1], sx[2], sx[3], sx[2], sx[3], sx[4]);
        let c = m.lu().solve(&nalgebra::Vector3::from(sy))?;
        Some([c[0], c[1], c[2]])
    };
    let residual = |c: [f64; 3]| -> Vec<f32> {
        vals.iter()
            .enumerate()
            .map(|(i, &v)| {
                let x = i as f64 - x0;
                (v as f64 - (c[0] + c[1] * x + c[2] * x * x)) as f32
            })
            .collect()
    };
    let (imax, _) = largest_finite(&residual(fit(None)?))?;
    Some(residual(fit(Some(imax))?))
}

/// The index and value of the largest finite sample.
fn largest_finite(v: &[f32]) -> Option<(usize, f32)> {
    v.iter()
        .copied()
        .enumerate()
        .filter(|(_, v)| v.is_finite())
        .max_by(|a, b| a.1.total_cmp(&b.1))
}

/// The surface point where the ray through (u, v) meets the laser plane at fractional frame `t`.
pub fn point_from_laser(camera: &Camera, rig: &LightRig, pass: &Pass, u: f64, v: f64, t: f64) -> Option<Vec3> {
    let n = pass.across_dir();
    let c = pass.light_centre_mm(t, rig.height_mm);
    let k = c.dot(&n) - rig.laser_offset_mm;
    let dir = camera.ray_dir(u, v);
    let den = dir.dot(&n);
    if den.abs() < 1e-9 {
        return None;
    }
    let s = (k - camera.position_mm.dot(&n)) / den;
    (s > 0.0).then(|| camera.position_mm + dir * s)
}

/// Fills masked displacements with the median of valid neighbours within `radius` pixels.
pub fn fill_missing(d: &mut [f32], valid: &[bool], w: usize, h: usize, radius: usize) {
    let src = d.to_vec();
    for j in 0..h {
        for i in 0..w {
            let k = j * w + i;
            if valid[k] {
                continue;
            }
            let mut near = Vec::new();
            for jj in j.saturating_sub(radius)..(j + radius + 1).min(h) {
                for ii in i.saturating_sub(radius)..(i + radius + 1).min(w) {
                    if valid[jj * w + ii] {
                        near.push(src[jj * w + ii]);
                    }
                }
            }
            near.sort_by(|a, b| a.total_cmp(b));
            d[k] = near.get(near.len() / 2).copied().unwrap_or(0.0);
        }
    }
}

/// §7.1 over the whole image: the surface height found by the laser.
pub struct LaserHeights {
    /// Per pixel of the image, mm; where the laser was not found, filled from its neighbours.
    pub displacement_mm: Vec<f32>,
    /// Per pixel: whether the laser was found there.
    pub found: Vec<bool>,
    /// Per pixel: whether its footprint's kink or brightness step may move its height beyond
    /// [`LASER_EDGE_TOLERANCE_MM`](super::laser_footprint::LASER_EDGE_TOLERANCE_MM)
    /// (`fit::laser_footprint`; masked `LASER_EDGE`, the height kept).
    pub footprint_edge: Vec<bool>,
    /// Per pixel, along u and v, the heights its slope is taken from: across a kink or a step
    /// beside it, not (`fit::laser_footprint::Slope`, `fit::laser_normals`).
    pub slopes: Vec<[Slope; 2]>,
    /// The heights that place each pixel for the registration, the tables and the estimates, mm,
    /// where they are not `displacement_mm`: the first pass's reading alone, when the
    /// displacement combines several (module doc). None: `displacement_mm`.
    pub placement_mm: Option<Vec<f32>>,
}

impl LaserHeights {
    /// The heights that place each pixel (`placement_mm`, else the displacement), mm.
    pub fn placement_mm(&self) -> &[f32] {
        self.placement_mm.as_deref().unwrap_or(&self.displacement_mm)
    }
}

/// §7.1: streams the laser's look at `pass` (each pixel's short laser window) and turns the
/// line's crossings into one reading of every pixel's surface height, its footprints'
/// brightness profiles corrected (`fit::laser_footprint`).
pub fn pass_reading(
    capture: &Capture,
    pass: &Pass,
    spec: &LaserSpec,
    batch: usize,
    lin: &Linearizer,
    tick: &(dyn Fn() + Sync),
    times: &mut StreamTimes,
) -> Result<PassHeights> {
    let cam = &capture.camera;
    let (w, h) = (cam.width(), cam.height());
    let mut scan = LaserScan::new(cam, &capture.rig, pass, spec);
    let rows = scan.rows_needed(pass.frame_count());
    stream_frames(
        pass,
        (w, h),
        &capture.response,
        batch,
        &|f| rows[f],
        tick,
        times,
        |frames| {
            for &(f, fr) in frames {
                scan.add_frame(f, fr, lin)
            }
        },
    )?;
    let peaks: Vec<Option<LaserPeak>> = (0..w * h)
        .into_par_iter()
        .map(|k| scan.peak_and_brightness(k))
        .collect();
    Ok(pass_heights(
        cam,
        &capture.rig,
        pass,
        &peaks,
        (-1.0, spec.max_relief_mm),
    ))
}

/// Every pixel's surface height from the passes' `readings` (`fit::laser_footprint`'s
/// combination), filled from the neighbours where none found the laser.
pub fn heights_from_readings(width: usize, height: usize, readings: &[PassHeights]) -> LaserHeights {
    let combined = combined_heights(width, height, readings);
    let found: Vec<bool> = combined.y.iter().map(|r| r.is_some()).collect();
    let mut displacement_mm: Vec<f32> = combined.y.iter().map(|r| r.unwrap_or(0.0)).collect();
    fill_missing(&mut displacement_mm, &found, width, height, 3);
    LaserHeights {
        displacement_mm,
        found,
        footprint_edge: combined.flagged,
        slopes: combined.slopes,
        placement_mm: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each frame's depth is at least one past the last row with a window that holds it, and
    /// 0 exactly where no window does (also in a gap between one row's windows).
    #[test]
    fn laser_rows_needed_cover_every_window_holding_a_frame() {
        let (w, len, n) = (3, 4, 40);
        // Rows 0–3; row 1 with a gap between its windows (frames 12–14 in none), row 2 seeing
        // no plane, row 3 with a gap (34–36) and a window past the pass's end.
        let starts = [
            [Some(2), Some(3), Some(4)],
            [Some(8), None, Some(15)],
            [None, None, None],
            [Some(30), Some(37), Some(45)],
        ];
        let scan = LaserScan {
            width: w,
            starts: starts.iter().flatten().copied().collect(),
            len,
            values: Vec::new(),
            channel: 0,
        };
        let rows = scan.rows_needed(n);
        for (f, &r) in rows.iter().enumerate() {
            let holds = |s: &Option<usize>| s.is_some_and(|s| s <= f && f < s + len);
            let last = starts.iter().rposition(|row| row.iter().any(holds));
            match last {
                None => assert_eq!(r, 0, "frame {f}"),
                Some(j) => assert!(r > j && r <= starts.len(), "frame {f}: {r} rows, row {j} needs it"),
            }
        }
        assert_eq!(rows[2..8], [1; 6]);
        assert_eq!(rows[8..12], [2; 4]);
        assert_eq!(rows[12..15], [0; 3]);
        assert_eq!(rows[15..19], [2; 4]);
        assert_eq!(rows[19..30], [0; 11]);
        assert_eq!(rows[30..40], [4, 4, 4, 4, 0, 0, 0, 4, 4, 4]);
    }

    #[test]
    fn log_parabola_finds_gaussian_peak_exactly() {
        let mut scan = LaserScan {
            width: 1,
            starts: vec![Some(10)],
            len: 20,
            values: vec![0.0; 20],
            channel: 0,
        };
        let centre = 19.37;
        for k in 0..20 {
            let f = 10.0 + k as f64;
            scan.values[k] = 0.01 + (0.5 * (-0.5 * ((f - centre) / 0.7).powi(2)).exp()) as f32;
        }
        let t = scan.peak(0).unwrap();
        assert!((t - centre).abs() < 0.02, "{t}");
        scan.values.iter_mut().for_each(|v| *v = 0.01);
        assert!(scan.peak(0).is_none());
    }

    /// On a surface that reflects little of the laser's colour the tube's light gives a ramp
    /// (here the one the simulator gives on the test card's blue decal: −0.129 → −0.098 over
    /// the window, against a line 0.044 high), which the window's median left in the noise
    /// estimate (the line below 6 of its robust deviations); against a parabola fitted to the
    /// window without the line, the line stands out and is located as on a flat baseline.
    /// Without a line, a curved baseline and noise give no peak.
    #[test]
    fn a_line_on_a_sloped_baseline_is_found() {
        let (len, start) = (19, 369);
        let centre = 374.3;
        let baseline = |k: usize| -0.1285 + 0.0017 * k as f64 + 0.00002 * (k * k) as f64;
        let line = |k: usize| 0.044 * (-0.5 * (((start + k) as f64 - centre) / 0.7).powi(2)).exp();
        let noise = |k: usize| 0.0004 * ((k as f64 * 2.7).sin());
        let mut scan = LaserScan {
            width: 1,
            starts: vec![Some(start)],
            len,
            values: (0..len).map(|k| (baseline(k) + line(k) + noise(k)) as f32).collect(),
            channel: 0,
        };
        let t = scan.peak(0).expect("the line on a ramp");
        assert!((t - centre).abs() < 0.05, "{t}");
        scan.values = (0..len).map(|k| (baseline(k) + noise(k)) as f32).collect();
        assert!(scan.peak(0).is_none());
        // Too few samples for any baseline: no peak rather than a guess.
        scan.values = (0..len)
            .map(|k| {
                if k % 5 == 0 {
                    (baseline(k) + line(k)) as f32
                } else {
                    f32::NAN
                }
            })
            .collect();
        assert!(scan.peak(0).is_none());
        // A window too short for the parabola (9 frames; 4 left without the line's 5): the
        // window's median as the baseline, as on a flat surface.
        let short = LaserScan {
            width: 1,
            starts: vec![Some(370)],
            len: 9,
            values: (0..9).map(|k| (0.02 + line(k + 1) + noise(k)) as f32).collect(),
            channel: 0,
        };
        let t = short.peak(0).expect("a line in a short window");
        assert!((t - centre).abs() < 0.05, "{t}");
    }
}
