//! A user's files are sacred (`docs/reliability.md`): no command writes into, deletes or replaces
//! one of its inputs, whatever `--out` is and whether `--force` is given, and `--force` replaces
//! only a folder lls wrote. Regression tests for `lls fit scan --out scan --force` deleting the
//! capture.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

fn lls(cwd: &Path, args: &[&str]) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_lls"))
        .current_dir(cwd)
        .args(args)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    (out.status.code().unwrap_or(-1), text)
}

/// Every file under `dir` with its bytes (the inputs' fingerprint).
fn snapshot(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut all = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            if e.file_type().unwrap().is_dir() {
                stack.push(p);
            } else {
                all.insert(p.clone(), std::fs::read(&p).unwrap());
            }
        }
    }
    all
}

/// A project folder `proj/` with a capture `proj/scan/` and its maps `proj/maps/`, made once.
fn base() -> &'static PathBuf {
    static B: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    &B.get_or_init(|| {
        let d = tempfile::tempdir().unwrap();
        let proj = d.path().join("proj");
        std::fs::create_dir(&proj).unwrap();
        let sim = ["simulate", "--out", "scan", "--size", "24x18", "--step", "3"];
        let (code, text) = lls(&proj, &sim);
        assert_eq!(code, 0, "{text}");
        let (code, text) = lls(&proj, &["fit", "scan", "--out", "maps", "--quiet"]);
        assert_eq!(code, 0, "{text}");
        // A folder of the user's own, beside them.
        std::fs::create_dir(proj.join("keep")).unwrap();
        std::fs::write(proj.join("keep").join("notes.txt"), b"mine").unwrap();
        (d, proj)
    })
    .1
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap().flatten() {
        let t = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &t);
        } else {
            std::fs::copy(e.path(), t).unwrap();
        }
    }
}

/// Runs `args` in a fresh copy of the project; it must fail with exit 1 naming `needle`, and leave
/// every file of the project as it was, with no temporary left beside anything.
fn refused(args: &[&str], needle: &str) {
    let d = tempfile::tempdir().unwrap();
    let proj = d.path().join("proj");
    copy_dir(base(), &proj);
    let before = snapshot(d.path());
    let (code, text) = lls(&proj, args);
    assert_eq!(code, 1, "{args:?}: exit {code}: {text}");
    assert!(text.contains(needle), "{args:?}: message lacks {needle:?}: {text}");
    assert_eq!(
        snapshot(d.path()),
        before,
        "{args:?} changed the project's files: {text}"
    );
}

#[test]
fn fit_never_deletes_the_capture_it_reads() {
    refused(&["fit", "scan", "--out", "scan", "--force"], "would be the input");
    refused(&["fit", "scan/", "--out", "scan/", "--force"], "would be the input");
    refused(
        &["fit", "scan", "--out", "./scan/../scan", "--force"],
        "would be the input",
    );
    refused(&["fit", "scan", "--out", ".", "--force"], "would contain the input");
    refused(
        &["fit", "scan", "--out", "scan/maps", "--force"],
        "would lie inside the input",
    );
}

#[test]
fn fit_inside_a_project_does_not_delete_the_project() {
    let d = tempfile::tempdir().unwrap();
    let top = d.path().join("top");
    copy_dir(base(), &top.join("proj"));
    let before = snapshot(d.path());
    let (code, text) = lls(&top, &["fit", "proj/scan", "--out", "proj", "--force"]);
    assert_eq!(code, 1, "{text}");
    assert!(text.contains("would contain the input"), "{text}");
    assert_eq!(snapshot(d.path()), before);
}

