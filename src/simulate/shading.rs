//! How the simulated rig makes a frame's values from a pixel: the lobes under the tube, the
//! noise and the encoding. [`TubeShading`], the oracle every test checks the fit against,
//! integrates eq. 1 over the tube with the simulator's own code ([`super::tube`]), adds Gaussian
//! noise and encodes through the exact response. `lls bench` brings a faster one of its own
//! (`bench::fast`: lobes from the fitter's tables), so the simulator itself never calls `tables`.

use super::target::Material;
use super::tube::{radiance, Strata, TubePose};
use crate::capture::{Camera, LightRig, Pass, Response};
use crate::{Result, Vec3};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};

/// A pixel of the simulated view: the surface point it sees and what is there.
pub struct SurfacePixel {
    /// The surface point, world mm.
    pub p: Vec3,
    /// The surface normal at `p`.
    pub n: Vec3,
    /// Unit direction from `p` to the camera (ω_o).
    pub wo: Vec3,
    /// The material at `p`.
    pub mat: Material,
    /// Per-channel transmittance ρ_trans at `p` (§8).
    pub trans: [f64; 3],
}

/// What a [`Shading`] prepares a pass for.
pub struct PassView<'a> {
    /// The simulated camera.
    pub camera: &'a Camera,
    /// The tube and laser.
    pub rig: &'a LightRig,
    /// The pass: its β and light positions (no frames yet).
    pub pass: &'a Pass,
    /// Every pixel of the view, row-major.
    pub pixels: &'a [SurfacePixel],
    /// The camera's response the frames are encoded through.
    pub response: &'a Response,
}

/// The frames' values of a simulated capture (see the module doc).
pub trait Shading: Sync {
    /// What a pass prepares once before its frames.
    type Pass: Sync;
    /// A frame's source of noise.
    type Noise;
    /// Prepares a pass (its light positions set, no frames) for the view's pixels.
    fn prepare(&self, view: &PassView) -> Result<Self::Pass>;
    /// The noise of frame `frame` of pass `pass_index`, from the capture's `seed`.
    fn noise(&self, seed: u64, pass_index: usize, frame: usize) -> Self::Noise;
    /// (D, S_α) of `px`, one of pixel `idx`'s footprint samples (its centre with one sample a
    /// pixel, `SimSettings::pixel_samples`), at frame `frame` under the tube at `pose`, for
    /// ρ = 1 (linear, before the exposure's scale).
    fn lobes(
        &self,
        pass: &Self::Pass,
        px: &SurfacePixel,
        idx: usize,
        frame: usize,
        pose: &TubePose,
        strata: &Strata,
    ) -> (f64, f64);
    /// The factor on pixel `idx`'s diffuse albedo in channel `c` (1: the target's own).
    fn texture(&self, idx: usize, c: usize) -> f64;
    /// A zero-mean, unit-variance deviate.
    fn deviate(&self, noise: &mut Self::Noise) -> f64;
    /// Linear `v` (≥ 0) → the code value `response` gives it.
    fn encode(&self, pass: &Self::Pass, response: &Response, v: f64) -> f32;
}

/// The oracle: eq. 1 integrated over the tube ([`radiance`]), Gaussian noise, the exact response.
pub struct TubeShading;

impl Shading for TubeShading {
    type Pass = ();
    type Noise = (rand::rngs::StdRng, Normal<f64>);

    fn prepare(&self, _: &PassView) -> Result<()> {
        Ok(())
    }

    fn noise(&self, seed: u64, pass_index: usize, frame: usize) -> Self::Noise {
        let rng = rand::rngs::StdRng::seed_from_u64(
            seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ ((pass_index as u64) << 40) ^ frame as u64,
        );
        (rng, Normal::new(0.0, 1.0).unwrap())
    }

    #[inline]
    fn lobes(&self, _: &(), px: &SurfacePixel, _: usize, _: usize, pose: &TubePose, strata: &Strata) -> (f64, f64) {
        radiance(&px.p, &px.n, &px.wo, px.mat.alpha, pose, &px.mat.strata(strata))
    }

    #[inline]
    fn texture(&self, _: usize, _: usize) -> f64 {
        1.0
    }

    #[inline]
    fn deviate(&self, (rng, unit): &mut Self::Noise) -> f64 {
        unit.sample(rng)
    }

    #[inline]
    fn encode(&self, _: &(), response: &Response, v: f64) -> f32 {
        response.to_encoded(v) as f32
    }
}
