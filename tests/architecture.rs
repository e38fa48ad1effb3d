//! The architecture's invariants (`ARCHITECTURE.md`, "Invariants"), checked on the sources:
//!
//! * imports between the library's top-level modules follow the declared layers (a module uses
//!   only modules of lower layers, or the few same-layer pairs listed), so there is no cycle —
//!   also checked on its own, over every import found;
//! * the simulator never uses `tables` or `fit`, and nothing below the binary-level modules uses
//!   `simulate`;
//! * `unsafe` appears only in the files listed in [`UNSAFE_FILES`];
//! * no source file is longer than [`MAX_FILE_LINES`] lines and no function than
//!   [`MAX_FN_LINES`] lines, except those listed (with the reason) in [`LONG_FILES`] and
//!   [`LONG_FNS`].
//!
//! The binary (`src/main.rs`, `src/cli/`) is outside the layering (it may use anything) but
//! inside the size limits. Test modules (`#[cfg(test)] mod tests { … }` at the end of a file, and
//! `tests.rs` files) may use any module: `simulate::tube`'s tests compare the two independent
//! integrations of eq. 1.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The layers, lowest first. A module may use modules of lower layers only (and those of its own
/// layer listed in [`SAME_LAYER`]).
const LAYERS: &[&[&str]] = &[
    // Foundations: errors, atomic outputs, numeric helpers, the BRDF, image encoding, the allocator.
    &[
        "error", "atomic", "metrics", "filled", "brdf", "image_io", "retain", "machine",
    ],
    // What a rig hands over.
    &["capture"],
    // From the capture: per-pixel geometry, the calibration of the rig, the result type.
    &["registration", "calibrate", "maps"],
    // The fitter's reflectance tables, and beside them the virtual apparatus (which must not
    // use them: see FORBIDDEN) and the resampling of maps onto the object's plane.
    &["tables", "simulate", "rectify"],
    &["fit"],
    // Consumers of the maps and of the fit.
    &["render", "export", "view", "plot", "evaluate", "inspect"],
    // Whole runs: the demo and the benchmark (which use the simulator and the fitter together),
    // and the rig's own program (`lls capture`: the stage, the camera, the virtual apparatus),
    // and the Slurm plans of many captures (`lls plan`).
    &["bench", "demo", "rig", "plan"],
];

/// Same-layer imports that are allowed (user → used).
const SAME_LAYER: &[(&str, &str)] = &[("evaluate", "render"), ("inspect", "plot")];

/// Imports that are never allowed, whatever the layers say (user → used).
const FORBIDDEN: &[(&str, &str)] = &[
    // Two independent integrations of eq. 1 check each other.
    ("simulate", "tables"),
    ("simulate", "fit"),
    ("tables", "simulate"),
    ("fit", "simulate"),
];

/// Files that may contain `unsafe` (paths under `src/`), and why.
const UNSAFE_FILES: &[(&str, &str)] = &[
    (
        "fit/accumulate/kernel.rs",
        "calls the AVX-512 / AVX2 compilations of the per-frame update after checking the CPU",
    ),
    (
        "tables/cylinder.rs",
        "calls the AVX-512 / AVX2 compilations of the α loop after checking the CPU",
    ),
    (
        "simulate/ward_line.rs",
        "calls the AVX-512 / AVX2 compilations of the simulator's lobe sum after checking the CPU",
    ),
    (
        "simulate/tube_scan.rs",
        "calls the AVX-512 / AVX2 compilations of the simulator's lobe scan after checking the CPU",
    ),
    (
        "retain.rs",
        "the `lls` binary's global allocator (cargo feature `retain`): GlobalAlloc is an unsafe trait",
    ),
];

/// Longest file, in lines.
const MAX_FILE_LINES: usize = 600;
/// Longest function, in lines (signature to closing brace).
const MAX_FN_LINES: usize = 80;

/// Files allowed over [`MAX_FILE_LINES`] (paths under `src/` or `tests/`), and why.
const LONG_FILES: &[(&str, &str)] = &[];

/// Functions allowed over [`MAX_FN_LINES`] (`path::name`), and why.
const LONG_FNS: &[(&str, &str)] = &[];

/// The checkout checked: this one, or the one `LLS_ARCH_ROOT` names (to check another branch's
/// sources with this test: `LLS_ARCH_ROOT=../other cargo test --test architecture`).
fn root_dir() -> PathBuf {
    std::env::var_os("LLS_ARCH_ROOT").map_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")), PathBuf::from)
}

