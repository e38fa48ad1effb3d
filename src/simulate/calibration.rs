//! The calibration photographs of a simulated session (paper §4.1), written as a rig would leave
//! them, for `lls simulate-calibration`: the checkerboard flat on the light box and propped up at
//! other tilts ([`checkerboard`](super::checkerboard)), and an exposure bracket of the gradient
//! target through the filmic response ([`bracket`](super::bracket)), with their ground truth in
//! `truth.toml` (which `lls calibrate` never reads).
//!
//! Layout: `checkerboard.png`, `checkerboard-tilted-N.png`, `bracket/frame_NN.png`,
//! `bracket/times.txt` (one exposure time per line, in frame order), `bracket/true-response.txt`
//! (the true curve in the `Response::Table` file format), `truth.toml`.

use super::bracket::{write_rgb8_png, BracketSettings};
use super::checkerboard::{write_gray_png, BoardPose, CheckerboardSettings};
use crate::{LlsError, Result, Vec3};
use std::path::Path;

/// The propped-up board poses of the extra views: (about x, about z, turn) in degrees, centre
/// 40 mm above the light box.
pub const TILTED_VIEWS_DEG: [(f64, f64, f64); 3] = [(20.0, 30.0, 10.0), (0.0, -35.0, 15.0), (25.0, 0.0, 20.0)];

/// Pose of board photograph `k` (0: flat on the light box).
pub fn view_pose(k: usize) -> BoardPose {
    match k {
        0 => BoardPose::flat(),
        _ => {
            let (ax, az, turn) = TILTED_VIEWS_DEG[(k - 1) % TILTED_VIEWS_DEG.len()];
            BoardPose::tilted(ax, az, turn, Vec3::new(0.0, 40.0, 0.0))
        }
    }
}

/// Writes the bracket's photographs `frame_NN.png` and `times.txt` into `bdir` (created).
pub fn write_bracket(bdir: &Path, b: &BracketSettings) -> Result<()> {
    std::fs::create_dir_all(bdir).map_err(|e| LlsError::io(bdir, e))?;
    let mut times = String::from("# exposure time per frame, seconds, in frame order\n");
    for (k, &t) in b.times_s.iter().enumerate() {
        write_rgb8_png(
            &bdir.join(format!("frame_{k:02}.png")),
            b.width,
            b.height,
            &b.render(k)?,
        )?;
        times.push_str(&if t < 1.0 {
            format!("1/{}\n", (1.0 / t).round())
        } else {
            format!("{t}\n")
        });
    }
    crate::atomic::write_file(&bdir.join("times.txt"), times.as_bytes())
}

/// Writes `views` board photographs and the default bracket into `dir` (which exists).
/// Returns a short description of what was written.
pub fn write_calibration_set(dir: &Path, board: &CheckerboardSettings, views: usize) -> Result<String> {
    let cam = &board.camera;
    let (w, h) = (cam.width(), cam.height());
    for k in 0..views {
        let s = CheckerboardSettings {
            pose: view_pose(k),
            seed: board.seed + k as u64,
            ..board.clone()
        };
        let name = if k == 0 {
            "checkerboard.png".to_string()
        } else {
            format!("checkerboard-tilted-{k}.png")
        };
        write_gray_png(&dir.join(name), w, h, &s.render()?)?;
    }
    let b = BracketSettings {
        seed: board.seed,
        ..Default::default()
    };
    let bdir = dir.join("bracket");
    write_bracket(&bdir, &b)?;
    let curve: Vec<String> = (0..256)
        .map(|z| format!("{:.9e}", b.curve.linear(z as f64 / 255.0)))
        .collect();
    crate::atomic::write_file(
        &bdir.join("true-response.txt"),
        format!(
            "# true response of the simulated camera: e = ((1 + a) x / (x + a))^gamma, a = {}, gamma = {}\n{}\n",
            b.curve.a,
            b.curve.gamma,
            curve.join("\n")
        )
        .as_bytes(),
    )?;
    let mut truth = format!(
        "# Ground truth of `lls simulate-calibration` (never read by `lls calibrate`).\n\n[board]\ninner_corners = [{}, {}]\nsquare_mm = {}\nblur_px = {}\nnoise_rel = {}\nviews = {views}\ntilted_views_deg = {:?}\n\n[bracket]\nfilmic_a = {}\nfilmic_gamma = {}\ntimes_s = {:?}\n\n",
        board.board.inner_cols,
        board.board.inner_rows,
        board.board.square_mm,
        board.blur_px,
        board.noise_rel,
        &TILTED_VIEWS_DEG[..views.saturating_sub(1).min(3)],
        b.curve.a,
        b.curve.gamma,
        b.times_s
    );
    truth.push_str(&crate::calibrate::manifest::camera_toml(cam));
    crate::atomic::write_file(&dir.join("truth.toml"), truth.as_bytes())?;
    Ok(format!(
        "{views} checkerboard photograph(s) {w}×{h}, a {}-photo bracket, truth.toml",
        b.times_s.len()
    ))
}
