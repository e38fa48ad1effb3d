//! The light's motion l(t) from the laser line seen in every frame (paper §4.2, "Data
//! Registration").
//!
//! The paper marked the laser line by hand in two frames and interpolated. Here it is found in
//! every frame of a pass, and the gantry's motion is fitted robustly:
//!
//! 1. **Detection.** The laser channel minus the mean of the other two (linear values; the tube's
//!    white light and white highlights cancel, a coloured surface leaves a smooth difference),
//!    less its per-pixel median over the 25 surrounding frames (what does not move: a thin
//!    coloured feature, an edge), is searched per image column for the local maximum most
//!    prominent over the higher of the samples two rows either side (a step edge between two
//!    surfaces has no prominence). A peak counts when it clears 6 robust standard deviations of
//!    the column's first differences and an absolute floor; over the mean of those two samples as
//!    baseline, and divided by the laser channel's static level (its temporal median: the laser's
//!    brightness follows the albedo, which would pull a line lying across an albedo edge), it is
//!    located to sub-pixel accuracy by a parabola through the logarithms of the three samples
//!    around it, as in `fit::laser`. Frames are decoded in batches and only the 25-frame window
//!    of laser differences and levels is held: memory does not grow with the number of frames.
//! 2. **Back-projection and coarse offset.** Each image point is projected onto the light box's
//!    plane y = 0, and its offset s = X·n̂ along the gantry's direction n̂ = (sin β, 0, cos β) is
//!    taken. Points on y = 0 (light box, calibration strips, a flat object) all share the laser
//!    plane's offset; a point raised by y projects away from the camera, its offset off by
//!    y·(d·n̂)/d_y along the camera ray d. The coarse offset is the mode: the mean of a 2 mm
//!    window — the camera-side one among those holding a third of the densest window's points.
//! 3. **Points on y = 0.** The 2 mm window still holds the raised points beside the light box (a
//!    page rising from the strips it rests on), which bias it by tenths of a mm. Each frame's
//!    estimate is narrowed by a mean shift whose window halves down to 3 σ of the points' noise;
//!    σ is measured along time (a column's offsets in three consecutive frames lie on a straight
//!    line up to the noise and a smooth change of height: second difference / √6), so it does not
//!    depend on where the estimate lies. A frame counts with 5 points, and a tenth of the image
//!    width, in its final window.
//! 4. **Motion.** s(t) = s₀ + v·t over those frames: the line through two frames with the most
//!    frames within 1.5 mm (RANSAC over pairs), then iteratively reweighted least squares with
//!    Huber weights (scale from the MAD) on the frames within `gross_mm` (10 mm) of it. The frames
//!    that fit (within `slip_mm` and 6 robust σ) are the reference. Every other frame with
//!    points is compared column by column with the nearest reference frames (up to 3 either
//!    side, within 8 frames): the height field is continuous, so a raised point lies as far off
//!    the line as its neighbours along time, while a slip moves every point. The median
//!    difference decides: beyond `slip_mm` (and 6 robust σ of the reference frames' own) a
//!    gantry slip, reported and kept — unless the frame saw fewer than half the usual number of
//!    points, or lay beyond `gross_mm` (misdetections, dropped); within it, the laser seen only
//!    off y = 0 (on the object, or leaving the view): consistent with the line, not used.
//! 5. **The light.** The tube's axis lies d in front of the laser plane: l(t) = l̂(t) + (d sin β,
//!    h, d cos β). The axis centre keeps the manifest's x (0 if it had none) and the gantry moves
//!    it along +z, so z(t) = (s(t) + d − x sin β) / cos β.
//!
//! Deviation from the paper: automatic detection in every frame and a robust line fit instead of
//! two hand-marked frames. Limitations: the gantry must move at constant speed (a straight line
//! in t; a slip is reported and kept per frame, a lasting change of speed is not modelled); β
//! near ±90° (tube along z) is refused; some of the laser must fall on y = 0 (light box, strips)
//! in the frames that place the line; the laser must cross a pixel in well under 12 frames (the
//! temporal median would otherwise take it for background).

//!
//! 6. **The rig's log as prior.** Where the capture folder holds `lls capture`'s step log
//!    (`capture.log.csv`) covering every frame of the pass, the positions are the log's, checked
//!    against the laser's: slips reported as above and placed by the laser, an origin the laser
//!    contradicts corrected ([`prior`]).
//!
//! Files: [`detect`] (step 1), [`offsets`] (steps 2–3), [`motion`] (step 4), [`prior`] (step
//! 6), [`log`] (a gantry log checked against the result); the steps are put together here.

