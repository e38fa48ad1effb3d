//! The perspective pinhole camera (paper §4.2: the function V from image coordinates to the
//! surface point P on the xz plane).
//!
//! Conventions: camera frame x right, y down, z forward (looking direction). Pixel (i, j) covers
//! [i, i+1) × [j, j+1) in continuous image coordinates, so its centre is (i + 0.5, j + 0.5).
//! World frame (§4.2): origin at the centre of the light box top, object on the xz plane, y up,
//! millimetres. Unlike the paper, which assumes an orthographic view, every pixel gets its own ray.
//!
//! Lens distortion: the two-term radial (Brown) model on normalised image coordinates,
//! x_d = x (1 + k1 r² + k2 r⁴), r² = x² + y² (Zhang 2000, §3.3), estimated by
//! `lls calibrate camera`. [`Camera::project`] applies it; [`Camera::ray_dir`] inverts it by Newton
//! iterations. With k1 = k2 = 0 (the default) both are the plain pinhole.

use crate::Vec3;
use nalgebra::Matrix3;

/// Image size and pinhole parameters, in pixels.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Intrinsics {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Focal length in pixels (square pixels).
    pub focal_px: f64,
    /// Principal point (cx, cy) in continuous pixel coordinates.
    pub principal_point_px: [f64; 2],
}

impl Intrinsics {
    /// A `width`×`height` image of focal length `focal_px` whose principal point is the image
    /// centre (width/2, height/2).
    pub fn centred(width: u32, height: u32, focal_px: f64) -> Self {
        Self {
            width,
            height,
            focal_px,
            principal_point_px: [width as f64 / 2.0, height as f64 / 2.0],
        }
    }
}

/// Radial lens distortion on normalised image coordinates (dimensionless coefficients).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RadialDistortion {
    /// Coefficient of r² (Zhang 2000, §3.3).
    pub k1: f64,
    /// Coefficient of r⁴.
    pub k2: f64,
}

impl RadialDistortion {
    /// True when both coefficients are zero (the plain pinhole).
    pub fn is_none(&self) -> bool {
        self.k1 == 0.0 && self.k2 == 0.0
    }

    /// Ideal normalised coordinates → distorted ones.
    pub fn distort(&self, x: f64, y: f64) -> (f64, f64) {
        let r2 = x * x + y * y;
        let s = 1.0 + self.k1 * r2 + self.k2 * r2 * r2;
        (x * s, y * s)
    }

    /// Distorted normalised coordinates → ideal ones (Newton on the radius; exact to ~1e-14 for
    /// the small distortions of real lenses).
    pub fn undistort(&self, xd: f64, yd: f64) -> (f64, f64) {
        if self.is_none() {
            return (xd, yd);
        }
        let rd = (xd * xd + yd * yd).sqrt();
        if rd == 0.0 {
            return (0.0, 0.0);
        }
        let mut r = rd;
        for _ in 0..20 {
            let r2 = r * r;
            let f = r * (1.0 + self.k1 * r2 + self.k2 * r2 * r2) - rd;
            let df = 1.0 + 3.0 * self.k1 * r2 + 5.0 * self.k2 * r2 * r2;
            let step = f / df;
            r -= step;
            if step.abs() < 1e-15 {
                break;
            }
        }
        let s = r / rd;
        (xd * s, yd * s)
    }
}

/// A posed camera: intrinsics plus the rigid transform between camera and world.
#[derive(Clone, Debug, PartialEq)]
pub struct Camera {
    /// Image size, focal length and principal point.
    pub intrinsics: Intrinsics,
    /// Radial lens distortion (zero unless calibrated).
    pub distortion: RadialDistortion,
    /// Camera centre in world millimetres.
    pub position_mm: Vec3,
    /// Rotation taking camera-frame directions to world directions (columns: camera x, y, z).
    pub world_from_camera: Matrix3<f64>,
}

impl Camera {
    /// A camera at `position_mm` looking at `target_mm`, with world `up` appearing up in the image.
    pub fn look_at(intrinsics: Intrinsics, position_mm: Vec3, target_mm: Vec3, up: Vec3) -> Self {
        let z = (target_mm - position_mm).normalize();
        let x = z.cross(&up).normalize(); // right: forward × up (y down in image)
        let y = z.cross(&x);
        let world_from_camera = Matrix3::from_columns(&[x, y, z]);
        Self {
            intrinsics,
            distortion: RadialDistortion::default(),
            position_mm,
            world_from_camera,
        }
    }

    /// The same camera with lens distortion `distortion`.
    pub fn with_distortion(mut self, distortion: RadialDistortion) -> Self {
        self.distortion = distortion;
        self
    }

    /// The default rig of §3: looking at `target_mm` from `distance_mm` at `tilt_deg` from the
    /// surface normal, on the +z side (so the light, moving towards +z, shows the specular peak
    /// first, then the diffuse peak, then the laser — the order of the paper's Fig. 4).
    pub fn tilted(intrinsics: Intrinsics, target_mm: Vec3, distance_mm: f64, tilt_deg: f64) -> Self {
        let t = tilt_deg.to_radians();
        let pos = target_mm + Vec3::new(0.0, t.cos(), t.sin()) * distance_mm;
        Self::look_at(intrinsics, pos, target_mm, Vec3::y())
    }

