//! The virtual apparatus' own integration of eq. 1 — or of GGX's or Beckmann's lobe
//! ([`Strata::model`], `brdf::Model`) — over the tube (independent of `tables`).
//!
//! A point P sees the tube in a set of directions. Writing a direction with the tube's axis â as
//! the pole, ω = cos ψ · u(γ) + sin ψ · â, where u(γ) turns by γ in the cross-section plane away
//! from the direction towards the axis, the solid-angle element is exactly dω = cos ψ dψ dγ. The
//! tube covers |γ| < asin(r/ρ) (ρ: distance from P to the axis) and, for each γ, the ψ between the
//! tube's two ends as seen along that γ (the ray meets the cylinder at in-plane distance
//! ρ cos γ − √(r² − ρ² sin² γ)). The radiance is L = L_e ∫ f_r(ω, ω_o) (n̂·ω)⁺ dω. The diffuse
//! part is exact along ψ (its antiderivative, clipped at n̂'s horizon) and 4-point Gauss–Legendre
//! in sin γ across the tube, over the whole tube. The specular part is sampled with stratified
//! midpoints along ψ, only over the ψ range where the lobe is not negligible (found by a scan of
//! the centre line with a provable margin), and composite Gauss–Legendre across the tube, whose
//! edges cut the lobe ([`gamma_nodes`]). Eq. 1's lobe is evaluated in scalars along each γ; GGX's and Beckmann's
//! through `brdf::specular` at the same midpoints. GGX's tails (falling as tan⁻⁴θ_h, not as a
//! Gaussian) reach the whole tube: outside the clipped range they are integrated with
//! [`TAIL_STRATA`] coarser midpoints on each side.

use super::tube_scan::{first_near, Scan};
use super::ward_line::{lobe_sum, Lanes, Line, Midpoints};
use crate::brdf::{Model, ALPHA_MIN};
use crate::Vec3;

/// Midpoints along ψ on each side of the clipped range for GGX's tails (per γ, over
/// [`TAIL_GAMMA`] strata across the tube): the tails are smooth on the scale of their distance
/// from the peak, ≥ 4.5 α.
pub const TAIL_STRATA: usize = 24;
/// Strata across the tube for GGX's tails.
pub const TAIL_GAMMA: usize = 4;

/// The diffuse integral's 4-point Gauss–Legendre nodes and weights on [−1, 1], across the tube
/// (sin γ = x · sin γ_max).
const GAMMA_NODES: [(f64, f64); 4] = [
    (-0.861_136_311_594_052_6, 0.347_854_845_137_453_8),
    (-0.339_981_043_584_856_3, 0.652_145_154_862_546_1),
    (0.339_981_043_584_856_3, 0.652_145_154_862_546_1),
    (0.861_136_311_594_052_6, 0.347_854_845_137_453_8),
];

/// The specular integral's nodes across the tube, γ ∈ [−γ_max, γ_max], and their weights, rad:
/// composite 4-point Gauss–Legendre over ⌈n/4⌉ equal panels (2-point for n ≤ 2). The lobe is
/// cut by the tube's edges at ±γ_max, where midpoints err by O(h²) (3·10⁻³ of the peak at
/// α 0.05 with the default strata); Gauss–Legendre treats the cut as the interval's end.
fn gamma_nodes(g_max: f64, n: usize) -> impl Iterator<Item = (f64, f64)> {
    const TWO: [(f64, f64); 2] = [(-0.577_350_269_189_625_8, 1.0), (0.577_350_269_189_625_8, 1.0)];
    let nodes: &'static [(f64, f64)] = if n <= 2 { &TWO } else { &GAMMA_NODES };
    let panels = if n <= 2 { 1 } else { n.div_ceil(4) };
    let half = g_max / panels as f64;
    (0..panels).flat_map(move |k| {
        let centre = -g_max + (2 * k + 1) as f64 * half;
        nodes.iter().map(move |&(x, w)| (centre + x * half, w * half))
    })
}

