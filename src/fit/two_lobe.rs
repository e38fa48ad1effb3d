//! Two specular lobes per pixel (issue 24 §2; the paper's §9: a pixel mixing sharp and dull
//! materials "fits to a broad lobe" with a false off-specular rim, and "fitting mixed specular
//! models in regions of high specular variance" is left open). `lls fit --lobes 2`.
//!
//! The model of a pass's residual bins becomes y_bc = ρ_d,c D_b + ρ_s1,c S_b(α1) + ρ_s2,c S_b(α2)
//! (the tables' lobes sampled and binned as the data are, [`super::bin_model`]): two α, two
//! ρ_s per channel (11 parameters against the one lobe's 7). Given (α1, α2) the model is linear
//! in the ρ, and S_b is linear in the α index between table entries, so the fit is a variable
//! projection: per channel the Gram matrix of D, every entry's S and y under the bins'
//! covariance is formed once; χ²(α1, α2) is then a 3 × 3 solve per channel (ρ_s ≥ 0: the
//! solve drops a lobe whose coefficient would be negative). The pair is found on the grid of
//! table entries (every [`GRID_STEP`]-th, lobes at least [`MIN_SEPARATION`] entries apart) and
//! refined by a pattern search on the fractional indices down to 1/64 of an entry. The one-lobe
//! model is the same profile with one lobe, minimised the same way, so the two χ² are nested.
//!
//! **The rule** (when the second lobe is kept), with the bins' covariance C from the noise
//! estimated from the capture ([`super::noise`]) at the one-lobe solution:
//! 1. the gate: the refined one-lobe fit's χ² exceeds the (1 − [`GATE`]) quantile of
//!    χ²(N − p) (N observations, p parameters): a residual the noise does not explain;
//! 2. the test: over the pixel's passes, Δχ² = Σ (χ²_one − χ²_two) exceeds the
//!    (1 − [`FALSE_ALARM`]) quantile of χ²(4 · passes) (each pass adds ρ_s2 per channel and α2):
//!    the likelihood-ratio test of one lobe against two at a false-alarm rate of 10⁻³.
//!
//! A pure pixel whose noise the model describes passes both at a rate below [`FALSE_ALARM`]
//! (the gate only skips work; the quantile is asymptotic: under one lobe α2 is not identified
//! and ρ_s2 ≥ 0 lies on a boundary, which move the true rate either way; the measured rate on
//! pure pixels is in `tests/two_lobe.rs`). A kept pixel gets [`crate::maps::mask::TWO_LOBES`]
//! (informational) and both lobes; the material maps hold the lobe of the larger mean ρ_s, the
//! second lobe map the other. Quantiles: Wilson–Hilferty's approximation of χ² (within 2 % of
//! the exact quantile from 4 degrees of freedom up).
//!
//! **Cost** (`tests/two_lobe.rs`, 64 × 48 × 200 frames, one pass, 2-core VM under load,
//! `LLS_TRACE_TIMES=1`): the refinement stage takes 0.2 CPU s with one lobe and 1.2 CPU s with
//! `--lobes 2`, which fitted two lobes at 1 469 or more of the 3 072 pixels (every mixed pixel,
//! and those at the bands' and strips' edges): at most 0.7 CPU ms per two-lobe fit, against
//! the one-lobe refinement's ~0.07 ms per pixel. A pixel the gate stops costs one more χ²
//! evaluation (about a tenth of its Levenberg–Marquardt fit). So `lls fit` defaults to one lobe.
//!
//! Deviations: the lobes are not shifted in τ (δ = 0, as the flat refinement's); no
//! uncertainties are estimated for a two-lobe pixel (its σ maps are NaN). Not yet: fits with
//! normals (the refinement does not run there, [`super::refine_pass`]), an in-memory banded fit
//! (`--rectify`) and `lls merge` (a banded fit with `--max-memory` writes the second lobe band
//! by band).

