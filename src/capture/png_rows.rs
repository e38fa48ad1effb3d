//! Reading the top rows of a PNG frame (issue 25: a band decodes no row below the last one its
//! windows reach; paper §4.2 reads only the samples a window needs).
//!
//! A PNG is one zlib stream of filtered rows, each row's filter reading the row above, so a
//! band's rows can only be reached from the top: the rows down to the band's last are decoded
//! (the `png` crate's `next_row`) and the rest of the file is not. Handled: non-interlaced
//! images of any colour type the `png` crate expands (`Transformations::EXPAND`, as the `image`
//! crate decodes them) to 8- or 16-bit grey, grey+alpha, RGB or RGBA; an interlaced file (its
//! passes spread every row over the whole stream) returns None and is decoded whole by the
//! caller. The samples are those of the `image` crate's whole decode as RGB (grey replicated,
//! alpha dropped), bit for bit (tested).

use super::raw::Samples;
use std::path::Path;

/// The top rows of a PNG frame.
pub struct PngTop {
    /// Image width and height.
    pub size: (usize, usize),
    /// The rows decoded (from the top).
    pub rows: usize,
    /// The rows' samples, interleaved RGB, row-major.
    pub samples: Samples,
}

/// Decodes rows `0..rows` (at most the frame's) of the PNG at `path` into `reuse`'s buffer;
/// None where the file is interlaced or cannot be read so (the caller then decodes it whole and
/// reports its errors).
pub fn read_top(path: &Path, rows: usize, reuse: Samples) -> Option<PngTop> {
    use png::{BitDepth, ColorType};
    let file = std::io::BufReader::new(std::fs::File::open(path).ok()?);
    let mut dec = png::Decoder::new(file);
    dec.set_transformations(png::Transformations::EXPAND);
    let mut reader = dec.read_info().ok()?;
    let (w, h) = (reader.info().width as usize, reader.info().height as usize);
    let rows = rows.min(h);
    if reader.info().interlaced || rows == 0 {
        return None;
    }
    let (color, depth) = reader.output_color_type();
    let channels = match color {
        ColorType::Grayscale => 1,
        ColorType::GrayscaleAlpha => 2,
        ColorType::Rgb => 3,
        ColorType::Rgba => 4,
        ColorType::Indexed => return None,
    };
    // Grey is replicated to R, G and B; alpha (the last channel) is dropped.
    let pick = |k: usize| if channels < 3 { 0 } else { k };
    match depth {
        BitDepth::Eight => {
            let mut v = match reuse {
                Samples::U8(v) => v,
                _ => Vec::new(),
            };
            v.clear();
            v.reserve(3 * w * rows);
            for _ in 0..rows {
                let row = reader.next_row().ok()??;
                for px in row.data().chunks_exact(channels).take(w) {
                    v.extend((0..3).map(|k| px[pick(k)]));
                }
            }
            (v.len() == 3 * w * rows).then_some(PngTop {
                size: (w, h),
                rows,
                samples: Samples::U8(v),
            })
        }
        BitDepth::Sixteen => {
            let mut v = match reuse {
                Samples::U16(v) => v,
                _ => Vec::new(),
            };
            v.clear();
            v.reserve(3 * w * rows);
            for _ in 0..rows {
                let row = reader.next_row().ok()??;
                for px in row.data().chunks_exact(2 * channels).take(w) {
                    v.extend((0..3).map(|k| u16::from_be_bytes([px[2 * pick(k)], px[2 * pick(k) + 1]])));
                }
            }
            (v.len() == 3 * w * rows).then_some(PngTop {
                size: (w, h),
                rows,
                samples: Samples::U16(v),
            })
        }
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::capture::frames::{write_encoded, FrameFormat};

    #[test]
    fn the_top_rows_of_a_png_are_those_of_a_whole_decode() {
        let dir = tempfile::tempdir().unwrap();
        let (w, h) = (29, 41);
        let v: Vec<f32> = (0..3 * w * h).map(|k| ((k * 7919) % 1013) as f32 / 1013.0).collect();
        for fmt in [FrameFormat::Png8, FrameFormat::Png16] {
            let p = dir.path().join(format!("{fmt:?}.png"));
            write_encoded(&p, w, h, &v, fmt).unwrap();
            // The `image` crate's decode, as the fit read frames before.
            let img = image::open(&p).unwrap();
            let whole = match fmt {
                FrameFormat::Png8 => Samples::U8(img.into_rgb8().into_raw()),
                _ => Samples::U16(img.into_rgb16().into_raw()),
            };
            for rows in [1, 17, 40, 41, 1000] {
                let rows_held = rows.min(h);
                let top = read_top(&p, rows, Samples::U8(Vec::new())).unwrap();
                assert_eq!((top.size, top.rows), ((w, h), rows_held));
                match (&top.samples, &whole) {
                    (Samples::U8(a), Samples::U8(b)) => assert_eq!(a[..], b[..3 * w * rows_held]),
                    (Samples::U16(a), Samples::U16(b)) => assert_eq!(a[..], b[..3 * w * rows_held]),
                    _ => panic!("{fmt:?}: sample types differ"),
                }
            }
        }
    }
}
