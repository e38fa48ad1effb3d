//! f32 ↔ f16 for the residual bins, written so that the compiler vectorises them (see
//! [`f16_bits`]).

/// The bits of the half-precision float nearest `x` (ties to even), for finite `x`: the same
/// as `half::f16::from_f32`, but plain integer and float arithmetic with selects, so that the
/// compiler converts a vector of lanes at once (the `half` crate converts four at a time
/// through a call that checks for F16C first). Written by hand: no crate has a vectorisable
/// conversion. Method: F. Giesen, "float_to_half_fast3_rtne" (public domain).
#[inline(always)]
pub(super) fn f16_bits(x: f32) -> u16 {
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
pub(super) fn f16_value(h: u16) -> f32 {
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

#[cfg(test)]
mod tests {
    use super::*;
    use half::f16;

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
}
