//! The frames of a pass, decoded once each and handed over in order (paper §4.2: the trace
//! I_{u,v}(t) is read frame by frame; nothing holds the W×H×N stack).
//!
//! Decoding runs ahead of the accumulation (issue 6: the fit at the speed of decoding). One
//! decoder thread per core takes the next frame as soon as it is free, into a ring of reused
//! frame buffers (the batch and two more per decoder); the consumer takes the frames a batch at
//! a time, in frame order, while the decoders go on into the rest of the ring. Decoding each
//! batch as a fork-join (rayon splitting the batch between the threads) left a core idle at
//! every batch's end, waiting for the batch's slowest frame, and with no slack in the ring (as
//! many buffers as the batch) the decoders still waited there. Measured at 3072 × 2048 × 2 × 400
//! with `LLS_TRACE_TIMES=1` (CPU seconds over wall seconds while a pass streams): 93–95 % of the
//! two cores busy without slack, 98 % with two frames per decoder (and with a ring of twice the
//! batch). The batches, their order and so the sums are the same either way: maps bit-identical.

use crate::capture::bracket::Merger;
use crate::capture::raw::{read_raw_rows, RawFrame};
use crate::capture::{Pass, Response};
use crate::{LlsError, Result};
use std::ops::Range;
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex, RwLock};
use std::time::{Duration, Instant};

/// A wait for frames that do not exist yet (`lls capture run --fit`: the fit consumes the frames
/// as the rig takes them). `waits_for(path)` says whether the gate holds `path` back;
/// `wait(path)` returns once the photograph is recorded (Ok) or will never be (the capture
/// stopped: Err). A path the gate does not hold back is read at once, so any other fit in the
/// process goes on as without a gate.
pub trait FrameGate: Send + Sync {
    /// Whether `path` is one of the photographs the gate waits for.
    fn waits_for(&self, path: &Path) -> bool;
    /// Blocks until `path` has been recorded; an error when the capture stopped first.
    fn wait(&self, path: &Path) -> Result<()>;
}

/// The gate of the process's live fit (one at a time, see [`with_frame_gate`]).
static GATE: RwLock<Option<Arc<dyn FrameGate>>> = RwLock::new(None);

/// Runs `f` (a fit) with `gate` installed: the fit's decoders wait at each frame the gate holds
/// back instead of failing on a missing file, and the fit's up-front checks of every frame
/// (`capture::check_frames`, the §8 photographs) are left to the decoders, which check each
/// frame's size as it is read. The frames read and so the maps are those of the fit without a
/// gate, bit for bit. One gate per process: the rig's `capture run --fit` is its only user.
pub fn with_frame_gate<T>(gate: Arc<dyn FrameGate>, f: impl FnOnce() -> T) -> T {
    *GATE.write().unwrap_or_else(|e| e.into_inner()) = Some(gate);
    let out = f();
    *GATE.write().unwrap_or_else(|e| e.into_inner()) = None;
    out
}

/// Whether the installed gate (if any) holds `path` back.
pub fn gated(path: &Path) -> bool {
    let g = GATE.read().unwrap_or_else(|e| e.into_inner());
    g.as_ref().is_some_and(|g| g.waits_for(path))
}

/// Waits for `path` where the installed gate holds it back; at once otherwise.
pub fn wait_for_frame(path: &Path) -> Result<()> {
    let g = GATE.read().unwrap_or_else(|e| e.into_inner()).clone();
    match g {
        Some(g) if g.waits_for(path) => g.wait(path),
        _ => Ok(()),
    }
}

/// Receives the fit of the passes streamed so far, after each pass but the last (`lls capture
/// run --fit`'s preview, `rig::preview`): the per-pixel estimates run on the finished passes'
/// accumulators, as a fit of only those passes computes them. Reading them changes nothing of
/// the fit's own maps.
pub trait FitPreview: Send + Sync {
    /// `passes` of the fit's `of` passes are in: their maps' ρ_d, ρ_s, α and mask bits (the
    /// fit's tile, row-major).
    fn passes_fitted(&self, passes: usize, of: usize, material: &crate::maps::MaterialMaps, flags: &[u32]);
}

/// The preview of the process's live fit (one at a time, see [`with_fit_preview`]).
static PREVIEW: RwLock<Option<Arc<dyn FitPreview>>> = RwLock::new(None);

