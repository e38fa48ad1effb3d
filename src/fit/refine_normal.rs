//! Weighted least-squares refinement of a pixel of a fit with normals (issue 24 §2; paper
//! §7.2–7.3), and its covariance: the flat refinement of [`super::refine`] with the pixel's
//! passes fitted together and the normal's two tilt components among the parameters.
//!
//! The normal's own fit is off ([`FIT_NORMAL`], with the figures): the reflectance is refined
//! for the map's normal, with the lobe tilted as below. Its σ are computed but not written
//! ([`WRITE_SIGMA`]: not calibrated; the measured coverage and its two causes there).
//!
//! Parameters θ: ρ_d and ρ_s per channel, the α index, n_x and n_z (the unit normal
//! n = (n_x, √(1 − n_x² − n_z²), n_z), world frame); ρ_d alone and the normal for a
//! diffuse-only pixel. The normal is fitted where two passes at distinct β see the pixel (§7.2:
//! one pass does not determine both components); elsewhere (one pass, or the laser's normals
//! alone) it stays the map's and the fit is of the reflectance for that normal. Model of pass
//! p's bin b, channel c:
//!
//! y_pbc = ρ_d,c n·V_pb + ρ_s,c r_p(α, n) S_pb(α, δ_p(n)),
//!
//! - V_pb: the tables' diffuse vector averaged over the bin as the frames sample it
//!   (`BinModel::diffuse_vec_bins`): the Lambertian lobe of the normal, exact while the tube is
//!   above the tangent plane (§7.3's D′);
//! - δ_p(n) = ∂μ/∂n_x n_x + ∂μ/∂n_z n_z: the lobe's shift in τ, from §7.2's linear model of the
//!   lobe mean μ (the perturbed tables, `tables::normal`), read at the start's α;
//! - r_p(α, n): the tilted lobe's integral over the untilted one's, from the same tables'
//!   quadratic in (n_x, n_z) (`tables::tilt`, read at 2δ beyond it).
//!
//! The lobe is thus moved and scaled, not reshaped: a tilt's change of the lobe's width (the
//! perturbed tables' σ ratio) is left out. Weights, the Levenberg–Marquardt steps, the sandwich
//! covariance and the noise samples are those of [`super::refine`], summed over the passes
//! (their noise is independent). The normal's σ map ([`angle_sigma_deg`]) is the 1σ of an
//! isotropic error of the same 95 % radius as the 2 × 2 covariance of (n_x, n_z).

mod pixel;
pub(super) use pixel::refine_pixel;

use super::bin_model::{BinModel, Lobes};
use super::noise::{NoiseModel, NoiseSample};
use super::refine::{dot, invert, mask_of, solve_linear, solve_tridiagonal, F16_ROUNDING, MAX_K};
use crate::tables::alpha_at;
use crate::tables::normal::NormalTables;
use crate::Vec3;

/// Whether the normal is fitted (else every pixel keeps the map's normal, §7.2's blended with
/// the laser's, and has no normal σ). Off: measured on the noisy manuscript (1 % noise, 160×120,
/// `tests/uncertainty.rs`), the fitted normal was worse than the map's (median error 0.27° against
/// 0.12° on vellum, 0.69° against 0.20° on ink, 0.16° against 0.16° on gold) and its σ far below
/// its error (the truth within the 95 % radius for 21 %, 25 % and 1 % of the pixels): the tilt's
/// model (a shifted and scaled lobe, not reshaped) is not yet accurate to the noise.
pub(super) const FIT_NORMAL: bool = false;

