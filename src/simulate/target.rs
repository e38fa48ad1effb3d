//! Built-in test objects for the virtual apparatus, defined on the xz plane in millimetres.
//!
//! The **test card** follows the paper's Fig. 11 (§9): a shiny black toner card with a dull
//! specular, four glossy coloured decals of different roughness, an oily thumbprint (a blotch of
//! raised ρ_s and α), a diffuse calibration strip of known ρ at the left edge and a sharp specular
//! strip at the right edge. Values are linear; α is Ward's roughness.
//!
//! [`TestCard::with_ggx_materials`] (`lls simulate --ggx-materials`) is the same card with three
//! of its materials (red decal, green decal, thumbprint) rendered with GGX lobes
//! ([`Material::model`]) beside the Ward ones: something for `lls fit --model ward,ggx` to
//! choose between (issue 24 §1).

use crate::brdf::Model;

/// One material: ρ_d, ρ_s and α of its model's lobe (eq. 1's unless [`Material::model`] says).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Material {
    /// Diffuse albedo ρ_d per channel (linear RGB).
    pub rho_d: [f64; 3],
    /// Specular albedo ρ_s per channel (linear RGB).
    pub rho_s: [f64; 3],
    /// The roughness α of the material's model.
    pub alpha: f64,
    /// The model whose lobe the simulator renders this material with; None: the capture's
    /// (`Strata::model`, `lls simulate --model`).
    pub model: Option<Model>,
}

impl Material {
    /// The simulator's strata `s` with this material's model (`s` itself where it has none).
    #[inline]
    pub fn strata(&self, s: &super::tube::Strata) -> super::tube::Strata {
        match self.model {
            Some(model) => super::tube::Strata { model, ..*s },
            None => *s,
        }
    }

    /// The model this material is rendered with when the capture's is `default`.
    pub fn model_or(&self, default: Model) -> Model {
        self.model.unwrap_or(default)
    }
}

/// A named material of a target.
#[derive(Clone, Debug)]
pub struct NamedMaterial {
    /// The material's name in reports (`toner`, `gold`, …).
    pub name: &'static str,
    /// Its Ward parameters.
    pub material: Material,
    /// Whether the fit is expected to meet the tolerances on it (not clipped, α in range).
    pub scored: bool,
}

/// Where the calibration strips begin, in unit coordinates across (|u| beyond it).
const STRIP_EDGE_U: f64 = 0.8;

/// A rectangular sheet centred at the origin: a target's name, size and materials.
pub struct Sheet {
    /// Short name (`test-card`).
    pub name: &'static str,
    /// Size across (x), mm.
    pub width_mm: f64,
    /// Size in depth (z), mm.
    pub depth_mm: f64,
    /// The materials, indexed by id; the first is the diffuse calibration strip.
    pub materials: Vec<NamedMaterial>,
}

impl Sheet {
    /// Unit coordinates of (x, z): u across (−1 left … 1 right), w in depth.
    pub fn unit(&self, x_mm: f64, z_mm: f64) -> (f64, f64) {
        (x_mm / (0.5 * self.width_mm), z_mm / (0.5 * self.depth_mm))
    }

    /// The unit coordinates of (x, z) where it lies on the sheet (None: off it).
    pub fn inside(&self, x_mm: f64, z_mm: f64) -> Option<(f64, f64)> {
        let (u, w) = self.unit(x_mm, z_mm);
        ((-1.0..=1.0).contains(&u) && (-1.0..=1.0).contains(&w)).then_some((u, w))
    }

    /// The calibration strip at unit coordinate `u` across, if any: the diffuse strip (id 0) on
    /// the left 10 %, the specular strip (id 1) on the right 10 %.
    pub fn strip(u: f64) -> Option<usize> {
        if u < -STRIP_EDGE_U {
            Some(0)
        } else if u > STRIP_EDGE_U {
            Some(1)
        } else {
            None
        }
    }

    /// The object's area between the strips, [x0, z0, x1, z1] in mm (the capture's
    /// `[object] region_mm`).
    pub fn object_region_mm(&self) -> [f64; 4] {
        let (hx, hz) = (0.5 * self.width_mm * STRIP_EDGE_U, 0.5 * self.depth_mm);
        [-hx, -hz, hx, hz]
    }
}