/// Runs `f` (a fit) with `preview` installed: after each of its passes but the last, the fit
/// also estimates every pixel from the passes so far and hands the result to `preview`.
pub fn with_fit_preview<T>(preview: Arc<dyn FitPreview>, f: impl FnOnce() -> T) -> T {
    *PREVIEW.write().unwrap_or_else(|e| e.into_inner()) = Some(preview);
    let out = f();
    *PREVIEW.write().unwrap_or_else(|e| e.into_inner()) = None;
    out
}

/// The installed preview, if any.
pub fn fit_preview() -> Option<Arc<dyn FitPreview>> {
    PREVIEW.read().unwrap_or_else(|e| e.into_inner()).clone()
}

/// Seconds spent per part of streaming, and frames decoded.
#[derive(Default)]
pub struct StreamTimes {
    /// Setting up the accumulators (registering every pixel of the tile and the strip).
    pub setup: f64,
    /// Waiting for frames to be decoded (what the decoders did not get done while the
    /// previous batch was consumed).
    pub decode: f64,
    /// Consuming the batches.
    pub consume: f64,
    /// Frames decoded.
    pub frames: usize,
    /// Rows decoded, over all frames decoded (a frame read for its top rows counts those).
    pub rows: usize,
}

/// A slot of the ring: the buffer (absent while a decoder works on it) and what it holds.
#[derive(Default)]
struct Slot {
    buf: Option<RawFrame>,
    /// Set when the decode of the slot's frame is done: whether it was wanted (decoded). A slot
    /// holds one frame at a time (the next one waits until this one is consumed).
    ready: Option<bool>,
}

struct Ring {
    slots: Vec<Slot>,
    /// Frames below this have been consumed (their slots are free again).
    consumed: usize,
    error: Option<LlsError>,
    stop: bool,
}

/// The ring and what the decoders and the consumer share of it.
struct Shared {
    ring: Mutex<Ring>,
    changed: Condvar,
    /// The next frame a decoder takes.
    next: AtomicUsize,
    ring_len: usize,
    /// Frames of the pass.
    n: usize,
}

/// What a decoder reads: the pass, the camera's size, the response, the rows wanted per frame.
struct Source<'a> {
    pass: &'a Pass,
    size: (usize, usize),
    response: &'a Response,
    rows: &'a (dyn Fn(usize) -> usize + Sync),
    /// The first row wanted of each frame (rows above it need not be decoded).
    first: &'a (dyn Fn(usize) -> usize + Sync),
    tick: &'a (dyn Fn() + Sync),
    /// A bracketed pass's merger (its exposures of a position read and merged into one frame).
    merger: Option<Merger>,
}

/// A decoder's own buffers: the file's bytes, and a bracket's exposures as decoded.
#[derive(Default)]
struct Scratch {
    file_bytes: Vec<u8>,
    exposures: Vec<RawFrame>,
}

impl Shared {
    fn lock(&self) -> std::sync::MutexGuard<'_, Ring> {
        self.ring.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// One decoder: takes the next frame until none is left (or the ring stops), decodes it
    /// into its slot once the slot is free. It reads its files into one buffer of its own
    /// (`file_bytes`), not one per slot of the ring: the ring need not hold a file's bytes once
    /// it is decoded. A bracket's exposures are decoded into `scratch` and merged into the slot.
    fn decode_loop(&self, src: &Source, scratch: &mut Scratch) {
        let (pass, ring_len) = (src.pass, self.ring_len);
        loop {
            let f = self.next.fetch_add(1, Ordering::Relaxed);
            if f >= self.n {
                return;
            }
            let slot = f % ring_len;
            // The slot is free once the frame `ring_len` before this one has been consumed.
            let buf = {
                let mut r = self.lock();
                while !r.stop && r.consumed + ring_len <= f {
                    r = self.changed.wait(r).unwrap_or_else(|e| e.into_inner());
                }
                if r.stop {
                    return;
                }
                r.slots[slot].buf.take().unwrap_or_default()
            };
            let want = (src.rows)(f);
            let files = pass.exposure_files(f);
            let waited = files.iter().try_for_each(|p| wait_for_frame(p));
            let (outcome, buf) = if let Err(e) = waited {
                (Err(e), buf)
            } else if crate::interrupted() {
                (Err(LlsError::Interrupted), buf)
            } else if want > 0 {
                match decode_position(src, f, buf, (src.first)(f).min(want - 1)..want, scratch) {
                    Ok(b) => (Ok(()), b),
                    Err(e) => (Err(e), RawFrame::default()),
                }
            } else if let Some(e) = files.iter().position(|p| !p.is_file()) {
                // Not needed, but a capture with a frame missing is still a broken capture.
                let err = LlsError::Image {
                    file: files[e].to_path_buf(),
                    problem: "file not found".into(),
                };
                (Err(exposure_error(pass, f, e, err)), buf)
            } else {
                (Ok(()), buf)
            };
            if outcome.is_ok() {
                (src.tick)();
            }
            let mut r = self.lock();
            match outcome {
                Ok(()) => {
                    r.slots[slot].buf = Some(buf);
                    r.slots[slot].ready = Some(want > 0);
                }
                Err(e) => {
                    r.error.get_or_insert(e);
                    r.stop = true;
                }
            }
            drop(r);
            self.changed.notify_all();
        }
    }