use super::noise::NoiseModel;
use super::refine::{Params, PassProblem, WeightCov, MAX_K};

/// The rule's false-alarm rate (step 2 of the module docs).
pub const FALSE_ALARM: f64 = 1e-3;
/// The gate's level (step 1 of the module docs).
pub const GATE: f64 = 1e-2;
/// Fewest table entries between the two lobes' α.
pub const MIN_SEPARATION: f64 = 1.0;
/// The pair grid's step, table entries.
const GRID_STEP: usize = 4;
/// The pattern search's smallest step, table entries.
const FINEST_STEP: f64 = 1.0 / 64.0;

/// One pass's two-lobe fit.
#[derive(Clone, Copy, Debug)]
pub struct PassLobes {
    /// ρ_d per channel.
    pub rho_d: [f64; 3],
    /// (ρ_s per channel, α index) of each lobe, the sharper (smaller α) first.
    pub lobes: [([f64; 3], f64); 2],
    /// χ² of the best one-lobe profile under the rule's covariance.
    pub chi2_one: f64,
    /// χ² of the two-lobe fit under the same covariance.
    pub chi2_two: f64,
    /// RMS of the two-lobe fit's residual over the covered bins, unit-irradiance units.
    pub rms: f64,
}

/// The (1 − p) quantile of χ² with `df` degrees of freedom (Wilson–Hilferty).
pub fn chi2_quantile(df: f64, p: f64) -> f64 {
    let z = normal_quantile(1.0 - p);
    let h = 2.0 / (9.0 * df);
    df * (1.0 - h + z * h.sqrt()).powi(3).max(0.0)
}

/// The standard normal's quantile (Acklam's rational approximation, relative error < 1.2e−9).
fn normal_quantile(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969683028665376e1,
        2.209460984245205e2,
        -2.759285104469687e2,
        1.383_577_518_672_69e2,
        -3.066479806614716e1,
        2.506628277459239,
    ];
    const B: [f64; 5] = [
        -5.447609879822406e1,
        1.615858368580409e2,
        -1.556989798598866e2,
        6.680131188771972e1,
        -1.328068155288572e1,
    ];
    const C: [f64; 6] = [
        -7.784894002430293e-3,
        -3.223964580411365e-1,
        -2.400758277161838,
        -2.549671010229528,
        4.374664141464968,
        2.938163982698783,
    ];
    const D: [f64; 4] = [
        7.784695709041462e-3,
        3.224671290700398e-1,
        2.445134137142996,
        3.754408661907416,
    ];
    let tail = |q: f64| {
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    if p < 0.02425 {
        tail((-2.0 * p.ln()).sqrt())
    } else if p > 1.0 - 0.02425 {
        -tail((-2.0 * (1.0 - p).ln()).sqrt())
    } else {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    }
}

/// Whether the refined one-lobe fit `theta` of `pb` leaves a residual the noise `truth` does
/// not explain (step 1 of the rule).
pub fn gate(pb: &PassProblem, theta: &Params, truth: &NoiseModel) -> bool {
    let (n, p) = (pb.n_obs(), pb.params());
    n > p + 4 && pb.chi2_under(theta, truth) > chi2_quantile((n - p) as f64, GATE)
}

/// Whether passes' fits `fits` keep the second lobe (step 2 of the rule).
pub fn keeps_second_lobe(fits: &[PassLobes]) -> bool {
    let delta: f64 = fits.iter().map(|f| f.chi2_one - f.chi2_two).sum();
    !fits.is_empty() && delta > chi2_quantile(4.0 * fits.len() as f64, FALSE_ALARM)
}

/// The profile of one pass: per channel the Gram matrix of [D, S_0 … S_{n−1}, y] under the
/// bins' covariance, and the raw lobes for the residual.
struct Profile {
    /// Table entries n.
    n: usize,
    /// Per channel, (n + 2)² entries, row-major.
    gram: [Vec<f64>; 3],
    /// D, then S of each entry, per bin.
    raw: Vec<[f64; MAX_K]>,
}

