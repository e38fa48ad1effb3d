//! Streaming accumulation of reflectance traces (paper §4.2: the trace I_{u,v}(t)).
//!
//! Frames arrive in order, each decoded once; nothing holds the W×H×N stack. Per pixel and
//! channel we keep the integrals the estimators need, with the trace taken as piecewise linear
//! between frames and integrated exactly over each window (partial frames at the window edges):
//!
//! * `near` = ∫ J dτ over τ ∈ [−a, a] (diffuse, §6.2);
//! * `m[k]` = ∫ τ^k J dτ over τ ∈ [0, 2] = t_m ± Δ, k = 0, 1, 2 (the moments of eq. 2–4);
//! * the mean of J over each of K equal bins of τ ∈ [−a, 2] (stored as f16), for the residual
//!   map: the same exact integrals over fixed bins, so the model's bin means are a property of
//!   the tables alone (see [`crate::tables::BinLobes`]).
//!
//! Integrals are in τ units (dτ = dt_frame / |Δ|). J is in camera linear units here; the fit
//! divides by the calibration scale.
//!
//! Weights. Frame f stands for the hat function hat(x − f) (support [f − 1, f + 1]) of the
//! piecewise-linear trace, so its weight in a window [lo, hi] (frame units) is
//! H(hi − f) − H(lo − f), H the hat's integral: interior frames weigh 1, the frames at the ends
//! a part. A window of τ maps to frames through x = t_d − τ Δ, so with z = t_d − f the near
//! window's weight is (H(z + aΔ) − H(z − aΔ)) / Δ and the moments' (H(z) − H(z − 2Δ)) / Δ (the
//! sign of Δ takes care of the order). For the bins, q = (τ + a) K / (2 + a), mirrored to K − q
//! when Δ > 0 so that q grows with the frame: frame f's hat then falls in bins ⌊q_f − s⌋ and the
//! next (s = its half-width in bins, ≤ ½ when a bin spans ≥ 2 frames), split at their edge by H.
//! Each pixel keeps running sums for those two bins and stores the lower one's mean when its
//! frames have passed it. Pixels whose bins span fewer than 2 frames get no bins.
//!
//! Layout and cost (issue 6: the fit at the speed of decoding). The state is blocked: each image
//! row is cut into blocks of 64 pixels, and each block holds its fields one after another
//! (field-major, 64 lanes each), so one block's state is a contiguous 5–6 KB that stays in L1
//! while a batch of frames passes over it, and no two fields alias in the cache (a row-wide
//! field layout put them 12 KB apart, the same L1 sets). The update is branch-free and compiled
//! for AVX-512 or AVX2 where the processor has them: the window integrals of up to 8 frames are
//! summed in registers, 16 lanes at a time, before the block's fields are written once; the bins
//! go frame by frame, and lanes that leave the same bin in the same frame store it as one vector
//! row. Blocks whose windows do not reach a frame are skipped. The running fields (timing,
//! the two bins' sums, the largest sample) serve only while streaming: after
//! [`PassAccumulator::finish`] a pixel keeps three status bits, and the buffer goes back to the
//! caller so that the next pass reuses it instead of faulting in fresh pages.

use crate::capture::raw::{Linearizer, RawFrame};
use crate::capture::PixelRect;
use crate::filled::{filled, filled_reusing};
use crate::registration::PixelGeometry;
use half::f16;
use rayon::prelude::*;

/// Pixels per block (one bit each in the kernel's mask of lanes that change bins).
const L: usize = 64;
const _: () = assert!(L == 64);
/// Frames handed to the kernel at once: their window integrals are summed in registers.
const G: usize = 8;
/// Lanes the kernel's window integrals work on at a time (one AVX-512 vector).
const V: usize = 16;
/// Kept fields: near r g b, m0 r g b, m1 r g b, m2 r g b.
const KEEP: usize = 12;
/// Running fields: t_d, 1/Δ (0: no surface), Δ, the current bin's r g b, the next bin's r g b,
/// the current bin, the largest sample in any window.
const RUN: usize = 11;
const F_CUR: usize = 3;
const F_NXT: usize = 6;
const F_BIN: usize = 9;
const F_MAX: usize = 10;
/// Most residual bins a pixel can have.
const MAX_BINS: usize = 64;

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
    /// τ of frame `f`.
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

/// The τ interval of residual bin `b` of `bins` over [−a, 2].
pub fn bin_taus(b: usize, a: f64, bins: usize) -> (f64, f64) {
    let w = (2.0 + a) / bins as f64;
    (-a + b as f64 * w, -a + (b + 1) as f64 * w)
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
    frame_count: usize,
    /// Blocks per row.
    blocks: usize,
    /// Kept fields, `[((row · blocks + block) · KEEP + field) · L + lane]`.
    keep: Vec<f32>,
    /// Running fields, the same way with RUN fields (empty after `finish`).
    run: Vec<f32>,
    /// Frame span (first, last) of each block of each row, and of each row.
    block_span: Vec<(i32, i32)>,
    row_span: Vec<(i32, i32)>,
    /// Mean sample of bin b, channel c, blocked like the fields:
    /// `[((row · blocks + block) · 3K + 3b + c) · L + lane]` (NaN: not covered by the pass). A
    /// block's lanes store a bin at about the same frame, into the same few cache lines.
    bins: Vec<f16>,
    /// Per pixel after `finish`: [`PixelStatus`] bits.
    status: Vec<u8>,
}

/// What a pass saw of one pixel (known once its frames have gone by).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PixelStatus {
    /// The pixel sees a surface (it has a timing).
    pub surface: bool,
    /// Its window τ ∈ [−a, 2] reaches beyond the pass's frames.
    pub outside_pass: bool,
    /// A sample inside a window reached the clip level.
    pub clipped: bool,
}

