//! The `sbcd._sbcd` extension module: tasks, problems, solves, replanning,
//! linearisation and batch solves, with states and inputs as NumPy arrays.
//! The Python package `sbcd` re-exports it with docstrings and type stubs.
//!
//! Every error the command line reports with exit status 2 (a file, a
//! field, a value) raises `ValueError` with the same message; a solve that
//! does not converge is a status of its `Solution`, not an exception. The
//! GIL is released while the solver runs.

use std::path::{Path, PathBuf};

use nalgebra::{DMatrix, DVector, Vector3};
use numpy::{PyArray1, PyArray2, PyArray3, PyArrayMethods, PyReadonlyArray1};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use sbcd_io::files::{FileError, FileKind, ProblemFile, SolutionFile, parse_json, read_text};
use sbcd_io::load::load_problem;
use sbcd_io::paths::{Output, check_outputs};
use sbcd_io::task::{RobotFile, Task};
use sbcd_model::layout::{Layout, input, point};
use sbcd_ocp::{SbcdProblem, SolutionFigures, Trajectory};
use sbcd_planner::closed_loop::{
    ClosedLoop, LoopSettings, LoopSummary, Percentiles, RunLength, Schedule, ScheduledPush, Tick,
};
use sbcd_planner::plant::{Plant, Push};
use sbcd_planner::{
    Planner, PlannerSettings, ReplanBarrier, ReplanBarrierKind, TailGuess, TerminalCost,
};
use sbcd_solver::{NoObserver, SolveReport, Solver};

fn value_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// Python's `json.dumps(d)`.
fn dumps(py: Python<'_>, d: &Bound<'_, PyAny>) -> PyResult<String> {
    py.import("json")?.call_method1("dumps", (d,))?.extract()
}

/// Python's `json.loads(text)`.
fn loads(py: Python<'_>, text: &str) -> PyResult<Py<PyAny>> {
    Ok(py.import("json")?.call_method1("loads", (text,))?.unbind())
}

/// A task: a robot, the problem's parameters and its phases, with the
/// problem it instantiates (validated when the task is read).
#[pyclass(name = "Task", module = "sbcd", frozen)]
struct PyTask {
    task: Task,
    robot: RobotFile,
    problem: SbcdProblem,
    /// The files it was read from (never written by its solves).
    inputs: Vec<PathBuf>,
}

/// The validated problem of `task` on `robot`; errors name `source`.
fn instantiate(task: &Task, robot: &RobotFile, source: &Path) -> PyResult<SbcdProblem> {
    let definition = task
        .instantiate(robot)
        .map_err(|e| value_error(FileError::invalid(source, e)))?;
    SbcdProblem::new(definition).map_err(|e| value_error(FileError::invalid(source, e)))
}

#[pymethods]
impl PyTask {
    /// Reads a task file (`sbcd-task/2`, or `/1`) and the robot file it names.
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<Self> {
        let text = read_text(&path).map_err(value_error)?;
        let found = FileKind::of(&path, &text).map_err(value_error)?;
        if found != FileKind::Task {
            return Err(value_error(FileError::WrongKind {
                file: path,
                found,
                expected: "a task file (\"sbcd-task/2\")",
            }));
        }
        let loaded = load_problem(&path).map_err(value_error)?;
        let Some((task, robot)) = loaded.task else {
            return Err(value_error(format!("{}: not a task file", path.display())));
        };
        Ok(Self {
            task,
            robot,
            problem: loaded.problem,
            inputs: loaded.inputs,
        })
    }

    /// A task from a dict in the task file's shape. `robot` is a path
    /// (relative to `base`, default the working folder) or a robot file's dict.
    #[staticmethod]
    #[pyo3(signature = (d, base = None))]
    fn from_dict(py: Python<'_>, d: &Bound<'_, PyAny>, base: Option<PathBuf>) -> PyResult<Self> {
        let source = Path::new("<task dict>");
        let robot_entry = d
            .cast::<PyDict>()
            .map_err(|_| value_error(format!("{}: must be a dict", source.display())))?
            .get_item("robot")?
            .ok_or_else(|| {
                value_error(format!("{}: at `robot`: missing field", source.display()))
            })?;
        let mut inputs = Vec::new();
        let robot = if let Ok(path) = robot_entry.extract::<PathBuf>() {
            let path = base.unwrap_or_default().join(path);
            let robot = RobotFile::load(&path).map_err(value_error)?;
            inputs.push(path);
            robot
        } else {
            let file = Path::new("<robot dict>");
            let robot: RobotFile =
                parse_json(file, &dumps(py, &robot_entry)?).map_err(value_error)?;
            robot
                .validate()
                .map_err(|e| value_error(FileError::invalid(file, e)))?;
            robot
        };
        let copy = py.import("copy")?.call_method1("deepcopy", (d,))?;
        copy.set_item("robot", "<robot dict>")?;
        let task: Task = parse_json(source, &dumps(py, &copy)?).map_err(value_error)?;
        task.version()
            .map_err(|e| value_error(FileError::invalid(source, e)))?;
        let problem = instantiate(&task, &robot, source)?;
        Ok(Self {
            task,
            robot,
            problem,
            inputs,
        })
    }

