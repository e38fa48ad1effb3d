//! Reflectance tables for perturbed surface normals (paper §7.2, Fig. 9).
//!
//! For each pass, tables are rendered with the normal tilted by ±δ about z (x component ±sin δ)
//! and about x (z component ±sin δ), keeping the registration (t_d, t_m) of the untilted
//! surface. Their lobe means give the linear model of §7.2,
//! μ(Δx, Δz) ≈ μ₀ + Δx (μ_x+ − μ_x−)/(2 sin δ) + Δz (μ_z+ − μ_z−)/(2 sin δ),
//! per α and per anchor pixel (interpolated per pixel like the main tables). Deviation from the
//! paper: every pass gets tables rendered for its own β instead of mirroring the +15° tables,
//! and μ₀ is the untilted table's mean rather than the average of the four.

use super::table::{lobe_stats, LobeStats, ReflectanceTable, TableSettings};
use crate::capture::{Camera, LightRig, Pass};
use crate::registration::{register, PixelGeometry};
use crate::Vec3;
use rayon::prelude::*;

/// Lobe-mean sensitivities at the anchors of one pass.
#[derive(Clone, Debug)]
pub struct NormalTables {
    /// The settings of the untilted tables these were rendered with.
    pub settings: TableSettings,
    /// Tilt δ, radians.
    pub delta_rad: f64,
    /// Per anchor, per α: (μ₀, ∂μ/∂n_x, ∂μ/∂n_z).
    anchors: Vec<Vec<[f64; 3]>>,
    /// Per anchor, per α: the lobe statistics (∫_near, ∫, σ) at the five normals
    /// (untilted, +x, −x, +z, −z), for the §7.3 refit's lobe shape ([`super::tilt`]).
    pub(super) shapes: Vec<Vec<[[f64; 3]; 5]>>,
    /// Per anchor, per α, per normal (as `shapes`): ∫ S_α from the first τ entry to each.
    pub(super) cumulative: Vec<Vec<[Vec<f32>; 5]>>,
    /// `cumulative` over the residual's bins, found at the first `bin_shift` ([`super::tilt`]).
    pub(super) bin_steps: std::sync::OnceLock<super::tilt::BinSteps>,
    width: f64,
    height: f64,
}

/// The registered geometry of each anchor of the normal tables' grid, row-major.
fn anchor_geometries(
    camera: &Camera,
    rig: &LightRig,
    pass: &Pass,
    height_mm: f64,
    settings: &TableSettings,
) -> Option<Vec<PixelGeometry>> {
    let (gw, gh) = settings.grid;
    let (w, h) = (camera.width() as f64, camera.height() as f64);
    (0..gh)
        .flat_map(|j| (0..gw).map(move |i| (i, j)))
        .map(|(i, j)| {
            let (u, v) = (w * i as f64 / (gw - 1) as f64, h * j as f64 / (gh - 1) as f64);
            register(camera, rig, pass, u, v, height_mm, Vec3::y())
        })
        .collect()
}

/// Per anchor and α entry: the §7.2 linear model (μ₀, ∂μ/∂n_x, ∂μ/∂n_z) from the perturbed
/// lobes' means (central differences over ±δ, `sin_d` = sin δ), and each perturbed lobe's
/// (near, sum, σ).
#[allow(clippy::type_complexity)]
fn models_and_shapes(
    stats: &[Vec<Vec<LobeStats>>],
    alpha_count: usize,
    sin_d: f64,
) -> (Vec<Vec<[f64; 3]>>, Vec<Vec<[[f64; 3]; 5]>>) {
    let anchors = stats
        .iter()
        .map(|st| {
            (0..alpha_count)
                .map(|k| {
                    [
                        st[0][k].mu,
                        (st[1][k].mu - st[2][k].mu) / (2.0 * sin_d),
                        (st[3][k].mu - st[4][k].mu) / (2.0 * sin_d),
                    ]
                })
                .collect()
        })
        .collect();
    let shapes = stats
        .iter()
        .map(|st| {
            (0..alpha_count)
                .map(|k| std::array::from_fn(|i| [st[i][k].near, st[i][k].sum, st[i][k].sigma]))
                .collect()
        })
        .collect();
    (anchors, shapes)
}

