//! `lls evaluate` from the command line: a small simulated test card fitted with `lls fit` (whose
//! closing printout is checked too) and scored against its truth; the scores are the library's
//! (`lls::evaluate`, the demo's tables), exact on maps with known errors; clear errors for a
//! truth of another size and for a truth without material ids.

use crate::common;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

fn lls(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_lls")).args(args).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    (out.status.success(), stdout, stderr)
}

/// A 40×30 test card simulated and fitted through the CLI once: (dir, truth, maps, fit's stdout).
fn fitted() -> &'static (tempfile::TempDir, PathBuf, PathBuf, String) {
    static F: OnceLock<(tempfile::TempDir, PathBuf, PathBuf, String)> = OnceLock::new();
    F.get_or_init(|| {
        let d = tempfile::tempdir().unwrap();
        let (scan, truth, maps) = (d.path().join("scan"), d.path().join("truth"), d.path().join("maps"));
        let p = |x: &Path| x.to_str().unwrap().to_string();
        let (ok, o, e) = lls(&[
            "simulate",
            "--out",
            &p(&scan),
            "--truth",
            &p(&truth),
            "--size",
            "40x30",
            "--step",
            "2",
        ]);
        assert!(ok, "{o}{e}");
        let (ok, o, e) = lls(&["fit", &p(&scan), "-o", &p(&maps), "-q"]);
        assert!(ok, "{o}{e}");
        (d, truth, maps, o)
    })
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// `lls fit` ends with the maps folder, its main files by kind, and the one-line summary.
#[test]
fn fit_ends_with_what_it_wrote_and_the_summary() {
    let (_, _, maps, out) = fitted();
    let lines: Vec<&str> = out.lines().collect();
    assert_eq!(
        lines.first().copied(),
        Some(format!("Wrote {}:", maps.display()).as_str()),
        "{out}"
    );
    let float = lines
        .iter()
        .find(|l| l.trim_start().starts_with("float maps"))
        .expect(out);
    for f in ["rho_d.exr", "rho_s.exr", "alpha.exr", "mask.exr"] {
        assert!(float.contains(f), "{out}");
    }
    assert!(
        lines.iter().any(|l| l.contains("previews") && l.contains("rho_d.png")),
        "{out}"
    );
    assert!(
        lines.iter().any(|l| l.contains("maps.toml") && l.contains("fit.toml")),
        "{out}"
    );
    // The frames' rows decoded against one whole decode (issue 25 §1), then the summary.
    assert!(lines[lines.len() - 2].starts_with("Decoded "), "{out}");
    let last = lines.last().unwrap();
    assert!(
        last.starts_with("Fitted pass(es)") && last.contains("pixels valid") && lines.len() == 6,
        "one summary line, last: {out}"
    );
}

/// The table of `lls evaluate` is the library's scoring of the same folders (the demo's), and
/// `--json` / `-o report.toml` hold the same figures.
#[test]
fn evaluate_prints_the_per_material_table() {
    let (d, truth, maps, _) = fitted();
    let (ok, out, err) = lls(&["evaluate", s(maps), "--truth", s(truth)]);
    assert!(ok, "{out}{err}");
    let t = lls::evaluate::read_truth(truth).unwrap();
    let fit = lls::maps::io::read_maps(maps).unwrap();
    let scores = lls::evaluate::score_materials(&t.maps, &fit, &t.material_id, &t.names);
    assert!(!scores.is_empty());
    assert!(out.contains(&lls::evaluate::format_scores(&scores)), "{out}");
    assert!(out.contains("Relit PSNR") && out.contains("Valid pixels"), "{out}");

    let report = d.path().join("report.toml");
    let (ok, json, err) = lls(&["evaluate", s(maps), "--truth", s(truth), "--json", "-o", s(&report)]);
    assert!(ok, "{err}");
    let j: serde_json::Value = serde_json::from_str(&json).unwrap();
    let toml: toml::Value = toml::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert_eq!(j["materials"].as_array().unwrap().len(), scores.len());
    for (k, m) in scores.iter().enumerate() {
        assert_eq!(j["materials"][k]["name"], m.name.as_str());
        assert_eq!(toml["materials"][k]["name"].as_str(), Some(m.name.as_str()));
        // A material without a valid pixel has NaN medians: JSON null, TOML nan.
        for (field, v) in [("rho_d_abs_err", m.rho_d_abs_err), ("valid_fraction", m.valid_fraction)] {
            let (jv, tv) = (
                j["materials"][k][field].as_f64(),
                toml["materials"][k][field].as_float(),
            );
            match v.is_nan() {
                true => assert!(jv.is_none() && tv.is_some_and(f64::is_nan), "{field}"),
                false => assert_eq!((jv, tv), (Some(v), Some(v)), "{field}"),
            }
        }
    }
    // The report is not replaced without --force.
    let (ok, _, err) = lls(&["evaluate", s(maps), "--truth", s(truth), "-o", s(&report)]);
    assert!(!ok && err.contains("--out"), "{err}");
}