/// Stratification of the simulator's specular integration (the diffuse part is closed form
/// along the tube and Gauss–Legendre across it).
#[derive(Clone, Copy, Debug)]
pub struct Strata {
    /// Specular strata are spaced at most `specular_spacing · α` radians apart (in ψ and γ),
    /// with at least `specular_min` along ψ and 2 across.
    pub specular_spacing: f64,
    /// The least number of specular strata along ψ.
    pub specular_min: usize,
    /// Centre-line scan resolution used to bound the specular lobe.
    pub scan: usize,
    /// The reflectance model whose specular lobe is integrated (`lls simulate --model`).
    pub model: Model,
}

impl Default for Strata {
    fn default() -> Self {
        Self {
            specular_spacing: 0.35,
            specular_min: 16,
            scan: 64,
            model: Model::Ward,
        }
    }
}

/// Geometry of the tube at one frame.
#[derive(Clone, Copy, Debug)]
pub struct TubePose {
    /// World position of the tube's centre, mm.
    pub centre_mm: Vec3,
    /// Unit vector along the tube's axis.
    pub axis: Vec3,
    /// The tube's radius, mm.
    pub radius_mm: f64,
    /// The tube's length, mm.
    pub length_mm: f64,
}

/// Radiance of P towards ω_o under a tube of unit radiance, split as
/// (∫ (n̂·ω)⁺ dω / π, ∫ f_spec,ρs=1 (n̂·ω)⁺ dω): multiply the first by ρ_d, the second by ρ_s.
pub fn radiance(p: &Vec3, n: &Vec3, wo: &Vec3, alpha: f64, tube: &TubePose, st: &Strata) -> (f64, f64) {
    let Some(v) = TubeView::of(p, tube) else {
        return (0.0, 0.0);
    };
    let diffuse = v.diffuse(n) / std::f64::consts::PI;
    let clip = v.specular_clip(n, wo, alpha, st);
    let specular = match clip {
        Some(clip) => {
            let spacing = st.specular_spacing * alpha.max(1e-3);
            let n_psi = (((clip.1 - clip.0) / spacing).ceil() as usize).clamp(st.specular_min, 160);
            let n_gamma = ((2.0 * v.g_max / spacing).ceil() as usize).clamp(2, 12);
            match st.model {
                Model::Ward => v.specular(n, wo, alpha, n_gamma, n_psi, clip),
                m => v.midpoints(m, n, wo, alpha, n_gamma, n_psi, clip),
            }
        }
        None => 0.0,
    };
    let tails = match st.model {
        Model::Ggx => v.ggx_tails(n, wo, alpha, clip),
        _ => 0.0,
    };
    (diffuse, specular + tails)
}

/// The tube as a point P sees it: the axis â, e1 from P's foot towards the axis, e2 = â × e1,
/// the half-angle γ_max the tube subtends, and the axis coordinates of its ends.
struct TubeView {
    a: Vec3,
    e1: Vec3,
    e2: Vec3,
    /// Distance from P to the axis, and the tube's radius (mm).
    rho: f64,
    r: f64,
    g_max: f64,
    /// Axis coordinates of the tube's ends, relative to P's foot on the axis.
    x_lo: f64,
    x_hi: f64,
}

impl TubeView {
    /// None when P lies inside the tube.
    fn of(p: &Vec3, tube: &TubePose) -> Option<Self> {
        let a = tube.axis;
        let w = tube.centre_mm - p; // from P to the tube centre
        let s_c = w.dot(&a); // axis coordinate of the tube centre relative to P's foot
        let perp = w - a * s_c;
        let rho = perp.norm();
        let r = tube.radius_mm;
        if rho <= r {
            return None;
        }
        let e1 = perp / rho;
        let half = 0.5 * tube.length_mm;
        Some(Self {
            a,
            e1,
            e2: a.cross(&e1),
            rho,
            r,
            g_max: (r / rho).asin(),
            x_lo: s_c - half,
            x_hi: s_c + half,
        })
    }

