//! `lls capture` with `--camera folder:DIR` (issue 23): another program's tethering saves each
//! photograph into DIR; lls takes each new file, in order, into the capture under its step's name.

use lls::rig::record::Record;
use std::process::{Command, Stdio};
use std::time::Duration;

#[test]
fn folder_camera_takes_each_new_file() {
    let dir = tempfile::tempdir().unwrap();
    let tether = dir.path().join("tether");
    std::fs::create_dir_all(&tether).unwrap();
    std::fs::write(tether.join("old.jpg"), b"an older photograph, not this capture's").unwrap();
    let scan = dir.path().join("scan");
    let s = scan.to_str().unwrap();
    let camera = format!("folder:{}", tether.display());
    let init = Command::new(env!("CARGO_BIN_EXE_lls"))
        .args([
            "capture", "init", s, "--camera", &camera, "--stage", "virtual", "--strip", "2,3,1,20",
        ])
        .args(["--length-mm", "2", "--bracket", "none", "--settle-ms", "0"])
        .output()
        .unwrap();
    assert!(init.status.success(), "{}", String::from_utf8_lossy(&init.stderr));
    let mut run = Command::new(env!("CARGO_BIN_EXE_lls"))
        .args(["capture", "run", s])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    // The tethering software: one photograph at a time, written under a hidden name, then renamed.
    std::thread::sleep(Duration::from_millis(800));
    for k in 0..4 {
        let tmp = tether.join(format!(".IMG_{k:04}.JPG.part"));
        std::fs::write(&tmp, format!("photograph {k}")).unwrap();
        std::fs::rename(&tmp, tether.join(format!("IMG_{k:04}.JPG"))).unwrap();
        std::thread::sleep(Duration::from_millis(500));
    }
    assert!(run.wait().unwrap().success());
    let r = Record::load(&scan).unwrap();
    assert_eq!(r.photographs.checkerboard, ["calibration/checkerboard.jpg"]);
    let frames = r.passes[0].frames.clone().unwrap();
    assert_eq!(
        frames,
        ["pass0/frame_0000.jpg", "pass0/frame_0001.jpg", "pass0/frame_0002.jpg"]
    );
    for (k, f) in r.photographs.checkerboard.iter().chain(&frames).enumerate() {
        assert_eq!(
            std::fs::read_to_string(scan.join(f)).unwrap(),
            format!("photograph {k}")
        );
    }
}
