//! The camera from one or more checkerboard photographs: initialisation from homographies, then
//! Levenberg–Marquardt on all parameters (Zhang 2000, §3.2–3.3: maximum-likelihood refinement of
//! the reprojection error, with radial distortion k1, k2).
//!
//! Parameters: focal length f (pixels, square pixels, zero skew), principal point (cx, cy), radial
//! k1, k2 (see `capture::camera`), and per view a pose (camera = R (x, 0, z) + t, R updated as
//! exp([δ]×) R₀). Which intrinsics are estimated: f always; the principal point with ≥ 3 views
//! unless fixed (one view cannot separate it from the pose, so it is held at the image centre);
//! k1, k2 with ≥ 2 views; the tangential p1, p2 (Brown–Conrady) only when asked
//! (`--tangential`: reported with their σ, not carried into the manifest, whose camera model is
//! radial). The first view defines the world frame (§4.1). Every view's RMS reprojection error
//! is reported beside the overall one.
//!
//! Uncertainties: σ² = (sum of squared residuals) / (residuals − parameters), covariance
//! σ² (JᵀJ)⁻¹ at the solution (J by central differences); the camera's distance from the board
//! centre gets its σ by propagating that covariance through |−Rᵀt|. With a long lens, in one
//! view, f and the distance are strongly correlated (their correlation is reported); a tilted
//! second view breaks the tie.

use super::homography::{fit_homography, focal_from_homographies, pose_from_homography};
use super::{BoardSpec, DetectedBoard};
use crate::capture::{Camera, Intrinsics, RadialDistortion};
use crate::{LlsError, Result, Vec3};
use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt};
use nalgebra::{storage::Owned, DMatrix, DVector, Dyn, Matrix3, Rotation3, Vector3};
use std::path::PathBuf;

/// What to estimate.
#[derive(Clone, Debug, Default)]
pub struct CalibrationSettings {
    /// The board: its inner corners and square size.
    pub board: BoardSpec,
    /// Hold the principal point at the image centre. None: hold it with fewer than 3 views.
    pub fix_principal_point: Option<bool>,
    /// Estimate k1, k2. None: with 2 or more views.
    pub estimate_distortion: Option<bool>,
    /// Also estimate the tangential distortion p1, p2 (Brown–Conrady, as Bouguet's toolbox and
    /// OpenCV), reported with their σ; the capture's camera model is radial, so they are not
    /// carried into the manifest.
    pub tangential: bool,
}

/// One photograph's part of the result.
#[derive(Clone, Debug)]
pub struct ViewResult {
    /// The photograph.
    pub file: PathBuf,
    /// The board's corners found in it.
    pub detected: DetectedBoard,
    /// camera = R (x, 0, z) + t for a board point (x, z), mm.
    pub camera_from_board: Matrix3<f64>,
    /// The t of `camera_from_board`, mm.
    pub translation_mm: Vector3<f64>,
    /// The board's corners reprojected through the fitted camera (index j · cols + i).
    pub reprojected_px: Vec<[f64; 2]>,
    /// RMS distance between detected and reprojected corners, pixels.
    pub rms_px: f64,
}

/// The calibrated camera and how well it is known.
#[derive(Clone, Debug)]
pub struct CameraCalibration {
    /// The camera in the world frame of the first view (§4.1).
    pub camera: Camera,
    /// Each photograph's pose and reprojection error, in the order given.
    pub views: Vec<ViewResult>,
    /// RMS reprojection error over all corners, pixels.
    pub rms_px: f64,
    /// The focal length from the homographies alone (before LM).
    pub initial_focal_px: f64,
    /// Standard error σ of the focal length (from the Jacobian at the solution), pixels.
    pub sigma_focal_px: f64,
    /// Distance from the camera centre to the world origin (the first board's centre), and σ.
    pub distance_mm: f64,
    /// σ of `distance_mm`, mm.
    pub sigma_distance_mm: f64,
    /// Correlation of f and the distance (close to 1 in one view with a long lens).
    pub focal_distance_correlation: f64,
    /// σ of the camera centre's world x, y, z, mm.
    pub sigma_position_mm: [f64; 3],
    /// σ of the principal point (cx, cy), pixels; None where held fixed.
    pub sigma_principal_point_px: Option<[f64; 2]>,
    /// σ of the radial distortion (k1, k2); None where not estimated.
    pub sigma_k: Option<[f64; 2]>,
    /// Tangential distortion (p1, p2) and their σ, where estimated ([`CalibrationSettings::tangential`]).
    pub tangential: Option<([f64; 2], [f64; 2])>,
    /// Names of the estimated intrinsics (`focal_px`, `principal_point_px`, `k1`, `k2`).
    pub estimated: Vec<&'static str>,
    /// Corners of all views in the fit.
    pub corners_used: usize,
}

