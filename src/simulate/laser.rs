//! The laser line as the simulated camera records it (§3, §7.1; issue 26).
//!
//! The laser is a point source at the tube's height on the laser plane, d behind the tube's
//! axis above the tube's centre, fanned by its line lens into a vertical sheet whose profile
//! across the sheet is a Gaussian of σ `laser_sigma_mm` (slightly defocused, §7.1). A surface
//! point p with normal n̂ receives the irradiance
//!
//!   E(p) = gain · exp(−½ ((p·n̂_across − s) / σ)²) · (n̂·l̂)⁺ / l̂_y,
//!
//! with s the sheet's offset, l̂ the direction from p to the source: the sheet's power per unit
//! area across its rays times the cosine of the incidence on the (tilted) surface, normalised so
//! that a flat surface reads `gain` at the line's centre whatever the fan's angle there (so flat
//! targets see the line as before). The sheet's profile is a function of p·n̂_across alone, so the
//! line spreads over a tilted surface by itself. A Lambertian surface returns ρ_d,laser · E as
//! radiance (the frames' linear scale, as the tube's light).
//!
//! **The pixel's footprint.** A camera pixel records the mean radiance over its solid angle: the
//! laser is integrated over n × n stratified sub-pixel rays ([`sub_pixel_offsets`], n =
//! `SimSettings::laser_samples`, at most 8, fewer per side beyond [`MAX_LASER_SAMPLES`] samples
//! in all; 1, the default, the pixel's centre alone), each meeting the target's height
//! field at its own point, normal and material — independent of the lobes' footprint
//! ([`SimSettings::pixel_samples`](super::SimSettings::pixel_samples)), since the line is much
//! narrower than the tube's lobes. Uniform steps across the image are uniform in solid angle,
//! so a facet turned from the camera covers more of the surface per pixel (the camera's
//! foreshortening) by construction. Where a pixel's footprint straddles a kink (a plate's sloped
//! edge) the time the line crosses it is the footprint's, not that of its centre's point: what a
//! real camera sees and a centre-sampled laser cannot show.
//!
//! Deviations: the fan's fall-off along the line and shadowing of the sheet by the relief are
//! not modelled; the laser is diffuse-only (no specular reflection of the laser); a box filter
//! over the pixel (no lens blur).

use super::footprint::sub_pixel_offsets;
use super::target::Target;
use super::tube::TubePose;
use super::view::surface_pixel;
use crate::capture::Camera;
use crate::{Result, Vec3};
use rayon::prelude::*;

/// The most laser samples (pixels × n²) held; n per side is the largest ≤ 8 within it.
pub const MAX_LASER_SAMPLES: usize = 1 << 22;
/// The most laser samples per pixel side.
const LASER_SAMPLES_PER_SIDE: usize = 8;
/// Beyond this many σ the line adds < 1e−14 of its peak: not evaluated.
const REACH_SIGMAS: f64 = 8.0;

/// One sub-pixel ray's surface point: where, its normal, its red (laser) reflectance.
#[derive(Clone, Copy)]
struct LaserSample {
    p: [f32; 3],
    n: [f32; 3],
    rho: f32,
}

/// The laser's footprint of every pixel: n² surface samples each, pixel-major.
pub(super) struct LaserFootprint {
    samples: Vec<LaserSample>,
    per_pixel: usize,
    /// Per pixel: its centre sample's point, and how far (mm) its samples lie from it.
    centres: Vec<(Vec3, f64)>,
}

/// Where the laser is at one frame: its sheet (unit across direction and offset) and source.
pub(super) struct LaserSheet {
    /// n̂_across, unit, horizontal.
    pub(super) across: Vec3,
    /// s: the sheet holds the points with p·n̂_across = s, mm.
    pub(super) offset_mm: f64,
    /// The laser's source, world mm.
    pub(super) source_mm: Vec3,
    /// σ of the sheet's profile, mm.
    pub(super) sigma_mm: f64,
    /// The red radiance per unit ρ_d on a flat surface at the line's centre.
    pub(super) gain: f64,
}

impl LaserSheet {
    /// The sheet `laser_offset_mm` behind the tube at `pose` (across direction `across`).
    pub(super) fn behind(pose: &TubePose, across: Vec3, laser_offset_mm: f64, sigma_mm: f64, gain: f64) -> Self {
        Self {
            across,
            offset_mm: pose.centre_mm.dot(&across) - laser_offset_mm,
            source_mm: pose.centre_mm - across * laser_offset_mm,
            sigma_mm,
            gain,
        }
    }

