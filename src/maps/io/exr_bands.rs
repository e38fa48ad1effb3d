//! Float OpenEXR maps written band by band and read back row by row (issue 25 §1: a fit in
//! bands writes each band's rows as it is fitted, so no map of the whole image is held).
//!
//! Scanline blocks of one row, RLE (as [`super::exr`]'s whole-image files, which are tiled):
//! the header and a zeroed offset table first, then each row's compressed block in increasing
//! order, then the offset table written over the zeros — the layout of the `exr` crate's own
//! chunk writer (`exr::block::write`), whose set-up it keeps private. The file is a temporary
//! sibling until [`ExrBands::finish`] renames it into place; dropped unfinished, it is removed.

use crate::{LlsError, Result};
use exr::block::{BlockIndex, UncompressedBlock};
use exr::math::Vec2;
use exr::meta::attribute::{ChannelDescription, LineOrder, SampleType, Text};
use exr::meta::header::Header;
use exr::meta::{BlockDescription, MetaData};
use rayon::prelude::*;
use std::io::{Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// An OpenEXR file of `width` × `height` f32 samples being written a band of rows at a time.
pub struct ExrBands {
    path: PathBuf,
    tmp: PathBuf,
    out: Option<std::io::BufWriter<std::fs::File>>,
    headers: exr::meta::Headers,
    /// The input's channel of each of the file's channels (the file sorts them by name).
    order: Vec<usize>,
    width: usize,
    height: usize,
    next_row: usize,
    offsets: Vec<u64>,
    table_at: u64,
    pos: u64,
}

fn err(path: &Path, what: &str, e: impl std::fmt::Display) -> LlsError {
    LlsError::Image {
        file: path.to_path_buf(),
        problem: format!("{what}: {e}"),
    }
}

impl ExrBands {
    /// Starts `path` (a temporary sibling) for channels `names` (interleaved in that order in
    /// the rows given to [`ExrBands::write_rows`]).
    pub fn create(path: &Path, width: usize, height: usize, names: &[&str]) -> Result<Self> {
        let mut sorted: Vec<usize> = (0..names.len()).collect();
        sorted.sort_by_key(|&c| names[c]);
        let channels = sorted
            .iter()
            .map(|&c| ChannelDescription::named(Text::from(names[c]), SampleType::F32))
            .collect();
        let header = Header::new(Text::from("main"), (width, height), channels).with_encoding(
            exr::compression::Compression::RLE,
            BlockDescription::ScanLines,
            LineOrder::Increasing,
        );
        let mut headers = exr::meta::Headers::new();
        headers.push(header);
        let mut head = Vec::new();
        let fail = |e: exr::error::Error| err(path, "cannot encode OpenEXR", e);
        let req = MetaData::validate(&headers, true).map_err(fail)?;
        exr::meta::magic_number::write(&mut head).map_err(fail)?;
        req.write(&mut head).map_err(fail)?;
        Header::write_all(&headers, &mut head, req.has_multiple_layers).map_err(fail)?;
        let table_at = head.len() as u64;
        let chunks = headers[0].chunk_count;
        head.resize(head.len() + 8 * chunks, 0);
        let tmp = crate::atomic::temp_sibling(path);
        let file = std::fs::File::create(&tmp).map_err(|e| LlsError::io(path, e))?;
        let mut w = ExrBands {
            path: path.to_path_buf(),
            tmp,
            out: Some(std::io::BufWriter::with_capacity(1 << 20, file)),
            headers,
            order: sorted,
            width,
            height,
            next_row: 0,
            offsets: vec![0; chunks],
            table_at,
            pos: 0,
        };
        w.put(&head)?;
        Ok(w)
    }

    fn put(&mut self, bytes: &[u8]) -> Result<()> {
        let out = self.out.as_mut().expect("open until finished");
        out.write_all(bytes).map_err(|e| LlsError::io(&self.path, e))?;
        self.pos += bytes.len() as u64;
        Ok(())
    }

    /// Appends the next rows: `values` holds whole rows of the channels interleaved.
    pub fn write_rows(&mut self, values: &[f32]) -> Result<()> {
        let (w, c) = (self.width, self.order.len());
        let rows = values.len() / (w * c).max(1);
        if rows * w * c != values.len() || self.next_row + rows > self.height {
            return Err(err(
                &self.path,
                "cannot encode OpenEXR",
                format!(
                    "{} samples are not whole rows below row {}",
                    values.len(),
                    self.next_row
                ),
            ));
        }
        let y0 = self.next_row;
        let (order, headers) = (&self.order, &self.headers);
        let blocks: Vec<std::result::Result<Vec<u8>, exr::error::Error>> = (0..rows)
            .into_par_iter()
            .map(|r| {
                let row = &values[r * w * c..(r + 1) * w * c];
                let mut data = Vec::with_capacity(w * c * 4);
                for &ch in order {
                    data.extend((0..w).flat_map(|x| row[x * c + ch].to_ne_bytes()));
                }
                let block = UncompressedBlock {
                    index: BlockIndex {
                        layer: 0,
                        pixel_position: Vec2(0, y0 + r),
                        pixel_size: Vec2(w, 1),
                        level: Vec2(0, 0),
                    },
                    data,
                };
                let mut bytes = Vec::new();
                block.compress_to_chunk(headers)?.write(&mut bytes, 1)?;
                Ok(bytes)
            })
            .collect();
        for (r, b) in blocks.into_iter().enumerate() {
            let b = b.map_err(|e| err(&self.path, "cannot encode OpenEXR", e))?;
            self.offsets[y0 + r] = self.pos;
            self.put(&b)?;
        }
        self.next_row += rows;
        Ok(())
    }

    /// Writes the offset table and renames the file into place; fails unless every row was
    /// written.
    pub fn finish(mut self) -> Result<()> {
        if self.next_row != self.height {
            return Err(err(
                &self.path,
                "cannot encode OpenEXR",
                format!("{} of {} rows written", self.next_row, self.height),
            ));
        }
        let mut out = self.out.take().expect("open until finished");
        let table: Vec<u8> = self.offsets.iter().flat_map(|o| o.to_le_bytes()).collect();
        let io = |e| LlsError::io(&self.path, e);
        out.seek(SeekFrom::Start(self.table_at)).map_err(io)?;
        out.write_all(&table).map_err(io)?;
        out.flush().map_err(io)?;
        drop(out);
        std::fs::rename(&self.tmp, &self.path).map_err(io)
    }
}

impl Drop for ExrBands {
    fn drop(&mut self) {
        if self.out.take().is_some() {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Reads the channels `names` of the single-layer f32 EXR `path` row by row, top to bottom:
/// `row(y, samples)` with the channels interleaved in `names`' order.
pub fn read_rows(path: &Path, names: &[&str], mut row: impl FnMut(usize, &[f32]) -> Result<()>) -> Result<()> {
    use exr::block::chunk::Chunk;
    use exr::block::reader::ChunksReader;
    let fail = |e: exr::error::Error| super::maps_err(path, format!("cannot read OpenEXR: {e}"));
    let file = std::fs::File::open(path).map_err(|e| LlsError::io(path, e))?;
    let reader = exr::block::read(std::io::BufReader::new(file), false).map_err(fail)?;
    let header = reader.headers()[0].clone();
    let list = &header.channels.list;
    let at: Vec<usize> = names
        .iter()
        .map(|n| {
            let found = list
                .iter()
                .position(|c| c.name.eq(n) && c.sample_type == SampleType::F32);
            found.ok_or_else(|| super::maps_err(path, format!("no f32 channel `{n}`")))
        })
        .collect::<Result<_>>()?;
    let w = header.layer_size.width();
    let chunks = reader.all_chunks(false).map_err(fail)?;
    let meta = chunks.meta_data().clone();
    // The blocks in file order (increasing rows for the files `ExrBands` writes).
    let mut pending: std::collections::BTreeMap<usize, Vec<f32>> = Default::default();
    let mut next = 0usize;
    for chunk in chunks {
        let chunk: Chunk = chunk.map_err(fail)?;
        let block = UncompressedBlock::decompress_chunk(chunk, &meta, false).map_err(fail)?;
        let (y0, lines) = (block.index.pixel_position.y(), block.index.pixel_size.height());
        if block.index.pixel_size.width() != w {
            return Err(super::maps_err(path, "tiled files are read whole, not by rows"));
        }
        let sample = |k: usize| f32::from_ne_bytes(block.data[4 * k..4 * k + 4].try_into().expect("4 bytes"));
        for l in 0..lines {
            let mut out = vec![0.0f32; w * names.len()];
            for (c, &ch) in at.iter().enumerate() {
                let base = (l * list.len() + ch) * w;
                for x in 0..w {
                    out[x * names.len() + c] = sample(base + x);
                }
            }
            pending.insert(y0 + l, out);
        }
        while let Some(r) = pending.remove(&next) {
            row(next, &r)?;
            next += 1;
        }
    }
    Ok(())
}
