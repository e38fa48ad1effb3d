//! Issue 24 §2, two-lobe pixels (§9's mixed materials): on a simulated target whose pixels
//! straddle a sharp and a dull material at known fractions (the simulator's pixel footprint),
//! `lls fit --lobes 2` lifts the relit PSNR of those pixels under raking light by ≥ 6 dB over
//! the single-lobe fit, while pure pixels stay single-lobe at the rule's false-alarm rate and
//! keep the single-lobe fit's maps bit for bit.

use lls::capture::{Camera, Capture};
use lls::fit::refine_pass::Refine;
use lls::fit::two_lobe::FALSE_ALARM;
use lls::fit::{fit_capture, FitOutput, FitSettings};
use lls::maps::{mask, Maps};
use lls::render::{render_point_lights, PointLight};
use lls::simulate::target::{calibration_strips, named};
use lls::simulate::{simulate, Material, SimSettings, Simulated, Target};
use lls::simulate::{NamedMaterial, Sheet};
use lls::Vec3;
use std::sync::OnceLock;

const SHARP: usize = 2;
const DULL: usize = 3;

fn sharp() -> NamedMaterial {
    named("sharp", [0.05, 0.05, 0.06], [0.06; 3], 0.05, true)
}

fn dull() -> NamedMaterial {
    named("dull", [0.3, 0.25, 0.2], [0.05; 3], 0.3, true)
}

/// Bands of image rows: pure sharp, pure dull, then sharp over the fraction 1/4, 1/2, 3/4 of
/// each pixel's width (the rest dull): the fraction of sharp per band.
const BANDS: [f64; 5] = [1.0, 0.0, 0.25, 0.5, 0.75];

/// The test card's sheet with the calibration strips and, between them, the bands of [`BANDS`]
/// laid out in the camera's image (a pixel's footprint lies in one band; in the mixed bands
/// the first `f` of each pixel's width is sharp).
struct Straddle {
    sheet: Sheet,
    camera: Camera,
}

impl Straddle {
    fn new(camera: Camera) -> Self {
        let mut materials = calibration_strips().to_vec();
        materials.extend([sharp(), dull()]);
        Self {
            sheet: Sheet {
                name: "straddle",
                width_mm: 100.0,
                depth_mm: 128.0,
                materials,
            },
            camera,
        }
    }

    /// The band of image row coordinate `v` (None: off the image).
    fn band(&self, v: f64) -> Option<usize> {
        let h = self.camera.height() as f64;
        (0.0..h)
            .contains(&v)
            .then(|| ((v / h * BANDS.len() as f64) as usize).min(BANDS.len() - 1))
    }
}

impl Target for Straddle {
    fn sheet(&self) -> &Sheet {
        &self.sheet
    }
    fn material_id(&self, x: f64, z: f64) -> Option<usize> {
        let (u, _) = self.sheet.inside(x, z)?;
        if let Some(strip) = Sheet::strip(u) {
            return Some(strip);
        }
        let (px, py) = self.camera.project(&Vec3::new(x, 0.0, z))?;
        let f = BANDS[self.band(py)?];
        Some(if px - px.floor() < f { SHARP } else { DULL })
    }
}

struct Case {
    _dir: tempfile::TempDir,
    sim: Simulated,
    target: Straddle,
    one: FitOutput,
    two: FitOutput,
}

fn case() -> &'static Case {
    static C: OnceLock<Case> = OnceLock::new();
    C.get_or_init(|| {
        let s = SimSettings {
            width: 64,
            height: 48,
            noise_rel: 0.01,
            read_noise: 0.001,
            pixel_samples: 2,
            frames: Some(200),
            spread_frames: true,
            seed: 26,
            ..SimSettings::default()
        };
        let target = Straddle::new(s.camera());
        let dir = tempfile::tempdir().unwrap();
        let scan = dir.path().join("scan");
        std::fs::create_dir_all(&scan).unwrap();
        let t = std::time::Instant::now();
        let sim = simulate(&target, &s, &scan, &|_| {}).unwrap();
        eprintln!("simulated: {:.2} s", t.elapsed().as_secs_f64());
        let capture = Capture::load(&scan).unwrap();
        eprintln!("frames: {}", capture.passes[0].frames.len());
        let fit = |refine| {
            let t = std::time::Instant::now();
            let settings = FitSettings {
                refine,
                ..Default::default()
            };
            let out = fit_capture(&capture, &settings, &|_, _| {}).unwrap();
            eprintln!("{refine:?}: {:.2} s", t.elapsed().as_secs_f64());
            out
        };
        Case {
            one: fit(Refine::Lsq),
            two: fit(Refine::TwoLobes),
            sim,
            target,
            _dir: dir,
        }
    })
}

