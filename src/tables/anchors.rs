//! The anchor grid (§6.1, deviation from the paper): a pass's reflectance tables rendered at a
//! grid of anchor pixels (and at up to two surface heights), and their bilinear interpolation to
//! one pixel ([`PixelTable`]), which the fit's α search reads.

use super::table::{DiffuseStats, LobeStats, ReflectanceTable, TableSettings};
use super::tilt::TiltShape;
use crate::capture::{Camera, LightRig, Pass};
use crate::registration::register;
use crate::Vec3;
use rayon::prelude::*;

/// Tables at a grid of anchor pixels for one pass, interpolated bilinearly per pixel.
#[derive(Clone, Debug)]
pub struct TableSet {
    /// The settings the anchors were rendered with.
    pub settings: TableSettings,
    pub(super) width: f64,
    pub(super) height: f64,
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
    /// The diffuse integrals, interpolated bilinearly from the anchors (ρ_d = 1).
    pub diffuse: DiffuseStats,
    /// The anchors with non-zero weight (first `corner_count` entries).
    pub corners: Corners,
    /// How many entries of `corners` are used.
    pub corner_count: usize,
    /// The per-α statistics of those anchors, in the same order (read on every iteration of
    /// the fit: one indirection, not two).
    lobes: [&'a [LobeStats]; 8],
    /// σ of the first and the last α entry (the bounds every α search checks first).
    sigma_ends: (f64, f64),
    /// The lobe's shape for a tilted normal (§7.3 refit, [`super::tilt`]): ∫_near, ∫ and σ of
    /// every α entry scaled by its ratios; None for the untilted surface.
    tilt: Option<Box<TiltShape<'a>>>,
}

/// What a fit reads of two neighbouring α entries k, k + 1 of a pixel's tables
/// ([`PixelTable::lobe_pair`]).
#[derive(Clone, Copy, Debug)]
pub struct LobePair {
    /// Index of the lower α entry of the pair.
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
            tilt: None,
        };
        t.sigma_ends = (t.sigma(0), t.sigma(self.settings.alphas.len() - 1));
        t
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

impl<'a> PixelTable<'a> {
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
        let r = self.tilt_ratio(k);
        (o.near, o.sum, o.sigma) = (o.near * r[0], o.sum * r[1], o.sigma * r[2]);
        o
    }

    /// This table with the lobe's shape for a tilted normal ([`super::tilt`]).
    pub fn tilted(&self, shape: TiltShape<'a>) -> Self {
        let mut t = Self {
            tilt: Some(Box::new(shape)),
            ..self.clone()
        };
        t.sigma_ends = (t.sigma(0), t.sigma(self.alpha_count() - 1));
        t
    }

    /// The ratios (∫_near, ∫, σ) of α entry `k`'s tilted lobe to its untilted one (1 untilted).
    fn tilt_ratio(&self, k: usize) -> [f64; 3] {
        match &self.tilt {
            Some(t) => t.ratio(self.set.settings.alphas[k]),
            None => [1.0; 3],
        }
    }

    fn sigma(&self, k: usize) -> f64 {
        let mut s = 0.0;
        for (&(_, wgt), l) in self.corners[..self.corner_count].iter().zip(&self.lobes) {
            s += wgt * l[k].sigma;
        }
        match &self.tilt {
            Some(t) => s * t.sigma_ratio(self.set.settings.alphas[k]),
            None => s,
        }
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
        let (ra, rb) = (self.tilt_ratio(k), self.tilt_ratio(k + 1));
        LobePair {
            k,
            near: [a.0 * ra[0], b.0 * rb[0]],
            sum: [a.1 * ra[1], b.1 * rb[1]],
            sigma: [a.2 * ra[2], b.2 * rb[2]],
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
