//! Frames as decoded, before linearisation (§4.2: the photographs of a pass, read once each).
//!
//! The fit reads every frame of a pass once, in order. A frame stays in its encoded sample type
//! (8-bit, 16-bit or float RGB) and is linearised one row at a time through a lookup table as the
//! accumulator consumes it: an 8-bit 3072×2048 frame is 19 MB instead of 75 MB of f32, and the
//! f32 row lives in cache. JPEG goes straight through `zune-jpeg` into a buffer that is reused
//! from frame to frame (fresh buffers of this size cost page faults); other formats go through
//! the `image` crate. A baseline JPEG read for its top rows only is decoded that far and no
//! further ([`super::jpeg_rows`]): the rest of the frame no window needs. A band of rows is read
//! from a TIFF's strips, a JPEG's restart intervals and an OpenEXR file's blocks alone
//! ([`read_raw_rows`]).

use super::Response;
use crate::{LlsError, Result};
use std::path::Path;

/// Interleaved RGB samples as stored in the file.
#[derive(Clone, Debug)]
pub enum Samples {
    /// 8-bit encoded samples.
    U8(Vec<u8>),
    /// 16-bit encoded samples.
    U16(Vec<u16>),
    /// Already linear (float images, through the response when it is not linear).
    F32(Vec<f32>),
}

/// A decoded frame in its file's sample type.
#[derive(Clone, Debug)]
pub struct RawFrame {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels (of the whole frame, decoded or not).
    pub height: usize,
    /// One past the last row decoded: `height`, or fewer where the frame was read for its top
    /// rows (or a band).
    pub rows: usize,
    /// The first row decoded (0, or more where the frame was read for a band of rows: a TIFF's
    /// strips, a JPEG's restart intervals); `samples` start with this row.
    pub row0: usize,
    /// The decoded rows' samples, interleaved RGB, row-major.
    pub samples: Samples,
    /// The file's bytes (kept so that the next read reuses the allocation).
    pub file_bytes: Vec<u8>,
}

/// The response as lookup tables for 8- and 16-bit samples, and the linear level at or above
/// which a sample counts as clipped.
#[derive(Clone, Debug)]
pub struct Linearizer {
    lut8: Vec<f32>,
    lut16: Vec<f32>,
    /// The clip level of the linear samples (+∞ unless [`Linearizer::clipping_at`] sets one).
    pub clip_linear: f32,
}

impl Linearizer {
    /// The lookup tables of `response` for 8- and 16-bit codes, with no clip level.
    pub fn new(response: &Response) -> Self {
        Self {
            lut8: response.lut(8),
            lut16: response.lut(16),
            clip_linear: f32::INFINITY,
        }
    }

    /// The same tables, with samples at or above `clip_linear` counting as clipped
    /// (the capture's [`super::Capture::clip_level`]).
    pub fn clipping_at(self, clip_linear: f64) -> Self {
        Self {
            clip_linear: clip_linear as f32,
            ..self
        }
    }
}

impl Default for RawFrame {
    fn default() -> Self {
        Self {
            width: 0,
            height: 0,
            rows: 0,
            row0: 0,
            samples: Samples::U8(Vec::new()),
            file_bytes: Vec::new(),
        }
    }
}

impl RawFrame {
    /// Linear RGB of pixels `x0..x0 + r.len()` of row `j` (one of the rows decoded), as three
    /// planes.
    pub fn linear_row(&self, lin: &Linearizer, j: usize, x0: usize, r: &mut [f32], g: &mut [f32], b: &mut [f32]) {
        debug_assert!(
            j < self.rows && j >= self.row0,
            "row {j} of {}..{} decoded",
            self.row0,
            self.rows
        );
        let n = r.len();
        let (g, b) = (&mut g[..n], &mut b[..n]);
        let s = 3 * ((j - self.row0) * self.width + x0);
        match &self.samples {
            Samples::U8(v) => planes_through(&v[s..s + 3 * n], &lin.lut8[..256], r, g, b),
            Samples::U16(v) => planes_through(&v[s..s + 3 * n], &lin.lut16[..65536], r, g, b),
            Samples::F32(v) => {
                let v = &v[s..s + 3 * n];
                for i in 0..n {
                    r[i] = v[3 * i];
                    g[i] = v[3 * i + 1];
                    b[i] = v[3 * i + 2];
                }
            }
        }
    }