/// Index of each intrinsic in the full intrinsic vector [f, cx, cy, k1, k2, p1, p2].
const F: usize = 0;
/// Length of the full intrinsic vector.
const NK: usize = 7;

/// Board point (x, z) mm → pixel, through pose (R, t) and intrinsics `k` = [f, cx, cy, k1, k2,
/// p1, p2]: radial and tangential distortion on normalised coordinates
/// (x_d = x s + 2 p1 x y + p2 (r² + 2x²), y_d = y s + p1 (r² + 2y²) + 2 p2 x y, s = 1 + k1 r² +
/// k2 r⁴; with p1 = p2 = 0 this is `capture::camera`'s model).
fn project(k: &[f64; NK], rot: &Matrix3<f64>, t: &Vector3<f64>, b: [f64; 2]) -> [f64; 2] {
    let c = rot * Vector3::new(b[0], 0.0, b[1]) + t;
    let (x, y) = (c.x / c.z, c.y / c.z);
    let r2 = x * x + y * y;
    let s = 1.0 + k[3] * r2 + k[4] * r2 * r2;
    let xd = x * s + 2.0 * k[5] * x * y + k[6] * (r2 + 2.0 * x * x);
    let yd = y * s + k[5] * (r2 + 2.0 * y * y) + 2.0 * k[6] * x * y;
    [k[F] * xd + k[1], k[F] * yd + k[2]]
}

struct Obs {
    board_mm: Vec<[f64; 2]>,
    px: Vec<[f64; 2]>,
}

struct Problem<'a> {
    obs: &'a [Obs],
    /// Full intrinsics [f, cx, cy, k1, k2, p1, p2] at their fixed values.
    base: [f64; NK],
    /// Which of them are parameters.
    free: Vec<usize>,
    r0: Vec<Matrix3<f64>>,
    p: DVector<f64>,
}

impl Problem<'_> {
    fn intrinsics(&self, p: &DVector<f64>) -> [f64; NK] {
        let mut k = self.base;
        for (n, &i) in self.free.iter().enumerate() {
            k[i] = p[n];
        }
        k
    }

    fn pose(&self, p: &DVector<f64>, v: usize) -> (Matrix3<f64>, Vector3<f64>) {
        let o = self.free.len() + 6 * v;
        let d = Vector3::new(p[o], p[o + 1], p[o + 2]);
        let r = Rotation3::from_scaled_axis(d).into_inner() * self.r0[v];
        (r, Vector3::new(p[o + 3], p[o + 4], p[o + 5]))
    }

    fn residuals_at(&self, p: &DVector<f64>) -> DVector<f64> {
        let k = self.intrinsics(p);
        let m: usize = self.obs.iter().map(|o| o.px.len()).sum();
        let mut r = DVector::zeros(2 * m);
        let mut row = 0;
        for (v, o) in self.obs.iter().enumerate() {
            let (rot, t) = self.pose(p, v);
            for (b, q) in o.board_mm.iter().zip(&o.px) {
                let e = project(&k, &rot, &t, *b);
                r[row] = e[0] - q[0];
                r[row + 1] = e[1] - q[1];
                row += 2;
            }
        }
        r
    }

    fn jacobian_at(&self, p: &DVector<f64>) -> DMatrix<f64> {
        let n = p.len();
        let m = self.residuals_at(p).len();
        let mut j = DMatrix::zeros(m, n);
        for c in 0..n {
            let h = 1e-6 * p[c].abs().max(1.0);
            let (mut a, mut b) = (p.clone(), p.clone());
            a[c] += h;
            b[c] -= h;
            let d = (self.residuals_at(&a) - self.residuals_at(&b)) / (2.0 * h);
            j.set_column(c, &d);
        }
        j
    }
}

impl LeastSquaresProblem<f64, Dyn, Dyn> for Problem<'_> {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, Dyn>;
    type ParameterStorage = Owned<f64, Dyn>;
    fn set_params(&mut self, x: &DVector<f64>) {
        self.p.copy_from(x);
    }
    fn params(&self) -> DVector<f64> {
        self.p.clone()
    }
    fn residuals(&self) -> Option<DVector<f64>> {
        Some(self.residuals_at(&self.p))
    }
    fn jacobian(&self) -> Option<DMatrix<f64>> {
        Some(self.jacobian_at(&self.p))
    }
}

