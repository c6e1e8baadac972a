//! Plots (PNG and SVG side by side), kept at the edge: physics modules never call this.
//!
//! The font (DejaVu Sans, see `DejaVuSans-LICENSE.txt`) is compiled in, so plots render the
//! same on every machine without system fonts.

use plotters::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::Once;

static FONT: &[u8] = include_bytes!("DejaVuSans.ttf");
static REGISTER: Once = Once::new();

fn ensure_font() {
    REGISTER.call_once(|| {
        // A bundled, valid TTF: failure here would be a build defect, and plots then fall back
        // to an error from the first text draw, which is reported to the caller.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// One line on a chart.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend label.
    pub label: String,
    /// Points (x, y).
    pub points: Vec<(f64, f64)>,
    /// Draw as markers only (data), not a line (model).
    pub markers: bool,
    /// Palette index (None: the series' position).
    pub color: Option<usize>,
}

/// A line chart.
#[derive(Debug, Clone)]
pub struct LineChart {
    /// Title.
    pub title: String,
    /// X axis label with unit.
    pub x_label: String,
    /// Y axis label with unit.
    pub y_label: String,
    /// Series.
    pub series: Vec<Series>,
    /// Logarithmic x axis.
    pub log_x: bool,
}

/// Errors writing plots.
#[derive(Debug, thiserror::Error)]
#[error("{file}: plot failed: {message}")]
pub struct PlotError {
    /// file
    pub file: PathBuf,
    /// message
    pub message: String,
}

const COLORS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

type PngArea<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;
type SvgArea<'a> = DrawingArea<SVGBackend<'a>, plotters::coord::Shift>;

/// Render one picture to `<base>.png` and `<base>.svg` through temporary names, then rename
/// (no half-written plots). The two closures draw the same picture on the two backends.
fn write_png_svg(
    base: &Path,
    size: (u32, u32),
    png_draw: impl FnOnce(PngArea) -> Result<(), String>,
    svg_draw: impl FnOnce(SvgArea) -> Result<(), String>,
) -> Result<Vec<PathBuf>, PlotError> {
    ensure_font();
    if let Some(d) = base.parent() {
        std::fs::create_dir_all(d).map_err(|e| PlotError {
            file: base.into(),
            message: e.to_string(),
        })?;
    }
    let png = base.with_extension("png");
    let svg = base.with_extension("svg");
    let tmp_png = base.with_extension("tmp.png");
    let tmp_svg = base.with_extension("tmp.svg");
    png_draw(BitMapBackend::new(&tmp_png, size).into_drawing_area()).map_err(|e| PlotError {
        file: png.clone(),
        message: e,
    })?;
    svg_draw(SVGBackend::new(&tmp_svg, size).into_drawing_area()).map_err(|e| PlotError {
        file: svg.clone(),
        message: e,
    })?;
    for (t, f) in [(&tmp_png, &png), (&tmp_svg, &svg)] {
        std::fs::rename(t, f).map_err(|e| PlotError {
            file: f.clone(),
            message: e.to_string(),
        })?;
    }
    Ok(vec![png, svg])
}

impl LineChart {
    /// Write `<base>.png` and `<base>.svg`. Returns the two paths.
    pub fn write(&self, base: &Path) -> Result<Vec<PathBuf>, PlotError> {
        write_png_svg(base, (1000, 640), |r| self.draw(r), |r| self.draw(r))
    }

    fn bounds(&self) -> (f64, f64, f64, f64) {
        let mut x0 = f64::INFINITY;
        let mut x1 = f64::NEG_INFINITY;
        let mut y0 = f64::INFINITY;
        let mut y1 = f64::NEG_INFINITY;
        for s in &self.series {
            for &(x, y) in &s.points {
                if !(x.is_finite() && y.is_finite()) || (self.log_x && x <= 0.0) {
                    continue;
                }
                x0 = x0.min(x);
                x1 = x1.max(x);
                y0 = y0.min(y);
                y1 = y1.max(y);
            }
        }
        if !x0.is_finite() {
            return (0.0, 1.0, 0.0, 1.0);
        }
        if x1 <= x0 {
            x1 = x0 + 1.0;
        }
        if y1 <= y0 {
            y1 = y0 + 1.0;
            y0 -= 1.0;
        }
        let pad = 0.05 * (y1 - y0);
        (x0, x1, y0 - pad, y1 + pad)
    }

    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, plotters::coord::Shift>) -> Result<(), String>
    where
        DB::ErrorType: 'static,
    {
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let (x0, x1, y0, y1) = self.bounds();
        let mut builder = ChartBuilder::on(&root);
        builder
            .caption(&self.title, ("sans-serif", 24))
            .margin(14)
            .x_label_area_size(50)
            .y_label_area_size(80);
        if self.log_x {
            let mut chart = builder
                .build_cartesian_2d((x0..x1).log_scale(), y0..y1)
                .map_err(|e| e.to_string())?;
            chart
                .configure_mesh()
                .x_desc(&self.x_label)
                .y_desc(&self.y_label)
                .label_style(("sans-serif", 15))
                .draw()
                .map_err(|e| e.to_string())?;
            for (i, s) in self.series.iter().enumerate() {
                let c = COLORS[s.color.unwrap_or(i) % COLORS.len()];
                let pts: Vec<(f64, f64)> = s.points.iter().copied().filter(|p| p.0 > 0.0).collect();
                draw_series(&mut chart, s, pts, c)?;
            }
            finish(&mut chart)?;
        } else {
            let mut chart = builder
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(|e| e.to_string())?;
            chart
                .configure_mesh()
                .x_desc(&self.x_label)
                .y_desc(&self.y_label)
                .label_style(("sans-serif", 15))
                .draw()
                .map_err(|e| e.to_string())?;
            for (i, s) in self.series.iter().enumerate() {
                let c = COLORS[s.color.unwrap_or(i) % COLORS.len()];
                draw_series(&mut chart, s, s.points.clone(), c)?;
            }
            finish(&mut chart)?;
        }
        root.present().map_err(|e| e.to_string())?;
        Ok(())
    }
}

fn draw_series<'a, DB, X, Y>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<X, Y>>,
    s: &Series,
    pts: Vec<(f64, f64)>,
    c: RGBColor,
) -> Result<(), String>
where
    DB: DrawingBackend + 'a,
    DB::ErrorType: 'static,
    X: plotters::coord::ranged1d::Ranged<ValueType = f64>,
    Y: plotters::coord::ranged1d::Ranged<ValueType = f64>,
{
    let label = s.label.clone();
    if s.markers {
        chart
            .draw_series(pts.into_iter().map(move |p| Circle::new(p, 3, c.filled())))
            .map_err(|e| e.to_string())?
            .label(label)
            .legend(move |(x, y)| Circle::new((x + 10, y), 4, c.filled()));
    } else {
        chart
            .draw_series(LineSeries::new(pts, c.stroke_width(2)))
            .map_err(|e| e.to_string())?
            .label(label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
    }
    Ok(())
}

fn finish<'a, DB, X, Y>(chart: &mut ChartContext<'a, DB, Cartesian2d<X, Y>>) -> Result<(), String>
where
    DB: DrawingBackend + 'a,
    DB::ErrorType: 'static,
    X: plotters::coord::ranged1d::Ranged<ValueType = f64>,
    Y: plotters::coord::ranged1d::Ranged<ValueType = f64>,
{
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 15))
        .draw()
        .map_err(|e| e.to_string())
}