/// A lobe as a combination of table entries: (entry, weight) twice.
type Combo = [(usize, f64); 2];

fn combo(n: usize, x: f64) -> Combo {
    let e = (x.max(0.0) as usize).min(n - 2);
    let f = x - e as f64;
    [(e + 1, 1.0 - f), (e + 2, f)]
}

impl Profile {
    fn new(pb: &PassProblem, w: &WeightCov, n: usize) -> Self {
        let k = pb.k;
        let (d, s) = pb.model.entry_lobes();
        let raw: Vec<[f64; MAX_K]> = std::iter::once(d).chain(s).take(n + 1).collect();
        let m = n + 2;
        let gram = [0, 1, 2].map(|ch| {
            let (diag, off) = &w[ch];
            let mut y = [0.0; MAX_K];
            for (b, v) in y.iter_mut().enumerate().take(k) {
                if pb.is_covered(b) {
                    *v = pb.y[3 * b + ch];
                }
            }
            let vecs: Vec<&[f64; MAX_K]> = raw.iter().chain(std::iter::once(&y)).collect();
            let solved: Vec<[f64; MAX_K]> = vecs.iter().map(|v| pb.solve_cov(diag, off, &v[..])).collect();
            let mut g = vec![0.0; m * m];
            for i in 0..m {
                for j in 0..=i {
                    let v: f64 = (0..k).map(|b| vecs[i][b] * solved[j][b]).sum();
                    g[i * m + j] = v;
                    g[j * m + i] = v;
                }
            }
            g
        });
        Self { n, gram, raw }
    }

    /// Gram entry of two combinations (index n + 1 alone: y; 0 alone: D).
    fn g(&self, ch: usize, a: &Combo, b: &Combo) -> f64 {
        let m = self.n + 2;
        let g = &self.gram[ch];
        a.iter()
            .flat_map(|&(i, wi)| b.iter().map(move |&(j, wj)| wi * wj * g[i * m + j]))
            .sum()
    }

    /// χ² and the coefficients (ρ_d, ρ_s per lobe) of channel `ch` with the lobes `lobes`,
    /// each ρ_s ≥ 0 (a lobe whose coefficient would be negative is dropped).
    fn channel(&self, ch: usize, lobes: &[Combo]) -> (f64, [f64; 3]) {
        let d: Combo = [(0, 1.0), (0, 0.0)];
        let y: Combo = [(self.n + 1, 1.0), (0, 0.0)];
        let yy = self.g(ch, &y, &y);
        let mut best = (f64::INFINITY, [0.0; 3]);
        // Subsets of the lobes, the full set first.
        let subsets: &[&[usize]] = if lobes.len() == 2 {
            &[&[0, 1], &[0], &[1], &[]]
        } else {
            &[&[0], &[]]
        };
        for subset in subsets {
            let mut vars = [d; 3];
            for (v, &i) in vars[1..].iter_mut().zip(subset.iter()) {
                *v = lobes[i];
            }
            let q = 1 + subset.len();
            let mut a = [[0.0; 3]; 3];
            let mut rhs = [0.0; 3];
            for i in 0..q {
                rhs[i] = self.g(ch, &vars[i], &y);
                for j in 0..q {
                    a[i][j] = self.g(ch, &vars[i], &vars[j]);
                }
            }
            let Some(x) = solve3(&a, &rhs, q) else {
                continue;
            };
            if x[1..q].iter().any(|&v| v < 0.0) {
                continue;
            }
            let chi2 = yy - (0..q).map(|i| x[i] * rhs[i]).sum::<f64>();
            let mut c = [x[0], 0.0, 0.0];
            for (s, &i) in subset.iter().enumerate() {
                c[1 + i] = x[1 + s];
            }
            // The full set's unconstrained optimum is the constrained one when feasible.
            if subset.len() == lobes.len() {
                return (chi2, c);
            }
            if chi2 < best.0 {
                best = (chi2, c);
            }
        }
        best
    }

