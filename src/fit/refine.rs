//! Weighted least-squares refinement of one pixel's pass (issue 24 §2), after the moment
//! estimate of §6.2–6.3 ([`super::flat`]), and its covariance.
//!
//! The data are the pass's residual bins (`fit::accumulate`: the trace's exact means over K
//! equal bins of τ ∈ [−a, 2], f16), divided by the calibration scale; the model is
//! y_bc = ρ_d,c D_b + ρ_s,c S_b(α, δ) with D_b and S_b the tables' lobes sampled at the frames
//! and averaged over the same bins as the data ([`super::bin_model`]). Parameters:
//! ρ_d and ρ_s per channel, the α index and δ (8; 3 for a diffuse-only pixel, ρ_d alone).
//!
//! Deviation from the paper (which stops at the moments): δ, a shift of the specular lobe in τ,
//! is fitted too, because a normal tilted from the tables' +y moves the lobe (§7.2 reads the
//! normal from that shift) and a lobe fitted at the wrong place is a biased lobe.
//!
//! Weights: a bin's variance is its frames' noise σ²(k x_f) (k the calibration scale, x_f the
//! model at the frame) summed with their hat weights, plus the f16 rounding of the stored mean;
//! neighbouring bins share the frames their hats straddle, so the covariance is tridiagonal
//! ([`BinModel::covariance`]), solved exactly (Thomas). The estimate is Levenberg–Marquardt from the moment estimate with the
//! weights of the start (`weights`); its covariance is the sandwich A⁻¹ (JᵀW C W J) A⁻¹ with
//! A = JᵀWJ and C the covariance under `truth` (the noise estimated from the data), which is
//! A⁻¹ when the two agree.

use super::bin_model::{BinModel, Lobes};
use super::noise::NoiseModel;

/// Most parameters of a fit.
pub const P: usize = 8;
/// Most residual bins (the accumulator's).
pub const MAX_K: usize = 64;
/// Relative rounding of an f16 bin mean, as a standard deviation (half an ulp of 2⁻¹⁰, uniform).
pub(super) const F16_ROUNDING: f64 = 2.8e-4;
/// Most Levenberg–Marquardt steps.
const MAX_STEPS: usize = 10;
/// A step that lowers χ² by less than this fraction ends the fit (its parameters move by far
/// less than their σ).
const SETTLED: f64 = 1e-6;
/// Largest shift δ of the lobe, τ units.
pub const MAX_SHIFT: f64 = 0.3;

/// One pixel's pass: its bins and what the model needs.
pub struct PassProblem<'a> {
    /// Bins K.
    pub k: usize,
    /// Observed bin means, r g b per bin, unit-irradiance units (divided by `scale`).
    pub y: &'a [f64],
    /// Bit b set: bin b holds a mean.
    pub covered: u64,
    /// Calibration scale per channel (camera units per unit of reflectance).
    pub scale: [f64; 3],
    /// The bins' model.
    pub model: &'a BinModel<'a>,
    /// Whether a specular lobe is fitted (else ρ_d alone).
    pub specular: bool,
    /// Whether the lobe's shift δ is fitted (else δ stays at the start's).
    pub shift: bool,
}

/// Parameters: ρ_d r g b, ρ_s r g b, α index, δ.
pub type Params = [f64; P];

/// A bin covariance per channel: diagonal and sub-diagonal.
pub(super) type WeightCov = [([f64; MAX_K], [f64; MAX_K]); 3];

/// The result of [`solve`].
#[derive(Clone, Copy, Debug)]
pub struct Solution {
    /// The fitted parameters.
    pub theta: Params,
    /// Weighted χ² at the solution (under the start's weights).
    pub chi2: f64,
    /// Observations (covered bins × 3).
    pub n: usize,
    /// Parameters fitted.
    pub p: usize,
}

/// What one evaluation gives: χ², the normal matrix A = JᵀWJ and the gradient JᵀW r.
struct Eval {
    chi2: f64,
    a: [[f64; P]; P],
    grad: [f64; P],
}