/// A tornado chart: one horizontal bar per parameter from its low-value change to its
/// high-value change of an output (largest first). Writes `<base>.png` and `<base>.svg`.
pub fn tornado(base: &Path, title: &str, bars: &[(String, f64, f64)]) -> Result<Vec<PathBuf>, PlotError> {
    let height = (120 + 50 * bars.len()) as u32;
    write_png_svg(
        base,
        (1000, height),
        |r| draw_tornado(r, title, bars),
        |r| draw_tornado(r, title, bars),
    )
}

fn draw_tornado<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    title: &str,
    bars: &[(String, f64, f64)],
) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let m = bars
        .iter()
        .flat_map(|b| [b.1.abs(), b.2.abs()])
        .filter(|x| x.is_finite())
        .fold(0.0, f64::max)
        .max(1e-300)
        * 1.1;
    let n = bars.len().max(1) as f64;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(14)
        .x_label_area_size(40)
        .y_label_area_size(260)
        .build_cartesian_2d(-m..m, 0.0..n)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .disable_y_mesh()
        .y_labels(0)
        .x_desc("change of the output from nominal (blue: parameter low, orange: parameter high)")
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(|e| e.to_string())?;
    for (i, (label, _, _)) in bars.iter().enumerate() {
        let y = n - i as f64 - 0.5;
        let (_, py) = chart.backend_coord(&(-m, y));
        root.draw_text(label, &("sans-serif", 14).into_text_style(&root), (12, py - 8))
            .map_err(|e| e.to_string())?;
    }
    for (i, (_, lo, hi)) in bars.iter().enumerate() {
        let y = n - i as f64;
        for (v, c) in [(*lo, COLORS[0]), (*hi, COLORS[1])] {
            if v.is_finite() {
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(0.0, y - 0.8), (v, y - 0.2)],
                        c.filled(),
                    )))
                    .map_err(|e| e.to_string())?;
            }
        }
    }
    root.present().map_err(|e| e.to_string())?;
    Ok(())
}
