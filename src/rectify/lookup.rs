//! The texel → camera lookup through the displaced surface: the camera pixel that sees the
//! surface point above a world (x, z) (paper §7.1's displacement d places each pixel's point at
//! (x, d, z)).
//!
//! Flat maps: (x, 0, z) projected into the capture camera. With a displacement map the point is
//! (x, d(x, z), z), and d is known only per camera pixel, so the lookup iterates: project
//! (x, y, z), read d there (bilinear between pixel centres), set y = d and re-project, until y
//! moves by less than [`CONVERGED_MM`] or after [`ITERATIONS`] steps (the top view of
//! `render::view` does the same with nearest pixels). The iteration contracts where the surface's
//! slope along the camera's tilt is below 1/tan(tilt) (about 0.7 at 55°), which holds for the
//! relief the fit measures; on steeper slopes it stops at the last step.

use crate::maps::Maps;
use crate::Vec3;

/// Most steps of the displacement iteration.
pub const ITERATIONS: usize = 4;
/// The iteration stops once y changes by less than this, mm.
pub const CONVERGED_MM: f64 = 1e-4;

/// Where world points are seen in the camera frame of `maps`.
pub struct SurfaceLookup<'a> {
    maps: &'a Maps,
    width: usize,
    height: usize,
}

/// A surface point found through the camera.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Seen {
    /// Continuous image coordinates (pixel (i, j) spans [i, i+1] × [j, j+1]).
    pub uv: (f64, f64),
    /// The point's height y (the displacement there; 0 for flat maps), mm.
    pub height_mm: f64,
}

impl<'a> SurfaceLookup<'a> {
    /// The lookup into the camera-frame `maps`.
    pub fn new(maps: &'a Maps) -> Self {
        Self {
            maps,
            width: maps.width(),
            height: maps.height(),
        }
    }

    /// The camera pixel index containing the continuous image point `uv` (None outside).
    pub fn pixel_of(&self, (u, v): (f64, f64)) -> Option<usize> {
        let (i, j) = (u.floor(), v.floor());
        let inside = i >= 0.0 && j >= 0.0 && (i as usize) < self.width && (j as usize) < self.height;
        inside.then(|| j as usize * self.width + i as usize)
    }

    /// The displacement at image point (u, v), bilinear between pixel centres and clamped at the
    /// image's border (0 without a displacement map).
    pub fn height_at(&self, (u, v): (f64, f64)) -> f64 {
        let Some(d) = &self.maps.displacement_mm else {
            return 0.0;
        };
        let (w, h) = (self.width, self.height);
        let x = (u - 0.5).clamp(0.0, (w - 1) as f64);
        let y = (v - 0.5).clamp(0.0, (h - 1) as f64);
        let (i0, j0) = (x.floor() as usize, y.floor() as usize);
        let (i1, j1) = ((i0 + 1).min(w - 1), (j0 + 1).min(h - 1));
        let (fx, fy) = (x - i0 as f64, y - j0 as f64);
        let at = |i: usize, j: usize| d[j * w + i] as f64;
        let top = at(i0, j0) * (1.0 - fx) + at(i1, j0) * fx;
        let bottom = at(i0, j1) * (1.0 - fx) + at(i1, j1) * fx;
        top * (1.0 - fy) + bottom * fy
    }

    /// The surface point above world (x, z) as the camera sees it, starting the iteration at
    /// height `start_mm` (None: behind the camera, or outside its image).
    pub fn seen_from(&self, x_mm: f64, z_mm: f64, start_mm: f64) -> Option<Seen> {
        let cam = &self.maps.camera;
        let mut y = if self.maps.displacement_mm.is_some() {
            start_mm
        } else {
            0.0
        };
        let mut uv = cam.project(&Vec3::new(x_mm, y, z_mm))?;
        if self.maps.displacement_mm.is_some() {
            for _ in 0..ITERATIONS {
                self.pixel_of(uv)?;
                let next = self.height_at(uv);
                uv = cam.project(&Vec3::new(x_mm, next, z_mm))?;
                let moved = (next - y).abs();
                y = next;
                if moved < CONVERGED_MM {
                    break;
                }
            }
        }
        self.pixel_of(uv)?;
        Some(Seen { uv, height_mm: y })
    }

    /// [`Self::seen_from`] starting on the plane y = 0.
    pub fn seen(&self, x_mm: f64, z_mm: f64) -> Option<Seen> {
        self.seen_from(x_mm, z_mm, 0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::capture::{Camera, Intrinsics};
    use crate::maps::MaterialMaps;

    fn maps_with_height(d_of: impl Fn(Vec3) -> f64) -> Maps {
        let cam = Camera::tilted(Intrinsics::centred(80, 60, 900.0), Vec3::zeros(), 600.0, 55.0);
        let mut m = Maps::new(MaterialMaps::new(80, 60), cam.clone(), "test");
        // Each pixel's height is the field at its own ray's surface point (found by marching).
        let d = (0..80 * 60)
            .map(|k| {
                let (u, v) = ((k % 80) as f64 + 0.5, (k / 80) as f64 + 0.5);
                let mut y = 0.0;
                for _ in 0..50 {
                    y = d_of(cam.point_on_plane(u, v, y).unwrap());
                }
                y as f32
            })
            .collect();
        m.displacement_mm = Some(d);
        m
    }

    /// On a tilted plane of height 2 + 0.1 x, the point found above (x, z) projects back to the
    /// pixel that sees (x, 2 + 0.1 x, z), to a small fraction of a pixel.
    #[test]
    fn finds_the_displaced_point_above_xz() {
        let field = |p: Vec3| 2.0 + 0.1 * p.x;
        let maps = maps_with_height(field);
        let look = SurfaceLookup::new(&maps);
        for (x, z) in [(0.0, 0.0), (5.0, -7.0), (-10.0, 6.0)] {
            let seen = look.seen(x, z).unwrap();
            let truth = maps.camera.project(&Vec3::new(x, 2.0 + 0.1 * x, z)).unwrap();
            let err = ((seen.uv.0 - truth.0).powi(2) + (seen.uv.1 - truth.1).powi(2)).sqrt();
            assert!(err < 0.02, "({x}, {z}): {err} px");
            assert!((seen.height_mm - (2.0 + 0.1 * x)).abs() < 0.01, "{seen:?}");
        }
        // Far outside the image: no pixel.
        assert!(look.seen(500.0, 0.0).is_none());
    }
}
