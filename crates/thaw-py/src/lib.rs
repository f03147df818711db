//! `thaw` for Python: a thin pyo3 layer over the `thaw` library. Scenes are parsed and
//! checked by the library's parser, simulations are the library's `Simulation`, and
//! `thaw.run` writes a run through the same library calls as `thaw run` (see
//! `docs/python.md`). Nothing here computes physics or formats output.

use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2};
use pyo3::create_exception;
use pyo3::exceptions::{PyKeyboardInterrupt, PyOSError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;
use thaw::output::checkpoint::{self, CheckpointError};
use thaw::output::{self as out, OutputOptions, RunWriter};
use thaw::run::{RunControl, RunEnd, RunError, run_to_end_with};
use thaw::scene::{self, BUILTIN_SCENES};
use thaw::simulation::{DEFAULT_MAX_PARTICLES, SLIVER};
use thaw::stats::{FrameStats, STATS_COLUMNS};
use thaw::{OutputError, SetupOptions};

create_exception!(
    thaw,
    SceneError,
    PyValueError,
    "A scene that thaw refuses: its text is the message `thaw run` prints (file, key, value, \
     what would be valid)."
);
create_exception!(
    thaw,
    SimulationError,
    PyRuntimeError,
    "A simulation that became unstable; the message names the particle, the quantity and the \
     likely cause."
);
create_exception!(
    thaw,
    OutputError_,
    PyOSError,
    "An output file or checkpoint that could not be written or read."
);

/// An error and its causes, `: `-separated, leaving out a cause the text already holds
/// (as `thaw` prints errors).
fn describe(e: &(dyn std::error::Error + 'static)) -> String {
    let mut text = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        let part = c.to_string();
        if !text.contains(&part) {
            text.push_str(": ");
            text.push_str(&part);
        }
        cause = c.source();
    }
    text
}

fn scene_err(e: thaw::SceneError) -> PyErr {
    SceneError::new_err(describe(&e))
}

fn sim_err(e: thaw::SimError) -> PyErr {
    use thaw::SimError as S;
    match e {
        S::Scene(s) => scene_err(s),
        // The scene's values are at fault, as `thaw run` says with exit code 2.
        e @ (S::TooManyParticles { .. } | S::TimeStep(_)) => SceneError::new_err(describe(&e)),
        e @ S::Unstable(_) => SimulationError::new_err(describe(&e)),
    }
}

fn output_err(e: OutputError) -> PyErr {
    OutputError_::new_err(describe(&e))
}

fn checkpoint_err(e: CheckpointError) -> PyErr {
    OutputError_::new_err(describe(&e))
}

fn run_err(e: RunError) -> PyErr {
    match e {
        RunError::Sim(s) => sim_err(s),
        RunError::Output(o) => output_err(o),
    }
}

/// A thread pool of `threads` workers, or none for rayon's global pool (all cores).
fn thread_pool(threads: Option<usize>) -> PyResult<Option<Arc<rayon::ThreadPool>>> {
    match threads {
        None => Ok(None),
        Some(0) => Err(PyValueError::new_err("threads must be at least 1")),
        Some(n) => rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .map(|p| Some(Arc::new(p)))
            .map_err(|e| PyRuntimeError::new_err(format!("cannot start the thread pool: {e}"))),
    }
}

/// Run `work` without the GIL, on a thread of its own (inside `pool` when given), while
/// this thread checks for signals every 20 ms: on one (Ctrl-C's KeyboardInterrupt) `stop`
/// is set, for `work` to end at its next safe point, and the signal's exception is
/// returned beside `work`'s result.
fn detached<T: Send>(
    py: Python<'_>,
    pool: Option<&rayon::ThreadPool>,
    stop: &AtomicBool,
    work: impl FnOnce() -> T + Send,
) -> (T, Option<PyErr>) {
    py.detach(|| {
        std::thread::scope(|s| {
            let handle = s.spawn(|| match pool {
                Some(p) => p.install(work),
                None => work(),
            });
            let mut signal = None;
            while !handle.is_finished() {
                std::thread::sleep(Duration::from_millis(20));
                if signal.is_none()
                    && let Err(e) = Python::attach(|py| py.check_signals())
                {
                    signal = Some(e);
                    stop.store(true, Ordering::SeqCst);
                }
            }
            match handle.join() {
                Ok(r) => (r, signal),
                Err(panic) => std::panic::resume_unwind(panic),
            }
        })
    })
}

/// A scene: parsed, defaults filled in and checked, as `thaw run` reads it.
#[pyclass(module = "thaw", name = "Scene", frozen)]
#[derive(Clone)]
struct PyScene {
    inner: scene::Scene,
}

/// A Python value as TOML, for [`PyScene::from_dict`]; `key` names it in errors.
fn to_toml(v: &Bound<'_, PyAny>, key: &str, origin: &str) -> PyResult<toml::Value> {
    let bad = |what: String| {
        scene_err(thaw::SceneError::Parse {
            origin: origin.to_string(),
            message: format!("key `{key}`: {what}"),
        })
    };
    if v.is_instance_of::<PyBool>() {
        return Ok(toml::Value::Boolean(v.extract()?));
    }
    if v.is_instance_of::<PyInt>() {
        return v
            .extract::<i64>()
            .map(toml::Value::Integer)
            .map_err(|_| bad(format!("{v} does not fit a 64-bit integer")));
    }
    if v.is_instance_of::<PyFloat>() {
        return Ok(toml::Value::Float(v.extract()?));
    }
    if v.is_instance_of::<PyString>() {
        return Ok(toml::Value::String(v.extract()?));
    }
    if let Ok(d) = v.cast::<PyDict>() {
        let mut t = toml::Table::new();
        for (k, item) in d.iter() {
            let Ok(name) = k.extract::<String>() else {
                return Err(bad(format!("the key {k} is not a string")));
            };
            let sub = if key.is_empty() {
                name.clone()
            } else {
                format!("{key}.{name}")
            };
            t.insert(name, to_toml(&item, &sub, origin)?);
        }
        return Ok(toml::Value::Table(t));
    }
    if v.is_instance_of::<PyList>() || v.is_instance_of::<PyTuple>() {
        let mut a = Vec::new();
        for (i, item) in v.try_iter()?.enumerate() {
            a.push(to_toml(&item?, &format!("{key}[{i}]"), origin)?);
        }
        return Ok(toml::Value::Array(a));
    }
    // numpy arrays and scalars: their Python equivalents.
    if v.hasattr("dtype")? && v.hasattr("tolist")? {
        return to_toml(&v.call_method0("tolist")?, key, origin);
    }
    if v.is_none() {
        return Err(bad(
            "None is not a scene value; leave the key out for its default".into(),
        ));
    }
    Err(bad(format!(
        "a {} is not a scene value (expected a number, string, bool, list or dict)",
        v.get_type().name()?
    )))
}

/// A TOML value as Python.
fn from_toml<'py>(py: Python<'py>, v: &toml::Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match v {
        toml::Value::String(s) => s.into_pyobject(py)?.into_any(),
        toml::Value::Integer(i) => i.into_pyobject(py)?.into_any(),
        toml::Value::Float(f) => f.into_pyobject(py)?.into_any(),
        toml::Value::Boolean(b) => PyBool::new(py, *b).to_owned().into_any(),
        toml::Value::Datetime(d) => d.to_string().into_pyobject(py)?.into_any(),
        toml::Value::Array(a) => {
            let l = PyList::empty(py);
            for x in a {
                l.append(from_toml(py, x)?)?;
            }
            l.into_any()
        }
        toml::Value::Table(t) => {
            let d = PyDict::new(py);
            for (k, x) in t {
                d.set_item(k, from_toml(py, x)?)?;
            }
            d.into_any()
        }
    })
}