    /// In-plane distance along γ to where the ray meets the cylinder.
    fn dist_in_plane(&self, g: f64) -> f64 {
        let (sg, cg) = g.sin_cos();
        self.dist_in_plane_sc(sg, cg)
    }

    /// [`Self::dist_in_plane`] from sin γ and cos γ.
    fn dist_in_plane_sc(&self, sin_g: f64, cos_g: f64) -> f64 {
        let (rho, r) = (self.rho, self.r);
        rho * cos_g - (r * r - rho * rho * sin_g * sin_g).max(0.0).sqrt()
    }

    /// ∫ (n̂·ω)⁺ dω over the tube: Gauss–Legendre across it in σ = sin γ ([`GAMMA_NODES`],
    /// dγ = dσ / cos γ), and along ψ in closed form. With A = n̂·u(γ), B = n̂·â and t = tan ψ, the
    /// integrand (A cos ψ + B sin ψ)⁺ cos ψ has the antiderivative
    /// F = A (ψ + sin ψ cos ψ) / 2 + B sin²ψ / 2 = A (atan t + t / (1 + t²)) / 2 + B t² / (1 + t²) / 2
    /// on the t where A + B t > 0; the difference of the atans is one atan2.
    fn diffuse(&self, n: &Vec3) -> f64 {
        let b = n.dot(&self.a);
        let (n1, n2) = (n.dot(&self.e1), n.dot(&self.e2));
        let sin_max = self.r / self.rho;
        let mut acc = 0.0;
        for &(x, w) in &GAMMA_NODES {
            let sg = x * sin_max;
            let cg = (1.0 - sg * sg).sqrt();
            let d = self.rho * cg - (self.r * self.r - self.rho * self.rho * sg * sg).max(0.0).sqrt();
            let (mut t0, mut t1) = (self.x_lo / d, self.x_hi / d);
            let a = n1 * cg + n2 * sg;
            // The horizon of n̂ along this γ: A + B t = 0.
            if b > 0.0 {
                t0 = t0.max(-a / b);
            } else if b < 0.0 {
                t1 = t1.min(-a / b);
            } else if a <= 0.0 {
                continue;
            }
            if t1 > t0 {
                let (q0, q1) = (1.0 / (1.0 + t0 * t0), 1.0 / (1.0 + t1 * t1));
                let dpsi = (t1 - t0).atan2(1.0 + t0 * t1);
                let f = 0.5 * a * (dpsi + t1 * q1 - t0 * q0) + 0.5 * b * (t1 * t1 * q1 - t0 * t0 * q0);
                acc += f * w * sin_max / cg;
            }
        }
        acc
    }

