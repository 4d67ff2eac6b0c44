//! The MuJoCo-shaped API: a [`Model`] (the scenario loaded, checked and its loop built once,
//! immutable, shared) and a [`Sim`] (one run's state over it: `reset` clones the model's loop
//! at `t = 0`, no parse and no IK), with observations in preallocated numpy arrays named as
//! the CSV's columns, and exact save points ([`SimState`]).

use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};

use forcetrack_sim::runner::{StepOutcome, Stepper, column_names, row_values};
use forcetrack_sim::scenario::LoadedScenario;
use numpy::{PyArray1, PyArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyString};

use crate::{ForceTrackError, Source, load, obs_dict, overrides_of, py_err, source_of};

/// Models loaded (parsed, start pose solved, checked) and loops built from scratch
/// (`Stepper::new`/`with_sensor_seed`) by `Model`, `Sim` and `VecSim` in this process: what
/// `_counters()` reports, for tests that a reset does neither.
pub(crate) static LOADS: AtomicUsize = AtomicUsize::new(0);
pub(crate) static BUILDS: AtomicUsize = AtomicUsize::new(0);

/// The immutable part of a simulation, shared by every `Sim` and `VecSim` made from it.
pub(crate) struct ModelInner {
    pub(crate) loaded: LoadedScenario,
    /// The loop at `t = 0` with the scenario's sensor seed, never stepped: cloned per reset.
    initial: Stepper,
    pub(crate) columns: Vec<String>,
}

impl ModelInner {
    fn new(
        source: Source,
        overrides: Vec<(String, toml::Value)>,
        duration: Option<f64>,
    ) -> anyhow::Result<Self> {
        LOADS.fetch_add(1, Ordering::Relaxed);
        let loaded = load(source, overrides, duration, true)?;
        BUILDS.fetch_add(1, Ordering::Relaxed);
        let initial = Stepper::new(&loaded)?;
        let columns = column_names(&loaded.joint_names());
        Ok(Self {
            loaded,
            initial,
            columns,
        })
    }

    /// A run at `t = 0`: the model's loop cloned, its sensor reseeded with `seed` (only an
    /// identified payload, identified on the seeded sensor, needs the loop rebuilt).
    pub(crate) fn fresh(&self, seed: Option<u64>) -> forcetrack_sim::Result<Stepper> {
        let mut stepper = self.initial.clone();
        if let Some(seed) = seed
            && stepper.reseed_sensor(seed).is_err()
        {
            BUILDS.fetch_add(1, Ordering::Relaxed);
            return Stepper::with_sensor_seed(&self.loaded, seed);
        }
        Ok(stepper)
    }
}

/// A scenario loaded once: parsed (with its overrides), the robot and the wall built, the
/// start pose solved by IK, the stability check passed, the loop built at `t = 0`. Immutable;
/// any number of `Sim`s and `VecSim`s share it.
#[pyclass(module = "forcetrack._forcetrack", frozen)]
pub struct Model {
    pub(crate) inner: Arc<ModelInner>,
}

impl Model {
    fn build(
        py: Python<'_>,
        source: Source,
        overrides: Option<&Bound<'_, PyDict>>,
        duration: Option<f64>,
    ) -> PyResult<Self> {
        let overrides = overrides_of(overrides)?;
        let inner = py
            .detach(move || ModelInner::new(source, overrides, duration))
            .map_err(py_err)?;
        Ok(Self {
            inner: Arc::new(inner),
        })
    }
}

#[pymethods]
impl Model {
    /// Loads a scenario file; `overrides` maps dotted keys to values (as for `run`),
    /// `duration` keeps only the first seconds.
    #[staticmethod]
    #[pyo3(signature = (path, overrides = None, *, duration = None))]
    fn from_file(
        py: Python<'_>,
        path: std::path::PathBuf,
        overrides: Option<&Bound<'_, PyDict>>,
        duration: Option<f64>,
    ) -> PyResult<Self> {
        Self::build(py, Source::File(path), overrides, duration)
    }

    /// Loads a scenario from TOML text (relative paths in it resolve against the current
    /// directory); `overrides` and `duration` as in `from_file`.
    #[staticmethod]
    #[pyo3(signature = (text, overrides = None, *, duration = None))]
    fn from_string(
        py: Python<'_>,
        text: String,
        overrides: Option<&Bound<'_, PyDict>>,
        duration: Option<f64>,
    ) -> PyResult<Self> {
        Self::build(py, Source::Text(text), overrides, duration)
    }

    /// The observation's names, in order: the CSV's columns (`run.csv`, `Run.data`).
    #[getter]
    fn columns(&self) -> Vec<String> {
        self.inner.columns.clone()
    }

