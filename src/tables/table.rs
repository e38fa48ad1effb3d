//! The reflectance table of one geometry and its per-pixel interpolation (paper §6.1, Fig. 6).
//!
//! For a surface point with its view direction and the tube's motion, D(τ) and S_α(τ) are
//! sampled on a uniform τ grid, and per α the statistics the fit matches (§6.3, eq. 2–4) are
//! computed over the analysis window τ ∈ [0, 2]: the sum S = ∫S_α, mean μ and deviation σ. Also
//! the integrals over the near-diffuse window τ ∈ [−a, a] that the diffuse estimate uses (§6.2,
//! extended so that a rough lobe's tail at t_d is accounted for, see `fit::flat`).
//! All integrals are in τ units (dτ), so a trace's sums over frames are divided by |Δ|.

use super::cylinder::{diffuse_radiance, diffuse_vector, specular_radiance, tube_samples, Quadrature, Tube};
use crate::capture::{Camera, LightRig, Pass};
use crate::registration::{register, PixelGeometry};
use crate::Vec3;
use rayon::prelude::*;

/// How tables are rendered.
#[derive(Clone, Debug)]
pub struct TableSettings {
    /// Roughness values, ascending.
    pub alphas: Vec<f64>,
    pub tau_min: f64,
    pub tau_step: f64,
    pub tau_count: usize,
    /// Half width a of the near-diffuse window [−a, a].
    pub near_half_width: f64,
    /// Anchor grid (columns, rows) over the image.
    pub grid: (usize, usize),
    pub quadrature: Quadrature,
}

impl Default for TableSettings {
    fn default() -> Self {
        Self {
            alphas: (0..=98).map(|k| 0.01 + 0.005 * k as f64).collect(),
            tau_min: -0.5,
            tau_step: 0.005,
            tau_count: 541,
            near_half_width: 0.15,
            grid: (3, 3),
            quadrature: Quadrature::default(),
        }
    }
}