fn src_dir() -> PathBuf {
    root_dir().join("src")
}

/// Every `.rs` file under `dir`, as (path relative to `dir` with `/`, contents).
fn sources(dir: &Path) -> Vec<(String, String)> {
    fn walk(root: &Path, dir: &Path, out: &mut Vec<(String, String)>) {
        let mut entries: Vec<_> = std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().path()).collect();
        entries.sort();
        for p in entries {
            if p.is_dir() {
                walk(root, &p, out);
            } else if p.extension().is_some_and(|e| e == "rs") {
                let rel = p.strip_prefix(root).unwrap().to_string_lossy().replace('\\', "/");
                out.push((rel, std::fs::read_to_string(&p).unwrap()));
            }
        }
    }
    let mut out = Vec::new();
    walk(dir, dir, &mut out);
    out
}

/// The top-level module a library file belongs to (None: the binary or the crate root).
fn top_module(rel: &str) -> Option<&str> {
    let first = rel.split('/').next().unwrap();
    let name = first.strip_suffix(".rs").unwrap_or(first);
    match name {
        "main" | "lib" | "cli" => None,
        _ => Some(name),
    }
}

/// The code of a file without its trailing test module, its comments and its string literals
/// (so that neither a doc comment's `crate::x` nor a message counts as an import).
fn code_of(text: &str) -> String {
    let text = match text.find("#[cfg(test)]\nmod tests {") {
        Some(i) => &text[..i],
        None => text,
    };
    strip_comments_and_strings(text)
}

fn strip_comments_and_strings(text: &str) -> String {
    let b = text.as_bytes();
    let mut out = String::with_capacity(text.len());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'/' && b.get(i + 1) == Some(&b'/') {
            while i < b.len() && b[i] != b'\n' {
                i += 1;
            }
        } else if b[i] == b'/' && b.get(i + 1) == Some(&b'*') {
            i += 2;
            while i + 1 < b.len() && !(b[i] == b'*' && b[i + 1] == b'/') {
                i += 1;
            }
            i += 2;
        } else if b[i] == b'"' {
            // A string literal (raw strings `r"…"`/`r#"…"#` too: their bodies hold no `"#`).
            let raw_hashes = raw_prefix(b, i);
            i += 1;
            loop {
                if i >= b.len() {
                    break;
                }
                if raw_hashes.is_none() && b[i] == b'\\' {
                    i += 2;
                    continue;
                }
                if b[i] == b'"' {
                    let h = raw_hashes.unwrap_or(0);
                    if b[i + 1..].iter().take(h).all(|&c| c == b'#') {
                        i += 1 + h;
                        break;
                    }
                }
                i += 1;
            }
            out.push_str("\"\"");
        } else if b[i] == b'\'' && b.get(i + 2) == Some(&b'\'') {
            // A one-byte char literal such as '{' or '"'.
            out.push_str("' '");
            i += 3;
        } else if b[i] == b'\'' && b.get(i + 1) == Some(&b'\\') {
            // An escaped char literal such as '\'' or '\n'.
            let end = b[i + 2..]
                .iter()
                .position(|&c| c == b'\'')
                .map_or(b.len(), |p| i + 3 + p);
            out.push_str("' '");
            i = end;
        } else {
            let ch = text[i..].chars().next().unwrap();
            out.push(ch);
            i += ch.len_utf8();
        }
    }
    out
}

/// `Some(n)` when the `"` at `i` opens a raw string `r#…#"` with n hashes.
fn raw_prefix(b: &[u8], i: usize) -> Option<usize> {
    let mut j = i;
    let mut hashes = 0;
    while j > 0 && b[j - 1] == b'#' {
        hashes += 1;
        j -= 1;
    }
    (j > 0 && b[j - 1] == b'r' && (j < 2 || !b[j - 2].is_ascii_alphanumeric())).then_some(hashes)
}

