//! `lls capture` (issue 23) without hardware: the virtual camera, the virtual stage and the GRBL
//! simulator on a pseudo-terminal pair (`lls::rig::grbl_sim`), run through the `lls` binary with
//! no terminal attached (prompts answered by their defaults).

use lls::rig::log::read_log;
use lls::rig::record::Record;
use lls::rig::RigPlan;
use std::path::Path;
use std::process::{Command, Stdio};

use crate::common;

use common::run::{lls, ok};
use common::scores::{assert_scored_within, Tolerances};

/// Every file of the capture's passes and photographs, as bytes, with `capture.toml`'s lists.
fn contents(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let r = Record::load(dir).unwrap();
    let mut files: Vec<String> = r.photographs.checkerboard.clone();
    files.extend(r.photographs.bracket.clone().unwrap_or_default());
    for p in &r.passes {
        files.extend(p.frames.clone().unwrap_or_default());
    }
    let mut out: Vec<(String, Vec<u8>)> = files
        .iter()
        .map(|f| (f.clone(), std::fs::read(dir.join(f)).unwrap()))
        .collect();
    let manifest = std::fs::read_to_string(dir.join("capture.toml")).unwrap();
    out.push(("capture.toml".into(), manifest.into_bytes()));
    out
}

const SMALL: &[&str] = &[
    "--camera",
    "virtual",
    "--settle-ms",
    "0",
    "--size",
    "32x24",
    "--length-mm",
    "12",
    "--bracket",
    "1/8,1/2,2",
];

#[test]
fn unattended_virtual_capture_is_the_simulators() {
    let t0 = std::time::Instant::now();
    let dir = tempfile::tempdir().unwrap();
    let scan = dir.path().join("scan");
    let s = scan.to_str().unwrap();
    let mut args = vec!["capture", "init", s, "--stage", "virtual", "--translucency"];
    args.extend(SMALL);
    ok(&args);
    // Before any photograph the folder is already a capture awaiting its photographs.
    let e = lls(&["fit", s, "--out", dir.path().join("m").to_str().unwrap()]).1;
    assert!(e.contains("calibrate all"), "{e}");
    let out = ok(&["capture", "run", s]);
    assert!(
        out.contains("Place the checkerboard flat") && out.contains("answered by default"),
        "{out}"
    );
    assert!(out.contains("Took 19 photographs"), "{out}");
    let (again, e) = lls(&["capture", "run", s, "--resume"]);
    assert!(!again && e.contains("complete"), "{e}");

    // The frames are those `lls simulate --photographs-only` renders with the same settings.
    let plan = RigPlan::load(&scan).unwrap();
    let sim_dir = dir.path().join("sim");
    std::fs::create_dir_all(&sim_dir).unwrap();
    let settings = lls::simulate::SimSettings {
        frames: Some(plan.frames_per_pass()),
        backlight: true,
        ..lls::rig::camera::virtual_settings(&plan)
    };
    lls::simulate::simulate(&lls::simulate::TestCard::default(), &settings, &sim_dir, &|_| {}).unwrap();
    for k in 0..plan.frames_per_pass() {
        let f = format!("pass0/frame_{k:04}.png");
        assert_eq!(
            std::fs::read(scan.join(&f)).unwrap(),
            std::fs::read(sim_dir.join(&f)).unwrap(),
            "{f}"
        );
    }
    for f in ["backlit.png", "lightbox.png"] {
        assert_eq!(
            std::fs::read(scan.join(f)).unwrap(),
            std::fs::read(sim_dir.join(f)).unwrap(),
            "{f}"
        );
    }
    let record = Record::load(&scan).unwrap();
    assert!(record.translucency.is_some() && record.photographs.bracket_times.as_deref() == Some("1/8,1/2,2"));
    let log = read_log(&scan).unwrap();
    assert_eq!(log.len(), 19);
    let frame = log.iter().find(|l| l.file == "pass0/frame_0003.png").unwrap();
    assert_eq!((frame.commanded_mm, frame.reported_mm), (Some(3.0), Some(3.0)));
    eprintln!("unattended virtual capture in {:.1} s", t0.elapsed().as_secs_f64());
}

