//! Integration tests of the `sbcd` program: one binary, one module per behaviour.

mod cli_bad_input;
mod cli_bench_mpc;
mod cli_commands;
mod cli_mcap;
mod common;
mod outputs_and_signals;
