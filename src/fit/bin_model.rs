//! The model of a pixel's residual bins as the accumulator forms them (`fit::accumulate`): each
//! bin's mean is Σ_f w_f x_f / L over the frames f whose hats reach it (w_f the hat's share of
//! the bin, L its length in frames), so the model samples the tables' lobes at the frames' τ and
//! weighs them the same way — exactly what the data are, frame sampling included (a sharp lobe
//! spans a few frames; its piecewise-linear mean is not the continuous lobe's).
//!
//! The lobes are the tables' D(τ) and S_α(τ − δ) (the lobe moved by δ in τ,
//! [`super::refine`]), interpolated over the pixel's anchors and linearly between α entries;
//! with their derivatives in the α index and in δ. The bins' noise covariance
//! ([`BinModel::covariance`]) sums each frame's variance σ²(x_f) with the same weights:
//! Σ w_b² σ² / L_b² on the diagonal, Σ w_b w_{b+1} σ² / (L_b L_{b+1}) beside it.

use super::noise::NoiseModel;
use super::quantisation::{coherent_amplitudes, CodePosition, HARMONICS};
use super::refine::MAX_K;
use crate::tables::{Corners, TableSet};

/// Most frames a pixel's window may span here (longer windows are not refined).
pub const MAX_FRAMES: usize = 1024;

/// One frame of a pixel's window: its τ and its hat's weights into (up to) two bins.
#[derive(Clone, Copy, Debug)]
struct Frame {
    tau: f64,
    bins: [(usize, f64); 2],
}

/// A pixel's bins in one pass.
pub struct BinModel<'a> {
    set: &'a TableSet,
    corners: Corners,
    frames: Vec<Frame>,
    /// Bin lengths in frames.
    len: [f64; MAX_K],
    k: usize,
    /// Scale of D (§7.3's D′ for the pixel's normal, as ∫_near D′ / ∫_near D).
    diffuse_scale: f64,
}

/// The lobes' bin means at one (α index, δ): D, S, ∂S/∂index, ∂S/∂δ; and the frames' D and S.
pub struct Lobes {
    /// Per bin: D, S, ∂S/∂index, ∂S/∂δ.
    pub bins: [[f64; MAX_K]; 4],
    /// Per frame of the window: (D, S).
    pub frames: Vec<(f64, f64)>,
}

/// H, the integral of the hat function from −1 to z.
fn hat_integral(z: f64) -> f64 {
    let z = z.clamp(-1.0, 1.0);
    0.5 + z - 0.5 * z * z.abs()
}

impl<'a> BinModel<'a> {
    /// The bins of a pixel with timing (t_d, Δ) in frames, near half width `a`, `k` bins of
    /// τ ∈ [−a, 2], over the anchors `corners` of `set`; None for a window beyond
    /// [`MAX_FRAMES`].
    pub fn new(
        set: &'a TableSet,
        corners: Corners,
        t_d: f64,
        delta: f64,
        a: f64,
        k: usize,
        diffuse_scale: f64,
    ) -> Option<Self> {
        let width = (2.0 + a) / k as f64;
        let span = |b: usize| {
            let (x0, x1) = (
                t_d - (-a + b as f64 * width) * delta,
                t_d - (-a + (b + 1) as f64 * width) * delta,
            );
            (x0.min(x1), x0.max(x1))
        };
        let (lo, hi) = (span(0).0.min(span(k - 1).0), span(0).1.max(span(k - 1).1));
        if (hi - lo).is_nan() || hi - lo >= MAX_FRAMES as f64 {
            return None;
        }
        let mut len = [0.0; MAX_K];
        for (b, l) in len.iter_mut().enumerate().take(k) {
            let s = span(b);
            *l = s.1 - s.0;
        }
        let mut frames = Vec::new();
        for f in (lo.floor() as i64 - 1)..=(hi.ceil() as i64 + 1) {
            let x = f as f64;
            let tau = (t_d - x) / delta;
            // The bins a hat of support [x − 1, x + 1] can reach: those around its τ.
            let q = ((tau + a) / width).floor() as i64;
            let mut bins = [(0usize, 0.0); 2];
            let mut n = 0;
            for b in (q - 1)..=(q + 1) {
                if b < 0 || b >= k as i64 || n == 2 {
                    continue;
                }
                let s = span(b as usize);
                let w = hat_integral(s.1 - x) - hat_integral(s.0 - x);
                if w > 0.0 {
                    bins[n] = (b as usize, w);
                    n += 1;
                }
            }
            if n > 0 {
                frames.push(Frame { tau, bins });
            }
        }
        Some(Self {
            set,
            corners,
            frames,
            len,
            k,
            diffuse_scale,
        })
    }

