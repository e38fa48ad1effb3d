//! Cases over the commands' flags; those the command line fixes are marked `// fixed in the command line (src/cli, src/atomic.rs)`.

use crate::harness::*;

pub fn flag_cases(c: &mut Vec<Case>) {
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
    c.push(case(
        "flags/fit/tile-overflow",
        "png16",
        &format!("{FIT} --tile 4294967295,0,2,2"),
        &["--tile"],
        |_| {},
    )); // fixed in the command line (src/cli, src/atomic.rs)
    c.push(case(
        "flags/fit/out-is-input",
        "png16",
        "fit {scan} --out {scan} --force --quiet",
        &["--out"],
        |_| {},
    )); // fixed in the command line (src/cli, src/atomic.rs)
    c.push(case(
        "flags/fit/out-inside-input",
        "png16",
        "fit {scan} --out {scan}/maps --force --quiet",
        &["--out"],
        |_| {},
    )); // fixed in the command line (src/cli, src/atomic.rs)
    c.push(case(
        "flags/fit/out-under-a-file",
        "png16",
        "fit {scan} --out {scan}/capture.toml/maps --quiet",
        &["--out"],
        |_| {},
    )); // fixed in the command line (src/cli, src/atomic.rs)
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
    c.push(case(
        "flags/simulate/frames-0",
        "png16",
        &format!("{sim} --frames 0"),
        &["frames", "found 0"],
        |_| {},
    )); // fixed in the command line (src/cli, src/atomic.rs)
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
            &["--view", "side"],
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
    c.push(case(
        "flags/render/exposure-nan",
        "png16",
        &format!("{render} --exposure nan"),
        &["--exposure"],
        |_| {},
    )); // fixed in the command line (src/cli, src/atomic.rs)
    c.push(case(
        "flags/render/exposure-negative",
        "png16",
        &format!("{render} --exposure=-1"),
        &["--exposure"],
        |_| {},
    )); // fixed in the command line (src/cli, src/atomic.rs)
    c.push(case(
        "flags/render/width-0",
        "png16",
        &format!("{render} --view top --width 0"),
        &["--width"],
        |_| {},
    )); // fixed in the command line (src/cli, src/atomic.rs)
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
    c.push(case(
        "flags/export/alpha-limits",
        "png16",
        "export {maps} --gltf {out}.glb --alpha-limits nan,0.5",
        &["--alpha-limits"],
        |_| {},
    )); // fixed in the command line (src/cli, src/atomic.rs)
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
        &["<TILES>"],
        |_| {},
    ));
    c.push(case(
        "flags/calibrate/square-negative",
        "png16",
        "calibrate camera {scan}/pass0/frame_0000.png --square-mm -20 --manifest {scan}/capture.toml",
        &["--square-mm"],
        |_| {},
    )); // fixed in the command line (src/cli, src/atomic.rs)
    c.push(case(
        "flags/calibrate/overlay-before-manifest",
        "png16",
        "calibrate camera {scan}/pass0/frame_0000.png --manifest {dir}/nowhere.toml --overlay {out}.png",
        &["nowhere.toml"],
        |_| {},
    )); // fixed in the command line (src/cli, src/atomic.rs)
    c.push(case(
        "flags/export/partial-output",
        "png16",
        "export {maps} --gltf {out}.glb --maps-png {out}-png --openlime {maps}/rho_d.exr/x",
        &["openlime"],
        |_| {},
    )); // fixed in the command line (src/cli, src/atomic.rs)
}