    /// Waits for frames `start..end`, then takes their buffers out of the ring (frame, whether
    /// it was decoded, buffer) while the batch is consumed.
    fn take_batch(&self, start: usize, end: usize) -> Result<Vec<(usize, bool, RawFrame)>> {
        let mut taken = Vec::with_capacity(end - start);
        let mut r = self.lock();
        loop {
            if let Some(e) = r.error.take() {
                return Err(e);
            }
            if crate::interrupted() {
                return Err(LlsError::Interrupted);
            }
            let done = (start..end).all(|f| r.slots[f % self.ring_len].ready.is_some());
            if done {
                break;
            }
            // A timeout so that Ctrl-C is seen even while a decoder is stuck in a frame.
            r = self
                .changed
                .wait_timeout(r, Duration::from_millis(100))
                .unwrap_or_else(|e| e.into_inner())
                .0;
        }
        for f in start..end {
            let s = &mut r.slots[f % self.ring_len];
            let want = s.ready.take().unwrap_or(false);
            taken.push((f, want, s.buf.take().unwrap_or_default()));
        }
        Ok(taken)
    }

    /// Puts a consumed batch's buffers back; frames below `end` are consumed.
    fn put_back(&self, taken: Vec<(usize, bool, RawFrame)>, end: usize) {
        let mut r = self.lock();
        for (f, _, buf) in taken {
            r.slots[f % self.ring_len].buf = Some(buf);
        }
        r.consumed = end;
        drop(r);
        self.changed.notify_all();
    }
}

/// Decodes the frames of `pass` (each of the camera's `size`, read through `response`), frame
/// `f` as far as its top `rows(f)` rows (all of a file that cannot be decoded in part; none, and
/// the frame left out of its batch, where `rows(f)` is 0), and hands them to `consume` in
/// batches of `batch` frames, in frame order. Stops at the first frame that cannot be read,
/// with an error naming it, or on Ctrl-C.
#[allow(clippy::too_many_arguments)]
pub fn stream_frames(
    pass: &Pass,
    size: (usize, usize),
    response: &Response,
    batch: usize,
    rows: &(dyn Fn(usize) -> usize + Sync),
    tick: &(dyn Fn() + Sync),
    times: &mut StreamTimes,
    consume: impl FnMut(&[(usize, &RawFrame)]),
) -> Result<()> {
    let bounds = FrameRows {
        first: &|_| 0,
        end: rows,
    };
    stream_frame_rows(pass, size, response, batch, bounds, tick, times, consume)
}

/// The rows of each frame a stream needs: `first(f)..end(f)` of frame `f` (none where `end(f)`
/// is 0). Rows outside are decoded only where the format cannot skip them
/// (`capture::raw::read_raw_rows`).
#[derive(Clone, Copy)]
pub struct FrameRows<'a> {
    /// The first row needed of frame f.
    pub first: &'a (dyn Fn(usize) -> usize + Sync),
    /// One past the last row needed of frame f (0: the frame is not needed).
    pub end: &'a (dyn Fn(usize) -> usize + Sync),
}