/// With σ maps (`--refine lsq`) `lls evaluate` gives each material's ±2σ coverage, the
/// library's figures, in its text, JSON and TOML; without them it prints none.
#[test]
fn evaluate_prints_the_coverage_of_the_uncertainties() {
    let (d, truth, maps, _) = fitted();
    let (ok, out, err) = lls(&["evaluate", s(maps), "--truth", s(truth)]);
    assert!(ok && !out.contains("±2σ"), "{out}{err}");
    let scan = d.path().join("scan");
    let refined = d.path().join("maps-lsq");
    let (ok, o, e) = lls(&["fit", s(&scan), "-o", s(&refined), "-q", "--refine", "lsq"]);
    assert!(ok, "{o}{e}");
    let (ok, out, err) = lls(&["evaluate", s(&refined), "--truth", s(truth)]);
    assert!(ok, "{out}{err}");
    let t = lls::evaluate::read_truth(truth).unwrap();
    let fit = lls::maps::io::read_maps(&refined).unwrap();
    let cov = lls::evaluate::coverage::coverage(&t.maps, &fit, &t.material_id, &t.names);
    assert!(!cov.is_empty() && cov.iter().any(|c| c.alpha.is_some()));
    assert!(out.contains(&lls::evaluate::coverage::format_coverage(&cov)), "{out}");
    let report = d.path().join("coverage.toml");
    let (ok, json, err) = lls(&["evaluate", s(&refined), "--truth", s(truth), "--json", "-o", s(&report)]);
    assert!(ok, "{err}");
    let j: serde_json::Value = serde_json::from_str(&json).unwrap();
    let toml: toml::Value = toml::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    for (k, c) in cov.iter().enumerate() {
        assert_eq!(j["coverage"][k]["name"], c.name.as_str());
        assert_eq!(j["coverage"][k]["rho_d"].as_f64(), c.rho_d);
        // TOML has no null: a material without a lobe has no α entry.
        assert_eq!(toml["coverage"][k].get("alpha").and_then(|v| v.as_float()), c.alpha);
    }
}

/// Scores on maps whose errors are known: the truth itself scores 0; ρ_d raised by 0.05 and α
/// scaled by 1.2 on every pixel score exactly that.
#[test]
fn evaluate_scores_known_errors() {
    let (d, truth, _, _) = fitted();
    let (ok, out, err) = lls(&["evaluate", s(truth), "--truth", s(truth), "--json"]);
    assert!(ok, "{out}{err}");
    let j: serde_json::Value = serde_json::from_str(&out).unwrap();
    for m in j["materials"].as_array().unwrap() {
        assert_eq!(m["rho_d_abs_err"].as_f64(), Some(0.0), "{m}");
    }
    let mut off = lls::maps::io::read_maps(truth).unwrap();
    off.material.rho_d.iter_mut().for_each(|v| *v = v.map(|c| c + 0.05));
    off.material.alpha.iter_mut().for_each(|a| *a *= 1.2);
    let dir = d.path().join("off");
    std::fs::create_dir_all(&dir).unwrap();
    lls::maps::io::write_maps(&dir, &off).unwrap();
    let (ok, out, err) = lls(&["evaluate", s(&dir), "--truth", s(truth), "--json"]);
    assert!(ok, "{err}");
    let j: serde_json::Value = serde_json::from_str(&out).unwrap();
    let mut glossy = 0;
    for m in j["materials"].as_array().unwrap() {
        let e = m["rho_d_abs_err"].as_f64().unwrap();
        assert!((e - 0.05).abs() < 1e-6, "{m}");
        if m["true_rho_s"].as_f64().unwrap() > 0.0 {
            assert!((m["alpha_rel_err"].as_f64().unwrap() - 0.2).abs() < 1e-5, "{m}");
            glossy += 1;
        }
    }
    assert!(glossy > 0);
}