    /// The lobes at fractional α index `idx` (NaN: no lobe) moved by `delta`.
    pub fn lobes(&self, idx: f64, delta: f64) -> Lobes {
        let st = &self.set.settings;
        let n = st.alphas.len();
        let with_lobe = idx.is_finite();
        let idx = if with_lobe { idx.clamp(0.0, (n - 1) as f64) } else { 0.0 };
        let e = (idx as usize).min(n - 2);
        let f = idx - e as f64;
        let mut bins = [[0.0; MAX_K]; 4];
        let mut frames = Vec::with_capacity(self.frames.len());
        let last = (st.tau_count - 1) as f64;
        for fr in &self.frames {
            let (mut d, mut s, mut si, mut sd) = (0.0, 0.0, 0.0, 0.0);
            for &(an, wgt) in &self.corners {
                if wgt == 0.0 {
                    continue;
                }
                let t = &self.set.anchors[an];
                d += wgt * t.diffuse_at(st, fr.tau);
                if !with_lobe {
                    continue;
                }
                let x = (fr.tau - delta - st.tau_min) / st.tau_step;
                if !(0.0..=last).contains(&x) {
                    continue;
                }
                let i = (x as usize).min(st.tau_count - 2);
                let u = x - i as f64;
                let (a0, a1) = (&t.specular[e], &t.specular[e + 1]);
                let v0 = a0[i] + u * (a0[i + 1] - a0[i]);
                let v1 = a1[i] + u * (a1[i + 1] - a1[i]);
                let slope = (1.0 - f) * (a0[i + 1] - a0[i]) + f * (a1[i + 1] - a1[i]);
                s += wgt * ((1.0 - f) * v0 + f * v1);
                si += wgt * (v1 - v0);
                sd -= wgt * slope / st.tau_step;
            }
            d *= self.diffuse_scale;
            for &(b, w) in &fr.bins {
                if w > 0.0 {
                    let w = w / self.len[b];
                    bins[0][b] += w * d;
                    bins[1][b] += w * s;
                    bins[2][b] += w * si;
                    bins[3][b] += w * sd;
                }
            }
            frames.push((d, s));
        }
        Lobes { bins, frames }
    }

    /// The bin means of D and of every α entry's S, unshifted (δ = 0): `(D, S per entry)`, the
    /// same values as [`Self::lobes`] at each integer index, in one walk over the frames (the
    /// two-lobe fit's basis, `fit::two_lobe`).
    pub fn entry_lobes(&self) -> ([f64; MAX_K], Vec<[f64; MAX_K]>) {
        let st = &self.set.settings;
        let n = st.alphas.len();
        let last = (st.tau_count - 1) as f64;
        let (mut dbins, mut sbins) = ([0.0; MAX_K], vec![[0.0; MAX_K]; n]);
        let mut s = vec![0.0; n];
        for fr in &self.frames {
            let mut d = 0.0;
            s.fill(0.0);
            for &(an, wgt) in &self.corners {
                if wgt == 0.0 {
                    continue;
                }
                let t = &self.set.anchors[an];
                d += wgt * t.diffuse_at(st, fr.tau);
                let x = (fr.tau - st.tau_min) / st.tau_step;
                if !(0.0..=last).contains(&x) {
                    continue;
                }
                let i = (x as usize).min(st.tau_count - 2);
                let u = x - i as f64;
                for (v, a) in s.iter_mut().zip(&t.specular) {
                    *v += wgt * (a[i] + u * (a[i + 1] - a[i]));
                }
            }
            d *= self.diffuse_scale;
            for &(b, w) in &fr.bins {
                if w > 0.0 {
                    let w = w / self.len[b];
                    dbins[b] += w * d;
                    for (sb, v) in sbins.iter_mut().zip(&s) {
                        sb[b] += w * v;
                    }
                }
            }
        }
        (dbins, sbins)
    }

    /// The bin means of the diffuse vector's components V_x, V_y, V_z (D for a normal n̂ is
    /// n̂·V; the fit with normals, `fit::refine_normal`), scaled as D is.
    pub fn diffuse_vec_bins(&self) -> [[f64; MAX_K]; 3] {
        let st = &self.set.settings;
        let mut out = [[0.0; MAX_K]; 3];
        for fr in &self.frames {
            let mut v = [0.0; 3];
            for &(an, wgt) in self.corners.iter().filter(|c| c.1 != 0.0) {
                let a = self.set.anchors[an].diffuse_vec_at(st, fr.tau);
                (0..3).for_each(|c| v[c] += wgt * a[c] * self.diffuse_scale);
            }
            for &(b, w) in fr.bins.iter().filter(|b| b.1 > 0.0) {
                (0..3).for_each(|c| out[c][b] += w / self.len[b] * v[c]);
            }
        }
        out
    }

