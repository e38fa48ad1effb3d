//! Simulated checkerboard photographs as a file would hold them.

use lls::simulate::checkerboard::CheckerboardSettings;

/// Renders a board photograph to grey 8-bit.
pub fn photo(s: &CheckerboardSettings) -> image::GrayImage {
    let enc = s.render().unwrap();
    let (w, h) = (s.camera.width() as u32, s.camera.height() as u32);
    image::GrayImage::from_raw(
        w,
        h,
        enc.iter().map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8).collect(),
    )
    .unwrap()
}
