//! The simulator's inner loop: eq. 1's lobe times cos θ_i summed over the stratified midpoints
//! of one line of the tube (one γ, `tube::TubeView::specular`), in a form the compiler can
//! vectorise, compiled for AVX-512 or AVX2 where the processor has them (the same arithmetic
//! lane by lane, so a capture does not depend on the machine beyond the order of one sum).
//!
//! Along one γ, ω = u cos ψ + â sin ψ, so n̂·ω and |ĥ|² = 2 + 2 ω·ω_o (ĥ = ω + ω_o) are linear
//! in (cos ψ, sin ψ); with tan²δ / α² = (|ĥ|² − (ĥ·n̂)²) / (ĥ·n̂)² / α², the lobe times cos θ_i is
//! e^(−tan²δ/α²) √(cos θ_i / cos θ_o) (the 1/√cos θ_o and the normalisation are the caller's).
//!
//! The exponential is written by hand ([`exp_nonpositive`]): libm's `exp` is a call per value,
//! which keeps the loop scalar, and no well-kept pure-Rust crate offers a double-precision
//! exponential written as plain arithmetic. It is independent of the tables' single-precision
//! one (`tables::exp`): the simulator shares no code with the fitter's tables.

/// The lanes the sum runs in: the first [`LANES`] midpoints come from the rotation recurrence
/// by one step, then each lane advances by [`LANES`] steps (one rotation per lane and chunk), so
/// the recurrence's chain is `count / LANES` long and the lanes are independent.
pub const LANES: usize = 8;

/// A line's midpoints: ψ_k = `first_rad` + k · `step_rad` for k < `count`.
#[derive(Clone, Copy, Debug)]
pub struct Midpoints {
    /// The first midpoint's ψ, radians.
    pub first_rad: f64,
    /// The spacing, radians.
    pub step_rad: f64,
    /// How many.
    pub count: usize,
}

/// The line's constants: n̂·u, n̂·â, u·ω_o, â·ω_o, cos θ_o = n̂·ω_o and 1/α².
#[derive(Clone, Copy, Debug)]
pub struct Line {
    /// n̂·u(γ).
    pub nu: f64,
    /// n̂·â.
    pub na: f64,
    /// u(γ)·ω_o.
    pub uwo: f64,
    /// â·ω_o.
    pub awo: f64,
    /// cos θ_o (> 0).
    pub cos_o: f64,
    /// 1/α².
    pub inv_a2: f64,
}

/// e^x for x ≤ 0 in double precision, 0 below −700 (no subnormals). Cody–Waite reduction
/// x = n ln 2 + r with |r| ≤ ln 2 / 2 (ln 2 split in two so n ln 2 is exact), e^r by its Taylor
/// series to degree 13 (truncation < 10⁻¹⁷), 2ⁿ put into the exponent bits; n is rounded by
/// adding and subtracting 1.5·2⁵² (no rounding instruction). Relative error < 10⁻¹⁵ (tested).
#[inline(always)]
pub fn exp_nonpositive(x: f64) -> f64 {
    const ROUND: f64 = 6_755_399_441_055_744.0; // 1.5 · 2^52
    const LN2_HI: f64 = 0.693_147_180_369_123_8; // ln 2's leading bits: n · LN2_HI is exact
    const LN2_LO: f64 = 1.908_214_929_270_587_7e-10;
    let xc = if x < -700.0 { -700.0 } else { x };
    let shifted = xc * std::f64::consts::LOG2_E + ROUND;
    let n = shifted - ROUND;
    let r = (xc - n * LN2_HI) - n * LN2_LO;
    let mut p = 1.0 / 6_227_020_800.0; // 1/13!
    for k in (0..=12).rev() {
        p = p * r + inv_factorial(k);
    }
    // shifted and ROUND share their exponent, so their bits differ by n.
    let scale = f64::from_bits(shifted.to_bits().wrapping_sub(ROUND.to_bits()).wrapping_add(1023) << 52);
    if x < -700.0 {
        0.0
    } else {
        p * scale
    }
}

impl Midpoints {
    /// The first [`LANES`] midpoints by the rotation recurrence, and the rotation by [`LANES`]
    /// steps: what [`lobe_sum`] starts from (the same for every line with the same ψ range).
    pub fn lanes(&self) -> Lanes {
        let (step_s, step_c) = self.step_rad.sin_cos();
        let (mut sp, mut cp) = self.first_rad.sin_cos();
        let (mut sin, mut cos) = ([0.0; LANES], [0.0; LANES]);
        for j in 0..LANES {
            (sin[j], cos[j]) = (sp, cp);
            (sp, cp) = (sp * step_c + cp * step_s, cp * step_c - sp * step_s);
        }
        let stride = (LANES as f64 * self.step_rad).sin_cos();
        Lanes {
            sin,
            cos,
            stride,
            count: self.count,
        }
    }
}

