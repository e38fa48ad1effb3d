//! Unit tests of the per-pixel combination (`super`).
use super::*;

fn fit(rho_d: f32, rho_s: f32, alpha: f32, flags: u32) -> StoredFit {
    StoredFit {
        rho_d: [rho_d; 3],
        rho_s: [rho_s; 3],
        alpha,
        alpha_index: 0.0,
        mu: 1.0,
        flags,
    }
}

#[test]
fn passes_combine_with_the_lobe_only_where_one_was_found() {
    // ρ_d over both passes; ρ_s and α over the pass with a lobe; flags ORed, but diffuse-only
    // only if every pass says so.
    let m = combine(&[fit(0.4, 0.2, 0.1, mask::CLIPPED), fit(0.6, 0.0, 0.0, mask::NO_SPECULAR)]);
    assert_eq!((m.rho_d[0], m.rho_s[1], m.alpha), (0.5, 0.2, 0.1));
    assert_eq!(m.flags, mask::CLIPPED);
    let m = combine(&[
        fit(0.4, 0.0, 0.0, mask::NO_SPECULAR),
        fit(0.2, 0.0, 0.0, mask::NO_SPECULAR),
    ]);
    assert!((m.rho_d[2] - 0.3).abs() < 1e-7 && m.rho_s == [0.0; 3] && m.alpha == 0.0);
    assert_eq!(m.flags, mask::NO_SPECULAR);
    let m = combine(&[fit(0.4, 0.2, 0.1, 0), fit(0.2, 0.4, 0.3, 0)]);
    assert!((m.rho_s[0] - 0.3).abs() < 1e-7 && (m.alpha - 0.2).abs() < 1e-7);
}

#[test]
fn normal_filled_marks_only_otherwise_measured_pixels() {
    assert_eq!(normal_filled_only_if_measured(mask::NORMAL_FILLED), mask::NORMAL_FILLED);
    assert_eq!(
        normal_filled_only_if_measured(mask::NORMAL_FILLED | mask::NO_SPECULAR),
        mask::NORMAL_FILLED | mask::NO_SPECULAR
    );
    assert_eq!(
        normal_filled_only_if_measured(mask::NORMAL_FILLED | mask::CLIPPED),
        mask::CLIPPED
    );
    assert_eq!(normal_filled_only_if_measured(mask::CLIPPED), mask::CLIPPED);
}
