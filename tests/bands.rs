//! Issue 25 §1: a fit in horizontal bands under a memory budget equals the whole-image fit bit
//! for bit (laser, two-pass normals, refit, translucency and the calibration strip in one band
//! only), for PNG (read from the top), 16-bit TIFF (read by strips) and JPEG with restart
//! markers (read by restart intervals) and OpenEXR (read by scanline blocks), and decodes no more
//! rows than the whole fit where the format reads bands (OpenEXR: fewer than whole decodes); the
//! folder written band by band (`fit::output::fit_and_write`: EXR rows, streamed and two-step
//! scaled previews, the mesh) holds the same maps, previews and mesh as the whole fit's.

use lls::capture::frames::FrameFormat;
use lls::capture::Capture;
use lls::fit::bands::{band_rects, fit_in_bands};
use lls::fit::budget::{MemoryPlan, RowAccess};
use lls::fit::{fit_capture, FitOutput, FitSettings};
use lls::maps::Maps;
use lls::simulate::{simulate, SimSettings};
use std::path::Path;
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
        b.displacement_mm.as_deref().map(bits)
    );
    assert_eq!(a.normal.as_deref().map(bits3), b.normal.as_deref().map(bits3), "normal");
    assert_eq!(
        a.translucency.as_deref().map(bits3),
        b.translucency.as_deref().map(bits3)
    );
    assert_eq!((&a.camera, a.tile), (&b.camera, b.tile), "camera");
}

fn plan(band_rows: usize, bands: usize) -> MemoryPlan {
    MemoryPlan {
        budget_bytes: 1 << 30,
        budget_source: "test".into(),
        bands,
        band_rows,
        peak_bytes: 0,
        access: RowAccess::Band,
    }
}

/// The whole fit and the fit in bands of `rows` rows, compared; returns both.
fn whole_and_banded(capture: &Capture, rows: usize) -> (FitOutput, FitOutput) {
    let whole = fit_capture(capture, &FitSettings::default(), &|_, _| {}).unwrap();
    let h = capture.camera.height();
    let p = plan(rows, h.div_ceil(rows));
    let full = lls::capture::PixelRect::full(capture.camera.width(), h);
    assert_eq!(band_rects(&full, &p).len(), h.div_ceil(rows));
    let banded = fit_in_bands(capture, &FitSettings::default(), &p, &|_, _| {}).unwrap();
    assert_identical(&banded.maps, &whole.maps);
    let (a, b) = (&banded.report, &whole.report);
    assert_eq!(
        (a.scale, a.strip_pixels, a.valid_pixels),
        (b.scale, b.strip_pixels, b.valid_pixels)
    );
    assert_eq!(a.mask_counts, b.mask_counts);
    let m = a.memory.as_ref().unwrap();
    assert_eq!(m.bands, h.div_ceil(rows));
    (whole, banded)
}