    /// The bins' noise covariance of channel `rho = (ρ_d, ρ_s)` with calibration scale `scale`
    /// under `noise` (unit-irradiance units): the diagonal and the entries (b − 1, b), from the
    /// frames of `lobes`. `rounding`: the stored means' relative rounding (a standard deviation).
    pub fn covariance(
        &self,
        lobes: &Lobes,
        rho: (f64, f64),
        scale: f64,
        noise: &NoiseModel,
        rounding: f64,
    ) -> ([f64; MAX_K], [f64; MAX_K]) {
        let (mut diag, mut off) = ([0.0; MAX_K], [0.0; MAX_K]);
        let mut coherent = noise.quant.as_ref().map(|q| (q, Coherent::new()));
        for (fr, &(d, s)) in self.frames.iter().zip(&lobes.frames) {
            let x = scale * (rho.0 * d + rho.1 * s);
            let mut v = noise.variance(x) / (scale * scale);
            let [(b0, w0), (b1, w1)] = fr.bins;
            if let Some((q, c)) = coherent.as_mut() {
                v -= c.add(q.position(x), noise.sensor_variance(x), [(b0, w0), (b1, w1)], scale);
            }
            diag[b0] += v * w0 * w0 / (self.len[b0] * self.len[b0]);
            if w1 > 0.0 {
                diag[b1] += v * w1 * w1 / (self.len[b1] * self.len[b1]);
                let (lo, hi) = (b0.min(b1), b0.max(b1));
                if hi == lo + 1 {
                    off[hi] += v * w0 * w1 / (self.len[b0] * self.len[b1]);
                }
            }
        }
        if let Some((_, c)) = coherent {
            c.add_to(&self.len[..self.k], &mut diag, &mut off);
        }
        for b in 0..self.k {
            let m = rho.0 * lobes.bins[0][b] + rho.1 * lobes.bins[1][b];
            let q = rounding * m.abs();
            diag[b] += q * q;
        }
        (diag, off)
    }
}

/// The coherent part of the frames' rounding summed per bin ([`super::quantisation`]): per bin
/// and harmonic k, Σ w Aₖ (cos 2πkc, sin 2πkc) over the bin's frames (unit-irradiance units).
struct Coherent {
    sums: [[[f64; 2]; HARMONICS]; MAX_K],
}

impl Coherent {
    fn new() -> Self {
        Coherent {
            sums: [[[0.0; 2]; HARMONICS]; MAX_K],
        }
    }

    /// Adds a frame at code position `at` with sensor variance `sensor` (camera units) and its
    /// bins' weights `bins`; returns the variance of its coherent part (unit-irradiance
    /// units), which the caller takes off the frame's independent variance.
    fn add(&mut self, at: CodePosition, sensor: f64, bins: [(usize, f64); 2], scale: f64) -> f64 {
        let amps = coherent_amplitudes(at.step, sensor);
        let tau = std::f64::consts::TAU;
        let mut coherent = 0.0;
        for (j, a) in amps.iter().enumerate() {
            let (sin, cos) = (tau * (j + 1) as f64 * at.code).sin_cos();
            for &(b, w) in bins.iter().filter(|(_, w)| *w > 0.0) {
                self.sums[b][j][0] += w * a * cos / scale;
                self.sums[b][j][1] += w * a * sin / scale;
            }
            coherent += a * a / 2.0;
        }
        coherent / (scale * scale)
    }

    /// Each bin's coherent variance into `diag` and the neighbours' covariance into `off`
    /// (`off[b]` between bins b − 1 and b), bins of lengths `len`.
    fn add_to(&self, len: &[f64], diag: &mut [f64; MAX_K], off: &mut [f64; MAX_K]) {
        let dot = |a: &[[f64; 2]; HARMONICS], b: &[[f64; 2]; HARMONICS]| {
            a.iter()
                .zip(b)
                .map(|(x, y)| (x[0] * y[0] + x[1] * y[1]) / 2.0)
                .sum::<f64>()
        };
        for b in 0..len.len() {
            diag[b] += dot(&self.sums[b], &self.sums[b]) / (len[b] * len[b]);
            if b > 0 {
                off[b] += dot(&self.sums[b - 1], &self.sums[b]) / (len[b - 1] * len[b]);
            }
        }
    }
}
