//! The model side of the residual map: D and S_α averaged over the accumulator's fixed τ bins
//! at every anchor (`fit::accumulate` takes the trace's means over the same bins).

use super::anchors::{Corners, TableSet};
use super::table::ReflectanceTable;

impl TableSet {
    /// The means of D and of each S_α over the `bins` equal bins of τ ∈ [−a, 2] at every anchor
    /// (the accumulator's residual bins: `fit::accumulate`), from the running integrals.
    pub fn bin_lobes(&self, a: f64, bins: usize) -> BinLobes {
        let s = &self.settings;
        let row = s.alphas.len() + 1;
        let cum = |t: &ReflectanceTable, tau: f64, j: usize| {
            let last = s.tau_count - 1;
            let x = ((tau - s.tau_min) / s.tau_step).clamp(0.0, last as f64);
            let i = (x as usize).min(last - 1);
            let f = x - i as f64;
            let c = &t.cumulative;
            c[i * row + j] as f64 + f * (c[(i + 1) * row + j] as f64 - c[i * row + j] as f64)
        };
        let width = (2.0 + a) / bins as f64;
        let mut means = Vec::with_capacity(self.anchors.len() * bins * row);
        for t in &self.anchors {
            for j in 0..row {
                for b in 0..bins {
                    let (t0, t1) = (-a + b as f64 * width, -a + (b + 1) as f64 * width);
                    means.push(((cum(t, t1, j) - cum(t, t0, j)) / width) as f32);
                }
            }
        }
        BinLobes {
            bins,
            row,
            alphas: s.alphas.len(),
            means,
        }
    }
}

/// Means of D and S_α over fixed bins of τ at each anchor of a [`TableSet`]
/// ([`TableSet::bin_lobes`]): the model side of the residual map.
#[derive(Clone, Debug)]
pub struct BinLobes {
    bins: usize,
    row: usize,
    alphas: usize,
    /// `means[(anchor · row + j) · bins + b]`: j = 0 D, j = 1 + k S_{α_k} (a lobe's bins side
    /// by side).
    means: Vec<f32>,
}

impl BinLobes {
    /// Mean D and S_α over every bin at a pixel into `d` and `s` (one entry per bin, each
    /// written: two arrays, not pairs, so that the loops over bins are vectorised; corners from
    /// [`TableSet::corners`]; α at fractional index `alpha_index`, NaN for no lobe: S left 0).
    pub fn means_into(&self, corners: &Corners, alpha_index: f64, d: &mut [f64], s: &mut [f64]) {
        let with_lobe = alpha_index.is_finite();
        let (k, fa) = if with_lobe {
            let k = (alpha_index as usize).min(self.alphas - 2);
            (k, alpha_index - k as f64)
        } else {
            (0, 0.0)
        };
        let (d, s) = (&mut d[..self.bins], &mut s[..self.bins]);
        d.fill(0.0);
        s.fill(0.0);
        for &(a, wgt) in corners {
            if wgt == 0.0 {
                continue;
            }
            let lobe = |j: usize| &self.means[(a * self.row + j) * self.bins..(a * self.row + j + 1) * self.bins];
            for (o, &x) in d.iter_mut().zip(lobe(0)) {
                *o += wgt * x as f64;
            }
            if with_lobe {
                for ((o, &s0), &s1) in s.iter_mut().zip(lobe(1 + k)).zip(lobe(2 + k)) {
                    *o += wgt * ((1.0 - fa) * s0 as f64 + fa * s1 as f64);
                }
            }
        }
    }
}
