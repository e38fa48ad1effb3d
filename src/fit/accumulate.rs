//! Streaming accumulation of reflectance traces (paper §4.2: the trace I_{u,v}(t)).
//!
//! Frames arrive in order, each decoded once; nothing holds the W×H×N stack. Per pixel and
//! channel we keep the integrals the estimators need, with the trace taken as piecewise linear
//! between frames and integrated exactly over each window (partial frames at the window edges):
//!
//! * `near` = ∫ J dτ over τ ∈ [−a, a] (diffuse, §6.2);
//! * `m[k]` = ∫ τ^k J dτ over τ ∈ [0, 2] = t_m ± Δ, k = 0, 1, 2 (the moments of eq. 2–4);
//! * a binned trace over τ ∈ [−a, 2) (mean of the frames in each bin, stored as f16) for the
//!   residual map.
//!
//! Integrals are in τ units (dτ = dt_frame / |Δ|). J is in camera linear units here; the fit
//! divides by the calibration scale.
//!
//! Layout and cost (issue 6: the fit at the speed of decoding): the state is structure-of-arrays
//! per image row (each field a contiguous run of the row's pixels, f32), so the per-frame update
//! is a branch-free loop the compiler vectorises. The weight of frame f in the window [lo, hi]
//! (frame units) is ∫ hat(x − f) dx over it = H(hi − f) − H(lo − f), H the hat's integral. A
//! batch of frames is applied row by row (the row's state stays in cache for the whole batch),
//! and chunks of 64 pixels whose windows do not reach a frame are skipped. The bins keep one
//! running f32 sum per pixel for the bin being filled (a pixel's frames visit its bins in order)
//! and store the bin's mean when the next bin starts.

use crate::capture::raw::{Linearizer, RawFrame};
use crate::capture::PixelRect;
use crate::registration::PixelGeometry;
use half::f16;
use rayon::prelude::*;

/// Per-pixel window fields (frame units, f32): t_d, 1/Δ, 1/|Δ|, near window lo/hi, moment
/// window lo/hi.
const WIN: usize = 7;
/// Accumulated fields: near r g b, m0 r g b, m1 r g b, m2 r g b, max sample in any window.
const ACC: usize = 13;
const CHUNK: usize = 64;
/// Most residual bins a pixel can have.
pub const MAX_BINS: usize = 64;

/// Timing of one pixel in one pass, frame units: t_d and Δ = t_d − t_m (see `registration`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Timing {
    pub t_d: f32,
    pub delta: f32,
}

impl Timing {
    pub fn of(g: &PixelGeometry) -> Self {
        Self {
            t_d: g.t_d as f32,
            delta: g.delta() as f32,
        }
    }
    /// τ of frame `f`, computed exactly as the accumulator does.
    #[inline]
    pub fn tau(&self, f: usize) -> f32 {
        (self.t_d - f as f32) * (1.0 / self.delta)
    }
    /// Frame interval (ascending) of the τ interval [τ0, τ1].
    pub fn frames_of(&self, tau0: f64, tau1: f64) -> (f64, f64) {
        let (t, d) = (self.t_d as f64, self.delta as f64);
        let (a, b) = (t - tau0 * d, t - tau1 * d);
        (a.min(b), a.max(b))
    }
}

/// The residual bin of τ (None outside [−a, 2)).
#[inline]
pub fn bin_of(tau: f32, a: f32, bins: usize) -> Option<usize> {
    if tau >= -a && tau < 2.0 {
        Some((((tau + a) * (bins as f32 / (2.0 + a))) as usize).min(bins - 1))
    } else {
        None
    }
}

/// ∫_{−∞}^{z} of the unit hat function (support [−1, 1]), branch-free.
#[inline(always)]
fn hat_cdf(z: f32) -> f32 {
    // Comparisons rather than `clamp`, which also handles NaN (never present here) and does
    // not vectorise as well.
    let z = if z < -1.0 { -1.0 } else { z };
    let z = if z > 1.0 { 1.0 } else { z };
    0.5 + z - 0.5 * z * z.abs()
}

/// ∫_{lo}^{hi} of the linear-interpolation hat function centred on frame `f` (f64 twin of the
/// kernel's weights, for checking them).
#[cfg(test)]
fn hat_weight(f: f64, lo: f64, hi: f64) -> f64 {
    let h = |z: f64| {
        let z = z.clamp(-1.0, 1.0);
        0.5 + z - 0.5 * z * z.abs()
    };
    h(hi - f) - h(lo - f)
}