/// The top-level modules `code` names through `crate::` (paths and `use crate::{…}` groups).
fn used_modules(code: &str, modules: &BTreeSet<String>) -> BTreeSet<String> {
    let mut used = BTreeSet::new();
    let mut rest = code;
    while let Some(i) = rest.find("crate::") {
        rest = &rest[i + "crate::".len()..];
        if let Some(group) = rest.strip_prefix('{') {
            // `crate::{a::x, b, c::{y, z}}`: the first segment of each top-level entry.
            let mut depth = 0;
            let mut entry_start = true;
            let mut word = String::new();
            for c in group.chars() {
                match c {
                    '{' => depth += 1,
                    '}' if depth == 0 => break,
                    '}' => depth -= 1,
                    ',' if depth == 0 => entry_start = true,
                    c if c.is_alphanumeric() || c == '_' => {
                        if entry_start {
                            word.push(c);
                        }
                        continue;
                    }
                    _ => {}
                }
                if !word.is_empty() {
                    if modules.contains(&word) {
                        used.insert(word.clone());
                    }
                    word.clear();
                    entry_start = c == ',' && depth == 0;
                }
            }
            if modules.contains(&word) {
                used.insert(word);
            }
        } else {
            let name: String = rest.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
            if modules.contains(&name) {
                used.insert(name);
            }
        }
    }
    used
}

/// The library's top-level modules, from `src/`.
fn library_modules(files: &[(String, String)]) -> BTreeSet<String> {
    files
        .iter()
        .filter_map(|(rel, _)| top_module(rel))
        .map(String::from)
        .collect()
}

/// user → used → the files that import it.
fn import_graph(files: &[(String, String)]) -> BTreeMap<String, BTreeMap<String, Vec<String>>> {
    let modules = library_modules(files);
    let mut graph: BTreeMap<String, BTreeMap<String, Vec<String>>> = BTreeMap::new();
    for (rel, text) in files {
        let Some(user) = top_module(rel) else { continue };
        if rel.ends_with("/tests.rs") {
            continue;
        }
        for used in used_modules(&code_of(text), &modules) {
            if used != user {
                graph
                    .entry(user.to_string())
                    .or_default()
                    .entry(used)
                    .or_default()
                    .push(rel.clone());
            }
        }
    }
    graph
}

fn layer_of(module: &str) -> Option<usize> {
    LAYERS.iter().position(|l| l.contains(&module))
}

/// What is wrong with the imports: layer breaches, forbidden imports, unlisted modules.
fn layering_problems(
    graph: &BTreeMap<String, BTreeMap<String, Vec<String>>>,
    modules: &BTreeSet<String>,
) -> Vec<String> {
    let mut problems = Vec::new();
    for m in modules {
        if layer_of(m).is_none() {
            problems.push(format!(
                "module `{m}` is in no layer: add it to LAYERS (and ARCHITECTURE.md)"
            ));
        }
    }
    for (user, uses) in graph {
        for (used, files) in uses {
            let why = if FORBIDDEN.contains(&(user.as_str(), used.as_str())) {
                Some("a forbidden import")
            } else {
                match (layer_of(user), layer_of(used)) {
                    (Some(a), Some(b)) if b > a => Some("against the layers (a higher layer)"),
                    (Some(a), Some(b)) if a == b && !SAME_LAYER.contains(&(user.as_str(), used.as_str())) => {
                        Some("within a layer, not listed in SAME_LAYER")
                    }
                    _ => None,
                }
            };
            if let Some(why) = why {
                problems.push(format!("`{user}` uses `{used}` ({why}) in {}", files.join(", ")));
            }
        }
    }
    problems
}

/// One cycle of the graph, if there is one (as the modules along it).
fn find_cycle(graph: &BTreeMap<String, BTreeMap<String, Vec<String>>>) -> Option<Vec<String>> {
    fn visit(
        m: &str,
        graph: &BTreeMap<String, BTreeMap<String, Vec<String>>>,
        state: &mut BTreeMap<String, u8>,
        stack: &mut Vec<String>,
    ) -> Option<Vec<String>> {
        state.insert(m.to_string(), 1);
        stack.push(m.to_string());
        for next in graph.get(m).into_iter().flat_map(|u| u.keys()) {
            match state.get(next.as_str()).copied() {
                Some(1) => {
                    let at = stack.iter().position(|s| s == next).unwrap();
                    let mut cycle = stack[at..].to_vec();
                    cycle.push(next.clone());
                    return Some(cycle);
                }
                Some(_) => {}
                None => {
                    if let Some(c) = visit(next, graph, state, stack) {
                        return Some(c);
                    }
                }
            }
        }
        stack.pop();
        state.insert(m.to_string(), 2);
        None
    }
    let mut state = BTreeMap::new();
    for m in graph.keys() {
        if !state.contains_key(m.as_str()) {
            if let Some(c) = visit(m, graph, &mut state, &mut Vec::new()) {
                return Some(c);
            }
        }
    }
    None
}

