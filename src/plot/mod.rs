//! Diagnostic plots: a pixel's reflectance trace with the fitted lobes (paper Fig. 4 and 7) and
//! the reflectance table with its lobe statistics (Fig. 6). The plotting code takes plain data,
//! so it knows nothing of how the trace or the table were made.

pub mod response;
pub mod table;
pub mod trace;

/// One pixel's reflectance trace and the fitted model, for `lls trace`.
#[derive(Clone, Debug)]
pub struct TraceData {
    /// Title printed above the plot.
    pub title: String,
    /// Fractional frame index of each sample.
    pub t_frame: Vec<f64>,
    /// Observed linear RGB per sample (camera units).
    pub observed: Vec<[f32; 3]>,
    /// Fitted diffuse lobe ρ_d·D(t) per sample (same units).
    pub diffuse_model: Vec<[f32; 3]>,
    /// Fitted specular lobe ρ_s·S_α(t) per sample (same units).
    pub specular_model: Vec<[f32; 3]>,
    /// t_d, t_m (fractional frames).
    pub t_d: f64,
    /// The mirror frame t_m, fractional frames.
    pub t_m: f64,
    /// The analysis window t_m ± Δ.
    pub window: (f64, f64),
    /// Lines of text to print in a legend box (fitted values).
    pub notes: Vec<String>,
}

/// A reflectance table for `lls table`.
#[derive(Clone, Debug)]
pub struct TableData {
    /// Title printed above the plot.
    pub title: String,
    /// Normalised time t (0 = light overhead, 1 = mirror angle) of each column.
    pub t_norm: Vec<f64>,
    /// Roughness α of each row of `specular`.
    pub alphas: Vec<f64>,
    /// S_α(t) for ρ_s = 1, one row per α.
    pub specular: Vec<Vec<f64>>,
    /// D(t) for ρ_d = 1.
    pub diffuse: Vec<f64>,
    /// Lobe mean μ and deviation σ (in t units) per α, over the analysis window t ∈ [0, 2].
    pub mu: Vec<f64>,
    /// Lobe deviation σ per α, in t units.
    pub sigma: Vec<f64>,
}