const ST_SURFACE: u8 = 1;
const ST_OUTSIDE: u8 = 2;
const ST_CLIPPED: u8 = 4;

/// One pixel's accumulated integrals.
#[derive(Clone, Copy, Debug, Default)]
pub struct PixelSums {
    pub near: [f64; 3],
    pub m: [[f64; 3]; 3],
}

/// One block's state as the per-frame kernel sees it: kept and running fields, the bins, and
/// how many of its lanes are pixels.
struct Block<'a> {
    kb: &'a mut [f32; KEEP * L],
    rb: &'a mut [f32; RUN * L],
    bins: &'a mut [f16],
    n: usize,
}

/// The frames of a batch and where one block lies in them.
struct BlockRow<'a> {
    frames: &'a [(usize, &'a RawFrame)],
    lin: &'a Linearizer,
    /// Image row and first column of the block.
    y: usize,
    x0: usize,
    /// The block's frame span: frames outside it touch none of its windows.
    span: (i32, i32),
}

/// Constants of the per-frame kernel.
#[derive(Clone, Copy)]
struct Consts {
    /// a, the near window's half-width.
    a: f32,
    /// K / (2 + a): bins per unit τ (and 1 / a bin's width).
    ks: f32,
    /// (2 + a) / K.
    iks: f32,
    /// K.
    kk: f32,
}

impl PassAccumulator {
    /// Accumulators for the pixels of `rect` (`timing_of(p)` for rectangle pixel p, row-major;
    /// None: the pixel sees no surface) over a pass of `frame_count` frames. `spare` is a buffer
    /// to reuse (from an earlier pass's [`PassAccumulator::finish`]), or empty.
    pub fn new(
        rect: PixelRect,
        timing_of: &(dyn Fn(usize) -> Option<Timing> + Sync),
        near_half_width: f64,
        bin_count: usize,
        clip: f32,
        frame_count: usize,
        spare: Vec<f32>,
    ) -> Self {
        let (w, h) = (rect.width as usize, rect.height as usize);
        let a = near_half_width;
        assert!((1..=MAX_BINS).contains(&bin_count), "1 to {MAX_BINS} residual bins");
        let blocks = w.div_ceil(L);
        // Bins narrower than 2 frames would need a frame's weight spread over more than two.
        let min_delta = 2.0 * bin_count as f32 / (2.0 + a as f32);
        let t = std::time::Instant::now();
        let mut run = filled_reusing(RUN * L * blocks * h, 0.0f32, spare);
        super::trace::trace_time("set-up: running fields allocated", &t);
        let mut block_span = vec![(i32::MAX, i32::MIN); blocks * h];
        let mut row_span = vec![(i32::MAX, i32::MIN); h];
        run.par_chunks_mut(RUN * L * blocks)
            .zip(block_span.par_chunks_mut(blocks))
            .zip(row_span.par_iter_mut())
            .enumerate()
            .for_each(|(j, ((row, bspan), rspan))| {
                for (c, blk) in row.chunks_exact_mut(RUN * L).enumerate() {
                    blk[F_BIN * L..(F_BIN + 1) * L].fill(f32::INFINITY);
                    for l in 0..L.min(w - c * L) {
                        let Some(Timing { t_d, delta }) = timing_of(j * w + c * L + l) else {
                            continue;
                        };
                        blk[l] = t_d;
                        blk[L + l] = 1.0 / delta;
                        blk[2 * L + l] = delta;
                        if delta.abs() >= min_delta {
                            blk[F_BIN * L + l] = -1.0;
                        }
                        let (lo, hi) = Timing { t_d, delta }.frames_of(-a, 2.0);
                        let lo = (lo.floor() as i32).saturating_sub(1);
                        let hi = (hi.ceil() as i32).saturating_add(1);
                        let s = &mut bspan[c];
                        *s = (s.0.min(lo), s.1.max(hi));
                        *rspan = (rspan.0.min(lo), rspan.1.max(hi));
                    }
                }
            });
        super::trace::trace_time("set-up: timing of every pixel", &t);
        let keep = filled(KEEP * L * blocks * h, 0.0);
        let bins = filled(blocks * h * 3 * bin_count * L, f16::NAN);
        super::trace::trace_time("set-up: integrals and bins allocated", &t);
        Self {
            rect,
            near_half_width: a as f32,
            bin_count,
            clip,
            frame_count,
            blocks,
            keep,
            run,
            block_span,
            row_span,
            bins,
            status: Vec::new(),
        }
    }

    fn width(&self) -> usize {
        self.rect.width as usize
    }

    /// How many image rows, from the top, each of the pass's frames must hold for the windows
    /// (before [`PassAccumulator::finish`]): one past the last row of the rectangle with a
    /// window that frame touches, 0 where it touches none. The kernel reads no other row of a
    /// frame, so a frame need be decoded only that far, and a frame of 0 rows not at all. A
    /// sweep that starts before the first window and goes on after the last (a margin a real
    /// capture also has) has frames no pixel needs.
    pub fn rows_needed(&self) -> Vec<usize> {
        let n = self.frame_count;
        let mut rows = vec![0; n];
        // Rows in order, so each frame is left with its last row.
        for (j, &(lo, hi)) in self.row_span.iter().enumerate() {
            let end = self.rect.y0 as usize + j + 1;
            for f in lo.max(0)..=hi.min(n as i32 - 1) {
                rows[f as usize] = end;
            }
        }
        rows
    }

    fn consts(&self) -> Consts {
        let a = self.near_half_width;
        let k = self.bin_count as f32;
        Consts {
            a,
            ks: k / (2.0 + a),
            iks: (2.0 + a) / k,
            kk: k,
        }
    }

