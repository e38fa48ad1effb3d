//! The fit's memory plan (issue 25 §1: any size on one machine): its peak bytes as a function of
//! the image and band size, the passes, the frames in flight and the cores, and the horizontal
//! bands an image is split into to stay under a budget (`lls fit --max-memory`).
//!
//! Not in the paper (§4.2 only says the trace is read frame by frame). The sizes are those of
//! `accumulate` (per pass: the near-diffuse window and the three moments, f32 × 3 channels each,
//! 48 bytes; the residual's bins, f16 × 3 channels, 6 bytes a bin; the status byte; the running
//! fields, 64 bytes, one buffer for every pass), of the maps (`fit::pixel::PixelMaps`) and of
//! the decoders' ring (`fit::stream`: the batch and two frames per decoder; frame f in slot f
//! mod the ring's length, each slot counted at the largest of its frames, a decoded band — the
//! rows that frame's windows reach in the band, [`FitShape::frame_reach`], or, where the format
//! cannot skip the rows above a band, the frame from its top — plus each decoder's file buffer). A band's fit holds its own state; once fitted, its maps are
//! written (`maps::io::MapsWriter`: the band's encoded rows and previews, [`FitShape::output_bytes`])
//! and dropped, so what is held across bands is 1 bit a pixel of validity (the previews'
//! scales), the laser's heights (10 bytes a pixel; the first band also holds each pass's look
//! at the laser, the later passes' after they streamed) and, where the calibration strip's band is not
//! the top one, that band's maps until its turn.
//! The plan is checked against the measured peak of whole-image fits (`tests` and
//! `docs/scale.md`).

use super::frame_span::FrameReach;
use crate::{LlsError, Result};

/// Bytes per pixel of one pass's accumulated state: window integrals, bins, status.
pub fn pass_state_bytes(bins: usize) -> u64 {
    48 + 6 * bins as u64 + 1
}

/// Bytes per pixel of the running fields (one buffer, reused by each pass).
pub const RUNNING_BYTES: u64 = super::accumulate::RUNNING_BYTES;

/// What the process holds besides the per-pixel state and the frames: the binary, the tables,
/// the threads' stacks and working space (measured: the peak of small fits less their state).
pub const FIXED_BYTES: u64 = 160 << 20;

/// How a frame's rows can be read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RowAccess {
    /// Any band of rows on its own (TIFF strips, a JPEG's restart intervals).
    Band,
    /// From the top down to the band's last row (a baseline JPEG without restart markers, PNG).
    FromTop,
    /// Only whole (OpenEXR, progressive JPEG, other TIFF layouts, camera raw).
    Whole,
}

impl RowAccess {
    /// The name `fit.toml` and the fit's output use.
    pub fn name(self) -> &'static str {
        match self {
            RowAccess::Band => "band",
            RowAccess::FromTop => "from the top",
            RowAccess::Whole => "whole",
        }
    }
}

/// The shape of a fit: what its memory depends on.
#[derive(Clone, Debug)]
pub struct FitShape {
    /// Width and height of the rectangle fitted (the image, or `--tile`).
    pub width: usize,
    /// See [`FitShape::width`].
    pub height: usize,
    /// Height of the frames (rows a whole decode holds).
    pub frame_height: usize,
    /// Passes fitted.
    pub passes: usize,
    /// Bins of the residual trace.
    pub bins: usize,
    /// Frames decoded and held at once: the batch and two per decoder.
    pub frames_in_flight: usize,
    /// Decoder threads (cores).
    pub decoders: usize,
    /// Bytes of one decoded sample (1: 8-bit, 2: 16-bit, 4: float).
    pub sample_bytes: usize,
    /// Bytes of one frame's file (each decoder reads a JPEG's whole file into a buffer).
    pub file_bytes: u64,
    /// How the frames' rows can be read.
    pub access: RowAccess,
    /// Maps of the optional kinds held: two-pass normals, laser (displacement and its normals,
    /// and the look at each pass), translucency.
    pub normals: bool,
    /// See [`FitShape::normals`].
    pub laser: bool,
    /// See [`FitShape::normals`].
    pub translucency: bool,
    /// The calibration strip's first row, from the rectangle's top (negative: above it); the
    /// band holding it is fitted first, and streams the strip's rows too.
    pub strip_top: isize,
    /// The strip's rows.
    pub strip_rows: usize,
    /// Whether the first band streams the noise sample's rows too (`fit::residual_noise`:
    /// rows spread over the whole image).
    pub noise_sample: bool,
    /// The most image rows one frame's windows reach (`fit::frame_span::most_rows`; the
    /// frame's height where unknown): a frame read by band is decoded over no more rows.
    pub window_rows: usize,
    /// Per pass fitted, what each frame's windows reach (`fit::frame_span::frame_reach`: rows
    /// 0, a frame never decoded). Empty: every one of the [`FitShape::frames_in_flight`] slots
    /// counted at [`FitShape::window_rows`].
    pub frame_reach: Vec<Vec<FrameReach>>,
}

