//! The corpus's harness: running `lls` with a time limit, the base inputs made once, snapshots
//! of a case's folder, and the helpers that break inputs.

use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

pub const LLS: &str = env!("CARGO_BIN_EXE_lls");

// ---------------------------------------------------------------- running the binary

pub struct Outcome {
    pub code: Option<i32>,
    pub text: String,
    pub timed_out: bool,
}

/// Runs `lls args` with a time limit (a run past it is killed and counts as a hang).
pub fn run_lls(args: &[String], limit: Duration) -> Outcome {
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

pub fn lls_ok(args: &[&str]) {
    let args: Vec<String> = args.iter().map(|s| s.to_string()).collect();
    let o = run_lls(&args, Duration::from_secs(300));
    assert_eq!(o.code, Some(0), "lls {args:?}: {}", o.text);
}

// ---------------------------------------------------------------- the base inputs

/// The inputs every case copies: captures in each frame format, a fit's maps and two tiles.
pub struct Bases {
    _dir: tempfile::TempDir,
    pub root: PathBuf,
}

pub const FORMATS: [&str; 5] = ["png16", "png8", "tiff16", "jpeg", "exr"];

pub fn bases() -> &'static Bases {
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

#[path = "../common/files.rs"]
mod files;
pub use files::copy_dir;

// ---------------------------------------------------------------- snapshots

#[derive(Debug, PartialEq, Eq)]
pub enum Entry {
    File(u64, u64),
    Dir,
    Link(PathBuf),
    Other,
}

pub fn hash(bytes: &[u8]) -> u64 {
    // FNV-1a: enough to see a changed byte.
    bytes.iter().fold(0xcbf29ce484222325u64, |h, &b| {
        (h ^ b as u64).wrapping_mul(0x100000001b3)
    })
}

/// Every entry under `dir`: files by length and hash (never opening anything but regular
/// files), links by target.
pub fn snapshot(dir: &Path) -> BTreeMap<PathBuf, Entry> {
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

pub fn diff(before: &BTreeMap<PathBuf, Entry>, after: &BTreeMap<PathBuf, Entry>) -> Vec<String> {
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

pub type Prepare = Box<dyn Fn(&Path) + Send + Sync>;

pub struct Case {
    pub name: String,
    /// Base capture copied to `scan/` (a format of [`FORMATS`]).
    pub base: &'static str,
    /// Arguments; `{scan}`, `{out}`, `{maps}`, `{tiles}`, `{dir}` stand for the case's paths.
    pub args: Vec<String>,
    pub prepare: Prepare,
    pub needles: Vec<String>,
}

pub fn case(
    name: &str,
    base: &'static str,
    args: &str,
    needles: &[&str],
    prepare: impl Fn(&Path) + Send + Sync + 'static,
) -> Case {
    Case {
        name: name.to_string(),
        base,
        args: args.split(' ').map(str::to_string).collect(),
        prepare: Box::new(prepare),
        needles: needles.iter().map(|s| s.to_string()).collect(),
    }
}

pub const FIT: &str = "fit {scan} --out {out} --quiet --grid 1x1";

pub fn manifest(dir: &Path) -> PathBuf {
    dir.join("scan/capture.toml")
}

/// Replaces the first line of the manifest that starts with `key =` by `key = value` (or
/// removes it when `value` is None).
pub fn set(dir: &Path, key: &str, value: Option<&str>) {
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

pub fn append(dir: &Path, text: &str) {
    let p = manifest(dir);
    let s = std::fs::read_to_string(&p).unwrap();
    std::fs::write(&p, format!("{s}\n{text}\n")).unwrap();
}

pub fn replace(dir: &Path, from: &str, to: &str) {
    let p = manifest(dir);
    let s = std::fs::read_to_string(&p).unwrap();
    assert!(s.contains(from), "the manifest lacks {from:?}");
    std::fs::write(&p, s.replacen(from, to, 1)).unwrap();
}

/// The `[[pass]]` table of the manifest, as text.
pub fn pass_table(dir: &Path) -> String {
    let s = std::fs::read_to_string(manifest(dir)).unwrap();
    let a = s.find("[[pass]]").unwrap();
    let b = s[a + 8..].find("\n[").map_or(s.len(), |k| a + 8 + k);
    s[a..b].to_string()
}

pub fn frame(dir: &Path, base: &str, f: usize) -> PathBuf {
    let ext = match base {
        "png16" | "png8" => "png",
        "tiff16" => "tif",
        "jpeg" => "jpg",
        _ => "exr",
    };
    dir.join(format!("scan/pass0/frame_{f:04}.{ext}"))
}

pub fn frame_count(dir: &Path) -> usize {
    let s = std::fs::read_to_string(manifest(dir)).unwrap();
    let l = s.lines().find(|l| l.starts_with("frame_count")).unwrap();
    l.split('=').nth(1).unwrap().trim().parse().unwrap()
}

pub fn truncate(p: &Path, keep: impl Fn(usize) -> usize) {
    let b = std::fs::read(p).unwrap();
    let n = keep(b.len()).min(b.len());
    std::fs::write(p, &b[..n]).unwrap();
}

pub fn mkfifo(p: &Path) {
    let _ = std::fs::remove_file(p);
    let ok = Command::new("mkfifo").arg(p).status().is_ok_and(|s| s.success());
    assert!(ok, "mkfifo {}", p.display());
}

pub fn symlink(target: &Path, link: &Path) {
    let _ = std::fs::remove_file(link);
    std::os::unix::fs::symlink(target, link).unwrap();
}

/// Frame indices worth breaking: the first and last (outside every analysis window, never
/// decoded by the fit) and one in the middle (decoded).
pub fn spots(dir: &Path) -> [(&'static str, usize); 3] {
    let n = frame_count(dir);
    [("first", 0), ("middle", n / 2), ("last", n - 1)]
}

pub fn spot(dir: &Path, which: &str) -> usize {
    spots(dir).iter().find(|(w, _)| *w == which).unwrap().1
}

pub fn write_png_rgb16(p: &Path, w: u32, h: u32) {
    image::ImageBuffer::<image::Rgb<u16>, Vec<u16>>::new(w, h)
        .save_with_format(p, image::ImageFormat::Png)
        .unwrap();
}

pub fn write_exr_rgb(p: &Path, w: usize, h: usize, v: f32) {
    let buf: image::ImageBuffer<image::Rgb<f32>, Vec<f32>> =
        image::ImageBuffer::from_raw(w as u32, h as u32, vec![v; w * h * 3]).unwrap();
    buf.save_with_format(p, image::ImageFormat::OpenExr).unwrap();
}