    /// ∫ f_spec,ρs=1(ω, ω_o) (n̂·ω)⁺ dω over the tube, ψ clipped to `clip`, with `n_gamma` ×
    /// `n_psi` stratified midpoints. Eq. 1's lobe in scalars: along one γ, ω = u cos ψ + â sin ψ,
    /// so n̂·ω, and |ĥ|² = 2 + 2 ω·ω_o with ĥ = ω + ω_o, are linear in (cos ψ, sin ψ), which step
    /// by a fixed rotation.
    fn specular(&self, n: &Vec3, wo: &Vec3, alpha: f64, n_gamma: usize, n_psi: usize, clip: (f64, f64)) -> f64 {
        let cos_o = n.dot(wo);
        if cos_o <= 0.0 {
            return 0.0;
        }
        let a2 = alpha.max(ALPHA_MIN).powi(2);
        let (norm, inv_a2) = (1.0 / (4.0 * std::f64::consts::PI * a2), 1.0 / a2);
        let (na, awo) = (n.dot(&self.a), self.a.dot(wo));
        let mut acc = 0.0;
        // Most lines share their ψ range (the clip's, inside the tube's ends): their midpoints'
        // sines and cosines are computed once.
        let mut lanes: Option<(f64, f64, Lanes)> = None;
        for (g, dg) in gamma_nodes(self.g_max, n_gamma) {
            let (sg, cg) = g.sin_cos();
            let d = self.dist_in_plane_sc(sg, cg);
            let p0 = (self.x_lo / d).atan().max(clip.0);
            let p1 = (self.x_hi / d).atan().min(clip.1);
            if p1 <= p0 {
                continue;
            }
            let u = self.e1 * cg + self.e2 * sg;
            let dp = (p1 - p0) / n_psi as f64;
            let midpoints = Midpoints {
                first_rad: p0 + 0.5 * dp,
                step_rad: dp,
                count: n_psi,
            };
            let walk = match lanes {
                Some((f, st, l)) if f == midpoints.first_rad && st == dp => l,
                _ => midpoints.lanes(),
            };
            lanes = Some((midpoints.first_rad, dp, walk));
            let line = Line {
                nu: n.dot(&u),
                na,
                uwo: u.dot(wo),
                awo,
                cos_o,
                inv_a2,
            };
            let sum = lobe_sum(&walk, &line);
            acc += sum * norm / cos_o.sqrt() * dp * dg;
        }
        acc
    }

    /// ∫ f_spec,ρs=1(ω, ω_o) (n̂·ω)⁺ dω of `model`'s lobe (`brdf::specular`) over the tube, ψ
    /// clipped to `clip`, with `n_gamma` × `n_psi` stratified midpoints.
    #[allow(clippy::too_many_arguments)]
    fn midpoints(
        &self,
        model: Model,
        n: &Vec3,
        wo: &Vec3,
        alpha: f64,
        n_gamma: usize,
        n_psi: usize,
        clip: (f64, f64),
    ) -> f64 {
        gamma_nodes(self.g_max, n_gamma)
            .map(|(g, dg)| {
                let (p0, p1) = self.psi_range(g);
                self.line(model, n, wo, alpha, g, (p0.max(clip.0), p1.min(clip.1)), n_psi) * dg
            })
            .sum()
    }

    /// GGX's tails: the lobe over the parts of the tube outside `clip` (all of it when None),
    /// [`TAIL_GAMMA`] × [`TAIL_STRATA`] midpoints on each side.
    fn ggx_tails(&self, n: &Vec3, wo: &Vec3, alpha: f64, clip: Option<(f64, f64)>) -> f64 {
        let dg = 2.0 * self.g_max / TAIL_GAMMA as f64;
        (0..TAIL_GAMMA)
            .map(|ig| {
                let g = -self.g_max + (ig as f64 + 0.5) * dg;
                let (p0, p1) = self.psi_range(g);
                let (c0, c1) = clip.map_or((p1, p1), |(c0, c1)| (c0.clamp(p0, p1), c1.clamp(p0, p1)));
                let (c0, c1) = if c1 > c0 { (c0, c1) } else { (p1, p1) };
                let lo = self.line(Model::Ggx, n, wo, alpha, g, (p0, c0), TAIL_STRATA);
                let hi = self.line(Model::Ggx, n, wo, alpha, g, (c1, p1), TAIL_STRATA);
                (lo + hi) * dg
            })
            .sum()
    }

    /// The ψ range of the tube along γ.
    fn psi_range(&self, g: f64) -> (f64, f64) {
        let d = self.dist_in_plane(g);
        ((self.x_lo / d).atan(), (self.x_hi / d).atan())
    }

