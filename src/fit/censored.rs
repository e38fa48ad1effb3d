//! The censored fit of a clipped highlight (issue 20 §2: clipped highlights are data).
//!
//! The paper's estimator (§6.2–6.3, eq. 2–4, [`super::flat`]) takes the moments of the whole
//! specular lobe, so one clipped sample in the analysis window spoils them, and the pixel used
//! to be masked `clipped`. But the lobe's shape is known from the tables (eq. 1 integrated over
//! the tube, §6.1): its unclipped flanks fix ρ_s and α, and the clipped samples say only that the
//! trace reached the clip level there. So:
//!
//! * the accumulator leaves every frame with a sample at or above the clip level out of a pixel's
//!   window integrals (near window and the moments of τ ∈ [0, 2]) and records which frames those
//!   were (`accumulate::ClipRun`): the integrals are then those of the unclipped samples;
//! * the model of those integrals is the tables' D(τ) and S_α(τ) at every unclipped frame of
//!   the window, weighted exactly as the accumulator weighted its sample (the hat weights of the
//!   piecewise-linear trace): the model of exactly the samples the integrals hold, frame
//!   sampling included. (The tables' continuous integrals less the clipped frames' part, used
//!   before, mixed two representations of the lobe: a sharp lobe's flanks span one or two
//!   frames, where a frame-sampled sum is not the continuous integral, and that difference was
//!   put on the flanks.) Per α entry the sums are formed once, when first asked for, and mixed
//!   linearly between entries, as the tables' curves are. Only the search's first, coarse scan
//!   over the α entries models them by those continuous integrals less the clipped frames' part
//!   (`Frames::sum_s_coarse`), which reads the lobes at the clipped frames alone: it only picks
//!   where the finer search starts, which then compares frame-sampled models;
//! * per channel, ρ_d and ρ_s are the least-squares solution of the four integrals (a 2 × 2 system
//!   for each α, both kept ≥ 0); α, shared by the channels, minimises the squared misfit plus a
//!   hinge penalty for every clipped frame the model leaves below the clip level (a Tobit-like
//!   lower bound: the missing part, weighted like a sample, counts as misfit);
//! * the fit is kept, with the informational mask bit `censored`, only when the flanks determine
//!   the lobe ([`Undetermined`] says why not; the pixel then keeps `clipped`):
//!   1. the clipped frames form one contiguous run (one clipped peak);
//!   2. a lobe is found (Σ ρ_s at least the estimator's `min_rho_s`);
//!   3. α does not lie in the table's first or last interval (between its two sharpest or its
//!      two roughest entries): a minimum there may be the table's bound rather than the lobe's
//!      α (the default table's entries start at 0.004, below the specular strip's 0.01);
//!   4. on each side of the run at least [`MIN_FLANK_FRAMES`] unclipped frames of the analysis
//!      window, and at least [`MIN_SIGNAL_FRAMES`] of them carry a fitted specular part of at
//!      least [`FLANK_LEVEL`] × the clip level (above the noise and quantisation of any usable
//!      exposure): the lobe's edge sampled by enough frames to fix its width. The data must show
//!      that edge too: at least [`MIN_SIGNAL_FRAMES`] samples a flank at or above [`FLANK_LEVEL`]
//!      × the clip level (the accumulator counts them, `ClipRun::signal_frames`; a sample holds
//!      the diffuse part as well, so a fitted lobe that reaches the level at a frame has a sample
//!      there that does, unless the fit overshoots the data). This half is checked before the
//!      search, which costs the most: it rejects the lobes too sharp for the frames (the
//!      benchmark's specular strip, 9 % of its pixels) without searching them. A lobe whose edge
//!      spans fewer frames (the test card's specular strip, α = 0.01 at 1 mm steps) is masked
//!      `clipped` at any clip factor: its fits were off by up to 35 % in α while rule 6 saw them
//!      as certain. Why (measured, `MIN_SIGNAL_FRAMES`): clipped, the four integrals of a sharp
//!      lobe's few flank frames hardly depend on α once ρ_s may trade against it, so a model
//!      error of a few 10⁻⁴ of the integrals, left by every finer table or simulator tried,
//!      moves α by tens of per cent;
//!   5. the fitted model reaches the clip level at every clipped frame, within [`CLIP_SLACK`];
//!   6. α's uncertainty from the fit, σ_α = s √(2 / c) with c the curvature of the objective in
//!      α at its minimum and s² its minimum per degree of freedom (12 integrals, 7 parameters: the
//!      misfit standing in for the unknown noise), is at most [`MAX_ALPHA_SPREAD`] × α.
//!
//! Deviations from the paper: the paper has no clipped samples (its exposures keep the lobe in
//! range); this estimator fits the tables' lobe shape to the flanks instead of taking moments,
//! and its §7.2 lobe mean is not taken from the trace (`mu` is NaN, so a censored pixel's normal
//! is the laser's or the flat one). The §7.3 refit leaves a censored fit as it is, and the residual
//! map still compares the model with the stored (clipped) trace bins, so it is large there.

