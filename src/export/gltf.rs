//! `lls export maps/ --gltf out.glb`: a glTF 2.0 binary of the captured surface (paper §9:
//! rendering the recovered (ρ_d, ρ_s, α, n̂, d) in other renderers).
//!
//! - **Mesh**: a grid with one vertex per map pixel centre (every `step`-th pixel, `step` chosen
//!   so the grid has at most [`MAX_GRID`] vertices a side, the last row and column always
//!   included), at the surface point the pixel sees ([`Maps::surface_point`]: on the displaced
//!   surface y = d when `displacement_mm` is present, else on the plane y = 0), in **metres**
//!   in the world frame (origin at the light-box centre, y up, as glTF). Quads whose four
//!   corners all see the surface become two triangles (counter-clockwise seen from +y).
//! - **UV** (u, v) = ((i + ½)/W, (j + ½)/H): vertex and texel centres coincide, row 0 at v ≈ 0.
//! - **Normals, tangents**: NORMAL = +y and TANGENT = (+x, w = +1) (bitangent −z, image up) when
//!   a normal map is exported, so the normal texture holds the maps' world normal exactly:
//!   texel = ((n_x, −n_z, n_y) + 1)/2, the convention of the maps' `normal_tangent.png`; without
//!   `maps.normal` (a flat capture) the vertex normals are the grid's own (finite differences of
//!   the positions), and neither a normal texture nor a TANGENT accessor is written.
//! - **Material** (one, [`super::mapping`], by the maps' model: exact for `ggx`, Ward's
//!   approximation otherwise): baseColorTexture (sRGB), metallicRoughnessTexture
//!   (linear: G = roughness, B = metallic = 0, R = 1), `KHR_materials_specular` with
//!   specularColorTexture (sRGB RGB = F0, for GGX the ratio ρ_s,c / max ρ_s) ×
//!   specularColorFactor 25, and specularTexture (the same image's A: specular strength as a
//!   fraction of specularFactor, 0 where a pixel has no lobe) × specularFactor (1 for Ward's
//!   mapping, the map's largest max_c ρ_s for GGX's). A pixel with
//!   ρ_s = 0 or the fit's "diffuse only" bit ([`crate::maps::mask::NO_SPECULAR`]) has no lobe:
//!   roughness 1, F0 = 0, strength 0 (exactly Lambertian; [`super::mapping`] says why).
//!   Textures are full-resolution 8-bit PNGs embedded in the binary buffer.
//! - **Rectified maps** ([`Maps::rectified`], issue 21 §1): the texels are a top view of the
//!   object's plane, so the mesh is the object in world coordinates. Flat (no displacement
//!   map): one quad, the region's four corners [x0, x1] × [z0, z1] at y = 0 with UVs 0 and 1
//!   (texel centre (i + ½, j + ½) lands on UV ((i + ½)/W, (j + ½)/H), the texture maps 1:1).
//!   Displaced: the grid above, its vertices at the texel centres (x, d, z). The texture's
//!   tangent frame is world-aligned (tangent +x, bitangent −z, normal +y, OpenGL green up), which
//!   is exactly the frame the glTF spec's default (MikkTSpace from the UVs: u grows with +x, v
//!   with +z, so image up is −z) gives a +y vertex normal. The TANGENT accessor (+x, w = +1) is
//!   still written with a normal texture: without it the Khronos validator warns
//!   (`MESH_PRIMITIVE_GENERATED_TANGENT_SPACE`: generated tangents are not portable), and it is
//!   the same frame, so a viewer that regenerates tangents agrees; without a normal map none.
//! - The asset's `extras.lls` states the units, frame and normal-texture convention (and, for
//!   rectified maps, the grid: `mm_per_px`, `region_mm`).

use super::mapping::to_gltf;
use crate::image_io::png::encode_u8;
use crate::image_io::{srgb_encode, to_u8};
use crate::maps::Maps;
use crate::{LlsError, Result, Vec3};
use gltf_json as json;
use json::validation::{Checked, USize64};
use std::collections::BTreeMap;
use std::path::Path;

