//! [`VecSim`]: N runs of one `Model` stepped together, on Rust threads, per call.

use std::sync::Arc;

use forcetrack_sim::runner::row_values;
use numpy::{
    PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;

use crate::gang::{Action, Env, Gang};
use crate::model::{Model, ModelInner, named_views, read_only};
use crate::py_err;

/// `num_envs` runs of one model, stepped together on `threads` threads per call (0: the
/// machine's cores; 1: the calling thread only), the GIL released: the calling thread and
/// `threads − 1` persistent workers, each stepping a contiguous share of the envs (see
/// `gang.rs`: the workers spin about a millisecond after a call before they park).
///
/// Observations, updated in place after every call: `rows` (float64, `(num_envs, columns)`,
/// `Model.columns` in order), `data` (column name → `(num_envs,)` view), `done` and
/// `complete` (bool, `(num_envs,)`). All read-only; copy what you keep.
///
/// Ended runs: `step` leaves an env whose run has ended as it is (`done` stays true) until
/// `reset(mask=...)` — or, with `autoreset=True`, the next `step` resets it instead of
/// stepping it (gymnasium's next-step auto-reset): its row is then the new episode's first,
/// its sensor seed the next of a SplitMix64 sequence from its last seed.
#[pyclass(module = "forcetrack._forcetrack")]
pub struct VecSim {
    model: Arc<ModelInner>,
    gang: Gang,
    autoreset: bool,
    buf: Py<PyArray2<f64>>,
    flags: Py<PyArray2<bool>>,
    rows: Py<PyAny>,
    data: Py<PyAny>,
    done: Py<PyAny>,
    complete: Py<PyAny>,
}

impl VecSim {
    /// `rows`, `done` and `complete` from the loops, in place.
    fn write(&self, py: Python<'_>) -> PyResult<()> {
        let err = |e: numpy::BorrowError| PyValueError::new_err(e.to_string());
        let buf = self.buf.bind(py);
        let mut w = buf.try_readwrite().map_err(err)?;
        let dst = w
            .as_slice_mut()
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        let width = self.model.columns.len();
        let mut chunks = dst.chunks_mut(width);
        self.gang.for_each(|_, env| {
            if let Some(chunk) = chunks.next() {
                for (d, v) in chunk.iter_mut().zip(row_values(env.stepper.row())) {
                    *d = v;
                }
            }
        });
        let flags = self.flags.bind(py);
        let mut f = flags.try_readwrite().map_err(err)?;
        let f = f
            .as_slice_mut()
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        let n = self.gang.len();
        self.gang.for_each(|i, env| {
            f[i] = env.stepper.done();
            f[n + i] = env.stepper.complete();
        });
        Ok(())
    }

    /// The per-env mask (default all), checked.
    fn mask(&self, mask: Option<PyReadonlyArray1<'_, bool>>) -> PyResult<Vec<bool>> {
        match mask {
            None => Ok(vec![true; self.gang.len()]),
            Some(m) => {
                let m = m
                    .as_slice()
                    .map_err(|e| PyValueError::new_err(e.to_string()))?;
                if m.len() != self.gang.len() {
                    return Err(PyValueError::new_err(format!(
                        "mask: {} bools, got {}",
                        self.gang.len(),
                        m.len()
                    )));
                }
                Ok(m.to_vec())
            }
        }
    }

    /// Applies `actions` (one per env) on the gang's threads, the GIL released.
    fn run(&mut self, py: Python<'_>, actions: Vec<Action>, n: usize) -> PyResult<()> {
        let gang = &mut self.gang;
        py.detach(|| gang.run(&actions, n)).map_err(py_err)?;
        self.write(py)
    }
}

/// A `(num_envs, width)` float64 matrix as rows.
fn rows_of<const W: usize>(
    a: Option<PyReadonlyArray2<'_, f64>>,
    n: usize,
    what: &str,
) -> PyResult<Option<Vec<[f64; W]>>> {
    let Some(a) = a else { return Ok(None) };
    if a.shape() != [n, W] {
        return Err(PyValueError::new_err(format!(
            "{what}: shape ({n}, {W}), got {:?}",
            a.shape()
        )));
    }
    let a = a.as_array();
    Ok(Some(
        a.rows()
            .into_iter()
            .map(|r| std::array::from_fn(|j| r[j]))
            .collect(),
    ))
}

#[pymethods]
impl VecSim {
    #[new]
    #[pyo3(signature = (model, num_envs, threads = 0, *, autoreset = false))]
    fn new(
        py: Python<'_>,
        model: &Model,
        num_envs: usize,
        threads: usize,
        autoreset: bool,
    ) -> PyResult<Self> {
        if num_envs == 0 {
            return Err(PyValueError::new_err("num_envs: at least 1"));
        }
        let model = Arc::clone(&model.inner);
        let threads = if threads == 0 {
            std::thread::available_parallelism().map_or(1, |n| n.get())
        } else {
            threads
        };
        let envs = (0..num_envs)
            .map(|_| {
                Ok(Env {
                    stepper: model.fresh(None)?,
                    seed: None,
                })
            })
            .collect::<forcetrack_sim::Result<Vec<_>>>()
            .map_err(py_err)?;
        let gang = Gang::new(Arc::clone(&model), envs, threads)
            .map_err(|e| PyTypeError::new_err(format!("threads: {e}")))?;
        let buf = PyArray2::<f64>::zeros(py, [num_envs, model.columns.len()], false);
        let flags = PyArray2::<bool>::zeros(py, [2, num_envs], false);
        let rows = read_only(buf.as_any())?;
        let data = named_views(py, &rows, &model.columns)?;
        let flags_view = read_only(flags.as_any())?;
        let done = flags_view.get_item(0)?;
        let complete = flags_view.get_item(1)?;
        let v = Self {
            model,
            gang,
            autoreset,
            buf: buf.unbind(),
            flags: flags.unbind(),
            rows: rows.unbind(),
            data: data.unbind(),
            done: done.unbind(),
            complete: complete.unbind(),
        };
        v.write(py)?;
        Ok(v)
    }

    /// Back to `t = 0` (the model's loop cloned), every env or those of `mask`; `seeds`, one
    /// int (or `None`: the env's last) per env, seeds their sensor noise.
    #[pyo3(signature = (seeds = None, mask = None))]
    fn reset(
        &mut self,
        py: Python<'_>,
        seeds: Option<Vec<Option<u64>>>,
        mask: Option<PyReadonlyArray1<'_, bool>>,
    ) -> PyResult<()> {
        let mask = self.mask(mask)?;
        if let Some(s) = &seeds
            && s.len() != self.gang.len()
        {
            return Err(PyValueError::new_err(format!(
                "seeds: {} (int or None), got {}",
                self.gang.len(),
                s.len()
            )));
        }
        let model = &*self.model;
        let gang = &mut self.gang;
        py.detach(|| {
            gang.for_each_mut(|i, env| {
                if !mask[i] {
                    return Ok(());
                }
                if let Some(Some(s)) = seeds.as_ref().map(|s| s[i]) {
                    env.seed = Some(s);
                }
                env.stepper = model.fresh(env.seed)?;
                Ok::<(), forcetrack_sim::SimError>(())
            })
        })
        .map_err(py_err)?;
        self.write(py)
    }

    /// `n` control periods of every env (of `mask`) whose run goes on; `offsets`
    /// (`(num_envs, 3)`, m) replace the built-in offsets `x_dc`, `impedance` (`(num_envs, 2)`:
    /// stiffness N/m, damping N·s/m) sets each force axis's target impedance first. Ended
    /// runs: see the class (auto-reset).
    #[pyo3(signature = (n = 1, offsets = None, impedance = None, mask = None))]
    fn step(
        &mut self,
        py: Python<'_>,
        n: usize,
        offsets: Option<PyReadonlyArray2<'_, f64>>,
        impedance: Option<PyReadonlyArray2<'_, f64>>,
        mask: Option<PyReadonlyArray1<'_, bool>>,
    ) -> PyResult<()> {
        let count = self.gang.len();
        let offsets = rows_of::<3>(offsets, count, "offsets")?;
        let impedance = rows_of::<2>(impedance, count, "impedance")?;
        let mask = self.mask(mask)?;
        let mut done = Vec::with_capacity(count);
        self.gang.for_each(|_, e| done.push(e.stepper.done()));
        let actions = (0..count)
            .map(|i| Action {
                step: mask[i],
                reset: mask[i] && self.autoreset && done[i],
                offset: offsets.as_ref().map(|o| o[i]),
                impedance: impedance.as_ref().map(|m| (m[i][0], m[i][1])),
            })
            .collect();
        self.run(py, actions, n)
    }

    /// The rows (float64, `(num_envs, columns)`), updated in place, read-only.
    #[getter]
    fn rows(&self, py: Python<'_>) -> Py<PyAny> {
        self.rows.clone_ref(py)
    }

    /// Column name → `(num_envs,)` view into `rows`.
    #[getter]
    fn data(&self, py: Python<'_>) -> Py<PyAny> {
        self.data.clone_ref(py)
    }

    /// Whether each env's run has ended (bool, `(num_envs,)`), updated in place.
    #[getter]
    fn done(&self, py: Python<'_>) -> Py<PyAny> {
        self.done.clone_ref(py)
    }

    /// Whether each env's run reached its duration without a stop.
    #[getter]
    fn complete(&self, py: Python<'_>) -> Py<PyAny> {
        self.complete.clone_ref(py)
    }

    /// Each env's stop reason, or `None`.
    #[getter]
    fn stop_reasons(&self) -> Vec<Option<String>> {
        let mut out = Vec::with_capacity(self.gang.len());
        self.gang
            .for_each(|_, e| out.push(e.stepper.stop_reason().map(str::to_string)));
        out
    }

    /// Each env's simulated time \[s\].
    #[getter]
    fn times<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        let mut out = Vec::with_capacity(self.gang.len());
        self.gang.for_each(|_, e| out.push(e.stepper.time()));
        PyArray1::from_vec(py, out)
    }

    /// Each env's sensor seed (`None`: the scenario's).
    #[getter]
    fn seeds(&self) -> Vec<Option<u64>> {
        let mut out = Vec::with_capacity(self.gang.len());
        self.gang.for_each(|_, e| out.push(e.seed));
        out
    }

    /// The number of envs.
    #[getter]
    fn num_envs(&self) -> usize {
        self.gang.len()
    }

    /// The threads a call steps on (1: the calling thread).
    #[getter]
    fn threads(&self) -> usize {
        self.gang.threads()
    }

    /// The model.
    #[getter]
    fn model(&self) -> Model {
        Model {
            inner: Arc::clone(&self.model),
        }
    }

    fn __len__(&self) -> usize {
        self.gang.len()
    }
}
