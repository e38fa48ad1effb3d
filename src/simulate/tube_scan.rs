//! The scan that bounds the specular lobe along the tube (`tube::TubeView::specular_clip`): the
//! first of the evenly spaced points ψ_k = ψ_0 + k Δψ along the tube's centre and silhouette
//! lines where the half vector ĥ of ω_o and ω(ψ) lies within the threshold angle of n̂. Along
//! each line ω = u cos ψ + â sin ψ, so ĥ·n̂ ∝ n̂·u cos ψ + n̂·â sin ψ + cos θ_o and
//! |ĥ|² = 2 + 2 (u·ω_o cos ψ + â·ω_o sin ψ) are linear in (cos ψ, sin ψ); the test
//! (ĥ·n̂)² > cos² · |ĥ|² (with ĥ·n̂ > 0) needs no square root.
//!
//! The points are tested [`LANES`] at a time, compiled for AVX-512 or AVX2 where the processor
//! has them: the first [`LANES`] by the rotation recurrence, then each lane steps by [`LANES`]
//! points.

/// Points tested at once.
const LANES: usize = 8;

/// What is scanned: the lines' (n̂·u, u·ω_o), n̂·â, â·ω_o, cos θ_o and the threshold's cos².
#[derive(Clone, Copy, Debug)]
pub struct Scan {
    /// (n̂·u, u·ω_o) of each line.
    pub lines: [(f64, f64); 3],
    /// n̂·â.
    pub na: f64,
    /// â·ω_o.
    pub awo: f64,
    /// cos θ_o.
    pub cos_o: f64,
    /// cos² of the threshold angle between ĥ and n̂.
    pub cos2_threshold: f64,
}

/// The first k < `count` whose point ψ_0 + k Δψ is near on any line (None: none is).
#[allow(unsafe_code)]
pub fn first_near(psi0_rad: f64, step_rad: f64, count: usize, scan: &Scan) -> Option<usize> {
    let (step_s, step_c) = step_rad.sin_cos();
    let (mut sp, mut cp) = psi0_rad.sin_cos();
    let (mut sin, mut cos) = ([0.0; LANES], [0.0; LANES]);
    for j in 0..LANES {
        (sin[j], cos[j]) = (sp, cp);
        (sp, cp) = (sp * step_c + cp * step_s, cp * step_c - sp * step_s);
    }
    let stride = (LANES as f64 * step_rad).sin_cos();
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the processor supports AVX-512F (checked just above).
            return unsafe { first_near_avx512(sin, cos, stride, count, scan) };
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the processor supports AVX2 (checked just above).
            return unsafe { first_near_avx2(sin, cos, stride, count, scan) };
        }
    }
    first_near_body(sin, cos, stride, count, scan)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
#[allow(unsafe_code)]
unsafe fn first_near_avx512(
    sin: [f64; LANES],
    cos: [f64; LANES],
    stride: (f64, f64),
    count: usize,
    scan: &Scan,
) -> Option<usize> {
    first_near_body(sin, cos, stride, count, scan)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[allow(unsafe_code)]
unsafe fn first_near_avx2(
    sin: [f64; LANES],
    cos: [f64; LANES],
    stride: (f64, f64),
    count: usize,
    scan: &Scan,
) -> Option<usize> {
    first_near_body(sin, cos, stride, count, scan)
}

/// Chunk by chunk: each lane's point tested on the three lines, then advanced by `stride`
/// (sin, cos of [`LANES`] steps).
#[inline(always)]
fn first_near_body(
    mut sin: [f64; LANES],
    mut cos: [f64; LANES],
    stride: (f64, f64),
    count: usize,
    scan: &Scan,
) -> Option<usize> {
    let (ss, sc) = stride;
    for chunk in 0..count.div_ceil(LANES) {
        let mut hit = [false; LANES];
        for j in 0..LANES {
            let (s, c) = (sin[j], cos[j]);
            let h2_axis = scan.awo * s;
            let hn_axis = scan.na * s + scan.cos_o;
            let mut any = false;
            for &(nu, uwo) in &scan.lines {
                let hn = nu * c + hn_axis;
                let h2 = 2.0 + 2.0 * (uwo * c + h2_axis);
                any |= hn > 0.0 && hn * hn > scan.cos2_threshold * h2;
            }
            hit[j] = any;
            (sin[j], cos[j]) = (s * sc + c * ss, c * sc - s * ss);
        }
        if let Some(j) = hit.iter().position(|&h| h) {
            let k = chunk * LANES + j;
            return (k < count).then_some(k);
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The first near point is the one a point-by-point scan finds, for starts, steps and
    /// thresholds that put it in every lane, in the last partial chunk and nowhere.
    #[test]
    fn finds_the_first_point_a_plain_scan_finds() {
        let lines = [(0.7, 0.1), (0.65, 0.12), (0.69, 0.05)];
        let scan = |cos2| Scan {
            lines,
            na: -0.4,
            awo: 0.5,
            cos_o: 0.6,
            cos2_threshold: cos2,
        };
        let plain = |p0: f64, step: f64, count: usize, s: &Scan| {
            (0..count).find(|&k| {
                let (sp, cp) = (p0 + k as f64 * step).sin_cos();
                s.lines.iter().any(|&(nu, uwo)| {
                    let hn = nu * cp + s.na * sp + s.cos_o;
                    hn > 0.0 && hn * hn > s.cos2_threshold * (2.0 + 2.0 * (uwo * cp + s.awo * sp))
                })
            })
        };
        let mut found = 0;
        for cos2 in [0.3, 0.6, 0.75, 0.8, 0.9, 0.99] {
            for (p0, step) in [(-1.2, 0.0375), (1.2, -0.0375), (-0.3, 0.01)] {
                for count in [1, 7, 8, 9, 65] {
                    let s = scan(cos2);
                    let want = plain(p0, step, count, &s);
                    found += want.is_some() as usize;
                    assert_eq!(first_near(p0, step, count, &s), want, "{cos2} {p0} {step} {count}");
                }
            }
        }
        assert!(found > 10 && found < 90, "{found} of 90 cases found a point");
    }
}
