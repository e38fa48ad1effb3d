//! Small f32 3-vector operations for the fast renderers (geometry is precomputed in f64 and
//! stored as f32: world millimetres for points, unit vectors for directions).

pub type V3 = [f32; 3];

#[inline]
pub fn dot(a: V3, b: V3) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
#[inline]
pub fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
#[inline]
pub fn add(a: V3, b: V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
#[inline]
pub fn scale(a: V3, s: f32) -> V3 {
    [a[0] * s, a[1] * s, a[2] * s]
}
#[inline]
pub fn normalize(a: V3) -> V3 {
    let l = dot(a, a).sqrt();
    if l > 0.0 {
        scale(a, 1.0 / l)
    } else {
        a
    }
}
/// Converts a world vector (f64) to f32.
#[inline]
pub fn from64(v: &crate::Vec3) -> V3 {
    [v.x as f32, v.y as f32, v.z as f32]
}

/// An orthonormal frame (t, b) completing the unit normal `n` (Frisvad / Duff et al. 2017).
#[inline]
pub fn frame(n: V3) -> (V3, V3) {
    let s = if n[2] >= 0.0 { 1.0 } else { -1.0 };
    let a = -1.0 / (s + n[2]);
    let b = n[0] * n[1] * a;
    (
        [1.0 + s * n[0] * n[0] * a, s * b, -s * n[0]],
        [b, s + n[1] * n[1] * a, -n[1]],
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_is_orthonormal() {
        for n in [
            [0.0, 1.0, 0.0],
            [0.0, 0.0, -1.0],
            normalize([0.3, -0.2, 0.9]),
            [1.0, 0.0, 0.0],
        ] {
            let (t, b) = frame(n);
            for (x, y) in [(t, b), (t, n), (b, n)] {
                assert!(dot(x, y).abs() < 1e-6);
            }
            for x in [t, b] {
                assert!((dot(x, x) - 1.0).abs() < 1e-6);
            }
        }
    }
}