#[test]
fn imports_follow_the_layers() {
    let files = sources(&src_dir());
    let graph = import_graph(&files);
    let problems = layering_problems(&graph, &library_modules(&files));
    assert!(
        problems.is_empty(),
        "imports against ARCHITECTURE.md:\n{}",
        problems.join("\n")
    );
}

#[test]
fn no_cycle_between_top_level_modules() {
    let graph = import_graph(&sources(&src_dir()));
    if let Some(cycle) = find_cycle(&graph) {
        panic!("a cycle between top-level modules: {}", cycle.join(" → "));
    }
}

#[test]
fn unsafe_only_in_the_listed_files() {
    let listed: BTreeSet<&str> = UNSAFE_FILES.iter().map(|f| f.0).collect();
    let mut found = BTreeSet::new();
    let mut outside = Vec::new();
    for (rel, text) in sources(&src_dir()) {
        let code = strip_comments_and_strings(&text);
        let has = code
            .split(|c: char| !(c.is_alphanumeric() || c == '_'))
            .any(|w| w == "unsafe" || w == "unsafe_code");
        let allows = code.contains("allow(unsafe_code)");
        if has && rel != "lib.rs" {
            found.insert(rel.clone());
            if !listed.contains(rel.as_str()) {
                outside.push(rel);
            }
        } else if allows {
            outside.push(rel);
        }
    }
    assert!(outside.is_empty(), "`unsafe` outside UNSAFE_FILES: {outside:?}");
    let stale: Vec<_> = listed.iter().filter(|f| !found.contains(**f)).collect();
    assert!(stale.is_empty(), "UNSAFE_FILES lists files without `unsafe`: {stale:?}");
    // The crate root denies it everywhere else.
    let lib = std::fs::read_to_string(src_dir().join("lib.rs")).unwrap();
    assert!(lib.contains("#![deny(unsafe_code)]"));
}

/// Every function of `text` (outside a trailing test module) as (name, first line, lines).
/// Functions are found by their `fn` line and end at the first `}` line at the same indentation
/// (rustfmt's layout).
fn functions(text: &str) -> Vec<(String, usize, usize)> {
    let text = match text.find("#[cfg(test)]\nmod tests {") {
        Some(i) => &text[..i],
        None => text,
    };
    let lines: Vec<&str> = text.lines().collect();
    let mut out = Vec::new();
    for (i, line) in lines.iter().enumerate() {
        let trimmed = line.trim_start();
        let indent = &line[..line.len() - trimmed.len()];
        let mut is_fn = false;
        for w in trimmed.split_whitespace() {
            match w {
                "pub" | "const" | "unsafe" | "async" | "extern" | "\"C\"" | "default" => continue,
                w if w.starts_with("pub(") => continue,
                "fn" => is_fn = true,
                _ => {}
            }
            break;
        }
        if !is_fn {
            continue;
        }
        let name: String = trimmed
            .split("fn ")
            .nth(1)
            .unwrap_or("")
            .chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_')
            .collect();
        // The signature ends at a line ending in `{` (a body) or `;` (a declaration).
        let Some(open) = (i..lines.len()).find(|&j| {
            let l = lines[j].trim_end();
            l.ends_with('{') || l.ends_with(';') || l.ends_with('}')
        }) else {
            continue;
        };
        let l = lines[open].trim_end();
        if l.ends_with(';') || l.ends_with('}') {
            continue;
        }
        let close = format!("{indent}}}");
        if let Some(end) = (open + 1..lines.len()).find(|&j| lines[j] == close) {
            out.push((name, i + 1, end - i + 1));
        }
    }
    out
}

