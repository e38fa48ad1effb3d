//! A single-precision e^x the compiler can vectorise, for the tables' inner loop over α
//! (`cylinder::specular_radiance`: one exponential per tube sample and roughness value, the
//! bulk of rendering a table).
//!
//! Written by hand: libm's `expf` is a call per value, which keeps that loop scalar, and no
//! well-kept pure-Rust crate offers an exponential written as plain arithmetic. The method is
//! Cephes' `exp2f` (S. L. Moshier): x·log₂e = n + f with n an integer (rounded by adding and
//! subtracting 1.5·2⁵², so no rounding instruction is needed) and |f| ≤ ½, 2^f by a degree-6 polynomial, 2^n
//! put into the exponent bits. Relative error < 3·10⁻⁷ on [−87, 0] (tested against f64 `exp`),
//! the accuracy of the `expf` it replaces; the tables need 10⁻⁴.

/// e^x for x in [−87, 0], in single precision (x below −87 gives 0, not a subnormal). The
/// range reduction is done in double precision (in single, x·log₂e would lose 4·10⁻⁶ near −60).
#[inline(always)]
pub fn exp_nonpositive(x: f64) -> f32 {
    const ROUND: f64 = 6_755_399_441_055_744.0; // 1.5 · 2^52: adding and subtracting it rounds
    let xc = if x < -87.0 { -87.0 } else { x };
    let t = xc * std::f64::consts::LOG2_E;
    let shifted = t + ROUND;
    let n = shifted - ROUND;
    // n as an integer: the low bits of `shifted` (a float-to-int `as` would not vectorise).
    let n_int = shifted.to_bits() as i32;
    let f = (t - n) as f32;
    let p = 1.535_336_2e-4_f32;
    let p = p * f + 1.339_887_4e-3;
    let p = p * f + 9.618_437e-3;
    let p = p * f + 5.550_332_5e-2;
    let p = p * f + 2.402_264_8e-1;
    let p = p * f + 6.931_472e-1;
    let p = p * f + 1.0;
    let scale = f32::from_bits(((n_int + 127) as u32) << 23);
    if x <= -87.0 {
        0.0
    } else {
        p * scale
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_the_exponential_to_single_precision() {
        let mut worst = 0.0f64;
        for i in 0..=870_000 {
            let x = -(i as f64) * 1e-4 - 1e-9 * (i % 7) as f64;
            let exact = x.exp();
            let got = exp_nonpositive(x) as f64;
            if x > -87.0 {
                worst = worst.max(((got - exact) / exact).abs());
            } else {
                assert_eq!(got, 0.0);
            }
        }
        assert!(worst < 3e-7, "relative error {worst:e}");
        assert_eq!(exp_nonpositive(0.0), 1.0);
        assert_eq!(exp_nonpositive(-200.0), 0.0);
    }
}
