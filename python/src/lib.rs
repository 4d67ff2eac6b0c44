//! Python bindings of forcetrack (the module `forcetrack._forcetrack`; the package
//! `forcetrack` in `python/forcetrack/` re-exports it and adds the gymnasium environment).
//!
//! - `run`: one scenario end to end, as `forcetrack run` (the same stability refusal, the
//!   same `summary.json` keys), its time series as numpy arrays keyed by the CSV's columns;
//! - `Model`, `Sim`, `SimState` (`model.rs`): MuJoCo's split. A `Model` is a scenario loaded,
//!   checked and its loop built once; a `Sim` is one run over it (reset by cloning the
//!   model's loop), stepped `n` control periods per call, its observation in preallocated
//!   numpy arrays named as the CSV's columns, saved and restored exactly;
//! - `VecSim` (`vec.rs`): N runs of a model stepped together on Rust threads.
//!
//! Every error forcetrack reports arrives as `forcetrack.ForceTrackError` with the message the
//! CLI prints after `error: `; wrong argument types are `TypeError`s. The GIL is released
//! while Rust simulates.
//!
//! - the sweep primitives under `forcetrack.sweep` (in Python): a whole sweep on local
//!   threads, or its points planned as TOML texts, run one by one (a Ray task each) and
//!   assembled into the same `sweep.json`.

use std::path::{Path, PathBuf};

mod gang;
mod model;
mod vec;

use forcetrack::stream::run_with_metrics_observed;
use forcetrack::{report, sweep};
use forcetrack_sim::edit::{self, Edits};
use forcetrack_sim::runner::{Stepper, column_names, row_values};
use forcetrack_sim::scenario::LoadedScenario;
use numpy::{IntoPyArray, PyArray1};
use pyo3::create_exception;
use pyo3::exceptions::{PyException, PyTypeError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};

create_exception!(
    _forcetrack,
    ForceTrackError,
    PyException,
    "An error forcetrack reports: a scenario that does not load or validate, gains the \
     stability check rejects, a run that fails, a step of a run that has ended. The message \
     is the one `forcetrack` prints after `error: `."
);

/// The Python exception of an error chain, with its `{:#}` message as the CLI prints it.
pub(crate) fn py_err(e: impl Into<anyhow::Error>) -> PyErr {
    ForceTrackError::new_err(format!("{:#}", e.into()))
}

/// The name a scenario given as TOML text goes by (in errors; relative paths in it resolve
/// against the current directory).
const TEXT_SOURCE: &str = "<string>";

/// Where a scenario comes from: a file, or TOML text.
pub(crate) enum Source {
    File(PathBuf),
    Text(String),
}

/// A `str` is TOML text when it holds a newline, or an `=` and names no file; otherwise (and
/// for any `os.PathLike`) a path.
pub(crate) fn source_of(obj: &Bound<'_, PyAny>) -> PyResult<Source> {
    if let Ok(s) = obj.cast::<PyString>() {
        let s = s.to_str()?.to_string();
        let is_text = s.contains('\n') || (s.contains('=') && !Path::new(&s).exists());
        return Ok(if is_text {
            Source::Text(s)
        } else {
            Source::File(PathBuf::from(s))
        });
    }
    obj.extract::<PathBuf>().map(Source::File).map_err(|_| {
        PyTypeError::new_err("the scenario is a path (str or os.PathLike) or TOML text (str)")
    })
}

/// A Python value as a TOML value: bool, int, float, str, list/tuple of them, dict of them.
fn toml_value(key: &str, v: &Bound<'_, PyAny>) -> PyResult<toml::Value> {
    if let Ok(b) = v.cast::<PyBool>() {
        return Ok(toml::Value::Boolean(b.is_true()));
    }
    if v.is_instance_of::<PyInt>() {
        return Ok(toml::Value::Integer(v.extract::<i64>()?));
    }
    if v.is_instance_of::<PyFloat>() {
        return Ok(toml::Value::Float(v.extract::<f64>()?));
    }
    if let Ok(s) = v.cast::<PyString>() {
        return Ok(toml::Value::String(s.to_str()?.to_string()));
    }
    if v.is_instance_of::<PyList>() || v.is_instance_of::<PyTuple>() {
        let items: Vec<Bound<'_, PyAny>> = v.try_iter()?.collect::<PyResult<_>>()?;
        return items
            .iter()
            .map(|x| toml_value(key, x))
            .collect::<PyResult<Vec<_>>>()
            .map(toml::Value::Array);
    }
    if let Ok(d) = v.cast::<PyDict>() {
        let mut t = toml::Table::new();
        for (k, x) in d.iter() {
            let k: String = k.extract()?;
            let value = toml_value(&k, &x)?;
            t.insert(k, value);
        }
        return Ok(toml::Value::Table(t));
    }
    Err(PyTypeError::new_err(format!(
        "override '{key}': a bool, int, float, str, list or dict, got {}",
        v.get_type().name()?
    )))
}

