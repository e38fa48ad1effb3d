//! Exposure brackets (issue 20 §2): a pass may photograph each frame position at two or three
//! exposure times, and the exposures are merged into one linear HDR frame before the fit sees
//! it, in the way of Debevec & Malik (1997, §2.2; the paper's §3 calibrates its camera's response
//! "similar to" theirs): every exposure's sample is taken through the response curve to
//! a linear value and divided by its exposure time, and the merged value is their average
//! weighted by the hat function of the *encoded* value, w(z) = min(z, 1 − z) for z in [0, 1]
//! (8-bit code / 255, 16-bit / 65 535), so that the toe's quantisation and the shoulder count
//! least. A sample at or above the capture's clip level has weight 0. Deviation: D&M average
//! ln(value / time); the mean here is of the linear values (the fit's model is linear in them).
//!
//! Units: the merged frame is in the units of exposure time 1 (value / time): with times
//! `[1, 0.125]` it is in the first exposure's units. Deviation from D&M: where every weight is
//! 0 without every sample being clipped (all exposures at code 0), the longest unclipped
//! exposure's value is taken; where every exposure is clipped, the merged sample is the shortest
//! exposure's value / its time, raised to at least the merged clip level (the single-frame
//! level / the capture's shortest exposure time, [`super::Capture::clip_level`]), so that the
//! fit's clip test flags it and only it: an unclipped exposure's value / its time is always
//! below that level. Only integer frames (8/16-bit) are merged: a float frame is HDR already.

use super::frames::{read_linear, LinearFrame};
use super::manifest::{pass_frame_names, RawPass};
use super::raw::{read_raw, RawFrame, Samples};
use super::{Pass, Response};
use crate::{LlsError, Result};
use std::path::{Path, PathBuf};

/// The exposures of a bracketed pass: per exposure, its time and its frame files.
#[derive(Clone, Debug, PartialEq)]
pub struct Bracket {
    /// Exposure times in the manifest's order (any unit, as long as all are in the same one;
    /// the merged frame is in the units of time 1).
    pub times: Vec<f64>,
    /// `frames[e][f]`: exposure `e`'s file at frame position `f` (`frames[0]` is the pass's own
    /// `frames`).
    pub frames: Vec<Vec<PathBuf>>,
    /// The linear level at or above which one exposure's sample counts as clipped (the
    /// capture's level for integer frames, 0.995 of the curve's top unless the manifest says).
    pub clip_linear: f64,
    /// The merged frame's clip level: `clip_linear` / the capture's shortest exposure time.
    pub merged_clip_linear: f64,
}

/// The fewest and most exposures a bracket may hold.
pub const EXPOSURES: std::ops::RangeInclusive<usize> = 2..=3;

/// The frame names of the `k`-th pass per exposure (one list where it is not bracketed):
/// `frames = [[…], …]` or `frame_pattern = ["…", …]` (with `frame_count`) for a bracket of 2 or
/// 3 exposures, every exposure with as many frames as the first. Errors name the pass, the
/// exposure and the field (`pass[0].frame_pattern[1]`).
pub(super) fn exposure_names(p: &RawPass, k: usize, file: &Path) -> Result<Vec<Vec<String>>> {
    let err = |f: &str, problem: String| LlsError::manifest(file, format!("pass[{k}].{f}"), problem);
    let one = |pattern: Option<&String>| RawPass {
        frames: None,
        frame_pattern: pattern.cloned(),
        bracket_frames: None,
        bracket_patterns: None,
        ..p.clone()
    };
    let given = [
        p.frames.is_some(),
        p.frame_pattern.is_some(),
        p.bracket_frames.is_some(),
        p.bracket_patterns.is_some(),
    ];
    let (lists, field): (Vec<RawPass>, &str) = match (&p.bracket_frames, &p.bracket_patterns) {
        (None, None) => return Ok(vec![pass_frame_names(p, k, file)?]),
        _ if given.iter().filter(|&&g| g).count() > 1 => {
            return Err(err("frames", "give exactly one of `frames` and `frame_pattern`".into()))
        }
        (Some(lists), _) => (
            lists
                .iter()
                .map(|l| RawPass {
                    frames: Some(l.clone()),
                    ..one(None)
                })
                .collect(),
            "frames",
        ),
        (None, Some(pats)) => (pats.iter().map(|pat| one(Some(pat))).collect(), "frame_pattern"),
    };
    if !EXPOSURES.contains(&lists.len()) {
        return Err(err(
            field,
            format!(
                "a bracket holds {} to {} exposures (one {} each), found {}",
                EXPOSURES.start(),
                EXPOSURES.end(),
                if field == "frames" { "list of frames" } else { "pattern" },
                lists.len()
            ),
        ));
    }
    let mut names: Vec<Vec<String>> = Vec::new();
    for (e, one) in lists.iter().enumerate() {
        let got = pass_frame_names(one, k, file).map_err(|x| match x {
            LlsError::Manifest {
                file,
                field: f,
                problem,
            } if f == format!("pass[{k}].{field}") => {
                LlsError::manifest(file, format!("pass[{k}].{field}[{e}]"), problem)
            }
            other => other,
        })?;
        if let Some(first) = names.first() {
            if got.len() != first.len() {
                return Err(err(
                    &format!("{field}[{e}]"),
                    format!(
                        "exposure {e} has {} frames, exposure 0 {}: every exposure of a bracket has one frame per position",
                        got.len(),
                        first.len()
                    ),
                ));
            }
        }
        if let Some(q) = names.iter().position(|n| *n == got) {
            return Err(err(
                &format!("{field}[{e}]"),
                format!("the same files as exposure {q}: an exposure listed twice?"),
            ));
        }
        names.push(got);
    }
    Ok(names)
}

