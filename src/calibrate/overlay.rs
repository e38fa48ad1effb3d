//! The check image for the user: the photograph (dimmed) with the reprojected board grid through
//! the fitted camera (red lines), the detected corners (green crosses), and the corners the
//! homography check rejected (orange rings). Drawn by hand on an RGB buffer; written as PNG.

use super::camera_fit::ViewResult;
use super::BoardSpec;
use crate::Result;
use image::{Rgb, RgbImage};
use std::path::Path;

const GRID: Rgb<u8> = Rgb([255, 40, 40]);
const DETECTED: Rgb<u8> = Rgb([40, 255, 40]);
const REJECTED: Rgb<u8> = Rgb([255, 160, 0]);

fn plot(img: &mut RgbImage, x: f64, y: f64, c: Rgb<u8>, r: i64) {
    let (xi, yi) = (x.floor() as i64, y.floor() as i64);
    for dy in -r..=r {
        for dx in -r..=r {
            let (a, b) = (xi + dx, yi + dy);
            if a >= 0 && b >= 0 && (a as u32) < img.width() && (b as u32) < img.height() {
                img.put_pixel(a as u32, b as u32, c);
            }
        }
    }
}

fn line(img: &mut RgbImage, p: [f64; 2], q: [f64; 2], c: Rgb<u8>, r: i64) {
    let n = ((q[0] - p[0]).abs().max((q[1] - p[1]).abs()) * 2.0).ceil().max(1.0) as usize;
    for s in 0..=n {
        let t = s as f64 / n as f64;
        plot(img, p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1]), c, r);
    }
}

/// Draws the overlay of one view on `photo` (grey) and writes it to `path` (atomically).
pub fn write_overlay(path: &Path, photo: &image::GrayImage, view: &ViewResult, board: &BoardSpec) -> Result<()> {
    let mut img = RgbImage::from_fn(photo.width(), photo.height(), |x, y| {
        let v = (photo.get_pixel(x, y)[0] as f32 * 0.6) as u8;
        Rgb([v, v, v])
    });
    let r = (photo.width() as i64 / 1200).max(0);
    let (cols, rows) = (board.inner_cols, board.inner_rows);
    let at = |i: usize, j: usize| view.reprojected_px[j * cols + i];
    for j in 0..rows {
        for i in 0..cols {
            if i + 1 < cols {
                line(&mut img, at(i, j), at(i + 1, j), GRID, r);
            }
            if j + 1 < rows {
                line(&mut img, at(i, j), at(i, j + 1), GRID, r);
            }
        }
    }
    let arm = 4.0 + 2.0 * r as f64;
    for c in view.detected.corners_px.iter().flatten() {
        line(&mut img, [c[0] - arm, c[1]], [c[0] + arm, c[1]], DETECTED, r);
        line(&mut img, [c[0], c[1] - arm], [c[0], c[1] + arm], DETECTED, r);
    }
    for &k in &view.detected.rejected {
        let c = view.reprojected_px[k];
        for s in 0..32 {
            let a = s as f64 / 32.0 * std::f64::consts::TAU;
            plot(
                &mut img,
                c[0] + 2.0 * arm * a.cos(),
                c[1] + 2.0 * arm * a.sin(),
                REJECTED,
                r,
            );
        }
    }
    let png = crate::image_io::png::encode_u8(path, img.width() as usize, img.height() as usize, 3, img.as_raw())?;
    crate::atomic::write_file(path, &png)
}
