//! Decoding only the top rows of a baseline JPEG, by shortening the height its header declares
//! (issue 6: the fit at the speed of decoding; paper §4.2 reads only the samples a window needs).
//!
//! In a sweep each frame is needed only by the rows whose windows (τ ∈ [−a, 2]) hold it; the
//! rows after the last of them add nothing. A baseline (sequential, Huffman) JPEG stores its
//! rows of blocks (MCU rows) top to bottom in one scan, and how many of them there are follows
//! from the height in its frame header (SOF0 / SOF1) alone: with a smaller height there, a
//! decoder stops after that many rows of blocks and leaves the rest of the scan unread. So the
//! entropy decoding, the IDCT, the upsampling and the colour conversion of the rows no window
//! needs are all skipped, with the decoder's own arithmetic for the rows it does decode:
//!
//! - With no vertical subsampling (4:4:4, 4:2:2, grey) every decoded row is bit for bit the
//!   row a whole decode gives (each block row is decoded and converted on its own).
//! - With vertical subsampling (4:2:0, 4:4:0) `zune-jpeg` upsamples chroma between a row and
//!   its neighbours, so the last decoded row sees an edge where the whole image has the next
//!   row: one row of blocks more than asked is decoded, and the asked rows are bit for bit
//!   those of a whole decode (tested on both samplings at several heights).
//!
//! Progressive and other JPEGs are left whole (a progressive scan refines every block of the
//! image, so its later scans are needed for the top rows too). Written by hand: `zune-jpeg`
//! 0.5.15 decodes whole frames, and its row-of-blocks pull (0.5.16, released so far only as a
//! pre-release) cannot be built beside the `image` crate's requirement of `zune-jpeg` ^0.5.5;
//! reading markers up to the frame header is a few lines (`jpeg_headers`).

use super::jpeg_headers::baseline_headers;

