//! Finding the checkerboard's inner corners to sub-pixel accuracy (paper §4.1: the checkerboard
//! photograph that fixes the camera).
//!
//! Detection and grid labelling are done by the `calib-targets` crate: ChESS corners (Bennett &
//! Lasenby 2014, a saddle-point response on a ring of 16 samples) refined to sub-pixel, grouped
//! into a labelled grid (three parameter sets, the richest kept); each corner is then refined by
//! gradient orthogonality (`refine.rs`, the toolboxes' method). Its result is then **verified**
//! here: the requested pattern is taken from the labelled grid (a larger detection loses its
//! partial or inconsistent border lines, `subgrid.rs`), and a homography from the board to the
//! image is fitted robustly — corners whose residual exceeds max(2 px, 5 × the robust σ of the
//! residuals, σ = 1.4826 × median) are rejected as mislabelled (crates.md: the detector can label a
//! spurious border corner) and the fit repeated.
//!
//! Pixel convention: `calib-targets` puts pixel centres at integer coordinates; lls at i + 0.5
//! (`capture::camera`), so 0.5 is added. Labels: column i runs right in the image, row j down
//! (grid (0, 0) at the visual top-left); a board seen turned by 90° is relabelled.
//!
//! When no board is found the error says why: low contrast (no board, or badly exposed), blurred
//! (edge width from the steepest gradients), too few corners, or a grid of the wrong size.

use super::homography::{apply, fit_homography};
use super::subgrid::select_pattern;
use super::BoardSpec;
use crate::metrics::upper_median;
use crate::{LlsError, Result};
use std::path::Path;

/// The inner corners found in one photograph.
#[derive(Clone, Debug)]
pub struct DetectedBoard {
    /// Continuous pixel position of corner (i, j) at index j · cols + i; None where not found or
    /// rejected by the homography check.
    pub corners_px: Vec<Option<[f64; 2]>>,
    /// Lines of the detection outside the requested pattern that were dropped, in words
    /// ([`super::subgrid`]: partial or inconsistent rows and columns).
    pub dropped_lines: Vec<String>,
    /// Corners the homography check rejected as outliers (indices).
    pub rejected: Vec<usize>,
    /// RMS residual of the robust homography fit, pixels (includes lens distortion).
    pub homography_rms_px: f64,
    /// Estimated defocus of the photograph: Gaussian σ of its edges, pixels.
    pub edge_sigma_px: f64,
}

impl DetectedBoard {
    /// Number of corners kept.
    pub fn found(&self) -> usize {
        self.corners_px.iter().flatten().count()
    }
}

fn board_error(file: &Path, problem: String) -> LlsError {
    LlsError::Calibration {
        file: file.to_path_buf(),
        problem,
    }
}

/// Image statistics for the diagnosis: (contrast between the 2nd and 98th percentiles, in [0, 1];
/// edge σ in pixels estimated from the steepest gradients).
pub fn contrast_and_blur(img: &image::GrayImage) -> (f64, f64) {
    let (w, h) = (img.width() as usize, img.height() as usize);
    let v: Vec<f64> = img.as_raw().iter().map(|&c| c as f64 / 255.0).collect();
    let mut sorted = v.clone();
    sorted.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let pct = |p: f64| sorted[((sorted.len() - 1) as f64 * p) as usize];
    let contrast = pct(0.98) - pct(0.02);
    let mut grads = Vec::with_capacity(w * h);
    for j in 1..h.saturating_sub(1) {
        for i in 1..w.saturating_sub(1) {
            // 3×3 Sobel / 8: a smoothed central difference (per pixel).
            let p = |a: usize, b: usize| v[b * w + a];
            let gx = (p(i + 1, j - 1) + 2.0 * p(i + 1, j) + p(i + 1, j + 1)
                - p(i - 1, j - 1)
                - 2.0 * p(i - 1, j)
                - p(i - 1, j + 1))
                / 8.0;
            let gy = (p(i - 1, j + 1) + 2.0 * p(i, j + 1) + p(i + 1, j + 1)
                - p(i - 1, j - 1)
                - 2.0 * p(i, j - 1)
                - p(i + 1, j - 1))
                / 8.0;
            grads.push((gx * gx + gy * gy).sqrt());
        }
    }
    if grads.is_empty() || contrast <= 0.0 {
        return (contrast.max(0.0), f64::INFINITY);
    }
    grads.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let g = grads[((grads.len() - 1) as f64 * 0.999) as usize];
    // A step of height C blurred by a Gaussian of σ has peak slope C / (σ √(2π)).
    let sigma = if g > 0.0 {
        contrast / (g * (2.0 * std::f64::consts::PI).sqrt())
    } else {
        f64::INFINITY
    };
    (contrast, sigma)
}

