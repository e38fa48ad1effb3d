//! The displaced surface as a triangle mesh (PLY), to inspect in any 3D viewer (paper §7.1: the
//! displacement map "provides a geometric model of the object").
//!
//! One vertex per pixel at its surface point (world millimetres, y up; for rectified maps the
//! texel's centre at its height, [`Maps::surface_point`]), coloured with ρ_d in sRGB; two triangles per 2×2 block of pixels that all see the surface. Binary little-endian
//! PLY, written by hand (the format is a short header and packed records).

use super::Maps;
use crate::Result;
use std::path::Path;

/// Writes `maps`' displaced surface to `path` atomically.
pub fn write_ply(path: &Path, maps: &Maps) -> Result<()> {
    let (w, h) = (maps.width(), maps.height());
    let pts: Vec<Option<crate::Vec3>> = (0..w * h).map(|k| maps.surface_point(k % w, k / w)).collect();
    let mut index = vec![u32::MAX; w * h];
    let mut verts = Vec::new();
    for (k, p) in pts.iter().enumerate() {
        if let Some(p) = p {
            index[k] = verts.len() as u32;
            verts.push((*p, maps.material.rho_d[k]));
        }
    }
    let mut faces = Vec::new();
    for j in 0..h.saturating_sub(1) {
        for i in 0..w.saturating_sub(1) {
            let (a, b, c, d) = (
                index[j * w + i],
                index[j * w + i + 1],
                index[(j + 1) * w + i],
                index[(j + 1) * w + i + 1],
            );
            if [a, b, c, d].iter().all(|&v| v != u32::MAX) {
                faces.push([a, c, b]);
                faces.push([b, c, d]);
            }
        }
    }
    let mut out = ply_header(verts.len(), faces.len());
    for (p, c) in &verts {
        vertex_record(&mut out, p, c);
    }
    for f in &faces {
        out.push(3);
        for &v in f {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    crate::atomic::write_file(path, &out)
}

/// The PLY header of a mesh of `verts` vertices and `faces` triangles.
pub(crate) fn ply_header(verts: usize, faces: usize) -> Vec<u8> {
    format!(
        "ply\nformat binary_little_endian 1.0\ncomment lls displaced surface, millimetres, world frame (y up)\n\
         element vertex {verts}\nproperty float x\nproperty float y\nproperty float z\n\
         property uchar red\nproperty uchar green\nproperty uchar blue\n\
         element face {faces}\nproperty list uchar uint vertex_indices\nend_header\n"
    )
    .into_bytes()
}

/// Appends a vertex record: the point `p` (mm) and its colour ρ_d `c` in sRGB.
pub(crate) fn vertex_record(out: &mut Vec<u8>, p: &crate::Vec3, c: &[f32; 3]) {
    for v in [p.x as f32, p.y as f32, p.z as f32] {
        out.extend_from_slice(&v.to_le_bytes());
    }
    for &ch in c {
        out.push((crate::capture::response::linear_to_srgb(ch as f64) * 255.0).round() as u8);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::capture::{Camera, Intrinsics};
    use crate::maps::MaterialMaps;

    #[test]
    fn writes_a_valid_header_and_counts() {
        let k = Intrinsics::centred(4, 3, 30.0);
        let maps = Maps {
            displacement_mm: Some(vec![0.5; 12]),
            ..Maps::new(
                MaterialMaps::new(4, 3),
                Camera::tilted(k, crate::Vec3::zeros(), 600.0, 55.0),
                "",
            )
        };
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("s.ply");
        write_ply(&p, &maps).unwrap();
        let bytes = std::fs::read(&p).unwrap();
        let text = String::from_utf8_lossy(&bytes[..bytes.len().min(600)]);
        assert!(
            text.contains("element vertex 12") && text.contains("element face 12"),
            "{text}"
        );
        let header_len = text.find("end_header\n").unwrap() + 11;
        assert_eq!(bytes.len(), header_len + 12 * 15 + 12 * 13);
    }

    #[test]
    fn rectified_maps_mesh_their_texel_centres() {
        let k = Intrinsics::centred(4, 3, 30.0);
        let maps = Maps {
            displacement_mm: Some((0..12).map(|k| k as f32 * 0.25).collect()),
            rectified: Some(crate::maps::Rectified {
                mm_per_px: 0.5,
                x0_mm: -1.0,
                z0_mm: 2.0,
            }),
            ..Maps::new(
                MaterialMaps::new(4, 3),
                Camera::tilted(k, crate::Vec3::zeros(), 600.0, 55.0),
                "",
            )
        };
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("s.ply");
        write_ply(&p, &maps).unwrap();
        let bytes = std::fs::read(&p).unwrap();
        let start = bytes.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
        let f = |o: usize| f32::from_le_bytes(bytes[o..o + 4].try_into().unwrap());
        for k in 0..12 {
            let o = start + k * 15;
            let (x, z) = (-1.0 + ((k % 4) as f32 + 0.5) * 0.5, 2.0 + ((k / 4) as f32 + 0.5) * 0.5);
            assert_eq!([f(o), f(o + 4), f(o + 8)], [x, k as f32 * 0.25, z], "vertex {k}");
        }
    }
}
