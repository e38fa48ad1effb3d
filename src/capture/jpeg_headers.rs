//! The walk over a baseline JPEG's marker segments up to its scan (ITU-T T.81 §B.2), shared by
//! [`super::jpeg_rows`] (a frame's top rows) and [`super::jpeg_restart`] (a band from its
//! middle): both rewrite the height the frame header declares and need its sampling factors.
//! Written by hand: the decoder (`zune-jpeg`) does not expose its headers' byte offsets, and
//! the walk is a few lines.

/// What the row readers need of a baseline JPEG's headers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Headers {
    /// Byte offset of the frame header's 16-bit big-endian height.
    pub height_at: usize,
    pub height: usize,
    pub width: usize,
    /// Largest horizontal and vertical sampling factors of the components.
    pub h_max: usize,
    pub v_max: usize,
    /// MCUs between restart markers (0: none).
    pub restart_interval: usize,
    /// Byte offset where the entropy-coded data of the first scan starts.
    pub scan_data: usize,
    /// Whether the first scan holds every component (an interleaved scan: then the file's
    /// entropy-coded data is that one scan).
    pub interleaved: bool,
}

/// The headers of a baseline or extended sequential Huffman JPEG (SOF0, SOF1), or None for any
/// other kind (progressive, lossless, arithmetic coding), a height the file defines later
/// (DNL: height 0), a scan before any frame header, or bytes that do not parse up to the scan.
pub(crate) fn baseline_headers(data: &[u8]) -> Option<Headers> {
    if data.get(..2)? != [0xFF, 0xD8] {
        return None;
    }
    let (mut p, mut frame, mut restart_interval, mut components) = (2, None, 0, 0);
    loop {
        // Markers may be preceded by fill bytes 0xFF.
        while *data.get(p)? == 0xFF && *data.get(p + 1)? == 0xFF {
            p += 1;
        }
        if *data.get(p)? != 0xFF {
            return None;
        }
        let marker = *data.get(p + 1)?;
        // Markers without a length (TEM, RSTn, a second SOI) are stepped over.
        if matches!(marker, 0x01 | 0xD0..=0xD8) {
            p += 2;
            continue;
        }
        let len = u16::from_be_bytes([*data.get(p + 2)?, *data.get(p + 3)?]) as usize;
        let seg = data.get(p + 4..p + 2 + len)?;
        match marker {
            0xC0 | 0xC1 => {
                components = *seg.get(5)? as usize;
                frame = Some(frame_header(seg, p + 5)?);
            }
            // Other frame kinds (0xC4 DHT, 0xC8 JPG and 0xCC DAC are not frames).
            0xC2..=0xCF if !matches!(marker, 0xC4 | 0xC8 | 0xCC) => return None,
            0xDD => restart_interval = u16::from_be_bytes([*seg.first()?, *seg.get(1)?]) as usize,
            0xDA => {
                let (height_at, height, width, h_max, v_max) = frame?;
                return Some(Headers {
                    height_at,
                    height,
                    width,
                    h_max,
                    v_max,
                    restart_interval,
                    scan_data: p + 2 + len,
                    interleaved: *seg.first()? as usize == components,
                });
            }
            0xD9 => return None,
            _ => {}
        }
        p += 2 + len;
    }
}

/// (height offset, height, width, h_max, v_max) of a frame header's segment body `seg`, whose
/// height lies at byte `height_at` of the file; None for a zero size or a sampling factor
/// outside 1–4.
fn frame_header(seg: &[u8], height_at: usize) -> Option<(usize, usize, usize, usize, usize)> {
    let height = u16::from_be_bytes([*seg.get(1)?, *seg.get(2)?]) as usize;
    let width = u16::from_be_bytes([*seg.get(3)?, *seg.get(4)?]) as usize;
    let (mut h_max, mut v_max) = (0, 0);
    for c in 0..*seg.get(5)? as usize {
        let s = *seg.get(6 + 3 * c + 1)?;
        h_max = h_max.max((s >> 4) as usize);
        v_max = v_max.max((s & 0x0F) as usize);
    }
    let ok = height > 0 && width > 0 && (1..=4).contains(&h_max) && (1..=4).contains(&v_max);
    ok.then_some((height_at, height, width, h_max, v_max))
}
