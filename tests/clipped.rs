//! Clipped highlights are data (issue 20 §2): the censored fit (`fit::censored`) recovers ρ_s
//! and α of a lobe whose peak clips by 2×, 4× and 8× from its unclipped flanks, or masks the
//! pixel `clipped` when the flanks do not determine the lobe; pixels that do not clip are fitted
//! exactly as before.
//!
//! Measured (80×60; median Δ/truth, p99 |Δ|/truth over valid pixels): gold leaf clipped 2×,
//! 4×, 8× is 100 % censored, every pixel within 10 % (noise-free p99 α 0.3 / 0.6 / 1.2 %, ρ_s
//! 1.4 / 2.5 / 2.0 %; 1 % noise α 1.0 / 1.2 / 2.2 %, ρ_s 2.3 / 3.5 / 6.3 %). The specular strip,
//! with tables that resolve its lobe (`strip_tables`), is censored at 100 / 97 / 96 %
//! (noise-free) and its medians are within 10 % (α −0.4 / −2.5 / −4.7 %, ρ_s −1.6 / −0.05 /
//! +9.7 %), but its p99 is not (α 45 / 23 / 34 %, ρ_s 93 / 85 / 625 %): a few wrong censored
//! fits are left valid (open).
//!
//! One small target (its own here: a grey calibration card, the specular strip, paper and
//! gold) is rendered once with float frames, whose samples do not clip; each case states the clip
//! level (`Capture::clip_linear`, as a manifest's `clip_linear` would) at the material's median
//! peak divided by the factor, so the fit sees exactly the samples a camera clipping there would
//! give it (samples at or above the level are left out, only their frames are known). A real
//! exposure raised until the gold clips 4× in 16-bit PNG frames checks the same end to end.

use lls::capture::frames::read_linear;
use lls::capture::frames::FrameFormat;
use lls::capture::{Capture, Response};
use lls::evaluate::{format_scores, score_materials, MaterialScore};
use lls::fit::{fit_capture, FitOutput, FitSettings};
use lls::maps::mask;
use lls::simulate::target::{calibration_strips, named, Sheet};
use lls::simulate::{simulate, SimSettings, Simulated, Target};
use std::sync::OnceLock;

const PAPER: usize = 2;
const GOLD: usize = 3;
const SPECULAR_STRIP: usize = 1;

/// A grey calibration card (ρ 0.18) at the left, the sharp specular strip at the right, grey
/// paper (diffuse only) above and gold leaf below: the diffuse parts stay in range while the
/// gold's and the strip's peaks clip by up to 8× (gold leaf clips at any exposure that keeps
/// the paper in range, issue 20 §2).
struct GoldCard {
    sheet: Sheet,
}

impl GoldCard {
    fn new() -> Self {
        let [_, strip] = calibration_strips();
        let materials = vec![
            named("grey card", [0.18; 3], [0.0; 3], 0.3, false),
            strip,
            named("paper", [0.3, 0.28, 0.25], [0.0; 3], 0.3, true),
            named("gold leaf", [0.08, 0.06, 0.02], [0.9, 0.7, 0.3], 0.05, true),
        ];
        GoldCard {
            sheet: Sheet {
                name: "gold-card",
                width_mm: 100.0,
                depth_mm: 128.0,
                materials,
            },
        }
    }
}

impl Target for GoldCard {
    fn sheet(&self) -> &Sheet {
        &self.sheet
    }
    fn material_id(&self, x: f64, z: f64) -> Option<usize> {
        let (u, w) = self.sheet.inside(x, z)?;
        Some(Sheet::strip(u).unwrap_or(if w < 0.0 { GOLD } else { PAPER }))
    }
}

fn settings(format: FrameFormat, exposure: f64) -> SimSettings {
    SimSettings {
        width: 80,
        height: 60,
        format,
        exposure,
        ..SimSettings::default()
    }
}

struct Rendered {
    _dir: tempfile::TempDir,
    capture: Capture,
    sim: Simulated,
}

fn render(format: FrameFormat, exposure: f64) -> Rendered {
    let dir = tempfile::tempdir().unwrap();
    let scan = dir.path().join("scan");
    std::fs::create_dir_all(&scan).unwrap();
    let sim = simulate(&GoldCard::new(), &settings(format, exposure), &scan, &|_| {}).unwrap();
    let capture = Capture::load(&scan).unwrap();
    Rendered {
        _dir: dir,
        capture,
        sim,
    }
}

/// The float-frame capture at the default exposure (no sample clips).
fn float_capture() -> &'static Rendered {
    static C: OnceLock<Rendered> = OnceLock::new();
    C.get_or_init(|| render(FrameFormat::Exr, SimSettings::default().exposure))
}