#[test]
fn force_replaces_only_folders_lls_wrote() {
    // A folder of the user's is not replaced by any command.
    refused(&["fit", "scan", "--out", "keep", "--force"], "was not written by lls");
    refused(&["simulate", "--out", "keep", "--force"], "was not written by lls");
    refused(
        &["simulate", "--out", "x", "--truth", "keep", "--force"],
        "was not written by lls",
    );
    refused(&["simulate", "--out", "y", "--truth", "y", "--force"], "overlap");
    refused(&["merge", "maps", "--out", "keep", "--force"], "was not written by lls");
    refused(&["rectify", "maps", "--out", "keep", "--force"], "was not written by lls");
    refused(
        &["export", "maps", "--maps-png", "keep", "--force"],
        "was not written by lls",
    );
    refused(
        &["export", "maps", "--openlime", "keep", "--force"],
        "was not written by lls",
    );
    refused(
        &["bench", "--size", "64x48", "--frames", "8", "--dir", "keep"],
        "was not written by lls",
    );
    // What lls wrote (the capture too) is replaced with --force.
    let d = tempfile::tempdir().unwrap();
    let proj = d.path().join("proj");
    copy_dir(base(), &proj);
    let (code, text) = lls(&proj, &["fit", "scan", "--out", "maps", "--force", "--quiet"]);
    assert_eq!(code, 0, "{text}");
    assert!(proj.join("maps").join(".lls-output").is_file());
    let (code, text) = lls(
        &proj,
        &["simulate", "--out", "scan", "--size", "24x18", "--step", "3", "--force"],
    );
    assert_eq!(code, 0, "{text}");
}

#[test]
fn outputs_never_land_in_or_on_inputs() {
    refused(&["merge", "maps", "--out", "maps", "--force"], "would be the input");
    refused(&["merge", "maps", "--out", "maps/merged"], "would lie inside the input");
    refused(&["rectify", "maps", "--out", "maps", "--force"], "would be the input");
    refused(&["rectify", "maps", "--out", "maps/obj"], "would lie inside the input");
    refused(&["rectify", "maps", "--out", "scan", "--force"], "would be the input");
    refused(
        &["render", "maps", "--point-light", "0,200,0", "--out", "maps/x.png"],
        "would lie inside the input",
    );
    refused(
        &["render", "maps", "--point-light", "0,200,0", "--out", "maps", "--force"],
        "would be the input",
    );
    refused(
        &["export", "maps", "--gltf", "maps/x.glb"],
        "would lie inside the input",
    );
    refused(
        &["export", "maps", "--maps-png", "maps", "--force"],
        "would be the input",
    );
    refused(&["export", "maps", "--maps-png", "p", "--openlime", "p/o"], "overlap");
    refused(
        &[
            "trace",
            "scan",
            "--maps",
            "maps",
            "--pixel",
            "5,5",
            "--out",
            "scan/t.svg",
        ],
        "would lie inside the input",
    );
    refused(
        &["table", "scan", "--out", "scan/frames.png"],
        "would lie inside the input",
    );
    refused(&["table", "scan", "--out", "scan", "--force"], "would be the input");
}

/// SIGINT, SIGTERM and SIGHUP in the middle of a fit: the process stops, and neither the maps
/// nor a temporary folder is left.
#[test]
fn signals_leave_nothing_behind() {
    if Command::new("kill").arg("-l").output().is_err() {
        eprintln!("skipped: no `kill` command to send signals with");
        return;
    }
    let d = tempfile::tempdir().unwrap();
    let scan = d.path().join("scan");
    let sim = ["simulate", "--out", "scan", "--size", "64x48"];
    let (code, text) = lls(d.path(), &sim);
    assert_eq!(code, 0, "{text}");
    for signal in ["INT", "TERM", "HUP"] {
        let mut child = Command::new(env!("CARGO_BIN_EXE_lls"))
            .current_dir(d.path())
            .args(["fit", "scan", "--out", "maps", "--quiet"])
            .spawn()
            .unwrap();
        let started = std::time::Instant::now();
        let temp = d.path().join(format!(".maps.{}.tmp", child.id()));
        while !temp.exists() && started.elapsed().as_secs() < 60 {
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        assert!(temp.exists(), "SIG{signal}: the fit never started its output");
        let kill = Command::new("kill")
            .arg(format!("-{signal}"))
            .arg(child.id().to_string())
            .status()
            .unwrap();
        assert!(kill.success());
        let status = child.wait().unwrap();
        let left: Vec<String> = std::fs::read_dir(d.path())
            .unwrap()
            .flatten()
            .map(|e| e.file_name().to_string_lossy().to_string())
            .filter(|n| n != "scan" && n != "scan-truth")
            .collect();
        assert!(!status.success(), "SIG{signal}: the fit finished before the signal");
        assert!(left.is_empty(), "SIG{signal} left {left:?}");
        assert!(scan.join("capture.toml").is_file());
    }
}
