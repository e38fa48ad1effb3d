//! Every frame checked before any work (`docs/capture-format.md`, issue 19): a regular file
//! (not missing, a directory, a FIFO or a device), whose header says the camera's size and the
//! same colour and depth as the capture's first frame; a JPEG also ends with its EOI marker and
//! a PNG with its IEND chunk (a file cut short does not). Only headers are read, never pixels:
//! the fit decodes a frame only where some pixel's window needs it, so a broken frame outside
//! every window would otherwise pass unnoticed.
//!
//! Grey frames are accepted as R = G = B (the decoders expand them), but only when every frame
//! of the capture is grey: one grey frame among colour frames is an error.
//!
//! Limitation: a TIFF or OpenEXR cut short after its header is found only when decoded (the
//! fit decodes every frame some window needs).

use super::{Capture, Pass};
use crate::{LlsError, Result};
use rayon::prelude::*;
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

/// What a frame's header says.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FrameHeader {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Colour channels (1 grey, 3 RGB), alpha not counted.
    pub colour_channels: u8,
    /// Bits per sample (8, 16, 32).
    pub bits: u8,
    /// Float samples (OpenEXR, float TIFF), which are not clipped by default
    /// ([`super::Capture::clip_level`]).
    pub float: bool,
    /// A camera raw file ([`super::camera_raw`]): linear, 16-bit after decoding.
    pub camera_raw: bool,
}

impl FrameHeader {
    fn describe(&self) -> String {
        let kind = if self.colour_channels == 1 { "grey" } else { "RGB" };
        let float = if self.float { " float" } else { "" };
        if self.camera_raw {
            return "camera raw".into();
        }
        format!("{kind} {}-bit{float}", self.bits)
    }
}

/// Checks that `path` is a regular file (following links) and returns its length; the problem
/// otherwise, in words. Never opens it (a FIFO would block).
pub fn regular_file(path: &Path) -> std::result::Result<u64, String> {
    if let Some(name) = path.file_name() {
        if name.len() > 255 {
            return Err(format!("file name of {} bytes is too long (255 at most)", name.len()));
        }
    }
    match std::fs::metadata(path) {
        Ok(m) if m.is_file() => Ok(m.len()),
        Ok(m) if m.is_dir() => Err("is a directory, not a file".into()),
        Ok(_) => Err("is not a regular file (a FIFO, socket or device)".into()),
        Err(e) => Err(match e.kind() {
            std::io::ErrorKind::NotFound if std::fs::symlink_metadata(path).is_ok() => {
                "file not found (a symbolic link to nothing)".into()
            }
            std::io::ErrorKind::NotFound => "file not found".into(),
            _ if e.raw_os_error() == Some(36) => "file name too long".into(),
            _ if e.raw_os_error() == Some(40) => "too many levels of symbolic links".into(),
            _ => format!("cannot read: {e}"),
        }),
    }
}

/// Reads the header of the frame at `path` (and checks its end where the format has one).
pub fn read_header(path: &Path) -> std::result::Result<FrameHeader, String> {
    let len = regular_file(path)?;
    let mut file = std::fs::File::open(path).map_err(|e| format!("cannot open: {e}"))?;
    let mut magic = [0u8; 8];
    let got = read_up_to(&mut file, &mut magic).map_err(|e| format!("cannot read: {e}"))?;
    let magic = &magic[..got];
    if len == 0 {
        return Err("the file is empty".into());
    }
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    if super::camera_raw::is_raw_path(path) {
        let (width, height) = super::camera_raw::raw_header(path)?;
        return Ok(FrameHeader {
            width,
            height,
            colour_channels: 3,
            bits: 16,
            float: false,
            camera_raw: true,
        });
    }
    let is_jpeg = magic.starts_with(&[0xFF, 0xD8]);
    if (ext == "jpg" || ext == "jpeg") && !is_jpeg {
        return Err("not a JPEG file (no SOI marker at its start)".into());
    }
    if is_jpeg {
        return jpeg_header(&mut file, len);
    }
    if magic.starts_with(b"\x89PNG") {
        check_png_end(&mut file, len)?;
    }
    if magic.starts_with(&[0x76, 0x2F, 0x31, 0x01]) {
        check_exr_end(&mut file, len)?;
    }
    file.seek(SeekFrom::Start(0)).map_err(|e| format!("cannot read: {e}"))?;
    let reader = image::ImageReader::new(std::io::BufReader::new(file))
        .with_guessed_format()
        .map_err(|e| format!("cannot read: {e}"))?;
    if reader.format().is_none() {
        return Err("cannot decode: not a PNG, TIFF, JPEG or OpenEXR file".into());
    }
    use image::ImageDecoder;
    let dec = reader
        .into_decoder()
        .map_err(|e| format!("cannot decode its header: {e}"))?;
    let (width, height) = dec.dimensions();
    let ct = dec.color_type();
    let channels = ct.channel_count();
    Ok(FrameHeader {
        width,
        height,
        colour_channels: if ct.has_color() { 3 } else { 1 },
        bits: (ct.bytes_per_pixel() / channels * 8),
        float: matches!(ct, image::ColorType::Rgb32F | image::ColorType::Rgba32F),
        camera_raw: false,
    })
}