#[test]
fn files_and_functions_fit_in_a_head() {
    let root = root_dir();
    let mut files: Vec<(String, String)> = sources(&src_dir());
    files.extend(
        sources(&root.join("tests"))
            .into_iter()
            .map(|(rel, t)| (format!("tests/{rel}"), t)),
    );
    let long_files: BTreeSet<&str> = LONG_FILES.iter().map(|f| f.0).collect();
    let long_fns: BTreeSet<&str> = LONG_FNS.iter().map(|f| f.0).collect();
    let mut problems = Vec::new();
    let (mut seen_files, mut seen_fns) = (BTreeSet::new(), BTreeSet::new());
    for (rel, text) in &files {
        let n = text.lines().count();
        if n > MAX_FILE_LINES {
            seen_files.insert(rel.clone());
            if !long_files.contains(rel.as_str()) {
                problems.push(format!("{rel}: {n} lines (at most {MAX_FILE_LINES})"));
            }
        }
        if rel.starts_with("tests/") {
            continue;
        }
        for (name, line, len) in functions(text) {
            let key = format!("{rel}::{name}");
            if len > MAX_FN_LINES {
                seen_fns.insert(key.clone());
                if !long_fns.contains(key.as_str()) {
                    problems.push(format!(
                        "{rel}:{line}: fn {name} has {len} lines (at most {MAX_FN_LINES})"
                    ));
                }
            }
        }
    }
    for f in &long_files {
        if !seen_files.contains(*f) {
            problems.push(format!("LONG_FILES lists {f}, which is no longer long: remove it"));
        }
    }
    for f in &long_fns {
        if !seen_fns.contains(*f) {
            problems.push(format!("LONG_FNS lists {f}, which is no longer long: remove it"));
        }
    }
    assert!(problems.is_empty(), "size limits:\n{}", problems.join("\n"));
}

/// The checks themselves catch what they are meant to (on sources written here).
#[test]
fn the_checks_catch_violations() {
    let modules: BTreeSet<String> = ["tables", "inspect", "fit", "simulate", "capture"]
        .map(String::from)
        .into();
    let code = "use crate::{capture::Pass, inspect::alpha_index};\nfn f() { crate::fit::run(); }\n\
                // crate::simulate in a comment\nconst S: &str = \"crate::simulate\";";
    let used = used_modules(&strip_comments_and_strings(code), &modules);
    assert_eq!(used, ["capture", "fit", "inspect"].map(String::from).into());

    let files: Vec<(String, String)> = vec![
        ("tables/normal.rs".into(), "use crate::inspect::alpha_index;".into()),
        ("inspect.rs".into(), "use crate::fit::run::check;".into()),
        ("fit/run.rs".into(), "use crate::tables::TableSet;".into()),
        ("simulate/fast.rs".into(), "use crate::tables::TableSet;".into()),
    ];
    let graph = import_graph(&files);
    assert!(find_cycle(&graph).is_some());
    let problems = layering_problems(&graph, &library_modules(&files));
    assert!(
        problems.iter().any(|p| p.starts_with("`tables` uses `inspect`")),
        "{problems:?}"
    );
    assert!(
        problems
            .iter()
            .any(|p| p.starts_with("`simulate` uses `tables` (a forbidden")),
        "{problems:?}"
    );

    let long = format!("fn long() {{\n{}}}\nfn short() {{\n}}\n", "    x();\n".repeat(90));
    let f = functions(&long);
    assert_eq!(f, vec![("long".to_string(), 1, 92), ("short".to_string(), 93, 2)]);
}

/// The end-to-end tests are one binary (`autotests = false`): a file of `tests/` that
/// `tests/e2e.rs` does not declare would never run. Every `tests/*.rs` file but the root is one
/// of its modules, and every module it declares is a file.
#[test]
fn every_test_file_is_a_module_of_the_e2e_binary() {
    let tests = root_dir().join("tests");
    let root = std::fs::read_to_string(tests.join("e2e.rs")).unwrap();
    let declared: BTreeSet<String> = root
        .lines()
        .filter_map(|l| l.trim().strip_prefix("mod ")?.strip_suffix(';'))
        .map(String::from)
        .collect();
    let files: BTreeSet<String> = std::fs::read_dir(&tests)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "rs"))
        .map(|p| p.file_stem().unwrap().to_string_lossy().into_owned())
        .filter(|name| name != "e2e")
        .collect();
    let dirs_with_mod = |name: &String| tests.join(name).join("mod.rs").is_file();
    let undeclared: Vec<String> = files.difference(&declared).map(|n| format!("tests/{n}.rs")).collect();
    let missing: Vec<_> = declared
        .iter()
        .filter(|m| !files.contains(*m) && !dirs_with_mod(m))
        .collect();
    assert!(
        undeclared.is_empty(),
        "tests/{undeclared:?}.rs: not declared in tests/e2e.rs (never run)"
    );
    assert!(
        missing.is_empty(),
        "tests/e2e.rs declares {missing:?}, which are not files"
    );
}