/// The float-frame capture with 1 % noise (`noise_rel`, the tests' noisy level).
fn noisy_capture() -> &'static Rendered {
    static C: OnceLock<Rendered> = OnceLock::new();
    C.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let scan = dir.path().join("scan");
        std::fs::create_dir_all(&scan).unwrap();
        let mut st = settings(FrameFormat::Exr, SimSettings::default().exposure);
        st.noise_rel = 0.01;
        let sim = simulate(&GoldCard::new(), &st, &scan, &|_| {}).unwrap();
        let capture = Capture::load(&scan).unwrap();
        Rendered {
            _dir: dir,
            capture,
            sim,
        }
    })
}

/// Tables that resolve the specular strip's lobe: α entries that start below its α = 0.01 (a
/// thousandth apart from 0.004 to 0.03, then 0.005 apart to 0.1; the default table's first
/// entry is the strip's α, where the censored fit's rule 3 masks the pixel), and the tube
/// sampled along its axis four times as finely as by default (128 ψ panels, 8 φ nodes): with
/// the default 32 × 4 the tables' lobe of α = 0.01 is wider than the tube's image of it
/// (`strip_alpha_needs_the_finer_tube_quadrature`).
fn strip_tables() -> lls::tables::TableSettings {
    let mut alphas: Vec<f64> = (0..=26).map(|k| 0.004 + 0.001 * k as f64).collect();
    alphas.extend((1..=14).map(|k| 0.03 + 0.005 * k as f64));
    lls::tables::TableSettings {
        alphas,
        quadrature: FINE_TUBE,
        ..Default::default()
    }
}

/// The tube quadrature of [`strip_tables`].
const FINE_TUBE: lls::tables::cylinder::Quadrature = lls::tables::cylinder::Quadrature {
    psi_panels: 128,
    phi_nodes: 8,
};

fn fit(capture: &Capture, clip: Option<f64>) -> FitOutput {
    fit_with(capture, clip, &FitSettings::default())
}

fn fit_with(capture: &Capture, clip: Option<f64>, settings: &FitSettings) -> FitOutput {
    let mut c = capture.clone();
    c.clip_linear = clip;
    fit_capture(&c, settings, &|_, _| {}).unwrap()
}

/// The median over a material's pixels of each pixel's brightest sample (largest channel) in
/// the pass.
fn median_peak(r: &Rendered, material: usize) -> f64 {
    let w = r.sim.camera.width();
    let pix: Vec<usize> = (0..r.sim.material_id.len())
        .filter(|&k| r.sim.material_id[k] as usize == material)
        .collect();
    let mut peak = vec![0f32; pix.len()];
    for f in &r.capture.passes[0].frames {
        let frame = read_linear(f, &Response::Linear).unwrap();
        for (p, &k) in peak.iter_mut().zip(&pix) {
            let v = frame.pixel(k % w, k / w);
            *p = p.max(v[0].max(v[1]).max(v[2]));
        }
    }
    let mut v: Vec<f64> = peak.iter().map(|&p| p as f64).collect();
    lls::metrics::median(&mut v)
}

fn score(sim: &Simulated, out: &FitOutput, material: usize) -> MaterialScore {
    let s = score_materials(&sim.truth, &out.maps, &sim.material_id, &sim.material_names);
    eprintln!("{}", format_scores(&s));
    s.into_iter().find(|m| m.name == sim.material_names[material]).unwrap()
}

/// The fraction of a material's pixels with mask bit `bit`.
fn fraction(sim: &Simulated, out: &FitOutput, material: usize, bit: u32) -> f64 {
    let pix: Vec<usize> = (0..sim.material_id.len())
        .filter(|&k| sim.material_id[k] as usize == material)
        .collect();
    pix.iter().filter(|&&k| out.maps.mask[k] & bit != 0).count() as f64 / pix.len() as f64
}

/// The tolerance: ρ_s and α within 10 %, on a material recovered as the flat fit's
/// scored materials are (more than 95 % of its pixels valid, `tests/flat_fit.rs`).
fn recovered(s: &MaterialScore) -> bool {
    s.valid_fraction > 0.95 && s.rho_s_rel_err <= 0.10 && s.alpha_rel_err <= 0.10
}

/// One material of a capture clipped by a factor: the fractions of its pixels censored and
/// clipped, and its valid pixels' errors ([`errors`]).
struct Case {
    censored: f64,
    clipped: f64,
    e: Errors,
}

/// Material `material` of `r` clipped by `factor` (its median peak over `factor`), fitted with
/// the tables `tables` (None: the default).
fn case(r: &Rendered, material: usize, factor: f64, tables: Option<lls::tables::TableSettings>) -> Case {
    let clip = median_peak(r, material) / factor;
    let mut settings = FitSettings::default();
    if let Some(t) = tables {
        settings.tables = t;
    }
    let out = fit_with(&r.capture, Some(clip), &settings);
    let c = Case {
        censored: fraction(&r.sim, &out, material, mask::CENSORED),
        clipped: fraction(&r.sim, &out, material, mask::CLIPPED),
        e: errors(&r.sim, &out, material),
    };
    eprintln!(
        "{} clipped {factor}× (clip {clip:.4}): censored {:.1} %, clipped {:.1} %, {:?}",
        r.sim.material_names[material],
        100.0 * c.censored,
        100.0 * c.clipped,
        c.e
    );
    c
}

