//! Reading a band of rows of an OpenEXR frame by its blocks (issue 25 §1: a band reads and
//! decompresses only the blocks that hold its rows; paper §4.2 reads only the samples a window
//! needs).
//!
//! An OpenEXR file stores its pixels in chunks (blocks), each found through the offset table
//! after the header and compressed on its own: scanline blocks of 1 to 256 rows (by the
//! compression: 1 uncompressed, RLE and ZIPS, 16 ZIP, 32 PIZ, PXR24 and B44) or tiles. So the
//! rows of a band cost only the blocks that hold them: the `exr` crate's block reader
//! (`Reader::filter_chunks`, then `UncompressedBlock::decompress_chunk` for each block kept).
//! Handled: one-part flat images whose R, G and B channels (any others, alpha included, are
//! skipped) are f16, f32 or u32 at full resolution, in scanline blocks or in tiles (the full
//! resolution level of a mip or rip map), with the data window the display window. Anything
//! else (several parts, deep data, subsampled channels, a data window other than the display
//! window, a file without R, G and B such as a luminance-only one) returns `Ok(None)` and is
//! decoded whole by the caller, as before, with the same result (a luminance-only file is an
//! error of the `image` crate's decoder, which reads RGB only). The samples are those of a
//! whole decode by the `image` crate, as f32, bit for bit (tested): f16 widened exactly, u32
//! converted as `as f32`, as the `exr` crate converts them.

use exr::meta::attribute::{SampleType, Text};
use exr::meta::header::Header;
use std::ops::Range;
use std::path::Path;

/// The rows of a band read from an OpenEXR frame's blocks.
pub struct ExrBand {
    /// Image width and height.
    pub size: (usize, usize),
    /// The rows held: whole blocks (or rows of tiles), a few more than asked.
    pub rows: Range<usize>,
    /// The rows' samples, interleaved RGB, row-major, as stored (linear).
    pub samples: Vec<f32>,
}

/// The layout of a frame this module reads: size, block size, and for each channel of the
/// file (in its order) the RGB slot it fills, if any, and its sample type.
struct Layout {
    size: (usize, usize),
    block: (usize, usize),
    channels: Vec<(Option<usize>, SampleType)>,
}

/// The layout of `header` where this module reads it (see the module's doc), else None.
fn layout(headers: &[Header]) -> Option<Layout> {
    let [header] = headers else { return None };
    let display = header.shared_attributes.display_window;
    let flat_rgb = !header.deep
        && header.channels.list.iter().all(|c| c.sampling == exr::math::Vec2(1, 1))
        && display.position == header.own_attributes.layer_position
        && display.size == header.layer_size;
    let slot = |name: &str| header.channels.find_index_of_channel(&Text::from(name));
    let (r, g, b) = (slot("R")?, slot("G")?, slot("B")?);
    if !flat_rgb {
        return None;
    }
    let channels = (header.channels.list.iter().enumerate())
        .map(|(k, c)| ([r, g, b].iter().position(|&s| s == k), c.sample_type))
        .collect();
    // Scanline blocks of the compression's rows, or tiles (of every level: the first is read).
    let block = header.max_block_pixel_size();
    let block = (block.x(), block.y());
    let size = (header.layer_size.x(), header.layer_size.y());
    (block.0 > 0 && block.1 > 0 && size.0 > 0 && size.1 > 0).then_some(Layout { size, block, channels })
}

/// Whether a frame whose file begins with `head` (its first bytes, holding the header) is one
/// this module reads by band.
pub fn reads_bands(head: &[u8]) -> bool {
    exr::meta::MetaData::read_from_buffered(std::io::Cursor::new(head), false)
        .is_ok_and(|meta| layout(&meta.headers).is_some())
}