/// Whether a fit with normals writes its σ maps. Off: they are not calibrated (issue 24 §2's
/// target, ±2σ holding the truth for 93–97 % of each material's valid pixels, is missed), so
/// writing them would be a wrong answer; the refined values are written. Measured on the noisy
/// manuscript (80×60, two passes at ±15° and the laser, 1 % photon-like and 0.1 % read noise,
/// seed 25; `cargo test --test e2e uncertainty::uncertainties_are_calibrated_on_the_noisy_manuscript
/// -- --ignored --nocapture` with this on), per material ρ_d / ρ_s / α: ±2σ coverage, RMS error
/// over RMS σ, median error / σ:
///
/// | material | coverage | RMS err / RMS σ | median err / σ |
/// |---|---|---|---|
/// | diffuse strip | 88 % / – / – | 0.88 | −0.10 |
/// | vellum | 84 / 75 / 93 % | 1.72 / 2.93 / 1.88 | −0.59 / +0.26 / +0.38 |
/// | ink | 98 / 77 / 59 % | 0.82 / 1.59 / 2.29 | −0.02 / −1.13 / −1.27 |
/// | gold (α 0.07) | 97 / 16 / 2 % | 0.98 / 5.01 / 44.7 | −0.12 / −4.07 / +19.8 |
///
/// (On the refinement's tables, `TableSettings::refined`, and the simulator's Gauss–Legendre
/// nodes across the tube; the flat test card is calibrated on the same.) Two model errors, not
/// the noise, make it (the same capture without noise has the same errors against the noisy
/// fit's σ: gold 4.9 / 44.9 × σ, vellum ρ_s 2.6 × σ; the §7.2 normal's clean error on the gold
/// is 0.16° median):
/// - the map's normal is held fixed and its own error is not in the σ. Its error (median
///   0.09–0.16°, but p90 1.2° on vellum and 1.8° on the diffuse strip, the §7.2 estimate's
///   tails) moves ρ_d, ρ_s and α. With the true normal put in instead (a diagnosis-only
///   change, not kept) vellum's coverage is 92 / 89 / 94 %, RMS/σ 1.71 / 1.41 / 1.25, the
///   diffuse strip's 94 %, ink's 98 / 93 / 89 %;
/// - the sharp gold lobe is biased with the true normal too (α 35 × σ RMS, ρ_d −3.8 σ median,
///   coverage 23 / 26 / 6 %): the tables' lobe at α 0.07 (their tube quadrature, issue 20's
///   −9 % on the specular strip at the default 32 × 4 panels) and its tilt model (moved and
///   scaled, not reshaped) are off by far more than the noise.
///
/// Neither is noise, so no noise-only covariance can hold it. A χ²/dof scaling was not
/// measured: a wrong fixed normal is partly absorbed by ρ_s and α, so the residual need not
/// show it. What would hold it: the normal's
/// covariance propagated into the reflectance's (needs a calibrated σ of §7.2's normal, which
/// its p90 tails do not have yet) and tables exact at sharp α. The flat path
/// (`fit::refine_pass`) differs in both: its normal is +y, known exactly, and on the
/// refinement's tables (`TableSettings::refined`) its ρ_d, ρ_s and α are calibrated (93–97 %).
pub(super) const WRITE_SIGMA: bool = false;

/// Parameters: ρ_d r g b, ρ_s r g b, α index, n_x, n_z.
pub(super) const NP: usize = 9;
/// θ of [`NormalProblem`].
pub(super) type NParams = [f64; NP];
const IDX: usize = 6;
const NX: usize = 7;
const NZ: usize = 8;
/// Most Levenberg–Marquardt steps, and the relative χ² gain that ends them (as `refine`).
const MAX_STEPS: usize = 12;
const SETTLED: f64 = 1e-6;
/// Finite-difference steps of r_p in the normal's components and in the α index.
const H_NORMAL: f64 = 1e-4;
const H_INDEX: f64 = 1e-3;

/// How pass p's lobe follows the normal: §7.2's perturbed tables at the pixel.
pub(super) struct Tilt<'a> {
    /// The pass's perturbed tables.
    pub(super) nt: &'a NormalTables,
    /// The pixel's image point.
    pub(super) uv: (f64, f64),
    /// ∂μ/∂n_x, ∂μ/∂n_z at the start's α.
    pub(super) grad: [f64; 2],
}

/// One pass of the pixel.
pub(super) struct NormalPass<'a> {
    /// Observed bin means, r g b per bin, unit-irradiance units.
    pub(super) y: [f64; 3 * MAX_K],
    /// Bit b set: bin b holds a mean.
    pub(super) covered: u64,
    /// Calibration scale per channel.
    pub(super) scale: [f64; 3],
    /// The bins' model (D unscaled).
    pub(super) model: BinModel<'a>,
    /// The diffuse vector's bin means V_x, V_y, V_z.
    pub(super) dvec: [[f64; MAX_K]; 3],
    /// The lobe's tilt (None: the lobe stays the untilted tables', as §7.3 without them).
    pub(super) tilt: Option<Tilt<'a>>,
}