    /// Linear RGB of one pixel (of the rows decoded).
    pub fn linear_pixel(&self, lin: &Linearizer, i: usize, j: usize) -> [f32; 3] {
        debug_assert!(
            j < self.rows && j >= self.row0,
            "row {j} of {}..{} decoded",
            self.row0,
            self.rows
        );
        let s = 3 * ((j - self.row0) * self.width + i);
        match &self.samples {
            Samples::U8(v) => [0, 1, 2].map(|c| lin.lut8[v[s + c] as usize]),
            Samples::U16(v) => [0, 1, 2].map(|c| lin.lut16[v[s + c] as usize]),
            Samples::F32(v) => [v[s], v[s + 1], v[s + 2]],
        }
    }
}

/// Interleaved integer samples → three planes through the lookup table `lut`.
#[inline]
fn planes_through<T: Copy + Into<usize>>(v: &[T], lut: &[f32], r: &mut [f32], g: &mut [f32], b: &mut [f32]) {
    for i in 0..r.len() {
        r[i] = lut[v[3 * i].into()];
        g[i] = lut[v[3 * i + 1].into()];
        b[i] = lut[v[3 * i + 2].into()];
    }
}

/// Reads `path`, reusing `reuse`'s buffer when it is a JPEG of the same size. Float images are
/// linearised through `response` here (integer ones later, through a [`Linearizer`]). Only the
/// top `rows` rows are asked for (`usize::MAX`: all): a baseline JPEG is decoded that far (a
/// few rows more, to a whole row of its blocks), other files whole; [`RawFrame::rows`] says how
/// far.
pub fn read_raw(path: &Path, response: &Response, reuse: RawFrame, rows: usize) -> Result<RawFrame> {
    read_raw_rows(path, response, reuse, 0..rows)
}

/// [`read_raw`] of the rows `rows` (at least; `0..usize::MAX`: all): a TIFF in strips reads
/// only the strips holding them (`tiff_rows`), a baseline JPEG with restart markers only its
/// restart intervals from the band's row of blocks (`jpeg_restart`), any other JPEG from its
/// top down to the band ([`super::jpeg_rows`]), a PNG from its top down to the band
/// ([`super::png_rows`]), an OpenEXR file only its blocks holding them ([`super::exr_rows`]),
/// other files whole. [`RawFrame::row0`] and
/// [`RawFrame::rows`] say which rows it holds.
pub fn read_raw_rows(
    path: &Path,
    response: &Response,
    mut reuse: RawFrame,
    want: std::ops::Range<usize>,
) -> Result<RawFrame> {
    let img_err = |problem: String| LlsError::Image {
        file: path.to_path_buf(),
        problem,
    };
    // Not missing, a directory or a FIFO (opening one would block).
    super::frame_check::regular_file(path).map_err(img_err)?;
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    if super::camera_raw::is_raw_path(path) {
        let raw = super::camera_raw::read_raw_rgb16(path).map_err(img_err)?;
        return Ok(RawFrame {
            width: raw.width,
            height: raw.height,
            rows: raw.height,
            row0: 0,
            samples: Samples::U16(raw.rgb),
            file_bytes: Vec::new(),
        });
    }
    if ext == "jpg" || ext == "jpeg" {
        return read_jpeg(path, reuse, want).map_err(img_err);
    }
    if let Some(frame) = read_some_rows(&ext, path, response, &want, &mut reuse) {
        return frame.map_err(img_err);
    }
    if ext == "tif" || ext == "tiff" {
        if let Some(band) = super::tiff_rows::read_band(path, want.clone(), reuse.samples) {
            return Ok(RawFrame {
                width: band.size.0,
                height: band.size.1,
                rows: band.rows.end,
                row0: band.rows.start,
                samples: band.samples,
                file_bytes: Vec::new(),
            });
        }
    }
    let reader = image::ImageReader::open(path)
        .map_err(|e| img_err(format!("cannot open: {e}")))?
        .with_guessed_format()
        .map_err(|e| img_err(format!("cannot read: {e}")))?;
    let img = reader.decode().map_err(|e| img_err(format!("cannot decode: {e}")))?;
    let (width, height) = (img.width() as usize, img.height() as usize);
    use image::DynamicImage as D;
    let samples = match img {
        D::ImageLuma8(_) | D::ImageLumaA8(_) | D::ImageRgb8(_) | D::ImageRgba8(_) => {
            Samples::U8(img.into_rgb8().into_raw())
        }
        D::ImageLuma16(_) | D::ImageLumaA16(_) | D::ImageRgb16(_) | D::ImageRgba16(_) => {
            Samples::U16(img.into_rgb16().into_raw())
        }
        other => Samples::F32(through_response(other.into_rgb32f().into_raw(), response)),
    };
    if let Samples::F32(v) = &samples {
        finite(v, width, 0).map_err(img_err)?;
    }
    Ok(RawFrame {
        width,
        height,
        rows: height,
        row0: 0,
        samples,
        file_bytes: Vec::new(),
    })
}

