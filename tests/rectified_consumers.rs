//! Every consumer reads a rectified maps folder (issue 21 §1: "a rectified maps folder is a maps
//! folder: render, export, view and merge all read it"): a synthetic rectified folder (a flat
//! plane of known ρ_d on a 0.25 mm texel grid, written by `lls::maps::io::write_maps`) rendered
//! from the top against the closed form, exported (glTF read back with the `gltf` crate and, where
//! Node is present, the Khronos validator; PNGs, OpenLIME), served by the viewer and merged from two halves.

use crate::common;

use common::run::ok;
use lls::maps::{Maps, MaterialMaps, Rectified};
use std::io::{Read, Write};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

const W: usize = 40;
const H: usize = 30;
const GRID: Rectified = Rectified {
    mm_per_px: 0.25,
    x0_mm: -5.0,
    z0_mm: -3.75,
};

/// ρ_d of texel (i, j): a ramp in each channel, so that a texel out of place shows.
fn rho_d(i: usize, j: usize) -> [f32; 3] {
    [0.1 + 0.5 * i as f32 / W as f32, 0.1 + 0.5 * j as f32 / H as f32, 0.3]
}

/// The flat rectified plane: ρ_d of [`rho_d`], no specular lobe, normals +y, seen (when it was
/// captured) by a 160×120 camera of focal length 6000 px 600 mm away at 55° (the plane fills
/// about a third of its image).
fn plane() -> Maps {
    let mut material = MaterialMaps::new(W, H);
    for k in 0..W * H {
        material.rho_d[k] = rho_d(k % W, k / W);
        material.alpha[k] = 0.2;
    }
    Maps {
        normal: Some(vec![[0.0, 1.0, 0.0]; W * H]),
        rectified: Some(GRID),
        ..common::fixtures::maps(material, common::fixtures::camera(160, 120, 6000.0, 55.0), "synthetic")
    }
}

fn write(dir: &Path, maps: &Maps) {
    std::fs::create_dir_all(dir).unwrap();
    lls::maps::io::write_maps(dir, maps).unwrap();
}

#[test]
fn top_view_of_a_rectified_plane_is_the_closed_form_per_texel() {
    let tmp = tempfile::tempdir().unwrap();
    let maps_dir = tmp.path().join("obj");
    write(&maps_dir, &plane());
    // Directional light towards (0.3, 1, 0.2), irradiance 2: L = ρ_d/π · 2 · cos θ_i.
    let exr = tmp.path().join("top.exr");
    let out = ok(&[
        "render",
        maps_dir.to_str().unwrap(),
        "--view",
        "top",
        "--dir-light",
        "0.3,1,0.2,2",
        "-o",
        exr.to_str().unwrap(),
    ]);
    assert!(out.contains(&format!("{W}×{H}")), "one output pixel per texel: {out}");
    let img = image::open(&exr).unwrap().into_rgb32f();
    assert_eq!((img.width() as usize, img.height() as usize), (W, H));
    let cos = 1.0 / (0.3f64 * 0.3 + 1.0 + 0.2 * 0.2).sqrt();
    let mut worst = 0.0f64;
    for j in 0..H {
        for i in 0..W {
            let want = rho_d(i, j).map(|r| r as f64 / std::f64::consts::PI * 2.0 * cos);
            let got = img.get_pixel(i as u32, j as u32).0;
            for c in 0..3 {
                worst = worst.max((got[c] as f64 - want[c]).abs() / want[c]);
            }
        }
    }
    println!("top view against the closed form: worst relative error {worst:.2e}");
    assert!(worst < 1e-5, "f32 shading: {worst}");

    // With a Ward lobe (ρ_s = 0.2, α = 0.15 on every texel): eq. 1 seen from straight above.
    let glossy_dir = tmp.path().join("glossy");
    let mut glossy = plane();
    glossy.material.rho_s = vec![[0.2; 3]; W * H];
    glossy.material.alpha = vec![0.15; W * H];
    write(&glossy_dir, &glossy);
    let exr = tmp.path().join("glossy.exr");
    ok(&[
        "render",
        glossy_dir.to_str().unwrap(),
        "--view",
        "top",
        "--dir-light",
        "0.3,1,0.2,2",
        "-o",
        exr.to_str().unwrap(),
    ]);
    let img = image::open(&exr).unwrap().into_rgb32f();
    let (n, wi) = (lls::Vec3::y(), lls::Vec3::new(0.3, 1.0, 0.2).normalize());
    let mut worst = 0.0f64;
    for (i, j, p) in img.enumerate_pixels() {
        for (got, rd) in p.0.iter().zip(rho_d(i as usize, j as usize)) {
            let want = lls::brdf::ward(&n, &wi, &n, rd as f64, 0.2, 0.15) * 2.0 * cos;
            worst = worst.max((*got as f64 - want).abs() / want);
        }
    }
    println!("glossy top view against eq. 1: worst relative error {worst:.2e}");
    assert!(worst < 1e-5, "f32 shading: {worst}");
}

