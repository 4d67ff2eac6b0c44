//! `summary.json` and the 1-D reference run it reports beside the 7-DoF run.

use forcetrack_control::paper::{self, CaseMetrics};
use forcetrack_control::reference::ReferenceTrace;
use forcetrack_sim::metrics::Metrics;
use forcetrack_sim::scenario::LoadedScenario;
use serde::Serialize;

use super::verdict;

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
