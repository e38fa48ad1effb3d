//! The camera's response curve from an exposure bracket (paper §3: "a radiometric
//! self-calibration similar to that in [Debevec and Malik 1997]"), so that 8-bit frames can be
//! linearised through `camera.response.kind = "table"`.
//!
//! Debevec & Malik 1997, §2.1: with g = ln f⁻¹, every sample pixel i in photograph j of exposure
//! time Δt_j gives g(Z_ij) = ln E_i + ln Δt_j. The unknowns g(0..255) and ln E_i are found by
//! weighted linear least squares with the hat weight w(z) = min(z, 255 − z), the smoothness term
//! λ Σ_z [w(z) g''(z)]² and g(128) = 0, solved by SVD (nalgebra).
//!
//! Samples are spread in value: for every photograph and channel, the image is split into code
//! bins and one pixel is drawn from each non-empty bin (so dark and bright radiances are both
//! represented, through the exposures that see them best). The three channels are pooled into one
//! curve (`Response::Table` holds one curve). Deviation: the curve is normalised so the largest code
//! maps to linear 1 (the relative convention of `capture::response`); the absolute scale of a
//! response is not observable from a bracket. Code 0 is written as linear 0.

use crate::{LlsError, Result};
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use std::path::PathBuf;

/// One photograph of the bracket: 8-bit RGB and its exposure time.
#[derive(Clone, Debug)]
pub struct BracketImage {
    /// The photograph's file (named in errors).
    pub file: PathBuf,
    /// Exposure time Δt_j, seconds.
    pub time_s: f64,
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Encoded 8-bit RGB, row-major, 3 bytes per pixel.
    pub rgb: Vec<u8>,
}

/// Settings of the solve.
#[derive(Clone, Debug)]
pub struct ResponseSettings {
    /// Code bins per photograph and channel, and sample pixels drawn from each.
    pub bins: usize,
    /// Sample pixels drawn from each non-empty bin.
    pub per_bin: usize,
    /// Smoothness weight λ.
    pub lambda: f64,
    /// Seed of the sample draw (the same seed draws the same pixels).
    pub seed: u64,
}

impl Default for ResponseSettings {
    fn default() -> Self {
        Self {
            bins: 64,
            per_bin: 32,
            lambda: 3.0,
            seed: 1,
        }
    }
}

/// The recovered curve.
#[derive(Clone, Debug)]
pub struct RecoveredResponse {
    /// g(z) = ln(linear exposure) for each code z, with g(255) = 0 (so linear(255) = 1).
    pub g: Vec<f64>,
    /// Linear value per code (the curve file): exp(g), code 0 → 0, non-decreasing.
    pub linear: Vec<f64>,
    /// (code, ln E_i + ln Δt_j) of every weighted sample, for the plot.
    pub samples: Vec<(u8, f64)>,
    /// Number of sample pixels, and the weighted RMS of the data equations (in ln units).
    pub sample_pixels: usize,
    /// Weighted RMS of the data equations g(Z_ij) − ln E_i − ln Δt_j, in ln units.
    pub rms_ln: f64,
}

/// The hat weight of Debevec & Malik.
fn weight(z: u8) -> f64 {
    (z as f64).min(255.0 - z as f64)
}

/// Parses an exposure time: "1/30", "0.5", "2".
pub fn parse_time(s: &str) -> Option<f64> {
    let s = s.trim().trim_end_matches('s');
    let v = match s.split_once('/') {
        Some((a, b)) => a.trim().parse::<f64>().ok()? / b.trim().parse::<f64>().ok()?,
        None => s.parse::<f64>().ok()?,
    };
    (v > 0.0 && v.is_finite()).then_some(v)
}