/// A pixel's passes fitted together.
pub(super) struct NormalProblem<'a> {
    /// Bins per pass.
    pub(super) k: usize,
    /// The passes that see the pixel.
    pub(super) passes: Vec<NormalPass<'a>>,
    /// Whether a specular lobe is fitted.
    pub(super) specular: bool,
    /// Whether the normal is fitted (else it stays the start's).
    pub(super) fit_normal: bool,
    /// The tables' α entries.
    pub(super) alphas: &'a [f64],
}

/// One pass's lobes at θ, with r_p and its derivatives and the diffuse lobe of the normal.
struct PassState {
    lobes: Lobes,
    /// r, ∂r/∂index, ∂r/∂n_x, ∂r/∂n_z.
    r: [f64; 4],
    /// n·V per bin, and its derivatives in n_x and n_z.
    dn: [[f64; MAX_K]; 3],
    /// δ's gradient (0 without a tilt).
    grad: [f64; 2],
}

/// A bin covariance per pass and channel (diagonal, entries (b − 1, b)).
type Weights = Vec<[([f64; MAX_K], [f64; MAX_K]); 3]>;

/// χ², A = JᵀWJ and JᵀW r.
struct Eval {
    chi2: f64,
    a: [[f64; NP]; NP],
    grad: [f64; NP],
}

/// The unit normal of θ.
fn normal_of(t: &NParams) -> Vec3 {
    Vec3::new(t[NX], (1.0 - t[NX] * t[NX] - t[NZ] * t[NZ]).max(1e-6).sqrt(), t[NZ])
}