/// The camera view: the capture camera's image, each hit pixel the texel its ray meets.
#[test]
fn camera_view_of_a_rectified_plane_shades_the_texel_each_ray_meets() {
    let tmp = tempfile::tempdir().unwrap();
    let maps_dir = tmp.path().join("obj");
    write(&maps_dir, &plane());
    let cos = 1.0 / (0.3f64 * 0.3 + 1.0 + 0.2 * 0.2).sqrt();
    let cam_exr = tmp.path().join("cam.exr");
    ok(&[
        "render",
        maps_dir.to_str().unwrap(),
        "--dir-light",
        "0.3,1,0.2,2",
        "-o",
        cam_exr.to_str().unwrap(),
    ]);
    let img = image::open(&cam_exr).unwrap().into_rgb32f();
    assert_eq!((img.width(), img.height()), (160, 120));
    let camera = plane().camera;
    let mut hits = 0;
    for (x, y, p) in img.enumerate_pixels() {
        let q = camera.point_on_plane(x as f64 + 0.5, y as f64 + 0.5, 0.0).unwrap();
        let (u, v) = GRID.xz_mm_to_texel(q.x, q.z);
        let inside = u >= 0.0 && v >= 0.0 && u < W as f64 && v < H as f64;
        if !inside {
            assert_eq!(p.0, [0.0; 3], "pixel ({x}, {y}) sees no texel");
            continue;
        }
        hits += 1;
        let want = rho_d(u as usize, v as usize)[0] as f64 / std::f64::consts::PI * 2.0 * cos;
        assert!(
            (p.0[0] as f64 - want).abs() < 1e-4 * want,
            "pixel ({x}, {y}): {} against {want}",
            p.0[0]
        );
    }
    println!("camera view: {hits} of {} pixels see the plane", 160 * 120);
    assert!(hits > 2000 && hits < 160 * 120, "{hits} pixels see the plane");
}