#[test]
fn bands_of_a_manuscript_with_laser_equal_the_whole_fit() {
    let dir = tempfile::tempdir().unwrap();
    let settings = SimSettings {
        width: 64,
        height: 48,
        ..lls::demo::manuscript_settings(true)
    };
    simulate(&lls::simulate::Manuscript::default(), &settings, dir.path(), &|_| {}).unwrap();
    let capture = Capture::load(dir.path()).unwrap();
    assert!(capture.laser.is_some() && capture.translucency.is_some());
    let strip = capture.diffuse_strip.region;
    // Bands of 16 rows: the strip lies in one or two of the three.
    assert!(strip.height < 48);
    let (whole, _) = whole_and_banded(&capture, 16);
    whole_and_banded(&capture, 20);
    // Written band by band (3 bands; the strip's band held until its turn where it is not the
    // first) against the whole fit written whole.
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    lls::fit::output::write_fit(a.path(), whole).unwrap();
    let s = FitSettings::default();
    let r = lls::fit::output::fit_and_write(b.path(), &capture, &s, &plan(16, 3), &|_, _| {}).unwrap();
    assert_eq!(r.memory.as_ref().unwrap().bands, 3);
    assert_same_folders(a.path(), b.path());
    let files = lls::maps::io::listed_files(b.path()).unwrap();
    for f in [
        "displacement.exr",
        "normal.exr",
        "translucency.exr",
        "surface.ply",
        "normal_tangent.png",
    ] {
        assert!(files.iter().any(|x| x == f), "{f} in {files:?}");
    }
    // Nothing but the folder's files is left (no temporary part).
    let mut on_disk: Vec<String> = std::fs::read_dir(b.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .collect();
    on_disk.sort();
    let mut expected: Vec<String> = files
        .iter()
        .cloned()
        .chain(["maps.toml".into(), "fit.toml".into()])
        .collect();
    expected.sort();
    assert_eq!(on_disk, expected);
}

/// Two maps folders hold the same maps, file list, preview scales and preview pixels, and the
/// same mesh byte for byte.
fn assert_same_folders(a: &Path, b: &Path) {
    use lls::maps::io::{listed_files, read_maps};
    assert_identical(&read_maps(a).unwrap(), &read_maps(b).unwrap());
    let files = listed_files(a).unwrap();
    assert_eq!(files, listed_files(b).unwrap());
    let scales = |d: &Path| {
        let t: toml::Value = toml::from_str(&std::fs::read_to_string(d.join("maps.toml")).unwrap()).unwrap();
        t["preview"].clone()
    };
    assert_eq!(scales(a), scales(b));
    for f in files.iter().filter(|f| f.ends_with(".png")) {
        let px = |d: &Path| image::open(d.join(f)).unwrap().to_rgb8().into_raw();
        assert!(px(a) == px(b), "{f}");
    }
    for f in files.iter().filter(|f| f.ends_with(".ply")) {
        assert!(
            std::fs::read(a.join(f)).unwrap() == std::fs::read(b.join(f)).unwrap(),
            "{f}"
        );
    }
}

/// A simulated test card in `format`, 96×64, two passes.
fn card(dir: &Path, format: FrameFormat) -> Capture {
    let settings = SimSettings {
        width: 96,
        height: 64,
        betas_deg: vec![15.0, -15.0],
        format,
        ..SimSettings::default()
    };
    simulate(&lls::simulate::TestCard::default(), &settings, dir, &|_| {}).unwrap();
    Capture::load(dir).unwrap()
}

#[test]
fn tiff_bands_read_their_strips_only() {
    let dir = tempfile::tempdir().unwrap();
    let capture = card(dir.path(), FrameFormat::Tiff16);
    let (whole, banded) = whole_and_banded(&capture, 16);
    // Written in 4 bands, without normals' preview or mesh: the same folder.
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let s = FitSettings::default();
    lls::fit::output::write_fit(a.path(), fit_capture(&capture, &s, &|_, _| {}).unwrap()).unwrap();
    lls::fit::output::fit_and_write(b.path(), &capture, &s, &plan(16, 4), &|_, _| {}).unwrap();
    assert_same_folders(a.path(), b.path());
    // One pass refined by least squares: the σ maps are written band by band too, bit for bit
    // the whole fit's: the noise model they assume comes from the noise sample's rows, fitted
    // beside the strip's band and shared with the others (`fit::refine_pass::estimate_noise`).
    let s1 = FitSettings {
        pass: Some(0),
        refine: lls::fit::refine_pass::Refine::Lsq,
        ..FitSettings::default()
    };
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    lls::fit::output::write_fit(a.path(), fit_capture(&capture, &s1, &|_, _| {}).unwrap()).unwrap();
    lls::fit::output::fit_and_write(b.path(), &capture, &s1, &plan(16, 4), &|_, _| {}).unwrap();
    assert_same_folders(a.path(), b.path());
    let sigma = |d: &Path| {
        let u = lls::maps::io::read_maps(d).unwrap().uncertainty.expect("σ maps");
        let v: Vec<u32> = (u.rho_d.iter().flatten().chain(u.rho_s.iter().flatten()).chain(&u.alpha))
            .map(|x| x.to_bits())
            .collect();
        v
    };
    let (sa, sb) = (sigma(a.path()), sigma(b.path()));
    assert!(sa.iter().any(|&x| !f32::from_bits(x).is_nan()), "some pixels have σ");
    assert!(sa == sb, "the σ maps differ between the whole and the banded fit");
    // With two lobes the second lobe's maps are written band by band too, the whole fit's.
    let s2 = FitSettings {
        refine: lls::fit::refine_pass::Refine::TwoLobes,
        ..s1.clone()
    };
    let (c, d) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    lls::fit::output::write_fit(c.path(), fit_capture(&capture, &s2, &|_, _| {}).unwrap()).unwrap();
    lls::fit::output::fit_and_write(d.path(), &capture, &s2, &plan(16, 4), &|_, _| {}).unwrap();
    let lobes = |d: &Path| {
        let m = lls::maps::io::read_maps(d).unwrap();
        let lobe = m.second_lobe.expect("the second lobe's maps");
        assert_eq!((lobe.rho_s.len(), lobe.alpha.len()), (m.mask.len(), m.mask.len()));
        let bits: Vec<u32> = lobe
            .rho_s
            .iter()
            .flatten()
            .chain(&lobe.alpha)
            .map(|x| x.to_bits())
            .collect();
        (bits, m.mask)
    };
    assert!(
        lobes(c.path()) == lobes(d.path()),
        "the second lobes differ between the whole and the banded fit"
    );
    // The whole fit reads each frame from its top; the bands only their own rows (and the
    // calibration strip's band the strip's), so no more rows in all.
    let (w, b) = (whole.report.frame_rows_decoded, banded.report.frame_rows_decoded);
    let band_frames = banded.report.frames_decoded;
    // A band's frames hold its strips (of ≈ 8 KB: 14 rows here), not the whole 64 rows: at
    // most the band and a strip either side.
    assert!(
        b <= band_frames * (16 + 2 * 14),
        "banded {b} rows of {band_frames} frames, whole {w}"
    );
    assert_eq!(banded.report.memory.unwrap().frame_format, "tif");
}

#[test]
fn jpeg_bands_with_restart_markers_read_their_intervals_only() {
    let dir = tempfile::tempdir().unwrap();
    let capture = card(dir.path(), FrameFormat::Png8);
    // The same frames as JPEGs with a restart marker every row of blocks.
    let jpeg = tempfile::tempdir().unwrap();
    lls::bench::copy_as_jpeg_with_restarts(dir.path(), jpeg.path()).unwrap();
    let capture_j = Capture::load(jpeg.path()).unwrap();
    assert_eq!(capture_j.passes[0].frames.len(), capture.passes[0].frames.len());
    let (whole, banded) = whole_and_banded(&capture_j, 16);
    let (w, b) = (whole.report.frame_rows_decoded, banded.report.frame_rows_decoded);
    // A band's frames hold its rows of blocks (16 rows at 4:2:0) and one more either side, not
    // the rows above: at most 3 rows of blocks past the band's 16 rows.
    let band_frames = banded.report.frames_decoded;
    assert!(
        b <= band_frames * (16 + 3 * 16),
        "banded {b} rows of {band_frames} frames, whole {w}"
    );
    let first = &capture_j.passes[0].frames[0];
    assert!(lls::capture::jpeg_restart::has_row_restarts(
        &std::fs::read(first).unwrap()
    ));
    // Each frame is decoded only over the rows its windows reach (the whole fit too, and the
    // strip's band with the strip's rows): the same maps as a fit of the same samples decoded
    // whole (PNG frames of the JPEGs' whole decodes, themselves decoded from the top down to
    // the last row a window reaches: `capture::png_rows`, its samples a whole decode's).
    let h = capture_j.camera.height();
    assert!(w < whole.report.frames_decoded * h, "whole fit: {w} rows");
    let png = tempfile::tempdir().unwrap();
    copy_decoded(jpeg.path(), png.path(), "jpg");
    let decoded_whole = fit_capture(&Capture::load(png.path()).unwrap(), &FitSettings::default(), &|_, _| {}).unwrap();
    let png_rows = decoded_whole.report.frame_rows_decoded;
    assert!(
        png_rows < decoded_whole.report.frames_decoded * h,
        "PNG: {png_rows} rows"
    );
    assert_identical(&decoded_whole.maps, &whole.maps);
}

#[test]
fn exr_bands_read_their_blocks_only() {
    let dir = tempfile::tempdir().unwrap();
    // Linear float frames in scanline blocks of one row (`capture::frames::write_encoded`),
    // 64×48: three bands of 16 rows.
    let settings = SimSettings {
        width: 64,
        height: 48,
        betas_deg: vec![15.0, -15.0],
        format: FrameFormat::Exr,
        ..SimSettings::default()
    };
    simulate(&lls::simulate::TestCard::default(), &settings, dir.path(), &|_| {}).unwrap();
    let capture = Capture::load(dir.path()).unwrap();
    let (whole, banded) = whole_and_banded(&capture, 16);
    let (w, b) = (whole.report.frame_rows_decoded, banded.report.frame_rows_decoded);
    let h = capture.camera.height();
    let m = banded.report.memory.unwrap();
    assert_eq!((m.frame_format.as_str(), m.row_access.as_str()), ("exr", "band"));
    // Each frame is decoded over the rows its windows reach alone (one-row blocks), in a band
    // (and the first band's noise sample's and the strip's band's strip rows) and in the whole
    // fit: fewer rows than whole decodes of the frames read, and of the capture.
    let band_frames = banded.report.frames_decoded;
    assert!(b < band_frames * h, "banded {b} rows of {band_frames} frames");
    assert!(w < whole.report.frames_decoded * h, "whole fit: {w} rows");
    assert!(b < m.rows_whole_decode, "banded {b} of {}", m.rows_whole_decode);
}

/// Copies the capture folder `from` into `to` with every frame of extension `ext` decoded whole
/// by the fit's own reader and written as an 8-bit PNG (`jpg`) or a float TIFF (`exr`; the
/// manifest's names changed to match).
fn copy_decoded(from: &Path, to: &Path, ext: &str) {
    use lls::capture::raw::{read_raw, RawFrame, Samples};
    let new_ext = if ext == "jpg" { "png" } else { "tif" };
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let src = entry.unwrap().path();
        let dst = to.join(src.file_name().unwrap());
        if src.is_dir() {
            copy_decoded(&src, &dst, ext);
        } else if src.extension().is_some_and(|e| e == ext) {
            let f = read_raw(&src, &lls::capture::Response::Linear, RawFrame::default(), usize::MAX).unwrap();
            let (w, h, dst) = (f.width as u32, f.height as u32, dst.with_extension(new_ext));
            match f.samples {
                Samples::U8(v) => image::RgbImage::from_raw(w, h, v).unwrap().save(dst).unwrap(),
                Samples::F32(v) => image::Rgb32FImage::from_raw(w, h, v).unwrap().save(dst).unwrap(),
                Samples::U16(_) => panic!("8-bit or float frames"),
            }
        } else if src.file_name().is_some_and(|n| n == lls::capture::MANIFEST_NAME) {
            let text = std::fs::read_to_string(src).unwrap();
            std::fs::write(dst, text.replace(&format!(".{ext}\""), &format!(".{new_ext}\""))).unwrap();
        } else {
            std::fs::copy(src, dst).unwrap();
        }
    }
}