    /// Adds frames (index, frame), in ascending order, in parallel over rows.
    pub fn add_frames(&mut self, frames: &[(usize, &RawFrame)], lin: &Linearizer) {
        let w = self.width();
        let (x0, y0) = (self.rect.x0 as usize, self.rect.y0 as usize);
        let (blocks, k, consts) = (self.blocks, self.bin_count, self.consts());
        let (block_span, row_span) = (&self.block_span, &self.row_span);
        let reaches = |(lo, hi): (i32, i32)| frames.iter().any(|&(f, _)| lo <= f as i32 && f as i32 <= hi);
        self.keep
            .par_chunks_mut(KEEP * L * blocks)
            .zip(self.run.par_chunks_mut(RUN * L * blocks))
            .zip(self.bins.par_chunks_mut(3 * k * L * blocks))
            .enumerate()
            .for_each(|(j, ((keep, run), bins))| {
                if !reaches(row_span[j]) {
                    return;
                }
                for c in 0..blocks {
                    let (lo, hi) = block_span[j * blocks + c];
                    if !reaches((lo, hi)) {
                        continue;
                    }
                    let (i0, n) = (c * L, L.min(w - c * L));
                    let mut blk = Block {
                        kb: (&mut keep[c * KEEP * L..(c + 1) * KEEP * L]).try_into().unwrap(),
                        rb: (&mut run[c * RUN * L..(c + 1) * RUN * L]).try_into().unwrap(),
                        bins: &mut bins[3 * k * L * c..3 * k * L * (c + 1)],
                        n,
                    };
                    let row = BlockRow {
                        frames,
                        lin,
                        y: y0 + j,
                        x0: x0 + i0,
                        span: (lo, hi),
                    };
                    kernel(&row, &mut blk, &consts);
                }
            });
    }

    /// Stores the bins still being filled, marks the bins the pass does not cover, sets each
    /// pixel's [`PixelStatus`] and returns the running fields' buffer (for
    /// the next pass's [`PassAccumulator::new`]).
    pub fn finish(&mut self) -> Vec<f32> {
        let (w, h, k, blocks, n) = (
            self.width(),
            self.rect.height as usize,
            self.bin_count,
            self.blocks,
            self.frame_count,
        );
        let (consts, a, clip, last) = (self.consts(), self.near_half_width as f64, self.clip, (n as f64) - 1.0);
        let mut status = vec![0u8; w * h];
        // One walk over the pixels, row by row: the bins still being filled, the bins the pass
        // does not cover, the status.
        self.bins
            .par_chunks_mut(3 * k * L * blocks)
            .zip(self.run.par_chunks(RUN * L * blocks))
            .zip(status.par_chunks_mut(w))
            .for_each(|((bins, run), status)| {
                for (i, st) in status.iter_mut().enumerate() {
                    let rb = &run[(i / L) * RUN * L..(i / L + 1) * RUN * L];
                    let l = i % L;
                    if rb[L + l] == 0.0 {
                        continue; // no surface: status 0, bins NaN
                    }
                    let t = Timing {
                        t_d: rb[l],
                        delta: rb[2 * L + l],
                    };
                    let (lo, hi) = t.frames_of(-a, 2.0);
                    *st = ST_SURFACE
                        | if lo < 0.0 || hi > last { ST_OUTSIDE } else { 0 }
                        | if rb[F_MAX * L + l] >= clip { ST_CLIPPED } else { 0 };
                    let cb = rb[F_BIN * L + l];
                    if !cb.is_finite() {
                        continue; // bins narrower than 2 frames: none
                    }
                    let pb = &mut bins[3 * k * L * (i / L)..3 * k * L * (i / L + 1)];
                    let backwards = rb[L + l] >= 0.0;
                    for (q, field) in [(cb, F_CUR), (cb + 1.0, F_NXT)] {
                        if q >= 0.0 && q < consts.kk {
                            let sums = [0, 1, 2].map(|ch| rb[(field + ch) * L + l]);
                            store_bin(pb, l, q as usize, backwards, k, sums, consts.ks);
                        }
                    }
                    for b in 0..k {
                        let (t0, t1) = bin_taus(b, a, k);
                        let (lo, hi) = t.frames_of(t0, t1);
                        if lo < 0.0 || hi > last {
                            for c in 0..3 {
                                pb[(3 * b + c) * L + l] = f16::NAN;
                            }
                        }
                    }
                }
            });
        self.status = status;
        self.block_span = Vec::new();
        self.row_span = Vec::new();
        std::mem::take(&mut self.run)
    }

    /// What the pass saw of rectangle pixel `p` (after [`PassAccumulator::finish`]).
    pub fn status(&self, p: usize) -> PixelStatus {
        let s = self.status[p];
        PixelStatus {
            surface: s & ST_SURFACE != 0,
            outside_pass: s & ST_OUTSIDE != 0,
            clipped: s & ST_CLIPPED != 0,
        }
    }

    /// The integrals of rectangle pixel `p` (after [`PassAccumulator::finish`]).
    pub fn sums(&self, p: usize) -> PixelSums {
        let w = self.width();
        let (j, i) = (p / w, p % w);
        let blk = &self.keep[(j * self.blocks + i / L) * KEEP * L..][..KEEP * L];
        let at = |f: usize| blk[f * L + i % L] as f64;
        PixelSums {
            near: [at(0), at(1), at(2)],
            m: [0, 1, 2].map(|k| [at(3 + 3 * k), at(4 + 3 * k), at(5 + 3 * k)]),
        }
    }

