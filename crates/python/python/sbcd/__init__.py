"""Legged-robot trajectory optimisation with Stiffness-Based Centroidal Dynamics.

Plans centre-of-mass, angular-momentum, foot and contact-force trajectories
of a legged robot over a contact sequence by a constrained iLQR with
interior-point log barriers (the maths: ``docs/problem.md`` of the project).

>>> import sbcd
>>> task = sbcd.Task.load("data/tasks/walk.json")
>>> plan = task.solve()
>>> plan.status, plan.com.shape
('converged', (25, 3))

Errors in a file, a dict or an argument raise ``ValueError`` with the same
message the command line prints (file, field, value); a solve that does not
converge returns a ``Solution`` whose ``status`` says so.
"""

from ._sbcd import ClosedLoop, Plant, Planner, Problem, Solution, Task, linearize, solve_many

__all__ = [
    "ClosedLoop",
    "Plant",
    "Planner",
    "Problem",
    "Solution",
    "Task",
    "linearize",
    "solve_many",
]
__version__ = "0.1.0"
