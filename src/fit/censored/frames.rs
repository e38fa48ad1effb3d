//! The censored fit's model of a clipped pixel's window, frame by frame (`super`, rule list and
//! paper references there): each frame's weights in the four integrals the accumulator keeps
//! (the hat weights of the piecewise-linear trace), D at it, and the tables' lobes S_α summed
//! over the unclipped frames per α entry, or read at the clipped frames for the hinge.

use super::CensoredInput;
use crate::tables::table::{grid_point, lerp_at};
use crate::tables::{PixelTable, TableSet};
use std::cell::RefCell;

/// One frame of the window: its weights in the four integrals (near, τ⁰, τ¹, τ² over [0, 2]),
/// D there, and whether it was clipped.
pub(super) struct FrameTerm {
    pub(super) w: [f64; 4],
    pub(super) d: f64,
    /// Where τ lies on the tables' grid (None: outside it, where every lobe is 0).
    pub(super) point: Option<(usize, f64)>,
    pub(super) clipped: bool,
    /// Left (−1), inside (0) or right (+1) of the clipped run.
    pub(super) side: i8,
}

/// The lobes at the window's frames: the model of the unclipped frames' integrals is the
/// tables' curves summed over those frames with their weights, per α entry when first asked
/// for; S_{α_k} at the clipped frames (for the hinge) likewise.
pub(super) struct Frames<'t, 'a> {
    pub(super) terms: Vec<FrameTerm>,
    /// The clipped frames' indices in `terms`.
    pub(super) clipped: Vec<usize>,
    pub(super) na: usize,
    pub(super) table: &'t PixelTable<'a>,
    pub(super) set: &'a TableSet,
    /// Entry k's S at the clipped frames, `k * clipped.len()..` (valid once `filled[k]`).
    pub(super) columns: RefCell<Vec<f64>>,
    /// Which entries' values at the clipped frames have been computed.
    pub(super) filled: RefCell<Vec<bool>>,
    /// Entry k's integrals over the unclipped frames (None until asked for).
    pub(super) sums: RefCell<Vec<Option<[f64; 4]>>>,
    /// D's integrals over the unclipped frames.
    pub(super) d_sums: [f64; 4],
    /// A trial's fitted trace at the clipped frames (working space).
    pub(super) peaks: RefCell<Vec<f64>>,
    /// The window's frames on the tables' grid: index in `terms` and grid point.
    pub(super) on_grid: Vec<(usize, (usize, f64))>,
    /// One entry's S at every frame of the window (working space of [`Frames::sum_s`]).
    pub(super) column_all: RefCell<Vec<f64>>,
}

/// ∫_{−∞}^{z} of the unit hat (the accumulator's weights, in double precision).
fn hat_cdf(z: f64) -> f64 {
    let z = z.clamp(-1.0, 1.0);
    0.5 + z - 0.5 * z * z.abs()
}

impl<'t, 'a> Frames<'t, 'a> {
    pub(super) fn new(input: &CensoredInput<'t, 'a>) -> Self {
        let set = input.set;
        let terms = window_terms(input);
        let clipped: Vec<usize> = (0..terms.len()).filter(|&i| terms[i].clipped).collect();
        let mut d_sums = [0.0; 4];
        for t in terms.iter().filter(|t| !t.clipped) {
            for (q, v) in d_sums.iter_mut().enumerate() {
                *v += t.w[q] * t.d;
            }
        }
        let na = set.settings.alphas.len();
        let n_clipped = clipped.len();
        let on_grid = (terms.iter().enumerate())
            .filter_map(|(i, t)| t.point.map(|p| (i, p)))
            .collect();
        Frames {
            terms,
            clipped,
            na,
            table: input.table,
            set,
            columns: RefCell::new(vec![0.0; na * n_clipped]),
            filled: RefCell::new(vec![false; na]),
            sums: RefCell::new(vec![None; na]),
            d_sums,
            peaks: RefCell::new(Vec::with_capacity(n_clipped)),
            on_grid,
            column_all: RefCell::new(Vec::new()),
        }
    }

    /// Entry k's S at every frame of the window into `out` (0 off the grid): [`Frames::s`] for
    /// every frame, bit for bit (each frame's anchors summed in the same order from 0), but
    /// taken one anchor's curve at a time over all frames rather than every anchor per frame:
    /// the censored fit's largest cost.
    pub(super) fn s_all_into(&self, k: usize, out: &mut Vec<f64>) {
        out.clear();
        out.resize(self.terms.len(), 0.0);
        for &(a, wgt) in &self.table.corners[..self.table.corner_count] {
            let curve = &self.set.anchors[a].specular[k][..];
            for &(i, p) in &self.on_grid {
                out[i] += wgt * lerp_at(curve, p);
            }
        }
    }

