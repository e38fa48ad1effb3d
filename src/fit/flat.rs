//! Per-pixel estimation of ρ_d, ρ_s and α for a flat surface (paper §6.2–6.3, eq. 2–4).
//!
//! The trace, divided by the calibration scale k (§6.2: k = l_standard / ρ_standard per unit of
//! the table's D), is modelled as J(τ) = ρ_d D(τ) + ρ_s S_α(τ). The paper's steps, done exactly:
//!
//! 1. ρ_d from the diffuse peak: the trace's integral over the near window τ ∈ [−a, a] divided by
//!    D's (a few frames around t_d instead of one sample, for noise);
//! 2. subtract ρ_d D and take the moments of what is left over τ ∈ [0, 2] (t_m ± Δ): sum, mean,
//!    deviation (eq. 2–4); the channels' moments are added before σ is taken, which is the
//!    energy-weighted mean the paper asks for (α shared by the channels, §5);
//! 3. α from the table's σ(α) (interpolated), ρ_s per channel from the sum over the table's sum.
//!
//! Deviation from the paper (`NOTES.md`: rough lobes reach t_d): the specular lobe's own share of
//! the near window, ρ_s ∫S_α, is subtracted before ρ_d is taken, and steps 1–3 are iterated until
//! ρ_d, ρ_s and α settle (a fixed-point solve of the joint model; for each α its linear part,
//! ρ_d and ρ_s, is solved in closed form and α is iterated by secant: [`fit_pixel_from`]).

use crate::maps::mask;
use crate::tables::table::{alpha_at, DiffuseStats, LobePair};
use crate::tables::PixelTable;

/// The calibrated observation of one pixel (unit-irradiance units, τ integrals).
#[derive(Clone, Copy, Debug)]
pub struct Observation {
    pub near: [f64; 3],
    pub m: [[f64; 3]; 3],
}

/// The fitted parameters of one pixel.
#[derive(Clone, Copy, Debug, Default)]
pub struct PixelFit {
    pub rho_d: [f64; 3],
    pub rho_s: [f64; 3],
    pub alpha: f64,
    /// Fractional index of α in the table (for evaluating the model); NaN without a lobe.
    pub alpha_index: f64,
    /// Mean τ of the diffuse-subtracted specular lobe, channels added (eq. 2; §7.2 uses it).
    pub mu: f64,
    pub flags: u32,
}

/// A [`PixelFit`] as kept between the passes and the refit (single precision, 40 bytes).
#[derive(Clone, Copy, Debug, Default)]
pub struct StoredFit {
    pub rho_d: [f32; 3],
    pub rho_s: [f32; 3],
    pub alpha: f32,
    pub alpha_index: f32,
    pub mu: f32,
    pub flags: u32,
}

impl From<PixelFit> for StoredFit {
    fn from(f: PixelFit) -> Self {
        Self {
            rho_d: f.rho_d.map(|v| v as f32),
            rho_s: f.rho_s.map(|v| v as f32),
            alpha: f.alpha as f32,
            alpha_index: f.alpha_index as f32,
            mu: f.mu as f32,
            flags: f.flags,
        }
    }
}

/// Settings of the estimator.
#[derive(Clone, Copy, Debug)]
pub struct EstimatorSettings {
    pub iterations: usize,
    /// Specular energy below which no lobe is fitted (Σ_c ρ_s,c).
    pub min_rho_s: f64,
}

impl Default for EstimatorSettings {
    fn default() -> Self {
        Self {
            iterations: 8,
            min_rho_s: 0.002,
        }
    }
}

/// Fits one pixel.
pub fn fit_pixel(obs: &Observation, table: &PixelTable, alphas: &[f64], s: &EstimatorSettings) -> PixelFit {
    fit_pixel_from(obs, table, &table.diffuse, alphas, s, None)
}

/// The next α index of the iteration x → g(x) from its last two steps: the secant root of
/// g(x) − x (the plain step converges only linearly, with a ratio of 0.1–0.3), kept within three
/// plain steps of the last one; the plain step g when there is no earlier one.
fn secant(previous: Option<(f64, f64)>, x: f64, g: f64) -> f64 {
    let Some((xp, gp)) = previous else { return g };
    let (h, hp) = (g - x, gp - xp);
    let den = h - hp;
    if den == 0.0 {
        return g;
    }
    let root = x - h * (x - xp) / den;
    let reach = 3.0 * h.abs();
    if root.is_finite() {
        root.clamp(x.min(g) - reach, x.max(g) + reach)
    } else {
        g
    }
}

