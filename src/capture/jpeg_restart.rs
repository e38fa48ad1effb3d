//! Decoding a band of rows from the middle of a baseline JPEG with restart markers (issue 25:
//! a band of a 150-megapixel frame without entropy-decoding everything above it; paper §4.2
//! reads only the samples a window needs).
//!
//! A restart marker (RSTn, with the interval DRI in the header) resets the entropy decoder's DC
//! predictions: the entropy-coded data after it decodes on its own. Where a restart falls at the
//! start of a row of blocks (MCU row), the rows from there on are a baseline JPEG of their own:
//! the same headers with the height of the rows kept, then the scan's data from that marker to
//! the marker after the last row wanted, the markers renumbered from RST0, and an EOI. So
//! [`cut_band`] writes that smaller JPEG and the decoder decodes the band's rows of blocks and
//! no others. With vertical chroma subsampling (4:2:0, 4:4:0) `zune-jpeg` upsamples between a
//! row of blocks and its neighbours, so one row of blocks more is kept on either side (where
//! the restarts allow); the rows asked are then bit for bit those of a whole decode (tested).
//! A file without restart markers, progressive, or with more than one scan is not cut (None):
//! it is decoded from its top (`jpeg_rows`).

use super::jpeg_headers::{baseline_headers, Headers};
use std::ops::Range;

/// The headers of a baseline JPEG with one interleaved scan, or None for any other file.
fn layout(data: &[u8]) -> Option<Headers> {
    baseline_headers(data).filter(|h| h.interleaved)
}

/// Whether `data` is a baseline JPEG whose restart markers let [`cut_band`] decode a band
/// without the rows above it (a restart interval that divides some whole number of rows of blocks).
pub fn has_row_restarts(data: &[u8]) -> bool {
    layout(data).is_some_and(|l| l.restart_interval > 0)
}

/// Offsets (just past each marker) of the scan's restart markers, in order, from `from`; stops
/// at the first other marker (EOI).
fn restart_offsets(data: &[u8], from: usize, want: usize) -> Vec<usize> {
    let mut out = Vec::new();
    let mut p = from;
    while out.len() < want && p + 1 < data.len() {
        // A 0xFF in the data is followed by 0x00 (stuffing) or starts a marker.
        match data[p..].iter().position(|&b| b == 0xFF) {
            None => break,
            Some(k) => p += k,
        }
        match data.get(p + 1) {
            Some(0xD0..=0xD7) => {
                out.push(p + 2);
                p += 2;
            }
            Some(0x00) | Some(0xFF) => p += 1,
            _ => break,
        }
    }
    out
}

/// A JPEG of rows `rows` of `data` (and a margin, see the module) written into `out`: returns
/// (the first row it holds, the rows it holds, the whole file's height), or None (and `out`
/// left as it was) where the file cannot be cut so that it leaves rows out at the top.
pub fn cut_band(data: &[u8], rows: Range<usize>, out: &mut Vec<u8>) -> Option<(usize, usize, usize)> {
    let l = layout(data)?;
    if l.restart_interval == 0 || rows.start >= rows.end || rows.end > l.height {
        return None;
    }
    let mcu_h = 8 * l.v_max;
    let per_row = l.width.div_ceil(8 * l.h_max);
    let mcu_rows = l.height.div_ceil(mcu_h);
    let margin = usize::from(l.v_max > 1);
    let want_first = (rows.start / mcu_h).saturating_sub(margin);
    let want_end = ((rows.end - 1) / mcu_h + 1 + margin).min(mcu_rows);
    // The last MCU row at or above `want_first` that a restart interval starts at.
    let ri = l.restart_interval;
    let first = (0..=want_first).rev().find(|&r| (r * per_row) % ri == 0)?;
    if first == 0 {
        return None;
    }
    // Intervals before the band's first MCU, and to the end of its last MCU row.
    let skip = first * per_row / ri;
    let end_mcu = want_end * per_row;
    let through = end_mcu.div_ceil(ri);
    let offsets = restart_offsets(data, l.scan_data, through);
    let start = *offsets.get(skip - 1)?;
    // The data ends at the marker that starts the interval after the band (or the file's end).
    let stop = match offsets.get(through - 1) {
        Some(&o) if through * ri < mcu_rows * per_row => o - 2,
        _ => data
            .len()
            .checked_sub(2)
            .filter(|&e| data[e..] == [0xFF, 0xD9])
            .unwrap_or(data.len()),
    };
    let held = (want_end - first) * mcu_h;
    let held = held.min(l.height - first * mcu_h);
    out.clear();
    out.extend_from_slice(&data[..l.scan_data]);
    out[l.height_at..l.height_at + 2].copy_from_slice(&(held as u16).to_be_bytes());
    let body = out.len();
    out.extend_from_slice(&data[start..stop]);
    renumber_restarts(&mut out[body..], skip);
    out.extend_from_slice(&[0xFF, 0xD9]);
    Some((first * mcu_h, held, l.height))
}

