//! The surface-frame figure of a run (`surface.png`/`surface.svg`, written beside the run
//! figure for a surface-frame run): what the fixed-axis figure cannot show on a curved part.
//!
//! Three time panels from the log's surface columns
//! ([`forcetrack_sim::runner::SurfaceColumns`]): the true normal force `N = F·n` against `f_d`
//! (and the force sensed along the estimated normal), the tangential (friction) force, and
//! the angles of the normal pressed along and of the tool axis from the true normal.

use forcetrack_sim::runner::Row;
use plotters::prelude::*;

use super::{Area, legend, time_panel};

/// The series of one panel: its label, its points, its colour.
type Series<'a> = (&'a str, Vec<(f64, f64)>, RGBColor);

const GREY: RGBColor = RGBColor(120, 120, 120);
const RED: RGBColor = RGBColor(200, 40, 40);
const BLUE: RGBColor = RGBColor(30, 100, 200);

/// The finite range of `series`' values, padded by 5 % (at least `floor` wide), `None`
/// where nothing is finite.
fn range(series: &[Series], floor: f64) -> Option<std::ops::Range<f64>> {
    let (lo, hi) = series
        .iter()
        .flat_map(|(_, s, _)| s.iter().map(|p| p.1))
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    if !(lo.is_finite() && hi.is_finite()) {
        return None;
    }
    let (lo, hi) = if hi - lo < floor && lo >= 0.0 {
        // A magnitude (friction on a frictionless wall): from zero up.
        (lo, lo + floor)
    } else if hi - lo < floor {
        let mid = 0.5 * (hi + lo);
        (mid - 0.5 * floor, mid + 0.5 * floor)
    } else {
        (lo, hi)
    };
    let pad = 0.05 * (hi - lo);
    Some((lo - pad)..(hi + pad))
}

/// One panel of `series` over `[0, t_end]`, its y range from the data (`0..1` where none is
/// finite), each series' non-finite points left out.
fn panel<DB: DrawingBackend>(
    area: &Area<DB>,
    caption: &str,
    y_desc: &str,
    t_end: f64,
    series: Vec<Series>,
    floor: f64,
) -> Result<(), String> {
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    let y = range(&series, floor).unwrap_or(0.0..1.0);
    let mut chart = time_panel(area, caption, 70, (0.0..t_end, y), y_desc)?;
    for (name, s, c) in series {
        let s: Vec<(f64, f64)> = s.into_iter().filter(|p| p.1.is_finite()).collect();
        chart
            .draw_series(LineSeries::new(s, c.stroke_width(2)))
            .map_err(err)?
            .label(name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
    }
    legend(&mut chart, 0.8)
}

/// The surface-frame figure (see the [module docs](self)): three panels side by side under
/// `title`. The normal force panel is clipped at `3·f_d` (the first impact would flatten the
/// tracking).
pub(in crate::report) fn draw_surface<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    title: &str,
    rows: &[Row],
) -> Result<(), String> {
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(err)?;
    let (top, body) = root.split_vertically(40);
    top.titled(title, ("sans-serif", 22)).map_err(err)?;
    let panels = body.split_evenly((1, 3));
    let t_end = rows.last().map_or(1.0, |r| r.t.max(1e-3));
    let pts =
        |f: &dyn Fn(&Row) -> f64| -> Vec<(f64, f64)> { rows.iter().map(|r| (r.t, f(r))).collect() };
    let f_hi = 3.0
        * rows
            .iter()
            .map(|r| r.desired_force.abs())
            .fold(1.0f64, f64::max);
    let clip = |v: f64| v.min(f_hi);
    panel(
        &panels[0],
        "normal force N = F·n (true normal)",
        "N [N]",
        t_end,
        vec![
            ("f_d (desired)", pts(&|r| r.desired_force), GREY),
            (
                "f (sensed along the estimate)",
                pts(&|r| clip(r.force)),
                BLUE,
            ),
            (
                "N (true normal)",
                pts(&|r| clip(r.surface.normal_force)),
                RED,
            ),
        ],
        1.0,
    )?;
    panel(
        &panels[1],
        "tangential (friction) force |F − N·n|",
        "F_t [N]",
        t_end,
        vec![(
            "F_t (true tangent plane)",
            pts(&|r| r.surface.tangential_force),
            RED,
        )],
        0.1,
    )?;
    panel(
        &panels[2],
        "angles from the true normal",
        "[deg]",
        t_end,
        vec![
            (
                "normal pressed along (estimate)",
                pts(&|r| r.surface.normal_error_deg),
                BLUE,
            ),
            ("tool axis tilt", pts(&|r| r.surface.tilt_deg), RED),
        ],
        0.1,
    )?;
    root.present().map_err(err)?;
    Ok(())
}