/// What one fit needs: the observation, the pixel's tables, the diffuse lobe (the pixel's own,
/// or §7.3's D′ for its normal) and where the α iteration starts (an earlier estimate's index,
/// or None).
#[derive(Clone, Copy)]
pub struct FitInput<'t, 'a> {
    pub obs: &'t Observation,
    pub table: &'t PixelTable<'a>,
    pub diffuse: DiffuseStats,
    pub start_alpha_index: Option<f64>,
}

/// Fits one pixel with the given diffuse lobe (the refit of §7.3 passes D′ for the pixel's
/// normal), starting the fixed-point iteration from an earlier estimate's α index when given
/// (the refit starts from the first fit: same answer, fewer iterations).
///
/// The fixed point of steps 1–3 is solved with its linear part eliminated: for a given α the
/// two conditions ρ_d = (near − ρ_s ∫_near S_α) / ∫_near D and ρ_s = (m0 − ρ_d ∫_0^2 D) /
/// ∫_0^2 S_α are a 2 × 2 linear system per channel, solved in closed form, so only α is
/// iterated (through σ of the diffuse-subtracted moments). Alternating the two conditions
/// instead converges geometrically with the ratio of the lobes' overlaps, which for rough
/// lobes took more than the iteration budget.
pub fn fit_pixel_from(
    obs: &Observation,
    table: &PixelTable,
    diffuse: &DiffuseStats,
    alphas: &[f64],
    s: &EstimatorSettings,
    start_alpha_index: Option<f64>,
) -> PixelFit {
    let input = FitInput {
        obs,
        table,
        diffuse: *diffuse,
        start_alpha_index,
    };
    let mut run = FitRun::new(&input, s);
    while !run.done {
        run.step(&input, alphas);
    }
    run.finish(&input, s)
}

/// Two fits at once (two passes of one pixel), their steps taken in turn: the same results as
/// [`fit_pixel_from`] for each. A step is one long chain of dependent divisions and square
/// roots, so the processor runs one fit's step while the other's waits (the per-pixel stage's
/// CPU time −11 % at 3072 × 2048, maps bit-identical).
pub fn fit_two(
    a: Option<FitInput>,
    b: Option<FitInput>,
    alphas: &[f64],
    s: &EstimatorSettings,
) -> [Option<PixelFit>; 2] {
    let inputs = [a, b];
    let mut runs = inputs.map(|i| i.map(|i| FitRun::new(&i, s)));
    loop {
        let mut busy = false;
        for (run, input) in runs.iter_mut().zip(&inputs) {
            if let (Some(run), Some(input)) = (run.as_mut(), input) {
                if !run.done {
                    run.step(input, alphas);
                    busy = true;
                }
            }
        }
        if !busy {
            break;
        }
    }
    let mut out = [None, None];
    for ((o, run), input) in out.iter_mut().zip(runs).zip(&inputs) {
        if let (Some(run), Some(input)) = (run, input) {
            *o = Some(run.finish(input, s));
        }
    }
    out
}

/// The fits of `n` passes of one pixel, two at a time through [`fit_two`]: `input(i)` is pass
/// i's (None: nothing to fit there), and `out` receives one result per pass, in order.
pub fn fit_in_pairs<'t, 'a: 't>(
    n: usize,
    input: impl Fn(usize) -> Option<FitInput<'t, 'a>>,
    alphas: &[f64],
    s: &EstimatorSettings,
    out: &mut Vec<Option<PixelFit>>,
) {
    out.clear();
    for k in (0..n).step_by(2) {
        let second = if k + 1 < n { input(k + 1) } else { None };
        let pair = fit_two(input(k), second, alphas, s);
        out.extend(pair.into_iter().take(n - k));
    }
}

/// A fit in progress: the fixed-point iteration of [`fit_pixel_from`], one step at a time.
struct FitRun {
    fit: PixelFit,
    /// The α index being tried; None: no lobe (ρ_d from the near window alone).
    idx: Option<f64>,
    /// The previous α step (index tried, index it led to), for the secant.
    previous: Option<(f64, f64)>,
    steps_left: usize,
    done: bool,
    // What does not depend on α, once: 1 / ∫_near D, the numerators of ρ_s (the 2 × 2 system's
    // determinant is the only α-dependent denominator), the channels' moments added.
    inv_near: f64,
    num_s: [f64; 3],
    moments: [f64; 3],
    /// The tables' entries around the last α tried.
    pair: Option<LobePair>,
}

