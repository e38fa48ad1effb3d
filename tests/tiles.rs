//! Issue 6: a capture fitted in tiles and merged equals the same capture fitted whole, bit for
//! bit — laser displacement, two-pass normals, the refit, translucency and the calibration strip
//! lying outside most tiles included; and `lls fit --tile` / `lls merge` from the command line.

use lls::capture::{Capture, PixelRect};
use lls::fit::{fit_capture, FitSettings};
use lls::maps::merge::{grid_tiles, merge_tiles};
use lls::maps::Maps;
use lls::simulate::{simulate, SimSettings};
use std::path::PathBuf;
use std::process::Command;

fn assert_identical(a: &Maps, b: &Maps) {
    assert_eq!((a.width(), a.height()), (b.width(), b.height()));
    let bits3 = |v: &[[f32; 3]]| v.iter().flat_map(|p| p.map(f32::to_bits)).collect::<Vec<_>>();
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits3(&a.material.rho_d), bits3(&b.material.rho_d), "rho_d");
    assert_eq!(bits3(&a.material.rho_s), bits3(&b.material.rho_s), "rho_s");
    assert_eq!(bits(&a.material.alpha), bits(&b.material.alpha), "alpha");
    assert_eq!(bits(&a.residual), bits(&b.residual), "residual");
    assert_eq!(a.mask, b.mask, "mask");
    assert_eq!(
        a.displacement_mm.as_deref().map(bits),
        b.displacement_mm.as_deref().map(bits),
        "displacement"
    );
    assert_eq!(a.normal.as_deref().map(bits3), b.normal.as_deref().map(bits3), "normal");
    assert_eq!(
        a.translucency.as_deref().map(bits3),
        b.translucency.as_deref().map(bits3),
        "translucency"
    );
    assert_eq!(a.camera, b.camera, "camera");
}

#[test]
fn tiles_of_a_manuscript_merge_into_the_whole_fit() {
    let dir = tempfile::tempdir().unwrap();
    let scan = dir.path().join("scan");
    std::fs::create_dir_all(&scan).unwrap();
    let settings = SimSettings {
        width: 64,
        height: 48,
        ..lls::demo::manuscript_settings(true)
    };
    simulate(&lls::simulate::Manuscript::default(), &settings, &scan, &|_| {}).unwrap();
    let capture = Capture::load(&scan).unwrap();
    assert!(capture.laser.is_some() && capture.translucency.is_some() && capture.passes.len() == 2);
    let whole = fit_capture(&capture, &FitSettings::default(), &|_, _| {}).unwrap();
    assert!(whole.maps.normal.is_some() && whole.report.refit_iterations == 1);
    // Uneven tiles (3 × 2), most of them without the calibration strip.
    let strip = capture.diffuse_strip.region;
    let tiles = grid_tiles(64, 48, 3, 2);
    assert!(tiles.iter().filter(|t| !t.contains_rect(&strip)).count() >= 4);
    let parts: Vec<(PathBuf, Maps)> = tiles
        .iter()
        .map(|t| {
            let s = FitSettings {
                tile: Some(*t),
                ..FitSettings::default()
            };
            let fit = fit_capture(&capture, &s, &|_, _| {}).unwrap();
            assert_eq!(fit.report.total_pixels, t.len());
            assert_eq!(
                fit.report.scale, whole.report.scale,
                "the strip calibrates every tile alike"
            );
            (PathBuf::from(format!("tile {t:?}")), fit.maps)
        })
        .collect();
    let merged = merge_tiles(&parts).unwrap();
    assert_identical(&merged, &whole.maps);
}

fn lls(args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_lls")).args(args).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    (out.status.success(), text)
}

/// In `dir`: a 48×36 capture simulated with `sim` (2 mm steps), fitted whole (`whole/`) and in
/// three uneven tiles (`a/`, `b/`, `c/`) with `fit`, and the tiles merged (`merged/`); what the
/// merge printed.
fn fit_whole_and_in_tiles(dir: &std::path::Path, sim: &[&str], fit: &[&str]) -> String {
    let p = |s: &str| dir.join(s).to_str().unwrap().to_string();
    let scan = p("scan");
    let run = |args: Vec<&str>| {
        let (ok, text) = lls(&args);
        assert!(ok, "{text}");
        text
    };
    run([&["simulate", "--out", &scan, "--size", "48x36", "--step", "2"][..], sim].concat());
    run([&["fit", &scan, "--out", &p("whole")][..], fit].concat());
    for (name, tile) in [("a", "0,0,48,20"), ("b", "0,20,30,16"), ("c", "30,20,18,16")] {
        run([&["fit", &scan, "--out", &p(name), "--tile", tile][..], fit].concat());
    }
    run(vec!["merge", &p("a"), &p("b"), &p("c"), "--out", &p("merged")])
}