/// Shortens the height the frame header of `data` declares so that a decoder decodes the top
/// `rows` rows (and, under vertical subsampling, one row of blocks more) and no further.
/// Returns the height the file declared and the rows now declared; None (and `data` untouched)
/// where the file is not a baseline JPEG or the rows asked leave no whole row of blocks out.
pub fn declare_top_rows(data: &mut [u8], rows: usize) -> Option<(usize, usize)> {
    let hdr = baseline_headers(data)?;
    if rows >= hdr.height {
        return None;
    }
    let mcu = 8 * hdr.v_max;
    let margin = usize::from(hdr.v_max > 1);
    let declared = (rows.max(1) + margin).div_ceil(mcu) * mcu;
    if declared >= hdr.height {
        return None;
    }
    data[hdr.height_at..hdr.height_at + 2].copy_from_slice(&(declared as u16).to_be_bytes());
    Some((hdr.height, declared))
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use jpeg_encoder::{ColorType, Encoder, SamplingFactor};

    /// A test JPEG of `w`×`h` (a smooth pattern with some texture) at `sampling`, with a restart
    /// marker every `restart` MCUs if given.
    pub(crate) fn encode(w: u16, h: u16, sampling: SamplingFactor, restart: Option<u16>) -> Vec<u8> {
        let (wu, hu) = (w as usize, h as usize);
        let rgb: Vec<u8> = (0..wu * hu * 3)
            .map(|k| {
                let (i, j, c) = ((k / 3) % wu, k / 3 / wu, k % 3);
                let v = ((i * (c + 3) + j * (7 - c)) as f32 * 0.05).sin() * 100.0 + 128.0 + ((i ^ j) & 15) as f32;
                v.clamp(0.0, 255.0) as u8
            })
            .collect();
        let mut out = Vec::new();
        let mut e = Encoder::new(&mut out, 90);
        e.set_sampling_factor(sampling);
        if let Some(r) = restart {
            e.set_restart_interval(r);
        }
        e.encode(&rgb, w, h, ColorType::Rgb).unwrap();
        out
    }

    /// A whole decode of `data`: width, height and RGB samples.
    pub(crate) fn decode(data: &[u8]) -> (usize, usize, Vec<u8>) {
        use zune_core::{bytestream::ZCursor, colorspace::ColorSpace, options::DecoderOptions};
        let options = DecoderOptions::default().jpeg_set_out_colorspace(ColorSpace::RGB);
        let mut dec = zune_jpeg::JpegDecoder::new_with_options(ZCursor::new(data), options);
        let px = dec.decode().unwrap();
        let (w, h) = dec.dimensions().unwrap();
        (w, h, px)
    }

    #[test]
    fn the_top_rows_decode_bit_for_bit_as_in_a_whole_decode() {
        let (w, h) = (200u16, 150u16);
        for (sampling, v_max) in [
            (SamplingFactor::F_1_1, 1),
            (SamplingFactor::F_2_1, 1),
            (SamplingFactor::F_2_2, 2),
            (SamplingFactor::F_1_2, 2),
        ] {
            for restart in [None, Some(5)] {
                let data = encode(w, h, sampling, restart);
                assert_eq!(baseline_headers(&data).map(|f| (f.height, f.v_max)), Some((150, v_max)));
                let (_, _, whole) = decode(&data);
                for rows in [1, 7, 8, 9, 15, 16, 17, 63, 64, 100, 127] {
                    let mut cut = data.clone();
                    let (was, declared) = declare_top_rows(&mut cut, rows).unwrap();
                    assert_eq!(was, 150);
                    assert!(declared >= rows && declared % (8 * v_max) == 0 && declared < 150);
                    let (dw, dh, top) = decode(&cut);
                    assert_eq!((dw, dh), (200, declared));
                    let n = 3 * 200 * rows;
                    let differ = (0..n).filter(|&k| top[k] != whole[k]).count();
                    assert_eq!(differ, 0, "{sampling:?} restart {restart:?}: {rows} rows");
                }
            }
        }
    }

    #[test]
    fn rows_reaching_the_last_row_of_blocks_leave_the_file_whole() {
        let data = encode(64, 40, SamplingFactor::F_2_2, None);
        for rows in [32, 33, 40, 41, 1000, usize::MAX] {
            let mut cut = data.clone();
            assert_eq!(declare_top_rows(&mut cut, rows), None, "{rows}");
            assert_eq!(cut, data);
        }
        // 4:2:0 (rows of blocks of 16): 32 rows and the one row more take 48 > 40 rows.
        assert_eq!(declare_top_rows(&mut data.clone(), 31), Some((40, 32)));
        assert_eq!(declare_top_rows(&mut data.clone(), 16), Some((40, 32)));
        assert_eq!(declare_top_rows(&mut data.clone(), 15), Some((40, 16)));
    }

    #[test]
    fn other_files_are_left_alone() {
        let data = encode(32, 32, SamplingFactor::F_1_1, None);
        // A progressive frame header in place of the baseline one.
        let sof = data.windows(2).position(|m| m == [0xFF, 0xC0]).unwrap();
        let mut progressive = data.clone();
        progressive[sof + 1] = 0xC2;
        assert_eq!(declare_top_rows(&mut progressive.clone(), 8), None);
        // Height 0 (defined later by a DNL marker).
        let mut dnl = data.clone();
        dnl[sof + 5..sof + 7].copy_from_slice(&[0, 0]);
        assert_eq!(declare_top_rows(&mut dnl, 8), None);
        // A marker without a length before the frame header is stepped over.
        let mut tem = data[..2].to_vec();
        tem.extend([0xFF, 0x01]);
        tem.extend(&data[2..]);
        assert_eq!(declare_top_rows(&mut tem, 8), Some((32, 8)));
        for bad in [
            &b""[..],
            &[0xFF, 0xD8],
            &[0xFF, 0xD8, 0xFF, 0xC0, 0, 2],
            &data[..sof + 6],
            b"GIF89a",
        ] {
            assert_eq!(declare_top_rows(&mut bad.to_vec(), 8), None);
        }
    }
}
