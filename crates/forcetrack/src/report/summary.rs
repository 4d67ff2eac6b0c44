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
            scenario_file: loaded.path().display().to_string(),
            scenario_hash: loaded.hash(),
            reference_1d: reference.map(|r| &r.metrics),
            verdict: verdict(&loaded.scenario().name, metrics)
                .or_else(|| super::verdict::real_sensor_verdict(&loaded.scenario().name, metrics)),
            task_axes: loaded
                .axes()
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

#[cfg(test)]
mod tests {
    use forcetrack_sim::metrics::MetricsBuilder;
    use forcetrack_sim::runner::RunStats;
    use forcetrack_sim::scenario::Scenario;

    use super::summary_json;

    /// `summary.json` is the metrics' keys, flattened, plus the run's identity, its 1-D
    /// reference and its verdict (what the CLI writes and Python's `run` returns).
    #[test]
    fn the_summary_holds_the_metrics_and_the_runs_identity() {
        let path = std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/assets/scenarios/fig06.toml"
        ));
        let loaded = Scenario::load(path).expect("fig06 loads");
        let metrics = MetricsBuilder::new(&loaded).finish(&RunStats {
            stop_reason: Some("interrupted".into()),
            ..RunStats::default()
        });
        let text = summary_json(&loaded, &metrics, None).expect("JSON");
        assert!(text.ends_with("}\n"));
        let v: serde_json::Value = serde_json::from_str(&text).expect("parses");
        let object = v.as_object().expect("an object");
        for key in [
            "scenario",
            "complete",
            "stop_reason",
            "physics_steps",
            "wall_time_s",
            "version",
            "scenario_file",
            "scenario_hash",
            "reference_1d",
            "verdict",
            "task_axes",
        ] {
            assert!(object.contains_key(key), "no `{key}` in {text}");
        }
        assert!(!object.contains_key("metrics"), "the metrics are flattened");
        assert_eq!(v["scenario"], "fig06");
        assert_eq!(v["complete"], false);
        assert_eq!(v["stop_reason"], "interrupted");
        assert_eq!(v["version"], env!("CARGO_PKG_VERSION"));
        assert_eq!(v["scenario_hash"], loaded.hash());
        assert!(v["reference_1d"].is_null());
        assert_eq!(v["task_axes"].as_array().map(Vec::len), Some(3));
        // fig06 is a paper scenario: an unfinished run misses its targets.
        assert_eq!(v["verdict"][0], false);
    }
}
