//! `forcetrack compare`'s outputs: one entry per law, the table, `compare.json`,
//! `compare.md` and the overlay plot.
//!
//! On a surface-frame scenario the entries also carry their frame and their grade against the
//! surface targets, and the table the surface columns ([`SURFACE_COLUMNS`]): the scenario's
//! law in the fixed frame beside every law in the surface frame.

use std::path::Path;

use forcetrack_sim::metrics::Metrics;
use plotters::prelude::*;
use serde::Serialize;

use super::{ReportError, io, write_atomic};
use crate::format::{format_number, markdown_table};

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
    /// The task frame the entry ran in (`fixed` or `surface`), on a surface-frame scenario
    /// (`None`, and no key in `compare.json`, on a fixed-frame scenario).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub frame: Option<String>,
    /// The entry against the surface targets ([`super::surface_grade`]), on a surface-frame
    /// scenario.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub surface_targets: Option<SurfaceGrade>,
    /// The run's metrics.
    #[serde(flatten)]
    pub metrics: Metrics,
}

/// An entry's grade against the surface targets.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SurfaceGrade {
    /// Whether every target is met.
    pub met: bool,
    /// The figures against the targets.
    pub detail: String,
}

/// The columns the table adds on a surface-frame scenario, after the others: the frame, the
/// true normal force's error in motion (max, RMS), the normal's angle error, the tilt, the
/// path deviation, and whether the surface targets are met.
pub const SURFACE_COLUMNS: [&str; 7] = [
    "frame",
    "max ∣f_d − N∣ [N]",
    "RMS f_d − N [N]",
    "normal off [° RMS]",
    "tilt max [°]",
    "path deviation [mm RMS]",
    "surface targets",
];

/// The [`SURFACE_COLUMNS`] of one entry.
fn surface_cells(e: &CompareEntry) -> Vec<String> {
    let s = &e.metrics.surface;
    vec![
        e.frame.clone().unwrap_or_else(|| s.frame.clone()),
        opt(s.max_normal_force_error_motion_n),
        opt(s.rms_normal_force_error_motion_n),
        opt(s.rms_normal_angle_error_motion_deg),
        opt(s.max_tilt_motion_deg),
        opt(s.rms_path_deviation_motion_m.map(|v| v * 1e3)),
        match &e.surface_targets {
            Some(g) if g.met => "met".into(),
            Some(_) => "NOT met".into(),
            None => "—".into(),
        },
    ]
}

/// A number of the table, or `—` where there is none.
fn opt(v: Option<f64>) -> String {
    v.map_or("—".into(), format_number)
}

/// The comparison table's header and rows for `entries`; the [`SURFACE_COLUMNS`] follow
/// where an entry has a frame (a surface-frame scenario).
pub fn compare_table(entries: &[CompareEntry]) -> (Vec<&'static str>, Vec<Vec<String>>) {
    let surface = entries.iter().any(|e| e.frame.is_some());
    let mut header = vec![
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
    if surface {
        header.extend(SURFACE_COLUMNS);
    }
    let rows = entries
        .iter()
        .map(|e| {
            let m = &e.metrics;
            let mut row = vec![
                e.law.clone(),
                match e.predicted_stable {
                    Some(true) => "stable".into(),
                    Some(false) => "UNSTABLE".into(),
                    None => "not covered".into(),
                },
                match e.stopped_at_s {
                    None => "complete".into(),
                    Some(t) => format!("stopped at {} s", format_number(t)),
                },
                opt(m.max_force_error_motion_n),
                opt(m.rms_force_error_motion_n),
                opt(m.steady_force_error_n),
                format_number(m.peak_force_n),
                opt(m.settling_time_s),
                opt(m.recovery_time_after_stiffness_step_s),
                format_number(m.contact_lost_s),
            ];
            if surface {
                row.extend(surface_cells(e));
            }
            row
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
        match &e.frame {
            Some(f) => md += &format!("- `{}` ({f} frame): {}\n", e.law, e.description),
            None => md += &format!("- `{}`: {}\n", e.law, e.description),
        }
    }
    let grades: Vec<_> = list
        .iter()
        .filter_map(|e| Some((e, e.surface_targets.as_ref()?)))
        .collect();
    if !grades.is_empty() {
        md += "\nSurface targets:\n\n";
        for (e, g) in grades {
            let frame = e.frame.as_deref().unwrap_or("?");
            let met = if g.met { "met" } else { "NOT met" };
            md += &format!("- `{}` ({frame} frame): {met} ({})\n", e.law, g.detail);
        }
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
    let (left, right) = super::figure::two_panels(&root, title)?;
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
    let mut chart = super::figure::time_panel(
        &left,
        "contact force f (clipped at 3·f_d)",
        70,
        (0.0..t_end, 0.0..f_hi),
        "f [N]",
    )?;
    for (i, (e, log)) in entries.iter().enumerate() {
        let c = PALETTE[i % PALETTE.len()];
        let s = pts(log, 0.0, t_end, &|r| r.force.clamp(0.0, f_hi));
        chart
            .draw_series(LineSeries::new(s, c.stroke_width(2)))
            .map_err(err)?
            .label(match &e.frame {
                Some(f) if f != "surface" => format!("{} ({f} frame)", e.law),
                _ => e.law.clone(),
            })
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], c.stroke_width(3)));
    }
    super::figure::legend(&mut chart, 0.85)?;
    // Scaled to the laws that track the force at all (max error below f_d/2): pure
    // impedance's offset would flatten the rest.
    let e_max = entries
        .iter()
        .filter_map(|(e, _)| e.metrics.max_force_error_motion_n)
        .filter(|v| v.is_finite() && *v < 0.5 * f_d.abs().max(1.0))
        .fold(0.1f64, f64::max);
    let mut chart = super::figure::time_panel(
        &right,
        "force error e_f = f_d − f during the motion",
        70,
        (m0..m1.max(m0 + 1e-3), -1.1 * e_max..1.1 * e_max),
        "e_f [N]",
    )?;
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
