//! `lls export maps/ --openlime dir/`: a package for the OpenLIME web viewer's BRDF layer
//! (`LayerBRDF` / `ShaderBRDF.js`, cnr-isti-vclab/openlime), which renders isotropic Ward
//! (paper §5, eq. 1; relighting as in §9) from four images:
//!
//! | channel | file | content |
//! |---|---|---|
//! | `kd` | `kd.png` or `kd.dzi` | ρ_d, sRGB 8-bit (the shader divides by π) |
//! | `ks` | `ks.png` or `ks.dzi` | ρ_s, sRGB 8-bit, clamped to [0, 1] |
//! | `normals` | `normals.png` or `.dzi` | (n + 1)/2, linear 8-bit, in the frame x = world +x, y = world −z (image up), z = world +y |
//! | `gloss` | `gloss.png` or `.dzi` | gray 8-bit g with α = (1 − g·(g_max − g_min) − g_min)⁴, g_min = 1 − α_max^¼, g_max = 1 − α_min^¼ |
//!
//! α_min, α_max are the layer's `alphaLimits` (default 0.01, 0.5, OpenLIME's default); α outside
//! is clamped. `info.json` holds the layer options to pass to `new OpenLIME.Layer(...)`
//! (`type: "brdf"`, `layout`, `channels`, `colorspaces`, `alphaLimits`), plus the size and what
//! each file encodes; `index.html` is a minimal page using it (it expects OpenLIME's
//! `js/openlime.min.js`, `css/skin.css` and `skin/skin.svg` next to it, `docs/export.md`).
//!
//! Maps larger than `tile_threshold` pixels on a side are written as DeepZoom pyramids
//! (`<channel>.dzi` + `<channel>_files/<level>/<col>_<row>.png`, tile size [`TILE_SIZE`] = 256,
//! overlap 1, PNG; level L is the image halved (2×2 box filter of the code values, sizes rounded
//! up) max_level − L times, max_level = ⌈log₂ max(W, H)⌉, so level 0 is 1 × 1 pixel) with
//! `layout: "deepzoom1px"`, OpenLIME's name for a pyramid with a 1-pixel root; smaller maps as
//! single PNGs with `layout: "image"`.
//!
//! How OpenLIME reads the pyramid (`LayoutTiles.initDeepzoom`): it counts
//! n = ⌈log₂(max(W, H)/TileSize)⌉ + 1 levels and, for `deepzoom1px`, asks for file level
//! ℓ + ⌈log₂ TileSize⌉ for its level ℓ ∈ 0..n. With TileSize = 256 that top level is exactly
//! max_level for every size; with the usual 254 it is one past the full image whenever
//! max(W, H) lies in (254·2^k, 256·2^k] (4096, for one), so the tile size is 256.
//!
//! Maps in the capture camera's pixel grid stay there; OpenLIME views them as an image with the
//! viewer overhead (V = +z), so oblique captures appear with their perspective. Rectified maps
//! ([`Maps::rectified`], `lls rectify`) are what OpenLIME assumes: a top view, image right =
//! world +x, image up = world −z, so its viewer overhead is the world's +y and the `normals`
//! frame above is OpenLIME's own (x right, y up, z towards the viewer; `ShaderBRDF.js` decodes
//! n = 2·texel − 1). Their `info.json` holds the grid (`rectified`: `mm_per_px`, `region_mm`),
//! and `index.html` passes `pixelSize` (mm per pixel) to `UIBasic`, which then shows OpenLIME's
//! scale bar.

use crate::atomic::OutputDir;
use crate::image_io::png::encode_u8;
use crate::image_io::{srgb_encode, to_u8};
use crate::maps::Maps;
use crate::{LlsError, Result};
use std::path::Path;

