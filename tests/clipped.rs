//! Clipped highlights are data (issue 20 §2): the censored fit (`fit::censored`) recovers ρ_s
//! and α of a lobe whose peak clips by 2×, 4× and 8× from its unclipped flanks, or masks the
//! pixel `clipped` when the flanks do not determine the lobe; pixels that do not clip are fitted
//! exactly as before.
//!
//! Measured (80×60; median Δ/truth, p99 |Δ|/truth over valid pixels): gold leaf clipped 2×,
//! 4×, 8× is 100 % censored, every pixel within 10 % (noise-free p99 α 0.3 / 0.6 / 1.2 %, ρ_s
//! 1.4 / 2.5 / 2.0 %; 1 % noise α 1.0 / 1.2 / 2.2 %, ρ_s 2.3 / 3.5 / 6.3 %: before the focused
//! tube quadrature and the α entries from 0.004). The specular strip (α = 0.01) is resolved by
//! the default tables unclipped; clipped, its censored fits (with the focused default tables,
//! before rule 4 asked for 8 signal frames a flank: 91–98 % censored, p99 of |Δα|/α 35 / 30 /
//! 47 % at 2× / 4× / 8× while each fit's σ_α was under 5 %) are not determined by its 2–7 edge
//! frames a flank, and it is now masked `clipped`, never valid and wrong. Recovering it is open:
//! with rule 4 relaxed the objective is nearly flat in α (at the true α the model misfits the
//! integrals by 4.7 · 10⁻⁴ of their norm, at the fitted one by 0.8 · 10⁻⁴), and no finer anchor
//! grid, α entries, τ step, frame step, table quadrature or simulator integral brought the p99
//! under 18 % (`fit::censored::MIN_SIGNAL_FRAMES` has the figures).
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

/// Material `material` of `r` clipped by `factor` (its median peak over `factor`).
fn case(r: &Rendered, material: usize, factor: f64) -> Case {
    let clip = median_peak(r, material) / factor;
    let out = fit(&r.capture, Some(clip));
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
            let c = case(r, GOLD, factor);
            let at = format!("gold {noise} {factor}×: {:?}", c.e);
            assert!(c.censored > 0.95, "{at}: {:.0} % censored", 100.0 * c.censored);
            assert!(within(&c.e), "{at}");
            assert!(c.e.alpha[2] <= TOLERANCE && c.e.rho_s[2] <= TOLERANCE, "{at}");
        }
    }
}

/// The specular strip (α = 0.01) clipped 2×, 4× and 8×, noise-free and with 1 % noise, with
/// the default tables: every pixel clips, and each is either censored within the tolerance or
/// masked `clipped` (no valid pixel beyond 10 %). Its lobe's edge spans 2–7 frames a flank, fewer
/// than rule 4 asks (`fit::censored::MIN_SIGNAL_FRAMES`), so it is masked: recovering it is open
/// (the four integrals of so few flank frames hardly fix α; measured there).
#[test]
fn specular_strip_clipped_2x_4x_8x_is_masked_not_wrong() {
    for (noise, r) in [("clean", float_capture()), ("1 % noise", noisy_capture())] {
        for factor in [2.0, 4.0, 8.0] {
            let c = case(r, SPECULAR_STRIP, factor);
            let at = format!("strip {noise} {factor}×: {:?}", c.e);
            assert!((c.censored + c.clipped - 1.0).abs() < 1e-9, "{at}: every pixel clips");
            if c.e.count > 0 {
                assert!(
                    within(&c.e) && c.e.alpha[2] <= TOLERANCE && c.e.rho_s[2] <= TOLERANCE,
                    "{at}"
                );
            }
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

/// The default tables resolve the strip's lobe unclipped (`tables::focus`): the moments' α and
/// ρ_s within the tolerance, median and p99; with the tube sampled uniformly at the default 32 ψ
/// panels × 4 φ nodes they were not (measured before: α −9.3 %, p99 60 %; 128 × 8 gave −1.9 %,
/// p99 2.3 %): a ψ panel spans about 0.085 rad, against a lobe 2α ≈ 0.02 rad wide.
#[test]
fn focused_tables_resolve_the_strip_unclipped() {
    let r = float_capture();
    let mut settings = FitSettings::default();
    settings.tables.focus_sharp_lobes = false;
    let uniform = errors(&r.sim, &fit_with(&r.capture, None, &settings), SPECULAR_STRIP);
    let focused = errors(&r.sim, &fit(&r.capture, None), SPECULAR_STRIP);
    eprintln!("unclipped strip, uniform tube quadrature {uniform:?}; focused {focused:?}");
    assert!(
        uniform.alpha[1] > TOLERANCE,
        "the uniform quadrature resolves the strip: {uniform:?}"
    );
    assert!(within(&focused), "{focused:?}");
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