/// Reads rows `rows` (at least; the end clamped to the frame's height) of the OpenEXR file at
/// `path`: the blocks holding them, decompressed into `reuse`'s buffer. `Ok(None)` where the
/// file is not one this module reads (the caller decodes it whole and reports its errors);
/// `Err` where it is, but a block it needs cannot be read (a truncated file, an offset table
/// pointing past its end, a block that is not where the table says).
pub fn read_band(path: &Path, rows: Range<usize>, reuse: Vec<f32>) -> Result<Option<ExrBand>, String> {
    use exr::block::reader::ChunksReader;
    let file = std::fs::File::open(path).map_err(|e| format!("cannot open: {e}"))?;
    let Ok(reader) = exr::block::read(std::io::BufReader::new(file), false) else {
        return Ok(None);
    };
    let Some(lay) = layout(reader.headers()) else {
        return Ok(None);
    };
    let ((w, h), (bw, bh)) = (lay.size, lay.block);
    let end = rows.end.min(h);
    if rows.start >= end {
        return Ok(None);
    }
    let held = rows.start / bh * bh..end.div_ceil(bh).saturating_mul(bh).min(h);
    let bad = |e: exr::error::Error| format!("cannot decode: {e}");
    let chunks = reader
        .filter_chunks(false, |_, _, b| {
            let y = b.pixel_position.y();
            b.level == exr::math::Vec2(0, 0) && y < held.end && y + b.pixel_size.y() > held.start
        })
        .map_err(bad)?;
    let n = (3 * w)
        .checked_mul(held.len())
        .ok_or("cannot decode: image too large")?;
    let mut samples = reuse;
    samples.clear();
    samples.resize(n, 0.0);
    let mut blocks = chunks.sequential_decompressor(false);
    // Blocks are placed on the grid of their size: distinct positions inside the rows held
    // whose areas sum to the rows' cover every pixel once.
    let (mut seen, mut area) = (std::collections::HashSet::new(), 0usize);
    while let Some(block) = blocks.decompress_next_block() {
        let block = block.map_err(bad)?;
        let (p, s) = (block.index.pixel_position, block.index.pixel_size);
        let inside = block.index.level == exr::math::Vec2(0, 0)
            && p.x() + s.x() <= w
            && p.y() >= held.start
            && p.y() + s.y() <= held.end
            && s.x() <= bw
            && s.y() <= bh;
        if !inside || !seen.insert((p.x(), p.y())) {
            return Err(format!(
                "cannot decode: a block at pixel ({}, {}) is not one of those the offset table gives for rows {}..{}",
                p.x(),
                p.y(),
                held.start,
                held.end
            ));
        }
        area += s.x() * s.y();
        place(
            &block.data,
            (p.x(), p.y() - held.start),
            (s.x(), s.y()),
            w,
            &lay.channels,
            &mut samples,
        )?;
    }
    if area != w * held.len() {
        return Err(format!(
            "cannot decode: the blocks read cover {area} of the {} pixels of rows {}..{}",
            w * held.len(),
            held.start,
            held.end
        ));
    }
    Ok(Some(ExrBand {
        size: (w, h),
        rows: held,
        samples,
    }))
}