#[test]
fn a_rectified_folder_exports_as_a_plane_over_its_region() {
    let tmp = tempfile::tempdir().unwrap();
    let maps_dir = tmp.path().join("obj");
    write(&maps_dir, &plane());
    let glb = tmp.path().join("obj.glb");
    ok(&["export", maps_dir.to_str().unwrap(), "--gltf", glb.to_str().unwrap()]);
    let g = gltf::Gltf::from_slice(&std::fs::read(&glb).unwrap()).unwrap();
    let prim = g.meshes().next().unwrap().primitives().next().unwrap();
    let reader = prim.reader(|_| g.blob.as_deref());
    let tangents: Vec<[f32; 4]> = reader
        .read_tangents()
        .expect("TANGENT with the normal texture")
        .collect();
    assert!(
        tangents.iter().all(|t| *t == [1.0, 0.0, 0.0, 1.0]),
        "tangent +x, bitangent −z: {tangents:?}"
    );
    let pos = prim.get(&gltf::Semantic::Positions).unwrap();
    let (lo, hi) = (pos.min().unwrap(), pos.max().unwrap());
    let f = |v: &gltf::json::Value, k: usize| v[k].as_f64().unwrap();
    let region = GRID.region_mm(W, H).map(|v| v / 1000.0);
    for (got, want) in [
        (f(&lo, 0), region[0]),
        (f(&lo, 2), region[1]),
        (f(&hi, 0), region[2]),
        (f(&hi, 2), region[3]),
    ] {
        assert!(
            (got - want).abs() < 1e-7,
            "vertex bounds {got} against the region's {want}"
        );
    }
    assert_eq!((f(&lo, 1), f(&hi, 1)), (0.0, 0.0));
    let uv: Vec<[f32; 2]> = reader.read_tex_coords(0).unwrap().into_f32().collect();
    let (umin, umax) = uv.iter().fold((f32::MAX, f32::MIN), |(a, b), t| {
        (a.min(t[0].min(t[1])), b.max(t[0].max(t[1])))
    });
    assert_eq!((umin, umax), (0.0, 1.0));
    let mat = prim.material();
    assert!(mat.normal_texture().is_some() && mat.pbr_metallic_roughness().base_color_texture().is_some());
    let blob = g.blob.as_ref().unwrap();
    for img in g.images() {
        let gltf::image::Source::View { view, mime_type } = img.source() else {
            panic!("image not embedded")
        };
        assert_eq!(mime_type, "image/png");
        let im = image::load_from_memory(&blob[view.offset()..view.offset() + view.length()]).unwrap();
        assert_eq!(
            (im.width() as usize, im.height() as usize),
            (W, H),
            "one texel per map texel"
        );
    }
    match common::gltf_validator::khronos_validate(&glb) {
        Some(report) => println!("gltf-validator (rectified): no errors, warnings or unused objects: {report}"),
        None => println!("gltf-validator check skipped: node/npm or the gltf-validator package unavailable"),
    }
    // The displaced grid too: vertices at the texel centres, lifted by d.
    let bumpy = tmp.path().join("bumpy");
    let d: Vec<f32> = (0..W * H).map(|k| 0.1 * ((k % W) as f32 * 0.3).sin()).collect();
    write(
        &bumpy,
        &Maps {
            displacement_mm: Some(d),
            ..plane()
        },
    );
    let glb2 = tmp.path().join("bumpy.glb");
    ok(&["export", bumpy.to_str().unwrap(), "--gltf", glb2.to_str().unwrap()]);
    let g2 = gltf::Gltf::from_slice(&std::fs::read(&glb2).unwrap()).unwrap();
    let p2 = g2.meshes().next().unwrap().primitives().next().unwrap();
    assert_eq!(p2.get(&gltf::Semantic::Positions).unwrap().count(), W * H);
    if let Some(report) = common::gltf_validator::khronos_validate(&glb2) {
        println!("gltf-validator (rectified, displaced): {report}");
    }
    let extras: serde_json::Value = serde_json::from_str(g.as_json().asset.extras.as_ref().unwrap().get()).unwrap();
    assert_eq!(extras["lls"]["rectified"]["mm_per_px"], 0.25);
}

#[test]
fn a_rectified_folder_exports_pngs_and_an_openlime_package_with_its_scale() {
    let tmp = tempfile::tempdir().unwrap();
    let maps_dir = tmp.path().join("obj");
    write(&maps_dir, &plane());
    let (png, ol) = (tmp.path().join("png"), tmp.path().join("ol"));
    ok(&[
        "export",
        maps_dir.to_str().unwrap(),
        "--maps-png",
        png.to_str().unwrap(),
        "--openlime",
        ol.to_str().unwrap(),
    ]);
    let index: serde_json::Value = serde_json::from_slice(&std::fs::read(png.join("maps-png.json")).unwrap()).unwrap();
    assert_eq!(
        index["rectified"]["region_mm"],
        serde_json::json!([-5.0, -3.75, 5.0, 3.75])
    );
    let info: serde_json::Value = serde_json::from_slice(&std::fs::read(ol.join("info.json")).unwrap()).unwrap();
    assert_eq!(info["rectified"]["mm_per_px"], 0.25);
    assert_eq!(
        (info["width"].as_u64(), info["height"].as_u64()),
        (Some(W as u64), Some(H as u64))
    );
    for c in ["kd", "ks", "normals", "gloss"] {
        assert!(ol.join(format!("{c}.png")).is_file(), "{c}");
    }
    // Flat normals are OpenLIME's straight-up (½, ½, 1).
    let n = image::open(ol.join("normals.png")).unwrap().into_rgb8();
    assert_eq!(n.get_pixel(3, 4).0, [128, 128, 255]);
    assert!(std::fs::read_to_string(ol.join("index.html"))
        .unwrap()
        .contains("pixelSize: 0.25"));
}