/// [`stream_frames`] of the rows `bounds` of each frame: a frame is decoded from its first row
/// needed where its format allows (a TIFF's strips, a JPEG's restart intervals), and the
/// frames handed over hold at least those rows ([`RawFrame::row0`]).
#[allow(clippy::too_many_arguments)]
pub fn stream_frame_rows(
    pass: &Pass,
    size: (usize, usize),
    response: &Response,
    batch: usize,
    bounds: FrameRows,
    tick: &(dyn Fn() + Sync),
    times: &mut StreamTimes,
    mut consume: impl FnMut(&[(usize, &RawFrame)]),
) -> Result<()> {
    let rows = bounds.end;
    let n = pass.frame_count();
    let batch = batch.max(1);
    // Two frames ahead per decoder: while a batch is consumed the decoders keep working (with
    // no slack they wait at every batch's end for the slowest frame of it).
    let threads = rayon::current_num_threads().max(1);
    let ring_len = (batch + 2 * threads).min(n.max(1));
    let shared = Shared {
        ring: Mutex::new(Ring {
            slots: (0..ring_len)
                .map(|_| Slot {
                    buf: Some(RawFrame::default()),
                    ready: None,
                })
                .collect(),
            consumed: 0,
            error: None,
            stop: false,
        }),
        changed: Condvar::new(),
        next: AtomicUsize::new(0),
        ring_len,
        n,
    };
    let src = Source {
        pass,
        size,
        response,
        rows,
        first: bounds.first,
        tick,
        merger: pass.bracket.as_ref().map(|b| Merger::new(b, response)),
    };
    let decoders = threads.min(ring_len);
    let decoder = || shared.decode_loop(&src, &mut Scratch::default());
    std::thread::scope(|scope| {
        for _ in 0..decoders {
            scope.spawn(decoder);
        }
        let result = (|| -> Result<()> {
            for start in (0..n).step_by(batch) {
                let end = (start + batch).min(n);
                let t = Instant::now();
                let taken = shared.take_batch(start, end)?;
                times.decode += t.elapsed().as_secs_f64();
                let t = Instant::now();
                let frames: Vec<(usize, &RawFrame)> = taken
                    .iter()
                    .filter(|(_, want, _)| *want)
                    .map(|(f, _, fr)| (*f, fr))
                    .collect();
                times.frames += frames.len();
                times.rows += frames.iter().map(|(_, fr)| fr.rows - fr.row0).sum::<usize>();
                consume(&frames);
                times.consume += t.elapsed().as_secs_f64();
                shared.put_back(taken, end);
            }
            Ok(())
        })();
        // Decoders waiting for a slot or about to take a frame stop here.
        shared.lock().stop = true;
        shared.changed.notify_all();
        result
    })
}

/// Decodes frame position `f` of the source's pass into `buf`, its top `rows` rows at least: the
/// frame, or a bracket's exposures (each file read once, into `scratch`) merged into one frame.
fn decode_position(
    src: &Source,
    f: usize,
    buf: RawFrame,
    rows: Range<usize>,
    scratch: &mut Scratch,
) -> Result<RawFrame> {
    let (pass, size, response) = (src.pass, src.size, src.response);
    let (Some(merger), Some(bracket)) = (&src.merger, &pass.bracket) else {
        let mut buf = buf;
        buf.file_bytes = std::mem::take(&mut scratch.file_bytes);
        let mut b = decode_file(pass, f, 0, &pass.frames[f], size, response, buf, rows)?;
        scratch.file_bytes = std::mem::take(&mut b.file_bytes);
        return Ok(b);
    };
    scratch.exposures.resize_with(bracket.frames.len(), RawFrame::default);
    for (e, files) in bracket.frames.iter().enumerate() {
        let mut into = std::mem::take(&mut scratch.exposures[e]);
        into.file_bytes = std::mem::take(&mut scratch.file_bytes);
        // A bracket's exposures are merged sample by sample from the top (`Merger::merge`).
        let mut b = decode_file(pass, f, e, &files[f], size, response, into, 0..rows.end)?;
        scratch.file_bytes = std::mem::take(&mut b.file_bytes);
        if matches!(b.samples, crate::capture::raw::Samples::F32(_)) {
            let err = LlsError::Image {
                file: files[f].clone(),
                problem: "a float frame in an exposure bracket: brackets merge 8- or 16-bit frames (a float frame is HDR already)".into(),
            };
            return Err(exposure_error(pass, f, e, err));
        }
        scratch.exposures[e] = b;
    }
    Ok(merger.merge(&scratch.exposures, buf))
}

/// Decodes `path`, exposure `e` of frame `f` of `pass`, into `buf`, its top `rows` rows at
/// least, checking its size against the camera's (w, h).
#[allow(clippy::too_many_arguments)]
fn decode_file(
    pass: &Pass,
    f: usize,
    e: usize,
    path: &Path,
    (w, h): (usize, usize),
    response: &Response,
    buf: RawFrame,
    rows: Range<usize>,
) -> Result<RawFrame> {
    let frame = read_raw_rows(path, response, buf, rows).map_err(|err| exposure_error(pass, f, e, err))?;
    if frame.width != w || frame.height != h {
        let err = LlsError::Image {
            file: path.to_path_buf(),
            problem: format!(
                "expected {w}×{h} pixels (the manifest's camera), found {}×{}",
                frame.width, frame.height
            ),
        };
        return Err(exposure_error(pass, f, e, err));
    }
    Ok(frame)
}

