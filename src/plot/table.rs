//! The reflectance-table plot: S_α(t) as a heat map (t across, α up), each row normalised to its
//! peak, with the diffuse D(t) as a strip above and the lobe statistics μ(α), μ ± σ overlaid, as a
//! PNG.
//!
//! Paper: Fig. 6 (the LLS reflectance table) and §6.1. Deviation: the paper draws α across and t
//! down with D(t) at the left; here t runs across so that t = 0 (t_d, cyan) and t = 1 (t_m) are
//! vertical lines, α runs up from the bottom, and D(t) is the strip on top. Values are the table's
//! (ρ_s = 1, ρ_d = 1), each row divided by its own maximum, shown on a linear grey scale.
//!
//! Limitations: cells are drawn as rectangles between the midpoints of neighbouring samples, so
//! `t_norm` and `alphas` must be strictly increasing.

use super::trace::{draw_error, ensure_font};
use super::TableData;
use crate::{LlsError, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// Width and height of the PNG, in pixels.
pub const TABLE_PNG_SIZE_PX: (u32, u32) = (1000, 760);
/// Height of the D(t) strip, the colour-bar width and the caption height, in pixels.
const STRIP_H_PX: u32 = 130;
const BAR_W_PX: u32 = 120;
const CAPTION_H_PX: u32 = 48;
/// Label areas shared by the strip and the heat map so that their t axes line up.
const Y_LABEL_PX: u32 = 70;
const MARGIN_PX: u32 = 10;

/// t = 0 (t_d, cyan as in the paper) and t = 1 (t_m) markers; μ and μ ± σ curves.
const T_D: RGBColor = RGBColor(0, 230, 255);
const T_M: RGBColor = RGBColor(255, 60, 220);
const MU: RGBColor = RGBColor(255, 110, 0);
const SIGMA: RGBColor = RGBColor(255, 190, 60);

/// Writes the table plot of `data` to `path` as a PNG of [`TABLE_PNG_SIZE_PX`] (atomically: temp
/// sibling, then rename).
///
/// Fails with [`LlsError::Setting`] when the table is empty, its rows or vectors differ in length,
/// an axis is not strictly increasing, or a value is not finite; with [`LlsError::Image`] /
/// [`LlsError::Io`] when drawing, encoding or writing fails.
pub fn write_table_png(path: &Path, data: &TableData) -> Result<()> {
    validate(data)?;
    ensure_font()?;
    let (w, h) = TABLE_PNG_SIZE_PX;
    let mut rgb = vec![0u8; w as usize * h as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
        draw(&root, data).map_err(|e| draw_error(path, e))?;
        root.present().map_err(|e| draw_error(path, e))?;
    }
    let png = crate::image_io::png::encode_u8(path, w as usize, h as usize, 3, &rgb)?;
    crate::atomic::write_file(path, &png)
}

/// Checks shapes, ordering and finiteness, naming the offending field.
fn validate(data: &TableData) -> Result<()> {
    let bad = |problem: String| LlsError::setting("table data", problem);
    let (nt, na) = (data.t_norm.len(), data.alphas.len());
    if nt == 0 || na == 0 {
        return Err(bad(format!("the table is empty ({na} α rows × {nt} t columns)")));
    }
    for (name, len, want, of) in [
        ("diffuse", data.diffuse.len(), nt, "t_norm"),
        ("specular", data.specular.len(), na, "alphas"),
        ("mu", data.mu.len(), na, "alphas"),
        ("sigma", data.sigma.len(), na, "alphas"),
    ] {
        if len != want {
            return Err(bad(format!("`{name}` has {len} entries but `{of}` has {want}")));
        }
    }
    if let Some((j, row)) = data.specular.iter().enumerate().find(|(_, r)| r.len() != nt) {
        return Err(bad(format!(
            "`specular[{j}]` has {} entries but `t_norm` has {nt}",
            row.len()
        )));
    }
    let vectors = [
        ("t_norm", &data.t_norm),
        ("alphas", &data.alphas),
        ("diffuse", &data.diffuse),
        ("mu", &data.mu),
        ("sigma", &data.sigma),
    ];
    for (name, v) in vectors {
        if let Some(i) = v.iter().position(|x| !x.is_finite()) {
            return Err(bad(format!("`{name}[{i}]` is not finite")));
        }
    }
    for (j, row) in data.specular.iter().enumerate() {
        if let Some(i) = row.iter().position(|x| !x.is_finite()) {
            return Err(bad(format!("`specular[{j}][{i}]` is not finite")));
        }
    }
    for (name, v) in [("t_norm", &data.t_norm), ("alphas", &data.alphas)] {
        if let Some(i) = v.windows(2).position(|p| p[1] <= p[0]) {
            return Err(bad(format!("`{name}` is not strictly increasing at index {}", i + 1)));
        }
    }
    Ok(())
}

/// Cell edges around sorted sample positions: midpoints inside, half a step beyond the ends.
fn cell_edges(x: &[f64]) -> Vec<f64> {
    if x.len() == 1 {
        let half = (x[0].abs() * 0.05).max(0.01);
        return vec![x[0] - half, x[0] + half];
    }
    let n = x.len();
    let mut edges = Vec::with_capacity(n + 1);
    edges.push(x[0] - 0.5 * (x[1] - x[0]));
    edges.extend(x.windows(2).map(|p| 0.5 * (p[0] + p[1])));
    edges.push(x[n - 1] + 0.5 * (x[n - 1] - x[n - 2]));
    edges
}

/// `v` divided by its maximum, clamped to [0, 1]; all zeros when the maximum is not positive.
fn normalised(v: &[f64]) -> Vec<f64> {
    let peak = v.iter().copied().fold(0.0f64, f64::max);
    if peak > 0.0 {
        v.iter().map(|x| (x / peak).clamp(0.0, 1.0)).collect()
    } else {
        vec![0.0; v.len()]
    }
}

/// The linear grey scale of the heat map (0 = black, 1 = white).
fn grey(v: f64) -> RGBColor {
    let g = (v.clamp(0.0, 1.0) * 255.0).round() as u8;
    RGBColor(g, g, g)
}

type DrawResult<DB> = std::result::Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

/// Draws the figure: title, D(t) strip, heat map with μ/σ and markers, colour bar, caption.
fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, data: &TableData) -> DrawResult<DB> {
    root.fill(&WHITE)?;
    let body = root.titled(&data.title, ("sans-serif", 22))?;
    let (w, h) = body.dim_in_pixel();
    let (body, caption) = body.split_vertically(h.saturating_sub(CAPTION_H_PX));
    let (top, bottom) = body.split_vertically(STRIP_H_PX);
    let (strip, _) = top.split_horizontally(w.saturating_sub(BAR_W_PX));
    let (heat, bar) = bottom.split_horizontally(w.saturating_sub(BAR_W_PX));

    let t_edges = cell_edges(&data.t_norm);
    let t_range = t_edges[0]..t_edges[t_edges.len() - 1];
    draw_strip(&strip, data, &t_edges, t_range.clone())?;
    draw_heat(&heat, data, &t_edges, t_range)?;
    draw_bar(&bar)?;

    let text = ("sans-serif", 14).into_font().color(&BLACK);
    let lines = [
        "Each row is normalised to its peak: S_α(t) / max_t S_α(t) (ρ_s = 1); top strip: D(t) / max D(t) (ρ_d = 1, ρ_s = 0).",
        "Orange: lobe mean μ(α); light orange: μ ± σ. Cyan: t = 0 (t_d, light overhead); magenta: t = 1 (t_m, mirror angle).",
    ];
    for (k, line) in lines.iter().enumerate() {
        caption.draw(&Text::new(*line, (MARGIN_PX as i32, 6 + 20 * k as i32), text.clone()))?;
    }
    Ok(())
}