impl PassProblem<'_> {
    /// Parameters fitted: 8 with the lobe and its shift, 7 without the shift, 3 diffuse-only.
    pub fn params(&self) -> usize {
        if self.specular {
            if self.shift {
                P
            } else {
                P - 1
            }
        } else {
            3
        }
    }

    /// Observations: covered bins × 3.
    pub fn n_obs(&self) -> usize {
        3 * (self.covered & mask_of(self.k)).count_ones() as usize
    }

    /// The model's bin values of channel `ch` at `theta` and its Jacobian columns.
    fn model(&self, theta: &Params, lobes: &Lobes, ch: usize, m: &mut [f64], jac: &mut [[f64; MAX_K]; P]) {
        let (rd, rs) = (theta[ch], theta[3 + ch]);
        let l = &lobes.bins;
        for b in 0..self.k {
            let s = if self.specular { l[1][b] } else { 0.0 };
            m[b] = rd * l[0][b] + rs * s;
            for col in jac.iter_mut() {
                col[b] = 0.0;
            }
            jac[ch][b] = l[0][b];
            if self.specular {
                jac[3 + ch][b] = s;
                jac[6][b] = rs * l[2][b];
                jac[7][b] = rs * l[3][b];
            }
        }
    }

    /// The lobes at `theta` (none for a diffuse-only fit).
    fn lobes(&self, theta: &Params) -> Lobes {
        let idx = if self.specular { theta[6] } else { f64::NAN };
        self.model.lobes(idx, theta[7])
    }

    /// The tridiagonal covariance of channel `ch`'s bins under `noise` at `theta`.
    fn covariance(&self, noise: &NoiseModel, theta: &Params, lobes: &Lobes, ch: usize) -> ([f64; MAX_K], [f64; MAX_K]) {
        let rs = if self.specular { theta[3 + ch] } else { 0.0 };
        let (diag, mut off) = self
            .model
            .covariance(lobes, (theta[ch], rs), self.scale[ch], noise, F16_ROUNDING);
        for b in 0..self.k {
            if !(b > 0 && self.is_covered(b - 1) && self.is_covered(b)) {
                off[b] = 0.0;
            }
        }
        (diag, off)
    }

    pub(super) fn is_covered(&self, b: usize) -> bool {
        (self.covered >> b) & 1 == 1
    }

    /// The bins' covariance per channel at `wmodel` under `weights` (the fit's weights).
    pub(super) fn weights(&self, wmodel: &Params, weights: &NoiseModel) -> WeightCov {
        let wlobe = self.lobes(wmodel);
        [0, 1, 2].map(|ch| self.covariance(weights, wmodel, &wlobe, ch))
    }

    /// χ², A and the gradient at `theta` with the bins' covariance `w` ([`Self::weights`]).
    fn evaluate(&self, theta: &Params, w: &WeightCov) -> Eval {
        let p = self.params();
        let lobe = self.lobes(theta);
        let mut e = Eval {
            chi2: 0.0,
            a: [[0.0; P]; P],
            grad: [0.0; P],
        };
        let (mut m, mut jac) = ([0.0; MAX_K], [[0.0; MAX_K]; P]);
        for ch in 0..3 {
            self.model(theta, &lobe, ch, &mut m, &mut jac);
            let (diag, off) = &w[ch];
            let mut r = [0.0; MAX_K];
            for b in 0..self.k {
                r[b] = if self.is_covered(b) {
                    self.y[3 * b + ch] - m[b]
                } else {
                    0.0
                };
            }
            let wr = self.solve_cov(diag, off, &r);
            let mut wj = [[0.0; MAX_K]; P];
            for i in 0..p {
                wj[i] = self.solve_cov(diag, off, &jac[i]);
            }
            e.chi2 += dot(&r, &wr, self.k);
            for i in 0..p {
                e.grad[i] += dot(&jac[i], &wr, self.k);
                for j in 0..=i {
                    let v = dot(&jac[i], &wj[j], self.k);
                    e.a[i][j] += v;
                    if i != j {
                        e.a[j][i] += v;
                    }
                }
            }
        }
        e
    }

    /// χ² at `theta` with the bins weighed by `noise` at `theta`'s own model (the two-lobe
    /// rule's test of the one-lobe fit, `fit::two_lobe`).
    pub fn chi2_under(&self, theta: &Params, noise: &NoiseModel) -> f64 {
        self.evaluate(theta, &self.weights(theta, noise)).chi2
    }

    /// Σ⁻¹ x over the covered bins ([`solve_tridiagonal`]).
    pub(super) fn solve_cov(&self, diag: &[f64], off: &[f64], x: &[f64]) -> [f64; MAX_K] {
        solve_tridiagonal(self.k, self.covered, diag, off, x)
    }
}

