//! Seeded random mutations of manifests and frame headers: exit 0 or 1 only.

use crate::harness::*;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Mutex, OnceLock};
use std::time::{Duration, Instant};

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
/// count (`LLS_MUTATIONS`, 3000) and in time (`LLS_MUTATION_SECONDS`, 15 s); the count run is
/// printed.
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
    let seconds: u64 = std::env::var("LLS_MUTATION_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(15);
    let budget = Duration::from_secs(seconds);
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
