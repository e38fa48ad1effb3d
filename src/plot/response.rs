//! The camera response plot of `lls calibrate response`: ln(linear exposure) against the 8-bit
//! code, with the weighted samples (as in Debevec & Malik 1997, Fig. 2) and, when known, the true
//! curve (simulated brackets). PNG, via plotters with the embedded font.

use super::trace::{draw_error, ensure_font};
use crate::calibrate::response::RecoveredResponse;
use crate::Result;
use plotters::prelude::*;
use std::path::Path;

/// Width and height of the PNG, pixels.
pub const RESPONSE_PNG_SIZE_PX: (u32, u32) = (900, 640);

/// Writes the plot to `path` (atomically). `truth`: linear value per code, if known.
pub fn write_response_png(path: &Path, r: &RecoveredResponse, truth: Option<&[f64]>) -> Result<()> {
    ensure_font()?;
    let (w, h) = RESPONSE_PNG_SIZE_PX;
    let mut rgb = vec![0u8; w as usize * h as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| draw_error(path, e))?;
        let lo = r.g[1..].iter().cloned().fold(f64::INFINITY, f64::min).min(-1.0) - 0.5;
        let mut chart = ChartBuilder::on(&root)
            .caption("Camera response (Debevec & Malik 1997)", ("sans-serif", 24))
            .margin(12)
            .x_label_area_size(48)
            .y_label_area_size(64)
            .build_cartesian_2d(0f64..255f64, lo..0.5f64)
            .map_err(|e| draw_error(path, e))?;
        chart
            .configure_mesh()
            .x_desc("8-bit code z")
            .y_desc("g(z) = ln linear exposure (relative)")
            .label_style(("sans-serif", 15))
            .draw()
            .map_err(|e| draw_error(path, e))?;
        let grey = RGBColor(150, 170, 220);
        chart
            .draw_series(
                r.samples
                    .iter()
                    .filter(|s| s.1.is_finite() && s.1 > lo)
                    .map(|&(z, v)| Circle::new((z as f64, v), 1, grey.filled())),
            )
            .map_err(|e| draw_error(path, e))?
            .label("samples ln E_i + ln Δt_j")
            .legend(move |(x, y)| Circle::new((x + 10, y), 3, grey.filled()));
        if let Some(t) = truth {
            let n = t.len();
            let top = t[n - 1];
            chart
                .draw_series(LineSeries::new(
                    (1..n)
                        .filter(|&i| t[i] > 0.0)
                        .map(|i| (255.0 * i as f64 / (n - 1) as f64, (t[i] / top).ln())),
                    RGBColor(0, 160, 0).stroke_width(2),
                ))
                .map_err(|e| draw_error(path, e))?
                .label("true curve")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RGBColor(0, 160, 0).stroke_width(2)));
        }
        chart
            .draw_series(LineSeries::new(
                (1..256).map(|z| (z as f64, r.g[z])),
                RGBColor(220, 30, 30).stroke_width(2),
            ))
            .map_err(|e| draw_error(path, e))?
            .label("recovered g(z)")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], RGBColor(220, 30, 30).stroke_width(2)));
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font(("sans-serif", 15))
            .draw()
            .map_err(|e| draw_error(path, e))?;
        root.present().map_err(|e| draw_error(path, e))?;
    }
    let png = crate::image_io::png::encode_u8(path, w as usize, h as usize, 3, &rgb)?;
    crate::atomic::write_file(path, &png)
}
