//! Cases over capture.toml's camera, light and calibration: every field, and the response
//! tables (`cases_passes.rs` holds the passes, paths, laser, translucency and the file itself).

use crate::harness::*;

pub fn manifest_cases(c: &mut Vec<Case>) {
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
}
