//! The reflectance-trace plot: one pixel's observed trace I(t) with the fitted diffuse lobe
//! ρ_d·D(t), the fitted specular lobe ρ_s·S_α(t) and their sum, as an SVG.
//!
//! Paper: Fig. 4 (registered reflectance traces) and Fig. 7 (fitting diffuse and specular lobes).
//! The x axis is the fractional frame index (`t_frame`), not the paper's normalised t; the y axis
//! is linear camera intensity, as given (nothing is multiplied in here). Vertical markers show t_d
//! and t_m and the analysis window t_m ± Δ is shaded.
//!
//! Limitations: SVG only; text is drawn by the viewer with its own sans-serif font, so label widths
//! are estimated with the embedded DejaVu Sans and may differ slightly.

use super::TraceData;
use crate::{LlsError, Result};
use plotters::prelude::*;
use plotters::style::FontStyle;
use std::path::Path;
use std::sync::OnceLock;

/// Width and height of the SVG, in pixels.
const SIZE_PX: (u32, u32) = (1000, 560);
/// Width of the legend panel at the right, in pixels.
const LEGEND_W_PX: u32 = 290;

/// Per-channel colours of the samples and the lobes (R, G, B).
const CHANNEL: [RGBColor; 3] = [RGBColor(215, 35, 35), RGBColor(25, 150, 45), RGBColor(35, 70, 220)];
/// Shading of the analysis window t_m ± Δ.
const WINDOW: RGBColor = RGBColor(255, 210, 90);
/// Colour of the t_d marker (cyan as in Fig. 6) and the t_m marker.
const T_D: RGBColor = RGBColor(0, 170, 200);
const T_M: RGBColor = RGBColor(200, 0, 170);

/// Registers the embedded DejaVu Sans as plotters' "sans-serif" (once per process). Plotters'
/// `ab_glyph` feature has no system fonts, so every plot calls this before drawing text.
pub(super) fn ensure_font() -> Result<()> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        let bytes: &'static [u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
        plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(LlsError::setting(
            "plot font",
            "the embedded DejaVu Sans font could not be loaded",
        ))
    }
}

/// Turns a plotters drawing error into an error about the output file.
pub(super) fn draw_error(path: &Path, e: impl std::fmt::Display) -> LlsError {
    LlsError::Image {
        file: path.to_path_buf(),
        problem: format!("cannot draw the plot: {e}"),
    }
}

/// Writes the trace plot of `data` to `path` as an SVG (atomically: temp sibling, then rename).
///
/// Fails with [`LlsError::Setting`] when the data is empty, its vectors differ in length, or a
/// value is not finite; with [`LlsError::Image`] / [`LlsError::Io`] when drawing or writing fails.
pub fn write_trace_svg(path: &Path, data: &TraceData) -> Result<()> {
    validate(data)?;
    ensure_font()?;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, SIZE_PX).into_drawing_area();
        draw(&root, data).map_err(|e| draw_error(path, e))?;
        root.present().map_err(|e| draw_error(path, e))?;
    }
    crate::atomic::write_file(path, svg.as_bytes())
}

/// Checks lengths and finiteness, naming the offending field and sample.
fn validate(data: &TraceData) -> Result<()> {
    let bad = |problem: String| LlsError::setting("trace data", problem);
    let n = data.t_frame.len();
    if n == 0 {
        return Err(bad("`t_frame` is empty; a trace needs at least one sample".into()));
    }
    for (name, len) in [
        ("observed", data.observed.len()),
        ("diffuse_model", data.diffuse_model.len()),
        ("specular_model", data.specular_model.len()),
    ] {
        if len != n {
            return Err(bad(format!("`{name}` has {len} samples but `t_frame` has {n}")));
        }
    }
    if let Some(i) = data.t_frame.iter().position(|t| !t.is_finite()) {
        return Err(bad(format!("`t_frame[{i}]` is not finite")));
    }
    for (name, v) in [
        ("observed", &data.observed),
        ("diffuse_model", &data.diffuse_model),
        ("specular_model", &data.specular_model),
    ] {
        if let Some(i) = v.iter().position(|rgb| rgb.iter().any(|c| !c.is_finite())) {
            return Err(bad(format!("`{name}[{i}]` is not finite")));
        }
    }
    for (name, x) in [
        ("t_d", data.t_d),
        ("t_m", data.t_m),
        ("window.0", data.window.0),
        ("window.1", data.window.1),
    ] {
        if !x.is_finite() {
            return Err(bad(format!("`{name}` is not finite")));
        }
    }
    Ok(())
}