/// The bracket's exposure times, in the photos' order, and where they came from: `times` (a
/// comma-separated list such as `1/30,1/15`), else `times.txt` beside the first photo (one per
/// line, `#` comments), else each photo's EXIF `ExposureTime`.
pub fn bracket_times(photos: &[PathBuf], times: Option<&str>) -> Result<(Vec<f64>, String)> {
    let first = photos
        .first()
        .ok_or_else(|| LlsError::setting("photos", "no photographs given".to_string()))?;
    let file = first.with_file_name("times.txt");
    let (list, source) = match times {
        Some(t) => (t.to_string(), "--times".to_string()),
        None if file.exists() => {
            let text = std::fs::read_to_string(&file).map_err(|e| LlsError::io(&file, e))?;
            let list: Vec<&str> = text
                .lines()
                .map(|l| l.split('#').next().unwrap_or("").trim())
                .filter(|l| !l.is_empty())
                .collect();
            (list.join(","), file.display().to_string())
        }
        None => {
            let t = photos
                .iter()
                .map(|p| crate::calibrate::exif::exposure_time_s(p))
                .collect::<Result<Vec<f64>>>()?;
            return Ok((t, "EXIF".into()));
        }
    };
    let t = list
        .split(',')
        .map(|s| {
            parse_time(s).ok_or_else(|| {
                LlsError::setting(
                    "times",
                    format!("{source}: {s:?} is not an exposure time in seconds (e.g. 1/30 or 0.5)"),
                )
            })
        })
        .collect::<Result<Vec<f64>>>()?;
    if t.len() != photos.len() {
        return Err(LlsError::setting(
            "times",
            format!("{source}: {} exposure times for {} photographs", t.len(), photos.len()),
        ));
    }
    Ok((t, source))
}

/// Recovers the response from two or more photographs of a static scene.
pub fn recover_response(images: &[BracketImage], s: &ResponseSettings) -> Result<RecoveredResponse> {
    check_bracket(images)?;
    let first = &images[0];
    let picks = sample_pixels(images, s);
    let n = picks.len();
    if n < 8 {
        return Err(LlsError::Calibration {
            file: first.file.clone(),
            problem: format!("only {n} usable sample pixels: the photographs are all black or all saturated"),
        });
    }
    let ln_t: Vec<f64> = images.iter().map(|im| im.time_s.ln()).collect();
    let (mut m, rhs, used) = normal_equations(images, &picks, &ln_t);
    m[(128, 128)] += 1.0;
    // Smoothness, scaled with the amount of data so λ means the same for any sample count.
    let lam = s.lambda * (used as f64 * images.len() as f64 / 256.0).sqrt();
    for z in 1..255usize {
        let w = lam * weight(z as u8);
        let idx = [z - 1, z, z + 1];
        let coef = [w, -2.0 * w, w];
        for a in 0..3 {
            for b in 0..3 {
                m[(idx[a], idx[b])] += coef[a] * coef[b];
            }
        }
    }
    let x = m
        .svd(true, true)
        .solve(&rhs, 1e-12)
        .map_err(|e| LlsError::Calibration {
            file: first.file.clone(),
            problem: format!("the response system could not be solved: {e}"),
        })?;
    let (mut samples, rms_ln) = samples_at(images, &picks, &ln_t, &x);
    let top = x[255];
    let g: Vec<f64> = (0..256).map(|z| x[z] - top).collect();
    for smp in &mut samples {
        smp.1 -= top;
    }
    let mut linear: Vec<f64> = g.iter().map(|v| v.exp()).collect();
    linear[0] = 0.0;
    for z in 1..256 {
        linear[z] = linear[z].max(linear[z - 1]);
    }
    Ok(RecoveredResponse {
        g,
        linear,
        samples,
        sample_pixels: used,
        rms_ln,
    })
}