/// The overrides as `(dotted key, TOML value)` pairs.
pub(crate) fn overrides_of(
    overrides: Option<&Bound<'_, PyDict>>,
) -> PyResult<Vec<(String, toml::Value)>> {
    let Some(d) = overrides else {
        return Ok(Vec::new());
    };
    d.iter()
        .map(|(k, v)| {
            let k: String = k
                .extract()
                .map_err(|_| PyTypeError::new_err("override keys are dotted str keys"))?;
            let value = toml_value(&k, &v)?;
            Ok((k, value))
        })
        .collect()
}

/// Loads a scenario as the CLI does, through the one scenario-edit function
/// ([`Edits::load`]): the overrides set on its text first (the hash is then the edited
/// text's), cut to `duration` seconds, and checked for stability unless `check` is false.
pub(crate) fn load(
    source: Source,
    overrides: Vec<(String, toml::Value)>,
    duration: Option<f64>,
    check: bool,
) -> anyhow::Result<LoadedScenario> {
    let edits = Edits {
        overrides,
        max_duration: duration,
        ..Edits::default()
    };
    let loaded = match &source {
        Source::File(path) => edits.load(edit::Source::File(path))?,
        Source::Text(text) => edits.load(edit::Source::Text {
            text,
            path: Path::new(TEXT_SOURCE),
        })?,
    };
    if check {
        forcetrack::prepare::refuse_unsafe(&loaded, loaded.path())?;
    }
    Ok(loaded)
}

/// What a run gives back, computed without the GIL.
struct Outcome {
    summary: String,
    names: Vec<String>,
    columns: Vec<Vec<f64>>,
    complete: bool,
    stop_reason: Option<String>,
}

/// The run of `forcetrack run` without its files: the rows every `log.every`-th step into
/// columns, the metrics of every row, the summary's text.
fn simulate(loaded: &LoadedScenario, mcap: Option<&Path>) -> anyhow::Result<Outcome> {
    let joints = loaded.joint_names();
    let names = column_names(&joints);
    let s = &loaded.scenario();
    let every = s.log.every.max(1);
    let rows = ((s.duration / s.physics_dt).round() as usize).div_ceil(every);
    let mut columns: Vec<Vec<f64>> = names.iter().map(|_| Vec::with_capacity(rows)).collect();
    let mut bag = mcap
        .map(|p| forcetrack::ros::McapLog::create(p, loaded))
        .transpose()?;
    let mut seen = 0usize;
    let (stats, metrics) = run_with_metrics_observed(loaded, &mut |_| {}, &mut |o| {
        if seen.is_multiple_of(every) {
            for (c, v) in columns.iter_mut().zip(row_values(o.row)) {
                c.push(v);
            }
        }
        seen += 1;
        if let Some(bag) = bag.as_mut() {
            bag.push(o)
                .map_err(|e| forcetrack_sim::SimError::Output(e.to_string()))?;
        }
        Ok(())
    })?;
    if let Some(bag) = bag {
        bag.finish()?;
    }
    let reference = report::reference(loaded);
    let summary = report::summary_json(loaded, &metrics, reference.as_ref())?;
    Ok(Outcome {
        summary,
        names,
        columns,
        complete: stats.complete,
        stop_reason: stats.stop_reason,
    })
}

/// A finished (or stopped) run: its summary and its time series.
#[pyclass(module = "forcetrack._forcetrack", frozen)]
pub struct Run {
    /// `summary.json` as a dict (exactly its keys).
    #[pyo3(get)]
    summary: Py<PyDict>,
    /// The time series: one float64 array per CSV column, keyed by the column's name.
    #[pyo3(get)]
    data: Py<PyDict>,
    /// Whether the run reached its duration.
    #[pyo3(get)]
    complete: bool,
    /// Why it stopped early (`None` when complete).
    #[pyo3(get)]
    stop_reason: Option<String>,
    /// The column names, in the CSV's order.
    #[pyo3(get)]
    columns: Vec<String>,
}