#[pymethods]
impl PyScene {
    /// Parse scene TOML text. `origin` names it in error messages; relative mesh paths
    /// start at `base_dir` (default: the current directory).
    #[staticmethod]
    #[pyo3(signature = (text, origin = "<string>", base_dir = None))]
    fn from_toml(text: &str, origin: &str, base_dir: Option<PathBuf>) -> PyResult<PyScene> {
        let base = base_dir.unwrap_or_else(|| PathBuf::from("."));
        scene::parse_scene_str(text, origin, &base)
            .map(|inner| PyScene { inner })
            .map_err(scene_err)
    }

    /// A scene from a dict with the keys of a scene file (`{"format": 1, "simulation":
    /// {...}, "objects": [{...}]}`), read by the same parser as a file.
    #[staticmethod]
    #[pyo3(signature = (d, origin = "<dict>", base_dir = None))]
    fn from_dict(
        d: &Bound<'_, PyDict>,
        origin: &str,
        base_dir: Option<PathBuf>,
    ) -> PyResult<PyScene> {
        let value = to_toml(d.as_any(), "", origin)?;
        let text = toml::to_string(&value).map_err(|e| {
            scene_err(thaw::SceneError::Parse {
                origin: origin.to_string(),
                message: format!("cannot be written as TOML: {e}"),
            })
        })?;
        PyScene::from_toml(&text, origin, base_dir)
    }