impl TableSettings {
    pub fn tau(&self, i: usize) -> f64 {
        self.tau_min + self.tau_step * i as f64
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
    pub diffuse: Vec<f64>,
    /// Integrals of the diffuse vector V (x, y, z components): D for normal n̂ is n̂·V (§7.3).
    pub diffuse_vec_stats: [DiffuseStats; 3],
    /// `specular[k][i]` = S_{α_k}(τ_i).
    pub specular: Vec<Vec<f64>>,
    pub diffuse_stats: DiffuseStats,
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
fn lobe_stats(sp: &[f64], s: &TableSettings) -> LobeStats {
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
            let samples = tube_samples(&g.p_mm, &tube_at(g, rig, pass, s.tau(i)), &s.quadrature);
            diffuse[i] = diffuse_radiance(&samples, &g.normal);
            let v = diffuse_vector(&samples);
            for c in 0..3 {
                dvec[c][i] = v[c];
            }
            specular_radiance(&samples, &g.normal, &g.wo, &s.alphas, &mut buf);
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
        let na = s.alphas.len();
        let mut specular = vec![vec![vec![0.0; s.tau_count]; na]; normals.len()];
        let mut buf = vec![0.0; na];
        for i in 0..s.tau_count {
            let samples = tube_samples(&g.p_mm, &tube_at(g, rig, pass, s.tau(i)), &s.quadrature);
            for (sp, n) in specular.iter_mut().zip(normals) {
                specular_radiance(&samples, n, &g.wo, &s.alphas, &mut buf);
                for k in 0..na {
                    sp[k][i] = buf[k];
                }
            }
        }
        specular
            .iter()
            .map(|sp| sp.iter().map(|f| lobe_stats(f, s)).collect())
            .collect()
    }

    /// D(τ) by linear interpolation (0 outside the grid).
    pub fn diffuse_at(&self, s: &TableSettings, tau: f64) -> f64 {
        lerp_grid(&self.diffuse, s, tau)
    }

    /// S_{α_k}(τ) by linear interpolation.
    pub fn specular_at(&self, s: &TableSettings, k: usize, tau: f64) -> f64 {
        lerp_grid(&self.specular[k], s, tau)
    }
}

fn lerp_grid(f: &[f64], s: &TableSettings, tau: f64) -> f64 {
    let x = (tau - s.tau_min) / s.tau_step;
    if x < 0.0 || x > (f.len() - 1) as f64 {
        return 0.0;
    }
    let i = (x as usize).min(f.len() - 2);
    let t = x - i as f64;
    f[i] * (1.0 - t) + f[i + 1] * t
}

/// Tables at a grid of anchor pixels for one pass, interpolated bilinearly per pixel.
#[derive(Clone, Debug)]
pub struct TableSet {
    pub settings: TableSettings,
    width: f64,
    height: f64,
    /// Surface heights (mm) the anchors are rendered at, ascending (one level for flat objects).
    pub heights: Vec<f64>,
    /// Anchors, level-major; within a level row-major, `grid.0` columns × `grid.1` rows spanning
    /// the image edges.
    pub anchors: Vec<ReflectanceTable>,
}

/// Up to eight anchors (two height levels × four grid corners) and their weights.
pub type Corners = [(usize, f64); 8];

/// The tables of one pixel: the diffuse integrals interpolated, the lobe statistics read from
/// the anchors on demand (the fit touches a handful of the α entries, not all of them).
#[derive(Clone, Debug)]
pub struct PixelTable<'a> {
    set: &'a TableSet,
    pub diffuse: DiffuseStats,
    /// The anchors with non-zero weight (first `corner_count` entries).
    pub corners: Corners,
    pub corner_count: usize,
    /// The per-α statistics of those anchors, in the same order (read on every iteration of
    /// the fit: one indirection, not two).
    lobes: [&'a [LobeStats]; 8],
    /// σ of the first and the last α entry (the bounds every α search checks first).
    sigma_ends: (f64, f64),
}

/// What a fit reads of two neighbouring α entries k, k + 1 of a pixel's tables
/// ([`PixelTable::lobe_pair`]).
#[derive(Clone, Copy, Debug)]
pub struct LobePair {
    pub k: usize,
    near: [f64; 2],
    sum: [f64; 2],
    sigma: [f64; 2],
}

impl LobePair {
    /// ∫_near S_α and ∫_0^2 S_α at fractional index `idx` in [k, k + 1] (what the estimator's
    /// linear part needs; bit for bit those of [`PixelTable::stats_at`]).
    pub fn near_and_sum_at(&self, idx: f64) -> (f64, f64) {
        let f = idx - self.k as f64;
        let (a, b) = ((self.near[0], self.sum[0]), (self.near[1], self.sum[1]));
        (a.0 + f * (b.0 - a.0), a.1 + f * (b.1 - a.1))
    }
}

impl TableSet {
    /// Renders the anchor tables for `pass` seen by `camera` on the planes y = `heights_mm`
    /// (bilinear in the image, linear in height between the levels).
    pub fn render(
        camera: &Camera,
        rig: &LightRig,
        pass: &Pass,
        heights_mm: &[f64],
        settings: &TableSettings,
    ) -> Option<Self> {
        let (gw, gh) = settings.grid;
        let (w, h) = (camera.width() as f64, camera.height() as f64);
        let mut geoms = Vec::new();
        for &y in heights_mm {
            for j in 0..gh {
                for i in 0..gw {
                    let (u, v) = (
                        w * i as f64 / (gw - 1).max(1) as f64,
                        h * j as f64 / (gh - 1).max(1) as f64,
                    );
                    geoms.push(register(camera, rig, pass, u, v, y, Vec3::y())?);
                }
            }
        }
        let anchors = geoms
            .par_iter()
            .map(|g| ReflectanceTable::render(g, rig, pass, settings))
            .collect();
        Some(Self {
            settings: settings.clone(),
            width: w,
            height: h,
            heights: heights_mm.to_vec(),
            anchors,
        })
    }

    /// The anchors around continuous image point (u, v) at surface height `y_mm`, with weights.
    pub fn corners(&self, u: f64, v: f64, y_mm: f64) -> Corners {
        let (gw, gh) = self.settings.grid;
        let fx = (u / self.width * (gw - 1) as f64).clamp(0.0, (gw - 1) as f64);
        let fy = (v / self.height * (gh - 1) as f64).clamp(0.0, (gh - 1) as f64);
        let ix = (fx as usize).min(gw.saturating_sub(2));
        let iy = (fy as usize).min(gh.saturating_sub(2));
        let (tx, ty) = (fx - ix as f64, fy - iy as f64);
        let at = |i: usize, j: usize| j.min(gh - 1) * gw + i.min(gw - 1);
        let grid = [
            (at(ix, iy), (1.0 - tx) * (1.0 - ty)),
            (at(ix + 1, iy), tx * (1.0 - ty)),
            (at(ix, iy + 1), (1.0 - tx) * ty),
            (at(ix + 1, iy + 1), tx * ty),
        ];
        let hs = &self.heights;
        let (l0, l1, t) = if hs.len() < 2 {
            (0, 0, 0.0)
        } else {
            let k = hs.partition_point(|&x| x <= y_mm).clamp(1, hs.len() - 1) - 1;
            (k, k + 1, ((y_mm - hs[k]) / (hs[k + 1] - hs[k])).clamp(0.0, 1.0))
        };
        let per = gw * gh;
        let mut out = [(0usize, 0.0f64); 8];
        for (q, &(a, wgt)) in grid.iter().enumerate() {
            out[q] = (l0 * per + a, wgt * (1.0 - t));
            out[q + 4] = (l1 * per + a, wgt * t);
        }
        out
    }