    /// The scenario's name.
    #[getter]
    fn name(&self) -> String {
        self.inner.loaded.scenario().name.clone()
    }

    /// The physics step \[s\].
    #[getter]
    fn physics_dt(&self) -> f64 {
        self.inner.loaded.scenario().physics_dt
    }

    /// The control period \[s\].
    #[getter]
    fn control_period(&self) -> f64 {
        self.inner.loaded.scenario().control_period
    }

    /// The scenario's duration \[s\] (after `duration=`).
    #[getter]
    fn duration(&self) -> f64 {
        self.inner.loaded.scenario().duration
    }

    /// The desired force `f_d` \[N\].
    #[getter]
    fn desired_force(&self) -> f64 {
        self.inner.loaded.scenario().task.desired_force
    }

    /// The joint names.
    #[getter]
    fn joint_names(&self) -> Vec<String> {
        self.inner.loaded.joint_names()
    }

    /// Control periods in the scenario's duration (the last one may be short).
    #[getter]
    fn periods(&self) -> usize {
        self.inner
            .initial
            .total_steps()
            .div_ceil(self.inner.initial.steps_per_period())
    }

    /// The force axis's nominal target impedance `(mass, damping, stiffness)`.
    #[getter]
    fn force_impedance(&self) -> (f64, f64, f64) {
        let i = self.inner.initial.force_impedance();
        (i.mass, i.damping, i.stiffness)
    }

    fn __repr__(&self) -> String {
        format!(
            "Model(scenario={:?}, columns={})",
            self.inner.loaded.scenario().name,
            self.inner.columns.len()
        )
    }
}

/// `offset` as three floats (x_dc on the task axes, m).
pub(crate) fn check_offset(offset: Option<Vec<f64>>) -> PyResult<Option<[f64; 3]>> {
    offset
        .map(|o| {
            <[f64; 3]>::try_from(o.as_slice()).map_err(|_| {
                PyTypeError::new_err(format!(
                    "offset: three floats (x_dc on the task axes, m), got {}",
                    o.len()
                ))
            })
        })
        .transpose()
}

/// Up to `n` control periods of `stepper` with `offset`, stopping where the run ends.
pub(crate) fn periods(
    stepper: &mut Stepper,
    n: usize,
    offset: Option<[f64; 3]>,
) -> forcetrack_sim::Result<()> {
    for _ in 0..n {
        if stepper.step_period(offset)? != StepOutcome::Running {
            break;
        }
    }
    Ok(())
}

/// A read-only view of `a` (what Python is handed; the owner writes through `a`).
pub(crate) fn read_only<'py>(a: &Bound<'py, PyAny>) -> PyResult<Bound<'py, PyAny>> {
    let v = a.call_method0("view")?;
    v.getattr("flags")?.setattr("writeable", false)?;
    Ok(v)
}

/// `names` → `view[..., i]` (0-d for a row, a column for a matrix), as a read-only mapping.
pub(crate) fn named_views<'py>(
    py: Python<'py>,
    view: &Bound<'py, PyAny>,
    names: &[String],
) -> PyResult<Bound<'py, PyAny>> {
    let d = PyDict::new(py);
    let ellipsis = py.Ellipsis();
    for (i, name) in names.iter().enumerate() {
        d.set_item(name, view.get_item((ellipsis.clone_ref(py), i))?)?;
    }
    py.import("types")?.getattr("MappingProxyType")?.call1((d,))
}

/// An exact save point of a `Sim`: its whole loop (the arm's Rapier world included), opaque.
/// `Sim.set_state` continues from it bit for bit.
#[pyclass(module = "forcetrack._forcetrack", frozen)]
pub struct SimState {
    model: Arc<ModelInner>,
    stepper: Stepper,
    seed: Option<u64>,
}

#[pymethods]
impl SimState {
    /// The simulated time of the save point \[s\].
    #[getter]
    fn time(&self) -> f64 {
        self.stepper.time()
    }

    fn __repr__(&self) -> String {
        format!("SimState(time={})", self.stepper.time())
    }
}

/// One run of a `Model`: the closed loop's state and its observation.
///
/// `Sim(model)`; `reset(seed=None)` back to `t = 0` (no parse, no IK: the model's loop
/// cloned); `step(n=1, offset=None)` runs `n` control periods (the GIL released over all
/// of them). The observation after each call is in preallocated arrays updated in place:
/// `row` (float64, the CSV's columns in order, `Model.columns`) and `data` (a read-only
/// mapping of column name → 0-d view into `row`). Copy what you keep (`sim.row.copy()`).
///
/// Deprecated form: `Sim(scenario, overrides=None, *, duration=None)` loads a model itself
/// and keeps the old return values: `reset`/`step`/`step_physics` return the `obs` dict.
#[pyclass(module = "forcetrack._forcetrack")]
pub struct Sim {
    model: Arc<ModelInner>,
    stepper: Stepper,
    seed: Option<u64>,
    buf: Py<PyArray1<f64>>,
    row: Py<PyAny>,
    data: Py<PyAny>,
    legacy: bool,
}

