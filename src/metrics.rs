//! Image comparison and robust statistics: PSNR between a reference render and a test render
//! (paper §9 compares relit maps against photographs), and median / percentile of samples.
//!
//! Images are linear RGB, row-major, `[f32; 3]` per pixel, as produced by [`crate::render`]. No
//! function here panics: inconsistent inputs (different lengths, no valid pixel) give NaN.

/// Peak signal-to-noise ratio of `test` against `reference`, in dB.
///
/// PSNR = 10·log10(peak² / MSE), where `peak` is the largest channel value of the reference over
/// the valid pixels and MSE is the mean squared difference over the valid pixels and all three
/// channels. `valid` (one flag per pixel) restricts both; `None` uses every pixel.
///
/// Returns `f64::INFINITY` when the images agree exactly on the valid pixels, and NaN when the
/// lengths differ, no pixel is valid, or the reference peak is not positive while the images
/// differ.
pub fn psnr(reference: &[[f32; 3]], test: &[[f32; 3]], valid: Option<&[bool]>) -> f64 {
    if reference.len() != test.len() || valid.is_some_and(|v| v.len() != reference.len()) {
        return f64::NAN;
    }
    let mut peak = f64::NEG_INFINITY;
    let mut sum_sq = 0.0;
    let mut count = 0usize;
    for (k, (r, t)) in reference.iter().zip(test).enumerate() {
        if valid.is_some_and(|v| !v[k]) {
            continue;
        }
        for c in 0..3 {
            let (rc, tc) = (r[c] as f64, t[c] as f64);
            peak = peak.max(rc);
            sum_sq += (rc - tc) * (rc - tc);
            count += 1;
        }
    }
    if count == 0 {
        return f64::NAN;
    }
    let mse = sum_sq / count as f64;
    if mse == 0.0 {
        return f64::INFINITY;
    }
    if peak <= 0.0 || !mse.is_finite() {
        return f64::NAN;
    }
    10.0 * (peak * peak / mse).log10()
}

/// The median of `values` (reordered in place); the mean of the two middle values for an even
/// count. Empty input gives NaN. Input must be NaN-free (NaNs sort last, by `total_cmp`).
pub fn median(values: &mut [f64]) -> f64 {
    percentile(values, 50.0)
}

/// The upper median of `values` (sorted in place by `total_cmp`): the value at index n / 2, the
/// higher of the two middle values for an even count; None when empty. The robust statistics of
/// the light's calibration use it (`calibrate::light`), [`median`] elsewhere.
pub fn upper_median(values: &mut [f64]) -> Option<f64> {
    values.sort_by(|a, b| a.total_cmp(b));
    values.get(values.len() / 2).copied()
}

/// The `p`-th percentile (`p` in 0..=100, clamped) of `values`, reordered in place, with linear
/// interpolation between the closest ranks (rank = p/100 · (n − 1), as numpy's default). Empty
/// input or a non-finite `p` gives NaN.
pub fn percentile(values: &mut [f64], p: f64) -> f64 {
    percentile_by(values, p, f64::total_cmp, |v| v)
}

/// [`percentile`] of single-precision values (the same value: the order and the interpolation
/// are those of the values widened to f64), without widening a copy of them: the reference
/// [`percentile_f32_where`] is tested against (the maps use that one, which copies nothing).
#[cfg(test)]
pub fn percentile_f32(values: &mut [f32], p: f64) -> f64 {
    percentile_by(values, p, f32::total_cmp, f64::from)
}

