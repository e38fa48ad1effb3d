//! Decoding and encoding frame images (§4.1: the photographs of each pass).
//!
//! Frames may be 8/16-bit PNG, 8/16-bit or float TIFF, JPEG, or OpenEXR (decoded by
//! [`super::raw`]: JPEG through `zune-jpeg`, the rest through the `image` crate).
//! [`read_linear`] gives whole frames as linear RGB f32, through the
//! capture's [`Response`]; integer images go through a lookup table. Float images (EXR, float
//! TIFF) are taken as already linear unless the response says otherwise.

use super::Response;
use crate::{LlsError, Result};
use std::path::Path;

/// A decoded frame: linear RGB, row-major, interleaved.
#[derive(Clone, Debug)]
pub struct LinearFrame {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Linear RGB, `3 * (j * width + i)` for pixel (i, j).
    pub rgb: Vec<f32>,
}

impl LinearFrame {
    /// A black frame of the given size.
    pub fn new(width: usize, height: usize) -> Self {
        Self {
            width,
            height,
            rgb: vec![0.0; width * height * 3],
        }
    }
    /// Linear RGB of pixel (i, j): column i < `width`, row j < `height`.
    #[inline]
    pub fn pixel(&self, i: usize, j: usize) -> [f32; 3] {
        let k = 3 * (j * self.width + i);
        [self.rgb[k], self.rgb[k + 1], self.rgb[k + 2]]
    }
}

/// Reads an image as linear RGB. Errors carry the path; callers add the frame/pass context.
/// (The same decoding as the fit's [`super::raw::read_raw`], linearised whole.)
pub fn read_linear(path: &Path, response: &Response) -> Result<LinearFrame> {
    let raw = super::raw::read_raw(path, response, super::raw::RawFrame::default(), usize::MAX)?;
    let lin = super::raw::Linearizer::new(response);
    let (w, h) = (raw.width, raw.height);
    let mut rgb = vec![0f32; w * h * 3];
    let (mut r, mut g, mut b) = (vec![0f32; w], vec![0f32; w], vec![0f32; w]);
    for j in 0..h {
        raw.linear_row(&lin, j, 0, &mut r, &mut g, &mut b);
        for i in 0..w {
            rgb[3 * (j * w + i)..3 * (j * w + i) + 3].copy_from_slice(&[r[i], g[i], b[i]]);
        }
    }
    Ok(LinearFrame {
        width: w,
        height: h,
        rgb,
    })
}

/// How the simulator (or any writer) encodes frames.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FrameFormat {
    /// 8-bit PNG.
    Png8,
    /// 16-bit PNG.
    Png16,
    /// 16-bit TIFF.
    Tiff16,
    /// JPEG (8-bit, quality 95).
    Jpeg,
    /// JPEG (8-bit, quality 95, 4:2:0) with a restart marker at every row of blocks, which a
    /// band of the fit reads by its rows (`capture::jpeg_restart`).
    JpegRestart,
    /// 32-bit float OpenEXR (linear).
    Exr,
}

impl FrameFormat {
    /// The file extension this format writes (`png`, `tif`, `jpg`, `exr`).
    pub fn extension(self) -> &'static str {
        match self {
            FrameFormat::Png8 | FrameFormat::Png16 => "png",
            FrameFormat::Tiff16 => "tif",
            FrameFormat::Jpeg | FrameFormat::JpegRestart => "jpg",
            FrameFormat::Exr => "exr",
        }
    }
    /// The format a name stands for (`png8`/`png`, `png16`, `tiff16`/`tiff`/`tif`, `jpeg`/`jpg`,
    /// `jpeg-restart`, `exr`); None for any other name.
    pub fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "png8" | "png" => FrameFormat::Png8,
            "png16" => FrameFormat::Png16,
            "tiff16" | "tiff" | "tif" => FrameFormat::Tiff16,
            "jpeg" | "jpg" => FrameFormat::Jpeg,
            "jpeg-restart" => FrameFormat::JpegRestart,
            "exr" => FrameFormat::Exr,
            _ => return None,
        })
    }
}