    /// The red radiance of a Lambertian point `p` (normal `n`, red reflectance `rho`) under the
    /// sheet (the module doc's E(p) times `rho`).
    pub(super) fn radiance(&self, p: &Vec3, n: &Vec3, rho: f64) -> f64 {
        let off = (p.dot(&self.across) - self.offset_mm) / self.sigma_mm;
        if off.abs() >= REACH_SIGMAS {
            return 0.0;
        }
        let l = (self.source_mm - p).normalize();
        if l.y <= 0.0 {
            return 0.0;
        }
        let incidence = n.dot(&l).max(0.0) / l.y;
        self.gain * rho * (-0.5 * off * off).exp() * incidence
    }
}

impl LaserFootprint {
    /// The laser footprints of every pixel of `cam` on `target`, `per_side` × `per_side`
    /// samples each (1 to 8; fewer where the image holds more than [`MAX_LASER_SAMPLES`]).
    pub(super) fn of(cam: &Camera, target: &dyn Target, per_side: usize) -> Result<Self> {
        let pixels = cam.width() * cam.height();
        let mut n = per_side.clamp(1, LASER_SAMPLES_PER_SIDE);
        while n > 1 && pixels * n * n > MAX_LASER_SAMPLES {
            n -= 1;
        }
        let offsets = sub_pixel_offsets(n);
        let w = cam.width();
        let at = |u: f64, v: f64| -> Result<LaserSample> {
            let (px, _) = surface_pixel(cam, target, u, v)?;
            let f = |v: &Vec3| [v.x as f32, v.y as f32, v.z as f32];
            Ok(LaserSample {
                p: f(&px.p),
                n: f(&px.n),
                rho: px.mat.rho_d[0] as f32,
            })
        };
        let samples = (0..pixels * offsets.len())
            .into_par_iter()
            .map(|k| {
                let (idx, (du, dv)) = (k / offsets.len(), offsets[k % offsets.len()]);
                at((idx % w) as f64 + du, (idx / w) as f64 + dv)
            })
            .collect::<Result<Vec<_>>>()?;
        let centres = (0..pixels)
            .into_par_iter()
            .map(|idx| {
                let c = at((idx % w) as f64 + 0.5, (idx / w) as f64 + 0.5)?;
                let c = vec3(&c.p);
                let own = &samples[idx * offsets.len()..(idx + 1) * offsets.len()];
                let reach = own.iter().map(|s| (vec3(&s.p) - c).norm()).fold(0.0, f64::max);
                Ok((c, reach))
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Self {
            samples,
            per_pixel: offsets.len(),
            centres,
        })
    }

    /// Samples per pixel (n²).
    #[cfg(test)]
    pub(super) fn per_pixel(&self) -> usize {
        self.per_pixel
    }

    /// Pixel `idx`'s red laser radiance under `sheet`: the mean over its footprint's samples.
    pub(super) fn radiance(&self, idx: usize, sheet: &LaserSheet) -> f64 {
        let (c, reach) = self.centres[idx];
        let off = (c.dot(&sheet.across) - sheet.offset_mm).abs();
        if off >= REACH_SIGMAS * sheet.sigma_mm + reach {
            return 0.0;
        }
        let own = &self.samples[idx * self.per_pixel..(idx + 1) * self.per_pixel];
        let sum: f64 = own
            .iter()
            .map(|s| sheet.radiance(&vec3(&s.p), &vec3(&s.n), s.rho as f64))
            .sum();
        sum / self.per_pixel as f64
    }
}

fn vec3(v: &[f32; 3]) -> Vec3 {
    Vec3::new(v[0] as f64, v[1] as f64, v[2] as f64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::capture::light::across_dir;
    use crate::simulate::sweep::tube_pose;
    use crate::simulate::target::{named, Sheet};
    use crate::simulate::SimSettings;

    /// A plane h = 6 + g·z (a uniform slope facing the camera for g < 0), one material.
    struct Slope {
        sheet: Sheet,
        g: f64,
    }

    impl Slope {
        fn new(g: f64) -> Self {
            let sheet = Sheet {
                name: "slope",
                width_mm: 200.0,
                depth_mm: 200.0,
                materials: vec![named("grey", [0.5; 3], [0.0; 3], 0.2, true)],
            };
            Self { sheet, g }
        }
    }

    impl Target for Slope {
        fn sheet(&self) -> &Sheet {
            &self.sheet
        }
        fn material_id(&self, _: f64, _: f64) -> Option<usize> {
            Some(0)
        }
        fn height_mm(&self, _: f64, z: f64) -> f64 {
            6.0 + self.g * z
        }
        fn max_height_mm(&self) -> f64 {
            // Above the view's highest point (the sensor sees z within ±7 mm).
            6.0 + self.g.abs() * 10.0
        }
    }

    /// The centre pixel's laser trace against the tube centre's z (fine steps over the crossing),
    /// and the z at which the sheet passes its centre's surface point.
    fn trace(g: f64, beta_deg: f64) -> (Vec<(f64, f64)>, f64, Vec3) {
        // The default camera's pixels (160 × 120 over 10°) on a 16 × 12 sensor.
        let s = SimSettings {
            width: 16,
            height: 12,
            fov_deg: 1.0,
            ..SimSettings::default()
        };
        let (cam, target) = (s.camera(), Slope::new(g));
        let f = LaserFootprint::of(&cam, &target, 8).unwrap();
        assert_eq!(f.per_pixel(), 64);
        let idx = 6 * 16 + 8;
        let (centre, _) = surface_pixel(&cam, &target, 8.5, 6.5).unwrap();
        let beta = beta_deg.to_radians();
        let n = across_dir(beta);
        // The sheet's offset is z·cos β − d (tube_pose: the centre at (0, h, z)).
        let z_cross = (centre.p.dot(&n) + s.rig.laser_offset_mm) / beta.cos();
        let samples = (-600..=600)
            .map(|k| {
                let z = z_cross + k as f64 * 0.01;
                let sheet = LaserSheet::behind(&tube_pose(&s.rig, beta, z), n, s.rig.laser_offset_mm, 0.6, 0.6);
                (z, f.radiance(idx, &sheet))
            })
            .collect();
        (samples, z_cross, centre.p)
    }

    /// The trace's centroid in z and its integral over z.
    fn moments(t: &[(f64, f64)]) -> (f64, f64) {
        let sum: f64 = t.iter().map(|p| p.1).sum();
        (t.iter().map(|p| p.0 * p.1).sum::<f64>() / sum, sum * 0.01)
    }

    /// Where the footprint lies in one plane the line crosses the pixel when it crosses the
    /// pixel's centre (the footprint is symmetric about it, but for the perspective's curvature
    /// over a pixel, 2e−4 mm), and the trace's integral over the
    /// sweep is gain · ρ_d · σ √(2π) / cos β times the incidence cos θ of the (tilted) plane:
    /// exactly on the flat; on a 16.7° slope within what the source's motion over the line's
    /// width changes the incidence (g / h · σ² ≈ 0.002 mm, a tenth of the 0.03 mm); cos θ
    /// is n̂·l̂ / l̂_y at the crossing, l̂ towards the source (above the tube's centre for β = 0).
    #[test]
    fn a_plane_sees_the_line_at_its_centres_crossing() {
        let full = 0.6 * 0.5 * 0.6 * (2.0 * std::f64::consts::PI).sqrt();
        for beta_deg in [0.0, 15.0] {
            let cos_b = f64::cos(f64::to_radians(beta_deg));
            let (t, z_cross, _) = trace(0.0, beta_deg);
            let (centroid, integral) = moments(&t);
            assert!(
                (centroid - z_cross).abs() < 3e-4,
                "flat, β {beta_deg}: {centroid} against {z_cross}"
            );
            assert!((integral * cos_b / full - 1.0).abs() < 1e-4, "flat: {integral}");
            for g in [-0.3, 0.3] {
                let (t, z_cross, p) = trace(g, beta_deg);
                let (centroid, integral) = moments(&t);
                let shift = g / (60.0 - p.y) * (0.6f64 / cos_b).powi(2);
                assert!(
                    (centroid - z_cross).abs() < 2.0 * shift.abs(),
                    "slope {g}, β {beta_deg}: {centroid} against {z_cross}"
                );
                // The incidence at the crossing: the source d behind the tube's centre, at h.
                let across = across_dir(beta_deg.to_radians());
                let l = (Vec3::new(0.0, 60.0, z_cross) - across * 38.0 - p).normalize();
                let cos_theta = Vec3::new(0.0, 1.0, -g).normalize().dot(&l) / l.y;
                assert!(
                    (integral * cos_b / (full * cos_theta) - 1.0).abs() < 2e-3,
                    "slope {g}, β {beta_deg}: {integral} against {}",
                    full * cos_theta / cos_b
                );
            }
        }
    }
}