    /// Read a scene file.
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<PyScene> {
        load_scene(path)
    }

    /// A built-in scene by name (`thaw scenes` lists them).
    #[staticmethod]
    fn builtin(name: &str) -> PyResult<PyScene> {
        builtin_scene(name)
    }

    /// Where the scene came from: a path, `builtin:NAME`, or the origin given.
    #[getter]
    fn origin(&self) -> String {
        self.inner.origin.clone()
    }

    /// The scene as TOML with every default written out (as the run's `scene.toml`).
    fn to_toml(&self) -> String {
        self.inner.to_toml()
    }

    /// The scene as a dict with every default filled in: edit it and pass it to
    /// `Scene.from_dict` (a parameter sweep, say).
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let table: toml::Table = toml::from_str(&self.inner.to_toml())
            .map_err(|e| PyRuntimeError::new_err(format!("cannot read the scene back: {e}")))?;
        from_toml(py, &toml::Value::Table(table))
    }

    fn __repr__(&self) -> String {
        format!(
            "thaw.Scene({:?}, {} objects)",
            self.inner.origin,
            self.inner.file.objects.len()
        )
    }
}

/// Read a scene file.
#[pyfunction]
fn load_scene(path: PathBuf) -> PyResult<PyScene> {
    scene::parse_scene_file(&path)
        .map(|inner| PyScene { inner })
        .map_err(scene_err)
}

/// A built-in scene by name.
#[pyfunction]
fn builtin_scene(name: &str) -> PyResult<PyScene> {
    scene::builtin_scene(name)
        .map(|inner| PyScene { inner })
        .map_err(scene_err)
}

/// The built-in scenes: a list of (name, description).
#[pyfunction]
fn builtin_scenes() -> Vec<(&'static str, &'static str)> {
    BUILTIN_SCENES.iter().map(|(n, d, _)| (*n, *d)).collect()
}

/// A `Scene`, or a path or built-in name as `thaw run` takes them (a name that is no file
/// is a built-in scene's).
fn scene_arg(obj: &Bound<'_, PyAny>) -> PyResult<scene::Scene> {
    if let Ok(s) = obj.cast::<PyScene>() {
        return Ok(s.get().inner.clone());
    }
    let Ok(path) = obj.extract::<PathBuf>() else {
        return Err(pyo3::exceptions::PyTypeError::new_err(format!(
            "scene must be a thaw.Scene, a path or a built-in scene's name, not {}",
            obj.get_type().name()?
        )));
    };
    let text = path.to_string_lossy().into_owned();
    let builtin = BUILTIN_SCENES.iter().any(|(n, _, _)| *n == text);
    if builtin && !path.is_file() {
        return scene::builtin_scene(&text).map_err(scene_err);
    }
    scene::parse_scene_file(&path).map_err(scene_err)
}

/// A statistics row as a dict with the `stats.csv` column names (ints and floats as in
/// the file, which writes floats to round-trip).
fn stats_dict<'py>(py: Python<'py>, st: &FrameStats) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (name, text) in STATS_COLUMNS.iter().zip(st.values()) {
        match text.parse::<i64>() {
            Ok(i) => d.set_item(*name, i)?,
            Err(_) => d.set_item(*name, text.parse::<f64>().unwrap_or(f64::NAN))?,
        }
    }
    Ok(d)
}

fn vec3_array<'py>(py: Python<'py>, v: &[glam::DVec3]) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let flat: Vec<f64> = v.iter().flat_map(|p| p.to_array()).collect();
    Array2::from_shape_vec((v.len(), 3), flat)
        .map(|a| a.into_pyarray(py))
        .map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

/// A running simulation of a scene, advanced from Python.
#[pyclass(module = "thaw", name = "Simulation")]
struct PySimulation {
    sim: thaw::Simulation,
    pool: Option<Arc<rayon::ThreadPool>>,
}

/// One step of the run loop towards `target` (the next frame time): a step of at most
/// the time left, and the clock set to `target` once a rounding error short of it.
/// True when `target` is reached.
fn step_towards(sim: &mut thaw::Simulation, target: f64) -> Result<bool, thaw::SimError> {
    let remaining = target - sim.time;
    if remaining <= SLIVER * target.max(1.0) {
        sim.time = target;
        return Ok(true);
    }
    sim.step(remaining)?;
    let remaining = target - sim.time;
    if remaining <= SLIVER * target.max(1.0) {
        sim.time = target;
        return Ok(true);
    }
    Ok(false)
}