use super::accumulate::ClipRun;
use super::flat::{EstimatorSettings, Observation, PixelFit};
use crate::maps::mask;
use crate::tables::{alpha_at, PixelTable, TableSet};
use frames::Frames;

mod frames;

/// Unclipped frames each flank of a clipped run must hold with a fitted specular part of at least
/// [`FLANK_LEVEL`] × the clip level (rule 4).
pub const MIN_FLANK_FRAMES: usize = 2;
/// Unclipped frames each flank must hold with a fitted specular part of at least
/// [`FLANK_LEVEL`] × the clip level, the frames that sample the lobe's edge (rule 4). Measured
/// noise-free (`tests/clipped.rs`, 80×60): the specular strip (α = 0.01, its edge 2–7 frames a
/// flank) clipped 2×–8× gave α up to 35 % off with σ_α (rule 6) under 5 %; gold leaf (α = 0.05,
/// 10–15 frames a flank) is within 2.2 %. 8 frames lies between the two.
///
/// Why the strip's fits are off: measured with this rule relaxed to 2 frames, the strip
/// clipped 2×, noise-free, one censored fit per pixel; "misfit" is √(objective) over the norm
/// of the pixel's twelve integrals (medians), p99 of |Δα|/α over the valid strip pixels:
/// * **what the fit observes** (candidate b) is the cause: the objective is nearly flat in α.
///   At the true α the model misfits the integrals by 4.7 · 10⁻⁴, at the fitted α by
///   0.8 · 10⁻⁴, an α 8 % off (median |Δα|/α) and up to 35 %, ρ_s moving against it (α 0.0065
///   with Σρ_s 2.93 against the true 0.01 and 1.8). With the peak clipped, the four integrals
///   per channel (near window, τ⁰, τ¹, τ² of the unclipped frames) hold too little of the
///   lobe's width for a model error of that size; 6 signal frames a flank still gave 14 %;
/// * that model error is in none of the resolutions tried, each of which leaves the misfit at
///   the true α at 2.8–4.7 · 10⁻⁴ and p99 over 10 %: anchor grids 9 × 9, 17 × 17 and 33 × 25
///   (candidate a; default 3 × 3) p99 18 / 24 / 27 % (35 %); α entries 4× denser (c) 57 %; half
///   the τ step 37 %; frames 0.5 mm apart instead of 1 mm (d) 42 %; the simulator's own
///   integral 3.5× finer with 64 strata across the tube (its default caps them at 12: 7 · 10⁻³
///   of the peak at α = 0.01) 23 %, and with the tables' quadrature 4× finer in ψ, 2× across,
///   and α entries from 0.002, 24 %. A shift of the pixel's timing by up to ±0.45 frame or of
///   its Δ by ±0.5 % (no common offset: median shift −0.025 frame) brings the misfit at the
///   true α to 0.4 · 10⁻⁴: the integrals are that sensitive to where, within a frame, the
///   lobe's edge falls.
///
/// Recovering the strip needs more of its flanks than four integrals (its samples at each flank
/// frame, which the accumulator does not keep; the 12 residual bins over τ ∈ [−a, 2], 0.18 in
/// τ each, are wider than its whole edge, about 0.02–0.09) and the remaining model error found;
/// until then this rule masks it.
pub const MIN_SIGNAL_FRAMES: usize = 8;
/// The fraction of the clip level a flank frame's fitted specular part, and its sample, must
/// reach to count (rule 4): 5 % is about 13 codes of an 8-bit frame.
pub const FLANK_LEVEL: f64 = super::accumulate::FLANK_LEVEL;
/// How far below the clip level the fitted model may stay at a clipped frame (rule 5), as a
/// fraction of the clip level.
pub const CLIP_SLACK: f64 = 0.05;

