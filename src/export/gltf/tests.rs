//! The glTF export of rectified maps: one quad or the texel-centre grid, TANGENT (+x, w = +1) with
//! a normal map and equal to the default frame from the UVs, the grid in the asset's extras.

use super::*;
use crate::capture::{Camera, Intrinsics};
use crate::maps::{MaterialMaps, Rectified};

/// 6×4 rectified texels of 0.5 mm from (−1, 2) mm with a tilted normal map.
fn rectified(displacement: bool) -> Maps {
    let cam = Camera::tilted(Intrinsics::centred(30, 20, 300.0), Vec3::zeros(), 600.0, 55.0);
    let n = 24;
    Maps {
        normal: Some(vec![[0.6, 0.8, 0.0]; n]),
        displacement_mm: displacement.then(|| (0..n).map(|k| k as f32 * 0.1).collect()),
        rectified: Some(Rectified {
            mm_per_px: 0.5,
            x0_mm: -1.0,
            z0_mm: 2.0,
        }),
        ..Maps::new(MaterialMaps::new(6, 4), cam, "t")
    }
}

/// Positions, UVs, indices, the TANGENTs (if any) and the asset's extras.
type ReadBack = (
    Vec<[f32; 3]>,
    Vec<[f32; 2]>,
    Vec<u32>,
    Option<Vec<[f32; 4]>>,
    serde_json::Value,
);

fn read(maps: &Maps) -> ReadBack {
    let bytes = glb_bytes(maps, Path::new("t.glb")).unwrap();
    let doc = gltf::Gltf::from_slice(&bytes).unwrap();
    let prim = doc.meshes().next().unwrap().primitives().next().unwrap();
    let r = prim.reader(|_| doc.blob.as_deref());
    let pos = r.read_positions().unwrap().collect();
    let uv = r.read_tex_coords(0).unwrap().into_f32().collect();
    let idx = r.read_indices().unwrap().into_u32().collect();
    let extras = doc.as_json().asset.extras.as_ref().unwrap().get().to_string();
    (
        pos,
        uv,
        idx,
        r.read_tangents().map(|t| t.collect()),
        serde_json::from_str(&extras).unwrap(),
    )
}

#[test]
fn flat_rectified_maps_are_one_quad_over_the_region_with_uvs_0_to_1() {
    let (pos, uv, idx, tangents, extras) = read(&rectified(false));
    assert_eq!(
        pos,
        vec![
            [-0.001, 0.0, 0.002],
            [0.002, 0.0, 0.002],
            [-0.001, 0.0, 0.004],
            [0.002, 0.0, 0.004]
        ]
    );
    assert_eq!(uv, vec![[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]]);
    assert_eq!(idx, vec![0, 2, 1, 1, 2, 3]);
    assert_eq!(tangents, Some(vec![[1.0, 0.0, 0.0, 1.0]; 4]), "with the normal texture");
    assert_eq!(extras["lls"]["rectified"]["mm_per_px"], 0.5);
    assert_eq!(
        extras["lls"]["rectified"]["region_mm"],
        serde_json::json!([-1.0, 2.0, 2.0, 4.0])
    );
    // The glTF default frame from the UVs (tangent along +u, bitangent along −v as glTF's v
    // grows downwards in the image) against the stated +x / −z.
    let d = |a: usize, b: usize, c: usize| pos[b][c] - pos[a][c];
    let du = [d(0, 1, 0), d(0, 1, 1), d(0, 1, 2)].map(|v| v / (uv[1][0] - uv[0][0]));
    let dv = [d(0, 2, 0), d(0, 2, 1), d(0, 2, 2)].map(|v| v / (uv[2][1] - uv[0][1]));
    assert!(du[0] > 0.0 && du[1] == 0.0 && du[2] == 0.0, "{du:?}");
    assert!(dv[0] == 0.0 && dv[1] == 0.0 && -dv[2] < 0.0, "{dv:?}");
}

