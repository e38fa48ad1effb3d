//! The requested inner-corner pattern inside a detected grid that is larger (paper §4.1: the
//! board's corners fix the camera; issue 20 §3: real photographs).
//!
//! The pattern the caller gives (`--inner-corners COLSxROWS`) is the board's full inner-corner
//! grid. A detection with more rows or columns than that has taken in lines that are not the
//! board's: corners along the board's outer edge or the background, or a line only partly in
//! view. Such lines are dropped from the grid's border inwards, one at a time, while the grid is
//! larger than the pattern (in either orientation):
//!
//! - a border line is **partial** when it holds fewer than 80 % of the corners its length
//!   within the grid would;
//! - it is **inconsistent** when its corners are not where the three lines inside it put them:
//!   the median over its corners of |p − (3 p₁ − 3 p₂ + p₃)| / |p₁ − p₂| (a quadratic
//!   extrapolation along the grid, which follows perspective and lens distortion; p₁…p₃ the
//!   corners one, two, three lines in) exceeds 0.25 of a square.
//!
//! Of the border lines that are partial or inconsistent, the one with the fewest corners goes
//! first (ties: the larger extrapolation error). When every border line is complete and
//! consistent, the board really has more corners than the pattern: the pattern is then taken
//! centred on the grid when the excess is even along both sides (its centre, the world origin
//! of the first view, is then the board's centre), and refused otherwise — a pattern that cannot
//! be centred would move the origin by half a square.
//!
//! When the pattern fits the grid in both orientations (a square-ish detection), both are tried
//! and the one keeping more corners wins (ties: the unturned one).

/// A grid line dropped from the detection, in words (for the calibration's report).
pub type DroppedLine = String;

/// The pattern's corners (index j · cols + i; None where not found) and the lines dropped.
pub type Pattern = (Vec<Option<[f64; 2]>>, Vec<DroppedLine>);

/// Where a corner of the detection lies: grid label (u, v) and continuous pixel position.
pub type Label = (i32, i32, [f64; 2]);

/// A border line is partial below this fraction of its length.
const PARTIAL_FRACTION: f64 = 0.8;
/// A border line is inconsistent above this median extrapolation error, in squares.
const INCONSISTENT_SQUARES: f64 = 0.25;

/// The detection on its bounding grid: `at[v * nu + u]`.
struct Grid {
    nu: usize,
    nv: usize,
    at: Vec<Option<[f64; 2]>>,
}

/// A window [u0, u1) × [v0, v1) of the grid.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Window {
    u0: usize,
    u1: usize,
    v0: usize,
    v1: usize,
}

/// One of a window's four border lines: a column (`vertical`) or a row, at the low or high end.
#[derive(Clone, Copy, Debug)]
struct Border {
    vertical: bool,
    high: bool,
}

impl Grid {
    fn new(labels: &[Label]) -> Self {
        let (u0, v0) = labels
            .iter()
            .fold((i32::MAX, i32::MAX), |(a, b), l| (a.min(l.0), b.min(l.1)));
        let (u1, v1) = labels
            .iter()
            .fold((i32::MIN, i32::MIN), |(a, b), l| (a.max(l.0), b.max(l.1)));
        let (nu, nv) = ((u1 - u0 + 1) as usize, (v1 - v0 + 1) as usize);
        let mut at = vec![None; nu * nv];
        for &(u, v, p) in labels {
            at[(v - v0) as usize * nu + (u - u0) as usize] = Some(p);
        }
        Self { nu, nv, at }
    }

    fn get(&self, u: isize, v: isize, w: &Window) -> Option<[f64; 2]> {
        let inside = (w.u0 as isize..w.u1 as isize).contains(&u) && (w.v0 as isize..w.v1 as isize).contains(&v);
        inside.then(|| self.at[v as usize * self.nu + u as usize]).flatten()
    }

    /// The border line's corner count, its length, and its median extrapolation error (squares;
    /// None where no corner has three neighbours inside).
    fn line_quality(&self, w: &Window, b: Border) -> (usize, usize, Option<f64>) {
        // The line's fixed coordinate, the step inwards, and the positions along it.
        let (fixed, inward): (isize, isize) = match (b.vertical, b.high) {
            (true, false) => (w.u0 as isize, 1),
            (true, true) => (w.u1 as isize - 1, -1),
            (false, false) => (w.v0 as isize, 1),
            (false, true) => (w.v1 as isize - 1, -1),
        };
        let along = if b.vertical { w.v0..w.v1 } else { w.u0..w.u1 };
        let len = along.len();
        let at = |k: isize, t: isize| {
            let c = fixed + k * inward;
            if b.vertical {
                self.get(c, t, w)
            } else {
                self.get(t, c, w)
            }
        };
        let (mut count, mut errs) = (0, Vec::new());
        for t in along.map(|t| t as isize) {
            let Some(p) = at(0, t) else { continue };
            count += 1;
            if let (Some(p1), Some(p2), Some(p3)) = (at(1, t), at(2, t), at(3, t)) {
                let pred = [0, 1].map(|c| 3.0 * p1[c] - 3.0 * p2[c] + p3[c]);
                let square = (p1[0] - p2[0]).hypot(p1[1] - p2[1]);
                if square > 0.0 {
                    errs.push((p[0] - pred[0]).hypot(p[1] - pred[1]) / square);
                }
            }
        }
        errs.sort_by(|a, b| a.total_cmp(b));
        (count, len, (!errs.is_empty()).then(|| errs[errs.len() / 2]))
    }

