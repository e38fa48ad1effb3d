//! Tests of the accumulators: exact integrals in any batching, the bins, the clip level and the
//! clipped frames left out.

use super::*;
use crate::capture::raw::Samples;
use crate::capture::Response;

#[test]
fn hat_weights_integrate_linear_functions_exactly() {
    // Piecewise-linear J(x) = 2x + 1 sampled on integers, integrated over [2.3, 7.6].
    let (lo, hi) = (2.3, 7.6);
    let q: f64 = (0..12)
        .map(|f| hat_weight(f as f64, lo, hi) * (2.0 * f as f64 + 1.0))
        .sum();
    let exact = (hi * hi + hi) - (lo * lo + lo);
    assert!((q - exact).abs() < 1e-12, "{q} vs {exact}");
    let total: f64 = (0..12).map(|f| hat_weight(f as f64, lo, hi)).sum();
    assert!((total - (hi - lo)).abs() < 1e-12);
}

fn frames_from(w: usize, h: usize, n: usize, rgb: impl Fn(usize, usize) -> [f32; 3]) -> Vec<RawFrame> {
    (0..n)
        .map(|f| RawFrame {
            width: w,
            height: h,
            rows: h,
            row0: 0,
            samples: Samples::F32((0..w * h).flat_map(|p| rgb(f, p)).collect()),
            file_bytes: Vec::new(),
        })
        .collect()
}

fn rect(w: usize, h: usize) -> PixelRect {
    PixelRect {
        x0: 0,
        y0: 0,
        width: w as u32,
        height: h as u32,
    }
}

fn run_all(acc: &mut PassAccumulator, frames: &[RawFrame], batch: usize) {
    for (s, chunk) in frames.chunks(batch).enumerate() {
        let refs: Vec<(usize, &RawFrame)> = chunk.iter().enumerate().map(|(o, f)| (s * batch + o, f)).collect();
        acc.add_frames(&refs, &Linearizer::new(&Response::Linear));
    }
    acc.finish();
}

#[test]
fn moments_of_a_constant_trace_in_any_batching() {
    let (w, h) = (70, 2); // more than one block per row
    let timing = |p: usize| {
        (p != 3).then_some(Timing {
            t_d: 100.0 + (p % 7) as f32 * 0.3,
            delta: if p.is_multiple_of(2) { 40.0 } else { -40.0 },
        })
    };
    let frames = frames_from(w, h, 200, |_, _| [1.0, 2.0, 3.0]);
    let mut results = Vec::new();
    for batch in [1, 7, 200] {
        let mut acc = PassAccumulator::new(rect(w, h), &timing, 0.15, 16, 10.0, 200, Vec::new());
        run_all(&mut acc, &frames, batch);
        results.push((0..w * h).map(|p| acc.sums(p).m[2][2]).collect::<Vec<_>>());
        for p in [5, 6, 68] {
            let s = acc.sums(p);
            // ∫_0^2 1 dτ = 2, ∫ τ = 2, ∫ τ² = 8/3; near: 0.3.
            assert!(
                (s.m[0][0] - 2.0).abs() < 1e-5 && (s.m[1][1] - 4.0).abs() < 1e-5,
                "{s:?}"
            );
            // τ²·J is integrated as piecewise linear: O(h²) error with h = 1/Δ.
            assert!(
                (s.m[2][2] - 8.0).abs() < 2e-3 && (s.near[0] - 0.3).abs() < 1e-5,
                "{s:?}"
            );
            assert!(!acc.status(p).clipped);
            let bins = acc.binned(p);
            assert!(
                bins.iter().all(|b| b.is_some_and(|v| (v[1] - 2.0).abs() < 2e-3)),
                "{p}: {bins:?}"
            );
        }
        assert_eq!(acc.sums(3).m[0][0], 0.0);
        assert!(acc.binned(3).iter().all(|b| b.is_none()));
    }
    assert_eq!(results[0], results[1], "batching changes nothing");
    assert_eq!(results[0], results[2]);
}

