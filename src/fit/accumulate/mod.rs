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
//! divides by the calibration scale. A frame with a sample at or above the clip level (any
//! channel) is left out of the window integrals — its value is only a lower bound — and the
//! first and last such frame in the windows and their count are kept ([`ClipRun`]) for the
//! censored fit (`fit::censored`); the residual bins keep every sample.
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
//! the two bins' sums, the largest sample, the clipped frames) serve only while streaming:
//! after [`PassAccumulator::finish`] a pixel keeps three status bits (a clipped one its
//! [`ClipRun`] too), and the buffer goes back to the caller so that the next pass reuses it
//! instead of faulting in fresh pages.
//!
//! Files: this one holds the API (the accumulators, a pixel's timing, status and sums);
//! [`kernel`] the per-frame update of a block (the one place with `unsafe`: calling its AVX-512 /
//! AVX2 compilations after the processor was checked to have them); [`half_bits`] the
//! vectorisable f16 conversions of the residual bins.

mod half_bits;
mod kernel;
#[cfg(test)]
mod tests;

use crate::capture::raw::{Linearizer, RawFrame};
use crate::capture::PixelRect;
use crate::filled::{filled, filled_reusing};
use crate::registration::PixelGeometry;
use half::f16;
use half_bits::f16_value;
use kernel::{kernel, store_bin, Block, BlockRow, Consts};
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
/// the current bin, the largest sample in any window, the first and last clipped frame in a
/// window and how many there were, and the frames of the moments' window with a flank sample
/// (below the clip level, at least [`FLANK_LEVEL`] × it) before the first clipped frame and after.
const RUN: usize = 16;
/// Bytes per pixel of the running fields.
pub const RUNNING_BYTES: u64 = (RUN * std::mem::size_of::<f32>()) as u64;
const F_CUR: usize = 3;
const F_NXT: usize = 6;
const F_BIN: usize = 9;
const F_MAX: usize = 10;
const F_CLO: usize = 11;
const F_CHI: usize = 12;
const F_CNT: usize = 13;
const F_SPRE: usize = 14;
const F_SPOST: usize = 15;
/// The fraction of the clip level an unclipped sample must reach to count as lobe signal on a
/// clipped run's flank (`fit::censored`, rule 4): 5 % is about 13 codes of an 8-bit frame.
pub const FLANK_LEVEL: f64 = 0.05;
/// Most residual bins a pixel can have.
const MAX_BINS: usize = 64;

/// Timing of one pixel in one pass, frame units: t_d and Δ = t_d − t_m (see `registration`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Timing {
    /// Fractional frame t_d at which the light's diffuse peak crosses the pixel (§4.2).
    pub t_d: f32,
    /// Δ = t_d − t_m, frames (negative when the mirror frame t_m comes after t_d).
    pub delta: f32,
}

impl Timing {
    /// The timing of a registered pixel, in single precision.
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
    /// The rectangle of the image these accumulators cover.
    pub rect: PixelRect,
    /// Half width a of the near-diffuse window τ ∈ [−a, a] (§6.2).
    pub near_half_width: f32,
    /// Residual bins K over τ ∈ [−a, 2] (1 to 64).
    pub bin_count: usize,
    /// Linear level at or above which a sample counts as clipped ([`PixelStatus::clipped`]).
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
    /// After `finish`: the clipped pixels' runs of clipped frames, by ascending pixel.
    clip_runs: Vec<ClipRun>,
}

/// The frames a pass left out of a clipped pixel's window integrals (those with a sample at or
/// above the clip level, `fit::censored`), and the pixel's timing to weigh the others again.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClipRun {
    /// Rectangle pixel index.
    pub p: u32,
    /// The pixel's timing in the pass.
    pub timing: Timing,
    /// First and last clipped frame inside the windows.
    pub frames: (u32, u32),
    /// How many frames inside the windows were clipped (the run is contiguous when this is
    /// `frames.1 − frames.0 + 1`).
    pub count: u32,
    /// Frames of the moments' window τ ∈ [0, 2] before the first clipped frame, and after it,
    /// whose sample (its largest channel) is below the clip level and at least [`FLANK_LEVEL`]
    /// × it: the data's lobe signal on each flank of a contiguous run.
    pub signal_frames: [u32; 2],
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
    /// ∫ J dτ over the near window τ ∈ [−a, a], per channel, camera linear units.
    pub near: [f64; 3],
    /// `m[k][c]` = ∫ τ^k J dτ over τ ∈ [0, 2], k = 0, 1, 2 (the moments of eq. 2–4), channel c.
    pub m: [[f64; 3]; 3],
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
                    blk[F_CLO * L..(F_CLO + 1) * L].fill(f32::INFINITY);
                    blk[F_CHI * L..(F_CHI + 1) * L].fill(f32::NEG_INFINITY);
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
            clip_runs: Vec::new(),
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

    /// The first image row of the rectangle with a window that each frame touches
    /// (`usize::MAX` where it touches none): with [`PassAccumulator::rows_needed`], the rows
    /// a frame must hold. The kernel reads a frame only in the blocks whose windows it touches.
    pub fn first_rows_needed(&self) -> Vec<usize> {
        let n = self.frame_count;
        let mut first = vec![usize::MAX; n];
        // Rows bottom up, so each frame is left with its first row.
        for (j, &(lo, hi)) in self.row_span.iter().enumerate().rev() {
            for f in lo.max(0)..=hi.min(n as i32 - 1) {
                first[f as usize] = self.rect.y0 as usize + j;
            }
        }
        first
    }

    fn consts(&self) -> Consts {
        let a = self.near_half_width;
        let k = self.bin_count as f32;
        Consts {
            a,
            ks: k / (2.0 + a),
            iks: (2.0 + a) / k,
            kk: k,
            clip: self.clip,
            flank: FLANK_LEVEL as f32 * self.clip,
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
        let mut runs: Vec<Vec<ClipRun>> = vec![Vec::new(); h];
        // One walk over the pixels, row by row: the bins still being filled, the bins the pass
        // does not cover, the status.
        self.bins
            .par_chunks_mut(3 * k * L * blocks)
            .zip(self.run.par_chunks(RUN * L * blocks))
            .zip(status.par_chunks_mut(w))
            .zip(runs.par_iter_mut())
            .enumerate()
            .for_each(|(j, (((bins, run), status), clip_runs))| {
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
                    if rb[F_CNT * L + l] > 0.0 {
                        clip_runs.push(ClipRun {
                            p: (j * w + i) as u32,
                            timing: t,
                            frames: (rb[F_CLO * L + l] as u32, rb[F_CHI * L + l] as u32),
                            count: rb[F_CNT * L + l] as u32,
                            signal_frames: [F_SPRE, F_SPOST].map(|f| rb[f * L + l] as u32),
                        });
                    }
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
        self.clip_runs = runs.concat();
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

    /// The clipped frames of rectangle pixel `p` (after [`PassAccumulator::finish`]; None: no
    /// frame of its windows clipped).
    pub fn clip_run(&self, p: usize) -> Option<ClipRun> {
        let k = self.clip_runs.binary_search_by_key(&(p as u32), |r| r.p).ok()?;
        Some(self.clip_runs[k])
    }

    /// Number of frames of the pass.
    pub fn frame_count(&self) -> usize {
        self.frame_count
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