#[pymethods]
impl PySimulation {
    /// Voxelise `scene` (a `Scene`, a scene file's path or a built-in name) into particles.
    /// `threads`: worker threads (default: all cores).
    #[new]
    #[pyo3(signature = (scene, threads = None, max_particles = DEFAULT_MAX_PARTICLES))]
    fn new(
        py: Python<'_>,
        scene: &Bound<'_, PyAny>,
        threads: Option<usize>,
        max_particles: u64,
    ) -> PyResult<PySimulation> {
        let scene = scene_arg(scene)?;
        let pool = thread_pool(threads)?;
        let make = || -> Result<thaw::Simulation, thaw::SimError> {
            let sim = thaw::Simulation::new(scene, &SetupOptions { max_particles })?;
            sim.check_time_step()?;
            Ok(sim)
        };
        let sim = py
            .detach(|| match &pool {
                Some(p) => p.install(make),
                None => make(),
            })
            .map_err(sim_err)?;
        Ok(PySimulation { sim, pool })
    }

    /// Take one step of the run loop: at most up to the next frame time (and at most
    /// `max_dt` s when given). Returns the simulated time after it, s.
    #[pyo3(signature = (max_dt = None))]
    fn step(&mut self, py: Python<'_>, max_dt: Option<f64>) -> PyResult<f64> {
        let rate = self.sim.scene.file.simulation.frame_rate;
        let next_frame = ((self.sim.time * rate + 1e-9).floor() + 1.0) / rate;
        let pool = self.pool.clone();
        let sim = &mut self.sim;
        let mut work = move || -> Result<(), thaw::SimError> {
            match max_dt {
                Some(dt) if sim.time + dt < next_frame => sim.step(dt).map(|_| ()),
                _ => step_towards(sim, next_frame).map(|_| ()),
            }
        };
        py.detach(|| match pool.as_deref() {
            Some(p) => p.install(work),
            None => work(),
        })
        .map_err(sim_err)?;
        Ok(self.sim.time)
    }

    /// Advance to simulated time `t` (s), stepping as `thaw run` does between frames (so
    /// that the state at each frame time equals the run's frame). The GIL is released
    /// meanwhile; Ctrl-C stops after the current step and raises KeyboardInterrupt.
    fn advance_to(&mut self, py: Python<'_>, t: f64) -> PyResult<f64> {
        if !t.is_finite() || t < self.sim.time {
            return Err(PyValueError::new_err(format!(
                "cannot advance to t = {t} s: the simulation is at t = {} s",
                self.sim.time
            )));
        }
        let rate = self.sim.scene.file.simulation.frame_rate;
        let stop = AtomicBool::new(false);
        let pool = self.pool.clone();
        let sim = &mut self.sim;
        let stop_ref = &stop;
        let (result, signal) = detached(py, pool.as_deref(), &stop, move || {
            // Frame times up to t, then t itself, as run loop targets.
            loop {
                let frame = (sim.time * rate + 1e-9).floor() + 1.0;
                let target = (frame / rate).min(t);
                loop {
                    if stop_ref.load(Ordering::SeqCst) {
                        return Ok(());
                    }
                    if step_towards(sim, target)? {
                        break;
                    }
                }
                if target >= t {
                    return Ok(());
                }
            }
        });
        if let Some(e) = signal {
            return Err(e);
        }
        result.map_err(sim_err)?;
        Ok(self.sim.time)
    }

    /// Simulated (mechanical) time, s.
    #[getter]
    fn time(&self) -> f64 {
        self.sim.time
    }

    /// Thermal time `thermal_time_scale * time`, s.
    #[getter]
    fn thermal_time(&self) -> f64 {
        self.sim.time * self.sim.scene.file.simulation.thermal_time_scale
    }

    /// Steps taken since t = 0.
    #[getter]
    fn steps(&self) -> u64 {
        self.sim.steps
    }

    /// Number of particles (it drops when particles leave the domain).
    #[getter]
    fn particle_count(&self) -> usize {
        self.sim.particles.len()
    }

    fn __len__(&self) -> usize {
        self.sim.particles.len()
    }

    /// The scene this simulation runs.
    #[getter]
    fn scene(&self) -> PyScene {
        PyScene {
            inner: self.sim.scene.clone(),
        }
    }

    /// The frame rate of the scene, frames per second.
    #[getter]
    fn frame_rate(&self) -> f64 {
        self.sim.scene.file.simulation.frame_rate
    }

