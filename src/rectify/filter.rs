//! The per-map filters: every texel's footprint sampled through the camera, and each map reduced
//! over those samples by its own rule (the rules are stated in [`super`]'s docs).
//!
//! A texel of side s is sampled at n × n points (n odd, so the middle sample is the texel's
//! centre): n is the smallest odd number ≥ 2 × the texel's extent in camera pixels, at least 3
//! and at most [`MAX_SAMPLES`], so that samples lie at most half a camera pixel apart and every
//! pixel the footprint covers is drawn from in proportion to the area it covers. Each sample
//! takes the camera pixel containing the surface point above it ([`super::lookup`]).

use super::lookup::SurfaceLookup;
use super::Grid;
use crate::maps::{mask, Maps, MaterialMaps};
use crate::{LlsError, Result, Vec3};
use rayon::prelude::*;

/// Most samples per texel side.
pub const MAX_SAMPLES: usize = 15;
/// α samples agree when their spread (max − min) is at most this share of their largest.
pub const ALPHA_AGREE_REL: f64 = 0.1;
/// Normal samples agree when every one lies within this angle of their mean, degrees.
pub const NORMAL_AGREE_DEG: f64 = 5.0;

/// One texel's values.
#[derive(Clone, Copy, Debug, Default)]
struct Texel {
    rho_d: [f32; 3],
    rho_s: [f32; 3],
    alpha: f32,
    residual: f32,
    mask: u32,
    height_mm: f32,
    normal: [f32; 3],
    translucency: [f32; 3],
}

/// The camera pixels a texel draws from: one per sample (repeated where samples share a pixel),
/// the middle sample first; None where a sample sees no pixel.
struct Footprint {
    pixels: Vec<Option<usize>>,
    height_mm: f64,
}

/// Samples per side for the texel centred at (x, z) and seen at height `y`.
fn samples_per_side(maps: &Maps, grid: &Grid, (x, z): (f64, f64), y: f64) -> usize {
    let s = grid.rectified.mm_per_px;
    let cam = &maps.camera;
    let p = |dx: f64, dz: f64| cam.project(&Vec3::new(x + dx, y, z + dz));
    let extent = match (p(0.0, 0.0), p(s, 0.0), p(0.0, s)) {
        (Some(a), Some(b), Some(c)) => {
            let d = |q: (f64, f64)| ((q.0 - a.0).powi(2) + (q.1 - a.1).powi(2)).sqrt();
            d(b).max(d(c))
        }
        _ => 1.0,
    };
    let n = (2.0 * extent).ceil() as usize;
    (n | 1).clamp(3, MAX_SAMPLES)
}

/// The footprint of texel (i, j): its centre found through the camera, then its n × n samples
/// (each iterated from the centre's height).
fn footprint(look: &SurfaceLookup, maps: &Maps, grid: &Grid, i: usize, j: usize) -> Option<Footprint> {
    let r = &grid.rectified;
    let (x, z) = r.texel_centre_xz_mm(i, j);
    let centre = look.seen(x, z)?;
    let n = samples_per_side(maps, grid, (x, z), centre.height_mm);
    let mut pixels = Vec::with_capacity(n * n);
    pixels.push(look.pixel_of(centre.uv));
    for b in 0..n {
        for a in 0..n {
            if 2 * a + 1 == n && 2 * b + 1 == n {
                continue; // the centre, already first
            }
            let (u, v) = (
                i as f64 + (a as f64 + 0.5) / n as f64,
                j as f64 + (b as f64 + 0.5) / n as f64,
            );
            let (sx, sz) = r.texel_to_xz_mm(u, v);
            let seen = look.seen_from(sx, sz, centre.height_mm);
            pixels.push(seen.and_then(|s| look.pixel_of(s.uv)));
        }
    }
    Some(Footprint {
        pixels,
        height_mm: centre.height_mm,
    })
}

/// The mean of `values` over `ks`.
fn mean3(values: &[[f32; 3]], ks: &[usize]) -> [f32; 3] {
    let mut s = [0.0f64; 3];
    for &k in ks {
        for c in 0..3 {
            s[c] += values[k][c] as f64;
        }
    }
    s.map(|v| (v / ks.len() as f64) as f32)
}

/// α over the lobe samples `ks` (middle sample first, if it has a lobe): their mean when they
/// agree, else the value of the first (the sample nearest the centre).
fn alpha_rule(alpha: &[f32], ks: &[usize]) -> f32 {
    let (lo, hi) = ks.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &k| {
        (lo.min(alpha[k]), hi.max(alpha[k]))
    });
    if ((hi - lo) as f64) <= ALPHA_AGREE_REL * hi.abs() as f64 {
        (ks.iter().map(|&k| alpha[k] as f64).sum::<f64>() / ks.len() as f64) as f32
    } else {
        alpha[ks[0]]
    }
}

