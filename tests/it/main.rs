//! Integration tests of the whole pipeline (task files to solved plans): one binary, one module per behaviour.

mod base_rotation_ode;
mod common;
mod ending_at_rest;
mod every_task_between_knots;
mod friction_curvature;
mod inside_intervals;
mod iteration_budget;
mod scale_invariance;
mod scenes;
mod solutions_are_strict_local_minima;
mod solve_still;
mod solve_walk;