    /// The task in the task file's shape: its `robot` the path it named,
    /// or with `inline_robot` the robot file's dict (a task that needs no
    /// file, e.g. to send to another machine).
    #[pyo3(signature = (inline_robot = false))]
    fn to_dict(&self, py: Python<'_>, inline_robot: bool) -> PyResult<Py<PyAny>> {
        let d = loads(py, &serde_json::to_string(&self.task).map_err(value_error)?)?;
        if inline_robot {
            let robot = loads(
                py,
                &serde_json::to_string(&self.robot).map_err(value_error)?,
            )?;
            d.bind(py).set_item("robot", robot)?;
        }
        Ok(d)
    }

    /// Pickles as `Task.from_dict(task.to_dict(inline_robot=True))`, so that
    /// a task travels to other processes (multiprocessing, Ray) on its own.
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, (Py<PyAny>,))> {
        let from_dict = slf.get_type().getattr("from_dict")?;
        Ok((from_dict, (slf.get().to_dict(slf.py(), true)?,)))
    }

    fn __repr__(&self) -> String {
        format!("Task({:?})", self.task.name)
    }

    /// The task's name.
    #[getter]
    fn name(&self) -> String {
        self.task.name.clone()
    }

    /// The instantiated problem.
    fn problem(&self) -> PyProblem {
        PyProblem {
            problem: self.problem.clone(),
            name: self.task.name.clone(),
            inputs: self.inputs.clone(),
        }
    }

    /// Solves the task from its default guess (see `Problem.solve`).
    #[pyo3(signature = (max_iter = None, threads = 1, mcap = None, animation = None, force = false, interior_rows = None))]
    #[allow(clippy::too_many_arguments, reason = "Python keyword arguments")]
    fn solve(
        &self,
        py: Python<'_>,
        max_iter: Option<usize>,
        threads: usize,
        mcap: Option<PathBuf>,
        animation: Option<PathBuf>,
        force: bool,
        interior_rows: Option<bool>,
    ) -> PyResult<PySolution> {
        self.problem()
            .solve(py, max_iter, threads, mcap, animation, force, interior_rows)
    }
}

/// An instantiated problem.
#[pyclass(name = "Problem", module = "sbcd", frozen)]
struct PyProblem {
    problem: SbcdProblem,
    name: String,
    /// The files it was read from (never written by its solves).
    inputs: Vec<PathBuf>,
}

/// Solves `problem` from its reference guess with the problem's own
/// settings, an iteration cap and a thread count (no observer).
fn solve_plain(
    problem: &SbcdProblem,
    max_iter: Option<usize>,
    threads: usize,
) -> Result<(SolveReport, Trajectory), String> {
    let settings = problem.solver_settings_with(max_iter, threads);
    let (states, inputs) = problem.reference_guess();
    let mut solver = Solver::new(problem, settings).map_err(|e| e.to_string())?;
    let report = solver
        .solve(problem, &states, &inputs, &mut NoObserver)
        .map_err(|e| e.to_string())?;
    Ok((report, (solver.states().to_vec(), solver.inputs().to_vec())))
}

#[pymethods]
impl PyProblem {
    /// Reads a problem file (`sbcd-problem/2`, or `/1`), or a task file
    /// and instantiates it.
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<Self> {
        let loaded = load_problem(&path).map_err(value_error)?;
        Ok(Self {
            problem: loaded.problem,
            name: loaded.name,
            inputs: loaded.inputs,
        })
    }

    /// A problem from a dict in the problem file's shape.
    #[staticmethod]
    fn from_dict(py: Python<'_>, d: &Bound<'_, PyAny>) -> PyResult<Self> {
        let file = Path::new("<problem dict>");
        let parsed: ProblemFile = parse_json(file, &dumps(py, d)?).map_err(value_error)?;
        let problem = parsed
            .to_problem()
            .map_err(|e| value_error(FileError::invalid(file, e)))?;
        Ok(Self {
            problem,
            name: "problem".into(),
            inputs: Vec::new(),
        })
    }

    /// The problem in the problem file's shape.
    fn to_dict(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        let file = ProblemFile::of_problem(&self.problem);
        loads(py, &serde_json::to_string(&file).map_err(value_error)?)
    }

    /// Intervals `N`.
    #[getter]
    fn horizon(&self) -> usize {
        self.problem.definition().contacts.len()
    }

    /// Sizes of a state point, a tangent vector and an input: `(nx, ndx, nu)`.
    #[getter]
    fn sizes(&self) -> (usize, usize, usize) {
        let l = self.problem.layout();
        (l.nx(), l.ndx(), l.nu())
    }