#[test]
fn fit_tile_and_merge_from_the_command_line() {
    let d = tempfile::tempdir().unwrap();
    let p = |s: &str| d.path().join(s).to_str().unwrap().to_string();
    let text = fit_whole_and_in_tiles(d.path(), &["--beta", "15", "--beta", "-15"], &[]);
    assert!(text.contains("48×36"), "{text}");
    let (a, b) = (
        lls::maps::io::read_maps(&d.path().join("merged")).unwrap(),
        lls::maps::io::read_maps(&d.path().join("whole")).unwrap(),
    );
    assert_identical(&a, &b);
    // The merged report is the whole fit's: the same passes, scale and pixel counts; and
    // `lls trace` reads the merged maps with it.
    let (m, w) = (
        lls::maps::report::read(&d.path().join("merged")).unwrap(),
        lls::maps::report::read(&d.path().join("whole")).unwrap(),
    );
    assert_eq!((&m.passes, m.scale, m.tile), (&w.passes, w.scale, None));
    assert_eq!(
        (m.valid_pixels, m.total_pixels, &m.mask_counts),
        (w.valid_pixels, w.total_pixels, &w.mask_counts)
    );
    let (ok, text) = lls(&[
        "trace",
        &p("scan"),
        "--maps",
        &p("merged"),
        "--pixel",
        "20,25",
        "--out",
        &p("t.svg"),
    ]);
    assert!(ok, "{text}");

    // A tile's maps stand alone (its own camera): they render.
    let (ok, text) = lls(&["render", &p("b"), "--point-light", "0,300,0", "--out", &p("b.png")]);
    assert!(ok, "{text}");

    // Bad tiles and bad merges say what is wrong and write nothing.
    let (ok, text) = lls(&["fit", &p("scan"), "--out", &p("bad"), "--tile", "40,30,20,20"]);
    assert!(!ok && text.contains("tile") && text.contains("48×36"), "{text}");
    assert!(!d.path().join("bad").exists());
    let (ok, text) = lls(&["fit", &p("scan"), "--out", &p("bad"), "--tile", "1,2,3"]);
    assert!(!ok && text.contains("--tile"), "{text}");
    let (ok, text) = lls(&["merge", &p("a"), &p("b"), "--out", &p("bad")]);
    assert!(!ok && text.contains("uncovered"), "{text}");
    let (ok, text) = lls(&["merge", &p("a"), &p("a"), &p("b"), &p("c"), "--out", &p("bad")]);
    assert!(!ok && text.contains("overlaps"), "{text}");
    let (ok, text) = lls(&["merge", &p("a"), &p("whole"), "--out", &p("bad")]);
    assert!(!ok && text.contains("not a tile"), "{text}");
    assert!(!d.path().join("bad").exists());
}

/// A refined fit (`--lobes 2`: the least-squares refinement, its σ maps and second lobes) in
/// tiles merges into the whole fit's maps, σ and second lobes bit for bit (the σ's noise model
/// comes from the same rows whichever tile is fitted, `fit::refine_pass`); a tile fitted
/// without them is refused.
#[test]
fn refined_tiles_merge_with_their_sigma_and_second_lobes() {
    let d = tempfile::tempdir().unwrap();
    let p = |s: &str| d.path().join(s).to_str().unwrap().to_string();
    fit_whole_and_in_tiles(d.path(), &["--noise", "0.01"], &["--lobes", "2"]);
    let (a, b) = (
        lls::maps::io::read_maps(&d.path().join("merged")).unwrap(),
        lls::maps::io::read_maps(&d.path().join("whole")).unwrap(),
    );
    assert_identical(&a, &b);
    let bits = |m: &Maps| {
        let u = m.uncertainty.as_ref().expect("σ maps");
        let l = m.second_lobe.as_ref().expect("second lobes");
        let v: Vec<u32> = (u.rho_d.iter().flatten().chain(u.rho_s.iter().flatten()).chain(&u.alpha))
            .chain(l.rho_s.iter().flatten().chain(&l.alpha))
            .map(|x| x.to_bits())
            .collect();
        v
    };
    let (ua, ub) = (bits(&a), bits(&b));
    assert!(
        ua.iter()
            .any(|&x| f32::from_bits(x).is_finite() && f32::from_bits(x) > 0.0),
        "σ written"
    );
    assert!(ua == ub, "the merged σ and second lobes differ from the whole fit's");
    let (ok, text) = lls(&["fit", &p("scan"), "--out", &p("plain"), "--tile", "30,20,18,16"]);
    assert!(ok, "{text}");
    let (ok, text) = lls(&["merge", &p("a"), &p("b"), &p("plain"), "--out", &p("bad")]);
    assert!(!ok && text.contains("different set of maps"), "{text}");
    assert!(!d.path().join("bad").exists());
}

#[test]
fn grid_tiles_cover_the_image_once() {
    let t = grid_tiles(10, 7, 3, 2);
    assert_eq!(t.len(), 6);
    let mut seen = vec![0; 70];
    for r in &t {
        for q in 0..r.len() {
            let (i, j) = r.pixel(q);
            seen[j * 10 + i] += 1;
        }
    }
    assert!(seen.iter().all(|&c| c == 1));
    assert_eq!(
        PixelRect::parse("1,2,3,4"),
        Some(PixelRect {
            x0: 1,
            y0: 2,
            width: 3,
            height: 4
        })
    );
    assert_eq!(PixelRect::parse("1,2,0,4"), None);
}