#[pymethods]
impl Run {
    /// The summary's surface metrics (`summary["surface"]`): the frame, the true normal
    /// force's error, the friction, the normal's angle error, the tilt and the path deviation
    /// in motion (`None` where undefined). Their time series are the data's surface columns
    /// (`f_normal_n`, `f_tangential_n`, `normal_error_deg`, `tilt_deg`, `path_deviation_m`, …).
    #[getter]
    fn surface<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        self.summary
            .bind(py)
            .get_item("surface")?
            .ok_or_else(|| ForceTrackError::new_err("the summary has no `surface` metrics"))
    }

    fn __repr__(&self, py: Python<'_>) -> PyResult<String> {
        let name = self
            .summary
            .bind(py)
            .get_item("scenario")?
            .map(|v| v.to_string())
            .unwrap_or_default();
        Ok(format!(
            "Run(scenario={name:?}, complete={}, rows={})",
            if self.complete { "True" } else { "False" },
            self.data
                .bind(py)
                .get_item("t_s")?
                .map_or(Ok(0), |a| a.len())?
        ))
    }
}

/// Runs a scenario as `forcetrack run` does, without writing files.
///
/// `scenario` is a path (str or os.PathLike) or TOML text. `overrides` maps dotted keys of
/// the scenario file to values (`{"controller.kf": 500.0, "task.desired_force": 30.0}`),
/// applied to its text before it is parsed. `duration` simulates only the first seconds, as
/// `--duration`. `mcap` also writes the run as an MCAP file of ROS 2 messages there, as
/// `forcetrack run --mcap` (docs/mcap.md). Refuses gains the stability check rejects (unless
/// the scenario sets `expect_unstable = true`) with the CLI's message. The GIL is released
/// while it runs.
#[pyfunction]
#[pyo3(signature = (scenario, overrides = None, *, duration = None, mcap = None))]
fn run(
    py: Python<'_>,
    scenario: &Bound<'_, PyAny>,
    overrides: Option<&Bound<'_, PyDict>>,
    duration: Option<f64>,
    mcap: Option<PathBuf>,
) -> PyResult<Run> {
    let source = source_of(scenario)?;
    let overrides = overrides_of(overrides)?;
    let out = py
        .detach(move || {
            let loaded = load(source, overrides, duration, true)?;
            simulate(&loaded, mcap.as_deref())
        })
        .map_err(py_err)?;
    let summary = py
        .import("json")?
        .call_method1("loads", (out.summary,))?
        .cast_into::<PyDict>()?
        .unbind();
    let data = PyDict::new(py);
    for (name, col) in out.names.iter().zip(out.columns) {
        data.set_item(name, col.into_pyarray(py))?;
    }
    Ok(Run {
        summary,
        data: data.unbind(),
        complete: out.complete,
        stop_reason: out.stop_reason,
        columns: out.names,
    })
}

/// A fresh float64 array of `v`.
fn array<'py>(py: Python<'py>, v: &[f64]) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, v)
}

/// The deprecated observation dict of the last row (fresh arrays, the old names): `time`,
/// `force` (3), `tool_position`, `desired_position`, `compliant_position` (3 each), `q`,
/// `x_dc` (3), `k` (NaN where undefined), `force_error`, `desired_force`, `depth`,
/// `wall_stiffness`. The new API's `Sim.data` has the CSV's names instead.
pub(crate) fn obs_dict<'py>(py: Python<'py>, stepper: &Stepper) -> PyResult<Bound<'py, PyDict>> {
    let r = stepper.row();
    let d = PyDict::new(py);
    d.set_item("time", r.t)?;
    d.set_item("force", array(py, &stepper.forces()))?;
    d.set_item("tool_position", array(py, &r.actual))?;
    d.set_item("desired_position", array(py, &r.desired))?;
    d.set_item("compliant_position", array(py, &r.compliant))?;
    d.set_item("q", array(py, &r.q))?;
    d.set_item("x_dc", array(py, &r.offset))?;
    d.set_item("k", r.stiffness.unwrap_or(f64::NAN))?;
    d.set_item("force_error", r.force_error)?;
    d.set_item("desired_force", r.desired_force)?;
    d.set_item("depth", r.depth)?;
    d.set_item("wall_stiffness", r.wall_stiffness)?;
    Ok(d)
}