    /// ∫ f_spec (n̂·ω)⁺ cos ψ dψ along γ over `psi`, `k` midpoints (0 when the range is empty).
    #[allow(clippy::too_many_arguments)]
    fn line(&self, model: Model, n: &Vec3, wo: &Vec3, alpha: f64, g: f64, psi: (f64, f64), k: usize) -> f64 {
        if psi.1 <= psi.0 {
            return 0.0;
        }
        let u = self.e1 * g.cos() + self.e2 * g.sin();
        let dp = (psi.1 - psi.0) / k as f64;
        (0..k)
            .map(|i| {
                let (sp, cp) = (psi.0 + (i as f64 + 0.5) * dp).sin_cos();
                let wi = u * cp + self.a * sp;
                crate::brdf::specular(model, n, &wi, wo, alpha) * wi.dot(n).max(0.0) * cp
            })
            .sum::<f64>()
            * dp
    }

    /// ∫ f(ω) dω over the tube with stratified midpoints (the tests' brute-force reference), `n_gamma` × `n_psi`, ψ clipped to
    /// `psi_clip` where given.
    #[cfg(test)]
    fn integrate(&self, n_gamma: usize, n_psi: usize, psi_clip: Option<(f64, f64)>, f: &dyn Fn(&Vec3) -> f64) -> f64 {
        let (a, e1, e2, g_max) = (self.a, self.e1, self.e2, self.g_max);
        let dg = 2.0 * g_max / n_gamma as f64;
        let mut acc = 0.0;
        for ig in 0..n_gamma {
            let g = -g_max + (ig as f64 + 0.5) * dg;
            let d = self.dist_in_plane(g);
            let (mut p0, mut p1) = ((self.x_lo / d).atan(), (self.x_hi / d).atan());
            if let Some((c0, c1)) = psi_clip {
                p0 = p0.max(c0);
                p1 = p1.min(c1);
            }
            if p1 <= p0 {
                continue;
            }
            let u = e1 * g.cos() + e2 * g.sin();
            let dp = (p1 - p0) / n_psi as f64;
            for ip in 0..n_psi {
                let psi = p0 + (ip as f64 + 0.5) * dp;
                let (sp, cp) = psi.sin_cos();
                let wi = u * cp + a * sp;
                acc += f(&wi) * cp * dp * dg;
            }
        }
        acc
    }