/// The largest relative uncertainty σ_α / α a censored fit may have (rule 6): the 10 %.
pub const MAX_ALPHA_SPREAD: f64 = 0.10;

/// Why the flanks of a clipped pixel do not determine its lobe (the pixel keeps `clipped`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Undetermined {
    /// The clipped frames are not one contiguous run (rule 1).
    Scattered,
    /// The window reaches beyond the pass's frames.
    OutsidePass,
    /// No specular lobe fits the flanks (rule 2).
    NoLobe,
    /// α lies in the table's first or last interval (rule 3).
    AlphaAtTableEnd,
    /// Too few samples on one flank reach the flank level (rule 4, the data's half, checked
    /// before the search).
    FewFlankSamples,
    /// Too few unclipped frames with lobe signal on one flank (rule 4).
    FewFlankFrames,
    /// The fitted lobe stays below the clip level at a clipped frame (rule 5).
    BelowClip,
    /// α is uncertain by more than [`MAX_ALPHA_SPREAD`] (rule 6).
    Uncertain,
}

/// What the censored fit of one pixel in one pass needs.
pub struct CensoredInput<'t, 'a> {
    /// The pixel's calibrated integrals of its unclipped samples.
    pub obs: &'t Observation,
    /// The pixel's tables.
    pub table: &'t PixelTable<'a>,
    /// The pass's anchor tables (the lobes' curves D(τ), S_α(τ)).
    pub set: &'a TableSet,
    /// The frames left out of the integrals.
    pub run: ClipRun,
    /// Frames in the pass.
    pub frame_count: usize,
    /// Calibration scale k per channel (camera linear units per unit of reflectance).
    pub scale: [f64; 3],
    /// The clip level, camera linear units.
    pub clip: f64,
    /// Half width a of the near window.
    pub near_half_width: f64,
}

/// A trial α: ρ_d, ρ_s per channel and the objective.
#[derive(Clone, Copy)]
struct Trial {
    x: f64,
    rho_d: [f64; 3],
    rho_s: [f64; 3],
    cost: f64,
}

/// ρ_d, ρ_s ≥ 0 minimising Σ_q (y_q − ρ_d a_q − ρ_s b_q)², and that minimum.
fn least_squares(y: &[f64; 4], a: &[f64; 4], b: &[f64; 4]) -> (f64, f64, f64) {
    let dot = |u: &[f64; 4], v: &[f64; 4]| (0..4).map(|q| u[q] * v[q]).sum::<f64>();
    let (aa, ab, bb, ay, by) = (dot(a, a), dot(a, b), dot(b, b), dot(a, y), dot(b, y));
    let det = aa * bb - ab * ab;
    let one = |u: f64, uu: f64| if uu > 0.0 { (u / uu).max(0.0) } else { 0.0 };
    let (mut rd, mut rs) = if det > 1e-12 * aa * bb {
        ((bb * ay - ab * by) / det, (aa * by - ab * ay) / det)
    } else {
        (one(ay, aa), 0.0)
    };
    if rs < 0.0 {
        (rd, rs) = (one(ay, aa), 0.0);
    } else if rd < 0.0 {
        (rd, rs) = (0.0, one(by, bb));
    }
    let cost = (0..4).map(|q| (y[q] - rd * a[q] - rs * b[q]).powi(2)).sum();
    (rd, rs, cost)
}

