//! Surface normals from the displacement map and their blend with the specular normals
//! (paper §7.2, last paragraph).
//!
//! Laser normals: the displacement is smoothed (Gaussian, σ in pixels) to tame the sub-frame
//! noise of the laser, each pixel's surface point is rebuilt on its camera ray at the smoothed
//! height, and the normal is the cross product of the central differences of those points.
//! Blend: specular normals where ρ_s/α > 0.5, laser normals where ρ_s/α < 0.2, linear in
//! between (ρ_s: mean over channels), as the paper found to work; a pixel without a specular
//! normal takes the laser normal (or +y without a laser).

use crate::capture::Camera;
use crate::Vec3;

/// Separable Gaussian blur of a scalar map.
fn blur(d: &[f32], w: usize, h: usize, sigma: f64) -> Vec<f32> {
    if sigma <= 0.0 {
        return d.to_vec();
    }
    let r = (3.0 * sigma).ceil() as isize;
    let kernel: Vec<f64> = (-r..=r).map(|x| (-0.5 * (x as f64 / sigma).powi(2)).exp()).collect();
    let pass = |src: &[f32], horizontal: bool| -> Vec<f32> {
        let mut out = vec![0f32; w * h];
        for j in 0..h {
            for i in 0..w {
                let (mut acc, mut wsum) = (0.0, 0.0);
                for (t, kv) in (-r..=r).zip(&kernel) {
                    let (ii, jj) = if horizontal {
                        (i as isize + t, j as isize)
                    } else {
                        (i as isize, j as isize + t)
                    };
                    if ii < 0 || jj < 0 || ii >= w as isize || jj >= h as isize {
                        continue;
                    }
                    acc += kv * src[jj as usize * w + ii as usize] as f64;
                    wsum += kv;
                }
                out[j * w + i] = (acc / wsum) as f32;
            }
        }
        out
    };
    pass(&pass(d, true), false)
}

/// Normals of the displaced surface seen by `camera` (world frame, y up).
pub fn normals_from_displacement(camera: &Camera, disp_mm: &[f32], sigma_px: f64) -> Vec<[f32; 3]> {
    let (w, h) = (camera.width(), camera.height());
    let ds = blur(disp_mm, w, h, sigma_px);
    let point = |i: usize, j: usize| camera.point_on_plane(i as f64 + 0.5, j as f64 + 0.5, ds[j * w + i] as f64);
    let mut out = vec![[0.0, 1.0, 0.0]; w * h];
    for j in 0..h {
        for i in 0..w {
            let (i0, i1) = (i.saturating_sub(1), (i + 1).min(w - 1));
            let (j0, j1) = (j.saturating_sub(1), (j + 1).min(h - 1));
            let (Some(a), Some(b), Some(c), Some(d)) = (point(i0, j), point(i1, j), point(i, j0), point(i, j1)) else {
                continue;
            };
            let mut n = (b - a).cross(&(d - c));
            if n.y < 0.0 {
                n = -n;
            }
            if n.norm() > 0.0 {
                let n = n.normalize();
                out[j * w + i] = [n.x as f32, n.y as f32, n.z as f32];
            }
        }
    }
    out
}

/// Weight of the specular normal for ρ_s/α (§7.2): 1 above 0.5, 0 below 0.2, linear between.
pub fn specular_weight(rho_s_mean: f64, alpha: f64) -> f64 {
    if alpha <= 0.0 {
        return 0.0;
    }
    ((rho_s_mean / alpha - 0.2) / 0.3).clamp(0.0, 1.0)
}

/// The blended normal of a pixel with specular colour `rho_s` and roughness `alpha`: the
/// two-pass specular normal `spec` (single precision, None where unsolved) weighted by the
/// lobe's strength against the laser's normal `laser` (or +y without a laser).
pub fn blend_normal(rho_s: [f32; 3], alpha: f32, spec: Option<[f32; 3]>, laser: Option<[f32; 3]>) -> [f32; 3] {
    let l = laser.map_or(Vec3::y(), |l| Vec3::new(l[0] as f64, l[1] as f64, l[2] as f64));
    let n = match spec {
        Some(sn) => {
            let sn = Vec3::new(sn[0] as f64, sn[1] as f64, sn[2] as f64);
            let rs = rho_s.iter().map(|&v| v as f64).sum::<f64>() / 3.0;
            let wgt = specular_weight(rs, alpha as f64);
            (sn * wgt + l * (1.0 - wgt)).normalize()
        }
        None => l,
    };
    [n.x as f32, n.y as f32, n.z as f32]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::capture::Intrinsics;

    #[test]
    fn tilted_plane_gives_its_normal() {
        let k = Intrinsics::centred(40, 30, 228.0);
        let cam = Camera::tilted(k, Vec3::zeros(), 600.0, 55.0);
        // Height rising 0.1 mm per mm along +x: normal ∝ (−0.1, 1, 0).
        let disp: Vec<f32> = (0..40 * 30)
            .map(|k| {
                let p0 = cam
                    .point_on_plane((k % 40) as f64 + 0.5, (k / 40) as f64 + 0.5, 0.0)
                    .unwrap();
                // Solve y = 0.1 x along the ray approximately by fixed-point iteration.
                let mut y = 0.1 * p0.x;
                for _ in 0..20 {
                    y = 0.1
                        * cam
                            .point_on_plane((k % 40) as f64 + 0.5, (k / 40) as f64 + 0.5, y)
                            .unwrap()
                            .x;
                }
                y as f32
            })
            .collect();
        let n = normals_from_displacement(&cam, &disp, 0.0);
        let want = Vec3::new(-0.1, 1.0, 0.0).normalize();
        let got = Vec3::new(
            n[15 * 40 + 20][0] as f64,
            n[15 * 40 + 20][1] as f64,
            n[15 * 40 + 20][2] as f64,
        );
        assert!(got.dot(&want) > (0.1f64).to_radians().cos(), "{got}");
        assert_eq!(specular_weight(0.5, 0.05), 1.0);
        assert_eq!(specular_weight(0.01, 0.2), 0.0);
    }
}