/// Finds and verifies the inner corners of `spec` in a grey photograph. `file` names errors.
pub fn detect_board(img: &image::GrayImage, spec: &BoardSpec, file: &Path) -> Result<DetectedBoard> {
    use calib_targets::chessboard::ChessboardParams;
    use calib_targets::detect;
    let (contrast, edge_sigma_px) = contrast_and_blur(img);
    let blurred_note = if edge_sigma_px > 2.5 {
        format!("; the photograph looks blurred (edges ≈ {edge_sigma_px:.1} px wide, σ of a Gaussian): refocus or stop down")
    } else {
        String::new()
    };
    if contrast < 0.15 {
        return Err(board_error(
            file,
            format!(
                "no checkerboard found: the image has almost no contrast ({:.0} % of full scale between its 2nd and 98th percentiles) — no board in view, or badly exposed",
                100.0 * contrast
            ),
        ));
    }
    let want = spec.corner_count();
    // The detector stores its input; a 3-component sweep keeps the richest labelled grid.
    let det = detect::detect_chessboard_best(img, &detect::default_chess_config(), &ChessboardParams::sweep_default())
        .map_err(|e| {
            board_error(
                file,
                format!(
                    "no checkerboard found ({e}): expected {want} inner corners ({}×{}){blurred_note}",
                    spec.inner_cols, spec.inner_rows
                ),
            )
        })?;
    let labels: Vec<(i32, i32, [f64; 2])> = det
        .corners
        .iter()
        .map(|c| {
            (
                c.grid.u,
                c.grid.v,
                [c.position.x as f64 + 0.5, c.position.y as f64 + 0.5],
            )
        })
        .collect();
    let (mut corners_px, dropped_lines) = grid_corners(&labels, spec, file, &blurred_note)?;
    super::refine::refine_corners(img, &mut corners_px, spec.inner_cols);
    let (rejected, rms) = verify_corners(&mut corners_px, spec, file, &blurred_note)?;
    Ok(DetectedBoard {
        corners_px,
        dropped_lines,
        rejected,
        homography_rms_px: rms,
        edge_sigma_px,
    })
}

/// The detector's labelled corners (grid u, v, pixel) put in the board's order (row-major inner
/// corners, a board seen turned by 90° rotated back), the requested pattern chosen inside a
/// larger detection ([`super::subgrid`]); refused when the grid holds no such pattern.
fn grid_corners(
    labels: &[(i32, i32, [f64; 2])],
    spec: &BoardSpec,
    file: &Path,
    blurred_note: &str,
) -> Result<super::subgrid::Pattern> {
    let want = spec.corner_count();
    let (cols, rows) = (spec.inner_cols, spec.inner_rows);
    select_pattern(labels, cols, rows).map_err(|problem| match problem {
        Some(p) => board_error(
            file,
            format!(
                "wrong board size: {p}; --inner-corners says {cols}×{rows} (give the board's full inner-corner grid: squares − 1 along each side)"
            ),
        ),
        None => {
            let (nu, nv) = bounding_grid(labels);
            board_error(
                file,
                format!(
                    "too few corners: found a {nu}×{nv} grid ({} corners) of the {cols}×{rows} board's {want}; the whole board must be in view{blurred_note}",
                    labels.len()
                ),
            )
        }
    })
}

