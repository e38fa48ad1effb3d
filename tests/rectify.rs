//! `lls rectify` (issue 21 §1): the simulated test card and manuscript fitted, rectified onto the
//! object's plane and compared with their truth rendered directly in the rectified frame
//! (`simulate::rectified_truth`): ρ_d within 0.01, ρ_s and α within 5 % on interior texels,
//! normals within 2°; a straight edge of the card stays straight within 0.5 texel; a known
//! distance on the card measured in the rectified image within 0.2 % (across and in depth on a
//! card whose camera pixels integrate their footprint). And the command line:
//! bad flags named, the input folder untouched, `lls fit --rectify`, `lls evaluate` of
//! rectified maps.

use crate::common;

use lls::capture::Capture;
use lls::evaluate::{format_geometry, format_scores, score_geometry_with, score_materials};
use lls::maps::Maps;
use lls::rectify::{rectify, Grid, ObjectHints, RectifySettings};
use lls::simulate::rectified_truth::rectified_truth;
use lls::simulate::{Manuscript, Target, TestCard};
use std::path::Path;

/// A fit rectified at the default scale and region, with its truth in the same frame.
struct Rectified {
    maps: Maps,
    grid: Grid,
    truth: Maps,
    /// Per texel: its material id where its footprint, widened by one camera pixel's ground
    /// size on every side, lies inside that one material (u16::MAX elsewhere).
    interior_ids: Vec<u16>,
}

fn rectified(case: &common::Case, target: &dyn Target, translucent: bool) -> Rectified {
    rectified_at(case, target, translucent, None)
}

fn rectified_at(case: &common::Case, target: &dyn Target, translucent: bool, mm_per_px: Option<f64>) -> Rectified {
    let hints = ObjectHints::from_capture(&Capture::load(&case.scan).unwrap());
    let t0 = std::time::Instant::now();
    let settings = RectifySettings {
        mm_per_px,
        region_mm: None,
    };
    let maps = rectify(&case.fit.maps, &settings, &hints, &|_, _| {}).unwrap();
    let grid = Grid::of(&maps).unwrap();
    eprintln!(
        "{}: {}×{} camera pixels rectified to {}×{} texels of {:.4} mm from x {:.2}, z {:.2} in {:.3} s",
        target.name(),
        case.fit.maps.width(),
        case.fit.maps.height(),
        grid.width,
        grid.height,
        grid.rectified.mm_per_px,
        grid.rectified.x0_mm,
        grid.rectified.z0_mm,
        t0.elapsed().as_secs_f64()
    );
    let (truth, ids) = rectified_truth(
        target,
        &grid.rectified,
        (grid.width, grid.height),
        &maps.camera,
        translucent,
    );
    // One camera pixel's ground size (the larger side, in the image's centre): how far beyond
    // its own footprint a texel may draw from a pixel.
    let cam = &maps.camera;
    let (cu, cv) = (0.5 * cam.width() as f64, 0.5 * cam.height() as f64);
    let p = |u: f64, v: f64| cam.point_on_plane(u, v, 0.0).unwrap();
    let pixel_mm = (p(cu + 1.0, cv) - p(cu, cv))
        .norm()
        .max((p(cu, cv + 1.0) - p(cu, cv)).norm());
    let reach = 0.5 * grid.rectified.mm_per_px + pixel_mm;
    let interior_ids = (0..ids.len())
        .map(|k| {
            let (x, z) = grid.rectified.texel_centre_xz_mm(k % grid.width, k / grid.width);
            let same = (0..25).all(|s| {
                let (a, b) = ((s % 5) as f64 / 2.0 - 1.0, (s / 5) as f64 / 2.0 - 1.0);
                target
                    .material_id(x + a * reach, z + b * reach)
                    .map_or(u16::MAX, |i| i as u16)
                    == ids[k]
            });
            if same {
                ids[k]
            } else {
                u16::MAX
            }
        })
        .collect();
    Rectified {
        maps,
        grid,
        truth,
        interior_ids,
    }
}

fn scored(target: &dyn Target, name: &str) -> bool {
    target.materials().iter().any(|m| m.scored && m.name == name)
}