/// Calibrates from the detected boards of one or more photographs of size `width` × `height`.
/// The first defines the world frame.
pub fn calibrate_camera(
    views: &[(PathBuf, DetectedBoard)],
    width: u32,
    height: u32,
    s: &CalibrationSettings,
) -> Result<CameraCalibration> {
    let first = views
        .first()
        .map(|v| v.0.clone())
        .ok_or_else(|| LlsError::setting("photos", "give at least one checkerboard photograph"))?;
    let board = s.board.corners_mm();
    let obs = observations(views, &board);
    let centre = [0.5 * width as f64, 0.5 * height as f64];
    let (hs, f0) = homographies(views, &obs, centre)?;
    let (free, estimated) = free_intrinsics(s, views.len());
    let base = [f0, centre[0], centre[1], 0.0, 0.0, 0.0, 0.0];
    let mut r0 = Vec::new();
    let mut p0: Vec<f64> = free.iter().map(|&i| base[i]).collect();
    for h in &hs {
        let (r, t) = pose_from_homography(h, f0, centre);
        r0.push(r);
        p0.extend([0.0, 0.0, 0.0, t.x, t.y, t.z]);
    }
    let problem = Problem {
        obs: &obs,
        base,
        free: free.clone(),
        r0,
        p: DVector::from_vec(p0),
    };
    let (problem, report) = LevenbergMarquardt::new().with_patience(200).minimize(problem);
    let p = problem.p.clone();
    if !p.iter().all(|v| v.is_finite()) || !report.objective_function.is_finite() {
        return Err(LlsError::Calibration {
            file: first,
            problem: format!("the camera fit did not converge ({:?})", report.termination),
        });
    }
    let u = uncertainties(&problem, &p);
    let k = problem.intrinsics(&p);
    let (rot, _) = problem.pose(&p, 0);
    let c = camera_position(&problem, &p);
    let intrinsics = Intrinsics {
        width,
        height,
        focal_px: k[F],
        principal_point_px: [k[1], k[2]],
    };
    let dist = RadialDistortion { k1: k[3], k2: k[4] };
    let camera = Camera {
        intrinsics,
        distortion: dist,
        position_mm: Vec3::new(c.x, c.y, c.z),
        world_from_camera: rot.transpose(),
    };
    if camera.position_mm.y <= 0.0 {
        return Err(LlsError::Calibration {
            file: first,
            problem: "the fitted camera lies below the board (a mirrored photograph?)".into(),
        });
    }
    Ok(CameraCalibration {
        distance_mm: c.norm(),
        camera,
        views: view_results(&problem, &p, views, &board),
        rms_px: u.rms_px,
        initial_focal_px: f0,
        sigma_focal_px: u.sigma_focal_px,
        sigma_distance_mm: u.sigma_distance_mm,
        focal_distance_correlation: u.focal_distance_correlation,
        sigma_position_mm: u.sigma_position_mm,
        sigma_principal_point_px: u.sigma_principal_point_px,
        sigma_k: u.sigma_k,
        tangential: u.sigma_p.map(|sp| ([k[5], k[6]], sp)),
        estimated,
        corners_used: u.corners_used,
    })
}

/// The intrinsics estimated (indices into [f, cx, cy, k1, k2], and their names): f always; the
/// principal point from three views on, k1 and k2 from two, unless the settings say.
fn free_intrinsics(s: &CalibrationSettings, views: usize) -> (Vec<usize>, Vec<&'static str>) {
    let fix_pp = s.fix_principal_point.unwrap_or(views < 3);
    let distortion = s.estimate_distortion.unwrap_or(views >= 2);
    let mut free = vec![F];
    let mut estimated = vec!["focal_px"];
    if !fix_pp {
        free.extend([1, 2]);
        estimated.push("principal_point_px");
    }
    if distortion {
        free.extend([3, 4]);
        estimated.extend(["k1", "k2"]);
    }
    if s.tangential {
        free.extend([5, 6]);
        estimated.extend(["p1", "p2"]);
    }
    (free, estimated)
}