/// The `k`-th pass's `exposure_times` for its `exposures` exposures: None for one exposure (no
/// times allowed), else one positive finite time per exposure.
pub(super) fn validate_times(p: &RawPass, k: usize, exposures: usize, file: &Path) -> Result<Option<Vec<f64>>> {
    let err = |f: &str, problem: String| LlsError::manifest(file, format!("pass[{k}].{f}"), problem);
    match (&p.exposure_times, exposures) {
        (None, 1) => Ok(None),
        (Some(_), 1) => Err(err(
            "exposure_times",
            "given without a bracket: list one `frame_pattern` (or one list of `frames`) per exposure".into(),
        )),
        (None, n) => Err(err(
            "exposure_times",
            format!("required with a bracket: one time per exposure ({n})"),
        )),
        (Some(t), n) if t.len() != n => Err(err(
            "exposure_times",
            format!("expected one time per exposure ({n}), found {}", t.len()),
        )),
        (Some(t), _) => {
            if let Some(e) = t.iter().position(|&x| !(x.is_finite() && x > 0.0)) {
                return Err(err(
                    &format!("exposure_times[{e}]"),
                    format!("expected a positive finite exposure time, found {}", t[e]),
                ));
            }
            Ok(Some(t.clone()))
        }
    }
}

/// Sets every bracket's clip levels from the capture's level for integer frames: the merged
/// level is that level / the shortest exposure time of any pass.
pub(super) fn set_clip_levels(passes: &mut [Pass], integer_clip_linear: f64) {
    let shortest = (passes.iter().filter_map(|p| p.bracket.as_ref()))
        .flat_map(|b| b.times.iter().copied())
        .fold(f64::INFINITY, f64::min);
    for b in passes.iter_mut().filter_map(|p| p.bracket.as_mut()) {
        b.clip_linear = integer_clip_linear;
        b.merged_clip_linear = integer_clip_linear / shortest;
    }
}

/// The hat weight of Debevec & Malik on an encoded value z in [0, 1]: min(z, 1 − z).
#[inline]
pub fn hat_weight(z: f64) -> f64 {
    z.min(1.0 - z).max(0.0)
}

/// Merges a bracket's decoded exposures: the response's lookup tables and, per integer code,
/// its hat weight (0 where the code's linear value is clipped).
#[derive(Clone, Debug)]
pub struct Merger {
    lut8: Vec<f32>,
    lut16: Vec<f32>,
    w8: Vec<f32>,
    w16: Vec<f32>,
    times: Vec<f32>,
    clip: f32,
    merged_clip: f32,
}

impl Merger {
    /// The merger of `bracket`'s exposures, read through `response`.
    pub fn new(bracket: &Bracket, response: &Response) -> Self {
        let clip = bracket.clip_linear as f32;
        let weights = |bits: u32| -> Vec<f32> {
            let lut = response.lut(bits);
            let max = ((1u32 << bits) - 1) as f64;
            (lut.iter().enumerate())
                .map(|(c, &l)| {
                    if l >= clip {
                        0.0
                    } else {
                        hat_weight(c as f64 / max) as f32
                    }
                })
                .collect()
        };
        Self {
            w8: weights(8),
            w16: weights(16),
            lut8: response.lut(8),
            lut16: response.lut(16),
            times: bracket.times.iter().map(|&t| t as f32).collect(),
            clip,
            merged_clip: bracket.merged_clip_linear as f32,
        }
    }