/// The fitted trace in camera units, its largest channel, at a clipped frame where D is `d` and
/// S is `s`.
fn peak(t: &Trial, d: f64, s: f64, scale: &[f64; 3]) -> f64 {
    (0..3)
        .map(|c| scale[c] * (t.rho_d[c] * d + t.rho_s[c] * s))
        .fold(0.0, f64::max)
}

/// The fitted trace at every clipped frame (camera units, its largest channel), into `out`.
fn peaks_into(fr: &Frames<'_, '_>, t: &Trial, scale: &[f64; 3], out: &mut Vec<f64>) {
    fr.s_clipped_into(t.x, out);
    for (s, &i) in out.iter_mut().zip(&fr.clipped) {
        *s = peak(t, fr.terms[i].d, *s, scale);
    }
}

fn trial(input: &CensoredInput, fr: &Frames<'_, '_>, x: f64) -> Trial {
    trial_with(input, fr, x, fr.sums_at(x))
}

/// The trial at α index `x` whose model of the unclipped integrals of S is `s`.
fn trial_with(input: &CensoredInput, fr: &Frames<'_, '_>, x: f64, s: [f64; 4]) -> Trial {
    let mut t = Trial {
        x,
        rho_d: [0.0; 3],
        rho_s: [0.0; 3],
        cost: 0.0,
    };
    for c in 0..3 {
        let o = input.obs;
        let y = [o.near[c], o.m[0][c], o.m[1][c], o.m[2][c]];
        let (rd, rs, cost) = least_squares(&y, &fr.d_sums, &s);
        (t.rho_d[c], t.rho_s[c]) = (rd, rs);
        t.cost += cost;
    }
    // The hinge: the part of the clip level a clipped frame's model misses, weighted like a
    // sample of the analysis window and in its channel's units.
    let k_max = input.scale.iter().copied().fold(0.0, f64::max);
    let mut peaks = fr.peaks.borrow_mut();
    peaks_into(fr, &t, &input.scale, &mut peaks);
    for (&i, &p) in fr.clipped.iter().zip(peaks.iter()) {
        let short = (input.clip - p).max(0.0) / k_max;
        let w = &fr.terms[i].w;
        t.cost += (w[1].max(w[0]) * short).powi(2);
    }
    t
}

/// Golden-section steps of [`best_trial`]: they narrow the two entries around the best to
/// 2 · 0.618²⁴ ≈ 2 · 10⁻⁵ of an entry (10⁻⁷ in α with the default table).
const GOLDEN_STEPS: usize = 24;

/// Entries apart in the first scan of [`best_trial`].
const COARSE_STEP: usize = 8;

