//! End-to-end: the manuscript (two passes at ±15°, laser, backlight) through the virtual
//! apparatus and the non-flat fit (paper §7–§8), against ground truth with the non-flat issue's
//! tolerances, noise-free and with 1 % noise and 8-bit sRGB quantisation.

use crate::common;

use lls::evaluate::{format_geometry, format_scores, score_geometry, score_materials, GeometryScore};
use lls::simulate::manuscript::ms;

fn geometry(c: &common::Case) -> Vec<GeometryScore> {
    let g = score_geometry(
        &c.sim.truth,
        &c.fit.maps,
        &c.fit.alpha_before_refit,
        &c.sim.material_id,
        &c.sim.material_names,
    );
    eprintln!("{}", format_geometry(&g));
    g
}

fn by_name<'a>(g: &'a [GeometryScore], name: &str) -> &'a GeometryScore {
    g.iter().find(|s| s.name == name).unwrap()
}

fn check_geometry(c: &common::Case) {
    let g = geometry(c);
    let (vellum, gold) = (by_name(&g, "vellum"), by_name(&g, "gold"));
    // The page's tolerance holds on its ink too (issue 26: strokes narrower than the laser's
    // footprint, `fit::laser_footprint`).
    for page in [vellum, by_name(&g, "ink")] {
        assert!(
            page.displacement_abs_err_mm <= 0.05,
            "{} |Δd| {}",
            page.name,
            page.displacement_abs_err_mm
        );
    }
    assert!(
        gold.displacement_abs_err_mm <= 0.1,
        "gold |Δd| {}",
        gold.displacement_abs_err_mm
    );
    assert!(gold.normal_err_deg <= 2.0, "gold normals {}°", gold.normal_err_deg);
    assert!(
        vellum.normal_err_deg <= 5.0,
        "vellum normals {}°",
        vellum.normal_err_deg
    );
    for s in &g {
        if s.name != "specular strip" {
            assert!(
                s.translucency_abs_err <= 0.01,
                "{}: |Δρ_trans| {}",
                s.name,
                s.translucency_abs_err
            );
        }
    }
}

#[test]
fn displacement_normals_translucency_noise_free() {
    check_geometry(common::manuscript_clean());
}

#[test]
fn displacement_normals_translucency_noisy() {
    check_geometry(common::manuscript_noisy());
}

/// §7.3: refitting with the recovered normals narrows the spread of α inside the vellum, a
/// uniform material whose normals tilt with the page's curl.
#[test]
fn refit_narrows_alpha_spread_on_tilted_vellum() {
    for c in [common::manuscript_clean(), common::manuscript_noisy()] {
        let v = by_name(&geometry(c), "vellum").clone();
        assert!(
            v.alpha_spread_after < 0.6 * v.alpha_spread_before,
            "{} → {}",
            v.alpha_spread_before,
            v.alpha_spread_after
        );
    }
}

/// The core issue's ρ_d / ρ_s / α tolerances hold on the manuscript's materials.
#[test]
fn reflectance_tolerances_hold_on_the_manuscript() {
    for (c, tol) in [
        (common::manuscript_clean(), (0.01, 0.05, 0.05)),
        (common::manuscript_noisy(), (0.02, 0.10, 0.10)),
    ] {
        let s = score_materials(&c.sim.truth, &c.fit.maps, &c.sim.material_id, &c.sim.material_names);
        eprintln!("{}", format_scores(&s));
        for m in s
            .iter()
            .filter(|m| c.sim.materials.iter().any(|n| n.name == m.name && n.scored))
        {
            assert!(
                m.valid_fraction > 0.95,
                "{}: {:.0}% valid",
                m.name,
                100.0 * m.valid_fraction
            );
            assert!(m.rho_d_abs_err <= tol.0, "{}: |Δρ_d| {}", m.name, m.rho_d_abs_err);
            assert!(m.rho_s_rel_err <= tol.1, "{}: Δρ_s/ρ_s {}", m.name, m.rho_s_rel_err);
            assert!(m.alpha_rel_err <= tol.2, "{}: Δα/α {}", m.name, m.alpha_rel_err);
        }
    }
}

/// Displacement, normals, translucency and the mesh reach the maps folder and read back.
#[test]
fn maps_and_mesh_are_written() {
    let c = common::manuscript_clean();
    let dir = c.dir.path().join("maps");
    std::fs::create_dir_all(&dir).unwrap();
    lls::maps::io::write_maps(&dir, &c.fit.maps).unwrap();
    for f in [
        "displacement.exr",
        "normal.exr",
        "normal_tangent.png",
        "translucency.exr",
        "surface.ply",
    ] {
        assert!(dir.join(f).exists(), "{f} missing");
    }
    let back = lls::maps::io::read_maps(&dir).unwrap();
    assert!(back.displacement_mm.is_some() && back.normal.is_some() && back.translucency.is_some());
    let ids = &c.sim.material_id;
    assert!(ids.iter().any(|&i| i as usize == ms::GOLD));
}
