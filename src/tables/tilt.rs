//! The lobe's shape for a tilted normal (paper §7.3; issue 26), for the refit.
//!
//! §7.3 refits a pixel with the diffuse lobe of its recovered normal; the specular statistics it
//! reads (∫_near S_α, ∫ S_α and σ over the window, eq. 2–4) stay the untilted surface's. For a
//! sharp lobe that is not enough: a normal tilted by a few degrees moves the lobe by more than
//! its width, and its σ in τ changes with where it lands, so the σ → α look-up reads the wrong α
//! (−20 … +25 % at 6° for α 0.05 on the relief target). Here the §7.2 perturbed tables, which
//! hold these statistics at the untilted normal and at ±δ about x and z, give each of them per α
//! as a quadratic in (n_x, n_z) through those five points (no cross term); the refit scales the
//! pixel's own (untilted, finely sampled) table by the ratio tilted / untilted of that model.
//! Tilts beyond 2δ are read at 2δ (the quadratic is not extrapolated further).

use super::normal::NormalTables;
use crate::Vec3;

/// Per α entry of the perturbed tables: the ratio of the tilted lobe's (∫_near, ∫, σ) to the
/// untilted one's, for one pixel and normal.
#[derive(Clone, Debug, PartialEq)]
pub struct TiltShape {
    alphas: Vec<f64>,
    ratios: Vec<[f64; 3]>,
}

impl TiltShape {
    /// The ratios (∫_near, ∫, σ) at roughness `alpha`, linear between the tables' α entries.
    pub fn ratio(&self, alpha: f64) -> [f64; 3] {
        let idx = super::table::alpha_index(&self.alphas, alpha);
        let k = (idx as usize).min(self.alphas.len() - 2);
        let f = idx - k as f64;
        let (a, b) = (self.ratios[k], self.ratios[k + 1]);
        std::array::from_fn(|q| a[q] + f * (b[q] - a[q]))
    }
}

impl NormalTables {
    /// The lobe's [`TiltShape`] at image point (u, v) for unit normal `n` (world frame).
    pub fn tilt_shape(&self, u: f64, v: f64, n: &Vec3) -> TiltShape {
        let w = self.weights(u, v, self.settings.alphas[0]);
        let (gw, _) = self.settings.grid;
        let s = self.delta_rad.sin();
        let (nx, nz) = (n.x.clamp(-2.0 * s, 2.0 * s), n.z.clamp(-2.0 * s, 2.0 * s));
        let ratios = (0..self.settings.alphas.len())
            .map(|k| {
                let mut st = [[0.0f64; 3]; 5];
                for (di, dj, wgt) in [
                    (0, 0, (1.0 - w.tx) * (1.0 - w.ty)),
                    (1, 0, w.tx * (1.0 - w.ty)),
                    (0, 1, (1.0 - w.tx) * w.ty),
                    (1, 1, w.tx * w.ty),
                ] {
                    let a = &self.shapes[(w.iy + dj) * gw + w.ix + di][k];
                    for (i, q) in (0..5).flat_map(|i| (0..3).map(move |q| (i, q))) {
                        st[i][q] += wgt * a[i][q];
                    }
                }
                std::array::from_fn(|q| {
                    let quad = |t: f64, plus: f64, minus: f64| {
                        t * (plus - minus) / (2.0 * s) + t * t * (plus + minus - 2.0 * st[0][q]) / (2.0 * s * s)
                    };
                    let tilted = st[0][q] + quad(nx, st[1][q], st[2][q]) + quad(nz, st[3][q], st[4][q]);
                    if st[0][q] > 0.0 && tilted > 0.0 {
                        tilted / st[0][q]
                    } else {
                        1.0
                    }
                })
            })
            .collect();
        TiltShape {
            alphas: self.settings.alphas.clone(),
            ratios,
        }
    }
}

/// The running trapezoid integral of `f` on a grid of step `step` (0 at the first entry).
pub(super) fn running_integral(f: &[f64], step: f64) -> Vec<f32> {
    let mut acc = 0.0;
    let mut out = Vec::with_capacity(f.len());
    out.push(0.0);
    for w in f.windows(2) {
        acc += 0.5 * (w[0] + w[1]) * step;
        out.push(acc as f32);
    }
    out
}