fn names(target: &dyn Target) -> Vec<String> {
    target.materials().iter().map(|m| m.name.to_string()).collect()
}

/// ρ_d within 0.01, ρ_s and α within 5 % (medians over each scored material's interior valid
/// texels, as `lls evaluate` scores), and normals within 2° where the target has relief.
fn check_against_truth(r: &Rectified, target: &dyn Target) {
    let scores = score_materials(&r.truth, &r.maps, &r.interior_ids, &names(target));
    eprintln!(
        "{} rectified, interior texels:\n{}",
        target.name(),
        format_scores(&scores)
    );
    // Materials drawn thinner than a texel and two camera pixels (the manuscript's 1.6 mm ink
    // strokes at 0.6 × 1.2 mm pixels) have no interior texel: they are not scored here.
    for named in target.materials().iter().filter(|m| m.scored) {
        let Some(m) = scores.iter().find(|s| s.name == named.name) else {
            eprintln!("{}: no interior texel", named.name);
            continue;
        };
        assert!(
            m.valid_fraction > 0.9,
            "{}: {:.0}% valid",
            m.name,
            100.0 * m.valid_fraction
        );
        assert!(m.rho_d_abs_err <= 0.01, "{}: |Δρ_d| {}", m.name, m.rho_d_abs_err);
        assert!(m.rho_s_rel_err <= 0.05, "{}: Δρ_s/ρ_s {}", m.name, m.rho_s_rel_err);
        assert!(m.alpha_rel_err <= 0.05, "{}: Δα/α {}", m.name, m.alpha_rel_err);
    }
    if r.truth.normal.is_some() {
        let g = score_geometry_with(&r.truth, &r.maps, None, &r.interior_ids, &names(target));
        eprintln!("{}", format_geometry(&g));
        for s in g.iter().filter(|s| scored(target, &s.name)) {
            assert!(s.normal_err_deg <= 2.0, "{}: normals {}°", s.name, s.normal_err_deg);
        }
    }
}

#[test]
fn test_card_rectified_matches_its_truth() {
    let target = TestCard::default();
    let r = rectified(common::clean(), &target, false);
    // The default region is the capture's `[object]`: the card between its strips.
    assert_eq!(r.grid.rectified.x0_mm, -40.0);
    check_against_truth(&r, &target);
    check_scale(&r);
    // The demo's card samples each camera pixel at its centre (`pixel_samples` 1; with the
    // footprint integrated, `edges_and_scale_with_pixel_footprint`), so an edge reaches the maps
    // quantised to whole camera pixels: a keystoned edge (constant x, moving across columns from
    // row to row) is a sawtooth ±0.5 camera pixel about its line, whatever resamples it; at the
    // default texel (the finest ground resolution, 0.60 mm) that is up to ±0.6 texel (camera
    // pixels are up to 0.72 mm across the card). The rectifier's own straightness is held to 0.5
    // texel where that quantisation is at most a quarter texel: texels of two camera pixels.
    let (worst, _) = straightness(&r);
    eprintln!(
        "at the default {:.4} mm texel: edges within {worst:.3} texel of a line",
        r.grid.rectified.mm_per_px
    );
    let coarse_mm = 2.0 * largest_pixel_across_mm(&r.maps);
    let coarse = rectified_at(common::clean(), &target, false, Some(coarse_mm));
    let (worst, name) = straightness(&coarse);
    eprintln!("at {coarse_mm:.4} mm texels: edges within {worst:.3} texel of a line");
    assert!(worst <= 0.5, "{name}: {worst} texel off a straight line");
}

/// The largest ground size across (x) of a camera pixel seeing the card (its far edge).
fn largest_pixel_across_mm(maps: &Maps) -> f64 {
    let cam = &maps.camera;
    let u = 0.5 * cam.width() as f64;
    (0..cam.height())
        .map(|j| {
            let v = j as f64 + 0.5;
            let (a, b) = (
                cam.point_on_plane(u, v, 0.0).unwrap(),
                cam.point_on_plane(u + 1.0, v, 0.0).unwrap(),
            );
            if a.z.abs() <= 64.0 {
                (b - a).norm()
            } else {
                0.0
            }
        })
        .fold(0.0, f64::max)
}

