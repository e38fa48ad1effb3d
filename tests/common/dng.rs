//! A minimal Bayer DNG writer for the tests (a DNG is a TIFF): one uncompressed 16-bit CFA
//! image in IFD 0 with the tags a raw reader needs (DNGVersion, CFA pattern, black and white
//! levels, a colour matrix).

use std::path::Path;
use tiff::encoder::{colortype::Gray16, TiffEncoder};
use tiff::tags::Tag;

/// Black level of the written files, sensor counts.
pub const BLACK: u16 = 512;
/// White level of the written files, sensor counts (14-bit).
pub const WHITE: u16 = 16383;

/// The counts a linear value `v` (1 = the white level) reads as.
pub fn counts(v: f32) -> u16 {
    let c = BLACK as f32 + v.max(0.0) * (WHITE - BLACK) as f32;
    c.round().min(WHITE as f32) as u16
}

/// Writes `rgb` (interleaved linear RGB, `w`×`h`, 1 = the white level) as an RGGB Bayer DNG:
/// each photosite keeps its own colour's sample.
pub fn write_bayer_dng(path: &Path, w: usize, h: usize, rgb: &[f32]) {
    let mut mosaic = vec![0u16; w * h];
    for j in 0..h {
        for i in 0..w {
            // RGGB: (even, even) R; (odd, even) and (even, odd) G; (odd, odd) B.
            let c = match (i % 2, j % 2) {
                (0, 0) => 0,
                (1, 1) => 2,
                _ => 1,
            };
            mosaic[j * w + i] = counts(rgb[3 * (j * w + i) + c]);
        }
    }
    let file = std::fs::File::create(path).unwrap();
    let mut enc = TiffEncoder::new(file).unwrap();
    let mut img = enc.new_image::<Gray16>(w as u32, h as u32).unwrap();
    let d = img.encoder();
    d.write_tag(Tag::NewSubfileType, 0u32).unwrap();
    d.write_tag(Tag::PhotometricInterpretation, 32803u16).unwrap();
    d.write_tag(Tag::Make, "lls").unwrap();
    d.write_tag(Tag::Model, "virtual apparatus").unwrap();
    d.write_tag(Tag::Unknown(50706), &[1u8, 4, 0, 0][..]).unwrap(); // DNGVersion
    d.write_tag(Tag::Unknown(50708), "lls virtual apparatus").unwrap(); // UniqueCameraModel
    d.write_tag(Tag::Unknown(33421), &[2u16, 2][..]).unwrap(); // CFARepeatPatternDim
    d.write_tag(Tag::Unknown(33422), &[0u8, 1, 1, 2][..]).unwrap(); // CFAPattern RGGB
    d.write_tag(Tag::Unknown(50714), &[BLACK][..]).unwrap(); // BlackLevel
    d.write_tag(Tag::Unknown(50717), &[WHITE][..]).unwrap(); // WhiteLevel
    d.write_tag(Tag::Unknown(50778), 21u16).unwrap(); // CalibrationIlluminant1: D65
    let identity: Vec<tiff::encoder::SRational> = [1, 0, 0, 0, 1, 0, 0, 0, 1]
        .iter()
        .map(|&n| tiff::encoder::SRational { n, d: 1 })
        .collect();
    d.write_tag(Tag::Unknown(50721), &identity[..]).unwrap(); // ColorMatrix1
    img.write_data(&mosaic).unwrap();
}