    /// The tables of pixel (u, v) for a surface at height `y_mm`.
    pub fn pixel(&self, u: f64, v: f64, y_mm: f64) -> PixelTable<'_> {
        let all = self.corners(u, v, y_mm);
        let mut corners = [(0usize, 0.0f64); 8];
        let mut n = 0;
        for &(a, wgt) in &all {
            if wgt != 0.0 {
                corners[n] = (a, wgt);
                n += 1;
            }
        }
        let mut d = DiffuseStats::default();
        for &(a, wgt) in &corners[..n] {
            let t = &self.anchors[a];
            d.near += wgt * t.diffuse_stats.near;
            d.at_td += wgt * t.diffuse_stats.at_td;
            for k in 0..3 {
                d.m[k] += wgt * t.diffuse_stats.m[k];
            }
        }
        let mut lobes: [&[LobeStats]; 8] = [&[]; 8];
        for (l, &(a, _)) in lobes.iter_mut().zip(&corners[..n]) {
            *l = &self.anchors[a].stats;
        }
        let mut t = PixelTable {
            set: self,
            diffuse: d,
            corners,
            corner_count: n,
            lobes,
            sigma_ends: (0.0, 0.0),
        };
        t.sigma_ends = (t.sigma(0), t.sigma(self.settings.alphas.len() - 1));
        t
    }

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

