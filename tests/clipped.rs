//! Clipped highlights are data (issue 20 §2): the censored fit (`fit::censored`) recovers ρ_s
//! and α of a lobe whose peak clips by 2×, 4× and 8× from its unclipped flanks, or masks the
//! pixel `clipped` when the flanks do not determine the lobe; pixels that do not clip are fitted
//! exactly as before.
//!
//! Measured (80×60, noise-free): gold leaf clipped 2×, 4×, 8× is 100 % valid (censored), ρ_s
//! within 1.1 % and α within 1 %; the specular strip is masked `clipped` (its lobe is the
//! tube's image: see `specular_strip_clipped_2x_4x_8x_is_masked`).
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

/// Material `material` clipped by `factor`: its score and the fractions censored and clipped.
fn clipped_by(material: usize, factor: f64) -> (MaterialScore, f64, f64) {
    let r = float_capture();
    let clip = median_peak(r, material) / factor;
    let out = fit(&r.capture, Some(clip));
    let s = score(&r.sim, &out, material);
    let (censored, clipped) = (
        fraction(&r.sim, &out, material, mask::CENSORED),
        fraction(&r.sim, &out, material, mask::CLIPPED),
    );
    eprintln!(
        "{} clipped {factor}× (clip {clip:.4}): valid {:.1} %, censored {:.1} %, clipped {:.1} %, \
         Δρ_s/ρ_s {:.4}, Δα/α {:.4}",
        s.name,
        100.0 * s.valid_fraction,
        100.0 * censored,
        100.0 * clipped,
        s.rho_s_rel_err,
        s.alpha_rel_err
    );
    (s, censored, clipped)
}

/// The tolerance: ρ_s and α within 10 %, on a material recovered as the flat fit's
/// scored materials are (more than 95 % of its pixels valid, `tests/flat_fit.rs`).
fn recovered(s: &MaterialScore) -> bool {
    s.valid_fraction > 0.95 && s.rho_s_rel_err <= 0.10 && s.alpha_rel_err <= 0.10
}

#[test]
fn gold_clipped_2x_4x_8x_is_recovered() {
    for factor in [2.0, 4.0, 8.0] {
        let (s, censored, _) = clipped_by(GOLD, factor);
        assert!(censored > 0.95, "gold {factor}×: {:.0} % censored", 100.0 * censored);
        // At 8× too the flanks determine the lobe (recovered, not masked).
        assert!(recovered(&s), "gold clipped {factor}×: {s:?}");
    }
}

/// The specular strip (α = 0.01, the table's sharpest entry) is masked `clipped` at 2×, 4× and
/// 8×, by the censored fit's rule 3 (`fit::censored`): a lobe that sharp is the tube's image,
/// whose flanks are the tube's edges, and they do not determine α (fitted, they gave ρ_s and α
/// 15 % off at 2×; see `strip_alpha_is_at_the_tubes_resolution` for why).
#[test]
fn specular_strip_clipped_2x_4x_8x_is_masked() {
    for factor in [2.0, 4.0, 8.0] {
        let (s, censored, clipped) = clipped_by(SPECULAR_STRIP, factor);
        assert!(
            clipped > 0.95,
            "strip {factor}×: {:.0} % censored: {s:?}",
            100.0 * censored
        );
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

/// Why the clipped strip is masked rather than fitted: the tube does not resolve a lobe as sharp
/// as the strip's even when nothing clips. With α entries below the strip's (0.004 to 0.03 a
/// thousandth apart), so that its α is not held at the table's bound, the unclipped strip's α
/// comes out 9.3 % off (ρ_s 2.4 %; gold leaf 0.7 % and 0.1 % in the same fit): the trace of a lobe
/// narrower than the tube's image changes too little with α. A fit to a clipped strip's flanks,
/// which carry less of the lobe, cannot do better than the whole trace.
#[test]
fn strip_alpha_is_at_the_tubes_resolution() {
    let mut settings = FitSettings::default();
    let mut alphas: Vec<f64> = (0..=26).map(|k| 0.004 + 0.001 * k as f64).collect();
    alphas.extend((1..=94).map(|k| 0.03 + 0.005 * k as f64));
    settings.tables.alphas = alphas;
    let r = float_capture();
    let out = fit_with(&r.capture, None, &settings);
    let (strip, gold) = (score(&r.sim, &out, SPECULAR_STRIP), score(&r.sim, &out, GOLD));
    eprintln!("unclipped, α from 0.004: strip {strip:?}, gold {gold:?}");
    assert!(recovered(&gold), "the finer table fits gold leaf: {gold:?}");
    assert!(
        strip.valid_fraction > 0.95 && strip.alpha_rel_err > 0.05,
        "the strip's α is at the tube's resolution (over 5 % off unclipped): {strip:?}"
    );
}
