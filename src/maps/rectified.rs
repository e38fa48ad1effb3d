//! The texel grid of rectified maps: a top view of the object's plane at a known scale
//! (issue 21 §1; the paper's maps live in the camera's image, §5, and this is the frame RTI and
//! PBR tools expect instead).
//!
//! Texel (i, j) of a `width`×`height` grid covers world x ∈ [x0 + i·s, x0 + (i+1)·s] and
//! z ∈ [z0 + j·s, z0 + (j+1)·s] (s = `mm_per_px`): +x is right and −z is up in the image, as in
//! the capture camera's own view (it stands on the +z side looking towards −z). The world height
//! y of a texel is the displacement map's value there (0 without one). Normals stay in the world
//! frame in memory; the texture's tangent frame is world-aligned: tangent +x (right), bitangent
//! −z (up, the OpenGL convention), normal +y.

use crate::Vec3;

/// Where a rectified maps folder's texels lie on the object's plane.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rectified {
    /// Texel size, mm (square texels).
    pub mm_per_px: f64,
    /// World x of the grid's left edge (column 0's left side), mm.
    pub x0_mm: f64,
    /// World z of the grid's top edge (row 0's top side), mm.
    pub z0_mm: f64,
}

impl Rectified {
    /// World (x, z) of the centre of texel (i, j), mm.
    pub fn texel_centre_xz_mm(&self, i: usize, j: usize) -> (f64, f64) {
        self.texel_to_xz_mm(i as f64 + 0.5, j as f64 + 0.5)
    }

    /// World (x, z) of the continuous texel coordinate (u, v) (texel (i, j) spans
    /// [i, i+1]×[j, j+1]), mm.
    pub fn texel_to_xz_mm(&self, u: f64, v: f64) -> (f64, f64) {
        (self.x0_mm + u * self.mm_per_px, self.z0_mm + v * self.mm_per_px)
    }

    /// The continuous texel coordinate (u, v) of world (x, z), mm.
    pub fn xz_mm_to_texel(&self, x_mm: f64, z_mm: f64) -> (f64, f64) {
        (
            (x_mm - self.x0_mm) / self.mm_per_px,
            (z_mm - self.z0_mm) / self.mm_per_px,
        )
    }

    /// The world point of texel (i, j) at height `height_mm` above the plane.
    pub fn texel_point(&self, i: usize, j: usize, height_mm: f64) -> Vec3 {
        let (x, z) = self.texel_centre_xz_mm(i, j);
        Vec3::new(x, height_mm, z)
    }

    /// The region a `width`×`height` grid covers, [x0, z0, x1, z1] in mm.
    pub fn region_mm(&self, width: usize, height: usize) -> [f64; 4] {
        let (x1, z1) = self.texel_to_xz_mm(width as f64, height as f64);
        [self.x0_mm, self.z0_mm, x1, z1]
    }

    /// The affine transform from texel coordinates to world mm, as rows of a 3×3 matrix acting on
    /// (u, v, 1) and giving (x, z, 1).
    pub fn world_from_texel(&self) -> [[f64; 3]; 3] {
        let s = self.mm_per_px;
        [[s, 0.0, self.x0_mm], [0.0, s, self.z0_mm], [0.0, 0.0, 1.0]]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn texel_and_world_coordinates_round_trip() {
        let r = Rectified {
            mm_per_px: 0.25,
            x0_mm: -10.0,
            z0_mm: -5.0,
        };
        assert_eq!(r.texel_centre_xz_mm(0, 0), (-9.875, -4.875));
        let (u, v) = r.xz_mm_to_texel(3.3, 7.1);
        let (x, z) = r.texel_to_xz_mm(u, v);
        assert!((x - 3.3).abs() < 1e-12 && (z - 7.1).abs() < 1e-12);
        assert_eq!(r.region_mm(80, 40), [-10.0, -5.0, 10.0, 5.0]);
        let m = r.world_from_texel();
        assert_eq!(m[0][0] * 4.0 + m[0][2], -9.0);
    }
}