impl NormalProblem<'_> {
    /// The parameters fitted, in order.
    fn active(&self) -> Vec<usize> {
        let mut a = vec![0, 1, 2];
        if self.specular {
            a.extend([3, 4, 5, IDX]);
        }
        if self.fit_normal {
            a.extend([NX, NZ]);
        }
        a
    }

    /// Observations: covered bins × 3 over the passes.
    fn n_obs(&self) -> usize {
        let bins = |q: &NormalPass| (q.covered & mask_of(self.k)).count_ones() as usize;
        3 * self.passes.iter().map(bins).sum::<usize>()
    }

    /// r_p(α, n) at roughness `alpha` and normal `n` (1 without a tilt).
    fn ratio(&self, q: &NormalPass, alpha: f64, n: &Vec3) -> f64 {
        match &q.tilt {
            Some(t) if self.specular => t.nt.tilt_shape(t.uv.0, t.uv.1, n).ratio(alpha)[1],
            _ => 1.0,
        }
    }

    fn state(&self, q: &NormalPass, t: &NParams) -> PassState {
        let n = normal_of(t);
        let grad = match &q.tilt {
            Some(tl) if self.specular => tl.grad,
            _ => [0.0; 2],
        };
        let idx = if self.specular { t[IDX] } else { f64::NAN };
        let lobes = q.model.lobes(idx, grad[0] * n.x + grad[1] * n.z);
        let mut r = [1.0, 0.0, 0.0, 0.0];
        if self.specular && q.tilt.is_some() {
            let last = (self.alphas.len() - 1) as f64;
            let alpha = alpha_at(self.alphas, t[IDX]);
            r[0] = self.ratio(q, alpha, &n);
            let h = if t[IDX] + H_INDEX <= last { H_INDEX } else { -H_INDEX };
            r[1] = (self.ratio(q, alpha_at(self.alphas, t[IDX] + h), &n) - r[0]) / h;
            r[2] = (self.ratio(q, alpha, &Vec3::new(n.x + H_NORMAL, n.y, n.z)) - r[0]) / H_NORMAL;
            r[3] = (self.ratio(q, alpha, &Vec3::new(n.x, n.y, n.z + H_NORMAL)) - r[0]) / H_NORMAL;
        }
        let mut dn = [[0.0; MAX_K]; 3];
        let v = &q.dvec;
        for b in 0..self.k {
            dn[0][b] = n.x * v[0][b] + n.y * v[1][b] + n.z * v[2][b];
            dn[1][b] = v[0][b] - n.x / n.y * v[1][b];
            dn[2][b] = v[2][b] - n.z / n.y * v[1][b];
        }
        PassState { lobes, r, dn, grad }
    }

    /// Channel `ch`'s model bins at θ and its Jacobian columns (all NP).
    fn model(&self, st: &PassState, t: &NParams, ch: usize, m: &mut [f64; MAX_K], jac: &mut [[f64; MAX_K]; NP]) {
        let (rd, rs) = (t[ch], if self.specular { t[3 + ch] } else { 0.0 });
        let l = &st.lobes.bins;
        let [r, r_i, r_x, r_z] = st.r;
        for b in 0..self.k {
            jac.iter_mut().for_each(|col| col[b] = 0.0);
            let s = if self.specular { l[1][b] } else { 0.0 };
            m[b] = rd * st.dn[0][b] + rs * r * s;
            jac[ch][b] = st.dn[0][b];
            if self.specular {
                jac[3 + ch][b] = r * s;
                jac[IDX][b] = rs * (r * l[2][b] + r_i * s);
            }
            jac[NX][b] = rd * st.dn[1][b] + rs * (r_x * s + r * l[3][b] * st.grad[0]);
            jac[NZ][b] = rd * st.dn[2][b] + rs * (r_z * s + r * l[3][b] * st.grad[1]);
        }
    }

    /// Pass `q`'s bin covariance of channel `ch` under `noise` at θ's model `st`.
    fn covariance(
        &self,
        q: &NormalPass,
        st: &PassState,
        t: &NParams,
        noise: &NoiseModel,
        ch: usize,
    ) -> ([f64; MAX_K], [f64; MAX_K]) {
        let rs = if self.specular { t[3 + ch] * st.r[0] } else { 0.0 };
        let (diag, mut off) = q
            .model
            .covariance(&st.lobes, (t[ch], rs), q.scale[ch], noise, F16_ROUNDING);
        let cov = |b: usize| (q.covered >> b) & 1 == 1;
        for (b, o) in off.iter_mut().enumerate().take(self.k) {
            if !(b > 0 && cov(b - 1) && cov(b)) {
                *o = 0.0;
            }
        }
        (diag, off)
    }

    /// The bins' covariances at θ under `noise` (the fit's weights).
    fn weights(&self, t: &NParams, noise: &NoiseModel) -> Weights {
        let cov = |q: &NormalPass| {
            let st = self.state(q, t);
            [0, 1, 2].map(|ch| self.covariance(q, &st, t, noise, ch))
        };
        self.passes.iter().map(cov).collect()
    }

    /// χ², A and the gradient at θ with the weights `w`; with `truth`, the sandwich's meat
    /// JᵀW C W J (C under `truth` at θ) in `a` instead of A.
    fn evaluate(&self, t: &NParams, w: &Weights, truth: Option<&NoiseModel>) -> Eval {
        let act = self.active();
        let mut e = Eval {
            chi2: 0.0,
            a: [[0.0; NP]; NP],
            grad: [0.0; NP],
        };
        let (mut m, mut jac) = ([0.0; MAX_K], [[0.0; MAX_K]; NP]);
        for (q, wq) in self.passes.iter().zip(w) {
            let st = self.state(q, t);
            for (ch, (diag, off)) in wq.iter().enumerate() {
                self.model(&st, t, ch, &mut m, &mut jac);
                let solve = |x: &[f64]| solve_tridiagonal(self.k, q.covered, diag, off, x);
                let mut r = [0.0; MAX_K];
                for (b, v) in r.iter_mut().enumerate().take(self.k) {
                    if (q.covered >> b) & 1 == 1 {
                        *v = q.y[3 * b + ch] - m[b];
                    }
                }
                let wr = solve(&r);
                e.chi2 += dot(&r, &wr, self.k);
                let mut wj = [[0.0; MAX_K]; NP];
                for &i in &act {
                    wj[i] = solve(&jac[i]);
                    e.grad[i] += dot(&jac[i], &wr, self.k);
                }
                let truth_cov = truth.map(|n| self.covariance(q, &st, t, n, ch));
                for &i in &act {
                    for &j in &act {
                        e.a[i][j] += match &truth_cov {
                            None => dot(&jac[i], &wj[j], self.k),
                            Some((cd, co)) => quad_form(self.k, q.covered, cd, co, &wj[i], &wj[j]),
                        };
                    }
                }
            }
        }
        e
    }
}

