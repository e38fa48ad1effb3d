//! The built-in **relief** target (issue 26; paper §7): sharp lobes on tilted surfaces.
//!
//! A 90 × 120 mm sheet (calibration strips at the sides, as every built-in target) with a smooth
//! raised-cosine bump 2.5 mm high between the strips: h = 2.5 · c(x / 36) · c(z / 52) with
//! c(t) = (1 + cos πt) / 2 on |t| < 1, so the surface tilts by up to atan(2.5 π / 72) = 6.2°
//! across x and atan(2.5 π / 104) = 4.3° along z. On it, two embossed plates 0.3 mm high with
//! 1 mm linear edges (atan 0.3 = 16.7°): one inside a grey glossy patch (α 0.05, ρ_s 0.2), one
//! inside a dark glossy patch (α 0.1, ρ_s 0.3); a black glossy patch (α 0.05, ρ_s 0.06) on the
//! bump's flank where the tilt across x is largest; a rough patch (α 0.15) and a rough
//! background (α 0.25). Opaque. Deviation from a real embossing: the plates' edges are linear
//! ramps, so the normal jumps at their feet and tops (a pixel there sees a kink).

use super::target::{calibration_strips, named, Sheet, Target};

/// Material ids of the relief.
pub mod relief_ids {
    /// The diffuse calibration strip (§6.2).
    pub const DIFFUSE_STRIP: usize = 0;
    /// The sharp specular strip.
    pub const SPECULAR_STRIP: usize = 1;
    /// The rough background sheet (α 0.25).
    pub const BACKGROUND: usize = 2;
    /// The grey glossy patch carrying the first plate (α 0.05, ρ_s 0.2).
    pub const GREY_GLOSSY: usize = 3;
    /// The dark glossy patch carrying the second plate (α 0.1, ρ_s 0.3).
    pub const DARK_GLOSSY: usize = 4;
    /// The black glossy patch on the bump's flank (α 0.05, ρ_s 0.06).
    pub const BLACK_GLOSSY: usize = 5;
    /// The rough patch (α 0.15).
    pub const ROUGH: usize = 6;
}

/// Height of the bump, mm.
pub const BUMP_HEIGHT_MM: f64 = 2.5;
/// The bump's half widths across x and along z, mm.
const BUMP_HALF_MM: [f64; 2] = [36.0, 52.0];
/// Height of the embossed plates above the bump, mm.
pub const PLATE_HEIGHT_MM: f64 = 0.3;
/// Width of the plates' sloped edges, mm.
pub const PLATE_EDGE_MM: f64 = 1.0;

/// An axis-aligned rectangle [x0, z0, x1, z1], mm.
type Rect = [f64; 4];

/// The patches (material id, rectangle) and, for the glossy patches, their plates.
const PATCHES: [(usize, Rect); 4] = [
    (relief_ids::GREY_GLOSSY, [-32.0, -52.0, -4.0, -8.0]),
    (relief_ids::DARK_GLOSSY, [4.0, -52.0, 32.0, -8.0]),
    (relief_ids::BLACK_GLOSSY, [-29.0, 4.0, -7.0, 48.0]),
    (relief_ids::ROUGH, [7.0, 4.0, 29.0, 48.0]),
];
/// The plates' tops (the edges slope down over [`PLATE_EDGE_MM`] outside them).
const PLATES: [Rect; 2] = [[-27.0, -45.0, -9.0, -15.0], [9.0, -45.0, 27.0, -15.0]];

/// The relief sheet, 90 × 120 mm, centred at the origin.
pub struct Relief {
    sheet: Sheet,
}

impl Default for Relief {
    fn default() -> Self {
        let mut materials = calibration_strips().to_vec();
        materials.extend([
            named("background", [0.55, 0.5, 0.42], [0.04; 3], 0.25, true),
            named("grey glossy", [0.35, 0.35, 0.35], [0.2; 3], 0.05, true),
            named("dark glossy", [0.08, 0.07, 0.07], [0.3; 3], 0.1, true),
            named("black glossy", [0.03, 0.03, 0.03], [0.06; 3], 0.05, true),
            named("rough", [0.2, 0.4, 0.25], [0.05; 3], 0.15, true),
        ]);
        Self {
            sheet: Sheet {
                name: "relief",
                width_mm: 90.0,
                depth_mm: 120.0,
                materials,
            },
        }
    }
}