    /// The scene's duration, s.
    #[getter]
    fn duration(&self) -> f64 {
        self.sim.scene.file.simulation.duration
    }

    /// Warnings about the scene found while setting it up (as `thaw run` prints them).
    #[getter]
    fn warnings(&self) -> Vec<String> {
        self.sim.warnings.clone()
    }

    /// Positions, m: a new (n, 3) float64 array.
    #[getter]
    fn positions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        vec3_array(py, &self.sim.particles.position)
    }

    /// Velocities, m/s: a new (n, 3) float64 array.
    #[getter]
    fn velocities<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        vec3_array(py, &self.sim.particles.velocity)
    }

    /// Temperatures, K: (n,) float64.
    #[getter]
    fn temperature<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.sim.particles.temperature)
    }

    /// Melted fractions, 0 to 1: (n,) float64.
    #[getter]
    fn beta<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.sim.particles.beta)
    }

    /// Phases: (n,) uint8, 0 ice, 1 snow, 2 water, 3 rigid (as in the PLY frames).
    #[getter]
    fn phase<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<u8>> {
        let v: Vec<u8> = self.sim.particles.phase.iter().map(|p| *p as u8).collect();
        v.into_pyarray(py)
    }

    /// Rigid body of each particle, -1 for none: (n,) int32.
    #[getter]
    fn body<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i32>> {
        PyArray1::from_slice(py, &self.sim.particles.body)
    }

    /// Masses, kg: (n,) float64.
    #[getter]
    fn mass<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.sim.particles.mass)
    }

    /// SPH densities, kg/m^3: (n,) float64.
    #[getter]
    fn density<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.sim.particles.density)
    }

    /// Stable particle identities (the index at creation): (n,) uint32.
    #[getter]
    fn id<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<u32>> {
        PyArray1::from_slice(py, &self.sim.particles.id)
    }

    /// Scene object each particle came from (index into the scene's objects): (n,) uint32.
    #[getter]
    fn object<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<u32>> {
        PyArray1::from_slice(py, &self.sim.particles.object)
    }

    /// The current row of statistics, keyed by the `stats.csv` column names. `frame`
    /// fills the `frame` column (default: the frame number of the current time).
    #[pyo3(signature = (frame = None))]
    fn stats<'py>(&self, py: Python<'py>, frame: Option<u64>) -> PyResult<Bound<'py, PyDict>> {
        let rate = self.sim.scene.file.simulation.frame_rate;
        let frame = frame.unwrap_or_else(|| (self.sim.time * rate + 1e-9).floor() as u64);
        stats_dict(py, &self.sim.stats(frame))
    }

    /// Set the temperatures (K) of the particles at `indices` (a scalar `values` for all
    /// of them), checked as an object's `temperature` in a scene file; all or none are set.
    fn set_temperature(&mut self, indices: Vec<usize>, values: &Bound<'_, PyAny>) -> PyResult<()> {
        let values: Vec<f64> = match values.extract::<f64>() {
            Ok(v) => vec![v; indices.len()],
            Err(_) => values.extract()?,
        };
        thaw::coupling::set_temperatures(&mut self.sim, &indices, &values).map_err(scene_err)
    }

    /// Set the velocities (m/s) of the particles at `indices` (`values`: (k, 3), or one
    /// 3-vector for all), checked as an object's `velocity` in a scene file; all or none.
    fn set_velocity(&mut self, indices: Vec<usize>, values: &Bound<'_, PyAny>) -> PyResult<()> {
        let values: Vec<[f64; 3]> = match values.extract::<Vec<[f64; 3]>>() {
            Ok(v) => v,
            Err(e) => match values.extract::<[f64; 3]>() {
                Ok(v) => vec![v; indices.len()],
                Err(_) => return Err(e),
            },
        };
        thaw::coupling::set_velocities(&mut self.sim, &indices, &values).map_err(scene_err)
    }

    fn __repr__(&self) -> String {
        format!(
            "thaw.Simulation({:?}, {} particles, t = {} s)",
            self.sim.scene.origin,
            self.sim.particles.len(),
            self.sim.time
        )
    }
}

fn warn(py: Python<'_>, message: &str) -> PyResult<()> {
    py.import("warnings")?.call_method1(
        "warn",
        (message, py.get_type::<pyo3::exceptions::PyUserWarning>(), 2),
    )?;
    Ok(())
}

