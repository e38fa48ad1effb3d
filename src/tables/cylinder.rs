//! Numerical integration of eq. 1 (or another `brdf::Model`'s lobe) over the visible surface of
//! the cylindrical tube, the fitter's path (paper §6.1: "we uniformly sample the light
//! transversely and radially").
//!
//! Radiance towards ω_o of a surface point under a tube of unit radiance:
//! L = ∫_A f_r(ω_i, ω_o) cos θ_i cos θ_l / r² dA, over the tube's area A facing the point.
//! Points on the tube are parameterised by the axis coordinate s and the angle φ around it,
//! dA = r_tube ds dφ. The axis coordinate is sampled through s = s₀ + ρ tan ψ (ψ in composite
//! Gauss–Legendre panels, which concentrates samples near the foot of the point on the axis where
//! the lobes are) and φ by Gauss–Legendre over the arc visible from the point. The end caps are
//! ignored (a neon tube's ends are dark). Where a sharp lobe meets the tube the tables sample
//! it more finely there (`super::focus`). The virtual apparatus integrates the same physics on a
//! separate path (`simulate::tube`), so the two check each other.

use crate::Vec3;

/// The tube at one instant: axis centre, unit axis direction, radius and length (mm).
#[derive(Clone, Copy, Debug)]
pub struct Tube {
    /// Centre of the tube's axis, world mm.
    pub centre_mm: Vec3,
    /// Unit direction of the axis, â.
    pub axis: Vec3,
    /// Radius of the tube, mm.
    pub radius_mm: f64,
    /// Length of the luminous part along the axis, mm.
    pub length_mm: f64,
}

/// Quadrature resolution of the table path.
#[derive(Clone, Copy, Debug)]
pub struct Quadrature {
    /// Gauss–Legendre panels along ψ (4 nodes each).
    pub psi_panels: usize,
    /// Gauss–Legendre nodes over the visible arc.
    pub phi_nodes: usize,
}

impl Default for Quadrature {
    fn default() -> Self {
        Self {
            psi_panels: 32,
            phi_nodes: 4,
        }
    }
}

/// A sample of the tube as seen from a point: incident direction and solid-angle weight.
#[derive(Clone, Copy, Debug)]
pub struct DirSample {
    /// Unit direction from the surface point towards the sample, ω_i.
    pub wi: Vec3,
    /// Solid angle the sample stands for, sr (cos θ_l dA / r², times its quadrature weight).
    pub d_omega: f64,
}