#[test]
fn displaced_rectified_maps_mesh_the_texel_centres_with_tangents_only_for_a_normal_map() {
    let maps = rectified(true);
    let (pos, uv, _, tangents, _) = read(&maps);
    assert_eq!(tangents, Some(vec![[1.0, 0.0, 0.0, 1.0]; 24]));
    assert_eq!(pos.len(), 24);
    for (k, (p, t)) in pos.iter().zip(&uv).enumerate() {
        let q = maps.surface_point(k % 6, k / 6).unwrap() / 1000.0;
        assert!(
            (p[0] as f64 - q.x).abs() < 1e-9 && (p[1] as f64 - q.y).abs() < 1e-9 && (p[2] as f64 - q.z).abs() < 1e-9
        );
        assert_eq!(*t, [((k % 6) as f32 + 0.5) / 6.0, ((k / 6) as f32 + 0.5) / 4.0]);
    }
    // Without a normal texture, no TANGENT (nothing unused), displaced or flat.
    assert!(read(&Maps { normal: None, ..maps }).3.is_none());
    assert!(read(&Maps {
        normal: None,
        ..rectified(false)
    })
    .3
    .is_none());
}

/// A `ggx` fit's material: specularFactor is the largest ρ_s, the specular texture's A the pixel's
/// ρ_s as a fraction of it, its RGB ρ_s,c / max ρ_s (white for a grey ρ_s); named by the model.
#[test]
fn ggx_maps_export_their_strength_as_specular_factor() {
    let mut maps = rectified(false);
    maps.model = crate::brdf::Model::Ggx;
    for k in 0..24 {
        maps.material.rho_d[k] = [0.3; 3];
        maps.material.rho_s[k] = [if k < 12 { 0.04 } else { 0.08 }; 3];
        maps.material.alpha[k] = 0.1;
    }
    let bytes = glb_bytes(&maps, Path::new("t.glb")).unwrap();
    let doc = gltf::Gltf::from_slice(&bytes).unwrap();
    let json = doc.as_json();
    let m = &json.materials[0];
    assert_eq!(m.name.as_deref(), Some("lls ggx maps"));
    let spec = m.extensions.as_ref().unwrap().specular.as_ref().unwrap();
    assert!(
        (spec.specular_factor.0 - 0.08).abs() < 1e-7,
        "{}",
        spec.specular_factor.0
    );
    let (pngs, factor) = textures(&maps, Path::new("t.glb")).unwrap();
    assert_eq!(factor, 0.08);
    let png = &pngs.iter().find(|(n, _)| *n == "specular").unwrap().1;
    let img = image::load_from_memory(png).unwrap().to_rgba8();
    assert_eq!(
        img.get_pixel(0, 0).0,
        [255, 255, 255, 128],
        "half the factor: 0.04 of 0.08"
    );
    assert_eq!(img.get_pixel(0, 3).0, [255, 255, 255, 255]);
}

/// A one-lobe export of maps with a second lobe keeps the material maps' lobe and records how
/// many pixels lost their second in the asset's extras (none without a second lobe).
#[test]
fn a_second_lobe_is_recorded_as_dropped() {
    let mut maps = rectified(false);
    maps.material.rho_s = vec![[0.3; 3]; 24];
    maps.material.alpha = vec![0.1; 24];
    assert!(read(&maps).4["lls"].get("second_lobe").is_none());
    let rho_s = (0..24).map(|k| if k < 5 { [0.1; 3] } else { [0.0; 3] }).collect();
    maps.second_lobe = Some(crate::maps::SecondLobe {
        rho_s,
        alpha: vec![0.3; 24],
    });
    let extras = read(&maps).4;
    assert_eq!(extras["lls"]["second_lobe"]["pixels"], 5);
    assert!(super::super::second_lobe_note(&maps).unwrap().starts_with("5 pixels"));
}