#[test]
fn manuscript_rectified_matches_its_truth() {
    let target = Manuscript::default();
    let r = rectified(common::manuscript_clean(), &target, true);
    check_against_truth(&r, &target);
    let s = score_materials(&r.truth, &r.maps, &r.interior_ids, &names(&target));
    for name in ["vellum", "gold"] {
        assert!(s.iter().any(|m| m.name == name), "{name} has interior texels");
    }
}

/// Where `value(t)` crosses `level` between t and t + 1 for t in `range`, as a continuous texel
/// coordinate (texel t's centre is t + 0.5), linear between texel centres; the first crossing.
fn crossing(value: impl Fn(usize) -> Option<f64>, range: std::ops::Range<usize>, level: f64) -> Option<f64> {
    range.into_iter().find_map(|t| {
        let (a, b) = (value(t)?, value(t + 1)?);
        ((a - level) * (b - level) <= 0.0 && a != b).then(|| t as f64 + 0.5 + (level - a) / (b - a))
    })
}

/// Least-squares line through (t, p): the residuals' largest magnitude and the mean of p.
fn line_fit(points: &[(f64, f64)]) -> (f64, f64) {
    let n = points.len() as f64;
    let (mt, mp) = (
        points.iter().map(|q| q.0).sum::<f64>() / n,
        points.iter().map(|q| q.1).sum::<f64>() / n,
    );
    let stt: f64 = points.iter().map(|q| (q.0 - mt).powi(2)).sum();
    let stp: f64 = points.iter().map(|q| (q.0 - mt) * (q.1 - mp)).sum();
    let slope = stp / stt;
    let worst = points
        .iter()
        .map(|q| (q.1 - mp - slope * (q.0 - mt)).abs())
        .fold(0.0, f64::max);
    (worst, mp)
}

/// A straight edge of a decal, found per texel row (edges of constant x) or column (constant z)
/// at the level halfway between the decal's and the toner's true ρ_d in `channel`: the
/// positions (texel coordinates), one per row or column of `along` (mm range).
fn edge(r: &Rectified, across_x: bool, at_mm: f64, along: (f64, f64), channel: usize) -> Vec<(f64, f64)> {
    let (g, m) = (&r.grid, &r.maps.material);
    let s = g.rectified.mm_per_px;
    let (u_at, v_at) = g.rectified.xz_mm_to_texel(at_mm, at_mm);
    let (centre, count) = if across_x { (u_at, g.width) } else { (v_at, g.height) };
    let lo = (centre - 4.0 / s).floor().max(0.0) as usize;
    let hi = ((centre + 4.0 / s).ceil() as usize).min(count - 1);
    let (t0, _) = g.rectified.xz_mm_to_texel(along.0, along.0);
    let (t1, _) = g.rectified.xz_mm_to_texel(along.1, along.1);
    let (a0, a1) = if across_x {
        let (_, v0) = g.rectified.xz_mm_to_texel(0.0, along.0);
        let (_, v1) = g.rectified.xz_mm_to_texel(0.0, along.1);
        (v0.ceil() as usize, v1.floor() as usize)
    } else {
        (t0.ceil() as usize, t1.floor() as usize)
    };
    let toner = 0.03;
    let mut out = Vec::new();
    for a in a0..a1 {
        let k = |t: usize| if across_x { a * g.width + t } else { t * g.width + a };
        let decal = (lo..=hi)
            .map(|t| r.truth.material.rho_d[k(t)][channel] as f64)
            .fold(0.0, f64::max);
        let value = |t: usize| {
            let kk = k(t);
            lls::maps::mask::is_valid(r.maps.mask[kk]).then(|| m.rho_d[kk][channel] as f64)
        };
        if let Some(p) = crossing(value, lo..hi, 0.5 * (decal + toner)) {
            out.push((a as f64, p));
        }
    }
    out
}

