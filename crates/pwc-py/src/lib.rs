//! `pwc._pwc`: the Rust half of the Python package `pwc` (the Python half, `python/pwc/`, holds
//! the public classes, pickling and the Dask batch). Problems are parsed by the same
//! [`pwc::problem::Problem`] parser as the command line (so errors are the CLI's, raised as
//! `ValueError`), solved by [`pwc::run`] (so reports equal report.json) with the GIL released,
//! and returned as NumPy arrays (float64) and report JSON text; with an `[ensemble]` also every
//! member's trajectory (the figures per member are in the report's `ensemble` block).

use numpy::{PyArray1, PyArray2};
use pwc::kinds::{Float, Registry};
use pwc::problem::Problem;
use pwc::run::{self, Control, Simulation, Solved};
use pyo3::create_exception;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
use rayon::prelude::*;
use std::path::Path;
use std::sync::Arc;

create_exception!(
    _pwc,
    SolveError,
    PyRuntimeError,
    "A solve that failed (the CLI's exit code 1); bad input raises ValueError instead."
);

/// pwc's error as a Python exception: bad input (the CLI's exit 2) is ValueError, else SolveError.
fn py_err(e: pwc::Error) -> PyErr {
    if e.is_bad_input() {
        PyValueError::new_err(e.to_string())
    } else {
        SolveError::new_err(e.to_string())
    }
}

/// A checked problem (the parsed TOML of `pwc.Problem`).
#[pyclass(frozen, module = "pwc._pwc")]
struct RawProblem {
    inner: Problem,
}

#[pymethods]
impl RawProblem {
    /// `model.kind`.
    #[getter]
    fn kind(&self) -> String {
        self.inner.model_kind.clone()
    }
    /// The horizon (s) as parsed (a time-optimal reference replaces it by T* when solving).
    #[getter]
    fn horizon_s(&self) -> f64 {
        self.inner.horizon_s
    }
    /// The initial state (model units).
    #[getter]
    fn x0<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.inner.x0.clone())
    }
    /// `problem.switchings`, if given.
    #[getter]
    fn switchings(&self) -> Option<usize> {
        self.inner.switchings
    }
    #[getter]
    fn state_names(&self) -> Vec<String> {
        use pwc::system::System;
        self.inner
            .model
            .states()
            .into_iter()
            .map(|q| q.name)
            .collect()
    }
    #[getter]
    fn control_names(&self) -> Vec<String> {
        self.inner.control_names()
    }
}

/// Parses problem-file text; `currents` (bytes of a NetCDF file) are the float's currents when
/// `model.currents` is absent.
#[pyfunction]
#[pyo3(signature = (text, file, dir, currents=None))]
fn parse(
    py: Python<'_>,
    text: &str,
    file: &str,
    dir: &str,
    currents: Option<Vec<u8>>,
) -> PyResult<RawProblem> {
    let (text, file, dir) = (text.to_string(), file.to_string(), dir.to_string());
    py.detach(move || {
        let registry = match currents {
            None => Registry::builtin(),
            Some(b) => Registry::builtin().register(Float::with_currents_bytes(
                Arc::from(b.into_boxed_slice()),
                "xarray.Dataset",
            )),
        };
        Problem::from_str_with(&text, &file, Path::new(&dir), &registry)
    })
    .map(|inner| RawProblem { inner })
    .map_err(py_err)
}

/// A Python value (dict, list, tuple, str, bool, int, float) as TOML; `at` names it in errors.
fn to_toml(v: &Bound<'_, PyAny>, at: &str) -> PyResult<toml::Value> {
    if v.is_instance_of::<PyBool>() {
        return Ok(toml::Value::Boolean(v.extract()?));
    }
    if v.is_instance_of::<PyInt>() {
        return Ok(toml::Value::Integer(v.extract()?));
    }
    if v.is_instance_of::<PyFloat>() {
        let x: f64 = v.extract()?;
        return Ok(toml::Value::Float(x));
    }
    if v.is_instance_of::<PyString>() {
        return Ok(toml::Value::String(v.extract()?));
    }
    if let Ok(d) = v.cast::<PyDict>() {
        let mut t = toml::Table::new();
        for (k, x) in d.iter() {
            let k: String = k.extract().map_err(|_| {
                PyValueError::new_err(format!("{at}: keys must be strings, got {k}"))
            })?;
            let here = if at.is_empty() {
                k.clone()
            } else {
                format!("{at}.{k}")
            };
            if x.is_none() {
                continue;
            }
            t.insert(k, to_toml(&x, &here)?);
        }
        return Ok(toml::Value::Table(t));
    }
    if v.is_instance_of::<PyList>() || v.is_instance_of::<PyTuple>() {
        let mut a = vec![];
        for (i, x) in v.try_iter()?.enumerate() {
            a.push(to_toml(&x?, &format!("{at}[{i}]"))?);
        }
        return Ok(toml::Value::Array(a));
    }
    Err(PyValueError::new_err(format!(
        "{at}: {} values cannot go into a problem (numbers, strings, lists, dicts)",
        v.get_type().name()?
    )))
}