    /// Solves from the default guess: at most `max_iter` iterations (the
    /// problem's cap otherwise) on `threads` threads; `mcap` and `animation`
    /// write the iteration log and the plan's animation (`force` replaces
    /// existing files); `interior_rows` turns the rows inside the intervals
    /// on or off (`None`: the problem's), solved with the settings for them
    /// (docs/problem.md, section 5). The GIL is released while the solver runs.
    #[pyo3(signature = (max_iter = None, threads = 1, mcap = None, animation = None, force = false, interior_rows = None))]
    #[allow(clippy::too_many_arguments, reason = "Python keyword arguments")]
    fn solve(
        &self,
        py: Python<'_>,
        max_iter: Option<usize>,
        threads: usize,
        mcap: Option<PathBuf>,
        animation: Option<PathBuf>,
        force: bool,
        interior_rows: Option<bool>,
    ) -> PyResult<PySolution> {
        let with_rows = interior_rows.map(|on| {
            let mut p = self.problem.clone();
            p.set_interior_rows(on);
            p
        });
        let problem = with_rows.as_ref().unwrap_or(&self.problem);
        let settings = problem.solver_settings_with(max_iter, threads);
        settings
            .validate()
            .map_err(|e| value_error(format!("solver settings: {e}")))?;
        // The output policy of the command line: no output is an input or
        // the other output, none exists unless `force`, checked before the solve.
        let outputs: Vec<Output<'_>> = [("mcap", &mcap), ("animation", &animation)]
            .into_iter()
            .filter_map(|(flag, path)| path.as_deref().map(|path| Output { flag, path }))
            .collect();
        let inputs: Vec<&Path> = self.inputs.iter().map(PathBuf::as_path).collect();
        check_outputs(&inputs, &outputs, force).map_err(value_error)?;
        let scene = sbcd_mcap::SceneConfig::from_problem(problem);
        let info = sbcd_mcap::LogInfo::of_solve(&self.name, problem, &settings);
        let mut log = match &mcap {
            Some(path) => Some(
                sbcd_mcap::McapObserver::create(path, force, scene.clone(), &info)
                    .map_err(value_error)?,
            ),
            None => None,
        };
        let writer = match &animation {
            Some(path) => Some(
                sbcd_mcap::AnimationWriter::create(path, force, scene, &info)
                    .map_err(value_error)?,
            ),
            None => None,
        };
        let (states, inputs) = problem.reference_guess();
        let mut solver = Solver::new(problem, settings).map_err(value_error)?;
        let result = py.detach(|| match log.as_mut() {
            Some(observer) => solver.solve(problem, &states, &inputs, observer),
            None => solver.solve(problem, &states, &inputs, &mut NoObserver),
        });
        let report = result.map_err(value_error)?;
        if let Some(log) = log {
            log.finish_with_report(&report).map_err(value_error)?;
        }
        if let Some(writer) = writer {
            writer
                .write_plan(sbcd_solver::Rollout {
                    states: solver.states(),
                    inputs: solver.inputs(),
                })
                .map_err(value_error)?;
        }
        Ok(PySolution::new(
            problem,
            &report,
            solver.states().to_vec(),
            solver.inputs().to_vec(),
        ))
    }
}

/// A solve's plan and figures.
#[pyclass(name = "Solution", module = "sbcd", frozen)]
struct PySolution {
    layout: Layout,
    file: SolutionFile,
    states: Vec<DVector<f64>>,
    inputs: Vec<DVector<f64>>,
    figures: SolutionFigures,
    max_gap: f64,
    min_constraint: f64,
}

impl PySolution {
    fn new(
        problem: &SbcdProblem,
        report: &SolveReport,
        states: Vec<DVector<f64>>,
        inputs: Vec<DVector<f64>>,
    ) -> Self {
        let figures = problem.evaluate(&states, &inputs);
        let layout = problem.layout();
        Self {
            layout,
            file: SolutionFile::of_solve(layout, report, &states, &inputs, &figures),
            max_gap: figures.max_gap,
            min_constraint: figures.min_constraint,
            states,
            inputs,
            figures,
        }
    }

    /// Rows `rows` of width `width` from column `at` of each vector.
    fn columns<'py>(
        py: Python<'py>,
        vectors: &[DVector<f64>],
        at: usize,
        width: usize,
    ) -> Bound<'py, PyArray2<f64>> {
        let flat: Vec<f64> = vectors
            .iter()
            .flat_map(|v| v.as_slice()[at..at + width].iter().copied())
            .collect();
        PyArray1::from_vec(py, flat)
            .reshape([vectors.len(), width])
            .expect("rows × width entries")
    }

    /// Per-end blocks `(rows, n_ends, width)` at `end_offset(l) + at`.
    fn per_end<'py>(
        &self,
        py: Python<'py>,
        vectors: &[DVector<f64>],
        end_offset: impl Fn(usize) -> usize + Copy,
        at: usize,
        width: usize,
    ) -> Bound<'py, PyArray3<f64>> {
        let n_ends = self.layout.n_ends;
        let flat: Vec<f64> = vectors
            .iter()
            .flat_map(|v| {
                (0..n_ends).flat_map(move |l| {
                    let start = end_offset(l) + at;
                    v.as_slice()[start..start + width].to_vec()
                })
            })
            .collect();
        PyArray1::from_vec(py, flat)
            .reshape([vectors.len(), n_ends, width])
            .expect("rows × ends × width entries")
    }
}

