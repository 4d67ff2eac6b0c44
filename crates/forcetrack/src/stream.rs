//! A run streamed into its on-line metrics: what `forcetrack run`, `reproduce`, `compare`,
//! the sweeps and the Python bindings' `run` share, each adding its own use of the rows (a
//! CSV writer, numpy columns, a cancel check). Nothing is kept per step, so memory stays
//! bounded whatever the run's length.

use forcetrack_sim::SimError;
use forcetrack_sim::metrics::{Metrics, MetricsBuilder};
use forcetrack_sim::runner::{Observation, Row, RunStats, run_streaming};
use forcetrack_sim::scenario::LoadedScenario;

/// Runs `loaded`, pushing every row into the metrics and then into `each_row` (an error from
/// it ends the run with that error, e.g. [`SimError::Interrupted`]); `progress` is called with
/// the fraction done now and then. Returns how the run ended and its summary metrics.
pub fn run_with_metrics(
    loaded: &LoadedScenario,
    progress: &mut dyn FnMut(f64),
    each_row: &mut dyn FnMut(&Row) -> Result<(), SimError>,
) -> Result<(RunStats, Metrics), SimError> {
    run_with_metrics_observed(loaded, progress, &mut |o| each_row(o.row))
}

/// [`run_with_metrics`], handing `each` the whole [`Observation`] of every step (the row, the
/// contact force, the arm, the motor torques): what the MCAP log needs beyond the row.
pub fn run_with_metrics_observed(
    loaded: &LoadedScenario,
    progress: &mut dyn FnMut(f64),
    each: &mut dyn FnMut(&Observation<'_>) -> Result<(), SimError>,
) -> Result<(RunStats, Metrics), SimError> {
    let mut builder = MetricsBuilder::new(loaded);
    let stats = run_streaming(loaded, progress, &mut |o| {
        builder.push(o.row);
        each(o)
    })?;
    let metrics = builder.finish(&stats);
    Ok((stats, metrics))
}