    /// The mean sample of each bin of rectangle pixel `p` into `out` (3 per bin, r, g, b, for
    /// `bin_count` bins), and which bins hold one: bit q of the mask is set when bin q does
    /// (clear for bins the pass does not cover, and for all bins of a pixel whose bins span
    /// fewer than 2 frames).
    pub fn bin_means_into(&self, p: usize, out: &mut [f32]) -> u64 {
        let (k, w) = (self.bin_count, self.width());
        let (j, i) = (p / w, p % w);
        let b = &self.bins[(j * self.blocks + i / L) * 3 * k * L..][..3 * k * L];
        let (out, l) = (&mut out[..3 * k], i % L);
        // A pixel's bins lie a block's width apart: read them first, then convert them together
        // (a vectorised loop).
        let mut h = [0u16; 3 * MAX_BINS];
        for (q, h) in h[..3 * k].iter_mut().enumerate() {
            *h = b[q * L + l].to_bits();
        }
        for (o, &h) in out.iter_mut().zip(&h[..3 * k]) {
            *o = f16_value(h);
        }
        let mut covered = 0u64;
        for (q, m) in out.chunks_exact(3).enumerate() {
            covered |= (!(m[0].is_nan() | m[1].is_nan() | m[2].is_nan()) as u64) << q;
        }
        covered
    }

    /// [`PassAccumulator::bin_means_into`] as one entry per bin (None where the mask is clear).
    #[cfg(test)]
    pub fn binned(&self, p: usize) -> Vec<Option<[f64; 3]>> {
        let mut v = vec![0.0; 3 * self.bin_count];
        let covered = self.bin_means_into(p, &mut v);
        (0..self.bin_count)
            .map(|q| ((covered >> q) & 1 == 1).then(|| [0, 1, 2].map(|c| v[3 * q + c] as f64)))
            .collect()
    }
}

/// Lanes `v + i` for the set bits i of `m` leave their current bin: its mean is stored and the
/// next bin's sums become the current ones. The common case — every such lane leaves the same
/// bin by one step, in the same direction — is done for the V lanes at once (a converted,
/// selected row of each channel); the others lane by lane.
#[inline(always)]
fn move_on(v: usize, m: u64, b0s: &[f32; L], rb: &mut [f32; RUN * L], bins: &mut [f16], k: &Consts) {
    let kn = k.kk as usize;
    let lanes = || (0..V).filter(move |i| (m >> i) & 1 == 1);
    let first = m.trailing_zeros() as usize + v;
    let (q, backwards) = (rb[F_BIN * L + first], rb[L + first] >= 0.0);
    // Which lanes leave bin q by one step in the same direction, as a bit mask (branch-free,
    // so that it is a few vector compares).
    let mut alike = 0u64;
    for i in 0..V {
        let l = v + i;
        let same = rb[F_BIN * L + l] == q && b0s[l] <= q + 1.0 && (rb[L + l] >= 0.0) == backwards;
        alike |= (same as u64) << i;
    }
    if alike & m != m {
        for i in lanes() {
            let l = v + i;
            while rb[F_BIN * L + l] < b0s[l] {
                let q = rb[F_BIN * L + l];
                if q >= 0.0 {
                    let sums = [0, 1, 2].map(|c| rb[(F_CUR + c) * L + l]);
                    store_bin(bins, l, q as usize, rb[L + l] >= 0.0, kn, sums, k.ks);
                }
                for c in 0..3 {
                    rb[(F_CUR + c) * L + l] = rb[(F_NXT + c) * L + l];
                    rb[(F_NXT + c) * L + l] = 0.0;
                }
                rb[F_BIN * L + l] = q + 1.0;
            }
        }
        return;
    }
    let sel = |i: usize| (m >> i) & 1 == 1;
    if q >= 0.0 {
        let b = stored_bin(q as usize, backwards, kn);
        // The moving lanes as a mask of all-ones halves, to blend with bit operations.
        let keep: [u16; V] = std::array::from_fn(|i| ((m >> i) & 1) as u16 * 0xffff);
        for c in 0..3 {
            let row = &mut bins[(3 * b + c) * L + v..(3 * b + c) * L + v + V];
            for (i, o) in row.iter_mut().enumerate() {
                let h = f16_bits(rb[(F_CUR + c) * L + v + i] * k.ks);
                *o = f16::from_bits((h & keep[i]) | (o.to_bits() & !keep[i]));
            }
        }
    }
    for i in 0..V {
        let l = v + i;
        let mv = sel(i);
        for c in 0..3 {
            let (cur, nxt) = (rb[(F_CUR + c) * L + l], rb[(F_NXT + c) * L + l]);
            rb[(F_CUR + c) * L + l] = if mv { nxt } else { cur };
            rb[(F_NXT + c) * L + l] = if mv { 0.0 } else { nxt };
        }
        let bin = rb[F_BIN * L + l];
        rb[F_BIN * L + l] = if mv { bin + 1.0 } else { bin };
    }
}

/// The bits of the half-precision float nearest `x` (ties to even), for finite `x`: the same
/// as `half::f16::from_f32`, but plain integer and float arithmetic with selects, so that the
/// compiler converts a vector of lanes at once (the `half` crate converts four at a time
/// through a call that checks for F16C first). Written by hand: no crate has a vectorisable
/// conversion. Method: F. Giesen, "float_to_half_fast3_rtne" (public domain).
#[inline(always)]
fn f16_bits(x: f32) -> u16 {
    const F16_MAX: u32 = (127 + 16) << 23; // 65536.0: rounds to infinity from here on
    const MIN_NORMAL: u32 = 113 << 23; // 2^-14, the smallest normal half
    const DENORM_MAGIC: u32 = ((127 - 15) + (23 - 10) + 1) << 23; // 0.5
    let u = x.to_bits();
    let sign = (u >> 16) & 0x8000;
    let a = u & 0x7fff_ffff;
    // Subnormal halves (and zero): adding 0.5 puts the 10 mantissa bits at the bottom, rounded
    // to nearest even by the addition itself.
    let sub = (f32::from_bits(a) + f32::from_bits(DENORM_MAGIC))
        .to_bits()
        .wrapping_sub(DENORM_MAGIC);
    // Normal halves: rebias the exponent and round the 13 dropped bits to nearest even.
    let odd = (a >> 13) & 1;
    let norm = a
        .wrapping_add(((15u32.wrapping_sub(127)) << 23).wrapping_add(0xfff))
        .wrapping_add(odd)
        >> 13;
    let o = if a >= F16_MAX {
        0x7c00
    } else if a < MIN_NORMAL {
        sub
    } else {
        norm
    };
    (o | sign) as u16
}