#[pymethods]
impl PySolution {
    /// How the solve ended, e.g. `"converged"`.
    #[getter]
    fn status(&self) -> String {
        self.file.status.clone()
    }
    /// Whether the solve converged.
    #[getter]
    fn converged(&self) -> bool {
        self.file.status == "converged"
    }
    /// Iterations taken.
    #[getter]
    fn iterations(&self) -> usize {
        self.file.iterations
    }
    /// Wall-clock solve time (s).
    #[getter]
    fn solve_time_s(&self) -> f64 {
        self.file.solve_time_s
    }
    /// `J` and its parts, keyed as the solution file's `cost`:
    /// `{"total", "task", "limit", "complementarity"}`.
    #[getter]
    fn cost<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("total", self.file.cost.total)?;
        for (part, value) in self.file.cost.parts() {
            d.set_item(part.name(), value)?;
        }
        Ok(d)
    }
    /// Largest dynamics gap of the plan.
    #[getter]
    fn max_gap(&self) -> f64 {
        self.max_gap
    }
    /// Smallest active constraint row of the plan.
    #[getter]
    fn min_constraint(&self) -> f64 {
        self.min_constraint
    }
    /// States `(N + 1, nx)`, the flat point layout.
    #[getter]
    fn states<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        Self::columns(py, &self.states, 0, self.layout.nx())
    }
    /// Inputs `(N, nu)`, the flat input layout.
    #[getter]
    fn inputs<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        Self::columns(py, &self.inputs, 0, self.layout.nu())
    }
    /// CoM positions `(N + 1, 3)` (m).
    #[getter]
    fn com<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        Self::columns(py, &self.states, point::COM, 3)
    }
    /// Base orientations `(N + 1, 4)`, `[w, x, y, z]`.
    #[getter]
    fn base<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        Self::columns(py, &self.states, point::BASE, 4)
    }
    /// CoM velocities `(N + 1, 3)` (m/s).
    #[getter]
    fn com_velocity<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        Self::columns(py, &self.states, point::COM_VELOCITY, 3)
    }
    /// Angular momenta about the CoM `(N + 1, 3)` (kg m²/s).
    #[getter]
    fn angular_momentum<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        Self::columns(py, &self.states, point::ANGULAR_MOMENTUM, 3)
    }
    /// Knot times `(N + 1,)` (s).
    #[getter]
    fn time<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_iter(py, self.states.iter().map(|x| x[point::TIME]))
    }
    /// End positions `(N + 1, n_ends, 3)` (m).
    #[getter]
    fn end_position<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<f64>> {
        let l = self.layout;
        self.per_end(py, &self.states, |e| l.point_end(e), point::END_POSITION, 3)
    }
    /// Phase durations `(N,)` (s).
    #[getter]
    fn duration<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_iter(py, self.inputs.iter().map(|u| u[input::DURATION]))
    }
    /// Stiffnesses `(N, n_ends)` (1/s).
    #[getter]
    fn stiffness<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        let l = self.layout;
        let a = self.per_end(py, &self.inputs, |e| l.input_end(e), input::STIFFNESS, 1);
        a.reshape([self.inputs.len(), l.n_ends]).expect("N × ends")
    }
    /// CMP offsets `(N, n_ends, 3)` (m).
    #[getter]
    fn cmp_offset<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<f64>> {
        let l = self.layout;
        self.per_end(py, &self.inputs, |e| l.input_end(e), input::CMP_OFFSET, 3)
    }
    /// End velocities `(N, n_ends, 3)` (m/s).
    #[getter]
    fn end_velocity<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<f64>> {
        let l = self.layout;
        self.per_end(py, &self.inputs, |e| l.input_end(e), input::VELOCITY, 3)
    }
    /// World-frame contact forces at each interval's start `(N, n_ends, 3)` (N).
    #[getter]
    fn force<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<f64>> {
        self.wrench_part(py, true)
    }
    /// World-frame contact moments at each interval's start `(N, n_ends, 3)` (N m).
    #[getter]
    fn moment<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<f64>> {
        self.wrench_part(py, false)
    }
    /// The solution in the solution file's shape.
    fn to_dict(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        loads(py, &serde_json::to_string(&self.file).map_err(value_error)?)
    }
    fn __repr__(&self) -> String {
        format!(
            "Solution(status={:?}, iterations={}, cost={:.6})",
            self.file.status, self.file.iterations, self.file.cost.total
        )
    }
}

impl PySolution {
    fn wrench_part<'py>(&self, py: Python<'py>, force: bool) -> Bound<'py, PyArray3<f64>> {
        let n_ends = self.layout.n_ends;
        let flat: Vec<f64> = self
            .figures
            .wrenches
            .iter()
            .flat_map(|ends| {
                ends.iter()
                    .flat_map(|w| if force { w.force } else { w.moment }.as_slice().to_vec())
            })
            .collect();
        PyArray1::from_vec(py, flat)
            .reshape([self.figures.wrenches.len(), n_ends, 3])
            .expect("N × ends × 3")
    }
}

/// A receding-horizon planner over a task's window and its reference
/// without end.
#[pyclass(name = "Planner", module = "sbcd")]
struct PyPlanner {
    planner: Planner,
    measured: Vec<f64>,
}