impl Sim {
    pub(crate) fn over(py: Python<'_>, model: Arc<ModelInner>, legacy: bool) -> PyResult<Self> {
        let stepper = model.fresh(None).map_err(py_err)?;
        let buf = PyArray1::<f64>::zeros(py, model.columns.len(), false);
        let row = read_only(buf.as_any())?;
        let data = named_views(py, &row, &model.columns)?;
        let sim = Self {
            model,
            stepper,
            seed: None,
            buf: buf.unbind(),
            row: row.unbind(),
            data: data.unbind(),
            legacy,
        };
        sim.write_row(py)?;
        Ok(sim)
    }

    /// The last logged row into `row`, in place.
    fn write_row(&self, py: Python<'_>) -> PyResult<()> {
        let buf = self.buf.bind(py);
        let mut w = buf
            .try_readwrite()
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        let dst = w
            .as_slice_mut()
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        for (d, v) in dst.iter_mut().zip(row_values(self.stepper.row())) {
            *d = v;
        }
        Ok(())
    }

    /// What a call returns: the legacy `obs` dict, or `None`.
    fn answer(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        self.write_row(py)?;
        if self.legacy {
            Ok(obs_dict(py, &self.stepper)?.into_any().unbind())
        } else {
            Ok(py.None())
        }
    }
}

#[pymethods]
impl Sim {
    #[new]
    #[pyo3(signature = (model, overrides = None, *, duration = None))]
    fn new(
        py: Python<'_>,
        model: &Bound<'_, PyAny>,
        overrides: Option<&Bound<'_, PyDict>>,
        duration: Option<f64>,
    ) -> PyResult<Self> {
        if let Ok(m) = model.cast::<Model>() {
            if overrides.is_some() || duration.is_some() {
                return Err(PyTypeError::new_err(
                    "Sim(model): overrides and duration belong to Model.from_file/from_string",
                ));
            }
            return Self::over(py, Arc::clone(&m.get().inner), false);
        }
        if !model.is_instance_of::<PyString>() && model.extract::<std::path::PathBuf>().is_err() {
            return Err(PyTypeError::new_err(
                "Sim(model): a forcetrack.Model (or, deprecated, a scenario path or TOML text)",
            ));
        }
        let warnings = py.import("warnings")?;
        warnings.call_method1(
            "warn",
            (
                "Sim(scenario, ...) is deprecated: use Sim(Model.from_file(path)); its step() returns None and the observation is sim.data (the CSV's names)",
                py.get_type::<pyo3::exceptions::PyDeprecationWarning>(),
                2,
            ),
        )?;
        let m = Model::build(py, source_of(model)?, overrides, duration)?;
        Self::over(py, m.inner, true)
    }

    /// Back to `t = 0` (the model's loop cloned: no parse, no IK); `seed` (an int ≥ 0) seeds
    /// the sensor noise instead of the scenario's, kept for later resets until another is
    /// given. Returns `None` (the deprecated form: the `obs` dict).
    #[pyo3(signature = (seed = None))]
    fn reset(&mut self, py: Python<'_>, seed: Option<u64>) -> PyResult<Py<PyAny>> {
        if seed.is_some() {
            self.seed = seed;
        }
        let (model, seed) = (&self.model, self.seed);
        self.stepper = py.detach(|| model.fresh(seed)).map_err(py_err)?;
        self.answer(py)
    }

    /// `n` control periods (fewer where the run ends), the GIL released over all of them;
    /// `offset`, three floats \[m\], replaces the built-in controller's offsets `x_dc` for
    /// them. Raises `ForceTrackError` when called after the run has ended.
    #[pyo3(signature = (n = 1, offset = None))]
    fn step(&mut self, py: Python<'_>, n: usize, offset: Option<Vec<f64>>) -> PyResult<Py<PyAny>> {
        let offset = check_offset(offset)?;
        let stepper = &mut self.stepper;
        py.detach(|| periods(stepper, n, offset)).map_err(py_err)?;
        self.answer(py)
    }

    /// One physics step (`offset` as in `step`).
    #[pyo3(signature = (offset = None))]
    fn step_physics(&mut self, py: Python<'_>, offset: Option<Vec<f64>>) -> PyResult<Py<PyAny>> {
        let offset = check_offset(offset)?;
        let stepper = &mut self.stepper;
        py.detach(|| stepper.step_physics(offset)).map_err(py_err)?;
        self.answer(py)
    }

