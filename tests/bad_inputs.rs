//! The bad-input corpus (issue 19, `docs/reliability.md`): the real `lls` binary on small
//! simulated captures broken one way each — capture.toml, frames of every format (truncated at
//! several lengths, wrong size, depth or channels, NaN and inf, huge headers, directories,
//! FIFOs, links), maps folders, tiles and the commands' flags. Every case must:
//! - exit with code 1 (not 101, a panic, nor 134, an abort; nor hang),
//! - name the file, field or flag at fault in its message,
//! - leave its folder byte for byte as it was (inputs unchanged, nothing written, no temporary
//!   file or folder left).
//!
//! Then `random_mutations`: seeded random byte mutations of a manifest and of frame headers,
//! each fitted; the only outcomes allowed are exit 0 and exit 1.
//!
//! Cases marked `// CLI (lead)` are fixed in the command line (`src/main.rs`, `src/atomic.rs`);
//! they are run and reported, and enforced once `LEAD_CASES_ENFORCED` is true.

use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Mutex, OnceLock};
use std::time::{Duration, Instant};

/// True once the command line's fixes (cases marked `// CLI (lead)`) are merged.
const LEAD_CASES_ENFORCED: bool = false;

const LLS: &str = env!("CARGO_BIN_EXE_lls");

// ---------------------------------------------------------------- running the binary

struct Outcome {
    code: Option<i32>,
    text: String,
    timed_out: bool,
}

/// Runs `lls args` with a time limit (a run past it is killed and counts as a hang).
fn run_lls(args: &[String], limit: Duration) -> Outcome {
    let mut child = Command::new(LLS)
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("cannot start lls");
    let mut out = child.stdout.take().unwrap();
    let mut err = child.stderr.take().unwrap();
    let t_out = std::thread::spawn(move || {
        let mut s = Vec::new();
        let _ = out.read_to_end(&mut s);
        s
    });
    let t_err = std::thread::spawn(move || {
        let mut s = Vec::new();
        let _ = err.read_to_end(&mut s);
        s
    });
    let t = Instant::now();
    let (code, timed_out) = loop {
        if let Some(st) = child.try_wait().unwrap() {
            break (st.code(), false);
        }
        if t.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            break (None, true);
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    let text =
        String::from_utf8_lossy(&t_out.join().unwrap()).to_string() + &String::from_utf8_lossy(&t_err.join().unwrap());
    Outcome { code, text, timed_out }
}

fn lls_ok(args: &[&str]) {
    let args: Vec<String> = args.iter().map(|s| s.to_string()).collect();
    let o = run_lls(&args, Duration::from_secs(300));
    assert_eq!(o.code, Some(0), "lls {args:?}: {}", o.text);
}

// ---------------------------------------------------------------- the base inputs

/// The inputs every case copies: captures in each frame format, a fit's maps and two tiles.
struct Bases {
    _dir: tempfile::TempDir,
    root: PathBuf,
}

const FORMATS: [&str; 5] = ["png16", "png8", "tiff16", "jpeg", "exr"];

fn bases() -> &'static Bases {
    static B: OnceLock<Bases> = OnceLock::new();
    B.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path().to_path_buf();
        std::thread::scope(|s| {
            for f in FORMATS {
                let root = &root;
                s.spawn(move || {
                    let scan = root.join(f);
                    lls_ok(&[
                        "simulate",
                        "--out",
                        scan.to_str().unwrap(),
                        "--truth",
                        root.join(format!("{f}-truth")).to_str().unwrap(),
                        "--size",
                        "20x15",
                        "--step",
                        "3",
                        "--format",
                        f,
                        "--response",
                        if f == "exr" { "linear" } else { "srgb" },
                    ]);
                });
            }
        });
        let scan = root.join("png16");
        let s = scan.to_str().unwrap();
        lls_ok(&["fit", s, "--out", root.join("maps").to_str().unwrap(), "--quiet"]);
        let t = root.join("tiles");
        lls_ok(&[
            "fit",
            s,
            "--out",
            t.join("top").to_str().unwrap(),
            "--tile",
            "0,0,20,7",
            "--quiet",
        ]);
        lls_ok(&[
            "fit",
            s,
            "--out",
            t.join("bottom").to_str().unwrap(),
            "--tile",
            "0,7,20,8",
            "--quiet",
        ]);
        Bases { _dir: dir, root }
    })
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let t = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &t);
        } else {
            std::fs::copy(e.path(), t).unwrap();
        }
    }
}

// ---------------------------------------------------------------- snapshots

#[derive(Debug, PartialEq, Eq)]
enum Entry {
    File(u64, u64),
    Dir,
    Link(PathBuf),
    Other,
}

fn hash(bytes: &[u8]) -> u64 {
    // FNV-1a: enough to see a changed byte.
    bytes.iter().fold(0xcbf29ce484222325u64, |h, &b| {
        (h ^ b as u64).wrapping_mul(0x100000001b3)
    })
}

/// Every entry under `dir`: files by length and hash (never opening anything but regular
/// files), links by target.
fn snapshot(dir: &Path) -> BTreeMap<PathBuf, Entry> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            let m = std::fs::symlink_metadata(&p).unwrap();
            let rel = p.strip_prefix(dir).unwrap().to_path_buf();
            let entry = if m.file_type().is_symlink() {
                Entry::Link(std::fs::read_link(&p).unwrap())
            } else if m.is_dir() {
                stack.push(p.clone());
                Entry::Dir
            } else if m.is_file() {
                Entry::File(m.len(), hash(&std::fs::read(&p).unwrap()))
            } else {
                Entry::Other
            };
            out.insert(rel, entry);
        }
    }
    out
}

fn diff(before: &BTreeMap<PathBuf, Entry>, after: &BTreeMap<PathBuf, Entry>) -> Vec<String> {
    let mut d = Vec::new();
    for (k, v) in after {
        match before.get(k) {
            None => d.push(format!("written: {}", k.display())),
            Some(b) if b != v => d.push(format!("changed: {}", k.display())),
            _ => {}
        }
    }
    for k in before.keys().filter(|k| !after.contains_key(*k)) {
        d.push(format!("removed: {}", k.display()));
    }
    d
}

// ---------------------------------------------------------------- cases

type Prepare = Box<dyn Fn(&Path) + Send + Sync>;

struct Case {
    name: String,
    /// Fixed in the command line by the lead (`// CLI (lead)`).
    lead: bool,
    /// Base capture copied to `scan/` (a format of [`FORMATS`]).
    base: &'static str,
    /// Arguments; `{scan}`, `{out}`, `{maps}`, `{tiles}`, `{dir}` stand for the case's paths.
    args: Vec<String>,
    prepare: Prepare,
    needles: Vec<String>,
}

fn case(
    name: &str,
    base: &'static str,
    args: &str,
    needles: &[&str],
    prepare: impl Fn(&Path) + Send + Sync + 'static,
) -> Case {
    Case {
        name: name.to_string(),
        lead: false,
        base,
        args: args.split(' ').map(str::to_string).collect(),
        prepare: Box::new(prepare),
        needles: needles.iter().map(|s| s.to_string()).collect(),
    }
}

fn lead(mut c: Case) -> Case {
    c.lead = true;
    c
}

const FIT: &str = "fit {scan} --out {out} --quiet --grid 1x1";

fn manifest(dir: &Path) -> PathBuf {
    dir.join("scan/capture.toml")
}

/// Replaces the first line of the manifest that starts with `key =` by `key = value` (or
/// removes it when `value` is None).
fn set(dir: &Path, key: &str, value: Option<&str>) {
    let p = manifest(dir);
    let s = std::fs::read_to_string(&p).unwrap();
    let mut done = false;
    let lines: Vec<String> = s
        .lines()
        .filter_map(|l| {
            if !done && l.trim_start().starts_with(&format!("{key} =")) {
                done = true;
                value.map(|v| format!("{key} = {v}"))
            } else {
                Some(l.to_string())
            }
        })
        .collect();
    assert!(done, "the manifest has no `{key}`:\n{s}");
    std::fs::write(&p, lines.join("\n") + "\n").unwrap();
}

fn append(dir: &Path, text: &str) {
    let p = manifest(dir);
    let s = std::fs::read_to_string(&p).unwrap();
    std::fs::write(&p, format!("{s}\n{text}\n")).unwrap();
}