/// Encodes already-encoded values in [0, 1] (or linear values for EXR) and writes the file
/// atomically. `values` is interleaved RGB, row-major.
pub fn write_encoded(path: &Path, width: usize, height: usize, values: &[f32], format: FrameFormat) -> Result<()> {
    use image::{ImageBuffer, Rgb};
    let err = |e: image::ImageError| LlsError::Image {
        file: path.to_path_buf(),
        problem: format!("cannot encode: {e}"),
    };
    let tmp = crate::atomic::temp_sibling(path);
    let (w, h) = (width as u32, height as u32);
    // Round half up (as `round` for these non-negative values, without a libm call).
    let q8 = |v: f32| (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8;
    let q16 = |v: f32| (v.clamp(0.0, 1.0) * 65535.0 + 0.5) as u16;
    match format {
        FrameFormat::Png8 => {
            let buf: ImageBuffer<Rgb<u8>, _> =
                ImageBuffer::from_raw(w, h, values.iter().map(|&v| q8(v)).collect::<Vec<_>>()).unwrap();
            buf.save_with_format(&tmp, image::ImageFormat::Png).map_err(err)?;
        }
        FrameFormat::Png16 => {
            let buf: ImageBuffer<Rgb<u16>, _> =
                ImageBuffer::from_raw(w, h, values.iter().map(|&v| q16(v)).collect::<Vec<_>>()).unwrap();
            buf.save_with_format(&tmp, image::ImageFormat::Png).map_err(err)?;
        }
        FrameFormat::Tiff16 => {
            let data: Vec<u16> = values.iter().map(|&v| q16(v)).collect();
            write_tiff16(&tmp, w, h, &data).map_err(|e| LlsError::Image {
                file: path.to_path_buf(),
                problem: format!("cannot encode: {e}"),
            })?;
        }
        FrameFormat::Jpeg => {
            let buf: ImageBuffer<Rgb<u8>, _> =
                ImageBuffer::from_raw(w, h, values.iter().map(|&v| q8(v)).collect::<Vec<_>>()).unwrap();
            let file = std::fs::File::create(&tmp).map_err(|e| LlsError::io(&tmp, e))?;
            let mut enc = image::codecs::jpeg::JpegEncoder::new_with_quality(std::io::BufWriter::new(file), 95);
            enc.encode_image(&buf).map_err(err)?;
        }
        FrameFormat::JpegRestart => {
            let rgb: Vec<u8> = values.iter().map(|&v| q8(v)).collect();
            let bytes = encode_jpeg_with_restarts(&rgb, width, height).map_err(|problem| LlsError::Image {
                file: path.to_path_buf(),
                problem: format!("cannot encode: {problem}"),
            })?;
            std::fs::write(&tmp, bytes).map_err(|e| LlsError::io(&tmp, e))?;
        }
        FrameFormat::Exr => write_exr(&tmp, width, height, values).map_err(|e| LlsError::Image {
            file: path.to_path_buf(),
            problem: format!("cannot encode: {e}"),
        })?,
    }
    std::fs::rename(&tmp, path).map_err(|e| LlsError::io(path, e))
}

/// Encodes interleaved 8-bit RGB (`w`×`h`) as a baseline JPEG with a restart interval of one
/// row of blocks (16 rows at 4:2:0), quality 95, written with `jpeg-encoder` (the `image`
/// crate's encoder writes no restart markers).
pub fn encode_jpeg_with_restarts(rgb: &[u8], w: usize, h: usize) -> std::result::Result<Vec<u8>, String> {
    use jpeg_encoder::{ColorType, Encoder, SamplingFactor};
    let (Ok(w16), Ok(h16)) = (u16::try_from(w), u16::try_from(h)) else {
        return Err(format!("{w}×{h} is beyond JPEG's 65535 pixels a side"));
    };
    let mut out = Vec::new();
    let mut e = Encoder::new(&mut out, 95);
    e.set_sampling_factor(SamplingFactor::F_2_2);
    e.set_restart_interval(w16.div_ceil(16));
    e.encode(rgb, w16, h16, ColorType::Rgb).map_err(|e| e.to_string())?;
    Ok(out)
}

/// Writes linear RGB as an OpenEXR file of f32 R, G and B in RLE-compressed scanline blocks of
/// one row (the `image` crate writes 64×64 tiles), so that a band of rows reads only its rows
/// (`capture::exr_rows`).
fn write_exr(path: &Path, w: usize, h: usize, values: &[f32]) -> std::result::Result<(), String> {
    use exr::prelude::*;
    let encoding = Encoding {
        compression: Compression::RLE,
        blocks: Blocks::ScanLines,
        line_order: LineOrder::Increasing,
    };
    let px = |p: Vec2<usize>| {
        let k = 3 * (p.y() * w + p.x());
        (values[k], values[k + 1], values[k + 2])
    };
    let image = Image::from_encoded_channels((w, h), encoding, SpecificChannels::rgb(px));
    // Frames are written in parallel already: one thread each (the `exr` crate's parallel
    // writer builds a thread pool for every file).
    image.write().non_parallel().to_file(path).map_err(|e| e.to_string())
}

/// Writes 16-bit RGB as an uncompressed TIFF in strips of ≈ 8 KB (libtiff's default strip
/// size; the `image` crate writes strips of 1 MB), so that a band of rows reads only its strips
/// (`capture::tiff_rows`).
fn write_tiff16(path: &Path, w: u32, h: u32, data: &[u16]) -> std::result::Result<(), String> {
    use tiff::encoder::{colortype::RGB16, TiffEncoder};
    let file = std::fs::File::create(path).map_err(|e| e.to_string())?;
    let mut enc = TiffEncoder::new(std::io::BufWriter::new(file)).map_err(|e| e.to_string())?;
    let mut image = enc.new_image::<RGB16>(w, h).map_err(|e| e.to_string())?;
    let rows = (8192 / (6 * w.max(1))).max(1);
    image.rows_per_strip(rows).map_err(|e| e.to_string())?;
    image.write_data(data).map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roundtrip_all_formats() {
        let dir = tempfile::tempdir().unwrap();
        let (w, h) = (7, 5);
        let lin: Vec<f32> = (0..w * h * 3)
            .map(|k| (k as f32 / (w * h * 3) as f32) * 0.9 + 0.05)
            .collect();
        for (fmt, resp, tol) in [
            (FrameFormat::Png8, Response::Srgb, 0.01),
            (FrameFormat::Png16, Response::Linear, 1e-4),
            (FrameFormat::Tiff16, Response::Srgb, 1e-4),
            (FrameFormat::Jpeg, Response::Srgb, 0.08),
            (FrameFormat::JpegRestart, Response::Srgb, 0.08),
            (FrameFormat::Exr, Response::Linear, 1e-6),
        ] {
            let enc: Vec<f32> = lin.iter().map(|&l| resp.to_encoded(l as f64) as f32).collect();
            let p = dir.path().join(format!("f.{}", fmt.extension()));
            write_encoded(&p, w, h, &enc, fmt).unwrap();
            let restarts = super::super::jpeg_restart::has_row_restarts(&std::fs::read(&p).unwrap());
            assert_eq!(restarts, fmt == FrameFormat::JpegRestart, "{fmt:?}");
            let back = read_linear(&p, &resp).unwrap();
            assert_eq!((back.width, back.height), (w, h));
            let max_err = lin
                .iter()
                .zip(&back.rgb)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0f32, f32::max);
            assert!(max_err < tol, "{fmt:?}: max error {max_err}");
        }
    }

    #[test]
    fn missing_and_garbage_files_are_errors() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("nope.png");
        let e = read_linear(&p, &Response::Linear).unwrap_err().to_string();
        assert!(e.contains("nope.png") && e.contains("not found"), "{e}");
        let g = dir.path().join("garbage.png");
        std::fs::write(&g, b"not a png at all").unwrap();
        let e = read_linear(&g, &Response::Linear).unwrap_err().to_string();
        assert!(e.contains("garbage.png"), "{e}");
    }
}
