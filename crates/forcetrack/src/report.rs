//! Outputs of a run: the CSV, `summary.json`, the paper-style figure (PNG and SVG), and the
//! verdict of a paper scenario against its targets.

use std::path::{Path, PathBuf};

use forcetrack_control::paper::{self, CaseMetrics};
use forcetrack_control::reference::ReferenceTrace;
use forcetrack_sim::metrics::Metrics;
use forcetrack_sim::runner::RunLog;
use forcetrack_sim::scenario::LoadedScenario;
use plotters::prelude::*;
use serde::Serialize;

/// What can go wrong writing outputs.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// A file could not be written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        source: std::io::Error,
    },
    /// A plot could not be drawn.
    #[error("{}: plotting failed: {message}", path.display())]
    Plot {
        /// The file.
        path: PathBuf,
        /// What the plotting backend said.
        message: String,
    },
}

/// The 1-D reference run of a scenario, for comparison.
#[derive(Debug, Clone)]
pub struct Reference {
    /// Its time series.
    pub trace: ReferenceTrace,
    /// Its figures of merit.
    pub metrics: CaseMetrics,
}

/// Runs the 1-D continuous-time reference with exactly the scenario's wall, stiffness and
/// timing, when the scenario allows one.
pub fn reference(loaded: &LoadedScenario) -> Option<Reference> {
    let model = loaded.reference()?;
    let trace = model.simulate().ok()?;
    let metrics = paper::metrics("scenario", "", &model, &trace);
    Some(Reference { trace, metrics })
}

/// `summary.json`.
#[derive(Debug, Serialize)]
pub struct Summary<'a> {
    /// The metrics (flattened: `scenario`, `complete`, `stop_reason`, …).
    #[serde(flatten)]
    pub metrics: &'a Metrics,
    /// forcetrack's version.
    pub version: &'static str,
    /// The scenario file.
    pub scenario_file: String,
    /// FNV-1a hash of the scenario file's text.
    pub scenario_hash: &'a str,
    /// The 1-D reference's figures, when there is one.
    pub reference_1d: Option<&'a CaseMetrics>,
    /// Whether the run met its paper targets, and why (paper scenarios only).
    pub verdict: Option<(bool, String)>,
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> ReportError + '_ {
    move |source| ReportError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Writes `run.csv`, `summary.json`, `figure.png` and `figure.svg` into `dir`. When the run
/// is incomplete the summary says so (`complete: false`, `stop_reason`) and the CSV holds
/// the log up to the stop.
pub fn write_outputs(
    dir: &Path,
    loaded: &LoadedScenario,
    log: &RunLog,
    metrics: &Metrics,
    reference: Option<&Reference>,
) -> Result<(), ReportError> {
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let csv = dir.join("run.csv");
    std::fs::write(&csv, log.to_csv()).map_err(io(&csv))?;
    let summary = Summary {
        metrics,
        version: env!("CARGO_PKG_VERSION"),
        scenario_file: loaded.path.display().to_string(),
        scenario_hash: &loaded.hash,
        reference_1d: reference.map(|r| &r.metrics),
        verdict: verdict(&loaded.scenario.name, metrics),
    };
    let json = dir.join("summary.json");
    let text = serde_json::to_string_pretty(&summary).map_err(|e| ReportError::Io {
        path: json.clone(),
        source: std::io::Error::other(e),
    })?;
    std::fs::write(&json, text + "\n").map_err(io(&json))?;
    let title = format!("{}: {}", loaded.scenario.name, loaded.scenario.description);
    let png = dir.join("figure.png");
    draw(
        BitMapBackend::new(&png, (1400, 520)).into_drawing_area(),
        &title,
        log,
        reference,
    )
    .map_err(|e| ReportError::Plot {
        path: png.clone(),
        message: e,
    })?;
    let svg = dir.join("figure.svg");
    draw(
        SVGBackend::new(&svg, (1400, 520)).into_drawing_area(),
        &title,
        log,
        reference,
    )
    .map_err(|e| ReportError::Plot {
        path: svg.clone(),
        message: e,
    })?;
    Ok(())
}

