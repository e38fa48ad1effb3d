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

mod cases_flags;
mod cases_frames;
mod cases_manifest;
mod cases_maps;
mod cases_passes;
mod harness;
mod mutations;

use harness::*;
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

fn all_cases() -> Vec<Case> {
    let mut c = Vec::new();
    cases_manifest::manifest_cases(&mut c);
    cases_passes::pass_cases(&mut c);
    cases_frames::frame_cases(&mut c);
    cases_maps::maps_cases(&mut c);
    cases_flags::flag_cases(&mut c);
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
    let failures = Mutex::new(Vec::<String>::new());
    let threads = std::thread::available_parallelism().map_or(2, |n| n.get()) + 1;
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| loop {
                let k = next.fetch_add(1, Ordering::Relaxed);
                let Some(c) = cases.get(k) else { return };
                let d = dir.path().join(format!("case{k:03}"));
                std::fs::create_dir(&d).unwrap();
                if let Some(f) = run_case(c, &d) {
                    failures.lock().unwrap().push(f);
                }
                // A FIFO or a link loop left in the folder is harmless; the folder goes.
                let _ = std::fs::remove_dir_all(&d);
            });
        }
    });
    let failures = failures.into_inner().unwrap();
    eprintln!(
        "bad-input corpus: {} cases in {:.1} s (bases {:.1} s); {} failed",
        cases.len(),
        t.elapsed().as_secs_f64(),
        t_bases.as_secs_f64(),
        failures.len()
    );
    assert!(cases.len() >= 150, "{} cases", cases.len());
    assert!(
        failures.is_empty(),
        "{} cases failed:\n{}",
        failures.len(),
        failures.join("\n")
    );
}
