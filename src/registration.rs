//! Registration: for each pixel, the surface point P it sees and the times t_d (light directly
//! above P) and t_m (light at the mirror angle towards the camera), paper §4.2 and Fig. 5.
//!
//! P is the camera ray through the pixel centre intersected with the surface (the plane
//! y = `height_mm`; flat objects use 0). t_d is the fractional frame at which the tube's axis
//! passes over P; t_m is when the axis crosses the mirror ray of ω_o about the normal at the
//! tube's height h. Both come from the per-frame light positions, linearly interpolated (and
//! extrapolated beyond the pass's ends, which the fit then masks). Δ = t_d − t_m; the trace is
//! analysed over t_m ± Δ. Unlike the paper this is exact perspective per pixel.

use crate::capture::{Camera, LightRig, Pass, Sweep};
use crate::Vec3;

/// The registered geometry of one pixel in one pass.
#[derive(Clone, Copy, Debug)]
pub struct PixelGeometry {
    /// Surface point seen by the pixel (world mm).
    pub p_mm: Vec3,
    /// Surface normal used for the mirror direction (flat: +y).
    pub normal: Vec3,
    /// Unit direction from P to the camera, ω_o.
    pub wo: Vec3,
    /// Fractional frame when the light is overhead.
    pub t_d: f64,
    /// Fractional frame when the light is at the mirror angle.
    pub t_m: f64,
}

impl PixelGeometry {
    /// Δ = t_d − t_m, in frames.
    pub fn delta(&self) -> f64 {
        self.t_d - self.t_m
    }
    /// The paper's normalised time τ of fractional frame `t_frame` (0 at t_d, 1 at t_m).
    pub fn tau(&self, t_frame: f64) -> f64 {
        (self.t_d - t_frame) / self.delta()
    }
    /// The fractional frame of normalised time τ.
    pub fn frame(&self, tau: f64) -> f64 {
        self.t_d - tau * self.delta()
    }
}

/// Registers the point seen through continuous image coordinates (u, v) on the surface
/// y = `height_mm` with normal `normal`. None when the ray misses the surface or the mirror ray
/// never reaches the tube's height.
pub fn register(
    camera: &Camera,
    rig: &LightRig,
    pass: &Pass,
    u: f64,
    v: f64,
    height_mm: f64,
    normal: Vec3,
) -> Option<PixelGeometry> {
    let p = camera.point_on_plane(u, v, height_mm)?;
    register_point(camera, rig, pass, p, normal)
}

/// Registers a known surface point `p_mm` (used once the laser gives P, §7.1).
pub fn register_point(camera: &Camera, rig: &LightRig, pass: &Pass, p_mm: Vec3, normal: Vec3) -> Option<PixelGeometry> {
    let (wo, q) = mirror_point(camera, rig, p_mm, normal)?;
    let t_d = pass.frame_at_offset(&p_mm, true)?;
    let t_m = pass.frame_at_offset(&q, true)?;
    geometry(p_mm, normal, wo, t_d, t_m)
}

/// [`register_point`] for one of many neighbouring points (every pixel of a pass): the same
/// geometry, bit for bit, its two crossings searched from the last point's (`hints`: t_d's and
/// t_m's frames, any values at first).
pub fn register_point_near(
    camera: &Camera,
    rig: &LightRig,
    sweep: &Sweep,
    p_mm: Vec3,
    normal: Vec3,
    hints: &mut [usize; 2],
) -> Option<PixelGeometry> {
    let (wo, q) = mirror_point(camera, rig, p_mm, normal)?;
    let t_d = sweep.frame_at_offset(&p_mm, true, &mut hints[0])?;
    let t_m = sweep.frame_at_offset(&q, true, &mut hints[1])?;
    geometry(p_mm, normal, wo, t_d, t_m)
}

/// ω_o at `p_mm` and where its mirror ray about `normal` meets the tube's height; None when it
/// never rises to it.
fn mirror_point(camera: &Camera, rig: &LightRig, p_mm: Vec3, normal: Vec3) -> Option<(Vec3, Vec3)> {
    let wo = camera.dir_to_camera(&p_mm);
    let r = normal * (2.0 * normal.dot(&wo)) - wo;
    if r.y <= 1e-6 || p_mm.y >= rig.height_mm {
        return None;
    }
    Some((wo, p_mm + r * ((rig.height_mm - p_mm.y) / r.y)))
}

fn geometry(p_mm: Vec3, normal: Vec3, wo: Vec3, t_d: f64, t_m: f64) -> Option<PixelGeometry> {
    if (t_d - t_m).abs() < 1e-6 {
        return None;
    }
    Some(PixelGeometry {
        p_mm,
        normal,
        wo,
        t_d,
        t_m,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn neighbours_register_as_one_at_a_time() {
        // A row of pixels, searched from each other's crossings: the geometry of each alone.
        let (cam, pass) = crate::capture::test_rig(-250.0, 400);
        let rig = LightRig::default();
        let sweep = Sweep::new(&pass);
        let mut hints = [0, 0];
        for i in (0..160).step_by(3) {
            let p = cam.point_on_plane(i as f64 + 0.5, 40.5, 0.0).unwrap();
            let want = register_point(&cam, &rig, &pass, p, Vec3::y()).unwrap();
            let got = register_point_near(&cam, &rig, &sweep, p, Vec3::y(), &mut hints).unwrap();
            assert_eq!(
                (got.t_d.to_bits(), got.t_m.to_bits()),
                (want.t_d.to_bits(), want.t_m.to_bits())
            );
            assert_eq!(got.wo, want.wo);
        }
    }

    #[test]
    fn mirror_time_reflects_into_camera() {
        let (cam, pass) = crate::capture::test_rig(-250.0, 400);
        let rig = LightRig::default();
        let g = register(&cam, &rig, &pass, 10.5, 40.5, 0.0, Vec3::y()).unwrap();
        // The specular peak comes first (§4.2): t_m < t_d, Δ ≈ h tan 55° frames.
        assert!(g.delta() > 70.0 && g.delta() < 100.0, "{}", g.delta());
        // At t_m the mirror ray of ω_o meets the tube's axis (a line along x at height h).
        let c = pass.light_centre_mm(g.t_m, rig.height_mm);
        let r = Vec3::new(-g.wo.x, g.wo.y, -g.wo.z);
        let q = g.p_mm + r * (rig.height_mm / r.y);
        assert!((q.z - c.z).abs() < 1e-9, "{q} vs {c}");
        assert!((g.tau(g.t_m) - 1.0).abs() < 1e-12 && g.tau(g.t_d).abs() < 1e-12);
    }
}
