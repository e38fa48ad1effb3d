//! The interactive web viewer, `lls view maps/` (paper §9: the recovered maps rendered in real
//! time under a moving point light, "as a floating-point pixel shader", and under an environment).
//!
//! A loopback-only HTTP server ([`server`]) hands a browser one HTML page, one script and one
//! WebGL2 fragment shader (all embedded in the binary from `src/view/web/`), a JSON description of
//! the maps and camera, and each map as raw little-endian f32 data. Nothing else is served: the
//! routes are a fixed table ([`Assets::route`]), no URL names a file.
//!
//! # What the shader computes (mode `lit`)
//! Exactly what [`crate::render::render_point_lights`] computes on the CPU, in f32 instead of f64,
//! for the pixel (i, j) under the fragment (nearest map pixel, so zoomed pixels are blocks):
//! - the ray through the pixel centre (i + ½, j + ½) of the capture camera (passed as uniforms:
//!   centre, `world_from_camera`, focal length, principal point), meeting the plane
//!   y = d(i, j) (the displacement map, 0 when absent) at P; no hit → black;
//! - n̂ from the normal map (or +y), ω_o = (camera − P)/|camera − P|, ω_i = (light − P)/r;
//! - L_c = f_r,c(ω_i, ω_o) · I_c · max(0, n̂·ω_i) / r², with f_r the BRDF of the maps' model
//!   (`/maps.json`'s `model`, the shader's `uModel`; [`crate::brdf::brdf`]: for Ward eq. 1,
//!   ρ_d/π + ρ_s · exp(−tan²δ/α²) / (4πα² √(cosθ_i cosθ_r)), for GGX and Beckmann their
//!   microfacet lobes in `brdf::ggx`, `brdf::beckmann`), α clamped to
//!   [`crate::brdf::ALPHA_MIN`], zero when ω_i or ω_o is below the surface;
//! - the display value is sRGB(clamp(exposure · L_c)), like `lls render --exposure` writes PNGs.
//!
//! Other modes: `diffuse` and `specular` keep one term of eq. 1; `raking` places the light at
//! 10° elevation (same azimuth and distance) and multiplies the exposure by 1/sin 10° so a flat
//! diffuse surface keeps its brightness while relief and gloss stand out; `normals` shows
//! (n̂ in tangent space + 1)/2 (tangent +x, bitangent −z, normal +y: the purple of `normal_tangent.png`);
//! `env` lights the maps with a built-in sky (constant sky radiance above the horizon, constant
//! ground radiance below): the diffuse term is exact for that sky, ρ_d · (L_sky (1 + n_y) +
//! L_ground (1 − n_y)) / 2; the specular term is ρ_s times the sky radiance in the mirror
//! direction, blended over ±α around the horizon (the Ward lobe's albedo taken as 1, which holds
//! for small α); translucency adds ρ_trans · L_ground (the light box below, transmitted). The map
//! modes show each map: ρ_d, ρ_s and ρ_trans as sRGB × their 99th-percentile scale (like the
//! PNG previews), α × 2, residual × its 99th-percentile scale, displacement from its minimum
//! (black) to maximum (white), the mask in the colours of `mask.png`.
//!
//! Rectified maps ([`Maps::rectified`], issue 21 §1): pixel (i, j) is a texel of the object's
//! plane, so P is the texel's centre (x0 + (i + ½)s, d, z0 + (j + ½)s) from the grid `/maps.json`
//! sends (`rectified`: `mm_per_px`, `x0_mm`, `z0_mm`, `region_mm`), and the view is from straight
//! above (ω_o = +y), as `lls render --view top` renders them; dragging the light moves it along
//! +x (right) and −z (up). For maps in the camera's image `rectified` is `null`.
//!
//! The light is a point light at world millimetres; its intensity I defaults to |P_light − P_c|²
//! (P_c the surface point at the image centre): unit irradiance at normal incidence there.
//!
//! Limitations: no shadows or interreflection (like the CPU renderer); the environment mode is
//! an approximation, not the CPU environment renderer; maps travel as f32 (12 bytes per pixel
//! per RGB map), so very large maps take a while to load and need a GPU with room for them.