/// Material `name` with Ward parameters ρ_d, ρ_s, α (eq. 1), scored or not.
pub fn named(name: &'static str, rho_d: [f64; 3], rho_s: [f64; 3], alpha: f64, scored: bool) -> NamedMaterial {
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

/// `m` rendered with `model`'s lobe (its ρ_d, ρ_s, α taken as that model's parameters).
pub fn with_model(mut m: NamedMaterial, model: Model) -> NamedMaterial {
    m.material.model = Some(model);
    m
}

/// The two calibration strips every built-in target carries (ids 0 and 1): the diffuse strip of
/// known ρ (§6.2) and a sharp specular strip, neither scored.
pub fn calibration_strips() -> [NamedMaterial; 2] {
    [
        named("diffuse strip", [0.8; 3], [0.0; 3], 0.3, false),
        named("specular strip", [0.02; 3], [0.6; 3], 0.01, false),
    ]
}

/// A flat object whose material varies over the xz plane.
pub trait Target: Sync {
    /// The sheet: name, size and materials.
    fn sheet(&self) -> &Sheet;
    /// Short name (`test-card`).
    fn name(&self) -> &str {
        self.sheet().name
    }
    /// Physical extent: (x_min, x_max, z_min, z_max) in mm.
    fn extent_mm(&self) -> [f64; 4] {
        let s = self.sheet();
        [-0.5 * s.width_mm, 0.5 * s.width_mm, -0.5 * s.depth_mm, 0.5 * s.depth_mm]
    }
    /// The materials, indexed by id.
    fn materials(&self) -> &[NamedMaterial] {
        &self.sheet().materials
    }
    /// Material id at a surface point (None: outside the object, the dark light-box gel).
    fn material_id(&self, x_mm: f64, z_mm: f64) -> Option<usize>;
    /// Index of the material used as the diffuse calibration strip, and its ρ_standard.
    fn calibration_material(&self) -> usize {
        0
    }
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
    model: None,
};

/// The paper's test object (Fig. 11), scaled to `width_mm` × `depth_mm`.
pub struct TestCard {
    sheet: Sheet,
}

/// Material ids of the test card.
pub mod card {
    /// The diffuse calibration strip (§6.2).
    pub const DIFFUSE_STRIP: usize = 0;
    /// The sharp specular strip.
    pub const SPECULAR_STRIP: usize = 1;
    /// The card's shiny black toner.
    pub const TONER: usize = 2;
    /// The red decal.
    pub const RED: usize = 3;
    /// The yellow decal.
    pub const YELLOW: usize = 4;
    /// The green decal.
    pub const GREEN: usize = 5;
    /// The blue decal.
    pub const BLUE: usize = 6;
    /// The oily thumbprint (raised ρ_s and α).
    pub const THUMBPRINT: usize = 7;
}

impl TestCard {
    /// The card at `width_mm` × `depth_mm`.
    pub fn new(width_mm: f64, depth_mm: f64) -> Self {
        let mut materials = calibration_strips().to_vec();
        materials.extend([
            named("black toner", [0.03, 0.03, 0.035], [0.045; 3], 0.18, true),
            named("red decal", [0.55, 0.07, 0.06], [0.06; 3], 0.05, true),
            named("yellow decal", [0.62, 0.5, 0.08], [0.05; 3], 0.1, true),
            named("green decal", [0.1, 0.42, 0.15], [0.055; 3], 0.2, true),
            named("blue decal", [0.08, 0.14, 0.5], [0.07; 3], 0.3, true),
            named("thumbprint", [0.03, 0.03, 0.035], [0.075, 0.07, 0.065], 0.27, true),
        ]);
        Self {
            sheet: Sheet {
                name: "test-card",
                width_mm,
                depth_mm,
                materials,
            },
        }
    }
}

impl TestCard {
    /// The card at `width_mm` × `depth_mm` with GGX materials beside the Ward ones: the red decal
    /// (α 0.05), the green decal (α 0.2) and the thumbprint (α 0.27) rendered with GGX lobes
    /// (`brdf::ggx`, α = roughness²); the toner, the yellow and blue decals and the strips keep
    /// the capture's model.
    pub fn with_ggx_materials(width_mm: f64, depth_mm: f64) -> Self {
        let mut card = Self::new(width_mm, depth_mm);
        for id in [card::RED, card::GREEN, card::THUMBPRINT] {
            let m = &mut card.sheet.materials[id];
            *m = with_model(m.clone(), Model::Ggx);
        }
        card
    }
}

impl Default for TestCard {
    /// Sized to fill the default simulated view (about 105 × 137 mm).
    fn default() -> Self {
        Self::new(100.0, 128.0)
    }
}

impl Target for TestCard {
    fn sheet(&self) -> &Sheet {
        &self.sheet
    }
    fn material_id(&self, x: f64, z: f64) -> Option<usize> {
        // Work in unit coordinates: u ∈ [−1, 1] across, w ∈ [−1, 1] in depth.
        let (u, w) = self.sheet.inside(x, z)?;
        if let Some(strip) = Sheet::strip(u) {
            return Some(strip);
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