/// The α (fractional table index) minimising the objective: every [`COARSE_STEP`]-th entry (and
/// the last) with the unclipped integrals modelled by the tables' continuous integrals
/// ([`Frames::sum_s_coarse`]), then, from the best of those, a pattern search around the best
/// (its neighbours half a step away, a quarter, down to one entry), then a golden-section
/// search between the best entry's neighbours. Scanning every entry would read all the tables' curves for
/// each clipped pixel (eight times the whole estimate stage of `lls bench fit`'s capture, 9 %
/// of whose pixels clip); the coarse scan assumes the objective has one minimum at the scale of
/// a step (0.04 in α with the default table).
fn best_trial(input: &CensoredInput, fr: &Frames<'_, '_>) -> Trial {
    let n = fr.na;
    let last = (n - 1) as f64;
    let better = |m: Trial, t: Trial| if t.cost < m.cost { t } else { m };
    let coarse = (0..n).step_by(COARSE_STEP).chain([n - 1]);
    let scanned = coarse
        .map(|k| trial_with(input, fr, k as f64, fr.sum_s_coarse(k)))
        .reduce(better)
        .expect("the tables hold α entries");
    // From here on every trial models the frames as sampled, the scan's best entry too.
    let best = trial(input, fr, scanned.x);
    let k0 = best.x as usize;
    // A minimum at a table end that its neighbour confirms lies in the end interval (rule 3
    // rejects it): no need to refine it.
    let end_neighbour = match k0 {
        0 => Some(1),
        k if k == n - 1 => Some(n - 2),
        _ => None,
    };
    if let Some(k) = end_neighbour {
        if trial(input, fr, k as f64).cost >= best.cost {
            return best;
        }
    }
    // A pattern search down to single entries: the best entry's neighbours at half the step,
    // then at a quarter, ... (two columns a level, not every entry within a step).
    let mut best = best;
    let mut h = COARSE_STEP / 2;
    while h >= 1 {
        let k = best.x as usize;
        let around = [k.checked_sub(h), Some(k + h).filter(|&j| j < n)];
        best = around
            .into_iter()
            .flatten()
            .map(|j| trial(input, fr, j as f64))
            .fold(best, better);
        h /= 2;
    }
    let (mut a, mut b) = ((best.x - 1.0).max(0.0), (best.x + 1.0).min(last));
    let g = 0.5 * (5f64.sqrt() - 1.0);
    let (mut x1, mut x2) = (b - g * (b - a), a + g * (b - a));
    let (mut t1, mut t2) = (trial(input, fr, x1), trial(input, fr, x2));
    for _ in 0..GOLDEN_STEPS {
        if t1.cost <= t2.cost {
            (b, x2, t2) = (x2, x1, t1);
            x1 = b - g * (b - a);
            t1 = trial(input, fr, x1);
        } else {
            (a, x1, t1) = (x1, x2, t2);
            x2 = a + g * (b - a);
            t2 = trial(input, fr, x2);
        }
    }
    [t1, t2]
        .into_iter()
        .fold(best, |m, t| if t.cost < m.cost { t } else { m })
}

/// The frames of the analysis window left and right of the clipped run where the fit `t`'s
/// specular part reaches [`FLANK_LEVEL`] × the clip level (rule 4).
fn signal_frames(input: &CensoredInput, fr: &Frames<'_, '_>, t: &Trial) -> [usize; 2] {
    let mut s_fit = Vec::new();
    fr.s_all_at(t.x, &mut s_fit);
    let k_s = |i: usize| {
        (0..3)
            .map(|c| input.scale[c] * t.rho_s[c] * s_fit[i])
            .fold(0.0, f64::max)
    };
    [-1, 1].map(|side| {
        (0..fr.terms.len())
            .filter(|&i| fr.terms[i].side == side && fr.terms[i].w[1] > 0.0)
            .filter(|&i| k_s(i) >= FLANK_LEVEL * input.clip)
            .count()
    })
}

/// σ_α / α of the fit `t` (rule 6): the objective's curvature in the α index from its values a
/// quarter entry either side, its minimum per degree of freedom as the variance.
fn alpha_spread(input: &CensoredInput, fr: &Frames<'_, '_>, t: &Trial, alphas: &[f64]) -> f64 {
    const DOF: f64 = 12.0 - 7.0;
    let last = (fr.na - 1) as f64;
    let (xa, xb) = ((t.x - 0.25).max(0.0), (t.x + 0.25).min(last));
    let (ca, cb) = (trial(input, fr, xa).cost, trial(input, fr, xb).cost);
    let c = 2.0 * ((ca - t.cost) / (t.x - xa) + (cb - t.cost) / (xb - t.x)) / (xb - xa);
    if c <= 0.0 || !c.is_finite() {
        return f64::INFINITY;
    }
    let sigma_x = (2.0 * t.cost.max(0.0) / DOF / c).sqrt();
    let k = (t.x as usize).min(alphas.len() - 2);
    sigma_x * (alphas[k + 1] - alphas[k]) / alpha_at(alphas, t.x)
}

