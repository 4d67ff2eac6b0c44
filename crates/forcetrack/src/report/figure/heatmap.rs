//! A sweep's heatmap: one metric over two grid keys.

use std::path::Path;

use plotters::prelude::*;

use crate::format::format_number;
use crate::report::{ReportError, io};

/// A heatmap of one metric over two keys (a sweep's two grid axes).
#[derive(Debug, Clone)]
pub struct Heatmap {
    /// The figure's title.
    pub title: String,
    /// The metric's name (the colour bar's caption).
    pub metric: String,
    /// The horizontal key.
    pub x_key: String,
    /// Its values' labels, left to right.
    pub x_labels: Vec<String>,
    /// The vertical key.
    pub y_key: String,
    /// Its values' labels, bottom to top.
    pub y_labels: Vec<String>,
    /// Cell `(i, j)` (x value `i`, y value `j`) at `i·y_labels.len() + j`: the value (`None`:
    /// drawn in [`MISSING_COLOUR`]) and the text written in the cell.
    pub cells: Vec<(Option<f64>, String)>,
}

/// The colour of a heatmap cell without a value (an unstable or failed point).
pub const MISSING_COLOUR: RGBColor = RGBColor(190, 190, 190);

/// Viridis, sampled at eight points and interpolated linearly; `t` in [0, 1].
fn viridis(t: f64) -> RGBColor {
    const STOPS: [(u8, u8, u8); 8] = [
        (68, 1, 84),
        (70, 50, 127),
        (54, 92, 141),
        (39, 127, 142),
        (31, 161, 135),
        (74, 194, 109),
        (159, 218, 58),
        (253, 231, 37),
    ];
    let x = t.clamp(0.0, 1.0) * (STOPS.len() - 1) as f64;
    let i = (x.floor() as usize).min(STOPS.len() - 2);
    let f = x - i as f64;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    let mix = |p: u8, q: u8| (f64::from(p) + f * (f64::from(q) - f64::from(p))).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// Writes `<stem>.png` and `<stem>.svg` of `map` into `dir`. The colour scale is
/// logarithmic when every value is positive and they span more than two decades.
pub fn write_heatmap(dir: &Path, stem: &str, map: &Heatmap) -> Result<(), ReportError> {
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let (nx, ny) = (map.x_labels.len().max(1), map.y_labels.len().max(1));
    let size = (
        (260 + 110 * nx as u32).clamp(700, 2400),
        (200 + 60 * ny as u32).clamp(420, 1800),
    );
    png_and_svg!(dir, stem, size, draw_heatmap(map));
    Ok(())
}

/// The colour scale of a heatmap: linear from the smallest to the largest finite value, or
/// logarithmic when every value is positive and they span more than two decades.
#[derive(Debug, Clone, Copy)]
struct ColourScale {
    lo: f64,
    hi: f64,
    log: bool,
}

impl ColourScale {
    fn of(map: &Heatmap) -> Self {
        let finite: Vec<f64> = map
            .cells
            .iter()
            .filter_map(|(v, _)| *v)
            .filter(|v| v.is_finite())
            .collect();
        let lo = finite.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = finite.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let log = lo > 0.0 && hi / lo > 100.0;
        Self { lo, hi, log }
    }

    /// Where `v` sits on the scale, in [0, 1] (0.5 when every value is the same).
    fn position(&self, v: f64) -> f64 {
        let (v, lo, hi) = if self.log {
            (v.log10(), self.lo.log10(), self.hi.log10())
        } else {
            (v, self.lo, self.hi)
        };
        if hi > lo { (v - lo) / (hi - lo) } else { 0.5 }
    }

    /// The value at position `t` (NaN without any finite value).
    fn value_at(&self, t: f64) -> f64 {
        let (lo, hi) = (self.lo, self.hi);
        if !lo.is_finite() {
            f64::NAN
        } else if self.log {
            10f64.powf(lo.log10() + t * (hi.log10() - lo.log10()))
        } else {
            lo + t * (hi - lo)
        }
    }
}

fn draw_heatmap<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    map: &Heatmap,
) -> Result<(), String> {
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(err)?;
    let (top, body) = root.split_vertically(40);
    top.titled(&map.title, ("sans-serif", 20)).map_err(err)?;
    let width = i32::try_from(body.dim_in_pixel().0).unwrap_or(i32::MAX);
    let (left, right) = body.split_horizontally((width - 170).max(100));
    let scale = ColourScale::of(map);
    draw_cells(&left, map, scale)?;
    draw_colour_bar(&right, map, scale)?;
    root.present().map_err(err)?;
    Ok(())
}

