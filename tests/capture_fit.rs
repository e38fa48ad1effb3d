//! `lls capture run --fit` (issue 23): the fit while scanning gives the maps of `capture run`
//! followed by `calibrate all` and `fit`, bit for bit, with the virtual stage and with the GRBL
//! simulator (stopped by an alarm, then `--resume --fit`); its output folder's rules; and `lls calibrate light` with the rig's logged
//! positions as its prior (an injected slip reported and placed by the laser, a wrong origin
//! corrected).

use lls::rig::RigPlan;
use std::path::Path;
use std::process::{Command, Stdio};

use crate::common;

use common::run::{lls, ok};

/// A capture plan of the virtual camera small enough for the suite (the board still found).
fn init(scan: &Path, stage: &str) {
    init_passes(scan, stage, "0", "6");
}

/// [`init`] with the passes' β (`--passes`) and the gantry's step (`--step-mm`).
fn init_passes(scan: &Path, stage: &str, passes: &str, step_mm: &str) {
    let s = scan.to_str().unwrap();
    ok(&[
        "capture",
        "init",
        s,
        "--passes",
        passes,
        "--camera",
        "virtual",
        "--stage",
        stage,
        "--feed",
        "60000",
        "--size",
        "128x96",
        "--step-mm",
        step_mm,
        "--settle-ms",
        "0",
        "--bracket",
        "1/8,1/2,2",
    ]);
}

/// The maps' files (fit.toml's times and maps.toml's source folder aside), as bytes.
fn maps(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| !matches!(p.file_name().unwrap().to_str().unwrap(), "fit.toml" | "maps.toml"))
        .map(|p| {
            (
                p.file_name().unwrap().to_string_lossy().into_owned(),
                std::fs::read(&p).unwrap(),
            )
        })
        .collect();
    out.sort();
    assert!(out.iter().any(|(n, _)| n == "rho_d.exr"), "{}", dir.display());
    out
}

fn assert_same_maps(a: &Path, b: &Path) {
    let (ma, mb) = (maps(a), maps(b));
    assert_eq!(
        ma.iter().map(|m| &m.0).collect::<Vec<_>>(),
        mb.iter().map(|m| &m.0).collect::<Vec<_>>()
    );
    for (x, y) in ma.iter().zip(&mb) {
        assert!(
            x.1 == y.1,
            "{} differs between {} and {}",
            x.0,
            a.display(),
            b.display()
        );
    }
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let p = e.unwrap().path();
        let t = to.join(p.file_name().unwrap());
        if p.is_dir() {
            copy_dir(&p, &t);
        } else {
            std::fs::copy(&p, &t).unwrap();
        }
    }
}

