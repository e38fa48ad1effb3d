//! The residual bins kept for the noise estimate (`fit::residual_noise`): a [`Scratch`] that
//! collects each bin value's (pass, model, squared residual), camera linear units.

use super::{normal_check, BinNoise, ResidualBins, Scratch, StoredFit};
use crate::maps::mask;

impl Scratch<'_> {
    /// Working space that also keeps every residual bin's (pass, model value, squared residual
    /// × n/(n − p)), camera linear units, for the noise estimate (`fit::residual_noise`).
    pub fn collecting() -> Self {
        let mut s = Self::default();
        s.bins.samples = Some(Vec::new());
        s
    }

    /// The residual bins kept so far (see [`Scratch::collecting`]).
    pub fn take_samples(&mut self) -> Vec<(usize, f64, f64)> {
        self.bins.samples.as_mut().map(std::mem::take).unwrap_or_default()
    }
}

/// The trace scale of `fit` in each channel's camera linear units (`normal_check::trace_scale`
/// times the channel's calibration `scale`): what [`weighed_square`] takes, computed once per
/// pass of a pixel rather than once per bin value.
pub(super) fn trace_scales(fit: &StoredFit, scale: &[f64; 3]) -> [f64; 3] {
    let t = normal_check::trace_scale(fit);
    [0, 1, 2].map(|c| t * scale[c])
}

/// e² / σ²_bin of a bin value (model `model`, residual `e`, unit-irradiance units; `scale` the
/// channel's calibration, `trace` its [`trace_scales`] entry), camera linear units, kept in
/// `samples` where collected; 0 without `noise` (the pass and its bins' noise).
pub(super) fn weighed_square(
    noise: Option<(usize, BinNoise)>,
    trace: f64,
    model: f64,
    e: f64,
    scale: f64,
    samples: &mut Option<Vec<(usize, f64, f64)>>,
) -> f64 {
    let Some((pass, n)) = noise else {
        return 0.0;
    };
    let (x, ex) = (model * scale, e * scale);
    if let Some(v) = samples.as_mut() {
        v.push((pass, x, ex * ex));
    }
    ex * ex / n.variance(x, trace)
}

/// The squares collected from entry `first` on (one pass of one pixel: `n` bin values of
/// `fit`) scaled by n/(n − p), p its fitted values: each then estimates one bin's variance.
pub(super) fn scale_samples(bins: &mut ResidualBins, first: usize, n: usize, fit: &StoredFit) {
    let p = normal_check::fitted_values(fit.flags & mask::NO_SPECULAR == 0);
    if let Some(v) = bins.samples.as_mut() {
        let dof = if n > p { n as f64 / (n - p) as f64 } else { f64::NAN };
        v[first..].iter_mut().for_each(|q| q.2 *= dof);
    }
}