pub mod server;

pub use server::{serve, ViewServer};

use crate::maps::io::percentile_scale;
use crate::maps::{mask, Maps};

/// The page, script and shader, embedded at compile time.
const INDEX_HTML: &str = include_str!("web/index.html");
const VIEWER_JS: &str = include_str!("web/viewer.js");
const WARD_FRAG: &str = include_str!("web/ward.frag");

/// Content type of the HTML page.
pub const HTML: &str = "text/html; charset=utf-8";
/// Content type of the viewer's script.
pub const JAVASCRIPT: &str = "text/javascript; charset=utf-8";
/// Content type of the GLSL shader sources (served as text).
pub const GLSL: &str = "text/plain; charset=utf-8";
/// Content type of `maps.json`.
pub const JSON: &str = "application/json";
/// Content type of the maps' raw float arrays.
pub const BINARY: &str = "application/octet-stream";

/// One servable body.
#[derive(Clone, Debug)]
pub struct Asset {
    /// The `Content-Type` header it is served with.
    pub content_type: &'static str,
    /// The bytes served, shared between requests.
    pub body: std::sync::Arc<[u8]>,
}

/// Everything the viewer serves for one maps folder: a fixed table from route to body, built once.
#[derive(Clone, Debug)]
pub struct Assets {
    routes: Vec<(&'static str, Asset)>,
}

/// The names of the map routes `/maps/<name>.f32`, with their channel counts, in a fixed list
/// (the only map URLs that exist).
pub const MAP_ROUTES: [(&str, usize); 10] = [
    ("rho_d", 3),
    ("rho_s", 3),
    ("alpha", 1),
    ("rho_s2", 3),
    ("alpha2", 1),
    ("normal", 3),
    ("displacement", 1),
    ("translucency", 3),
    ("residual", 1),
    ("mask", 1),
];

impl Assets {
    /// Prepares the routes for `maps`: `/` (and `/index.html`), `/viewer.js`, `/ward.frag`,
    /// `/maps.json` and `/maps/<name>.f32` for each map present. Non-finite map values are sent as 0.
    /// `/maps.json` names no folder (see [`Assets::for_folder`]).
    pub fn new(maps: &Maps) -> Self {
        Self::build(maps, None)
    }

    /// [`Assets::new`] for maps read from `folder`, which `/maps.json` names (`folder`) and the
    /// page's panel shows.
    pub fn for_folder(maps: &Maps, folder: &std::path::Path) -> Self {
        Self::build(maps, Some(folder))
    }

    fn build(maps: &Maps, folder: Option<&std::path::Path>) -> Self {
        let text = |content_type, s: &str| Asset {
            content_type,
            body: s.as_bytes().into(),
        };
        let mut routes = vec![
            ("/", text(HTML, INDEX_HTML)),
            ("/index.html", text(HTML, INDEX_HTML)),
            ("/viewer.js", text(JAVASCRIPT, VIEWER_JS)),
            ("/ward.frag", text(GLSL, WARD_FRAG)),
            ("/maps.json", text(JSON, &meta_json(maps, folder).to_string())),
        ];
        let m = &maps.material;
        let rgb = |v: &[[f32; 3]]| f32_bytes(v.iter().flatten().copied());
        let gray = |v: &[f32]| f32_bytes(v.iter().copied());
        let mask_f: Vec<f32> = maps.mask.iter().map(|&b| b as f32).collect();
        let mut bodies: Vec<(&'static str, Vec<u8>)> = vec![
            ("/maps/rho_d.f32", rgb(&m.rho_d)),
            ("/maps/rho_s.f32", rgb(&m.rho_s)),
            ("/maps/alpha.f32", gray(&m.alpha)),
            ("/maps/residual.f32", gray(&maps.residual)),
            ("/maps/mask.f32", gray(&mask_f)),
        ];
        if let Some(n) = &maps.normal {
            bodies.push(("/maps/normal.f32", rgb(n)));
        }
        if let Some(d) = &maps.displacement_mm {
            bodies.push(("/maps/displacement.f32", gray(d)));
        }
        if let Some(t) = &maps.translucency {
            bodies.push(("/maps/translucency.f32", rgb(t)));
        }
        if let Some(s) = &maps.second_lobe {
            bodies.push(("/maps/rho_s2.f32", rgb(&s.rho_s)));
            bodies.push(("/maps/alpha2.f32", gray(&s.alpha)));
        }
        for (route, body) in bodies {
            routes.push((
                route,
                Asset {
                    content_type: BINARY,
                    body: body.into(),
                },
            ));
        }
        Self { routes }
    }

