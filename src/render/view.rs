//! Views for the renderers (paper §9 renders the maps from any viewpoint): which surface point
//! each output pixel sees, its normal, the direction to the viewer and its material.
//!
//! - [`View::Camera`]: the capture camera, one output pixel per map pixel; P is the camera ray
//!   meeting the displaced surface ([`Maps::surface_point`]), ω_o points from P to the camera.
//! - [`View::Top`]: an orthographic view straight down (ω_o = +y) of the maps' footprint on the
//!   xz plane (the bounding box of the surface points), `width` pixels across and as many rows
//!   as keep pixels square. Image right is world +x and image up is world −z, as in the capture
//!   camera. Each output pixel takes the map pixel whose ray meets the surface at its (x, z)
//!   (nearest neighbour; found by projecting (x, d, z) into the camera, refined twice for the
//!   displacement d), so no resampling blur is introduced.
//!
//! Rectified maps ([`Maps::rectified`], issue 21 §1: texel (i, j) is a square of the object's
//! plane, [`crate::maps::Rectified`]) need no camera search:
//! - [`View::Top`] shows one output pixel per texel at the maps' own width (output pixel (a, b)
//!   is texel (a, b), P its centre at height d, ω_o = +y); another `width` resamples the texel
//!   grid by nearest neighbour over the same region.
//! - [`View::Camera`] renders them as the capture camera saw the object: the image is the
//!   camera's (`camera.intrinsics` size), each output pixel's ray meets the plane y = 0 (or, with
//!   a displacement map, the height field: the ray meets y = d of the texel it hits, refined
//!   twice as for the top view) and takes that texel (nearest); ω_o points to the camera.
//!   Rays that leave the texel grid see no surface (black).
//!
//! Everything is precomputed once per view ([`Surface`]) in f64 and stored as f32 (points in
//! world millimetres), so relighting a frame only streams these arrays.

use super::vec3f::{from64, V3};
use crate::maps::{Maps, Rectified};
use crate::{LlsError, Result, Vec3};

/// Where the image is seen from.
#[derive(Clone, Debug, PartialEq)]
pub enum View {
    /// The capture camera the maps are aligned with.
    Camera,
    /// Orthographic top view of the maps' footprint, `width` pixels wide.
    Top {
        /// Width of the image, pixels (0: the maps' width).
        width: usize,
    },
}

impl View {
    /// Parses `camera` or `top` (the top view takes `width`, default the maps' width).
    pub fn parse(s: &str, width: Option<usize>) -> Result<Self> {
        match s {
            "camera" => Ok(View::Camera),
            "top" => Ok(View::Top {
                width: width.unwrap_or(0),
            }),
            other => Err(LlsError::setting(
                "view",
                format!("expected camera or top, found `{other}`"),
            )),
        }
    }
}

/// Largest top-view width accepted.
pub const MAX_TOP_WIDTH: usize = 16384;

/// The viewer: a point (perspective camera) or a direction (orthographic view).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Viewer {
    /// Camera centre, world mm.
    Point(V3),
    /// Unit direction towards the viewer.
    Direction(V3),
}

/// The surface as one view sees it: per output pixel, row-major.
#[derive(Clone, Debug)]
pub struct Surface {
    /// Width of the output image, pixels.
    pub width: usize,
    /// Height of the output image, pixels.
    pub height: usize,
    /// Whether the pixel sees the surface (false: black background).
    pub hit: Vec<bool>,
    /// Surface point P, world mm.
    pub position_mm: Vec<V3>,
    /// Unit normal n̂, world frame (None: +y everywhere, the flat maps' case).
    pub normal: Option<Vec<V3>>,
    /// Where the viewer is (ω_o is computed per pixel, which streams less memory than storing it).
    pub viewer: Viewer,
    /// Diffuse albedo ρ_d of the map pixel seen (linear RGB).
    pub rho_d: Vec<V3>,
    /// Specular albedo ρ_s of the map pixel seen (linear RGB).
    pub rho_s: Vec<V3>,
    /// Roughness α of the map pixel seen (the maps' model's).
    pub alpha: Vec<f32>,
    /// Light-independent part of Ward's lobe, 1/(4π α² √cos θ_o) (0 when ω_o is below the surface).
    pub spec_norm: Vec<f32>,
    /// 1/α².
    pub inv_alpha2: Vec<f32>,
    /// ρ_trans (None: opaque).
    pub rho_trans: Option<Vec<V3>>,
    /// The maps' reflectance model (`Maps::model`): `spec_norm` and `inv_alpha2` serve Ward's
    /// fast path, the other models' lobes are evaluated by `brdf::specular`.
    pub model: crate::brdf::Model,
    /// The second specular lobe (ρ_s2, α2) of the map pixel seen (`Maps::second_lobe`; None:
    /// one lobe everywhere; ρ_s2 = 0: one lobe at that pixel).
    pub second: Option<Vec<(V3, f32)>>,
}

