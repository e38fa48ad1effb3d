//! Where a relit error lies: a class of pixels split per material into its pixels inside the
//! material and on its edges (a 4-neighbour of another material), and into those the mask flags
//! while valid; for each, the pixels, their share of the squared error and the class's PSNR
//! without them (issue 24 §1's near-specular target, `tests/models.rs`).

use lls::maps::mask;
use lls::metrics::psnr;

/// Prints the breakdown of `relit` against `truth` over the pixels of `class`, with each
/// pixel's material `ids` (names `names`, an image `width` wide) and the fit's `flags`.
pub fn print(
    label: &str,
    (truth, relit): (&[[f32; 3]], &[[f32; 3]]),
    class: &[bool],
    (ids, names, width): (&[u16], &[String], usize),
    flags: &[u32],
) {
    let (w, n) = (width, class.len());
    let edge = |p: usize| {
        let (i, j) = (p % w, p / w);
        let near = [
            (i > 0, p.wrapping_sub(1)),
            (i + 1 < w, p + 1),
            (j > 0, p.wrapping_sub(w)),
            (p + w < n, p + w),
        ];
        near.iter().any(|&(inside, q)| inside && ids[q] != ids[p])
    };
    let sq = |p: usize| {
        (0..3)
            .map(|k| ((truth[p][k] - relit[p][k]) as f64).powi(2))
            .sum::<f64>()
    };
    let total: f64 = (0..n).filter(|&p| class[p]).map(sq).sum();
    let count = class.iter().filter(|&&v| v).count();
    eprintln!("{label}: {:.1} dB over {count} pixels", psnr(truth, relit, Some(class)));
    let mut subsets: Vec<(String, Vec<bool>)> = Vec::new();
    for (m, name) in names.iter().enumerate() {
        for (place, on_edge) in [("inside", false), ("edges", true)] {
            let sel = (0..n)
                .map(|p| class[p] && ids[p] as usize == m && edge(p) == on_edge)
                .collect();
            subsets.push((format!("{name} {place}"), sel));
        }
    }
    let bits = [
        (mask::LASER_EDGE, "laser edge"),
        (mask::CENSORED, "censored"),
        (mask::NO_SPECULAR, "no specular"),
        (mask::TWO_LOBES, "two lobes"),
    ];
    for (bit, name) in bits {
        subsets.push((
            format!("flagged {name}"),
            (0..n).map(|p| class[p] && flags[p] & bit != 0).collect(),
        ));
    }
    for (name, sel) in subsets {
        let count = sel.iter().filter(|&&v| v).count();
        if count == 0 {
            continue;
        }
        let share: f64 = (0..n).filter(|&p| sel[p]).map(sq).sum::<f64>() / total;
        let rest: Vec<bool> = (0..n).map(|p| class[p] && !sel[p]).collect();
        eprintln!(
            "  {name:<24} {count:>5} px, {:>5.1} % of the squared error, without them {:.1} dB",
            100.0 * share,
            psnr(truth, relit, Some(&rest))
        );
    }
}