/// Vertical markers at t = 0 and t = 1 over `y0..y1`, labelled when `label_y` is given.
fn draw_markers<DB: DrawingBackend>(
    chart: &mut ChartContext<
        '_,
        DB,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    (y0, y1): (f64, f64),
    label_y: Option<f64>,
) -> DrawResult<DB> {
    for (t, colour, name) in [(0.0, T_D, "t_d (t = 0)"), (1.0, T_M, "t_m (t = 1)")] {
        chart.draw_series(std::iter::once(PathElement::new(
            vec![(t, y0), (t, y1)],
            colour.stroke_width(2),
        )))?;
        if let Some(y) = label_y {
            let style = ("sans-serif", 15).into_font().color(&colour);
            let (w, h) = chart.plotting_area().estimate_text_size(name, &style)?;
            let (w, h) = (w as i32 + 6, h as i32 + 6);
            let label = EmptyElement::at((t, y))
                + Rectangle::new([(2, 0), (2 + w, h)], BLACK.mix(0.65).filled())
                + Text::new(name, (4, 3), style);
            chart.draw_series(std::iter::once(label))?;
        }
    }
    Ok(())
}

/// The D(t) strip: the normalised diffuse trace as grey cells with its curve on top.
fn draw_strip<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    data: &TableData,
    t_edges: &[f64],
    t_range: std::ops::Range<f64>,
) -> DrawResult<DB> {
    let mut chart = ChartBuilder::on(area)
        .margin(MARGIN_PX)
        .margin_bottom(4)
        .y_label_area_size(Y_LABEL_PX)
        .build_cartesian_2d(t_range, 0.0..1.1)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_labels(3)
        .y_desc("D(t) / max")
        .label_style(("sans-serif", 12))
        .axis_desc_style(("sans-serif", 14))
        .draw()?;
    let d = normalised(&data.diffuse);
    chart.draw_series(
        d.iter()
            .enumerate()
            .map(|(i, &v)| Rectangle::new([(t_edges[i], 0.0), (t_edges[i + 1], 1.1)], grey(v).filled())),
    )?;
    chart.draw_series(LineSeries::new(
        data.t_norm.iter().zip(&d).map(|(&t, &v)| (t, v)),
        RGBColor(60, 140, 255).stroke_width(2),
    ))?;
    draw_markers(&mut chart, (0.0, 1.1), None)
}