impl NormalTables {
    /// How the means of S_α over the residual's `bins.len()` equal bins of τ ∈ [−a, 2] change
    /// when the normal tilts to `n` (tilted − untilted, the same quadratic model as
    /// [`NormalTables::tilt_shape`]), at image point (u, v) and roughness `alpha`, into `bins`.
    pub fn bin_shift(&self, u: f64, v: f64, n: &Vec3, alpha: f64, a: f64, bins: &mut [f64]) {
        let w = self.weights(u, v, alpha);
        let (gw, _) = self.settings.grid;
        let (s, st) = (self.delta_rad.sin(), &self.settings);
        let (nx, nz) = (n.x.clamp(-2.0 * s, 2.0 * s), n.z.clamp(-2.0 * s, 2.0 * s));
        // The model's weight on each of the five normals' lobes, less the untilted one.
        let q = |t: f64| (t / (2.0 * s), t * t / (2.0 * s * s));
        let ((xa, xb), (za, zb)) = (q(nx), q(nz));
        let coef = [-2.0 * xb - 2.0 * zb, xa + xb, xb - xa, za + zb, zb - za];
        let cum = |c: &[f32], tau: f64| {
            let last = c.len() - 1;
            let x = ((tau - st.tau_min) / st.tau_step).clamp(0.0, last as f64);
            let i = (x as usize).min(last - 1);
            let f = x - i as f64;
            c[i] as f64 + f * (c[i + 1] as f64 - c[i] as f64)
        };
        let width = (2.0 + a) / bins.len() as f64;
        bins.fill(0.0);
        for (di, dj, wgt) in [
            (0, 0, (1.0 - w.tx) * (1.0 - w.ty)),
            (1, 0, w.tx * (1.0 - w.ty)),
            (0, 1, (1.0 - w.tx) * w.ty),
            (1, 1, w.tx * w.ty),
        ] {
            let anchor = &self.cumulative[(w.iy + dj) * gw + w.ix + di];
            for (ka, wa) in [(w.k, 1.0 - w.fa), (w.k + 1, w.fa)] {
                for (c, &cf) in anchor[ka].iter().zip(&coef) {
                    let g = wgt * wa * cf / width;
                    if g == 0.0 {
                        continue;
                    }
                    for (b, o) in bins.iter_mut().enumerate() {
                        let (t0, t1) = (-a + b as f64 * width, -a + (b + 1) as f64 * width);
                        *o += g * (cum(c, t1) - cum(c, t0));
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::capture::{LightRig, Pass};

    /// The untilted normal reads ratio 1; a normal tilted by δ about either axis reads the
    /// perturbed table's own statistics over the untilted ones (the quadratic passes through
    /// its five points); a tilt beyond 2δ reads as 2δ.
    #[test]
    fn the_model_passes_through_the_perturbed_tables() {
        let (cam, base) = crate::capture::test_rig(-300.0, 600);
        let n = crate::capture::light::across_dir(15f64.to_radians());
        let pass = Pass {
            beta_rad: 15f64.to_radians(),
            light_xz_mm: (0..600)
                .map(|i| [n.x * (i as f64 - 300.0), n.z * (i as f64 - 300.0)])
                .collect(),
            ..base
        };
        let nt = NormalTables::render(&cam, &LightRig::default(), &pass, 0.0, 5.0, crate::brdf::Model::Ward).unwrap();
        let (u, v) = (0.0, 0.0); // an anchor: no interpolation between anchors
        let flat = nt.tilt_shape(u, v, &Vec3::y());
        assert!(flat.ratios.iter().flatten().all(|&r| r == 1.0));
        let s = nt.delta_rad.sin();
        let mut checked = 0;
        for (i, normal) in [(1, Vec3::new(s, 1.0, 0.0)), (4, Vec3::new(0.0, 1.0, -s))] {
            let shape = nt.tilt_shape(u, v, &normal);
            for (k, r) in shape.ratios.iter().enumerate() {
                let st = &nt.shapes[0][k];
                for q in 0..3 {
                    // The model's tilted value against the perturbed table's, to the rounding
                    // of the five values it combines (a near window the lobe tilts into from
                    // nothing has a ratio of ~0/0; it reads 1).
                    let scale = st.iter().map(|p| p[q].abs()).fold(0.0, f64::max);
                    if st[0][q] > 0.0 && r[q] != 1.0 {
                        let err = (r[q] * st[0][q] - st[i][q]).abs();
                        checked += 1;
                        assert!(
                            err <= 1e-12 * scale,
                            "α {k} stat {q}: {} vs {}",
                            r[q] * st[0][q],
                            st[i][q]
                        );
                    }
                }
            }
        }
        // Every α's ∫ and σ at least, in both tilts.
        assert!(checked >= 4 * nt.settings.alphas.len(), "{checked}");
        // The bins: nothing for the untilted normal; at a tilt of δ, the perturbed lobe's bin
        // means less the untilted one's.
        let mut bins = vec![1.0; 12];
        nt.bin_shift(u, v, &Vec3::y(), 0.1, 0.3, &mut bins);
        assert!(bins.iter().all(|&b| b == 0.0));
        let (k, width) = (4, 2.3 / 12.0);
        nt.bin_shift(u, v, &Vec3::new(s, 1.0, 0.0), nt.settings.alphas[k], 0.3, &mut bins);
        let c = &nt.cumulative[0][k];
        let at = |i: usize, tau: f64| {
            let x = (tau - nt.settings.tau_min) / nt.settings.tau_step;
            let j = x as usize;
            c[i][j] as f64 + (x - j as f64) * (c[i][j + 1] as f64 - c[i][j] as f64)
        };
        for (b, got) in bins.iter().enumerate() {
            let (t0, t1) = (-0.3 + b as f64 * width, -0.3 + (b + 1) as f64 * width);
            let want = (at(1, t1) - at(1, t0) - at(0, t1) + at(0, t0)) / width;
            assert!(
                (got - want).abs() < 1e-9 + 1e-6 * want.abs(),
                "bin {b}: {got} vs {want}"
            );
        }
        let far = nt.tilt_shape(u, v, &Vec3::new(0.5, 1.0, 0.0));
        assert_eq!(far, nt.tilt_shape(u, v, &Vec3::new(2.0 * s, 1.0, 0.0)));
    }
}