/// The normal over samples `ks` (middle first): their normalised mean when every sample lies
/// within [`NORMAL_AGREE_DEG`] of it, else the first's.
fn normal_rule(normal: &[[f32; 3]], ks: &[usize]) -> [f32; 3] {
    let v = |k: usize| Vec3::new(normal[k][0] as f64, normal[k][1] as f64, normal[k][2] as f64).normalize();
    let mean = ks.iter().fold(Vec3::zeros(), |s, &k| s + v(k));
    let first = v(ks[0]);
    let Some(mean) = mean.try_normalize(1e-12) else {
        return [first.x as f32, first.y as f32, first.z as f32];
    };
    let cos_limit = NORMAL_AGREE_DEG.to_radians().cos();
    let chosen = if ks.iter().all(|&k| v(k).dot(&mean) >= cos_limit) {
        mean
    } else {
        first
    };
    [chosen.x as f32, chosen.y as f32, chosen.z as f32]
}

/// Texel values from its footprint (the rules of [`super`]'s docs).
fn reduce(maps: &Maps, f: &Footprint, kept: &mut Vec<usize>, lobes: &mut Vec<usize>) -> Texel {
    let mut t = Texel {
        height_mm: f.height_mm as f32,
        normal: [0.0, 1.0, 0.0],
        ..Default::default()
    };
    let all: Vec<usize> = f.pixels.iter().flatten().copied().collect();
    let missed = all.len() < f.pixels.len();
    if all.is_empty() {
        t.mask = mask::NO_SURFACE;
        return t;
    }
    t.mask = all.iter().fold(0, |m, &k| m | (maps.mask[k] & !mask::NO_SPECULAR));
    if missed {
        t.mask |= mask::NO_SURFACE;
    }
    kept.clear();
    kept.extend(all.iter().copied().filter(|&k| mask::is_valid(maps.mask[k])));
    if kept.is_empty() {
        kept.extend_from_slice(&all);
    }
    let m = &maps.material;
    t.rho_d = mean3(&m.rho_d, kept);
    t.rho_s = mean3(&m.rho_s, kept);
    t.residual = (kept.iter().map(|&k| maps.residual[k] as f64).sum::<f64>() / kept.len() as f64) as f32;
    if let Some(tr) = &maps.translucency {
        t.translucency = mean3(tr, kept);
    }
    if let Some(n) = &maps.normal {
        t.normal = normal_rule(n, kept);
    }
    lobes.clear();
    lobes.extend(kept.iter().copied().filter(|&k| maps.mask[k] & mask::NO_SPECULAR == 0));
    if lobes.is_empty() {
        t.mask |= mask::NO_SPECULAR;
    } else {
        t.alpha = alpha_rule(&m.alpha, lobes);
    }
    t
}

/// The texels of row `j`.
fn row(look: &SurfaceLookup, maps: &Maps, grid: &Grid, j: usize) -> Vec<Texel> {
    let (mut kept, mut lobes) = (Vec::new(), Vec::new());
    (0..grid.width)
        .map(|i| match footprint(look, maps, grid, i, j) {
            Some(f) => reduce(maps, &f, &mut kept, &mut lobes),
            None => Texel {
                mask: mask::NO_SURFACE,
                normal: [0.0, 1.0, 0.0],
                ..Default::default()
            },
        })
        .collect()
}

/// Resamples the camera-frame `maps` onto `grid`, calling `progress(rows_done, rows)`.
pub fn resample(maps: &Maps, grid: &Grid, progress: &(dyn Fn(u64, u64) + Sync)) -> Result<Maps> {
    if maps.rectified.is_some() {
        return Err(LlsError::setting("maps", "these maps are rectified already"));
    }
    let look = SurfaceLookup::new(maps);
    let done = std::sync::atomic::AtomicU64::new(0);
    let rows = grid.height as u64;
    let texels: Vec<Vec<Texel>> = (0..grid.height)
        .into_par_iter()
        .map(|j| {
            if crate::interrupted() {
                return Err(LlsError::Interrupted);
            }
            let r = row(&look, maps, grid, j);
            progress(done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1, rows);
            Ok(r)
        })
        .collect::<Result<_>>()?;
    Ok(assemble(maps, grid, texels.into_iter().flatten().collect()))
}