/// Most vertices along one side of the grid.
pub const MAX_GRID: usize = 512;

fn err(path: &Path, problem: impl Into<String>) -> LlsError {
    LlsError::Image {
        file: path.to_path_buf(),
        problem: problem.into(),
    }
}

/// Sample positions along an axis of `n` pixels: every `step`-th, plus the last.
fn grid_axis(n: usize, step: usize) -> Vec<usize> {
    let mut v: Vec<usize> = (0..n).step_by(step).collect();
    if v.last() != Some(&(n - 1)) {
        v.push(n - 1);
    }
    v
}

struct Bin {
    data: Vec<u8>,
    views: Vec<json::buffer::View>,
}

impl Bin {
    fn push(&mut self, bytes: &[u8], target: Option<json::buffer::Target>) -> json::Index<json::buffer::View> {
        while !self.data.len().is_multiple_of(4) {
            self.data.push(0);
        }
        let offset = self.data.len();
        self.data.extend_from_slice(bytes);
        self.views.push(json::buffer::View {
            buffer: json::Index::new(0),
            byte_length: USize64(bytes.len() as u64),
            byte_offset: Some(USize64(offset as u64)),
            byte_stride: None,
            name: None,
            target: target.map(Checked::Valid),
            extensions: None,
            extras: Default::default(),
        });
        json::Index::new(self.views.len() as u32 - 1)
    }
}

fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

#[allow(clippy::too_many_arguments)]
fn accessor(
    view: json::Index<json::buffer::View>,
    count: usize,
    component: json::accessor::ComponentType,
    ty: json::accessor::Type,
    min: Option<json::Value>,
    max: Option<json::Value>,
) -> json::Accessor {
    json::Accessor {
        buffer_view: Some(view),
        byte_offset: None,
        count: USize64(count as u64),
        component_type: Checked::Valid(json::accessor::GenericComponentType(component)),
        extensions: None,
        extras: Default::default(),
        type_: Checked::Valid(ty),
        min,
        max,
        name: None,
        normalized: false,
        sparse: None,
    }
}

/// Writes `maps` as a glTF binary to `path` (atomically; see the module docs).
pub fn write_glb(maps: &Maps, path: &Path) -> Result<()> {
    let bytes = glb_bytes(maps, path)?;
    crate::atomic::write_file(path, &bytes)
}

/// The glTF binary of `maps`; `path` names it in errors.
pub fn glb_bytes(maps: &Maps, path: &Path) -> Result<Vec<u8>> {
    let mesh = match maps.rectified {
        Some(r) if maps.displacement_mm.is_none() => GridMesh::plane(maps, &r, path)?,
        _ => GridMesh::of(maps, path)?,
    };
    let (pngs, specular_factor) = textures(maps, path)?;
    let mut bin = Bin {
        data: Vec::new(),
        views: Vec::new(),
    };
    let mut root = json::Root::default();
    let accessors = push_accessors(&mut root, &mut bin, &mesh);
    let material = push_material(&mut root, &mut bin, &pngs, (maps.model, specular_factor));
    push_scene(&mut root, &accessors, material);
    root.asset.extras = serde_json::value::RawValue::from_string(asset_extras(maps).to_string()).ok();
    container(root, bin, path)
}

/// The displaced grid mesh (metres): one vertex per grid node, two triangles per grid cell
/// whose four corners see the surface.
struct GridMesh {
    positions: Vec<f32>,
    normals: Vec<f32>,
    /// Per vertex (+x, w = +1) when a normal map is exported, else empty (no TANGENT).
    tangents: Vec<f32>,
    uvs: Vec<f32>,
    indices: Vec<u32>,
    /// The bounds of the vertices that see the surface.
    lo: [f32; 3],
    hi: [f32; 3],
    vertices: usize,
}