/// The tolerance, 10 %, on the median and the 99th percentile of |Δρ_s| / ρ_s and
/// |Δα| / α over the material's valid pixels.
const TOLERANCE: f64 = 0.10;

fn within(e: &Errors) -> bool {
    [e.alpha[0].abs(), e.alpha[1], e.rho_s[0].abs(), e.rho_s[1]]
        .iter()
        .all(|&v| v <= TOLERANCE)
}

/// Gold leaf clipped 2×, 4× and 8×, noise-free and with 1 % noise: censored (more than 95 % of
/// its pixels) and within the tolerance at every factor (its flanks determine the lobe at 8×
/// too); no valid pixel beyond the tolerance.
#[test]
fn gold_clipped_2x_4x_8x_is_recovered() {
    for (noise, r) in [("clean", float_capture()), ("1 % noise", noisy_capture())] {
        for factor in [2.0, 4.0, 8.0] {
            let c = case(r, GOLD, factor, None);
            let at = format!("gold {noise} {factor}×: {:?}", c.e);
            assert!(c.censored > 0.95, "{at}: {:.0} % censored", 100.0 * c.censored);
            assert!(within(&c.e), "{at}");
            assert!(c.e.alpha[2] <= TOLERANCE && c.e.rho_s[2] <= TOLERANCE, "{at}");
        }
    }
}

/// The specular strip (α = 0.01), with tables that resolve its lobe ([`strip_tables`]),
/// noise-free and with 1 % noise: clipped 2× and 4× it is censored (more than 95 % of its
/// pixels) with the median Δα/α and Δρ_s/ρ_s within the tolerance; at 8× each pixel is censored
/// or masked `clipped`, and the censored ones' medians are within the tolerance. Not met, and
/// not asserted: the 10 % at the 99th percentile. Measured noise-free at 2×: median
/// Δα/α −0.4 %, Δρ_s/ρ_s −1.6 %, but p99 45 % and 93 %: a few pixels' censored fits are
/// wrong and left valid (why is open: the search's coarse scan, 8 entries apart, spans 0.008
/// in α on this table, against the strip's 0.01).
#[test]
fn specular_strip_clipped_2x_4x_8x_medians_are_recovered() {
    let mut cases = Vec::new();
    for (noise, r) in [("clean", float_capture()), ("1 % noise", noisy_capture())] {
        for factor in [2.0, 4.0, 8.0] {
            cases.push((noise, factor, case(r, SPECULAR_STRIP, factor, Some(strip_tables()))));
        }
    }
    for (noise, factor, c) in &cases {
        let at = format!("strip {noise} {factor}×: {:?}", c.e);
        assert!((c.censored + c.clipped - 1.0).abs() < 1e-9, "{at}: every pixel clips");
        if *factor < 8.0 {
            assert!(c.censored > 0.95, "{at}: {:.0} % censored", 100.0 * c.censored);
        }
        if c.e.count > 0 {
            assert!(
                c.e.alpha[0].abs() <= TOLERANCE && c.e.rho_s[0].abs() <= TOLERANCE,
                "{at}"
            );
        }
    }
}

/// A real exposure: 16-bit PNG frames whose gold peaks reach 4× the clip level.
#[test]
fn gold_over_exposed_4x_in_png_frames_is_recovered() {
    let peak = median_peak(float_capture(), GOLD);
    let clip = 0.995;
    let exposure = SimSettings::default().exposure * 4.0 * clip / peak;
    let r = render(FrameFormat::Png16, exposure);
    let out = fit(&r.capture, None);
    let s = score(&r.sim, &out, GOLD);
    let censored = fraction(&r.sim, &out, GOLD, mask::CENSORED);
    let valid = out.maps.mask.iter().filter(|&&m| mask::is_valid(m)).count() as f64 / out.maps.mask.len() as f64;
    eprintln!(
        "gold at exposure {exposure:.3} (PNG16): censored {:.1} %, Δρ_s/ρ_s {:.4}, Δα/α {:.4}; valid {:.1} % of the image",
        100.0 * censored,
        s.rho_s_rel_err,
        s.alpha_rel_err,
        100.0 * valid
    );
    assert!(censored > 0.95, "{:.0} % censored", 100.0 * censored);
    assert!(recovered(&s), "{s:?}");
}