/// Planner settings from keyword arguments (unknown keys are an error).
fn planner_settings(d: &Bound<'_, PyDict>) -> PyResult<PlannerSettings> {
    let mut s = PlannerSettings::default();
    let (mut barrier, mut barrier_weight, mut barrier_threshold) = (None::<String>, None, None);
    for (key, value) in d.iter() {
        let key: String = key.extract()?;
        match key.as_str() {
            "max_iterations" => s.max_iterations = value.extract()?,
            "deadline_s" => s.deadline_s = value.extract()?,
            "cold_max_iterations" => s.cold_max_iterations = value.extract()?,
            "threads" => s.threads = value.extract()?,
            "decrease_tolerance" => s.decrease_tolerance = value.extract()?,
            "gap_tolerance" => s.gap_tolerance = value.extract()?,
            "retry_regularization" => s.retry_regularization = value.extract()?,
            "real_time_iteration" => s.real_time_iteration = value.extract()?,
            "cold_terminal_rounds" => s.cold_terminal_rounds = value.extract()?,
            "chord_stopping_test" => s.chord_stopping_test = value.extract()?,
            "full_dual_step" => s.full_dual_step = value.extract()?,
            "reference_retry" => s.reference_retry = value.extract()?,
            "running_input_weight" => s.running_input_weight = value.extract()?,
            "disturbance_threshold" => s.disturbance_threshold = value.extract()?,
            "interior_rows" => s.interior_rows = value.extract()?,
            "barrier" => barrier = Some(value.extract()?),
            "barrier_weight" => barrier_weight = Some(value.extract()?),
            "barrier_threshold" => barrier_threshold = Some(value.extract()?),
            "tail" => {
                s.tail = match value.extract::<String>()?.as_str() {
                    "periodic" => TailGuess::Periodic,
                    "reference" => TailGuess::Reference,
                    "rollout" => TailGuess::Rollout,
                    other => {
                        return Err(choice_error(
                            "tail",
                            other,
                            "\"periodic\", \"reference\" or \"rollout\"",
                        ));
                    }
                };
            }
            "terminal" => {
                s.terminal = match value.extract::<String>()?.as_str() {
                    "value-function" => TerminalCost::ValueFunction,
                    "tracking" => TerminalCost::Tracking,
                    other => {
                        return Err(choice_error(
                            "terminal",
                            other,
                            "\"value-function\" or \"tracking\"",
                        ));
                    }
                };
            }
            other => return Err(value_error(format!("unknown planner setting {other:?}"))),
        }
    }
    let kind = match barrier.as_deref() {
        None => None,
        Some("warm") => Some(ReplanBarrierKind::Warm),
        Some("schedule") => Some(ReplanBarrierKind::Schedule),
        Some("fixed") => Some(ReplanBarrierKind::Fixed),
        Some(other) => {
            return Err(choice_error(
                "barrier",
                other,
                "\"warm\", \"schedule\" or \"fixed\"",
            ));
        }
    };
    s.barrier = ReplanBarrier::chosen(
        kind,
        s.real_time_iteration,
        barrier_weight,
        barrier_threshold,
    )
    .map_err(value_error)?;
    s.validate().map_err(value_error)?;
    Ok(s)
}

/// A setting that is not one of its choices.
fn choice_error(name: &str, value: &str, choices: &str) -> PyErr {
    value_error(format!(
        "planner setting {name} = {value:?}: expected {choices}"
    ))
}

/// A replan's report as a dict.
fn report_dict<'py>(
    py: Python<'py>,
    r: &sbcd_planner::ReplanReport,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("status", r.status.name())?;
    d.set_item("iterations", r.iterations)?;
    d.set_item("retried", r.retried)?;
    d.set_item("from_reference", r.from_reference)?;
    d.set_item("latency_s", r.latency_s)?;
    d.set_item("solve_time_s", r.solve_time_s)?;
    d.set_item("dropped_intervals", r.dropped_intervals)?;
    d.set_item("first_interval", r.first_interval)?;
    d.set_item("time_into_interval_s", r.time_into_interval_s)?;
    d.set_item("phase_duration_s", r.phase_duration_s)?;
    d.set_item("cost", r.cost)?;
    d.set_item("max_gap", r.max_gap)?;
    d.set_item("min_constraint", r.min_constraint)?;
    d.set_item("min_plan_constraint", r.min_plan_constraint)?;
    Ok(d)
}

/// A planner for `task` with settings from a dict and keywords.
fn new_planner(
    py: Python<'_>,
    task: &PyTask,
    settings: Option<&Bound<'_, PyDict>>,
    keywords: Option<&Bound<'_, PyDict>>,
) -> PyResult<Planner> {
    let merged = PyDict::new(py);
    for d in [settings, keywords].into_iter().flatten() {
        merged.update(d.as_mapping())?;
    }
    let settings = planner_settings(&merged)?;
    let definition = task.problem.definition().clone();
    let reference = task
        .task
        .unbounded_reference(&task.robot)
        .map_err(value_error)?;
    Planner::new(definition, reference, settings).map_err(value_error)
}

#[pymethods]
impl PyPlanner {
    /// A planner for `task`: its problem's window over its reference
    /// without end. `settings` (a dict) and keywords name planner
    /// settings: `max_iterations`, `deadline_s`, `cold_max_iterations`,
    /// `threads`, `decrease_tolerance`, `gap_tolerance`,
    /// `retry_regularization`, `tail` (`"periodic"`, `"reference"`,
    /// `"rollout"`), `terminal` (`"value-function"`, `"tracking"`),
    /// `barrier` (`"warm"`, `"schedule"`, `"fixed"`), `barrier_weight`,
    /// `barrier_threshold`, `real_time_iteration`, `cold_terminal_rounds`,
    /// `chord_stopping_test`, `full_dual_step`, `reference_retry`,
    /// `running_input_weight`, `disturbance_threshold`, `interior_rows`
    /// (the rows inside the intervals, a bool); the defaults are
    /// `sbcd mpc`'s.
    #[new]
    #[pyo3(signature = (task, settings = None, **keywords))]
    fn new(
        py: Python<'_>,
        task: &PyTask,
        settings: Option<&Bound<'_, PyDict>>,
        keywords: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let planner = new_planner(py, task, settings, keywords)?;
        let nx = planner.problem().layout().nx();
        Ok(Self {
            planner,
            measured: vec![0.0; nx],
        })
    }

