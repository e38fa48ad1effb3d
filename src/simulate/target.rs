//! Built-in test objects for the virtual apparatus, defined on the xz plane in millimetres.
//!
//! The **test card** follows the paper's Fig. 11 (§9): a shiny black toner card with a dull
//! specular, four glossy coloured decals of different roughness, an oily thumbprint (a blotch of
//! raised ρ_s and α), a diffuse calibration strip of known ρ at the left edge and a sharp specular
//! strip at the right edge. Values are linear; α is Ward's roughness.

/// One material: Ward parameters (eq. 1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Material {
    pub rho_d: [f64; 3],
    pub rho_s: [f64; 3],
    pub alpha: f64,
}

/// A named material of a target.
#[derive(Clone, Debug)]
pub struct NamedMaterial {
    pub name: &'static str,
    pub material: Material,
    /// Whether the fit is expected to meet the tolerances on it (not clipped, α in range).
    pub scored: bool,
}

/// A flat object whose material varies over the xz plane.
pub trait Target: Sync {
    /// Short name (`test-card`).
    fn name(&self) -> &str;
    /// Physical extent: (x_min, x_max, z_min, z_max) in mm.
    fn extent_mm(&self) -> [f64; 4];
    /// The materials, indexed by id.
    fn materials(&self) -> &[NamedMaterial];
    /// Material id at a surface point (None: outside the object, the dark light-box gel).
    fn material_id(&self, x_mm: f64, z_mm: f64) -> Option<usize>;
    /// Index of the material used as the diffuse calibration strip, and its ρ_standard.
    fn calibration_material(&self) -> usize;
    /// Height of the surface above the light box at (x, z), mm (flat objects: 0).
    fn height_mm(&self, _x_mm: f64, _z_mm: f64) -> f64 {
        0.0
    }
    /// Largest height of the surface, mm (bounds the ray march).
    fn max_height_mm(&self) -> f64 {
        0.0
    }
    /// Diffuse transmission ρ_trans per channel at (x, z) (§8; opaque objects: 0).
    fn translucency(&self, _x_mm: f64, _z_mm: f64) -> [f64; 3] {
        [0.0; 3]
    }
    /// Material at (x, z) including any spatial variation within a material (default: the
    /// material's constants).
    fn material_at(&self, x_mm: f64, z_mm: f64) -> Option<Material> {
        self.material_id(x_mm, z_mm).map(|i| self.materials()[i].material)
    }
}

/// Unit surface normal of a target's height field at (x, z), by central differences.
pub fn height_normal(t: &dyn Target, x: f64, z: f64) -> crate::Vec3 {
    let e = 0.02;
    let dhdx = (t.height_mm(x + e, z) - t.height_mm(x - e, z)) / (2.0 * e);
    let dhdz = (t.height_mm(x, z + e) - t.height_mm(x, z - e)) / (2.0 * e);
    crate::Vec3::new(-dhdx, 1.0, -dhdz).normalize()
}

/// The light box under its dark gel (§3: albedo < 0.07), where no object lies.
pub const GEL: Material = Material {
    rho_d: [0.05, 0.05, 0.05],
    rho_s: [0.0; 3],
    alpha: 0.3,
};

/// The paper's test object (Fig. 11), scaled to `width_mm` × `depth_mm`.
pub struct TestCard {
    width_mm: f64,
    depth_mm: f64,
    materials: Vec<NamedMaterial>,
}

/// Material ids of the test card.
pub mod card {
    pub const DIFFUSE_STRIP: usize = 0;
    pub const SPECULAR_STRIP: usize = 1;
    pub const TONER: usize = 2;
    pub const RED: usize = 3;
    pub const YELLOW: usize = 4;
    pub const GREEN: usize = 5;
    pub const BLUE: usize = 6;
    pub const THUMBPRINT: usize = 7;
}