/// uᵀ C v over the covered bins, C tridiagonal (`diag`, entries (b − 1, b) `off`).
fn quad_form(k: usize, covered: u64, diag: &[f64], off: &[f64], u: &[f64], v: &[f64]) -> f64 {
    let mut s = 0.0;
    for b in (0..k).filter(|&b| (covered >> b) & 1 == 1) {
        s += diag[b] * u[b] * v[b];
        if b > 0 {
            s += off[b] * (u[b] * v[b - 1] + u[b - 1] * v[b]);
        }
    }
    s
}

/// The active block of `a` (and of `g`), compact.
fn gather(act: &[usize], a: &[[f64; NP]; NP], g: &[f64; NP]) -> ([[f64; NP]; NP], [f64; NP]) {
    let (mut ac, mut gc) = ([[0.0; NP]; NP], [0.0; NP]);
    for (i, &pi) in act.iter().enumerate() {
        gc[i] = g[pi];
        for (j, &pj) in act.iter().enumerate() {
            ac[i][j] = a[pi][pj];
        }
    }
    (ac, gc)
}

/// The result of [`solve`].
pub(super) struct NormalSolution {
    /// The fitted parameters.
    pub(super) theta: NParams,
    /// Observations and parameters fitted.
    pub(super) n: usize,
    pub(super) p: usize,
}

/// Levenberg–Marquardt from `start` with the bins weighed by `weights` at the start's model;
/// None when there are no more observations than parameters. `limit`: the largest |n_x|, |n_z|.
pub(super) fn solve(pb: &NormalProblem, start: &NParams, weights: &NoiseModel, limit: f64) -> Option<NormalSolution> {
    let act = pb.active();
    let (p, n) = (act.len(), pb.n_obs());
    if n <= p {
        return None;
    }
    let w = pb.weights(start, weights);
    let (mut theta, mut cur) = (*start, pb.evaluate(start, &w, None));
    let mut lambda = 1e-3;
    let last = (pb.alphas.len() - 1) as f64;
    for _ in 0..MAX_STEPS {
        let (mut a, g) = gather(&act, &cur.a, &cur.grad);
        (0..p).for_each(|i| a[i][i] *= 1.0 + lambda);
        let Some(step) = solve_linear(&a, &g, p) else {
            lambda *= 10.0;
            continue;
        };
        let mut trial = theta;
        for (i, &pi) in act.iter().enumerate() {
            trial[pi] += step[i];
        }
        trial[IDX] = trial[IDX].clamp(0.0, last);
        trial[NX] = trial[NX].clamp(-limit, limit);
        trial[NZ] = trial[NZ].clamp(-limit, limit);
        let next = pb.evaluate(&trial, &w, None);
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
    Some(NormalSolution { theta, n, p })
}

/// The covariance of [`solve`]'s estimate `theta` (weights from `start` under `weights`) when
/// the bins' noise is `truth`: A⁻¹ (JᵀW C W J) A⁻¹ (A⁻¹ when the two agree). None: singular.
pub(super) fn covariance(
    pb: &NormalProblem,
    theta: &NParams,
    start: &NParams,
    weights: &NoiseModel,
    truth: &NoiseModel,
) -> Option<[[f64; NP]; NP]> {
    let act = pb.active();
    let p = act.len();
    let w = pb.weights(start, weights);
    let (a, _) = gather(&act, &pb.evaluate(theta, &w, None).a, &[0.0; NP]);
    let inv = invert(&a, p)?;
    let cov = if weights == truth {
        inv
    } else {
        let (meat, _) = gather(&act, &pb.evaluate(theta, &w, Some(truth)).a, &[0.0; NP]);
        let mul = |x: &[[f64; NP]; NP], y: &[[f64; NP]; NP]| {
            let mut o = [[0.0; NP]; NP];
            for i in 0..p {
                for j in 0..p {
                    o[i][j] = (0..p).map(|q| x[i][q] * y[q][j]).sum();
                }
            }
            o
        };
        mul(&mul(&inv, &meat), &inv)
    };
    let mut out = [[0.0; NP]; NP];
    for (i, &pi) in act.iter().enumerate() {
        for (j, &pj) in act.iter().enumerate() {
            out[pi][pj] = cov[i][j];
        }
    }
    Some(out)
}

impl NormalProblem<'_> {
    /// Per pass, the RMS of y − model at θ over its covered bins; each bin's noise sample
    /// (`fit::noise`: the model in camera units and e² σ²(m) / var_b under `noise`, times
    /// `dof`) through `each`.
    pub(super) fn residuals(
        &self,
        t: &NParams,
        noise: &NoiseModel,
        dof: f64,
        each: &mut dyn FnMut(NoiseSample),
    ) -> Vec<f64> {
        let (mut m, mut jac) = ([0.0; MAX_K], [[0.0; MAX_K]; NP]);
        let mut rms = Vec::with_capacity(self.passes.len());
        for q in &self.passes {
            let st = self.state(q, t);
            let (mut sum, mut count) = (0.0, 0usize);
            for ch in 0..3 {
                self.model(&st, t, ch, &mut m, &mut jac);
                let (diag, _) = self.covariance(q, &st, t, noise, ch);
                let k = q.scale[ch];
                for b in (0..self.k).filter(|&b| (q.covered >> b) & 1 == 1) {
                    let e = q.y[3 * b + ch] - m[b];
                    (sum, count) = (sum + e * e, count + 1);
                    let scaled = e * e / diag[b] * noise.variance(k * m[b]) * dof;
                    each(NoiseSample {
                        model: k * m[b],
                        scaled_square: scaled,
                    });
                }
            }
            rms.push(if count == 0 { 0.0 } else { (sum / count as f64).sqrt() });
        }
        rms
    }
}