/// Float samples as stored → linear, through `response` where it is not linear (the whole
/// decode's and a band's alike).
fn through_response(raw: Vec<f32>, response: &Response) -> Vec<f32> {
    match response {
        Response::Linear => raw,
        r => raw.into_iter().map(|v| r.to_linear(v as f64) as f32).collect(),
    }
}

/// The rows `want` of a PNG from its top ([`super::png_rows`]) or of an OpenEXR file by its
/// blocks ([`super::exr_rows`]); None where the file is read whole instead (other formats, an
/// interlaced PNG, an OpenEXR layout `exr_rows` does not read).
fn read_some_rows(
    ext: &str,
    path: &Path,
    response: &Response,
    want: &std::ops::Range<usize>,
    reuse: &mut RawFrame,
) -> Option<std::result::Result<RawFrame, String>> {
    let mut take = || std::mem::replace(&mut reuse.samples, Samples::U8(Vec::new()));
    let frame = |(width, height): (usize, usize), rows: std::ops::Range<usize>, samples| RawFrame {
        width,
        height,
        rows: rows.end,
        row0: rows.start,
        samples,
        file_bytes: Vec::new(),
    };
    match ext {
        "png" => {
            let top = super::png_rows::read_top(path, want.end, take())?;
            Some(Ok(frame(top.size, 0..top.rows, top.samples)))
        }
        "exr" => {
            let reuse = match take() {
                Samples::F32(v) => v,
                _ => Vec::new(),
            };
            let band = match super::exr_rows::read_band(path, want.clone(), reuse) {
                Ok(band) => band?,
                Err(e) => return Some(Err(e)),
            };
            let v = through_response(band.samples, response);
            Some(finite(&v, band.size.0, band.rows.start).map(|()| frame(band.size, band.rows, Samples::F32(v))))
        }
        _ => None,
    }
}

/// Fails on a NaN or an infinity in float samples `v` of a frame `width` pixels wide whose
/// first row is `row0`, naming the pixel.
fn finite(v: &[f32], width: usize, row0: usize) -> std::result::Result<(), String> {
    // Float frames are used as they are: a NaN or an infinity would spread through every
    // sum it enters (one pass over the samples, beside the decoding's own cost).
    if let Some(k) = v.iter().position(|x| !x.is_finite()) {
        let p = k / 3;
        return Err(format!(
            "sample {} of pixel ({}, {}) is {}: a frame holds finite values",
            ["R", "G", "B"][k % 3],
            p % width.max(1),
            row0 + p / width.max(1),
            v[k]
        ));
    }
    Ok(())
}

