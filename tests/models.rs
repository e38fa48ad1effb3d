//! Issue 24 §1, a model per fit: for GGX and Beckmann, the test card rendered by the simulator's
//! own integration of that model (`lls simulate --model`), clean and with 1 % noise, fitted with
//! the matching `--model`: ρ_d within 0.01, ρ_s and α within 5 % clean / 10 % noisy, relit PSNR
//! under three unseen point lights (one near the specular direction) ≥ 40 dB clean; and a Ward
//! fit of the GGX capture is worse under the light near the specular direction. Per-pixel model
//! comparison: the test card with GGX materials beside Ward ones, fitted with `--model ward,ggx`
//! in one pass: the choice map picks each material's own model, and the chosen model's maps meet
//! the same targets (clean and 1 % noise) and 40 dB relit, per material class.

use crate::common;

use common::scores::{assert_scored_within, Tolerances};
use lls::brdf::Model;
use lls::capture::Capture;
use lls::evaluate::{format_scores, novel_lights, relit_psnr, relit_psnr_truth, score_materials, Truth};
use lls::fit::models::{choose, fit_models};
use lls::fit::{fit_capture, FitOutput, FitSettings};
use lls::maps::Maps;
use lls::metrics::psnr;
use lls::render::{render_point_lights, PointLight};
use lls::simulate::{simulate, Manuscript, SimSettings, Simulated, Target, TestCard};
use lls::Vec3;
use std::sync::OnceLock;

struct Case {
    _dir: tempfile::TempDir,
    capture: Capture,
    sim: Simulated,
    fit: FitOutput,
}

/// The test card, 64 × 48, rendered with `model`'s lobes (1 % noise when `noisy`, 16-bit
/// linear), fitted with the same model.
fn run(model: Model, noisy: bool) -> Case {
    let dir = tempfile::tempdir().unwrap();
    let scan = dir.path().join("scan");
    std::fs::create_dir_all(&scan).unwrap();
    let mut s = SimSettings {
        width: 64,
        height: 48,
        noise_rel: if noisy { 0.01 } else { 0.0 },
        seed: 11,
        ..SimSettings::default()
    };
    s.strata.model = model;
    let sim = simulate(&TestCard::default(), &s, &scan, &|_| {}).unwrap();
    assert_eq!(sim.truth.model, model);
    let capture = Capture::load(&scan).unwrap();
    let fit = fit_capture(
        &capture,
        &FitSettings {
            model,
            ..Default::default()
        },
        &|_, _| {},
    )
    .unwrap();
    assert_eq!(fit.maps.model, model, "the maps record the fitted model");
    Case {
        _dir: dir,
        capture,
        sim,
        fit,
    }
}

fn case(model: Model, noisy: bool) -> &'static Case {
    static C: [OnceLock<Case>; 4] = [OnceLock::new(), OnceLock::new(), OnceLock::new(), OnceLock::new()];
    let i = 2 * (model == Model::Beckmann) as usize + noisy as usize;
    C[i].get_or_init(|| run(model, noisy))
}

fn check(model: Model, noisy: bool) {
    let c = case(model, noisy);
    let s = score_materials(&c.sim.truth, &c.fit.maps, &c.sim.material_id, &c.sim.material_names);
    eprintln!("{model:?} noisy {noisy}:\n{}", format_scores(&s));
    let rel = if noisy { 0.10 } else { 0.05 };
    let tol = Tolerances {
        valid_fraction: 0.95,
        rho_d_abs: 0.01,
        rho_s_rel: rel,
        alpha_rel: rel,
    };
    assert_scored_within(&s, &c.sim.materials, &tol);
}

/// Two of the unseen lights of `lls evaluate` and one near the specular direction (the camera's
/// position mirrored in the card's plane, [`mirror_light`]) of the capture `sim`.
fn sim_lights(sim: &Simulated) -> Vec<PointLight> {
    let mut out = novel_lights()[..2].to_vec();
    out.push(mirror_light(sim));
    out
}

/// The light near the specular direction: the camera's position mirrored in the card's plane
/// (y = 0) about its centre, at unit irradiance there.
fn mirror_light(sim: &Simulated) -> PointLight {
    let cam = sim.camera.position_mm;
    let mirror = Vec3::new(-cam.x, cam.y, -cam.z);
    PointLight {
        position_mm: mirror,
        intensity: [mirror.norm_squared(); 3],
    }
}

