//! The built-in **manuscript** target (paper §9, Fig. 13–15): a curled page of vellum with ink
//! strokes and embossed gold initials, with calibration strips at the sides.
//!
//! Vellum: cream diffuse, dull specular, translucent about 17/14/9 % in R/G/B (§9), the page
//! bulging up by 2.5–2.9 mm between the strips it rests on. Ink: dark strokes, slightly less translucent.
//! Gold: coloured specular with low α, raised 0.3 mm above the page with 1 mm sloped edges, in the
//! shape of a "D" and an "O". Heights are smooth (C¹), so normals are well defined.
//! [`Manuscript::with_ggx_gold`] (`lls simulate --target manuscript --ggx-materials`) renders the
//! gold with a GGX lobe (a metal, as renderers model it) beside the Ward vellum and ink.

use super::target::{calibration_strips, named, Sheet, Target};

/// Material ids of the manuscript.
pub mod ms {
    /// The diffuse calibration strip (§6.2).
    pub const DIFFUSE_STRIP: usize = 0;
    /// The sharp specular strip.
    pub const SPECULAR_STRIP: usize = 1;
    /// The page's vellum.
    pub const VELLUM: usize = 2;
    /// The ink of the letters.
    pub const INK: usize = 3;
    /// The gold leaf of the embossed initials.
    pub const GOLD: usize = 4;
}

/// The GGX gold's α ([`Manuscript::with_ggx_gold`]).
pub const GGX_GOLD_ALPHA: f64 = 0.14;

/// The manuscript page, 100 × 128 mm, centred at the origin.
pub struct Manuscript {
    sheet: Sheet,
}

impl Default for Manuscript {
    fn default() -> Self {
        let mut materials = calibration_strips().to_vec();
        materials.extend([
            named("vellum", [0.78, 0.7, 0.55], [0.035; 3], 0.25, true),
            named("ink", [0.06, 0.05, 0.05], [0.03; 3], 0.2, true),
            named("gold", [0.22, 0.15, 0.05], [0.45, 0.33, 0.14], 0.07, true),
        ]);
        Self {
            sheet: Sheet {
                name: "manuscript",
                width_mm: 100.0,
                depth_mm: 128.0,
                materials,
            },
        }
    }
}

impl Manuscript {
    /// The page with its gold rendered with GGX's lobe (`brdf::ggx`: ρ_s = F0, α = roughness²),
    /// the vellum, ink and strips with the capture's model. The GGX gold's α is 0.14, twice the
    /// Ward gold's: GGX's peak 1/(π α²) is four times eq. 1's 1/(4π α²) at one α, so at 0.07 the
    /// default exposure would clip the whole highlight; at 0.14 the peaks are alike.
    pub fn with_ggx_gold() -> Self {
        let mut page = Self::default();
        let gold = &mut page.sheet.materials[ms::GOLD];
        gold.material.alpha = GGX_GOLD_ALPHA;
        *gold = super::target::with_model(gold.clone(), crate::brdf::Model::Ggx);
        page
    }

    /// Signed distance (mm, negative inside) to the gold letters' strokes.
    fn gold_distance_mm(&self, x: f64, z: f64) -> f64 {
        let stroke = 2.5; // half width of a stroke, mm
                          // "D": a vertical bar and a half ring meeting it at its ends, centred at (−24, −28).
        let (dx, dz) = (x + 24.0, z + 28.0);
        let bar = (dx.abs() - stroke).max(dz.abs() - 12.0 - stroke);
        let ring = if dx >= 0.0 {
            ((dx * dx + dz * dz).sqrt() - 12.0).abs() - stroke
        } else {
            f64::INFINITY
        };
        let d_letter = bar.min(ring);
        // "O": a ring centred at (20, −28).
        let (ox, oz) = (x - 20.0, z + 28.0);
        let o = ((ox * ox / 1.2 + oz * oz).sqrt() - 10.0).abs() - stroke;
        d_letter.min(o)
    }

    fn is_ink(&self, x: f64, z: f64) -> bool {
        // Lines of "text" below the initials: strokes 1.6 mm wide on 7 mm line spacing.
        if !(2.0..=58.0).contains(&z) || x.abs() > 34.0 {
            return false;
        }
        let line = ((z - 2.0) / 7.0).floor();
        let zl = z - 2.0 - 7.0 * line;
        if !(1.5..=4.5).contains(&zl) {
            return false;
        }
        // Letter-like strokes: vertical ticks and a baseline.
        let xi = (x + 34.0 + 3.1 * line) % 4.3;
        xi < 1.6 || (zl > 3.7)
    }

    /// Height of the curled page (mm): it bulges up by 2.5 mm between the calibration strips,
    /// on which it rests at both edges (so the surface is continuous).
    fn page_height(&self, x: f64, z: f64) -> f64 {
        let (u, w) = self.sheet.unit(x, z);
        let s = ((u + 0.8) / 1.6).clamp(0.0, 1.0);
        (std::f64::consts::PI * s).sin() * (2.5 + 0.4 * w.clamp(-1.0, 1.0).powi(2))
    }
}

/// C¹ smoothstep on [0, 1].
fn smoothstep(t: f64) -> f64 {
    let t = t.clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

impl Target for Manuscript {
    fn sheet(&self) -> &Sheet {
        &self.sheet
    }
    fn material_id(&self, x: f64, z: f64) -> Option<usize> {
        let (u, _) = self.sheet.inside(x, z)?;
        if let Some(s) = Sheet::strip(u) {
            return Some(s);
        }
        if self.gold_distance_mm(x, z) < 0.0 {
            return Some(ms::GOLD);
        }
        if self.is_ink(x, z) {
            return Some(ms::INK);
        }
        Some(ms::VELLUM)
    }
    fn height_mm(&self, x: f64, z: f64) -> f64 {
        let (u, _) = self.sheet.unit(x, z);
        if Sheet::strip(u).is_some() {
            return 0.0; // the calibration strips lie flat on the light box
        }
        // Gold is raised 0.3 mm, with edges sloping over 1 mm outside the letter.
        let d = self.gold_distance_mm(x, z);
        self.page_height(x, z) + 0.3 * (1.0 - smoothstep(d / 1.0))
    }
    fn max_height_mm(&self) -> f64 {
        4.0
    }
    fn translucency(&self, x: f64, z: f64) -> [f64; 3] {
        match self.material_id(x, z) {
            Some(ms::VELLUM) => [0.17, 0.14, 0.09],
            Some(ms::INK) => [0.05, 0.04, 0.03],
            Some(ms::GOLD) => [0.01, 0.01, 0.005],
            _ => [0.0; 3],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_material_appears_and_gold_is_raised() {
        let m = Manuscript::default();
        let mut seen = [false; 5];
        let mut max_gold_rise: f64 = 0.0;
        for i in 0..400 {
            for j in 0..400 {
                let (x, z) = (-50.0 + i as f64 * 0.25, -64.0 + j as f64 * 0.32);
                if let Some(id) = m.material_id(x, z) {
                    seen[id] = true;
                    if id == ms::GOLD {
                        max_gold_rise = max_gold_rise.max(m.height_mm(x, z) - m.page_height(x, z));
                    }
                }
            }
        }
        assert!(seen.iter().all(|&s| s), "{seen:?}");
        assert!((max_gold_rise - 0.3).abs() < 1e-6, "{max_gold_rise}");
    }
}