    /// An exact save point (`set_state` continues from it bit for bit).
    fn state(&self) -> SimState {
        SimState {
            model: Arc::clone(&self.model),
            stepper: self.stepper.clone(),
            seed: self.seed,
        }
    }

    /// Restores a save point of a `Sim` of the same model.
    fn set_state(&mut self, py: Python<'_>, state: &SimState) -> PyResult<()> {
        if !Arc::ptr_eq(&state.model, &self.model) {
            return Err(ForceTrackError::new_err(
                "set_state: the state is of another model",
            ));
        }
        self.stepper = state.stepper.clone();
        self.seed = state.seed;
        self.write_row(py)
    }

    /// The model this run is of.
    #[getter]
    fn model(&self) -> Model {
        Model {
            inner: Arc::clone(&self.model),
        }
    }

    /// The last logged row (float64, `Model.columns` in order), updated in place, read-only.
    #[getter]
    fn row(&self, py: Python<'_>) -> Py<PyAny> {
        self.row.clone_ref(py)
    }

    /// Column name → 0-d view into `row` (`float(sim.data["f_n"])`), read-only.
    #[getter]
    fn data(&self, py: Python<'_>) -> Py<PyAny> {
        self.data.clone_ref(py)
    }

    /// The observation's names (`Model.columns`).
    #[getter]
    fn columns(&self) -> Vec<String> {
        self.model.columns.clone()
    }

    /// Sets the force axis's target stiffness `k0` \[N/m\] and damping `b` \[N·s/m\] from the
    /// next control tick on (the filter's state kept).
    fn set_force_impedance(&mut self, stiffness: f64, damping: f64) -> PyResult<()> {
        self.stepper
            .set_force_impedance(stiffness, damping)
            .map_err(py_err)
    }

    /// The force axis's target impedance in force, `(mass, damping, stiffness)`.
    #[getter]
    fn force_impedance(&self) -> (f64, f64, f64) {
        let i = self.stepper.force_impedance();
        (i.mass, i.damping, i.stiffness)
    }

    /// Deprecated: the observation as a dict of fresh arrays with the old names (`time`,
    /// `force`, `tool_position`, `desired_position`, `compliant_position`, `q`, `x_dc`, `k`,
    /// `force_error`, `desired_force`, `depth`, `wall_stiffness`); use `data`.
    #[getter]
    fn obs<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        obs_dict(py, &self.stepper)
    }

    /// Whether the run has ended (complete or stopped): step no further, reset.
    #[getter]
    fn done(&self) -> bool {
        self.stepper.done()
    }

    /// Whether the run reached the scenario's duration without a stop.
    #[getter]
    fn complete(&self) -> bool {
        self.stepper.complete()
    }

    /// The simulated time reached \[s\] (whole physics steps taken × dt).
    #[getter]
    fn time(&self) -> f64 {
        self.stepper.time()
    }

    /// Why the run stopped (the watchdog's message, as in a summary), or `None`.
    #[getter]
    fn stop_reason(&self) -> Option<String> {
        self.stepper.stop_reason().map(str::to_string)
    }

    /// The physics step \[s\].
    #[getter]
    fn physics_dt(&self) -> f64 {
        self.model.loaded.scenario().physics_dt
    }

    /// The control period \[s\].
    #[getter]
    fn control_period(&self) -> f64 {
        self.model.loaded.scenario().control_period
    }

    /// The scenario's duration \[s\].
    #[getter]
    fn duration(&self) -> f64 {
        self.model.loaded.scenario().duration
    }

    /// The desired force `f_d` \[N\].
    #[getter]
    fn desired_force(&self) -> f64 {
        self.model.loaded.scenario().task.desired_force
    }

    /// The scenario's name.
    #[getter]
    fn name(&self) -> String {
        self.model.loaded.scenario().name.clone()
    }

    /// The joint names.
    #[getter]
    fn joint_names(&self) -> Vec<String> {
        self.stepper.joint_names()
    }

    /// The sensor-noise seed of the last `reset(seed=...)`, or `None` (the scenario's).
    #[getter]
    fn seed(&self) -> Option<u64> {
        self.seed
    }

    fn __repr__(&self) -> String {
        format!(
            "Sim(scenario={:?}, time={}, done={})",
            self.model.loaded.scenario().name,
            self.stepper.time(),
            if self.stepper.done() { "True" } else { "False" }
        )
    }
}

/// `(models loaded, loops built from scratch)` by the Model/Sim/VecSim API in this process
/// (for tests: a reset does neither).
#[pyfunction]
pub fn _counters() -> (usize, usize) {
    (
        LOADS.load(Ordering::Relaxed),
        BUILDS.load(Ordering::Relaxed),
    )
}