#[test]
fn ggx_clean_meets_tolerances() {
    check(Model::Ggx, false);
}

#[test]
fn ggx_noisy_meets_tolerances() {
    check(Model::Ggx, true);
}

#[test]
fn beckmann_clean_meets_tolerances() {
    check(Model::Beckmann, false);
}

#[test]
fn beckmann_noisy_meets_tolerances() {
    check(Model::Beckmann, true);
}

/// Relit PSNR of each model's clean fit ≥ 40 dB under the three unseen lights; the Ward fit of
/// the GGX capture falls short under the light near the specular direction, and below GGX's.
#[test]
fn relit_psnr_and_ward_fit_of_ggx_is_worse() {
    for model in [Model::Ggx, Model::Beckmann] {
        let c = case(model, false);
        let p = relit_psnr(&c.sim.truth, &c.fit.maps, &sim_lights(&c.sim));
        eprintln!("{model:?} fit of {model:?} capture: relit PSNR {p:.1?} dB");
        assert!(p.iter().all(|&v| v >= 40.0), "{model:?}: {p:?}");
    }
    let c = case(Model::Ggx, false);
    let ward = fit_capture(&c.capture, &FitSettings::default(), &|_, _| {}).unwrap();
    assert_eq!(ward.maps.model, Model::Ward);
    let (pw, pg) = (
        relit_psnr(&c.sim.truth, &ward.maps, &sim_lights(&c.sim)),
        relit_psnr(&c.sim.truth, &c.fit.maps, &sim_lights(&c.sim)),
    );
    eprintln!("Ward fit of the GGX capture: relit PSNR {pw:.1?} dB (GGX fit {pg:.1?} dB)");
    assert!(pw[2] < pg[2].min(40.0), "near specular: Ward {pw:?}, GGX {pg:?} dB");
}

/// The test card with GGX materials beside Ward ones (`TestCard::with_ggx_materials`), 64 × 48,
/// fitted with `--model ward,ggx` in one pass: its truth, the two fits and the choice map.
struct Mixed {
    _dir: tempfile::TempDir,
    sim: Simulated,
    fits: Vec<FitOutput>,
    choice: Vec<u8>,
}

const COMPARED: [Model; 2] = [Model::Ward, Model::Ggx];

fn mixed(noisy: bool) -> &'static Mixed {
    static C: [OnceLock<Mixed>; 2] = [OnceLock::new(), OnceLock::new()];
    C[noisy as usize].get_or_init(|| {
        let s = SimSettings {
            width: 64,
            height: 48,
            noise_rel: if noisy { 0.01 } else { 0.0 },
            seed: 11,
            ..SimSettings::default()
        };
        fit_mixed(&TestCard::with_ggx_materials(100.0, 128.0), &s)
    })
}

/// `target` simulated with `s` and fitted with [`COMPARED`] in one pass.
fn fit_mixed(target: &dyn Target, s: &SimSettings) -> Mixed {
    let dir = tempfile::tempdir().unwrap();
    let scan = dir.path().join("scan");
    std::fs::create_dir_all(&scan).unwrap();
    let sim = simulate(target, s, &scan, &|_| {}).unwrap();
    let capture = Capture::load(&scan).unwrap();
    let fits = fit_models(&capture, &FitSettings::default(), &COMPARED, &|_, _| {}).unwrap();
    let maps: Vec<&Maps> = fits.iter().map(|f| &f.maps).collect();
    let choice = choose(&maps);
    Mixed {
        _dir: dir,
        sim,
        fits,
        choice,
    }
}

/// The true model of every material of the mixed card (the capture's is Ward).
fn true_model(c: &Mixed, id: usize) -> Model {
    c.sim.materials[id].material.model_or(Model::Ward)
}

/// The maps each pixel's chosen model fitted (the first model's where none is valid).
fn chosen_maps(c: &Mixed) -> Maps {
    let mut out = c.fits[0].maps.clone();
    for (p, &k) in c.choice.iter().enumerate() {
        if k >= 1 {
            let m = &c.fits[k as usize - 1].maps;
            out.material.rho_d[p] = m.material.rho_d[p];
            out.material.rho_s[p] = m.material.rho_s[p];
            out.material.alpha[p] = m.material.alpha[p];
            out.mask[p] = m.mask[p];
        }
    }
    out
}