    /// Solves the first window from the reference; call once before replanning.
    fn solve_cold<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let report = py
            .detach(|| self.planner.solve_cold())
            .map_err(value_error)?;
        report_dict(py, &report)
    }

    /// Replans from `measured_state` (`(nx,)`, the flat point layout),
    /// `elapsed_time` seconds after the last replan. The GIL is released
    /// while the solver runs; nothing is allocated in Rust after warm-up.
    fn replan<'py>(
        &mut self,
        py: Python<'py>,
        measured_state: PyReadonlyArray1<'py, f64>,
        elapsed_time: f64,
    ) -> PyResult<Bound<'py, PyDict>> {
        let x = measured_state.as_slice().map_err(value_error)?;
        expect_length("measured_state", x, self.measured.len())?;
        self.measured.copy_from_slice(x);
        let (planner, measured) = (&mut self.planner, &self.measured);
        let report = py
            .detach(|| planner.replan(measured, elapsed_time))
            .map_err(value_error)?;
        report_dict(py, &report)
    }

    /// The input to apply now `(nu,)`.
    #[getter]
    fn input_now<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.planner.input_now().as_slice())
    }

    /// The plan's states `(N + 1, nx)`.
    #[getter]
    fn states<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        PySolution::columns(
            py,
            self.planner.states(),
            0,
            self.planner.problem().layout().nx(),
        )
    }

    /// The plan's inputs `(N, nu)`.
    #[getter]
    fn inputs<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        PySolution::columns(
            py,
            self.planner.inputs(),
            0,
            self.planner.problem().layout().nu(),
        )
    }
}

/// The simulated robot of closed-loop tests: the model's ODE by RK4 steps
/// (the plant's default step), independent of the closed form the planner uses.
#[pyclass(name = "Plant", module = "sbcd", frozen)]
struct PyPlant {
    plant: Plant,
}

#[pymethods]
impl PyPlant {
    /// A plant for `task`'s robot and ends.
    #[new]
    fn new(task: &PyTask) -> PyResult<Self> {
        let plant = Plant::of_problem(task.problem.definition()).map_err(value_error)?;
        Ok(Self { plant })
    }

    /// The state `(nx,)` after `duration` seconds (default: the whole
    /// interval, `input[0]`; a shorter one for a controller's tick) from
    /// `state` under `input` held, with an optional push: the CoM velocity
    /// changes by `push_velocity` (m/s, 3 entries) `push_at` seconds in.
    #[pyo3(signature = (state, input, duration = None, push_at = None, push_velocity = None))]
    fn simulate<'py>(
        &self,
        py: Python<'py>,
        state: PyReadonlyArray1<'py, f64>,
        input: PyReadonlyArray1<'py, f64>,
        duration: Option<f64>,
        push_at: Option<f64>,
        push_velocity: Option<[f64; 3]>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let layout = self.plant.layout();
        let (x, u) = (
            state.as_slice().map_err(value_error)?,
            input.as_slice().map_err(value_error)?,
        );
        expect_length("state", x, layout.nx())?;
        expect_length("input", u, layout.nu())?;
        for (name, values) in [("state", x), ("input", u)] {
            if let Some(i) = values.iter().position(|v| !v.is_finite()) {
                return Err(value_error(format!(
                    "{name}[{i}] = {}: must be finite",
                    values[i]
                )));
            }
        }
        if duration.is_none()
            && !(u[input::DURATION] > 0.0 && u[input::DURATION] <= MAX_SIMULATED_S)
        {
            return Err(value_error(format!(
                "input[0] = {}: the duration must be > 0 and at most {MAX_SIMULATED_S} s",
                u[input::DURATION]
            )));
        }
        let push = match (push_at, push_velocity) {
            (None, None) => None,
            (Some(at), Some(v)) if at.is_finite() && v.iter().all(|c| c.is_finite()) => {
                Some(Push {
                    at,
                    velocity_change: Vector3::from(v),
                })
            }
            _ => {
                return Err(value_error(
                    "push_at and push_velocity: give both, finite, or neither",
                ));
            }
        };
        let mut held = u.to_vec();
        if let Some(d) = duration {
            if !(d.is_finite() && d > 0.0 && d <= MAX_SIMULATED_S) {
                return Err(value_error(format!(
                    "duration = {d}: must be finite, > 0 and at most {MAX_SIMULATED_S} s"
                )));
            }
            held[input::DURATION] = d;
        }
        let mut next = vec![0.0; layout.nx()];
        let plant = &self.plant;
        py.detach(|| plant.simulate_interval(x, &held, push, &mut next));
        Ok(PyArray1::from_vec(py, next))
    }
}

/// The longest `Plant.simulate` duration (s), the longest phase a task may
/// have, so that a call ends within a fraction of a second.
const MAX_SIMULATED_S: f64 = 100.0;

