//! The figures: a run's paper-style figure (here), a surface-frame run's surface figure
//! ([`surface`]) and a sweep's heatmap ([`heatmap`]); the
//! overlay of every law's force is drawn with the rest of `compare`'s outputs
//! ([`compare`](super::compare)).

use plotters::prelude::*;

use super::Reference;

pub mod heatmap;
pub mod surface;

pub use heatmap::{Heatmap, MISSING_COLOUR, write_heatmap};

/// The coordinates of a time-series panel: `f64` over `f64`.
pub(super) type Panel =
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>;

/// One panel of a time series, as every f(t) and x(t) panel of the figures draws it: a
/// caption, `t [s]` over `x` and `y_desc` over `y` with their tick labels, `y_area` pixels for
/// the y labels.
pub(super) fn time_panel<'a, DB: DrawingBackend>(
    area: &'a DrawingArea<DB, plotters::coord::Shift>,
    caption: &str,
    y_area: u32,
    (x, y): (std::ops::Range<f64>, std::ops::Range<f64>),
    y_desc: &str,
) -> Result<
    ChartContext<
        'a,
        DB,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    String,
> {
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(y_area)
        .build_cartesian_2d(x, y)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("t [s]")
        .y_desc(y_desc)
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(err)?;
    Ok(chart)
}

/// The legend box of a panel: its series' labels on white at `opacity`, framed.
pub(super) fn legend<'a, DB: DrawingBackend + 'a>(
    chart: &mut ChartContext<'a, DB, Panel>,
    opacity: f64,
) -> Result<(), String> {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(opacity))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()
        .map_err(|e| e.to_string())
}

/// A drawing area of a figure.
pub(super) type Area<DB> = DrawingArea<DB, plotters::coord::Shift>;

/// The page of a two-panel figure: white, `title` in a 40 px band on top, and the body split
/// into a 700 px left panel and the right one.
pub(super) fn two_panels<DB: DrawingBackend>(
    root: &Area<DB>,
    title: &str,
) -> Result<(Area<DB>, Area<DB>), String> {
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(err)?;
    let (top, body) = root.split_vertically(40);
    top.titled(title, ("sans-serif", 22)).map_err(err)?;
    Ok(body.split_horizontally(700))
}

/// The run figure: left the task-frame positions over time, right the contact force and its
/// target (and the 1-D reference's, when there is one).
pub(super) fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    title: &str,
    x_axis: &str,
    rows: &[forcetrack_sim::runner::Row],
    reference: Option<&Reference>,
) -> Result<(), String> {
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    let (left, right) = two_panels(&root, title)?;
    let t_end = rows.last().map_or(1.0, |r| r.t.max(1e-3));
    let pts = |f: &dyn Fn(&forcetrack_sim::runner::Row) -> f64| -> Vec<(f64, f64)> {
        rows.iter().map(|r| (r.t, f(r))).collect()
    };
    type Series<'a> = (&'a str, Vec<(f64, f64)>, RGBColor);
    let series: [Series; 3] = [
        (
            "x_d (desired)",
            pts(&|r| r.desired[0]),
            RGBColor(120, 120, 120),
        ),
        (
            "x_c (compliant)",
            pts(&|r| r.compliant[0]),
            RGBColor(30, 100, 200),
        ),
        ("x (tool tip)", pts(&|r| r.actual[0]), RGBColor(200, 40, 40)),
    ];
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for (_, s, _) in &series {
        for &(_, v) in s {
            if v.is_finite() {
                lo = lo.min(v);
                hi = hi.max(v);
            }
        }
    }
    if !(lo.is_finite() && hi.is_finite()) || hi - lo < 1e-6 {
        lo -= 1e-3;
        hi += 1e-3;
    }
    let pad = 0.05 * (hi - lo);
    let mut chart = time_panel(
        &left,
        "position tracking along the wall normal",
        70,
        (0.0..t_end, (lo - pad)..(hi + pad)),
        x_axis,
    )?;
    for (name, s, c) in series {
        chart
            .draw_series(LineSeries::new(s, c.stroke_width(2)))
            .map_err(err)?
            .label(name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
    }
    legend(&mut chart, 0.8)?;

    let force = pts(&|r| r.force);
    let f_d = pts(&|r| r.desired_force);
    let f_max = force
        .iter()
        .chain(&f_d)
        .map(|p| p.1)
        .filter(|v| v.is_finite())
        .fold(1.0f64, f64::max);
    let f_min = force
        .iter()
        .map(|p| p.1)
        .filter(|v| v.is_finite())
        .fold(0.0f64, f64::min);
    let mut chart = time_panel(
        &right,
        "contact force",
        60,
        (0.0..t_end, (f_min - 0.05 * f_max)..(1.08 * f_max)),
        "f [N]",
    )?;
    let grey = RGBColor(120, 120, 120);
    chart
        .draw_series(LineSeries::new(f_d, grey.stroke_width(2)))
        .map_err(err)?
        .label("f_d (desired)")
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], grey.stroke_width(2)));
    if let Some(r) = reference {
        let s = (r.trace.samples.len() / 4000).max(1);
        let green = RGBColor(20, 150, 60);
        let data: Vec<(f64, f64)> = r
            .trace
            .samples
            .iter()
            .step_by(s)
            .filter(|p| p.t <= t_end)
            .map(|p| (p.t, p.force))
            .collect();
        chart
            .draw_series(DashedLineSeries::new(data, 6, 4, green.stroke_width(2)))
            .map_err(err)?
            .label("f, 1-D continuous reference")
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], green.stroke_width(2))
            });
    }
    let red = RGBColor(200, 40, 40);
    chart
        .draw_series(LineSeries::new(force, red.stroke_width(2)))
        .map_err(err)?
        .label("f (7-DoF simulation)")
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], red.stroke_width(2)));
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()
        .map_err(err)?;
    root.present().map_err(err)?;
    Ok(())
}