/// The sweep of a sweep file (`grid` is `None`) or of a scenario file and a grid (a dict of
/// dotted key → list of values), cut to `duration` when given.
fn sweep_of(
    path: PathBuf,
    grid: Option<&Bound<'_, PyDict>>,
    metric: Option<String>,
    duration: Option<f64>,
) -> PyResult<sweep::Sweep> {
    let sw = match grid {
        None => {
            if metric.is_some() {
                return Err(PyTypeError::new_err(
                    "metric is given in the sweep file (or pass a grid with a scenario path)",
                ));
            }
            sweep::Sweep::load(&path).map_err(py_err)?
        }
        Some(g) => {
            let mut axes = Vec::with_capacity(g.len());
            for (k, values) in g.iter() {
                let key: String = k.extract()?;
                let values = match toml_value(&key, &values)? {
                    toml::Value::Array(a) => a,
                    _ => {
                        return Err(PyTypeError::new_err(format!(
                            "grid '{key}': a list of values"
                        )));
                    }
                };
                axes.push((key, values));
            }
            let metric = metric.unwrap_or_else(|| "max_force_error_motion_n".to_string());
            sweep::Sweep::from_parts(&path, axes, None, &metric).map_err(py_err)?
        }
    };
    sw.with_duration(duration).map_err(py_err)
}

/// How an output folder is opened: a fresh one, an overwrite, or a resume of its rows.
fn open_mode(resume: bool, overwrite: bool) -> PyResult<sweep::OpenMode> {
    match (resume, overwrite) {
        (true, true) => Err(PyTypeError::new_err(
            "resume and overwrite exclude each other",
        )),
        (true, false) => Ok(sweep::OpenMode::Resume),
        (false, true) => Ok(sweep::OpenMode::Overwrite),
        (false, false) => Ok(sweep::OpenMode::Fresh),
    }
}

/// Runs a sweep's every point on `jobs` local threads (0: the cores), as `forcetrack sweep`
/// does, the GIL released: the text of its `sweep.json`. With `out`, as `forcetrack sweep
/// --out` (with `--resume`, `--overwrite`, `--point-timeout`): every row fsynced into
/// `out/rows.jsonl` as it finishes, then `sweep.json` and `sweep.csv` written there.
#[pyfunction]
#[pyo3(signature = (
    path, grid = None, *, metric = None, duration = None, jobs = 0, out = None,
    resume = false, overwrite = false, point_timeout = None
))]
#[allow(clippy::too_many_arguments)]
fn _sweep_run(
    py: Python<'_>,
    path: PathBuf,
    grid: Option<&Bound<'_, PyDict>>,
    metric: Option<String>,
    duration: Option<f64>,
    jobs: usize,
    out: Option<PathBuf>,
    resume: bool,
    overwrite: bool,
    point_timeout: Option<f64>,
) -> PyResult<String> {
    let sw = sweep_of(path, grid, metric, duration)?;
    let mode = open_mode(resume, overwrite)?;
    let point_timeout = match point_timeout {
        Some(t) if t.is_finite() && t > 0.0 => Some(std::time::Duration::from_secs_f64(t)),
        Some(t) => {
            return Err(PyTypeError::new_err(format!(
                "point_timeout {t}: a positive number of seconds"
            )));
        }
        None => None,
    };
    py.detach(move || -> anyhow::Result<String> {
        let jobs = if jobs == 0 {
            sweep::default_jobs()
        } else {
            jobs
        };
        let out_json = match out {
            None if point_timeout.is_none() => {
                let points = sw.points().to_vec();
                let rows = sweep::run(&sw, &points, jobs, &|_| {})?;
                sweep::SweepOutput::new(&sw, (1, 1), rows)
            }
            None => anyhow::bail!("point_timeout needs an out folder"),
            Some(dir) => {
                let options = sweep::DirOptions {
                    jobs,
                    mode,
                    point_timeout,
                };
                sweep::run_in_dir(&sw, (1, 1), &dir, &options, &|_, _| {}, &|| false)?.output
            }
        };
        Ok(serde_json::to_string(&out_json)?)
    })
    .map_err(py_err)
}

/// An open `rows.jsonl` of a sweep driven from Python (a Ray sweep with `out`): each row
/// appended and fsynced by `push` as it arrives.
#[pyclass(module = "forcetrack._forcetrack")]
struct SweepLog {
    log: sweep::RowLog,
}

#[pymethods]
impl SweepLog {
    /// Appends one finished point's row (its JSON) and its wall time [s], fsynced before
    /// this returns.
    fn push(&mut self, py: Python<'_>, row: String, wall_s: f64) -> PyResult<()> {
        let row: sweep::SweepRow = serde_json::from_str(&row)
            .map_err(|e| PyTypeError::new_err(format!("not a sweep row: {e}")))?;
        let log = &mut self.log;
        py.detach(move || log.push(&row, wall_s)).map_err(py_err)
    }
}