impl TestCard {
    pub fn new(width_mm: f64, depth_mm: f64) -> Self {
        let m = |rho_d: [f64; 3], rho_s: [f64; 3], alpha: f64| Material { rho_d, rho_s, alpha };
        let materials = vec![
            NamedMaterial {
                name: "diffuse strip",
                material: m([0.8, 0.8, 0.8], [0.0; 3], 0.3),
                scored: false,
            },
            NamedMaterial {
                name: "specular strip",
                material: m([0.02, 0.02, 0.02], [0.6, 0.6, 0.6], 0.01),
                scored: false,
            },
            NamedMaterial {
                name: "black toner",
                material: m([0.03, 0.03, 0.035], [0.045, 0.045, 0.045], 0.18),
                scored: true,
            },
            NamedMaterial {
                name: "red decal",
                material: m([0.55, 0.07, 0.06], [0.06, 0.06, 0.06], 0.05),
                scored: true,
            },
            NamedMaterial {
                name: "yellow decal",
                material: m([0.62, 0.5, 0.08], [0.05, 0.05, 0.05], 0.1),
                scored: true,
            },
            NamedMaterial {
                name: "green decal",
                material: m([0.1, 0.42, 0.15], [0.055, 0.055, 0.055], 0.2),
                scored: true,
            },
            NamedMaterial {
                name: "blue decal",
                material: m([0.08, 0.14, 0.5], [0.07, 0.07, 0.07], 0.3),
                scored: true,
            },
            NamedMaterial {
                name: "thumbprint",
                material: m([0.03, 0.03, 0.035], [0.075, 0.07, 0.065], 0.27),
                scored: true,
            },
        ];
        Self {
            width_mm,
            depth_mm,
            materials,
        }
    }
}

impl Default for TestCard {
    /// Sized to fill the default simulated view (about 105 × 137 mm).
    fn default() -> Self {
        Self::new(100.0, 128.0)
    }
}

impl Target for TestCard {
    fn name(&self) -> &str {
        "test-card"
    }
    fn extent_mm(&self) -> [f64; 4] {
        [
            -0.5 * self.width_mm,
            0.5 * self.width_mm,
            -0.5 * self.depth_mm,
            0.5 * self.depth_mm,
        ]
    }
    fn materials(&self) -> &[NamedMaterial] {
        &self.materials
    }
    fn calibration_material(&self) -> usize {
        card::DIFFUSE_STRIP
    }
    fn material_id(&self, x: f64, z: f64) -> Option<usize> {
        // Work in unit coordinates: u ∈ [−1, 1] across, w ∈ [−1, 1] in depth.
        let u = x / (0.5 * self.width_mm);
        let w = z / (0.5 * self.depth_mm);
        if !(-1.0..=1.0).contains(&u) || !(-1.0..=1.0).contains(&w) {
            return None;
        }
        if u < -0.8 {
            return Some(card::DIFFUSE_STRIP);
        }
        if u > 0.8 {
            return Some(card::SPECULAR_STRIP);
        }
        // Thumbprint: an ellipse in the middle of the toner.
        let (tu, tw) = (u / 0.2, w / 0.17);
        if tu * tu + tw * tw < 1.0 {
            return Some(card::THUMBPRINT);
        }
        // Decals: rounded rectangles in the four quadrants.
        let decal = |cu: f64, cw: f64| {
            let (du, dw) = (((u - cu).abs() - 0.22).max(0.0), ((w - cw).abs() - 0.3).max(0.0));
            du * du + dw * dw < 0.06 * 0.06
        };
        for (cu, cw, id) in [
            (-0.4, -0.52, card::RED),
            (0.4, -0.52, card::YELLOW),
            (-0.4, 0.52, card::GREEN),
            (0.4, 0.52, card::BLUE),
        ] {
            if decal(cu, cw) {
                return Some(id);
            }
        }
        Some(card::TONER)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_material_appears() {
        let c = TestCard::default();
        let mut seen = [false; 8];
        for i in 0..200 {
            for j in 0..200 {
                let x = -50.0 + i as f64 * 0.5;
                let z = -64.0 + j as f64 * 0.64;
                if let Some(id) = c.material_id(x, z) {
                    seen[id] = true;
                }
            }
        }
        assert!(seen.iter().all(|&s| s), "{seen:?}");
    }
}