/// The choice map picks each material's own model on more than 95 % of its pixels (the share
/// the tolerances ask valid), and the chosen model's maps meet §1's targets on every material.
fn check_mixed(noisy: bool) {
    check_choice(mixed(noisy), noisy);
}

fn check_choice(c: &Mixed, noisy: bool) {
    let first = &c.fits[0].maps;
    assert_eq!(first.model, Model::Ward);
    assert_eq!(c.fits[1].maps.model, Model::Ggx);
    for (id, named) in c.sim.materials.iter().enumerate().filter(|(_, n)| n.scored) {
        let want = 1 + COMPARED.iter().position(|&m| m == true_model(c, id)).unwrap() as u8;
        let pix: Vec<usize> = (0..c.choice.len())
            .filter(|&p| c.sim.material_id[p] as usize == id)
            .collect();
        let right = pix.iter().filter(|&&p| c.choice[p] == want).count() as f64 / pix.len() as f64;
        eprintln!(
            "noisy {noisy}: {} ({}): {:.1} % of {} pixels choose it",
            named.name,
            true_model(c, id).name(),
            100.0 * right,
            pix.len()
        );
        assert!(
            right > 0.95,
            "{}: {:.1} % choose {:?}",
            named.name,
            100.0 * right,
            true_model(c, id)
        );
    }
    let chosen = chosen_maps(c);
    let s = score_materials(&c.sim.truth, &chosen, &c.sim.material_id, &c.sim.material_names);
    eprintln!("chosen model's maps, noisy {noisy}:\n{}", format_scores(&s));
    let rel = if noisy { 0.10 } else { 0.05 };
    let tol = Tolerances {
        valid_fraction: 0.95,
        rho_d_abs: 0.01,
        rho_s_rel: rel,
        alpha_rel: rel,
    };
    assert_scored_within(&s, &c.sim.materials, &tol);
}

#[test]
fn model_choice_on_mixed_card_clean() {
    check_mixed(false);
}

#[test]
fn model_choice_on_mixed_card_noisy() {
    check_mixed(true);
}

/// The true maps relit with each material's own model: the truth rendered as Ward and as GGX,
/// each pixel from its material's.
fn relit_truth(c: &Mixed, light: &PointLight) -> Vec<[f32; 3]> {
    let renders: Vec<Vec<[f32; 3]>> = COMPARED
        .iter()
        .map(|&m| {
            let mut t = c.sim.truth.clone();
            t.model = m;
            render_point_lights(&t, std::slice::from_ref(light))
        })
        .collect();
    (0..c.choice.len())
        .map(|p| match c.sim.material_id[p] {
            u16::MAX => renders[0][p],
            id => renders[COMPARED.iter().position(|&m| m == true_model(c, id as usize)).unwrap()][p],
        })
        .collect()
}

/// Relit PSNR under the three unseen lights of each model's fit and of the choice (each pixel
/// relit by its chosen model's fit) against the truth, over the valid pixels of the Ward
/// materials and of the GGX materials (docs/figures.md); the choice reaches 40 dB on both (the
/// issue's target, clean).
#[test]
fn relit_psnr_of_each_model_on_mixed_card() {
    for (class, name, p) in relit_per_class(mixed(false)) {
        if name == "choice" {
            assert!(p.iter().all(|&v| v >= 40.0), "{class:?} materials, choice: {p:?}");
        }
    }
}

