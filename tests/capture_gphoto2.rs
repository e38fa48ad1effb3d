//! `lls capture` with `--camera gphoto2` against a fake `gphoto2` first on PATH (issue 23): it
//! prints what the real tool prints (`New file is in location …`, `Saving file as …`, the
//! `--get-config` blocks) and writes JPEGs rendered by the virtual apparatus; a busy camera
//! (`*** Error (-110: 'I/O in progress') ***`) and a changed exposure are injected.

use lls::rig::log::read_log;
use lls::rig::record::Record;
use std::path::Path;
use std::process::{Command, Stdio};

const FAKE: &str = r#"#!/bin/sh
# A fake gphoto2: serves $FAKE_DIR/shots/STEM.jpg for --filename STEM.%C.
set -e
case "$1" in
--capture-image-and-download)
    n=$(cat "$FAKE_DIR/count" 2>/dev/null || echo 0); n=$((n + 1)); echo $n > "$FAKE_DIR/count"
    if [ -f "$FAKE_DIR/busy_at" ] && [ "$(cat "$FAKE_DIR/busy_at")" = "$n" ]; then
        echo "*** Error (-110: 'I/O in progress') ***" >&2; exit 1
    fi
    stem="${4%.%C}"
    cp "$FAKE_DIR/shots/$stem.jpg" "$stem.jpg"
    printf 'New file is in location /capt%04d.jpg on the camera\n' $n
    printf 'Saving file as %s.jpg\n' "$stem"
    printf 'Deleting file /capt%04d.jpg on the camera\n' $n ;;
--get-config)
    case "$2" in
    shutterspeed) v=$(cat "$FAKE_DIR/shutter"); label="Shutter Speed"
        n=$(cat "$FAKE_DIR/count" 2>/dev/null || echo 0)
        if [ -f "$FAKE_DIR/change_from" ] && [ "$n" -ge "$(cat "$FAKE_DIR/change_from")" ]; then v=1/60; fi ;;
    aperture) v=16; label="Aperture" ;;
    iso) v=100; label="ISO Speed" ;;
    *) echo "*** Error: $2 not found in configuration tree. ***" >&2; exit 1 ;;
    esac
    printf 'Label: %s\nReadonly: 0\nType: RADIO\nCurrent: %s\nChoice: 0 %s\nEND\n' "$label" "$v" "$v" ;;
--set-config)
    echo "${2#shutterspeed=}" > "$FAKE_DIR/shutter"; echo "$2" >> "$FAKE_DIR/set.log" ;;
esac
"#;

fn lls(args: &[&str], path: &str, fake: &Path) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_lls"))
        .args(args)
        .env("PATH", path)
        .env("FAKE_DIR", fake)
        .stdin(Stdio::null())
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout).into_owned() + &String::from_utf8_lossy(&out.stderr);
    (out.status.success(), text)
}

const PLAN: &[&str] = &[
    "--stage",
    "virtual",
    "--length-mm",
    "8",
    "--bracket",
    "1/8,1/2",
    "--settle-ms",
    "0",
];

#[test]
fn gphoto2_capture_retries_a_busy_camera_and_stops_on_a_changed_exposure() {
    let dir = tempfile::tempdir().unwrap();
    let fake = dir.path().join("fake");
    let bin = dir.path().join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    std::fs::create_dir_all(fake.join("shots")).unwrap();
    let script = bin.join("gphoto2");
    std::fs::write(&script, FAKE).unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&script, std::fs::Permissions::from_mode(0o755)).unwrap();
    std::fs::write(fake.join("shutter"), "1/8\n").unwrap();
    let path = format!("{}:{}", bin.display(), std::env::var("PATH").unwrap_or_default());

    // The shots: a virtual capture of the same plan, each photograph as the camera's JPEG.
    let virt = dir.path().join("virtual");
    let v = virt.to_str().unwrap();
    let mut args = vec!["capture", "init", v, "--camera", "virtual", "--size", "32x24"];
    args.extend(PLAN);
    assert!(lls(&args, &path, &fake).0);
    assert!(lls(&["capture", "run", v], &path, &fake).0);
    let record = Record::load(&virt).unwrap();
    let mut stems = record.photographs.checkerboard.clone();
    stems.extend(record.photographs.bracket.clone().unwrap());
    stems.extend(record.passes[0].frames.clone().unwrap());
    for f in &stems {
        let jpg = fake.join("shots").join(f.replace(".png", ".jpg"));
        std::fs::create_dir_all(jpg.parent().unwrap()).unwrap();
        image::open(virt.join(f)).unwrap().to_rgb8().save(&jpg).unwrap();
    }

    let scan = dir.path().join("scan");
    let s = scan.to_str().unwrap();
    let strip = "2,3,1,20";
    let mut args = vec!["capture", "init", s, "--camera", "gphoto2", "--strip", strip];
    args.extend(PLAN);
    let (ok, out) = lls(&args, &path, &fake);
    assert!(ok, "{out}");
    // Shot 2 (the bracket's first) meets a busy camera and is retried as shot 3; from shot 7
    // (the pass's third frame) the exposure reads 1/60 s, as if the camera were on automatic.
    std::fs::write(fake.join("busy_at"), "2").unwrap();
    std::fs::write(fake.join("change_from"), "7").unwrap();
    let (ok, e) = lls(&["capture", "run", s], &path, &fake);
    assert!(!ok, "{e}");
    assert!(e.contains("camera busy") && e.contains("retrying"), "{e}");
    assert!(
        e.contains("exposure changed from `1/8 s f/16 ISO 100` to `1/60 s f/16 ISO 100`"),
        "{e}"
    );
    let partial = Record::load(&scan).unwrap();
    assert_eq!(
        partial.count(),
        5,
        "board, bracket and two frames; not the frame at another exposure"
    );
    std::fs::remove_file(fake.join("change_from")).unwrap();
    let (ok, out) = lls(&["capture", "run", s, "--resume"], &path, &fake);
    assert!(ok, "{out}");

    let done = Record::load(&scan).unwrap();
    assert_eq!(done.count(), stems.len());
    let frames = done.passes[0].frames.clone().unwrap();
    assert_eq!(frames[0], "pass0/frame_0000.jpg");
    for f in &frames {
        let want = std::fs::read(fake.join("shots").join(f)).unwrap();
        assert_eq!(std::fs::read(scan.join(f)).unwrap(), want, "{f}");
    }
    // The bracket set the shutter per shot and restored it for the passes.
    let set = std::fs::read_to_string(fake.join("set.log")).unwrap();
    assert_eq!(
        set.lines().collect::<Vec<_>>(),
        ["shutterspeed=1/8", "shutterspeed=1/2", "shutterspeed=1/8"]
    );
    let log = read_log(&scan).unwrap();
    let frames_logged: Vec<&str> = log
        .iter()
        .filter(|l| l.step == "frame")
        .map(|l| l.exposure.as_str())
        .collect();
    assert_eq!(frames_logged.len(), 10, "nine frames and the one retaken");
    assert_eq!(frames_logged[2], "1/60 s f/16 ISO 100");
}