/// The censored fit of one clipped pixel in one pass, or why its flanks do not determine it.
pub fn fit_censored(input: &CensoredInput, alphas: &[f64], s: &EstimatorSettings) -> Result<PixelFit, Undetermined> {
    let run = &input.run;
    if run.count != run.frames.1 - run.frames.0 + 1 {
        return Err(Undetermined::Scattered);
    }
    let (lo, hi) = run.timing.frames_of(-input.near_half_width, 2.0);
    if lo < 0.0 || hi > input.frame_count as f64 - 1.0 {
        return Err(Undetermined::OutsidePass);
    }
    if run.signal_frames.iter().any(|&n| (n as usize) < MIN_SIGNAL_FRAMES) {
        return Err(Undetermined::FewFlankSamples);
    }
    let fr = Frames::new(input);
    // Rule 4 counts, per flank, frames of the analysis window with lobe signal: a flank with
    // fewer such frames than its signal count fails whatever the fit, so it is checked before
    // the search, which costs the most.
    let sided = |side: i8| (fr.terms.iter()).filter(|t| t.side == side && t.w[1] > 0.0).count();
    let enough = MIN_FLANK_FRAMES.max(MIN_SIGNAL_FRAMES);
    if sided(-1) < enough || sided(1) < enough {
        return Err(Undetermined::FewFlankFrames);
    }
    let t = best_trial(input, &fr);
    if t.rho_s.iter().sum::<f64>() < s.min_rho_s {
        return Err(Undetermined::NoLobe);
    }
    let last = (fr.na - 1) as f64;
    if t.x < 1.0 || t.x > last - 1.0 {
        return Err(Undetermined::AlphaAtTableEnd);
    }
    if signal_frames(input, &fr, &t).into_iter().any(|n| n < MIN_SIGNAL_FRAMES) {
        return Err(Undetermined::FewFlankFrames);
    }
    let mut peaks = Vec::new();
    peaks_into(&fr, &t, &input.scale, &mut peaks);
    let reaches = peaks.iter().all(|&p| p >= (1.0 - CLIP_SLACK) * input.clip);
    if !reaches {
        return Err(Undetermined::BelowClip);
    }
    if alpha_spread(input, &fr, &t, alphas) > MAX_ALPHA_SPREAD {
        return Err(Undetermined::Uncertain);
    }
    Ok(PixelFit {
        rho_d: t.rho_d,
        rho_s: t.rho_s,
        alpha: alpha_at(alphas, t.x),
        alpha_index: t.x,
        mu: f64::NAN,
        flags: mask::CENSORED,
    })
}

#[cfg(test)]
mod tests {
    use super::least_squares;

    #[test]
    fn least_squares_solves_exactly_and_keeps_both_albedos_non_negative() {
        let (a, b) = ([1.0, 0.5, 0.2, 0.1], [0.0, 1.0, 1.0, 1.2]);
        let y = [0, 1, 2, 3].map(|q| 0.3 * a[q] + 0.7 * b[q]);
        let (rd, rs, cost) = least_squares(&y, &a, &b);
        assert!((rd - 0.3).abs() < 1e-12 && (rs - 0.7).abs() < 1e-12 && cost < 1e-20);
        // A trace that only a negative ρ_s would explain: ρ_s = 0 and ρ_d alone.
        let y = [0, 1, 2, 3].map(|q| 0.3 * a[q] - 0.2 * b[q]);
        let (rd, rs, _) = least_squares(&y, &a, &b);
        assert!(rs == 0.0 && rd > 0.0);
    }
}