#[test]
fn the_command_line_states_the_plan_and_refuses_a_budget_too_small() {
    let d = tempfile::tempdir().unwrap();
    let p = |s: &str| d.path().join(s).to_str().unwrap().to_string();
    let run = |args: &[&str]| {
        let out = Command::new(env!("CARGO_BIN_EXE_lls")).args(args).output().unwrap();
        let text = String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
        (out.status.success(), text)
    };
    let (ok, text) = run(&["simulate", "--out", &p("scan"), "--size", "48x36", "--step", "2"]);
    assert!(ok, "{text}");
    let (ok, text) = run(&["fit", &p("scan"), "--out", &p("m"), "--max-memory", "1M"]);
    assert!(
        !ok && text.contains("max-memory") && text.contains("too little"),
        "{text}"
    );
    assert!(!d.path().join("m").exists());
    let (ok, text) = run(&["fit", &p("scan"), "--out", &p("m"), "--max-memory", "lots"]);
    assert!(!ok && text.contains("--max-memory"), "{text}");
    let (ok, text) = run(&["fit", &p("scan"), "--out", &p("m")]);
    assert!(
        ok && text.contains("Memory: budget") && text.contains("of this machine's"),
        "{text}"
    );
    assert!(text.contains("% of one whole decode"), "{text}");
    let r = lls::maps::report::read(&d.path().join("m")).unwrap();
    assert_eq!(r.memory.unwrap().bands, 1);
}
