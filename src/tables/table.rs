//! The reflectance table of one geometry and its per-pixel interpolation (paper §6.1, Fig. 6).
//!
//! For a surface point with its view direction and the tube's motion, D(τ) and S_α(τ) are
//! sampled on a uniform τ grid, and per α the statistics the fit matches (§6.3, eq. 2–4) are
//! computed over the analysis window τ ∈ [0, 2]: the sum S = ∫S_α, mean μ and deviation σ. Also
//! the integrals over the near-diffuse window τ ∈ [−a, a] that the diffuse estimate uses (§6.2,
//! extended so that a rough lobe's tail at t_d is accounted for, see `fit::flat`).
//! All integrals are in τ units (dτ), so a trace's sums over frames are divided by |Δ|.

use super::cylinder::{diffuse_radiance, diffuse_vector, specular_radiance, tube_samples, DirSample, Quadrature, Tube};
use super::focus::{mirror, tube_samples_focused};
use crate::capture::{LightRig, Pass};
use crate::registration::PixelGeometry;
use crate::Vec3;

/// How tables are rendered.
#[derive(Clone, Debug)]
pub struct TableSettings {
    /// Roughness values, ascending.
    pub alphas: Vec<f64>,
    /// τ of the first table entry.
    pub tau_min: f64,
    /// Step between table entries, τ units.
    pub tau_step: f64,
    /// Table entries per lobe.
    pub tau_count: usize,
    /// Half width a of the near-diffuse window [−a, a].
    pub near_half_width: f64,
    /// Anchor grid (columns, rows) over the image.
    pub grid: (usize, usize),
    /// Resolution of the numerical integration over the tube.
    pub quadrature: Quadrature,
    /// The reflectance model whose specular lobe S_α integrates (`brdf::Model`; eq. 1 by default).
    pub model: crate::brdf::Model,
    /// Sample the tube finely where the sharpest entry's lobe meets it (`tables::focus`; on by
    /// default), else uniformly at `quadrature` everywhere.
    pub focus_sharp_lobes: bool,
}

/// The default α entries: a thousandth apart from 0.004 to 0.03 (sharp lobes such as the test
/// card's specular strip, α = 0.01, lie well inside the table, at most 25 % between entries),
/// then 0.005 apart up to 0.5 (121 entries).
pub fn default_alphas() -> Vec<f64> {
    let sharp = (0..=26).map(|k| 0.004 + 0.001 * k as f64);
    sharp.chain((1..=94).map(|k| 0.03 + 0.005 * k as f64)).collect()
}

impl Default for TableSettings {
    fn default() -> Self {
        Self {
            alphas: default_alphas(),
            tau_min: -0.5,
            tau_step: 0.005,
            tau_count: 541,
            near_half_width: 0.15,
            grid: (3, 3),
            quadrature: Quadrature::default(),
            model: crate::brdf::Model::Ward,
            focus_sharp_lobes: true,
        }
    }
}

/// The anchor grid the least-squares refinement's tables have at least ([`TableSettings::refined`]).
pub const REFINED_GRID: (usize, usize) = (5, 5);
/// The Gauss–Legendre nodes across the tube's visible arc the refinement's tables have at least.
pub const REFINED_PHI_NODES: usize = 8;