/// The closed loop of `sbcd mpc`: a planner driving the plant.
#[pyclass(name = "ClosedLoop", module = "sbcd")]
struct PyClosedLoop {
    closed_loop: ClosedLoop,
    cold: Option<sbcd_planner::ReplanReport>,
}

/// A tick's report as a dict.
fn tick_dict<'py>(py: Python<'py>, tick: &Tick) -> PyResult<Bound<'py, PyDict>> {
    let d = report_dict(py, &tick.replan)?;
    d.set_item("time_s", tick.time_s)?;
    d.set_item("step_s", tick.step_s)?;
    d.set_item("com", [tick.com.x, tick.com.y, tick.com.z])?;
    d.set_item("pushed", tick.pushed)?;
    d.set_item("phases_finished", tick.phases_finished)?;
    d.set_item("min_com_height", tick.segment.min_com_height)?;
    d.set_item("max_com_height", tick.segment.max_com_height)?;
    Ok(d)
}

fn percentiles_dict<'py>(py: Python<'py>, p: &Percentiles) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("median", p.median)?;
    d.set_item("p95", p.p95)?;
    d.set_item("p99", p.p99)?;
    d.set_item("max", p.max)?;
    Ok(d)
}

#[pymethods]
impl PyClosedLoop {
    /// A loop of `task`'s planner and plant that replans at `rate_hz` (None:
    /// once per interval), pushed by `push_velocity` (m/s, 3 entries) at
    /// trajectory time `push_at` if given; `settings` and keywords are the
    /// `Planner`'s. The cold solve runs on the first `tick` or `run`.
    #[new]
    #[pyo3(signature = (task, rate_hz = None, push_at = None, push_velocity = None, settings = None, **keywords))]
    fn new(
        py: Python<'_>,
        task: &PyTask,
        rate_hz: Option<f64>,
        push_at: Option<f64>,
        push_velocity: Option<[f64; 3]>,
        settings: Option<&Bound<'_, PyDict>>,
        keywords: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let push = match (push_at, push_velocity) {
            (None, None) => None,
            (Some(at_s), Some(v)) => Some(ScheduledPush {
                at_s,
                velocity_change: Vector3::from(v),
            }),
            _ => {
                return Err(value_error(
                    "push_at and push_velocity: give both or neither",
                ));
            }
        };
        let planner = new_planner(py, task, settings, keywords)?;
        let plant = Plant::of_problem(planner.problem().definition()).map_err(value_error)?;
        let loop_settings = LoopSettings {
            schedule: rate_hz.map_or(Schedule::OncePerInterval, Schedule::Rate),
            push,
            ..LoopSettings::default()
        };
        let closed_loop = ClosedLoop::new(planner, plant, loop_settings).map_err(value_error)?;
        Ok(Self {
            closed_loop,
            cold: None,
        })
    }

    /// One control period: the plant's step, then the replan; a dict of the
    /// replan's figures, or `None` once the robot has fallen (or its state
    /// is no longer finite).
    fn tick<'py>(&mut self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        self.ensure_cold(py)?;
        let closed_loop = &mut self.closed_loop;
        match py.detach(|| closed_loop.tick()).map_err(value_error)? {
            Ok(tick) => Ok(Some(tick_dict(py, &tick)?)),
            Err(_) => Ok(None),
        }
    }

    /// Runs for `seconds` of trajectory time or `replans` replans (one of
    /// them) and returns the run's summary: `ticks` (a dict each), the
    /// percentiles of `iterations` and `latency_s`, `converged`,
    /// `phases_finished`, `distance_x`, `com_height_range`, `stopped` (why
    /// the run ended early, or None).
    #[pyo3(signature = (seconds = None, replans = None))]
    fn run<'py>(
        &mut self,
        py: Python<'py>,
        seconds: Option<f64>,
        replans: Option<usize>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let length = match (seconds, replans) {
            (Some(s), None) => RunLength::Duration(s),
            (None, Some(n)) => RunLength::Replans(n),
            _ => return Err(value_error("run: give seconds or replans (one of them)")),
        };
        length
            .validate(self.closed_loop.settings().schedule)
            .map_err(value_error)?;
        self.ensure_cold(py)?;
        let start_x = self.closed_loop.state()[point::COM];
        let closed_loop = &mut self.closed_loop;
        // Ctrl-C stops the run after the tick in progress and raises
        // KeyboardInterrupt (the signal is checked with the GIL each tick).
        let mut interrupt = None;
        let (ticks, stop) = py
            .detach(|| {
                closed_loop.run(
                    length,
                    || {
                        Python::attach(|py| py.check_signals())
                            .map_err(|e| interrupt = Some(e))
                            .is_err()
                    },
                    |_| {},
                )
            })
            .map_err(value_error)?;
        if let Some(e) = interrupt {
            return Err(e);
        }
        let end_x = self.closed_loop.state()[point::COM];
        let summary = LoopSummary::of(&ticks, start_x, end_x, stop);
        let d = PyDict::new(py);
        let list = ticks
            .iter()
            .map(|t| tick_dict(py, t))
            .collect::<PyResult<Vec<_>>>()?;
        d.set_item("ticks", list)?;
        d.set_item("replans", summary.replans)?;
        d.set_item("converged", summary.converged)?;
        d.set_item("iterations", percentiles_dict(py, &summary.iterations)?)?;
        d.set_item("latency_s", percentiles_dict(py, &summary.latency_s)?)?;
        d.set_item("phases_finished", summary.phases_finished)?;
        d.set_item("distance_x", summary.distance_x)?;
        d.set_item("com_height_range", summary.com_height_range)?;
        d.set_item("stopped", summary.stop.map(|s| s.to_string()))?;
        Ok(d)
    }

    /// The plant's state `(nx,)`.
    #[getter]
    fn state<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.closed_loop.state().as_slice())
    }

    /// The plant's trajectory time (s).
    #[getter]
    fn time_s(&self) -> f64 {
        self.closed_loop.time_s()
    }

    /// The cold solve's figures (None before the first tick).
    #[getter]
    fn cold_solve<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        self.cold.as_ref().map(|r| report_dict(py, r)).transpose()
    }
}

