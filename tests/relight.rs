//! Relighting and export end to end (paper §9), on small maps built in memory and written with
//! `maps::io` (no simulator): `lls render` with environments, directional lights and the top
//! view; `lls export` to glTF (read back with the `gltf` crate and, when Node is present, the
//! Khronos validator), 16-bit PNGs and TIFFs and an OpenLIME package (its DeepZoom tile tree
//! against OpenLIME's layout: `src/export/openlime.rs`'s tests).

use crate::common;

use common::fixtures;
use common::gltf_validator::khronos_validate;
use lls::maps::{Maps, MaterialMaps};
use lls::Vec3;
use std::path::{Path, PathBuf};
use std::process::Command;

const W: usize = 40;
const H: usize = 30;

fn lls(args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_lls")).args(args).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    (out.status.success(), text)
}

/// Two materials (left: diffuse, right: glossy), a gentle bump in the normals and displacement,
/// translucency 0.17/0.14/0.09 (the paper's vellum).
fn test_maps(with_extras: bool) -> Maps {
    let n = W * H;
    let mut m = MaterialMaps::new(W, H);
    let mut normal = Vec::with_capacity(n);
    let mut disp = Vec::with_capacity(n);
    for k in 0..n {
        let (i, j) = (k % W, k / W);
        let glossy = i >= W / 2;
        m.rho_d[k] = if glossy { [0.1, 0.2, 0.6] } else { [0.7, 0.5, 0.3] };
        m.rho_s[k] = if glossy { [0.3; 3] } else { [0.0; 3] };
        m.alpha[k] = if glossy { 0.08 } else { 0.2 };
        let t = (i as f32 / W as f32 - 0.5) * 0.4;
        normal.push({
            let v = Vec3::new(t as f64, 1.0, 0.1 * (j as f64 / H as f64 - 0.5)).normalize();
            [v.x as f32, v.y as f32, v.z as f32]
        });
        disp.push(0.5 * (i as f32 / W as f32));
    }
    let mut maps = fixtures::maps(m, fixtures::camera(W, H, 120.0, 30.0), "tests/relight.rs");
    maps.residual = vec![0.001; n];
    maps.mask = (0..n).map(|k| if k == 0 { 8 } else { 0 }).collect();
    maps.displacement_mm = with_extras.then_some(disp);
    maps.normal = with_extras.then_some(normal);
    maps.translucency = with_extras.then(|| vec![[0.17, 0.14, 0.09]; n]);
    maps
}

fn write(maps: &Maps, dir: &Path) -> PathBuf {
    let p = dir.join("maps");
    std::fs::create_dir_all(&p).unwrap();
    lls::maps::io::write_maps(&p, maps).unwrap();
    p
}

fn read_exr(p: &Path) -> image::Rgb32FImage {
    image::open(p).unwrap().into_rgb32f()
}