/// The paper's figure layout: position tracking on the wall normal (left), contact force
/// (right), with the 1-D reference's force dashed.
fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    title: &str,
    log: &RunLog,
    reference: Option<&Reference>,
) -> Result<(), String> {
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(err)?;
    let (top, body) = root.split_vertically(40);
    top.titled(title, ("sans-serif", 22)).map_err(err)?;
    let (left, right) = body.split_horizontally(700);
    let rows = &log.rows;
    let t_end = rows.last().map_or(1.0, |r| r.t.max(1e-3));
    // Decimate to at most ~4000 points per series (the files stay small, the lines exact).
    let step = (rows.len() / 4000).max(1);
    let pts = |f: &dyn Fn(&forcetrack_sim::runner::Row) -> f64| -> Vec<(f64, f64)> {
        rows.iter().step_by(step).map(|r| (r.t, f(r))).collect()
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
    let mut chart = ChartBuilder::on(&left)
        .caption(
            "position tracking along the wall normal",
            ("sans-serif", 18),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..t_end, (lo - pad)..(hi + pad))
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("t [s]")
        .y_desc("x [m]")
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(err)?;
    for (name, s, c) in series {
        chart
            .draw_series(LineSeries::new(s, c.stroke_width(2)))
            .map_err(err)?
            .label(name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()
        .map_err(err)?;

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
    let mut chart = ChartBuilder::on(&right)
        .caption("contact force", ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..t_end, (f_min - 0.05 * f_max)..(1.08 * f_max))
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("t [s]")
        .y_desc("f [N]")
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(err)?;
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

/// f_d/(1 + k0·k_f) for the paper's gains \[N\].
pub const PAPER_STEADY_ERROR: f64 = 50.0 / (1.0 + 1e6);

/// The paper's claim for a scenario name (`fig05` … `fig11`, `fig06_literal`).
pub fn claim(name: &str) -> Option<&'static str> {
    if name == "fig06_literal" {
        return Some(
            "(not in the paper) the law as written, sampled at 2 ms: must be stopped by the watchdog",
        );
    }
    paper::PaperCase::parse(name).map(|c| c.claim())
}

/// Whether a paper scenario's 7-DoF run meets its targets (the reproduction issue's, from a
/// prototype of this loop), and the figures that decide it; `None` for other scenarios.
pub fn verdict(name: &str, m: &Metrics) -> Option<(bool, String)> {
    let ess = m.steady_force_error_n.unwrap_or(f64::NAN);
    let ess_ok = (ess - PAPER_STEADY_ERROR).abs() <= 1e-6;
    let done = m.complete;
    let r = match name {
        "fig05" => (
            done && (ess - (50.0 - 1e3 * 1e4 / 1.1e4 * 0.02)).abs() <= 0.5,
            format!("e_ss {ess:.4} N (eq. 5: 31.8182 N)"),
        ),
        "fig06" => {
            let rms = m.rms_force_error_motion_n.unwrap_or(f64::NAN);
            let max = m.max_force_error_motion_n.unwrap_or(f64::NAN);
            let track = m.max_motion_tracking_error_m.unwrap_or(f64::NAN);
            (
                done && ess_ok && rms <= 5e-3 && max <= 1e-2 && track <= 1e-4,
                format!(
                    "e_ss {ess:.6e} N; motion RMS {rms:.2e} N, max {max:.2e} N; y tracking {track:.2e} m"
                ),
            )
        }
        "fig07" => {
            let k = m.adapted_stiffness_steady_n_per_m.unwrap_or(f64::NAN);
            (
                done && ess_ok && k < 0.0 && m.peak_force_n <= 50.5,
                format!(
                    "k {k:.4e} N/m; peak {:.2} N; e_ss {ess:.6e} N",
                    m.peak_force_n
                ),
            )
        }
        "fig08" => {
            let rec = m.recovery_time_after_stiffness_step_s.unwrap_or(f64::NAN);
            (
                done && rec <= 0.25,
                format!("back within 0.01 N {rec:.3} s after the step"),
            )
        }
        "fig09" | "fig10" => {
            let max = m.max_force_error_motion_n.unwrap_or(f64::NAN);
            let pred = m.slope_error_prediction_n.unwrap_or(f64::NAN);
            (
                done && m.contact_lost_motion_s == 0.0 && max <= 1.25 * pred,
                format!(
                    "max |e_f| in motion {max:.2} N (1.25 × prediction {pred:.2} N = {:.2}); contact lost {} s",
                    1.25 * pred,
                    m.contact_lost_motion_s
                ),
            )
        }
        "fig11" => {
            let rec = m.recovery_time_after_stiffness_step_s.unwrap_or(f64::NAN);
            (
                done && m.contact_lost_motion_s == 0.0 && rec <= 0.9,
                format!(
                    "back within 0.01 N {rec:.3} s after the step; contact lost in motion {} s",
                    m.contact_lost_motion_s
                ),
            )
        }
        "fig06_literal" => (
            !m.complete && m.stop_reason.is_some(),
            format!(
                "stopped: {}",
                m.stop_reason.as_deref().unwrap_or("it was not")
            ),
        ),
        _ => return None,
    };
    Some(r)
}