/// The raised cosine: 1 at 0, 0 beyond |t| ≥ 1, C¹.
fn raised_cosine(t: f64) -> f64 {
    if t.abs() >= 1.0 {
        0.0
    } else {
        0.5 * (1.0 + (std::f64::consts::PI * t).cos())
    }
}

/// Signed distance outside rectangle `r` along the axes (the larger of the two), mm.
fn outside(r: &Rect, x: f64, z: f64) -> f64 {
    (r[0] - x).max(x - r[2]).max((r[1] - z).max(z - r[3]))
}

impl Relief {
    /// The bump's height (mm) at (x, z).
    pub fn bump_mm(&self, x: f64, z: f64) -> f64 {
        BUMP_HEIGHT_MM * raised_cosine(x / BUMP_HALF_MM[0]) * raised_cosine(z / BUMP_HALF_MM[1])
    }

    /// The plates' rise (mm) above the bump at (x, z): 0.3 on a plate, linear down over its edge.
    pub fn plate_mm(&self, x: f64, z: f64) -> f64 {
        PLATES
            .iter()
            .map(|r| PLATE_HEIGHT_MM * (1.0 - outside(r, x, z).max(0.0) / PLATE_EDGE_MM).max(0.0))
            .fold(0.0, f64::max)
    }
}

impl Target for Relief {
    fn sheet(&self) -> &Sheet {
        &self.sheet
    }
    fn material_id(&self, x: f64, z: f64) -> Option<usize> {
        let (u, _) = self.sheet.inside(x, z)?;
        if let Some(s) = Sheet::strip(u) {
            return Some(s);
        }
        let patch = PATCHES.iter().find(|(_, r)| outside(r, x, z) <= 0.0);
        Some(patch.map_or(relief_ids::BACKGROUND, |p| p.0))
    }
    fn height_mm(&self, x: f64, z: f64) -> f64 {
        let (u, _) = self.sheet.unit(x, z);
        if Sheet::strip(u).is_some() {
            return 0.0;
        }
        self.bump_mm(x, z) + self.plate_mm(x, z)
    }
    fn max_height_mm(&self) -> f64 {
        BUMP_HEIGHT_MM + PLATE_HEIGHT_MM + 0.2
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::simulate::target::height_normal;

    /// Every material appears; the bump's largest tilts are the issue's 6.2° across and 4.3°
    /// along; the plates rise 0.3 mm with 16.7° edges.
    #[test]
    fn geometry_is_the_issues() {
        let r = Relief::default();
        let mut seen = [false; 7];
        let (mut tilt_x, mut tilt_z, mut edge): (f64, f64, f64) = (0.0, 0.0, 0.0);
        for i in 0..=360 {
            for j in 0..=480 {
                let (x, z) = (-45.0 + i as f64 * 0.25, -60.0 + j as f64 * 0.25);
                seen[r.material_id(x, z).unwrap()] = true;
                let e = 1e-4;
                let dx = (r.bump_mm(x + e, z) - r.bump_mm(x - e, z)) / (2.0 * e);
                let dz = (r.bump_mm(x, z + e) - r.bump_mm(x, z - e)) / (2.0 * e);
                tilt_x = tilt_x.max(dx.abs().atan().to_degrees());
                tilt_z = tilt_z.max(dz.abs().atan().to_degrees());
                let n = height_normal(&r, x, z);
                edge = edge.max(n.y.acos().to_degrees());
            }
        }
        assert!(seen.iter().all(|&s| s), "{seen:?}");
        assert!((tilt_x - 6.2).abs() < 0.05, "{tilt_x}");
        assert!((tilt_z - 4.3).abs() < 0.05, "{tilt_z}");
        // The plates' edges: 16.7° on top of the bump's tilt there (at most 6.2°).
        assert!(edge > 16.7 && edge < 16.7 + 6.3, "{edge}");
        assert!((r.plate_mm(-18.0, -30.0) - 0.3).abs() < 1e-12);
        assert_eq!(r.plate_mm(-18.0, -13.0), 0.0);
    }
}