/// √(−2 ln 0.05): the 95 % radius of an isotropic 2-D Gaussian in units of its σ.
pub const RAYLEIGH_95: f64 = 2.447_746_830_680_816;

/// The 1σ of the normal's angle, degrees, from the covariance of (n_x, n_z) (radians²): σ of
/// the isotropic 2-D Gaussian with the same 95 % radius, so that the angle lies within
/// [`RAYLEIGH_95`] σ with probability 0.95 whatever the covariance's shape (for an isotropic
/// one σ is each component's; `docs/maps-format.md`). NaN when not positive definite.
pub fn angle_sigma_deg(cxx: f64, cxz: f64, czz: f64) -> f64 {
    let (tr, det) = (cxx + czz, cxx * czz - cxz * cxz);
    let disc = (0.25 * tr * tr - det).max(0.0).sqrt();
    let (l1, l2) = (0.5 * tr + disc, 0.5 * tr - disc);
    if !(l1 > 0.0 && l2 >= 0.0) {
        return f64::NAN;
    }
    let c = radius95_squared((l2 / l1).sqrt());
    (l1 * c).sqrt() / RAYLEIGH_95 * 180.0 / std::f64::consts::PI
}

/// Entries of the table of [`radius95_squared`].
const RADIUS_TABLE: usize = 65;

/// R² with P(z₁² + s² z₂² ≤ R²) = 0.95 (z standard normal, 0 ≤ s ≤ 1): a table over s, linear
/// between entries, computed once. P = 1 − (1/2π) ∫ exp(−R² / (2 (cos² φ + s² sin² φ))) dφ, the
/// polar form (a smooth periodic integrand: the trapezoid rule), R² by bisection.
fn radius95_squared(s: f64) -> f64 {
    static TABLE: std::sync::OnceLock<Vec<f64>> = std::sync::OnceLock::new();
    let t = TABLE.get_or_init(|| {
        (0..RADIUS_TABLE)
            .map(|i| {
                let s = i as f64 / (RADIUS_TABLE - 1) as f64;
                let q = (s * s).max(1e-8);
                let outside = |c: f64| {
                    let n = 4096;
                    let sum: f64 = (0..n)
                        .map(|k| {
                            let phi = std::f64::consts::TAU * (k as f64 + 0.5) / n as f64;
                            let (sn, cs) = phi.sin_cos();
                            (-c / (2.0 * (cs * cs + q * sn * sn))).exp()
                        })
                        .sum();
                    sum / n as f64
                };
                let (mut lo, mut hi) = (1.0, 8.0);
                for _ in 0..50 {
                    let mid = 0.5 * (lo + hi);
                    (lo, hi) = if outside(mid) > 0.05 { (mid, hi) } else { (lo, mid) };
                }
                0.5 * (lo + hi)
            })
            .collect()
    });
    let x = s.clamp(0.0, 1.0) * (RADIUS_TABLE - 1) as f64;
    let i = (x as usize).min(RADIUS_TABLE - 2);
    t[i] + (x - i as f64) * (t[i + 1] - t[i])
}
