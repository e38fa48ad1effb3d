//! The settings of `lls fit` (`FitSettings`): the tables' (§6.1), the estimator's (§6.2–6.3),
//! the refit's (§7.3) and the perturbed tables' δ (§7.2), and what to fit (a pass, a tile, a
//! model, a refinement). `fit::run` fits with them.

use super::flat::EstimatorSettings;
use crate::capture::PixelRect;
use crate::tables::TableSettings;

/// Settings of `lls fit`.
#[derive(Clone, Debug)]
pub struct FitSettings {
    /// Settings of the reflectance tables (§6.1).
    pub tables: TableSettings,
    /// Settings of the per-pixel estimator (§6.2–6.3).
    pub estimator: EstimatorSettings,
    /// Bins of the stored coarse trace (residual).
    pub bins: usize,
    /// Frames accumulated together (a decoded frame held each, and two per core that decoding runs ahead into).
    pub batch: usize,
    /// Fit only this pass (index into the manifest's passes); None: all passes.
    pub pass: Option<usize>,
    /// Refit iterations with the recovered normals (§7.3); 0 disables the refit.
    pub refit_iterations: usize,
    /// Normal perturbation δ of the §7.2 tables, degrees.
    pub normal_delta_deg: f64,
    /// Fit only this rectangle of the image (`lls fit --tile`); None: the whole image.
    pub tile: Option<PixelRect>,
    /// The least-squares refinement and uncertainties after the moments (`--refine`).
    pub refine: super::refine_pass::Refine,
    /// The reflectance model fitted (`lls fit --model`): the lobe the tables integrate, and the
    /// maps' `model`. It overrides `tables.model` (see [`FitSettings::table_settings`]).
    pub model: crate::brdf::Model,
}

impl FitSettings {
    /// The table settings with [`FitSettings::model`]'s lobe.
    pub fn table_settings(&self) -> TableSettings {
        TableSettings {
            model: self.model,
            ..self.tables.clone()
        }
    }

    /// These settings for a fit with or without normals: a refined fit without normals, whose
    /// σ maps are written, renders its tables at the refinement's accuracy
    /// ([`TableSettings::refined`]); a fit with normals writes no σ (`refine_normal::WRITE_SIGMA`)
    /// and keeps the tables it was given (the finer ones would triple a two-pass manuscript's
    /// table time, 3.2–3.6 → 10.8–12.6 s, for no written σ).
    pub fn for_normals(&self, with_normals: bool) -> std::borrow::Cow<'_, FitSettings> {
        match (self.refine, with_normals) {
            (super::refine_pass::Refine::None, _) | (_, true) => std::borrow::Cow::Borrowed(self),
            _ => std::borrow::Cow::Owned(FitSettings {
                tables: self.tables.refined(),
                ..self.clone()
            }),
        }
    }
}

impl Default for FitSettings {
    fn default() -> Self {
        Self {
            tables: TableSettings::default(),
            estimator: EstimatorSettings::default(),
            bins: 12,
            batch: 16,
            pass: None,
            refit_iterations: 1,
            normal_delta_deg: 5.0,
            tile: None,
            model: crate::brdf::Model::Ward,
            refine: Default::default(),
        }
    }
}