/// An edge of constant z (along texel rows) found per texel column of `along` (x range, mm) by
/// its area: across the ±4 mm window the normalised ρ_d (0 toner, 1 decal) summed over the
/// texels is the length of the window the decal covers, so the edge lies that far from the
/// window's decal end (exact for an image of area averages, whatever the texel and pixel sizes).
fn edge_by_area(r: &Rectified, at_mm: f64, along: (f64, f64), channel: usize) -> Vec<(f64, f64)> {
    let (g, m) = (&r.grid, &r.maps.material);
    let s = g.rectified.mm_per_px;
    let (_, centre) = g.rectified.xz_mm_to_texel(at_mm, at_mm);
    let lo = (centre - 4.0 / s).floor().max(0.0) as usize;
    let hi = ((centre + 4.0 / s).ceil() as usize).min(g.height - 1);
    let (t0, _) = g.rectified.xz_mm_to_texel(along.0, along.0);
    let (t1, _) = g.rectified.xz_mm_to_texel(along.1, along.1);
    let toner = 0.03;
    let mut out = Vec::new();
    for a in t0.ceil() as usize..t1.floor() as usize {
        let k = |t: usize| t * g.width + a;
        let decal = (lo..=hi)
            .map(|t| r.truth.material.rho_d[k(t)][channel] as f64)
            .fold(0.0, f64::max);
        let q: Option<Vec<f64>> = (lo..=hi)
            .map(|t| {
                lls::maps::mask::is_valid(r.maps.mask[k(t)])
                    .then(|| (m.rho_d[k(t)][channel] as f64 - toner) / (decal - toner))
            })
            .collect();
        let Some(q) = q else { continue };
        let covered: f64 = q.iter().sum();
        let p = if q[0] > q[q.len() - 1] {
            lo as f64 + covered
        } else {
            (hi + 1) as f64 - covered
        };
        out.push((a as f64, p));
    }
    out
}

/// The red decal's left side (x = −34 mm) and right side (x = −6 mm), whose positions vary
/// with the keystone from row to row, and its top (z = −56.32 mm): the largest deviation of
/// any from its fitted line, texels, and which. (A decal is a rectangle of half-sides 0.22 ×
/// 0.3 in the card's unit coordinates, rounded by 0.06: the red one's straight sides are at
/// x = 50 × (−0.4 ∓ 0.28) mm for z within 64 × (−0.52 ± 0.3) mm, its top at z = 64 × −0.88 mm for
/// x within 50 × (−0.4 ± 0.22) mm.)
fn straightness(r: &Rectified) -> (f64, &'static str) {
    let sides = (-50.0, -16.0); // z range of the decals' straight sides in the top row, mm
    let tops = (-28.0, -12.0); // x range of the red and green decals' straight tops, mm
    let mut worst = (0.0, "");
    for (name, e) in [
        ("red left", edge(r, true, -34.0, sides, 0)),
        ("red right", edge(r, true, -6.0, sides, 0)),
        ("red top", edge(r, false, -56.32, tops, 0)),
    ] {
        assert!(e.len() >= 8, "{name}: {} positions", e.len());
        let (dev, _) = line_fit(&e);
        eprintln!(
            "  {name} edge: {} positions, largest deviation from a line {dev:.3} texel",
            e.len()
        );
        if dev > worst.0 {
            worst = (dev, name);
        }
    }
    worst
}

/// The distance from the red decal's left side to the yellow's right side (68 mm; the
/// keystone moves these edges across camera columns from row to row, so the pixels' quantisation
/// averages out along them) measured within 0.2 %; from the red's top to the green's bottom
/// (112.64 mm) within one camera row.
fn check_scale(r: &Rectified) {
    let (width, depth) = scale_errors(r);
    assert!(width.abs() <= 0.002, "width {:+.3} %", 100.0 * width);
    // Not held to 0.2 %: edges of constant z fall along whole camera rows (1.2 mm deep here,
    // the camera is not rolled), so each is quantised to ±0.5 row with nothing to average it
    // when the simulator samples each pixel at its centre.
    assert!(depth.abs() <= 1.2 / 112.64, "depth {:+.3} %", 100.0 * depth);
}