/// DeepZoom tile size: a power of two, so that OpenLIME's `deepzoom1px` level arithmetic lands on
/// the pyramid's levels for every image size (module docs).
pub const TILE_SIZE: usize = 256;
/// DeepZoom tile overlap, pixels on each inner side of a tile.
pub const TILE_OVERLAP: usize = 1;
/// `info.json`'s layout for tiled maps: OpenLIME's name for a DeepZoom pyramid with a 1-pixel root.
pub const TILED_LAYOUT: &str = "deepzoom1px";

/// Settings of the package.
#[derive(Clone, Debug, PartialEq)]
pub struct OpenLimeSettings {
    /// [α_min, α_max] of the gloss encoding.
    pub alpha_limits: [f32; 2],
    /// Maps wider or taller than this are tiled (DeepZoom).
    pub tile_threshold: usize,
}

impl Default for OpenLimeSettings {
    fn default() -> Self {
        Self {
            alpha_limits: [0.01, 0.5],
            tile_threshold: 2048,
        }
    }
}

/// (g_min, g_max) of the gloss encoding for `alpha_limits`.
fn gloss_range(alpha_limits: [f32; 2]) -> (f32, f32) {
    (1.0 - alpha_limits[1].powf(0.25), 1.0 - alpha_limits[0].powf(0.25))
}

/// α → gloss g ∈ [0, 1] (α clamped to the limits).
pub fn alpha_to_gloss(alpha: f32, alpha_limits: [f32; 2]) -> f32 {
    let (gmin, gmax) = gloss_range(alpha_limits);
    let a = if alpha.is_finite() {
        alpha.clamp(alpha_limits[0], alpha_limits[1])
    } else {
        alpha_limits[1]
    };
    ((1.0 - a.powf(0.25) - gmin) / (gmax - gmin)).clamp(0.0, 1.0)
}

/// gloss → α, as `ShaderBRDF.js` decodes it.
pub fn gloss_to_alpha(gloss: f32, alpha_limits: [f32; 2]) -> f32 {
    let (gmin, gmax) = gloss_range(alpha_limits);
    (1.0 - gloss * (gmax - gmin) - gmin).powi(4)
}

/// One 8-bit image being exported.
struct Plane {
    width: usize,
    height: usize,
    channels: usize,
    data: Vec<f32>,
}

impl Plane {
    fn half(&self) -> Plane {
        let (w, h) = (self.width.div_ceil(2), self.height.div_ceil(2));
        let c = self.channels;
        let mut data = vec![0.0; w * h * c];
        for j in 0..h {
            for i in 0..w {
                for ch in 0..c {
                    let mut s = 0.0;
                    let mut n = 0.0;
                    for (si, sj) in [
                        (2 * i, 2 * j),
                        (2 * i + 1, 2 * j),
                        (2 * i, 2 * j + 1),
                        (2 * i + 1, 2 * j + 1),
                    ] {
                        if si < self.width && sj < self.height {
                            s += self.data[(sj * self.width + si) * c + ch];
                            n += 1.0;
                        }
                    }
                    data[(j * w + i) * c + ch] = s / n;
                }
            }
        }
        Plane {
            width: w,
            height: h,
            channels: c,
            data,
        }
    }

    fn crop_png(&self, what: &Path, x0: usize, y0: usize, x1: usize, y1: usize) -> Result<Vec<u8>> {
        let c = self.channels;
        let mut raw = Vec::with_capacity((x1 - x0) * (y1 - y0) * c);
        for y in y0..y1 {
            for x in x0..x1 {
                for ch in 0..c {
                    raw.push(to_u8(self.data[(y * self.width + x) * c + ch]));
                }
            }
        }
        encode_u8(what, x1 - x0, y1 - y0, c, &raw)
    }
}