impl TableSettings {
    /// These settings at the accuracy the least-squares refinement and its σ need (`lls fit
    /// --refine lsq` of a fit without normals, `FitSettings::for_normals`): at least [`REFINED_GRID`] anchors and [`REFINED_PHI_NODES`] nodes across
    /// the tube. A sharp lobe's σ_α is 0.2 % of α on the noisy test card (red decal, α 0.05),
    /// and the default tables' lobe shapes bias the refined α by twice that: −0.41 % (the
    /// anchors' bilinear blend of lobes −0.13 %, 4 nodes across a lobe narrower than the tube
    /// −0.24 %). With both it is −0.04 % (`tests/uncertainty.rs`). The moments read the lobes'
    /// integrals, not their shape, and keep the default tables: the finer ones cost about 2.5 s
    /// more CPU per pass, whatever the image's size (`lls fit --refine lsq` of the 160×120 test
    /// card: 3.8–4.0 → 6.4–6.6 s of CPU).
    pub fn refined(&self) -> TableSettings {
        let q = self.quadrature;
        TableSettings {
            grid: (self.grid.0.max(REFINED_GRID.0), self.grid.1.max(REFINED_GRID.1)),
            quadrature: super::cylinder::Quadrature {
                phi_nodes: q.phi_nodes.max(REFINED_PHI_NODES),
                ..q
            },
            ..self.clone()
        }
    }

    /// τ of table entry `i`.
    pub fn tau(&self, i: usize) -> f64 {
        self.tau_min + self.tau_step * i as f64
    }
    /// The tube's samples seen from `g`'s point at τ, refined about the mirror directions of
    /// `normals` where the settings ask for it (`tables::focus`).
    fn samples(&self, g: &PixelGeometry, rig: &LightRig, pass: &Pass, tau: f64, normals: &[Vec3]) -> Vec<DirSample> {
        let tube = tube_at(g, rig, pass, tau);
        if !self.focus_sharp_lobes {
            return tube_samples(&g.p_mm, &tube, &self.quadrature);
        }
        let mirrors: Vec<Vec3> = normals.iter().map(|n| mirror(n, &g.wo)).collect();
        let alpha = self.alphas.first().map_or(1.0, |a| a.max(crate::brdf::ALPHA_MIN));
        tube_samples_focused(&g.p_mm, &tube, &self.quadrature, &mirrors, alpha)
    }
    fn index_of(&self, tau: f64) -> usize {
        ((tau - self.tau_min) / self.tau_step).round() as usize
    }
}

/// Per-α statistics of the specular lobe (ρ_s = 1).
#[derive(Clone, Copy, Debug, Default)]
pub struct LobeStats {
    /// ∫_{−a}^{a} S_α dτ.
    pub near: f64,
    /// ∫_0^2 S_α dτ (eq. 4).
    pub sum: f64,
    /// Mean over [0, 2] (eq. 2).
    pub mu: f64,
    /// Standard deviation over [0, 2] (eq. 3).
    pub sigma: f64,
}

/// Diffuse-lobe integrals (ρ_d = 1).
#[derive(Clone, Copy, Debug, Default)]
pub struct DiffuseStats {
    /// ∫_{−a}^{a} D dτ.
    pub near: f64,
    /// ∫_0^2 τ^k D dτ, k = 0, 1, 2.
    pub m: [f64; 3],
    /// D(0).
    pub at_td: f64,
}

/// The table for one geometry.
#[derive(Clone, Debug)]
pub struct ReflectanceTable {
    /// `diffuse[i]` = D(τ_i) for ρ_d = 1.
    pub diffuse: Vec<f64>,
    /// Integrals of the diffuse vector V (x, y, z components): D for normal n̂ is n̂·V (§7.3).
    pub diffuse_vec_stats: [DiffuseStats; 3],
    /// `diffuse_vec[c][i]` = V_c(τ_i), the diffuse vector's components (the least-squares fit
    /// with normals reads D for its normal n̂ as n̂·V, `fit::refine_normal`).
    pub diffuse_vec: [Vec<f64>; 3],
    /// `specular[k][i]` = S_{α_k}(τ_i).
    pub specular: Vec<Vec<f64>>,
    /// Integrals of D over the near window and the analysis window.
    pub diffuse_stats: DiffuseStats,
    /// Statistics of each S_α, one per entry of `TableSettings::alphas`.
    pub stats: Vec<LobeStats>,
    /// Running trapezoid integrals ∫_{τ_min}^{τ_i} of D and of each S_α (bin means, residual),
    /// τ-major in single precision: row i holds D's then each α's, so one lookup touches two
    /// short rows.
    pub cumulative: Vec<f32>,
}