impl PyClosedLoop {
    fn ensure_cold(&mut self, py: Python<'_>) -> PyResult<()> {
        if self.cold.is_none() {
            let planner = self.closed_loop.planner_mut();
            let report = py.detach(|| planner.solve_cold()).map_err(value_error)?;
            self.cold = Some(report);
        }
        Ok(())
    }
}

/// An error unless `values` has `expected` entries.
fn expect_length(name: &str, values: &[f64], expected: usize) -> PyResult<()> {
    if values.len() == expected {
        Ok(())
    } else {
        Err(value_error(format!(
            "{name} has {} entries, expected {expected}",
            values.len()
        )))
    }
}

/// A NumPy matrix.
type Matrix<'py> = Bound<'py, PyArray2<f64>>;

/// `F_x` `(ndx, ndx)` and `F_u` `(ndx, nu)` at knot `knot`, at the
/// solution's states and inputs (the default guess without one).
#[pyfunction]
#[pyo3(signature = (problem, knot, solution = None))]
fn linearize<'py>(
    py: Python<'py>,
    problem: &PyProblem,
    knot: usize,
    solution: Option<&PySolution>,
) -> PyResult<(Matrix<'py>, Matrix<'py>)> {
    let p = &problem.problem;
    let horizon = p.definition().contacts.len();
    if knot >= horizon {
        return Err(value_error(format!(
            "knot {knot}: must be below the horizon N = {horizon}"
        )));
    }
    let (states, inputs) = match solution {
        Some(s) => (s.states.clone(), s.inputs.clone()),
        None => p.reference_guess(),
    };
    if states.len() != horizon + 1 || states[0].len() != p.layout().nx() {
        return Err(value_error(
            "solution: not a solution of this problem (its sizes differ)",
        ));
    }
    let (x, u) = (states[knot].as_slice(), inputs[knot].as_slice());
    let (fx, fu) = p.transition_jacobians(x, u).ok_or_else(|| {
        value_error(format!(
            "knot {knot}: the transition's derivatives are not finite: \
             the state or input is outside the model's range"
        ))
    })?;
    let to_array = |m: &DMatrix<f64>| {
        let rows: Vec<f64> = (0..m.nrows())
            .flat_map(|i| m.row(i).iter().copied().collect::<Vec<_>>())
            .collect();
        PyArray1::from_vec(py, rows)
            .reshape([m.nrows(), m.ncols()])
            .expect("rows × columns")
    };
    Ok((to_array(&fx), to_array(&fu)))
}

/// Solves every task on a pool of `threads` threads (each solve on one
/// thread), in parallel; the solutions in the tasks' order, bitwise those
/// of sequential solves.
#[pyfunction]
#[pyo3(signature = (tasks, threads = 1, max_iter = None))]
fn solve_many(
    py: Python<'_>,
    tasks: Vec<PyRef<'_, PyTask>>,
    threads: usize,
    max_iter: Option<usize>,
) -> PyResult<Vec<PySolution>> {
    if threads == 0 || threads > sbcd_solver::MAX_THREADS {
        return Err(value_error(format!(
            "threads = {threads}: must be in 1 ..= {}",
            sbcd_solver::MAX_THREADS
        )));
    }
    let problems: Vec<SbcdProblem> = tasks.iter().map(|t| t.problem.clone()).collect();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(value_error)?;
    let solved: Vec<Result<_, String>> = py.detach(|| {
        use rayon::prelude::*;
        pool.install(|| {
            problems
                .par_iter()
                .map(|p| solve_plain(p, max_iter, 1))
                .collect()
        })
    });
    problems
        .iter()
        .zip(solved)
        .map(|(p, r)| {
            let (report, (states, inputs)) = r.map_err(value_error)?;
            Ok(PySolution::new(p, &report, states, inputs))
        })
        .collect()
}

/// The extension module.
#[pymodule]
fn _sbcd(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyTask>()?;
    m.add_class::<PyProblem>()?;
    m.add_class::<PySolution>()?;
    m.add_class::<PyPlanner>()?;
    m.add_class::<PyPlant>()?;
    m.add_class::<PyClosedLoop>()?;
    m.add_function(wrap_pyfunction!(linearize, m)?)?;
    m.add_function(wrap_pyfunction!(solve_many, m)?)?;
    Ok(())
}