fn read_up_to(file: &mut std::fs::File, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match file.read(&mut buf[n..])? {
            0 => break,
            k => n += k,
        }
    }
    Ok(n)
}

/// A PNG ends with its IEND chunk.
fn check_png_end(file: &mut std::fs::File, len: u64) -> std::result::Result<(), String> {
    const IEND: [u8; 12] = [0, 0, 0, 0, b'I', b'E', b'N', b'D', 0xAE, 0x42, 0x60, 0x82];
    let mut tail = [0u8; 12];
    if len < 12 + 8 {
        return Err(format!("truncated: a PNG file of {len} bytes"));
    }
    file.seek(SeekFrom::Start(len - 12))
        .and_then(|_| file.read_exact(&mut tail))
        .map_err(|e| format!("cannot read: {e}"))?;
    if tail != IEND {
        return Err(format!(
            "truncated: the PNG file ({len} bytes) does not end with its IEND chunk"
        ));
    }
    Ok(())
}

/// What [`check_exr_end`] needs of a single-part OpenEXR header: the data window (x0, y0, x1,
/// y1, pixels, inclusive), the compression code, and the `chunkCount` and `tiles` attributes
/// (tile width, tile height, level mode) where present.
struct ExrHeader {
    window: (i64, i64, i64, i64),
    compression: u8,
    chunk_count: Option<u64>,
    tiles: Option<(u64, u64, u8)>,
}

/// A single-part OpenEXR (scan lines or tiles of one level) holds every chunk its offset table
/// points to: the chunk furthest into the file is read for its length (a file cut short lacks
/// it). Deep, multi-part and mip-mapped files are checked by their header only.
fn check_exr_end(file: &mut std::fs::File, len: u64) -> std::result::Result<(), String> {
    let cut = || format!("truncated: the OpenEXR file ({len} bytes) lacks data its offset table points to");
    let mut r = std::io::BufReader::new(&mut *file);
    r.seek(SeekFrom::Start(4)).map_err(|e| format!("cannot read: {e}"))?;
    let mut b4 = [0u8; 4];
    r.read_exact(&mut b4).map_err(|_| cut())?;
    let flags = u32::from_le_bytes(b4);
    let tiled = flags & 0x200 != 0;
    if flags & (0x800 | 0x1000) != 0 {
        return Ok(());
    }
    let header = exr_header(&mut r, len, &cut)?;
    let Some(chunks) = exr_chunks(&header, tiled)? else {
        return Ok(());
    };
    if chunks == 0 || chunks.saturating_mul(8) > len {
        return Err(cut());
    }
    let mut last = 0u64;
    let mut b8 = [0u8; 8];
    for _ in 0..chunks {
        r.read_exact(&mut b8).map_err(|_| cut())?;
        last = last.max(u64::from_le_bytes(b8));
    }
    if last.saturating_add(8) > len {
        return Err(cut());
    }
    // The chunk's data size follows its coordinates: y (scan lines), or x, y and the levels (tiles).
    let coords = if tiled { 16 } else { 4 };
    r.seek(SeekFrom::Start(last + coords)).map_err(|_| cut())?;
    r.read_exact(&mut b4).map_err(|_| cut())?;
    let size = i32::from_le_bytes(b4);
    if size < 0 || last + coords + 4 + size as u64 > len {
        return Err(cut());
    }
    Ok(())
}

