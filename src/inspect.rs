//! Inspecting a capture: one pixel's reflectance trace against its fitted lobes (paper Fig. 4, 7)
//! and the reflectance table at a pixel (Fig. 6), as plain data for [`crate::plot`].

use crate::capture::bracket::read_merged;
use crate::capture::{check_frames, Capture};
use crate::maps::Maps;
use crate::plot::{TableData, TraceData};
use crate::registration::register;
use crate::tables::table::alpha_index;
use crate::tables::{TableSet, TableSettings};
use crate::{LlsError, Result, Vec3};
use rayon::prelude::*;

fn check_pixel(capture: &Capture, pixel: (usize, usize)) -> Result<()> {
    let (w, h) = (capture.camera.width(), capture.camera.height());
    if pixel.0 >= w || pixel.1 >= h {
        return Err(LlsError::setting(
            "pixel",
            format!("({}, {}) lies outside the {w}×{h} image", pixel.0, pixel.1),
        ));
    }
    Ok(())
}

/// The maps' own pixel for image pixel `pixel` of the capture: the same where the maps cover the
/// whole image, shifted into the tile where they are a tile's (issue 19: a tile's maps were
/// indexed as the whole image's). An error where the maps are not of this capture's size or the
/// pixel lies outside their tile.
pub fn maps_pixel(capture: &Capture, maps: &Maps, pixel: (usize, usize)) -> Result<(usize, usize)> {
    let (w, h) = (capture.camera.width(), capture.camera.height());
    let (full_w, full_h, rect) = match &maps.tile {
        Some(t) => (t.full_width as usize, t.full_height as usize, t.rect),
        None => (
            maps.width(),
            maps.height(),
            crate::capture::PixelRect::full(maps.width(), maps.height()),
        ),
    };
    if (full_w, full_h) != (w, h) || (rect.width as usize, rect.height as usize) != (maps.width(), maps.height()) {
        return Err(LlsError::setting(
            "maps",
            format!("the maps are of a {full_w}×{full_h} image, the capture's camera is {w}×{h}"),
        ));
    }
    if !rect.contains(pixel.0, pixel.1) {
        return Err(LlsError::setting(
            "pixel",
            format!(
                "({}, {}) lies outside the tile {},{},{},{} these maps hold (trace a pixel inside it, or merge the tiles first)",
                pixel.0, pixel.1, rect.x0, rect.y0, rect.width, rect.height
            ),
        ));
    }
    Ok((pixel.0 - rect.x0 as usize, pixel.1 - rect.y0 as usize))
}

