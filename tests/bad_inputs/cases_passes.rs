//! Cases over capture.toml's passes, frame paths, laser, translucency, photographs, and the
//! manifest file itself.

use crate::harness::*;
use std::path::Path;

pub fn pass_cases(c: &mut Vec<Case>) {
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