/// The size of the detection's bounding grid (columns × rows of labels).
fn bounding_grid(labels: &[(i32, i32, [f64; 2])]) -> (usize, usize) {
    let (u0, v0, u1, v1) = labels.iter().fold((i32::MAX, i32::MAX, i32::MIN, i32::MIN), |a, l| {
        (a.0.min(l.0), a.1.min(l.1), a.2.max(l.0), a.3.max(l.1))
    });
    if labels.is_empty() {
        (0, 0)
    } else {
        ((u1 - u0 + 1) as usize, (v1 - v0 + 1) as usize)
    }
}

/// Drops the corners off a robust homography of the board (three rounds, 5 σ or 2 px); returns
/// the dropped ones and the last round's RMS, or an error when too few survive.
fn verify_corners(
    corners_px: &mut [Option<[f64; 2]>],
    spec: &BoardSpec,
    file: &Path,
    blurred_note: &str,
) -> Result<(Vec<usize>, f64)> {
    let want = spec.corner_count();
    let board = spec.corners_mm();
    let mut rejected = Vec::new();
    let mut rms = 0.0;
    for _round in 0..3 {
        let idx: Vec<usize> = (0..want).filter(|&k| corners_px[k].is_some()).collect();
        if idx.len() < (want * 3).div_ceil(4).max(6) {
            return Err(board_error(
                file,
                format!(
                    "too few corners: {} of {want} survived the homography check{blurred_note}",
                    idx.len()
                ),
            ));
        }
        let b: Vec<[f64; 2]> = idx.iter().map(|&k| board[k]).collect();
        let p: Vec<[f64; 2]> = idx.iter().map(|&k| corners_px[k].unwrap()).collect();
        let h = fit_homography(&b, &p)
            .ok_or_else(|| board_error(file, "the corners found are degenerate (collinear)".into()))?;
        let res: Vec<f64> = b
            .iter()
            .zip(&p)
            .map(|(bk, pk)| {
                let q = apply(&h, *bk);
                ((q[0] - pk[0]).powi(2) + (q[1] - pk[1]).powi(2)).sqrt()
            })
            .collect();
        let sigma = 1.4826 * upper_median(&mut res.clone()).unwrap_or(0.0);
        let threshold = (5.0 * sigma).max(2.0);
        rms = (res.iter().map(|r| r * r).sum::<f64>() / res.len() as f64).sqrt();
        let bad: Vec<usize> = idx
            .iter()
            .zip(&res)
            .filter(|(_, &r)| r > threshold)
            .map(|(&k, _)| k)
            .collect();
        if bad.is_empty() {
            break;
        }
        for k in bad {
            corners_px[k] = None;
            rejected.push(k);
        }
    }
    Ok((rejected, rms))
}

/// Reads a photograph as 8-bit grey (any format the `image` crate reads, or a camera raw file:
/// its linear luminance sRGB-encoded, as a camera's own JPEG would show it).
pub fn read_gray(path: &Path) -> Result<image::GrayImage> {
    let err = |problem: String| LlsError::Image {
        file: path.to_path_buf(),
        problem,
    };
    if !path.exists() {
        return Err(err("file not found".into()));
    }
    if crate::capture::camera_raw::is_raw_path(path) {
        let raw = crate::capture::camera_raw::read_raw_rgb16(path).map_err(err)?;
        let grey: Vec<u8> = raw
            .rgb
            .chunks_exact(3)
            .map(|p| {
                let y = (0.2126 * p[0] as f64 + 0.7152 * p[1] as f64 + 0.0722 * p[2] as f64) / 65535.0;
                (crate::image_io::srgb::linear_to_srgb(y.clamp(0.0, 1.0)) * 255.0).round() as u8
            })
            .collect();
        return image::GrayImage::from_raw(raw.width as u32, raw.height as u32, grey)
            .ok_or_else(|| err("the raw frame's size does not match its samples".into()));
    }
    let img = image::ImageReader::open(path)
        .map_err(|e| err(format!("cannot open: {e}")))?
        .with_guessed_format()
        .map_err(|e| err(format!("cannot read: {e}")))?
        .decode()
        .map_err(|e| err(format!("cannot decode: {e}")))?;
    Ok(img.into_luma8())
}