/// Reads a NUL-terminated OpenEXR string (an attribute's name or type) of at most 255 bytes.
fn exr_zstr(
    r: &mut std::io::BufReader<&mut std::fs::File>,
    cut: &dyn Fn() -> String,
) -> std::result::Result<Vec<u8>, String> {
    let mut v = Vec::new();
    loop {
        let mut b = [0u8; 1];
        r.read_exact(&mut b).map_err(|_| cut())?;
        if b[0] == 0 {
            return Ok(v);
        }
        if v.len() > 255 {
            return Err("cannot decode: an OpenEXR attribute name of more than 255 bytes".into());
        }
        v.push(b[0]);
    }
}

/// Reads the header's attributes (from just after the version field to the empty name that
/// ends them), keeping those [`ExrHeader`] holds.
fn exr_header(
    r: &mut std::io::BufReader<&mut std::fs::File>,
    len: u64,
    cut: &dyn Fn() -> String,
) -> std::result::Result<ExrHeader, String> {
    let mut b4 = [0u8; 4];
    let (mut window, mut compression, mut chunk_count, mut tiles) = (None, None, None, None);
    loop {
        let name = exr_zstr(r, cut)?;
        if name.is_empty() {
            break;
        }
        exr_zstr(r, cut)?;
        r.read_exact(&mut b4).map_err(|_| cut())?;
        let size = i32::from_le_bytes(b4);
        let pos = r.stream_position().map_err(|_| cut())?;
        if size < 0 || pos + size as u64 > len {
            return Err(cut());
        }
        let mut value = vec![0u8; size as usize];
        r.read_exact(&mut value).map_err(|_| cut())?;
        match (&name[..], value.len()) {
            (b"dataWindow", 16) => {
                let i = |k: usize| i32::from_le_bytes([value[k], value[k + 1], value[k + 2], value[k + 3]]) as i64;
                window = Some((i(0), i(4), i(8), i(12)));
            }
            (b"chunkCount", 4) => {
                chunk_count = Some(u32::from_le_bytes([value[0], value[1], value[2], value[3]]) as u64)
            }
            (b"tiles", 9) => {
                let u = |k: usize| u32::from_le_bytes([value[k], value[k + 1], value[k + 2], value[k + 3]]) as u64;
                tiles = Some((u(0), u(4), value[8] & 0x0F));
            }
            (b"compression", 1) => compression = Some(value[0]),
            _ => {}
        }
    }
    let (Some(window), Some(compression)) = (window, compression) else {
        return Err("cannot decode: the OpenEXR header lacks dataWindow or compression".into());
    };
    Ok(ExrHeader {
        window,
        compression,
        chunk_count,
        tiles,
    })
}

/// The number of chunks (entries of the offset table): `chunkCount`, or derived from the data
/// window and the scan lines per chunk of the compression (or the tile size). `None` for
/// mip-mapped tiles, whose count depends on the levels (checked by their header only).
fn exr_chunks(h: &ExrHeader, tiled: bool) -> std::result::Result<Option<u64>, String> {
    let (x0, y0, x1, y1) = h.window;
    let c = h.compression;
    let lines: i64 = match c {
        0..=2 => 1,
        3 | 5 => 16,
        4 | 6..=8 => 32,
        9 => 256,
        _ => return Err(format!("cannot decode: unknown OpenEXR compression {c}")),
    };
    let (w, ht) = ((x1 - x0 + 1).max(0) as u64, (y1 - y0 + 1).max(0) as u64);
    Ok(match (h.chunk_count, tiled, h.tiles) {
        (Some(n), _, _) => Some(n),
        (None, false, _) => Some(ht.div_ceil(lines as u64)),
        (None, true, Some((tw, th, 0))) if tw > 0 && th > 0 => Some(w.div_ceil(tw) * ht.div_ceil(th)),
        // Mip-mapped tiles: the count depends on the levels; header only.
        (None, true, _) => None,
    })
}

