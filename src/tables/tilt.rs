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
use std::cell::Cell;

/// Per α entry of the perturbed tables: the ratio of the tilted lobe's (∫_near, ∫, σ) to the
/// untilted one's, for one pixel and normal. An entry is computed when first read (a refit
/// reads a few of the entries, not all of them; issue 25 §0) and kept.
#[derive(Clone, Debug)]
pub struct TiltShape<'a> {
    tables: &'a NormalTables,
    /// The anchor cell of the pixel (column, row) and its bilinear weights.
    cell: (usize, usize, f64, f64),
    /// The normal's clamped x and z components, and sin δ.
    nx: f64,
    nz: f64,
    sin_d: f64,
    /// The ratios of each α entry (NaN: not computed yet).
    ratios: Ratios,
}

/// The most α entries whose ratios a [`TiltShape`] keeps in place (more: on the heap).
const INLINE_ENTRIES: usize = 32;

/// A [`TiltShape`]'s ratios, per α entry: in place for up to [`INLINE_ENTRIES`] entries (the
/// perturbed tables have 25), so a pixel's shape costs one allocation, not two.
// Large in place on purpose: the shape itself is boxed in its `PixelTable`.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug)]
enum Ratios {
    Inline([Cell<[f64; 3]>; INLINE_ENTRIES]),
    Heap(Vec<Cell<[f64; 3]>>),
}

impl Ratios {
    fn new(n: usize) -> Self {
        let unset = Cell::new([f64::NAN; 3]);
        match n <= INLINE_ENTRIES {
            true => Ratios::Inline(std::array::from_fn(|_| unset.clone())),
            false => Ratios::Heap(vec![unset; n]),
        }
    }
}

impl std::ops::Index<usize> for Ratios {
    type Output = Cell<[f64; 3]>;
    fn index(&self, k: usize) -> &Self::Output {
        match self {
            Ratios::Inline(a) => &a[k],
            Ratios::Heap(v) => &v[k],
        }
    }
}

impl PartialEq for TiltShape<'_> {
    /// The same tables, anchor cell and clamped normal (so the same ratios).
    fn eq(&self, o: &Self) -> bool {
        std::ptr::eq(self.tables, o.tables) && (self.cell, self.nx, self.nz) == (o.cell, o.nx, o.nz)
    }
}

impl TiltShape<'_> {
    /// The ratios (∫_near, ∫, σ) at roughness `alpha`, linear between the tables' α entries.
    pub fn ratio(&self, alpha: f64) -> [f64; 3] {
        let (k, f) = self.interval(alpha);
        std::array::from_fn(|q| {
            let (a, b) = (self.entry(k, q), self.entry(k + 1, q));
            a + f * (b - a)
        })
    }

    /// The ratio of σ alone at roughness `alpha` (`ratio(alpha)[2]`, computing no more).
    pub fn sigma_ratio(&self, alpha: f64) -> f64 {
        let (k, f) = self.interval(alpha);
        let (a, b) = (self.entry(k, 2), self.entry(k + 1, 2));
        a + f * (b - a)
    }

    /// The tables' α entries k, k + 1 around `alpha` and its fraction f between them.
    fn interval(&self, alpha: f64) -> (usize, f64) {
        let alphas = &self.tables.settings.alphas;
        let idx = super::table::alpha_index(alphas, alpha);
        let k = (idx as usize).min(alphas.len() - 2);
        (k, idx - k as f64)
    }

    /// Component `q` of α entry `k`'s ratios (computed once).
    fn entry(&self, k: usize, q: usize) -> f64 {
        let mut cached = self.ratios[k].get();
        if cached[q].is_nan() {
            cached[q] = self.compute(k, q);
            self.ratios[k].set(cached);
        }
        cached[q]
    }

    /// Component `q` of α entry `k`'s ratios: the five normals' statistic interpolated to the
    /// pixel, the quadratic in (n_x, n_z) through them, over the untilted value.
    fn compute(&self, k: usize, q: usize) -> f64 {
        let (ix, iy, tx, ty) = self.cell;
        let (gw, _) = self.tables.settings.grid;
        let s = self.sin_d;
        let mut st = [0.0f64; 5];
        for (di, dj, wgt) in [
            (0, 0, (1.0 - tx) * (1.0 - ty)),
            (1, 0, tx * (1.0 - ty)),
            (0, 1, (1.0 - tx) * ty),
            (1, 1, tx * ty),
        ] {
            let a = &self.tables.shapes[(iy + dj) * gw + ix + di][k];
            for (v, a) in st.iter_mut().zip(a) {
                *v += wgt * a[q];
            }
        }
        let quad = |t: f64, plus: f64, minus: f64| {
            t * (plus - minus) / (2.0 * s) + t * t * (plus + minus - 2.0 * st[0]) / (2.0 * s * s)
        };
        let tilted = st[0] + quad(self.nx, st[1], st[2]) + quad(self.nz, st[3], st[4]);
        if st[0] > 0.0 && tilted > 0.0 {
            tilted / st[0]
        } else {
            1.0
        }
    }
}