    /// The linear value and weight of sample `s` of an exposure; None where it is clipped.
    #[inline]
    fn sample(&self, frame: &RawFrame, s: usize) -> Option<(f32, f32)> {
        let (l, w) = match &frame.samples {
            Samples::U8(v) => (self.lut8[v[s] as usize], self.w8[v[s] as usize]),
            Samples::U16(v) => (self.lut16[v[s] as usize], self.w16[v[s] as usize]),
            Samples::F32(v) => (v[s], 0.0),
        };
        (l < self.clip).then_some((l, w))
    }

    /// One merged sample from `exposures` (all of one frame position, in the bracket's order)
    /// at interleaved index `s`.
    #[inline]
    fn merge_sample(&self, exposures: &[RawFrame], s: usize) -> f32 {
        let (mut sum_w, mut sum_wx) = (0f32, 0f32);
        // The longest unclipped exposure's value / time, and the shortest exposure's.
        let (mut longest, mut longest_t) = (None::<f32>, 0f32);
        let (mut shortest, mut shortest_t) = (0f32, f32::INFINITY);
        for (fr, &t) in exposures.iter().zip(&self.times) {
            match self.sample(fr, s) {
                Some((l, w)) => {
                    sum_w += w;
                    sum_wx += w * l / t;
                    if t > longest_t {
                        (longest, longest_t) = (Some(l / t), t);
                    }
                }
                None if t < shortest_t => {
                    let l = match &fr.samples {
                        Samples::U8(v) => self.lut8[v[s] as usize],
                        Samples::U16(v) => self.lut16[v[s] as usize],
                        Samples::F32(v) => v[s],
                    };
                    (shortest, shortest_t) = (l / t, t);
                }
                None => {}
            }
        }
        if sum_w > 0.0 {
            sum_wx / sum_w
        } else if let Some(l) = longest {
            l
        } else {
            shortest.max(self.merged_clip)
        }
    }

    /// Merges `exposures` (one decoded frame per exposure of one frame position, all of one
    /// size) into `out`'s buffer: a float frame of the rows every exposure holds.
    pub fn merge(&self, exposures: &[RawFrame], out: RawFrame) -> RawFrame {
        let first = &exposures[0];
        let rows = exposures.iter().map(|e| e.rows).min().unwrap_or(0);
        let n = 3 * first.width * rows;
        let mut v = match out.samples {
            Samples::F32(v) => v,
            _ => Vec::new(),
        };
        v.clear();
        v.extend((0..n).map(|s| self.merge_sample(exposures, s)));
        RawFrame {
            width: first.width,
            height: first.height,
            rows,
            row0: 0,
            samples: Samples::F32(v),
            file_bytes: out.file_bytes,
        }
    }
}