/// Accumulators of one pass for the pixels of a rectangle of the image.
pub struct PassAccumulator {
    pub rect: PixelRect,
    pub near_half_width: f32,
    pub bin_count: usize,
    pub clip: f32,
    timing: Vec<Option<Timing>>,
    win: Vec<f32>,
    acc: Vec<f32>,
    /// Frame span (first, last) of each chunk of each row, and of each row.
    chunk_span: Vec<(i32, i32)>,
    row_span: Vec<(i32, i32)>,
    /// `bins[p * 3K + 3b + c]`: mean sample of bin b.
    bins: Vec<f16>,
    /// Running sums of the bin being filled, per row: r, g, b and count planes.
    cur: Vec<f32>,
    /// The bin being filled (−1: none yet).
    cur_b: Vec<f32>,
}

/// One pixel's accumulated integrals.
#[derive(Clone, Copy, Debug, Default)]
pub struct PixelSums {
    pub near: [f64; 3],
    pub m: [[f64; 3]; 3],
    pub clipped: bool,
}

impl PassAccumulator {
    /// `timing` holds the rectangle's pixels, row-major (None: the pixel sees no surface).
    pub fn new(
        rect: PixelRect,
        timing: Vec<Option<Timing>>,
        near_half_width: f64,
        bin_count: usize,
        clip: f32,
    ) -> Self {
        let (w, h) = (rect.width as usize, rect.height as usize);
        assert_eq!(timing.len(), w * h);
        let a = near_half_width;
        assert!((1..=MAX_BINS).contains(&bin_count), "1 to {MAX_BINS} residual bins");
        let chunks = w.div_ceil(CHUNK);
        let mut win = vec![0f32; WIN * w * h];
        let mut chunk_span = vec![(i32::MAX, i32::MIN); chunks * h];
        let mut row_span = vec![(i32::MAX, i32::MIN); h];
        win.par_chunks_mut(WIN * w)
            .zip(chunk_span.par_chunks_mut(chunks))
            .zip(row_span.par_iter_mut())
            .enumerate()
            .for_each(|(j, ((row, cspan), rspan))| {
                for i in 0..w {
                    let Some(t) = timing[j * w + i] else { continue };
                    let (nlo, nhi) = t.frames_of(-a, a);
                    let (mlo, mhi) = t.frames_of(0.0, 2.0);
                    let vals = [
                        t.t_d,
                        1.0 / t.delta,
                        1.0 / t.delta.abs(),
                        nlo as f32,
                        nhi as f32,
                        mlo as f32,
                        mhi as f32,
                    ];
                    for (k, v) in vals.into_iter().enumerate() {
                        row[k * w + i] = v;
                    }
                    let lo = (nlo.min(mlo).floor() as i32).saturating_sub(1);
                    let hi = (nhi.max(mhi).ceil() as i32).saturating_add(1);
                    let c = &mut cspan[i / CHUNK];
                    *c = (c.0.min(lo), c.1.max(hi));
                    *rspan = (rspan.0.min(lo), rspan.1.max(hi));
                }
            });
        Self {
            rect,
            near_half_width: a as f32,
            bin_count,
            clip,
            timing,
            win,
            acc: vec![0.0; ACC * w * h],
            chunk_span,
            row_span,
            bins: vec![f16::NAN; w * h * 3 * bin_count],
            cur: vec![0.0; 4 * w * h],
            cur_b: vec![-1.0; w * h],
        }
    }

    fn width(&self) -> usize {
        self.rect.width as usize
    }

    /// Pixels in the rectangle.
    pub fn len(&self) -> usize {
        self.timing.len()
    }
    pub fn is_empty(&self) -> bool {
        self.timing.is_empty()
    }

