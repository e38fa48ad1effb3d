//! The lowest image layer: encoding linear values to code values (sRGB, 8- and 16-bit
//! quantising) and images to PNG bytes. Used by `maps::io` (the maps folder's previews),
//! `export`, `calibrate::overlay`, `plot` and `simulate`; it knows nothing of the pipeline.

pub mod png;
pub mod srgb;

pub use srgb::{linear_to_srgb, srgb_encode, srgb_to_linear, to_u16, to_u8};
