//! What a task of a plan asks Slurm for: memory, cores and time, from the fit's memory plan
//! (`docs/scale.md` *Sizing a capture*). The memory estimate is one function,
//! [`fit_peak_bytes`], fitted to `lls fit`'s measured peak RSS (`fit.toml`'s `peak_rss_mb`);
//! the time is a generous bound (the tasks are killed at it), to be overridden with `--time`
//! where a site knows its nodes.

use super::{PlanSettings, PlannedCapture};
use crate::capture::PixelRect;

/// Fixed part of a fit's peak: the binary, the tables, the threads' working space (bytes;
/// measured 22.4 MiB, docs/scale.md *Sizing a capture*).
pub const FIT_BASE_BYTES: u64 = 24 << 20;
/// Per fitted pixel: both passes' integrals and bins, the maps, the registration (bytes;
/// measured 295 B/px between a whole fit and a tile of one capture).
pub const FIT_BYTES_PER_PIXEL: u64 = 295;
/// Frames of the decoders' ring besides those per decoder thread: the batch (`lls fit --batch`,
/// 16; `fit/stream.rs`).
pub const RING_BATCH: u64 = 16;
/// Decoded frames' worth per decoder thread: two spare frames of the ring, the file buffer and
/// what else scales with the frame (measured 24 frames in all on 2 threads).
pub const RING_PER_THREAD: u64 = 4;

/// Bytes a decoded frame's sample takes, from the frame file's extension: 8-bit JPEG 1, EXR
/// (f32) 4, anything else (TIFF, PNG: possibly 16-bit) 2.
pub fn sample_bytes(frame: &std::path::Path) -> u64 {
    let ext = frame
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    match ext.as_str() {
        "jpg" | "jpeg" => 1,
        "exr" => 4,
        _ => 2,
    }
}

/// The peak resident memory of `lls fit --tile` of `tile_pixels` pixels of a `width`×`height`
/// capture whose decoded samples take `sample_bytes`, on `threads` decoder threads:
/// 24 MiB + 295 B × tile pixels + (16 + 4 × threads) frames × width × height × 3 × sample bytes.
pub fn fit_peak_bytes(width: u32, height: u32, tile_pixels: u64, sample_bytes: u64, threads: u64) -> u64 {
    let frame = width as u64 * height as u64 * 3 * sample_bytes;
    FIT_BASE_BYTES + FIT_BYTES_PER_PIXEL * tile_pixels + (RING_BATCH + RING_PER_THREAD * threads) * frame
}

/// A Slurm request: `--mem` (MB), `--cpus-per-task`, `--time` (minutes).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Resources {
    /// `--mem`, megabytes.
    pub mem_mb: u64,
    /// `--cpus-per-task`.
    pub cpus: usize,
    /// `--time`, minutes.
    pub time_min: u64,
}

impl Resources {
    /// `--time` as Slurm writes it, `D-HH:MM:00` or `HH:MM:00`.
    pub fn time_arg(&self) -> String {
        let (d, h, m) = (self.time_min / 1440, self.time_min / 60 % 24, self.time_min % 60);
        match d {
            0 => format!("{h:02}:{m:02}:00"),
            _ => format!("{d}-{h:02}:{m:02}:00"),
        }
    }
}

/// A task's time bound (minutes): 10 minutes of start-up and tables, plus 3 × (decoding every
/// pass's frames down to the tile's last row at 50 MP/s per core, and 20 µs of one core per
/// pixel and pass for the estimates); at least 10 minutes.
pub fn fit_time_min(c: &PlannedCapture, tile: &PixelRect, cpus: usize) -> u64 {
    let rows = (tile.y0 + tile.height) as f64;
    let frames: usize = c.frames.iter().sum();
    let decode_s = frames as f64 * c.size.0 as f64 * rows / (50e6 * cpus as f64);
    let pixel_s = tile.len() as f64 * c.frames.len() as f64 * 20e-6 / cpus as f64;
    (10.0 + 3.0 * (decode_s + pixel_s) / 60.0).ceil() as u64
}

/// What every task of the array asks for: the largest tile's need (one array, one request),
/// memory with a quarter more as margin, rounded up to 64 MB.
pub fn task_resources(captures: &[PlannedCapture], s: &PlanSettings) -> Resources {
    let cpus = s.cpus_per_task.max(1);
    let mut mem = 0u64;
    let mut time = 10u64;
    for c in captures {
        for t in &c.tiles {
            mem = mem.max(fit_peak_bytes(
                c.size.0,
                c.size.1,
                t.len() as u64,
                c.sample_bytes,
                cpus as u64,
            ));
            time = time.max(fit_time_min(c, t, cpus));
        }
    }
    Resources {
        mem_mb: s.mem_mb.unwrap_or_else(|| round_mb(mem + mem / 4)),
        cpus,
        time_min: s.time_min.unwrap_or(time),
    }
}

/// What each merge asks for: every tile's maps and the merged maps held together (≤ 64 B/px
/// each, `docs/scale.md`) over the largest capture, plus the base; one core, 10 minutes plus a
/// minute per 20 megapixels.
pub fn merge_resources(captures: &[PlannedCapture], _s: &PlanSettings) -> Resources {
    let px = captures
        .iter()
        .map(|c| c.size.0 as u64 * c.size.1 as u64)
        .max()
        .unwrap_or(0);
    let mem = FIT_BASE_BYTES + 2 * 64 * px;
    Resources {
        mem_mb: round_mb(mem + mem / 4),
        cpus: 1,
        time_min: 10 + px / 20_000_000,
    }
}

/// Bytes → megabytes, rounded up to a multiple of 64.
fn round_mb(bytes: u64) -> u64 {
    bytes.div_ceil(64 << 20) * 64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_estimate_grows_with_the_tile_and_the_frame() {
        let whole = fit_peak_bytes(3072, 2048, 3072 * 2048, 1, 2);
        let quarter = fit_peak_bytes(3072, 2048, 3072 * 512, 1, 2);
        assert_eq!(whole - quarter, FIT_BYTES_PER_PIXEL * 3072 * 1536);
        assert!(fit_peak_bytes(3072, 2048, 3072 * 512, 2, 2) > quarter);
        assert_eq!(round_mb(1), 64);
        assert_eq!(round_mb(64 << 20), 64);
    }

    #[test]
    fn times_are_written_as_slurm_reads_them() {
        let r = |time_min| Resources {
            mem_mb: 1,
            cpus: 1,
            time_min,
        };
        assert_eq!(r(90).time_arg(), "01:30:00");
        assert_eq!(r(1441).time_arg(), "1-00:01:00");
    }
}
