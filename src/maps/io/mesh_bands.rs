//! The displaced surface's mesh (`surface.ply`, [`crate::maps::mesh`]) written band by band:
//! the vertex and face records go to two temporary files as the rows come (a face joins two
//! rows, so the previous row's vertex indices are kept, across band edges too), and the header
//! — which counts them — is written with both copied after it at the end. Byte for byte the
//! file `mesh::write_ply` writes of the whole maps.

use crate::maps::mesh::{ply_header, vertex_record};
use crate::{LlsError, Result};
use std::io::Write;
use std::path::{Path, PathBuf};

type Out = std::io::BufWriter<std::fs::File>;

/// A `surface.ply` being written a band of rows at a time.
pub struct PlyBands {
    path: PathBuf,
    tmp: [PathBuf; 2],
    out: Option<[Out; 2]>,
    verts: u32,
    faces: usize,
    /// The vertex index of each pixel of the last row written (`u32::MAX`: no surface).
    prev: Vec<u32>,
}

impl PlyBands {
    /// Starts the mesh `path` of rows `width` pixels wide.
    pub fn create(path: &Path, width: usize) -> Result<Self> {
        let name = |part: &str| crate::atomic::temp_sibling(&path.with_extension(format!("ply.{part}")));
        let tmp = [name("vertices"), name("faces")];
        let open = |p: &Path| -> Result<Out> {
            let f = std::fs::File::create(p).map_err(|e| LlsError::io(path, e))?;
            Ok(std::io::BufWriter::with_capacity(1 << 20, f))
        };
        let out = [open(&tmp[0])?, open(&tmp[1])?];
        Ok(PlyBands {
            path: path.to_path_buf(),
            tmp,
            out: Some(out),
            verts: 0,
            faces: 0,
            prev: Vec::with_capacity(width),
        })
    }

    /// Appends rows: each pixel's surface point (None: no surface) and ρ_d, whole rows of
    /// `width` pixels.
    pub fn write_rows(&mut self, width: usize, points: &[Option<crate::Vec3>], rho_d: &[[f32; 3]]) -> Result<()> {
        let io = |e| LlsError::io(&self.path, e);
        let [vo, fo] = self.out.as_mut().expect("open until finished");
        let mut row = vec![u32::MAX; width];
        let (mut vbytes, mut fbytes) = (Vec::new(), Vec::new());
        for (j, pts) in points.chunks(width).enumerate() {
            for (i, p) in pts.iter().enumerate() {
                if let Some(p) = p {
                    row[i] = self.verts;
                    self.verts += 1;
                    vertex_record(&mut vbytes, p, &rho_d[j * width + i]);
                } else {
                    row[i] = u32::MAX;
                }
            }
            if self.prev.len() == width {
                for i in 0..width.saturating_sub(1) {
                    let (a, b, c, d) = (self.prev[i], self.prev[i + 1], row[i], row[i + 1]);
                    if [a, b, c, d].iter().all(|&v| v != u32::MAX) {
                        for f in [[a, c, b], [b, c, d]] {
                            fbytes.push(3);
                            f.iter().for_each(|v| fbytes.extend_from_slice(&v.to_le_bytes()));
                        }
                        self.faces += 2;
                    }
                }
            }
            std::mem::swap(&mut self.prev, &mut row);
            row.resize(width, u32::MAX);
        }
        vo.write_all(&vbytes).map_err(io)?;
        fo.write_all(&fbytes).map_err(io)
    }

    /// Writes the mesh (header, vertices, faces) into place and removes the parts.
    pub fn finish(mut self) -> Result<()> {
        let io = |e| LlsError::io(&self.path, e);
        for mut o in self.out.take().expect("open until finished") {
            o.flush().map_err(io)?;
        }
        let header = ply_header(self.verts as usize, self.faces);
        let done = crate::atomic::write_with(&self.path, |w| {
            w.write_all(&header).map_err(io)?;
            for t in &self.tmp {
                let mut part = std::fs::File::open(t).map_err(io)?;
                std::io::copy(&mut part, w).map_err(io)?;
            }
            Ok(())
        });
        self.tmp.iter().for_each(|t| drop(std::fs::remove_file(t)));
        done
    }
}

impl Drop for PlyBands {
    fn drop(&mut self) {
        if self.out.take().is_some() {
            self.tmp.iter().for_each(|t| drop(std::fs::remove_file(t)));
        }
    }
}
