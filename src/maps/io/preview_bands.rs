//! The previews of a maps folder written band by band (issue 25 §1): PNG rows streamed into
//! the file as they come ([`PngBands`]), and the 99th-percentile scales of `rho_d.png`,
//! `rho_s.png` and `residual.png` found in two steps without the whole map ([`P99`]).
//!
//! The scale is [`super::percentile_scale`]'s, bit for bit: `metrics::percentile_f32_where`'s
//! radix select, whose first step (the counts of the values' top 16 bits) is summed band by
//! band, and whose second (the low 16 bits within the one or two buckets that hold the ranks)
//! reads the map's EXR back row by row once every band is written. The cost: that EXR read
//! twice more (the select, then the PNG's rows) and 1 bit a pixel of validity held.

use crate::metrics::{from_order_key, order_key};
use crate::{LlsError, Result};
use std::path::{Path, PathBuf};

const BUCKETS: usize = 1 << 16;

/// The first step of a 99th percentile over valid pixels (over all where none is valid).
pub struct P99 {
    per_pixel: usize,
    valid: Vec<u64>,
    all: Vec<u64>,
}

/// The second step: the low 16 bits within the buckets of the two ranks interpolated.
pub struct Select {
    use_valid: bool,
    per_pixel: usize,
    lo: (usize, u64),
    hi: (usize, u64),
    frac: f64,
    same: bool,
    low: Vec<u64>,
}

/// The bucket of the `r`-th value (from 0) of `counts`, and its rank within the bucket.
fn find(counts: &[u64], mut r: u64) -> (usize, u64) {
    for (b, &c) in counts.iter().enumerate() {
        if r < c {
            return (b, r);
        }
        r -= c;
    }
    unreachable!("rank below the total count")
}

impl P99 {
    /// No values yet; `per_pixel` values a pixel (3: RGB).
    pub fn new(per_pixel: usize) -> Self {
        P99 {
            per_pixel,
            valid: vec![0; BUCKETS],
            all: vec![0; BUCKETS],
        }
    }

    /// Counts a band's finite `values` (`valid`: its pixels' validity).
    pub fn add(&mut self, values: &[f32], valid: &[bool]) {
        for (k, &v) in values.iter().enumerate() {
            if v.is_finite() {
                let b = (order_key(v) >> 16) as usize;
                self.all[b] += 1;
                if valid[k / self.per_pixel] {
                    self.valid[b] += 1;
                }
            }
        }
    }

    /// The second step, or the scale itself (1) where no value is finite.
    pub fn select(&self) -> std::result::Result<Select, f32> {
        let use_valid = self.valid.iter().any(|&c| c > 0);
        let high = if use_valid { &self.valid } else { &self.all };
        let n = high.iter().sum::<u64>() as usize;
        if n == 0 {
            return Err(1.0);
        }
        let rank = 99.0f64.clamp(0.0, 100.0) / 100.0 * (n - 1) as f64;
        let lo = (rank as usize).min(n - 1);
        let frac = rank - lo as f64;
        let hi = if frac == 0.0 || lo + 1 == n { lo } else { lo + 1 };
        Ok(Select {
            use_valid,
            per_pixel: self.per_pixel,
            lo: find(high, lo as u64),
            hi: find(high, hi as u64),
            frac,
            same: hi == lo,
            low: vec![0; 2 * BUCKETS],
        })
    }
}

impl Select {
    /// Counts a row's values (`valid`: its pixels' validity).
    pub fn add(&mut self, values: &[f32], valid: &[bool]) {
        for (k, &v) in values.iter().enumerate() {
            if v.is_finite() && (!self.use_valid || valid[k / self.per_pixel]) {
                let key = order_key(v);
                let (b, l) = ((key >> 16) as usize, (key & 0xffff) as usize);
                if b == self.lo.0 {
                    self.low[l] += 1;
                } else if b == self.hi.0 {
                    self.low[BUCKETS + l] += 1;
                }
            }
        }
    }