/// Fails unless the bracket is two or more photographs of one size with positive exposure
/// times, at least two of them distinct.
fn check_bracket(images: &[BracketImage]) -> Result<()> {
    let first = images
        .first()
        .ok_or_else(|| LlsError::setting("bracket", "give at least two photographs"))?;
    if images.len() < 2 {
        return Err(LlsError::Calibration {
            file: first.file.clone(),
            problem: "a bracket needs at least two photographs of different exposure times".into(),
        });
    }
    for im in images {
        if (im.width, im.height) != (first.width, first.height) || im.rgb.len() != im.width * im.height * 3 {
            return Err(LlsError::Calibration {
                file: im.file.clone(),
                problem: format!(
                    "size {}×{} differs from {} ({}×{}): a bracket is one view",
                    im.width,
                    im.height,
                    first.file.display(),
                    first.width,
                    first.height
                ),
            });
        }
        if !(im.time_s > 0.0 && im.time_s.is_finite()) {
            return Err(LlsError::Calibration {
                file: im.file.clone(),
                problem: format!("exposure time {} s is not > 0", im.time_s),
            });
        }
    }
    let distinct = {
        let mut t: Vec<f64> = images.iter().map(|i| i.time_s).collect();
        t.sort_by(|a, b| a.partial_cmp(b).unwrap());
        t.dedup_by(|a, b| (*a / *b - 1.0).abs() < 1e-6);
        t.len()
    };
    if distinct < 2 {
        return Err(LlsError::Calibration {
            file: first.file.clone(),
            problem: "all photographs have the same exposure time".into(),
        });
    }
    Ok(())
}

/// Sample (pixel, channel) pairs spread in value: up to `per_bin` pixels per code bin of every
/// photograph and channel, sorted, without repeats.
fn sample_pixels(images: &[BracketImage], s: &ResponseSettings) -> Vec<(usize, usize)> {
    let npx = images[0].width * images[0].height;
    let mut rng = rand::rngs::StdRng::seed_from_u64(s.seed);
    let mut picks: Vec<(usize, usize)> = Vec::new();
    for im in images {
        for c in 0..3 {
            let mut bins: Vec<Vec<usize>> = vec![Vec::new(); s.bins];
            for p in 0..npx {
                let z = im.rgb[3 * p + c] as usize;
                if z > 0 && z < 255 {
                    bins[z * s.bins / 256].push(p);
                }
            }
            for b in bins.iter_mut().filter(|b| !b.is_empty()) {
                for _ in 0..s.per_bin.min(b.len()) {
                    let k = rng.random_range(0..b.len());
                    picks.push((b.swap_remove(k), c));
                }
            }
        }
    }
    picks.sort_unstable();
    picks.dedup();
    picks
}

/// Normal equations of the weighted data equations, with every ln E_i eliminated (each couples
/// only to its own P equations): a 256 × 256 system in g (Schur complement). Returns the matrix,
/// the right-hand side and how many samples took part.
fn normal_equations(
    images: &[BracketImage],
    picks: &[(usize, usize)],
    ln_t: &[f64],
) -> (DMatrix<f64>, DVector<f64>, usize) {
    let mut m = DMatrix::<f64>::zeros(256, 256);
    let mut rhs = DVector::<f64>::zeros(256);
    let mut used = 0usize;
    for &(px, c) in picks {
        let mut u = [0f64; 256];
        let mut touched: Vec<usize> = Vec::with_capacity(images.len());
        let (mut a_sum, mut al_sum) = (0.0, 0.0);
        for (j, im) in images.iter().enumerate() {
            let z = im.rgb[3 * px + c] as usize;
            let a = weight(z as u8).powi(2);
            if a == 0.0 {
                continue;
            }
            m[(z, z)] += a;
            rhs[z] += a * ln_t[j];
            if u[z] == 0.0 {
                touched.push(z);
            }
            u[z] += a;
            a_sum += a;
            al_sum += a * ln_t[j];
        }
        if a_sum == 0.0 {
            continue;
        }
        used += 1;
        for &z1 in &touched {
            rhs[z1] -= u[z1] * al_sum / a_sum;
            for &z2 in &touched {
                m[(z1, z2)] -= u[z1] * u[z2] / a_sum;
            }
        }
    }
    (m, rhs, used)
}