/// Σ⁻¹ x over the `covered` bins of `k` (Σ tridiagonal with diagonal `diag` and entries
/// (b − 1, b) `off`: Thomas's algorithm; uncovered bins 0).
pub(super) fn solve_tridiagonal(k: usize, covered: u64, diag: &[f64], off: &[f64], x: &[f64]) -> [f64; MAX_K] {
    let is_covered = |b: usize| (covered >> b) & 1 == 1;
    let mut out = [0.0; MAX_K];
    let (mut cp, mut dp) = ([0.0; MAX_K], [0.0; MAX_K]);
    let mut prev: Option<usize> = None;
    for b in 0..k {
        if !is_covered(b) {
            prev = None;
            continue;
        }
        let (lower, den) = match prev {
            Some(q) => (off[b], diag[b] - off[b] * cp[q]),
            None => (0.0, diag[b]),
        };
        let next = if b + 1 < k && is_covered(b + 1) {
            off[b + 1]
        } else {
            0.0
        };
        cp[b] = next / den;
        dp[b] = (x[b] - lower * prev.map_or(0.0, |q| dp[q])) / den;
        prev = Some(b);
    }
    for b in (0..k).rev() {
        if is_covered(b) {
            let after = if b + 1 < k && is_covered(b + 1) {
                out[b + 1]
            } else {
                0.0
            };
            out[b] = dp[b] - cp[b] * after;
        }
    }
    out
}

pub(super) fn dot(a: &[f64], b: &[f64], k: usize) -> f64 {
    a[..k].iter().zip(&b[..k]).map(|(x, y)| x * y).sum()
}

pub(super) fn mask_of(k: usize) -> u64 {
    if k >= 64 {
        u64::MAX
    } else {
        (1u64 << k) - 1
    }
}

/// Levenberg–Marquardt from `start` (the moment estimate: ρ_d, ρ_s, α index, δ = 0) with the
/// bins weighed by `weights` at the start's model; None when the problem has no more
/// observations than parameters or the normal matrix is singular.
pub fn solve(pb: &PassProblem, start: &Params, weights: &NoiseModel, alpha_last: f64) -> Option<Solution> {
    let (p, n) = (pb.params(), pb.n_obs());
    if n <= p {
        return None;
    }
    let mut theta = *start;
    let w = pb.weights(start, weights);
    let mut cur = pb.evaluate(&theta, &w);
    let mut lambda = 1e-3;
    for _ in 0..MAX_STEPS {
        let mut a = cur.a;
        for (i, row) in a.iter_mut().enumerate().take(p) {
            row[i] *= 1.0 + lambda;
        }
        let Some(step) = solve_linear(&a, &cur.grad, p) else {
            lambda *= 10.0;
            continue;
        };
        let mut trial = theta;
        for i in 0..p {
            trial[i] += step[i];
        }
        if pb.specular {
            trial[6] = trial[6].clamp(0.0, alpha_last);
            trial[7] = if pb.shift {
                trial[7].clamp(-MAX_SHIFT, MAX_SHIFT)
            } else {
                start[7]
            };
        }
        let next = pb.evaluate(&trial, &w);
        if next.chi2.is_finite() && next.chi2 <= cur.chi2 {
            let gain = cur.chi2 - next.chi2;
            (theta, cur) = (trial, next);
            lambda = (lambda / 3.0).max(1e-9);
            if gain <= SETTLED * cur.chi2.max(1e-300) {
                break;
            }
        } else {
            lambda *= 4.0;
            if lambda > 1e8 {
                break;
            }
        }
    }
    Some(Solution {
        theta,
        chi2: cur.chi2,
        n,
        p,
    })
}

/// Covariance of the estimate `theta` of [`solve`] (its weights from `start` under `weights`)
/// when the bins' noise is `truth`: the sandwich of the module docs. None when singular.
pub fn covariance(
    pb: &PassProblem,
    theta: &Params,
    start: &Params,
    weights: &NoiseModel,
    truth: &NoiseModel,
) -> Option<[[f64; P]; P]> {
    let p = pb.params();
    let w = pb.weights(start, weights);
    let a = pb.evaluate(theta, &w).a;
    let inv = invert(&a, p)?;
    if weights == truth {
        return Some(inv);
    }
    let meat = pb.meat(theta, &w, truth);
    let mut out = [[0.0; P]; P];
    let mut tmp = [[0.0; P]; P];
    for i in 0..p {
        for j in 0..p {
            tmp[i][j] = (0..p).map(|q| inv[i][q] * meat[q][j]).sum();
        }
    }
    for i in 0..p {
        for j in 0..p {
            out[i][j] = (0..p).map(|q| tmp[i][q] * inv[q][j]).sum();
        }
    }
    Some(out)
}