/// Writes `<name>.dzi` and `<name>_files/` into `dir`.
fn write_deepzoom(dir: &Path, name: &str, plane: Plane) -> Result<()> {
    let max_level = (plane.width.max(plane.height) as f64).log2().ceil() as usize;
    let dzi = format!(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<Image xmlns=\"http://schemas.microsoft.com/deepzoom/2008\" \
         Format=\"png\" Overlap=\"{TILE_OVERLAP}\" TileSize=\"{TILE_SIZE}\">\n  <Size Width=\"{}\" Height=\"{}\"/>\n</Image>\n",
        plane.width, plane.height
    );
    crate::atomic::write_file(&dir.join(format!("{name}.dzi")), dzi.as_bytes())?;
    let files = dir.join(format!("{name}_files"));
    let mut level_plane = plane;
    for level in (0..=max_level).rev() {
        let ldir = files.join(level.to_string());
        std::fs::create_dir_all(&ldir).map_err(|e| LlsError::io(&ldir, e))?;
        let (w, h) = (level_plane.width, level_plane.height);
        for row in 0..h.div_ceil(TILE_SIZE) {
            for col in 0..w.div_ceil(TILE_SIZE) {
                let x0 = (col * TILE_SIZE).saturating_sub(TILE_OVERLAP);
                let y0 = (row * TILE_SIZE).saturating_sub(TILE_OVERLAP);
                let x1 = ((col + 1) * TILE_SIZE + TILE_OVERLAP).min(w);
                let y1 = ((row + 1) * TILE_SIZE + TILE_OVERLAP).min(h);
                let path = ldir.join(format!("{col}_{row}.png"));
                let png = level_plane.crop_png(&path, x0, y0, x1, y1)?;
                crate::atomic::write_file(&path, &png)?;
            }
        }
        if level > 0 {
            level_plane = level_plane.half();
        }
    }
    Ok(())
}

/// The `index.html` that shows `layer` in OpenLIME's viewer; `mm_per_px` (rectified maps) gives
/// `UIBasic` the pixel size its scale bar needs.
fn viewer_html(layer: &serde_json::Value, mm_per_px: Option<f64>) -> String {
    let ui = match mm_per_px {
        Some(s) => format!("{{ pixelSize: {s}, showScale: true }}"),
        None => "{}".into(),
    };
    format!(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head><meta charset=\"UTF-8\"><title>lls BRDF</title>\n\
         <link rel=\"stylesheet\" href=\"css/skin.css\"></head>\n<body style=\"margin:0;background:black\">\n\
         <div class=\"openlime\" style=\"width:100vw;height:100vh\"></div>\n<script src=\"js/openlime.min.js\"></script>\n\
         <script>\nconst lime = new OpenLIME.Viewer('.openlime');\n\
         const layer = new OpenLIME.Layer({layer});\nlime.canvas.addLayer('brdf', layer);\nnew OpenLIME.UIBasic(lime, {ui});\n</script>\n</body>\n</html>\n",
        layer = serde_json::to_string(&layer).unwrap_or_default()
    )
}

/// Refuses alpha limits outside 0 < α_min < α_max ≤ 1 and a tiling threshold below one tile.
fn check_settings(settings: &OpenLimeSettings) -> Result<()> {
    let [amin, amax] = settings.alpha_limits;
    if !(amin > 0.0 && amax > amin && amax <= 1.0) {
        return Err(LlsError::setting(
            "alpha-limits",
            format!("expected 0 < α_min < α_max ≤ 1, found {amin}, {amax}"),
        ));
    }
    if settings.tile_threshold < TILE_SIZE {
        return Err(LlsError::setting(
            "tile-threshold",
            format!(
                "expected at least {TILE_SIZE} pixels (one tile: OpenLIME cannot read a pyramid smaller than its tile), found {}",
                settings.tile_threshold
            ),
        ));
    }
    Ok(())
}