    /// S at every frame of the window for fractional α index `x` into `out`, linear between
    /// entries as the tables are.
    pub(super) fn s_all_at(&self, x: f64, out: &mut Vec<f64>) {
        let k = (x as usize).min(self.na - 2);
        match x - k as f64 {
            0.0 => self.s_all_into(k, out),
            1.0 => self.s_all_into(k + 1, out),
            f => {
                let mut next = Vec::new();
                self.s_all_into(k, out);
                self.s_all_into(k + 1, &mut next);
                for (a, b) in out.iter_mut().zip(&next) {
                    *a = (1.0 - f) * *a + f * b;
                }
            }
        }
    }

    /// S_{α_k} at frame `i`, from the pixel's anchors.
    pub(super) fn s(&self, i: usize, k: usize) -> f64 {
        let corners = &self.table.corners[..self.table.corner_count];
        self.terms[i].point.map_or(0.0, |p| {
            (corners.iter())
                .map(|&(a, wgt)| wgt * lerp_at(&self.set.anchors[a].specular[k], p))
                .fold(0.0, |acc, v| acc + v)
        })
    }

    /// Entry k's S at every clipped frame, computed when first asked for.
    pub(super) fn column(&self, k: usize) -> std::cell::Ref<'_, [f64]> {
        let n = self.clipped.len();
        if !self.filled.borrow()[k] {
            let mut columns = self.columns.borrow_mut();
            for (out, &i) in columns[k * n..(k + 1) * n].iter_mut().zip(&self.clipped) {
                *out = self.s(i, k);
            }
            self.filled.borrow_mut()[k] = true;
        }
        std::cell::Ref::map(self.columns.borrow(), |c| &c[k * n..(k + 1) * n])
    }

    /// S at the clipped frames for fractional α index `x`, into `out` (one per clipped frame).
    pub(super) fn s_clipped_into(&self, x: f64, out: &mut Vec<f64>) {
        let k = (x as usize).min(self.na - 2);
        out.clear();
        match x - k as f64 {
            0.0 => out.extend_from_slice(&self.column(k)),
            1.0 => out.extend_from_slice(&self.column(k + 1)),
            f => {
                // Both columns filled before either is borrowed.
                drop(self.column(k));
                drop(self.column(k + 1));
                let (a, b) = (self.column(k), self.column(k + 1));
                out.extend(a.iter().zip(b.iter()).map(|(&a, &b)| (1.0 - f) * a + f * b));
            }
        }
    }

    /// Entry k's integrals over the unclipped frames: the tables' S_{α_k} at each unclipped
    /// frame, weighted as the accumulator weighted its sample (the model of exactly the
    /// samples the integrals hold, frame sampling included).
    pub(super) fn sum_s(&self, k: usize) -> [f64; 4] {
        if let Some(v) = self.sums.borrow()[k] {
            return v;
        }
        let mut column = self.column_all.borrow_mut();
        self.s_all_into(k, &mut column);
        let mut v = [0.0; 4];
        for (t, &sv) in self.terms.iter().zip(column.iter()) {
            if t.clipped || t.point.is_none() {
                continue;
            }
            for (q, x) in v.iter_mut().enumerate() {
                *x += t.w[q] * sv;
            }
        }
        self.sums.borrow_mut()[k] = Some(v);
        v
    }

    /// Entry k's integrals over the unclipped frames as the coarse scan of [`best_trial`] models
    /// them: the tables' continuous integrals of S_{α_k} over the windows (each anchor's
    /// `LobeStats`) less the clipped frames' part. It reads the lobes only at the clipped frames
    /// (already read for the hinge) instead of at every frame of the window; it differs from
    /// [`Frames::sum_s`] by the frame sampling of the lobe, which matters only for lobes a few
    /// frames wide, and only the scan's choice of where to search depends on it.
    pub(super) fn sum_s_coarse(&self, k: usize) -> [f64; 4] {
        let mut v = [0.0; 4];
        for &(a, wgt) in &self.table.corners[..self.table.corner_count] {
            let st = &self.set.anchors[a].stats[k];
            let second = st.sigma * st.sigma + st.mu * st.mu;
            let m = [st.near, st.sum, st.sum * st.mu, st.sum * second];
            for (x, m) in v.iter_mut().zip(m) {
                *x += wgt * m;
            }
        }
        let column = self.column(k);
        for (&i, &sv) in self.clipped.iter().zip(column.iter()) {
            for (x, w) in v.iter_mut().zip(self.terms[i].w) {
                *x -= w * sv;
            }
        }
        v
    }

    /// The model's integrals of S at fractional α index `x`.
    pub(super) fn sums_at(&self, x: f64) -> [f64; 4] {
        let k = (x as usize).min(self.na - 2);
        match x - k as f64 {
            0.0 => self.sum_s(k),
            1.0 => self.sum_s(k + 1),
            f => {
                let (a, b) = (self.sum_s(k), self.sum_s(k + 1));
                [0, 1, 2, 3].map(|q| (1.0 - f) * a[q] + f * b[q])
            }
        }
    }
}