impl NormalTables {
    /// The lobe's [`TiltShape`] at image point (u, v) for unit normal `n` (world frame).
    pub fn tilt_shape(&self, u: f64, v: f64, n: &Vec3) -> TiltShape<'_> {
        let w = self.weights(u, v, self.settings.alphas[0]);
        let s = self.delta_rad.sin();
        let (nx, nz) = (n.x.clamp(-2.0 * s, 2.0 * s), n.z.clamp(-2.0 * s, 2.0 * s));
        TiltShape {
            tables: self,
            cell: (w.ix, w.iy, w.tx, w.ty),
            nx,
            nz,
            sin_d: s,
            ratios: Ratios::new(self.settings.alphas.len()),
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

/// Per anchor, α entry and normal of the perturbed tables: the integral of S_α over each of
/// the residual's `bins` equal bins of τ ∈ [−a, 2] (differences of the cumulative integrals at
/// the bin edges). The same for every pixel, so [`NormalTables::bin_shift`] finds them once.
#[derive(Clone, Debug)]
pub(super) struct BinSteps {
    /// The near window's half-width a and the bin count they are for.
    a: f64,
    bins: usize,
    /// Entry ((anchor · α entries + k) · 5 + normal) · bins + bin.
    steps: Vec<f64>,
}

impl NormalTables {
    /// The [`BinSteps`] for half-width `a` and `bins` bins.
    fn bin_steps_for(&self, a: f64, bins: usize) -> BinSteps {
        let st = &self.settings;
        let width = (2.0 + a) / bins as f64;
        let mut steps = Vec::with_capacity(self.cumulative.len() * st.alphas.len() * 5 * bins);
        let mut at_edges = vec![0.0f64; bins + 1];
        for c in self.cumulative.iter().flatten().flatten() {
            // The cumulative integral at the bin edges τ_e = −a + e·width, linear between entries.
            let last = c.len() - 1;
            for (e, v) in at_edges.iter_mut().enumerate() {
                let tau = -a + e as f64 * width;
                let x = ((tau - st.tau_min) / st.tau_step).clamp(0.0, last as f64);
                let i = (x as usize).min(last - 1);
                let f = x - i as f64;
                *v = c[i] as f64 + f * (c[i + 1] as f64 - c[i] as f64);
            }
            steps.extend(at_edges.windows(2).map(|e| e[1] - e[0]));
        }
        BinSteps { a, bins, steps }
    }

    /// How the means of S_α over the residual's `bins.len()` equal bins of τ ∈ [−a, 2] change
    /// when the normal tilts to `n` (tilted − untilted, the same quadratic model as
    /// [`NormalTables::tilt_shape`]), at image point (u, v) and roughness `alpha`, into `bins`.
    pub fn bin_shift(&self, u: f64, v: f64, n: &Vec3, alpha: f64, a: f64, bins: &mut [f64]) {
        let w = self.weights(u, v, alpha);
        let (gw, na) = (self.settings.grid.0, self.settings.alphas.len());
        let s = self.delta_rad.sin();
        let (nx, nz) = (n.x.clamp(-2.0 * s, 2.0 * s), n.z.clamp(-2.0 * s, 2.0 * s));
        // The model's weight on each of the five normals' lobes, less the untilted one.
        let q = |t: f64| (t / (2.0 * s), t * t / (2.0 * s * s));
        let ((xa, xb), (za, zb)) = (q(nx), q(nz));
        let coef = [-2.0 * xb - 2.0 * zb, xa + xb, xb - xa, za + zb, zb - za];
        let nb = bins.len();
        // Found once for the fit's (a, bin count); found here for any other.
        let cached = self.bin_steps.get_or_init(|| self.bin_steps_for(a, nb));
        let other;
        let steps = if cached.a.to_bits() == a.to_bits() && cached.bins == nb {
            &cached.steps
        } else {
            other = self.bin_steps_for(a, nb);
            &other.steps
        };
        let width = (2.0 + a) / nb as f64;
        bins.fill(0.0);
        for (di, dj, wgt) in [
            (0, 0, (1.0 - w.tx) * (1.0 - w.ty)),
            (1, 0, w.tx * (1.0 - w.ty)),
            (0, 1, (1.0 - w.tx) * w.ty),
            (1, 1, w.tx * w.ty),
        ] {
            let anchor = (w.iy + dj) * gw + w.ix + di;
            for (ka, wa) in [(w.k, 1.0 - w.fa), (w.k + 1, w.fa)] {
                for (i, &cf) in coef.iter().enumerate() {
                    let g = wgt * wa * cf / width;
                    if g == 0.0 {
                        continue;
                    }
                    let at = ((anchor * na + ka) * 5 + i) * nb;
                    for (o, &d) in bins.iter_mut().zip(&steps[at..at + nb]) {
                        *o += g * d;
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
        assert!((0..nt.settings.alphas.len()).all(|k| (0..3).all(|q| flat.entry(k, q) == 1.0)));
        let s = nt.delta_rad.sin();
        let mut checked = 0;
        for (i, normal) in [(1, Vec3::new(s, 1.0, 0.0)), (4, Vec3::new(0.0, 1.0, -s))] {
            let shape = nt.tilt_shape(u, v, &normal);
            for k in 0..nt.settings.alphas.len() {
                let r: [f64; 3] = std::array::from_fn(|q| shape.entry(k, q));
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