/// Run a scene as `thaw run` does, writing frames, `stats.csv`, `scene.toml`, checkpoints,
/// `run.json` and (unless `preview` is false) `preview.png`/`preview.gif` into
/// `output_dir`; returns the `run.json` dict.
#[pyfunction]
#[pyo3(signature = (scene, output_dir, preview = true, threads = None, progress = None,
    resume = false, *, vtk = false, checkpoint_every = None, force = false,
    max_particles = DEFAULT_MAX_PARTICLES))]
#[allow(clippy::too_many_arguments)]
fn run<'py>(
    py: Python<'py>,
    scene: &Bound<'py, PyAny>,
    output_dir: PathBuf,
    preview: bool,
    threads: Option<usize>,
    progress: Option<Py<PyAny>>,
    resume: bool,
    vtk: bool,
    checkpoint_every: Option<u64>,
    force: bool,
    max_particles: u64,
) -> PyResult<Bound<'py, PyAny>> {
    let scene = scene_arg(scene)?;
    let pool = thread_pool(threads)?;
    let dir = output_dir;
    let started = std::time::Instant::now();
    let setup = || -> Result<thaw::Simulation, thaw::SimError> {
        let sim = thaw::Simulation::new(scene, &SetupOptions { max_particles })?;
        Ok(sim)
    };
    let mut sim = py
        .detach(|| match pool.as_deref() {
            Some(p) => p.install(setup),
            None => setup(),
        })
        .map_err(sim_err)?;
    for w in &sim.warnings {
        warn(py, w)?;
    }
    sim.check_time_step().map_err(sim_err)?;
    let s = &sim.scene.file.simulation;
    let checkpoint_every = checkpoint_every.unwrap_or(s.checkpoint_every);
    if checkpoint_every == 0 {
        return Err(PyValueError::new_err("checkpoint_every must be at least 1"));
    }
    let mut writer = if resume {
        let state = checkpoint::read(&dir, &sim.scene).map_err(checkpoint_err)?;
        let writer_state = sim.restore(state).map_err(checkpoint_err)?;
        // Frame 0 always enters particles.pvd when VTK output is on: keep the run's choice.
        let vtk_before = !writer_state.pvd.is_empty();
        if vtk_before != vtk {
            warn(
                py,
                &format!(
                    "the run in {} was started {} vtk output; resuming it the same way",
                    dir.display(),
                    if vtk_before { "with" } else { "without" }
                ),
            )?;
        }
        let options = OutputOptions {
            vtk: vtk_before,
            ..OutputOptions::default()
        };
        RunWriter::resume(&dir, options, writer_state).map_err(output_err)?
    } else {
        if !force {
            out::check_output_dir(&dir, &sim.scene).map_err(output_err)?;
        }
        let stale = dir.join(checkpoint::CHECKPOINT_FILE);
        match std::fs::remove_file(&stale) {
            Err(e)
                if !matches!(
                    e.kind(),
                    std::io::ErrorKind::NotFound | std::io::ErrorKind::NotADirectory
                ) =>
            {
                return Err(OutputError_::new_err(format!(
                    "cannot remove the old {}: {e}",
                    stale.display()
                )));
            }
            _ => {}
        }
        let options = OutputOptions {
            vtk,
            ..OutputOptions::default()
        };
        RunWriter::create(&dir, &sim, options).map_err(output_err)?
    };
    let stop = AtomicBool::new(false);
    let control = RunControl {
        checkpoint_every,
        stop: Some(&stop),
    };
    // The first error raised by the progress callback: it stops the run like Ctrl-C.
    let mut callback_error: Option<PyErr> = None;
    let mut first_loss: Option<String> = None;
    let (result, signal) = {
        let sim = &mut sim;
        let writer = &mut writer;
        let callback_error = &mut callback_error;
        let first_loss = &mut first_loss;
        let stop_ref = &stop;
        let progress = progress.as_ref();
        let control = &control;
        detached(py, pool.as_deref(), &stop, move || {
            let threads = rayon::current_num_threads();
            let mut lost_reported = sim.retired.count();
            let r = run_to_end_with(sim, writer, control, |sim, st, frames| {
                if lost_reported == 0 && st.lost_particles > 0 {
                    lost_reported = st.lost_particles;
                    if first_loss.is_none() {
                        *first_loss = sim
                            .retired
                            .describe(&sim.domain, |o| sim.scene.object_name(o))
                            .map(|m| {
                                format!(
                                    "at frame {}: {m}; stats.csv counts them in \
                                     lost_particles, lost_mass and lost_energy",
                                    st.frame
                                )
                            });
                    }
                }
                if let Some(cb) = progress
                    && callback_error.is_none()
                {
                    Python::attach(|py| {
                        let called = stats_dict(py, st)
                            .and_then(|d| cb.call1(py, (st.frame, frames, d)).map(|_| ()));
                        if let Err(e) = called {
                            *callback_error = Some(e);
                            stop_ref.store(true, Ordering::SeqCst);
                        }
                    });
                }
            });
            (r, threads)
        })
    };
    let (result, threads) = result;
    if let Some(m) = &first_loss {
        warn(py, m)?;
    }
    let end = result.map_err(|e| {
        let mut err = run_err(e);
        if let Some(t) = writer.checkpoint_time() {
            let note = format!(
                "{} frames are complete and {} holds the state at t = {t} s; once the files \
                 can be written, continue with thaw.run(..., resume=True)",
                writer.frames(),
                dir.join(checkpoint::CHECKPOINT_FILE).display()
            );
            if err.is_instance_of::<OutputError_>(py) {
                err = OutputError_::new_err(format!("{}; {note}", err.value(py)));
            }
        }
        err
    })?;
    if let RunEnd::Stopped { frames } = end {
        let saved = format!(
            "interrupted at t = {} s after {frames} frames; the state is saved in {}; \
             continue with thaw.run(..., resume=True)",
            sim.time,
            dir.join(checkpoint::CHECKPOINT_FILE).display()
        );
        if let Some(e) = callback_error {
            let cause = PyRuntimeError::new_err(saved);
            e.set_cause(py, Some(cause));
            return Err(e);
        }
        let _ = signal;
        return Err(PyKeyboardInterrupt::new_err(saved));
    }
    // A signal that came as the last frame was written: the run is complete; raise it
    // after writing run.json.
    let wall = started.elapsed().as_secs_f64();
    let info = thaw::run::run_info(&sim, writer.frames(), wall, threads);
    writer.finish(&info).map_err(output_err)?;
    if let Some(m) = sim
        .retired
        .describe(&sim.domain, |o| sim.scene.object_name(o))
    {
        warn(py, &format!("in all, {m}"))?;
    }
    if preview {
        let options = thaw::render::PreviewOptions::default();
        let pictures = py.detach(|| match pool.as_deref() {
            Some(p) => p.install(|| thaw::render::write_preview(&dir, &options)),
            None => thaw::render::write_preview(&dir, &options),
        });
        match pictures {
            Ok(p) => {
                for w in &p.warnings {
                    warn(py, w)?;
                }
            }
            // The run's data is complete; a missing picture is worth a warning.
            Err(e) => warn(py, &format!("no preview pictures: {}", describe(&e)))?,
        }
    }
    if let Some(e) = signal {
        return Err(e);
    }
    json_to_py(py, &info)
}