/// The trace of `pixel` in pass `pass` with the model of the fitted `maps` (calibration `scale`
/// per channel, from the fit's report). Decodes only the frames of the pixel's window.
pub fn trace_data(
    capture: &Capture,
    maps: &Maps,
    scale: [f64; 3],
    pass: usize,
    pixel: (usize, usize),
) -> Result<TraceData> {
    check_pixel(capture, pixel)?;
    let p = capture
        .passes
        .get(pass)
        .ok_or_else(|| LlsError::setting("pass", format!("no pass {pass}")))?;
    check_frames(capture, &[pass])?;
    let (li, lj) = maps_pixel(capture, maps, pixel)?;
    let (u, v) = (pixel.0 as f64 + 0.5, pixel.1 as f64 + 0.5);
    let surface = maps.surface_point(li, lj).unwrap_or(Vec3::new(0.0, 0.0, 0.0));
    let g = crate::registration::register_point(&capture.camera, &capture.rig, p, surface, Vec3::y())
        .ok_or_else(|| LlsError::setting("pixel", "this pixel does not see the surface".to_string()))?;
    let settings = TableSettings::default();
    let tables = TableSet::render(&capture.camera, &capture.rig, p, &[g.p_mm.y], &settings)
        .ok_or_else(|| LlsError::setting("capture", "cannot render tables for this view".to_string()))?;
    let (lo, hi) = (g.frame(2.6).min(g.frame(-0.5)), g.frame(2.6).max(g.frame(-0.5)));
    let n = p.frame_count();
    let f0 = lo.floor().max(0.0) as usize;
    let f1 = (hi.ceil() as usize).min(n - 1);
    let observed: Vec<[f32; 3]> = (f0..=f1)
        .into_par_iter()
        .map(|f| read_merged(p, f, &capture.response).map(|fr| fr.pixel(pixel.0, pixel.1)))
        .collect::<Result<_>>()?;
    let k = lj * maps.width() + li;
    let m = &maps.material;
    let corners = tables.corners(u, v, g.p_mm.y);
    let ai = alpha_index(&settings.alphas, m.alpha[k] as f64);
    let (mut dm, mut sm, mut t_frame) = (Vec::new(), Vec::new(), Vec::new());
    for f in f0..=f1 {
        let (d, s) = tables.lobes_at(&corners, ai, g.tau(f as f64));
        dm.push([0, 1, 2].map(|c| (scale[c] * m.rho_d[k][c] as f64 * d) as f32));
        sm.push([0, 1, 2].map(|c| (scale[c] * m.rho_s[k][c] as f64 * s) as f32));
        t_frame.push(f as f64);
    }
    let fmt3 = |x: [f32; 3]| format!("{:.3}, {:.3}, {:.3}", x[0], x[1], x[2]);
    Ok(TraceData {
        title: format!("Reflectance trace of pixel ({}, {}), pass {}", pixel.0, pixel.1, p.name),
        t_frame,
        observed,
        diffuse_model: dm,
        specular_model: sm,
        t_d: g.t_d,
        t_m: g.t_m,
        window: (g.t_m - g.delta().abs(), g.t_m + g.delta().abs()),
        notes: vec![
            format!("ρ_d = {}", fmt3(m.rho_d[k])),
            format!("ρ_s = {}", fmt3(m.rho_s[k])),
            format!("α = {:.3}", m.alpha[k]),
            format!("residual = {:.4}", maps.residual[k]),
            format!("mask = {}", crate::maps::mask::describe(maps.mask[k]).join(", ")),
            format!("t_d = {:.1}, t_m = {:.1}", g.t_d, g.t_m),
        ],
    })
}

/// The reflectance table at `pixel` (default: image centre) of pass `pass`, for α ≤ `alpha_max`.
pub fn table_data(capture: &Capture, pass: usize, pixel: Option<(usize, usize)>, alpha_max: f64) -> Result<TableData> {
    let (w, h) = (capture.camera.width(), capture.camera.height());
    let pixel = pixel.unwrap_or((w / 2, h / 2));
    check_pixel(capture, pixel)?;
    let p = capture
        .passes
        .get(pass)
        .ok_or_else(|| LlsError::setting("pass", format!("no pass {pass}")))?;
    let settings = TableSettings {
        grid: (1, 1),
        ..TableSettings::default()
    };
    let g = register(
        &capture.camera,
        &capture.rig,
        p,
        pixel.0 as f64 + 0.5,
        pixel.1 as f64 + 0.5,
        0.0,
        Vec3::y(),
    )
    .ok_or_else(|| LlsError::setting("pixel", "this pixel does not see the surface".to_string()))?;
    let t = crate::tables::ReflectanceTable::render(&g, &capture.rig, p, &settings);
    let keep: Vec<usize> = (0..settings.alphas.len())
        .filter(|&k| settings.alphas[k] <= alpha_max + 1e-9)
        .collect();
    let cols: Vec<usize> = (0..settings.tau_count)
        .filter(|&i| settings.tau(i) <= 2.5 + 1e-9)
        .collect();
    Ok(TableData {
        title: format!(
            "Reflectance table at pixel ({}, {}), θ_r = {:.1}°, pass {}",
            pixel.0,
            pixel.1,
            g.wo.y.acos().to_degrees(),
            p.name
        ),
        t_norm: cols.iter().map(|&i| settings.tau(i)).collect(),
        alphas: keep.iter().map(|&k| settings.alphas[k]).collect(),
        specular: keep
            .iter()
            .map(|&k| cols.iter().map(|&i| t.specular[k][i]).collect())
            .collect(),
        diffuse: cols.iter().map(|&i| t.diffuse[i]).collect(),
        mu: keep.iter().map(|&k| t.stats[k].mu).collect(),
        sigma: keep.iter().map(|&k| t.stats[k].sigma).collect(),
    })
}