/// The percentile (as [`percentile`] takes it, of the values widened to f64) of the finite
/// values at the indices where `keep` holds, without copying them: the same value, bit for bit,
/// as a sorted copy gives. Two counting passes over each value's order-preserving
/// bits (its sign-flipped IEEE bits, which sort as `total_cmp` does) find the two order
/// statistics the interpolation needs — the top 16 bits first, then the low 16 bits within the
/// one or two buckets that hold those ranks — so a map of tens of megapixels needs no copy of
/// its values (hand-written: a radix select; the select crates sort copies).
pub fn percentile_f32_where(values: &[f32], keep: impl Fn(usize) -> bool + Sync, p: f64) -> f64 {
    const BUCKETS: usize = 1 << 16;
    // The bin holding the `r`-th value (from 0) of `counts`, and that value's rank within it.
    let find = |counts: &[u64], mut r: u64| {
        for (b, &c) in counts.iter().enumerate() {
            if r < c {
                return (b, r);
            }
            r -= c;
        }
        unreachable!("rank below the total count")
    };
    let high = key_counts(values, &keep, BUCKETS, &|k| Some((k >> 16) as usize));
    let n = high.iter().sum::<u64>() as usize;
    if n == 0 || !p.is_finite() {
        return f64::NAN;
    }
    let rank = p.clamp(0.0, 100.0) / 100.0 * (n - 1) as f64;
    let lo = (rank as usize).min(n - 1);
    let frac = rank - lo as f64;
    let hi = if frac == 0.0 || lo + 1 == n { lo } else { lo + 1 };
    let ((b_lo, r_lo), (b_hi, r_hi)) = (find(&high, lo as u64), find(&high, hi as u64));
    // The low 16 bits within the bucket of each rank (two halves of one count when they differ).
    let low = key_counts(values, &keep, 2 * BUCKETS, &|k| {
        let (b, l) = ((k >> 16) as usize, (k & 0xffff) as usize);
        if b == b_lo {
            Some(l)
        } else if b == b_hi {
            Some(BUCKETS + l)
        } else {
            None
        }
    });
    let at = |b: usize, r: u64| {
        let half = if b == b_lo { &low[..BUCKETS] } else { &low[BUCKETS..] };
        from_order_key(((b as u32) << 16) | find(half, r).0 as u32) as f64
    };
    let v_lo = at(b_lo, r_lo);
    if hi == lo {
        return v_lo;
    }
    v_lo + frac * (at(b_hi, r_hi) - v_lo)
}

/// The order-preserving key of a value: its IEEE bits with the sign flipped (negative values:
/// all bits flipped), which sort as `total_cmp` does.
pub(crate) fn order_key(v: f32) -> u32 {
    let b = v.to_bits();
    if b >> 31 == 1 {
        !b
    } else {
        b | 0x8000_0000
    }
}

/// The value of an [`order_key`].
pub(crate) fn from_order_key(k: u32) -> f32 {
    f32::from_bits(if k >> 31 == 1 { k & 0x7fff_ffff } else { !k })
}

/// Counts of the finite values at the indices `keep` holds, by the bin `bin` gives their
/// [`order_key`] (None: not counted), over `bins` bins; on every core.
fn key_counts(
    values: &[f32],
    keep: &(impl Fn(usize) -> bool + Sync),
    bins: usize,
    bin: &(impl Fn(u32) -> Option<usize> + Sync),
) -> Vec<u64> {
    use rayon::prelude::*;
    const CHUNK: usize = 1 << 16;
    values
        .par_chunks(CHUNK)
        .enumerate()
        .fold(
            || vec![0u64; bins],
            |mut h, (c, chunk)| {
                for (i, &v) in chunk.iter().enumerate() {
                    if v.is_finite() && keep(c * CHUNK + i) {
                        if let Some(b) = bin(order_key(v)) {
                            h[b] += 1;
                        }
                    }
                }
                h
            },
        )
        .reduce(
            || vec![0u64; bins],
            |mut a, b| {
                a.iter_mut().zip(&b).for_each(|(x, y)| *x += y);
                a
            },
        )
}

