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
    pub file: PathBuf,
    pub time_s: f64,
    pub width: usize,
    pub height: usize,
    pub rgb: Vec<u8>,
}

/// Settings of the solve.
#[derive(Clone, Debug)]
pub struct ResponseSettings {
    /// Code bins per photograph and channel; one sample pixel per bin.
    pub bins: usize,
    /// Smoothness weight λ.
    pub lambda: f64,
    pub seed: u64,
}

impl Default for ResponseSettings {
    fn default() -> Self {
        Self {
            bins: 16,
            lambda: 20.0,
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

/// Recovers the response from two or more photographs of a static scene.
pub fn recover_response(images: &[BracketImage], s: &ResponseSettings) -> Result<RecoveredResponse> {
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
    // Sample (pixel, channel) pairs spread in value.
    let npx = first.width * first.height;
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
            for b in bins.iter().filter(|b| !b.is_empty()) {
                picks.push((b[rng.random_range(0..b.len())], c));
            }
        }
    }
    picks.sort_unstable();
    picks.dedup();
    let n = picks.len();
    if n < 8 {
        return Err(LlsError::Calibration {
            file: first.file.clone(),
            problem: format!("only {n} usable sample pixels: the photographs are all black or all saturated"),
        });
    }
    let p_count = images.len();
    let rows = n * p_count + 254 + 1;
    let cols = 256 + n;
    let mut a = DMatrix::<f64>::zeros(rows, cols);
    let mut b = DVector::<f64>::zeros(rows);
    let mut r = 0;
    for (i, &(px, c)) in picks.iter().enumerate() {
        for im in images {
            let z = im.rgb[3 * px + c];
            let w = weight(z);
            a[(r, z as usize)] = w;
            a[(r, 256 + i)] = -w;
            b[r] = w * im.time_s.ln();
            r += 1;
        }
    }
    a[(r, 128)] = 1.0;
    r += 1;
    for z in 1..255usize {
        let w = s.lambda * weight(z as u8);
        a[(r, z - 1)] = w;
        a[(r, z)] = -2.0 * w;
        a[(r, z + 1)] = w;
        r += 1;
    }
    let svd = a.clone().svd(true, true);
    let x = svd.solve(&b, 1e-12).map_err(|e| LlsError::Calibration {
        file: first.file.clone(),
        problem: format!("the response system could not be solved: {e}"),
    })?;
    // Weighted RMS of the data equations.
    let resid = &a * &x - &b;
    let (mut s2, mut wsum) = (0.0, 0.0);
    let mut samples = Vec::new();
    let mut k = 0;
    for (i, &(px, c)) in picks.iter().enumerate() {
        for im in images {
            let z = im.rgb[3 * px + c];
            let w = weight(z);
            if w > 0.0 {
                s2 += resid[k] * resid[k];
                wsum += w * w;
                samples.push((z, x[256 + i] + im.time_s.ln()));
            }
            k += 1;
        }
    }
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
        sample_pixels: n,
        rms_ln: (s2 / wsum.max(1e-300)).sqrt(),
    })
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