/// A dict of sections (`{"model": {...}, "problem": {...}}`) as problem-file text.
#[pyfunction]
fn toml_text(table: &Bound<'_, PyDict>) -> PyResult<String> {
    match to_toml(table.as_any(), "")? {
        toml::Value::Table(t) => {
            toml::to_string(&t).map_err(|e| PyValueError::new_err(e.to_string()))
        }
        _ => unreachable!("a dict is a table"),
    }
}

/// A trajectory's step points (s) and states.
type Track = (Vec<f64>, Vec<Vec<f64>>);

/// What a result carries to Python, computed without the GIL.
struct Payload {
    report: String,
    switching_times: Vec<f64>,
    values: Vec<Vec<f64>>,
    final_state: Vec<f64>,
    t: Vec<f64>,
    x: Vec<Vec<f64>>,
    /// With an `[ensemble]`: every member's trajectory under the ensemble schedule (or the given
    /// one) and, for a solve, under the nominal member's schedule.
    ensemble: Option<(Vec<Track>, Option<Vec<Track>>)>,
}

/// Every member's trajectory under one schedule.
fn tracks(ev: &pwc::ensemble::Evaluation) -> Vec<Track> {
    ev.members
        .iter()
        .map(|o| (o.trajectory.t.clone(), o.trajectory.x.clone()))
        .collect()
}

impl Payload {
    fn of_solved(s: &Solved) -> Payload {
        let sol = &s.solution;
        Payload {
            report: s.report_json().to_string(),
            switching_times: sol.pwc.switching_times.clone(),
            values: sol.pwc.values.clone(),
            final_state: sol.final_state.clone(),
            t: sol.trajectory.t.clone(),
            x: sol.trajectory.x.clone(),
            ensemble: s
                .ensemble
                .as_ref()
                .map(|e| (tracks(&e.robust), e.nominal_schedule.as_ref().map(tracks))),
        }
    }

    fn into_py(self, py: Python<'_>) -> PyResult<Py<PyDict>> {
        let d = PyDict::new(py);
        let arr2 = |v: &[Vec<f64>], cols: usize| -> PyResult<Bound<'_, PyArray2<f64>>> {
            if v.is_empty() {
                return Ok(PyArray2::zeros(py, [0, cols], false));
            }
            PyArray2::from_vec2(py, v).map_err(|e| PyRuntimeError::new_err(e.to_string()))
        };
        d.set_item("report", self.report)?;
        d.set_item(
            "switching_times",
            PyArray1::from_vec(py, self.switching_times),
        )?;
        let m = self.values.first().map_or(0, |v| v.len());
        d.set_item("values", arr2(&self.values, m)?)?;
        let n = self.final_state.len();
        d.set_item("final_state", PyArray1::from_vec(py, self.final_state))?;
        d.set_item("t", PyArray1::from_vec(py, self.t))?;
        d.set_item("x", arr2(&self.x, n)?)?;
        if let Some((robust, nominal)) = self.ensemble {
            let list = |ts: Vec<Track>| -> PyResult<Bound<'_, PyList>> {
                let items = ts
                    .into_iter()
                    .map(|(t, x)| Ok((PyArray1::from_vec(py, t), arr2(&x, n)?)))
                    .collect::<PyResult<Vec<_>>>()?;
                PyList::new(py, items)
            };
            d.set_item("ensemble_trajectories", list(robust)?)?;
            d.set_item(
                "nominal_ensemble_trajectories",
                nominal.map(list).transpose()?,
            )?;
        }
        Ok(d.unbind())
    }
}

fn solve_one(p: &Problem, switchings: Option<usize>) -> pwc::Result<Payload> {
    run::solve_problem(p, switchings, &|_| {}, &|_| {}).map(|s| Payload::of_solved(&s))
}

/// Solves a problem (GIL released): a dict of report JSON text and arrays.
#[pyfunction]
#[pyo3(signature = (problem, switchings=None))]
fn solve(py: Python<'_>, problem: &RawProblem, switchings: Option<usize>) -> PyResult<Py<PyDict>> {
    let p = &problem.inner;
    let (r, seconds) = py.detach(|| {
        let clock = std::time::Instant::now();
        let r = solve_one(p, switchings);
        (r, clock.elapsed().as_secs_f64())
    });
    let d = r.map_err(py_err)?.into_py(py)?;
    // The time spent in Rust (s), for the overhead benchmark (bench/overhead.py).
    d.bind(py).set_item("rust_seconds", seconds)?;
    Ok(d)
}

