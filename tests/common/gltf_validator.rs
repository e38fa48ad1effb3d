//! The Khronos glTF-Validator on a GLB, where Node and npm are present (it is installed once
//! into the target's temporary folder): no error, no warning, no unused object.

use std::path::{Path, PathBuf};
use std::process::Command;

/// The Khronos validator's report on `glb`, or None when Node/npm (or the package) is missing.
pub fn khronos_validate(glb: &Path) -> Option<String> {
    let have = |c: &str| {
        Command::new(c)
            .arg("--version")
            .output()
            .is_ok_and(|o| o.status.success())
    };
    if !have("node") || !have("npm") {
        return None;
    }
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("gltf-validator");
    std::fs::create_dir_all(&dir).ok()?;
    if !dir.join("node_modules/gltf-validator").exists() {
        let ok = Command::new("npm")
            .args(["install", "--no-audit", "--no-fund", "--silent", "gltf-validator"])
            .current_dir(&dir)
            .status()
            .is_ok_and(|s| s.success());
        if !ok {
            return None;
        }
    }
    let script = dir.join("validate.js");
    std::fs::write(
        &script,
        "const v = require('gltf-validator'); const fs = require('fs');\n\
         v.validateBytes(new Uint8Array(fs.readFileSync(process.argv[2])))\n\
         .then(r => { console.log(JSON.stringify(r.issues)); process.exit(r.issues.numErrors > 0 ? 1 : 0); })\n\
         .catch(e => { console.error(String(e)); process.exit(2); });\n",
    )
    .ok()?;
    let out = Command::new("node")
        .arg(&script)
        .arg(glb)
        .current_dir(&dir)
        .output()
        .ok()?;
    let text = String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "gltf-validator reports errors: {text}");
    assert!(
        text.contains("\"numWarnings\":0") && !text.contains("UNUSED_OBJECT"),
        "gltf-validator: warnings or unused objects in {}: {text}",
        glb.display()
    );
    Some(text)
}
