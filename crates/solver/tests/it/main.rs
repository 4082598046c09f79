//! Integration tests of the solver crate: one binary, one module per behaviour.

mod bad_input_errors;
mod boundary_step;
mod box_constrained_optimum;
mod chord_stopping_test;
mod common;
mod dynamics_pattern_path;
mod infeasible_start_recovers;
mod knot_data_prefetch;
mod late_rows_enter_at_their_stage;
mod lqr_benchmark_optimum;
mod lqr_one_newton_step;
mod multiple_shooting_forward_pass;
mod non_finite_ends_solve;
mod resolve_from_optimum;
mod riccati_flop_count;
mod second_order_check;
mod second_order_correction;
mod solve_inside_a_rayon_pool;
mod step_growth;
mod step_limit;
mod thread_count_determinism;
mod unicycle_benchmark_optimum;
mod value_function_model;
mod warm_barrier_start;
mod work_counts;