impl NormalTables {
    /// Renders the perturbed tables on the plane y = `height_mm` (δ = 5° as in the paper).
    /// `model`: the reflectance model whose lobe the tables integrate.
    pub fn render(
        camera: &Camera,
        rig: &LightRig,
        pass: &Pass,
        height_mm: f64,
        delta_deg: f64,
        model: crate::brdf::Model,
    ) -> Option<Self> {
        let settings = TableSettings {
            alphas: (0..=24).map(|k| 0.02 + 0.02 * k as f64).collect(),
            tau_step: 0.01,
            tau_count: 271,
            grid: (3, 3),
            model,
            ..TableSettings::default()
        };
        let (w, h) = (camera.width() as f64, camera.height() as f64);
        let geoms = anchor_geometries(camera, rig, pass, height_mm, &settings)?;
        let d = delta_deg.to_radians();
        let (s, c) = d.sin_cos();
        let normals = [
            Vec3::y(),
            Vec3::new(s, c, 0.0),
            Vec3::new(-s, c, 0.0),
            Vec3::new(0.0, c, s),
            Vec3::new(0.0, c, -s),
        ];
        let lobes: Vec<Vec<Vec<Vec<f64>>>> = geoms
            .par_iter()
            .map(|g| ReflectanceTable::lobes_for_normals(g, rig, pass, &settings, &normals))
            .collect();
        let stats: Vec<Vec<Vec<LobeStats>>> = lobes
            .iter()
            .map(|sp| {
                sp.iter()
                    .map(|f| f.iter().map(|l| lobe_stats(l, &settings)).collect())
                    .collect()
            })
            .collect();
        let step = settings.tau_step;
        let cumulative = lobes
            .iter()
            .map(|sp| {
                (0..settings.alphas.len())
                    .map(|k| std::array::from_fn(|i| super::tilt::running_integral(&sp[i][k], step)))
                    .collect()
            })
            .collect();
        let (anchors, shapes) = models_and_shapes(&stats, settings.alphas.len(), s);
        Some(Self {
            settings,
            delta_rad: d,
            anchors,
            shapes,
            cumulative,
            bin_steps: std::sync::OnceLock::new(),
            width: w,
            height: h,
        })
    }

    /// Where [`NormalTables::model`] reads at image point (u, v) for roughness `alpha`: the same
    /// for another pass's tables where [`NormalTables::reads_like`] holds (same grid, image size
    /// and α entries, as a capture's passes have).
    pub fn weights(&self, u: f64, v: f64, alpha: f64) -> ModelWeights {
        let (gw, gh) = self.settings.grid;
        let fx = (u / self.width * (gw - 1) as f64).clamp(0.0, (gw - 1) as f64);
        let fy = (v / self.height * (gh - 1) as f64).clamp(0.0, (gh - 1) as f64);
        let (ix, iy) = ((fx as usize).min(gw - 2), (fy as usize).min(gh - 2));
        let (tx, ty) = (fx - ix as f64, fy - iy as f64);
        let ai = crate::tables::table::alpha_index(&self.settings.alphas, alpha);
        let k = (ai as usize).min(self.settings.alphas.len() - 2);
        let fa = ai - k as f64;
        ModelWeights { ix, iy, tx, ty, k, fa }
    }

    /// [`NormalTables::model`] with its weights (these tables' or, where
    /// [`NormalTables::reads_like`] holds, another pass's).
    pub fn model_with(&self, m: &ModelWeights) -> [f64; 3] {
        let (gw, _) = self.settings.grid;
        let (ix, iy, tx, ty, k, fa) = (m.ix, m.iy, m.tx, m.ty, m.k, m.fa);
        let mut out = [0.0; 3];
        for (di, dj, wgt) in [
            (0, 0, (1.0 - tx) * (1.0 - ty)),
            (1, 0, tx * (1.0 - ty)),
            (0, 1, (1.0 - tx) * ty),
            (1, 1, tx * ty),
        ] {
            let a = &self.anchors[(iy + dj) * gw + ix + di];
            for c in 0..3 {
                out[c] += wgt * (a[k][c] * (1.0 - fa) + a[k + 1][c] * fa);
            }
        }
        out
    }