impl GridMesh {
    fn of(maps: &Maps, path: &Path) -> Result<Self> {
        let (w, h) = (maps.width(), maps.height());
        if w < 2 || h < 2 {
            return Err(err(
                path,
                format!("maps of {w}×{h} are too small for a mesh (need 2×2)"),
            ));
        }
        let step = w.max(h).div_ceil(MAX_GRID).max(1);
        let (cols, rows) = (grid_axis(w, step), grid_axis(h, step));
        let (gw, gh) = (cols.len(), rows.len());
        let mut pos: Vec<Option<Vec3>> = Vec::with_capacity(gw * gh);
        for &j in &rows {
            for &i in &cols {
                pos.push(maps.surface_point(i, j).map(|p| p / 1000.0));
            }
        }
        let mut indices: Vec<u32> = Vec::new();
        for r in 0..gh - 1 {
            for c in 0..gw - 1 {
                let (a, b, cc, d) = (r * gw + c, r * gw + c + 1, (r + 1) * gw + c, (r + 1) * gw + c + 1);
                if [a, b, cc, d].iter().all(|&k| pos[k].is_some()) {
                    indices.extend([a, cc, b, b, cc, d].map(|k| k as u32));
                }
            }
        }
        if indices.is_empty() {
            return Err(err(path, "no pixel of the maps sees the surface: nothing to mesh"));
        }
        let has_normal_map = maps.normal.is_some();
        let (mut positions, mut normals, mut tangents, mut uvs) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
        for (k, p) in pos.iter().enumerate() {
            let (r, c) = (k / gw, k % gw);
            let p = p.unwrap_or_else(Vec3::zeros);
            let pf = [p.x as f32, p.y as f32, p.z as f32];
            if pos[k].is_some() {
                for a in 0..3 {
                    lo[a] = lo[a].min(pf[a]);
                    hi[a] = hi[a].max(pf[a]);
                }
            }
            positions.extend(pf);
            let n = if has_normal_map {
                Vec3::y()
            } else {
                grid_normal(&pos, gw, gh, r, c)
            };
            normals.extend([n.x as f32, n.y as f32, n.z as f32]);
            if has_normal_map {
                tangents.extend([1.0f32, 0.0, 0.0, 1.0]);
            }
            uvs.extend([(cols[c] as f32 + 0.5) / w as f32, (rows[r] as f32 + 0.5) / h as f32]);
        }
        Ok(Self {
            positions,
            normals,
            tangents,
            uvs,
            indices,
            lo,
            hi,
            vertices: gw * gh,
        })
    }
}

impl GridMesh {
    /// The flat rectified maps' quad: the region's corners at y = 0 (metres), UVs 0 and 1,
    /// normal +y, tangent (+x, w = +1) with a normal map (module docs).
    fn plane(maps: &Maps, r: &crate::maps::Rectified, path: &Path) -> Result<Self> {
        let (w, h) = (maps.width(), maps.height());
        if w == 0 || h == 0 {
            return Err(err(path, "the rectified maps hold no texel: nothing to mesh"));
        }
        let [x0, z0, x1, z1] = r.region_mm(w, h).map(|v| (v / 1000.0) as f32);
        let corners = [
            (x0, z0, 0.0, 0.0),
            (x1, z0, 1.0, 0.0),
            (x0, z1, 0.0, 1.0),
            (x1, z1, 1.0, 1.0),
        ];
        Ok(Self {
            positions: corners.iter().flat_map(|&(x, z, _, _)| [x, 0.0, z]).collect(),
            normals: [0.0, 1.0, 0.0].repeat(4),
            tangents: match maps.normal {
                Some(_) => [1.0, 0.0, 0.0, 1.0].repeat(4),
                None => Vec::new(),
            },
            uvs: corners.iter().flat_map(|&(_, _, u, v)| [u, v]).collect(),
            // Counter-clockwise seen from +y, as the grid's: (0, 2, 1) and (1, 2, 3).
            indices: vec![0, 2, 1, 1, 2, 3],
            lo: [x0, 0.0, z0],
            hi: [x1, 0.0, z1],
            vertices: 4,
        })
    }
}