impl Surface {
    /// The unit normal at output pixel `o`.
    #[inline]
    pub fn normal(&self, o: usize) -> V3 {
        match &self.normal {
            Some(n) => n[o],
            None => [0.0, 1.0, 0.0],
        }
    }

    /// ω_o at output pixel `o`.
    #[inline]
    pub fn to_viewer(&self, o: usize) -> V3 {
        match self.viewer {
            Viewer::Point(c) => super::vec3f::normalize(super::vec3f::sub(c, self.position_mm[o])),
            Viewer::Direction(d) => d,
        }
    }

    /// Precomputes the surface seen by `view` of `maps`.
    pub fn new(maps: &Maps, view: &View) -> Result<Self> {
        let width = match view {
            View::Top { width: 0 } => maps.width(),
            View::Top { width } => *width,
            View::Camera => 0,
        };
        match (view, &maps.rectified) {
            (View::Camera, None) => Ok(Self::camera(maps)),
            (View::Camera, Some(r)) => Ok(Self::rectified_camera(maps, r)),
            (View::Top { .. }, None) => Self::top(maps, width),
            (View::Top { .. }, Some(r)) => Self::rectified_top(maps, r, width),
        }
    }

    fn empty(width: usize, height: usize, maps: &Maps, viewer: Viewer) -> Self {
        let n = width * height;
        Self {
            width,
            height,
            hit: vec![false; n],
            position_mm: vec![[0.0; 3]; n],
            normal: maps.normal.as_ref().map(|_| vec![[0.0, 1.0, 0.0]; n]),
            viewer,
            rho_d: vec![[0.0; 3]; n],
            rho_s: vec![[0.0; 3]; n],
            alpha: vec![0.0; n],
            spec_norm: vec![0.0; n],
            inv_alpha2: vec![0.0; n],
            rho_trans: maps.translucency.as_ref().map(|_| vec![[0.0; 3]; n]),
            model: maps.model,
            second: maps.second_lobe.as_ref().map(|_| vec![([0.0; 3], 0.0); n]),
        }
    }

    /// Output pixel `o` shows map pixel `k` at point `p` seen from direction `wo`.
    fn set(&mut self, o: usize, maps: &Maps, k: usize, p: &Vec3, wo: &Vec3) {
        let m = &maps.material;
        self.hit[o] = true;
        self.position_mm[o] = from64(p);
        if let Some(n) = self.normal.as_mut() {
            n[o] = from64(&maps.normal_at(k).normalize());
        }
        self.rho_d[o] = m.rho_d[k];
        self.rho_s[o] = m.rho_s[k];
        self.alpha[o] = m.alpha[k];
        let a = (m.alpha[k] as f64).max(crate::brdf::ALPHA_MIN);
        let cos_o = maps.normal_at(k).normalize().dot(wo);
        self.inv_alpha2[o] = (1.0 / (a * a)) as f32;
        self.spec_norm[o] = if cos_o > 0.0 {
            (1.0 / (4.0 * std::f64::consts::PI * a * a * cos_o.sqrt())) as f32
        } else {
            0.0
        };
        if let (Some(t), Some(src)) = (self.rho_trans.as_mut(), maps.translucency.as_ref()) {
            t[o] = src[k];
        }
        if let (Some(t), Some(src)) = (self.second.as_mut(), maps.second_lobe.as_ref()) {
            t[o] = (src.rho_s[k], src.alpha[k]);
        }
    }

    fn camera(maps: &Maps) -> Self {
        let (w, h) = (maps.width(), maps.height());
        let mut s = Self::empty(w, h, maps, Viewer::Point(from64(&maps.camera.position_mm)));
        for j in 0..h {
            for i in 0..w {
                if let Some(p) = maps.surface_point(i, j) {
                    let wo = maps.camera.dir_to_camera(&p);
                    s.set(j * w + i, maps, j * w + i, &p, &wo);
                }
            }
        }
        s
    }

