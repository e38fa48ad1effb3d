//! The laser line's profile across a frame (§3, §7.1): its peak to a fraction of a sample. Shared
//! by the calibration's line finder (`calibrate::light`, §4.2) and the fit's per-pixel
//! displacement (`fit::laser`, §7.1), which both take the line's centre from three samples.

/// Sub-sample offset (within ±0.5) of the peak through samples a, b, c around a maximum b, after
/// their baseline is removed: the vertex of the parabola through their logarithms (exact for a
/// Gaussian line) when all three are positive, else of the parabola through the values.
pub fn peak_offset(a: f64, b: f64, c: f64) -> f64 {
    let off = if a > 0.0 && c > 0.0 {
        let (la, lb, lc) = (a.ln(), b.ln(), c.ln());
        let den = la - 2.0 * lb + lc;
        if den < 0.0 {
            0.5 * (la - lc) / den
        } else {
            0.0
        }
    } else {
        let den = a - 2.0 * b + c;
        if den < 0.0 {
            0.5 * (a - c) / den
        } else {
            0.0
        }
    };
    off.clamp(-0.5, 0.5)
}