    /// The camera of the sub-image `rect` (same rays: the principal point moves with the origin).
    pub fn cropped(&self, rect: &super::PixelRect) -> Self {
        let mut c = self.clone();
        c.intrinsics.width = rect.width;
        c.intrinsics.height = rect.height;
        c.intrinsics.principal_point_px[0] -= rect.x0 as f64;
        c.intrinsics.principal_point_px[1] -= rect.y0 as f64;
        c
    }

    /// The camera of the full image that `self`, the camera of sub-image `rect`, was cut from.
    pub fn uncropped(&self, rect: &super::PixelRect, full_width: u32, full_height: u32) -> Self {
        let mut c = self.clone();
        c.intrinsics.width = full_width;
        c.intrinsics.height = full_height;
        c.intrinsics.principal_point_px[0] += rect.x0 as f64;
        c.intrinsics.principal_point_px[1] += rect.y0 as f64;
        c
    }

    /// Image width, pixels.
    pub fn width(&self) -> usize {
        self.intrinsics.width as usize
    }
    /// Image height, pixels.
    pub fn height(&self) -> usize {
        self.intrinsics.height as usize
    }

    /// Unit world direction of the ray through continuous image point (u, v).
    pub fn ray_dir(&self, u: f64, v: f64) -> Vec3 {
        let k = &self.intrinsics;
        let (x, y) = self.distortion.undistort(
            (u - k.principal_point_px[0]) / k.focal_px,
            (v - k.principal_point_px[1]) / k.focal_px,
        );
        (self.world_from_camera * Vec3::new(x, y, 1.0)).normalize()
    }

    /// The ray through the centre of pixel (i, j).
    pub fn pixel_ray_dir(&self, i: usize, j: usize) -> Vec3 {
        self.ray_dir(i as f64 + 0.5, j as f64 + 0.5)
    }

    /// The point where the ray through (u, v) meets the horizontal plane y = `height_mm`
    /// (the function V of §4.2 for a flat object at that height). None if the ray misses it.
    pub fn point_on_plane(&self, u: f64, v: f64, height_mm: f64) -> Option<Vec3> {
        let d = self.ray_dir(u, v);
        if d.y.abs() < 1e-12 {
            return None;
        }
        let s = (height_mm - self.position_mm.y) / d.y;
        (s > 0.0).then(|| self.position_mm + d * s)
    }

    /// Projects a world point to continuous image coordinates; None behind the camera.
    pub fn project(&self, p_mm: &Vec3) -> Option<(f64, f64)> {
        let c = self.world_from_camera.transpose() * (p_mm - self.position_mm);
        if c.z <= 1e-9 {
            return None;
        }
        let k = &self.intrinsics;
        let (x, y) = self.distortion.distort(c.x / c.z, c.y / c.z);
        Some((
            k.focal_px * x + k.principal_point_px[0],
            k.focal_px * y + k.principal_point_px[1],
        ))
    }

    /// Unit direction from a surface point towards the camera (ω_o).
    pub fn dir_to_camera(&self, p_mm: &Vec3) -> Vec3 {
        (self.position_mm - p_mm).normalize()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cam() -> Camera {
        Camera::tilted(Intrinsics::centred(160, 120, 900.0), Vec3::zeros(), 600.0, 55.0)
    }

    #[test]
    fn centre_pixel_hits_target_and_roundtrips() {
        let c = cam();
        let p = c.point_on_plane(80.0, 60.0, 0.0).unwrap();
        assert!(p.norm() < 1e-9, "{p}");
        let q = c.point_on_plane(13.25, 101.5, 0.0).unwrap();
        let (u, v) = c.project(&q).unwrap();
        assert!((u - 13.25).abs() < 1e-9 && (v - 101.5).abs() < 1e-9);
    }

    #[test]
    fn distortion_roundtrips() {
        let c = cam().with_distortion(RadialDistortion { k1: -0.3, k2: 0.8 });
        for &(u, v) in &[(0.0, 0.0), (13.25, 101.5), (160.0, 120.0), (80.0, 60.0)] {
            let q = c.point_on_plane(u, v, 0.0).unwrap();
            let (u2, v2) = c.project(&q).unwrap();
            assert!((u2 - u).abs() < 1e-9 && (v2 - v).abs() < 1e-9, "{u},{v} → {u2},{v2}");
        }
        // Barrel distortion (k1 < 0) pulls the image of a far-off-axis point inwards.
        let plain = cam();
        let p = plain.point_on_plane(150.0, 60.0, 0.0).unwrap();
        assert!(c.project(&p).unwrap().0 < 150.0);
    }

    #[test]
    fn view_angle_is_tilt() {
        let c = cam();
        let w = c.dir_to_camera(&Vec3::zeros());
        assert!((w.y.acos().to_degrees() - 55.0).abs() < 1e-9);
        // Image up (small v) sees farther points (more negative z).
        let top = c.point_on_plane(80.0, 0.0, 0.0).unwrap();
        let bottom = c.point_on_plane(80.0, 120.0, 0.0).unwrap();
        assert!(top.z < bottom.z);
        // Facing −z with y up, image right is world +x.
        let right = c.point_on_plane(160.0, 60.0, 0.0).unwrap();
        assert!(right.x > 0.0);
    }
}
