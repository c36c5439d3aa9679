//! The figures, drawn with plotters to SVG text or PNG bytes.

use std::sync::Once;

use plotters::coord::Shift;
use plotters::prelude::*;

/// One line of a panel: the mean curve and its loess smooth.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Legend.
    pub label: String,
    /// Mean over runs at each position.
    pub points: Vec<f64>,
    /// Its smooth.
    pub smooth: Vec<f64>,
}

/// One chart: several series over the positions of one phase.
#[derive(Debug, Clone, PartialEq)]
pub struct Panel {
    /// Title.
    pub title: String,
    /// Lines.
    pub series: Vec<Series>,
}

/// A figure.
#[derive(Debug, Clone, PartialEq)]
pub enum Figure {
    /// Panels side by side (one per phase).
    Curves {
        /// Title.
        title: String,
        /// Panels.
        panels: Vec<Panel>,
    },
    /// A boxplot per group.
    Boxes {
        /// Title.
        title: String,
        /// (group, values).
        groups: Vec<(String, Vec<f64>)>,
    },
}

/// Drawing failed.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// plotters refused.
    #[error("drawing: {0}")]
    Draw(String),
    /// PNG encoding failed.
    #[error("PNG encoding: {0}")]
    Png(#[from] png::EncodingError),
}

fn draw_err<E: std::fmt::Debug>(e: E) -> PlotError {
    PlotError::Draw(format!("{e:?}"))
}

const WIDTH: u32 = 1200;
const HEIGHT: u32 = 420;

fn fonts() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The one font the figures use, embedded: no system font lookup.
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            include_bytes!("../assets/DejaVuSans.ttf"),
        );
    });
}

fn size(fig: &Figure) -> (u32, u32) {
    match fig {
        Figure::Curves { panels, .. } => (WIDTH.max(400 * panels.len() as u32), HEIGHT),
        Figure::Boxes { groups, .. } => ((160 + 150 * groups.len() as u32).max(600), 480),
    }
}

/// The figure as an SVG document.
pub fn svg(fig: &Figure) -> Result<String, PlotError> {
    fonts();
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, size(fig)).into_drawing_area();
        draw(&root, fig)?;
        root.present().map_err(draw_err)?;
    }
    Ok(out)
}

/// The figure as PNG bytes.
pub fn png(fig: &Figure) -> Result<Vec<u8>, PlotError> {
    fonts();
    let (w, h) = size(fig);
    let mut rgb = vec![0u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
        draw(&root, fig)?;
        root.present().map_err(draw_err)?;
    }
    let mut bytes = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut bytes, w, h);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut writer = enc.write_header()?;
        writer.write_image_data(&rgb)?;
    }
    Ok(bytes)
}

fn colour(i: usize) -> RGBColor {
    const P: [RGBColor; 8] = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(23, 190, 207),
    ];
    P[i % P.len()]
}

fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, fig: &Figure) -> Result<(), PlotError> {
    root.fill(&WHITE).map_err(draw_err)?;
    match fig {
        Figure::Curves { title, panels } => {
            let area = root.titled(title, ("sans-serif", 22)).map_err(draw_err)?;
            let cells = area.split_evenly((1, panels.len().max(1)));
            for (panel, cell) in panels.iter().zip(cells.iter()) {
                draw_panel(cell, panel)?;
            }
        }
        Figure::Boxes { title, groups } => draw_boxes(root, title, groups)?,
    }
    Ok(())
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    panel: &Panel,
) -> Result<(), PlotError> {
    let len = panel
        .series
        .iter()
        .map(|s| s.points.len())
        .max()
        .unwrap_or(1)
        .max(2);
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, ("sans-serif", 16))
        .margin(10)
        .x_label_area_size(32)
        .y_label_area_size(44)
        .build_cartesian_2d(1f64..len as f64, 0f64..100f64)
        .map_err(draw_err)?;
    chart
        .configure_mesh()
        .x_desc("iteration in the step")
        .y_desc("max(Q3) of % success")
        .label_style(("sans-serif", 12))
        .draw()
        .map_err(draw_err)?;
    for (i, s) in panel.series.iter().enumerate() {
        let c = colour(i);
        chart
            .draw_series(
                s.points
                    .iter()
                    .enumerate()
                    .map(|(k, y)| Circle::new((k as f64 + 1.0, *y), 2, c.filled())),
            )
            .map_err(draw_err)?;
        chart
            .draw_series(LineSeries::new(
                s.smooth
                    .iter()
                    .enumerate()
                    .map(|(k, y)| (k as f64 + 1.0, *y)),
                c.stroke_width(2),
            ))
            .map_err(draw_err)?
            .label(&s.label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], c.stroke_width(2)));
    }
    if !panel.series.is_empty() {
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .label_font(("sans-serif", 12))
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(draw_err)?;
    }
    Ok(())
}

fn draw_boxes<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    title: &str,
    groups: &[(String, Vec<f64>)],
) -> Result<(), PlotError> {
    let n = groups.len().max(1);
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(48)
        .build_cartesian_2d(0f64..n as f64, 0f64..100f64)
        .map_err(draw_err)?;
    let names: Vec<String> = groups.iter().map(|g| g.0.clone()).collect();
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(n * 2 + 1)
        .x_label_formatter(&|x| {
            let i = (*x - 0.5).round();
            if (x - 0.5 - i).abs() < 1e-6 && i >= 0.0 {
                names.get(i as usize).cloned().unwrap_or_default()
            } else {
                String::new()
            }
        })
        .x_label_style(("sans-serif", 11))
        .y_desc("% success at the recommended parameters")
        .label_style(("sans-serif", 12))
        .draw()
        .map_err(draw_err)?;
    for (i, (_, v)) in groups.iter().enumerate() {
        let q = |p| crate::analysis::quantile(v, p).unwrap_or(f64::NAN);
        let (lo, q1, med, q3, hi) = (q(0.0), q(0.25), q(0.5), q(0.75), q(1.0));
        if !med.is_finite() {
            continue;
        }
        let (x0, x1, xm) = (i as f64 + 0.2, i as f64 + 0.8, i as f64 + 0.5);
        let c = colour(i);
        chart
            .draw_series([
                Rectangle::new([(x0, q1), (x1, q3)], c.mix(0.35).filled()),
                Rectangle::new([(x0, q1), (x1, q3)], c.stroke_width(1)),
            ])
            .map_err(draw_err)?;
        chart
            .draw_series([
                PathElement::new(vec![(x0, med), (x1, med)], BLACK.stroke_width(2)),
                PathElement::new(vec![(xm, q3), (xm, hi)], c.stroke_width(1)),
                PathElement::new(vec![(xm, q1), (xm, lo)], c.stroke_width(1)),
            ])
            .map_err(draw_err)?;
        chart
            .draw_series(v.iter().map(|y| Circle::new((xm, *y), 2, BLACK.filled())))
            .map_err(draw_err)?;
    }
    Ok(())
}
