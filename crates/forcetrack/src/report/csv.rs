//! `run.csv` streamed as the run goes, then `summary.json` and the figures at its end (the
//! run figure, and for a surface-frame run the surface figure).

use std::path::{Path, PathBuf};

use forcetrack_sim::metrics::Metrics;
use forcetrack_sim::runner::RunLog;
use forcetrack_sim::scenario::LoadedScenario;
use plotters::prelude::*;

use super::figure::draw;
use super::figure::surface::draw_surface;
use super::{Reference, ReportError, io, summary_json, write_atomic};

/// Writes `run.csv`, `summary.json`, `figure.png` and `figure.svg` (and for a surface-frame
/// run `surface.png` and `surface.svg`) into `dir` for a run held in memory (through a [`RunWriter`]). When the run is incomplete the summary says so
/// (`complete: false`, `stop_reason`) and the CSV holds the log up to the stop.
pub fn write_outputs(
    dir: &Path,
    loaded: &LoadedScenario,
    log: &RunLog,
    metrics: &Metrics,
    reference: Option<&Reference>,
) -> Result<(), ReportError> {
    let mut w = RunWriter::create(dir, loaded, &log.stats.joints)?;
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
        let s = &loaded.scenario();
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

    /// Completes the CSV, writes `summary.json` and the figures (`figure.png`/`.svg`; for a
    /// surface-frame run also `surface.png`/`.svg`: the true normal force against `f_d`, the
    /// friction, the angles), and returns the figure rows.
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
        let title = format!(
            "{}: {}",
            loaded.scenario().name,
            loaded.scenario().description
        );
        // The task axes, named as world directions: x along into_wall.
        let x_axis = format!(
            "x [m], along world {}",
            forcetrack_sim::scenario::direction_name(&loaded.axes()[0])
        );
        png_and_svg!(
            self.dir,
            "figure",
            (1400, 520),
            draw(&title, &x_axis, &self.plot, reference)
        );
        if loaded.surface_path().is_some() {
            let title = format!("{}: in the surface frame", loaded.scenario().name);
            png_and_svg!(
                self.dir,
                "surface",
                (1800, 520),
                draw_surface(&title, &self.plot)
            );
        }
        Ok(self.plot)
    }
}