/// Each view's homography from the board and Zhang's focal length from them (the starting
/// point of the fit).
fn homographies(views: &[(PathBuf, DetectedBoard)], obs: &[Obs], centre: [f64; 2]) -> Result<(Vec<Matrix3<f64>>, f64)> {
    let mut hs = Vec::new();
    for ((file, _), o) in views.iter().zip(obs) {
        hs.push(fit_homography(&o.board_mm, &o.px).ok_or_else(|| LlsError::Calibration {
            file: file.clone(),
            problem: "the corners are degenerate (no homography)".into(),
        })?);
    }
    let f0 = focal_from_homographies(&hs, centre).ok_or_else(|| LlsError::Calibration {
        file: views[0].0.clone(),
        problem: "cannot estimate the focal length: the board is seen face-on (tilt the camera or the board)".into(),
    })?;
    Ok((hs, f0))
}

/// Each view's detected corners paired with the board's (mm).
fn observations(views: &[(PathBuf, DetectedBoard)], board: &[[f64; 2]]) -> Vec<Obs> {
    views
        .iter()
        .map(|(_, d)| {
            let (b, p): (Vec<_>, Vec<_>) = d
                .corners_px
                .iter()
                .enumerate()
                .filter_map(|(k, c)| c.map(|c| (board[k], c)))
                .unzip();
            Obs { board_mm: b, px: p }
        })
        .collect()
}

/// The camera's position in the world (the first board's frame) at parameters `p`.
fn camera_position(problem: &Problem, p: &DVector<f64>) -> Vector3<f64> {
    let (r, t) = problem.pose(p, 0);
    -(r.transpose() * t)
}

/// The fit's residual and its parameters' standard deviations ((JᵀJ)⁻¹σ², propagated to first
/// order to the camera's distance and position).
struct Uncertainties {
    rms_px: f64,
    corners_used: usize,
    sigma_focal_px: f64,
    sigma_distance_mm: f64,
    focal_distance_correlation: f64,
    sigma_position_mm: [f64; 3],
    sigma_principal_point_px: Option<[f64; 2]>,
    sigma_k: Option<[f64; 2]>,
    sigma_p: Option<[f64; 2]>,
}

fn uncertainties(problem: &Problem, p: &DVector<f64>) -> Uncertainties {
    let res = problem.residuals_at(p);
    let m = res.len();
    let n = p.len();
    let ssr = res.norm_squared();
    let corners_used = m / 2;
    let rms_px = (ssr / corners_used as f64).sqrt();
    let jac = problem.jacobian_at(p);
    let sigma2 = if m > n { ssr / (m - n) as f64 } else { f64::NAN };
    let jtj = jac.transpose() * &jac;
    let cov = jtj
        .clone()
        .try_inverse()
        .or_else(|| jtj.pseudo_inverse(1e-12).ok())
        .unwrap_or_else(|| DMatrix::from_element(n, n, f64::NAN))
        * sigma2;
    let position = |pp: &DVector<f64>| camera_position(problem, pp);
    // σ of a function of the parameters by first-order propagation.
    let grad = |g: &dyn Fn(&DVector<f64>) -> f64| -> DVector<f64> {
        DVector::from_iterator(
            n,
            (0..n).map(|i| {
                let h = 1e-6 * p[i].abs().max(1.0);
                let (mut a, mut b) = (p.clone(), p.clone());
                a[i] += h;
                b[i] -= h;
                (g(&a) - g(&b)) / (2.0 * h)
            }),
        )
    };
    let var = |gv: &DVector<f64>| (gv.transpose() * &cov * gv)[(0, 0)];
    let g_dist = grad(&|pp| position(pp).norm());
    let sigma_distance_mm = var(&g_dist).sqrt();
    let sigma_focal_px = cov[(0, 0)].sqrt();
    let cov_fd = (cov.row(0) * &g_dist)[(0, 0)];
    let focal_distance_correlation = cov_fd / (sigma_focal_px * sigma_distance_mm);
    let sigma_position_mm = [0, 1, 2].map(|a| var(&grad(&|pp| position(pp)[a])).sqrt());
    let sd = |name: usize| problem.free.iter().position(|&i| i == name).map(|q| cov[(q, q)].sqrt());
    Uncertainties {
        rms_px,
        corners_used,
        sigma_focal_px,
        sigma_distance_mm,
        focal_distance_correlation,
        sigma_position_mm,
        sigma_principal_point_px: sd(1).zip(sd(2)).map(|(a, b)| [a, b]),
        sigma_k: sd(3).zip(sd(4)).map(|(a, b)| [a, b]),
        sigma_p: sd(5).zip(sd(6)).map(|(a, b)| [a, b]),
    }
}