/// The value of half-precision bits `h`, exactly (as `half::f16::to_f32`, inlined plain
/// arithmetic instead of a call; by hand, as [`f16_bits`]). Method: F. Giesen,
/// "half_to_float" (public domain).
#[inline(always)]
fn f16_value(h: u16) -> f32 {
    const SHIFTED_EXP: u32 = 0x7c00 << 13;
    let h = h as u32;
    let magnitude = (h & 0x7fff) << 13;
    let exp = magnitude & SHIFTED_EXP;
    let o = magnitude + ((127 - 15) << 23);
    // All three candidates, then a selection (no branches: a loop of these is vectorised).
    let inf_nan = o + ((128 - 16) << 23);
    let sub = (f32::from_bits(o + (1 << 23)) - f32::from_bits(113 << 23)).to_bits();
    let v = if exp == SHIFTED_EXP {
        inf_nan
    } else if exp == 0 {
        sub // zero or subnormal
    } else {
        o
    };
    f32::from_bits(v | ((h & 0x8000) << 16))
}

/// Where bin `q`, counted in the direction the frames visit the bins (`backwards`: from the
/// last), is stored among a pixel's `k` bins.
#[inline(always)]
fn stored_bin(q: usize, backwards: bool, k: usize) -> usize {
    if backwards {
        k - 1 - q
    } else {
        q
    }
}

/// Stores the mean of a bin from its weighted sums (τ units: sum / width = sum · ks) into bin
/// `q` of lane `l` of a block's bins, q counted in the direction the frames visit the bins
/// (`backwards`: from the last).
#[inline]
fn store_bin(bins: &mut [f16], l: usize, q: usize, backwards: bool, k: usize, sums: [f32; 3], ks: f32) {
    let b = stored_bin(q, backwards, k);
    for c in 0..3 {
        bins[(3 * b + c) * L + l] = f16::from_bits(f16_bits(sums[c] * ks));
    }
}

/// The update of one block by a few frames, with AVX-512 or AVX2 where the processor
/// has them (the same arithmetic, lane by lane, on wider vectors).
#[allow(unsafe_code)]
#[inline(never)]
fn kernel(row: &BlockRow, blk: &mut Block, k: &Consts) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the processor supports AVX-512F (checked just above).
            unsafe { kernel_avx512(row, blk, k) };
            return;
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the processor supports AVX2 (checked just above).
            unsafe { kernel_avx2(row, blk, k) };
            return;
        }
    }
    kernel_body(row, blk, k);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