/// `asset.extras`: `{"lls": {...}}`, the units, frame and normal-texture convention, the
/// rectified grid where there is one, and what became of a second lobe
/// ([`super::second_lobe_note`]).
fn asset_extras(maps: &Maps) -> serde_json::Value {
    let mut lls = serde_json::json!({
        "units": "m",
        "frame": "lls world frame: origin at the light-box centre, y up (the object's plane is y = 0)",
        "normal_texture": "OpenGL tangent space (green up): tangent = world +x, bitangent = world -z, normal = world +y",
    });
    if let Some(note) = super::second_lobe_note(maps) {
        lls["second_lobe"] = serde_json::json!({
            "pixels": super::second_lobe_pixels(maps),
            "exported": note,
        });
    }
    if let Some(r) = &maps.rectified {
        lls["rectified"] = serde_json::json!({
            "mm_per_px": r.mm_per_px,
            "region_mm": r.region_mm(maps.width(), maps.height()),
            "texel": "texel (i, j) covers x in x0 + [i, i+1]*mm_per_px, z in z0 + [j, j+1]*mm_per_px; image right = +x, image up = -z",
        });
    }
    serde_json::json!({ "lls": lls })
}

/// The normal of grid node (r, c) from its neighbours' central differences (+y where they
/// do not all see the surface).
fn grid_normal(pos: &[Option<Vec3>], gw: usize, gh: usize, r: usize, c: usize) -> Vec3 {
    let at = |rr: usize, cc: usize| pos[rr * gw + cc];
    let dx = at(r, (c + 1).min(gw - 1))
        .zip(at(r, c.saturating_sub(1)))
        .map(|(a, b)| a - b);
    let dz = at((r + 1).min(gh - 1), c)
        .zip(at(r.saturating_sub(1), c))
        .map(|(a, b)| a - b);
    match (dx, dz) {
        (Some(dx), Some(dz)) if dz.cross(&dx).norm() > 0.0 => dz.cross(&dx).normalize(),
        _ => Vec3::y(),
    }
}