fn json_to_py<'py>(py: Python<'py>, v: &serde_json::Value) -> PyResult<Bound<'py, PyAny>> {
    py.import("json")?.call_method1("loads", (v.to_string(),))
}

/// A run directory's file: `name` inside `path` when `path` is a directory.
fn in_run(path: &Path, name: &str) -> PathBuf {
    if path.is_dir() {
        path.join(name)
    } else {
        path.to_path_buf()
    }
}

/// Read a frame (`frames/particles_NNNNN.ply`, or any binary PLY thaw wrote): a dict of
/// numpy arrays, one per vertex property, plus `positions` and `velocities` (n, 3).
#[pyfunction]
fn read_frame<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyDict>> {
    let table = py
        .detach(|| thaw::output::ply::read_ply(&path))
        .map_err(output_err)?;
    let d = PyDict::new(py);
    let n = table.count;
    let mut names: Vec<&String> = table.columns.keys().collect();
    names.sort();
    for name in names {
        let col = &table.columns[name];
        match name.as_str() {
            "phase" => d.set_item(
                name,
                col.iter()
                    .map(|&x| x as u8)
                    .collect::<Vec<_>>()
                    .into_pyarray(py),
            )?,
            "body" | "object" => d.set_item(
                name,
                col.iter()
                    .map(|&x| x as i32)
                    .collect::<Vec<_>>()
                    .into_pyarray(py),
            )?,
            "id" => d.set_item(
                name,
                col.iter()
                    .map(|&x| x as u32)
                    .collect::<Vec<_>>()
                    .into_pyarray(py),
            )?,
            _ => d.set_item(name, PyArray1::from_slice(py, col))?,
        }
    }
    for (key, [a, b, c]) in [
        ("positions", ["x", "y", "z"]),
        ("velocities", ["vx", "vy", "vz"]),
    ] {
        if let (Some(x), Some(y), Some(z)) = (table.get(a), table.get(b), table.get(c)) {
            let flat: Vec<f64> = (0..n).flat_map(|i| [x[i], y[i], z[i]]).collect();
            let arr = Array2::from_shape_vec((n, 3), flat)
                .map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
            d.set_item(key, arr.into_pyarray(py))?;
        }
    }
    d.set_item("comments", table.comments.clone())?;
    Ok(d)
}