    /// Adds frames (index, frame), in ascending order, in parallel over rows.
    pub fn add_frames(&mut self, frames: &[(usize, &RawFrame)], lin: &Linearizer) {
        let w = self.width();
        let (x0, y0) = (self.rect.x0 as usize, self.rect.y0 as usize);
        let chunks = w.div_ceil(CHUNK);
        let k = self.bin_count;
        let a = self.near_half_width;
        let (win, chunk_span, row_span) = (&self.win, &self.chunk_span, &self.row_span);
        self.acc
            .par_chunks_mut(ACC * w)
            .zip(self.bins.par_chunks_mut(3 * k * w))
            .zip(self.cur.par_chunks_mut(4 * w))
            .zip(self.cur_b.par_chunks_mut(w))
            .enumerate()
            .for_each(|(j, (((acc, bins), cur), cur_b))| {
                let (rlo, rhi) = row_span[j];
                if frames.iter().all(|&(f, _)| (f as i32) < rlo || (f as i32) > rhi) {
                    return;
                }
                let wr = &win[j * WIN * w..(j + 1) * WIN * w];
                let wf: Vec<&[f32]> = wr.chunks_exact(w).collect();
                let mut af: Vec<&mut [f32]> = acc.chunks_exact_mut(w).collect();
                let mut cf: Vec<&mut [f32]> = cur.chunks_exact_mut(w).collect();
                let mut bins_row = Bins { k, a, values: bins };
                let mut scratch = Scratch {
                    wts: [[0.0; CHUNK]; 4],
                    bin: [0.0; CHUNK],
                    inside: [0.0; CHUNK],
                };
                let spans = &chunk_span[j * chunks..(j + 1) * chunks];
                let active = |c: usize, f: usize| spans[c].0 <= f as i32 && f as i32 <= spans[c].1;
                // This row of every frame of the batch, linearised over the chunks it reaches.
                let mut rgb = vec![0f32; 3 * w * frames.len()];
                let mut used = vec![false; frames.len()];
                for (o, &(f, frame)) in frames.iter().enumerate() {
                    let Some(c_first) = (0..chunks).find(|&c| active(c, f)) else {
                        continue;
                    };
                    let c_last = (0..chunks).rev().find(|&c| active(c, f)).unwrap_or(c_first);
                    let (i_lo, i_hi) = (c_first * CHUNK, ((c_last + 1) * CHUNK).min(w));
                    let plane = &mut rgb[3 * w * o..3 * w * (o + 1)];
                    let (r, rest) = plane.split_at_mut(w);
                    let (g, b) = rest.split_at_mut(w);
                    frame.linear_row(
                        lin,
                        y0 + j,
                        x0 + i_lo,
                        &mut r[i_lo..i_hi],
                        &mut g[i_lo..i_hi],
                        &mut b[i_lo..i_hi],
                    );
                    used[o] = true;
                }
                // Chunk by chunk, every frame in order: the chunk's state stays in L1.
                for c in 0..chunks {
                    let (i0, i1) = (c * CHUNK, ((c + 1) * CHUNK).min(w));
                    for (o, &(f, _)) in frames.iter().enumerate() {
                        if !used[o] || !active(c, f) {
                            continue;
                        }
                        let plane = &rgb[3 * w * o..3 * w * (o + 1)];
                        let (r, rest) = plane.split_at(w);
                        let (g, b) = rest.split_at(w);
                        kernel(
                            &mut scratch,
                            f as f32,
                            &wf,
                            &mut af,
                            &mut cf,
                            cur_b,
                            &mut bins_row,
                            i0,
                            i1,
                            [r, g, b],
                        );
                    }
                }
            });
    }

    /// Stores the bins still being filled and frees the running sums.
    pub fn finish(&mut self) {
        let (w, k) = (self.width(), self.bin_count);
        for p in 0..self.cur_b.len() {
            let (j, i) = (p / w, p % w);
            let row = &mut self.cur[4 * w * j..4 * w * (j + 1)];
            let mut sums = [row[i], row[w + i], row[2 * w + i], row[3 * w + i]];
            flush(&mut self.bins[3 * k * p..3 * k * (p + 1)], &mut sums, self.cur_b[p]);
        }
        self.cur = Vec::new();
        self.cur_b = Vec::new();
        // The window fields only serve the streaming; [`Timing`] stays.
        self.win = Vec::new();
        self.chunk_span = Vec::new();
        self.row_span = Vec::new();
    }

    /// Frees the integrals ([`PassAccumulator::sums`] may not be called afterwards); the timing
    /// and the bins stay.
    pub fn release_sums(&mut self) {
        self.acc = Vec::new();
    }