/// The x range (frames) covering the samples, the markers and the window, with a margin.
fn x_range(data: &TraceData) -> (f64, f64) {
    let extra = [data.t_d, data.t_m, data.window.0, data.window.1];
    let (lo, hi) = data
        .t_frame
        .iter()
        .chain(extra.iter())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &t| {
            (lo.min(t), hi.max(t))
        });
    let pad = ((hi - lo) * 0.03).max(0.5);
    (lo - pad, hi + pad)
}

/// The y range (intensity) covering the samples and the model sum, from 0 (or below, for noise).
fn y_range(data: &TraceData) -> (f64, f64) {
    let mut lo = 0.0f64;
    let mut hi = 0.0f64;
    for i in 0..data.t_frame.len() {
        for c in 0..3 {
            let d = data.diffuse_model[i][c] as f64;
            let s = data.specular_model[i][c] as f64;
            for v in [data.observed[i][c] as f64, d, s, d + s] {
                lo = lo.min(v);
                hi = hi.max(v);
            }
        }
    }
    if hi - lo <= f64::EPSILON {
        hi = lo + 1.0;
    }
    let pad = (hi - lo) * 0.08;
    (if lo < 0.0 { lo - pad } else { 0.0 }, hi + pad)
}

/// A tick label with as many decimals as an axis spanning `span` needs (about 10 ticks).
fn tick_label(v: f64, span: f64) -> String {
    let decimals = (1.0 - span.log10().floor()).clamp(0.0, 6.0) as usize;
    format!("{v:.decimals$}")
}

type DrawResult<DB> = std::result::Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

/// Draws the whole figure: the title, the chart at the left and the legend panel at the right.
fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, plotters::coord::Shift>, data: &TraceData) -> DrawResult<DB> {
    root.fill(&WHITE)?;
    let body = root.titled(&data.title, ("sans-serif", 22))?;
    let (w, _) = body.dim_in_pixel();
    let (plot_area, legend_area) = body.split_horizontally(w.saturating_sub(LEGEND_W_PX));
    draw_chart(&plot_area, data)?;
    draw_legend(&legend_area, data)
}

/// Samples of channel `c` as (t_frame, value) pairs, for one of the per-sample RGB vectors.
fn channel(t: &[f64], v: &[[f32; 3]], c: usize) -> Vec<(f64, f64)> {
    t.iter().zip(v).map(|(&t, rgb)| (t, rgb[c] as f64)).collect()
}

