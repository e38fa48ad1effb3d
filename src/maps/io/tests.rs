//! Round trips of the maps folder, its errors, and the previews' encoding.

use super::*;
use crate::capture::{Camera, Intrinsics};
use crate::image_io::{srgb_encode, to_u8};
use crate::maps::mask;
use crate::Vec3;

fn sample_maps(w: usize, h: usize) -> Maps {
    let k = Intrinsics {
        width: w as u32,
        height: h as u32,
        focal_px: 40.0,
        principal_point_px: [w as f64 / 2.0, h as f64 / 2.0],
    };
    let camera = Camera::tilted(k, Vec3::zeros(), 600.0, 55.0);
    let n = w * h;
    let f = |k: usize, c: usize| ((k * 7 + c * 13) % 17) as f32 / 16.0 + 1e-7 * k as f32;
    let rgb = |o: usize| {
        (0..n)
            .map(|k| [f(k + o, 0), f(k + o, 1), f(k + o, 2)])
            .collect::<Vec<_>>()
    };
    let mut material = MaterialMaps::new(w, h);
    material.rho_d = rgb(0);
    material.rho_s = rgb(3);
    material.alpha = (0..n).map(|k| 0.01 + f(k, 1) * 0.4).collect();
    let normal = (0..n)
        .map(|k| {
            let v = Vec3::new(f(k, 0) as f64 - 0.5, 1.0, f(k, 2) as f64 - 0.5).normalize();
            [v.x as f32, v.y as f32, v.z as f32]
        })
        .collect();
    Maps {
        material,
        residual: (0..n).map(|k| f(k, 2) * 0.01).collect(),
        mask: (0..n).map(|k| [0, 1, 2, 4, 8, 16, 3, 24, 0, 0][k % 10]).collect(),
        displacement_mm: Some((0..n).map(|k| f(k, 1) - 0.3).collect()),
        normal: Some(normal),
        translucency: Some(rgb(5)),
        camera,
        source: "captures/test \"quoted\"".into(),
        tile: None,
        rectified: None,
        model: crate::brdf::Model::Ward,
        uncertainty: None,
        second_lobe: None,
    }
}

fn assert_same(a: &Maps, b: &Maps) {
    assert_eq!(a.material, b.material);
    assert_eq!(a.residual, b.residual);
    assert_eq!(a.mask, b.mask);
    assert_eq!(a.displacement_mm, b.displacement_mm);
    assert_eq!(a.normal, b.normal);
    assert_eq!(a.translucency, b.translucency);
    assert_eq!(a.camera, b.camera);
    assert_eq!(a.source, b.source);
    assert_eq!(a.rectified, b.rectified);
}

#[test]
fn roundtrip_keeps_the_rectified_grid() {
    let dir = tempfile::tempdir().unwrap();
    let mut maps = sample_maps(6, 4);
    maps.rectified = Some(crate::maps::Rectified {
        mm_per_px: 0.125,
        x0_mm: -3.0,
        z0_mm: 2.5,
    });
    write_maps(dir.path(), &maps).unwrap();
    let back = read_maps(dir.path()).unwrap();
    assert_same(&maps, &back);
    let text = std::fs::read_to_string(dir.path().join("maps.toml")).unwrap();
    assert!(
        text.contains("[rectified]") && text.contains("region_mm = [-3.0, 2.5, -2.25, 3.0]"),
        "{text}"
    );
    assert_eq!(
        back.surface_point(1, 0).unwrap(),
        crate::maps::Rectified::texel_point(
            &maps.rectified.unwrap(),
            1,
            0,
            back.displacement_mm.as_ref().unwrap()[1] as f64
        )
    );
}

#[test]
fn roundtrip_with_all_optional_maps() {
    let dir = tempfile::tempdir().unwrap();
    let maps = sample_maps(7, 5);
    write_maps(dir.path(), &maps).unwrap();
    for f in [
        "maps.toml",
        "rho_d.exr",
        "mask.png",
        "normal_tangent.png",
        "surface.ply",
        "translucency.exr",
        "displacement.exr",
    ] {
        assert!(dir.path().join(f).is_file(), "{f} missing");
    }
    let back = read_maps(dir.path()).unwrap();
    assert_same(&maps, &back);
    // No temp files are left behind.
    let stray: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .filter(|n| n.starts_with('.'))
        .collect();
    assert!(stray.is_empty(), "{stray:?}");
}