    /// Timing of rectangle pixel `p` (row-major within the rectangle).
    pub fn timing(&self, p: usize) -> Option<Timing> {
        self.timing[p]
    }

    /// The integrals of rectangle pixel `p`.
    pub fn sums(&self, p: usize) -> PixelSums {
        let w = self.width();
        let (j, i) = (p / w, p % w);
        let row = &self.acc[j * ACC * w..(j + 1) * ACC * w];
        let at = |f: usize| row[f * w + i] as f64;
        PixelSums {
            near: [at(0), at(1), at(2)],
            m: [0, 1, 2].map(|k| [at(3 + 3 * k), at(4 + 3 * k), at(5 + 3 * k)]),
            clipped: row[12 * w + i] >= self.clip,
        }
    }

    /// The mean sample of each bin of rectangle pixel `p` into `out` (None for bins no frame
    /// fell in; `out` holds `bin_count` entries).
    pub fn binned_into(&self, p: usize, out: &mut [Option<[f64; 3]>]) {
        let k = self.bin_count;
        let b = &self.bins[3 * k * p..3 * k * (p + 1)];
        for (q, o) in out[..k].iter_mut().enumerate() {
            let v = [b[3 * q].to_f64(), b[3 * q + 1].to_f64(), b[3 * q + 2].to_f64()];
            *o = (!v.iter().any(|x| x.is_nan())).then_some(v);
        }
    }

    /// [`PassAccumulator::binned_into`] as a vector.
    #[cfg(test)]
    pub fn binned(&self, p: usize) -> Vec<Option<[f64; 3]>> {
        let mut v = vec![None; self.bin_count];
        self.binned_into(p, &mut v);
        v
    }
}

/// Per-chunk working arrays of the kernel (kept across calls: zeroing them each call costs
/// more than the arithmetic).
struct Scratch {
    wts: [[f32; CHUNK]; 4],
    bin: [f32; CHUNK],
    inside: [f32; CHUNK],
}

/// One row's residual bins.
struct Bins<'a> {
    k: usize,
    a: f32,
    values: &'a mut [f16],
}

/// Stores the mean of the running sums (r, g, b, count) into bin `b` (−1: none) and clears
/// them.
#[inline]
fn flush(bins: &mut [f16], sums: &mut [f32; 4], b: f32) {
    if b >= 0.0 && sums[3] > 0.0 {
        for c in 0..3 {
            bins[3 * b as usize + c] = f16::from_f32(sums[c] / sums[3]);
        }
    }
    *sums = [0.0; 4];
}

/// The per-frame update of pixels [i0, i1) (at most one chunk) of one row, with the AVX2
/// instruction set where the processor has it (same arithmetic, twice the lanes).
#[allow(clippy::too_many_arguments, unsafe_code)]
#[inline(never)]
fn kernel(
    scratch: &mut Scratch,
    x: f32,
    w: &[&[f32]],
    a: &mut [&mut [f32]],
    cur: &mut [&mut [f32]],
    cur_b: &mut [f32],
    bins: &mut Bins,
    i0: usize,
    i1: usize,
    rgb: [&[f32]; 3],
) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the processor supports AVX2 (checked just above).
        unsafe { kernel_avx2(scratch, x, w, a, cur, cur_b, bins, i0, i1, rgb) };
        return;
    }
    kernel_body(scratch, x, w, a, cur, cur_b, bins, i0, i1, rgb);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[allow(clippy::too_many_arguments, unsafe_code)]
unsafe fn kernel_avx2(
    scratch: &mut Scratch,
    x: f32,
    w: &[&[f32]],
    a: &mut [&mut [f32]],
    cur: &mut [&mut [f32]],
    cur_b: &mut [f32],
    bins: &mut Bins,
    i0: usize,
    i1: usize,
    rgb: [&[f32]; 3],
) {
    kernel_body(scratch, x, w, a, cur, cur_b, bins, i0, i1, rgb);
}