#[test]
fn fit_while_scanning_is_calibrate_all_then_fit_bit_for_bit() {
    let t0 = std::time::Instant::now();
    let dir = tempfile::tempdir().unwrap();
    let (plain, live, sim) = (
        dir.path().join("plain"),
        dir.path().join("live"),
        dir.path().join("sim"),
    );
    init(&plain, "virtual");
    init(&live, "virtual");
    init(&sim, "grbl-sim:alarm@30");
    let l = live.to_str().unwrap();

    // The output folder's rules hold before the rig moves: not inside the scan, nothing lls
    // did not write replaced (even with --force), an lls folder replaced only with --force.
    let inside = live.join("maps");
    let e = lls(&["capture", "run", l, "--fit", inside.to_str().unwrap()]).1;
    assert!(e.contains("--fit") && e.contains("inside"), "{e}");
    let theirs = dir.path().join("theirs");
    std::fs::create_dir_all(&theirs).unwrap();
    std::fs::write(theirs.join("notes.txt"), "mine").unwrap();
    let e = lls(&["capture", "run", l, "--fit", theirs.to_str().unwrap(), "--force"]).1;
    assert!(
        e.contains("--fit") && std::fs::read(theirs.join("notes.txt")).unwrap() == b"mine",
        "{e}"
    );
    let ours = dir.path().join("ours");
    std::fs::create_dir_all(&ours).unwrap();
    std::fs::write(ours.join(lls::atomic::MARKER), "").unwrap();
    std::fs::write(ours.join("stale.txt"), "old").unwrap();
    let e = lls(&["capture", "run", l, "--fit", ours.to_str().unwrap()]).1;
    assert!(e.contains("--force"), "{e}");
    // The preview beside the maps folder replaces no file lls did not write.
    let mine = dir.path().join("mine.preview.png");
    std::fs::write(&mine, "mine").unwrap();
    let e = lls(&["capture", "run", l, "--fit", dir.path().join("mine").to_str().unwrap()]).1;
    assert!(e.contains("not a preview lls wrote"), "{e}");
    assert_eq!(std::fs::read(&mine).unwrap(), b"mine");
    assert_eq!(
        lls::rig::record::Record::load(&live).unwrap().count(),
        0,
        "refused runs took photographs"
    );

    // The fit while scanning, with the virtual stage and with the GRBL simulator.
    let live_maps = dir.path().join("live-maps");
    let out = ok(&["capture", "run", l, "--fit", live_maps.to_str().unwrap()]);
    assert!(
        out.contains("after the last photograph") && !out.contains("Fitted again"),
        "{out}"
    );
    eprintln!("{}", out.lines().last().unwrap());
    // On the GRBL simulator, stopped by an alarm half-way: no maps, the old folder kept; then
    // `--resume --fit` fits the frames already taken at once and the rest as they come.
    let (sim_s, ours_s) = (sim.to_str().unwrap(), ours.to_str().unwrap());
    let (stopped, e) = lls(&["capture", "run", sim_s, "--fit", ours_s, "--force"]);
    assert!(!stopped && e.contains("ALARM:1") && e.contains("--resume --fit"), "{e}");
    assert!(ours.join("stale.txt").exists() && !ours.join("rho_d.exr").exists());
    let out = ok(&[
        "capture", "run", sim_s, "--resume", "--stage", "grbl-sim", "--fit", ours_s, "--force",
    ]);
    assert!(
        out.contains("were already there") && !out.contains("Fitted again"),
        "{out}"
    );
    assert!(!ours.join("stale.txt").exists(), "{out}");
    for d in [&live, &sim] {
        let left: Vec<_> = std::fs::read_dir(d).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert!(
            !left.iter().any(|n| n.to_string_lossy().starts_with(".lls-fit")),
            "{left:?}"
        );
    }
    eprintln!(
        "two captures (one resumed) fitted while scanning in {:.1} s",
        t0.elapsed().as_secs_f64()
    );

    // The same capture taken, then calibrated and fitted.
    ok(&["capture", "run", plain.to_str().unwrap()]);
    let before = dir.path().join("slips");
    copy_dir(&plain, &before);
    ok(&["calibrate", "all", plain.to_str().unwrap()]);
    let plain_maps = dir.path().join("plain-maps");
    ok(&["fit", plain.to_str().unwrap(), "--out", plain_maps.to_str().unwrap()]);
    assert_same_maps(&plain_maps, &live_maps);
    assert_same_maps(&plain_maps, &ours);
    // One pass: the only preview is the maps'.
    assert_eq!(read_rgb(&dir.path().join("live-maps.preview.png")), panels(&live_maps));
    // The folder itself ends calibrated as by `calibrate all`.
    let manifest = |d: &Path| std::fs::read_to_string(d.join("capture.toml")).unwrap();
    assert_eq!(manifest(&plain), manifest(&live));

    logged_positions_are_the_lights_prior(&before);
    eprintln!(
        "fit while scanning and the prior in {:.1} s",
        t0.elapsed().as_secs_f64()
    );
}

/// A PNG's pixels as 8-bit RGB (width, height, samples).
fn read_rgb(path: &Path) -> (u32, u32, Vec<u8>) {
    let img = image::open(path).unwrap().to_rgb8();
    (img.width(), img.height(), img.into_raw())
}

/// The maps folder's `rho_d.png`, `rho_s.png` and `alpha.png` side by side (what a preview shows).
fn panels(maps: &Path) -> (u32, u32, Vec<u8>) {
    let p: Vec<_> = ["rho_d.png", "rho_s.png", "alpha.png"]
        .iter()
        .map(|n| read_rgb(&maps.join(n)))
        .collect();
    let (w, h) = (p[0].0 as usize, p[0].1 as usize);
    let mut out = Vec::with_capacity(9 * w * h);
    for j in 0..h {
        for q in &p {
            out.extend_from_slice(&q.2[3 * w * j..3 * w * (j + 1)]);
        }
    }
    (3 * w as u32, h as u32, out)
}