/// A JPEG's rows `want`: a band by its restart intervals where it has them and the band does not
/// start at the top ([`super::jpeg_restart`]), else from the top ([`super::jpeg_rows`]).
fn read_jpeg(path: &Path, reuse: RawFrame, want: std::ops::Range<usize>) -> std::result::Result<RawFrame, String> {
    use std::io::Read;
    let rows = want.end;
    let mut reuse = reuse;
    let mut data = std::mem::take(&mut reuse.file_bytes);
    data.clear();
    std::fs::File::open(path)
        .and_then(|mut f| f.read_to_end(&mut data))
        .map_err(|e| format!("cannot read: {e}"))?;
    if want.start > 0 {
        let mut cut = std::mem::take(&mut reuse.file_bytes);
        if let Some((row0, held, height)) = super::jpeg_restart::cut_band(&data, want.clone(), &mut cut) {
            let mut frame = decode_jpeg(&cut, reuse, Some(held))?;
            frame.row0 = row0;
            frame.rows = row0 + held;
            frame.height = height;
            frame.file_bytes = data;
            return Ok(frame);
        }
    }
    // (`data` is kept only as a buffer to reuse, so its header is not put back.)
    let whole_height = super::jpeg_rows::declare_top_rows(&mut data, rows).map(|(height, _)| height);
    let mut frame = decode_jpeg(&data, reuse, whole_height)?;
    frame.file_bytes = data;
    Ok(frame)
}