impl FitRun {
    fn new(input: &FitInput, s: &EstimatorSettings) -> Self {
        let (obs, d) = (input.obs, &input.diffuse);
        Self {
            fit: PixelFit {
                alpha_index: f64::NAN,
                ..Default::default()
            },
            idx: input.start_alpha_index.filter(|i| i.is_finite()),
            previous: None,
            steps_left: s.iterations.max(1),
            done: false,
            inv_near: 1.0 / d.near,
            num_s: [0, 1, 2].map(|c| d.near * obs.m[0][c] - d.m[0] * obs.near[c]),
            moments: [0, 1, 2].map(|k| obs.m[k].iter().sum()),
            pair: None,
        }
    }

    /// One step of the iteration: the linear part at the current α, then the α it leads to.
    fn step(&mut self, input: &FitInput, alphas: &[f64]) {
        let (obs, table, d) = (input.obs, input.table, &input.diffuse);
        let (inv_near, num_s, moments) = (self.inv_near, self.num_s, self.moments);
        let fit = &mut self.fit;
        let idx = self.idx;
        match idx {
            Some(i) => {
                // The entries around α, read again only when α has left them (an iteration
                // that has nearly settled tries α in the same interval again).
                let k = table.entry_below(i);
                let pair = match self.pair {
                    Some(p) if p.k == k => p,
                    _ => table.lobe_pair(k),
                };
                self.pair = Some(pair);
                let (st_near, st_sum) = pair.near_and_sum_at(i);
                let det = d.near * st_sum - d.m[0] * st_near;
                // Degenerate lobes (the specular as concentrated near t_d as the diffuse is in
                // t_m ± Δ): the specular window alone decides.
                let (scale, inv) = if det > 0.0 {
                    (1.0, 1.0 / det)
                } else {
                    (inv_near, 1.0 / st_sum)
                };
                for c in 0..3 {
                    let rho_s = num_s[c] * scale * inv;
                    if rho_s > 0.0 {
                        fit.rho_s[c] = rho_s;
                        fit.rho_d[c] = (obs.near[c] - rho_s * st_near) * inv_near;
                    } else {
                        fit.rho_s[c] = 0.0;
                        fit.rho_d[c] = obs.near[c] * inv_near;
                    }
                }
                fit.alpha_index = i;
                fit.alpha = alpha_at(alphas, i);
                fit.flags &= !mask::NO_SPECULAR;
            }
            None => {
                for c in 0..3 {
                    fit.rho_d[c] = obs.near[c] * inv_near;
                }
                fit.rho_s = [0.0; 3];
                fit.alpha = 0.0;
                fit.alpha_index = f64::NAN;
                fit.flags |= mask::NO_SPECULAR;
            }
        }
        // Moments of the diffuse-subtracted trace, channels added (eq. 2–3).
        let rho_d_sum: f64 = fit.rho_d.iter().sum();
        let m = [0, 1, 2].map(|k| moments[k] - rho_d_sum * d.m[k]);
        let total = m[0];
        let next = if total > 0.0 {
            let inv_total = 1.0 / total;
            let mu = m[1] * inv_total;
            fit.mu = mu;
            let sigma = (m[2] * inv_total - mu * mu).max(0.0).sqrt();
            // The search starts in the interval of the α tried: its σ are in `pair`.
            table.alpha_index_from(sigma, idx.unwrap_or(f64::NAN), self.pair.as_ref())
        } else {
            fit.mu = f64::NAN;
            None
        };
        // Settled: another step would change nothing that the maps can show.
        let same = |a: f64, b: f64| (a - b).abs() <= 1e-9 * a.abs().max(1.0);
        let settled = match (idx, next) {
            (Some(a), Some(b)) => same(a, b),
            (None, None) => true,
            _ => false,
        };
        if settled {
            self.done = true;
            return;
        }
        let last_index = (alphas.len() - 1) as f64;
        self.idx = match (idx, next) {
            (Some(x), Some(g)) => {
                let step = secant(self.previous, x, g).clamp(0.0, last_index);
                self.previous = Some((x, g));
                Some(step)
            }
            _ => {
                self.previous = None;
                next
            }
        };
        self.steps_left -= 1;
        self.done = self.steps_left == 0;
    }

