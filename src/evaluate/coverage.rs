//! How well a fit's 1σ uncertainties (issue 24 §2, `Maps.uncertainty`) describe its errors on a
//! simulated capture: per material, the fraction of valid pixels whose true value lies within
//! ±2σ of the estimate (a Gaussian error gives 95.4 %).

use crate::maps::Maps;

/// The ±2σ coverage of one material (fractions in [0, 1]; None where no pixel has a σ for it).
#[derive(Clone, Debug, serde::Serialize)]
pub struct Coverage {
    /// The material's name.
    pub name: String,
    /// Valid pixels of the material with uncertainties.
    pub pixels: usize,
    /// Valid pixels of the material.
    pub valid: usize,
    /// Fraction of (pixel, channel) pairs with |ρ_d − truth| ≤ 2σ.
    pub rho_d: Option<f64>,
    /// The same for ρ_s, over the pixels whose truth has a lobe.
    pub rho_s: Option<f64>,
    /// The same for α, over the pixels whose truth has a lobe.
    pub alpha: Option<f64>,
}

/// The ±2σ coverage of every material of `ids` (per pixel material index into `names`) of the
/// fitted `fit` against `truth`; empty when the fit has no uncertainties.
pub fn coverage(truth: &Maps, fit: &Maps, ids: &[u16], names: &[String]) -> Vec<Coverage> {
    let Some(u) = &fit.uncertainty else {
        return Vec::new();
    };
    let (t, f) = (&truth.material, &fit.material);
    let within = |e: f32, s: f32| (e.abs() <= 2.0 * s) as usize;
    let frac = |hit: usize, n: usize| (n > 0).then(|| hit as f64 / n as f64);
    let mut out = Vec::new();
    for (m, name) in names.iter().enumerate() {
        let valid: Vec<usize> = (0..ids.len())
            .filter(|&k| ids[k] as usize == m && crate::maps::mask::is_valid(fit.mask[k]))
            .collect();
        if valid.is_empty() {
            continue;
        }
        let with: Vec<usize> = valid.iter().copied().filter(|&k| u.rho_d[k][0].is_finite()).collect();
        let (mut d, mut nd, mut s, mut ns, mut a, mut na) = (0, 0, 0, 0, 0, 0);
        for &k in &with {
            for c in 0..3 {
                d += within(f.rho_d[k][c] - t.rho_d[k][c], u.rho_d[k][c]);
                nd += 1;
            }
            let lobe = t.rho_s[k].iter().sum::<f32>() > 0.0 && t.alpha[k] > 0.0;
            if lobe && u.alpha[k].is_finite() {
                for c in 0..3 {
                    s += within(f.rho_s[k][c] - t.rho_s[k][c], u.rho_s[k][c]);
                    ns += 1;
                }
                a += within(f.alpha[k] - t.alpha[k], u.alpha[k]);
                na += 1;
            }
        }
        out.push(Coverage {
            name: name.clone(),
            pixels: with.len(),
            valid: valid.len(),
            rho_d: frac(d, nd),
            rho_s: frac(s, ns),
            alpha: frac(a, na),
        });
    }
    out
}

/// One short line per material: `name: ±2σ holds ρ_d 95 %, ρ_s 94 %, α 96 % (n px)`.
pub fn format_coverage(c: &[Coverage]) -> String {
    let pct = |v: Option<f64>| v.map_or("–".to_string(), |v| format!("{:.0} %", 100.0 * v));
    c.iter()
        .map(|c| {
            format!(
                "{}: ±2σ holds ρ_d {}, ρ_s {}, α {} ({} of {} valid px with σ)",
                c.name,
                pct(c.rho_d),
                pct(c.rho_s),
                pct(c.alpha),
                c.pixels,
                c.valid
            )
        })
        .collect::<Vec<_>>()
        .join("\n")
}