/// The chart: window shading, markers, observed samples and the three model curves per channel.
fn draw_chart<DB: DrawingBackend>(area: &DrawingArea<DB, plotters::coord::Shift>, data: &TraceData) -> DrawResult<DB> {
    let (x0, x1) = x_range(data);
    let (y0, y1) = y_range(data);
    let mut chart = ChartBuilder::on(area)
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, y0..y1)?;
    chart
        .configure_mesh()
        .x_desc("frame")
        .y_desc("linear intensity")
        .light_line_style(RGBColor(242, 242, 242))
        .x_label_formatter(&|x| tick_label(*x, x1 - x0))
        .y_label_formatter(&|y| tick_label(*y, y1 - y0))
        .label_style(("sans-serif", 13))
        .axis_desc_style(("sans-serif", 15))
        .draw()?;

    let (w0, w1) = (data.window.0.min(data.window.1), data.window.0.max(data.window.1));
    chart.draw_series(std::iter::once(Rectangle::new(
        [(w0, y0), (w1, y1)],
        WINDOW.mix(0.22).filled(),
    )))?;

    let label_y = y1 - (y1 - y0) * 0.04;
    for (t, colour, name) in [(data.t_d, T_D, "t_d"), (data.t_m, T_M, "t_m")] {
        chart.draw_series(std::iter::once(PathElement::new(
            vec![(t, y0), (t, y1)],
            colour.stroke_width(2),
        )))?;
        let style = ("sans-serif", 15).into_font().color(&colour);
        chart.draw_series(std::iter::once(Text::new(format!(" {name}"), (t, label_y), style)))?;
    }

    let t = &data.t_frame;
    for (c, colour) in CHANNEL.iter().enumerate() {
        let obs = channel(t, &data.observed, c);
        chart.draw_series(LineSeries::new(obs.iter().copied(), colour.mix(0.3).stroke_width(1)))?;
        chart.draw_series(obs.iter().map(|&p| Circle::new(p, 2, colour.mix(0.8).filled())))?;

        let diffuse = channel(t, &data.diffuse_model, c);
        chart.draw_series(DashedLineSeries::new(diffuse, 7, 4, colour.mix(0.9).stroke_width(2)))?;

        let specular = channel(t, &data.specular_model, c);
        chart.draw_series(DashedLineSeries::new(specular, 2, 3, colour.mix(0.9).stroke_width(2)))?;

        let sum: Vec<(f64, f64)> = t
            .iter()
            .zip(data.diffuse_model.iter().zip(&data.specular_model))
            .map(|(&t, (d, s))| (t, d[c] as f64 + s[c] as f64))
            .collect();
        chart.draw_series(LineSeries::new(sum, colour.mix(0.55).stroke_width(1)))?;
    }
    Ok(())
}