    /// The fit once the iteration has settled or run out of steps.
    fn finish(self, input: &FitInput, s: &EstimatorSettings) -> PixelFit {
        let (obs, d) = (input.obs, &input.diffuse);
        let mut fit = self.fit;
        if fit.rho_s.iter().sum::<f64>() < s.min_rho_s {
            // Too little specular energy to trust σ: report a diffuse-only pixel.
            for c in 0..3 {
                fit.rho_d[c] = obs.near[c] / d.near;
            }
            fit.rho_s = [0.0; 3];
            fit.alpha = 0.0;
            fit.alpha_index = f64::NAN;
            fit.flags |= mask::NO_SPECULAR;
        }
        if fit.rho_d.iter().all(|&v| v < 1e-3) && fit.flags & mask::NO_SPECULAR != 0 {
            fit.flags |= mask::NO_SIGNAL;
        }
        fit
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::capture::LightRig;
    use crate::tables::{table::LobeStats, TableSet, TableSettings};

    fn tables() -> TableSet {
        let (cam, pass) = crate::capture::test_rig(-300.0, 600);
        let s = TableSettings {
            grid: (2, 2),
            ..TableSettings::default()
        };
        TableSet::render(&cam, &LightRig::default(), &pass, &[0.0], &s).unwrap()
    }

    /// The search from a hint (the iteration's last α index) finds the interval bisection
    /// finds, for any hint and σ across (and beyond) the table's range.
    #[test]
    fn alpha_index_from_any_hint_equals_the_bisection() {
        let set = tables();
        let t = set.pixel(20.5, 30.5, 0.0);
        let n = t.alpha_count();
        let (lo, hi) = (t.stats_at(0.0).sigma, t.stats_at((n - 1) as f64).sigma);
        for q in 0..=400 {
            let sigma = lo - 0.01 + (hi - lo + 0.02) * q as f64 / 400.0;
            let want = t.alpha_index_near(sigma, f64::NAN).map(f64::to_bits);
            for hint in (0..2 * n).map(|h| h as f64 * 0.5).chain([f64::NAN, -1.0, 1e9]) {
                assert_eq!(
                    t.alpha_index_near(sigma, hint).map(f64::to_bits),
                    want,
                    "σ {sigma}, hint {hint}"
                );
                // Reading the hint's interval from a look-up's pair (that interval's, or
                // another's, which is not used) changes nothing.
                let k = if hint.is_finite() && hint >= 0.0 {
                    (hint as usize).min(n - 2)
                } else {
                    0
                };
                for pair in [t.lobe_pair(k), t.lobe_pair((k + 3) % (n - 1))] {
                    assert_eq!(
                        t.alpha_index_from(sigma, hint, Some(&pair)).map(f64::to_bits),
                        want,
                        "σ {sigma}, hint {hint}, pair at {}",
                        pair.k
                    );
                }
            }
        }
    }

    /// A look-up's pair of entries interpolates exactly as the table does.
    #[test]
    fn a_pair_of_entries_gives_the_tables_integrals() {
        let set = tables();
        for (u, v) in [(20.5, 30.5), (0.0, 0.0), (63.0, 47.0)] {
            let t = set.pixel(u, v, 0.0);
            let n = t.alpha_count();
            for q in 0..=10 * (n - 1) {
                let idx = q as f64 * 0.1;
                let k = t.entry_below(idx);
                let (a, b) = (t.near_and_sum_at(idx), t.lobe_pair(k).near_and_sum_at(idx));
                assert_eq!(
                    (a.0.to_bits(), a.1.to_bits()),
                    (b.0.to_bits(), b.1.to_bits()),
                    "index {idx}"
                );
            }
        }
    }

    /// The observation the model predicts for ρ_d, ρ_s and α index `idx` (moments from the
    /// lobe's sum, mean and deviation).
    fn predicted(
        d: &crate::tables::table::DiffuseStats,
        st: &LobeStats,
        rho_d: [f64; 3],
        rho_s: [f64; 3],
    ) -> Observation {
        let sm = [st.sum, st.sum * st.mu, st.sum * (st.sigma * st.sigma + st.mu * st.mu)];
        Observation {
            near: [0, 1, 2].map(|c| rho_d[c] * d.near + rho_s[c] * st.near),
            m: [0, 1, 2].map(|k| [0, 1, 2].map(|c| rho_d[c] * d.m[k] + rho_s[c] * sm[k])),
        }
    }

    #[test]
    fn the_fixed_point_recovers_the_model_from_smooth_to_rough_lobes() {
        // An observation made from the model itself is fitted back exactly, within the default
        // iteration budget, for sharp and for rough lobes (where the lobes overlap most and
        // alternating the two linear conditions converged slowly).
        let set = tables();
        let alphas = &set.settings.alphas;
        let pt = set.pixel(32.0, 24.0, 0.0);
        let s = EstimatorSettings::default();
        for idx in [4.3, 20.5, 47.25, 80.6, 95.1] {
            let st = pt.stats_at(idx);
            let (rho_d, rho_s) = ([0.5, 0.3, 0.1], [0.08, 0.05, 0.04]);
            let fit = fit_pixel(&predicted(&pt.diffuse, &st, rho_d, rho_s), &pt, alphas, &s);
            assert_eq!(fit.flags & mask::NO_SPECULAR, 0, "α index {idx}: a lobe");
            assert!(
                (fit.alpha_index - idx).abs() < 1e-6,
                "α index {} vs {idx}",
                fit.alpha_index
            );
            for c in 0..3 {
                assert!(
                    (fit.rho_d[c] - rho_d[c]).abs() < 1e-7 * rho_d[c],
                    "ρ_d {:?} vs {rho_d:?}",
                    fit.rho_d
                );
                assert!(
                    (fit.rho_s[c] - rho_s[c]).abs() < 1e-6 * rho_s[c],
                    "ρ_s {:?} vs {rho_s:?}",
                    fit.rho_s
                );
            }
            // Starting from a nearby index (the refit) gives the same answer.
            let again = fit_pixel_from(
                &predicted(&pt.diffuse, &st, rho_d, rho_s),
                &pt,
                &pt.diffuse,
                alphas,
                &s,
                Some(idx + 0.7),
            );
            assert!((again.alpha_index - idx).abs() < 1e-6);
        }
    }

    #[test]
    fn a_trace_without_a_lobe_is_diffuse_only() {
        let set = tables();
        let pt = set.pixel(20.0, 30.0, 0.0);
        let st = pt.stats_at(10.0);
        let obs = predicted(&pt.diffuse, &st, [0.4, 0.2, 0.3], [0.0; 3]);
        let fit = fit_pixel(&obs, &pt, &set.settings.alphas, &EstimatorSettings::default());
        assert_ne!(fit.flags & mask::NO_SPECULAR, 0);
        assert_eq!(fit.rho_s, [0.0; 3]);
        for (c, want) in [0.4, 0.2, 0.3].into_iter().enumerate() {
            assert!((fit.rho_d[c] - want).abs() < 1e-9);
        }
    }

    #[test]
    fn two_fits_at_once_are_the_fits_one_at_a_time() {
        // Different lobes, iteration counts and starts (and a missing partner): bit for bit.
        let set = tables();
        let alphas = &set.settings.alphas;
        let s = EstimatorSettings::default();
        let (pa, pb) = (set.pixel(10.0, 12.0, 0.0), set.pixel(50.0, 40.0, 0.0));
        let oa = predicted(&pa.diffuse, &pa.stats_at(6.2), [0.5, 0.3, 0.1], [0.08, 0.05, 0.04]);
        let ob = predicted(&pb.diffuse, &pb.stats_at(88.8), [0.2, 0.2, 0.6], [0.3, 0.2, 0.1]);
        let bits = |f: &PixelFit| {
            let mut v: Vec<u64> = f.rho_d.iter().chain(&f.rho_s).map(|x| x.to_bits()).collect();
            v.extend([
                f.alpha.to_bits(),
                f.alpha_index.to_bits(),
                f.mu.to_bits(),
                f.flags as u64,
            ]);
            v
        };
        for (sa, sb) in [(None, None), (Some(5.0), None), (Some(90.0), Some(2.5))] {
            let one_a = fit_pixel_from(&oa, &pa, &pa.diffuse, alphas, &s, sa);
            let one_b = fit_pixel_from(&ob, &pb, &pb.diffuse, alphas, &s, sb);
            let ia = FitInput {
                obs: &oa,
                table: &pa,
                diffuse: pa.diffuse,
                start_alpha_index: sa,
            };
            let ib = FitInput {
                obs: &ob,
                table: &pb,
                diffuse: pb.diffuse,
                start_alpha_index: sb,
            };
            let [a, b] = fit_two(Some(ia), Some(ib), alphas, &s);
            assert_eq!(bits(&a.unwrap()), bits(&one_a));
            assert_eq!(bits(&b.unwrap()), bits(&one_b));
            let [none, b] = fit_two(None, Some(ib), alphas, &s);
            assert!(none.is_none());
            assert_eq!(bits(&b.unwrap()), bits(&one_b));
        }
    }
}