/// The weights are computed into local arrays first, then each field is one multiply-add loop:
/// both shapes vectorise. The bin of each pixel is computed alongside; a pixel entering a new
/// bin (every ~10 frames) stores the last one's mean.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn kernel_body(
    scratch: &mut Scratch,
    x: f32,
    w: &[&[f32]],
    a: &mut [&mut [f32]],
    cur: &mut [&mut [f32]],
    cur_b: &mut [f32],
    bins: &mut Bins,
    i0: usize,
    i1: usize,
    rgb: [&[f32]; 3],
) {
    let n = i1 - i0;
    debug_assert!(n <= CHUNK);
    let (td, inv, ia) = (&w[0][i0..i0 + n], &w[1][i0..i0 + n], &w[2][i0..i0 + n]);
    let (nlo, nhi) = (&w[3][i0..i0 + n], &w[4][i0..i0 + n]);
    let (mlo, mhi) = (&w[5][i0..i0 + n], &w[6][i0..i0 + n]);
    let (ha, kscale, kmax) = (bins.a, bins.k as f32 / (2.0 + bins.a), (bins.k - 1) as f32);
    let Scratch { wts, bin, inside } = scratch;
    {
        let [wn, ws, w1, w2] = wts;
        let (wn, ws, w1, w2) = (&mut wn[..n], &mut ws[..n], &mut w1[..n], &mut w2[..n]);
        let (bin, inside) = (&mut bin[..n], &mut inside[..n]);
        for i in 0..n {
            wn[i] = (hat_cdf(nhi[i] - x) - hat_cdf(nlo[i] - x)) * ia[i];
            ws[i] = (hat_cdf(mhi[i] - x) - hat_cdf(mlo[i] - x)) * ia[i];
            let tau = (td[i] - x) * inv[i];
            w1[i] = ws[i] * tau;
            w2[i] = w1[i] * tau;
            // As `bin_of`: bin ⌊(τ + a) K / (2 + a)⌋ for τ ∈ [−a, 2), of pixels with a surface.
            let q = ((tau + ha) * kscale).floor();
            bin[i] = if q > kmax { kmax } else { q };
            inside[i] = if tau >= -ha && tau < 2.0 && inv[i] != 0.0 {
                1.0
            } else {
                0.0
            };
        }
    }
    let planes = [&rgb[0][i0..i1], &rgb[1][i0..i1], &rgb[2][i0..i1]];
    for (field, acc) in a.iter_mut().take(12).enumerate() {
        // Every slice cut to length n: no bounds checks, so the loop vectorises.
        let (wt, v) = (&wts[field / 3][..n], &planes[field % 3][..n]);
        let acc = &mut acc[i0..i0 + n];
        for i in 0..n {
            acc[i] += wt[i] * v[i];
        }
    }
    {
        let vmax = &mut a[12][i0..i0 + n];
        let (wn, ws) = (&wts[0][..n], &wts[1][..n]);
        let (pr, pg, pb) = (&planes[0][..n], &planes[1][..n], &planes[2][..n]);
        for i in 0..n {
            let top = pr[i].max(pg[i]).max(pb[i]);
            let seen = if wn[i] + ws[i] > 0.0 { top } else { 0.0 };
            vmax[i] = if seen > vmax[i] { seen } else { vmax[i] };
        }
    }
    // New bins (a pixel every ~10 frames): store the finished one's mean. The test for any
    // change is one vectorised pass; the scalar loop runs only when there is one.
    let k = bins.k;
    let (bin, inside) = (&bin[..n], &inside[..n]);
    let cb = &cur_b[i0..i0 + n];
    let mut changes = 0u32;
    for i in 0..n {
        changes += (inside[i] != 0.0 && bin[i] != cb[i]) as u32;
    }
    if changes == 0 {
        return add_to_bins(cur, i0, n, inside, &planes);
    }
    for i in 0..n {
        let b = bin[i];
        if inside[i] != 0.0 && b != cur_b[i0 + i] {
            let p = i0 + i;
            let mut sums = [cur[0][p], cur[1][p], cur[2][p], cur[3][p]];
            flush(&mut bins.values[3 * k * p..3 * k * (p + 1)], &mut sums, cur_b[p]);
            for c in 0..4 {
                cur[c][p] = 0.0;
            }
            cur_b[p] = b;
        }
    }
    add_to_bins(cur, i0, n, inside, &planes);
}