/// The tube at τ of geometry `g` in `pass`.
fn tube_at(g: &PixelGeometry, rig: &LightRig, pass: &Pass, tau: f64) -> Tube {
    Tube {
        centre_mm: pass.light_centre_mm(g.frame(tau), rig.height_mm),
        axis: pass.axis_dir(),
        radius_mm: rig.radius_mm(),
        length_mm: rig.tube_length_mm,
    }
}

/// The statistics of one specular lobe S_α sampled on the τ grid (§6.3, eq. 2–4).
pub(super) fn lobe_stats(sp: &[f64], s: &TableSettings) -> LobeStats {
    let (i0, i2, ia, ib) = (
        s.index_of(0.0),
        s.index_of(2.0),
        s.index_of(-s.near_half_width),
        s.index_of(s.near_half_width),
    );
    let sum = trapz(sp, s, i0, i2, 0);
    let mu = trapz(sp, s, i0, i2, 1) / sum;
    let m2 = trapz(sp, s, i0, i2, 2) / sum;
    LobeStats {
        near: trapz(sp, s, ia, ib, 0),
        sum,
        mu,
        sigma: (m2 - mu * mu).max(0.0).sqrt(),
    }
}

/// Trapezoid integral of f(τ)·τ^pow over grid indices [i0, i1].
fn trapz(f: &[f64], s: &TableSettings, i0: usize, i1: usize, pow: i32) -> f64 {
    let mut acc = 0.0;
    for i in i0..i1 {
        let (a, b) = (s.tau(i), s.tau(i + 1));
        acc += 0.5 * (f[i] * a.powi(pow) + f[i + 1] * b.powi(pow));
    }
    acc * s.tau_step
}

impl ReflectanceTable {
    /// Renders the table for surface point `g.p_mm` (normal `g.normal`, view `g.wo`) under the
    /// pass's tube, with τ mapped to the tube position through `g`'s t_d and t_m.
    pub fn render(g: &PixelGeometry, rig: &LightRig, pass: &Pass, s: &TableSettings) -> Self {
        let na = s.alphas.len();
        let mut diffuse = vec![0.0; s.tau_count];
        let mut dvec = vec![vec![0.0; s.tau_count]; 3];
        let mut specular = vec![vec![0.0; s.tau_count]; na];
        let mut buf = vec![0.0; na];
        for i in 0..s.tau_count {
            let samples = s.samples(g, rig, pass, s.tau(i), &[g.normal]);
            diffuse[i] = diffuse_radiance(&samples, &g.normal);
            let v = diffuse_vector(&samples);
            for c in 0..3 {
                dvec[c][i] = v[c];
            }
            specular_radiance(s.model, &samples, &g.normal, &g.wo, &s.alphas, &mut buf);
            for k in 0..na {
                specular[k][i] = buf[k];
            }
        }
        let (i0, i2, ia, ib) = (
            s.index_of(0.0),
            s.index_of(2.0),
            s.index_of(-s.near_half_width),
            s.index_of(s.near_half_width),
        );
        let dstats = |f: &[f64]| DiffuseStats {
            near: trapz(f, s, ia, ib, 0),
            m: [trapz(f, s, i0, i2, 0), trapz(f, s, i0, i2, 1), trapz(f, s, i0, i2, 2)],
            at_td: f[i0],
        };
        let diffuse_stats = dstats(&diffuse);
        let diffuse_vec_stats = [dstats(&dvec[0]), dstats(&dvec[1]), dstats(&dvec[2])];
        let diffuse_vec: [Vec<f64>; 3] = std::array::from_fn(|c| std::mem::take(&mut dvec[c]));
        let stats = specular.iter().map(|sp| lobe_stats(sp, s)).collect();
        let cum = |f: &[f64]| {
            let mut out = vec![0.0; f.len()];
            for i in 1..f.len() {
                out[i] = out[i - 1] + 0.5 * (f[i - 1] + f[i]) * s.tau_step;
            }
            out
        };
        let (dc, sc): (Vec<f64>, Vec<Vec<f64>>) = (cum(&diffuse), specular.iter().map(|sp| cum(sp)).collect());
        let mut cumulative = Vec::with_capacity(s.tau_count * (na + 1));
        for i in 0..s.tau_count {
            cumulative.push(dc[i] as f32);
            cumulative.extend(sc.iter().map(|c| c[i] as f32));
        }
        Self {
            cumulative,
            diffuse,
            diffuse_vec_stats,
            diffuse_vec,
            specular,
            diffuse_stats,
            stats,
        }
    }

