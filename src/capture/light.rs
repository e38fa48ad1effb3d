//! The linear light source and its motion (paper §3, §4.2).
//!
//! The tube is a luminous cylinder of diameter `tube_diameter_mm` and length `tube_length_mm`
//! whose axis lies at height h = `height_mm` above the xz plane. A pass mounts it at angle β about
//! the y axis: the axis direction is â = (cos β, 0, −sin β) and the gantry moves it along the
//! horizontal normal n̂ = (sin β, 0, cos β) (β = 0: axis along x, motion along +z). Each frame of
//! a pass records the axis centre l(t) (x, z in mm; y = h). The laser plane trails the tube by the
//! offset d (§3: 38 mm): l(t) = l̂(t) + (d sin β, h, d cos β).

use crate::Vec3;

/// Physical constants of the light rig.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LightRig {
    /// Diameter of the luminous cylinder, mm (§3: 1 cm).
    pub tube_diameter_mm: f64,
    /// Length of the luminous cylinder along its axis, mm (§3: 50 cm).
    pub tube_length_mm: f64,
    /// Height h of the tube's axis above the light box (the xz plane).
    pub height_mm: f64,
    /// Distance d from the tube's axis back to the laser plane.
    pub laser_offset_mm: f64,
}

impl Default for LightRig {
    /// The paper's rig: 1 cm × 50 cm tube at about 6 cm, laser 38 mm behind.
    fn default() -> Self {
        Self {
            tube_diameter_mm: 10.0,
            tube_length_mm: 500.0,
            height_mm: 60.0,
            laser_offset_mm: 38.0,
        }
    }
}

impl LightRig {
    /// Radius of the tube, mm (half its diameter).
    pub fn radius_mm(&self) -> f64 {
        0.5 * self.tube_diameter_mm
    }
}

/// One sweep of the light over the object.
#[derive(Clone, Debug, PartialEq)]
pub struct Pass {
    /// The pass's name in the manifest (named in errors and outputs).
    pub name: String,
    /// Mounting angle β about the y axis, radians.
    pub beta_rad: f64,
    /// Frame files in order (absolute paths).
    pub frames: Vec<std::path::PathBuf>,
    /// Axis centre of the tube (x, z) in mm, one per frame.
    pub light_xz_mm: Vec<[f64; 2]>,
    /// The exposures of a bracketed pass (issue 20 §2; `frames` is then its first exposure's):
    /// the fit reads every exposure of a frame position and merges them into one frame.
    pub bracket: Option<super::Bracket>,
}

impl Pass {
    /// Unit direction of the tube's axis, â.
    pub fn axis_dir(&self) -> Vec3 {
        axis_dir(self.beta_rad)
    }

    /// Unit horizontal normal of the tube (the direction the gantry moves it), n̂.
    pub fn across_dir(&self) -> Vec3 {
        across_dir(self.beta_rad)
    }

    /// Number of frames of the pass (frame positions: a bracket's exposures of one position
    /// are one frame).
    pub fn frame_count(&self) -> usize {
        self.frames.len()
    }

    /// Number of files of the pass: its frames × its exposures.
    pub fn files(&self) -> u64 {
        let exposures = self.bracket.as_ref().map_or(1, |b| b.frames.len());
        (self.frames.len() * exposures) as u64
    }

    /// The files of frame position `f`, one per exposure (just `frames[f]` without a bracket).
    pub fn exposure_files(&self, f: usize) -> Vec<&std::path::Path> {
        match &self.bracket {
            Some(b) => b.frames.iter().map(|e| e[f].as_path()).collect(),
            None => vec![self.frames[f].as_path()],
        }
    }