/// Frame position `f` of `pass` as linear RGB, read whole through `response`: its frame, or its
/// bracket's exposures merged (what the fit's stream hands the accumulators, for `lls trace` and
/// the light calibration's laser search).
pub fn read_merged(pass: &Pass, f: usize, response: &Response) -> Result<LinearFrame> {
    let Some(b) = &pass.bracket else {
        return read_linear(&pass.frames[f], response);
    };
    let exposures = (b.frames.iter())
        .map(|files| read_raw(&files[f], response, RawFrame::default(), usize::MAX))
        .collect::<Result<Vec<_>>>()?;
    if let Some(e) = exposures
        .iter()
        .position(|x| (x.width, x.height) != (exposures[0].width, exposures[0].height))
    {
        return Err(LlsError::Image {
            file: b.frames[e][f].clone(),
            problem: format!(
                "{}×{} pixels, but exposure 0 ({}) has {}×{}",
                exposures[e].width,
                exposures[e].height,
                b.frames[0][f].display(),
                exposures[0].width,
                exposures[0].height
            ),
        });
    }
    let merged = Merger::new(b, response).merge(&exposures, RawFrame::default());
    let rgb = match merged.samples {
        Samples::F32(v) => v,
        _ => Vec::new(),
    };
    Ok(LinearFrame {
        width: merged.width,
        height: merged.height,
        rgb,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bracket(times: &[f64]) -> Bracket {
        Bracket {
            times: times.to_vec(),
            frames: vec![Vec::new(); times.len()],
            clip_linear: 0.995,
            merged_clip_linear: 0.995 / times.iter().copied().fold(f64::INFINITY, f64::min),
        }
    }

    /// One pixel's three samples, 16-bit linear codes.
    fn frame16(codes: [u16; 3]) -> RawFrame {
        RawFrame {
            width: 1,
            height: 1,
            rows: 1,
            row0: 0,
            samples: Samples::U16(codes.to_vec()),
            file_bytes: Vec::new(),
        }
    }

    fn merged(m: &Merger, exposures: &[RawFrame]) -> Vec<f32> {
        match m.merge(exposures, RawFrame::default()).samples {
            Samples::F32(v) => v,
            _ => unreachable!(),
        }
    }

    #[test]
    fn the_hat_weight_peaks_mid_range_and_vanishes_at_the_ends() {
        assert_eq!(hat_weight(0.0), 0.0);
        assert_eq!(hat_weight(1.0), 0.0);
        assert_eq!(hat_weight(0.5), 0.5);
        assert!((hat_weight(0.25) - 0.25).abs() < 1e-12 && (hat_weight(0.75) - 0.25).abs() < 1e-12);
    }

    /// A radiance both exposures hold unclipped comes back in the units of time 1 (the hat
    /// weights average two equal values); one the long exposure clips comes from the short one
    /// alone; one both clip is flagged at the merged clip level; a dark one is 0.
    #[test]
    fn exposures_merge_to_radiance_in_the_units_of_time_one() {
        let b = bracket(&[1.0, 0.125]);
        let m = Merger::new(&b, &Response::Linear);
        let code = |x: f64| (x.clamp(0.0, 1.0) * 65535.0).round() as u16;
        // Radiances 0.4 (both unclipped), 3.0 (the long one clipped), 20 (both clipped).
        let x = [0.4, 3.0, 20.0];
        let long = frame16(x.map(code));
        let short = frame16(x.map(|v| code(v * 0.125)));
        let v = merged(&m, &[long, short]);
        assert!((v[0] - 0.4).abs() < 1e-4, "{v:?}");
        assert!((v[1] - 3.0).abs() < 1e-3, "{v:?}");
        assert!(v[2] as f64 >= b.merged_clip_linear * (1.0 - 1e-6), "{v:?}");
        // Every unclipped merge lies below the merged clip level, so the fit's test sees the truth.
        assert!(v[0] < b.merged_clip_linear as f32 && v[1] < b.merged_clip_linear as f32);
        let dark = merged(&m, &[frame16([0; 3]), frame16([0; 3])]);
        assert_eq!(dark, vec![0.0; 3]);
    }

    /// The weights are Debevec–Malik's: a code near the shoulder counts less than one mid-range.
    #[test]
    fn the_merge_weights_each_exposure_by_its_encoded_value() {
        let b = bracket(&[1.0, 0.5]);
        let m = Merger::new(&b, &Response::Linear);
        // Inconsistent on purpose: exposure 0 says 0.9 (weight 0.1), exposure 1 says 0.5 / 0.5 = 1.0
        // at code 0.5 (weight 0.5): the merge is (0.1·0.9 + 0.5·1.0) / 0.6.
        let v = merged(&m, &[frame16([58982; 3]), frame16([32768; 3])]);
        let z0 = 58982.0 / 65535.0;
        let z1 = 32768.0 / 65535.0;
        let want = (hat_weight(z0) * z0 + hat_weight(z1) * (z1 / 0.5)) / (hat_weight(z0) + hat_weight(z1));
        assert!((v[0] as f64 - want).abs() < 1e-5, "{} vs {want}", v[0]);
    }

    /// Through a non-linear curve (8-bit sRGB) the merge still recovers the radiance, and a
    /// merged frame keeps only the rows every exposure holds.
    #[test]
    fn an_srgb_bracket_merges_through_the_curve() {
        let b = bracket(&[1.0, 0.25]);
        let m = Merger::new(&b, &Response::Srgb);
        let enc = |x: f64| (Response::Srgb.to_encoded(x.min(1.0)) * 255.0).round() as u8;
        let x = [0.02, 0.6, 2.5];
        let f = |t: f64, rows: usize| RawFrame {
            width: 1,
            height: 2,
            rows,
            row0: 0,
            samples: Samples::U8(x.iter().chain(&x).map(|&v| enc(v * t)).collect()),
            file_bytes: Vec::new(),
        };
        let out = m.merge(&[f(1.0, 2), f(0.25, 1)], RawFrame::default());
        assert_eq!((out.width, out.height, out.rows), (1, 2, 1));
        let Samples::F32(v) = out.samples else { unreachable!() };
        assert_eq!(v.len(), 3);
        // Each exposure's value is within half a code of the truth: so is their weighted mean.
        let half_code = |x: f64, t: f64| {
            let c = enc(x * t) as f64;
            let lin = |c: f64| Response::Srgb.to_linear((c / 255.0).clamp(0.0, 1.0));
            (lin(c + 0.5) - lin(c - 0.5)) / 2.0 / t
        };
        for (got, want) in v.iter().zip(x) {
            let tol = [1.0, 0.25]
                .iter()
                .filter(|&&t| want * t < 0.99)
                .map(|&t| half_code(want, t))
                .fold(0.0, f64::max);
            assert!((*got as f64 - want).abs() <= tol + 1e-6, "{got} vs {want} (±{tol})");
        }
    }
}
