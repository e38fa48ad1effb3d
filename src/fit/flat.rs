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
//!
//! The estimator only reads the tables, so it fits whichever `brdf::Model`'s lobe they hold
//! (`FitSettings::model`): every model is ρ_s times a lobe (`brdf`), and the lobe's share of
//! the near window, the part of GGX's long tails that reaches t_d, comes from the tables like
//! eq. 1's (`tests/models.rs` checks ρ_d on GGX and Beckmann captures).

use crate::maps::mask;
use crate::tables::PixelTable;
use crate::tables::{alpha_at, DiffuseStats, LobePair};

/// The calibrated observation of one pixel (unit-irradiance units, τ integrals).
#[derive(Clone, Copy, Debug)]
pub struct Observation {
    /// ∫ J dτ over the near window τ ∈ [−a, a], per channel, divided by the calibration scale.
    pub near: [f64; 3],
    /// `m[k][c]` = ∫ τ^k J dτ over τ ∈ [0, 2], k = 0, 1, 2 (eq. 2–4), divided by the calibration
    /// scale.
    pub m: [[f64; 3]; 3],
}

/// The fitted parameters of one pixel.
#[derive(Clone, Copy, Debug, Default)]
pub struct PixelFit {
    /// Diffuse albedo ρ_d per channel (linear RGB).
    pub rho_d: [f64; 3],
    /// Specular albedo ρ_s per channel (linear RGB).
    pub rho_s: [f64; 3],
    /// Roughness α of the tables' model (NaN without a lobe).
    pub alpha: f64,
    /// Fractional index of α in the table (for evaluating the model); NaN without a lobe.
    pub alpha_index: f64,
    /// Mean τ of the diffuse-subtracted specular lobe, channels added (eq. 2; §7.2 uses it).
    pub mu: f64,
    /// Mask bits ([`crate::maps::mask`]).
    pub flags: u32,
}

/// A [`PixelFit`] as kept between the passes and the refit (single precision, 40 bytes).
#[derive(Clone, Copy, Debug, Default)]
pub struct StoredFit {
    /// [`PixelFit::rho_d`].
    pub rho_d: [f32; 3],
    /// [`PixelFit::rho_s`].
    pub rho_s: [f32; 3],
    /// [`PixelFit::alpha`].
    pub alpha: f32,
    /// [`PixelFit::alpha_index`].
    pub alpha_index: f32,
    /// [`PixelFit::mu`].
    pub mu: f32,
    /// [`PixelFit::flags`].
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
    /// Most steps of the α iteration (at least one is taken).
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
    /// The pixel's calibrated integrals.
    pub obs: &'t Observation,
    /// The pixel's tables, interpolated from the anchors.
    pub table: &'t PixelTable<'a>,
    /// The diffuse lobe's statistics to fit with.
    pub diffuse: DiffuseStats,
    /// Fractional α index the iteration starts from (None: the default start).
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

/// How many fits [`fit_many`] takes through their steps together.
pub const LANES: usize = 32;

/// The fits of `n` inputs (`input(k)`: fit k's, None: nothing to fit there), up to [`LANES`] at
/// once, into `out` (one result per input, in order): the same results as [`fit_pixel_from`]
/// for each, bit for bit. A step is one long chain of dependent divisions and square roots, so
/// the steps of the fits in a group are taken phase by phase across the group — the table
/// look-up of every fit, then every linear part, then every σ search, then every secant — which
/// puts independent chains side by side for the processor to overlap (`docs/scale.md`).
pub fn fit_many<'t, 'a: 't>(
    n: usize,
    input: impl Fn(usize) -> Option<FitInput<'t, 'a>>,
    alphas: &[f64],
    s: &EstimatorSettings,
    out: &mut Vec<Option<PixelFit>>,
) {
    out.clear();
    for k0 in (0..n).step_by(LANES) {
        let m = LANES.min(n - k0);
        let inputs: [Option<FitInput>; LANES] = std::array::from_fn(|j| if j < m { input(k0 + j) } else { None });
        let mut runs: [Option<FitRun>; LANES] = std::array::from_fn(|j| inputs[j].as_ref().map(|i| FitRun::new(i, s)));
        // Each phase of a step for every fit still running; false when none is.
        let mut phase = |f: &mut dyn FnMut(&mut FitRun, &FitInput)| {
            let mut busy = false;
            for (run, input) in runs.iter_mut().zip(&inputs) {
                if let (Some(run), Some(input)) = (run.as_mut(), input) {
                    if !run.done {
                        f(run, input);
                        busy = true;
                    }
                }
            }
            busy
        };
        while phase(&mut |run, input| run.look_up(input)) {
            phase(&mut |run, input| run.linear_part(input, alphas));
            phase(&mut |run, input| run.search(input));
            phase(&mut |run, _| run.advance(alphas));
        }
        for (run, input) in runs.into_iter().zip(&inputs).take(m) {
            out.push(match (run, input) {
                (Some(run), Some(input)) => Some(run.finish(input, s)),
                _ => None,
            });
        }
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
    // What a step's phases hand on ([`fit_many`]): the deviation of the diffuse-subtracted
    // trace, the α index it leads to.
    sigma: Option<f64>,
    next: Option<f64>,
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
            sigma: None,
            next: None,
        }
    }

    /// One step of the iteration: the linear part at the current α, then the α it leads to
    /// (in four phases, which [`fit_many`] takes across fits).
    fn step(&mut self, input: &FitInput, alphas: &[f64]) {
        self.look_up(input);
        self.linear_part(input, alphas);
        self.search(input);
        self.advance(alphas);
    }

    /// The tables' entries around the α tried. They are read again only when α has left them
    /// (an iteration that has nearly settled tries α in the same interval again).
    fn look_up(&mut self, input: &FitInput) {
        if let Some(i) = self.idx {
            let k = input.table.entry_below(i);
            if self.pair.is_none_or(|p| p.k != k) {
                self.pair = Some(input.table.lobe_pair(k));
            }
        }
    }

    /// The linear part at the α tried, and the deviation of the trace without its diffuse lobe.
    fn linear_part(&mut self, input: &FitInput, alphas: &[f64]) {
        let (obs, d) = (input.obs, &input.diffuse);
        let (inv_near, num_s, moments) = (self.inv_near, self.num_s, self.moments);
        let fit = &mut self.fit;
        // The lobe's integrals at the α tried (`pair` holds its entries once `look_up` ran).
        match (self.idx, self.pair) {
            (Some(i), Some(pair)) => {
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
            _ => {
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
        self.sigma = if total > 0.0 {
            let inv_total = 1.0 / total;
            let mu = m[1] * inv_total;
            fit.mu = mu;
            Some((m[2] * inv_total - mu * mu).max(0.0).sqrt())
        } else {
            fit.mu = f64::NAN;
            None
        };
    }

    /// The α index whose lobe has that deviation, searched from the interval of the α tried
    /// (whose σ are in `pair`).
    fn search(&mut self, input: &FitInput) {
        let hint = self.idx.unwrap_or(f64::NAN);
        self.next = self
            .sigma
            .and_then(|sigma| input.table.alpha_index_from(sigma, hint, self.pair.as_ref()));
    }

    /// Settled, or the next α index to try (secant).
    fn advance(&mut self, alphas: &[f64]) {
        let (idx, next) = (self.idx, self.next);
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
mod tests;