fn replace(dir: &Path, from: &str, to: &str) {
    let p = manifest(dir);
    let s = std::fs::read_to_string(&p).unwrap();
    assert!(s.contains(from), "the manifest lacks {from:?}");
    std::fs::write(&p, s.replacen(from, to, 1)).unwrap();
}

/// The `[[pass]]` table of the manifest, as text.
fn pass_table(dir: &Path) -> String {
    let s = std::fs::read_to_string(manifest(dir)).unwrap();
    let a = s.find("[[pass]]").unwrap();
    let b = s[a + 8..].find("\n[").map_or(s.len(), |k| a + 8 + k);
    s[a..b].to_string()
}

fn frame(dir: &Path, base: &str, f: usize) -> PathBuf {
    let ext = match base {
        "png16" | "png8" => "png",
        "tiff16" => "tif",
        "jpeg" => "jpg",
        _ => "exr",
    };
    dir.join(format!("scan/pass0/frame_{f:04}.{ext}"))
}

fn frame_count(dir: &Path) -> usize {
    let s = std::fs::read_to_string(manifest(dir)).unwrap();
    let l = s.lines().find(|l| l.starts_with("frame_count")).unwrap();
    l.split('=').nth(1).unwrap().trim().parse().unwrap()
}

fn truncate(p: &Path, keep: impl Fn(usize) -> usize) {
    let b = std::fs::read(p).unwrap();
    let n = keep(b.len()).min(b.len());
    std::fs::write(p, &b[..n]).unwrap();
}

fn mkfifo(p: &Path) {
    let _ = std::fs::remove_file(p);
    let ok = Command::new("mkfifo").arg(p).status().is_ok_and(|s| s.success());
    assert!(ok, "mkfifo {}", p.display());
}

fn symlink(target: &Path, link: &Path) {
    let _ = std::fs::remove_file(link);
    std::os::unix::fs::symlink(target, link).unwrap();
}