/// A fault of the simulated GRBL stops the run with `message`; the folder is a valid partial
/// capture, and `--resume` (on a healthy controller) completes it into the uninterrupted one.
fn fault_then_resume(root: &Path, fault: &str, message: &str, whole: &[(String, Vec<u8>)]) {
    let scan = root.join(fault.replace('@', "-"));
    let s = scan.to_str().unwrap();
    let stage = format!("grbl-sim:{fault}");
    let mut args = vec![
        "capture",
        "init",
        s,
        "--stage",
        &stage,
        "--reply-timeout-ms",
        "400",
        "--feed",
        "6000",
    ];
    args.extend(SMALL);
    ok(&args);
    let (success, e) = lls(&["capture", "run", s]);
    assert!(
        !success && e.contains(message) && e.contains("--resume"),
        "{fault}: {e}"
    );
    let partial = Record::load(&scan).unwrap();
    assert!(
        partial.count() > 0 && partial.count() < whole.len() - 1,
        "{fault}: {}",
        partial.count()
    );
    let (resumed_without, e) = lls(&["capture", "run", s]);
    assert!(!resumed_without && e.contains("--resume"), "{e}");
    ok(&["capture", "run", s, "--resume", "--stage", "grbl-sim"]);
    let got = contents(&scan);
    assert_eq!(got.len(), whole.len());
    for (a, b) in got.iter().zip(whole) {
        assert!(a == b, "{fault}: {} differs from the uninterrupted capture's", a.0);
    }
}

#[test]
fn grbl_faults_stop_cleanly_and_resume_bit_for_bit() {
    let t0 = std::time::Instant::now();
    let dir = tempfile::tempdir().unwrap();
    let whole = dir.path().join("whole");
    let w = whole.to_str().unwrap();
    let mut args = vec!["capture", "init", w, "--stage", "grbl-sim", "--feed", "6000"];
    args.extend(SMALL);
    ok(&args);
    ok(&["capture", "run", w]);
    let whole = contents(&whole);
    fault_then_resume(dir.path(), "lost-ok@5", "no reply to `G90 G1 Z4.000 F6000`", &whole);
    fault_then_resume(dir.path(), "alarm@8", "ALARM:1`: hard limit triggered", &whole);
    fault_then_resume(dir.path(), "vanish@11", "the serial port disappeared", &whole);
    eprintln!("GRBL faults and resumes in {:.1} s", t0.elapsed().as_secs_f64());
}

/// End to end: `capture init` + `capture run` with the virtual camera and the simulated GRBL,
/// then `calibrate all` and `fit`: the test card's maps within the core tolerances.
#[test]
fn grbl_capture_calibrates_and_fits_the_test_card() {
    let t0 = std::time::Instant::now();
    let dir = tempfile::tempdir().unwrap();
    let scan = dir.path().join("scan");
    let s = scan.to_str().unwrap();
    ok(&[
        "capture",
        "init",
        s,
        "--camera",
        "virtual",
        "--stage",
        "grbl-sim",
        "--feed",
        "60000",
        "--size",
        "128x96",
        "--step-mm",
        "3",
        "--settle-ms",
        "0",
    ]);
    ok(&["capture", "run", s, "--yes"]);
    eprintln!("captured in {:.1} s", t0.elapsed().as_secs_f64());
    ok(&["calibrate", "all", s]);
    let maps = dir.path().join("maps");
    ok(&["fit", s, "--out", maps.to_str().unwrap()]);
    eprintln!("captured, calibrated and fitted in {:.1} s", t0.elapsed().as_secs_f64());

    // The truth of the same settings (the simulator's maps do not depend on its frames).
    let plan = RigPlan::load(&scan).unwrap();
    let truth_dir = dir.path().join("truth");
    std::fs::create_dir_all(&truth_dir).unwrap();
    let settings = lls::simulate::SimSettings {
        frames: Some(3),
        ..lls::rig::camera::virtual_settings(&plan)
    };
    let sim = lls::simulate::simulate(&lls::simulate::TestCard::default(), &settings, &truth_dir, &|_| {}).unwrap();
    // The test card is flat: its decals show no red, so the laser's displacement (§7.1) masks
    // them; as in `tests/photographs.rs` the fit under test here leaves the laser out.
    let capture = lls::capture::Capture::load(&scan).unwrap();
    let capture = lls::capture::Capture { laser: None, ..capture };
    let fitted = lls::fit::fit_capture(&capture, &lls::fit::FitSettings::default(), &|_, _| {})
        .unwrap()
        .maps;
    let scores = lls::evaluate::score_materials(&sim.truth, &fitted, &sim.material_id, &sim.material_names);
    eprintln!("{}", lls::evaluate::format_scores(&scores));
    let tol = Tolerances {
        valid_fraction: 0.5,
        rho_d_abs: 0.1,
        rho_s_rel: 0.3,
        alpha_rel: 0.3,
    };
    assert_scored_within(&scores, &sim.materials, &tol);
}