/// Opens `out` for a sweep run elsewhere (Ray), as `forcetrack sweep --out` does: refuses
/// another sweep's folder, or a resume of a changed sweep (naming what changed); returns the
/// log and the rows already finished there (their JSON; none unless `resume`).
#[pyfunction]
#[pyo3(signature = (
    path, out, grid = None, *, metric = None, duration = None, jobs = 1, resume = false,
    overwrite = false
))]
#[allow(clippy::too_many_arguments)]
fn _sweep_open(
    path: PathBuf,
    out: PathBuf,
    grid: Option<&Bound<'_, PyDict>>,
    metric: Option<String>,
    duration: Option<f64>,
    jobs: usize,
    resume: bool,
    overwrite: bool,
) -> PyResult<(SweepLog, Vec<String>)> {
    let sw = sweep_of(path, grid, metric, duration)?;
    let mode = open_mode(resume, overwrite)?;
    let (log, rows) = sweep::open_output(&out, &sw, (1, 1), jobs.max(1), mode).map_err(py_err)?;
    let rows = rows
        .iter()
        .map(serde_json::to_string)
        .collect::<Result<Vec<_>, _>>()
        .map_err(py_err)?;
    Ok((SweepLog { log }, rows))
}

/// A sweep's points for workers elsewhere (Ray tasks), each checked to load: a list of
/// `(pending row JSON, scenario TOML text)`, and the base scenario's path that the texts'
/// relative paths resolve against.
#[pyfunction]
#[pyo3(signature = (path, grid = None, *, metric = None, duration = None))]
fn _sweep_plan(
    py: Python<'_>,
    path: PathBuf,
    grid: Option<&Bound<'_, PyDict>>,
    metric: Option<String>,
    duration: Option<f64>,
) -> PyResult<(Vec<(String, String)>, PathBuf)> {
    let sw = sweep_of(path, grid, metric, duration)?;
    py.detach(
        move || -> anyhow::Result<(Vec<(String, String)>, PathBuf)> {
            sw.validate(sw.points())?;
            let mut plan = Vec::with_capacity(sw.points().len());
            for p in sw.points() {
                let pending = serde_json::to_string(&sweep::SweepRow::pending(p))?;
                plan.push((pending, sw.scenario_text(p)?));
            }
            Ok((plan, sw.scenario_path().to_path_buf()))
        },
    )
    .map_err(py_err)
}

/// Runs one planned point (see `_sweep_plan`) from its scenario text: its row's JSON.
#[pyfunction]
fn _sweep_point(
    py: Python<'_>,
    pending: String,
    text: String,
    scenario_path: PathBuf,
) -> PyResult<String> {
    let pending: sweep::SweepRow = serde_json::from_str(&pending)
        .map_err(|e| PyTypeError::new_err(format!("not a pending sweep row: {e}")))?;
    py.detach(move || serde_json::to_string(&sweep::run_point_text(&text, &scenario_path, pending)))
        .map_err(py_err)
}

/// The `sweep.json` text of a sweep from rows run elsewhere (each a row's JSON, any order);
/// with `out`, also written there (`sweep.json`, `sweep.csv`, a heatmap).
#[pyfunction]
#[pyo3(signature = (path, rows, grid = None, *, metric = None, duration = None, out = None))]
fn _sweep_assemble(
    path: PathBuf,
    rows: Vec<String>,
    grid: Option<&Bound<'_, PyDict>>,
    metric: Option<String>,
    duration: Option<f64>,
    out: Option<PathBuf>,
) -> PyResult<String> {
    let sw = sweep_of(path, grid, metric, duration)?;
    let mut rows = rows
        .iter()
        .map(|r| serde_json::from_str::<sweep::SweepRow>(r))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| PyTypeError::new_err(format!("not a sweep row: {e}")))?;
    rows.sort_by_key(|r| r.point);
    let output = sweep::SweepOutput::new(&sw, (1, 1), rows);
    if let Some(dir) = out {
        output.write(&dir).map_err(py_err)?;
    }
    serde_json::to_string(&output).map_err(py_err)
}

/// The module `forcetrack._forcetrack`.
#[pymodule]
fn _forcetrack(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("ForceTrackError", m.py().get_type::<ForceTrackError>())?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_class::<Run>()?;
    m.add_class::<model::Model>()?;
    m.add_class::<model::Sim>()?;
    m.add_class::<model::SimState>()?;
    m.add_class::<vec::VecSim>()?;
    m.add_function(wrap_pyfunction!(model::_counters, m)?)?;
    m.add_function(wrap_pyfunction!(_sweep_run, m)?)?;
    m.add_function(wrap_pyfunction!(_sweep_plan, m)?)?;
    m.add_function(wrap_pyfunction!(_sweep_point, m)?)?;
    m.add_function(wrap_pyfunction!(_sweep_assemble, m)?)?;
    m.add_function(wrap_pyfunction!(_sweep_open, m)?)?;
    m.add_class::<SweepLog>()?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