/// The relative errors of the red-left to yellow-right span (x, 68 mm) and the red-top to
/// green-bottom span (z, 112.64 mm) measured in the rectified image.
fn scale_errors(r: &Rectified) -> (f64, f64) {
    let s = r.grid.rectified.mm_per_px;
    let (sides, tops) = ((-50.0, -16.0), (-28.0, -12.0));
    let mean = |e: Vec<(f64, f64)>| line_fit(&e).1;
    let width = (mean(edge(r, true, 34.0, sides, 1)) - mean(edge(r, true, -34.0, sides, 0))) * s;
    let depth = (mean(edge(r, false, 56.32, tops, 1)) - mean(edge(r, false, -56.32, tops, 0))) * s;
    let (ex, ez) = (width / 68.0 - 1.0, depth / 112.64 - 1.0);
    eprintln!(
        "at {s:.4} mm: red-left to yellow-right {width:.4} mm (68, {:+.3} %), red-top to green-bottom {depth:.4} mm (112.64, {:+.3} %)",
        100.0 * ex,
        100.0 * ez
    );
    (ex, ez)
}

/// The pixel footprint the card is simulated with in [`edges_and_scale_with_pixel_footprint`]:
/// each camera pixel the mean of 3 × 3 samples over its area.
const PIXEL_SAMPLES: usize = 3;

/// The demo's noise-free card at 120×90 (camera pixels 0.80 × 1.6 mm on the card), each camera
/// pixel integrating `n` × `n` samples over its area.
fn card_with_footprint(n: usize) -> common::Case {
    common::run_case(lls::simulate::SimSettings {
        pixel_samples: n,
        width: 120,
        height: 90,
        ..lls::demo::cases()[0].sim.clone()
    })
}

/// Issue 21 §1 at the default texel, on a card whose camera pixels integrate their footprint as
/// a real sensor does: a straight edge stays straight within 0.5 texel, and the card's spans
/// measure within 0.2 % across (x) and in depth (z); the materials still match their truth.
/// Edges of constant z lie along camera rows, so their position is only in how much of the
/// edge's row each side covers: it is measured by area ([`edge_by_area`]), to which the 3 × 3
/// footprint resolves 1/9 of a row (±0.09 mm an edge here, ±0.16 % of the span at worst).
#[test]
fn edges_and_scale_with_pixel_footprint() {
    let target = TestCard::default();
    let t0 = std::time::Instant::now();
    let case = card_with_footprint(PIXEL_SAMPLES);
    eprintln!(
        "{PIXEL_SAMPLES}×{PIXEL_SAMPLES} samples per pixel: simulated and fitted in {:.1} s",
        t0.elapsed().as_secs_f64()
    );
    let r = rectified(&case, &target, false);
    let (worst, name) = straightness(&r);
    eprintln!(
        "at the default {:.4} mm texel: edges within {worst:.3} texel of a line",
        r.grid.rectified.mm_per_px
    );
    assert!(worst <= 0.5, "{name}: {worst} texel off a straight line");
    let (width, _) = scale_errors(&r);
    assert!(width.abs() <= 0.002, "width {:+.3} %", 100.0 * width);
    let s = r.grid.rectified.mm_per_px;
    let tops = (-28.0, -12.0);
    let mean = |e: Vec<(f64, f64)>| line_fit(&e).1;
    let depth_mm = (mean(edge_by_area(&r, 56.32, tops, 1)) - mean(edge_by_area(&r, -56.32, tops, 0))) * s;
    let depth = depth_mm / 112.64 - 1.0;
    eprintln!(
        "by area: red-top to green-bottom {depth_mm:.4} mm (112.64, {:+.3} %)",
        100.0 * depth
    );
    assert!(depth.abs() <= 0.002, "depth {:+.3} %", 100.0 * depth);
    check_against_truth(&r, &target);
}

/// Every file under `dir` with its bytes, sorted by path.
fn snapshot(dir: &Path) -> Vec<(std::path::PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(snapshot(&p));
        } else {
            out.push((p.clone(), std::fs::read(&p).unwrap()));
        }
    }
    out.sort();
    out
}