/// Ctrl-C (SIGINT) while the simulated GRBL stage moves: the stage is halted — the simulator saw
/// the feed hold `!` while running, then the soft reset Ctrl-X — the folder is a valid partial
/// capture, and `--resume` completes it into the uninterrupted capture.
#[test]
fn ctrl_c_during_a_grbl_move_halts_the_stage_and_resume_completes() {
    let t0 = std::time::Instant::now();
    let dir = tempfile::tempdir().unwrap();
    let whole = dir.path().join("whole");
    let mut args = vec!["capture", "init", whole.to_str().unwrap(), "--stage", "virtual"];
    args.extend(SMALL);
    ok(&args);
    ok(&["capture", "run", whole.to_str().unwrap()]);
    let whole = contents(&whole);

    let scan = dir.path().join("scan");
    let s = scan.to_str().unwrap();
    // 5 mm/min: a 1 mm step takes 0.24 s of the simulator's (50× scaled) time.
    let mut args = vec!["capture", "init", s, "--stage", "grbl-sim", "--feed", "5"];
    args.extend(SMALL);
    ok(&args);
    let journal = dir.path().join("journal.txt");
    let child = Command::new(env!("CARGO_BIN_EXE_lls"))
        .args(["capture", "run", s])
        .env("LLS_GRBL_SIM_JOURNAL", &journal)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Once the third frame is recorded the stage sets off for the fourth: interrupt that move.
    let frames = || {
        Record::load(&scan)
            .ok()
            .and_then(|r| r.passes.first()?.frames.as_ref().map(Vec::len))
    };
    while frames().unwrap_or(0) < 3 {
        assert!(
            t0.elapsed().as_secs() < 120,
            "the capture did not reach its third frame"
        );
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    std::thread::sleep(std::time::Duration::from_millis(60));
    let pid = child.id().to_string();
    assert!(Command::new("kill").args(["-INT", &pid]).status().unwrap().success());
    let out = child.wait_with_output().unwrap();
    let e = String::from_utf8_lossy(&out.stderr).into_owned() + &String::from_utf8_lossy(&out.stdout);
    assert!(
        !out.status.success() && e.contains("stopped by Ctrl-C during a move") && e.contains("--resume"),
        "{e}"
    );
    let seen = std::fs::read_to_string(&journal).unwrap();
    let lines: Vec<&str> = seen.lines().collect();
    assert!(
        lines.len() == 2 && lines[0].starts_with("! Run") && lines[1].starts_with("ctrl-x Hold"),
        "the simulator saw: {seen}"
    );
    // A valid partial capture: what it lists exists, and nothing past the interrupted move.
    let partial = Record::load(&scan).unwrap();
    assert_eq!(frames(), Some(3));
    for f in partial.files() {
        assert!(scan.join(&f).is_file(), "{f}");
    }
    assert!(!scan.join("pass0/frame_0003.png").exists());
    ok(&["capture", "run", s, "--resume", "--stage", "grbl-sim"]);
    let got = contents(&scan);
    assert_eq!(got.len(), whole.len());
    for (a, b) in got.iter().zip(&whole) {
        assert!(a == b, "{} differs from the uninterrupted capture's", a.0);
    }
    eprintln!("Ctrl-C during a move and resume in {:.1} s", t0.elapsed().as_secs_f64());
}

/// `capture init --target manuscript`: the virtual camera photographs the manuscript page, its
/// frames those `lls simulate --target manuscript --photographs-only` renders; a real camera
/// takes no target.
#[test]
fn the_virtual_camera_photographs_the_chosen_target() {
    let dir = tempfile::tempdir().unwrap();
    let scan = dir.path().join("ms");
    let s = scan.to_str().unwrap();
    let mut args = vec!["capture", "init", s, "--stage", "virtual", "--target", "manuscript"];
    args.extend(SMALL);
    ok(&args);
    ok(&["capture", "run", s]);
    let plan = RigPlan::load(&scan).unwrap();
    assert_eq!(plan.virtual_target, "manuscript");
    let sim_dir = dir.path().join("sim");
    std::fs::create_dir_all(&sim_dir).unwrap();
    let settings = lls::simulate::SimSettings {
        frames: Some(plan.frames_per_pass()),
        ..lls::rig::camera::virtual_settings(&plan)
    };
    let ms = lls::simulate::Manuscript::default();
    lls::simulate::simulate(&ms, &settings, &sim_dir, &|_| {}).unwrap();
    for k in 0..plan.frames_per_pass() {
        let f = format!("pass0/frame_{k:04}.png");
        assert!(
            std::fs::read(scan.join(&f)).unwrap() == std::fs::read(sim_dir.join(&f)).unwrap(),
            "{f}"
        );
    }
    let other = dir.path().join("real");
    let e = lls(&[
        "capture",
        "init",
        other.to_str().unwrap(),
        "--camera",
        "gphoto2",
        "--length-mm",
        "10",
        "--strip",
        "0,0,4,4",
        "--target",
        "manuscript",
    ])
    .1;
    assert!(e.contains("--target") && !other.exists(), "{e}");
}