/// The rectified maps from their texels, row-major.
fn assemble(maps: &Maps, grid: &Grid, t: Vec<Texel>) -> Maps {
    let pick3 = |f: fn(&Texel) -> [f32; 3]| t.iter().map(f).collect::<Vec<_>>();
    Maps {
        material: MaterialMaps {
            width: grid.width,
            height: grid.height,
            rho_d: pick3(|t| t.rho_d),
            rho_s: pick3(|t| t.rho_s),
            alpha: t.iter().map(|t| t.alpha).collect(),
        },
        residual: t.iter().map(|t| t.residual).collect(),
        mask: t.iter().map(|t| t.mask).collect(),
        displacement_mm: maps
            .displacement_mm
            .as_ref()
            .map(|_| t.iter().map(|t| t.height_mm).collect()),
        normal: maps.normal.as_ref().map(|_| pick3(|t| t.normal)),
        translucency: maps.translucency.as_ref().map(|_| pick3(|t| t.translucency)),
        camera: maps.camera.clone(),
        source: maps.source.clone(),
        tile: None,
        rectified: Some(grid.rectified),
        model: maps.model,
        uncertainty: None,
        second_lobe: None,
    }
}

/// The value of `ids` (one per camera pixel of `maps`) at every texel of `grid`: the pixel that
/// sees the texel's centre (nearest; `u16::MAX` where none does). For material ids, which must
/// not be averaged.
pub fn nearest_ids(maps: &Maps, ids: &[u16], grid: &Grid) -> Vec<u16> {
    let look = SurfaceLookup::new(maps);
    (0..grid.width * grid.height)
        .into_par_iter()
        .map(|k| {
            let (x, z) = grid.rectified.texel_centre_xz_mm(k % grid.width, k / grid.width);
            look.seen(x, z)
                .and_then(|s| look.pixel_of(s.uv))
                .map_or(u16::MAX, |p| ids[p])
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::capture::{Camera, Intrinsics};

    /// Flat camera-frame maps: ρ_d 0.2 left of camera column 40, 0.6 from it; pixel (50, 30)
    /// clipped.
    fn halves() -> Maps {
        let cam = Camera::tilted(Intrinsics::centred(80, 60, 900.0), Vec3::zeros(), 600.0, 55.0);
        let mut m = Maps::new(MaterialMaps::new(80, 60), cam, "test");
        for k in 0..80 * 60 {
            m.material.rho_d[k] = [if k % 80 < 40 { 0.2 } else { 0.6 }; 3];
        }
        m.mask[30 * 80 + 50] = mask::CLIPPED;
        m
    }

    /// ρ_d is the footprint's area average (pure inside a half, between the two across the
    /// boundary), the clipped pixel spoils every texel drawing from it and only those, texels
    /// off the image are "no surface".
    #[test]
    fn texels_average_their_footprint_and_masks_are_conservative() {
        let maps = halves();
        let grid = super::super::region::grid([-40.2, -40.0, 40.0, 40.0], 0.5).unwrap();
        let r = resample(&maps, &grid, &|_, _| {}).unwrap();
        let look = SurfaceLookup::new(&maps);
        let (mut between, mut clipped) = (0, 0);
        for k in 0..grid.width * grid.height {
            let (x, z) = grid.rectified.texel_centre_xz_mm(k % grid.width, k / grid.width);
            let fp = footprint(&look, &maps, &grid, k % grid.width, k / grid.width);
            let Some(fp) = fp.filter(|f| f.pixels.iter().all(Option::is_some)) else {
                assert!(r.mask[k] & mask::NO_SURFACE != 0, "texel at ({x}, {z})");
                continue;
            };
            let px: Vec<usize> = fp.pixels.iter().flatten().copied().collect();
            let v = r.material.rho_d[k][0];
            match (px.iter().all(|&p| p % 80 < 40), px.iter().all(|&p| p % 80 >= 40)) {
                (true, _) => assert!((v - 0.2).abs() < 1e-6, "{v}"),
                (_, true) => assert!((v - 0.6).abs() < 1e-6, "{v}"),
                _ => {
                    assert!(v > 0.2 && v < 0.6, "{v}");
                    between += 1;
                }
            }
            let draws_clipped = px.contains(&(30 * 80 + 50));
            assert_eq!(r.mask[k] & mask::CLIPPED != 0, draws_clipped, "texel at ({x}, {z})");
            clipped += draws_clipped as usize;
        }
        assert!(between > 0 && clipped > 0, "{between} {clipped}");
    }

    #[test]
    fn alpha_and_normal_rules_keep_smooth_regions_and_edges() {
        // Agreeing samples are averaged; an edge keeps the centre's value, never a blend.
        assert!((alpha_rule(&[0.20, 0.21, 0.205], &[0, 1, 2]) - 0.205).abs() < 1e-6);
        assert_eq!(alpha_rule(&[0.05, 0.3, 0.3], &[0, 1, 2]), 0.05);
        let n = [[0.0, 1.0, 0.0], [0.02, 1.0, 0.0], [0.7, 0.7, 0.0]];
        let smooth = normal_rule(&n, &[0, 1]);
        assert!(smooth[0] > 0.005 && smooth[0] < 0.015, "{smooth:?}");
        assert_eq!(normal_rule(&n, &[0, 2]), [0.0, 1.0, 0.0]);
    }
}
