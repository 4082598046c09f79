"""Type stubs of the `sbcd` package (the extension module `sbcd._sbcd`)."""

from os import PathLike
from typing import Any, Mapping, Optional, Sequence, Tuple, TypedDict, Union

import numpy as np
import numpy.typing as npt

_Path = Union[str, PathLike[str]]
_Floats = npt.NDArray[np.float64]

__version__: str

class Cost(TypedDict):
    """`J` and its parts."""

    total: float
    task: float
    limit: float
    complementarity: float

class ReplanReport(TypedDict):
    """What one (re)plan did."""

    status: str
    iterations: int
    retried: bool
    from_reference: bool
    latency_s: float
    solve_time_s: float
    dropped_intervals: int
    first_interval: int
    cost: float
    max_gap: float
    min_constraint: float

class Task:
    """A task: a robot, the problem's parameters and its phases."""

    @staticmethod
    def load(path: _Path) -> Task:
        """Reads a task file (`sbcd-task/2`, or `/1`) and the robot file it names."""
    @staticmethod
    def from_dict(d: Mapping[str, Any], base: Optional[_Path] = None) -> Task:
        """A task from a dict in the task file's shape; `robot` is a path
        (relative to `base`, default the working folder) or a robot dict."""
    def to_dict(self) -> dict[str, Any]:
        """The task in the task file's shape."""
    @property
    def name(self) -> str:
        """The task's name."""
    def problem(self) -> Problem:
        """The instantiated problem."""
    def solve(
        self,
        max_iter: Optional[int] = None,
        threads: int = 1,
        mcap: Optional[_Path] = None,
        animation: Optional[_Path] = None,
        force: bool = False,
        interior_rows: Optional[bool] = None,
    ) -> Solution:
        """Solves the task from its default guess (see `Problem.solve`)."""

class Problem:
    """An instantiated problem: dynamics, costs and constraints over `N` intervals."""

    @staticmethod
    def load(path: _Path) -> Problem:
        """Reads a problem file (`sbcd-problem/2`, or `/1`)."""
    @staticmethod
    def from_dict(d: Mapping[str, Any]) -> Problem:
        """A problem from a dict in the problem file's shape."""
    def to_dict(self) -> dict[str, Any]:
        """The problem in the problem file's shape."""
    @property
    def horizon(self) -> int:
        """Intervals `N`."""
    @property
    def sizes(self) -> Tuple[int, int, int]:
        """`(nx, ndx, nu)`: a state point, a tangent vector, an input."""
    def solve(
        self,
        max_iter: Optional[int] = None,
        threads: int = 1,
        mcap: Optional[_Path] = None,
        animation: Optional[_Path] = None,
        force: bool = False,
        interior_rows: Optional[bool] = None,
    ) -> Solution:
        """Solves from the default guess; `mcap` records every iteration,
        `animation` the plan in trajectory time; `interior_rows` turns the
        rows inside the intervals on or off (`None`: the problem's); the GIL
        is released."""

class Solution:
    """A solve's plan and figures. Arrays are fresh copies."""

    @property
    def status(self) -> str:
        """How the solve ended, e.g. `"converged"`, `"max_iterations"`."""
    @property
    def converged(self) -> bool: ...
    @property
    def iterations(self) -> int: ...
    @property
    def solve_time_s(self) -> float: ...
    @property
    def cost(self) -> Cost: ...
    @property
    def max_gap(self) -> float:
        """Largest dynamics gap of the plan."""
    @property
    def min_constraint(self) -> float:
        """Smallest constraint row of the plan (≥ 0 when feasible)."""
    @property
    def states(self) -> _Floats:
        """`(N + 1, nx)`."""
    @property
    def inputs(self) -> _Floats:
        """`(N, nu)`."""
    @property
    def time(self) -> _Floats:
        """Knot times `(N + 1,)` (s)."""
    @property
    def com(self) -> _Floats:
        """`(N + 1, 3)` (m)."""
    @property
    def com_velocity(self) -> _Floats:
        """`(N + 1, 3)` (m/s)."""
    @property
    def angular_momentum(self) -> _Floats:
        """`(N + 1, 3)` (kg m²/s)."""
    @property
    def base(self) -> _Floats:
        """`(N + 1, 4)` quaternions `[w, x, y, z]`."""
    @property
    def end_position(self) -> _Floats:
        """`(N + 1, n_ends, 3)` (m)."""
    @property
    def duration(self) -> _Floats:
        """`(N,)` (s)."""
    @property
    def stiffness(self) -> _Floats:
        """`(N, n_ends)` (1/s)."""
    @property
    def cmp_offset(self) -> _Floats:
        """`(N, n_ends, 3)` (m)."""
    @property
    def end_velocity(self) -> _Floats:
        """`(N, n_ends, 3)` (m/s)."""
    @property
    def force(self) -> _Floats:
        """World-frame contact forces at each interval's start `(N, n_ends, 3)` (N)."""
    @property
    def moment(self) -> _Floats:
        """World-frame contact moments at each interval's start `(N, n_ends, 3)` (N m)."""
    def to_dict(self) -> dict[str, Any]:
        """The solution in the solution file's shape (`sbcd-solution/2`)."""

