//! The `lls` command line as a user runs it: a small simulated capture through `simulate`, `fit`,
//! `render`, `trace` and `table`, and bad input that must fail with a message naming the file and
//! field, writing nothing.

use crate::common;

use common::files::copy_dir;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

fn lls(args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_lls")).args(args).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    (out.status.success(), text)
}

/// `lls simulate --out OUT --size 40x30 --step 2` and `extra`, which must succeed.
fn simulate_small(out: &Path, extra: &[&str]) {
    let args = [
        "simulate",
        "--out",
        out.to_str().unwrap(),
        "--size",
        "40x30",
        "--step",
        "2",
    ];
    let (ok, text) = lls(&[&args[..], extra].concat());
    assert!(ok, "{text}");
}

/// `lls fit SCAN --out OUT` and `extra`.
fn fit(scan: &Path, out: &Path, extra: &[&str]) -> (bool, String) {
    lls(&[&["fit", scan.to_str().unwrap(), "--out", out.to_str().unwrap()], extra].concat())
}

/// `lls render MAPS --out OUT` and `lights`.
fn render(maps: &Path, out: &Path, lights: &[&str]) -> (bool, String) {
    lls(&[
        &["render", maps.to_str().unwrap(), "--out", out.to_str().unwrap()],
        lights,
    ]
    .concat())
}

/// `lls trace SCAN --maps MAPS --pixel PIXEL --out OUT`.
fn trace(scan: &Path, maps: &Path, pixel: &str, out: &Path) -> (bool, String) {
    let (scan, maps, out) = (scan.to_str().unwrap(), maps.to_str().unwrap(), out.to_str().unwrap());
    lls(&["trace", scan, "--maps", maps, "--pixel", pixel, "--out", out])
}

/// A 40×30 capture simulated once through the CLI; tests copy it before breaking it.
fn base() -> &'static PathBuf {
    static B: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    &B.get_or_init(|| {
        let d = tempfile::tempdir().unwrap();
        let scan = d.path().join("scan");
        simulate_small(&scan, &["--target", "test-card"]);
        assert!(d.path().join("scan-truth").join("rho_d.exr").exists());
        (d, scan)
    })
    .1
}

fn scratch() -> (tempfile::TempDir, PathBuf) {
    let d = tempfile::tempdir().unwrap();
    let scan = d.path().join("scan");
    copy_dir(base(), &scan);
    (d, scan)
}

fn edit_manifest(scan: &Path, from: &str, to: &str) {
    let p = scan.join("capture.toml");
    let s = std::fs::read_to_string(&p).unwrap();
    assert!(s.contains(from), "manifest lacks {from:?}");
    std::fs::write(&p, s.replacen(from, to, 1)).unwrap();
}

/// Runs `fit` on a broken capture: it must fail, mention every `needles`, and write nothing.
fn fit_fails(scan: &Path, needles: &[&str]) {
    let out = scan.parent().unwrap().join("maps");
    let (ok, text) = fit(scan, &out, &[]);
    assert!(!ok, "fit succeeded on bad input");
    for n in needles {
        assert!(text.contains(n), "message lacks {n:?}: {text}");
    }
    assert!(!text.contains("panicked"), "{text}");
    assert!(!out.exists(), "output written despite the error");
    let litter: Vec<_> = std::fs::read_dir(scan.parent().unwrap())
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(".tmp"))
        .collect();
    assert!(litter.is_empty(), "temporary files left behind");
}