/// Adds the frame's samples to the running sums of the pixels inside the binned range.
#[inline(always)]
fn add_to_bins(cur: &mut [&mut [f32]], i0: usize, n: usize, inside: &[f32], planes: &[&[f32]; 3]) {
    // Slices of length n, so that the loops carry no bounds checks (and vectorise).
    let inside = &inside[..n];
    for c in 0..3 {
        let (v, s) = (&planes[c][..n], &mut cur[c][i0..i0 + n]);
        for i in 0..n {
            s[i] += inside[i] * v[i];
        }
    }
    let s = &mut cur[3][i0..i0 + n];
    for i in 0..n {
        s[i] += inside[i];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::capture::raw::Samples;
    use crate::capture::Response;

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

    fn constant_frames(w: usize, h: usize, n: usize, rgb: [f32; 3]) -> Vec<RawFrame> {
        (0..n)
            .map(|_| RawFrame {
                width: w,
                height: h,
                samples: Samples::F32((0..w * h).flat_map(|_| rgb).collect()),
                file_bytes: Vec::new(),
            })
            .collect()
    }

    #[test]
    fn moments_of_a_constant_trace_in_any_batching() {
        let (w, h) = (70, 2); // more than one chunk per row
        let rect = PixelRect {
            x0: 0,
            y0: 0,
            width: w as u32,
            height: h as u32,
        };
        let timing: Vec<Option<Timing>> = (0..w * h)
            .map(|p| {
                (p != 3).then_some(Timing {
                    t_d: 100.0 + (p % 7) as f32 * 0.3,
                    delta: if p % 2 == 0 { 40.0 } else { -40.0 },
                })
            })
            .collect();
        let frames = constant_frames(w, h, 200, [1.0, 2.0, 3.0]);
        let lin = Linearizer::new(&Response::Linear);
        let mut results = Vec::new();
        for batch in [1, 7, 200] {
            let mut acc = PassAccumulator::new(rect, timing.clone(), 0.15, 16, 10.0);
            for (s, chunk) in frames.chunks(batch).enumerate() {
                let refs: Vec<(usize, &RawFrame)> = chunk.iter().enumerate().map(|(o, f)| (s * batch + o, f)).collect();
                acc.add_frames(&refs, &lin);
            }
            acc.finish();
            results.push((0..w * h).map(|p| acc.sums(p).m[2][2]).collect::<Vec<_>>());
            let s = acc.sums(5);
            // ∫_0^2 1 dτ = 2, ∫ τ = 2, ∫ τ² = 8/3; near: 0.3.
            assert!(
                (s.m[0][0] - 2.0).abs() < 1e-5 && (s.m[1][1] - 4.0).abs() < 1e-5,
                "{s:?}"
            );
            // τ²·J is integrated as piecewise linear: O(h²) error with h = 1/Δ.
            assert!(
                (s.m[2][2] - 8.0).abs() < 2e-3 && (s.near[0] - 0.3).abs() < 1e-5,
                "{s:?}"
            );
            assert!(!s.clipped);
            let bins = acc.binned(5);
            assert!(
                bins.iter().all(|b| b.is_some_and(|v| (v[1] - 2.0).abs() < 1e-3)),
                "{bins:?}"
            );
            assert_eq!(acc.sums(3).m[0][0], 0.0);
            assert!(acc.binned(3).iter().all(|b| b.is_none()));
        }
        assert_eq!(results[0], results[1], "batching changes nothing");
        assert_eq!(results[0], results[2]);
    }

    #[test]
    fn a_sample_at_the_clip_level_inside_a_window_flags_the_pixel() {
        let rect = PixelRect {
            x0: 0,
            y0: 0,
            width: 2,
            height: 1,
        };
        let t = Timing { t_d: 50.0, delta: 20.0 };
        let mut frames = constant_frames(2, 1, 100, [0.5; 3]);
        // Frame 40 is inside pixel 0's window (τ = 0.5); frame 90 is outside pixel 1's.
        if let Samples::F32(v) = &mut frames[40].samples {
            v[0] = 1.0;
        }
        if let Samples::F32(v) = &mut frames[90].samples {
            v[3] = 1.0;
        }
        let mut acc = PassAccumulator::new(rect, vec![Some(t), Some(t)], 0.15, 8, 1.0);
        let refs: Vec<(usize, &RawFrame)> = frames.iter().enumerate().collect();
        acc.add_frames(&refs, &Linearizer::new(&Response::Linear));
        acc.finish();
        assert!(acc.sums(0).clipped);
        assert!(!acc.sums(1).clipped);
    }
}