#[allow(unsafe_code)]
unsafe fn kernel_avx512(row: &BlockRow, blk: &mut Block, k: &Consts) {
    kernel_body(row, blk, k);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[allow(unsafe_code)]
unsafe fn kernel_avx2(row: &BlockRow, blk: &mut Block, k: &Consts) {
    kernel_body(row, blk, k);
}

/// Asks for the cache lines of the bins that the block's first and last lanes store next (their
/// current bin and the one after, three channels each): a bin is stored long after the block's
/// bins were last touched, and the store blends into the row it lands in, so without this the
/// kernel waited on memory there (a sixth of its samples at 1536 × 1024).
#[inline(always)]
fn prefetch_bins(blk: &Block, k: usize) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        let mut done = usize::MAX;
        for l in [0, blk.n - 1] {
            let bin = blk.rb[F_BIN * L + l];
            if !bin.is_finite() {
                continue; // no surface, or no bins
            }
            let backwards = blk.rb[L + l] >= 0.0;
            let q0 = bin.max(0.0) as usize;
            if q0 == done {
                continue; // the same bins as the first lane's
            }
            done = q0;
            for q in [q0, q0 + 1] {
                if q >= k {
                    continue;
                }
                let b = stored_bin(q, backwards, k);
                let rows = &blk.bins[3 * b * L..3 * (b + 1) * L];
                // 32 halves to a 64-byte line.
                for line in rows.chunks(32) {
                    // SAFETY: a prefetch only hints the cache; the address lies in `rows`.
                    #[allow(unsafe_code)]
                    unsafe {
                        _mm_prefetch(line.as_ptr() as *const i8, _MM_HINT_T0)
                    };
                }
            }
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (blk, k);
}

/// The block's frames of the batch (those in its span), linearised (lanes past the row's end
/// stay 0) and added G at a time.
#[inline(always)]
fn kernel_body(row: &BlockRow, blk: &mut Block, k: &Consts) {
    let n = blk.n;
    prefetch_bins(blk, k.kk as usize);
    let mut rgbs = [[0f32; 3 * L]; G];
    let mut xs = [0f32; G];
    let (lo, hi) = row.span;
    let mut todo = row
        .frames
        .iter()
        .filter(|&&(f, _)| lo <= f as i32 && f as i32 <= hi)
        .peekable();
    while todo.peek().is_some() {
        let mut nf = 0;
        for &(f, frame) in todo.by_ref().take(G) {
            let (r, rest) = rgbs[nf].split_at_mut(L);
            let (g, b) = rest.split_at_mut(L);
            frame.linear_row(row.lin, row.y, row.x0, &mut r[..n], &mut g[..n], &mut b[..n]);
            xs[nf] = f as f32;
            nf += 1;
        }
        update(&xs[..nf], &rgbs[..nf], blk, k);
    }
}

/// The update of one block (`n` real lanes) by frames `xs` (ascending; samples `rgbs`). The
/// window integrals and the largest sample first: V lanes at a time, every frame's terms summed
/// in registers before the block's fields are written once (the same additions, in the same
/// order, as one frame at a time). Then the bins, frame by frame: their weights wait in two
/// small arrays while the (rare) lanes whose frames have left a bin store it and move on, and
/// the bins' running sums are updated.
#[inline(always)]
fn update(xs: &[f32], rgbs: &[[f32; 3 * L]], blk: &mut Block, k: &Consts) {
    let Block { kb, rb, bins, n } = blk;
    let n = *n;
    for v in (0..L).step_by(V) {
        let mut acc = [[0f32; V]; KEEP];
        for (f, a) in acc.iter_mut().enumerate() {
            a.copy_from_slice(&kb[f * L + v..f * L + v + V]);
        }
        let mut top_seen = [0f32; V];
        top_seen.copy_from_slice(&rb[F_MAX * L + v..F_MAX * L + v + V]);
        let at = |f: usize| -> [f32; V] { rb[f * L + v..f * L + v + V].try_into().unwrap() };
        let (t_d, inv, delta) = (at(0), at(1), at(2));
        for (&x, rgb) in xs.iter().zip(rgbs) {
            for i in 0..V {
                let (r, g, b) = (rgb[v + i], rgb[L + v + i], rgb[2 * L + v + i]);
                let z = t_d[i] - x;
                let tau = z * inv[i];
                let ad = k.a * delta[i];
                let wn = (hat_cdf(z + ad) - hat_cdf(z - ad)) * inv[i];
                let ws = (hat_cdf(z) - hat_cdf(z - (delta[i] + delta[i]))) * inv[i];
                let w1 = ws * tau;
                let w2 = w1 * tau;
                // Kept fields in order: near, m0, m1, m2, each r g b.
                for (q, w) in [wn, ws, w1, w2].into_iter().enumerate() {
                    for (c, x) in [r, g, b].into_iter().enumerate() {
                        acc[3 * q + c][i] += w * x;
                    }
                }
                let top = if r > g { r } else { g };
                let top = if b > top { b } else { top };
                let seen = if wn + ws > 0.0 { top } else { 0.0 };
                top_seen[i] = if seen > top_seen[i] { seen } else { top_seen[i] };
            }
        }
        for (f, a) in acc.iter().enumerate() {
            kb[f * L + v..f * L + v + V].copy_from_slice(a);
        }
        rb[F_MAX * L + v..F_MAX * L + v + V].copy_from_slice(&top_seen);
    }
    for (&x, rgb) in xs.iter().zip(rgbs) {
        bins_update(x, rgb, rb, bins, n, k);
    }
}

/// One frame's part of the bins of a block: the two bins its hat falls in (in the direction
/// of travel, q growing with the frame), the lanes that move on to the next bin, the running sums.
#[inline(always)]
fn bins_update(x: f32, rgb: &[f32; 3 * L], rb: &mut [f32; RUN * L], bins: &mut [f16], n: usize, k: &Consts) {
    let mut wc = [0f32; L];
    let mut wx = [0f32; L];
    let mut b0s = [0f32; L];
    for i in 0..L {
        let (t_d, inv, delta) = (rb[i], rb[L + i], rb[2 * L + i]);
        let ia = inv.abs();
        let tau = (t_d - x) * inv;
        let qf = (tau + k.a) * k.ks;
        let q = if inv < 0.0 { qf } else { k.kk - qf };
        let b0 = (q - k.ks * ia).floor();
        let below = hat_cdf((b0 + 1.0 - q) * (delta.abs() * k.iks));
        wc[i] = if b0 >= 0.0 && b0 < k.kk { below * ia } else { 0.0 };
        wx[i] = if b0 >= -1.0 && b0 < k.kk - 1.0 {
            (1.0 - below) * ia
        } else {
            0.0
        };
        b0s[i] = if b0 > k.kk { k.kk } else { b0 };
    }
    // The lanes whose frames have left their bin, as a bit mask (a compare and a mask move):
    // in most frames some lane of the block moves on, but only a few do.
    let mut moved = 0u64;
    for i in 0..L {
        moved |= ((b0s[i] > rb[F_BIN * L + i]) as u64) << i;
    }
    moved &= u64::MAX >> (L - n);
    if moved != 0 {
        for v in (0..L).step_by(V) {
            let m = (moved >> v) & ((1u64 << V) - 1);
            if m != 0 {
                move_on(v, m, &b0s, rb, bins, k);
            }
        }
    }
    for c in 0..3 {
        let v = &rgb[c * L..(c + 1) * L];
        let (cur, nxt) = rb[(F_CUR + c) * L..].split_at_mut(3 * L);
        for i in 0..L {
            cur[i] += wc[i] * v[i];
            nxt[i] += wx[i] * v[i];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::capture::raw::Samples;
    use crate::capture::Response;

    /// The vectorisable conversion to half precision rounds as the `half` crate does, across
    /// subnormals, normals, ties and overflow.
    #[test]
    fn half_precision_bits_equal_the_half_crates() {
        let mut xs: Vec<f32> = vec![
            0.0, -0.0, 1.0, 65504.0, 65519.99, 65520.0, 1e9, 6.1e-5, 5.96e-8, 2.98e-8, 1e-12,
        ];
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        for _ in 0..200_000 {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let bits = (seed >> 32) as u32;
            let x = f32::from_bits(bits);
            if x.is_finite() {
                xs.push(x);
            }
        }
        // Every tie between neighbouring halves (and the values just beside them).
        for h in (0u16..0x7c00).step_by(7) {
            let (a, b) = (f16::from_bits(h).to_f32() as f64, f16::from_bits(h + 1).to_f32() as f64);
            let mid = ((a + b) / 2.0) as f32;
            xs.extend([
                mid,
                f32::from_bits(mid.to_bits() + 1),
                f32::from_bits(mid.to_bits() - 1),
            ]);
        }
        for x in xs {
            assert_eq!(f16_bits(x), f16::from_f32(x).to_bits(), "{x:e}");
        }
        // And back: every half's value, exactly (NaNs as NaNs).
        for h in 0..=u16::MAX {
            let (got, want) = (f16_value(h), f16::from_bits(h).to_f32());
            assert!(
                got.to_bits() == want.to_bits() || (got.is_nan() && want.is_nan()),
                "{h:#x}: {got} vs {want}"
            );
        }
    }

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

    fn frames_from(w: usize, h: usize, n: usize, rgb: impl Fn(usize, usize) -> [f32; 3]) -> Vec<RawFrame> {
        (0..n)
            .map(|f| RawFrame {
                width: w,
                height: h,
                rows: h,
                samples: Samples::F32((0..w * h).flat_map(|p| rgb(f, p)).collect()),
                file_bytes: Vec::new(),
            })
            .collect()
    }

    fn rect(w: usize, h: usize) -> PixelRect {
        PixelRect {
            x0: 0,
            y0: 0,
            width: w as u32,
            height: h as u32,
        }
    }

    fn run_all(acc: &mut PassAccumulator, frames: &[RawFrame], batch: usize) {
        for (s, chunk) in frames.chunks(batch).enumerate() {
            let refs: Vec<(usize, &RawFrame)> = chunk.iter().enumerate().map(|(o, f)| (s * batch + o, f)).collect();
            acc.add_frames(&refs, &Linearizer::new(&Response::Linear));
        }
        acc.finish();
    }

    #[test]
    fn moments_of_a_constant_trace_in_any_batching() {
        let (w, h) = (70, 2); // more than one block per row
        let timing = |p: usize| {
            (p != 3).then_some(Timing {
                t_d: 100.0 + (p % 7) as f32 * 0.3,
                delta: if p.is_multiple_of(2) { 40.0 } else { -40.0 },
            })
        };
        let frames = frames_from(w, h, 200, |_, _| [1.0, 2.0, 3.0]);
        let mut results = Vec::new();
        for batch in [1, 7, 200] {
            let mut acc = PassAccumulator::new(rect(w, h), &timing, 0.15, 16, 10.0, 200, Vec::new());
            run_all(&mut acc, &frames, batch);
            results.push((0..w * h).map(|p| acc.sums(p).m[2][2]).collect::<Vec<_>>());
            for p in [5, 6, 68] {
                let s = acc.sums(p);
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
                assert!(!acc.status(p).clipped);
                let bins = acc.binned(p);
                assert!(
                    bins.iter().all(|b| b.is_some_and(|v| (v[1] - 2.0).abs() < 2e-3)),
                    "{p}: {bins:?}"
                );
            }
            assert_eq!(acc.sums(3).m[0][0], 0.0);
            assert!(acc.binned(3).iter().all(|b| b.is_none()));
        }
        assert_eq!(results[0], results[1], "batching changes nothing");
        assert_eq!(results[0], results[2]);
    }

    /// The bins of a trace linear in the frame hold its mean over each fixed τ interval, for
    /// either sign of Δ and with bin edges anywhere between frames; bins the pass does not cover
    /// are None, and so are all bins of a pixel whose bins are narrower than 2 frames.
    #[test]
    fn bins_are_exact_means_over_fixed_intervals_of_tau() {
        let n = 160;
        let times = [(60.3, 23.7), (95.55, -31.2), (40.0, 30.0), (158.0, 20.0), (80.0, 1.5)];
        let timing = |p: usize| times.get(p).map(|&(t_d, delta)| Timing { t_d, delta });
        let trace = |f: usize, p: usize| {
            let v = 0.5 + 0.01 * f as f32 + 0.1 * p as f32;
            [v, 2.0 * v, 0.25]
        };
        let frames = frames_from(times.len(), 1, n, trace);
        let (a, k) = (0.15, 12);
        let mut acc = PassAccumulator::new(rect(times.len(), 1), &timing, a, k, 10.0, n, Vec::new());
        run_all(&mut acc, &frames, 5);
        for (p, &(t_d, delta)) in times.iter().enumerate() {
            let t = Timing { t_d, delta };
            let bins = acc.binned(p);
            for (b, got) in bins.iter().enumerate() {
                let (t0, t1) = bin_taus(b, a, k);
                let (lo, hi) = t.frames_of(t0, t1);
                let covered = lo >= 0.0 && hi <= (n - 1) as f64;
                if p == 4 || !covered {
                    assert!(got.is_none(), "pixel {p} bin {b}: {got:?}");
                    continue;
                }
                // Mean of J over the bin's frames = J at the middle frame (J linear in f).
                let mid = 0.5 * (lo + hi);
                let want = 0.5 + 0.01 * mid + 0.1 * p as f64;
                let got = got.expect("covered bin");
                assert!(
                    (got[0] - want).abs() < 2e-3 * want,
                    "pixel {p} bin {b}: {} vs {want}",
                    got[0]
                );
                assert!((got[1] - 2.0 * want).abs() < 4e-3 * want && (got[2] - 0.25).abs() < 1e-3);
            }
        }
        assert!(acc.binned(3).iter().any(|b| b.is_none()) && acc.binned(3).iter().any(|b| b.is_some()));
    }

    /// Lanes that leave a bin together (a vector row at a time) store each lane's exact means,
    /// as lanes that move alone do, whatever mix of timings shares a block.
    #[test]
    fn lanes_moving_together_store_exact_means() {
        let (w, n) = (80, 120);
        // Runs of equal timing (moving together), a lane with its own, both signs of Δ.
        let timing = |p: usize| match p {
            0..=39 => Timing {
                t_d: 50.25,
                delta: 24.0,
            },
            40 => Timing { t_d: 51.0, delta: 23.0 },
            41..=63 => Timing {
                t_d: 70.5,
                delta: -26.0,
            },
            _ => Timing {
                t_d: 40.0 + p as f32 * 0.1,
                delta: 22.0,
            },
        };
        let trace = |f: usize, p: usize| {
            let v = 0.3 + 0.004 * f as f32 + 0.001 * p as f32;
            [v, 0.5 * v, 0.2]
        };
        let frames = frames_from(w, 1, n, trace);
        let (a, k) = (0.15, 12);
        let mut acc = PassAccumulator::new(rect(w, 1), &|p| Some(timing(p)), a, k, 10.0, n, Vec::new());
        run_all(&mut acc, &frames, 8);
        for p in 0..w {
            let t = timing(p);
            let mut covered = 0;
            for (b, got) in acc.binned(p).iter().enumerate() {
                let (t0, t1) = bin_taus(b, a, k);
                let (lo, hi) = t.frames_of(t0, t1);
                if lo < 0.0 || hi > (n - 1) as f64 {
                    assert!(got.is_none(), "pixel {p} bin {b}");
                    continue;
                }
                covered += 1;
                let want = 0.3 + 0.004 * 0.5 * (lo + hi) + 0.001 * p as f64;
                let got = got.expect("covered bin");
                assert!(
                    (got[0] - want).abs() < 2e-3 * want,
                    "pixel {p} bin {b}: {} vs {want}",
                    got[0]
                );
                assert!((got[2] - 0.2).abs() < 1e-3);
            }
            assert!(covered >= 6, "pixel {p}: {covered} bins");
        }
    }

    /// Only the rows a frame's windows reach matter: accumulating each frame cut to its
    /// [`PassAccumulator::rows_needed`] (none at all where that is 0) gives the same integrals,
    /// bins and status, bit for bit, for a rectangle below the frame's top; a sweep past both
    /// ends of every window has frames not needed at both ends, and frames needed by the top
    /// rows only.
    #[test]
    fn rows_not_needed_change_nothing() {
        let (w, h, n, y0) = (70, 3, 150, 2);
        let timing = |p: usize| {
            (p != 5).then_some(Timing {
                t_d: 60.0 + (p % 13) as f32 * 0.7 + (p / w) as f32 * 3.0,
                delta: if p.is_multiple_of(3) { 14.0 } else { -15.5 },
            })
        };
        let trace = |f: usize, p: usize| {
            let v = 0.2 + 0.3 * (-(((f as f32) - 62.0) / 9.0).powi(2)).exp() + 0.001 * p as f32;
            [v, 0.5 * v, 0.1 + v * v]
        };
        let frames = frames_from(w, y0 + h, n, trace);
        let (a, k, clip) = (0.15, 12, 0.45);
        let r = PixelRect {
            y0: y0 as u32,
            ..rect(w, h)
        };
        let mut all = PassAccumulator::new(r, &timing, a, k, clip, n, Vec::new());
        let mut some = PassAccumulator::new(r, &timing, a, k, clip, n, Vec::new());
        let rows = some.rows_needed();
        assert!(rows[0] == 0 && rows[n - 1] == 0, "{rows:?}");
        let first = rows.iter().position(|&x| x > 0).unwrap();
        let last = rows.iter().rposition(|&x| x > 0).unwrap();
        assert!(first > 0 && last < n - 1 && rows[first..=last].iter().all(|&x| x > y0 && x <= y0 + h));
        assert!(rows.iter().any(|&x| x > 0 && x < y0 + h), "{rows:?}");
        run_all(&mut all, &frames, 8);
        let cut: Vec<RawFrame> = frames
            .iter()
            .zip(&rows)
            .map(|(f, &r)| RawFrame {
                rows: r,
                samples: match &f.samples {
                    Samples::F32(v) => Samples::F32(v[..3 * w * r].to_vec()),
                    _ => unreachable!(),
                },
                ..f.clone()
            })
            .collect();
        let lin = Linearizer::new(&Response::Linear);
        for (s, chunk) in cut.chunks(8).enumerate() {
            let refs: Vec<(usize, &RawFrame)> = chunk
                .iter()
                .enumerate()
                .map(|(o, f)| (s * 8 + o, f))
                .filter(|&(f, _)| rows[f] > 0)
                .collect();
            some.add_frames(&refs, &lin);
        }
        some.finish();
        for p in 0..w * h {
            let (x, y) = (all.sums(p), some.sums(p));
            assert_eq!((x.near, x.m), (y.near, y.m), "pixel {p}");
            assert_eq!(all.status(p), some.status(p));
            let (bx, by) = (all.binned(p), some.binned(p));
            assert_eq!(format!("{bx:?}"), format!("{by:?}"), "pixel {p}");
        }
    }

    #[test]
    fn a_sample_at_the_clip_level_inside_a_window_flags_the_pixel() {
        let t = Timing { t_d: 50.0, delta: 20.0 };
        // Frame 40 is inside pixel 0's window (τ = 0.5); frame 90 is outside pixel 1's.
        let frames = frames_from(2, 1, 100, |f, p| {
            if (f, p) == (40, 0) || (f, p) == (90, 1) {
                [1.0; 3]
            } else {
                [0.5; 3]
            }
        });
        let mut acc = PassAccumulator::new(rect(2, 1), &|_| Some(t), 0.15, 8, 1.0, 100, Vec::new());
        run_all(&mut acc, &frames, 100);
        assert!(acc.status(0).clipped);
        assert!(!acc.status(1).clipped);
    }
}