/// An error reading frame `f` of `pass` (its exposure `e`'s file where the pass is bracketed),
/// naming the file, the pass, the frame and the exposure.
fn exposure_error(pass: &Pass, f: usize, e: usize, err: LlsError) -> LlsError {
    let (file, problem) = match err {
        LlsError::Image { file, problem } => (file, problem),
        other => (pass.exposure_files(f)[e].to_path_buf(), other.to_string()),
    };
    let problem = match &pass.bracket {
        Some(b) => format!("exposure {e} (time {}): {problem}", b.times[e]),
        None => problem,
    };
    LlsError::Frame {
        file,
        pass: pass.name.clone(),
        frame: f,
        problem,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::capture::raw::Samples;

    /// `n` frames of 4×3 pixels in `dir`, frame f's samples all f.
    fn frames(dir: &std::path::Path, n: usize) -> Pass {
        let (_, mut pass) = crate::capture::test_rig(-100.0, n);
        pass.frames = (0..n)
            .map(|f| {
                let path = dir.join(format!("frame_{f:04}.png"));
                image::RgbImage::from_pixel(4, 3, image::Rgb([f as u8; 3]))
                    .save(&path)
                    .unwrap();
                path
            })
            .collect();
        pass
    }

    /// The frames each batch held (index, first sample), for frames read `rows(f)` rows deep.
    fn run(pass: &Pass, batch: usize, rows: &(dyn Fn(usize) -> usize + Sync)) -> Result<Vec<Vec<(usize, u8)>>> {
        let mut batches = Vec::new();
        let mut times = StreamTimes::default();
        stream_frames(pass, (4, 3), &Response::Linear, batch, rows, &|| {}, &mut times, |fs| {
            // A PNG is decoded from the top down to the last row asked (`capture::png_rows`).
            let seen = fs.iter().map(|&(f, fr)| match &fr.samples {
                Samples::U8(v) if fr.rows == rows(f) => (f, v[0]),
                _ => (f, 255),
            });
            batches.push(seen.collect());
        })?;
        Ok(batches)
    }

    #[test]
    fn batches_arrive_in_frame_order_with_their_own_frames() {
        let d = tempfile::tempdir().unwrap();
        let pass = frames(d.path(), 11);
        for batch in [1, 3, 4, 20] {
            let wanted = |f: usize| f % 4 != 1;
            let got = run(&pass, batch, &|f| if wanted(f) { 1 + f % 3 } else { 0 }).unwrap();
            let expect: Vec<Vec<(usize, u8)>> = (0..11)
                .step_by(batch)
                .map(|s| {
                    (s..(s + batch).min(11))
                        .filter(|&f| wanted(f))
                        .map(|f| (f, f as u8))
                        .collect()
                })
                .collect();
            assert_eq!(got, expect, "batch {batch}");
        }
    }

    #[test]
    fn a_bad_frame_stops_the_stream_with_its_name() {
        let d = tempfile::tempdir().unwrap();
        let pass = frames(d.path(), 9);
        std::fs::write(&pass.frames[6], b"not a PNG").unwrap();
        let e = run(&pass, 2, &|_| 3).unwrap_err().to_string();
        assert!(e.contains("frame_0006.png") && e.contains("frame 6"), "{e}");
        // Not wanted, it is not read; but a frame missing is an error all the same.
        assert!(run(&pass, 2, &|f| usize::from(f != 6)).is_ok());
        std::fs::remove_file(&pass.frames[2]).unwrap();
        let e = run(&pass, 2, &|f| usize::from(f != 2 && f != 6))
            .unwrap_err()
            .to_string();
        assert!(e.contains("frame_0002.png") && e.contains("not found"), "{e}");
        image::RgbImage::new(4, 3).save(&pass.frames[2]).unwrap();
        // A frame of the wrong size.
        image::RgbImage::new(5, 3).save(&pass.frames[6]).unwrap();
        let e = run(&pass, 4, &|_| 3).unwrap_err().to_string();
        assert!(e.contains("expected 4×3") && e.contains("5×3"), "{e}");
    }
}