#[test]
fn render_environment_lights_and_views() {
    let d = tempfile::tempdir().unwrap();
    let maps = write(&test_maps(true), d.path());
    let m = maps.to_str().unwrap();
    let out = |n: &str| d.path().join(n).to_str().unwrap().to_string();

    // Built-in sky, both views, PNG and EXR.
    let (ok, t) = lls(&["render", m, "--env", "sky", "--out", &out("sky.exr")]);
    assert!(ok, "{t}");
    let (ok, t) = lls(&[
        "render",
        m,
        "--env",
        "builtin",
        "--view",
        "top",
        "--width",
        "64",
        "--out",
        &out("top.png"),
    ]);
    assert!(ok, "{t}");
    assert_eq!(image::open(out("top.png")).unwrap().width(), 64);
    let sky = read_exr(Path::new(&out("sky.exr")));
    assert_eq!((sky.width() as usize, sky.height() as usize), (W, H));
    assert!(sky.pixels().all(|p| p.0.iter().all(|v| v.is_finite() && *v >= 0.0)));
    assert!(sky.pixels().any(|p| p.0[0] > 0.05));

    // A constant .hdr environment: opaque diffuse maps render to ρ_d·L (within 1 %).
    let l = 0.8f32;
    let hdr = d.path().join("const.hdr");
    let px = vec![image::Rgb([l; 3]); 64 * 32];
    let f = std::fs::File::create(&hdr).unwrap();
    image::codecs::hdr::HdrEncoder::new(f).encode(&px, 64, 32).unwrap();
    let mut flat = test_maps(false);
    flat.material.rho_s = vec![[0.0; 3]; W * H];
    let d2 = tempfile::tempdir().unwrap();
    let fm = write(&flat, d2.path());
    let (ok, t) = lls(&[
        "render",
        fm.to_str().unwrap(),
        "--env",
        hdr.to_str().unwrap(),
        "--out",
        &out("const.exr"),
    ]);
    assert!(ok, "{t}");
    let img = read_exr(Path::new(&out("const.exr")));
    let lq = image::open(&hdr).unwrap().into_rgb32f().get_pixel(0, 0).0[0]; // RGBE-quantised L
    for (k, p) in img.pixels().enumerate() {
        for c in 0..3 {
            let expect = flat.material.rho_d[k][c] * lq;
            assert!(
                (p.0[c] - expect).abs() < 0.01 * expect,
                "pixel {k}: {} vs {expect}",
                p.0[c]
            );
        }
    }

    // Directional and point lights together; a light from below shows only the transmission.
    let (ok, t) = lls(&[
        "render",
        m,
        "--dir-light",
        "0.2,1,0.3,2",
        "--point-light",
        "50,200,100",
        "--out",
        &out("lights.exr"),
    ]);
    assert!(ok, "{t}");
    let (ok, t) = lls(&["render", m, "--dir-light", "0,-1,0,3", "--out", &out("below.exr")]);
    assert!(ok, "{t}");
    let below = read_exr(Path::new(&out("below.exr")));
    let p = below.get_pixel(5, 5).0;
    let mx = test_maps(true);
    let n = mx.normal.as_ref().unwrap()[5 * W + 5];
    let expect = 0.17 * 3.0 * n[1] / std::f32::consts::PI;
    assert!((p[0] - expect).abs() < 1e-3 * expect, "{} vs {expect}", p[0]);

    // Errors name the flag or file; nothing is overwritten without --force.
    let (ok, t) = lls(&["render", m, "--out", &out("x.exr")]);
    assert!(!ok && t.contains("--point-light"), "{t}");
    let (ok, t) = lls(&["render", m, "--env", "nope.jpg", "--out", &out("x.exr")]);
    assert!(!ok && t.contains("nope.jpg"), "{t}");
    let (ok, t) = lls(&["render", m, "--env", "missing.hdr", "--out", &out("x.exr")]);
    assert!(!ok && t.contains("missing.hdr"), "{t}");
    let (ok, t) = lls(&["render", m, "--env", "sky", "--view", "side", "--out", &out("x.exr")]);
    assert!(!ok && t.contains("view"), "{t}");
    let (ok, t) = lls(&["render", m, "--env", "sky", "--out", &out("sky.exr")]);
    assert!(!ok && t.contains("--force"), "{t}");
    let (ok, t) = lls(&["render", m, "--env", "sky", "--out", &out("sky.exr"), "--force"]);
    assert!(ok, "{t}");
}

/// The RGBA pixel (i, j) of the glTF image named `name`.
fn gltf_texel(g: &gltf::Gltf, name: &str, i: u32, j: u32) -> [u8; 4] {
    let blob = g.blob.as_ref().unwrap();
    let img = g
        .images()
        .find(|im| im.name() == Some(name))
        .unwrap_or_else(|| panic!("{name}"));
    let gltf::image::Source::View { view, .. } = img.source() else {
        panic!("image not embedded")
    };
    let data = &blob[view.offset()..view.offset() + view.length()];
    image::load_from_memory(data).unwrap().into_rgba8().get_pixel(i, j).0
}

/// A flat capture's glTF: no normal texture and no TANGENT accessor at all (valid, nothing
/// unused); pixels without a lobe (ρ_s = 0, or the fit's "diffuse only" bit) are exported as
/// roughness 1 with specular strength 0, glossy ones keep roughness √α and strength 1.
#[test]
fn gltf_of_a_flat_capture_and_pixels_without_a_lobe() {
    let d = tempfile::tempdir().unwrap();
    let mut maps = test_maps(false);
    // A glossy pixel the fit marked "diffuse only": no lobe, whatever ρ_s and α say.
    let flagged = W - 1;
    maps.mask[flagged] = lls::maps::mask::NO_SPECULAR;
    let mdir = write(&maps, d.path());
    let glb = d.path().join("flat.glb");
    let (ok, t) = lls(&["export", mdir.to_str().unwrap(), "--gltf", glb.to_str().unwrap()]);
    assert!(ok, "{t}");
    let g = gltf::Gltf::from_slice(&std::fs::read(&glb).unwrap()).unwrap();
    let prim = g.meshes().next().unwrap().primitives().next().unwrap();
    assert!(prim.get(&gltf::Semantic::Tangents).is_none());
    assert!(prim.material().normal_texture().is_none());
    assert_eq!(g.accessors().count(), 4, "positions, normals, UVs, indices");
    let spec = prim.material().specular().expect("KHR_materials_specular");
    assert!(spec.specular_texture().is_some() && spec.specular_color_texture().is_some());
    // Left half: ρ_s = 0 (α 0.2); pixel (W − 1, 0): flagged; (W − 1, 1): glossy, α = 0.08.
    for (i, j, roughness, strength) in [
        (0, 5, 255, 0),
        (flagged as u32, 0, 255, 0),
        ((W - 1) as u32, 1, (0.08f32.sqrt() * 255.0).round() as u8, 255),
    ] {
        assert_eq!(gltf_texel(&g, "metallicRoughness", i, j)[1], roughness, "({i}, {j})");
        assert_eq!(gltf_texel(&g, "specular", i, j)[3], strength, "({i}, {j})");
    }
    match khronos_validate(&glb) {
        Some(report) => println!("gltf-validator (flat): no errors, warnings or unused objects: {report}"),
        None => println!("gltf-validator check skipped: node/npm or the gltf-validator package unavailable"),
    }
}