    /// χ² over the channels with lobes at the fractional indices `xs`.
    fn chi2(&self, xs: &[f64]) -> f64 {
        let mut lobes = [[(0, 0.0); 2]; 2];
        for (l, &x) in lobes.iter_mut().zip(xs) {
            *l = combo(self.n, x);
        }
        let lobes = &lobes[..xs.len()];
        (0..3).map(|ch| self.channel(ch, lobes).0).sum()
    }
}

/// x with A x = b for the leading q × q block (q ≤ 3; Gaussian elimination with pivoting).
fn solve3(a: &[[f64; 3]; 3], b: &[f64; 3], q: usize) -> Option<[f64; 3]> {
    let (mut m, mut x) = (*a, *b);
    let scale = (0..q).map(|i| a[i][i].abs()).fold(0.0, f64::max);
    for col in 0..q {
        let piv = (col..q).max_by(|&i, &j| m[i][col].abs().total_cmp(&m[j][col].abs()))?;
        if m[piv][col].is_nan() || m[piv][col].abs() <= 1e-12 * scale {
            return None;
        }
        m.swap(col, piv);
        x.swap(col, piv);
        for r in col + 1..q {
            let f = m[r][col] / m[col][col];
            for c in col..q {
                m[r][c] -= f * m[col][c];
            }
            x[r] -= f * x[col];
        }
    }
    for col in (0..q).rev() {
        let s: f64 = (col + 1..q).map(|c| m[col][c] * x[c]).sum();
        x[col] = (x[col] - s) / m[col][col];
    }
    x[..q].iter().all(|v| v.is_finite()).then_some(x)
}

/// Pattern search of `f` from `x` over points `ok` accepts, steps halving from `step` to
/// [`FINEST_STEP`].
fn pattern_search<const N: usize>(
    f: &dyn Fn(&[f64; N]) -> f64,
    ok: &dyn Fn(&[f64; N]) -> bool,
    mut x: [f64; N],
    mut step: f64,
) -> ([f64; N], f64) {
    let mut fx = f(&x);
    while step >= FINEST_STEP {
        let mut moved = false;
        for d in 0..N {
            for sign in [-1.0, 1.0] {
                let mut t = x;
                t[d] += sign * step;
                if ok(&t) {
                    let ft = f(&t);
                    if ft < fx {
                        (x, fx, moved) = (t, ft, true);
                    }
                }
            }
        }
        if !moved {
            step *= 0.5;
        }
    }
    (x, fx)
}

/// The two-lobe fit of pass `pb` with the bins weighed by `truth` at the one-lobe solution
/// `theta` (None: too few observations, or no lobe pair fits).
pub fn fit_pass(pb: &PassProblem, theta: &Params, truth: &NoiseModel, alpha_count: usize) -> Option<PassLobes> {
    let n = alpha_count;
    if n < 3 || pb.n_obs() <= 11 {
        return None;
    }
    let w = pb.weights(theta, truth);
    let prof = Profile::new(pb, &w, n);
    let last = (n - 1) as f64;
    // One lobe: the grid, then the pattern search (from the refined index too).
    let f1 = |x: &[f64; 1]| prof.chi2(x);
    let in1 = |x: &[f64; 1]| (0.0..=last).contains(&x[0]);
    let mut start1 = theta[6].clamp(0.0, last);
    let mut best1 = f1(&[start1]);
    for e in (0..n).step_by(GRID_STEP) {
        let v = f1(&[e as f64]);
        if v < best1 {
            (start1, best1) = (e as f64, v);
        }
    }
    let (x1, chi2_one) = pattern_search(&f1, &in1, [start1], GRID_STEP as f64);
    // Two lobes: the grid of pairs and the one lobe beside a neighbour, then the search.
    let f2 = |x: &[f64; 2]| prof.chi2(x);
    let in2 = |x: &[f64; 2]| x[0] >= 0.0 && x[1] <= last && x[1] - x[0] >= MIN_SEPARATION;
    let mut cands: Vec<[f64; 2]> = vec![[x1[0], (x1[0] + 1.0).min(last)], [(x1[0] - 1.0).max(0.0), x1[0]]];
    for i in (0..n).step_by(GRID_STEP) {
        for j in (i + GRID_STEP..n).step_by(GRID_STEP) {
            cands.push([i as f64, j as f64]);
        }
    }
    let start2 = cands
        .into_iter()
        .filter(|c| in2(c))
        .map(|c| (f2(&c), c))
        .min_by(|a, b| a.0.total_cmp(&b.0))?
        .1;
    let (x2, chi2_two) = pattern_search(&f2, &in2, start2, GRID_STEP as f64);
    Some(prof.result(x2, chi2_one, chi2_two.min(chi2_one), pb))
}

