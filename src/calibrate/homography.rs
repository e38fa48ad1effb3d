//! The homography from the board's plane to the image, and what one view says about the camera.
//!
//! - [`fit_homography`]: the normalised direct linear transform (Hartley 1997: points translated
//!   to their centroid and scaled to mean distance √2 before the SVD).
//! - [`focal_from_homographies`]: Zhang 2000 §3.1 with the principal point known, zero skew and
//!   square pixels: each view's columns h1, h2 of K⁻¹H must be orthogonal and of equal length,
//!   two linear equations in 1/f² per view, solved by least squares over all views. With one
//!   view and a long lens these are nearly degenerate (f and the camera's distance trade off).
//! - [`pose_from_homography`]: K⁻¹H = λ [r_x r_z t] for a board on its y = 0 plane, the rotation
//!   made orthonormal by SVD.

use nalgebra::{DMatrix, Matrix3, Vector3};

/// Fits H with `pixel ∝ H (x, z, 1)` to ≥ 4 correspondences (board mm → continuous pixels).
/// None when the points are degenerate.
pub fn fit_homography(board_mm: &[[f64; 2]], pixels: &[[f64; 2]]) -> Option<Matrix3<f64>> {
    let n = board_mm.len();
    if n < 4 || pixels.len() != n {
        return None;
    }
    let norm = |pts: &[[f64; 2]]| -> Matrix3<f64> {
        let (mx, my) = pts.iter().fold((0.0, 0.0), |(a, b), p| (a + p[0], b + p[1]));
        let (mx, my) = (mx / n as f64, my / n as f64);
        let d = pts
            .iter()
            .map(|p| ((p[0] - mx).powi(2) + (p[1] - my).powi(2)).sqrt())
            .sum::<f64>()
            / n as f64;
        let s = if d > 0.0 { std::f64::consts::SQRT_2 / d } else { 1.0 };
        Matrix3::new(s, 0.0, -s * mx, 0.0, s, -s * my, 0.0, 0.0, 1.0)
    };
    let (ta, tb) = (norm(board_mm), norm(pixels));
    let mut a = DMatrix::<f64>::zeros(2 * n, 9);
    for k in 0..n {
        let p = ta * Vector3::new(board_mm[k][0], board_mm[k][1], 1.0);
        let q = tb * Vector3::new(pixels[k][0], pixels[k][1], 1.0);
        let (x, y, u, v) = (p.x, p.y, q.x, q.y);
        let r0 = [x, y, 1.0, 0.0, 0.0, 0.0, -u * x, -u * y, -u];
        let r1 = [0.0, 0.0, 0.0, x, y, 1.0, -v * x, -v * y, -v];
        for c in 0..9 {
            a[(2 * k, c)] = r0[c];
            a[(2 * k + 1, c)] = r1[c];
        }
    }
    // The null vector of A: the eigenvector of AᵀA with the smallest eigenvalue.
    let ata = a.transpose() * &a;
    let eig = ata.symmetric_eigen();
    let (imin, _) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .min_by(|x, y| x.1.partial_cmp(y.1).unwrap())?;
    let h = eig.eigenvectors.column(imin);
    let hn = Matrix3::new(h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8]);
    let h = tb.try_inverse()? * hn * ta;
    let h = h / h[(2, 2)];
    h.iter().all(|v| v.is_finite()).then_some(h)
}

/// Applies H to a board point.
pub fn apply(h: &Matrix3<f64>, p: [f64; 2]) -> [f64; 2] {
    let q = h * Vector3::new(p[0], p[1], 1.0);
    [q.x / q.z, q.y / q.z]
}