impl FitShape {
    /// Bytes per pixel of the maps (and the roughness before the refit) of a fit of this shape.
    pub fn maps_bytes(&self) -> u64 {
        // ρ_d, ρ_s, α, α before the refit, residual, mask.
        let mut b = 12 + 12 + 4 + 4 + 4 + 4;
        b += if self.normals || self.laser { 12 } else { 0 };
        b += if self.laser { 4 + 12 } else { 0 };
        b += if self.translucency { 12 } else { 0 };
        b
    }

    /// Bytes per pixel of a band's output while it is written: its EXR rows encoded (RLE: at
    /// most the samples), the mask as floats, the streamed previews' rows, its validity and,
    /// with the displacement, the mesh's surface points.
    pub fn output_bytes(&self) -> u64 {
        let exr = self.maps_bytes() - 4; // the maps but the roughness before the refit
        let previews = if self.normals || self.laser { 9 } else { 6 };
        let mesh = if self.laser { 32 } else { 0 };
        exr + 4 + previews + 1 + mesh
    }

    /// The peak bytes of the fit in bands of `band_rows` rows (a whole-image fit where
    /// `band_rows` ≥ the height).
    pub fn peak_bytes(&self, band_rows: usize) -> u64 {
        let w = self.width as u64;
        let rows = band_rows.clamp(1, self.height.max(1));
        let band = rows as u64;
        let banded = rows < self.height;
        let maps = self.maps_bytes();
        // The strip's band (the first fitted) decodes the strip's rows too.
        let top = self.strip_top.clamp(0, self.height as isize - 1) as usize;
        let strip_band = top / rows * rows;
        let (lo, hi) = (strip_band as isize, (strip_band + rows) as isize);
        let strip_span = (hi.max(self.strip_top + self.strip_rows as isize) - lo.min(self.strip_top)) as usize;
        // The first band may also stream the noise sample's rows, spread over the whole image.
        let span = if self.noise_sample {
            self.frame_height
        } else {
            strip_span.max(rows)
        };
        let first = self.band_peak(rows, span);
        let (look, streaming, later, kept) = self.laser_bytes(rows);
        if !banded {
            // The whole image's maps written whole (`maps::io::write_maps`), within the state's
            // bytes freed (measured).
            return FIXED_BYTES + look.max(streaming + first + later);
        }
        // Across bands: the validity bits; the strip's band's maps until its turn.
        let held = w * self.height as u64 / 8 + WRITER_BYTES;
        let stashed = if strip_band > 0 { w * band * maps } else { 0 };
        let others = stashed + self.band_peak(rows, rows);
        FIXED_BYTES + look.max((held + streaming + first + later).max(held + kept + others))
    }

    /// The laser's bytes (`fit::laser`; 0 without one), with the first band's decoded rows
    /// spanning `rows`: a look at a pass (its windows, 65 bytes a pixel of the whole image, and
    /// the decoders' ring); what the first band holds while its passes stream (the first pass's
    /// reading and heights, 19 bytes a pixel); what it holds besides after them, with more than
    /// one pass (each later pass's look, and its reading, 13 bytes a pixel); what the later bands
    /// hold (the heights and the first pass's placement, 10 bytes a pixel).
    fn laser_bytes(&self, rows: usize) -> (u64, u64, u64, u64) {
        if !self.laser {
            return (0, 0, 0, 0);
        }
        let px = self.width as u64 * self.height as u64;
        let look = px * 65 + self.ring(rows);
        let later = if self.passes > 1 { look + px * 13 } else { 0 };
        (look, px * 19, later, px * 10)
    }

