//! Integration tests of the SBCD dynamics: one binary, one module per behaviour.

mod bad_input;
mod base_rotation_convergence;
mod closed_form_vs_rk4;
mod flight_ballistic;
mod four_ends;
mod hull_holds_path;
mod jacobian_cache;
mod jacobian_pattern;
mod manifold_inverse;
mod so3_maps;
mod state_flat_roundtrip;
mod swing_path;
mod transition_jacobians_fd;
mod wrench_aggregates;