/// Decodes a JPEG into `reuse`'s buffer. `whole_height`: the file's own height where its header
/// was shortened (the frame's height; the rows decoded are those declared). The buffer is kept
/// large enough for the whole frame, so that a ring of frames
/// read to varying depths does not grow its buffers one after another (each growth a fresh block
/// of memory, and the smaller blocks left behind of no use to the next growth).
fn decode_jpeg(data: &[u8], reuse: RawFrame, whole_height: Option<usize>) -> std::result::Result<RawFrame, String> {
    use zune_core::bytestream::ZCursor;
    use zune_core::colorspace::ColorSpace;
    use zune_core::options::DecoderOptions;
    let options = DecoderOptions::default()
        .jpeg_set_out_colorspace(ColorSpace::RGB)
        .set_max_width(1 << 16)
        .set_max_height(1 << 16);
    let mut dec = zune_jpeg::JpegDecoder::new_with_options(ZCursor::new(data), options);
    dec.decode_headers().map_err(|e| format!("cannot decode: {e:?}"))?;
    let (w, h) = dec.dimensions().ok_or("cannot decode: no image dimensions")?;
    let size = dec.output_buffer_size().ok_or("cannot decode: image too large")?;
    let mut buf = match reuse.samples {
        Samples::U8(v) => v,
        _ => Vec::new(),
    };
    let whole = whole_height.map_or(size, |wh| size / h * wh);
    buf.reserve(whole.saturating_sub(buf.len()));
    buf.resize(size, 0);
    dec.decode_into(&mut buf).map_err(|e| format!("cannot decode: {e:?}"))?;
    Ok(RawFrame {
        width: w,
        height: whole_height.unwrap_or(h),
        rows: h,
        row0: 0,
        samples: Samples::U8(buf),
        file_bytes: Vec::new(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::capture::frames::{read_linear, write_encoded, FrameFormat};

    #[test]
    fn raw_rows_match_the_linear_reader() {
        let dir = tempfile::tempdir().unwrap();
        let (w, h) = (9, 4);
        let enc: Vec<f32> = (0..w * h * 3).map(|k| (k as f32 * 0.37).fract() * 0.9 + 0.05).collect();
        for (fmt, resp) in [
            (FrameFormat::Png8, Response::Srgb),
            (FrameFormat::Png16, Response::Linear),
            (FrameFormat::Tiff16, Response::Srgb),
            (FrameFormat::Jpeg, Response::Srgb),
            (FrameFormat::Exr, Response::Linear),
        ] {
            let p = dir.path().join(format!("f.{}", fmt.extension()));
            write_encoded(&p, w, h, &enc, fmt).unwrap();
            let lin = read_linear(&p, &resp).unwrap();
            let raw = read_raw(&p, &resp, RawFrame::default(), usize::MAX).unwrap();
            let l = Linearizer::new(&resp);
            let (mut r, mut g, mut b) = (vec![0.0; w - 2], vec![0.0; w - 2], vec![0.0; w - 2]);
            for j in 0..h {
                raw.linear_row(&l, j, 2, &mut r, &mut g, &mut b);
                for i in 0..w - 2 {
                    let want = lin.pixel(i + 2, j);
                    // The image crate and zune-jpeg may round a JPEG's colour conversion apart.
                    let tol = if fmt == FrameFormat::Jpeg { 0.02 } else { 1e-7 };
                    for (c, got) in [r[i], g[i], b[i]].into_iter().enumerate() {
                        assert!(
                            (got - want[c]).abs() <= tol,
                            "{fmt:?} ({i},{j}) c{c}: {got} vs {}",
                            want[c]
                        );
                    }
                    assert_eq!(raw.linear_pixel(&l, i + 2, j), [r[i], g[i], b[i]]);
                }
            }
        }
    }

    /// A JPEG read for its top rows: decoded to a whole row of blocks past them, no further;
    /// those rows are the whole read's, and the frame keeps its size. Other formats are read
    /// whole.
    #[test]
    fn a_frame_read_for_its_top_rows_holds_them_as_read_whole() {
        let dir = tempfile::tempdir().unwrap();
        let (w, h) = (40, 48);
        let enc: Vec<f32> = (0..w * h * 3).map(|k| (k as f32 * 0.61).fract() * 0.9 + 0.05).collect();
        let l = Linearizer::new(&Response::Srgb);
        for fmt in [FrameFormat::Jpeg, FrameFormat::Png8] {
            let p = dir.path().join(format!("f.{}", fmt.extension()));
            write_encoded(&p, w, h, &enc, fmt).unwrap();
            let whole = read_raw(&p, &Response::Srgb, RawFrame::default(), usize::MAX).unwrap();
            assert_eq!((whole.width, whole.height, whole.rows), (w, h, h));
            let mut buf = RawFrame::default();
            // (rows, whether a JPEG is cut short: 47 rows leave no row of blocks out).
            for (rows, cut) in [(3, true), (17, true), (32, true), (47, false)] {
                let top = read_raw(&p, &Response::Srgb, buf, rows).unwrap();
                assert_eq!((top.width, top.height), (w, h), "{fmt:?} {rows}");
                assert!(top.rows >= rows && top.rows <= h, "{fmt:?} {rows}: {}", top.rows);
                // A PNG stops at the row asked for (`png_rows`).
                assert_eq!(
                    top.rows < h,
                    cut || fmt == FrameFormat::Png8,
                    "{fmt:?} {rows}: {}",
                    top.rows
                );
                for j in 0..rows {
                    for i in 0..w {
                        assert_eq!(top.linear_pixel(&l, i, j), whole.linear_pixel(&l, i, j), "({i},{j})");
                    }
                }
                buf = top;
            }
        }
    }

    /// Issue 19: an EXR frame of NaN or inf was fitted into "the calibration region is dark".
    #[test]
    fn a_float_frame_with_nan_or_inf_is_an_error_naming_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("nan.exr");
        for bad in [f32::NAN, f32::INFINITY] {
            let mut v = vec![0.5f32; 4 * 3 * 3];
            v[3 * 5 + 1] = bad;
            write_encoded(&p, 4, 3, &v, FrameFormat::Exr).unwrap();
            let e = read_raw(&p, &Response::Linear, RawFrame::default(), usize::MAX)
                .unwrap_err()
                .to_string();
            assert!(
                e.contains("nan.exr") && e.contains("pixel (1, 1)") && e.contains("finite"),
                "{e}"
            );
        }
    }

    #[test]
    fn a_corrupt_jpeg_is_an_error_naming_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("bad.jpg");
        std::fs::write(&p, [0xFF, 0xD8, 0xFF, 0x00, 1, 2, 3]).unwrap();
        let e = read_raw(&p, &Response::Linear, RawFrame::default(), usize::MAX)
            .unwrap_err()
            .to_string();
        assert!(e.contains("bad.jpg") && e.contains("decode"), "{e}");
    }
}