    /// The tube axis centre at fractional frame `t_frame`, by linear inter/extrapolation of the
    /// per-frame positions; y is the rig's height.
    pub fn light_centre_mm(&self, t_frame: f64, height_mm: f64) -> Vec3 {
        let n = self.light_xz_mm.len();
        let xz = if n == 1 {
            self.light_xz_mm[0]
        } else {
            let i = (t_frame.floor() as isize).clamp(0, n as isize - 2) as usize;
            let f = t_frame - i as f64;
            let a = self.light_xz_mm[i];
            let b = self.light_xz_mm[i + 1];
            [a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])]
        };
        Vec3::new(xz[0], height_mm, xz[1])
    }

    /// Signed horizontal distance (mm) from the tube axis at frame `i` to point `p`, along n̂
    /// (`n`, [`Pass::across_dir`]: a search asks for many frames' offsets of one point, so n̂'s
    /// sine and cosine are taken once, not per frame).
    #[inline]
    fn offset_along(&self, i: usize, p: &Vec3, n: &Vec3) -> f64 {
        let c = self.light_xz_mm[i];
        (p.x - c[0]) * n.x + (p.z - c[1]) * n.z
    }

    /// The fractional frame at which the axis' horizontal line passes through the horizontal
    /// position of `p` (offset 0), found on the piecewise-linear motion; None if the pass never
    /// gets there (it is then extrapolated from the two end frames only if `extrapolate`).
    pub fn frame_at_offset(&self, p: &Vec3, extrapolate: bool) -> Option<f64> {
        let n = self.light_xz_mm.len();
        if n < 2 {
            return None;
        }
        let dir = self.across_dir();
        let offset = |i: usize| self.offset_along(i, p, &dir);
        // When the ends bracket a crossing, bisection finds it in O(log n) (for a gantry that
        // moves one way it is the only one; one that reverses in a slip crosses a point there
        // several times, and any of those crossings, all within the slip, may be returned).
        // Otherwise scan for the first.
        let (o0, o1) = (offset(0), offset(n - 1));
        if ends_bracket(o0, o1) {
            return Some(bisect_crossing(0, n - 1, o0, &offset).0);
        }
        let mut prev = o0;
        for i in 1..n {
            let cur = offset(i);
            if (prev >= 0.0 && cur <= 0.0) || (prev <= 0.0 && cur >= 0.0) {
                if prev == cur {
                    return Some(i as f64 - 1.0);
                }
                return Some(i as f64 - 1.0 + prev / (prev - cur));
            }
            prev = cur;
        }
        if !extrapolate {
            return None;
        }
        let (a, b) = if offset(0).abs() < offset(n - 1).abs() {
            (0, 1)
        } else {
            (n - 2, n - 1)
        };
        let oa = offset(a);
        let ob = offset(b);
        if (oa - ob).abs() < 1e-12 {
            return None;
        }
        Some(a as f64 + oa / (oa - ob))
    }
}

/// A pass prepared for finding the crossing frames of many points (registering every pixel,
/// §4.2): n̂ taken once, and — where the light's positions move one way across n̂, as a gantry
/// does — a search that starts from a neighbouring point's answer. Its answers are those of
/// [`Pass::frame_at_offset`], bit for bit: when the sweep moves one way and the ends bracket the
/// point, the frame interval holding the crossing is unique, and both searches find it; for any
/// other sweep or point this defers to [`Pass::frame_at_offset`].
#[derive(Clone, Debug)]
pub struct Sweep<'a> {
    pass: &'a Pass,
    across: Vec3,
    one_way: bool,
}

impl<'a> Sweep<'a> {
    /// Prepares `pass`: takes n̂ and checks whether its light positions move one way across it.
    pub fn new(pass: &'a Pass) -> Self {
        let across = pass.across_dir();
        let along = |c: &[f64; 2]| c[0] * across.x + c[1] * across.z;
        // Each step moves the light by at least a micrometre across n̂, all the same way, or
        // not at all (a repeated position): no rounding of the offsets can then reorder them.
        let steps: Vec<f64> = pass
            .light_xz_mm
            .windows(2)
            .filter(|w| w[0] != w[1])
            .map(|w| along(&w[1]) - along(&w[0]))
            .collect();
        let one_way = steps.iter().all(|&d| d >= 1e-3) || steps.iter().all(|&d| d <= -1e-3);
        Self { pass, across, one_way }
    }

    /// [`Pass::frame_at_offset`] of `p`, searched from frame `*hint` (any value; set to the
    /// frame found, for the next point).
    pub fn frame_at_offset(&self, p: &Vec3, extrapolate: bool, hint: &mut usize) -> Option<f64> {
        let n = self.pass.light_xz_mm.len();
        if n < 2 || !self.one_way {
            return self.pass.frame_at_offset(p, extrapolate);
        }
        let offset = |i: usize| self.pass.offset_along(i, p, &self.across);
        let (o0, o1) = (offset(0), offset(n - 1));
        if !ends_bracket(o0, o1) {
            return self.pass.frame_at_offset(p, extrapolate);
        }
        // True on frames before the crossing, false from it on (one interval: the sweep moves
        // one way); true at 0, false at n − 1.
        let before = |i: usize| before_crossing(offset(i), o0);
        // Gallop from the hint to an interval [lo, hi] with before(lo), !before(hi); bisect it.
        let (mut lo, mut hi);
        let start = (*hint).min(n - 2);
        let mut step = 1;
        if before(start) {
            lo = start;
            loop {
                let next = (lo + step).min(n - 1);
                if before(next) {
                    lo = next;
                    step *= 2;
                } else {
                    hi = next;
                    break;
                }
            }
        } else {
            hi = start;
            loop {
                let next = hi.saturating_sub(step);
                if before(next) {
                    lo = next;
                    break;
                }
                hi = next;
                step *= 2;
            }
        }
        let (t, frame) = bisect_crossing(lo, hi, o0, &offset);
        *hint = frame;
        Some(t)
    }
}