/// Walks a JPEG's markers from SOI to its frame header (SOFn), and checks the file ends with
/// EOI (trailing zero bytes allowed).
fn jpeg_header(file: &mut std::fs::File, len: u64) -> std::result::Result<FrameHeader, String> {
    let io = |e: std::io::Error| format!("truncated or unreadable JPEG header: {e}");
    // The end first: a file cut short has no EOI.
    let tail_len = len.min(4096);
    let mut tail = vec![0u8; tail_len as usize];
    file.seek(SeekFrom::Start(len - tail_len))
        .and_then(|_| file.read_exact(&mut tail))
        .map_err(io)?;
    let end = tail.iter().rposition(|&b| b != 0).map_or(0, |k| k + 1);
    if end < 2 || tail[end - 2..end] != [0xFF, 0xD9] {
        return Err(format!(
            "truncated: the JPEG file ({len} bytes) does not end with an EOI marker"
        ));
    }
    let mut r = std::io::BufReader::new(&mut *file);
    r.seek(SeekFrom::Start(2)).map_err(io)?;
    let mut byte = [0u8; 1];
    loop {
        // A marker: 0xFF (any fill bytes), then its code.
        r.read_exact(&mut byte).map_err(io)?;
        if byte[0] != 0xFF {
            return Err(format!(
                "cannot decode: JPEG marker expected, found byte {:#04x}",
                byte[0]
            ));
        }
        let mut code = 0xFF;
        while code == 0xFF {
            r.read_exact(&mut byte).map_err(io)?;
            code = byte[0];
        }
        if code == 0xD8 || code == 0x01 || (0xD0..=0xD7).contains(&code) {
            continue;
        }
        if code == 0xD9 || code == 0xDA {
            return Err("cannot decode: the JPEG has no frame header (SOF) before its image data".into());
        }
        let mut l = [0u8; 2];
        r.read_exact(&mut l).map_err(io)?;
        let seg = u16::from_be_bytes(l) as i64;
        if seg < 2 {
            return Err("cannot decode: a JPEG segment of impossible length".into());
        }
        let sof = matches!(code, 0xC0..=0xCF) && !matches!(code, 0xC4 | 0xC8 | 0xCC);
        if sof {
            let mut h = [0u8; 6];
            r.read_exact(&mut h).map_err(io)?;
            let components = h[5];
            if !matches!(components, 1 | 3 | 4) {
                return Err(format!("cannot decode: a JPEG of {components} components"));
            }
            return Ok(FrameHeader {
                width: u16::from_be_bytes([h[3], h[4]]) as u32,
                height: u16::from_be_bytes([h[1], h[2]]) as u32,
                colour_channels: if components == 1 { 1 } else { 3 },
                bits: h[0],
                float: false,
                camera_raw: false,
            });
        }
        r.seek_relative(seg - 2).map_err(io)?;
    }
}

/// The frame error for frame `f` of `pass` (its exposure `e`'s file where it is bracketed).
fn frame_error(pass: &Pass, f: usize, e: usize, problem: String) -> LlsError {
    let problem = match &pass.bracket {
        Some(b) => format!("exposure {e} (time {}): {problem}", b.times[e]),
        None => problem,
    };
    LlsError::Frame {
        file: pass.exposure_files(f)[e].to_path_buf(),
        pass: pass.name.clone(),
        frame: f,
        problem,
    }
}

/// Checks every frame of the passes `pass_ids` of `capture` (their headers, in parallel; every
/// exposure of a bracket) before any work: size against the camera, colour and depth against
/// the first frame's; a bracket's frames are integer (8/16-bit). The first bad frame (in pass,
/// exposure and frame order) is the error. Returns the first frame's header (all frames share
/// its colour, depth and sample type), `None` when the passes hold no frame.
pub fn check_frames(capture: &Capture, pass_ids: &[usize]) -> Result<Option<FrameHeader>> {
    let (w, h) = (capture.camera.intrinsics.width, capture.camera.intrinsics.height);
    let mut first: Option<(FrameHeader, &Path)> = None;
    for &p in pass_ids {
        let pass = &capture.passes[p];
        let exposures = match &pass.bracket {
            Some(b) => &b.frames[..],
            None => std::slice::from_ref(&pass.frames),
        };
        for (e, files) in exposures.iter().enumerate() {
            let headers: Vec<std::result::Result<FrameHeader, String>> =
                files.par_iter().map(|path| read_header(path)).collect();
            for (f, hd) in headers.into_iter().enumerate() {
                let hd = hd.map_err(|problem| frame_error(pass, f, e, problem))?;
                let linear = capture.response == super::Response::Linear;
                check_header(&hd, (w, h), pass.bracket.is_some(), linear, &files[f], &mut first)
                    .map_err(|problem| frame_error(pass, f, e, problem))?;
            }
        }
    }
    Ok(first.map(|(h, _)| h))
}