    /// The lobe statistics for each of `normals` at `g`'s point, view and timing: the same
    /// values as [`ReflectanceTable::render`]'s `stats` with `g.normal` set to each, with the
    /// tube sampled once per τ for all of them (§7.2's perturbed tables need only these).
    pub fn lobe_stats_for_normals(
        g: &PixelGeometry,
        rig: &LightRig,
        pass: &Pass,
        s: &TableSettings,
        normals: &[Vec3],
    ) -> Vec<Vec<LobeStats>> {
        Self::lobes_for_normals(g, rig, pass, s, normals)
            .iter()
            .map(|sp| sp.iter().map(|f| lobe_stats(f, s)).collect())
            .collect()
    }

    /// S_α(τ) on the settings' τ grid for each of `normals` (normal-major, then α), the lobes
    /// [`ReflectanceTable::lobe_stats_for_normals`] takes its statistics of.
    pub fn lobes_for_normals(
        g: &PixelGeometry,
        rig: &LightRig,
        pass: &Pass,
        s: &TableSettings,
        normals: &[Vec3],
    ) -> Vec<Vec<Vec<f64>>> {
        let na = s.alphas.len();
        let mut specular = vec![vec![vec![0.0; s.tau_count]; na]; normals.len()];
        let mut buf = vec![0.0; na];
        for i in 0..s.tau_count {
            let samples = s.samples(g, rig, pass, s.tau(i), normals);
            for (sp, n) in specular.iter_mut().zip(normals) {
                specular_radiance(s.model, &samples, n, &g.wo, &s.alphas, &mut buf);
                for k in 0..na {
                    sp[k][i] = buf[k];
                }
            }
        }
        specular
    }

    /// D(τ) by linear interpolation (0 outside the grid).
    pub fn diffuse_at(&self, s: &TableSettings, tau: f64) -> f64 {
        lerp_grid(&self.diffuse, s, tau)
    }

    /// V(τ), the diffuse vector, by linear interpolation (D for normal n̂ is n̂·V).
    pub fn diffuse_vec_at(&self, s: &TableSettings, tau: f64) -> [f64; 3] {
        std::array::from_fn(|c| lerp_grid(&self.diffuse_vec[c], s, tau))
    }

    /// S_{α_k}(τ) by linear interpolation.
    pub fn specular_at(&self, s: &TableSettings, k: usize, tau: f64) -> f64 {
        lerp_grid(&self.specular[k], s, tau)
    }

    /// `out[k] += weight · S_{α_k}(τ)` for every α entry k: [`Self::specular_at`]'s values, the
    /// grid position found once for all entries.
    pub fn add_specular_all(&self, s: &TableSettings, tau: f64, weight: f64, out: &mut [f64]) {
        let Some(len) = self.specular.first().map(|f| f.len()) else {
            return;
        };
        let x = (tau - s.tau_min) / s.tau_step;
        if x < 0.0 || x > (len - 1) as f64 {
            return; // 0 outside the grid
        }
        let i = (x as usize).min(len - 2);
        let t = x - i as f64;
        for (o, f) in out.iter_mut().zip(&self.specular) {
            *o += weight * (f[i] * (1.0 - t) + f[i + 1] * t);
        }
    }
}

