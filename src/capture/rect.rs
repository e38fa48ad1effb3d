//! A rectangle of pixels (a tile, the calibration strip). Its arithmetic is checked: a rectangle
//! given as `4294967295,0,2,2` overflows `u32` and must be refused, never wrap into the image
//! (issue 19).

use serde::{Deserialize, Serialize};

/// A rectangle of pixels: x0, y0 (top-left, inclusive), width, height.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct PixelRect {
    /// Left edge, image pixels (inclusive).
    pub x0: u32,
    /// Top edge, image pixels (inclusive).
    pub y0: u32,
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
}

impl PixelRect {
    /// The whole `width`×`height` image.
    pub fn full(width: usize, height: usize) -> Self {
        Self {
            x0: 0,
            y0: 0,
            width: width as u32,
            height: height as u32,
        }
    }
    /// Number of pixels, width × height.
    pub fn len(&self) -> usize {
        self.width as usize * self.height as usize
    }
    /// Whether the rectangle holds no pixel.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// One past the right and bottom edges, exact (u64: no overflow).
    pub fn end(&self) -> (u64, u64) {
        (self.x0 as u64 + self.width as u64, self.y0 as u64 + self.height as u64)
    }
    /// Image pixel (i, j) of rectangle pixel `p` (row-major within the rectangle).
    pub fn pixel(&self, p: usize) -> (usize, usize) {
        let w = self.width as usize;
        (self.x0 as usize + p % w, self.y0 as usize + p / w)
    }
    /// Whether `other` lies entirely inside this rectangle.
    pub fn contains_rect(&self, other: &PixelRect) -> bool {
        let (e, oe) = (self.end(), other.end());
        other.x0 >= self.x0 && other.y0 >= self.y0 && oe.0 <= e.0 && oe.1 <= e.1
    }
    /// Parses `X0,Y0,W,H` (W, H > 0, and the right and bottom edges within `u32`).
    pub fn parse(s: &str) -> Option<Self> {
        let v: Vec<u32> = s.split(',').map(|p| p.trim().parse().ok()).collect::<Option<_>>()?;
        match v[..] {
            [x0, y0, width, height] if width > 0 && height > 0 => {
                x0.checked_add(width)?;
                y0.checked_add(height)?;
                Some(Self { x0, y0, width, height })
            }
            _ => None,
        }
    }
    /// Whether image pixel (i, j) lies inside the rectangle.
    pub fn contains(&self, i: usize, j: usize) -> bool {
        let e = self.end();
        i >= self.x0 as usize && (i as u64) < e.0 && j >= self.y0 as usize && (j as u64) < e.1
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Issue 19: `--tile 4294967295,0,2,2` wrapped past u32 and passed the bounds check.
    #[test]
    fn overflowing_rectangles_are_refused() {
        assert!(PixelRect::parse("4294967295,0,2,2").is_none());
        assert!(PixelRect::parse("0,4294967295,2,2").is_none());
        assert_eq!(
            PixelRect::parse("1, 2,3,4"),
            Some(PixelRect {
                x0: 1,
                y0: 2,
                width: 3,
                height: 4
            })
        );
        let wrapped = PixelRect {
            x0: u32::MAX,
            y0: 0,
            width: 2,
            height: 2,
        };
        assert!(!PixelRect::full(40, 30).contains_rect(&wrapped));
        assert!(!wrapped.contains(0, 0));
        assert!(PixelRect::full(40, 30).contains_rect(&PixelRect::full(40, 30)));
    }
}