/// Frame indices worth breaking: the first and last (outside every analysis window, never
/// decoded by the fit) and one in the middle (decoded).
fn spots(dir: &Path) -> [(&'static str, usize); 3] {
    let n = frame_count(dir);
    [("first", 0), ("middle", n / 2), ("last", n - 1)]
}

fn spot(dir: &Path, which: &str) -> usize {
    spots(dir).iter().find(|(w, _)| *w == which).unwrap().1
}

fn write_png_rgb16(p: &Path, w: u32, h: u32) {
    image::ImageBuffer::<image::Rgb<u16>, Vec<u16>>::new(w, h)
        .save_with_format(p, image::ImageFormat::Png)
        .unwrap();
}

fn write_exr_rgb(p: &Path, w: usize, h: usize, v: f32) {
    let buf: image::ImageBuffer<image::Rgb<f32>, Vec<f32>> =
        image::ImageBuffer::from_raw(w as u32, h as u32, vec![v; w * h * 3]).unwrap();
    buf.save_with_format(p, image::ImageFormat::OpenExr).unwrap();
}

fn manifest_cases(c: &mut Vec<Case>) {
    // (name, key, value or None to remove, needles)
    let edits: &[(&str, &str, Option<&str>, &[&str])] = &[
        (
            "format-wrong",
            "format",
            Some("\"lls-maps\""),
            &["capture.toml", "format"],
        ),
        ("version-2", "version", Some("2"), &["capture.toml", "version"]),
        ("version-string", "version", Some("\"1\""), &["capture.toml", "version"]),
        ("width-0", "width", Some("0"), &["capture.toml", "camera.width"]),
        ("width-negative", "width", Some("-16"), &["capture.toml", "width"]),
        (
            "width-huge",
            "width",
            Some("100000"),
            &["capture.toml", "camera.width", "65536"],
        ),
        (
            "height-huge",
            "height",
            Some("70000"),
            &["capture.toml", "camera.height", "65536"],
        ),
        ("width-fraction", "width", Some("16.5"), &["capture.toml", "width"]),
        ("width-missing", "width", None, &["capture.toml", "width"]),
        ("focal-0", "focal_px", Some("0.0"), &["capture.toml", "camera.focal_px"]),
        (
            "focal-nan",
            "focal_px",
            Some("nan"),
            &["capture.toml", "camera.focal_px"],
        ),
        (
            "focal-inf",
            "focal_px",
            Some("inf"),
            &["capture.toml", "camera.focal_px"],
        ),
        (
            "focal-negative",
            "focal_px",
            Some("-400.0"),
            &["capture.toml", "camera.focal_px"],
        ),
        (
            "principal-nan",
            "principal_point_px",
            Some("[nan, 18.0]"),
            &["capture.toml", "camera.principal_point_px"],
        ),
        (
            "principal-far",
            "principal_point_px",
            Some("[1e9, 6.0]"),
            &["capture.toml", "camera.principal_point_px"],
        ),
        (
            "principal-one",
            "principal_point_px",
            Some("[8.0]"),
            &["capture.toml", "principal_point_px"],
        ),
        (
            "principal-three",
            "principal_point_px",
            Some("[8.0, 6.0, 1.0]"),
            &["capture.toml", "principal_point_px"],
        ),
        (
            "position-nan",
            "position_mm",
            Some("[0.0, nan, 400.0]"),
            &["capture.toml", "camera.position_mm"],
        ),
        (
            "position-below",
            "position_mm",
            Some("[0.0, -300.0, 400.0]"),
            &["capture.toml", "camera.position_mm"],
        ),
        (
            "position-two",
            "position_mm",
            Some("[0.0, 300.0]"),
            &["capture.toml", "position_mm"],
        ),
        (
            "rotation-not",
            "world_from_camera",
            Some("[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 2.0]]"),
            &["capture.toml", "camera.world_from_camera"],
        ),
        (
            "rotation-nan",
            "world_from_camera",
            Some("[[nan, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]"),
            &["capture.toml", "camera.world_from_camera"],
        ),
        (
            "rotation-two-rows",
            "world_from_camera",
            Some("[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]"),
            &["capture.toml", "world_from_camera"],
        ),
        (
            "rotation-missing",
            "world_from_camera",
            None,
            &["capture.toml", "camera"],
        ),
        (
            "response-kind",
            "kind",
            Some("\"gamma\""),
            &["capture.toml", "camera.response.kind"],
        ),
        (
            "response-table-no-file",
            "kind",
            Some("\"table\""),
            &["capture.toml", "camera.response.file"],
        ),
        (
            "tube-diameter-0",
            "tube_diameter_mm",
            Some("0.0"),
            &["capture.toml", "light.tube_diameter_mm"],
        ),
        (
            "tube-diameter-nan",
            "tube_diameter_mm",
            Some("nan"),
            &["capture.toml", "light.tube_diameter_mm"],
        ),
        (
            "tube-length-huge",
            "tube_length_mm",
            Some("1e9"),
            &["capture.toml", "light.tube_length_mm"],
        ),
        (
            "height-metres",
            "height_mm",
            Some("0.06"),
            &["capture.toml", "light.height_mm"],
        ),
        (
            "height-inf",
            "height_mm",
            Some("inf"),
            &["capture.toml", "light.height_mm"],
        ),
        (
            "laser-offset-negative",
            "laser_offset_mm",
            Some("-1.0"),
            &["capture.toml", "light.laser_offset_mm"],
        ),
        (
            "laser-offset-nan",
            "laser_offset_mm",
            Some("nan"),
            &["capture.toml", "light.laser_offset_mm"],
        ),
        (
            "laser-offset-missing",
            "laser_offset_mm",
            None,
            &["capture.toml", "laser_offset_mm"],
        ),
        (
            "beta-90",
            "beta_deg",
            Some("90.0"),
            &["capture.toml", "pass[0].beta_deg"],
        ),
        (
            "beta-nan",
            "beta_deg",
            Some("nan"),
            &["capture.toml", "pass[0].beta_deg"],
        ),
        ("beta-string", "beta_deg", Some("\"0\""), &["capture.toml", "beta_deg"]),
        (
            "frame-count-0",
            "frame_count",
            Some("0"),
            &["capture.toml", "pass[0].frame_count"],
        ),
        (
            "frame-count-2",
            "frame_count",
            Some("2"),
            &["capture.toml", "pass[0].frame_count"],
        ),
        (
            "frame-count-huge",
            "frame_count",
            Some("100000000"),
            &["capture.toml", "pass[0].frame_count", "100000"],
        ),
        (
            "frame-count-negative",
            "frame_count",
            Some("-5"),
            &["capture.toml", "frame_count"],
        ),
        (
            "frame-count-missing",
            "frame_count",
            None,
            &["capture.toml", "pass[0].frame_count"],
        ),
        (
            "frame-count-10",
            "frame_count",
            Some("10"),
            &["capture.toml", "pass[0]", "does not cover"],
        ),
        (
            "pattern-no-index",
            "frame_pattern",
            Some("\"pass0/frame.png\""),
            &["capture.toml", "pass[0].frame_pattern"],
        ),
        (
            "pattern-bad-spec",
            "frame_pattern",
            Some("\"pass0/frame_{index:x}.png\""),
            &["capture.toml", "pass[0].frame_pattern"],
        ),
        (
            "pattern-absolute",
            "frame_pattern",
            Some("\"/etc/passwd{index}\""),
            &["capture.toml", "pass[0].frame_pattern", "absolute"],
        ),
        (
            "pattern-climbs-out",
            "frame_pattern",
            Some("\"../../../etc/{index}.png\""),
            &["capture.toml", "pass[0].frame_pattern", "climbs out"],
        ),
        (
            "pattern-long-name",
            "frame_pattern",
            Some(&*Box::leak(
                format!("\"pass0/{}_{{index}}.png\"", "x".repeat(5000)).into_boxed_str(),
            )),
            &["capture.toml", "pass[0].frame_pattern", "bytes"],
        ),
        (
            "pattern-empty",
            "frame_pattern",
            Some("\"\""),
            &["capture.toml", "pass[0].frame_pattern"],
        ),
        (
            "pattern-missing",
            "frame_pattern",
            None,
            &["capture.toml", "pass[0].frames"],
        ),
        (
            "first-index-huge",
            "frame_count",
            Some("5\nfirst_index = 18446744073709551615"),
            &["capture.toml", "first_index"],
        ),
        (
            "step-zero",
            "light_step_mm",
            Some("[0.0, 0.0]"),
            &["capture.toml", "pass[0].light_step_mm"],
        ),
        (
            "step-tiny",
            "light_step_mm",
            Some("[0.0, 0.001]"),
            &["capture.toml", "pass[0]", "does not cover"],
        ),
        (
            "step-negative",
            "light_step_mm",
            Some("[0.0, -3.0]"),
            &["capture.toml", "pass[0]", "does not cover"],
        ),
        (
            "step-three",
            "light_step_mm",
            Some("[0.0, 1.0, 2.0]"),
            &["capture.toml", "light_step_mm", "expected an array of 2"],
        ),
        (
            "step-one",
            "light_step_mm",
            Some("[1.0]"),
            &["capture.toml", "light_step_mm"],
        ),
        (
            "step-nan",
            "light_step_mm",
            Some("[0.0, nan]"),
            &["capture.toml", "pass[0].light_step_mm", "finite"],
        ),
        (
            "step-inf",
            "light_step_mm",
            Some("[inf, 1.0]"),
            &["capture.toml", "pass[0].light_step_mm"],
        ),
        (
            "step-huge",
            "light_step_mm",
            Some("[0.0, 500.0]"),
            &["capture.toml", "pass[0].light_step_mm"],
        ),
        (
            "step-missing",
            "light_step_mm",
            None,
            &["capture.toml", "pass[0].light_positions_mm"],
        ),
        (
            "start-nan",
            "light_start_mm",
            Some("[nan, -100.0]"),
            &["capture.toml", "pass[0].light_start_mm", "finite"],
        ),
        (
            "start-three",
            "light_start_mm",
            Some("[0.0, -100.0, 5.0]"),
            &["capture.toml", "light_start_mm", "expected an array of 2"],
        ),
        (
            "start-huge",
            "light_start_mm",
            Some("[0.0, 1e300]"),
            &["capture.toml", "pass[0].light_start_mm"],
        ),
        (
            "region-outside",
            "region_px",
            Some("[15, 0, 10, 4]"),
            &["capture.toml", "calibration.diffuse_strip.region_px", "outside"],
        ),
        (
            "region-overflow",
            "region_px",
            Some("[4294967295, 0, 2, 2]"),
            &["capture.toml", "calibration.diffuse_strip.region_px"],
        ),
        (
            "region-empty",
            "region_px",
            Some("[0, 0, 0, 4]"),
            &["capture.toml", "calibration.diffuse_strip.region_px"],
        ),
        (
            "region-five",
            "region_px",
            Some("[0, 0, 2, 4, 5]"),
            &["capture.toml", "region_px"],
        ),
        (
            "region-negative",
            "region_px",
            Some("[-1, 0, 2, 4]"),
            &["capture.toml", "region_px"],
        ),
        (
            "rho-0",
            "rho",
            Some("[0.0, 0.8, 0.8]"),
            &["capture.toml", "calibration.diffuse_strip.rho"],
        ),
        (
            "rho-big",
            "rho",
            Some("[0.8, 1.5, 0.8]"),
            &["capture.toml", "calibration.diffuse_strip.rho"],
        ),
        (
            "rho-nan",
            "rho",
            Some("[0.8, 0.8, nan]"),
            &["capture.toml", "calibration.diffuse_strip.rho"],
        ),
        ("rho-two", "rho", Some("[0.8, 0.8]"), &["capture.toml", "rho"]),
    ];
    for &(name, key, value, needles) in edits {
        let (key, value) = (key.to_string(), value.map(str::to_string));
        c.push(case(&format!("manifest/{name}"), "png16", FIT, needles, move |d| {
            set(d, &key, value.as_deref())
        }));
    }
    let whole: &[(&str, &str, &[&str])] = &[
        ("empty", "", &["capture.toml"]),
        (
            "garbage",
            "\u{0}\u{1}\u{2}not toml at all [[[",
            &["capture.toml", "parse"],
        ),
        (
            "truncated",
            "format = \"lls-capture\"\nversion = [",
            &["capture.toml", "parse"],
        ),
        (
            "only-format",
            "format = \"lls-capture\"\nversion = 1\n",
            &["capture.toml"],
        ),
    ];
    for &(name, text, needles) in whole {
        c.push(case(&format!("manifest/{name}"), "png16", FIT, needles, move |d| {
            std::fs::write(manifest(d), text).unwrap()
        }));
    }
    c.push(case(
        "manifest/pixels-huge",
        "png16",
        FIT,
        &["capture.toml", "camera.width", "1073741824 pixels"],
        |d| {
            set(d, "width", Some("40000"));
            set(d, "height", Some("40000"));
        },
    ));
    c.push(case(
        "manifest/unknown-field",
        "png16",
        FIT,
        &["capture.toml", "colour"],
        |d| replace(d, "[light]", "[light]\ncolour = \"blue\""),
    ));
    c.push(case(
        "manifest/both-orientations",
        "png16",
        FIT,
        &["capture.toml", "camera", "exactly one"],
        |d| {
            replace(
                d,
                "[camera.response]",
                "look_at_mm = [0.0, 0.0, 0.0]\n\n[camera.response]",
            )
        },
    ));
    c.push(case(
        "manifest/look-at-nan",
        "png16",
        FIT,
        &["capture.toml", "camera.look_at_mm"],
        |d| {
            set(
                d,
                "world_from_camera",
                Some("[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]\nlook_at_mm = [nan, 0.0, 0.0]"),
            );
            set(d, "world_from_camera", None);
        },
    ));
    c.push(case(
        "manifest/k1-huge",
        "png16",
        FIT,
        &["capture.toml", "camera.k1"],
        |d| replace(d, "[camera.response]", "k1 = 100.0\n\n[camera.response]"),
    ));
    c.push(case(
        "manifest/clip-nan",
        "png16",
        FIT,
        &["capture.toml", "camera.response.clip_linear"],
        |d| replace(d, "[camera.response]", "[camera.response]\nclip_linear = nan"),
    ));
    c.push(case(
        "manifest/clip-negative",
        "png16",
        FIT,
        &["capture.toml", "camera.response.clip_linear"],
        |d| replace(d, "[camera.response]", "[camera.response]\nclip_linear = -1.0"),
    ));
    c.push(case(
        "manifest/clip-inf",
        "png16",
        FIT,
        &["capture.toml", "camera.response.clip_linear"],
        |d| replace(d, "[camera.response]", "[camera.response]\nclip_linear = inf"),
    ));
    // Response tables.
    let tables: &[(&str, &str, &[&str])] = &[
        (
            "nan",
            "0.0\n0.5\nnan\n1.0\n",
            &["capture.toml", "camera.response.file", "curve.txt", "NaN"],
        ),
        ("inf", "0.0\ninf\n", &["camera.response.file", "curve.txt"]),
        (
            "decreasing",
            "0.0\n0.7\n0.5\n1.0\n",
            &["camera.response.file", "curve.txt", "non-decreasing"],
        ),
        ("one-value", "0.5\n", &["camera.response.file", "curve.txt"]),
        (
            "not-numbers",
            "0.0\nzero point five\n",
            &["camera.response.file", "curve.txt"],
        ),
        ("empty", "", &["camera.response.file", "curve.txt"]),
    ];
    for &(name, text, needles) in tables {
        c.push(case(&format!("response/{name}"), "png16", FIT, needles, move |d| {
            std::fs::write(d.join("scan/curve.txt"), text).unwrap();
            set(d, "kind", Some("\"table\"\nfile = \"curve.txt\""));
        }));
    }
    let table_paths: &[(&str, &str, &[&str])] = &[
        (
            "missing",
            "curve.txt",
            &["camera.response.file", "curve.txt", "not found"],
        ),
        ("absolute", "/etc/passwd", &["camera.response.file", "absolute"]),
        ("climbs-out", "../../curve.txt", &["camera.response.file", "climbs out"]),
        ("directory", "pass0", &["camera.response.file", "directory"]),
    ];
    for &(name, path, needles) in table_paths {
        c.push(case(&format!("response/{name}"), "png16", FIT, needles, move |d| {
            set(d, "kind", Some(&format!("\"table\"\nfile = \"{path}\"")));
        }));
    }
    c.push(case(
        "response/fifo",
        "png16",
        FIT,
        &["camera.response.file", "FIFO"],
        |d| {
            mkfifo(&d.join("scan/curve.txt"));
            set(d, "kind", Some("\"table\"\nfile = \"curve.txt\""));
        },
    ));
    // Passes.
    c.push(case("pass/none", "png16", FIT, &["capture.toml", "pass"], |d| {
        let t = pass_table(d);
        replace(d, &t, "");
    }));
    c.push(case(
        "pass/duplicated",
        "png16",
        FIT,
        &["capture.toml", "pass[1]", "pass[0]"],
        |d| {
            let t = pass_table(d);
            replace(d, &t, &format!("{t}\n{t}"));
        },
    ));
    c.push(case(
        "pass/same-name",
        "png16",
        FIT,
        &["capture.toml", "pass[1].name"],
        |d| {
            let t = pass_table(d);
            let other = t.replace("pass0/", "pass1/");
            copy_dir(&d.join("scan/pass0"), &d.join("scan/pass1"));
            replace(d, &t, &format!("{t}\n{other}"));
        },
    ));
    c.push(case(
        "pass/frames-and-pattern",
        "png16",
        FIT,
        &["capture.toml", "pass[0].frames"],
        |d| {
            set(
                d,
                "frame_count",
                Some(&format!(
                    "{}\nframes = [\"a.png\", \"b.png\", \"c.png\"]",
                    frame_count(d)
                )),
            );
        },
    ));
    c.push(case(
        "pass/frames-two",
        "png16",
        FIT,
        &["capture.toml", "pass[0].frames"],
        |d| {
            set(
                d,
                "frame_pattern",
                Some("\"x\"\nframes = [\"pass0/frame_0000.png\", \"pass0/frame_0001.png\"]"),
            );
            set(d, "frame_pattern", None);
            set(d, "frame_count", None);
        },
    ));
    c.push(case(
        "pass/frames-absolute",
        "png16",
        FIT,
        &["capture.toml", "pass[0].frames", "absolute"],
        |d| {
            set(
                d,
                "frame_pattern",
                Some("\"x\"\nframes = [\"/etc/passwd\", \"pass0/frame_0001.png\", \"pass0/frame_0002.png\"]"),
            );
            set(d, "frame_pattern", None);
            set(d, "frame_count", None);
        },
    ));
    c.push(case(
        "pass/positions-count",
        "png16",
        FIT,
        &["capture.toml", "pass[0].light_positions_mm"],
        |d| {
            set(d, "light_step_mm", None);
            set(
                d,
                "light_start_mm",
                Some("[0.0, 0.0]\nlight_positions_mm = [[0.0, 1.0], [0.0, 2.0]]"),
            );
            set(d, "light_start_mm", None);
        },
    ));
    c.push(case(
        "pass/positions-three",
        "png16",
        FIT,
        &["capture.toml", "light_positions_mm", "expected an array of 2"],
        |d| {
            set(d, "light_step_mm", None);
            set(
                d,
                "light_start_mm",
                Some("[0.0, 0.0]\nlight_positions_mm = [[0.0, 1.0, 3.0]]"),
            );
            set(d, "light_start_mm", None);
        },
    ));
    c.push(case(
        "pass/positions-and-step",
        "png16",
        FIT,
        &["capture.toml", "pass[0].light_positions_mm"],
        |d| {
            set(
                d,
                "light_step_mm",
                Some("[0.0, 3.0]\nlight_positions_mm = [[0.0, 1.0]]"),
            );
        },
    ));
    // Laser and translucency.
    c.push(case(
        "laser/channel",
        "png16",
        FIT,
        &["capture.toml", "laser.channel"],
        |d| append(d, "[laser]\nchannel = \"purple\""),
    ));
    c.push(case(
        "laser/relief-nan",
        "png16",
        FIT,
        &["capture.toml", "laser.max_relief_mm"],
        |d| append(d, "[laser]\nchannel = \"red\"\nmax_relief_mm = nan"),
    ));
    c.push(case(
        "laser/relief-0",
        "png16",
        FIT,
        &["capture.toml", "laser.max_relief_mm"],
        |d| append(d, "[laser]\nchannel = \"red\"\nmax_relief_mm = 0.0"),
    ));
    let trans: &[(&str, &str, &[&str])] = &[
        (
            "missing",
            "backlit.png",
            &["translucency.backlit", "backlit.png", "not found"],
        ),
        ("absolute", "/etc/passwd", &["translucency.backlit", "absolute"]),
        ("climbs-out", "../x.png", &["translucency.backlit", "climbs out"]),
        ("directory", "pass0", &["translucency.backlit", "directory"]),
    ];
    for &(name, path, needles) in trans {
        c.push(case(&format!("translucency/{name}"), "png16", FIT, needles, move |d| {
            append(
                d,
                &format!("[translucency]\nbacklit = \"{path}\"\nlightbox = \"pass0/frame_0001.png\""),
            )
        }));
    }
    c.push(case(
        "translucency/fifo",
        "png16",
        FIT,
        &["translucency.backlit", "FIFO"],
        |d| {
            mkfifo(&d.join("scan/backlit.png"));
            append(
                d,
                "[translucency]\nbacklit = \"backlit.png\"\nlightbox = \"pass0/frame_0001.png\"",
            );
        },
    ));
    c.push(case(
        "translucency/wrong-size",
        "png16",
        FIT,
        &["translucency.lightbox", "lightbox.png", "expected 20×15"],
        |d| {
            write_png_rgb16(&d.join("scan/lightbox.png"), 21, 15);
            append(
                d,
                "[translucency]\nbacklit = \"pass0/frame_0001.png\"\nlightbox = \"lightbox.png\"",
            );
        },
    ));
    c.push(case(
        "photographs/absolute",
        "png16",
        "calibrate all {scan}",
        &["photographs.checkerboard[0]", "absolute"],
        |d| {
            append(
                d,
                "[photographs]\ncheckerboard = [\"/etc/passwd\"]\ninner_corners = [8, 6]\nsquare_mm = 10.0",
            );
        },
    ));
    c.push(case("photographs/climbs-out", "png16", "calibrate all {scan}", &["photographs.bracket[1]", "climbs out"], |d| {
        append(d, "[photographs]\ncheckerboard = [\"board.png\"]\ninner_corners = [8, 6]\nsquare_mm = 10.0\nbracket = [\"a.png\", \"../../b.png\"]");
    }));
    // The manifest itself.
    c.push(case("manifest/missing", "png16", FIT, &["capture.toml"], |d| {
        std::fs::remove_file(manifest(d)).unwrap()
    }));
    c.push(case(
        "manifest/directory",
        "png16",
        FIT,
        &["capture.toml", "directory"],
        |d| {
            std::fs::remove_file(manifest(d)).unwrap();
            std::fs::create_dir(manifest(d)).unwrap();
        },
    ));
    c.push(case("manifest/fifo", "png16", FIT, &["capture.toml", "FIFO"], |d| {
        mkfifo(&manifest(d))
    }));
    c.push(case(
        "manifest/dangling-link",
        "png16",
        FIT,
        &["capture.toml", "not found"],
        |d| symlink(Path::new("nowhere.toml"), &manifest(d)),
    ));
    c.push(case(
        "manifest/link-to-device",
        "png16",
        FIT,
        &["capture.toml", "not a regular file"],
        |d| symlink(Path::new("/dev/zero"), &manifest(d)),
    ));
}

fn frame_cases(c: &mut Vec<Case>) {
    for base in FORMATS {
        for which in ["first", "middle", "last"] {
            // Cut at several lengths.
            for (cut, keep) in [("half", 50usize), ("tenth", 10), ("most", 95)] {
                c.push(case(
                    &format!("frame/{base}/{which}/cut-{cut}"),
                    base,
                    FIT,
                    &["pass0/frame_", "frame "],
                    move |d| {
                        let f = spot(d, which);
                        truncate(&frame(d, base, f), |n| n * keep / 100);
                    },
                ));
            }
            c.push(case(
                &format!("frame/{base}/{which}/empty"),
                base,
                FIT,
                &["pass0/frame_", "empty"],
                move |d| {
                    let f = spot(d, which);
                    truncate(&frame(d, base, f), |_| 0);
                },
            ));
            c.push(case(
                &format!("frame/{base}/{which}/wrong-size"),
                base,
                FIT,
                &["pass0/frame_", "expected 20×15"],
                move |d| {
                    let f = spot(d, which);
                    let p = frame(d, base, f);
                    let v = vec![0.5f32; 21 * 15 * 3];
                    let fmt = lls::capture::frames::FrameFormat::parse(base).unwrap();
                    lls::capture::frames::write_encoded(&p, 21, 15, &v, fmt).unwrap();
                },
            ));
        }
        c.push(case(
            &format!("frame/{base}/directory"),
            base,
            FIT,
            &["pass0/frame_", "directory"],
            move |d| {
                let p = frame(d, base, spot(d, "first"));
                std::fs::remove_file(&p).unwrap();
                std::fs::create_dir(&p).unwrap();
            },
        ));
        c.push(case(
            &format!("frame/{base}/fifo"),
            base,
            FIT,
            &["pass0/frame_", "FIFO"],
            move |d| mkfifo(&frame(d, base, spot(d, "middle"))),
        ));
        c.push(case(
            &format!("frame/{base}/missing"),
            base,
            FIT,
            &["pass0/frame_", "not found"],
            move |d| std::fs::remove_file(frame(d, base, spot(d, "last"))).unwrap(),
        ));
        c.push(case(
            &format!("frame/{base}/dangling-link"),
            base,
            FIT,
            &["pass0/frame_", "link"],
            move |d| symlink(Path::new("nothing.png"), &frame(d, base, spot(d, "middle"))),
        ));
        c.push(case(
            &format!("frame/{base}/link-loop"),
            base,
            FIT,
            &["pass0/frame_", "symbolic links"],
            move |d| {
                let p = frame(d, base, spot(d, "first"));
                symlink(&p, &p)
            },
        ));
        c.push(case(
            &format!("frame/{base}/link-to-device"),
            base,
            FIT,
            &["pass0/frame_", "not a regular file"],
            move |d| symlink(Path::new("/dev/zero"), &frame(d, base, spot(d, "last"))),
        ));
        c.push(case(
            &format!("frame/{base}/garbage"),
            base,
            FIT,
            &["pass0/frame_", "frame "],
            move |d| std::fs::write(frame(d, base, spot(d, "first")), b"this is not an image at all").unwrap(),
        ));
    }
    // Wrong channels and depth.
    c.push(case("frame/png16/grey", "png16", FIT, &["pass0/frame_", "grey"], |d| {
        image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::new(20, 15)
            .save(frame(d, "png16", spot(d, "last")))
            .unwrap()
    }));
    c.push(case(
        "frame/png16/grey-middle",
        "png16",
        FIT,
        &["pass0/frame_", "grey"],
        |d| {
            image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::new(20, 15)
                .save(frame(d, "png16", spot(d, "middle")))
                .unwrap()
        },
    ));
    c.push(case(
        "frame/png16/8-bit",
        "png16",
        FIT,
        &["pass0/frame_", "8-bit"],
        |d| {
            image::RgbImage::new(20, 15)
                .save(frame(d, "png16", spot(d, "first")))
                .unwrap()
        },
    ));
    c.push(case(
        "frame/png8/16-bit",
        "png8",
        FIT,
        &["pass0/frame_", "16-bit"],
        |d| write_png_rgb16(&frame(d, "png8", spot(d, "middle")), 20, 15),
    ));
    c.push(case(
        "frame/png8/grey-alpha",
        "png8",
        FIT,
        &["pass0/frame_", "grey"],
        |d| {
            image::GrayAlphaImage::new(20, 15)
                .save(frame(d, "png8", spot(d, "last")))
                .unwrap()
        },
    ));
    c.push(case("frame/jpeg/grey", "jpeg", FIT, &["pass0/frame_", "grey"], |d| {
        image::GrayImage::new(20, 15)
            .save(frame(d, "jpeg", spot(d, "first")))
            .unwrap()
    }));
    c.push(case(
        "frame/jpeg/png-inside",
        "jpeg",
        FIT,
        &["pass0/frame_", "not a JPEG"],
        |d| {
            let p = frame(d, "jpeg", spot(d, "last"));
            image::RgbImage::new(20, 15)
                .save_with_format(&p, image::ImageFormat::Png)
                .unwrap()
        },
    ));
    c.push(case("frame/jpeg/no-eoi", "jpeg", FIT, &["pass0/frame_", "EOI"], |d| {
        truncate(&frame(d, "jpeg", spot(d, "middle")), |n| n - 2)
    }));
    c.push(case(
        "frame/tiff16/8-bit",
        "tiff16",
        FIT,
        &["pass0/frame_", "8-bit"],
        |d| {
            let p = frame(d, "tiff16", spot(d, "last"));
            image::RgbImage::new(20, 15)
                .save_with_format(&p, image::ImageFormat::Tiff)
                .unwrap()
        },
    ));
    c.push(case("frame/exr/grey", "exr", FIT, &["pass0/frame_", "grey"], |d| {
        let p = frame(d, "exr", spot(d, "first"));
        // The EXR encoder writes RGB(A) only: a grey frame is an 8-bit PNG here.
        image::GrayImage::new(20, 15)
            .save_with_format(&p, image::ImageFormat::Png)
            .unwrap();
    }));
    for (name, v) in [
        ("nan", f32::NAN),
        ("inf", f32::INFINITY),
        ("minus-inf", f32::NEG_INFINITY),
    ] {
        c.push(case(
            &format!("frame/exr/{name}"),
            "exr",
            FIT,
            &["pass0/frame_", "finite"],
            move |d| {
                for f in 0..frame_count(d) {
                    write_exr_rgb(
                        &frame(d, "exr", f),
                        20,
                        15,
                        if f == spot(d, "middle") { v } else { 0.3 },
                    );
                }
            },
        ));
    }
    // Huge headers: the header declares an enormous image (never allocated).
    c.push(case("frame/png16/huge-header", "png16", FIT, &["pass0/frame_"], |d| {
        let p = frame(d, "png16", spot(d, "middle"));
        let mut b = std::fs::read(&p).unwrap();
        b[16..24].copy_from_slice(&[0, 0x01, 0x86, 0xA0, 0, 0x01, 0x86, 0xA0]);
        std::fs::write(&p, b).unwrap();
    }));
    c.push(case(
        "frame/jpeg/huge-header",
        "jpeg",
        FIT,
        &["pass0/frame_", "65535×65535"],
        |d| {
            let p = frame(d, "jpeg", spot(d, "first"));
            let mut b = std::fs::read(&p).unwrap();
            let k = b.windows(2).position(|w| w == [0xFF, 0xC0]).expect("SOF0");
            b[k + 5..k + 9].copy_from_slice(&[0xFF, 0xFF, 0xFF, 0xFF]);
            std::fs::write(&p, b).unwrap();
        },
    ));
    c.push(case("frame/png16/huge-chunk", "png16", FIT, &["pass0/frame_"], |d| {
        // A chunk that claims 2 GB after the header.
        let p = frame(d, "png16", spot(d, "middle"));
        let mut b = std::fs::read(&p).unwrap();
        b.truncate(33);
        b.extend_from_slice(&[0x7F, 0xFF, 0xFF, 0xFF, b't', b'E', b'X', b't', 1, 2, 3]);
        b.extend_from_slice(&[0, 0, 0, 0, b'I', b'E', b'N', b'D', 0xAE, 0x42, 0x60, 0x82]);
        std::fs::write(&p, b).unwrap();
    }));
    c.push(case("frame/jpeg/huge-segment", "jpeg", FIT, &["pass0/frame_"], |d| {
        let p = frame(d, "jpeg", spot(d, "last"));
        let mut b = std::fs::read(&p).unwrap();
        b.truncate(2);
        b.extend_from_slice(&[0xFF, 0xE1, 0xFF, 0xFF, 0, 0, 0xFF, 0xD9]);
        std::fs::write(&p, b).unwrap();
    }));
}

fn maps_cases(c: &mut Vec<Case>) {
    let render = "render {maps} --point-light 0,200,0 --out {out}.png";
    c.push(case(
        "maps/no-manifest",
        "png16",
        render,
        &["maps.toml", "not found"],
        |d| std::fs::remove_file(d.join("maps/maps.toml")).unwrap(),
    ));
    c.push(case(
        "maps/garbage-manifest",
        "png16",
        render,
        &["maps.toml", "parse"],
        |d| std::fs::write(d.join("maps/maps.toml"), "width = [").unwrap(),
    ));
    c.push(case("maps/manifest-fifo", "png16", render, &["maps.toml"], |d| {
        mkfifo(&d.join("maps/maps.toml"))
    }));
    let edits: &[(&str, &str, &str, &[&str])] = &[
        ("version", "version = ", "version = 99 #", &["maps.toml", "version"]),
        ("width-0", "width = ", "width = 0 #", &["maps.toml", "size"]),
        (
            "width-huge",
            "width = ",
            "width = 4000000000 #",
            &["mask.exr", "4000000000×15"],
        ),
        (
            "height-huge",
            "height = ",
            "height = 18446744073709551615 #",
            &["maps.toml"],
        ),
    ];
    for &(name, from, to, needles) in edits {
        c.push(case(&format!("maps/{name}"), "png16", render, needles, move |d| {
            let p = d.join("maps/maps.toml");
            let s = std::fs::read_to_string(&p).unwrap();
            assert!(s.contains(from), "{s}");
            std::fs::write(&p, s.replacen(from, to, 1)).unwrap();
        }));
    }
    for (name, keep) in [("cut-half", 50usize), ("cut-tenth", 10), ("empty", 0)] {
        c.push(case(
            &format!("maps/rho-d-{name}"),
            "png16",
            render,
            &["rho_d.exr"],
            move |d| truncate(&d.join("maps/rho_d.exr"), |n| n * keep / 100),
        ));
    }
    c.push(case(
        "maps/rho-d-missing",
        "png16",
        render,
        &["rho_d.exr", "not found"],
        |d| std::fs::remove_file(d.join("maps/rho_d.exr")).unwrap(),
    ));
    c.push(case(
        "maps/rho-d-wrong-size",
        "png16",
        render,
        &["rho_d.exr", "20×15"],
        |d| write_exr_rgb(&d.join("maps/rho_d.exr"), 21, 15, 0.5),
    ));
    c.push(case("maps/alpha-directory", "png16", render, &["alpha.exr"], |d| {
        std::fs::remove_file(d.join("maps/alpha.exr")).unwrap();
        std::fs::create_dir(d.join("maps/alpha.exr")).unwrap();
    }));
    c.push(case(
        "maps/export-bad",
        "png16",
        "export {maps} --gltf {out}.glb",
        &["maps.toml"],
        |d| std::fs::write(d.join("maps/maps.toml"), "").unwrap(),
    ));
    c.push(case("maps/view-bad", "png16", "view {maps}", &["maps.toml"], |d| {
        std::fs::remove_file(d.join("maps/maps.toml")).unwrap()
    }));
    // Tiles.
    let merge = "merge {tiles}/top {tiles}/bottom --out {out}";
    c.push(case(
        "tiles/not-a-tile",
        "png16",
        "merge {tiles}/top {maps} --out {out}",
        &["maps.toml", "not a tile"],
        |_| {},
    ));
    c.push(case(
        "tiles/overlap",
        "png16",
        "merge {tiles}/top {tiles}/top --out {out}",
        &["maps.toml", "overlaps"],
        |_| {},
    ));
    c.push(case(
        "tiles/uncovered",
        "png16",
        "merge {tiles}/top --out {out}",
        &["uncovered"],
        |_| {},
    ));
    let tile_edits: &[(&str, &str, &str, &[&str])] = &[
        (
            "x0-overflow",
            "x0 = 0",
            "x0 = 4294967295",
            &["maps.toml", "does not lie inside"],
        ),
        ("y0-outside", "y0 = 7", "y0 = 8", &["maps.toml", "does not lie inside"]),
        (
            "full-huge",
            "full_width = 20",
            "full_width = 4294967295",
            &["maps.toml"],
        ),
        (
            "full-other",
            "full_width = 20",
            "full_width = 24",
            &["maps.toml", "24×15"],
        ),
    ];
    for &(name, from, to, needles) in tile_edits {
        c.push(case(&format!("tiles/{name}"), "png16", merge, needles, move |d| {
            for t in ["top", "bottom"] {
                let p = d.join("tiles").join(t).join("maps.toml");
                let s = std::fs::read_to_string(&p).unwrap();
                if s.contains(from) {
                    std::fs::write(&p, s.replacen(from, to, 1)).unwrap();
                    return;
                }
            }
            panic!("no tile holds {from:?}");
        }));
    }
    c.push(case(
        "tiles/trace-outside-tile",
        "png16",
        "trace {scan} --maps {tiles}/bottom --pixel 10,3 --out {out}.svg",
        &["`pixel`", "outside the tile"],
        |_| {},
    ));
}

fn flag_cases(c: &mut Vec<Case>) {
    let fit_flags: &[(&str, &str, &[&str])] = &[
        ("tile-outside", "--tile 15,0,8,4", &["tile", "20×15"]),
        ("tile-zero", "--tile 0,0,0,4", &["--tile"]),
        ("tile-words", "--tile a,b,c,d", &["--tile"]),
        ("tile-three", "--tile 1,2,3", &["--tile"]),
        ("grid-0", "--grid 0x3", &["--grid"]),
        ("grid-words", "--grid threebythree", &["--grid"]),
        ("batch-0", "--batch 0", &["--batch"]),
        ("batch-huge", "--batch 100000", &["--batch"]),
        ("pass-5", "--pass 5", &["pass", "index 5"]),
    ];
    for &(name, flags, needles) in fit_flags {
        c.push(case(
            &format!("flags/fit/{name}"),
            "png16",
            &format!("fit {{scan}} --out {{out}} --quiet {flags}"),
            needles,
            |_| {},
        ));
    }
    c.push(lead(case(
        "flags/fit/tile-overflow",
        "png16",
        &format!("{FIT} --tile 4294967295,0,2,2"),
        &["--tile"],
        |_| {},
    ))); // CLI (lead)
    c.push(lead(case(
        "flags/fit/out-is-input",
        "png16",
        "fit {scan} --out {scan} --force --quiet",
        &["--out"],
        |_| {},
    ))); // CLI (lead)
    c.push(lead(case(
        "flags/fit/out-inside-input",
        "png16",
        "fit {scan} --out {scan}/maps --force --quiet",
        &["--out"],
        |_| {},
    ))); // CLI (lead)
    c.push(lead(case(
        "flags/fit/out-under-a-file",
        "png16",
        "fit {scan} --out {scan}/capture.toml/maps --quiet",
        &["--out"],
        |_| {},
    ))); // CLI (lead)
    let sim = "simulate --out {out} --size 20x15 --step 3";
    let sim_flags: &[(&str, &str, &[&str])] = &[
        ("beta-90", "--beta 90", &["beta", "±45"]),
        ("beta-nan", "--beta nan", &["beta"]),
        ("beta-twice", "--beta 10 --beta 10.2", &["beta", "two passes"]),
        ("size-0", "--size 0x0", &["size"]),
        ("size-huge", "--size 100000x100000", &["size"]),
        ("size-words", "--size sixteen", &["--size"]),
        ("step-0", "--step 0", &["step"]),
        ("step-nan", "--step nan", &["step"]),
        ("fov-0", "--fov 0", &["fov"]),
        ("tilt-90", "--tilt 90", &["tilt"]),
        ("exposure-0", "--exposure 0", &["exposure"]),
        ("exposure-nan", "--exposure nan", &["exposure"]),
        ("frames-2", "--frames 2", &["frames", "found 2"]),
        ("frames-huge", "--frames 100000 --size 2000x2000", &["frames"]),
        ("format-gif", "--format gif", &["--format"]),
        ("response-gamma", "--response gamma", &["--response"]),
        ("target-teapot", "--target teapot", &["--target"]),
        ("noise-2", "--noise 2", &["noise"]),
    ];
    for &(name, flags, needles) in sim_flags {
        c.push(case(
            &format!("flags/simulate/{name}"),
            "png16",
            &format!(
                "simulate --out {{out}} {}{}{flags}",
                if flags.contains("--size") { "" } else { "--size 20x15 " },
                if flags.contains("--step") { "" } else { "--step 3 " }
            ),
            needles,
            |_| {},
        ));
    }
    c.push(lead(case(
        "flags/simulate/frames-0",
        "png16",
        &format!("{sim} --frames 0"),
        &["frames", "found 0"],
        |_| {},
    ))); // CLI (lead)
    let render = "render {maps} --point-light 0,200,0 --out {out}.png";
    let render_flags: &[(&str, &str, &[&str])] = &[
        (
            "point-light-two",
            "render {maps} --point-light 1,2 --out {out}.png",
            &["`light`", "`1,2`"],
        ),
        (
            "point-light-words",
            "render {maps} --point-light a,b,c --out {out}.png",
            &["`light`", "`a`"],
        ),
        (
            "view-side",
            &*Box::leak(format!("{render} --view side").into_boxed_str()),
            &["`view`", "side"],
        ),
        (
            "env-missing",
            &*Box::leak(format!("{render} --env nowhere.hdr").into_boxed_str()),
            &["nowhere.hdr"],
        ),
        (
            "out-gif",
            "render {maps} --point-light 0,200,0 --out {out}.gif",
            &["gif"],
        ),
    ];
    for &(name, args, needles) in render_flags {
        c.push(case(&format!("flags/render/{name}"), "png16", args, needles, |_| {}));
    }
    c.push(lead(case(
        "flags/render/exposure-nan",
        "png16",
        &format!("{render} --exposure nan"),
        &["--exposure"],
        |_| {},
    ))); // CLI (lead)
    c.push(lead(case(
        "flags/render/exposure-negative",
        "png16",
        &format!("{render} --exposure=-1"),
        &["--exposure"],
        |_| {},
    ))); // CLI (lead)
    c.push(lead(case(
        "flags/render/width-0",
        "png16",
        &format!("{render} --view top --width 0"),
        &["--width"],
        |_| {},
    ))); // CLI (lead)
    let trace = "trace {scan} --maps {maps} --out {out}.svg";
    for (name, flags, needles) in [
        ("pixel-outside", "--pixel 99,5", &["pixel", "outside"][..]),
        ("pixel-words", "--pixel a,b", &["--pixel"][..]),
        ("pass-3", "--pixel 5,5 --pass 3", &["pass"][..]),
    ] {
        c.push(case(
            &format!("flags/trace/{name}"),
            "png16",
            &format!("{trace} {flags}"),
            needles,
            |_| {},
        ));
    }
    let table = "table {scan} --out {out}.png";
    for (name, flags, needles) in [
        ("pass-9", "--pass 9", &["pass"][..]),
        ("pixel-outside", "--pixel 1000,0", &["pixel", "outside"][..]),
    ] {
        c.push(case(
            &format!("flags/table/{name}"),
            "png16",
            &format!("{table} {flags}"),
            needles,
            |_| {},
        ));
    }
    c.push(lead(case(
        "flags/export/alpha-limits",
        "png16",
        "export {maps} --gltf {out}.glb --alpha-limits nan,0.5",
        &["--alpha-limits"],
        |_| {},
    ))); // CLI (lead)
    c.push(case(
        "flags/export/nothing",
        "png16",
        "export {maps}",
        &["export"],
        |_| {},
    ));
    c.push(case(
        "flags/merge/none",
        "png16",
        "merge --out {out}",
        &["tiles"],
        |_| {},
    ));
    c.push(lead(case(
        "flags/calibrate/square-negative",
        "png16",
        "calibrate camera {scan}/pass0/frame_0000.png --square-mm -20 --manifest {scan}/capture.toml",
        &["--square-mm"],
        |_| {},
    ))); // CLI (lead)
    c.push(lead(case(
        "flags/calibrate/overlay-before-manifest",
        "png16",
        "calibrate camera {scan}/pass0/frame_0000.png --manifest {dir}/nowhere.toml --overlay {out}.png",
        &["nowhere.toml"],
        |_| {},
    ))); // CLI (lead)
    c.push(lead(case(
        "flags/export/partial-output",
        "png16",
        "export {maps} --gltf {out}.glb --maps-png {out}-png --openlime {maps}/rho_d.exr/x",
        &["openlime"],
        |_| {},
    ))); // CLI (lead)
}

fn all_cases() -> Vec<Case> {
    let mut c = Vec::new();
    manifest_cases(&mut c);
    frame_cases(&mut c);
    maps_cases(&mut c);
    flag_cases(&mut c);
    c
}

/// Runs one case in `dir`; the reason it fails, if it does.
fn run_case(c: &Case, dir: &Path) -> Option<String> {
    let b = bases();
    copy_dir(&b.root.join(c.base), &dir.join("scan"));
    copy_dir(&b.root.join("maps"), &dir.join("maps"));
    copy_dir(&b.root.join("tiles"), &dir.join("tiles"));
    (c.prepare)(dir);
    let sub = |a: &str| {
        a.replace("{scan}", dir.join("scan").to_str().unwrap())
            .replace("{out}", dir.join("out").to_str().unwrap())
            .replace("{maps}", dir.join("maps").to_str().unwrap())
            .replace("{tiles}", dir.join("tiles").to_str().unwrap())
            .replace("{dir}", dir.to_str().unwrap())
    };
    let args: Vec<String> = c.args.iter().map(|a| sub(a)).collect();
    let before = snapshot(dir);
    let o = run_lls(&args, Duration::from_secs(60));
    let after = snapshot(dir);
    let mut why = Vec::new();
    if o.timed_out {
        why.push("did not finish within 60 s".to_string());
    } else if o.code != Some(1) {
        why.push(format!("exit code {:?}, expected 1", o.code));
    }
    if o.text.contains("panicked") {
        why.push("panicked".into());
    }
    for n in &c.needles {
        if !o.text.contains(n.as_str()) {
            why.push(format!("message lacks {n:?}"));
        }
    }
    why.extend(diff(&before, &after));
    (!why.is_empty()).then(|| {
        format!(
            "{}: {} — lls {}\n    {}",
            c.name,
            why.join("; "),
            args.join(" "),
            o.text.trim().replace('\n', "\n    ")
        )
    })
}

#[test]
fn corpus() {
    let cases = all_cases();
    let t = Instant::now();
    let _ = bases();
    let t_bases = t.elapsed();
    let dir = tempfile::tempdir().unwrap();
    let next = AtomicUsize::new(0);
    let failures = Mutex::new(Vec::<(bool, String)>::new());
    let threads = std::thread::available_parallelism().map_or(2, |n| n.get()) + 1;
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| loop {
                let k = next.fetch_add(1, Ordering::Relaxed);
                let Some(c) = cases.get(k) else { return };
                let d = dir.path().join(format!("case{k:03}"));
                std::fs::create_dir(&d).unwrap();
                if let Some(f) = run_case(c, &d) {
                    failures.lock().unwrap().push((c.lead, f));
                }
                // A FIFO or a link loop left in the folder is harmless; the folder goes.
                let _ = std::fs::remove_dir_all(&d);
            });
        }
    });
    let failures = failures.into_inner().unwrap();
    let (lead_f, mine): (Vec<_>, Vec<_>) = failures.into_iter().partition(|(l, _)| *l);
    let n_lead = cases.iter().filter(|c| c.lead).count();
    eprintln!(
        "bad-input corpus: {} cases ({} marked CLI (lead)) in {:.1} s (bases {:.1} s); {} failed, {} of the lead's",
        cases.len(),
        n_lead,
        t.elapsed().as_secs_f64(),
        t_bases.as_secs_f64(),
        mine.len() + lead_f.len(),
        lead_f.len()
    );
    for (_, f) in &lead_f {
        eprintln!("CLI (lead), not yet fixed: {f}");
    }
    assert!(cases.len() >= 150, "{} cases", cases.len());
    let shown: Vec<&str> = mine.iter().map(|(_, f)| f.as_str()).collect();
    assert!(mine.is_empty(), "{} cases failed:\n{}", mine.len(), shown.join("\n"));
    assert!(
        !LEAD_CASES_ENFORCED || lead_f.is_empty(),
        "{} CLI (lead) cases failed",
        lead_f.len()
    );
}

