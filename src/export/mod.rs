//! Exporting maps for other tools (paper §9: sharing the recovered reflectance): a glTF 2.0
//! binary of the displaced surface with PBR textures ([`gltf`], Ward → glTF by [`mapping`]),
//! 16-bit PNGs of every map ([`pngs`]), and a package for OpenLIME's BRDF layer with DeepZoom
//! tiles ([`openlime`]). The formats are documented in `docs/export.md`.
//!
//! Every format here has one specular lobe per texel. Maps with a second lobe
//! ([`crate::maps::Maps::second_lobe`], `lls fit --lobes 2`) export the material maps' lobe —
//! the stronger of the two (larger mean ρ_s, `fit::two_lobe`) — and drop the second; the glTF
//! asset's `extras.lls.second_lobe` and `lls export`'s output ([`second_lobe_note`]) say how
//! many pixels lost one. (glTF's `KHR_materials_clearcoat` is a second lobe, but a dielectric
//! coat over the base with F0 fixed at 0.04 that dims the base: not the fit's sum of lobes.)

pub mod gltf;
pub mod mapping;
pub mod openlime;
pub mod pngs;

use crate::maps::Maps;

/// Pixels of `maps` with a second lobe (ρ_s2 > 0 in a channel); 0 without the maps.
pub fn second_lobe_pixels(maps: &Maps) -> usize {
    maps.second_lobe
        .as_ref()
        .map_or(0, |s| s.rho_s.iter().filter(|r| r.iter().any(|&v| v > 0.0)).count())
}

/// What a one-lobe export does with `maps`' second lobes (None: the maps have none).
pub fn second_lobe_note(maps: &Maps) -> Option<String> {
    let n = second_lobe_pixels(maps);
    (n > 0).then(|| {
        format!(
            "{n} pixels have a second specular lobe (lls fit --lobes 2): these formats hold one lobe, \
             so they get the stronger lobe (the material maps') and the second is dropped"
        )
    })
}