/// `lls capture run scan --fit maps`, which must succeed without fitting again: its output, and
/// the last `preview` read while the maps are not yet in place (a preview of the scan, not of
/// the maps; read every 20 ms).
fn run_with_fit(scan: &Path, maps: &Path, preview: &Path) -> (String, Option<Vec<u8>>) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_lls"))
        .args([
            "capture",
            "run",
            scan.to_str().unwrap(),
            "--fit",
            maps.to_str().unwrap(),
        ])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut during = None;
    while child.try_wait().unwrap().is_none() {
        if let Ok(bytes) = std::fs::read(preview) {
            if !maps.exists() {
                during = Some(bytes);
            }
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let out = child.wait_with_output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(out.status.success() && !text.contains("Fitted again"), "{text}");
    (text, during)
}

/// `--fit` on two passes: the preview written while the second is photographed is the fit of
/// the first (`lls fit --pass 0`'s maps, rendered as a preview), and the last one the maps'.
#[test]
fn the_preview_while_scanning_is_the_fit_of_the_passes_so_far() {
    let dir = tempfile::tempdir().unwrap();
    let scan = dir.path().join("two");
    init_passes(&scan, "virtual", "0,3", "12");
    let (maps, preview) = (dir.path().join("maps"), dir.path().join("maps.preview.png"));
    let (text, during) = run_with_fit(&scan, &maps, &preview);
    let during = during.expect("a preview while the second pass was photographed");
    let pass0 = dir.path().join("pass0");
    ok(&[
        "fit",
        scan.to_str().unwrap(),
        "--pass",
        "0",
        "--out",
        pass0.to_str().unwrap(),
    ]);
    let img = image::load_from_memory(&during).unwrap().to_rgb8();
    let during = (img.width(), img.height(), img.into_raw());
    assert_eq!(during, panels(&pass0));
    let last = read_rgb(&preview);
    assert_eq!(last, panels(&maps));
    assert!(during != last, "the second pass changed nothing of the preview");
    let said = format!("Preview: {} (1 written while scanning", preview.display());
    assert!(text.contains(&said), "{text}");
}

/// Three passes: the last preview written while scanning (after the first two, at distinct β,
/// so with §7.2's normals and the normal check's residual rule) is the fit of a capture of only
/// those two passes, their lasers' displacement included.
#[test]
fn the_preview_after_two_of_three_passes_is_the_fit_of_those_two() {
    let dir = tempfile::tempdir().unwrap();
    let scan = dir.path().join("three");
    init_passes(&scan, "virtual", "0,3,-3", "12");
    let (maps, preview) = (dir.path().join("maps"), dir.path().join("maps.preview.png"));
    let (text, during) = run_with_fit(&scan, &maps, &preview);
    assert!(text.contains("(2 written while scanning"), "{text}");
    // The calibrated capture with its first two passes only.
    let two = dir.path().join("two");
    common::files::copy_dir(&scan, &two);
    let manifest = two.join("capture.toml");
    let mut doc: toml::Table = std::fs::read_to_string(&manifest).unwrap().parse().unwrap();
    doc.get_mut("pass").and_then(|p| p.as_array_mut()).unwrap().truncate(2);
    std::fs::write(&manifest, toml::to_string(&doc).unwrap()).unwrap();
    let fitted = dir.path().join("fit-two");
    ok(&["fit", two.to_str().unwrap(), "--out", fitted.to_str().unwrap()]);
    let img = image::load_from_memory(&during.expect("a preview while scanning"))
        .unwrap()
        .to_rgb8();
    assert_eq!((img.width(), img.height(), img.into_raw()), panels(&fitted));
}

/// Rewrites the log's `light_z_mm` of the pass frames `frames` by `change`.
fn edit_log(scan: &Path, frames: &[usize], change: f64) {
    let path = scan.join("capture.log.csv");
    let text = std::fs::read_to_string(&path).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    for line in lines.iter_mut().skip(1) {
        let mut f: Vec<String> = line.split(',').map(String::from).collect();
        let frame: Option<usize> = f[3].parse().ok();
        if frame.is_some_and(|k| frames.contains(&k)) {
            f[6] = (f[6].parse::<f64>().unwrap() + change).to_string();
            *line = f.join(",");
        }
    }
    std::fs::write(&path, lines.join("\n") + "\n").unwrap();
}

/// `calibrate all` on an uncalibrated copy of the capture: the log's positions (the truth of
/// the virtual rig: its origin plus k × step) stand, checked by the laser; a slip injected into
/// the log is reported and those frames placed by the laser; a wrong origin is corrected.
fn logged_positions_are_the_lights_prior(scan: &Path) {
    let plan = RigPlan::load(scan).unwrap();
    let truth = |k: usize| plan.origin_mm + plan.position_mm(k);
    let calibrate = |force: bool| {
        let r = lls::calibrate::session::calibrate_all(scan, force, &|_| {}).unwrap();
        let capture = lls::capture::Capture::load(scan).unwrap();
        (
            r.light.into_iter().next().unwrap(),
            capture.passes[0].light_xz_mm.clone(),
        )
    };
    let (m, xz) = calibrate(false);
    let p = m.prior.clone().expect("the log was used");
    assert!(p.shift_mm == 0.0 && m.outliers.is_empty(), "{}", m.summary());
    for (k, c) in xz.iter().enumerate() {
        // The manifest holds 9 significant digits.
        assert!((c[1] - truth(k)).abs() < 1e-5, "frame {k}: {} vs {}", c[1], truth(k));
    }
    // Three consecutive frames the laser placed cleanly (within 2 × its RMS of the line), the
    // nearest to the middle of those it placed: the stage reported 3 mm it did not go. (A slip
    // is told from the laser's noise beyond 6 robust σ of the log − laser differences: with this
    // capture's 0.19 mm RMS and three slipped frames among 20 that limit is 1.1–1.8 mm, so a
    // 2 mm slip is at it.)
    let found: Vec<usize> = (m.frames.iter().enumerate())
        .filter(|(k, f)| f.offset_mm.is_some() && !m.off_plane.contains(k))
        .map(|(k, _)| k)
        .collect();
    assert!(found.len() >= 12, "{}", m.summary());
    let clean = |k: usize| {
        let o = m.frames[k].offset_mm.unwrap();
        (o - m.s0_mm - m.v_mm * k as f64).abs() <= 2.0 * m.rms_mm
    };
    let mid = found[found.len() / 2];
    let slipped = (found.windows(3))
        .filter(|w| w[2] == w[0] + 2 && w.iter().all(|&k| clean(k)))
        .min_by_key(|w| w[1].abs_diff(mid))
        .unwrap_or_else(|| panic!("no three consecutive clean frames: {}", m.summary()));
    edit_log(scan, slipped, 3.0);
    let (m, xz) = calibrate(true);
    let s = m.summary();
    let flagged: Vec<usize> = m.outliers.iter().map(|o| o.0).collect();
    assert_eq!(flagged, slipped, "{s}");
    for &k in slipped {
        assert!(s.contains(&format!("gantry slip at frame {k}: -")), "{s}");
    }
    let rms = m.prior.as_ref().unwrap().rms_mm;
    for (k, c) in xz.iter().enumerate() {
        let err = (c[1] - truth(k)).abs();
        // Slipped frames are the laser's own (within 4× its RMS against the log), the rest the log's.
        let bound = if slipped.contains(&k) { 4.0 * rms } else { 1e-5 };
        assert!(err <= bound, "frame {k}: {err} mm off (bound {bound})");
    }
    // The whole log 3 mm off (an origin the plan got wrong): corrected from the laser.
    edit_log(scan, slipped, -3.0);
    edit_log(scan, &(0..plan.frames_per_pass()).collect::<Vec<_>>(), 3.0);
    let (m, xz) = calibrate(true);
    let p = m.prior.clone().unwrap();
    assert!(m.summary().contains("origin corrected"), "{}", m.summary());
    assert!(
        (p.shift_mm - 3.0).abs() < 4.0 * p.rms_mm && m.outliers.is_empty(),
        "{}",
        m.summary()
    );
    for (k, c) in xz.iter().enumerate() {
        assert!((c[1] - truth(k) - (3.0 - p.shift_mm)).abs() < 1e-5, "frame {k}");
    }
}
