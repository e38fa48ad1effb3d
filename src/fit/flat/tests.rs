//! Checks of the per-pixel estimator ([`super`], §6.2–6.3): the fixed point recovers the model it
//! is given, the α search from a hint finds what bisection finds, fits taken together are the fits
//! one at a time.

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

/// A look-up's pair of entries holds the table's statistics and interpolates as the table
/// does, bit for bit.
#[test]
fn a_pair_of_entries_gives_the_tables_integrals() {
    let set = tables();
    for (u, v) in [(20.5, 30.5), (0.0, 0.0), (63.0, 47.0)] {
        let t = set.pixel(u, v, 0.0);
        let n = t.alpha_count();
        for q in 0..=10 * (n - 1) {
            let idx = q as f64 * 0.1;
            let k = t.entry_below(idx);
            let (want, pair) = (t.stats_at(idx), t.lobe_pair(k));
            let got = pair.near_and_sum_at(idx);
            assert_eq!(
                (got.0.to_bits(), got.1.to_bits()),
                (want.near.to_bits(), want.sum.to_bits()),
                "index {idx}"
            );
            assert_eq!(pair.k, (idx as usize).min(n - 2));
        }
    }
}

/// The observation the model predicts for ρ_d, ρ_s and α index `idx` (moments from the
/// lobe's sum, mean and deviation).
fn predicted(d: &crate::tables::table::DiffuseStats, st: &LobeStats, rho_d: [f64; 3], rho_s: [f64; 3]) -> Observation {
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
fn fits_taken_together_are_the_fits_one_at_a_time() {
    // Different pixels, lobes, iteration counts and starts, gaps with nothing to fit, and
    // more fits than one group of lanes holds: bit for bit.
    let set = tables();
    let alphas = &set.settings.alphas;
    let s = EstimatorSettings::default();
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
    let n = 2 * LANES + 5;
    let tables: Vec<_> = (0..n)
        .map(|k| set.pixel(3.0 + 1.7 * k as f64, 60.0 - 1.3 * k as f64, 0.0))
        .collect();
    let observations: Vec<Observation> = (0..n)
        .map(|k| {
            let t = &tables[k];
            let idx = (k as f64 * 7.31) % (t.alpha_count() - 1) as f64;
            let rho_s = if k % 6 == 5 {
                [0.0; 3]
            } else {
                [0.08, 0.05, 0.02 + 0.01 * (k % 4) as f64]
            };
            let mut o = predicted(&t.diffuse, &t.stats_at(idx), [0.5, 0.3 - 0.004 * k as f64, 0.1], rho_s);
            // Off the model (noise): the fits take different numbers of steps.
            for c in 0..3 {
                o.m[2][c] *= 1.0 + 0.04 * (k as f64 + c as f64).sin();
            }
            o
        })
        .collect();
    let start = |k: usize| match k % 3 {
        0 => None,
        1 => Some((k as f64 * 3.7) % 90.0),
        _ => Some(f64::NAN),
    };
    let input = |k: usize| {
        (k % 7 != 3).then(|| FitInput {
            obs: &observations[k],
            table: &tables[k],
            diffuse: tables[k].diffuse,
            start_alpha_index: start(k),
        })
    };
    let mut out = Vec::new();
    fit_many(n, input, alphas, &s, &mut out);
    assert_eq!(out.len(), n);
    for (k, got) in out.iter().enumerate() {
        if k % 7 == 3 {
            assert!(got.is_none(), "fit {k}: nothing to fit");
            continue;
        }
        let t = &tables[k];
        let one = fit_pixel_from(&observations[k], t, &t.diffuse, alphas, &s, start(k));
        assert_eq!(bits(got.as_ref().unwrap()), bits(&one), "fit {k}");
    }
}