/// Read a run's `stats.csv` (`run_dir` or the file itself): a dict of numpy columns,
/// int64 for counts and float64 for the rest.
#[pyfunction]
fn read_stats<'py>(py: Python<'py>, run_dir: PathBuf) -> PyResult<Bound<'py, PyDict>> {
    let path = in_run(&run_dir, "stats.csv");
    let text = std::fs::read_to_string(&path).map_err(|e| {
        OutputError_::new_err(describe(&OutputError::Read {
            path: path.clone(),
            source: e,
        }))
    })?;
    let mut lines = text.lines();
    let bad = |m: String| {
        OutputError_::new_err(describe(&OutputError::Format {
            path: path.clone(),
            message: m,
        }))
    };
    let header: Vec<&str> = lines
        .next()
        .ok_or_else(|| bad("empty file; expected a header line".into()))?
        .split(',')
        .collect();
    let mut cols: Vec<Vec<&str>> = vec![Vec::new(); header.len()];
    for (k, line) in lines.enumerate() {
        let cells: Vec<&str> = line.split(',').collect();
        if cells.len() != header.len() {
            return Err(bad(format!(
                "line {} has {} values; the header has {}",
                k + 2,
                cells.len(),
                header.len()
            )));
        }
        for (c, v) in cols.iter_mut().zip(cells) {
            c.push(v);
        }
    }
    let d = PyDict::new(py);
    for (name, col) in header.iter().zip(&cols) {
        if let Ok(ints) = col
            .iter()
            .map(|v| v.parse::<i64>())
            .collect::<Result<Vec<_>, _>>()
        {
            d.set_item(*name, ints.into_pyarray(py))?;
        } else {
            let floats = col
                .iter()
                .map(|v| v.parse::<f64>())
                .collect::<Result<Vec<_>, _>>()
                .map_err(|_| bad(format!("column {name} holds a value that is not a number")))?;
            d.set_item(*name, floats.into_pyarray(py))?;
        }
    }
    Ok(d)
}

/// Read a run's `run.json` (`run_dir` or the file itself) as a dict.
#[pyfunction]
fn read_run_info<'py>(py: Python<'py>, run_dir: PathBuf) -> PyResult<Bound<'py, PyAny>> {
    let path = in_run(&run_dir, "run.json");
    let text = std::fs::read_to_string(&path).map_err(|e| {
        OutputError_::new_err(describe(&OutputError::Read {
            path: path.clone(),
            source: e,
        }))
    })?;
    py.import("json")?.call_method1("loads", (text,))
}

/// The path of frame `n` in a run directory: `run_dir/frames/particles_NNNNN.ply`.
#[pyfunction]
fn frame_path(run_dir: PathBuf, n: u64) -> PathBuf {
    run_dir.join("frames").join(out::frame_file_name(n, "ply"))
}

/// thaw: particle-based simulation of ice and snow melting into water.
#[pymodule]
#[pyo3(name = "thaw")]
fn thaw_py(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("__version__", thaw::VERSION)?;
    m.add("SceneError", py.get_type::<SceneError>())?;
    m.add("SimulationError", py.get_type::<SimulationError>())?;
    m.add("OutputError", py.get_type::<OutputError_>())?;
    m.add("DEFAULT_MAX_PARTICLES", DEFAULT_MAX_PARTICLES)?;
    m.add("STATS_COLUMNS", STATS_COLUMNS.to_vec())?;
    m.add_class::<PyScene>()?;
    m.add_class::<PySimulation>()?;
    m.add_function(wrap_pyfunction!(load_scene, m)?)?;
    m.add_function(wrap_pyfunction!(builtin_scene, m)?)?;
    m.add_function(wrap_pyfunction!(builtin_scenes, m)?)?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(read_frame, m)?)?;
    m.add_function(wrap_pyfunction!(read_stats, m)?)?;
    m.add_function(wrap_pyfunction!(read_run_info, m)?)?;
    m.add_function(wrap_pyfunction!(frame_path, m)?)?;
    Ok(())
}
