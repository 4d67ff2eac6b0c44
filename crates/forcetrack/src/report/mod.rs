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

/// Draws `$draw(root, args…)` into `$dir/$stem.png` and `$dir/$stem.svg` (plotters' two
/// backends are different types, so one closure cannot serve both), mapping a failure to
/// [`ReportError::Plot`] with the file.
macro_rules! png_and_svg {
    ($dir:expr, $stem:expr, $size:expr, $draw:ident ( $($arg:expr),* )) => {{
        // Drawn under `<stem>.partial.<ext>` (the backend picks the format from the
        // extension) and renamed, like every output.
        let (png, png_tmp) = (
            $dir.join(format!("{}.png", $stem)),
            $dir.join(format!("{}.partial.png", $stem)),
        );
        $draw(BitMapBackend::new(&png_tmp, $size).into_drawing_area(), $($arg),*)
            .map_err(|e| ReportError::Plot { path: png.clone(), message: e })?;
        std::fs::rename(&png_tmp, &png).map_err(io(&png))?;
        let (svg, svg_tmp) = (
            $dir.join(format!("{}.svg", $stem)),
            $dir.join(format!("{}.partial.svg", $stem)),
        );
        $draw(SVGBackend::new(&svg_tmp, $size).into_drawing_area(), $($arg),*)
            .map_err(|e| ReportError::Plot { path: svg.clone(), message: e })?;
        std::fs::rename(&svg_tmp, &svg).map_err(io(&svg))?;
    }};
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
    /// The world directions of the CSV's and the figure's task axes x (into the wall), y
    /// (along the motion) and z, e.g. `["−z", "+y", "−x"]`.
    pub task_axes: [String; 3],
}

impl<'a> Summary<'a> {
    /// The summary of a run of `loaded` with `metrics` and its 1-D `reference`.
    pub fn new(
        loaded: &'a LoadedScenario,
        metrics: &'a Metrics,
        reference: Option<&'a Reference>,
    ) -> Self {
        Summary {
            metrics,
            version: env!("CARGO_PKG_VERSION"),
            scenario_file: loaded.path.display().to_string(),
            scenario_hash: &loaded.hash,
            reference_1d: reference.map(|r| &r.metrics),
            verdict: verdict(&loaded.scenario.name, metrics),
            task_axes: loaded
                .axes
                .map(|a| forcetrack_sim::scenario::direction_name(&a)),
        }
    }
}