#[test]
fn roundtrip_without_optional_maps() {
    let dir = tempfile::tempdir().unwrap();
    let mut maps = sample_maps(4, 3);
    maps.displacement_mm = None;
    maps.normal = None;
    maps.translucency = None;
    write_maps(dir.path(), &maps).unwrap();
    assert!(!dir.path().join("normal_tangent.png").exists());
    assert!(!dir.path().join("surface.ply").exists());
    let back = read_maps(dir.path()).unwrap();
    assert_same(&maps, &back);
}

#[test]
fn missing_file_and_size_mismatch_name_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let maps = sample_maps(7, 5);
    write_maps(dir.path(), &maps).unwrap();
    std::fs::remove_file(dir.path().join("alpha.exr")).unwrap();
    let e = read_maps(dir.path()).unwrap_err().to_string();
    assert!(e.contains("alpha.exr") && e.contains("not found"), "{e}");

    write_gray_exr(&dir.path().join("alpha.exr"), 3, 2, &[0.0; 6]).unwrap();
    let e = read_maps(dir.path()).unwrap_err().to_string();
    assert!(e.contains("alpha.exr") && e.contains("3×2"), "{e}");

    std::fs::write(dir.path().join("alpha.exr"), b"garbage").unwrap();
    let e = read_maps(dir.path()).unwrap_err().to_string();
    assert!(e.contains("alpha.exr"), "{e}");

    let empty = tempfile::tempdir().unwrap();
    let e = read_maps(empty.path()).unwrap_err().to_string();
    assert!(e.contains("maps.toml"), "{e}");
}

#[test]
fn inconsistent_maps_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let mut maps = sample_maps(7, 5);
    maps.residual.pop();
    let e = write_maps(dir.path(), &maps).unwrap_err().to_string();
    assert!(e.contains("residual.exr"), "{e}");
    assert!(write_rgb_exr(&dir.path().join("x.exr"), 2, 2, &[[0.0; 3]; 3]).is_err());
    assert!(write_png_srgb(&dir.path().join("x.png"), 0, 0, &[], 1.0).is_err());
}

#[test]
fn previews_encode_as_documented() {
    let dir = tempfile::tempdir().unwrap();
    let mut maps = sample_maps(7, 5);
    maps.normal.as_mut().unwrap()[0] = [0.0, 1.0, 0.0];
    maps.mask[1] = mask::NO_SIGNAL | mask::NO_SURFACE;
    write_maps(dir.path(), &maps).unwrap();
    let n = image::open(dir.path().join("normal_tangent.png")).unwrap().into_rgb8();
    assert_eq!(n.get_pixel(0, 0).0, [128, 128, 255]);
    let m = image::open(dir.path().join("mask.png")).unwrap().into_rgb8();
    assert_eq!(m.get_pixel(0, 0).0, [255, 255, 255]);
    assert_eq!(m.get_pixel(1, 0).0, mask_colour(mask::NO_SIGNAL));
    let text = std::fs::read_to_string(dir.path().join("maps.toml")).unwrap();
    assert!(
        text.contains("format = \"lls-maps\"") && text.contains("rho_d_scale"),
        "{text}"
    );
    assert_eq!(to_u8(srgb_encode(1.0)), 255);
    assert_eq!(to_u8(srgb_encode(0.214_041_14)), 128);
}

/// `maps.toml` lists every file of the folder (the mesh included) and names every mask bit the
/// mask module defines, informational ones marked valid.
#[test]
fn manifest_lists_every_file_and_every_mask_bit() {
    let dir = tempfile::tempdir().unwrap();
    write_maps(dir.path(), &sample_maps(7, 5)).unwrap();
    let text = std::fs::read_to_string(dir.path().join(MANIFEST)).unwrap();
    let man: Manifest = toml::from_str(&text).unwrap();
    let mut listed = man.files.clone();
    listed.sort();
    let mut present: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .filter(|n| n != MANIFEST)
        .collect();
    present.sort();
    assert_eq!(listed, present);
    let described = &man.units["mask"];
    let mut named = 0u32;
    for k in 0..32 {
        let b = 1u32 << k;
        if let Some(name) = mask::describe(b).first() {
            let note = if mask::is_valid(b) { " (still valid)" } else { "" };
            assert!(described.contains(&format!("{b} {name}{note}")), "{described}");
            named |= b;
        }
    }
    assert_eq!(
        named,
        mask::INVALID | mask::NO_SPECULAR | mask::CENSORED | mask::TWO_LOBES | mask::LASER_EDGE,
        "every bit has a name"
    );
    assert!(described.contains("64 censored (still valid)"), "{described}");
    assert!(described.contains("32 no laser"), "{described}");
    assert_eq!(mask_colour(mask::NO_LASER), [0, 150, 150]);
}