#[test]
fn full_cli_round_trip() {
    let (d, scan) = scratch();
    let maps = d.path().join("maps");
    let (ok, text) = fit(&scan, &maps, &[]);
    assert!(ok, "{text}");
    for f in [
        "rho_d.exr",
        "rho_s.exr",
        "alpha.exr",
        "residual.exr",
        "mask.exr",
        "maps.toml",
        "fit.toml",
        "rho_d.png",
    ] {
        assert!(maps.join(f).exists(), "{f} missing");
    }
    // Refuses to overwrite without --force, then overwrites with it.
    let (ok, text) = fit(&scan, &maps, &[]);
    assert!(!ok && text.contains("already exists"), "{text}");
    let (ok, text) = fit(&scan, &maps, &["--force"]);
    assert!(ok, "{text}");
    let img = d.path().join("relit.png");
    let (ok, text) = render(
        &maps,
        &img,
        &["--point-light", "-100,150,50", "--point-light", "80,120,-40,2000"],
    );
    assert!(ok, "{text}");
    assert_eq!(image::open(&img).unwrap().width(), 40);
    let exr = d.path().join("relit.exr");
    let (ok, text) = render(&maps, &exr, &["--point-light", "0,200,0"]);
    assert!(ok, "{text}");
    let svg = d.path().join("trace.svg");
    let (ok, text) = trace(&scan, &maps, "20,15", &svg);
    assert!(ok, "{text}");
    assert!(std::fs::read_to_string(&svg).unwrap().contains("<svg"));
    let png = d.path().join("table.png");
    let (ok, text) = lls(&["table", scan.to_str().unwrap(), "--out", png.to_str().unwrap()]);
    assert!(ok, "{text}");
    assert!(image::open(&png).is_ok());
    // A pixel outside the image is a clear error.
    let (ok, text) = trace(&scan, &maps, "99,15", &d.path().join("t2.svg"));
    assert!(!ok && text.contains("outside"), "{text}");
}

#[test]
fn missing_frame_is_named() {
    let (_d, scan) = scratch();
    std::fs::remove_file(scan.join("pass0/frame_0007.png")).unwrap();
    fit_fails(&scan, &["frame_0007.png", "frame 7", "not found"]);
}

#[test]
fn unreadable_frame_is_named() {
    let (_d, scan) = scratch();
    std::fs::write(scan.join("pass0/frame_0011.png"), b"this is not a PNG").unwrap();
    fit_fails(&scan, &["frame_0011.png", "frame 11", "decode"]);
}

#[test]
fn frame_of_wrong_size_is_named() {
    let (_d, scan) = scratch();
    image::RgbImage::new(41, 30)
        .save(scan.join("pass0/frame_0003.png"))
        .unwrap();
    fit_fails(&scan, &["frame_0003.png", "expected 40×30", "41×30"]);
}

#[test]
fn missing_manifest_field_is_named() {
    let (_d, scan) = scratch();
    edit_manifest(&scan, "laser_offset_mm", "# laser_offset_mm");
    fit_fails(&scan, &["capture.toml", "laser_offset_mm"]);
}

#[test]
fn out_of_range_field_is_named() {
    let (_d, scan) = scratch();
    edit_manifest(&scan, "beta_deg = 0.0", "beta_deg = 90.0");
    fit_fails(&scan, &["capture.toml", "pass[0].beta_deg", "±45"]);
}

#[test]
fn wrong_unit_is_caught() {
    // The light height given in metres instead of millimetres.
    let (_d, scan) = scratch();
    edit_manifest(&scan, "height_mm = 60.0", "height_mm = 0.06");
    fit_fails(&scan, &["capture.toml", "light.height_mm", "mm"]);
}

#[test]
fn calibration_region_outside_image_is_named() {
    let (_d, scan) = scratch();
    let p = scan.join("capture.toml");
    let s = std::fs::read_to_string(&p).unwrap();
    let start = s.find("region_px = [").unwrap();
    let end = start + s[start..].find(']').unwrap() + 1;
    std::fs::write(&p, format!("{}region_px = [30, 5, 20, 10]{}", &s[..start], &s[end..])).unwrap();
    fit_fails(
        &scan,
        &[
            "capture.toml",
            "calibration.diffuse_strip.region_px",
            "outside the 40×30 image",
        ],
    );
}

#[test]
fn malformed_manifest_is_named() {
    let (_d, scan) = scratch();
    std::fs::write(scan.join("capture.toml"), "format = \"lls-capture\"\nversion = [").unwrap();
    fit_fails(&scan, &["capture.toml", "parse"]);
}