/// Copies the R, G and B samples of a decompressed block (`data`: for each of its rows, each
/// channel's samples in turn, native-endian) at `(x0, y0)` of size `(bw, bh)` into `out`, rows
/// `w` pixels wide, interleaved RGB.
fn place(
    data: &[u8],
    (x0, y0): (usize, usize),
    (bw, bh): (usize, usize),
    w: usize,
    channels: &[(Option<usize>, SampleType)],
    out: &mut [f32],
) -> Result<(), String> {
    let bytes = |t: SampleType| if t == SampleType::F16 { 2 } else { 4 };
    let row_bytes: usize = channels.iter().map(|&(_, t)| bw * bytes(t)).sum();
    if data.len() != row_bytes * bh {
        return Err(format!(
            "cannot decode: a block of {bw}×{bh} pixels holds {} bytes, not {}",
            data.len(),
            row_bytes * bh
        ));
    }
    let mut at = 0;
    for y in 0..bh {
        let row = &mut out[3 * ((y0 + y) * w + x0)..][..3 * bw];
        for &(slot, t) in channels {
            let line = &data[at..at + bw * bytes(t)];
            at += line.len();
            let Some(c) = slot else { continue };
            let dst = row[c..].iter_mut().step_by(3);
            match t {
                SampleType::F16 => line
                    .chunks_exact(2)
                    .zip(dst)
                    .for_each(|(b, d)| *d = exr::prelude::f16::from_bits(u16::from_ne_bytes([b[0], b[1]])).to_f32()),
                SampleType::F32 => line
                    .chunks_exact(4)
                    .zip(dst)
                    .for_each(|(b, d)| *d = f32::from_ne_bytes([b[0], b[1], b[2], b[3]])),
                SampleType::U32 => line
                    .chunks_exact(4)
                    .zip(dst)
                    .for_each(|(b, d)| *d = u32::from_ne_bytes([b[0], b[1], b[2], b[3]]) as f32),
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::capture::raw::{read_raw_rows, RawFrame, Samples};
    use crate::capture::Response;
    use exr::prelude::*;

    const W: usize = 37;
    const H: usize = 101;

    /// A value of pixel `(x, y)`'s channel `c`, spread over signs and magnitudes.
    fn value(x: usize, y: usize, c: usize) -> f32 {
        let k = ((y * W + x) * 3 + c) as u32;
        let u = k.wrapping_mul(2654435761) >> 8;
        (u as f32 / 65536.0 - 100.0) * if k.is_multiple_of(7) { 1e-3 } else { 1.0 }
    }

    /// Writes a W×H frame in `compression` and `blocks`: R, G, B as f32, or as f16, f32 and u32
    /// with an alpha channel (`mixed`).
    fn write(path: &Path, compression: Compression, blocks: Blocks, mixed: bool) {
        let encoding = Encoding {
            compression,
            blocks,
            line_order: LineOrder::Increasing,
        };
        if mixed {
            let px = |p: Vec2<usize>| {
                let v = |c| value(p.x(), p.y(), c);
                (f16::from_f32(v(0)), v(1), v(2).abs() as u32, 0.5f32)
            };
            let image = Image::from_encoded_channels((W, H), encoding, SpecificChannels::rgba(px));
            image.write().to_file(path).unwrap();
        } else {
            let px = |p: Vec2<usize>| (value(p.x(), p.y(), 0), value(p.x(), p.y(), 1), value(p.x(), p.y(), 2));
            let image = Image::from_encoded_channels((W, H), encoding, SpecificChannels::rgb(px));
            image.write().to_file(path).unwrap();
        }
    }

    /// The frames this module reads, each with its block's rows.
    fn frames(dir: &Path) -> Vec<(std::path::PathBuf, usize)> {
        let cases = [
            (Compression::Uncompressed, Blocks::ScanLines, false, 1),
            (Compression::ZIP16, Blocks::ScanLines, false, 16),
            (Compression::PIZ, Blocks::ScanLines, true, 32),
            (Compression::RLE, Blocks::Tiles(Vec2(16, 8)), true, 8),
            (Compression::RLE, Blocks::Tiles(Vec2(64, 64)), false, 64),
        ];
        let mut out = Vec::new();
        for (k, (compression, blocks, mixed, rows)) in cases.into_iter().enumerate() {
            let p = dir.join(format!("f{k}.exr"));
            write(&p, compression, blocks, mixed);
            out.push((p, rows));
        }
        out
    }

    #[test]
    fn a_band_holds_the_samples_of_a_whole_decode() {
        let dir = tempfile::tempdir().unwrap();
        for (p, block_rows) in frames(dir.path()) {
            // The `image` crate's decode, as the fit read EXR frames before.
            let whole = image::open(&p).unwrap().into_rgb32f().into_raw();
            let whole: Vec<u32> = whole.iter().map(|v| v.to_bits()).collect();
            assert!(reads_bands(&std::fs::read(&p).unwrap()), "{p:?}");
            for want in [0..1, 5..6, 15..17, 40..77, 100..101, 0..101, 3..usize::MAX] {
                let band = read_band(&p, want.clone(), Vec::new()).unwrap().unwrap();
                let end = want.end.min(H);
                assert_eq!(band.size, (W, H));
                let r = &band.rows;
                assert!(r.start <= want.start && r.end >= end, "{p:?} {want:?}: {r:?}");
                // Whole blocks, no more.
                assert!(r.len() < end - want.start + 2 * block_rows, "{p:?} {want:?}: {r:?}");
                let bits: Vec<u32> = band.samples.iter().map(|v| v.to_bits()).collect();
                assert!(bits == whole[3 * W * r.start..3 * W * r.end], "{p:?} {want:?}");
            }
            // Through the fit's reader: the same, through a response too.
            for resp in [Response::Linear, Response::Srgb] {
                let whole = read_raw_rows(&p, &resp, RawFrame::default(), 0..usize::MAX).unwrap();
                let band = read_raw_rows(&p, &resp, RawFrame::default(), 50..60).unwrap();
                assert_eq!((band.width, band.height), (W, H));
                assert!(band.row0 <= 50 && band.rows >= 60 && band.rows - band.row0 < H);
                let (Samples::F32(a), Samples::F32(b)) = (&whole.samples, &band.samples) else {
                    panic!("float samples");
                };
                let (a, b) = (&a[3 * W * band.row0..3 * W * band.rows], &b[..]);
                assert!(a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits()) && a.len() == b.len());
            }
        }
    }

    /// A frame with no R, G and B (luminance only) is left to the whole decode, which refuses
    /// it naming the file; a NaN in a band is named at its row in the frame.
    #[test]
    fn other_layouts_are_decoded_whole_and_a_nan_is_named_where_it_lies() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("y.exr");
        let y = AnyChannels::sort(SmallVec::from_vec(vec![AnyChannel::new(
            "Y",
            FlatSamples::F32(vec![0.5; W * H]),
        )]));
        Image::from_channels((W, H), y).write().to_file(&p).unwrap();
        assert!(read_band(&p, 10..20, Vec::new()).unwrap().is_none());
        assert!(!reads_bands(&std::fs::read(&p).unwrap()));
        let e = read_raw_rows(&p, &Response::Linear, RawFrame::default(), 10..20).unwrap_err();
        assert!(e.to_string().contains("y.exr"), "{e}");
        let p = dir.path().join("nan.exr");
        let px = |q: Vec2<usize>| (if q == Vec2(4, 57) { f32::NAN } else { 0.5 }, 0.5f32, 0.5f32);
        let image = Image::from_encoded_channels((W, H), Encoding::UNCOMPRESSED, SpecificChannels::rgb(px));
        image.write().to_file(&p).unwrap();
        assert!(read_raw_rows(&p, &Response::Linear, RawFrame::default(), 10..20).is_ok());
        let e = read_raw_rows(&p, &Response::Linear, RawFrame::default(), 50..60)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("nan.exr") && e.contains("pixel (4, 57)") && e.contains("finite"),
            "{e}"
        );
    }

    /// A truncated file, or an offset table pointing past the end or twice at one block, is an
    /// error naming the file, never a panic; a band whose blocks are intact still reads.
    #[test]
    fn a_truncated_or_misdirected_file_is_an_error_naming_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let good = dir.path().join("good.exr");
        let image = Image::from_encoded_channels(
            (W, H),
            Encoding::UNCOMPRESSED,
            SpecificChannels::rgb(|p: Vec2<usize>| (value(p.x(), p.y(), 0), 1.0f32, 2.0f32)),
        );
        image.write().to_file(&good).unwrap();
        let bytes = std::fs::read(&good).unwrap();
        let bad = dir.path().join("bad.exr");
        let read = |want: Range<usize>| read_raw_rows(&bad, &Response::Linear, RawFrame::default(), want);
        let named = |e: crate::LlsError| assert!(e.to_string().contains("bad.exr"), "{e}");
        for cut in [8, 40, 200, bytes.len() / 3, bytes.len() - 7] {
            std::fs::write(&bad, &bytes[..cut]).unwrap();
            named(read(0..usize::MAX).unwrap_err());
        }
        // The offset table: one entry per row (uncompressed scanlines), the first pointing just
        // past the table.
        let at = |b: &[u8], k: usize| u64::from_le_bytes(b[k..k + 8].try_into().unwrap()) as usize;
        let table = (0..bytes.len() - 8).find(|&k| at(&bytes, k) == k + 8 * H).unwrap();
        let entry = |row: usize| table + 8 * row;
        let mut past = bytes.clone();
        past[entry(70)..entry(70) + 8].copy_from_slice(&(bytes.len() as u64 + 999).to_le_bytes());
        let mut twice = bytes.clone();
        twice.copy_within(entry(71)..entry(71) + 8, entry(70));
        for b in [past, twice] {
            std::fs::write(&bad, &b).unwrap();
            named(read(60..80).unwrap_err());
            named(read(0..usize::MAX).unwrap_err());
            let band = read(10..20).unwrap();
            assert_eq!((band.row0, band.rows), (10, 20));
        }
    }
}
