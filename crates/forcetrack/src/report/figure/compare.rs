//! The overlay plot of `forcetrack compare`: the contact force of every law.

use plotters::prelude::*;

use crate::report::CompareEntry;

const PALETTE: [RGBColor; 8] = [
    RGBColor(120, 120, 120),
    RGBColor(200, 40, 40),
    RGBColor(230, 140, 20),
    RGBColor(30, 100, 200),
    RGBColor(40, 160, 60),
    RGBColor(150, 60, 180),
    RGBColor(20, 170, 170),
    RGBColor(90, 60, 30),
];

/// Left: `f(t)` of every law over the whole run; right: `e_f(t)` during the motion.
pub(crate) fn draw_compare<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    title: &str,
    scenario: &forcetrack_sim::scenario::Scenario,
    entries: &[(CompareEntry, Vec<forcetrack_sim::runner::Row>)],
) -> Result<(), String> {
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(err)?;
    let (top, body) = root.split_vertically(40);
    top.titled(title, ("sans-serif", 22)).map_err(err)?;
    let (left, right) = body.split_horizontally(700);
    let f_d = scenario.task.desired_force;
    let t_end = scenario.duration;
    let (m0, m1) = (
        scenario.task.motion.start,
        scenario.task.motion.profile().end(),
    );
    let pts = |rows: &[forcetrack_sim::runner::Row],
               from: f64,
               to: f64,
               f: &dyn Fn(&forcetrack_sim::runner::Row) -> f64| {
        rows.iter()
            .filter(|r| r.t >= from && r.t <= to)
            .map(|r| (r.t, f(r)))
            .filter(|p| p.1.is_finite())
            .collect::<Vec<_>>()
    };
    let f_hi = 3.0 * f_d.abs().max(1.0);
    let mut chart = ChartBuilder::on(&left)
        .caption("contact force f (clipped at 3·f_d)", ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..t_end, 0.0..f_hi)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("t [s]")
        .y_desc("f [N]")
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(err)?;
    for (i, (e, log)) in entries.iter().enumerate() {
        let c = PALETTE[i % PALETTE.len()];
        let s = pts(log, 0.0, t_end, &|r| r.force.clamp(0.0, f_hi));
        chart
            .draw_series(LineSeries::new(s, c.stroke_width(2)))
            .map_err(err)?
            .label(e.law.clone())
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], c.stroke_width(3)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()
        .map_err(err)?;
    // Scaled to the laws that track the force at all (max error below f_d/2): pure
    // impedance's offset would flatten the rest.
    let e_max = entries
        .iter()
        .filter_map(|(e, _)| e.metrics.max_force_error_motion_n)
        .filter(|v| v.is_finite() && *v < 0.5 * f_d.abs().max(1.0))
        .fold(0.1f64, f64::max);
    let mut chart = ChartBuilder::on(&right)
        .caption(
            "force error e_f = f_d − f during the motion",
            ("sans-serif", 18),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(m0..m1.max(m0 + 1e-3), -1.1 * e_max..1.1 * e_max)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("t [s]")
        .y_desc("e_f [N]")
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(err)?;
    for (i, (_, log)) in entries.iter().enumerate() {
        let c = PALETTE[i % PALETTE.len()];
        let s = pts(log, m0, m1, &|r| {
            r.force_error.clamp(-1.1 * e_max, 1.1 * e_max)
        });
        chart
            .draw_series(LineSeries::new(s, c.stroke_width(1)))
            .map_err(err)?;
    }
    root.present().map_err(err)?;
    Ok(())
}