    /// The decoders' ring when each frame's decoded rows span `span` rows: the largest of the
    /// passes' (each pass streams with a ring of its own, `fit::stream`).
    fn ring(&self, span: usize) -> u64 {
        let w = self.width.max(1) as u64;
        let row = w * 3 * self.sample_bytes as u64;
        let whole_frame = row * self.frame_height as u64;
        let uniform = [vec![
            FrameReach {
                rows: self.window_rows.max(1),
            };
            self.frames_in_flight
        ]];
        let reach = if self.frame_reach.is_empty() {
            &uniform[..]
        } else {
            &self.frame_reach[..]
        };
        let slots = reach.iter().map(|r| self.slot_rows(span, r)).max().unwrap_or(0);
        let mut ring = slots * row + self.decoders as u64 * self.file_bytes;
        if self.access == RowAccess::Whole {
            // The `image` crate decodes into a frame of its own (and the ring's slot still
            // holds its last one).
            ring += self.decoders as u64 * whole_frame * 2;
        }
        ring
    }

    /// The rows a pass's ring holds, its frames' windows reaching `reach`: frame f goes to slot
    /// f mod the ring's length (the frames in flight, at most the pass's frames), and a slot
    /// keeps the largest frame it has decoded (its buffer is reused, never shrunk), so each
    /// slot counts the most rows of the frames it holds.
    fn slot_rows(&self, span: usize, reach: &[FrameReach]) -> u64 {
        let len = self.frames_in_flight.clamp(1, reach.len().max(1));
        let mut slots = vec![0u64; len];
        for (f, &r) in reach.iter().enumerate() {
            let s = &mut slots[f % len];
            *s = (*s).max(self.decoded_rows(span, r));
        }
        slots.iter().sum()
    }

    /// The rows one frame whose windows reach `reach` holds when the band's decoded rows span
    /// `span`: where the format reads bands, those rows within the span in whole strips or rows
    /// of blocks, with a margin of a row of blocks either side; else the frame (from its top).
    /// 0 for a frame no window reaches (not decoded).
    fn decoded_rows(&self, span: usize, reach: FrameReach) -> u64 {
        if reach.rows == 0 {
            return 0;
        }
        let rows = match self.access {
            RowAccess::Band => (span.min(reach.rows) + 64).min(self.frame_height),
            _ => self.frame_height,
        };
        rows as u64
    }

    /// The peak of one band of `rows` rows whose frames' decoded rows span `span`: streaming
    /// (state, running fields, ring), the per-pixel stage (state and maps), then writing it.
    fn band_peak(&self, rows: usize, span: usize) -> u64 {
        let px = self.width as u64 * rows as u64;
        let state = self.passes as u64 * pass_state_bytes(self.bins);
        let maps = self.maps_bytes();
        let streaming = px * (state + RUNNING_BYTES) + self.ring(span);
        let per_pixel = px * (state + maps);
        let write = px * (maps + self.output_bytes());
        streaming.max(per_pixel).max(write)
    }
}

/// The band writer's own buffers (`maps::io::MapsWriter`): a 1 MB buffer per file and the PNG
/// encoders' state.
pub const WRITER_BYTES: u64 = 24 << 20;

/// A memory plan: the budget, where it came from, and the bands that keep the fit under it.
#[derive(Clone, Debug)]
pub struct MemoryPlan {
    /// The budget, bytes.
    pub budget_bytes: u64,
    /// How the budget was set (`--max-memory 8G`, or the share of the machine's memory).
    pub budget_source: String,
    /// Bands the image is fitted in (1: whole).
    pub bands: usize,
    /// Rows per band (the last band may have fewer).
    pub band_rows: usize,
    /// The planned peak, bytes.
    pub peak_bytes: u64,
    /// How the frames' rows are read.
    pub access: RowAccess,
}

