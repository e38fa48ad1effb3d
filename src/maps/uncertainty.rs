//! Per-pixel 1σ uncertainties of a fit's estimates, and a second specular lobe where one lobe
//! does not explain a pixel's trace (§9: "fitting mixed specular models in regions of high
//! specular variance"). Both are optional parts of [`crate::maps::Maps`].

/// 1σ uncertainties of the fitted values, aligned with the maps' pixels (same units as the
/// values: ρ unitless, α the model's roughness, the normal's angle in degrees).
#[derive(Clone, Debug, PartialEq)]
pub struct Uncertainty {
    /// σ of ρ_d per channel.
    pub rho_d: Vec<[f32; 3]>,
    /// σ of ρ_s per channel.
    pub rho_s: Vec<[f32; 3]>,
    /// σ of α.
    pub alpha: Vec<f32>,
    /// σ of the normal's direction, degrees (None: no normal was fitted).
    pub normal_deg: Option<Vec<f32>>,
}

/// A second specular lobe per pixel: the pixel's reflectance is ρ_d/π + ρ_s f_s(α) +
/// ρ_s2 f_s(α2). ρ_s2 = 0 where one lobe explains the trace.
#[derive(Clone, Debug, PartialEq)]
pub struct SecondLobe {
    /// ρ_s of the second lobe per channel.
    pub rho_s: Vec<[f32; 3]>,
    /// α of the second lobe.
    pub alpha: Vec<f32>,
}
