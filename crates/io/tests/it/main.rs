//! Integration tests of the file formats: one binary, one module per behaviour.

mod bad_problem_files;
mod barrier_modes;
mod cost_parts;
mod fuzzed_files;
mod task_files;