    fn count(&self, w: &Window) -> usize {
        (w.v0..w.v1)
            .flat_map(|v| (w.u0..w.u1).map(move |u| (u, v)))
            .filter(|&(u, v)| self.at[v * self.nu + u].is_some())
            .count()
    }
}

/// Shrinks the whole grid to an `a` × `b` window (u × v) by the rules of the module docs; the
/// window and the lines dropped, or the problem in words.
fn trim(g: &Grid, a: usize, b: usize) -> Result<(Window, Vec<DroppedLine>), String> {
    let mut w = Window {
        u0: 0,
        u1: g.nu,
        v0: 0,
        v1: g.nv,
    };
    let mut dropped = Vec::new();
    while w.u1 - w.u0 > a || w.v1 - w.v0 > b {
        let mut bad: Vec<(Border, usize, usize, f64)> = Vec::new();
        for vertical in [true, false] {
            let excess = if vertical { w.u1 - w.u0 > a } else { w.v1 - w.v0 > b };
            if !excess {
                continue;
            }
            for high in [false, true] {
                let border = Border { vertical, high };
                let (count, len, err) = g.line_quality(&w, border);
                let partial = (count as f64) < PARTIAL_FRACTION * len as f64;
                let inconsistent = err.is_some_and(|e| e > INCONSISTENT_SQUARES);
                if partial || inconsistent {
                    bad.push((border, count, len, err.unwrap_or(0.0)));
                }
            }
        }
        let Some(&(border, count, len, err)) = bad.iter().min_by(|x, y| x.1.cmp(&y.1).then(y.3.total_cmp(&x.3))) else {
            return centred(&w, a, b).map(|c| (c, dropped));
        };
        let what = if border.vertical { "column" } else { "row" };
        let side = match (border.vertical, border.high) {
            (true, false) => "left",
            (true, true) => "right",
            (false, false) => "top",
            (false, true) => "bottom",
        };
        let why = if (count as f64) < PARTIAL_FRACTION * len as f64 {
            format!("partial, {count} of {len} corners")
        } else {
            format!("inconsistent, {err:.2} of a square off the grid")
        };
        dropped.push(format!("the {side} {what} ({why})"));
        match (border.vertical, border.high) {
            (true, false) => w.u0 += 1,
            (true, true) => w.u1 -= 1,
            (false, false) => w.v0 += 1,
            (false, true) => w.v1 -= 1,
        }
    }
    Ok((w, dropped))
}

/// The `a` × `b` window centred on `w`, whose lines are all complete and consistent; refused
/// when the excess along a side is odd.
fn centred(w: &Window, a: usize, b: usize) -> Result<Window, String> {
    let (eu, ev) = (w.u1 - w.u0 - a, w.v1 - w.v0 - b);
    if eu % 2 == 1 || ev % 2 == 1 {
        return Err(format!(
            "the board shows {}×{} complete inner corners; a {a}×{b} pattern cannot be centred on it",
            w.u1 - w.u0,
            w.v1 - w.v0
        ));
    }
    Ok(Window {
        u0: w.u0 + eu / 2,
        u1: w.u1 - eu / 2,
        v0: w.v0 + ev / 2,
        v1: w.v1 - ev / 2,
    })
}