class Planner:
    """A receding-horizon planner over a task's window and its reference without end."""

    def __init__(
        self, task: Task, settings: Optional[Mapping[str, Any]] = None, **keywords: Any
    ) -> None:
        """`settings` and keywords name planner settings: `max_iterations`,
        `deadline_s`, `cold_max_iterations`, `threads`, `decrease_tolerance`,
        `gap_tolerance`, `retry_regularization`, `tail` ("periodic",
        "reference", "rollout"), `terminal` ("value-function", "tracking"),
        `barrier` ("warm", "schedule", "fixed"), `barrier_weight` and
        `barrier_threshold` (a fixed barrier's: they imply "fixed" and are
        refused with another), `real_time_iteration`, `cold_terminal_rounds`,
        `chord_stopping_test`, `full_dual_step`, `reference_retry`,
        `running_input_weight`, `disturbance_threshold`, `interior_rows`
        (the rows inside the intervals, a bool); the defaults are
        `sbcd mpc`'s."""
    def solve_cold(self) -> ReplanReport:
        """Solves the first window from the reference; call once before replanning."""
    def replan(self, measured_state: _Floats, elapsed_time: float) -> ReplanReport:
        """Replans from `measured_state` `(nx,)`, `elapsed_time` s after the last plan."""
    @property
    def input_now(self) -> _Floats:
        """The input to apply now `(nu,)`."""
    @property
    def states(self) -> _Floats: ...
    @property
    def inputs(self) -> _Floats: ...

class Plant:
    """The simulated robot: the model's ODE by RK4, independent of the planner's closed form."""

    def __init__(self, task: Task) -> None: ...
    def simulate(
        self,
        state: _Floats,
        input: _Floats,
        duration: Optional[float] = None,
        push_at: Optional[float] = None,
        push_velocity: Optional[Sequence[float]] = None,
    ) -> _Floats:
        """The state after `duration` seconds (default `input[0]`) under `input` held, with an optional push."""

class ClosedLoop:
    """The closed loop of `sbcd mpc`: a planner driving the plant, once per interval or at a rate."""

    def __init__(
        self,
        task: Task,
        rate_hz: Optional[float] = None,
        push_at: Optional[float] = None,
        push_velocity: Optional[Sequence[float]] = None,
        settings: Optional[dict[str, Any]] = None,
        **keywords: Any,
    ) -> None: ...
    def tick(self) -> Optional[dict[str, Any]]:
        """One control period (the plant's step, then the replan); None once the run has stopped (a fall, or a tick longer than the whole plan)."""
    def run(self, seconds: Optional[float] = None, replans: Optional[int] = None) -> dict[str, Any]:
        """Runs for `seconds` of trajectory time or `replans` replans; the run's summary and its ticks."""
    @property
    def state(self) -> _Floats:
        """The plant's state `(nx,)`."""
    @property
    def time_s(self) -> float:
        """The plant's trajectory time (s)."""
    @property
    def cold_solve(self) -> Optional[dict[str, Any]]:
        """The cold solve's figures (None before the first tick)."""

def linearize(
    problem: Problem, knot: int, solution: Optional[Solution] = None
) -> Tuple[_Floats, _Floats]:
    """`(F_x, F_u)` of the transition at `knot`, at the solution (the default guess without one)."""

def solve_many(
    tasks: Sequence[Task], threads: int = 1, max_iter: Optional[int] = None
) -> list[Solution]:
    """Solves every task in parallel on `threads` threads; bitwise the sequential solves."""