/// Maps of one tile (`lls fit --tile`) are scored against that rectangle of the truth: exactly
/// the whole fit's scores over the same rectangle's pixels.
#[test]
fn evaluate_scores_a_tile_against_its_rectangle() {
    let (d, truth, maps, _) = fitted();
    let scan = d.path().join("scan");
    let tile = d.path().join("tile");
    let (ok, o, e) = lls(&["fit", s(&scan), "-o", s(&tile), "--tile", "8,6,20,15", "-q"]);
    assert!(ok, "{o}{e}");
    let (ok, out, err) = lls(&["evaluate", s(&tile), "--truth", s(truth), "--json"]);
    assert!(ok, "{err}");
    let j: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!((j["width"].as_u64(), j["height"].as_u64()), (Some(20), Some(15)));
    // The tile's fit is the whole fit's on its rectangle, bit for bit (tests/tiles.rs), so its
    // scores are the whole fit's over the rectangle's pixels.
    let t = lls::evaluate::read_truth(truth).unwrap();
    let whole = lls::maps::io::read_maps(maps).unwrap();
    let inside = |k: usize| (8..28).contains(&(k % 40)) && (6..21).contains(&(k / 40));
    let ids: Vec<u16> = (0..40 * 30)
        .map(|k| if inside(k) { t.material_id[k] } else { u16::MAX })
        .collect();
    let expect = lls::evaluate::score_materials(&t.maps, &whole, &ids, &t.names);
    let got = j["materials"].as_array().unwrap();
    assert_eq!(got.len(), expect.len());
    for (g, e) in got.iter().zip(&expect) {
        assert_eq!(g["name"], e.name.as_str());
        assert_eq!(g["pixels"].as_u64(), Some(e.pixels as u64), "{g}");
        assert_eq!(g["valid_fraction"].as_f64(), Some(e.valid_fraction), "{g}");
        assert_eq!(
            g["rho_d_abs_err"].as_f64(),
            Some(e.rho_d_abs_err).filter(|v| !v.is_nan()),
            "{g}"
        );
    }
}

/// A truth of another size and a truth without material ids are refused, naming what is wrong.
#[test]
fn evaluate_refuses_mismatched_truths() {
    let (d, truth, maps, _) = fitted();
    let small = d.path().join("small");
    std::fs::create_dir_all(&small).unwrap();
    let m = common::fixtures::maps(
        lls::maps::MaterialMaps::new(10, 8),
        common::fixtures::camera(10, 8, 40.0, 30.0),
        "t",
    );
    lls::maps::io::write_maps(&small, &m).unwrap();
    let (ok, _, err) = lls(&["evaluate", s(&small), "--truth", s(truth)]);
    assert!(!ok && err.contains("10×8") && err.contains("40×30"), "{err}");

    let bare = d.path().join("bare-truth");
    std::fs::create_dir_all(&bare).unwrap();
    lls::maps::io::write_maps(&bare, &lls::maps::io::read_maps(truth).unwrap()).unwrap();
    let (ok, _, err) = lls(&["evaluate", s(maps), "--truth", s(&bare)]);
    assert!(
        !ok && err.contains("material_id.png") && err.contains("no material ids"),
        "{err}"
    );

    let (ok, _, err) = lls(&["evaluate", s(maps), "--truth", s(truth), "-o", s(&maps.join("r.toml"))]);
    assert!(!ok && err.contains("--out"), "{err}");
    let (ok, _, err) = lls(&[
        "evaluate",
        s(maps),
        "--truth",
        s(truth),
        "-o",
        s(&d.path().join("r.txt")),
    ]);
    assert!(!ok && err.contains(".toml"), "{err}");
}