/// `--pass-exposures 1/30,1/240` with gphoto2: at every frame position the shutter is set for
/// each exposure in turn (as the calibration bracket sets it), each exposure's reported value
/// is locked separately, and the pass is recorded as a bracketed pass of the camera's JPEGs.
#[test]
fn gphoto2_brackets_each_frame_position_setting_the_shutter_per_shot() {
    let dir = tempfile::tempdir().unwrap();
    let fake = dir.path().join("fake");
    let bin = dir.path().join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    std::fs::create_dir_all(fake.join("shots")).unwrap();
    let script = bin.join("gphoto2");
    std::fs::write(&script, FAKE).unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&script, std::fs::Permissions::from_mode(0o755)).unwrap();
    std::fs::write(fake.join("shutter"), "1/8\n").unwrap();
    let path = format!("{}:{}", bin.display(), std::env::var("PATH").unwrap_or_default());
    let mut plan = PLAN.to_vec();
    plan.extend(["--pass-exposures", "1/30,1/240"]);

    let virt = dir.path().join("virtual");
    let v = virt.to_str().unwrap();
    let mut args = vec!["capture", "init", v, "--camera", "virtual", "--size", "32x24"];
    args.extend(&plan);
    assert!(lls(&args, &path, &fake).0);
    assert!(lls(&["capture", "run", v], &path, &fake).0);
    for f in Record::load(&virt).unwrap().files() {
        let jpg = fake.join("shots").join(f.replace(".png", ".jpg"));
        std::fs::create_dir_all(jpg.parent().unwrap()).unwrap();
        image::open(virt.join(&f)).unwrap().to_rgb8().save(&jpg).unwrap();
    }

    let scan = dir.path().join("scan");
    let s = scan.to_str().unwrap();
    let mut args = vec!["capture", "init", s, "--camera", "gphoto2", "--strip", "2,3,1,20"];
    args.extend(&plan);
    assert!(lls(&args, &path, &fake).0);
    let (ok, out) = lls(&["capture", "run", s], &path, &fake);
    assert!(ok, "{out}");
    let done = Record::load(&scan).unwrap();
    let lists = done.passes[0].bracket_frames.clone().unwrap();
    assert_eq!(lists.len(), 2);
    assert_eq!(
        (lists[0][4].as_str(), lists[1][4].as_str()),
        ("pass0/frame_0004_e0.jpg", "pass0/frame_0004_e1.jpg")
    );
    assert_eq!(done.passes[0].exposure_times, Some(vec![1.0, 0.125]));
    let set = std::fs::read_to_string(fake.join("set.log")).unwrap();
    let mut want = vec!["shutterspeed=1/8", "shutterspeed=1/2"];
    want.extend(std::iter::repeat_n(["shutterspeed=1/30", "shutterspeed=1/240"], lists[0].len()).flatten());
    assert_eq!(set.lines().collect::<Vec<_>>(), want);
    let logged: Vec<String> = (read_log(&scan).unwrap().into_iter())
        .filter(|l| l.step == "frame")
        .map(|l| l.exposure)
        .collect();
    assert_eq!(logged.len(), 2 * lists[0].len());
    assert_eq!(
        (logged[2].as_str(), logged[3].as_str()),
        ("1/30 s f/16 ISO 100", "1/240 s f/16 ISO 100")
    );
}