    /// D(τ) and S_α(τ) at a pixel (corners from [`TableSet::corners`]) for fractional α index.
    pub fn lobes_at(&self, corners: &Corners, alpha_index: f64, tau: f64) -> (f64, f64) {
        let k = (alpha_index as usize).min(self.settings.alphas.len() - 2);
        let f = alpha_index - k as f64;
        let (mut d, mut sp) = (0.0, 0.0);
        for &(a, wgt) in corners {
            if wgt == 0.0 {
                continue;
            }
            let t = &self.anchors[a];
            d += wgt * t.diffuse_at(&self.settings, tau);
            sp += wgt
                * ((1.0 - f) * t.specular_at(&self.settings, k, tau) + f * t.specular_at(&self.settings, k + 1, tau));
        }
        (d, sp)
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

impl PixelTable<'_> {
    /// The diffuse-lobe integrals for surface normal `n` (§7.3's D′ for that normal).
    pub fn diffuse_for_normal(&self, n: &Vec3) -> DiffuseStats {
        let mut d = DiffuseStats::default();
        for &(a, wgt) in &self.corners[..self.corner_count] {
            let v = &self.set.anchors[a].diffuse_vec_stats;
            for c in 0..3 {
                let s = wgt * n[c];
                d.near += s * v[c].near;
                d.at_td += s * v[c].at_td;
                for k in 0..3 {
                    d.m[k] += s * v[c].m[k];
                }
            }
        }
        d
    }

    /// Number of α entries.
    pub fn alpha_count(&self) -> usize {
        self.set.settings.alphas.len()
    }

    /// The lobe statistics of α entry `k`, interpolated over the pixel's anchors.
    pub fn stats(&self, k: usize) -> LobeStats {
        let mut o = LobeStats::default();
        for (&(_, wgt), l) in self.corners[..self.corner_count].iter().zip(&self.lobes) {
            let s = &l[k];
            o.near += wgt * s.near;
            o.sum += wgt * s.sum;
            o.mu += wgt * s.mu;
            o.sigma += wgt * s.sigma;
        }
        o
    }

    fn sigma(&self, k: usize) -> f64 {
        let mut s = 0.0;
        for (&(_, wgt), l) in self.corners[..self.corner_count].iter().zip(&self.lobes) {
            s += wgt * l[k].sigma;
        }
        s
    }

    /// Fractional α index whose lobe has deviation `sigma` (σ(α) rises with α). None when σ is
    /// above the table's range; clamps to the first entry below it. The interval of fractional
    /// index `hint` (the last estimate; NaN for none) and its neighbours are tried before
    /// searching (an iteration's next σ is seldom more than a few entries away).
    pub fn alpha_index_near(&self, sigma: f64, hint: f64) -> Option<f64> {
        self.alpha_index_from(sigma, hint, None)
    }

    /// [`PixelTable::alpha_index_near`], reading σ of the hint's interval from `pair` when it
    /// holds that interval (the fit's last look-up: [`PixelTable::lobe_pair`]).
    pub fn alpha_index_from(&self, sigma: f64, hint: f64, pair: Option<&LobePair>) -> Option<f64> {
        let n = self.alpha_count();
        if !sigma.is_finite() || sigma > self.sigma_ends.1 {
            return None;
        }
        if sigma <= self.sigma_ends.0 {
            return Some(0.0);
        }
        let at = |k: usize, a: f64, b: f64| Some(k as f64 + if b > a { (sigma - a) / (b - a) } else { 0.0 });
        if hint.is_finite() && hint >= 0.0 {
            // The interval (σ_k, σ_k+1] holding σ, walking from the hint's up or down.
            let mut k = (hint as usize).min(n - 2);
            let (mut a, mut b) = match pair {
                Some(p) if p.k == k => (p.sigma[0], p.sigma[1]),
                _ => (self.sigma(k), self.sigma(k + 1)),
            };
            for _ in 0..4 {
                if a < sigma && sigma <= b {
                    return at(k, a, b);
                }
                if sigma > b && k + 2 < n {
                    k += 1;
                    (a, b) = (b, self.sigma(k + 1));
                } else if sigma <= a && k > 0 {
                    k -= 1;
                    (a, b) = (self.sigma(k), a);
                } else {
                    break;
                }
            }
        }
        // Largest k with σ_k < sigma (σ increasing), by bisection.
        let (mut lo, mut hi) = (0usize, n - 1);
        while hi - lo > 1 {
            let mid = (lo + hi) / 2;
            if self.sigma(mid) < sigma {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        at(lo, self.sigma(lo), self.sigma(lo + 1))
    }

    /// The α entry below fractional index `idx` (the first of the two it lies between).
    pub fn entry_below(&self, idx: f64) -> usize {
        (idx as usize).min(self.alpha_count() - 2)
    }

    /// ∫_near S, ∫_0^2 S and σ of α entries k and k + 1, interpolated over the pixel's anchors
    /// (one walk over them; the values [`PixelTable::stats`] gives, and those
    /// [`PixelTable::alpha_index_near`] reads).
    pub fn lobe_pair(&self, k: usize) -> LobePair {
        let (mut a, mut b) = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0));
        for (&(_, wgt), l) in self.corners[..self.corner_count].iter().zip(&self.lobes) {
            let (s, t) = (&l[k], &l[k + 1]);
            a.0 += wgt * s.near;
            a.1 += wgt * s.sum;
            a.2 += wgt * s.sigma;
            b.0 += wgt * t.near;
            b.1 += wgt * t.sum;
            b.2 += wgt * t.sigma;
        }
        LobePair {
            k,
            near: [a.0, b.0],
            sum: [a.1, b.1],
            sigma: [a.2, b.2],
        }
    }

    /// Statistics at a fractional α index.
    pub fn stats_at(&self, idx: f64) -> LobeStats {
        let k = (idx as usize).min(self.alpha_count() - 2);
        let f = idx - k as f64;
        let (a, b) = (self.stats(k), self.stats(k + 1));
        let l = |x: f64, y: f64| x + f * (y - x);
        LobeStats {
            near: l(a.near, b.near),
            sum: l(a.sum, b.sum),
            mu: l(a.mu, b.mu),
            sigma: l(a.sigma, b.sigma),
        }
    }
}

/// α at a fractional index.
pub fn alpha_at(alphas: &[f64], idx: f64) -> f64 {
    let k = (idx as usize).min(alphas.len() - 2);
    alphas[k] + (idx - k as f64) * (alphas[k + 1] - alphas[k])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shared_tube_samples_give_the_statistics_of_a_table_per_normal() {
        // §7.2's tilted normals through one sampling of the tube: the same numbers, bit for bit,
        // as rendering a whole table for each normal.
        let (cam, pass) = crate::capture::test_rig(-300.0, 600);
        let rig = LightRig::default();
        let g = register(&cam, &rig, &pass, 20.5, 30.5, 0.0, Vec3::y()).unwrap();
        let s = TableSettings {
            alphas: vec![0.02, 0.1, 0.3],
            tau_step: 0.01,
            tau_count: 271,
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
