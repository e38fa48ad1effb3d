//! A small flat card of three vertical stripes for the end-to-end tests: a calibration strip at
//! x < −35 mm, then two materials split at x = 10 mm, on a 100 × 128 mm sheet.

use lls::simulate::{Material, NamedMaterial, Sheet, Target};

/// The card; `sheet.materials` are the strip and the two materials, in that order.
pub struct StripedCard {
    /// The sheet and its three materials.
    pub sheet: Sheet,
}

/// A material of the card (`scored`: counted by the tests' tolerances).
pub fn material(name: &'static str, rho_d: [f64; 3], rho_s: [f64; 3], alpha: f64, scored: bool) -> NamedMaterial {
    NamedMaterial {
        name,
        material: Material {
            rho_d,
            rho_s,
            alpha,
            model: None,
        },
        scored,
    }
}

impl StripedCard {
    /// A card named `name` of the strip and two materials.
    pub fn new(name: &'static str, materials: [NamedMaterial; 3]) -> Self {
        Self {
            sheet: Sheet {
                name,
                width_mm: 100.0,
                depth_mm: 128.0,
                materials: materials.into(),
            },
        }
    }
}

impl Target for StripedCard {
    fn sheet(&self) -> &Sheet {
        &self.sheet
    }
    fn material_id(&self, x: f64, z: f64) -> Option<usize> {
        if !(-50.0..=50.0).contains(&x) || !(-64.0..=64.0).contains(&z) {
            None
        } else if x < -35.0 {
            Some(0)
        } else if x < 10.0 {
            Some(1)
        } else {
            Some(2)
        }
    }
}