/// Where τ lies on the tables' τ grid of `len` samples: the sample below it and the fraction
/// towards the next, or None outside the grid (where every curve is 0). `lerp_at` with the same
/// point gives [`lerp_grid`]'s value bit for bit.
pub fn grid_point(s: &TableSettings, len: usize, tau: f64) -> Option<(usize, f64)> {
    let x = (tau - s.tau_min) / s.tau_step;
    if x < 0.0 || x > (len - 1) as f64 {
        return None;
    }
    let i = (x as usize).min(len - 2);
    Some((i, x - i as f64))
}

/// A curve's value at a point found by [`grid_point`].
#[inline]
pub fn lerp_at(f: &[f64], (i, t): (usize, f64)) -> f64 {
    f[i] * (1.0 - t) + f[i + 1] * t
}

pub(super) fn lerp_grid(f: &[f64], s: &TableSettings, tau: f64) -> f64 {
    let x = (tau - s.tau_min) / s.tau_step;
    if x < 0.0 || x > (f.len() - 1) as f64 {
        return 0.0;
    }
    let i = (x as usize).min(f.len() - 2);
    let t = x - i as f64;
    f[i] * (1.0 - t) + f[i + 1] * t
}

/// Fractional index of `alpha` in an ascending grid (clamped).
pub fn alpha_index(alphas: &[f64], alpha: f64) -> f64 {
    let n = alphas.len();
    if alpha <= alphas[0] {
        return 0.0;
    }
    if alpha >= alphas[n - 1] {
        return (n - 1) as f64;
    }
    let k = alphas.partition_point(|&a| a <= alpha) - 1;
    k as f64 + (alpha - alphas[k]) / (alphas[k + 1] - alphas[k])
}

/// α at a fractional index.
pub fn alpha_at(alphas: &[f64], idx: f64) -> f64 {
    let k = (idx as usize).min(alphas.len() - 2);
    alphas[k] + (idx - k as f64) * (alphas[k + 1] - alphas[k])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::registration::register;

    #[test]
    fn shared_tube_samples_give_the_statistics_of_a_table_per_normal() {
        // §7.2's tilted normals through one sampling of the tube: the same numbers, bit for bit,
        // as rendering a whole table for each normal (with the tube sampled uniformly: focused
        // on all the normals' mirror directions at once, the shared samples are a finer
        // quadrature than one normal's).
        let (cam, pass) = crate::capture::test_rig(-300.0, 600);
        let rig = LightRig::default();
        let g = register(&cam, &rig, &pass, 20.5, 30.5, 0.0, Vec3::y()).unwrap();
        let s = TableSettings {
            alphas: vec![0.02, 0.1, 0.3],
            tau_step: 0.01,
            tau_count: 271,
            focus_sharp_lobes: false,
            ..TableSettings::default()
        };
        let (sn, cs) = 5f64.to_radians().sin_cos();
        let normals = [Vec3::y(), Vec3::new(sn, cs, 0.0), Vec3::new(0.0, cs, -sn)];
        let shared = ReflectanceTable::lobe_stats_for_normals(&g, &rig, &pass, &s, &normals);
        for (n, stats) in normals.iter().zip(&shared) {
            let one = ReflectanceTable::render(&PixelGeometry { normal: *n, ..g }, &rig, &pass, &s);
            let bits = |l: &LobeStats| [l.near, l.sum, l.mu, l.sigma].map(f64::to_bits);
            assert_eq!(
                one.stats.iter().map(bits).collect::<Vec<_>>(),
                stats.iter().map(bits).collect::<Vec<_>>()
            );
            assert!(stats.iter().all(|l| l.sum > 0.0), "{stats:?}");
        }
    }
}