/// Gauss–Legendre nodes and weights on [−1, 1] for n = 1..=8.
pub(super) fn gauss_legendre(n: usize) -> (Vec<f64>, Vec<f64>) {
    // Newton iteration on Legendre polynomials (standard; no crate offers this on its own).
    let mut x = vec![0.0; n];
    let mut w = vec![0.0; n];
    for i in 0..n {
        let mut z = (std::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
        for _ in 0..100 {
            let (mut p1, mut p2) = (1.0, 0.0);
            for j in 0..n {
                let p3 = p2;
                p2 = p1;
                p1 = ((2 * j + 1) as f64 * z * p2 - j as f64 * p3) / (j + 1) as f64;
            }
            let pp = n as f64 * (z * p1 - p2) / (z * z - 1.0);
            let z1 = z;
            z = z1 - p1 / pp;
            if (z - z1).abs() < 1e-15 {
                w[i] = 2.0 / ((1.0 - z * z) * pp * pp);
                break;
            }
            w[i] = 2.0 / ((1.0 - z * z) * pp * pp);
        }
        x[i] = z;
    }
    (x, w)
}

/// The tube's cross-section as seen from a point: the frame the quadratures sample it in.
#[derive(Clone, Copy, Debug)]
pub(super) struct Section {
    /// The point's coordinate along the axis, from the centre (mm).
    pub s0: f64,
    /// The point's distance from the axis (mm).
    pub rho: f64,
    /// Unit vector from the axis towards the point, perpendicular to it.
    pub e1: Vec3,
    /// â × e1.
    pub e2: Vec3,
    /// ψ of the tube's two ends (s = s₀ + ρ tan ψ).
    pub psi: (f64, f64),
}

impl Section {
    /// The section of `tube` seen from `p`, or None when the point is inside the tube.
    pub fn new(p: &Vec3, tube: &Tube) -> Option<Self> {
        let a = tube.axis;
        let w = p - tube.centre_mm;
        let s0 = w.dot(&a);
        let perp = w - a * s0;
        let rho = perp.norm();
        if rho <= tube.radius_mm * 1.0001 {
            return None;
        }
        let e1 = perp / rho;
        let half = 0.5 * tube.length_mm;
        Some(Section {
            s0,
            rho,
            e1,
            e2: a.cross(&e1),
            psi: (((-half - s0) / rho).atan(), ((half - s0) / rho).atan()),
        })
    }

    /// The axis coordinate and its weight (ds/dψ times the Gauss–Legendre weight) at each node
    /// of `panels` 4-node panels over ψ ∈ [lo, hi].
    pub fn along(&self, lo: f64, hi: f64, panels: usize) -> Vec<(f64, f64)> {
        let (px, pw) = gauss_legendre(4);
        let dpsi = (hi - lo) / panels as f64;
        let mut out = Vec::with_capacity(4 * panels);
        for panel in 0..panels {
            let start = lo + panel as f64 * dpsi;
            for (&xm, &wm) in px.iter().zip(&pw) {
                let psi = start + 0.5 * dpsi * (xm + 1.0);
                let ds_dpsi = self.rho / (psi.cos() * psi.cos());
                out.push((self.s0 + self.rho * psi.tan(), ds_dpsi * 0.5 * dpsi * wm));
            }
        }
        out
    }
}

/// The directions under which `p` sees the tube, with solid-angle weights summing to the tube's
/// visible solid angle. Empty when the point is inside the tube.
pub fn tube_samples(p: &Vec3, tube: &Tube, q: &Quadrature) -> Vec<DirSample> {
    let Some(sec) = Section::new(p, tube) else {
        return Vec::new();
    };
    let along = sec.along(sec.psi.0, sec.psi.1, q.psi_panels);
    let mut out = Vec::with_capacity(q.phi_nodes * along.len());
    arc_samples(p, tube, &sec, q.phi_nodes, &along, &mut out);
    out
}

/// The samples of the axis nodes `along` (from [`Section::along`]) at `phi_nodes`
/// Gauss–Legendre nodes over the visible arc (|φ| < acos(r/ρ) around e1), into `out`.
pub(super) fn arc_samples(
    p: &Vec3,
    tube: &Tube,
    sec: &Section,
    phi_nodes: usize,
    along: &[(f64, f64)],
    out: &mut Vec<DirSample>,
) {
    let r = tube.radius_mm;
    let phi_v = (r / sec.rho).acos();
    let (gx, gw) = gauss_legendre(phi_nodes);
    for (k, &xk) in gx.iter().enumerate() {
        let phi = phi_v * xk;
        let wphi = phi_v * gw[k];
        let normal = sec.e1 * phi.cos() + sec.e2 * phi.sin();
        let x_perp = normal * r; // surface point relative to the axis, in the cross-section
        for &(s, w_s) in along {
            let x = tube.centre_mm + tube.axis * s + x_perp;
            let d = x - p;
            let dist2 = d.norm_squared();
            let dist = dist2.sqrt();
            let wi = d / dist;
            let cos_l = -normal.dot(&wi);
            if cos_l <= 0.0 {
                continue;
            }
            let d_omega = cos_l / dist2 * r * wphi * w_s;
            out.push(DirSample { wi, d_omega });
        }
    }
}

/// D for one tube position: radiance of a Lambertian point (ρ_d = 1, normal `n`) under a tube
/// of unit radiance, ∫ (1/π) cos θ_i dω.
pub fn diffuse_radiance(samples: &[DirSample], n: &Vec3) -> f64 {
    samples.iter().map(|s| s.wi.dot(n).max(0.0) * s.d_omega).sum::<f64>() * std::f64::consts::FRAC_1_PI
}

/// The vector (1/π) ∫ ω_i dω over the tube: the Lambertian lobe for any normal n̂ is n̂·V while
/// the whole tube lies above the tangent plane (used for the refit's diffuse lobes, §7.3).
pub fn diffuse_vector(samples: &[DirSample]) -> Vec3 {
    samples.iter().fold(Vec3::zeros(), |acc, s| acc + s.wi * s.d_omega) * std::f64::consts::FRAC_1_PI
}

/// S_α for one tube position and each α in `alphas`: ∫ f_spec(ρ_s = 1) cos θ_i dω, with the
/// specular lobe of `model` (eq. 1's through the vectorised exponential below; GGX's and
/// Beckmann's by `brdf::specular`, a plain loop).
pub fn specular_radiance(
    model: crate::brdf::Model,
    samples: &[DirSample],
    n: &Vec3,
    wo: &Vec3,
    alphas: &[f64],
    out: &mut [f64],
) {
    out.iter_mut().for_each(|v| *v = 0.0);
    if model != crate::brdf::Model::Ward {
        other_lobes(model, samples, n, wo, alphas, out);
        return;
    }
    let cos_o = wo.dot(n);
    if cos_o <= 0.0 {
        return;
    }
    // 1/α² per entry (α floored as in `brdf::ward_specular`).
    let inv_a2: Vec<f64> = alphas
        .iter()
        .map(|&a| 1.0 / a.max(crate::brdf::ALPHA_MIN).powi(2))
        .collect();
    for s in samples {
        let cos_i = s.wi.dot(n);
        if cos_i <= 0.0 {
            continue;
        }
        let h = s.wi + wo;
        let hn = h.dot(n);
        if hn <= 0.0 {
            continue;
        }
        let tan2 = ((h.norm_squared() - hn * hn) / (hn * hn)).max(0.0);
        // Eq. 1's lobe, exp(−tan²δ/α²) / (4π α² √(cos_i cos_o)), with the α-independent factor
        // hoisted. Skip α whose lobe is negligible here (exp(−60) ≈ 1e−26): α is ascending, so
        // those are the first ones.
        let base = cos_i * s.d_omega / (4.0 * std::f64::consts::PI * (cos_i * cos_o).sqrt());
        let first = inv_a2.partition_point(|&v| tan2 * v > 60.0);
        add_lobes(&mut out[first..], &inv_a2[first..], tan2, base);
    }
}

/// [`specular_radiance`] for GGX and Beckmann: the half vector once per sample, the lobe per α
/// (`brdf::ggx::ggx_lobe`, `brdf::beckmann::beckmann_lobe`).
fn other_lobes(model: crate::brdf::Model, samples: &[DirSample], n: &Vec3, wo: &Vec3, alphas: &[f64], out: &mut [f64]) {
    use crate::brdf::{beckmann::beckmann_lobe, ggx::ggx_lobe, half_angle, Model};
    let cos_o = wo.dot(n);
    if cos_o <= 0.0 {
        return;
    }
    for s in samples {
        let cos_i = s.wi.dot(n);
        let Some((tan2, cos_h)) = half_angle(n, &s.wi, wo).filter(|_| cos_i > 0.0) else {
            continue;
        };
        let w = cos_i * s.d_omega;
        for (o, &a) in out.iter_mut().zip(alphas) {
            *o += w * match model {
                Model::Ggx => ggx_lobe(cos_h, cos_i, cos_o, a),
                _ => beckmann_lobe(tan2, cos_h, cos_i, cos_o, a),
            };
        }
    }
}

/// out[k] += base · (1/α_k²) · exp(−tan²δ / α_k²) for every k: the inner loop of
/// [`specular_radiance`], compiled for AVX-512 or AVX2 where the processor has them (the same
/// arithmetic lane by lane, so the tables do not depend on the machine).
#[allow(unsafe_code)]
fn add_lobes(out: &mut [f64], inv_a2: &[f64], tan2: f64, base: f64) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the processor supports AVX-512F (checked just above).
            unsafe { add_lobes_avx512(out, inv_a2, tan2, base) };
            return;
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the processor supports AVX2 (checked just above).
            unsafe { add_lobes_avx2(out, inv_a2, tan2, base) };
            return;
        }
    }
    add_lobes_body(out, inv_a2, tan2, base);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