// ---------------------------------------------------------------- random mutations

/// A small deterministic generator (SplitMix64), so a failure's seed reproduces it.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E3779B97F4A7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58476D1CE4E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D049BB133111EB);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// Mutates `bytes` a few times: a byte set, flipped, deleted, inserted, or a run duplicated;
/// for text, sometimes a digit or a token likely to matter.
fn mutate(bytes: &mut Vec<u8>, rng: &mut Rng, limit: usize) {
    let tokens: [&[u8]; 10] = [
        b"nan",
        b"inf",
        b"-",
        b"0",
        b"1e308",
        b"[",
        b"]",
        b"\"",
        b"99999999999",
        b"..",
    ];
    for _ in 0..1 + rng.below(3) {
        let end = limit.min(bytes.len()).max(1);
        let k = rng.below(end);
        let last = bytes.len().saturating_sub(1);
        match rng.below(6) {
            0 if !bytes.is_empty() => bytes[k.min(last)] = rng.next() as u8,
            1 if !bytes.is_empty() => bytes[k.min(last)] ^= 1 << rng.below(8),
            2 if !bytes.is_empty() => {
                bytes.remove(k.min(bytes.len() - 1));
            }
            3 => bytes.insert(k.min(bytes.len()), rng.next() as u8),
            4 => {
                let t = tokens[rng.below(tokens.len())];
                let k = k.min(bytes.len());
                bytes.splice(k..k, t.iter().copied());
            }
            _ => {
                let k = k.min(bytes.len());
                let n = rng.below(16).min(bytes.len() - k);
                let run: Vec<u8> = bytes[k..k + n].to_vec();
                bytes.splice(k..k, run);
            }
        }
    }
}