/// `lls evaluate` of the mixed card's truth (`render_truth`: each pixel its material's model): the
/// GGX fit over the GGX materials and the Ward fit over the Ward ones each score what the choice
/// scores there (against [`relit_truth`]); with the wrong model (the truth rendered with the
/// capture's one model, or the fit's maps read as the other model) they score worse.
#[test]
fn evaluate_scores_mixed_truth_with_each_pixels_model() {
    let c = mixed(false);
    let truth = Truth::of_simulated(&c.sim);
    let lights = sim_lights(&c.sim);
    let one_model = Truth {
        models: vec![Model::Ward; truth.models.len()],
        ..Truth::of_simulated(&c.sim)
    };
    for (k, class) in COMPARED.into_iter().enumerate() {
        // The fit of `class`, valid only where its class's pixels choose it.
        let mut fit = c.fits[k].maps.clone();
        let keep: Vec<bool> = (0..c.choice.len())
            .map(|p| {
                let id = c.sim.material_id[p];
                id != u16::MAX
                    && c.sim.materials[id as usize].scored
                    && true_model(c, id as usize) == class
                    && c.choice[p] as usize == k + 1
            })
            .collect();
        for (m, &kept) in fit.mask.iter_mut().zip(&keep) {
            if !kept {
                *m |= lls::maps::mask::NO_SIGNAL;
            }
        }
        let scored = relit_psnr_truth(&truth, &fit, &lights);
        // On `keep`, the choice is this fit.
        let choice: Vec<f64> = (lights.iter())
            .map(|l| {
                let relit = render_point_lights(&c.fits[k].maps, std::slice::from_ref(l));
                psnr(&relit_truth(c, l), &relit, Some(&keep))
            })
            .collect();
        let relabelled = Maps {
            model: COMPARED[1 - k],
            ..fit.clone()
        };
        let wrong_fit = relit_psnr_truth(&truth, &relabelled, &lights);
        let wrong_truth = relit_psnr_truth(&one_model, &fit, &lights);
        eprintln!(
            "{} fit of its materials ({} pixels): evaluate {scored:.2?} dB, choice {choice:.2?} dB; read as {}: {wrong_fit:.1?} dB; truth with one model: {wrong_truth:.1?} dB",
            class.name(),
            keep.iter().filter(|&&v| v).count(),
            COMPARED[1 - k].name()
        );
        for (((&v, &ch), &wf), &wt) in scored.iter().zip(&choice).zip(&wrong_fit).zip(&wrong_truth) {
            assert!((v - ch).abs() < 1e-9, "{class:?}: {scored:?} vs {choice:?}");
            assert!(wf < v, "{class:?} read as the other model: {wrong_fit:?}");
            if class != Model::Ward {
                assert!(wt < v, "{class:?}, truth with one model: {wrong_truth:?}");
            }
        }
    }
}

/// The manuscript with GGX gold beside Ward vellum and ink (`Manuscript::with_ggx_gold`), 96 × 72,
/// two passes at ±15° with the laser: the same checks as the card's, the Ward materials relit
/// at ≥ 40 dB under the light near the specular direction by the Ward fit and by the choice
/// (issue 24 §1), and the figures of docs/figures.md. Not in the default run (≈ 16 s wall, 20 s CPU):
/// `cargo test --profile fast --test e2e models::model_choice_and_relit -- --ignored --nocapture`.
#[test]
#[ignore]
fn model_choice_and_relit_psnr_on_mixed_manuscript() {
    let s = SimSettings {
        width: 96,
        height: 72,
        betas_deg: vec![15.0, -15.0],
        laser: true,
        seed: 11,
        ..SimSettings::default()
    };
    let c = fit_mixed(&Manuscript::with_ggx_gold(), &s);
    for (class, name, p) in relit_per_class(&c) {
        let ok = class != Model::Ward || name == "ggx fit" || p[2] >= 40.0;
        assert!(ok, "Ward materials near specular, {name}: {p:?}");
    }
    near_specular_breakdown(&c, Some(0));
    near_specular_breakdown(&c, None);
    check_choice(&c, false);
}

/// Where the Ward materials' relit error under the light near the specular direction lies
/// (issue 24 §1's last target): per material, its pixels inside the material and on its edges
/// (a 4-neighbour of another material), and those the mask flags while valid; for each, the
/// pixels, their share of the squared error and the class's PSNR without them. Of the fit
/// `fit` (an index in [`COMPARED`]), or of the choice where None. Printed.
fn near_specular_breakdown(c: &Mixed, fit: Option<usize>) {
    let n = c.choice.len();
    let light = mirror_light(&c.sim);
    let renders: Vec<Vec<[f32; 3]>> = (c.fits.iter())
        .map(|f| render_point_lights(&f.maps, std::slice::from_ref(&light)))
        .collect();
    let chosen = |p: usize| fit.unwrap_or(c.choice[p].max(1) as usize - 1);
    let relit: Vec<[f32; 3]> = (0..n).map(|p| renders[chosen(p)][p]).collect();
    let flags: Vec<u32> = (0..n).map(|p| c.fits[chosen(p)].maps.mask[p]).collect();
    let id = |p: usize| c.sim.material_id[p];
    let ward: Vec<bool> = (0..n)
        .map(|p| {
            id(p) != u16::MAX
                && c.sim.materials[id(p) as usize].scored
                && true_model(c, id(p) as usize) == Model::Ward
                && lls::maps::mask::is_valid(flags[p])
        })
        .collect();
    let which = fit.map_or("the choice".to_string(), |k| format!("{} fit", COMPARED[k].name()));
    let truth = relit_truth(c, &light);
    common::breakdown::print(
        &format!("Ward materials near specular, {which}"),
        (&truth, &relit),
        &ward,
        (&c.sim.material_id, &c.sim.material_names, c.sim.camera.width()),
        &flags,
    );
    if let Some(k) = fit {
        common::breakdown::substituted((&truth, &light), (&c.fits[k].maps, &c.sim.truth), &ward);
    }
}