/// Pixels whose windows do not clip are fitted exactly as without any clip level: bit for bit.
#[test]
fn unclipped_pixels_are_unchanged() {
    let r = float_capture();
    let none = fit(&r.capture, None);
    let clip = median_peak(r, GOLD) / 4.0;
    let some = fit(&r.capture, Some(clip));
    let (a, b) = (&none.maps, &some.maps);
    eprintln!("without a clip level:");
    score(&r.sim, &none, GOLD);
    assert!(a.mask.iter().all(|&m| m & (mask::CLIPPED | mask::CENSORED) == 0));
    let mut same = 0;
    for k in 0..a.mask.len() {
        if b.mask[k] & (mask::CLIPPED | mask::CENSORED) != 0 {
            continue;
        }
        let bits = |m: &lls::maps::Maps| {
            let f = &m.material;
            (
                f.rho_d[k].map(f32::to_bits),
                f.rho_s[k].map(f32::to_bits),
                f.alpha[k].to_bits(),
            )
        };
        assert_eq!(bits(a), bits(b), "pixel {k}");
        assert_eq!(a.residual[k].to_bits(), b.residual[k].to_bits(), "pixel {k}");
        assert_eq!(a.mask[k], b.mask[k], "pixel {k}");
        same += 1;
    }
    // The paper and the diffuse strip never clip there.
    let paper = (0..r.sim.material_id.len())
        .filter(|&k| r.sim.material_id[k] as usize == PAPER)
        .count();
    assert!(same >= paper, "{same} unclipped pixels, {paper} of paper");
}

/// Why the strip needs [`strip_tables`], measured unclipped (80×60, noise-free, median Δα/α;
/// p99 |Δα/α|): with the default tube quadrature (32 ψ panels of 4 nodes along the tube's
/// axis, 4 φ nodes across it) the moments give −9.3 % (p99 60 %: pixels held at the table's
/// first entry, ρ_s p99 115 % off); frames twice as dense change nothing (−9.4 %), so it is
/// not the frame sampling; 8 φ nodes give −4.8 % (p99 60 %); 128 × 8 give −1.9 % (p99 2.3 %).
/// The tables' lobe of α = 0.01 is wider than the tube's image of it: a ψ panel spans about
/// 0.085 rad, against a lobe 2α ≈ 0.02 rad wide. The least-squares refinement against the
/// residual bins reads the same tables and does not remove it (12 bins: +7.5 %, p99 25 %; 64
/// bins: +10.8 %, p99 23 %); at 12 bins a bin is about 15 frames, wider than the strip's lobe.
#[test]
fn strip_alpha_needs_the_finer_tube_quadrature() {
    let r = float_capture();
    let mut settings = FitSettings::default();
    settings.tables.alphas = strip_tables().alphas;
    let coarse = errors(&r.sim, &fit_with(&r.capture, None, &settings), SPECULAR_STRIP);
    settings.tables = strip_tables();
    let fine = errors(&r.sim, &fit_with(&r.capture, None, &settings), SPECULAR_STRIP);
    eprintln!("unclipped strip, default tube quadrature {coarse:?}; 128 × 8 {fine:?}");
    assert!(
        coarse.alpha[1] > TOLERANCE,
        "the default quadrature resolves the strip: {coarse:?}"
    );
    assert!(within(&fine), "{fine:?}");
}

/// A material's valid pixels' errors: Δα/α and Δρ_s/ρ_s (channel sums), each as [signed
/// median, p99 of the magnitude, worst magnitude]; and how many pixels.
#[derive(Debug)]
struct Errors {
    alpha: [f64; 3],
    rho_s: [f64; 3],
    count: usize,
}

fn errors(sim: &Simulated, out: &FitOutput, material: usize) -> Errors {
    let (t, f) = (&sim.truth.material, &out.maps.material);
    let (mut da, mut ds) = (Vec::new(), Vec::new());
    let sum = |v: [f32; 3]| v.iter().map(|&x| x as f64).sum::<f64>();
    for k in 0..sim.material_id.len() {
        if sim.material_id[k] as usize == material && mask::is_valid(out.maps.mask[k]) {
            da.push(f.alpha[k] as f64 / t.alpha[k] as f64 - 1.0);
            ds.push(sum(f.rho_s[k]) / sum(t.rho_s[k]) - 1.0);
        }
    }
    let stats = |v: &[f64]| {
        if v.is_empty() {
            return [0.0; 3];
        }
        let med = lls::metrics::median(&mut v.to_vec());
        let mut a: Vec<f64> = v.iter().map(|x| x.abs()).collect();
        a.sort_by(f64::total_cmp);
        let p99 = a[((a.len() as f64 * 0.99).ceil() as usize).clamp(1, a.len()) - 1];
        [med, p99, a[a.len() - 1]]
    };
    Errors {
        alpha: stats(&da),
        rho_s: stats(&ds),
        count: da.len(),
    }
}