/// The text of `summary.json` (pretty-printed, with a final newline), as `forcetrack run`
/// writes it: one definition of its keys for the CLI and the Python bindings.
pub fn summary_json(
    loaded: &LoadedScenario,
    metrics: &Metrics,
    reference: Option<&Reference>,
) -> serde_json::Result<String> {
    serde_json::to_string_pretty(&Summary::new(loaded, metrics, reference)).map(|t| t + "\n")
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> ReportError + '_ {
    move |source| ReportError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Writes `run.csv`, `summary.json`, `figure.png` and `figure.svg` into `dir` for a run held
/// in memory (through a [`RunWriter`]). When the run is incomplete the summary says so
/// (`complete: false`, `stop_reason`) and the CSV holds the log up to the stop.
pub fn write_outputs(
    dir: &Path,
    loaded: &LoadedScenario,
    log: &RunLog,
    metrics: &Metrics,
    reference: Option<&Reference>,
) -> Result<(), ReportError> {
    let mut w = RunWriter::create(dir, loaded, &log.joints)?;
    for r in &log.rows {
        w.push(r)?;
    }
    w.finish(loaded, metrics, reference).map(|_| ())
}

/// Most points a figure's series keeps (the files stay small, the lines exact enough).
pub const PLOT_POINTS: usize = 4000;

/// A run's outputs written as the run goes: `run.csv` streamed through a buffered writer
/// (every `[log] every`-th step) and flushed at least once a second of wall time, a
/// decimated copy of the rows kept for the figures, then `summary.json` and the figures at
/// the end. Files are written under a temporary name (`*.partial`) and renamed when
/// complete, so a half-written file is never presented as the finished one.
pub struct RunWriter {
    dir: PathBuf,
    csv_partial: PathBuf,
    csv: std::io::BufWriter<std::fs::File>,
    line: String,
    every: usize,
    plot_every: usize,
    rows_seen: usize,
    plot: Vec<forcetrack_sim::runner::Row>,
    last_flush: std::time::Instant,
}

impl RunWriter {
    /// Creates `dir` and `run.csv.partial` with its header.
    pub fn create(
        dir: &Path,
        loaded: &LoadedScenario,
        joints: &[String],
    ) -> Result<Self, ReportError> {
        use std::io::Write;
        std::fs::create_dir_all(dir).map_err(io(dir))?;
        let csv_partial = dir.join("run.csv.partial");
        let file = std::fs::File::create(&csv_partial).map_err(io(&csv_partial))?;
        let mut csv = std::io::BufWriter::with_capacity(1 << 16, file);
        csv.write_all(forcetrack_sim::runner::csv_header(joints).as_bytes())
            .map_err(io(&csv_partial))?;
        let s = &loaded.scenario;
        let steps = (s.duration / s.physics_dt).round().max(1.0) as usize;
        Ok(Self {
            dir: dir.to_path_buf(),
            csv_partial,
            csv,
            line: String::with_capacity(512),
            every: s.log.every.max(1),
            plot_every: steps.div_ceil(PLOT_POINTS).max(1),
            rows_seen: 0,
            plot: Vec::with_capacity(PLOT_POINTS + 1),
            last_flush: std::time::Instant::now(),
        })
    }

    /// Takes the next row.
    pub fn push(&mut self, row: &forcetrack_sim::runner::Row) -> Result<(), ReportError> {
        use std::io::Write;
        if self.rows_seen.is_multiple_of(self.every) {
            self.line.clear();
            forcetrack_sim::runner::write_csv_row(&mut self.line, row);
            self.csv
                .write_all(self.line.as_bytes())
                .map_err(io(&self.csv_partial))?;
        }
        if self.rows_seen.is_multiple_of(self.plot_every) {
            self.plot.push(row.clone());
        }
        self.rows_seen += 1;
        if self.rows_seen.is_multiple_of(256) && self.last_flush.elapsed().as_secs_f64() >= 1.0 {
            self.flush()?;
        }
        Ok(())
    }

    /// Flushes the CSV written so far to the file (`run.csv.partial` until [`finish`]).
    ///
    /// [`finish`]: Self::finish
    pub fn flush(&mut self) -> Result<(), ReportError> {
        use std::io::Write;
        self.csv.flush().map_err(io(&self.csv_partial))?;
        self.last_flush = std::time::Instant::now();
        Ok(())
    }

    /// The decimated rows kept for the figures.
    pub fn plot_rows(&self) -> &[forcetrack_sim::runner::Row] {
        &self.plot
    }

    /// Completes the CSV, writes `summary.json` and the figures, and returns the figure rows.
    pub fn finish(
        mut self,
        loaded: &LoadedScenario,
        metrics: &Metrics,
        reference: Option<&Reference>,
    ) -> Result<Vec<forcetrack_sim::runner::Row>, ReportError> {
        self.flush()?;
        let csv = self.dir.join("run.csv");
        std::fs::rename(&self.csv_partial, &csv).map_err(io(&csv))?;
        let text = summary_json(loaded, metrics, reference).map_err(|e| ReportError::Io {
            path: self.dir.join("summary.json"),
            source: std::io::Error::other(e),
        })?;
        write_atomic(&self.dir.join("summary.json"), text.as_bytes())?;
        let title = format!("{}: {}", loaded.scenario.name, loaded.scenario.description);
        // The task axes, named as world directions: x along into_wall.
        let x_axis = format!(
            "x [m], along world {}",
            forcetrack_sim::scenario::direction_name(&loaded.axes[0])
        );
        png_and_svg!(
            self.dir,
            "figure",
            (1400, 520),
            draw(&title, &x_axis, &self.plot, reference)
        );
        Ok(self.plot)
    }
}

/// Writes `bytes` to `path` through `path.partial` and a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), ReportError> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".partial");
    let tmp = PathBuf::from(tmp);
    std::fs::write(&tmp, bytes).map_err(io(&tmp))?;
    std::fs::rename(&tmp, path).map_err(io(path))
}

fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    title: &str,
    x_axis: &str,
    rows: &[forcetrack_sim::runner::Row],
    reference: Option<&Reference>,
) -> Result<(), String> {
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(err)?;
    let (top, body) = root.split_vertically(40);
    top.titled(title, ("sans-serif", 22)).map_err(err)?;
    let (left, right) = body.split_horizontally(700);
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
        .y_desc(x_axis)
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

/// "Negligible" force error on the paper's uneven walls (Figs. 9, 10): at most 1 % of `f_d`.
pub const NEGLIGIBLE_FRACTION: f64 = 0.01;

/// Recovery after a stiffness step that counts as "settles quickly" (Figs. 8, 11) \[s\].
pub const QUICK_RECOVERY_S: f64 = 0.3;

/// Whether a paper scenario's 7-DoF run agrees with the paper's *claim* for it (not with a
/// prediction of this product), and the figures that decide it; `None` for other scenarios.
///
/// The rules: fig05 error > 30 N; fig06 `e_ss` within 1e-6 N of `f_d/(1 + k0·k_f)` in a
/// settled window, sliding RMS ≤ 3e-4 N and y tracking ≤ 0.1 mm; fig07 `k < 0`, the same
/// `e_ss`, peak ≤ 50.5 N; fig08 and fig11 back within 0.01 N ≤ 0.3 s after the step (and fig11
/// no contact lost); fig09 and fig10 max `|e_f|` in motion ≤ 1 % of `f_d` with no contact lost.
/// A miss says "differs" with the number and, where this product knows one, the reason.
pub fn verdict(name: &str, m: &Metrics) -> Option<(bool, String)> {
    let ess = m.steady_force_error_n.unwrap_or(f64::NAN);
    let settled = m.steady_window_settled == Some(true);
    let ess_ok = (ess - PAPER_STEADY_ERROR).abs() <= 1e-6 && settled;
    let final_text = match (m.final_steady_force_error_n, m.final_window_settled) {
        (Some(e), Some(true)) => format!("; final hold e_ss {e:.6e} N"),
        (Some(e), _) => format!("; final hold e_ss {e:.6e} N (not settled)"),
        _ => String::new(),
    };
    let ess_text = if settled {
        format!("e_ss {ess:.6e} N")
    } else {
        format!("e_ss {ess:.6e} N (first hold not settled)")
    };
    let done = m.complete;
    let recovery = |m: &Metrics| {
        let rec = m.recovery_time_after_stiffness_step_s.unwrap_or(f64::NAN);
        (
            rec <= QUICK_RECOVERY_S,
            format!("back within 0.01 N {rec:.3} s after the step (claim: ≤ {QUICK_RECOVERY_S} s)"),
        )
    };
    let r = match name {
        "fig05" => (
            done && ess > 30.0,
            format!("e_ss {ess:.4} N > 30 N (eq. 5: 31.8182 N)"),
        ),
        "fig06" => {
            let rms = m.rms_force_error_motion_n.unwrap_or(f64::NAN);
            let max = m.max_force_error_motion_n.unwrap_or(f64::NAN);
            let track = m.max_motion_tracking_error_m.unwrap_or(f64::NAN);
            (
                done && ess_ok && rms <= 3e-4 && track <= 1e-4,
                format!(
                    "{ess_text}; sliding RMS {rms:.2e} N, max {max:.2e} N; y tracking {track:.2e} m{final_text}"
                ),
            )
        }
        "fig07" => {
            let k = m.adapted_stiffness_steady_n_per_m.unwrap_or(f64::NAN);
            (
                done && ess_ok && k < 0.0 && m.peak_force_n <= 50.5,
                format!("k {k:.4e} N/m; peak {:.2} N; {ess_text}", m.peak_force_n),
            )
        }
        "fig08" => {
            let (ok, text) = recovery(m);
            (
                done && ok && ess_ok,
                format!("{text}; {ess_text}{final_text}"),
            )
        }
        "fig09" | "fig10" => {
            let max = m.max_force_error_motion_n.unwrap_or(f64::NAN);
            let rms = m.rms_force_error_motion_n.unwrap_or(f64::NAN);
            let limit = NEGLIGIBLE_FRACTION * 50.0;
            let ok = done && m.contact_lost_motion_s == 0.0 && max <= limit;
            let reason = match m.slope_error_prediction_n {
                Some(p) if !ok => format!(
                    "; the equivalent damping lags on slopes by b_eff·s·v/(1 + k0·k_f) = {p:.2} N"
                ),
                _ if !ok => "; the peaks sit at the slope discontinuities".to_string(),
                _ => String::new(),
            };
            (
                ok,
                format!(
                    "max |e_f| in motion {max:.2} N (negligible: ≤ {limit} N, 1 % of f_d), RMS {rms:.3} N; contact lost {} s{reason}",
                    m.contact_lost_motion_s
                ),
            )
        }
        "fig11" => {
            let (ok, text) = recovery(m);
            (
                done && ok && m.contact_lost_motion_s == 0.0,
                format!(
                    "{text}; contact lost in motion {} s{final_text}",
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

/// One law's run in `forcetrack compare`.
#[derive(Debug, Clone, Serialize)]
pub struct CompareEntry {
    /// The law's name (`pure-impedance`, `literal`, …).
    pub law: String,
    /// What it is, with its gains.
    pub description: String,
    /// Whether the pre-run stability check predicts a stable loop (`None` where it failed).
    pub predicted_stable: Option<bool>,
    /// Its spectral radius at the scenario's initial `k_e`.
    pub spectral_radius: Option<f64>,
    /// When the watchdog stopped the run \[s\], if it did.
    pub stopped_at_s: Option<f64>,
    /// The run's metrics.
    #[serde(flatten)]
    pub metrics: Metrics,
}

fn opt(v: Option<f64>) -> String {
    v.map_or("—".into(), fmt_num)
}

fn fmt_num(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else if (1e-2..1e4).contains(&v.abs()) {
        format!("{v:.3}")
    } else {
        format!("{v:.3e}")
    }
}

/// A markdown table with padded columns (`header` and every row have the same length), for
/// the terminal and for report files alike.
pub fn markdown_table(header: &[&str], rows: &[Vec<String>]) -> String {
    let mut widths: Vec<usize> = header.iter().map(|h| h.chars().count()).collect();
    for r in rows {
        for (w, c) in widths.iter_mut().zip(r) {
            *w = (*w).max(c.chars().count());
        }
    }
    let line = |cells: Vec<&str>| {
        let padded: Vec<String> = cells
            .iter()
            .zip(&widths)
            .map(|(c, w)| format!("{c}{}", " ".repeat(w - c.chars().count())))
            .collect();
        format!("| {} |\n", padded.join(" | "))
    };
    let mut out = line(header.to_vec());
    out += &format!(
        "|{}|\n",
        widths
            .iter()
            .map(|w| "-".repeat(w + 2))
            .collect::<Vec<_>>()
            .join("|")
    );
    for r in rows {
        out += &line(r.iter().map(String::as_str).collect());
    }
    out
}

/// The comparison table's header and rows for `entries`.
pub fn compare_table(entries: &[CompareEntry]) -> (Vec<&'static str>, Vec<Vec<String>>) {
    let header = vec![
        "law",
        "check",
        "outcome",
        "max ∣e_f∣ motion [N]",
        "RMS e_f motion [N]",
        "e_ss [N]",
        "peak [N]",
        "settling [s]",
        "recovery [s]",
        "contact lost [s]",
    ];
    let rows = entries
        .iter()
        .map(|e| {
            let m = &e.metrics;
            vec![
                e.law.clone(),
                match e.predicted_stable {
                    Some(true) => "stable".into(),
                    Some(false) => "UNSTABLE".into(),
                    None => "not covered".into(),
                },
                match e.stopped_at_s {
                    None => "complete".into(),
                    Some(t) => format!("stopped at {} s", fmt_num(t)),
                },
                opt(m.max_force_error_motion_n),
                opt(m.rms_force_error_motion_n),
                opt(m.steady_force_error_n),
                fmt_num(m.peak_force_n),
                opt(m.settling_time_s),
                opt(m.recovery_time_after_stiffness_step_s),
                fmt_num(m.contact_lost_s),
            ]
        })
        .collect();
    (header, rows)
}

/// Writes `compare.json`, `compare.md` and the overlay plot `compare.png`/`compare.svg` of
/// the contact force of every law into `dir`; returns the table and the markdown.
pub fn write_compare(
    dir: &Path,
    scenario: &forcetrack_sim::scenario::Scenario,
    entries: &[(CompareEntry, Vec<forcetrack_sim::runner::Row>)],
) -> Result<(String, String), ReportError> {
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let list: Vec<&CompareEntry> = entries.iter().map(|(e, _)| e).collect();
    let json = dir.join("compare.json");
    let text = serde_json::to_string_pretty(&list).map_err(|e| ReportError::Io {
        path: json.clone(),
        source: std::io::Error::other(e),
    })?;
    write_atomic(&json, (text + "\n").as_bytes())?;
    let owned: Vec<CompareEntry> = list.iter().map(|e| (*e).clone()).collect();
    let (header, rows) = compare_table(&owned);
    let table = markdown_table(&header, &rows);
    let mut md = format!(
        "# forcetrack compare: {}\n\n{}\n\n{table}",
        scenario.name, scenario.description
    );
    md += "\nLaws:\n\n";
    for e in &list {
        md += &format!("- `{}`: {}\n", e.law, e.description);
    }
    md += "\n![f(t) of every law](compare.png)\n";
    write_atomic(&dir.join("compare.md"), md.as_bytes())?;
    let title = format!("{}: contact force under each law", scenario.name);
    png_and_svg!(
        dir,
        "compare",
        (1400, 560),
        draw_compare(&title, scenario, entries)
    );
    Ok((table, md))
}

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
fn draw_compare<DB: DrawingBackend>(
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

/// A number as the tables and figures print it (3 significant decimals, scientific outside
/// 0.01..1e4).
pub fn format_number(v: f64) -> String {
    fmt_num(v)
}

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
    let (nx, ny) = (map.x_labels.len(), map.y_labels.len());
    let finite: Vec<f64> = map
        .cells
        .iter()
        .filter_map(|(v, _)| *v)
        .filter(|v| v.is_finite())
        .collect();
    let lo = finite.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = finite.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let log = lo > 0.0 && hi / lo > 100.0;
    let scale = |v: f64| -> f64 {
        let (v, lo, hi) = if log {
            (v.log10(), lo.log10(), hi.log10())
        } else {
            (v, lo, hi)
        };
        if hi > lo { (v - lo) / (hi - lo) } else { 0.5 }
    };
    let mut chart = ChartBuilder::on(&left)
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
                Some(v) if v.is_finite() => viridis(scale(*v)),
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
    // The colour bar, with the missing colour's meaning below it.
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
    let value_at = |t: f64| {
        if !lo.is_finite() {
            f64::NAN
        } else if log {
            10f64.powf(lo.log10() + t * (hi.log10() - lo.log10()))
        } else {
            lo + t * (hi - lo)
        }
    };
    cb.configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_labels(5)
        .y_label_formatter(&|t| {
            let v = value_at(*t);
            if v.is_finite() {
                fmt_num(v)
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
    root.present().map_err(err)?;
    Ok(())
}
