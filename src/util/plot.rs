//! Drawing for the pictures phongrt makes besides renders (`report.png`, the labels of `phongrt
//! sheet`, the vectors of `explain --figure`): a [`Canvas`] over 8-bit RGB bytes with text in the
//! shipped DejaVu Sans, lines, circles and rectangles, and a [`LogLogChart`] (lines with labelled
//! points, crosses, a legend, logarithmic axes). The only user of plotters.

use plotters::coord::Shift;
use plotters::prelude::*;

/// An 8-bit sRGB colour.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Rgb(pub u8, pub u8, pub u8);

impl Rgb {
    pub const BLACK: Rgb = Rgb(0, 0, 0);
    pub const WHITE: Rgb = Rgb(255, 255, 255);

    fn colour(self) -> RGBColor {
        RGBColor(self.0, self.1, self.2)
    }
}

/// The font every text is drawn with (DejaVu Sans, shipped in assets/fonts with its licence), so that
/// pictures do not depend on the fonts of the machine.
static FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
const FAMILY: &str = "sans-serif";

fn register_font() -> Result<(), String> {
    static ONCE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = *ONCE.get_or_init(|| {
        plotters::style::register_font(FAMILY, plotters::style::FontStyle::Normal, FONT).is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err("cannot load the plot font".to_string())
    }
}

fn err(e: impl std::fmt::Display) -> String {
    e.to_string()
}

fn font(size: f64, colour: Rgb) -> TextStyle<'static> {
    (FAMILY, size).into_font().color(&colour.colour())
}

/// Drawing on 8-bit RGB bytes, row-major from the top-left corner; coordinates are pixels.
pub struct Canvas<'a> {
    area: DrawingArea<BitMapBackend<'a>, Shift>,
}

/// How a circle is drawn.
#[derive(Clone, Copy, Debug)]
pub enum Fill {
    /// An outline this many pixels wide.
    Stroke(u32),
    Solid,
}

/// Draws with `draw` on `rgb` (`size.0` × `size.1` pixels, 3 bytes each), in place.
pub fn draw_on(
    rgb: &mut [u8],
    size: (u32, u32),
    draw: impl FnOnce(&Canvas) -> Result<(), String>,
) -> Result<(), String> {
    register_font()?;
    let canvas = Canvas {
        area: BitMapBackend::with_buffer(rgb, size).into_drawing_area(),
    };
    draw(&canvas)?;
    canvas.area.present().map_err(err)
}

impl Canvas<'_> {
    /// Text with its top-left corner at `at`.
    pub fn text(&self, text: &str, at: (i32, i32), size: f64, colour: Rgb) -> Result<(), String> {
        self.area
            .draw(&Text::new(text.to_string(), at, font(size, colour)))
            .map_err(err)
    }

    /// A polyline `width` pixels wide.
    pub fn line(&self, points: &[(i32, i32)], colour: Rgb, width: u32) -> Result<(), String> {
        self.area
            .draw(&PathElement::new(
                points.to_vec(),
                colour.colour().stroke_width(width),
            ))
            .map_err(err)
    }

    pub fn circle(
        &self,
        centre: (i32, i32),
        radius: u32,
        colour: Rgb,
        fill: Fill,
    ) -> Result<(), String> {
        let c = colour.colour();
        let style = match fill {
            Fill::Stroke(w) => c.stroke_width(w),
            Fill::Solid => c.filled(),
        };
        self.area
            .draw(&Circle::new(centre, radius, style))
            .map_err(err)
    }

    /// A filled rectangle between corners `a` and `b`, blended over what is below with `opacity`.
    pub fn rectangle(
        &self,
        a: (i32, i32),
        b: (i32, i32),
        colour: Rgb,
        opacity: f64,
    ) -> Result<(), String> {
        self.area
            .draw(&Rectangle::new(
                [a, b],
                colour.colour().mix(opacity).filled(),
            ))
            .map_err(err)
    }
}