#[test]
fn the_viewer_serves_a_rectified_folder_with_its_grid() {
    let tmp = tempfile::tempdir().unwrap();
    let maps_dir = tmp.path().join("obj");
    write(&maps_dir, &plane());
    let maps = lls::maps::io::read_maps(&maps_dir).unwrap();
    let server = lls::view::ViewServer::bind_folder(&maps, &maps_dir, None).unwrap();
    let addr = server.addr();
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    let thread = std::thread::spawn(move || server.run(move || flag.load(Ordering::Relaxed)));
    let mut s = std::net::TcpStream::connect(addr).unwrap();
    write!(
        s,
        "GET /maps.json HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n"
    )
    .unwrap();
    let mut raw = String::new();
    s.read_to_string(&mut raw).unwrap();
    stop.store(true, Ordering::Relaxed);
    thread.join().unwrap().unwrap();
    assert!(raw.starts_with("HTTP/1.1 200"), "{raw}");
    let body = &raw[raw.find("\r\n\r\n").unwrap() + 4..];
    let meta: serde_json::Value = serde_json::from_str(body).unwrap();
    let g = &meta["rectified"];
    assert_eq!(
        (g["mm_per_px"].as_f64(), g["x0_mm"].as_f64(), g["z0_mm"].as_f64()),
        (Some(0.25), Some(-5.0), Some(-3.75))
    );
    assert_eq!(g["view"], "top");
    assert_eq!(
        (meta["width"].as_u64(), meta["height"].as_u64()),
        (Some(W as u64), Some(H as u64))
    );
}

#[test]
fn two_rectified_halves_merge_into_the_whole() {
    let tmp = tempfile::tempdir().unwrap();
    let whole = plane();
    // The left 24 and the right 16 columns, overlapping by none: halves of one grid.
    let half = |i0: usize, w: usize| -> Maps {
        let pick = |k: usize| (k / w) * W + i0 + k % w;
        let mut m = Maps {
            material: MaterialMaps::new(w, H),
            rectified: Some(Rectified {
                x0_mm: GRID.x0_mm + i0 as f64 * GRID.mm_per_px,
                ..GRID
            }),
            normal: Some(vec![[0.0, 1.0, 0.0]; w * H]),
            ..common::fixtures::maps(MaterialMaps::new(w, H), whole.camera.clone(), "synthetic")
        };
        for k in 0..w * H {
            m.material.rho_d[k] = whole.material.rho_d[pick(k)];
            m.material.alpha[k] = whole.material.alpha[pick(k)];
        }
        m
    };
    let (l, r, out) = (tmp.path().join("l"), tmp.path().join("r"), tmp.path().join("merged"));
    write(&l, &half(0, 24));
    write(&r, &half(24, 16));
    ok(&[
        "merge",
        l.to_str().unwrap(),
        r.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    let merged = lls::maps::io::read_maps(&out).unwrap();
    assert_eq!(merged.rectified, Some(GRID));
    assert_eq!(merged.material, whole.material);
    assert!(merged.mask.iter().all(|&m| m == 0));
    // A folder in the camera's image cannot join them: named in the error.
    let cam = tmp.path().join("cam");
    write(
        &cam,
        &Maps {
            rectified: None,
            ..half(24, 16)
        },
    );
    let (ok, text) = common::run::lls(&[
        "merge",
        l.to_str().unwrap(),
        cam.to_str().unwrap(),
        "-o",
        tmp.path().join("m2").to_str().unwrap(),
    ]);
    assert!(!ok && text.contains("cam") && text.contains("camera's image"), "{text}");
}
