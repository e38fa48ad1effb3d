//! The perspective pinhole camera (paper §4.2: the function V from image coordinates to the
//! surface point P on the xz plane).
//!
//! Conventions: camera frame x right, y down, z forward (looking direction). Pixel (i, j) covers
//! [i, i+1) × [j, j+1) in continuous image coordinates, so its centre is (i + 0.5, j + 0.5).
//! World frame (§4.2): origin at the centre of the light box top, object on the xz plane, y up,
//! millimetres. Unlike the paper, which assumes an orthographic view, every pixel gets its own ray.

use crate::Vec3;
use nalgebra::Matrix3;

/// Image size and pinhole parameters, in pixels.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Intrinsics {
    pub width: u32,
    pub height: u32,
    /// Focal length in pixels (square pixels).
    pub focal_px: f64,
    /// Principal point (cx, cy) in continuous pixel coordinates.
    pub principal_point_px: [f64; 2],
}

/// A posed camera: intrinsics plus the rigid transform between camera and world.
#[derive(Clone, Debug, PartialEq)]
pub struct Camera {
    pub intrinsics: Intrinsics,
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
            position_mm,
            world_from_camera,
        }
    }

    /// The default rig of §3: looking at `target_mm` from `distance_mm` at `tilt_deg` from the
    /// surface normal, on the +z side (so the light, moving towards +z, shows the specular peak
    /// first, then the diffuse peak, then the laser — the order of the paper's Fig. 4).
    pub fn tilted(intrinsics: Intrinsics, target_mm: Vec3, distance_mm: f64, tilt_deg: f64) -> Self {
        let t = tilt_deg.to_radians();
        let pos = target_mm + Vec3::new(0.0, t.cos(), t.sin()) * distance_mm;
        Self::look_at(intrinsics, pos, target_mm, Vec3::y())
    }

    pub fn width(&self) -> usize {
        self.intrinsics.width as usize
    }
    pub fn height(&self) -> usize {
        self.intrinsics.height as usize
    }

    /// Unit world direction of the ray through continuous image point (u, v).
    pub fn ray_dir(&self, u: f64, v: f64) -> Vec3 {
        let k = &self.intrinsics;
        let d = Vec3::new(
            (u - k.principal_point_px[0]) / k.focal_px,
            (v - k.principal_point_px[1]) / k.focal_px,
            1.0,
        );
        (self.world_from_camera * d).normalize()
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
        Some((
            k.focal_px * c.x / c.z + k.principal_point_px[0],
            k.focal_px * c.y / c.z + k.principal_point_px[1],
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
        let k = Intrinsics {
            width: 160,
            height: 120,
            focal_px: 900.0,
            principal_point_px: [80.0, 60.0],
        };
        Camera::tilted(k, Vec3::zeros(), 600.0, 55.0)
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