    /// Whether `other`'s [`NormalTables::weights`] are these tables' too (same grid, image
    /// size and α entries: the tables of a capture's passes).
    pub fn reads_like(&self, other: &NormalTables) -> bool {
        self.settings.grid == other.settings.grid
            && self.settings.alphas == other.settings.alphas
            && (self.width, self.height) == (other.width, other.height)
    }

    /// (μ₀, ∂μ/∂n_x, ∂μ/∂n_z) at image point (u, v) for roughness `alpha`.
    pub fn model(&self, u: f64, v: f64, alpha: f64) -> [f64; 3] {
        self.model_with(&self.weights(u, v, alpha))
    }
}

/// The interpolation weights of one image point and roughness ([`NormalTables::weights`]).
#[derive(Clone, Copy, Debug)]
pub struct ModelWeights {
    pub(super) ix: usize,
    pub(super) iy: usize,
    pub(super) tx: f64,
    pub(super) ty: f64,
    pub(super) k: usize,
    pub(super) fa: f64,
}

/// Solves the 2×2 system of §7.2 for the normal's x and z components from the lobe means of two
/// passes, each with its model (μ₀, ∂μ/∂n_x, ∂μ/∂n_z). None when the system is singular
/// (e.g. two passes at the same β).
pub fn solve_normal(mu: [f64; 2], model: [[f64; 3]; 2]) -> Option<Vec3> {
    let (a, b, c, d) = (model[0][1], model[0][2], model[1][1], model[1][2]);
    let det = a * d - b * c;
    let scale = (a.abs() + b.abs()) * (c.abs() + d.abs());
    if det.abs() < 1e-6 * scale || scale == 0.0 {
        return None;
    }
    let (r0, r1) = (mu[0] - model[0][0], mu[1] - model[1][0]);
    let nx = (d * r0 - b * r1) / det;
    let nz = (a * r1 - c * r0) / det;
    let s2 = nx * nx + nz * nz;
    if s2.is_nan() || s2 >= 0.5 {
        return None;
    }
    Some(Vec3::new(nx, (1.0 - s2).sqrt(), nz))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_by_two_recovers_a_known_normal() {
        let m = [[1.0, -0.8, 0.5], [1.1, 0.8, 0.5]];
        let (nx, nz) = (0.05, -0.03);
        let mu = [
            m[0][0] + m[0][1] * nx + m[0][2] * nz,
            m[1][0] + m[1][1] * nx + m[1][2] * nz,
        ];
        let n = solve_normal(mu, m).unwrap();
        assert!((n.x - nx).abs() < 1e-12 && (n.z - nz).abs() < 1e-12);
        assert!(solve_normal(mu, [m[0], m[0]]).is_none());
    }

    /// The passes' tables read at the same places: one pass's weights give the other's model
    /// bit for bit.
    #[test]
    fn passes_share_where_their_models_read() {
        let (cam, base) = crate::capture::test_rig(-300.0, 600);
        let pass = |beta_deg: f64| {
            let n = crate::capture::light::across_dir(beta_deg.to_radians());
            Pass {
                beta_rad: beta_deg.to_radians(),
                light_xz_mm: (0..600)
                    .map(|i| [n.x * (i as f64 - 300.0), n.z * (i as f64 - 300.0)])
                    .collect(),
                ..base.clone()
            }
        };
        let rig = LightRig::default();
        let nt: Vec<NormalTables> = [15.0, -15.0]
            .map(|b| NormalTables::render(&cam, &rig, &pass(b), 0.0, 5.0, crate::brdf::Model::Ward).unwrap())
            .into();
        assert!(nt[0].reads_like(&nt[1]) && nt[1].reads_like(&nt[0]));
        for (u, v) in [(0.0, 0.0), (10.5, 40.2), (63.9, 47.9), (32.0, 24.0)] {
            for alpha in [0.0, 0.013, 0.02, 0.137, 0.3, 0.48, 0.5, 0.9] {
                let w = nt[0].weights(u, v, alpha);
                for t in &nt {
                    assert_eq!(
                        t.model_with(&w).map(f64::to_bits),
                        t.model(u, v, alpha).map(f64::to_bits),
                        "({u}, {v}), α {alpha}"
                    );
                }
            }
        }
    }
}