mod detect;
mod log;
mod motion;
mod offsets;
pub mod prior;

pub use detect::{laser_difference, laser_points, moving_part};
pub use log::{check_log, read_log, LogCheck};
pub use motion::robust_line;
pub use offsets::{frame_laser, offset_mode, plane_samples, Sample};

use crate::capture::{Capture, Pass};
use crate::{LlsError, Result};
use detect::stream_samples;
use motion::classify_frames;
use offsets::{narrow_frames, placed};

/// Settings of `lls calibrate light`.
#[derive(Clone, Debug)]
pub struct LightSettings {
    /// Index of the pass in the manifest.
    pub pass: usize,
    /// Fewest image columns in a frame's mode window for the frame to count (at least a tenth
    /// of the image width is also required).
    pub min_points: usize,
    /// Fewest frames with the laser for a fit.
    pub min_frames: usize,
    /// Smallest residual reported as a gantry slip, mm.
    pub slip_mm: f64,
    /// Residuals beyond this are misdetections rather than slips, mm.
    pub gross_mm: f64,
    /// Half-width of the window whose population defines the per-frame mode, mm.
    pub mode_half_width_mm: f64,
    /// Half-length, in frames, of the per-pixel temporal median removed as the static background.
    pub background_half_frames: usize,
    /// Samples within this many robust σ of the line count as lying on y = 0 (step 3).
    pub band_sigmas: f64,
}

impl Default for LightSettings {
    fn default() -> Self {
        Self {
            pass: 0,
            min_points: 5,
            min_frames: 5,
            slip_mm: 0.5,
            gross_mm: 10.0,
            mode_half_width_mm: 1.0,
            background_half_frames: 12,
            band_sigmas: 3.0,
        }
    }
}

/// The laser in one frame.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameLaser {
    /// Offset s = X·n̂ of the laser plane, mm (None: not found).
    pub offset_mm: Option<f64>,
    /// Image columns with a clear peak, and how many of them agreed with the mode.
    pub columns: usize,
    /// Of those columns, how many agreed with the offset found (the samples it is the mean of).
    pub inliers: usize,
}

/// The fitted light motion of one pass.
#[derive(Clone, Debug)]
pub struct LightMotion {
    /// The pass's name in the manifest.
    pub pass_name: String,
    /// Mounting angle β of the pass about the y axis, radians (§4.2).
    pub beta_rad: f64,
    /// The laser as detected in each frame, in frame order.
    pub frames: Vec<FrameLaser>,
    /// Laser-plane offset s(t) = s₀ + v t, mm and mm per frame.
    pub s0_mm: f64,
    /// The line's slope v, mm per frame.
    pub v_mm: f64,
    /// RMS residual of the inlier frames, mm.
    pub rms_mm: f64,
    /// Frames whose laser offset departs from the line (frame, residual mm).
    pub outliers: Vec<(usize, f64)>,
    /// Frames whose detection lay more than `gross_mm` off the line, or off it with fewer than
    /// half the usual number of points: taken as misdetections (their offset is cleared), not
    /// as slips.
    pub rejected: Vec<usize>,
    /// Frames whose laser samples agreed with the line but too few of them lay on y = 0 to place
    /// it (the line on the raised object only, or leaving the view): not used, not slips.
    pub off_plane: Vec<usize>,
    /// Tube axis centre (x, z) per frame: the line, or the frame's own laser at outliers.
    pub light_xz_mm: Vec<[f64; 2]>,
    /// The fitted line's first centre and step (x, z).
    pub start_mm: [f64; 2],
    /// The tube centre's step per frame (x, z), mm.
    pub step_mm: [f64; 2],
    /// How the rig's logged positions (the prior, [`prior`]) agreed with the laser; None where
    /// the positions are the laser's alone.
    pub prior: Option<prior::PriorCheck>,
}

impl LightMotion {
    /// Frames in which the laser was found (`offset_mm` is `Some`).
    pub fn found_frames(&self) -> usize {
        self.frames.iter().filter(|f| f.offset_mm.is_some()).count()
    }

