//! Reading a band of rows of a TIFF frame by its strips (issue 25: a band of a 150-megapixel
//! frame reads and decodes only the strips that hold the band's rows; paper §4.2 reads only the
//! samples a window needs).
//!
//! A TIFF stores its image in strips of whole rows (or tiles), each found through its offset
//! and decoded on its own (uncompressed, LZW, Deflate, PackBits alike), so the rows of a band
//! cost only their strips: the `tiff` crate's chunk reading. Handled: 8- and 16-bit unsigned
//! RGB in strips, samples interleaved (what raw converters and the `image` crate write);
//! anything else (tiles, planes, grey, palettes, float, alpha) returns None and is decoded whole
//! by the caller. The samples are those of a whole decode, bit for bit (tested).

use super::raw::Samples;
use std::ops::Range;
use std::path::Path;

/// The rows of a band read from a TIFF's strips.
pub struct TiffBand {
    /// Image width and height.
    pub size: (usize, usize),
    /// The first row held and the rows held (whole strips: a few more than asked).
    pub rows: Range<usize>,
    /// The rows' samples, interleaved RGB, row-major.
    pub samples: Samples,
}

/// Reads rows `rows` of the TIFF at `path` (the strips holding them) into `reuse`'s buffer; None
/// where the file is not an interleaved 8/16-bit RGB TIFF in strips, or cannot be read so
/// (the caller then decodes it whole and reports its errors).
pub fn read_band(path: &Path, rows: Range<usize>, reuse: Samples) -> Option<TiffBand> {
    use tiff::decoder::{ChunkType, Decoder};
    use tiff::tags::Tag;
    use tiff::ColorType;
    let file = std::io::BufReader::new(std::fs::File::open(path).ok()?);
    let mut dec = Decoder::new(file).ok()?;
    let (w, h) = dec.dimensions().ok()?;
    let (w, h) = (w as usize, h as usize);
    let bits = match dec.colortype().ok()? {
        ColorType::RGB(b @ (8 | 16)) => b,
        _ => return None,
    };
    let planar = dec
        .find_tag_unsigned::<u16>(Tag::PlanarConfiguration)
        .ok()?
        .unwrap_or(1);
    // One value per sample (or one for all); 1: unsigned integers.
    let formats = dec
        .find_tag_unsigned_vec::<u16>(Tag::SampleFormat)
        .ok()?
        .unwrap_or(vec![1]);
    let unsigned = formats.iter().all(|&f| f == 1);
    if dec.get_chunk_type() != ChunkType::Strip || planar != 1 || !unsigned || rows.end > h || rows.is_empty() {
        return None;
    }
    let strip_rows = (dec.chunk_dimensions().1 as usize).clamp(1, h);
    let (first, last) = (rows.start / strip_rows, (rows.end - 1) / strip_rows);
    let held = first * strip_rows..((last + 1) * strip_rows).min(h);
    let n = 3 * w * held.len();
    let mut bytes = Vec::new();
    let mut samples = match (bits, reuse) {
        (8, Samples::U8(mut v)) => {
            v.clear();
            Samples::U8(v)
        }
        (16, Samples::U16(mut v)) => {
            v.clear();
            Samples::U16(v)
        }
        (8, _) => Samples::U8(Vec::new()),
        _ => Samples::U16(Vec::new()),
    };
    match &mut samples {
        Samples::U8(v) => v.reserve(n),
        Samples::U16(v) => v.reserve(n),
        Samples::F32(_) => return None,
    }
    for s in first..=last {
        let (cw, ch) = dec.chunk_data_dimensions(s as u32);
        let len = 3 * cw as usize * ch as usize * (bits as usize / 8);
        bytes.resize(len, 0);
        dec.read_chunk_bytes(s as u32, &mut bytes).ok()?;
        match &mut samples {
            Samples::U8(v) => v.extend_from_slice(&bytes),
            Samples::U16(v) => v.extend(bytes.chunks_exact(2).map(|b| u16::from_ne_bytes([b[0], b[1]]))),
            Samples::F32(_) => return None,
        }
    }
    let got = match &samples {
        Samples::U8(v) => v.len(),
        Samples::U16(v) => v.len(),
        Samples::F32(v) => v.len(),
    };
    (got == n).then_some(TiffBand {
        size: (w, h),
        rows: held,
        samples,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::capture::raw::{read_raw, RawFrame};
    use crate::capture::Response;

    #[test]
    fn a_band_holds_the_samples_of_a_whole_decode() {
        let dir = tempfile::tempdir().unwrap();
        let (w, h) = (37u32, 300u32);
        let p16 = dir.path().join("f16.tif");
        // Written in strips of ≈ 8 KB (36 rows) by the simulator's writer.
        let v16: Vec<f32> = (0..w * h * 3)
            .map(|k| (k.wrapping_mul(2654435761) >> 7) as f32 / 33554432.0)
            .collect();
        let format = crate::capture::frames::FrameFormat::Tiff16;
        crate::capture::frames::write_encoded(&p16, w as usize, h as usize, &v16, format).unwrap();
        let p8 = dir.path().join("f8.tif");
        let v8: Vec<u8> = (0..w * h * 3)
            .map(|k| (k.wrapping_mul(2654435761) >> 13) as u8)
            .collect();
        image::RgbImage::from_raw(w, h, v8).unwrap().save(&p8).unwrap();
        for p in [&p16, &p8] {
            let whole = read_raw(p, &Response::Linear, RawFrame::default(), usize::MAX).unwrap();
            for rows in [0..1, 5..6, 40..120, 250..300, 0..300, 299..300] {
                let band = read_band(p, rows.clone(), Samples::U8(Vec::new())).unwrap();
                assert_eq!(band.size, (37, 300));
                assert!(
                    band.rows.start <= rows.start && band.rows.end >= rows.end,
                    "{rows:?}: {:?}",
                    band.rows
                );
                if p == &p16 {
                    // Whole strips of 36 rows, no more.
                    assert!(band.rows.len() < rows.len() + 72, "{rows:?}: {:?}", band.rows);
                }
                let s = 3 * 37;
                let (a, b) = (band.rows.start * s, band.rows.end * s);
                match (&whole.samples, &band.samples) {
                    (Samples::U16(x), Samples::U16(y)) => assert!(x[a..b] == y[..], "{rows:?}"),
                    (Samples::U8(x), Samples::U8(y)) => assert!(x[a..b] == y[..], "{rows:?}"),
                    _ => panic!("sample types differ"),
                }
            }
            assert!(read_band(p, 10..301, Samples::U8(Vec::new())).is_none());
        }
        let png = dir.path().join("f.png");
        image::RgbImage::new(4, 4).save(&png).unwrap();
        assert!(read_band(&png, 0..2, Samples::U8(Vec::new())).is_none());
    }
}