impl Profile {
    /// The fit at the lobe indices `x` with its χ² values and residual.
    fn result(&self, x: [f64; 2], chi2_one: f64, chi2_two: f64, pb: &PassProblem) -> PassLobes {
        let lobes = [combo(self.n, x[0]), combo(self.n, x[1])];
        let mut out = PassLobes {
            rho_d: [0.0; 3],
            lobes: [([0.0; 3], x[0]), ([0.0; 3], x[1])],
            chi2_one,
            chi2_two,
            rms: 0.0,
        };
        let (mut sum, mut count) = (0.0, 0usize);
        for ch in 0..3 {
            let c = self.channel(ch, &lobes).1;
            out.rho_d[ch] = c[0];
            out.lobes[0].0[ch] = c[1];
            out.lobes[1].0[ch] = c[2];
            for b in (0..pb.k).filter(|&b| pb.is_covered(b)) {
                let mut m = c[0] * self.raw[0][b];
                for (l, cm) in lobes.iter().zip(&c[1..]) {
                    m += cm * l.iter().map(|&(e, wt)| wt * self.raw[e][b]).sum::<f64>();
                }
                let e = pb.y[3 * b + ch] - m;
                sum += e * e;
                count += 1;
            }
        }
        out.rms = if count == 0 { 0.0 } else { (sum / count as f64).sqrt() };
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chi2_quantiles_match_tables() {
        // χ²(4) at 0.999: 18.467; χ²(29) at 0.99: 49.588; χ²(8) at 0.999: 26.124.
        for (df, p, exact) in [(4.0, 1e-3, 18.467), (29.0, 1e-2, 49.588), (8.0, 1e-3, 26.124)] {
            let q = chi2_quantile(df, p);
            assert!((q / exact - 1.0).abs() < 0.02, "χ²({df}) at {p}: {q} against {exact}");
        }
        assert!((normal_quantile(0.975) - 1.959964).abs() < 1e-6);
    }

    #[test]
    fn small_solves_and_combinations() {
        let a = [[4.0, 1.0, 0.5], [1.0, 3.0, 0.2], [0.5, 0.2, 2.0]];
        let x = solve3(&a, &[1.0, 2.0, 3.0], 3).unwrap();
        for i in 0..3 {
            let v: f64 = (0..3).map(|j| a[i][j] * x[j]).sum();
            assert!((v - [1.0, 2.0, 3.0][i]).abs() < 1e-12);
        }
        assert!(solve3(&[[1.0, 1.0, 0.0], [1.0, 1.0, 0.0], [0.0; 3]], &[1.0, 1.0, 0.0], 2).is_none());
        // Index 2.25 of 5 entries: entries 2 and 3 (offset by D's row) at 0.75 and 0.25.
        assert_eq!(combo(5, 2.25), [(3, 0.75), (4, 0.25)]);
        assert_eq!(combo(5, 4.0), [(4, 0.0), (5, 1.0)]);
    }
}
