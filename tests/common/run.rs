//! Running the `lls` binary with no terminal attached (stdin closed, so prompts take their
//! defaults).

use std::process::{Command, Stdio};

/// Runs `lls args…`: whether it succeeded, and its stdout followed by its stderr.
pub fn lls(args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_lls"))
        .args(args)
        .stdin(Stdio::null())
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout).into_owned() + &String::from_utf8_lossy(&out.stderr);
    (out.status.success(), text)
}

/// Runs `lls args…`, which must succeed; its output.
pub fn ok(args: &[&str]) -> String {
    let (success, text) = lls(args);
    assert!(success, "lls {}: {text}", args.join(" "));
    text
}