    fn top(maps: &Maps, width: usize) -> Result<Self> {
        check_top_width(width)?;
        let (w, h) = (maps.width(), maps.height());
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for j in 0..h {
            for i in 0..w {
                if let Some(p) = maps.surface_point(i, j) {
                    lo = [lo[0].min(p.x), lo[1].min(p.z)];
                    hi = [hi[0].max(p.x), hi[1].max(p.z)];
                }
            }
        }
        if !(hi[0] > lo[0] && hi[1] > lo[1]) {
            return Err(LlsError::setting(
                "view",
                "the maps show no surface to view from the top",
            ));
        }
        let px = (hi[0] - lo[0]) / width as f64;
        let height = (((hi[1] - lo[1]) / px).ceil() as usize).clamp(1, MAX_TOP_WIDTH);
        let mut s = Self::empty(width, height, maps, Viewer::Direction([0.0, 1.0, 0.0]));
        let pixel_of = |p: &Vec3| -> Option<usize> {
            let (u, v) = maps.camera.project(p)?;
            let (i, j) = (u.floor(), v.floor());
            (i >= 0.0 && j >= 0.0 && (i as usize) < w && (j as usize) < h).then(|| j as usize * w + i as usize)
        };
        for b in 0..height {
            for a in 0..width {
                let (x, z) = (lo[0] + (a as f64 + 0.5) * px, lo[1] + (b as f64 + 0.5) * px);
                let mut p = Vec3::new(x, 0.0, z);
                let mut k = pixel_of(&p);
                if let Some(d) = &maps.displacement_mm {
                    for _ in 0..2 {
                        if let Some(kk) = k {
                            p.y = d[kk] as f64;
                            k = pixel_of(&p);
                        }
                    }
                }
                let Some(k) = k else { continue };
                if maps.surface_point(k % w, k / w).is_none() {
                    continue;
                }
                s.set(b * width + a, maps, k, &p, &Vec3::y());
            }
        }
        Ok(s)
    }
}

/// Refuses a top-view width outside 1..=[`MAX_TOP_WIDTH`].
fn check_top_width(width: usize) -> Result<()> {
    if width == 0 || width > MAX_TOP_WIDTH {
        return Err(LlsError::setting(
            "width",
            format!("top-view width must be 1..={MAX_TOP_WIDTH}, found {width}"),
        ));
    }
    Ok(())
}

impl Surface {
    /// The texel of rectified `maps` under world (x, z), if inside the grid.
    fn texel_at(maps: &Maps, r: &Rectified, x_mm: f64, z_mm: f64) -> Option<usize> {
        let (u, v) = r.xz_mm_to_texel(x_mm, z_mm);
        let (i, j) = (u.floor(), v.floor());
        (i >= 0.0 && j >= 0.0 && (i as usize) < maps.width() && (j as usize) < maps.height())
            .then(|| j as usize * maps.width() + i as usize)
    }

    /// The top view of rectified maps: one output pixel per texel at the maps' width, else the
    /// texel grid resampled (nearest) over the same region (module docs).
    fn rectified_top(maps: &Maps, r: &Rectified, width: usize) -> Result<Self> {
        check_top_width(width)?;
        let (w, h) = (maps.width(), maps.height());
        if w == 0 || h == 0 {
            return Err(LlsError::setting("view", "the rectified maps hold no texel"));
        }
        let px_mm = r.mm_per_px * w as f64 / width as f64;
        let height = match width == w {
            true => h,
            false => ((h as f64 * r.mm_per_px / px_mm).ceil() as usize).clamp(1, MAX_TOP_WIDTH),
        };
        let mut s = Self::empty(width, height, maps, Viewer::Direction([0.0, 1.0, 0.0]));
        for b in 0..height {
            for a in 0..width {
                let x = r.x0_mm + (a as f64 + 0.5) * px_mm;
                let z = r.z0_mm + (b as f64 + 0.5) * px_mm;
                let Some(k) = Self::texel_at(maps, r, x, z) else {
                    continue;
                };
                let d = maps.displacement_mm.as_ref().map_or(0.0, |d| d[k] as f64);
                s.set(b * width + a, maps, k, &Vec3::new(x, d, z), &Vec3::y());
            }
        }
        Ok(s)
    }