    /// The preview scale: 1 / the percentile, 1 where that is not positive.
    pub fn scale(&self) -> f32 {
        let at = |(b, r): (usize, u64)| {
            let half = if b == self.lo.0 {
                &self.low[..BUCKETS]
            } else {
                &self.low[BUCKETS..]
            };
            from_order_key(((b as u32) << 16) | find(half, r).0 as u32) as f64
        };
        let v_lo = at(self.lo);
        let p99 = if self.same {
            v_lo
        } else {
            v_lo + self.frac * (at(self.hi) - v_lo)
        };
        (if p99.is_finite() && p99 > 0.0 { 1.0 / p99 } else { 1.0 }) as f32
    }
}

/// An 8-bit RGB PNG written a band of rows at a time, with the whole-image previews' encoder
/// settings (`image_io::png`: fast deflate, adaptive filter). A temporary sibling until
/// [`PngBands::finish`]; dropped unfinished, it is removed.
pub struct PngBands {
    path: PathBuf,
    tmp: PathBuf,
    out: Option<png::StreamWriter<'static, std::io::BufWriter<std::fs::File>>>,
}

impl PngBands {
    /// Starts the PNG `path` of `width` × `height` RGB pixels.
    pub fn create(path: &Path, width: usize, height: usize) -> Result<Self> {
        Self::create_channels(path, width, height, 3)
    }

    /// Starts the PNG `path` of `width` × `height` pixels of `channels` 8-bit channels (1: grey,
    /// otherwise RGB), its rows appended by [`PngBands::write_bytes`].
    pub fn create_channels(path: &Path, width: usize, height: usize, channels: usize) -> Result<Self> {
        let fail = |e: png::EncodingError| LlsError::Image {
            file: path.to_path_buf(),
            problem: format!("cannot encode PNG: {e}"),
        };
        let (w, h) = match (u32::try_from(width), u32::try_from(height)) {
            (Ok(w), Ok(h)) => (w, h),
            _ => {
                return Err(LlsError::Image {
                    file: path.to_path_buf(),
                    problem: "image too large".into(),
                })
            }
        };
        let tmp = crate::atomic::temp_sibling(path);
        let file = std::fs::File::create(&tmp).map_err(|e| LlsError::io(path, e))?;
        let mut enc = png::Encoder::new(std::io::BufWriter::with_capacity(1 << 20, file), w, h);
        enc.set_color(match channels {
            1 => png::ColorType::Grayscale,
            _ => png::ColorType::Rgb,
        });
        enc.set_depth(png::BitDepth::Eight);
        enc.set_compression(png::Compression::Fast);
        enc.set_filter(png::Filter::Adaptive);
        let made = enc.write_header().and_then(|w| w.into_stream_writer());
        match made {
            Ok(out) => Ok(PngBands {
                path: path.to_path_buf(),
                tmp,
                out: Some(out),
            }),
            Err(e) => {
                let _ = std::fs::remove_file(&tmp);
                Err(fail(e))
            }
        }
    }

    /// Appends whole rows of RGB code values.
    pub fn write_rows(&mut self, rgb: &[[u8; 3]]) -> Result<()> {
        self.write_bytes(rgb.as_flattened())
    }

    /// Appends whole rows of code values, channel by channel.
    pub fn write_bytes(&mut self, bytes: &[u8]) -> Result<()> {
        use std::io::Write;
        let out = self.out.as_mut().expect("open until finished");
        out.write_all(bytes).map_err(|e| LlsError::io(&self.path, e))
    }

    /// Ends the PNG (fails unless every row was written) and renames it into place.
    pub fn finish(mut self) -> Result<()> {
        let out = self.out.take().expect("open until finished");
        let done = out.finish().map_err(|e| LlsError::Image {
            file: self.path.clone(),
            problem: format!("cannot encode PNG: {e}"),
        });
        if let Err(e) = done {
            let _ = std::fs::remove_file(&self.tmp);
            return Err(e);
        }
        std::fs::rename(&self.tmp, &self.path).map_err(|e| LlsError::io(&self.path, e))
    }
}

impl Drop for PngBands {
    fn drop(&mut self) {
        if self.out.take().is_some() {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}