/// Simulates a given control (switching times in s, sigma + 1 rows of values); evaluated against
/// the reference when the problem has one.
#[pyfunction]
fn simulate(
    py: Python<'_>,
    problem: &RawProblem,
    switching_times: Vec<f64>,
    values: Vec<Vec<f64>>,
) -> PyResult<Py<PyDict>> {
    let p = &problem.inner;
    let r = py.detach(|| {
        let c = Control::Pwc {
            switching_times,
            values,
        };
        run::simulate_problem(p, &c, &|_| {}).map(|s| match s {
            Simulation::Evaluated(s) => Payload::of_solved(&s),
            Simulation::Plain(s) => Payload {
                report: s.report.to_string(),
                switching_times: s.pwc.switching_times.clone(),
                values: s.pwc.values.clone(),
                final_state: s.trajectory.final_state().to_vec(),
                t: s.trajectory.t.clone(),
                x: s.trajectory.x.clone(),
                ensemble: None,
            },
        })
    });
    r.map_err(py_err)?.into_py(py)
}

/// One solve per count (in parallel, GIL released): (sweep JSON text, [(sigma, dict or error
/// text)]).
#[pyfunction]
fn sweep(
    py: Python<'_>,
    problem: &RawProblem,
    switchings: Vec<usize>,
) -> PyResult<(String, Vec<(usize, Py<PyAny>)>)> {
    let p = &problem.inner;
    let swept = py
        .detach(|| run::sweep_problem(p, &switchings, &|_| {}, &|_| {}))
        .map_err(py_err)?;
    let mut out = vec![];
    for (s, r) in &swept.results {
        let item: Py<PyAny> = match r {
            Ok((sol, rep)) => {
                let payload = Payload {
                    report: serde_json::to_string(rep).expect("a report serialises"),
                    switching_times: sol.pwc.switching_times.clone(),
                    values: sol.pwc.values.clone(),
                    final_state: sol.final_state.clone(),
                    t: sol.trajectory.t.clone(),
                    x: sol.trajectory.x.clone(),
                    ensemble: None,
                };
                payload.into_py(py)?.into_any()
            }
            Err(e) => PyString::new(py, &e.to_string()).into_any().unbind(),
        };
        out.push((*s, item));
    }
    Ok((swept.json().to_string(), out))
}

/// Solves many problems in parallel (rayon, GIL released); per problem (True, dict) or
/// (False, (exception class name, message)), in order.
#[pyfunction]
fn solve_many(
    py: Python<'_>,
    problems: Vec<PyRef<'_, RawProblem>>,
    switchings: Vec<Option<usize>>,
) -> PyResult<Vec<(bool, Py<PyAny>)>> {
    if switchings.len() != problems.len() {
        return Err(PyValueError::new_err(
            "switchings: one entry (or None) per problem",
        ));
    }
    let ps: Vec<&Problem> = problems.iter().map(|p| &p.inner).collect();
    let results: Vec<pwc::Result<Payload>> = py.detach(|| {
        ps.par_iter()
            .zip(switchings.par_iter())
            .map(|(p, s)| solve_one(p, *s))
            .collect()
    });
    results
        .into_iter()
        .map(|r| match r {
            Ok(p) => Ok((true, p.into_py(py)?.into_any())),
            Err(e) => {
                let kind = if e.is_bad_input() {
                    "ValueError"
                } else {
                    "SolveError"
                };
                let t = PyTuple::new(py, [kind.to_string(), e.to_string()])?;
                Ok((false, t.into_any().unbind()))
            }
        })
        .collect()
}

/// The jobs of a batch manifest (`pwc batch`'s): [(problem text, file, dir, params JSON)].
#[pyfunction]
fn manifest_jobs(path: &str) -> PyResult<Vec<(String, String, String, String)>> {
    let m = pwc::batch::Manifest::load(Path::new(path)).map_err(py_err)?;
    m.jobs
        .iter()
        .map(|j| {
            Ok((
                j.problem_text().map_err(py_err)?,
                j.file.display().to_string(),
                j.dir().display().to_string(),
                serde_json::to_string(&j.params).expect("TOML values serialise"),
            ))
        })
        .collect()
}

#[pymodule]
fn _pwc(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<RawProblem>()?;
    m.add("SolveError", m.py().get_type::<SolveError>())?;
    m.add_function(wrap_pyfunction!(parse, m)?)?;
    m.add_function(wrap_pyfunction!(toml_text, m)?)?;
    m.add_function(wrap_pyfunction!(solve, m)?)?;
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_function(wrap_pyfunction!(sweep, m)?)?;
    m.add_function(wrap_pyfunction!(solve_many, m)?)?;
    m.add_function(wrap_pyfunction!(manifest_jobs, m)?)?;
    Ok(())
}