    /// The asset for a request target (`/path?query`): the query is ignored, the path must equal
    /// a route exactly (no decoding, no normalisation), so `/../x`, `/%2e%2e/x`, `//etc/passwd`
    /// or `http://host/` find nothing.
    pub fn route(&self, target: &str) -> Option<&Asset> {
        let path = target.split(['?', '#']).next().unwrap_or("");
        self.routes.iter().find(|(r, _)| *r == path).map(|(_, a)| a)
    }

    /// The routes, in serving order.
    pub fn paths(&self) -> impl Iterator<Item = &'static str> + '_ {
        self.routes.iter().map(|(r, _)| *r)
    }
}

/// Little-endian f32 bytes; non-finite values become 0.
fn f32_bytes(values: impl Iterator<Item = f32>) -> Vec<u8> {
    values
        .flat_map(|v| if v.is_finite() { v } else { 0.0 }.to_le_bytes())
        .collect()
}

/// `/maps.json`: the maps folder (as given, `null` when unknown), the capture it was fitted from,
/// size, camera, the maps present and display scales.
fn meta_json(maps: &Maps, folder: Option<&std::path::Path>) -> serde_json::Value {
    let c = &maps.camera;
    let r = c.world_from_camera;
    let present: Vec<&str> = MAP_ROUTES
        .iter()
        .map(|(name, _)| *name)
        .filter(|name| match *name {
            "normal" => maps.normal.is_some(),
            "displacement" => maps.displacement_mm.is_some(),
            "translucency" => maps.translucency.is_some(),
            "rho_s2" | "alpha2" => maps.second_lobe.is_some(),
            _ => true,
        })
        .collect();
    let valid: Vec<bool> = maps.mask.iter().map(|&b| mask::is_valid(b)).collect();
    let m = &maps.material;
    let centre = maps
        .surface_point(maps.width() / 2, maps.height() / 2)
        .unwrap_or_else(crate::Vec3::zeros);
    let (d_min, d_max) = maps.displacement_mm.as_ref().map_or((0.0, 0.0), |d| {
        d.iter()
            .filter(|v| v.is_finite())
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &v| {
                (lo.min(v), hi.max(v))
            })
    });
    let rows = [0, 1, 2].map(|i| [r[(i, 0)], r[(i, 1)], r[(i, 2)]]);
    serde_json::json!({
        "format": "lls-view",
        "version": 1,
        "width": maps.width(),
        "height": maps.height(),
        "folder": folder.map(|f| f.display().to_string()),
        "source": maps.source,
        "model": maps.model.name(),
        "maps": present,
        "camera": {
            "position_mm": [c.position_mm.x, c.position_mm.y, c.position_mm.z],
            "world_from_camera": rows,
            "focal_px": c.intrinsics.focal_px,
            "principal_point_px": c.intrinsics.principal_point_px,
        },
        "centre_mm": [centre.x, centre.y, centre.z],
        "rectified": maps.rectified.map(|g| serde_json::json!({
            "mm_per_px": g.mm_per_px,
            "x0_mm": g.x0_mm,
            "z0_mm": g.z0_mm,
            "region_mm": g.region_mm(maps.width(), maps.height()),
            "view": "top",
        })),
        "scales": {
            "rho_d": percentile_scale(m.rho_d.as_flattened(), &valid, 3),
            "rho_s": percentile_scale(m.rho_s.as_flattened(), &valid, 3),
            "translucency": maps.translucency.as_ref().map_or(1.0, |t| {
                percentile_scale(t.as_flattened(), &valid, 3)
            }),
            "alpha": 2.0,
            "residual": percentile_scale(&maps.residual, &valid, 1),
            "displacement_min_mm": if d_min.is_finite() { d_min } else { 0.0 },
            "displacement_max_mm": if d_max.is_finite() { d_max } else { 0.0 },
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::capture::{Camera, Intrinsics};
    use crate::maps::MaterialMaps;

    fn maps() -> Maps {
        let k = Intrinsics::centred(4, 3, 20.0);
        let mut material = MaterialMaps::new(4, 3);
        material.rho_d[0] = [f32::NAN, 0.5, 1.0];
        Maps::new(material, Camera::tilted(k, crate::Vec3::zeros(), 600.0, 55.0), "t")
    }

    #[test]
    fn routes_are_exact_and_absent_maps_are_missing() {
        let a = Assets::new(&maps());
        assert_eq!(a.route("/").unwrap().content_type, HTML);
        assert_eq!(a.route("/?light=1,2,3&bare=1").unwrap().content_type, HTML);
        assert_eq!(a.route("/maps/rho_d.f32").unwrap().body.len(), 12 * 3 * 4);
        assert!(a.route("/maps/normal.f32").is_none());
        for bad in [
            "",
            "/maps/",
            "/maps/rho_d.f32/",
            "/./viewer.js",
            "/%2e%2e/Cargo.toml",
            "//viewer.js",
        ] {
            assert!(a.route(bad).is_none(), "{bad}");
        }
        let b = &a.route("/maps/rho_d.f32").unwrap().body;
        assert_eq!(&b[0..4], &0f32.to_le_bytes(), "NaN is sent as 0");
        assert_eq!(&b[4..8], &0.5f32.to_le_bytes());
        let meta: serde_json::Value = serde_json::from_slice(&a.route("/maps.json").unwrap().body).unwrap();
        assert_eq!(meta["width"], 4);
        assert_eq!(meta["maps"].as_array().unwrap().len(), 5);
        assert!(meta["folder"].is_null());
        assert!(meta["rectified"].is_null());
        let named = Assets::for_folder(&maps(), std::path::Path::new("scans/ms-maps"));
        let meta: serde_json::Value = serde_json::from_slice(&named.route("/maps.json").unwrap().body).unwrap();
        assert_eq!(
            (meta["folder"].as_str(), meta["source"].as_str()),
            (Some("scans/ms-maps"), Some("t"))
        );
    }

    #[test]
    fn rectified_maps_send_their_grid() {
        let mut m = maps();
        m.rectified = Some(crate::maps::Rectified {
            mm_per_px: 0.5,
            x0_mm: -1.0,
            z0_mm: 2.0,
        });
        let a = Assets::new(&m);
        let meta: serde_json::Value = serde_json::from_slice(&a.route("/maps.json").unwrap().body).unwrap();
        let g = &meta["rectified"];
        assert_eq!(
            (g["mm_per_px"].as_f64(), g["x0_mm"].as_f64(), g["z0_mm"].as_f64()),
            (Some(0.5), Some(-1.0), Some(2.0))
        );
        assert_eq!(g["region_mm"], serde_json::json!([-1.0, 2.0, 1.0, 3.5]));
        // The centre the light orbits is the middle texel's centre, (2, 1) → (0.25, 0, 2.75).
        assert_eq!(meta["centre_mm"], serde_json::json!([0.25, 0.0, 2.75]));
        let frag = std::str::from_utf8(&a.route("/ward.frag").unwrap().body)
            .unwrap()
            .to_string();
        assert!(frag.contains("uniform bool uRectified") && frag.contains("uniform vec3 uGrid"));
    }
}