/// The requested pattern (`cols` × `rows` inner corners) from the detector's labelled corners,
/// in the board's order (index j · cols + i, a board seen turned by 90° turned back), and the
/// lines dropped from the detection. `Err` holds the problem in words: a grid smaller than the
/// pattern (`Err(None)`), or one that holds no centred pattern (`Err(Some(problem))`).
pub fn select_pattern(labels: &[Label], cols: usize, rows: usize) -> Result<Pattern, Option<String>> {
    if labels.is_empty() {
        return Err(None);
    }
    let g = Grid::new(labels);
    let mut best: Option<(bool, Window, Vec<DroppedLine>, usize)> = None;
    let mut problem = None;
    for transposed in [false, true] {
        if transposed && rows == cols {
            continue;
        }
        let (a, b) = if transposed { (rows, cols) } else { (cols, rows) };
        if g.nu < a || g.nv < b {
            continue;
        }
        match trim(&g, a, b) {
            Ok((w, dropped)) => {
                let kept = g.count(&w);
                if best.as_ref().is_none_or(|x| kept > x.3) {
                    best = Some((transposed, w, dropped, kept));
                }
            }
            Err(p) => problem = Some(p),
        }
    }
    let Some((transposed, w, dropped, _)) = best else {
        return Err(problem);
    };
    let mut corners_px: Vec<Option<[f64; 2]>> = vec![None; cols * rows];
    let nu = w.u1 - w.u0;
    for v in w.v0..w.v1 {
        for u in w.u0..w.u1 {
            let (a, b) = (u - w.u0, v - w.v0);
            // A board seen turned by 90°: a proper rotation of the labels keeps the frame
            // right-handed.
            let (i, j) = if transposed { (b, nu - 1 - a) } else { (a, b) };
            corners_px[j * cols + i] = g.at[v * g.nu + u];
        }
    }
    Ok((corners_px, dropped))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A perspective-like grid of `nu` × `nv` corners with 10 px squares.
    fn grid(nu: i32, nv: i32) -> Vec<Label> {
        let mut out = Vec::new();
        for v in 0..nv {
            for u in 0..nu {
                let (x, y) = (u as f64 * 10.0, v as f64 * 10.0);
                let s = 1.0 / (1.0 + 0.002 * y);
                out.push((u + 5, v - 3, [100.0 + x * s, 50.0 + y * s + 0.0005 * x * x]));
            }
        }
        out
    }

    fn corner(c: &[Option<[f64; 2]>], cols: usize, i: usize, j: usize) -> [f64; 2] {
        c[j * cols + i].unwrap()
    }

    #[test]
    fn exact_grid_is_taken_as_is() {
        let l = grid(13, 12);
        let (c, dropped) = select_pattern(&l, 13, 12).unwrap();
        assert!(dropped.is_empty() && c.iter().all(|p| p.is_some()));
        assert_eq!(corner(&c, 13, 0, 0), l[0].2);
    }

    #[test]
    fn a_partial_extra_row_is_dropped() {
        // 13 × 12 board; the detector took in 5 corners of a 13th row below it.
        let mut l = grid(13, 13);
        l.retain(|&(u, v, _)| v < 9 || [5, 8, 9, 12, 16].contains(&u));
        let (c, dropped) = select_pattern(&l, 13, 12).unwrap();
        assert_eq!(dropped.len(), 1, "{dropped:?}");
        assert!(
            dropped[0].contains("bottom row") && dropped[0].contains("partial"),
            "{dropped:?}"
        );
        assert_eq!(corner(&c, 13, 0, 0), grid(13, 13)[0].2);
        assert!(c.iter().all(|p| p.is_some()));
    }

    #[test]
    fn a_complete_but_inconsistent_extra_column_is_dropped() {
        // 14 × 12 found for a 13 × 12 board: the left column lies 0.4 of a square off the grid.
        let mut l = grid(14, 12);
        for p in l.iter_mut().filter(|p| p.0 == 5) {
            p.2[0] -= 4.0;
        }
        let (c, dropped) = select_pattern(&l, 13, 12).unwrap();
        assert!(
            dropped.len() == 1 && dropped[0].contains("left column") && dropped[0].contains("inconsistent"),
            "{dropped:?}"
        );
        assert_eq!(corner(&c, 13, 0, 0), grid(14, 12)[1].2);
    }

    #[test]
    fn a_larger_complete_board_gives_the_centred_pattern_or_a_refusal() {
        let l = grid(11, 9);
        let (c, dropped) = select_pattern(&l, 9, 7).unwrap();
        assert!(dropped.is_empty());
        // Centred: the pattern's (0, 0) is the board's (1, 1).
        assert_eq!(corner(&c, 9, 0, 0), grid(11, 9)[11 + 1].2);
        let e = select_pattern(&grid(9, 7), 8, 6).unwrap_err().unwrap();
        assert!(e.contains("9×7") && e.contains("cannot be centred"), "{e}");
        assert!(select_pattern(&grid(8, 6), 9, 7).unwrap_err().is_none());
    }

    #[test]
    fn a_board_seen_turned_is_turned_back() {
        // 12 × 13 found for 13 × 12: turned by 90°; (0, 0) is the detection's (11, 0).
        let l = grid(12, 13);
        let (c, dropped) = select_pattern(&l, 13, 12).unwrap();
        assert!(dropped.is_empty());
        assert_eq!(corner(&c, 13, 0, 0), l[11].2);
    }
}