/// The heat map of S_α(t) (rows normalised) with μ(α), μ ± σ and the t = 0 / t = 1 markers.
fn draw_heat<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    data: &TableData,
    t_edges: &[f64],
    t_range: std::ops::Range<f64>,
) -> DrawResult<DB> {
    let a_edges = cell_edges(&data.alphas);
    let (a0, a1) = (a_edges[0], a_edges[a_edges.len() - 1]);
    let mut chart = ChartBuilder::on(area)
        .margin(MARGIN_PX)
        .margin_top(4)
        .x_label_area_size(45)
        .y_label_area_size(Y_LABEL_PX)
        .build_cartesian_2d(t_range, a0..a1)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("t (0 = light overhead, 1 = mirror angle)")
        .y_desc("roughness α")
        .label_style(("sans-serif", 13))
        .axis_desc_style(("sans-serif", 15))
        .draw()?;
    for (j, row) in data.specular.iter().enumerate() {
        let (lo, hi) = (a_edges[j], a_edges[j + 1]);
        let cells = normalised(row)
            .into_iter()
            .enumerate()
            .map(move |(i, v)| Rectangle::new([(t_edges[i], lo), (t_edges[i + 1], hi)], grey(v).filled()));
        chart.draw_series(cells)?;
    }
    let curve = |k: f64| -> Vec<(f64, f64)> {
        data.mu
            .iter()
            .zip(&data.sigma)
            .zip(&data.alphas)
            .map(|((&m, &s), &a)| (m + k * s, a))
            .collect()
    };
    chart.draw_series(LineSeries::new(curve(-1.0), SIGMA.stroke_width(1)))?;
    chart.draw_series(LineSeries::new(curve(1.0), SIGMA.stroke_width(1)))?;
    chart.draw_series(LineSeries::new(curve(0.0), MU.stroke_width(2)))?;
    let label_alpha = a1 - (a1 - a0) * 0.01;
    draw_markers(&mut chart, (a0, a1), Some(label_alpha))
}