/// The object's pixels of each band: (pixel index, fraction of sharp), away from the strips
/// and the bands' edges by a pixel.
fn band_pixels(c: &Case) -> Vec<(usize, f64)> {
    let (w, h) = (c.sim.truth.width(), c.sim.truth.height());
    let id = |i: usize, j: usize| c.sim.material_id[j * w + i] as usize;
    let mut out = Vec::new();
    for j in 1..h - 1 {
        for i in 1..w - 1 {
            let near = [(i - 1, j), (i + 1, j), (i, j - 1), (i, j + 1), (i, j)];
            if near.iter().any(|&(a, b)| !matches!(id(a, b), SHARP | DULL)) {
                continue;
            }
            let bands: Vec<_> = [j - 1, j, j + 1]
                .iter()
                .map(|&b| c.target.band(b as f64 + 0.5))
                .collect();
            if bands.iter().any(|b| *b != bands[1]) {
                continue;
            }
            out.push((j * w + i, BANDS[bands[1].unwrap()]));
        }
    }
    out
}

/// Lights low over the card (about 15–25° above it): opposite the camera, to its side and
/// behind it, each at unit irradiance at normal incidence at the origin.
fn raking_lights() -> Vec<PointLight> {
    [(0.0, 150.0, -550.0), (-550.0, 200.0, -100.0), (400.0, 120.0, 400.0)]
        .iter()
        .map(|&(x, y, z)| {
            let p = Vec3::new(x, y, z);
            PointLight {
                position_mm: p,
                intensity: [p.norm_squared(); 3],
            }
        })
        .collect()
}

/// The truth relit: each pixel's fraction of the sharp material's radiance and the rest of the
/// dull's (both at the pixel's centre).
fn truth_render(c: &Case, lights: &[PointLight], pixels: &[(usize, f64)]) -> Vec<[f32; 3]> {
    let of = |m: Material| {
        let mut t: Maps = c.sim.truth.clone();
        t.material.rho_d.fill(m.rho_d.map(|v| v as f32));
        t.material.rho_s.fill(m.rho_s.map(|v| v as f32));
        t.material.alpha.fill(m.alpha as f32);
        render_point_lights(&t, lights)
    };
    let (a, b) = (of(sharp().material), of(dull().material));
    pixels
        .iter()
        .map(|&(p, f)| [0, 1, 2].map(|ch| (f * a[p][ch] as f64 + (1.0 - f) * b[p][ch] as f64) as f32))
        .collect()
}

/// PSNR of `fit`'s relit `pixels` against the truth (peak: the truth's largest value).
fn psnr(c: &Case, fit: &Maps, lights: &[PointLight], pixels: &[(usize, f64)]) -> f64 {
    let truth = truth_render(c, lights, pixels);
    let relit = render_point_lights(fit, lights);
    let got: Vec<[f32; 3]> = pixels.iter().map(|&(p, _)| relit[p]).collect();
    lls::metrics::psnr(&truth, &got, None)
}