/// The bins of a trace linear in the frame hold its mean over each fixed τ interval, for
/// either sign of Δ and with bin edges anywhere between frames; bins the pass does not cover
/// are None, and so are all bins of a pixel whose bins are narrower than 2 frames.
#[test]
fn bins_are_exact_means_over_fixed_intervals_of_tau() {
    let n = 160;
    let times = [(60.3, 23.7), (95.55, -31.2), (40.0, 30.0), (158.0, 20.0), (80.0, 1.5)];
    let timing = |p: usize| times.get(p).map(|&(t_d, delta)| Timing { t_d, delta });
    let trace = |f: usize, p: usize| {
        let v = 0.5 + 0.01 * f as f32 + 0.1 * p as f32;
        [v, 2.0 * v, 0.25]
    };
    let frames = frames_from(times.len(), 1, n, trace);
    let (a, k) = (0.15, 12);
    let mut acc = PassAccumulator::new(rect(times.len(), 1), &timing, a, k, 10.0, n, Vec::new());
    run_all(&mut acc, &frames, 5);
    for (p, &(t_d, delta)) in times.iter().enumerate() {
        let t = Timing { t_d, delta };
        let bins = acc.binned(p);
        for (b, got) in bins.iter().enumerate() {
            let (t0, t1) = bin_taus(b, a, k);
            let (lo, hi) = t.frames_of(t0, t1);
            let covered = lo >= 0.0 && hi <= (n - 1) as f64;
            if p == 4 || !covered {
                assert!(got.is_none(), "pixel {p} bin {b}: {got:?}");
                continue;
            }
            // Mean of J over the bin's frames = J at the middle frame (J linear in f).
            let mid = 0.5 * (lo + hi);
            let want = 0.5 + 0.01 * mid + 0.1 * p as f64;
            let got = got.expect("covered bin");
            assert!(
                (got[0] - want).abs() < 2e-3 * want,
                "pixel {p} bin {b}: {} vs {want}",
                got[0]
            );
            assert!((got[1] - 2.0 * want).abs() < 4e-3 * want && (got[2] - 0.25).abs() < 1e-3);
        }
    }
    assert!(acc.binned(3).iter().any(|b| b.is_none()) && acc.binned(3).iter().any(|b| b.is_some()));
}

/// Lanes that leave a bin together (a vector row at a time) store each lane's exact means,
/// as lanes that move alone do, whatever mix of timings shares a block.
#[test]
fn lanes_moving_together_store_exact_means() {
    let (w, n) = (80, 120);
    // Runs of equal timing (moving together), a lane with its own, both signs of Δ.
    let timing = |p: usize| match p {
        0..=39 => Timing {
            t_d: 50.25,
            delta: 24.0,
        },
        40 => Timing { t_d: 51.0, delta: 23.0 },
        41..=63 => Timing {
            t_d: 70.5,
            delta: -26.0,
        },
        _ => Timing {
            t_d: 40.0 + p as f32 * 0.1,
            delta: 22.0,
        },
    };
    let trace = |f: usize, p: usize| {
        let v = 0.3 + 0.004 * f as f32 + 0.001 * p as f32;
        [v, 0.5 * v, 0.2]
    };
    let frames = frames_from(w, 1, n, trace);
    let (a, k) = (0.15, 12);
    let mut acc = PassAccumulator::new(rect(w, 1), &|p| Some(timing(p)), a, k, 10.0, n, Vec::new());
    run_all(&mut acc, &frames, 8);
    for p in 0..w {
        let t = timing(p);
        let mut covered = 0;
        for (b, got) in acc.binned(p).iter().enumerate() {
            let (t0, t1) = bin_taus(b, a, k);
            let (lo, hi) = t.frames_of(t0, t1);
            if lo < 0.0 || hi > (n - 1) as f64 {
                assert!(got.is_none(), "pixel {p} bin {b}");
                continue;
            }
            covered += 1;
            let want = 0.3 + 0.004 * 0.5 * (lo + hi) + 0.001 * p as f64;
            let got = got.expect("covered bin");
            assert!(
                (got[0] - want).abs() < 2e-3 * want,
                "pixel {p} bin {b}: {} vs {want}",
                got[0]
            );
            assert!((got[2] - 0.2).abs() < 1e-3);
        }
        assert!(covered >= 6, "pixel {p}: {covered} bins");
    }
}

/// Only the rows a frame's windows reach matter: accumulating each frame cut to its
/// [`PassAccumulator::rows_needed`] (none at all where that is 0) gives the same integrals,
/// bins and status, bit for bit, for a rectangle below the frame's top; a sweep past both
/// ends of every window has frames not needed at both ends, and frames needed by the top
/// rows only.
#[test]
fn rows_not_needed_change_nothing() {
    let (w, h, n, y0) = (70, 3, 150, 2);
    let timing = |p: usize| {
        (p != 5).then_some(Timing {
            t_d: 60.0 + (p % 13) as f32 * 0.7 + (p / w) as f32 * 3.0,
            delta: if p.is_multiple_of(3) { 14.0 } else { -15.5 },
        })
    };
    let trace = |f: usize, p: usize| {
        let v = 0.2 + 0.3 * (-(((f as f32) - 62.0) / 9.0).powi(2)).exp() + 0.001 * p as f32;
        [v, 0.5 * v, 0.1 + v * v]
    };
    let frames = frames_from(w, y0 + h, n, trace);
    let (a, k, clip) = (0.15, 12, 0.45);
    let r = PixelRect {
        y0: y0 as u32,
        ..rect(w, h)
    };
    let mut all = PassAccumulator::new(r, &timing, a, k, clip, n, Vec::new());
    let mut some = PassAccumulator::new(r, &timing, a, k, clip, n, Vec::new());
    let rows = some.rows_needed();
    assert!(rows[0] == 0 && rows[n - 1] == 0, "{rows:?}");
    let first = rows.iter().position(|&x| x > 0).unwrap();
    let last = rows.iter().rposition(|&x| x > 0).unwrap();
    assert!(first > 0 && last < n - 1 && rows[first..=last].iter().all(|&x| x > y0 && x <= y0 + h));
    assert!(rows.iter().any(|&x| x > 0 && x < y0 + h), "{rows:?}");
    run_all(&mut all, &frames, 8);
    let cut: Vec<RawFrame> = frames
        .iter()
        .zip(&rows)
        .map(|(f, &r)| RawFrame {
            rows: r,
            samples: match &f.samples {
                Samples::F32(v) => Samples::F32(v[..3 * w * r].to_vec()),
                _ => unreachable!(),
            },
            ..f.clone()
        })
        .collect();
    let lin = Linearizer::new(&Response::Linear);
    for (s, chunk) in cut.chunks(8).enumerate() {
        let refs: Vec<(usize, &RawFrame)> = chunk
            .iter()
            .enumerate()
            .map(|(o, f)| (s * 8 + o, f))
            .filter(|&(f, _)| rows[f] > 0)
            .collect();
        some.add_frames(&refs, &lin);
    }
    some.finish();
    for p in 0..w * h {
        let (x, y) = (all.sums(p), some.sums(p));
        assert_eq!((x.near, x.m), (y.near, y.m), "pixel {p}");
        assert_eq!(all.status(p), some.status(p));
        let (bx, by) = (all.binned(p), some.binned(p));
        assert_eq!(format!("{bx:?}"), format!("{by:?}"), "pixel {p}");
    }
}

