//! The virtual apparatus' own integration of eq. 1 over the tube (independent of `tables`).
//!
//! A point P sees the tube in a set of directions. Writing a direction with the tube's axis â as
//! the pole, ω = cos ψ · u(γ) + sin ψ · â, where u(γ) turns by γ in the cross-section plane away
//! from the direction towards the axis, the solid-angle element is exactly dω = cos ψ dψ dγ. The
//! tube covers |γ| < asin(r/ρ) (ρ: distance from P to the axis) and, for each γ, the ψ between the
//! tube's two ends as seen along that γ (the ray meets the cylinder at in-plane distance
//! ρ cos γ − √(r² − ρ² sin² γ)). Both are sampled with stratified midpoints. The radiance is
//! L = L_e ∫ f_r(ω, ω_o) (n̂·ω)⁺ dω. The specular part is only integrated over the ψ range where
//! the lobe is not negligible (found by a scan of the centre line with a provable margin), with
//! more strata; the diffuse part always over the whole tube.

use crate::brdf::ward_specular;
use crate::Vec3;

/// Stratification of the simulator's integration.
#[derive(Clone, Copy, Debug)]
pub struct Strata {
    pub diffuse_psi: usize,
    pub diffuse_gamma: usize,
    /// Specular strata are spaced at most `specular_spacing · α` radians apart (in ψ and γ),
    /// with at least `specular_min` along ψ and 2 across.
    pub specular_spacing: f64,
    pub specular_min: usize,
    /// Centre-line scan resolution used to bound the specular lobe.
    pub scan: usize,
}

impl Default for Strata {
    fn default() -> Self {
        Self {
            diffuse_psi: 24,
            diffuse_gamma: 2,
            specular_spacing: 0.35,
            specular_min: 16,
            scan: 64,
        }
    }
}

/// Geometry of the tube at one frame.
#[derive(Clone, Copy, Debug)]
pub struct TubePose {
    pub centre_mm: Vec3,
    pub axis: Vec3,
    pub radius_mm: f64,
    pub length_mm: f64,
}

/// Radiance of P towards ω_o under a tube of unit radiance, split as
/// (∫ (n̂·ω)⁺ dω / π, ∫ f_spec,ρs=1 (n̂·ω)⁺ dω): multiply the first by ρ_d, the second by ρ_s.
pub fn radiance(p: &Vec3, n: &Vec3, wo: &Vec3, alpha: f64, tube: &TubePose, st: &Strata) -> (f64, f64) {
    let Some(v) = TubeView::of(p, tube) else {
        return (0.0, 0.0);
    };
    let diffuse = v.integrate(st.diffuse_gamma, st.diffuse_psi, None, &|wi| wi.dot(n).max(0.0)) / std::f64::consts::PI;
    let specular = match v.specular_clip(n, wo, alpha, st) {
        Some(clip) => {
            let spacing = st.specular_spacing * alpha.max(1e-3);
            let n_psi = (((clip.1 - clip.0) / spacing).ceil() as usize).clamp(st.specular_min, 160);
            let n_gamma = ((2.0 * v.g_max / spacing).ceil() as usize).clamp(2, 12);
            v.integrate(n_gamma, n_psi, Some(clip), &|wi| {
                let c = wi.dot(n);
                if c <= 0.0 {
                    0.0
                } else {
                    ward_specular(n, wi, wo, alpha) * c
                }
            })
        }
        None => 0.0,
    };
    (diffuse, specular)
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
        let (rho, r) = (self.rho, self.r);
        rho * g.cos() - (r * r - rho * rho * g.sin() * g.sin()).max(0.0).sqrt()
    }

    /// ∫ f(ω) dω over the tube with stratified midpoints, `n_gamma` × `n_psi`, ψ clipped to
    /// `psi_clip` where given.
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
        let edges = [
            e1,
            e1 * g_max.cos() + e2 * g_max.sin(),
            e1 * g_max.cos() - e2 * g_max.sin(),
        ];
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        // Quick rejection: every direction to the tube lies within γ_max of the plane through P and
        // the axis; the half vector then turns by at least half the angle between the mirror
        // direction of ω_o and that plane (|∂ĥ/∂ω_i| ≥ 1/2), so far from it there is no lobe.
        let mirror = n * (2.0 * n.dot(wo)) - wo;
        let off_plane = mirror.dot(&a.cross(&e1)).abs().min(1.0).asin();
        let scan = if 0.5 * (off_plane - g_max) > limit.atan() + 0.02 {
            0
        } else {
            st.scan
        };
        for k in 0..=scan {
            if scan == 0 {
                break;
            }
            let psi = p0 + k as f64 * step;
            let (sp, cp) = psi.sin_cos();
            let near = edges.iter().any(|u| {
                let h = u * cp + a * sp + wo;
                h.dot(n) > cos_thresh * h.norm()
            });
            if near {
                lo = lo.min(psi);
                hi = hi.max(psi);
            }
        }
        (lo <= hi).then_some((lo - margin, hi + margin))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tables::cylinder::{diffuse_radiance, specular_radiance, tube_samples, Quadrature, Tube};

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
            let mut s2 = [0.0];
            specular_radiance(&samples, &n, &wo, &[alpha], &mut s2);
            assert!((d - d2).abs() / d2 < 1e-3, "z={z}: diffuse {d} vs {d2}");
            assert!(
                (s - s2[0]).abs() <= 2e-3 * s2[0] + 1e-9,
                "z={z} α={alpha}: specular {s} vs {}",
                s2[0]
            );
        }
    }
}
