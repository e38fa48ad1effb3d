//! Cases over maps folders and tiles (render, export, view, merge, trace).

use crate::harness::*;

pub fn maps_cases(c: &mut Vec<Case>) {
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
