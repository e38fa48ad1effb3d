//! Steps 2–3 of [`super`]: each frame's laser points projected onto y = 0 and their offset
//! along the gantry's direction — the coarse mode, then narrowed onto the points on y = 0.

use super::{FrameLaser, LightSettings};
use crate::capture::Camera;
use crate::metrics::upper_median;

/// The mode of offsets: the mean of the most populated window of width 2 `half_width`, with its
/// population. With `toward` = ±1, the window furthest in that direction among those holding at
/// least a third of the best population is taken instead (points raised above y = 0 project
/// away from the camera, so the light box's points are the camera-side cluster).
pub fn offset_mode(offsets: &[f64], half_width: f64, toward: f64) -> Option<(f64, usize)> {
    let mut s: Vec<f64> = offsets.iter().copied().filter(|v| v.is_finite()).collect();
    if s.is_empty() {
        return None;
    }
    s.sort_by(|a, b| a.total_cmp(b));
    let mut lo = 0;
    let windows: Vec<(usize, usize)> = (0..s.len())
        .map(|hi| {
            while s[hi] - s[lo] > 2.0 * half_width {
                lo += 1;
            }
            (lo, hi + 1)
        })
        .collect();
    let best = windows.iter().map(|w| w.1 - w.0).max()?;
    let enough = |w: &&(usize, usize)| 3 * (w.1 - w.0) >= best;
    let pick = if toward > 0.0 {
        windows.iter().rev().find(enough)
    } else if toward < 0.0 {
        windows.iter().find(enough)
    } else {
        windows.iter().find(|w| w.1 - w.0 == best)
    }?;
    let win = &s[pick.0..pick.1];
    // Re-centre once on the window's median, so the mean is not pulled by its edge.
    let med = win[win.len() / 2];
    let near: Vec<f64> = s.iter().copied().filter(|v| (v - med).abs() <= half_width).collect();
    Some((near.iter().sum::<f64>() / near.len() as f64, near.len()))
}

/// One laser sample of a frame: its image column, the offset s = X·n̂ of its back-projection X
/// onto y = 0, and the sign (±1) of the camera's side along n̂ (a raised point's offset lies on the
/// other side of the laser plane's).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
    /// Image column of the laser peak, pixels.
    pub column: usize,
    /// Offset s = X·n̂ of the back-projection X onto y = 0, mm.
    pub offset_mm: f64,
    /// +1 when the camera lies on the +n̂ side of this sample's offset, −1 otherwise.
    pub camera_side: f64,
}

/// Back-projects a frame's laser points onto y = 0 (step 2).
pub fn plane_samples(camera: &Camera, beta_rad: f64, points: &[(f64, f64)]) -> Vec<Sample> {
    let n = crate::capture::light::across_dir(beta_rad);
    let cam_s = camera.position_mm.dot(&n);
    points
        .iter()
        .filter_map(|&(u, v)| {
            let s = camera.point_on_plane(u, v, 0.0)?.dot(&n);
            Some(Sample {
                column: u as usize,
                offset_mm: s,
                camera_side: if cam_s >= s { 1.0 } else { -1.0 },
            })
        })
        .collect()
}

/// The laser plane's offset along n̂ in one frame, from its samples: the camera-side mode of the
/// offsets (the coarse estimate of step 2).
pub fn frame_laser(samples: &[Sample], min_points: usize, s: &LightSettings) -> FrameLaser {
    let offsets: Vec<f64> = samples.iter().map(|p| p.offset_mm).collect();
    let toward = samples.iter().map(|p| p.camera_side).sum::<f64>().signum();
    let mode = offset_mode(&offsets, s.mode_half_width_mm, toward);
    let (offset_mm, inliers) = match mode {
        Some((m, k)) if k >= min_points => (Some(m), k),
        Some((_, k)) => (None, k),
        None => (None, 0),
    };
    FrameLaser {
        offset_mm,
        columns: samples.len(),
        inliers,
    }
}

/// Frames where the laser was placed, as (t, s) pairs.
pub(super) fn placed(frames: &[FrameLaser]) -> (Vec<f64>, Vec<f64>) {
    frames
        .iter()
        .enumerate()
        .filter_map(|(k, f)| f.offset_mm.map(|o| (k as f64, o)))
        .unzip()
}

/// Step 3: the frame's offset from the samples within `band` of `centre`, re-centred on their
/// mean a few times (a mean shift), kept while at least `min_points` of them are.
pub(super) fn settle(samples: &[Sample], centre: f64, band: f64, min_points: usize) -> FrameLaser {
    let mut f = FrameLaser {
        offset_mm: Some(centre),
        columns: samples.len(),
        inliers: 0,
    };
    for _ in 0..4 {
        let Some(c) = f.offset_mm else { break };
        let near: Vec<f64> = samples
            .iter()
            .map(|p| p.offset_mm)
            .filter(|o| (o - c).abs() <= band)
            .collect();
        f.inliers = near.len();
        f.offset_mm = (near.len() >= min_points).then(|| near.iter().sum::<f64>() / near.len() as f64);
    }
    f
}

/// Step 3: each frame's estimate narrowed onto its samples on y = 0 by a mean shift whose window
/// halves down to `band_sigmas` × their noise, so the raised points beside the light box no
/// longer pull it. The noise is measured along time, which does not depend on where the
/// estimate lies: a column's offset in three consecutive frames moves along a straight line (up
/// to a smooth change of height), so its second difference is √6 × the noise.
pub(super) fn narrow_frames(
    samples: &[Vec<Sample>],
    coarse: Vec<FrameLaser>,
    s: &LightSettings,
    min_points: usize,
) -> Vec<FrameLaser> {
    let n = samples.len();
    let offset_at = |k: usize, column: usize| {
        let p = &samples[k];
        let i = p.partition_point(|q| q.column < column);
        p.get(i).filter(|q| q.column == column).map(|q| q.offset_mm)
    };
    let mut second: Vec<f64> = (1..n.saturating_sub(1))
        .filter(|&k| (k - 1..=k + 1).all(|j| coarse[j].offset_mm.is_some()))
        .flat_map(|k| samples[k].iter().map(move |q| (k, q)))
        .filter_map(|(k, q)| {
            Some((offset_at(k - 1, q.column)? - 2.0 * q.offset_mm + offset_at(k + 1, q.column)?).abs())
        })
        .collect();
    let sigma_p = 1.4826 * upper_median(&mut second).unwrap_or(0.0) / 6f64.sqrt();
    let floor = (s.band_sigmas * sigma_p).max(0.01);
    let mut frames = coarse;
    let mut band = s.mode_half_width_mm.max(floor);
    loop {
        for (f, p) in frames.iter_mut().zip(samples) {
            if let Some(e) = f.offset_mm {
                *f = settle(p, e, band, min_points);
            }
        }
        if band <= floor {
            break;
        }
        band = (0.5 * band).max(floor);
    }
    frames
}