/// Relit PSNR per material class (its true model), fit (`ward fit`, `ggx fit`, `choice`) and
/// light, printed.
fn relit_per_class(c: &Mixed) -> Vec<(Model, &'static str, Vec<f64>)> {
    let mut out = Vec::new();
    let lights = sim_lights(&c.sim);
    let n = c.choice.len();
    let fit_of = |name: &str, p: usize| match name {
        "ward fit" => 0,
        "ggx fit" => 1,
        _ => c.choice[p].max(1) as usize - 1,
    };
    for class in COMPARED {
        for name in ["ward fit", "ggx fit", "choice"] {
            let valid: Vec<bool> = (0..n)
                .map(|p| {
                    let id = c.sim.material_id[p];
                    id != u16::MAX
                        && c.sim.materials[id as usize].scored
                        && true_model(c, id as usize) == class
                        && lls::maps::mask::is_valid(c.fits[fit_of(name, p)].maps.mask[p])
                })
                .collect();
            let p: Vec<f64> = (lights.iter())
                .map(|l| {
                    let renders: Vec<Vec<[f32; 3]>> = (c.fits.iter())
                        .map(|f| render_point_lights(&f.maps, std::slice::from_ref(l)))
                        .collect();
                    let relit: Vec<[f32; 3]> = (0..n).map(|p| renders[fit_of(name, p)][p]).collect();
                    psnr(&relit_truth(c, l), &relit, Some(&valid))
                })
                .collect();
            eprintln!("{} materials, {name}: relit PSNR {p:.1?} dB", class.name());
            out.push((class, name, p));
        }
    }
    out
}

/// A comparison the memory plan cuts into bands (3 bands of 16 rows of the mixed card; the
/// strip's band held until its turn) is written band by band (`fit_and_write_models`): every
/// model's maps bit for bit the whole comparison's, the same `choice.png` byte for byte, the same
/// counts and median residuals in `models.toml`.
#[test]
fn banded_comparison_is_the_whole_one() {
    use lls::fit::budget::{MemoryPlan, RowAccess};
    use lls::fit::models_out::{fit_and_write_models, write_models, CHOICE, MANIFEST};
    let c = mixed(false);
    let capture = Capture::load(&c._dir.path().join("scan")).unwrap();
    let plan = MemoryPlan {
        budget_bytes: 1 << 30,
        budget_source: "test".into(),
        bands: 3,
        band_rows: 16,
        peak_bytes: 0,
        access: RowAccess::Band,
    };
    let (whole, banded) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let copies = (c.fits.iter())
        .map(|f| FitOutput {
            maps: f.maps.clone(),
            report: f.report.clone(),
            alpha_before_refit: f.alpha_before_refit.clone(),
        })
        .collect();
    write_models(whole.path(), &COMPARED, copies).unwrap();
    let reports = fit_and_write_models(
        banded.path(),
        &capture,
        &FitSettings::default(),
        &COMPARED,
        &plan,
        &|_, _| {},
    )
    .unwrap();
    assert!(reports.iter().all(|r| r.memory.as_ref().unwrap().bands == 3));
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    let key = |m: &Maps| {
        let t = &m.material;
        let rgb = [&t.rho_d, &t.rho_s].map(|v| bits(v.as_flattened()));
        (rgb, bits(&t.alpha), bits(&m.residual), m.mask.clone(), m.model)
    };
    for m in COMPARED {
        let read = |d: &tempfile::TempDir| lls::maps::io::read_maps(&d.path().join(m.name())).unwrap();
        assert!(key(&read(&whole)) == key(&read(&banded)), "{m:?}");
    }
    let read = |d: &tempfile::TempDir, f: &str| std::fs::read(d.path().join(f)).unwrap();
    assert!(read(&whole, CHOICE) == read(&banded, CHOICE), "choice.png differs");
    let counts = |d: &tempfile::TempDir| {
        let t: toml::Value = toml::from_str(&String::from_utf8(read(d, MANIFEST)).unwrap()).unwrap();
        let per_model: Vec<String> = (t["model"].as_array().unwrap().iter())
            .map(|m| format!("{} {} {}", m["pixels_chosen"], m["valid_pixels"], m["median_residual"]))
            .collect();
        (t["pixels_no_model_valid"].clone(), per_model)
    };
    assert_eq!(counts(&whole), counts(&banded));
}