#[allow(unsafe_code)]
unsafe fn add_lobes_avx512(out: &mut [f64], inv_a2: &[f64], tan2: f64, base: f64) {
    add_lobes_body(out, inv_a2, tan2, base);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[allow(unsafe_code)]
unsafe fn add_lobes_avx2(out: &mut [f64], inv_a2: &[f64], tan2: f64, base: f64) {
    add_lobes_body(out, inv_a2, tan2, base);
}

#[inline(always)]
fn add_lobes_body(out: &mut [f64], inv_a2: &[f64], tan2: f64, base: f64) {
    for (o, &ia) in out.iter_mut().zip(inv_a2) {
        // Single-precision exponential (relative error < 3e−7): the tables need 1e−4, and the
        // sum over samples stays in f64.
        *o += base * ia * super::exp::exp_nonpositive(-(tan2 * ia)) as f64;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gauss_legendre_integrates_polynomials() {
        for n in 1..=8 {
            let (x, w) = gauss_legendre(n);
            let deg = 2 * n - 1;
            let q: f64 = x.iter().zip(&w).map(|(x, w)| w * x.powi(deg as i32 - 1)).sum();
            let exact = if (deg - 1) % 2 == 0 { 2.0 / deg as f64 } else { 0.0 };
            assert!((q - exact).abs() < 1e-12, "n={n}: {q} vs {exact}");
        }
    }

    /// Solid angle of a long thin tube seen broadside ≈ 2r/ρ · π (integral of cos ψ over ψ).
    #[test]
    fn solid_angle_of_long_tube() {
        let tube = Tube {
            centre_mm: Vec3::new(0.0, 60.0, 0.0),
            axis: Vec3::x(),
            radius_mm: 5.0,
            length_mm: 1e6,
        };
        let p = Vec3::zeros();
        let s = tube_samples(
            &p,
            &tube,
            &Quadrature {
                psi_panels: 200,
                phi_nodes: 8,
            },
        );
        let omega: f64 = s.iter().map(|s| s.d_omega).sum();
        // Exact: ∫∫ cos ψ dψ dγ over |γ| < asin(r/ρ), ψ ∈ (−π/2, π/2) = 2·2·asin(r/ρ).
        let exact = 4.0 * (5.0f64 / 60.0).asin();
        assert!((omega - exact).abs() / exact < 1e-4, "{omega} vs {exact}");
    }
}