/// The grid of cells, coloured by value and labelled with their text, and the axes.
fn draw_cells<DB: DrawingBackend>(
    left: &DrawingArea<DB, plotters::coord::Shift>,
    map: &Heatmap,
    scale: ColourScale,
) -> Result<(), String> {
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    let (nx, ny) = (map.x_labels.len(), map.y_labels.len());
    let mut chart = ChartBuilder::on(left)
        .margin(12)
        .x_label_area_size(50)
        .y_label_area_size(90)
        // A segmented range covers its end too: 0..n−1 gives the n cells.
        .build_cartesian_2d(
            (0..nx.max(1) as i32 - 1).into_segmented(),
            (0..ny.max(1) as i32 - 1).into_segmented(),
        )
        .map_err(err)?;
    let label = |labels: &[String], v: &SegmentValue<i32>| match v {
        SegmentValue::CenterOf(i) => usize::try_from(*i)
            .ok()
            .and_then(|i| labels.get(i))
            .cloned()
            .unwrap_or_default(),
        _ => String::new(),
    };
    chart
        .configure_mesh()
        .disable_mesh()
        .x_labels(nx)
        .y_labels(ny)
        .x_label_formatter(&|v| label(&map.x_labels, v))
        .y_label_formatter(&|v| label(&map.y_labels, v))
        .x_desc(map.x_key.as_str())
        .y_desc(map.y_key.as_str())
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(err)?;
    for i in 0..nx {
        for j in 0..ny {
            let Some((value, text)) = map.cells.get(i * ny + j) else {
                continue;
            };
            let colour = match value {
                Some(v) if v.is_finite() => viridis(scale.position(*v)),
                _ => MISSING_COLOUR,
            };
            let (x, y) = (i as i32, j as i32);
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [
                        (SegmentValue::Exact(x), SegmentValue::Exact(y)),
                        (SegmentValue::Exact(x + 1), SegmentValue::Exact(y + 1)),
                    ],
                    colour.filled(),
                )))
                .map_err(err)?;
            let light = 0.299 * f64::from(colour.0)
                + 0.587 * f64::from(colour.1)
                + 0.114 * f64::from(colour.2)
                > 140.0;
            let style = TextStyle::from(("sans-serif", 14).into_font())
                .color(if light { &BLACK } else { &WHITE })
                .pos(plotters::style::text_anchor::Pos::new(
                    plotters::style::text_anchor::HPos::Center,
                    plotters::style::text_anchor::VPos::Center,
                ));
            chart
                .draw_series(std::iter::once(Text::new(
                    text.clone(),
                    (SegmentValue::CenterOf(x), SegmentValue::CenterOf(y)),
                    style,
                )))
                .map_err(err)?;
        }
    }
    Ok(())
}

/// The colour bar, with the missing colour's meaning below it.
fn draw_colour_bar<DB: DrawingBackend>(
    right: &DrawingArea<DB, plotters::coord::Shift>,
    map: &Heatmap,
    scale: ColourScale,
) -> Result<(), String> {
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    let log = scale.log;
    let h = i32::try_from(right.dim_in_pixel().1).unwrap_or(i32::MAX);
    let (bar, _) = right.split_vertically((h - 60).max(60));
    let mut cb = ChartBuilder::on(&bar)
        .margin(12)
        .caption(
            if log {
                format!("{} (log)", map.metric)
            } else {
                map.metric.clone()
            },
            ("sans-serif", 13),
        )
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..1.0, 0.0..1.0)
        .map_err(err)?;
    cb.configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_labels(5)
        .y_label_formatter(&|t| {
            let v = scale.value_at(*t);
            if v.is_finite() {
                format_number(v)
            } else {
                String::new()
            }
        })
        .label_style(("sans-serif", 12))
        .draw()
        .map_err(err)?;
    let steps = 64;
    cb.draw_series((0..steps).map(|k| {
        let (a, b) = (k as f64 / steps as f64, (k + 1) as f64 / steps as f64);
        Rectangle::new([(0.0, a), (1.0, b)], viridis(0.5 * (a + b)).filled())
    }))
    .map_err(err)?;
    right
        .draw(&Rectangle::new(
            [(12, h - 50), (32, h - 30)],
            MISSING_COLOUR.filled(),
        ))
        .map_err(err)?;
    right
        .draw(&Text::new(
            "no value",
            (40, h - 46),
            ("sans-serif", 13).into_font(),
        ))
        .map_err(err)?;
    Ok(())
}