/// `lls fit --model ward,ggx` on a small mixed card: a maps folder per model that `lls render`
/// and `lls evaluate` open, the first bit for bit `lls fit`'s (one model); the choice map and
/// `models.toml`; a model listed twice refused.
#[test]
fn command_line_comparison_folder() {
    use common::run::{lls, ok};
    let dir = tempfile::tempdir().unwrap();
    let p = |s: &str| dir.path().join(s).to_str().unwrap().to_string();
    let (scan, truth, cmp, one) = (p("scan"), p("truth"), p("cmp"), p("one"));
    ok(&[
        "simulate",
        "--out",
        &scan,
        "--truth",
        &truth,
        "--ggx-materials",
        "--size",
        "48x36",
        "--step",
        "2",
    ]);
    let said = ok(&["fit", &scan, "--out", &cmp, "--model", "ward,ggx", "-q"]);
    assert!(said.contains("Frames decoded once for all 2 models"), "{said}");
    ok(&["fit", &scan, "--out", &one, "-q"]);
    let cmp = std::path::Path::new(&cmp);
    for f in [
        "rho_d.exr",
        "rho_s.exr",
        "alpha.exr",
        "residual.exr",
        "mask.exr",
        "maps.toml",
    ] {
        let (a, b) = (
            std::fs::read(cmp.join("ward").join(f)).unwrap(),
            std::fs::read(dir.path().join("one").join(f)).unwrap(),
        );
        assert!(a == b, "ward/{f} differs from the single-model fit's");
    }
    for m in COMPARED {
        let sub = cmp.join(m.name());
        assert_eq!(lls::maps::io::read_maps(&sub).unwrap().model, m);
        let sub = sub.to_str().unwrap();
        let png = format!("{sub}.png");
        ok(&["render", sub, "--point-light", "0,200,0", "--out", &png]);
        ok(&["evaluate", sub, "--truth", &truth]);
    }
    // The truth's legend gives each material its model: three GGX beside Ward ones; a model
    // lls does not know is refused, naming the material.
    let t = lls::evaluate::read_truth(std::path::Path::new(&truth)).unwrap();
    let ggx = t.models.iter().filter(|&&m| m == Model::Ggx).count();
    assert!(
        ggx == 3 && t.models.len() > 3 && t.models.iter().all(|&m| m == Model::Ggx || m == Model::Ward),
        "{:?}",
        t.models
    );
    let legend = std::path::Path::new(&truth).join(lls::evaluate::LEGEND);
    let text = std::fs::read_to_string(&legend).unwrap();
    std::fs::write(&legend, text.replacen("model = \"ggx\"", "model = \"phong\"", 1)).unwrap();
    let (scored, said) = lls(&["evaluate", cmp.join("ggx").to_str().unwrap(), "--truth", &truth]);
    assert!(
        !scored && said.contains("phong") && said.contains("truth.toml"),
        "{said}"
    );
    let manifest: toml::Value = toml::from_str(&std::fs::read_to_string(cmp.join("models.toml")).unwrap()).unwrap();
    let names: Vec<&str> = manifest["models"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    assert_eq!(names, ["ward", "ggx"]);
    let chosen: i64 = (manifest["model"].as_array().unwrap().iter())
        .map(|m| m["pixels_chosen"].as_integer().unwrap())
        .sum();
    let none = manifest["pixels_no_model_valid"].as_integer().unwrap();
    assert_eq!(chosen + none, 48 * 36, "every pixel chooses one model or none");
    let choice = image::open(cmp.join("choice.png")).unwrap().to_luma8();
    assert_eq!(choice.dimensions(), (48, 36));
    assert!(choice.pixels().all(|v| v.0[0] <= 2));
    assert!(cmp.join("choice_preview.png").is_file());
    let (refused, said) = lls(&["fit", &scan, "--out", &p("twice"), "--model", "ggx,ggx"]);
    assert!(!refused && said.contains("ggx is listed twice"), "{said}");
}
