//! Sub-pixel refinement of the checkerboard's inner corners (paper §4.1), after the detector's
//! own (ChESS response peak).
//!
//! The gradient-orthogonality refinement of the established toolboxes (Bouguet's Camera
//! Calibration Toolbox, OpenCV's `cornerSubPix`; Förstner & Gülch 1987): at an X-junction every
//! image gradient g(q) near the corner c is orthogonal to q − c, so c minimises
//! Σ w(q) (g(q)ᵀ (q − c))², solved in closed form, c = (Σ w g gᵀ)⁻¹ Σ w g gᵀ q, and iterated with
//! the window re-centred on c. Here the window is a square of samples at half-pixel steps from c
//! (gradients by central differences, ±0.5 px, of the bilinearly interpolated image smoothed by a
//! Gaussian of σ = 1 px), half-width r =
//! 0.4 × the distance to the corner's nearest grid neighbour (2 to 8 px: the window never reaches
//! the next corner), weighted by a Gaussian of σ = r / 2, leaving out the junction's own blurred centre (within
//! 0.4 r, where gradients are not orthogonal to q − c: OpenCV's zero zone). It stops when c moves less than
//! 0.005 px (at most 20 rounds); a corner whose refinement walks off more than r / 2 from the
//! detector's position, or whose normal matrix is singular, keeps the detector's position, and so
//! does every corner of a board whose squares are too small for the window to hold the edges'
//! gradients outside the zero zone (squares under ~12.5 px: a ring under 3 px).
//!
//! Pixel convention: lls's continuous coordinates (pixel (i, j) has centre (i + 0.5, j + 0.5)).

/// Standard deviation of the Gaussian the photograph is smoothed by before its gradients are
/// taken (px): a sharp edge's gradient is then wide enough to be sampled without bias.
const PRESMOOTH_PX: f64 = 1.0;

/// Radius of the zero zone, as a fraction of the window's half-width.
const ZERO_ZONE: f64 = 0.4;

/// The least width of the window's ring outside the zero zone (px): three σ of the smoothed
/// edge, so the ring holds each edge's whole gradient. Smaller squares keep the detector's position.
const MIN_ANNULUS_PX: f64 = 3.0 * PRESMOOTH_PX;

/// A separable Gaussian blur of standard deviation `sigma` px (kernel to ±3σ), edges clamped.
fn gaussian_blur(img: &[f64], w: usize, h: usize, sigma: f64) -> Vec<f64> {
    let r = (3.0 * sigma).ceil() as i64;
    let k: Vec<f64> = (-r..=r).map(|x| (-0.5 * (x as f64 / sigma).powi(2)).exp()).collect();
    let sum: f64 = k.iter().sum();
    let pass = |src: &[f64], horizontal: bool| -> Vec<f64> {
        (0..w * h)
            .map(|n| {
                let (i, j) = ((n % w) as i64, (n / w) as i64);
                (-r..=r)
                    .map(|o| {
                        let (a, b) = if horizontal {
                            ((i + o).clamp(0, w as i64 - 1), j)
                        } else {
                            (i, (j + o).clamp(0, h as i64 - 1))
                        };
                        k[(o + r) as usize] * src[b as usize * w + a as usize]
                    })
                    .sum::<f64>()
                    / sum
            })
            .collect()
    };
    pass(&pass(img, true), false)
}

/// A grey image smoothed by [`PRESMOOTH_PX`], for sub-pixel sampling.
struct Plane {
    w: usize,
    h: usize,
    v: Vec<f32>,
}

impl Plane {
    fn new(img: &image::GrayImage) -> Self {
        let (w, h) = (img.width() as usize, img.height() as usize);
        let raw: Vec<f64> = img.as_raw().iter().map(|&c| c as f64).collect();
        let v = gaussian_blur(&raw, w, h, PRESMOOTH_PX)
            .iter()
            .map(|&x| x as f32)
            .collect();
        Self { w, h, v }
    }

    /// Bilinear value at continuous position (x, y) (edges clamped).
    fn at(&self, x: f64, y: f64) -> f64 {
        let (fx, fy) = (x - 0.5, y - 0.5);
        let (x0, y0) = (fx.floor(), fy.floor());
        let (tx, ty) = (fx - x0, fy - y0);
        let px = |i: f64, j: f64| {
            let i = (i.max(0.0) as usize).min(self.w - 1);
            let j = (j.max(0.0) as usize).min(self.h - 1);
            self.v[j * self.w + i] as f64
        };
        let top = px(x0, y0) * (1.0 - tx) + px(x0 + 1.0, y0) * tx;
        let bottom = px(x0, y0 + 1.0) * (1.0 - tx) + px(x0 + 1.0, y0 + 1.0) * tx;
        top * (1.0 - ty) + bottom * ty
    }
}