impl PassProblem<'_> {
    /// JᵀW C W J: W the fit's weights `w`, C from `theta`'s model under `truth`.
    fn meat(&self, theta: &Params, w: &WeightCov, truth: &NoiseModel) -> [[f64; P]; P] {
        let p = self.params();
        let lobe = self.lobes(theta);
        let mut out = [[0.0; P]; P];
        let (mut m, mut jac) = ([0.0; MAX_K], [[0.0; MAX_K]; P]);
        for ch in 0..3 {
            self.model(theta, &lobe, ch, &mut m, &mut jac);
            let (wd, wo) = &w[ch];
            let (cd, co) = self.covariance(truth, theta, &lobe, ch);
            let mut u = [[0.0; MAX_K]; P];
            for i in 0..p {
                u[i] = self.solve_cov(wd, wo, &jac[i]);
            }
            for i in 0..p {
                for j in 0..p {
                    let mut s = 0.0;
                    for b in 0..self.k {
                        if !self.is_covered(b) {
                            continue;
                        }
                        s += cd[b] * u[i][b] * u[j][b];
                        if b > 0 {
                            s += co[b] * (u[i][b] * u[j][b - 1] + u[i][b - 1] * u[j][b]);
                        }
                    }
                    out[i][j] += s;
                }
            }
        }
        out
    }

    /// Per-channel residuals y − model at `theta` over the covered bins: (Σ e², count) for the
    /// residual map; and through `each(m, e² / σ²(m))` each bin's model value m (camera units)
    /// and its squared residual in units of its variance per unit noise variance at m (for the
    /// noise estimate: `each` gets m and e² σ²(m) / var_b, var_b the bin's variance under
    /// `noise`).
    pub fn residuals(&self, theta: &Params, noise: &NoiseModel, each: &mut dyn FnMut(f64, f64)) -> (f64, usize) {
        let lobe = self.lobes(theta);
        let (mut m, mut jac) = ([0.0; MAX_K], [[0.0; MAX_K]; P]);
        let (mut sum, mut count) = (0.0, 0);
        for ch in 0..3 {
            self.model(theta, &lobe, ch, &mut m, &mut jac);
            let (diag, _) = self.covariance(noise, theta, &lobe, ch);
            let k = self.scale[ch];
            for b in (0..self.k).filter(|&b| self.is_covered(b)) {
                let e = self.y[3 * b + ch] - m[b];
                sum += e * e;
                count += 1;
                let v_at_m = noise.variance(k * m[b]);
                each(k * m[b], e * e / diag[b] * v_at_m);
            }
        }
        (sum, count)
    }
}

/// x with A x = b for the leading p × p block (Gaussian elimination, partial pivoting); None
/// when singular.
pub(super) fn solve_linear<const N: usize>(a: &[[f64; N]; N], b: &[f64; N], p: usize) -> Option<[f64; N]> {
    let mut m = *a;
    let mut x = *b;
    for col in 0..p {
        let piv = (col..p).max_by(|&i, &j| m[i][col].abs().total_cmp(&m[j][col].abs()))?;
        if m[piv][col].is_nan() || m[piv][col].abs() <= 1e-300 {
            return None;
        }
        m.swap(col, piv);
        x.swap(col, piv);
        for r in col + 1..p {
            let f = m[r][col] / m[col][col];
            for c in col..p {
                m[r][c] -= f * m[col][c];
            }
            x[r] -= f * x[col];
        }
    }
    for col in (0..p).rev() {
        let s: f64 = (col + 1..p).map(|c| m[col][c] * x[c]).sum();
        x[col] = (x[col] - s) / m[col][col];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// The inverse of the leading p × p block; None when singular.
pub(super) fn invert<const N: usize>(a: &[[f64; N]; N], p: usize) -> Option<[[f64; N]; N]> {
    let mut out = [[0.0; N]; N];
    for j in 0..p {
        let mut e = [0.0; N];
        e[j] = 1.0;
        let col = solve_linear(a, &e, p)?;
        for i in 0..p {
            out[i][j] = col[i];
        }
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_solve_and_inverse() {
        let mut a = [[0.0; P]; P];
        for (i, row) in a.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = if i == j { 4.0 } else { 1.0 / (1.0 + (i + j) as f64) };
            }
        }
        let inv = invert(&a, P).unwrap();
        for i in 0..P {
            for j in 0..P {
                let v: f64 = (0..P).map(|q| a[i][q] * inv[q][j]).sum();
                assert!((v - if i == j { 1.0 } else { 0.0 }).abs() < 1e-12);
            }
        }
        let mut sing = [[0.0; P]; P];
        sing[0][0] = 1.0;
        assert!(invert(&sing, 2).is_none());
    }
}