/// `[lo, hi]` of the positive `values`, widened to at least a decade (so a log axis gets labels) and
/// then by a factor 1.5 on both sides; `None` when there is no positive finite value.
pub fn log_range(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
    for v in values {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !(lo.is_finite() && lo > 0.0) {
        return None;
    }
    if hi / lo < 10.0 {
        let mid = (lo * hi).sqrt();
        lo = mid / 10f64.sqrt();
        hi = mid * 10f64.sqrt();
    }
    Some((lo / 1.5, hi * 1.5))
}

/// A polyline through points, each drawn as a dot with a label; one legend entry.
pub struct Line {
    pub legend: String,
    pub colour: Rgb,
    /// (x, y, the point's label).
    pub points: Vec<(f64, f64, String)>,
}

/// Points drawn as crosses, each with the same label; one legend entry (none when there are no points,
/// which are then not drawn).
pub struct Crosses {
    pub legend: String,
    pub label: String,
    pub colour: Rgb,
    pub points: Vec<(f64, f64)>,
}

/// A chart with logarithmic x and y axes, a caption and a legend in the lower left corner.
pub struct LogLogChart<'a> {
    pub size: (u32, u32),
    pub caption: String,
    pub x_desc: &'a str,
    pub y_desc: &'a str,
    pub x_range: (f64, f64),
    pub y_range: (f64, f64),
    /// The text of a tick label.
    pub tick: &'a dyn Fn(f64) -> String,
    /// Drawn in order, each with a legend entry even when it has no points.
    pub lines: Vec<Line>,
    pub crosses: Crosses,
    /// Written across the middle (for a chart with nothing to show).
    pub note: Option<&'a str>,
}

/// Draws the chart on a white background; returns its 8-bit RGB bytes.
pub fn log_log_chart(chart: &LogLogChart) -> Result<Vec<u8>, String> {
    let (w, h) = chart.size;
    let mut buf = vec![255u8; w as usize * h as usize * 3];
    draw_on(&mut buf, chart.size, |canvas| {
        let root = &canvas.area;
        root.fill(&WHITE).map_err(err)?;
        let (xr, yr) = (chart.x_range, chart.y_range);
        let mut plot = ChartBuilder::on(root)
            .caption(&chart.caption, (FAMILY, 20))
            .margin(16)
            .x_label_area_size(48)
            .y_label_area_size(72)
            .build_cartesian_2d((xr.0..xr.1).log_scale(), (yr.0..yr.1).log_scale())
            .map_err(err)?;
        plot.configure_mesh()
            .x_desc(chart.x_desc)
            .y_desc(chart.y_desc)
            .x_label_formatter(&|v| (chart.tick)(*v))
            .y_label_formatter(&|v| (chart.tick)(*v))
            .label_style((FAMILY, 14))
            .axis_desc_style((FAMILY, 16))
            .light_line_style(RGBColor(235, 235, 235))
            .bold_line_style(RGBColor(210, 210, 210))
            .draw()
            .map_err(err)?;
        for line in &chart.lines {
            let c = line.colour.colour();
            plot.draw_series(LineSeries::new(
                line.points.iter().map(|&(x, y, _)| (x, y)),
                c.stroke_width(2),
            ))
            .map_err(err)?
            .label(&line.legend)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
            plot.draw_series(line.points.iter().map(|(x, y, label)| {
                EmptyElement::at((*x, *y))
                    + Circle::new((0, 0), 4, c.filled())
                    + Text::new(label.clone(), (6, -16), font(13.0, line.colour))
            }))
            .map_err(err)?;
        }
        let crosses = &chart.crosses;
        if !crosses.points.is_empty() {
            let c = crosses.colour.colour();
            plot.draw_series(crosses.points.iter().map(|&p| {
                EmptyElement::at(p)
                    + Cross::new((0, 0), 6, c.stroke_width(2))
                    + Text::new(crosses.label.clone(), (8, 4), font(13.0, crosses.colour))
            }))
            .map_err(err)?
            .label(&crosses.legend)
            .legend(move |(x, y)| Cross::new((x + 10, y), 5, c.stroke_width(2)));
        }
        plot.configure_series_labels()
            .position(SeriesLabelPosition::LowerLeft)
            .label_font((FAMILY, 14))
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(160, 160, 160))
            .draw()
            .map_err(err)?;
        if let Some(note) = chart.note {
            canvas.text(note, (w as i32 / 2 - 150, h as i32 / 2), 18.0, Rgb::BLACK)?;
        }
        Ok(())
    })?;
    Ok(buf)
}