/// Refines one corner starting at `c` with window half-width `r` (px); None when it fails.
fn refine_one(p: &Plane, c: [f64; 2], r: f64) -> Option<[f64; 2]> {
    // Samples every half pixel: a sharp edge's gradient is a few samples wide.
    let n = (2.0 * r).floor() as i32;
    let sigma = 0.5 * r;
    // The junction's own blurred centre, where gradients are not orthogonal to q − c, is left
    // out (OpenCV's "zero zone").
    let zero2 = (ZERO_ZONE * r).powi(2);
    let mut cur = c;
    for _ in 0..20 {
        let (mut a, mut b, mut d, mut bx, mut by) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for dj in -n..=n {
            for di in -n..=n {
                let (ox, oy) = (0.5 * di as f64, 0.5 * dj as f64);
                let (qx, qy) = (cur[0] + ox, cur[1] + oy);
                let gx = p.at(qx + 0.5, qy) - p.at(qx - 0.5, qy);
                let gy = p.at(qx, qy + 0.5) - p.at(qx, qy - 0.5);
                let d2 = ox * ox + oy * oy;
                if d2 < zero2 {
                    continue;
                }
                let w = (-0.5 * d2 / (sigma * sigma)).exp();
                let (gxx, gxy, gyy) = (w * gx * gx, w * gx * gy, w * gy * gy);
                a += gxx;
                b += gxy;
                d += gyy;
                bx += gxx * qx + gxy * qy;
                by += gxy * qx + gyy * qy;
            }
        }
        let det = a * d - b * b;
        if det.is_nan() || det <= 1e-9 * (a + d).powi(2) {
            return None;
        }
        let next = [(d * bx - b * by) / det, (a * by - b * bx) / det];
        let step = (next[0] - cur[0]).hypot(next[1] - cur[1]);
        cur = next;
        if (cur[0] - c[0]).hypot(cur[1] - c[1]) > 0.5 * r {
            return None;
        }
        if step < 0.005 {
            break;
        }
    }
    Some(cur)
}

/// Refines every corner of a `cols` × `rows` grid (index j · cols + i, None where not found) in
/// the grey photograph `img`, in place. Returns how many were refined (the others keep the
/// detector's position).
pub fn refine_corners(img: &image::GrayImage, corners: &mut [Option<[f64; 2]>], cols: usize) -> usize {
    let (w, h) = (img.width() as usize, img.height() as usize);
    if w < 3 || h < 3 || cols == 0 {
        return 0;
    }
    let p = Plane::new(img);
    let rows = corners.len() / cols;
    let start: Vec<Option<[f64; 2]>> = corners.to_vec();
    let mut refined = 0;
    for j in 0..rows {
        for i in 0..cols {
            let Some(c) = start[j * cols + i] else { continue };
            // The nearest grid neighbour found sets the window.
            let near = [(-1i64, 0i64), (1, 0), (0, -1), (0, 1)]
                .iter()
                .filter_map(|&(di, dj)| {
                    let (a, b) = (i as i64 + di, j as i64 + dj);
                    ((0..cols as i64).contains(&a) && (0..rows as i64).contains(&b))
                        .then(|| start[b as usize * cols + a as usize])
                        .flatten()
                })
                .map(|q| (q[0] - c[0]).hypot(q[1] - c[1]))
                .fold(f64::INFINITY, f64::min);
            let r = (0.4 * near).clamp(2.0, 8.0);
            if r * (1.0 - ZERO_ZONE) < MIN_ANNULUS_PX {
                continue;
            }
            if let Some(q) = refine_one(&p, c, r) {
                corners[j * cols + i] = Some(q);
                refined += 1;
            }
        }
    }
    refined
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An X-junction at continuous position `c`, its edges turned by `turn` and skewed (a
    /// perspective-like view), box-filtered over each pixel by 8 × 8 samples (an axis-aligned
    /// edge then lies on a multiple of 1/8 px: the cases put theirs there), then blurred.
    fn junction(c: [f64; 2], turn: f64, skew: f64, blur: f64) -> image::GrayImage {
        let (w, h) = (32usize, 32usize);
        let (e1, e2) = (
            [turn.cos(), turn.sin()],
            [
                (turn + std::f64::consts::FRAC_PI_2 + skew).cos(),
                (turn + std::f64::consts::FRAC_PI_2 + skew).sin(),
            ],
        );
        let mut lin = vec![0.0; w * h];
        for j in 0..h {
            for i in 0..w {
                let mut s = 0.0;
                for a in 0..8 {
                    for b in 0..8 {
                        let x = i as f64 + (a as f64 + 0.5) / 8.0 - c[0];
                        let y = j as f64 + (b as f64 + 0.5) / 8.0 - c[1];
                        let s1 = (x * e1[1] - y * e1[0]).signum();
                        let s2 = (x * e2[1] - y * e2[0]).signum();
                        s += if s1 * s2 > 0.0 { 0.9 } else { 0.1 };
                    }
                }
                lin[j * w + i] = s / 64.0;
            }
        }
        let lin = gaussian_blur(&lin, w, h, blur);
        image::GrayImage::from_raw(
            w as u32,
            h as u32,
            lin.iter().map(|v| (v * 255.0).round() as u8).collect(),
        )
        .unwrap()
    }

    #[test]
    fn refinement_finds_a_blurred_skewed_junction_to_a_fiftieth_of_a_pixel() {
        for (k, &(c, turn, skew, blur)) in [
            ([16.375, 15.75], 0.0, 0.0, 0.8),
            ([16.5, 16.125], 0.0, 0.0, 2.0),
            ([15.625, 16.5], 0.4, 0.5, 1.5),
            ([16.125, 16.875], -0.9, -0.6, 2.5),
        ]
        .iter()
        .enumerate()
        {
            let img = junction(c, turn, skew, blur);
            let mut corners = vec![Some([c[0] + 0.6, c[1] - 0.45])];
            // A lone corner: the window is the largest (8 px).
            assert_eq!(refine_corners(&img, &mut corners, 1), 1);
            let q = corners[0].unwrap();
            let err = (q[0] - c[0]).hypot(q[1] - c[1]);
            assert!(err < 0.02, "case {k}: {q:?} against {c:?}: {err:.4} px");
        }
    }
}