/// Renumbers the restart markers of entropy-coded `data` that followed `skipped` earlier ones,
/// so that they count from RST0 again.
fn renumber_restarts(data: &mut [u8], skipped: usize) {
    let mut p = 0;
    while p + 1 < data.len() {
        if data[p] == 0xFF && (0xD0..=0xD7).contains(&data[p + 1]) {
            let n = (data[p + 1] - 0xD0) as usize;
            data[p + 1] = 0xD0 + ((n + 8 - skipped % 8) % 8) as u8;
            p += 2;
        } else {
            p += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::capture::jpeg_rows::tests::{decode, encode};
    use jpeg_encoder::SamplingFactor;

    #[test]
    fn a_band_decodes_bit_for_bit_as_in_a_whole_decode() {
        let (w, h) = (200u16, 150u16);
        for (sampling, h_max) in [
            (SamplingFactor::F_1_1, 1),
            (SamplingFactor::F_2_1, 2),
            (SamplingFactor::F_2_2, 2),
            (SamplingFactor::F_1_2, 1),
        ] {
            let per_row = (200usize).div_ceil(8 * h_max) as u16;
            // One row of blocks per interval, and two rows (a band then starts at an even row).
            for restart in [per_row, 2 * per_row] {
                let data = encode(w, h, sampling, Some(restart));
                assert!(has_row_restarts(&data));
                let (_, _, whole) = decode(&data);
                let mut out = Vec::new();
                let mut cuts = 0;
                for (a, b) in [(40, 60), (17, 18), (64, 150), (100, 149), (33, 97), (8, 20), (120, 140)] {
                    let Some((row0, held, height)) = cut_band(&data, a..b, &mut out) else {
                        continue;
                    };
                    cuts += 1;
                    assert_eq!(height, 150);
                    assert!(
                        row0 > 0 && row0 <= a && row0 + held >= b && row0 + held <= 150,
                        "{a}..{b}: {row0}+{held}"
                    );
                    let (dw, dh, band) = decode(&out);
                    assert_eq!((dw, dh), (200, held));
                    let s = 3 * 200;
                    let differ = (a..b)
                        .flat_map(|j| (0..s).map(move |k| (j, k)))
                        .filter(|&(j, k)| band[(j - row0) * s + k] != whole[j * s + k])
                        .count();
                    assert_eq!(differ, 0, "{sampling:?} restart {restart}: rows {a}..{b} from {row0}");
                }
                assert!(cuts >= 3, "{sampling:?} restart {restart}: {cuts} cuts");
            }
        }
    }

    #[test]
    fn files_without_restarts_or_bands_from_the_top_are_not_cut() {
        let plain = encode(64, 64, SamplingFactor::F_1_1, None);
        let mut out = Vec::new();
        assert!(!has_row_restarts(&plain));
        assert_eq!(cut_band(&plain, 32..40, &mut out), None);
        let with = encode(64, 64, SamplingFactor::F_1_1, Some(8));
        assert_eq!(cut_band(&with, 0..40, &mut out), None);
        assert_eq!(cut_band(&with, 30..80, &mut out), None);
        assert!(out.is_empty());
        assert!(cut_band(&with, 30..40, &mut out).is_some());
        let mut progressive = with.clone();
        let sof = progressive.windows(2).position(|m| m == [0xFF, 0xC0]).unwrap();
        progressive[sof + 1] = 0xC2;
        assert_eq!(cut_band(&progressive, 30..40, &mut out), None);
        for bad in [&b""[..], &[0xFF, 0xD8], &with[..20], b"GIF89a"] {
            assert_eq!(cut_band(bad, 30..40, &mut out), None);
        }
    }
}