/// `lls rectify` and `lls fit --rectify` on a 40×30 card: bad flags are named, the input maps
/// folder is left byte for byte, the output is a rectified maps folder that `lls evaluate`
/// scores against the camera-frame truth.
#[test]
fn command_line_rectifies_without_touching_its_input() {
    use common::run::{lls, ok};
    let d = tempfile::tempdir().unwrap();
    let p = |name: &str| d.path().join(name).to_str().unwrap().to_string();
    ok(&[
        "simulate",
        "--out",
        &p("scan"),
        "--truth",
        &p("truth"),
        "--size",
        "40x30",
        "--step",
        "2",
    ]);
    let fit = ok(&["fit", &p("scan"), "-o", &p("maps"), "-q", "--rectify", "1.0"]);
    assert!(fit.contains("rectified: 80×"), "{fit}");
    let rect = lls::maps::io::read_maps(&d.path().join("maps/rectified")).unwrap();
    assert_eq!(rect.rectified.map(|r| r.mm_per_px), Some(1.0));
    let before = snapshot(&d.path().join("maps"));
    for (args, flag) in [
        (vec!["--mm-per-px", "0"], "--mm-per-px"),
        (vec!["--mm-per-px", "nan"], "--mm-per-px"),
        (vec!["--region", "1,2,3"], "--region"),
        (vec!["--region", "5,0,1,1"], "--region"),
    ] {
        let (maps, obj) = (p("maps"), p("obj"));
        let mut a = vec!["rectify", &maps, "-o", &obj];
        a.extend(args.iter());
        let (success, text) = lls(&a);
        assert!(!success && text.contains(flag), "{a:?}: {text}");
        assert!(!d.path().join("obj").exists(), "{a:?} wrote its output");
    }
    let (success, text) = lls(&["rectify", &p("maps"), "-o", &p("maps/obj")]);
    assert!(!success && text.contains("--out"), "{text}");
    let (success, text) = lls(&["fit", &p("scan"), "-o", &p("m2"), "--rectify", "-1"]);
    assert!(!success && text.contains("--rectify"), "{text}");
    let out = ok(&[
        "rectify",
        &p("maps"),
        "-o",
        &p("obj"),
        "--region",
        "-30,-40,30,40",
        "--mm-per-px",
        "2",
    ]);
    assert!(out.contains("30×40 texels of 2.0000 mm"), "{out}");
    assert_eq!(
        snapshot(&d.path().join("maps")),
        before,
        "the input maps folder changed"
    );
    let (success, text) = lls(&["rectify", &p("obj"), "-o", &p("obj2")]);
    assert!(!success && text.contains("rectified already"), "{text}");
    let ev = ok(&["evaluate", &p("obj"), "--truth", &p("truth")]);
    assert!(ev.contains("red decal") && ev.contains("Valid pixels"), "{ev}");
}

/// Without `[object]`, the default region is the surface seen minus the declared diffuse strip
/// (cut at its inner edge, x = −40 mm, to within a camera pixel); without the capture at all, the
/// valid pixels' bounding box (the diffuse strip, valid, included).
#[test]
fn default_region_without_object_table_or_capture() {
    let case = common::clean();
    let capture = Capture::load(&case.scan).unwrap();
    let strip_only = ObjectHints {
        region_mm: None,
        ..ObjectHints::from_capture(&capture)
    };
    let g = lls::rectify::choose_grid(&case.fit.maps, &RectifySettings::default(), &strip_only).unwrap();
    let pixel_mm = largest_pixel_across_mm(&case.fit.maps);
    assert!(
        (g.rectified.x0_mm + 40.0).abs() <= pixel_mm,
        "cut at {}",
        g.rectified.x0_mm
    );
    let g = lls::rectify::choose_grid(&case.fit.maps, &RectifySettings::default(), &ObjectHints::default()).unwrap();
    assert!(g.rectified.x0_mm < -45.0, "{}", g.rectified.x0_mm);
    // A maps folder whose source is gone: no hints, no error.
    assert_eq!(
        ObjectHints::from_source(Path::new("/nonexistent/capture")).unwrap(),
        ObjectHints::default()
    );
}