    /// Rectified maps seen by their capture camera: each camera pixel's ray meets the height
    /// field at a texel (module docs).
    fn rectified_camera(maps: &Maps, r: &Rectified) -> Self {
        let cam = &maps.camera;
        let (w, h) = (cam.width(), cam.height());
        let mut s = Self::empty(w, h, maps, Viewer::Point(from64(&cam.position_mm)));
        let height_at = |k: usize| maps.displacement_mm.as_ref().map_or(0.0, |d| d[k] as f64);
        for j in 0..h {
            for i in 0..w {
                let (u, v) = (i as f64 + 0.5, j as f64 + 0.5);
                let hit = |y: f64| {
                    let p = cam.point_on_plane(u, v, y)?;
                    Some((Self::texel_at(maps, r, p.x, p.z)?, p))
                };
                let mut found = hit(0.0);
                if maps.displacement_mm.is_some() {
                    for _ in 0..2 {
                        found = found.and_then(|(k, _)| hit(height_at(k)));
                    }
                }
                if let Some((k, p)) = found {
                    let wo = cam.dir_to_camera(&p);
                    s.set(j * w + i, maps, k, &p, &wo);
                }
            }
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::capture::{Camera, Intrinsics};
    use crate::maps::MaterialMaps;

    /// 8×6 rectified texels of 0.5 mm from (−2, −1.5) mm, texel k holding ρ_d = k/100, seen by a
    /// 40×30 camera 600 mm away at 55°.
    fn rectified(displacement_mm: Option<f32>) -> Maps {
        let (w, h) = (8, 6);
        let mut material = MaterialMaps::new(w, h);
        for (k, v) in material.rho_d.iter_mut().enumerate() {
            *v = [k as f32 / 100.0; 3];
        }
        let cam = Camera::tilted(Intrinsics::centred(40, 30, 400.0), Vec3::zeros(), 600.0, 55.0);
        Maps {
            displacement_mm: displacement_mm.map(|d| vec![d; w * h]),
            rectified: Some(Rectified {
                mm_per_px: 0.5,
                x0_mm: -2.0,
                z0_mm: -1.5,
            }),
            ..Maps::new(material, cam, "t")
        }
    }

    #[test]
    fn top_view_of_rectified_maps_is_one_pixel_per_texel() {
        let maps = rectified(Some(0.25));
        let s = Surface::new(&maps, &View::Top { width: 0 }).unwrap();
        assert_eq!((s.width, s.height), (8, 6));
        for k in 0..48 {
            assert!(s.hit[k]);
            assert_eq!(s.rho_d[k][0], k as f32 / 100.0, "texel {k}");
            let p = maps.surface_point(k % 8, k / 8).unwrap();
            assert_eq!(s.position_mm[k], from64(&p));
        }
        assert_eq!(s.viewer, Viewer::Direction([0.0, 1.0, 0.0]));
        // Half the width: each output pixel is a 1 mm square, its centre in texel (2a + 1, 2b + 1).
        let s = Surface::new(&maps, &View::Top { width: 4 }).unwrap();
        assert_eq!((s.width, s.height), (4, 3));
        assert_eq!(s.rho_d[4 + 1][0], (3 * 8 + 3) as f32 / 100.0);
    }

    #[test]
    fn camera_view_of_rectified_maps_looks_up_the_texel_each_ray_meets() {
        for d in [None, Some(0.75f32)] {
            let maps = rectified(d);
            let s = Surface::new(&maps, &View::Camera).unwrap();
            assert_eq!((s.width, s.height), (40, 30));
            let r = maps.rectified.unwrap();
            let hits = s.hit.iter().filter(|&&h| h).count();
            assert!(hits > 0 && hits < 40 * 30, "{hits}");
            for o in (0..40 * 30).filter(|&o| s.hit[o]) {
                let p = s.position_mm[o];
                // The point lies on the camera ray and on the texel whose ρ_d it shows.
                let on = maps
                    .camera
                    .point_on_plane((o % 40) as f64 + 0.5, (o / 40) as f64 + 0.5, p[1] as f64);
                let on = on.unwrap();
                assert!((on.x - p[0] as f64).abs() < 1e-4 && (on.z - p[2] as f64).abs() < 1e-4);
                assert!((p[1] - d.unwrap_or(0.0)).abs() < 1e-4, "{}", p[1]);
                let (u, v) = r.xz_mm_to_texel(p[0] as f64, p[2] as f64);
                let k = v.floor() as usize * 8 + u.floor() as usize;
                assert_eq!(s.rho_d[o][0], k as f32 / 100.0);
            }
        }
    }
}