/// The focal length (pixels) that makes every view's homography consistent with a rotation,
/// given the principal point. None when the views are degenerate (a board seen face-on).
pub fn focal_from_homographies(hs: &[Matrix3<f64>], principal_point_px: [f64; 2]) -> Option<f64> {
    let shift = Matrix3::new(
        1.0,
        0.0,
        -principal_point_px[0],
        0.0,
        1.0,
        -principal_point_px[1],
        0.0,
        0.0,
        1.0,
    );
    // Each view: p_k w + q_k = 0 for w = 1/f².
    let (mut pp, mut pq) = (0.0, 0.0);
    for h in hs {
        let g = shift * h;
        let (a, b) = (g.column(0), g.column(1));
        // Scale-free: normalise so both equations are comparable across views.
        let s = (a.norm() * b.norm()).max(1e-300);
        let eqs = [
            (a[0] * b[0] + a[1] * b[1], a[2] * b[2]),
            (
                a[0] * a[0] + a[1] * a[1] - b[0] * b[0] - b[1] * b[1],
                a[2] * a[2] - b[2] * b[2],
            ),
        ];
        for (p, q) in eqs {
            pp += p * p / (s * s);
            pq += p * q / (s * s);
        }
    }
    let w = -pq / pp;
    (w > 0.0 && w.is_finite()).then(|| 1.0 / w.sqrt())
}

/// The rotation camera_from_board and translation t (camera frame, mm) of a view, from its
/// homography and the intrinsics: camera point = R (x, 0, z) + t.
pub fn pose_from_homography(
    h: &Matrix3<f64>,
    focal_px: f64,
    principal_point_px: [f64; 2],
) -> (Matrix3<f64>, Vector3<f64>) {
    let k_inv = Matrix3::new(
        1.0 / focal_px,
        0.0,
        -principal_point_px[0] / focal_px,
        0.0,
        1.0 / focal_px,
        -principal_point_px[1] / focal_px,
        0.0,
        0.0,
        1.0,
    );
    let m = k_inv * h;
    let (c0, c1, c2) = (
        m.column(0).into_owned(),
        m.column(1).into_owned(),
        m.column(2).into_owned(),
    );
    let mut lambda = 2.0 / (c0.norm() + c1.norm());
    // The board lies in front of the camera.
    if c2.z * lambda < 0.0 {
        lambda = -lambda;
    }
    let rx = c0 * lambda;
    let rz = c1 * lambda;
    let t = c2 * lambda;
    let ry = rz.cross(&rx);
    let r = Matrix3::from_columns(&[rx, ry, rz]);
    let svd = r.svd(true, true);
    let (u, vt) = (svd.u.unwrap(), svd.v_t.unwrap());
    let mut r = u * vt;
    if r.determinant() < 0.0 {
        r = -r;
    }
    (r, t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::capture::{Camera, Intrinsics};
    use crate::Vec3;

    #[test]
    fn calib_homography_focal_and_pose_of_an_exact_view() {
        let k = Intrinsics {
            width: 640,
            height: 480,
            focal_px: 1400.0,
            principal_point_px: [320.0, 240.0],
        };
        let cam = Camera::tilted(k, Vec3::zeros(), 600.0, 55.0);
        let board = crate::calibrate::BoardSpec::default().corners_mm();
        let px: Vec<[f64; 2]> = board
            .iter()
            .map(|p| {
                let (u, v) = cam.project(&Vec3::new(p[0], 0.0, p[1])).unwrap();
                [u, v]
            })
            .collect();
        let h = fit_homography(&board, &px).unwrap();
        for (b, p) in board.iter().zip(&px) {
            let q = apply(&h, *b);
            assert!((q[0] - p[0]).abs() < 1e-6 && (q[1] - p[1]).abs() < 1e-6);
        }
        let f = focal_from_homographies(&[h], [320.0, 240.0]).unwrap();
        assert!((f - 1400.0).abs() < 1e-3, "{f}");
        let (r, t) = pose_from_homography(&h, f, [320.0, 240.0]);
        let centre = -(r.transpose() * t);
        assert!(
            (centre - cam.position_mm).norm() < 1e-3,
            "{centre} vs {}",
            cam.position_mm
        );
    }
}