/// The frames of the pixel's windows (near and [0, 2], a frame more either side) with their
/// weights in the four integrals, where they lie on the tables' τ grid, and D at the clipped ones.
fn window_terms(input: &CensoredInput) -> Vec<FrameTerm> {
    let (t, set) = (input.run.timing, input.set);
    let (t_d, delta) = (t.t_d as f64, t.delta as f64);
    let (lo, hi) = t.frames_of(-input.near_half_width, 2.0);
    let last = input.frame_count.saturating_sub(1) as f64;
    let (f0, f1) = (
        (lo.floor() - 1.0).max(0.0) as usize,
        (hi.ceil() + 1.0).min(last) as usize,
    );
    let grid_len = set.anchors[input.table.corners[0].0].specular[0].len();
    let (c0, c1) = input.run.frames;
    let ad = input.near_half_width * delta;
    let mut terms = Vec::new();
    for f in f0..=f1 {
        let z = t_d - f as f64;
        let tau = z / delta;
        let wn = (hat_cdf(z + ad) - hat_cdf(z - ad)) / delta;
        let ws = (hat_cdf(z) - hat_cdf(z - 2.0 * delta)) / delta;
        if wn == 0.0 && ws == 0.0 {
            continue;
        }
        let fu = f as u32;
        let side = if fu < c0 {
            -1
        } else if fu > c1 {
            1
        } else {
            0
        };
        let d = (input.table.corners[..input.table.corner_count].iter())
            .map(|&(a, wgt)| wgt * set.anchors[a].diffuse_at(&set.settings, tau))
            .sum();
        terms.push(FrameTerm {
            w: [wn, ws, ws * tau, ws * tau * tau],
            d,
            point: grid_point(&set.settings, grid_len, tau),
            clipped: side == 0,
            side,
        });
    }
    terms
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::capture::LightRig;
    use crate::fit::accumulate::{ClipRun, Timing};
    use crate::fit::flat::Observation;
    use crate::tables::TableSettings;

    /// Each α entry's S over the window, taken one anchor's curve at a time, is the
    /// frame-by-frame sum over the anchors bit for bit (between entries too); the coarse scan's
    /// model (continuous integrals less the clipped frames) is the frame-sampled one up to the
    /// frame sampling of the lobe.
    #[test]
    fn whole_window_sums_are_the_frame_by_frame_sums() {
        let (cam, pass) = crate::capture::test_rig(-300.0, 600);
        let s = TableSettings {
            grid: (2, 2),
            ..TableSettings::default()
        };
        let set = TableSet::render(&cam, &LightRig::default(), &pass, &[0.0], &s).unwrap();
        let table = set.pixel(20.5, 30.5, 0.0);
        let obs = Observation {
            near: [0.0; 3],
            m: [[0.0; 3]; 3],
        };
        // A window of 40 frames per unit of τ around frame 300, frames 258–262 clipped.
        let timing = Timing {
            t_d: 300.3,
            delta: 40.0,
        };
        let input = CensoredInput {
            obs: &obs,
            table: &table,
            set: &set,
            run: ClipRun {
                p: 0,
                timing,
                frames: (258, 262),
                count: 5,
                signal_frames: [20, 20],
            },
            frame_count: 600,
            scale: [1.0; 3],
            clip: 1.0,
            near_half_width: s.near_half_width,
        };
        let fr = Frames::new(&input);
        assert!(fr.on_grid.len() > 80 && fr.clipped.len() == 5);
        let mut column = Vec::new();
        for k in [0, 10, 40, fr.na - 1] {
            fr.s_all_into(k, &mut column);
            for (i, &v) in column.iter().enumerate() {
                assert_eq!(v.to_bits(), fr.s(i, k).to_bits(), "entry {k}, frame {i}");
            }
        }
        let x = 40.3;
        fr.s_all_at(x, &mut column);
        for (i, &v) in column.iter().enumerate() {
            let want = 0.7 * fr.s(i, 40) + (x - 40.0) * fr.s(i, 41);
            assert!((v - want).abs() <= 1e-12 * want.abs().max(1e-300), "frame {i}");
        }
        // A broad lobe sampled every 1/40 of τ: the two models agree within 0.1 % (measured
        // 1 · 10⁻⁵ – 1 · 10⁻⁴).
        let k = fr.na - 1;
        let (fine, coarse) = (fr.sum_s(k), fr.sum_s_coarse(k));
        for q in 0..4 {
            let rel = (coarse[q] - fine[q]).abs() / fine[q].abs();
            assert!(rel < 1e-3, "integral {q}: {} against {}", coarse[q], fine[q]);
        }
    }
}