/// The legend panel: one swatch per curve kind (colour = channel), then the notes in a box.
fn draw_legend<DB: DrawingBackend>(area: &DrawingArea<DB, plotters::coord::Shift>, data: &TraceData) -> DrawResult<DB> {
    let grey = RGBColor(90, 90, 90);
    let text = ("sans-serif", 13).into_font().color(&BLACK);
    let (x, mut y) = (10i32, 24i32);
    let swatch = |y: i32, kind: usize| -> Vec<PathElement<(i32, i32)>> {
        match kind {
            0 => vec![PathElement::new(
                vec![(x + 8, y), (x + 20, y)],
                grey.mix(0.4).stroke_width(1),
            )],
            1 => vec![
                PathElement::new(vec![(x, y), (x + 12, y)], grey.stroke_width(2)),
                PathElement::new(vec![(x + 17, y), (x + 29, y)], grey.stroke_width(2)),
            ],
            2 => (0..6)
                .map(|k| PathElement::new(vec![(x + 5 * k, y), (x + 5 * k + 2, y)], grey.stroke_width(2)))
                .collect(),
            _ => vec![PathElement::new(
                vec![(x, y), (x + 29, y)],
                grey.mix(0.6).stroke_width(1),
            )],
        }
    };
    let entries = [
        "observed I(t) (dots)",
        "diffuse ρ_d·D(t) (dashed)",
        "specular ρ_s·S_α(t) (dotted)",
        "sum of the lobes (thin line)",
    ];
    for (kind, label) in entries.iter().enumerate() {
        for p in swatch(y, kind) {
            area.draw(&p)?;
        }
        if kind == 0 {
            area.draw(&Circle::new((x + 14, y), 2, grey.filled()))?;
        }
        area.draw(&Text::new(*label, (x + 38, y - 7), text.clone()))?;
        y += 22;
    }
    area.draw(&Text::new("colour = channel (R, G, B)", (x, y - 7), text.clone()))?;
    y += 20;
    area.draw(&Rectangle::new([(x, y - 6), (x + 12, y + 6)], WINDOW.mix(0.4).filled()))?;
    area.draw(&Text::new("window t_m ± Δ", (x + 38, y - 7), text.clone()))?;
    y += 30;

    if !data.notes.is_empty() {
        let line_h = 18;
        let (w, _) = area.dim_in_pixel();
        let box_h = line_h * data.notes.len() as i32 + 12;
        area.draw(&Rectangle::new([(x, y), (w as i32 - 8, y + box_h)], WHITE.filled()))?;
        area.draw(&Rectangle::new(
            [(x, y), (w as i32 - 8, y + box_h)],
            grey.stroke_width(1),
        ))?;
        for (k, line) in data.notes.iter().enumerate() {
            area.draw(&Text::new(
                line.as_str(),
                (x + 8, y + 6 + line_h * k as i32),
                text.clone(),
            ))?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A synthetic trace: a narrow specular Gaussian at t_m = 40 and a broad diffuse one at
    /// t_d = 60, per channel, with a little deterministic "noise".
    fn synthetic_trace(title: &str) -> TraceData {
        let gauss = |t: f64, mu: f64, s: f64| (-(t - mu).powi(2) / (2.0 * s * s)).exp();
        let t_frame: Vec<f64> = (0..100).map(|i| i as f64).collect();
        let rho_d = [0.6f32, 0.4, 0.2];
        let rho_s = [0.5f32, 0.5, 0.5];
        let diffuse_model: Vec<[f32; 3]> = t_frame
            .iter()
            .map(|&t| rho_d.map(|r| r * gauss(t, 60.0, 15.0) as f32))
            .collect();
        let specular_model: Vec<[f32; 3]> = t_frame
            .iter()
            .map(|&t| rho_s.map(|r| r * gauss(t, 40.0, 3.0) as f32))
            .collect();
        let observed = diffuse_model
            .iter()
            .zip(&specular_model)
            .enumerate()
            .map(|(i, (d, s))| {
                let noise = 0.02 * ((i as f32 * 1.7).sin());
                [d[0] + s[0] + noise, d[1] + s[1] - noise, d[2] + s[2] + 0.5 * noise]
            })
            .collect();
        TraceData {
            title: title.to_string(),
            t_frame,
            observed,
            diffuse_model,
            specular_model,
            t_d: 60.0,
            t_m: 40.0,
            window: (30.0, 50.0),
            notes: vec![
                "ρ_d = (0.60, 0.40, 0.20)".into(),
                "ρ_s = 0.50, α = 0.12".into(),
                "pixel (12, 34)".into(),
            ],
        }
    }

    #[test]
    fn writes_svg_with_title() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("trace.svg");
        write_trace_svg(&path, &synthetic_trace("Trace of pixel <12, 34> & co")).unwrap();
        let svg = std::fs::read_to_string(&path).unwrap();
        assert!(svg.contains("<svg"));
        assert!(svg.contains("Trace of pixel &lt;12, 34&gt; &amp; co"));
        assert!(svg.contains("linear intensity"));
        assert!(svg.contains("ρ_s = 0.50, α = 0.12"));
        assert!(svg.contains(">\n40\n</text>"), "integer frame ticks");
        // Only the SVG itself is left in the folder (no temp file).
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn flat_trace_and_no_notes_still_draw() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("flat.svg");
        let mut data = synthetic_trace("flat");
        data.observed.iter_mut().for_each(|v| *v = [0.0; 3]);
        data.diffuse_model.iter_mut().for_each(|v| *v = [0.0; 3]);
        data.specular_model.iter_mut().for_each(|v| *v = [0.0; 3]);
        data.notes.clear();
        write_trace_svg(&path, &data).unwrap();
        assert!(std::fs::metadata(&path).unwrap().len() > 0);
    }

    #[test]
    fn bad_input_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.svg");
        let empty = TraceData {
            t_frame: vec![],
            observed: vec![],
            diffuse_model: vec![],
            specular_model: vec![],
            ..synthetic_trace("empty")
        };
        let mut short = synthetic_trace("short");
        short.observed.pop();
        let mut nan = synthetic_trace("nan");
        nan.observed[5][1] = f32::NAN;
        let mut nan_t = synthetic_trace("nan t");
        nan_t.t_frame[3] = f64::INFINITY;
        let mut nan_marker = synthetic_trace("nan marker");
        nan_marker.t_m = f64::NAN;
        for data in [empty, short, nan, nan_t, nan_marker] {
            let r = write_trace_svg(&path, &data);
            assert!(matches!(r, Err(LlsError::Setting { .. })), "{}: {r:?}", data.title);
        }
        assert!(!path.exists());
    }

    #[test]
    fn missing_folder_is_an_io_error() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("no/such/folder/trace.svg");
        assert!(matches!(
            write_trace_svg(&path, &synthetic_trace("x")),
            Err(LlsError::Io { .. })
        ));
    }
}
