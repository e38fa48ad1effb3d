//! Streaming accumulation of reflectance traces (paper §4.2: the trace I_{u,v}(t)).
//!
//! Frames arrive in order, each decoded once; nothing holds the W×H×N stack. Per pixel and
//! channel we keep the integrals the estimators need, with the trace taken as piecewise linear
//! between frames and integrated exactly over each window (partial frames at the window edges):
//!
//! * `near` = ∫ J dτ over τ ∈ [−a, a] (diffuse, §6.2);
//! * `m[k]` = ∫ τ^k J dτ over τ ∈ [0, 2] = t_m ± Δ, k = 0, 1, 2 (the moments of eq. 2–4);
//! * a binned trace over τ ∈ [−a, 2] (mean of the frames in each bin) for the residual.
//!
//! Integrals are in τ units (dτ = dt_frame / |Δ|). J is in camera linear units here; the fit
//! divides by the calibration scale.

use crate::capture::frames::LinearFrame;
use crate::registration::PixelGeometry;

/// Per-pixel state of one pass.
#[derive(Clone, Debug, Default)]
pub struct PixelAccumulator {
    pub near: [f64; 3],
    pub m: [[f64; 3]; 3],
    /// A sample used by the fit reached the clip level.
    pub clipped: bool,
}

/// The windows of one pixel in frame units.
#[derive(Clone, Copy, Debug)]
pub struct Windows {
    pub t_d: f64,
    pub delta: f64,
    pub near_half_width: f64,
}

impl Windows {
    pub fn from_geometry(g: &PixelGeometry, near_half_width: f64) -> Self {
        Self {
            t_d: g.t_d,
            delta: g.delta(),
            near_half_width,
        }
    }
    pub fn tau(&self, f: f64) -> f64 {
        (self.t_d - f) / self.delta
    }
    /// Frame interval (ascending) of the τ interval [τ0, τ1].
    pub fn frames_of(&self, tau0: f64, tau1: f64) -> (f64, f64) {
        let (a, b) = (self.t_d - tau0 * self.delta, self.t_d - tau1 * self.delta);
        (a.min(b), a.max(b))
    }
    /// First and last frame that contribute to any window.
    pub fn span(&self) -> (f64, f64) {
        let (a, b) = self.frames_of(-self.near_half_width, 2.0);
        (a - 1.0, b + 1.0)
    }
}

/// ∫_{lo}^{hi} of the linear-interpolation hat function centred on integer frame `f`.
#[inline]
pub fn hat_weight(f: f64, lo: f64, hi: f64) -> f64 {
    let mut w = 0.0;
    // Rising half on [f−1, f]: x − (f − 1).
    let (a, b) = (lo.max(f - 1.0), hi.min(f));
    if b > a {
        let (ya, yb) = (a - (f - 1.0), b - (f - 1.0));
        w += 0.5 * (yb * yb - ya * ya);
    }
    // Falling half on [f, f+1]: (f + 1) − x.
    let (a, b) = (lo.max(f), hi.min(f + 1.0));
    if b > a {
        let (ya, yb) = (f + 1.0 - a, f + 1.0 - b);
        w += 0.5 * (ya * ya - yb * yb);
    }
    w
}

/// Adds frame `f` to one pixel's accumulators. `bins`/`counts` are this pixel's K×3 and K slots.
#[inline]
#[allow(clippy::too_many_arguments)]
pub fn add_sample(
    acc: &mut PixelAccumulator,
    bins: &mut [f32],
    counts: &mut [u16],
    win: &Windows,
    f: usize,
    rgb: [f32; 3],
    clip: f32,
) {
    let ff = f as f64;
    let (s0, s1) = win.span();
    if ff < s0 || ff > s1 {
        return;
    }
    let tau = win.tau(ff);
    let inv = 1.0 / win.delta.abs();
    let (n0, n1) = win.frames_of(-win.near_half_width, win.near_half_width);
    let (w0, w1) = win.frames_of(0.0, 2.0);
    let wn = hat_weight(ff, n0, n1) * inv;
    let ws = hat_weight(ff, w0, w1) * inv;
    if (wn > 0.0 || ws > 0.0) && rgb.iter().any(|&v| v >= clip) {
        acc.clipped = true;
    }
    for c in 0..3 {
        let v = rgb[c] as f64;
        acc.near[c] += wn * v;
        acc.m[0][c] += ws * v;
        acc.m[1][c] += ws * tau * v;
        acc.m[2][c] += ws * tau * tau * v;
    }
    let k = counts.len();
    let a = win.near_half_width;
    if tau >= -a && tau < 2.0 {
        let b = (((tau + a) / (2.0 + a)) * k as f64).floor() as usize;
        let b = b.min(k - 1);
        counts[b] += 1;
        for c in 0..3 {
            bins[3 * b + c] += rgb[c];
        }
    }
}