/// The plan for `shape` under `budget` bytes (from `source`): one band if the whole fit fits,
/// else the fewest bands of equal height that do; an error naming `--max-memory` where no band
/// of 16 rows or more fits.
pub fn plan(shape: &FitShape, budget_bytes: u64, source: &str) -> Result<MemoryPlan> {
    let h = shape.height.max(1);
    let done = |bands: usize, rows: usize| MemoryPlan {
        budget_bytes,
        budget_source: source.to_string(),
        bands,
        band_rows: rows,
        peak_bytes: shape.peak_bytes(rows),
        access: shape.access,
    };
    if shape.peak_bytes(h) <= budget_bytes {
        return Ok(done(1, h));
    }
    let min_rows = 16.min(h);
    if shape.peak_bytes(min_rows) > budget_bytes {
        return Err(LlsError::setting(
            "max-memory",
            format!(
                "{} is too little for this {}×{} fit: bands of {min_rows} rows need {} (give more, or fit tiles with --tile)",
                mb(budget_bytes),
                shape.width,
                shape.height,
                mb(shape.peak_bytes(min_rows)),
            ),
        ));
    }
    // The largest band that fits (the peak grows with the band), then equal bands.
    let (mut lo, mut hi) = (min_rows, h);
    while hi - lo > 1 {
        let mid = (lo + hi) / 2;
        if shape.peak_bytes(mid) <= budget_bytes {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let bands = h.div_ceil(lo);
    Ok(done(bands, h.div_ceil(bands)))
}

/// `n` bytes in MB, as the fit's output states sizes.
pub fn mb(n: u64) -> String {
    format!("{} MB", n >> 20)
}

/// A size with an optional unit (`8G`, `8GB`, `512M`, `2048MiB`, bytes without one): bytes.
pub fn parse_size(text: &str) -> Option<u64> {
    let t = text.trim();
    let split = t.find(|c: char| !(c.is_ascii_digit() || c == '.')).unwrap_or(t.len());
    let (num, unit) = t.split_at(split);
    let v: f64 = num.parse().ok()?;
    let scale = match unit.trim().to_ascii_uppercase().as_str() {
        "" | "B" => 1u64,
        "K" | "KB" | "KIB" => 1 << 10,
        "M" | "MB" | "MIB" => 1 << 20,
        "G" | "GB" | "GIB" => 1 << 30,
        "T" | "TB" | "TIB" => 1 << 40,
        _ => return None,
    };
    (v.is_finite() && v > 0.0).then_some((v * scale as f64) as u64)
}

/// The share of the machine's memory a fit plans for by default.
pub const DEFAULT_SHARE: f64 = 0.6;

/// The default budget and how it was set: [`DEFAULT_SHARE`] of the machine's memory (Linux
/// `MemTotal`, or a cgroup's limit where lower), or 8 GB where neither can be read.
pub fn default_budget() -> (u64, String) {
    match crate::machine::memory_bytes() {
        Some(m) => {
            let b = (m as f64 * DEFAULT_SHARE) as u64;
            (b, format!("{:.0} % of this machine's {}", DEFAULT_SHARE * 100.0, mb(m)))
        }
        None => (8 << 30, "8 GB (this machine's memory could not be read)".into()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shape(w: usize, h: usize, access: RowAccess) -> FitShape {
        FitShape {
            width: w,
            height: h,
            frame_height: h,
            passes: 2,
            bins: 12,
            frames_in_flight: 20,
            decoders: 2,
            sample_bytes: 1,
            file_bytes: (w * h) as u64,
            access,
            normals: true,
            laser: false,
            translucency: false,
            strip_top: 0,
            strip_rows: 0,
            noise_sample: false,
            window_rows: h,
            frame_reach: Vec::new(),
        }
    }

    #[test]
    fn sizes_parse_with_units() {
        assert_eq!(parse_size("8G"), Some(8 << 30));
        assert_eq!(parse_size("8GB"), Some(8 << 30));
        assert_eq!(parse_size("512m"), Some(512 << 20));
        assert_eq!(parse_size("1.5G"), Some(3 << 29));
        assert_eq!(parse_size("1000"), Some(1000));
        for bad in ["", "G", "8X", "-1G", "0"] {
            assert_eq!(parse_size(bad), None, "{bad}");
        }
    }

    /// The measured peaks of whole fits (`docs/scale.md`: 2109 MB at 3072×2048 × 2 × 400, JPEG)
    /// lie under the plan, and not far under it.
    #[test]
    fn the_plan_bounds_the_measured_peak() {
        let p = shape(3072, 2048, RowAccess::FromTop).peak_bytes(2048) >> 20;
        assert!((2109..=2109 * 5 / 4).contains(&p), "{p} MB");
    }

    /// Each slot of the ring is counted at the largest frame it holds (frame f in slot f mod the
    /// ring's length), not every slot at the widest frame.
    #[test]
    fn the_ring_counts_each_slot_at_the_frames_it_holds() {
        let reach = |rows: &[usize]| rows.iter().map(|&rows| FrameReach { rows }).collect();
        let s = FitShape {
            frames_in_flight: 4,
            decoders: 1,
            file_bytes: 0,
            window_rows: 900,
            // Six frames in a ring of four: slots {0, 4}, {1, 5}, {2}, {3}; frame 5 is never
            // decoded. A second pass of three frames: a ring of three.
            frame_reach: vec![reach(&[100, 900, 300, 50, 200, 0]), reach(&[10, 700, 700])],
            ..shape(100, 1000, RowAccess::Band)
        };
        let row = 100 * 3;
        // Whole band spans: (200 + 64) + (900 + 64) + (300 + 64) + (50 + 64) rows in the first
        // pass's ring, the largest; the second's 74 + 2 × 764.
        assert_eq!(s.ring(1000), (264 + 964 + 364 + 114) * row);
        // A band of 250 rows: each frame's rows within it.
        assert_eq!(s.ring(250), (264 + 314 + 314 + 114) * row);
        // The whole-frame counting (every slot at the widest frame) is not this.
        let uniform = FitShape {
            frame_reach: Vec::new(),
            ..s.clone()
        };
        assert_eq!(uniform.ring(1000), 4 * 964 * row);
        // Read from the top, each decoded frame is whole; frame 5 is still never decoded.
        let top = FitShape {
            access: RowAccess::FromTop,
            ..s.clone()
        };
        assert_eq!(top.ring(250), 4 * 1000 * row);
        let top = FitShape {
            frame_reach: vec![reach(&[0, 900, 0, 50, 0, 0])],
            ..top
        };
        assert_eq!(top.ring(250), 2 * 1000 * row);
    }

    #[test]
    fn bands_keep_the_peak_under_the_budget() {
        let s = shape(14204, 10652, RowAccess::Band);
        let whole = s.peak_bytes(10652);
        assert!(whole > 40 << 30, "{}", whole >> 20);
        let p = plan(&s, 12 << 30, "test").unwrap();
        assert!(p.bands > 1 && p.peak_bytes <= 12 << 30 && p.band_rows * p.bands >= 10652);
        // One band fewer would not fit.
        assert!(s.peak_bytes(10652_usize.div_ceil(p.bands - 1)) > 12 << 30);
        // The maps are written band by band: 150 MP fit under 8 GB, in bands of no more than
        // the budget's share, and far fewer than a plan holding the whole image's maps.
        let p8 = plan(&s, 8 << 30, "test").unwrap();
        assert!(p8.peak_bytes <= 8 << 30 && p8.bands < 64, "{} bands", p8.bands);
        // A budget under the fixed bytes and a band of 16 rows is an error naming the flag.
        let e = plan(&s, 100 << 20, "test").unwrap_err().to_string();
        assert!(e.contains("max-memory") && e.contains("16 rows"), "{e}");
        // Holding the strip's band until its turn costs a band's maps.
        let below = FitShape {
            strip_top: 5000,
            ..s.clone()
        };
        assert!(below.peak_bytes(1000) > s.peak_bytes(1000));
        // The strip's band decodes the strip's rows too.
        let tall = FitShape {
            strip_rows: 8000,
            ..s.clone()
        };
        assert!(tall.peak_bytes(1000) > s.peak_bytes(1000));
        // A frame read by band holds only the rows its windows reach: the strip's band decodes
        // the 8000 rows of its span from each frame, and a sweep whose windows span 2000 rows of
        // a frame holds 2000 of them (each with the same margin of a row of blocks).
        let narrow = FitShape {
            window_rows: 2000,
            ..tall.clone()
        };
        let ring_rows = |s: &FitShape| (s.peak_bytes(1000) - narrow.peak_bytes(1000)) / (14204 * 3 * 20);
        assert_eq!(ring_rows(&tall), 8000 - 2000);
        let from_top = |s: &FitShape| FitShape {
            access: RowAccess::FromTop,
            ..s.clone()
        };
        assert_eq!(from_top(&narrow).peak_bytes(1000), from_top(&tall).peak_bytes(1000));
        // The noise sample's rows make the first band's frames span the frame.
        let sampled = FitShape {
            noise_sample: true,
            ..narrow.clone()
        };
        assert_eq!(sampled.peak_bytes(1000), narrow.peak_bytes(1000));
        assert!(
            FitShape {
                noise_sample: true,
                ..s.clone()
            }
            .peak_bytes(1000)
                > s.peak_bytes(1000)
        );
        // A budget the whole fit fits is one band.
        let small = shape(640, 480, RowAccess::Whole);
        assert_eq!(plan(&small, 8 << 30, "test").unwrap().bands, 1);
    }
}
