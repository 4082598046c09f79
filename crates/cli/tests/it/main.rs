//! Integration tests of the `sbcd` program: one binary, one module per behaviour.

mod cli_bad_input;
mod cli_bench_mpc;
mod cli_commands;
mod cli_live;
mod cli_mcap;
mod closed_streams;
mod common;
mod hostile_values;
mod outputs_and_signals;
mod recover_safety;