/// Accumulators for a whole image and one pass.
pub struct PassAccumulator {
    pub width: usize,
    pub windows: Vec<Option<Windows>>,
    pub pixels: Vec<PixelAccumulator>,
    /// `bins[p * 3K + 3b + c]`, sums of samples.
    pub bins: Vec<f32>,
    pub counts: Vec<u16>,
    pub bin_count: usize,
    pub clip: f32,
}

impl PassAccumulator {
    pub fn new(width: usize, windows: Vec<Option<Windows>>, bin_count: usize, clip: f32) -> Self {
        let n = windows.len();
        Self {
            width,
            windows,
            pixels: vec![PixelAccumulator::default(); n],
            bins: vec![0.0; n * bin_count * 3],
            counts: vec![0; n * bin_count],
            bin_count,
            clip,
        }
    }

    /// Adds one decoded frame, in parallel over rows.
    pub fn add_frame(&mut self, f: usize, frame: &LinearFrame) {
        use rayon::prelude::*;
        let w = self.width;
        let k = self.bin_count;
        let clip = self.clip;
        let windows = &self.windows;
        self.pixels
            .par_chunks_mut(w)
            .zip(self.bins.par_chunks_mut(w * k * 3))
            .zip(self.counts.par_chunks_mut(w * k))
            .enumerate()
            .for_each(|(j, ((accs, bins), counts))| {
                for i in 0..w {
                    if let Some(win) = &windows[j * w + i] {
                        add_sample(
                            &mut accs[i],
                            &mut bins[i * k * 3..(i + 1) * k * 3],
                            &mut counts[i * k..(i + 1) * k],
                            win,
                            f,
                            frame.pixel(i, j),
                            clip,
                        );
                    }
                }
            });
    }

    /// Bin centres' τ and the mean sample of each bin (None for empty bins) of pixel `p`.
    pub fn binned(&self, p: usize) -> Vec<Option<[f64; 3]>> {
        let k = self.bin_count;
        (0..k)
            .map(|b| {
                let n = self.counts[p * k + b];
                (n > 0).then(|| {
                    let s = &self.bins[p * k * 3 + 3 * b..p * k * 3 + 3 * b + 3];
                    [s[0] as f64 / n as f64, s[1] as f64 / n as f64, s[2] as f64 / n as f64]
                })
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hat_weights_integrate_linear_functions_exactly() {
        // Piecewise-linear J(x) = 2x + 1 sampled on integers, integrated over [2.3, 7.6].
        let (lo, hi) = (2.3, 7.6);
        let q: f64 = (0..12)
            .map(|f| hat_weight(f as f64, lo, hi) * (2.0 * f as f64 + 1.0))
            .sum();
        let exact = (hi * hi + hi) - (lo * lo + lo);
        assert!((q - exact).abs() < 1e-12, "{q} vs {exact}");
        let total: f64 = (0..12).map(|f| hat_weight(f as f64, lo, hi)).sum();
        assert!((total - (hi - lo)).abs() < 1e-12);
    }

    #[test]
    fn moments_of_a_constant_trace() {
        let win = Windows {
            t_d: 100.0,
            delta: 40.0,
            near_half_width: 0.15,
        };
        let mut acc = PixelAccumulator::default();
        let mut bins = vec![0.0; 16 * 3];
        let mut counts = vec![0; 16];
        for f in 0..200 {
            add_sample(&mut acc, &mut bins, &mut counts, &win, f, [1.0, 2.0, 3.0], 10.0);
        }
        // ∫_0^2 1 dτ = 2, ∫ τ = 2, ∫ τ² = 8/3; near: 0.3.
        assert!((acc.m[0][0] - 2.0).abs() < 1e-9 && (acc.m[1][1] - 4.0).abs() < 1e-9);
        // τ²·J is integrated as piecewise linear: O(h²) error with h = 1/Δ.
        assert!((acc.m[2][2] - 8.0).abs() < 1e-3 && (acc.near[0] - 0.3).abs() < 1e-9);
        assert!(!acc.clipped);
        assert!(counts.iter().all(|&c| c > 0));
    }
}