/// Seeded random mutations of the manifest (most) and of frame headers (PNG, JPEG, EXR), each
/// fitted with a time limit: exit 0 or 1 only, never a panic, an abort or a hang. Bounded in
/// count and in time; the count run is printed.
#[test]
fn random_mutations() {
    let seed: u64 = std::env::var("LLS_MUTATION_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(19);
    let count: usize = std::env::var("LLS_MUTATIONS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(3000);
    let budget = Duration::from_secs(30);
    let b = bases();
    let dir = tempfile::tempdir().unwrap();
    let next = AtomicUsize::new(0);
    let failures = Mutex::new(Vec::<String>::new());
    let codes = Mutex::new(BTreeMap::<Option<i32>, usize>::new());
    let t = Instant::now();
    let threads = std::thread::available_parallelism().map_or(2, |n| n.get());
    std::thread::scope(|s| {
        for w in 0..threads {
            let (dir, next, failures, codes) = (&dir, &next, &failures, &codes);
            s.spawn(move || {
                // One working copy per thread per format, restored after each mutation.
                let copies: Vec<(String, PathBuf)> = ["png16", "jpeg", "exr"]
                    .iter()
                    .map(|f| {
                        let d = dir.path().join(format!("w{w}-{f}"));
                        copy_dir(&b.root.join(f), &d);
                        (f.to_string(), d)
                    })
                    .collect();
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    if i >= count || t.elapsed() > budget {
                        return;
                    }
                    let case_seed = seed.wrapping_mul(1_000_003).wrapping_add(i as u64);
                    let mut rng = Rng(case_seed);
                    let (fmt, scan) = &copies[rng.below(copies.len())];
                    // Three in four mutate the manifest, the rest a frame's header.
                    let target = if rng.below(4) < 3 {
                        scan.join("capture.toml")
                    } else {
                        let f = rng.below(frame_count_of(scan));
                        let ext = match fmt.as_str() {
                            "png16" => "png",
                            "jpeg" => "jpg",
                            _ => "exr",
                        };
                        scan.join(format!("pass0/frame_{f:04}.{ext}"))
                    };
                    let original = std::fs::read(&target).unwrap();
                    let mut bytes = original.clone();
                    let limit = if target.ends_with("capture.toml") {
                        usize::MAX
                    } else {
                        400
                    };
                    mutate(&mut bytes, &mut rng, limit);
                    std::fs::write(&target, &bytes).unwrap();
                    let out = scan.with_extension("maps");
                    let args: Vec<String> = [
                        "fit",
                        scan.to_str().unwrap(),
                        "--out",
                        out.to_str().unwrap(),
                        "--quiet",
                        "--force",
                        "--grid",
                        "1x1",
                    ]
                    .iter()
                    .map(|s| s.to_string())
                    .collect();
                    let o = run_lls(&args, Duration::from_secs(20));
                    std::fs::write(&target, &original).unwrap();
                    let _ = std::fs::remove_dir_all(&out);
                    *codes.lock().unwrap().entry(o.code).or_default() += 1;
                    if o.timed_out || !matches!(o.code, Some(0) | Some(1)) || o.text.contains("panicked") {
                        failures.lock().unwrap().push(format!(
                            "mutation {i} (LLS_MUTATION_SEED={seed}, case seed {case_seed}) of {}: exit {:?}{}\n    {}",
                            target.display(),
                            o.code,
                            if o.timed_out { " (hang, killed after 20 s)" } else { "" },
                            o.text.trim().replace('\n', "\n    ")
                        ));
                    }
                }
            });
        }
    });
    let ran: usize = codes.lock().unwrap().values().sum();
    eprintln!(
        "random mutations: {ran} run in {:.1} s (seed {seed}); exit codes {:?}",
        t.elapsed().as_secs_f64(),
        codes.lock().unwrap()
    );
    let failures = failures.into_inner().unwrap();
    assert!(
        failures.is_empty(),
        "{} mutations failed:\n{}",
        failures.len(),
        failures.join("\n")
    );
    assert!(ran >= 100, "only {ran} mutations ran");
}

fn frame_count_of(scan: &Path) -> usize {
    static N: OnceLock<Mutex<BTreeMap<PathBuf, usize>>> = OnceLock::new();
    let m = N.get_or_init(Default::default);
    *m.lock().unwrap().entry(scan.to_path_buf()).or_insert_with(|| {
        let s = std::fs::read_to_string(scan.join("capture.toml")).unwrap();
        let l = s.lines().find(|l| l.starts_with("frame_count")).unwrap();
        l.split('=').nth(1).unwrap().trim().parse().unwrap()
    })
}

/// Issue 19: `lls trace` on a tile's maps indexed them as the whole image's (index out of
/// bounds); a pixel inside the tile is traced from the tile's own maps.
#[test]
fn trace_of_a_tile_reads_the_pixel_inside_it() {
    let b = bases();
    let dir = tempfile::tempdir().unwrap();
    let svg = dir.path().join("t.svg");
    lls_ok(&[
        "trace",
        b.root.join("png16").to_str().unwrap(),
        "--maps",
        b.root.join("tiles/bottom").to_str().unwrap(),
        "--pixel",
        "10,9",
        "--out",
        svg.to_str().unwrap(),
    ]);
    assert!(std::fs::read_to_string(&svg).unwrap().contains("<svg"));
}
