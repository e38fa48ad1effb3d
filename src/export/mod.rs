//! Exporting maps for other tools (paper §9: sharing the recovered reflectance): a glTF 2.0
//! binary of the displaced surface with PBR textures ([`gltf`], Ward → glTF by [`mapping`]),
//! 16-bit PNGs of every map ([`pngs`]), and a package for OpenLIME's BRDF layer with DeepZoom
//! tiles ([`openlime`]). The formats are documented in `docs/export.md`.

pub mod gltf;
pub mod mapping;
pub mod openlime;
pub mod pngs;
