//! The per-frame update of one block of 64 pixels (see the layout notes of [`super`]): the
//! window integrals of up to 8 frames summed in registers, then the residual bins frame by
//! frame. Compiled three times — plain, AVX2, AVX-512 — and the widest the processor has is
//! called (`unsafe` only there, after the check).

use super::half_bits::f16_bits;
use super::{F_BIN, F_CHI, F_CLO, F_CNT, F_CUR, F_MAX, F_NXT, F_SPOST, F_SPRE, G, KEEP, L, RUN, V};
use crate::capture::raw::{Linearizer, RawFrame};
use half::f16;

/// ∫_{−∞}^{z} of the unit hat function (support [−1, 1]), branch-free.
#[inline(always)]
fn hat_cdf(z: f32) -> f32 {
    // Comparisons rather than `clamp`, which also handles NaN (never present here) and does
    // not vectorise as well.
    let z = if z < -1.0 { -1.0 } else { z };
    let z = if z > 1.0 { 1.0 } else { z };
    0.5 + z - 0.5 * z * z.abs()
}

/// One block's state as the per-frame kernel sees it: kept and running fields, the bins, and
/// how many of its lanes are pixels.
pub(super) struct Block<'a> {
    pub kb: &'a mut [f32; KEEP * L],
    pub rb: &'a mut [f32; RUN * L],
    pub bins: &'a mut [f16],
    pub n: usize,
}

/// The frames of a batch and where one block lies in them.
pub(super) struct BlockRow<'a> {
    pub frames: &'a [(usize, &'a RawFrame)],
    pub lin: &'a Linearizer,
    /// Image row and first column of the block.
    pub y: usize,
    pub x0: usize,
    /// The block's frame span: frames outside it touch none of its windows.
    pub span: (i32, i32),
}

/// Constants of the per-frame kernel.
#[derive(Clone, Copy)]
pub(super) struct Consts {
    /// a, the near window's half-width.
    pub a: f32,
    /// K / (2 + a): bins per unit τ (and 1 / a bin's width).
    pub ks: f32,
    /// (2 + a) / K.
    pub iks: f32,
    /// K.
    pub kk: f32,
    /// The clip level: a frame with a sample at or above it is left out of the window
    /// integrals (`fit::censored`).
    pub clip: f32,
    /// [`super::FLANK_LEVEL`] × the clip level: an unclipped sample at or above it in the moments'
    /// window counts as flank signal.
    pub flank: f32,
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
pub(super) fn store_bin(bins: &mut [f16], l: usize, q: usize, backwards: bool, k: usize, sums: [f32; 3], ks: f32) {
    let b = stored_bin(q, backwards, k);
    for c in 0..3 {
        bins[(3 * b + c) * L + l] = f16::from_bits(f16_bits(sums[c] * ks));
    }
}

/// The update of one block by a few frames, with AVX-512 or AVX2 where the processor
/// has them (the same arithmetic, lane by lane, on wider vectors).
#[allow(unsafe_code)]
#[inline(never)]
pub(super) fn kernel(row: &BlockRow, blk: &mut Block, k: &Consts) {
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
        let (mut c_lo, mut c_hi, mut c_n) = (at(F_CLO), at(F_CHI), at(F_CNT));
        for (&x, rgb) in xs.iter().zip(rgbs) {
            for i in 0..V {
                let (r, g, b) = (rgb[v + i], rgb[L + v + i], rgb[2 * L + v + i]);
                let top = if r > g { r } else { g };
                let top = if b > top { b } else { top };
                // A clipped frame is left out of the integrals (a lower bound, not a sample:
                // `fit::censored`); only its frame is recorded.
                let clipped = top >= k.clip;
                let (r, g, b) = if clipped { (0.0, 0.0, 0.0) } else { (r, g, b) };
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
                let inside = wn + ws > 0.0;
                let seen = if inside { top } else { 0.0 };
                top_seen[i] = if seen > top_seen[i] { seen } else { top_seen[i] };
                let cut = inside && clipped;
                c_lo[i] = if cut && x < c_lo[i] { x } else { c_lo[i] };
                c_hi[i] = if cut && x > c_hi[i] { x } else { c_hi[i] };
                c_n[i] += if cut { 1.0 } else { 0.0 };
            }
        }
        flank_signal(xs, rgbs, v, rb, &c_lo, k);
        for (f, a) in [(F_CLO, c_lo), (F_CHI, c_hi), (F_CNT, c_n)] {
            rb[f * L + v..f * L + v + V].copy_from_slice(&a);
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

/// Counts the frames `xs` of lanes `v..v + V` with a flank sample — in the moments' window,
/// below the clip level and at least [`Consts::flank`] — before the first clipped frame `c_lo`
/// (the lanes' after this batch) and after it (`fit::censored`, rule 4). A loop of its own:
/// inside [`update`]'s first loop its two sums and their operands made the window integrals'
/// fields spill out of the registers (the kernel's CPU × 1.5 at 3072 × 2048).
#[inline(always)]
fn flank_signal(xs: &[f32], rgbs: &[[f32; 3 * L]], v: usize, rb: &mut [f32; RUN * L], c_lo: &[f32; V], k: &Consts) {
    let at = |f: usize| -> [f32; V] { rb[f * L + v..f * L + v + V].try_into().unwrap() };
    let (t_d, delta) = (at(0), at(2));
    let (mut pre, mut post) = (at(F_SPRE), at(F_SPOST));
    for (&x, rgb) in xs.iter().zip(rgbs) {
        for i in 0..V {
            let (r, g, b) = (rgb[v + i], rgb[L + v + i], rgb[2 * L + v + i]);
            let top = if r > g { r } else { g };
            let top = if b > top { b } else { top };
            // In the moments' window: the frame's hat, over z ∈ [z_far, z] or [z, z_far] (z_far
            // = z − 2Δ), overlaps (−1, 1).
            let z = t_d[i] - x;
            let z_far = z - (delta[i] + delta[i]);
            let (lo, hi) = if z < z_far { (z, z_far) } else { (z_far, z) };
            let signal = (lo < 1.0) & (hi > -1.0) & (top < k.clip) & (top >= k.flank);
            // As products of 0 and 1, not selects: the selects compiled to masked stores of
            // the sums, each waiting on the last (the loop cost a third of the kernel).
            let (s, before) = (signal as u32 as f32, (x < c_lo[i]) as u32 as f32);
            pre[i] += s * before;
            post[i] += s - s * before;
        }
    }
    rb[F_SPRE * L + v..F_SPRE * L + v + V].copy_from_slice(&pre);
    rb[F_SPOST * L + v..F_SPOST * L + v + V].copy_from_slice(&post);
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