#[test]
fn export_gltf_pngs_openlime() {
    let d = tempfile::tempdir().unwrap();
    let maps = test_maps(true);
    let mdir = write(&maps, d.path());
    let m = mdir.to_str().unwrap();
    let glb = d.path().join("out.glb");
    let png = d.path().join("png");
    let tif = d.path().join("tiff");
    let ol = d.path().join("openlime");
    let (ok, t) = lls(&[
        "export",
        m,
        "--openlime",
        ol.to_str().unwrap(),
        "--tile-threshold",
        "16",
    ]);
    assert!(!ok && t.contains("--tile-threshold") && t.contains("256"), "{t}");
    let (ok, t) = lls(&[
        "export",
        m,
        "--gltf",
        glb.to_str().unwrap(),
        "--maps-png",
        png.to_str().unwrap(),
        "--maps-tiff",
        tif.to_str().unwrap(),
        "--openlime",
        ol.to_str().unwrap(),
    ]);
    assert!(ok, "{t}");
    let (ok, t) = lls(&["export", m, "--gltf", glb.to_str().unwrap()]);
    assert!(!ok && t.contains("--force"), "{t}");
    let (ok, t) = lls(&["export", m]);
    assert!(!ok && t.contains("--gltf"), "{t}");

    // glTF read back.
    let bytes = std::fs::read(&glb).unwrap();
    let g = gltf::Gltf::from_slice(&bytes).unwrap();
    assert_eq!(g.meshes().count(), 1);
    let prim = g.meshes().next().unwrap().primitives().next().unwrap();
    for s in [
        gltf::Semantic::Positions,
        gltf::Semantic::Normals,
        gltf::Semantic::Tangents,
        gltf::Semantic::TexCoords(0),
    ] {
        assert!(prim.get(&s).is_some(), "{s:?}");
    }
    let pos = prim.get(&gltf::Semantic::Positions).unwrap();
    assert_eq!(pos.count(), W * H);
    let max_y = pos.max().unwrap()[1].as_f64().unwrap();
    assert!(
        (max_y - 0.5e-3 * (W - 1) as f64 / W as f64).abs() < 1e-4,
        "displacement in metres: {max_y}"
    );
    let mat = prim.material();
    let pbr = mat.pbr_metallic_roughness();
    assert!(pbr.base_color_texture().is_some() && pbr.metallic_roughness_texture().is_some());
    assert!(mat.normal_texture().is_some());
    let spec = mat.specular().expect("KHR_materials_specular");
    assert!(spec.specular_color_texture().is_some());
    assert_eq!(spec.specular_color_factor(), [25.0; 3]);
    assert_eq!(g.textures().count(), 4);
    let blob = g.blob.as_ref().unwrap();
    for img in g.images() {
        let gltf::image::Source::View { view, mime_type } = img.source() else {
            panic!("image not embedded")
        };
        assert_eq!(mime_type, "image/png");
        let data = &blob[view.offset()..view.offset() + view.length()];
        let im = image::load_from_memory(data).unwrap();
        assert_eq!((im.width() as usize, im.height() as usize), (W, H));
    }
    match khronos_validate(&glb) {
        Some(report) => println!("gltf-validator: no errors: {report}"),
        None => println!("gltf-validator check skipped: node/npm or the gltf-validator package unavailable"),
    }

    // 16-bit PNGs.
    let index: serde_json::Value = serde_json::from_slice(&std::fs::read(png.join("maps-png.json")).unwrap()).unwrap();
    let files = index["files"].as_array().unwrap();
    assert_eq!(files.len(), 9, "{index}");
    let alpha = image::open(png.join("alpha.png")).unwrap();
    assert!(matches!(alpha, image::DynamicImage::ImageLuma16(_)));
    let a = alpha.into_luma16();
    let entry = files.iter().find(|e| e["map"] == "alpha").unwrap();
    let scale = entry["scale"].as_f64().unwrap();
    let got = a.get_pixel(W as u32 - 1, 0).0[0] as f64 / 65535.0 * scale;
    assert!((got - 0.08).abs() < 2.0 / 65535.0, "{got}");
    let mask = image::open(png.join("mask.png")).unwrap().into_luma16();
    assert_eq!(mask.get_pixel(0, 0).0[0], 8);
    // The two normal conventions, each named for its frame: world (x, y, z), tangent (x, −z, y).
    let decode = |p: &Path, i: u32, j: u32| -> [f64; 3] {
        let im = image::open(p).unwrap();
        assert!(matches!(im, image::DynamicImage::ImageRgb16(_)), "{}", p.display());
        im.into_rgb16()
            .get_pixel(i, j)
            .0
            .map(|q| -1.0 + 2.0 * q as f64 / 65535.0)
    };
    let n = maps.normal.as_ref().unwrap()[3 * W + 7];
    let world = decode(&png.join("normal_world.png"), 7, 3);
    let tangent = decode(&png.join("normal_tangent.png"), 7, 3);
    for c in 0..3 {
        assert!((world[c] - n[c] as f64).abs() < 2e-4, "{world:?} vs {n:?}");
    }
    let t = [n[0], -n[2], n[1]];
    for c in 0..3 {
        assert!((tangent[c] - t[c] as f64).abs() < 2e-4, "{tangent:?} vs {t:?}");
    }
    assert!(!png.join("normal.png").exists());

    // 16-bit TIFFs: the same codes, the same index (its own name and format).
    let tindex: serde_json::Value =
        serde_json::from_slice(&std::fs::read(tif.join("maps-tiff.json")).unwrap()).unwrap();
    assert_eq!(tindex["format"], "lls-maps-tiff");
    assert_eq!(tindex["files"].as_array().unwrap().len(), 9);
    for (name, rgb) in [("alpha", false), ("rho_d", true), ("normal_tangent", true)] {
        let a = image::open(png.join(format!("{name}.png"))).unwrap();
        let b = image::open(tif.join(format!("{name}.tif"))).unwrap();
        assert_eq!(a.color(), b.color(), "{name}");
        assert_eq!(b.color().has_color(), rgb, "{name}");
        assert_eq!(a.as_bytes(), b.as_bytes(), "{name}: TIFF codes differ from the PNG's");
        let e = tindex["files"]
            .as_array()
            .unwrap()
            .iter()
            .find(|e| e["map"] == name)
            .unwrap();
        assert_eq!(e["file"], format!("{name}.tif"));
    }

    // OpenLIME package: single images below the tiling threshold, info.json, the page (OpenLIME's
    // stylesheet at css/skin.css), gloss round trip.
    let info: serde_json::Value = serde_json::from_slice(&std::fs::read(ol.join("info.json")).unwrap()).unwrap();
    assert_eq!(info["layer"]["type"], "brdf");
    assert_eq!(info["layer"]["layout"], "image");
    for c in ["kd", "ks", "normals", "gloss"] {
        assert_eq!(info["layer"]["channels"][c], format!("{c}.png"));
        assert_eq!(
            image::image_dimensions(ol.join(format!("{c}.png"))).unwrap(),
            (W as u32, H as u32)
        );
    }
    let html = std::fs::read_to_string(ol.join("index.html")).unwrap();
    assert!(
        html.contains("href=\"css/skin.css\"") && html.contains("src=\"js/openlime.min.js\""),
        "{html}"
    );
    let lim = [0.01f32, 0.5];
    let g = image::open(ol.join("gloss.png")).unwrap().into_luma8();
    let step =
        lls::export::openlime::gloss_to_alpha(0.0, lim) - lls::export::openlime::gloss_to_alpha(1.0 / 255.0, lim);
    for (i, expect) in [(0u32, 0.2f32), (W as u32 - 1, 0.08)] {
        let code = g.get_pixel(i, 3).0[0];
        let a = lls::export::openlime::gloss_to_alpha(code as f32 / 255.0, lim);
        // Exact formula round trip within 1e-3; the 8-bit file within half a code step.
        let exact = lls::export::openlime::gloss_to_alpha(lls::export::openlime::alpha_to_gloss(expect, lim), lim);
        assert!((exact - expect).abs() < 1e-3);
        assert!((a - expect).abs() <= 0.5 * step + 1e-6, "{a} vs {expect}");
    }
}