/// Writes the OpenLIME package into the output folder `out` (which the caller commits, so that
/// it lands together with a command's other outputs; see the module docs).
pub fn write_openlime(maps: &Maps, out: &OutputDir, settings: &OpenLimeSettings) -> Result<()> {
    check_settings(settings)?;
    let [amin, amax] = settings.alpha_limits;
    let dir = out.final_path();
    let (w, h) = (maps.width(), maps.height());
    let m = &maps.material;
    let srgb = |v: &[[f32; 3]]| v.iter().flat_map(|p| p.map(srgb_encode)).collect::<Vec<f32>>();
    let normals: Vec<f32> = match &maps.normal {
        Some(n) => n
            .iter()
            .flat_map(|v| [(v[0] + 1.0) * 0.5, (-v[2] + 1.0) * 0.5, (v[1] + 1.0) * 0.5])
            .collect(),
        None => [0.5, 0.5, 1.0].repeat(w * h),
    };
    let gloss: Vec<f32> = m
        .alpha
        .iter()
        .map(|&a| alpha_to_gloss(a, settings.alpha_limits))
        .collect();
    let planes = [
        ("kd", 3, srgb(&m.rho_d)),
        ("ks", 3, srgb(&m.rho_s)),
        ("normals", 3, normals),
        ("gloss", 1, gloss),
    ];
    let tiled = w.max(h) > settings.tile_threshold;
    let mut channels = serde_json::Map::new();
    for (name, c, data) in planes {
        let plane = Plane {
            width: w,
            height: h,
            channels: c,
            data,
        };
        if tiled {
            write_deepzoom(out.path(), name, plane)?;
            channels.insert(name.into(), format!("{name}.dzi").into());
        } else {
            let file = format!("{name}.png");
            let png = plane.crop_png(&dir.join(&file), 0, 0, w, h)?;
            crate::atomic::write_file(&out.path().join(&file), &png)?;
            channels.insert(name.into(), file.into());
        }
    }
    // As written (0.01, not the f32's 0.009999999776…).
    let limits = [amin, amax].map(|v| v.to_string().parse::<f64>().unwrap_or(v as f64));
    let layer = serde_json::json!({
        "type": "brdf",
        "layout": if tiled { TILED_LAYOUT } else { "image" },
        "channels": channels,
        "colorspaces": { "kd": "srgb", "ks": "srgb" },
        "alphaLimits": limits,
    });
    let mut info = serde_json::json!({
        "format": "lls-openlime",
        "version": 1,
        "width": w,
        "height": h,
        "source": maps.source,
        "layer": layer,
        "encoding": {
            "kd": "rho_d (Lambertian albedo), sRGB 8-bit",
            "ks": "rho_s (Ward specular coefficient of eq. 1), sRGB 8-bit, clamped to [0, 1]",
            "normals": "(n + 1)/2, linear; x = world +x, y = world -z (image up), z = world +y",
            "gloss": "alpha = (1 - gloss*(gmax - gmin) - gmin)^4, gmin = 1 - alphaLimits[1]^(1/4), gmax = 1 - alphaLimits[0]^(1/4)",
        },
    });
    if let Some(r) = &maps.rectified {
        info["rectified"] = serde_json::json!({
            "mm_per_px": r.mm_per_px,
            "region_mm": r.region_mm(w, h),
            "view": "top view of the object's plane: image right = world +x, image up = world -z",
        });
    }
    let text = serde_json::to_string_pretty(&info).map_err(|e| LlsError::setting("openlime", e.to_string()))?;
    crate::atomic::write_file(&out.path().join("info.json"), text.as_bytes())?;
    let html = viewer_html(&layer, maps.rectified.map(|r| r.mm_per_px));
    crate::atomic::write_file(&out.path().join("index.html"), html.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::capture::{Camera, Intrinsics};
    use crate::maps::MaterialMaps;

    /// `w`×`h` maps with a gradient in every channel.
    fn maps(w: usize, h: usize) -> Maps {
        let k = Intrinsics {
            width: w as u32,
            height: h as u32,
            focal_px: w as f64,
            principal_point_px: [w as f64 / 2.0, h as f64 / 2.0],
        };
        let mut material = MaterialMaps::new(w, h);
        for (k, v) in material.rho_d.iter_mut().enumerate() {
            *v = [(k % w) as f32 / w as f32, (k / w) as f32 / h as f32, 0.5];
        }
        Maps {
            material,
            residual: vec![0.0; w * h],
            mask: vec![0; w * h],
            displacement_mm: None,
            normal: None,
            translucency: None,
            camera: Camera::tilted(k, crate::Vec3::zeros(), 600.0, 30.0),
            source: "t".into(),
            tile: None,
            rectified: None,
            model: crate::brdf::Model::Ward,
            uncertainty: None,
            second_lobe: None,
        }
    }

    /// One tile OpenLIME asks for: its file level, column, row, and the size in pixels OpenLIME
    /// maps it onto (inner extent, possibly fractional, plus the overlaps it expects).
    struct Request {
        level: usize,
        x: usize,
        y: usize,
        width: f64,
        height: f64,
        /// Whether the file's level has a column (row) past the last one OpenLIME counts.
        extra_x: bool,
        extra_y: bool,
    }

    /// Every tile OpenLIME's `deepzoom1px` layout can request for a `w`×`h` DZI of tile size `ts`
    /// and overlap `over`, as `LayoutTiles` computes it (`initDeepzoom`: level count and skipped
    /// levels; `initBoxes`: tiles per level, halving the size with `>>> 1`; `tileCoords`: the
    /// extent a tile covers and the overlaps it expects).
    fn openlime_requests(w: usize, h: usize, ts: usize, over: usize) -> Vec<Request> {
        let nlevels = ((w.max(h) as f64 / ts as f64).log2().ceil() as i64 + 1).max(0) as usize;
        let skip = (ts as f64).log2().ceil() as usize;
        let mut out = Vec::new();
        for level in 0..nlevels {
            let il = nlevels - 1 - level;
            let (lw, lh) = (w >> il, h >> il);
            let (qx, qy) = (lw.div_ceil(ts), lh.div_ceil(ts));
            let side = ts << il;
            let full = |n: usize| (n.div_ceil(1 << il)).div_ceil(ts);
            for y in 0..qy {
                for x in 0..qx {
                    let tx = side.min(w - side * x) as f64 / (1 << il) as f64;
                    let ty = side.min(h - side * y) as f64 / (1 << il) as f64;
                    let ov = |i: usize, last: usize| (over * (i > 0) as usize + over * (i < last) as usize) as f64;
                    out.push(Request {
                        level: level + skip,
                        x,
                        y,
                        width: tx + ov(x, qx - 1),
                        height: ty + ov(y, qy - 1),
                        extra_x: full(w) > qx,
                        extra_y: full(h) > qy,
                    });
                }
            }
        }
        out
    }

    /// The package's tile tree against the layout its `info.json` declares: every tile OpenLIME
    /// requests exists, is a PNG of the size it maps the tile onto (one more pixel only where the
    /// level holds a last column or row OpenLIME's rounding down does not count), and the top level
    /// it requests is the full image.
    #[test]
    fn deepzoom_tiles_are_those_openlime_requests() {
        let tmp = tempfile::tempdir().unwrap();
        // A generic size, a power of two (where a 254 tile would send OpenLIME one level past the
        // full image) and one just over it (a level whose size OpenLIME rounds down).
        for (w, h) in [(600, 300), (512, 256), (513, 257)] {
            let out = OutputDir::create(&tmp.path().join(format!("ol{w}")), false).unwrap();
            let settings = OpenLimeSettings {
                tile_threshold: 256,
                ..Default::default()
            };
            write_openlime(&maps(w, h), &out, &settings).unwrap();
            let dir = out.commit().unwrap();
            let info: serde_json::Value =
                serde_json::from_slice(&std::fs::read(dir.join("info.json")).unwrap()).unwrap();
            assert_eq!(info["layer"]["layout"], "deepzoom1px");
            assert_eq!(info["layer"]["alphaLimits"], serde_json::json!([0.01, 0.5]));
            let requests = openlime_requests(w, h, TILE_SIZE, TILE_OVERLAP);
            let max_level = (w.max(h) as f64).log2().ceil() as usize;
            assert_eq!(requests.iter().map(|r| r.level).max(), Some(max_level), "{w}×{h}");
            for c in ["kd", "ks", "normals", "gloss"] {
                let dzi = std::fs::read_to_string(dir.join(format!("{c}.dzi"))).unwrap();
                assert!(dzi.contains(&format!("TileSize=\"{TILE_SIZE}\"")), "{dzi}");
                for r in &requests {
                    let p = dir.join(format!("{c}_files/{}/{}_{}.png", r.level, r.x, r.y));
                    let (tw, th) = image::image_dimensions(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
                    let ok = |got: u32, want: f64, extra: bool| {
                        let d = got as f64 - want.ceil();
                        d == 0.0 || (extra && d == 1.0)
                    };
                    assert!(
                        ok(tw, r.width, r.extra_x) && ok(th, r.height, r.extra_y),
                        "{}: {tw}×{th}, OpenLIME maps it onto {}×{}",
                        p.display(),
                        r.width,
                        r.height
                    );
                }
            }
        }
    }

    #[test]
    fn rectified_maps_carry_their_scale_to_info_and_the_page() {
        let tmp = tempfile::tempdir().unwrap();
        let mut m = maps(40, 30);
        m.normal = Some(vec![[0.6, 0.8, 0.0]; 40 * 30]);
        m.rectified = Some(crate::maps::Rectified {
            mm_per_px: 0.1,
            x0_mm: -2.0,
            z0_mm: -1.5,
        });
        let out = OutputDir::create(&tmp.path().join("ol"), false).unwrap();
        write_openlime(&m, &out, &OpenLimeSettings::default()).unwrap();
        let dir = out.commit().unwrap();
        let info: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.join("info.json")).unwrap()).unwrap();
        assert_eq!(info["rectified"]["mm_per_px"], 0.1);
        assert_eq!(
            info["rectified"]["region_mm"],
            serde_json::json!([-2.0, -1.5, 2.0, 1.5])
        );
        let html = std::fs::read_to_string(dir.join("index.html")).unwrap();
        assert!(
            html.contains("new OpenLIME.UIBasic(lime, { pixelSize: 0.1, showScale: true })"),
            "{html}"
        );
        // A normal tilted to world +x leans right in OpenLIME's frame (red above ½, green ½).
        let n = image::open(dir.join("normals.png")).unwrap().into_rgb8();
        assert_eq!(n.get_pixel(0, 0).0, [204, 128, 230]);
        let out = OutputDir::create(&tmp.path().join("ol2"), false).unwrap();
        write_openlime(&maps(40, 30), &out, &OpenLimeSettings::default()).unwrap();
        let dir = out.commit().unwrap();
        assert!(std::fs::read_to_string(dir.join("index.html"))
            .unwrap()
            .contains("UIBasic(lime, {})"));
    }

    #[test]
    fn tile_threshold_below_a_tile_is_refused() {
        let tmp = tempfile::tempdir().unwrap();
        let out = OutputDir::create(&tmp.path().join("ol"), false).unwrap();
        let settings = OpenLimeSettings {
            tile_threshold: 16,
            ..Default::default()
        };
        let e = write_openlime(&maps(40, 30), &out, &settings).unwrap_err().to_string();
        assert!(e.contains("tile-threshold") && e.contains("256"), "{e}");
    }

    #[test]
    fn gloss_roundtrip() {
        let lim = [0.01, 0.5];
        for k in 0..=100 {
            let a = 0.01 + 0.49 * k as f32 / 100.0;
            let back = gloss_to_alpha(alpha_to_gloss(a, lim), lim);
            assert!((back - a).abs() < 1e-5, "{a} → {back}");
        }
        assert_eq!(alpha_to_gloss(0.5, lim), 0.0);
        assert_eq!(alpha_to_gloss(0.01, lim), 1.0);
        assert_eq!(alpha_to_gloss(2.0, lim), 0.0);
    }
}
