//! The 2-D overlay drawn on a rendered frame: time, forces, stiffness, and a live plot of
//! f and f_d over the last seconds.

use plotters::prelude::*;

use crate::scene::Snapshot;

/// Draws the overlay onto an RGB8 image (`width`×`height`, rows top to bottom).
pub fn draw(
    rgb: &mut [u8],
    width: u32,
    height: u32,
    snapshot: &Snapshot,
    title: &str,
) -> Result<(), String> {
    forcetrack_fonts::register();
    let root = BitMapBackend::with_buffer(rgb, (width, height)).into_drawing_area();
    let err = |e: DrawingAreaErrorKind<_>| format!("{e:?}");
    let font = (height / 32).clamp(10, 28);
    let k = snapshot
        .stiffness
        .map_or("undefined".to_string(), |k| format!("{k:.0} N/m"));
    let lines = [
        title.to_string(),
        format!("t = {:.3} s", snapshot.time),
        format!(
            "f = {:.3} N   f_d = {:.1} N   e_f = {:.2e} N",
            snapshot.measured_force,
            snapshot.desired_force,
            snapshot.desired_force - snapshot.measured_force
        ),
        format!("k(t) = {k}"),
    ];
    for (i, l) in lines.iter().enumerate() {
        root.draw(&Text::new(
            l.as_str(),
            (10, 8 + i as i32 * (font as i32 + 4)),
            ("sans-serif", font).into_font().color(&BLACK),
        ))
        .map_err(err)?;
    }
    if snapshot.history.len() >= 2 && width >= 240 && height >= 160 {
        let (pw, ph) = (width * 2 / 5, height / 3);
        let area = root.margin(0, 0, 0, 0).shrink(
            ((width - pw - 10) as i32, (height - ph - 10) as i32),
            (pw, ph),
        );
        area.fill(&WHITE.mix(0.85)).map_err(err)?;
        let t0 = snapshot.history.first().map_or(0.0, |h| h.0);
        let t1 = snapshot.history.last().map_or(1.0, |h| h.0).max(t0 + 1e-3);
        let fmax = snapshot
            .history
            .iter()
            .map(|h| h.1.max(h.2))
            .fold(1.0f64, f64::max)
            * 1.1;
        let mut chart = ChartBuilder::on(&area)
            .margin(6)
            .x_label_area_size(font * 2 + 4)
            .y_label_area_size(font * 2 + 6)
            .build_cartesian_2d(t0..t1, 0.0..fmax)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("t [s]")
            .y_desc("f [N]")
            .label_style(("sans-serif", font.saturating_sub(2).max(8)))
            .draw()
            .map_err(err)?;
        chart
            .draw_series(LineSeries::new(
                snapshot.history.iter().map(|h| (h.0, h.2)),
                RGBColor(120, 120, 120).stroke_width(2),
            ))
            .map_err(err)?;
        chart
            .draw_series(LineSeries::new(
                snapshot.history.iter().map(|h| (h.0, h.1)),
                RGBColor(200, 30, 30).stroke_width(2),
            ))
            .map_err(err)?;
    }
    root.present().map_err(err)?;
    Ok(())
}