/// The colour bar of the grey scale (0 to 1 of each row's peak).
fn draw_bar<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
    let mut chart = ChartBuilder::on(area)
        .margin(MARGIN_PX)
        .margin_top(4)
        .margin_left(8)
        .x_label_area_size(45)
        .y_label_area_size(40)
        .build_cartesian_2d(0.0..1.0, 0.0..1.0)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_labels(6)
        .y_desc("fraction of row peak")
        .label_style(("sans-serif", 12))
        .axis_desc_style(("sans-serif", 13))
        .draw()?;
    let n = 100;
    chart.draw_series((0..n).map(|k| {
        let (lo, hi) = (k as f64 / n as f64, (k + 1) as f64 / n as f64);
        Rectangle::new([(0.0, lo), (1.0, hi)], grey(0.5 * (lo + hi)).filled())
    }))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A synthetic table: Gaussian specular lobes whose mean moves away from t = 1 and whose width
    /// grows with α, and a broad diffuse lobe at t = 0; μ and σ are the generating values.
    fn synthetic_table(title: &str) -> TableData {
        let t_norm: Vec<f64> = (0..300).map(|i| -1.5 + 4.0 * i as f64 / 299.0).collect();
        let alphas: Vec<f64> = (0..36).map(|j| 0.01 * j as f64).collect();
        let mu: Vec<f64> = alphas.iter().map(|a| 1.0 - 0.8 * a).collect();
        let sigma: Vec<f64> = alphas.iter().map(|a| 0.03 + 1.2 * a).collect();
        let specular = mu
            .iter()
            .zip(&sigma)
            .map(|(&m, &s)| {
                t_norm
                    .iter()
                    .map(|t| (-(t - m).powi(2) / (2.0 * s * s)).exp() / s)
                    .collect()
            })
            .collect();
        let diffuse = t_norm.iter().map(|t| 1.0 / (1.0 + t * t).powi(2)).collect();
        TableData {
            title: title.to_string(),
            t_norm,
            alphas,
            specular,
            diffuse,
            mu,
            sigma,
        }
    }

    #[test]
    fn writes_png_of_expected_size() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("table.png");
        write_table_png(&path, &synthetic_table("LLS reflectance table, θ_r = 30°")).unwrap();
        assert!(std::fs::metadata(&path).unwrap().len() > 0);
        let img = image::open(&path).unwrap();
        assert_eq!((img.width(), img.height()), TABLE_PNG_SIZE_PX);
        // Only the PNG itself is left in the folder (no temp file).
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn single_row_and_zero_rows_still_draw() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("one.png");
        let mut data = synthetic_table("one row");
        data.alphas.truncate(1);
        data.mu.truncate(1);
        data.sigma.truncate(1);
        data.specular.truncate(1);
        data.specular[0].iter_mut().for_each(|v| *v = 0.0);
        data.diffuse.iter_mut().for_each(|v| *v = 0.0);
        write_table_png(&path, &data).unwrap();
        assert!(image::open(&path).is_ok());
    }

    #[test]
    fn bad_input_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.png");
        let empty = TableData {
            t_norm: vec![],
            diffuse: vec![],
            ..synthetic_table("empty")
        };
        let mut short_row = synthetic_table("short row");
        short_row.specular[3].pop();
        let mut short_mu = synthetic_table("short mu");
        short_mu.mu.pop();
        let mut short_d = synthetic_table("short diffuse");
        short_d.diffuse.pop();
        let mut nan = synthetic_table("nan");
        nan.specular[2][7] = f64::NAN;
        let mut unsorted = synthetic_table("unsorted");
        unsorted.alphas.swap(1, 2);
        for data in [empty, short_row, short_mu, short_d, nan, unsorted] {
            let r = write_table_png(&path, &data);
            assert!(matches!(r, Err(LlsError::Setting { .. })), "{}: {r:?}", data.title);
        }
        assert!(!path.exists());
    }
}
