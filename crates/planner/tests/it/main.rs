//! Integration tests of the receding-horizon planner: one binary, one module per behaviour.

mod bad_input;
mod chord_stopping_test;
mod closed_loop_still;
mod common;
mod constraint_split;
mod full_dual_step;
mod interior_rows;
mod late_replan;
mod never_panics;
mod periodic_tail;
mod phase_clock;
mod plant;
mod real_time_iteration;
mod retry;
mod shift_window;
mod terminal_value;
mod warm_interior_point;