/// Σ over the midpoints ψ_k of e^(−tan²δ/α²) √(cos θ_i) cos ψ_k, over those with cos θ_i > 0
/// and tan²δ/α² < 700 (beyond, e^−700 is nothing).
#[allow(unsafe_code)]
pub fn lobe_sum(lanes: &Lanes, line: &Line) -> f64 {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the processor supports AVX-512F (checked just above).
            return unsafe { lobe_sum_avx512(lanes, line) };
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the processor supports AVX2 (checked just above).
            return unsafe { lobe_sum_avx2(lanes, line) };
        }
    }
    lobe_sum_body(lanes, line)
}

/// A line's midpoints as [`lobe_sum`] walks them ([`Midpoints::lanes`]).
#[derive(Clone, Copy, Debug)]
pub struct Lanes {
    sin: [f64; LANES],
    cos: [f64; LANES],
    /// (sin, cos) of [`LANES`] steps.
    stride: (f64, f64),
    count: usize,
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
#[allow(unsafe_code)]
unsafe fn lobe_sum_avx512(lanes: &Lanes, line: &Line) -> f64 {
    lobe_sum_body(lanes, line)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[allow(unsafe_code)]
unsafe fn lobe_sum_avx2(lanes: &Lanes, line: &Line) -> f64 {
    lobe_sum_body(lanes, line)
}

/// The sum in one partial sum per lane, added at the end; lanes past the count in the last
/// chunk add 0.
#[inline(always)]
fn lobe_sum_body(lanes: &Lanes, line: &Line) -> f64 {
    let (ss, sc) = lanes.stride;
    let (mut s, mut c) = (lanes.sin, lanes.cos);
    let mut acc = [0.0f64; LANES];
    for chunk in 0..lanes.count.div_ceil(LANES) {
        for j in 0..LANES {
            let v = term(c[j], s[j], line);
            acc[j] += if chunk * LANES + j < lanes.count { v } else { 0.0 };
            (s[j], c[j]) = (s[j] * sc + c[j] * ss, c[j] * sc - s[j] * ss);
        }
    }
    acc.iter().sum()
}

/// One midpoint's e^(−tan²δ/α²) √(cos θ_i) cos ψ (0 below the horizon or beyond e^−700).
#[inline(always)]
fn term(cos_psi: f64, sin_psi: f64, l: &Line) -> f64 {
    let cos_i = l.nu * cos_psi + l.na * sin_psi;
    let hn = cos_i + l.cos_o;
    let h2 = 2.0 + 2.0 * (l.uwo * cos_psi + l.awo * sin_psi);
    let t = (h2 / (hn * hn) - 1.0) * l.inv_a2;
    let e = if t > 0.0 { t } else { 0.0 };
    let root = if cos_i > 0.0 { cos_i } else { 0.0 }.sqrt();
    let v = exp_nonpositive(-e) * root * cos_psi;
    if cos_i > 0.0 && e < 700.0 {
        v
    } else {
        0.0
    }
}

/// 1/k! for k ≤ 12, as a constant the loop above unrolls into.
#[inline(always)]
const fn inv_factorial(k: usize) -> f64 {
    const T: [f64; 13] = [
        1.0,
        1.0,
        1.0 / 2.0,
        1.0 / 6.0,
        1.0 / 24.0,
        1.0 / 120.0,
        1.0 / 720.0,
        1.0 / 5_040.0,
        1.0 / 40_320.0,
        1.0 / 362_880.0,
        1.0 / 3_628_800.0,
        1.0 / 39_916_800.0,
        1.0 / 479_001_600.0,
    ];
    T[k]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_matches_libm_to_double_precision() {
        let mut worst = 0.0f64;
        for i in 0..=700_000 {
            let x = -(i as f64) * 1e-3 - 1e-9 * (i % 7) as f64;
            let (exact, got) = (x.exp(), exp_nonpositive(x));
            worst = worst.max(((got - exact) / exact).abs());
        }
        assert!(worst < 1e-15, "relative error {worst:e}");
        assert_eq!(exp_nonpositive(0.0), 1.0);
        assert_eq!(exp_nonpositive(-700.5), 0.0);
    }

    #[test]
    fn lobe_sum_is_the_scalar_sum() {
        let line = Line {
            nu: 0.6,
            na: -0.3,
            uwo: 0.2,
            awo: 0.4,
            cos_o: 0.7,
            inv_a2: 1.0 / 0.01,
        };
        for n in [1, 7, 8, 9, 31, 160] {
            let step = 2.4 / n as f64;
            let m = Midpoints {
                first_rad: -1.2 + 0.5 * step,
                step_rad: step,
                count: n,
            };
            let scalar: f64 = (0..n)
                .map(|k| {
                    let (s, c) = (m.first_rad + k as f64 * step).sin_cos();
                    let cos_i = line.nu * c + line.na * s;
                    let hn = cos_i + line.cos_o;
                    let h2 = 2.0 + 2.0 * (line.uwo * c + line.awo * s);
                    let e = ((h2 / (hn * hn)) - 1.0).max(0.0) * line.inv_a2;
                    if cos_i > 0.0 && e < 700.0 {
                        (-e).exp() * cos_i.sqrt() * c
                    } else {
                        0.0
                    }
                })
                .sum();
            let got = lobe_sum(&m.lanes(), &line);
            assert!((got - scalar).abs() <= 1e-12 * scalar.abs(), "{n}: {got} vs {scalar}");
        }
    }
}
