//! Where a relit error lies: a class of pixels split per material into its pixels inside the
//! material and on its edges (a 4-neighbour of another material), and into those the mask flags
//! while valid; for each, the pixels, their share of the squared error and the class's PSNR
//! without them (issue 24 §1's near-specular target, `tests/models.rs`); and which of a fit's
//! values carries the error at the pixels flagged `laser edge` (the truth's substituted there).

use lls::maps::{mask, Maps};
use lls::metrics::psnr;
use lls::render::{render_point_lights, PointLight};

/// The PSNR of `fit` relit under `light` against `truth_relit` over the pixels of `class`, and
/// with the true maps' (`truth`) normals, heights, reflectance (ρ_d, ρ_s, α) or all three
/// substituted at those of them flagged `LASER_EDGE`: which of its values carries the error
/// there. Printed, with the median and 90th percentile of the normals' error there (degrees).
pub fn substituted((truth_relit, light): (&[[f32; 3]], &PointLight), (fit, truth): (&Maps, &Maps), class: &[bool]) {
    let edge: Vec<usize> = (0..class.len())
        .filter(|&p| class[p] && fit.mask[p] & mask::LASER_EDGE != 0)
        .collect();
    let (tn, fnm) = (truth.normal.as_ref().unwrap(), fit.normal.as_ref().unwrap());
    let angle = |p: usize| {
        (0..3)
            .map(|k| (tn[p][k] * fnm[p][k]) as f64)
            .sum::<f64>()
            .clamp(-1.0, 1.0)
            .acos()
    };
    let mut off: Vec<f64> = edge.iter().map(|&p| angle(p).to_degrees()).collect();
    off.sort_by(|a, b| a.total_cmp(b));
    let at = |q: f64| {
        off.get(((off.len().max(1) - 1) as f64 * q) as usize)
            .copied()
            .unwrap_or(0.0)
    };
    eprintln!(
        "  laser edge: normal {:.2}° / {:.2}° off (median / p90); relit with the truth's at those pixels:",
        at(0.5),
        at(0.9)
    );
    for (name, take) in [("normal", [true, false, false]), ("height", [false, true, false])]
        .into_iter()
        .chain([("reflectance", [false, false, true]), ("all three", [true; 3])])
    {
        let mut m = fit.clone();
        for &p in &edge {
            if take[0] {
                m.normal.as_mut().unwrap()[p] = tn[p];
            }
            if take[1] {
                m.displacement_mm.as_mut().unwrap()[p] = truth.displacement_mm.as_ref().unwrap()[p];
            }
            if take[2] {
                m.material.rho_d[p] = truth.material.rho_d[p];
                m.material.rho_s[p] = truth.material.rho_s[p];
                m.material.alpha[p] = truth.material.alpha[p];
            }
        }
        let relit = render_point_lights(&m, std::slice::from_ref(light));
        eprintln!("    {name:<12} {:.1} dB", psnr(truth_relit, &relit, Some(class)));
    }
}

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