#[test]
fn bad_flags_are_rejected() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("s");
    let (ok, text) = lls(&["simulate", "--out", out.to_str().unwrap(), "--size", "40by30"]);
    assert!(!ok && text.contains("--size"), "{text}");
    let (ok, text) = lls(&["simulate", "--out", out.to_str().unwrap(), "--format", "gif"]);
    assert!(!ok && text.contains("--format"), "{text}");
    let (ok, text) = lls(&["simulate", "--out", out.to_str().unwrap(), "--noise=-1"]);
    assert!(!ok && text.contains("noise"), "{text}");
    for n in ["0", "9"] {
        let (ok, text) = lls(&["simulate", "--out", out.to_str().unwrap(), "--pixel-samples", n]);
        assert!(!ok && text.contains("--pixel-samples"), "{text}");
    }
    assert!(!out.exists());
    let (ok, text) = lls(&[
        "render",
        d.path().to_str().unwrap(),
        "--point-light",
        "1,2",
        "--out",
        d.path().join("x.png").to_str().unwrap(),
    ]);
    assert!(!ok && !text.contains("panicked"), "{text}");
}

/// `--pixel-samples 2`: the capture's header and the truth's `truth.toml` say so.
#[test]
fn pixel_footprint_is_recorded() {
    let d = tempfile::tempdir().unwrap();
    let scan = d.path().join("scan");
    simulate_small(&scan, &["--pixel-samples", "2"]);
    let manifest = std::fs::read_to_string(scan.join("capture.toml")).unwrap();
    assert!(manifest.contains("each pixel the mean of 2×2 samples"), "{manifest}");
    let legend = std::fs::read_to_string(d.path().join("scan-truth/truth.toml")).unwrap();
    assert!(legend.contains("pixel_samples = 2"), "{legend}");
}

/// A sweep too short for some pixels: those are masked "window outside pass", never silently
/// fitted as valid.
#[test]
fn short_sweep_masks_pixels_outside_the_pass() {
    let d = tempfile::tempdir().unwrap();
    let scan = d.path().join("short");
    let maps = d.path().join("maps");
    simulate_small(&scan, &["--frames", "170"]);
    let (ok, text) = fit(&scan, &maps, &[]);
    assert!(ok, "{text}");
    assert!(text.contains("window outside pass"), "{text}");
    let m = lls::maps::io::read_maps(&maps).unwrap();
    let outside = m
        .mask
        .iter()
        .filter(|&&b| b & lls::maps::mask::OUTSIDE_PASS != 0)
        .count();
    assert!(outside > 0 && outside < m.mask.len(), "{outside} of {}", m.mask.len());
}

/// A manifest that announces a laser the frames do not show: every pixel is masked "no laser"
/// (documented in docs/capture-format.md), never given a silent displacement.
#[test]
fn laser_never_seen_is_masked() {
    let (d, scan) = scratch();
    let p = scan.join("capture.toml");
    let s = std::fs::read_to_string(&p).unwrap();
    std::fs::write(&p, format!("{s}\n[laser]\nchannel = \"red\"\nmax_relief_mm = 5.0\n")).unwrap();
    let maps = d.path().join("maps");
    let (ok, text) = fit(&scan, &maps, &[]);
    assert!(ok, "{text}");
    assert!(text.contains("no laser"), "{text}");
    let m = lls::maps::io::read_maps(&maps).unwrap();
    assert!(m.mask.iter().all(|&b| b & lls::maps::mask::NO_LASER != 0));
}

/// Two passes whose frames differ in size: the fit stops and names the frame.
#[test]
fn passes_of_different_frame_sizes_are_an_error() {
    let d = tempfile::tempdir().unwrap();
    let scan = d.path().join("two");
    simulate_small(&scan, &["--beta", "10", "--beta", "-10"]);
    image::RgbImage::new(48, 36)
        .save(scan.join("pass1/frame_0005.png"))
        .unwrap();
    fit_fails(&scan, &["pass1/frame_0005.png", "beta-10", "expected 40×30", "48×36"]);
}

/// `lls calibrate camera` on board photographs of two sizes: it stops before any board search and
/// names the photograph, its size, the first photograph and that one's size.
#[test]
fn board_photos_of_different_sizes_are_named() {
    let d = tempfile::tempdir().unwrap();
    let (flat, tilted) = (d.path().join("flat.png"), d.path().join("tilted.png"));
    image::GrayImage::new(64, 48).save(&flat).unwrap();
    image::GrayImage::new(48, 64).save(&tilted).unwrap();
    let (ok, text) = lls(&["calibrate", "camera", flat.to_str().unwrap(), tilted.to_str().unwrap()]);
    assert!(!ok, "calibration succeeded on photographs of two sizes: {text}");
    let expected = format!(
        "{}: 48×64 differs from {} (64×48): all board photographs must come from the same camera",
        tilted.display(),
        flat.display()
    );
    assert!(text.contains(&expected), "message lacks {expected:?}: {text}");
    assert!(!text.contains("panicked"), "{text}");
    assert!(
        !d.path().join("flat-corners.png").exists(),
        "an overlay was written despite the error"
    );
}