/// ln E_i at the solution `x` = g: the samples for the plot (code, ln E + ln t; at most 20 000)
/// and the weighted RMS of the data equations.
fn samples_at(
    images: &[BracketImage],
    picks: &[(usize, usize)],
    ln_t: &[f64],
    x: &DVector<f64>,
) -> (Vec<(u8, f64)>, f64) {
    let (mut s2, mut wsum) = (0.0, 0.0);
    let mut samples = Vec::new();
    for &(px, c) in picks {
        let zs: Vec<usize> = images.iter().map(|im| im.rgb[3 * px + c] as usize).collect();
        let (mut a_sum, mut num) = (0.0, 0.0);
        for (j, &z) in zs.iter().enumerate() {
            let a = weight(z as u8).powi(2);
            a_sum += a;
            num += a * (x[z] - ln_t[j]);
        }
        if a_sum == 0.0 {
            continue;
        }
        let ln_e = num / a_sum;
        for (j, &z) in zs.iter().enumerate() {
            let w = weight(z as u8);
            if w > 0.0 {
                s2 += (w * (x[z] - ln_e - ln_t[j])).powi(2);
                wsum += w * w;
                if samples.len() < 20_000 {
                    samples.push((z as u8, ln_e + ln_t[j]));
                }
            }
        }
    }
    (samples, (s2 / wsum.max(1e-300)).sqrt())
}

impl RecoveredResponse {
    /// The curve file `Response::Table` reads: one linear value per line for codes 0..255 evenly
    /// spaced over [0, 1], after a comment header.
    pub fn curve_file_text(&self, note: &str) -> String {
        let mut s = format!(
            "# lls camera response (Debevec & Malik 1997): linear value for codes 0..{} evenly spaced over [0, 1]\n# {note}\n",
            self.linear.len() - 1
        );
        for v in &self.linear {
            s.push_str(&format!("{v:.9e}\n"));
        }
        s
    }
}

/// Reads the photographs of a bracket (8-bit; any format the `image` crate reads).
pub fn read_bracket(paths: &[PathBuf], times_s: &[f64]) -> Result<Vec<BracketImage>> {
    if paths.len() != times_s.len() {
        return Err(LlsError::setting(
            "times",
            format!("{} photographs but {} exposure times", paths.len(), times_s.len()),
        ));
    }
    paths
        .iter()
        .zip(times_s)
        .map(|(p, &t)| {
            let err = |problem: String| LlsError::Image {
                file: p.clone(),
                problem,
            };
            let img = image::ImageReader::open(p)
                .map_err(|e| err(format!("cannot open: {e}")))?
                .with_guessed_format()
                .map_err(|e| err(format!("cannot read: {e}")))?
                .decode()
                .map_err(|e| err(format!("cannot decode: {e}")))?;
            if !matches!(
                img,
                image::DynamicImage::ImageLuma8(_)
                    | image::DynamicImage::ImageLumaA8(_)
                    | image::DynamicImage::ImageRgb8(_)
                    | image::DynamicImage::ImageRgba8(_)
            ) {
                return Err(err(
                    "expected an 8-bit photograph (response recovery is for 8-bit JPEG/PNG frames)".into(),
                ));
            }
            let rgb = img.into_rgb8();
            Ok(BracketImage {
                file: p.clone(),
                time_s: t,
                width: rgb.width() as usize,
                height: rgb.height() as usize,
                rgb: rgb.into_raw(),
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn calib_times_parse() {
        assert_eq!(parse_time("1/4"), Some(0.25));
        assert_eq!(parse_time("2"), Some(2.0));
        assert_eq!(parse_time("0.5s"), Some(0.5));
        assert_eq!(parse_time("0"), None);
        assert_eq!(parse_time("x"), None);
    }
}