/// Named PNG images.
type Pngs = Vec<(&'static str, Vec<u8>)>;

/// The PNG textures: base colour, metallic-roughness, specular colour, and the normal map
/// where the maps have normals; and the `specularFactor` the specular texture's A is a fraction
/// of (the largest strength: 1 for Ward's mapping, the largest ρ_s for GGX's).
fn textures(maps: &Maps, path: &Path) -> Result<(Pngs, f32)> {
    let (w, h) = (maps.width(), maps.height());
    let n = w * h;
    let m = &maps.material;
    let mut base = Vec::with_capacity(n * 3);
    let mut mr = Vec::with_capacity(n * 3);
    let mut spec = Vec::with_capacity(n * 4);
    let materials: Vec<_> = (0..n)
        .map(|k| {
            let diffuse_only = maps.mask[k] & crate::maps::mask::NO_SPECULAR != 0;
            let rho_s = if diffuse_only { [0.0; 3] } else { m.rho_s[k] };
            to_gltf(maps.model, m.rho_d[k], rho_s, m.alpha[k])
        })
        .collect();
    let factor = materials.iter().map(|g| g.specular).fold(0.0, f32::max);
    let factor = if factor > 0.0 { factor } else { 1.0 };
    for g in materials {
        base.extend(g.base_color.map(|v| to_u8(srgb_encode(v))));
        mr.extend([255, to_u8(g.roughness), 0]);
        spec.extend(g.f0.map(|v| to_u8(srgb_encode(v))));
        spec.push(to_u8(g.specular / factor));
    }
    let mut pngs = vec![
        ("baseColor", encode_u8(path, w, h, 3, &base)?),
        ("metallicRoughness", encode_u8(path, w, h, 3, &mr)?),
        ("specular", encode_u8(path, w, h, 4, &spec)?),
    ];
    if let Some(nm) = &maps.normal {
        let enc = |x: f32| to_u8((x + 1.0) * 0.5);
        let t: Vec<u8> = nm.iter().flat_map(|v| [enc(v[0]), enc(-v[2]), enc(v[1])]).collect();
        pngs.push(("normalTangent", encode_u8(path, w, h, 3, &t)?));
    }
    Ok((pngs, factor))
}

/// The mesh's accessors: positions, normals, tangents (with a normal map), texture coordinates,
/// indices.
struct Accessors {
    pos: json::Index<json::Accessor>,
    nrm: json::Index<json::Accessor>,
    tan: Option<json::Index<json::Accessor>>,
    uv: json::Index<json::Accessor>,
    idx: json::Index<json::Accessor>,
}

/// The mesh's buffers into `bin` and their accessors into `root`.
fn push_accessors(root: &mut json::Root, bin: &mut Bin, mesh: &GridMesh) -> Accessors {
    use json::accessor::{ComponentType as C, Type as T};
    use json::buffer::Target;
    let nv = mesh.vertices;
    let v_pos = bin.push(&f32_bytes(&mesh.positions), Some(Target::ArrayBuffer));
    let v_nrm = bin.push(&f32_bytes(&mesh.normals), Some(Target::ArrayBuffer));
    let v_tan = (!mesh.tangents.is_empty()).then(|| bin.push(&f32_bytes(&mesh.tangents), Some(Target::ArrayBuffer)));
    let v_uv = bin.push(&f32_bytes(&mesh.uvs), Some(Target::ArrayBuffer));
    let idx_bytes: Vec<u8> = mesh.indices.iter().flat_map(|i| i.to_le_bytes()).collect();
    let v_idx = bin.push(&idx_bytes, Some(Target::ElementArrayBuffer));
    Accessors {
        pos: root.push(accessor(
            v_pos,
            nv,
            C::F32,
            T::Vec3,
            Some(json::Value::from(mesh.lo.to_vec())),
            Some(json::Value::from(mesh.hi.to_vec())),
        )),
        nrm: root.push(accessor(v_nrm, nv, C::F32, T::Vec3, None, None)),
        tan: v_tan.map(|v| root.push(accessor(v, nv, C::F32, T::Vec4, None, None))),
        uv: root.push(accessor(v_uv, nv, C::F32, T::Vec2, None, None)),
        idx: root.push(accessor(v_idx, mesh.indices.len(), C::U32, T::Scalar, None, None)),
    }
}

/// The textures (into `bin`, as images and textures of `root`) and the material that uses them.
fn push_material(
    root: &mut json::Root,
    bin: &mut Bin,
    pngs: &[(&str, Vec<u8>)],
    (model, specular_factor): (crate::brdf::Model, f32),
) -> json::Index<json::Material> {
    let sampler = root.push(json::texture::Sampler {
        mag_filter: Some(Checked::Valid(json::texture::MagFilter::Linear)),
        min_filter: Some(Checked::Valid(json::texture::MinFilter::LinearMipmapLinear)),
        wrap_s: Checked::Valid(json::texture::WrappingMode::ClampToEdge),
        wrap_t: Checked::Valid(json::texture::WrappingMode::ClampToEdge),
        name: None,
        extensions: None,
        extras: Default::default(),
    });
    let mut tex = BTreeMap::new();
    for (name, png) in pngs {
        let view = bin.push(png, None);
        let image = root.push(json::Image {
            buffer_view: Some(view),
            mime_type: Some(json::image::MimeType("image/png".into())),
            name: Some((*name).into()),
            uri: None,
            extensions: None,
            extras: Default::default(),
        });
        let t = root.push(json::Texture {
            name: Some((*name).into()),
            sampler: Some(sampler),
            source: image,
            extensions: None,
            extras: Default::default(),
        });
        tex.insert(*name, t);
    }
    let info = |name: &str| json::texture::Info {
        index: tex[name],
        tex_coord: 0,
        extensions: None,
        extras: Default::default(),
    };
    root.push(json::Material {
        name: Some(format!("lls {} maps", model.name())),
        pbr_metallic_roughness: json::material::PbrMetallicRoughness {
            base_color_texture: Some(info("baseColor")),
            metallic_factor: json::material::StrengthFactor(1.0),
            roughness_factor: json::material::StrengthFactor(1.0),
            metallic_roughness_texture: Some(info("metallicRoughness")),
            ..Default::default()
        },
        normal_texture: tex.get("normalTangent").map(|&index| json::material::NormalTexture {
            index,
            scale: 1.0,
            tex_coord: 0,
            extensions: None,
            extras: Default::default(),
        }),
        extensions: Some(json::extensions::material::Material {
            specular: Some(json::extensions::material::Specular {
                specular_factor: json::extensions::material::SpecularFactor(specular_factor),
                specular_texture: Some(info("specular")),
                specular_color_factor: json::extensions::material::SpecularColorFactor([25.0; 3]),
                specular_color_texture: Some(info("specular")),
                extras: Default::default(),
            }),
        }),
        ..Default::default()
    })
}

/// The mesh (tangents only with a normal map), its node and the scene.
fn push_scene(root: &mut json::Root, a: &Accessors, material: json::Index<json::Material>) {
    let mut attributes = BTreeMap::new();
    attributes.insert(Checked::Valid(json::mesh::Semantic::Positions), a.pos);
    attributes.insert(Checked::Valid(json::mesh::Semantic::Normals), a.nrm);
    if let Some(tan) = a.tan {
        attributes.insert(Checked::Valid(json::mesh::Semantic::Tangents), tan);
    }
    attributes.insert(Checked::Valid(json::mesh::Semantic::TexCoords(0)), a.uv);
    let mesh = root.push(json::Mesh {
        name: Some("surface".into()),
        primitives: vec![json::mesh::Primitive {
            attributes,
            extensions: None,
            extras: Default::default(),
            indices: Some(a.idx),
            material: Some(material),
            mode: Checked::Valid(json::mesh::Mode::Triangles),
            targets: None,
        }],
        weights: None,
        extensions: None,
        extras: Default::default(),
    });
    let node = root.push(json::Node {
        mesh: Some(mesh),
        name: Some("surface".into()),
        ..Default::default()
    });
    let scene = root.push(json::Scene {
        nodes: vec![node],
        name: None,
        extensions: None,
        extras: Default::default(),
    });
    root.scene = Some(scene);
}

/// The GLB container: header, the JSON chunk (`root`, with its buffer and asset) and the binary
/// chunk (`bin`).
fn container(mut root: json::Root, mut bin: Bin, path: &Path) -> Result<Vec<u8>> {
    while !bin.data.len().is_multiple_of(4) {
        bin.data.push(0);
    }
    root.buffers.push(json::Buffer {
        byte_length: USize64(bin.data.len() as u64),
        name: None,
        uri: None,
        extensions: None,
        extras: Default::default(),
    });
    root.buffer_views = std::mem::take(&mut bin.views);
    root.extensions_used.push("KHR_materials_specular".into());
    root.asset = json::Asset {
        generator: Some(format!(
            "lls {} (Linear Light Source Reflectometry)",
            env!("CARGO_PKG_VERSION")
        )),
        version: "2.0".into(),
        extras: root.asset.extras.take(),
        ..Default::default()
    };
    let mut js = root
        .to_vec()
        .map_err(|e| err(path, format!("cannot serialise glTF JSON: {e}")))?;
    while !js.len().is_multiple_of(4) {
        js.push(b' ');
    }
    let total = 12 + 8 + js.len() + 8 + bin.data.len();
    let total = u32::try_from(total).map_err(|_| err(path, "the binary would exceed 4 GiB"))?;
    let mut out = Vec::with_capacity(total as usize);
    out.extend(b"glTF");
    out.extend(2u32.to_le_bytes());
    out.extend(total.to_le_bytes());
    out.extend((js.len() as u32).to_le_bytes());
    out.extend(b"JSON");
    out.extend(&js);
    out.extend((bin.data.len() as u32).to_le_bytes());
    out.extend(b"BIN\0");
    out.extend(&bin.data);
    Ok(out)
}

#[cfg(test)]
mod tests;