/// `lls bench --pairs N`: the floor and the fit alternately, each pair's ratio and their median,
/// on a small generated capture (kept in the folder given).
#[test]
fn bench_pairs_floor_and_fit() {
    let d = tempfile::tempdir().unwrap();
    let dir = d.path().join("bench");
    let args = ["bench", "--size", "192x128", "--frames", "40", "--passes", "2"];
    let (ok, text) = lls(&[&args[..], &["--pairs", "2", "--dir", dir.to_str().unwrap()]].concat());
    assert!(ok, "{text}");
    assert_eq!(text.matches("decode only: 80 frames").count(), 2, "{text}");
    assert!(
        text.contains("fit (pair 1 of 2)") && text.contains("fit (pair 2 of 2)"),
        "{text}"
    );
    let line = text
        .lines()
        .find(|l| l.starts_with("fit / floor over 2 pairs"))
        .expect(&text);
    let ratios: Vec<f64> = line
        .split(": ")
        .nth(1)
        .unwrap()
        .split(" (median ")
        .next()
        .unwrap()
        .split(", ")
        .map(|r| r.parse().unwrap())
        .collect();
    assert!(ratios.len() == 2 && ratios.iter().all(|&r| r > 0.0), "{line}");
    let decoded: usize = text
        .lines()
        .find_map(|l| l.trim().strip_prefix("frames decoded by the fit: "))
        .and_then(|l| l.split(' ').next())
        .and_then(|v| v.parse().ok())
        .expect(&text);
    assert!(decoded > 0 && decoded <= 80, "{decoded}");
    // A frame is decoded only as far down as a window needs it: in the benchmark's sweep the
    // bottom rows of many frames are not (baseline JPEG).
    let rows: f64 = text
        .lines()
        .find_map(|l| l.split("), ").nth(1)?.strip_suffix(" % of their rows"))
        .and_then(|v| v.parse().ok())
        .expect(&text);
    assert!(rows > 30.0 && rows < 95.0, "{rows} % of the rows");
    // Each floor and each fit says its CPU seconds and page faults (Linux); the fit faults in
    // at least its accumulators (a few hundred bytes per pixel: > 192 × 128 × 100 B / 4 KB).
    if cfg!(target_os = "linux") {
        assert_eq!(text.matches("CPU of the floor: ").count(), 2, "{text}");
        let faults: Vec<u64> = text
            .lines()
            .filter_map(|l| l.strip_prefix("CPU of the fit: "))
            .filter_map(|l| l.split("; ").nth(1)?.split(' ').next()?.parse().ok())
            .collect();
        assert!(faults.len() == 2 && faults.iter().all(|&f| f > 600), "{text}");
        assert_eq!(text.matches("fit / floor in CPU seconds: user ").count(), 2, "{text}");
        let per_fault: Vec<f64> = text
            .lines()
            .filter_map(|l| l.trim().strip_prefix("system time per page fault: "))
            .filter_map(|l| l.split(' ').next()?.parse().ok())
            .collect();
        assert!(per_fault.len() == 2 && per_fault.iter().all(|&us| us >= 0.0), "{text}");
    }
    let (ok, text) = lls(&[&args[..], &["--pairs", "0", "--dir", dir.to_str().unwrap()]].concat());
    assert!(!ok && text.contains("--pairs"), "{text}");
}

/// `--out ms/` (a trailing slash, as a shell completes a folder) puts the truth beside the
/// capture in `ms-truth/`, not inside it.
#[test]
fn simulate_out_with_a_trailing_slash_puts_the_truth_beside_it() {
    let d = tempfile::tempdir().unwrap();
    let out = PathBuf::from(format!("{}/ms/", d.path().display()));
    simulate_small(&out, &["--frames", "20"]);
    assert!(d.path().join("ms").join("capture.toml").exists());
    assert!(d.path().join("ms-truth").join("rho_d.exr").exists());
}