    /// A short human summary.
    pub fn summary(&self) -> String {
        let mut s = format!(
            "Pass `{}` (β = {:.1}°): laser found in {} of {} frames.\n\
             Laser plane s(t) = {:.3} mm + {:.4} mm × t; fit RMS {:.3} mm.\n\
             Tube centre: start ({:.3}, {:.3}) mm, step ({:.4}, {:.4}) mm per frame.",
            self.pass_name,
            self.beta_rad.to_degrees(),
            self.found_frames(),
            self.frames.len(),
            self.s0_mm,
            self.v_mm,
            self.rms_mm,
            self.start_mm[0],
            self.start_mm[1],
            self.step_mm[0],
            self.step_mm[1],
        );
        if !self.rejected.is_empty() {
            s += &format!(
                "\n{} frames' detections lay off the line with too few points, or far off it, and were ignored (first: frame {}).",
                self.rejected.len(),
                self.rejected[0]
            );
        }
        if !self.off_plane.is_empty() {
            s += &format!(
                "\n{} frames saw the laser only off the light box (on the object, or leaving the view): consistent \
                 with the line, not used (first: frame {}).",
                self.off_plane.len(),
                self.off_plane[0]
            );
        }
        if let Some(p) = &self.prior {
            s += &format!(
                "\nPositions from the rig's log, checked against the laser in {} frames: log − laser median {:+.3} mm, RMS {:.3} mm; {}.",
                p.frames,
                p.median_mm,
                p.rms_mm,
                if p.shift_mm == 0.0 {
                    "the log's origin stands".to_string()
                } else {
                    format!("the log's origin corrected by {:+.3} mm (give `lls capture init` the rig's --origin-mm)", -p.shift_mm)
                }
            );
            for &(k, r) in &p.misdetections {
                s += &format!(
                    "\nlaser misdetected at frame {k}: {r:+.1} mm off the log in that frame alone (the frames beside it agree); the log's position kept"
                );
            }
        }
        for &(k, r) in &self.outliers {
            s += &format!("\ngantry slip at frame {k}: {r:+.1} mm");
        }
        s
    }
}

/// Finds the laser in every frame of the pass and fits the light's motion (steps 1–5 of the
/// module doc, one function each), then takes the rig's logged positions as the prior where
/// the capture has them (step 6).
pub fn calibrate_light(capture: &Capture, s: &LightSettings, progress: &(dyn Fn(u64) + Sync)) -> Result<LightMotion> {
    let motion = laser_motion(capture, s, progress)?;
    let pass = light_pass(capture, s)?;
    Ok(match prior::logged_z(capture, pass)? {
        Some(z) if z.len() == motion.frames.len() => prior::apply_prior(motion, &z, capture.rig.laser_offset_mm, s),
        _ => motion,
    })
}

/// Steps 1–5: the light's motion from the laser alone.
fn laser_motion(capture: &Capture, s: &LightSettings, progress: &(dyn Fn(u64) + Sync)) -> Result<LightMotion> {
    let pass = light_pass(capture, s)?;
    let samples = stream_samples(capture, pass, s, progress)?;
    let n = samples.len();
    let min_points = s.min_points.max(capture.camera.width() / 10);
    let min_frames = s.min_frames.max(3);
    let coarse: Vec<FrameLaser> = samples.iter().map(|p| frame_laser(p, min_points, s)).collect();
    let (t, y) = placed(&coarse);
    if t.len() < min_frames {
        let first = pass.frames.first().cloned().unwrap_or_default();
        return Err(LlsError::Frame {
            file: first,
            pass: pass.name.clone(),
            frame: 0,
            problem: format!(
                "the laser was found in only {} of {} frames (at least {min_frames} needed): is the laser on, in \
                 view and in the manifest's laser channel?",
                t.len(),
                n,
            ),
        });
    }
    let (mut s0, mut v, _, used) = robust_line(&t, &y, 1.5, s.gross_mm);
    let mut reference = vec![false; n];
    for (&tk, &u) in t.iter().zip(&used) {
        reference[tk as usize] = u;
    }
    let mut frames = narrow_frames(&samples, coarse, s, min_points);
    let (t, y) = placed(&frames);
    if t.len() >= min_frames {
        let fit = robust_line(&t, &y, 1.5, s.gross_mm);
        (s0, v) = (fit.0, fit.1);
        let limit = s.slip_mm.max(6.0 * fit.2);
        reference = vec![false; n];
        for (&tk, (&yk, &u)) in t.iter().zip(y.iter().zip(&fit.3)) {
            reference[tk as usize] = u && (yk - s0 - v * tk).abs() <= limit;
        }
    }
    let line = |k: usize| s0 + v * k as f64;
    let verdicts = classify_frames(
        &samples,
        &mut frames,
        &reference,
        &line,
        capture.camera.width(),
        min_points,
        s,
    );

    // Step 5: the tube's axis d in front of the laser plane, its centre at the manifest's x.
    let beta = pass.beta_rad;
    let x = pass.light_xz_mm.first().map_or(0.0, |c| c[0]);
    let d = capture.rig.laser_offset_mm;
    let z_of = |s_laser: f64| (s_laser + d - x * beta.sin()) / beta.cos();
    let light_xz_mm = frames
        .iter()
        .enumerate()
        .map(|(k, f)| {
            let own = verdicts.outliers.iter().any(|o| o.0 == k);
            [x, z_of(if own { f.offset_mm.unwrap_or(line(k)) } else { line(k) })]
        })
        .collect();
    Ok(LightMotion {
        pass_name: pass.name.clone(),
        beta_rad: beta,
        frames,
        s0_mm: s0,
        v_mm: v,
        rms_mm: verdicts.rms_mm,
        outliers: verdicts.outliers,
        rejected: verdicts.rejected,
        off_plane: verdicts.off_plane,
        light_xz_mm,
        start_mm: [x, z_of(s0)],
        step_mm: [0.0, v / beta.cos()],
        prior: None,
    })
}