/// Whether the first and last frames' offsets `o0`, `o1` lie on either side of the point (the
/// sweep crosses it in between).
fn ends_bracket(o0: f64, o1: f64) -> bool {
    o0 > 0.0 && o1 < 0.0 || o0 < 0.0 && o1 > 0.0
}

/// Whether offset `o` lies on the side of the first frame's offset `o0` (and is not 0): the
/// frame comes before the crossing.
fn before_crossing(o: f64, o0: f64) -> bool {
    (o >= 0.0) == (o0 >= 0.0) && o != 0.0
}

/// The crossing between frames `lo` and `hi` (`lo` before it, `hi` not, by
/// [`before_crossing`] against `o0`; offsets from `offset`): bisected to one frame, then
/// interpolated between the offsets at its ends. The fractional frame and the frame it lies
/// after.
fn bisect_crossing(mut lo: usize, mut hi: usize, o0: f64, offset: &impl Fn(usize) -> f64) -> (f64, usize) {
    while hi - lo > 1 {
        let mid = (lo + hi) / 2;
        if before_crossing(offset(mid), o0) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let (prev, cur) = (offset(lo), offset(lo + 1));
    if prev == cur {
        return (lo as f64, lo);
    }
    (lo as f64 + prev / (prev - cur), lo)
}

/// Unit direction of the tube's axis for mounting angle β.
pub fn axis_dir(beta_rad: f64) -> Vec3 {
    Vec3::new(beta_rad.cos(), 0.0, -beta_rad.sin())
}

/// Unit horizontal normal of the tube for mounting angle β.
pub fn across_dir(beta_rad: f64) -> Vec3 {
    Vec3::new(beta_rad.sin(), 0.0, beta_rad.cos())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pass(beta_deg: f64) -> Pass {
        let n = across_dir(beta_deg.to_radians());
        let light_xz_mm = (0..100)
            .map(|i| [n.x * (i as f64 - 50.0), n.z * (i as f64 - 50.0)])
            .collect();
        Pass {
            name: "p".into(),
            beta_rad: beta_deg.to_radians(),
            frames: vec![],
            light_xz_mm,
            bracket: None,
        }
    }

    #[test]
    fn overhead_frame_is_exact() {
        let p = pass(15.0);
        let pt = Vec3::new(3.0, 0.0, 7.25);
        let t = p.frame_at_offset(&pt, false).unwrap();
        let c = p.light_centre_mm(t, 60.0);
        let off = (pt - c).dot(&p.across_dir());
        assert!(off.abs() < 1e-9, "{off}");
        assert!(p.axis_dir().dot(&p.across_dir()).abs() < 1e-12);
    }

    #[test]
    fn sweep_search_from_any_hint_is_the_bisection() {
        // One-way sweeps (with a repeated position and uneven steps), a sweep that reverses
        // (deferred to the pass), points inside, at and beyond the ends; every hint.
        let mut uneven = pass(15.0);
        for (i, c) in uneven.light_xz_mm.iter_mut().enumerate() {
            let t = i as f64 + 0.3 * (i as f64 * 0.7).sin();
            let n = across_dir(15f64.to_radians());
            *c = [n.x * (t - 50.0), n.z * (t - 50.0)];
        }
        uneven.light_xz_mm[40] = uneven.light_xz_mm[39];
        let mut slip = pass(0.0);
        slip.light_xz_mm[30] = slip.light_xz_mm[33];
        for (k, p) in [pass(15.0), pass(-15.0), uneven, slip].into_iter().enumerate() {
            let sweep = Sweep::new(&p);
            assert_eq!(sweep.one_way, k < 3, "sweep {k}");
            for q in 0..60 {
                let pt = Vec3::new(q as f64 * 0.37 - 9.0, 0.0, q as f64 * 1.9 - 60.0);
                for extrapolate in [false, true] {
                    let want = p.frame_at_offset(&pt, extrapolate);
                    for h in [0, 1, 17, 49, 50, 98, 99, 500] {
                        let mut hint = h;
                        let got = sweep.frame_at_offset(&pt, extrapolate, &mut hint);
                        assert_eq!(got.map(f64::to_bits), want.map(f64::to_bits), "{pt:?} hint {h}");
                    }
                }
            }
        }
    }

    #[test]
    fn outside_pass_is_none_unless_extrapolated() {
        let p = pass(0.0);
        let pt = Vec3::new(0.0, 0.0, 80.0);
        assert!(p.frame_at_offset(&pt, false).is_none());
        let t = p.frame_at_offset(&pt, true).unwrap();
        assert!((t - 130.0).abs() < 1e-9);
    }
}