/// Each view's pose, reprojected board and reprojection RMS at parameters `p`.
fn view_results(
    problem: &Problem,
    p: &DVector<f64>,
    views: &[(PathBuf, DetectedBoard)],
    board: &[[f64; 2]],
) -> Vec<ViewResult> {
    let k = problem.intrinsics(p);
    let mut out_views = Vec::new();
    for (v, (file, det)) in views.iter().enumerate() {
        let (r, t) = problem.pose(p, v);
        let reprojected_px: Vec<[f64; 2]> = board.iter().map(|b| project(&k, &r, &t, *b)).collect();
        let (mut s2, mut cnt) = (0.0, 0usize);
        for (d, q) in det.corners_px.iter().zip(&reprojected_px) {
            if let Some(d) = d {
                s2 += (d[0] - q[0]).powi(2) + (d[1] - q[1]).powi(2);
                cnt += 1;
            }
        }
        out_views.push(ViewResult {
            file: file.clone(),
            detected: det.clone(),
            camera_from_board: r,
            translation_mm: t,
            reprojected_px,
            rms_px: (s2 / cnt.max(1) as f64).sqrt(),
        });
    }
    out_views
}

impl CameraCalibration {
    /// A human-readable summary (what `lls calibrate camera` prints).
    pub fn summary(&self) -> String {
        let c = &self.camera;
        let k = &c.intrinsics;
        let mut s = String::new();
        use std::fmt::Write;
        let _ = writeln!(
            s,
            "{} view(s), {} corners; reprojection RMS {:.3} px",
            self.views.len(),
            self.corners_used,
            self.rms_px
        );
        for v in &self.views {
            let _ = writeln!(
                s,
                "  {}: {} corners ({} rejected), RMS {:.3} px, edge blur σ ≈ {:.1} px",
                v.file.display(),
                v.detected.found(),
                v.detected.rejected.len(),
                v.rms_px,
                v.detected.edge_sigma_px
            );
            for line in &v.detected.dropped_lines {
                let _ = writeln!(s, "    dropped {line}");
            }
        }
        let _ = writeln!(
            s,
            "focal length   {:.2} ± {:.2} px ({:.2} %; from the homographies alone {:.1} px)",
            k.focal_px,
            self.sigma_focal_px,
            100.0 * self.sigma_focal_px / k.focal_px,
            self.initial_focal_px
        );
        let _ = writeln!(
            s,
            "distance       {:.2} ± {:.2} mm ({:.2} %) from the board centre; correlation with f {:+.3}",
            self.distance_mm,
            self.sigma_distance_mm,
            100.0 * self.sigma_distance_mm / self.distance_mm,
            self.focal_distance_correlation
        );
        let p = c.position_mm;
        let sp = self.sigma_position_mm;
        let _ = writeln!(
            s,
            "position       ({:.2}, {:.2}, {:.2}) ± ({:.2}, {:.2}, {:.2}) mm",
            p.x, p.y, p.z, sp[0], sp[1], sp[2]
        );
        self.intrinsics_lines(&mut s);
        let view = c.dir_to_camera(&Vec3::zeros());
        let _ = write!(
            s,
            "view angle     {:.2}° from the board's normal",
            view.y.acos().to_degrees()
        );
        s
    }

    /// The principal point's and the distortion's lines of [`CameraCalibration::summary`].
    fn intrinsics_lines(&self, s: &mut String) {
        use std::fmt::Write;
        let c = &self.camera;
        let k = &c.intrinsics;
        match self.sigma_principal_point_px {
            Some(sg) => {
                let _ = writeln!(
                    s,
                    "principal pt   ({:.2}, {:.2}) ± ({:.2}, {:.2}) px",
                    k.principal_point_px[0], k.principal_point_px[1], sg[0], sg[1]
                );
            }
            None => {
                let _ = writeln!(
                    s,
                    "principal pt   ({:.2}, {:.2}) px (held at the image centre)",
                    k.principal_point_px[0], k.principal_point_px[1]
                );
            }
        }
        match self.sigma_k {
            Some(sg) => {
                let _ = writeln!(
                    s,
                    "distortion     k1 {:.4} ± {:.4}, k2 {:.4} ± {:.4}",
                    c.distortion.k1, sg[0], c.distortion.k2, sg[1]
                );
            }
            None => {
                let _ = writeln!(s, "distortion     not estimated (one view; give more photographs)");
            }
        }
        if let Some((p, sg)) = self.tangential {
            let _ = writeln!(
                s,
                "tangential     p1 {:.5} ± {:.5}, p2 {:.5} ± {:.5} (reported only: the manifest's camera is radial)",
                p[0], sg[0], p[1], sg[1]
            );
        }
    }
}