#[test]
fn mixed_pixels_relight_better_with_two_lobes() {
    let c = case();
    let all = band_pixels(c);
    let mixed: Vec<_> = all
        .iter()
        .copied()
        .filter(|&(p, f)| {
            f > 0.0 && f < 1.0 && mask::is_valid(c.one.maps.mask[p]) && mask::is_valid(c.two.maps.mask[p])
        })
        .collect();
    assert!(mixed.len() > 400, "{} mixed pixels", mixed.len());
    let flagged = mixed
        .iter()
        .filter(|&&(p, _)| c.two.maps.mask[p] & mask::TWO_LOBES != 0)
        .count();
    let all_flagged = c.two.maps.mask.iter().filter(|&&m| m & mask::TWO_LOBES != 0).count();
    eprintln!(
        "mixed pixels: {flagged} of {} with two lobes ({all_flagged} in all)",
        mixed.len()
    );
    for (k, light) in raking_lights().into_iter().enumerate() {
        let l = [light];
        let (one, two) = (psnr(c, &c.one.maps, &l, &mixed), psnr(c, &c.two.maps, &l, &mixed));
        eprintln!("raking light {k}: one lobe {one:.2} dB, two lobes {two:.2} dB");
        assert!(two >= one + 6.0, "light {k}: {two:.2} dB against {one:.2} dB");
    }
}

#[test]
fn pure_pixels_stay_single_lobe() {
    let c = case();
    let pure: Vec<usize> = band_pixels(c)
        .into_iter()
        .filter(|&(p, f)| (f == 0.0 || f == 1.0) && mask::is_valid(c.two.maps.mask[p]))
        .map(|(p, _)| p)
        .collect();
    let flagged = pure
        .iter()
        .filter(|&&p| c.two.maps.mask[p] & mask::TWO_LOBES != 0)
        .count();
    // The rule's rate, and a count a Poisson variable of that mean exceeds with p < 10⁻³.
    let mean = FALSE_ALARM * pure.len() as f64;
    let bound = (mean + 3.1 * mean.sqrt() + 3.0).ceil() as usize;
    eprintln!(
        "pure pixels: {flagged} of {} with two lobes (mean {mean:.2} at the rule's rate)",
        pure.len()
    );
    assert!(pure.len() > 400, "{} pure pixels", pure.len());
    assert!(
        flagged <= bound,
        "{flagged} of {} pure pixels flagged (bound {bound})",
        pure.len()
    );
    // Every single-lobe pixel keeps the single-lobe fit's maps, bit for bit.
    let (a, b) = (&c.one.maps, &c.two.maps);
    let sl = b.second_lobe.as_ref().expect("a two-lobe fit has the second-lobe maps");
    for p in (0..a.mask.len()).filter(|&p| b.mask[p] & mask::TWO_LOBES == 0) {
        assert_eq!(a.mask[p], b.mask[p], "pixel {p}: mask");
        assert_eq!(
            a.material.rho_d[p].map(f32::to_bits),
            b.material.rho_d[p].map(f32::to_bits)
        );
        assert_eq!(
            a.material.rho_s[p].map(f32::to_bits),
            b.material.rho_s[p].map(f32::to_bits)
        );
        assert_eq!(a.material.alpha[p].to_bits(), b.material.alpha[p].to_bits());
        assert_eq!(sl.rho_s[p], [0.0; 3], "pixel {p}: ρ_s2 of a one-lobe pixel");
    }
}

/// The second lobe's maps go into the maps folder (listed in maps.toml) and come back as
/// written; a one-lobe fit writes none.
#[test]
fn second_lobe_maps_round_trip() {
    let c = case();
    let dir = tempfile::tempdir().unwrap();
    lls::maps::io::write_maps(dir.path(), &c.two.maps).unwrap();
    let files = lls::maps::io::listed_files(dir.path()).unwrap();
    for f in ["rho_s2.exr", "alpha2.exr"] {
        assert!(
            files.iter().any(|x| x == f) && dir.path().join(f).is_file(),
            "{f}: {files:?}"
        );
    }
    let back = lls::maps::io::read_maps(dir.path()).unwrap();
    assert_eq!(back.second_lobe, c.two.maps.second_lobe);
    assert_eq!(back.mask, c.two.maps.mask);
    let dir1 = tempfile::tempdir().unwrap();
    lls::maps::io::write_maps(dir1.path(), &c.one.maps).unwrap();
    assert!(!dir1.path().join("rho_s2.exr").exists());
    assert!(lls::maps::io::read_maps(dir1.path()).unwrap().second_lobe.is_none());
}