#[test]
fn a_sample_at_the_clip_level_inside_a_window_flags_the_pixel() {
    let t = Timing { t_d: 50.0, delta: 20.0 };
    // Frame 40 is inside pixel 0's window (τ = 0.5); frame 90 is outside pixel 1's.
    let frames = frames_from(2, 1, 100, |f, p| {
        if (f, p) == (40, 0) || (f, p) == (90, 1) {
            [1.0; 3]
        } else {
            [0.5; 3]
        }
    });
    let mut acc = PassAccumulator::new(rect(2, 1), &|_| Some(t), 0.15, 8, 1.0, 100, Vec::new());
    run_all(&mut acc, &frames, 100);
    assert!(acc.status(0).clipped);
    assert!(!acc.status(1).clipped);
}

#[test]
fn clipped_frames_are_left_out_of_the_integrals_and_recorded() {
    let t = Timing { t_d: 50.0, delta: 20.0 };
    // Pixel 0's frames 28–31 (τ ≈ 1, the mirror peak) clip; pixel 1 never does.
    let peak = |f: usize, p: usize| p == 0 && (28..=31).contains(&f);
    let clipped = frames_from(2, 1, 100, |f, p| if peak(f, p) { [2.0, 0.3, 0.3] } else { [0.5; 3] });
    let zeroed = frames_from(2, 1, 100, |f, p| if peak(f, p) { [0.0; 3] } else { [0.5; 3] });
    let mut a = PassAccumulator::new(rect(2, 1), &|_| Some(t), 0.15, 8, 1.0, 100, Vec::new());
    let mut b = PassAccumulator::new(rect(2, 1), &|_| Some(t), 0.15, 8, 1.0, 100, Vec::new());
    run_all(&mut a, &clipped, 16);
    run_all(&mut b, &zeroed, 16);
    // The clipped frames' samples count for nothing (every channel): the integrals are those of
    // the same frames at zero, bit for bit.
    assert_eq!(format!("{:?}", a.sums(0)), format!("{:?}", b.sums(0)));
    assert!(a.status(0).clipped && !b.status(0).clipped);
    let run = a.clip_run(0).unwrap();
    assert_eq!((run.frames, run.count, run.timing), ((28, 31), 4, t));
    assert_eq!(a.clip_run(1), None);
    assert_eq!(b.clip_run(0), None);
}

#[test]
fn flank_frames_with_signal_are_counted_either_side_of_the_first_clipped_frame() {
    // t_d 50, Δ 20: the moments' window τ ∈ [0, 2] is frames 10–50, the mirror peak frame 30.
    let t = Timing { t_d: 50.0, delta: 20.0 };
    // Clipped at frames 28–31; samples at 5 % of the clip level or more at frames 22–27 (one
    // of them, frame 24, in the green channel alone) and 32–34; frame 21 just below the level;
    // frame 5 (outside the window) above it.
    let level = |f: usize| match f {
        28..=31 => [1.5, 1.5, 1.5],
        24 => [0.01, 0.2, 0.01],
        22..=27 | 32..=34 => [0.3, 0.1, 0.1],
        21 => [0.049, 0.049, 0.049],
        5 => [0.5, 0.5, 0.5],
        _ => [0.01; 3],
    };
    let frames = frames_from(1, 1, 100, |f, _| level(f));
    let mut acc = PassAccumulator::new(rect(1, 1), &|_| Some(t), 0.15, 8, 1.0, 100, Vec::new());
    run_all(&mut acc, &frames, 16);
    let run = acc.clip_run(0).unwrap();
    assert_eq!((run.frames, run.count), ((28, 31), 4));
    assert_eq!(run.signal_frames, [6, 3]);
}