fn percentile_by<T: Copy>(
    values: &mut [T],
    p: f64,
    order: fn(&T, &T) -> std::cmp::Ordering,
    wide: fn(T) -> f64,
) -> f64 {
    let n = values.len();
    if n == 0 || !p.is_finite() {
        return f64::NAN;
    }
    let rank = p.clamp(0.0, 100.0) / 100.0 * (n - 1) as f64;
    let lo = (rank as usize).min(n - 1);
    let frac = rank - lo as f64;
    let (_, &mut v_lo, above) = values.select_nth_unstable_by(lo, order);
    let v_lo = wide(v_lo);
    if frac == 0.0 || above.is_empty() {
        return v_lo;
    }
    let v_hi = above.iter().map(|&v| wide(v)).fold(f64::INFINITY, f64::min);
    v_lo + frac * (v_hi - v_lo)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentile_of_f32_values_is_that_of_their_f64() {
        // Pseudo-random values with repeats and a negative zero.
        let v: Vec<f32> = (0..1001u32)
            .map(|i| ((i.wrapping_mul(2_654_435_761) >> 20) % 97) as f32 * 0.37 - 5.0)
            .chain([-0.0, 0.0])
            .collect();
        for p in [0.0, 1.0, 50.0, 99.0, 99.9, 100.0] {
            let mut a = v.clone();
            let mut b: Vec<f64> = v.iter().map(|&x| x as f64).collect();
            assert_eq!(
                percentile_f32(&mut a, p).to_bits(),
                percentile(&mut b, p).to_bits(),
                "p {p}"
            );
        }
        assert!(percentile_f32(&mut [], 50.0).is_nan());
    }

    #[test]
    fn percentile_without_a_copy_is_that_of_a_copy() {
        // Values with repeats, both zeros, negatives, non-finite values and a tight cluster (one
        // bucket of the top bits), kept by an index rule; several sizes and percentiles.
        let base: Vec<f32> = (0..20_011u32)
            .map(|i| {
                let h = i.wrapping_mul(2_654_435_761);
                match h % 11 {
                    0 => f32::NAN,
                    1 => f32::INFINITY,
                    2 => -0.0,
                    3 => 0.0,
                    4 => 1.0 + (h >> 24) as f32 * 1e-7,
                    _ => ((h >> 12) % 5000) as f32 * 0.013 - 20.0,
                }
            })
            .collect();
        for n in [0, 1, 2, 3, 17, 1000, 20_011] {
            let v = &base[..n];
            for keep_rule in [0u32, 2, 3] {
                let keep = |k: usize| keep_rule == 0 || k as u32 % keep_rule != 1;
                let mut copy: Vec<f32> = (0..n).filter(|&k| v[k].is_finite() && keep(k)).map(|k| v[k]).collect();
                for p in [0.0, 0.5, 25.0, 50.0, 99.0, 99.9, 100.0, f64::NAN] {
                    let want = percentile_f32(&mut copy, p);
                    let got = percentile_f32_where(v, keep, p);
                    assert!(
                        want.to_bits() == got.to_bits() || (want.is_nan() && got.is_nan()),
                        "n {n}, rule {keep_rule}, p {p}: {got} vs {want}"
                    );
                }
            }
        }
        // A constant map: every value in one bucket.
        assert_eq!(percentile_f32_where(&[0.25; 999], |_| true, 99.0), 0.25);
    }

    #[test]
    fn psnr_known_value() {
        // Peak 1, one channel of one pixel off by 0.1 out of 2 pixels × 3 channels:
        // MSE = 0.01 / 6, PSNR = 10·log10(600).
        let reference = [[1.0, 0.5, 0.0], [0.25, 0.25, 0.25]];
        let mut test = reference;
        test[1][2] += 0.1;
        let p = psnr(&reference, &test, None);
        let expect = 10.0 * (6.0 / (0.1f64 * 0.1)).log10();
        assert!((p - expect).abs() < 1e-4, "{p} vs {expect}");
    }

    #[test]
    fn psnr_identical_and_masked() {
        let reference = [[0.2, 0.4, 0.8], [0.1, 0.1, 0.1]];
        assert_eq!(psnr(&reference, &reference, None), f64::INFINITY);
        let mut test = reference;
        test[1] = [9.0, 9.0, 9.0];
        // The differing pixel is masked out.
        assert_eq!(psnr(&reference, &test, Some(&[true, false])), f64::INFINITY);
        assert!(psnr(&reference, &test, None).is_finite());
    }

    #[test]
    fn psnr_bad_input_is_nan() {
        let a = [[1.0, 1.0, 1.0]];
        let b = [[1.0, 1.0, 1.0], [0.0, 0.0, 0.0]];
        assert!(psnr(&a, &b, None).is_nan());
        assert!(psnr(&a, &a, Some(&[false])).is_nan());
        assert!(psnr(&a, &a, Some(&[true, true])).is_nan());
    }

    #[test]
    fn median_odd_even_empty() {
        assert_eq!(median(&mut [3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&mut [4.0, 1.0, 3.0, 2.0]), 2.5);
        assert_eq!(median(&mut [7.0]), 7.0);
        assert!(median(&mut []).is_nan());
    }

    #[test]
    fn percentile_interpolates() {
        let mut v: Vec<f64> = (0..=10).rev().map(|x| x as f64).collect();
        assert_eq!(percentile(&mut v, 0.0), 0.0);
        assert_eq!(percentile(&mut v, 100.0), 10.0);
        assert_eq!(percentile(&mut v, 25.0), 2.5);
        assert!((percentile(&mut v, 99.0) - 9.9).abs() < 1e-12);
        assert_eq!(percentile(&mut v, 150.0), 10.0);
        let mut w = [1.0, 2.0];
        assert_eq!(percentile(&mut w, 75.0), 1.75);
        assert!(percentile(&mut w, f64::NAN).is_nan());
    }
}
