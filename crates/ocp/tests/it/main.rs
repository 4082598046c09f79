//! Integration tests of the optimal control problem: one binary, one module per behaviour.

mod ocp_derivatives;
mod solid_distance;
mod swing_knots;