    /// The ψ range where the specular lobe is not negligible, with its margin (None: nowhere).
    fn specular_clip(&self, n: &Vec3, wo: &Vec3, alpha: f64, st: &Strata) -> Option<(f64, f64)> {
        let (a, e1, e2, g_max) = (self.a, self.e1, self.e2, self.g_max);
        // Bound the specular lobe along ψ: scan the tube's centre line and both silhouette lines
        // (γ = 0, ±γ_max). Moving the direction by an angle ε moves the half vector by at most
        // ε/(2 cos θ_d) ≤ 1.5 ε (θ_d < 70°), so between scan points δ ≥ δ_scan − 1.5 (γ_max/2 + step/2).
        let (p0, p1) = (
            (self.x_lo / (self.rho - self.r)).atan(),
            (self.x_hi / (self.rho - self.r)).atan(),
        );
        let step = (p1 - p0) / st.scan as f64;
        let margin = 1.5 * 0.5 * (g_max + step);
        let limit = 4.5 * alpha.max(1e-3); // exp(−4.5²) ≈ 2e−9 of the peak
        let cos_thresh = if limit.atan() + margin < std::f64::consts::FRAC_PI_2 {
            (limit.atan() + margin).cos()
        } else {
            -1.0
        };
        // The three lines' n̂·u and u·ω_o: along each, ĥ·n̂ and |ĥ|² are linear in (cos ψ, sin ψ).
        let (cg, sg) = (g_max.cos(), g_max.sin());
        let edges = [e1, e1 * cg + e2 * sg, e1 * cg - e2 * sg].map(|u| (n.dot(&u), u.dot(wo)));
        let (na, awo, cos_o) = (n.dot(&a), a.dot(wo), n.dot(wo));
        let ct2 = cos_thresh * cos_thresh;
        // Quick rejection: every direction to the tube lies within γ_max of the plane through P and
        // the axis; the half vector then turns by at least half the angle between the mirror
        // direction of ω_o and that plane (|∂ĥ/∂ω_i| ≥ 1/2), so far from it there is no lobe.
        let mirror = n * (2.0 * cos_o) - wo;
        let off_plane = mirror.dot(&a.cross(&e1)).abs().min(1.0).asin();
        if 0.5 * (off_plane - g_max) > limit.atan() + 0.02 {
            return None;
        }
        if cos_thresh < 0.0 {
            return Some((p0 - margin, p0 + st.scan as f64 * step + margin));
        }
        let scan = Scan {
            lines: edges,
            na,
            awo,
            cos_o,
            cos2_threshold: ct2,
        };
        // The first scan point that is near from each end (the points between need no test).
        let first = first_near(p0, step, st.scan + 1, &scan)?;
        let last = st.scan - first_near(p0 + st.scan as f64 * step, -step, st.scan + 1 - first, &scan)?;
        let (lo, hi) = (p0 + first as f64 * step, p0 + last as f64 * step);
        Some((lo - margin, hi + margin))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tables::cylinder::{diffuse_radiance, specular_radiance, tube_samples, Quadrature, Tube};

    /// Poses and surface points of the accuracy tests: the tube near, far and beside the point,
    /// normals flat and tilted (so that the horizon cuts the tube), β = 0 and 15°.
    fn cases() -> Vec<(Vec3, Vec3, TubePose)> {
        let mut out = Vec::new();
        for &(x, z) in &[(3.0, 2.0), (-40.0, 50.0)] {
            for &n in &[
                Vec3::y(),
                Vec3::new(0.3, 1.0, -0.4).normalize(),
                Vec3::new(-0.9, 1.0, 0.2).normalize(),
            ] {
                for &zt in &[-130.0, -86.0, -20.0, 0.0, 60.0, 200.0] {
                    for &beta in &[0.0f64, 15f64.to_radians()] {
                        let pose = TubePose {
                            centre_mm: Vec3::new(0.0, 60.0, zt),
                            axis: Vec3::new(beta.cos(), 0.0, -beta.sin()),
                            radius_mm: 5.0,
                            length_mm: 500.0,
                        };
                        out.push((Vec3::new(x, 1.0, z), n, pose));
                    }
                }
            }
        }
        out
    }

    /// The diffuse integral, closed form along ψ, against brute-force stratified midpoints
    /// (256 × 20 000): within 2e−5 of the largest diffuse value (the 24 × 2 midpoints it replaced
    /// were 8e−4 off).
    #[test]
    fn diffuse_matches_brute_force() {
        let mut worst: f64 = 0.0;
        let mut peak: f64 = 0.0;
        for (p, n, pose) in cases() {
            let v = TubeView::of(&p, &pose).unwrap();
            let reference = v.integrate(256, 20_000, None, &|wi| wi.dot(&n).max(0.0));
            let fast = v.diffuse(&n);
            worst = worst.max((fast - reference).abs());
            peak = peak.max(reference);
        }
        assert!(worst < 2e-5 * peak, "worst {worst:e} of peak {peak:e}");
    }

    /// The specular integral against brute force over the whole tube (64 × 4000 midpoints of
    /// eq. 1's lobe), for α from the specular strip's 0.01 to the vellum's 0.25: within 5e−4 of
    /// the largest value (measured 1.6–1.9 · 10⁻⁴; 1.5e−3 at α = 0.01, where the 12 nodes across
    /// the tube are the cap; midpoints across the tube were 0.9–5.7 · 10⁻³ off).
    #[test]
    fn specular_matches_brute_force() {
        let st = Strata::default();
        for (alpha, tol) in [(0.01, 2e-3), (0.05, 5e-4), (0.07, 5e-4), (0.18, 5e-4), (0.25, 5e-4)] {
            let (mut worst, mut peak) = (0.0f64, 0.0f64);
            for (p, n, pose) in cases() {
                let wo = (Vec3::new(0.0, 344.0, -491.0) - p).normalize();
                let v = TubeView::of(&p, &pose).unwrap();
                let f = |wi: &Vec3| crate::brdf::ward_specular(&n, wi, &wo, alpha) * wi.dot(&n).max(0.0);
                let reference = v.integrate(64, 4000, None, &f);
                let (_, s) = radiance(&p, &n, &wo, alpha, &pose, &st);
                worst = worst.max((s - reference).abs());
                peak = peak.max(reference);
            }
            assert!(worst < tol * peak, "α = {alpha}: worst {worst:e} of peak {peak:e}");
        }
    }

    /// GGX's lobe (its clipped core and its coarse tails) and Beckmann's against brute force over
    /// the whole tube (64 × 4000 midpoints of `brdf::specular`): within 5e−4 of the largest value
    /// (measured 2 · 10⁻⁵ – 4.2 · 10⁻⁴).
    #[test]
    fn other_models_match_brute_force() {
        for model in [Model::Ggx, Model::Beckmann] {
            let st = Strata {
                model,
                ..Strata::default()
            };
            for alpha in [0.05, 0.18, 0.3] {
                let (mut worst, mut peak) = (0.0f64, 0.0f64);
                for (p, n, pose) in cases() {
                    let wo = (Vec3::new(0.0, 344.0, -491.0) - p).normalize();
                    let v = TubeView::of(&p, &pose).unwrap();
                    let f = |wi: &Vec3| crate::brdf::specular(model, &n, wi, &wo, alpha) * wi.dot(&n).max(0.0);
                    let reference = v.integrate(64, 4000, None, &f);
                    let (_, s) = radiance(&p, &n, &wo, alpha, &pose, &st);
                    worst = worst.max((s - reference).abs());
                    peak = peak.max(reference);
                }
                assert!(
                    worst < 5e-4 * peak,
                    "{model:?} α = {alpha}: worst {worst:e} of peak {peak:e}"
                );
            }
        }
    }

    /// The simulator's integration and the table's integration agree (two independent paths).
    #[test]
    fn agrees_with_table_path() {
        let p = Vec3::new(3.0, 0.0, 2.0);
        let n = Vec3::y();
        let wo = Vec3::new(0.05, 55f64.to_radians().cos(), 55f64.to_radians().sin()).normalize();
        for &(z, alpha) in &[
            (-86.0, 0.05),
            (-80.0, 0.05),
            (-86.0, 0.2),
            (-40.0, 0.3),
            (0.0, 0.1),
            (-130.0, 0.3),
        ] {
            let pose = TubePose {
                centre_mm: Vec3::new(0.0, 60.0, z),
                axis: Vec3::x(),
                radius_mm: 5.0,
                length_mm: 500.0,
            };
            let (d, s) = radiance(&p, &n, &wo, alpha, &pose, &Strata::default());
            let tube = Tube {
                centre_mm: pose.centre_mm,
                axis: pose.axis,
                radius_mm: 5.0,
                length_mm: 500.0,
            };
            let samples = tube_samples(
                &p,
                &tube,
                &Quadrature {
                    psi_panels: 200,
                    phi_nodes: 8,
                },
            );
            let d2 = diffuse_radiance(&samples, &n);
            assert!((d - d2).abs() / d2 < 1e-3, "z={z}: diffuse {d} vs {d2}");
            for model in Model::ALL {
                let st = Strata {
                    model,
                    ..Strata::default()
                };
                let s = if model == Model::Ward {
                    s
                } else {
                    radiance(&p, &n, &wo, alpha, &pose, &st).1
                };
                let mut s2 = [0.0];
                specular_radiance(model, &samples, &n, &wo, &[alpha], &mut s2);
                assert!(
                    (s - s2[0]).abs() <= 2e-3 * s2[0] + 1e-9,
                    "{model:?} z={z} α={alpha}: specular {s} vs {}",
                    s2[0]
                );
            }
        }
    }
}