/// One frame's header against the camera's size, a bracket's integer samples, a raw frame's
/// linear response (`linear_response`: the manifest's is `linear`) and the first frame's colour
/// and depth (`first`, set by the first frame checked).
fn check_header<'a>(
    hd: &FrameHeader,
    (w, h): (u32, u32),
    bracketed: bool,
    linear_response: bool,
    path: &'a Path,
    first: &mut Option<(FrameHeader, &'a Path)>,
) -> std::result::Result<(), String> {
    if hd.camera_raw && !linear_response {
        return Err("a camera raw frame is linear: the manifest's camera.response.kind must be \"linear\"".into());
    }
    if (hd.width, hd.height) != (w, h) {
        return Err(format!(
            "expected {w}×{h} pixels (the manifest's camera), found {}×{}",
            hd.width, hd.height
        ));
    }
    if bracketed && hd.float {
        return Err(format!(
            "a {} frame in an exposure bracket: brackets merge 8- or 16-bit frames (a float frame is HDR already)",
            hd.describe()
        ));
    }
    match first {
        None => *first = Some((*hd, path)),
        Some((h0, p0))
            if (h0.colour_channels, h0.bits, h0.float, h0.camera_raw)
                != (hd.colour_channels, hd.bits, hd.float, hd.camera_raw) =>
        {
            return Err(format!(
                "a {} frame, but {} is {}: every frame of a capture has the same channels and depth",
                hd.describe(),
                p0.display(),
                h0.describe()
            ))
        }
        Some(_) => {}
    }
    Ok(())
}

/// Checks a file the manifest names besides the frames (a response curve, a §8 photograph):
/// a regular file (a FIFO would block the reader).
pub fn check_input_file(manifest: &Path, field: &str, path: &Path) -> Result<u64> {
    regular_file(path).map_err(|p| LlsError::manifest(manifest, field, format!("{}: {p}", path.display())))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::capture::frames::{write_encoded, FrameFormat};

    #[test]
    fn headers_of_every_format_and_their_ends() {
        let d = tempfile::tempdir().unwrap();
        let (w, h) = (9, 7);
        let v = vec![0.5f32; w * h * 3];
        for (fmt, bits) in [
            (FrameFormat::Png8, 8),
            (FrameFormat::Png16, 16),
            (FrameFormat::Tiff16, 16),
            (FrameFormat::Jpeg, 8),
            (FrameFormat::Exr, 32),
        ] {
            let p = d.path().join(format!("f.{}", fmt.extension()));
            write_encoded(&p, w, h, &v, fmt).unwrap();
            let hd = read_header(&p).unwrap();
            assert_eq!(
                (hd.width, hd.height, hd.colour_channels, hd.bits),
                (9, 7, 3, bits),
                "{fmt:?}"
            );
            // Cut to half its length.
            let bytes = std::fs::read(&p).unwrap();
            std::fs::write(&p, &bytes[..bytes.len() / 2]).unwrap();
            if fmt != FrameFormat::Tiff16 {
                let e = read_header(&p).unwrap_err();
                assert!(e.contains("truncated"), "{fmt:?}: {e}");
            }
        }
        let e = read_header(d.path()).unwrap_err();
        assert!(e.contains("directory"), "{e}");
        let e = read_header(&d.path().join("nope.png")).unwrap_err();
        assert!(e.contains("not found"), "{e}");
        let long = d.path().join("x".repeat(5000) + ".png");
        let e = read_header(&long).unwrap_err();
        assert!(e.contains("too long"), "{e}");
        let g = d.path().join("g.png");
        image::GrayImage::new(9, 7).save(&g).unwrap();
        assert_eq!(read_header(&g).unwrap().colour_channels, 1);
    }
}