/// The pass `s.pass` of the capture, refused where the tube lies too near z.
fn light_pass<'a>(capture: &'a Capture, s: &LightSettings) -> Result<&'a Pass> {
    let file = capture.root.join(crate::capture::MANIFEST_NAME);
    let pass = capture.passes.get(s.pass).ok_or_else(|| {
        LlsError::setting(
            "pass",
            format!(
                "the manifest has {} passes, asked for pass {}",
                capture.passes.len(),
                s.pass
            ),
        )
    })?;
    if pass.beta_rad.cos().abs() < 0.2 {
        return Err(LlsError::manifest(
            &file,
            format!("pass[{}].beta_deg", s.pass),
            "the gantry moves along z: a tube mounted within 11.5° of z cannot be located from the laser",
        ));
    }
    Ok(pass)
}

#[cfg(test)]
mod tests {
    use super::detect::column_peak;
    use super::*;

    #[test]
    fn gaussian_column_peak_is_sub_pixel() {
        let centre = 21.3;
        let col: Vec<f64> = (0..60)
            .map(|j| 0.1 + 0.001 * j as f64 + 0.4 * (-0.5 * ((j as f64 - centre) / 0.6f64).powi(2)).exp())
            .collect();
        let v = column_peak(&col, &|_| 1.0).unwrap();
        assert!((v - centre).abs() < 0.03, "{v}");
        let flat: Vec<f64> = (0..60).map(|j| 0.1 + 0.001 * j as f64).collect();
        assert!(column_peak(&flat, &|_| 1.0).is_none());
        // A line across an albedo edge (half as bright above row 21): the static level corrects it.
        let albedo = |j: usize| if j < 21 { 0.5 } else { 1.0 };
        let col: Vec<f64> = (0..60)
            .map(|j| albedo(j) * 0.4 * (-0.5 * ((j as f64 - centre) / 0.7f64).powi(2)).exp())
            .collect();
        let raw = column_peak(&col, &|_| 1.0).unwrap();
        let v = column_peak(&col, &albedo).unwrap();
        assert!((v - centre).abs() < 0.03 && (raw - centre).abs() > 0.05, "{v} {raw}");
    }

    #[test]
    fn mode_ignores_raised_points() {
        let mut o: Vec<f64> = (0..20).map(|k| 5.0 + 0.01 * k as f64).collect();
        o.extend((0..15).map(|k| 8.0 + 0.7 * k as f64));
        let (m, n) = offset_mode(&o, 1.0, 0.0).unwrap();
        assert_eq!(offset_mode(&o, 1.0, -1.0).unwrap(), (m, n));
        assert!((m - 5.095).abs() < 1e-9 && n == 20, "{m} {n}");
    }

    #[test]
    fn huber_line_survives_a_slip() {
        let t: Vec<f64> = (0..50).map(|k| k as f64).collect();
        let mut y: Vec<f64> = t.iter().map(|t| -30.0 + 0.98 * t).collect();
        y[20] += 2.0;
        y[21] += 2.0;
        y[40] -= 30.0;
        let (a, b, _, used) = robust_line(&t, &y, 1.5, 10.0);
        assert!(!used[40] && used[20]);
        assert!((a + 30.0).abs() < 1e-3 && (b - 0.98).abs() < 1e-4, "{a} {b}");
    }
}
